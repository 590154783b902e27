//! Horizontal bars of named values: the per-term energies of a single point (md.energy), in
//! the manner of OpenMM's or GROMACS's energy-group tables.

use super::{PALETTE, PlotError, padded_range, plot_error};
use plotters::prelude::*;

pub struct BarChart {
    pub title: String,
    pub x_label: String,
    /// (label, value), drawn top to bottom.
    pub bars: Vec<(String, f64)>,
}

pub fn render(chart: &BarChart) -> Result<String, PlotError> {
    let (lo, hi) = padded_range(chart.bars.iter().map(|b| b.1).chain([0.0]));
    let n = chart.bars.len().max(1);
    let height = 80 + 28 * n as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let labels: Vec<&str> = chart.bars.iter().map(|b| b.0.as_str()).collect();
        let mut plot = ChartBuilder::on(&root)
            .caption(&chart.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(150)
            .build_cartesian_2d(lo..hi, 0.0..n as f64)
            .map_err(plot_error)?;
        plot.configure_mesh()
            .x_desc(chart.x_label.as_str())
            .y_labels(n)
            .y_label_formatter(&|y| {
                // Row k spans [n − k − 1, n − k); its label sits at the centre.
                let k = n as f64 - y - 0.5;
                let index = k.round();
                if (k - index).abs() < 1e-6 && index >= 0.0 {
                    labels
                        .get(index as usize)
                        .copied()
                        .unwrap_or("")
                        .to_string()
                } else {
                    String::new()
                }
            })
            .disable_y_mesh()
            .draw()
            .map_err(plot_error)?;
        plot.draw_series(chart.bars.iter().enumerate().map(|(k, (_, value))| {
            let top = n as f64 - k as f64 - 0.15;
            let bottom = n as f64 - k as f64 - 0.85;
            let color = PALETTE[usize::from(*value < 0.0)];
            Rectangle::new([(0.0, bottom), (*value, top)], color.filled())
        }))
        .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}
