//! Shape of a fusing tube wall (Fig. 2.16): the inner (lumen) and outer radius about the tube's
//! axis and how round they are.
//!
//! The axis is the z line through the centroid of all particles in the xy plane. The particles
//! are binned by azimuth into sectors; in each sector the outer radius is the largest and the
//! inner radius the smallest distance of a particle centre from the axis. The radii reported are
//! sector means. Roundness is the smallest sector's outer radius over the largest: a ring of
//! separate spheres or cylinders is scalloped (well below 1), a fused tube is round (→ 1), so it
//! measures how far the fusion has gone without a contour model.
//!
//! The neck fill follows the junctions: for each pair of neighbours on the ring (aggregates at
//! ring positions k and k + 1, all layers pooled), the particles within a wedge of half-angle
//! π/(4n) about the bisector of their centroids' azimuths, over those within the same wedge
//! about either centroid's azimuth (averaged). Touching aggregates start near 0; a round tube
//! of uniform wall has 1.

use crate::system::ParticleState;

/// Radii of the tube wall at one frame (σ, particle centres).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TubeProfile {
    /// Mean over sectors of the smallest particle distance from the axis.
    pub inner_radius: f64,
    /// Mean over sectors of the largest particle distance from the axis.
    pub outer_radius: f64,
    /// Smallest over largest sector outer radius (1: round).
    pub outer_roundness: f64,
    /// Smallest over largest sector inner radius (1: round).
    pub inner_roundness: f64,
    /// Sectors that held particles (all of them for a closed tube).
    pub filled_sectors: usize,
    /// Particles at the junctions over those at the aggregate centres (0: touching, 1: fused).
    pub neck_fill: f64,
}

/// The profile of `state` with `sectors` azimuthal sectors (e.g. 72), for a tube of `ring`
/// aggregates per layer labelled as by `scene::tube` (aggregate k at ring position k mod ring).
pub fn tube_profile(state: &ParticleState, sectors: usize, ring: usize) -> TubeProfile {
    let n = state.len().max(1) as f64;
    let cx = state.x.iter().sum::<f64>() / n;
    let cy = state.y.iter().sum::<f64>() / n;
    let azimuth = |i: usize| (state.y[i] - cy).atan2(state.x[i] - cx);
    let mut inner = vec![f64::INFINITY; sectors];
    let mut outer = vec![f64::NEG_INFINITY; sectors];
    for i in 0..state.len() {
        let (dx, dy) = (state.x[i] - cx, state.y[i] - cy);
        let rho = dx.hypot(dy);
        let turn = azimuth(i).rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
        let k = ((turn * sectors as f64) as usize).min(sectors - 1);
        inner[k] = inner[k].min(rho);
        outer[k] = outer[k].max(rho);
    }
    let filled: Vec<usize> = (0..sectors).filter(|&k| outer[k].is_finite()).collect();
    let count = filled.len().max(1) as f64;
    let mean = |v: &[f64]| filled.iter().map(|&k| v[k]).sum::<f64>() / count;
    let extremes = |v: &[f64]| {
        filled
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &k| {
                (lo.min(v[k]), hi.max(v[k]))
            })
    };
    let (outer_min, outer_max) = extremes(&outer);
    let (inner_min, inner_max) = extremes(&inner);
    TubeProfile {
        inner_radius: mean(&inner),
        outer_radius: mean(&outer),
        outer_roundness: outer_min / outer_max,
        inner_roundness: inner_min / inner_max,
        filled_sectors: filled.len(),
        neck_fill: neck_fill(state, ring, azimuth),
    }
}

fn neck_fill(state: &ParticleState, ring: usize, azimuth: impl Fn(usize) -> f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    // Mean direction of each ring position (all layers), from summed unit vectors.
    let mut direction = vec![[0.0f64; 2]; ring];
    for i in 0..state.len() {
        let k = usize::from(state.aggregate_of_particle(i)) % ring;
        let a = azimuth(i);
        direction[k][0] += a.cos();
        direction[k][1] += a.sin();
    }
    let centre: Vec<f64> = direction.iter().map(|d| d[1].atan2(d[0])).collect();
    let half_angle = PI / (4.0 * ring as f64);
    let within = |a: f64, b: f64| (a - b + PI).rem_euclid(TAU) - PI;
    let mut at_centre = vec![0usize; ring];
    let mut at_junction = vec![0usize; ring];
    for i in 0..state.len() {
        let a = azimuth(i);
        for k in 0..ring {
            let next = centre[(k + 1) % ring];
            let bisector = centre[k] + 0.5 * within(next, centre[k]);
            if within(a, centre[k]).abs() < half_angle {
                at_centre[k] += 1;
            }
            if within(a, bisector).abs() < half_angle {
                at_junction[k] += 1;
            }
        }
    }
    let mut sum = 0.0;
    for k in 0..ring {
        let reference = 0.5 * (at_centre[k] + at_centre[(k + 1) % ring]) as f64;
        sum += at_junction[k] as f64 / reference.max(1.0);
    }
    sum / ring as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::SimulationBox;

    /// Particles on an annulus: radii and roundness exact to the sampling.
    #[test]
    fn annulus_is_round_with_its_radii() {
        let mut positions = Vec::new();
        for k in 0..720 {
            let phi = std::f64::consts::TAU * (k as f64 + 0.5) / 720.0;
            for rho in [6.0, 7.0, 8.0, 9.0, 10.0] {
                positions.push([rho * phi.cos(), rho * phi.sin(), (k % 7) as f64]);
            }
        }
        positions.truncate(positions.len() / 10 * 10);
        let cells = positions.len() / 10;
        let state = ParticleState::new(&positions, vec![0; cells], SimulationBox::OPEN);
        let p = tube_profile(&state, 72, 6);
        assert_eq!(p.filled_sectors, 72);
        assert!((p.inner_radius - 6.0).abs() < 1e-9, "{p:?}");
        assert!((p.outer_radius - 10.0).abs() < 1e-9, "{p:?}");
        assert!((p.outer_roundness - 1.0).abs() < 1e-9);
        assert!((p.inner_roundness - 1.0).abs() < 1e-9);
        assert!((p.neck_fill - 1.0).abs() < 0.02, "{p:?}");
    }
}
