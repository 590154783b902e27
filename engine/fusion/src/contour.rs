//! Outlines of Fig. 2.3 (two circular caps meeting at the neck; for cylinders the transaxial cross
//! section, the same two arcs) and predicted contour timelines (sections 2.4.4, 2.5.4).

use crate::error::Result;
use crate::model::{FusionModel, Geometry};
use crate::relaxation::Relaxation;
use serde::Serialize;

/// The closed outline of two caps of radii R1, R2 and contact angles θ1, θ2, with the contact
/// plane at x = 0 and the larger aggregate on the left; `points` per arc.
pub fn two_cap_outline(r1: f64, theta1: f64, r2: f64, theta2: f64, points: usize) -> Vec<[f64; 2]> {
    let n = points.max(2);
    let (x1, x2) = (-r1 * theta1.cos(), r2 * theta2.cos());
    let two_pi = std::f64::consts::TAU;
    let mut outline = Vec::with_capacity(2 * n);
    for k in 0..n {
        let phi = theta1 + (two_pi - 2.0 * theta1) * k as f64 / (n - 1) as f64;
        outline.push([x1 + r1 * phi.cos(), r1 * phi.sin()]);
    }
    for k in 0..n {
        let psi = theta2 + (two_pi - 2.0 * theta2) * k as f64 / (n - 1) as f64;
        outline.push([x2 - r2 * psi.cos(), -r2 * psi.sin()]);
    }
    outline
}

/// One predicted contour at an experimental time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContourFrame {
    pub time_h: f64,
    /// Simulation time (CPD units) that maps onto `time_h`.
    pub simulation_time: f64,
    pub theta1_deg: f64,
    pub theta2_deg: f64,
    pub radius1_um: f64,
    pub radius2_um: f64,
    pub neck_radius_um: f64,
    /// Whether the radii carry the volume (and length) scaling of the experiment.
    pub scaled: bool,
    pub outline_um: Vec<[f64; 2]>,
}

/// How simulation time maps onto the experiment: t_h = shift_h + T·t_sim.
#[derive(Debug, Clone, Copy)]
pub struct TimeMap {
    pub time_unit_h: f64,
    pub shift_h: f64,
}

/// Predicted contours at `times_h`: the conserving simulation law (`model`, τ_S, t0_S in CPD
/// units) read at t_sim = (t_h − shift)/T, drawn with the experiment's initial radii, once
/// unscaled and once scaled by a(t) (spheres, Eq. 2.20) or a^{3/2} z^{-1/2} (cylinders), with the
/// experimental laws measured from the experimental onset shift + T t0_S.
#[allow(clippy::too_many_arguments)]
pub fn predict_timeline(
    model: &FusionModel,
    tau_sim: f64,
    t0_sim: f64,
    map: TimeMap,
    r10_um: f64,
    r20_um: f64,
    volume: Relaxation,
    length: Relaxation,
    times_h: &[f64],
    points: usize,
) -> Result<Vec<ContourFrame>> {
    let sim_times: Vec<f64> = times_h
        .iter()
        .map(|t| (t - map.shift_h) / map.time_unit_h)
        .collect();
    let states = model.states(&sim_times, tau_sim, t0_sim)?;
    let onset_h = map.shift_h + map.time_unit_h * t0_sim;
    let mut frames = Vec::with_capacity(2 * times_h.len());
    for ((&time_h, &simulation_time), s) in times_h.iter().zip(&sim_times).zip(&states) {
        let dt_h = time_h - onset_h;
        for scaled in [false, true] {
            let factor = match (scaled, model.geometry()) {
                (false, _) => 1.0,
                (true, Geometry::Spheres) => volume.value(dt_h),
                (true, Geometry::Cylinders) => {
                    volume.value(dt_h).powf(1.5) / length.value(dt_h).sqrt()
                }
            };
            let (r1, r2) = (
                r10_um * s.radius1_ratio * factor,
                r20_um * s.radius2_ratio * factor,
            );
            frames.push(ContourFrame {
                time_h,
                simulation_time,
                theta1_deg: s.theta1.to_degrees(),
                theta2_deg: s.theta2.to_degrees(),
                radius1_um: r1,
                radius2_um: r2,
                neck_radius_um: r1 * s.theta1.sin(),
                scaled,
                outline_um: two_cap_outline(r1, s.theta1, r2, s.theta2, points),
            });
        }
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outline_closes_at_the_neck() {
        let neck = 2.0 * 0.3f64.sin();
        let theta2 = std::f64::consts::PI - neck.asin();
        let o = two_cap_outline(2.0, 0.3, 1.0, theta2, 50);
        let first = o[0];
        let last = o[o.len() - 1];
        assert!((first[0]).abs() < 1e-12 && (first[1] - neck).abs() < 1e-12);
        assert!((last[0]).abs() < 1e-12 && (last[1] - neck).abs() < 1e-12);
        // The two arcs meet at (0, −r).
        assert!((o[49][1] + neck).abs() < 1e-12 && (o[50][1] + neck).abs() < 1e-12);
    }
}
