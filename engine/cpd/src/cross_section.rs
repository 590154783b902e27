//! Radius of a single cylinder periodic along z from its transaxial cross section, with the radius
//! convention of [`crate::shape`]: the boundary of the region uniformly filled by the particle
//! centres.
//!
//! The particles are binned by azimuth about the centroid axis into sectors (whole columns along
//! the periodic length). The outermost centre of a sector lies inside the boundary by a depth t
//! whose mean is estimated on the same frame from the spacing of the outermost centres, t ≈ g =
//! ⟨(d₁ − d₃)/2⟩ over sectors (d_k: k-th largest distance from the axis), corrected to first order
//! for the curvature of the column, t = g − 1.5 g²/R (as in `shape`, with κ = 1/R in 2-D). A
//! circle fitted to the outermost centres (algebraic least squares) has radius R − t. An
//! independent estimate is the radius of the uniform disc with the same perpendicular radius of
//! gyration, √2·R_g⊥.

use crate::system::ParticleState;
use nalgebra::{Matrix3, Vector3};

/// Sectors of the cross section (each a column along the periodic length).
const SECTORS: usize = 48;

/// (fitted boundary radius, √2·R_g⊥) of a cylinder along z; (0, 0) without particles. With
/// fewer than three particles per sector on average the fit falls back to √2·R_g⊥.
pub fn cylinder_radius(state: &ParticleState) -> (f64, f64) {
    let n = state.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let cx = state.x.iter().sum::<f64>() / n as f64;
    let cy = state.y.iter().sum::<f64>() / n as f64;
    let rho2 = (0..n)
        .map(|i| (state.x[i] - cx).powi(2) + (state.y[i] - cy).powi(2))
        .sum::<f64>()
        / n as f64;
    let disc = (2.0 * rho2).sqrt();
    if n < 3 * SECTORS {
        return (disc, disc);
    }
    // The three outermost distances of each sector, and the position of the outermost.
    let mut top = vec![[f64::NEG_INFINITY; 3]; SECTORS];
    let mut outermost = vec![[0.0f64; 2]; SECTORS];
    for i in 0..n {
        let (dx, dy) = (state.x[i] - cx, state.y[i] - cy);
        let rho = dx.hypot(dy);
        let turn = dy.atan2(dx).rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
        let k = ((turn * SECTORS as f64) as usize).min(SECTORS - 1);
        let t = &mut top[k];
        if rho > t[0] {
            *t = [rho, t[0], t[1]];
            outermost[k] = [dx, dy];
        } else if rho > t[1] {
            *t = [t[0], rho, t[1]];
        } else if rho > t[2] {
            t[2] = rho;
        }
    }
    let filled: Vec<usize> = (0..SECTORS).filter(|&k| top[k][2].is_finite()).collect();
    if filled.len() < 3 {
        return (disc, disc);
    }
    let g = filled
        .iter()
        .map(|&k| 0.5 * (top[k][0] - top[k][2]))
        .sum::<f64>()
        / filled.len() as f64;
    // Kåsa fit: x² + y² + D x + E y + F = 0 in least squares.
    let mut normal = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for &k in &filled {
        let [x, y] = outermost[k];
        let row = Vector3::new(x, y, 1.0);
        normal += row * row.transpose();
        rhs -= row * (x * x + y * y);
    }
    let Some(solution) = normal.lu().solve(&rhs) else {
        return (disc, disc);
    };
    let (d, e, f) = (solution[0], solution[1], solution[2]);
    let inner = (0.25 * (d * d + e * e) - f).sqrt();
    if !inner.is_finite() || inner <= 0.0 {
        return (disc, disc);
    }
    // R − t = inner with t = g − 1.5 g²/R: solve to first order with R ≈ inner + g.
    let estimate = inner + g;
    (inner + g - 1.5 * g * g / estimate, disc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::SimulationBox;
    use rand::{RngExt, SeedableRng};

    /// A uniform cloud of density 1.1 in a cylinder of radius 8, length 20: both estimates
    /// recover the radius within 1 %.
    #[test]
    fn uniform_cylinder_radius() {
        let (radius, length, density) = (8.0f64, 20.0, 1.1);
        let count = (std::f64::consts::PI * radius * radius * length * density) as usize / 10 * 10;
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let positions: Vec<[f64; 3]> = (0..count)
            .map(|_| {
                loop {
                    let (x, y) = (
                        rng.random_range(-radius..radius),
                        rng.random_range(-radius..radius),
                    );
                    if x * x + y * y <= radius * radius {
                        break [x + 3.0, y - 2.0, rng.random_range(0.0..length)];
                    }
                }
            })
            .collect();
        let bounds = SimulationBox {
            lengths: [0.0, 0.0, length],
            periodic: [false, false, true],
        };
        let state = ParticleState::new(&positions, vec![0; count / 10], bounds);
        let (fit, disc) = cylinder_radius(&state);
        assert!((fit / radius - 1.0).abs() < 0.01, "fit {fit}");
        assert!((disc / radius - 1.0).abs() < 0.01, "disc {disc}");
    }
}
