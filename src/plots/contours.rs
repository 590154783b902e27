//! Outlines of fusing aggregates (Fig. 2.3 and the predicted contours of Figs 2.9, 2.10, 2.15):
//! closed polylines drawn at equal aspect, one colour per time, solid with and dashed without the
//! volume (and length) scaling.

use super::{PALETTE, PlotError, plot_error};
use plotters::prelude::*;

pub struct Outline {
    pub label: String,
    pub points: Vec<[f64; 2]>,
    /// Index into the palette (outlines of one time share a colour).
    pub color: usize,
    pub dashed: bool,
}

pub struct OutlineChart {
    pub title: String,
    pub unit: String,
    pub outlines: Vec<Outline>,
}

pub fn render(chart: &OutlineChart) -> Result<String, PlotError> {
    let all = chart.outlines.iter().flat_map(|o| o.points.iter());
    let [x0, x1, y0, y1] = super::plane_bounds(all.copied());
    let pad = 0.06 * (x1 - x0).max(y1 - y0).max(1e-9);
    let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    // Equal aspect: the plot area keeps the data's width/height ratio.
    let width = 820u32;
    let plot_w = (width - 90) as f64;
    let height = ((plot_w * (y1 - y0) / (x1 - x0)) as u32 + 110).clamp(240, 1400);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut plot = ChartBuilder::on(&root)
            .caption(&chart.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_error)?;
        plot.configure_mesh()
            .disable_mesh()
            .x_desc(format!("x / {}", chart.unit))
            .y_desc(format!("y / {}", chart.unit))
            .draw()
            .map_err(plot_error)?;
        for outline in &chart.outlines {
            let color = PALETTE[outline.color % PALETTE.len()];
            let style = ShapeStyle::from(&color).stroke_width(2);
            let mut closed: Vec<(f64, f64)> = outline.points.iter().map(|p| (p[0], p[1])).collect();
            if let Some(&first) = closed.first() {
                closed.push(first);
            }
            let series = if outline.dashed {
                plot.draw_series(DashedLineSeries::new(closed, 6, 4, style))
            } else {
                plot.draw_series(LineSeries::new(closed, style))
            }
            .map_err(plot_error)?;
            if !outline.label.is_empty() {
                series.label(outline.label.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            }
        }
        plot.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}
