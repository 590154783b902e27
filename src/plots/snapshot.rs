//! Snapshots of CPD scenes as SVG projections (Figs 2.4, 2.6, 2.12): the particles of a slab
//! through the axis, coloured by aggregate, with the fitted two-cap contour drawn over them.

use super::{PALETTE, PlotError, plot_error};
use plotters::prelude::*;

pub struct Snapshot {
    pub title: String,
    /// Projected particle positions with their aggregate (0, 1, …).
    pub particles: Vec<([f64; 2], u8)>,
    /// Fitted contours (closed polylines) in the same projection.
    pub contours: Vec<Vec<[f64; 2]>>,
    /// Labels of the horizontal and vertical axes.
    pub axes: [&'static str; 2],
}

/// A circle of `radius` about `centre` as a closed polyline of 121 points (for `contours`).
pub fn circle(centre: [f64; 2], radius: f64) -> Vec<[f64; 2]> {
    (0..=120)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 120.0;
            [centre[0] + radius * a.cos(), centre[1] + radius * a.sin()]
        })
        .collect()
}

pub fn render(snapshot: &Snapshot) -> Result<String, PlotError> {
    let points = snapshot
        .particles
        .iter()
        .map(|p| p.0)
        .chain(snapshot.contours.iter().flatten().copied());
    let [x0, x1, y0, y1] = super::plane_bounds(points);
    let pad = 1.0;
    let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    let width = 820u32;
    let height = (((width - 90) as f64 * (y1 - y0) / (x1 - x0)) as u32 + 100).clamp(240, 1400);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut plot = ChartBuilder::on(&root)
            .caption(&snapshot.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(46)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_error)?;
        plot.configure_mesh()
            .disable_mesh()
            .x_desc(snapshot.axes[0])
            .y_desc(snapshot.axes[1])
            .draw()
            .map_err(plot_error)?;
        plot.draw_series(snapshot.particles.iter().map(|(p, a)| {
            let color = PALETTE[*a as usize % PALETTE.len()];
            Circle::new((p[0], p[1]), 3, color.mix(0.55).filled())
        }))
        .map_err(plot_error)?;
        for contour in &snapshot.contours {
            let mut closed: Vec<(f64, f64)> = contour.iter().map(|p| (p[0], p[1])).collect();
            if let Some(&first) = closed.first() {
                closed.push(first);
            }
            plot.draw_series(LineSeries::new(closed, BLACK.stroke_width(2)))
                .map_err(plot_error)?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}
