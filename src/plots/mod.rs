//! SVG figures drawn with plotters' SVG backend (text is emitted as SVG `<text>`, so no system
//! fonts are needed). One file per figure family; each returns the SVG document as a string.

pub mod bars;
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
    // Halves first: hi − lo of values near ±f64::MAX overflows, and an infinite axis range
    // sends the tick search into an endless loop.
    let half_span = 0.5 * hi - 0.5 * lo;
    let pad = if hi > lo {
        0.1 * half_span
    } else {
        0.5 * lo.abs().max(1.0)
    };
    let (a, b) = (lo - pad, hi + pad);
    if a.is_finite() && b.is_finite() {
        (a, b)
    } else if lo > 0.0 {
        (0.5 * lo, hi)
    } else if hi < 0.0 {
        (lo, 0.5 * hi)
    } else {
        (lo, hi)
    }
}

#[cfg(test)]
mod range_tests {
    use super::*;

    #[test]
    fn ranges_of_extreme_values_stay_finite_and_render() {
        for values in [
            vec![0.1, 1.7976931348623157e308],
            vec![-f64::MAX, f64::MAX],
            vec![f64::MAX, f64::MAX],
            vec![-f64::MAX],
            vec![f64::NAN, f64::INFINITY],
        ] {
            let (lo, hi) = padded_range(values.iter().copied());
            assert!(
                lo.is_finite() && hi.is_finite() && lo < hi,
                "{values:?}: {lo} {hi}"
            );
        }
        let started = std::time::Instant::now();
        let chart = xy::XyChart {
            title: "extreme".into(),
            x_label: "t".into(),
            y_label: "y".into(),
            curves: Vec::new(),
            points: vec![xy::Points {
                label: "data".into(),
                points: vec![(0.0, 0.5), (1.0, 1.7976931348623157e308)],
                errors: None,
            }],
            y_range: None,
        };
        xy::render(&chart).unwrap();
        assert!(started.elapsed().as_secs() < 10, "{:?}", started.elapsed());
    }
}
