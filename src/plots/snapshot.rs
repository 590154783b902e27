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

/// The plane bounds of a snapshot's particles and contours, padded by 1 σ.
fn bounds<'a>(snapshots: impl Iterator<Item = &'a Snapshot>) -> [f64; 4] {
    let points = snapshots.flat_map(|s| {
        s.particles
            .iter()
            .map(|p| p.0)
            .chain(s.contours.iter().flatten().copied())
    });
    let [x0, x1, y0, y1] = super::plane_bounds(points);
    let pad = 1.0;
    [x0 - pad, x1 + pad, y0 - pad, y1 + pad]
}

/// The figure width, px, and a panel's height for bounds `[x0, x1, y0, y1]` (equal scales).
const WIDTH: u32 = 820;

fn panel_height(b: [f64; 4]) -> u32 {
    (((WIDTH - 90) as f64 * (b[3] - b[2]) / (b[1] - b[0])) as u32 + 100).clamp(240, 1400)
}

/// Draws `snapshot` on `area` within `b`.
fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    snapshot: &Snapshot,
    b: [f64; 4],
) -> Result<(), PlotError> {
    let mut plot = ChartBuilder::on(area)
        .caption(&snapshot.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(46)
        .build_cartesian_2d(b[0]..b[1], b[2]..b[3])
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
    Ok(())
}

pub fn render(snapshot: &Snapshot) -> Result<String, PlotError> {
    let b = bounds(std::iter::once(snapshot));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, panel_height(b))).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        draw(&root, snapshot, b)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// Snapshots one above the other on the same scale, as the thesis's sequences (Figs 2.4, 2.6,
/// 2.12) show a fusion.
pub fn render_strip(snapshots: &[Snapshot]) -> Result<String, PlotError> {
    let b = bounds(snapshots.iter());
    let height = panel_height(b);
    let mut svg = String::new();
    {
        let size = (WIDTH, height * snapshots.len().max(1) as u32);
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        for (panel, snapshot) in root
            .split_evenly((snapshots.len().max(1), 1))
            .iter()
            .zip(snapshots)
        {
            draw(panel, snapshot, b)?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}
