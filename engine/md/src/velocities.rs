//! Initial velocities: Maxwell–Boltzmann at temperature T from a seed, with the centre-of-mass
//! motion removed, the constraints applied, and the result scaled to exactly T over the
//! constrained degrees of freedom (what OpenMM's `setVelocitiesToTemperature` does). The draw for
//! atom i is counter-based, keyed by (seed, i), so it does not depend on the thread count.

use crate::constraints::Constraints;
use crate::units::BOLTZMANN_KJ_PER_MOL_K;
use crate::vector::Vec3;

/// The noise-stream step index reserved for initial velocities (dynamics uses steps from 0 up).
const VELOCITY_STREAM: u64 = u64::MAX - 1;

pub fn maxwell_boltzmann(
    masses_amu: &[f64],
    positions: &[Vec3],
    constraints: &Constraints,
    temperature_k: f64,
    seed: u64,
) -> Result<Vec<Vec3>, String> {
    let kt = BOLTZMANN_KJ_PER_MOL_K * temperature_k;
    let mut velocities: Vec<Vec3> = masses_amu
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let xi = counter_noise::NoiseStream::new(seed, i as u64, VELOCITY_STREAM).gaussian3();
            let s = (kt / m).sqrt();
            [s * xi[0], s * xi[1], s * xi[2]]
        })
        .collect();
    let total_mass: f64 = masses_amu.iter().sum();
    let mut momentum = [0.0; 3];
    for (v, m) in velocities.iter().zip(masses_amu) {
        for a in 0..3 {
            momentum[a] += m * v[a];
        }
    }
    for v in &mut velocities {
        for a in 0..3 {
            v[a] -= momentum[a] / total_mass;
        }
    }
    constraints
        .apply_velocities(positions, &mut velocities, 1.0, None)
        .map_err(|e| e.to_string())?;
    let kinetic: f64 = velocities
        .iter()
        .zip(masses_amu)
        .map(|(v, m)| 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
        .sum();
    let dof = constraints.degrees_of_freedom(masses_amu.len(), true) as f64;
    if kinetic > 0.0 {
        let scale = (0.5 * dof * kt / kinetic).sqrt();
        for v in &mut velocities {
            for x in v.iter_mut() {
                *x *= scale;
            }
        }
    }
    Ok(velocities)
}
