//! Curves against time with measured points and error bars: the sin²θ / sin θ plots of
//! Figs 2.4–2.7 and 2.11–2.13, R/R0 insets, volume and length against time (Figs 2.8, 2.14).

use super::{PALETTE, PlotError, padded_range, plot_error};
use plotters::prelude::*;

/// A model curve.
pub struct Curve {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
}

/// Measured points, optionally with one-sigma error bars.
pub struct Points {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub errors: Option<Vec<f64>>,
}

pub struct XyChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub curves: Vec<Curve>,
    pub points: Vec<Points>,
    /// Fixed y range (e.g. 0..1 for sin²θ); None pads the data range.
    pub y_range: Option<(f64, f64)>,
}

impl XyChart {
    /// Curves only, the y range padded from the data.
    pub fn of_curves(title: &str, x_label: &str, y_label: &str, curves: Vec<Curve>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            curves,
            points: vec![],
            y_range: None,
        }
    }
}

pub fn render(chart: &XyChart) -> Result<String, PlotError> {
    let xs = chart
        .curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .chain(
            chart
                .points
                .iter()
                .flat_map(|p| p.points.iter().map(|q| q.0)),
        );
    let (x0, x1) = padded_range(xs);
    let (y0, y1) = chart.y_range.unwrap_or_else(|| {
        padded_range(
            chart
                .curves
                .iter()
                .flat_map(|c| c.points.iter().map(|p| p.1))
                .chain(chart.points.iter().flat_map(|p| {
                    p.points.iter().enumerate().flat_map(move |(i, q)| {
                        let e = p.errors.as_ref().map_or(0.0, |e| e[i]);
                        [q.1 - e, q.1 + e]
                    })
                })),
        )
    });
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut plot = ChartBuilder::on(&root)
            .caption(&chart.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_error)?;
        plot.configure_mesh()
            .x_desc(chart.x_label.as_str())
            .y_desc(chart.y_label.as_str())
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(plot_error)?;
        for (i, curve) in chart.curves.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let style = ShapeStyle::from(&color).stroke_width(2);
            let series = if curve.dashed {
                plot.draw_series(DashedLineSeries::new(
                    curve.points.iter().copied(),
                    8,
                    5,
                    style,
                ))
            } else {
                plot.draw_series(LineSeries::new(curve.points.iter().copied(), style))
            }
            .map_err(plot_error)?;
            series.label(curve.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        }
        for (i, set) in chart.points.iter().enumerate() {
            let color = PALETTE[(chart.curves.len() + i) % PALETTE.len()];
            if let Some(errors) = &set.errors {
                plot.draw_series(set.points.iter().zip(errors).map(|(&(x, y), &e)| {
                    PathElement::new(vec![(x, y - e), (x, y + e)], color.stroke_width(1))
                }))
                .map_err(plot_error)?;
            }
            plot.draw_series(
                set.points
                    .iter()
                    .map(|&p| Circle::new(p, 4, color.filled())),
            )
            .map_err(plot_error)?
            .label(set.label.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
        plot.configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_svg_with_text_labels() {
        let svg = render(&XyChart {
            title: "sin²θ".into(),
            x_label: "Δt / h".into(),
            y_label: "sin²θ".into(),
            curves: vec![Curve {
                label: "theory".into(),
                points: vec![(0.0, 0.0), (1.0, 0.5)],
                dashed: true,
            }],
            points: vec![Points {
                label: "data".into(),
                points: vec![(0.5, 0.3)],
                errors: Some(vec![0.05]),
            }],
            y_range: Some((0.0, 1.0)),
        })
        .unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("<text") && svg.contains("theory"));
    }
}
