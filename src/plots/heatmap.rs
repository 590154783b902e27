//! Heat map of a scalar over a rectangular parameter grid (the τ*/τ sweeps), with a colour bar.

use super::{PlotError, plot_error};
use plotters::prelude::*;

pub struct HeatMap {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Cell centres along x and y (ascending).
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// values[iy][ix]; non-finite cells are drawn grey.
    pub values: Vec<Vec<f64>>,
    pub value_label: String,
}

/// A perceptually ordered ramp (dark blue → teal → yellow), t ∈ [0, 1].
fn ramp(t: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 5] = [
        (0.0, (68.0, 1.0, 84.0)),
        (0.25, (59.0, 82.0, 139.0)),
        (0.5, (33.0, 145.0, 140.0)),
        (0.75, (94.0, 201.0, 98.0)),
        (1.0, (253.0, 231.0, 37.0)),
    ];
    let t = t.clamp(0.0, 1.0);
    let k = STOPS.iter().position(|s| s.0 >= t).unwrap_or(4).max(1);
    let ((t0, c0), (t1, c1)) = (STOPS[k - 1], STOPS[k]);
    let f = (t - t0) / (t1 - t0);
    let mix = |a: f64, b: f64| (a + f * (b - a)).round() as u8;
    RGBColor(mix(c0.0, c1.0), mix(c0.1, c1.1), mix(c0.2, c1.2))
}

/// Cell edges from centres (midpoints, extrapolated at the ends).
fn edges(centres: &[f64]) -> Vec<f64> {
    match centres.len() {
        0 => vec![0.0, 1.0],
        1 => vec![centres[0] - 0.5, centres[0] + 0.5],
        n => {
            let mut e = Vec::with_capacity(n + 1);
            e.push(centres[0] - 0.5 * (centres[1] - centres[0]));
            e.extend(centres.windows(2).map(|w| 0.5 * (w[0] + w[1])));
            e.push(centres[n - 1] + 0.5 * (centres[n - 1] - centres[n - 2]));
            e
        }
    }
}

pub fn render(map: &HeatMap) -> Result<String, PlotError> {
    let (xe, ye) = (edges(&map.x), edges(&map.y));
    let finite = map
        .values
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo.is_finite() {
        (lo, if hi > lo { hi } else { lo + 1.0 })
    } else {
        (0.0, 1.0)
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (820, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let (main, bar) = root.split_horizontally(700);
        let mut plot = ChartBuilder::on(&main)
            .caption(&map.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(60)
            .build_cartesian_2d(xe[0]..xe[xe.len() - 1], ye[0]..ye[ye.len() - 1])
            .map_err(plot_error)?;
        plot.configure_mesh()
            .disable_mesh()
            .x_desc(map.x_label.as_str())
            .y_desc(map.y_label.as_str())
            .draw()
            .map_err(plot_error)?;
        let cells = map.values.iter().enumerate().flat_map(|(iy, row)| {
            let (xe, ye) = (&xe, &ye);
            row.iter().enumerate().map(move |(ix, &v)| {
                let color = if v.is_finite() {
                    ramp((v - lo) / (hi - lo))
                } else {
                    RGBColor(160, 160, 160)
                };
                Rectangle::new([(xe[ix], ye[iy]), (xe[ix + 1], ye[iy + 1])], color.filled())
            })
        });
        plot.draw_series(cells).map_err(plot_error)?;
        let mut scale = ChartBuilder::on(&bar)
            .margin_top(44)
            .margin_bottom(56)
            .margin_right(8)
            .y_label_area_size(52)
            .caption(&map.value_label, ("sans-serif", 14))
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(plot_error)?;
        scale
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .draw()
            .map_err(plot_error)?;
        let steps = 64;
        scale
            .draw_series((0..steps).map(|k| {
                let (a, b) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
                Rectangle::new(
                    [(0.0, lo + a * (hi - lo)), (1.0, lo + b * (hi - lo))],
                    ramp(a).filled(),
                )
            }))
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}
