//! SVG figures drawn with plotters' SVG backend (text is emitted as SVG `<text>`, so no system
//! fonts are needed). One file per figure family; each returns the SVG document as a string.

pub mod contours;
pub mod heatmap;
pub mod snapshot;
pub mod xy;

use plotters::style::RGBColor;

/// A qualitative palette (Okabe–Ito), readable by colour-blind viewers.
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
];

/// A failure while drawing; plotters' errors are generic over the backend, so keep the text.
#[derive(Debug)]
pub struct PlotError(pub String);

impl std::fmt::Display for PlotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "plot failed: {}", self.0)
    }
}

impl std::error::Error for PlotError {}

fn plot_error(err: impl std::fmt::Display) -> PlotError {
    PlotError(err.to_string())
}

/// [x_min, x_max, y_min, y_max] of plane points ([-1, 1]² when there are none).
fn plane_bounds(points: impl Iterator<Item = [f64; 2]>) -> [f64; 4] {
    let b = points.fold(
        [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, p| {
            [
                b[0].min(p[0]),
                b[1].max(p[0]),
                b[2].min(p[1]),
                b[3].max(p[1]),
            ]
        },
    );
    if b[0].is_finite() {
        b
    } else {
        [-1.0, 1.0, -1.0, 1.0]
    }
}

/// The range covering `values` with 5 % padding (and a unit range for a single value).
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1.0)
    };
    (lo - pad, hi + pad)
}
