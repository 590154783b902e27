//! The pair potentials of Eq. 2.1 with their forces, as energy and f/r (the scalar such that the
//! force on particle i from j is (f/r)·(r_i − r_j)).
//!
//! - Intercellular (Eq. 2.1a, 2.1c): V = 4ε[(σ/(r+δ))¹² − (σ/(r+δ))⁶] for r < r_c, between CPs of
//!   different cells. With δ = 4.5 the core is soft (V(0) ≈ 265, finite force), the minimum sits at
//!   r = 2^{1/6}σ − δ ≈ 1.112, and at r_c = 1.5 the potential (−35.7) and force are cut without a
//!   shift, as in the thesis's LAMMPS `lj/expand` runs.
//! - Intracellular (Eq. 2.1b): the plain LJ of ε_intra, σ_intra plus (k/2)(r − ξ)² beyond ξ, for
//!   every pair of CPs of the same cell. **Intracellular cutoff**: none. The thesis does not state
//!   one; the 45 pairs of a cell are a fixed list (like bonds), so computing the LJ at every
//!   distance costs nothing extra, leaves no force jump, and the harmonic term keeps the pairs
//!   within a few σ anyway (the LJ tail there is below 0.03 ε_intra).

use crate::params::ModelParameters;

/// Energy and f/r of one pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairTerm {
    pub energy: f64,
    pub force_over_r: f64,
}

/// Precomputed constants of both potentials.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Potentials {
    pub four_eps_inter: f64,
    pub sigma6_inter: f64,
    pub delta: f64,
    pub cutoff_inter: f64,
    pub cutoff_inter_sq: f64,
    pub four_eps_intra: f64,
    pub sigma6_intra: f64,
    pub spring: f64,
    pub cell_diameter: f64,
}

/// Distances below this are treated as this (the direction of a force at r = 0 is undefined).
pub const MIN_DISTANCE: f64 = 1e-9;

impl Potentials {
    pub fn new(p: &ModelParameters) -> Self {
        Potentials {
            four_eps_inter: 4.0 * p.epsilon_inter,
            sigma6_inter: p.sigma_inter.powi(6),
            delta: p.delta,
            cutoff_inter: p.cutoff_inter,
            cutoff_inter_sq: p.cutoff_inter * p.cutoff_inter,
            four_eps_intra: 4.0 * p.epsilon_intra,
            sigma6_intra: p.sigma_intra.powi(6),
            spring: p.spring,
            cell_diameter: p.cell_diameter,
        }
    }

    /// Intercellular term at squared distance r² (< r_c², checked by the caller).
    #[inline(always)]
    pub fn inter(&self, r2: f64) -> PairTerm {
        let r = r2.sqrt().max(MIN_DISTANCE);
        let shifted = r + self.delta;
        let inv2 = 1.0 / (shifted * shifted);
        let s6 = self.sigma6_inter * inv2 * inv2 * inv2;
        let s12 = s6 * s6;
        // −dV/dr = 4ε(12 s¹² − 6 s⁶)/(r + δ)
        let minus_dv_dr = self.four_eps_inter * (12.0 * s12 - 6.0 * s6) / shifted;
        PairTerm {
            energy: self.four_eps_inter * (s12 - s6),
            force_over_r: minus_dv_dr / r,
        }
    }

    /// Intracellular term at squared distance r².
    #[inline(always)]
    pub fn intra(&self, r2: f64) -> PairTerm {
        let r2 = r2.max(MIN_DISTANCE * MIN_DISTANCE);
        let inv2 = 1.0 / r2;
        let s6 = self.sigma6_intra * inv2 * inv2 * inv2;
        let s12 = s6 * s6;
        // LJ: −dV/dr · 1/r = 4ε(12 s¹² − 6 s⁶)/r²
        let mut force_over_r = self.four_eps_intra * (12.0 * s12 - 6.0 * s6) * inv2;
        let mut energy = self.four_eps_intra * (s12 - s6);
        if r2 > self.cell_diameter * self.cell_diameter {
            let r = r2.sqrt();
            let stretch = r - self.cell_diameter;
            energy += 0.5 * self.spring * stretch * stretch;
            force_over_r -= self.spring * stretch / r;
        }
        PairTerm {
            energy,
            force_over_r,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forces_are_minus_energy_slopes() {
        let pot = Potentials::new(&ModelParameters::default());
        for &r in &[0.3, 0.8, 1.11, 1.4] {
            let d = 1e-6;
            let fd = -(pot.inter((r + d) * (r + d)).energy - pot.inter((r - d) * (r - d)).energy)
                / (2.0 * d);
            assert!((fd - pot.inter(r * r).force_over_r * r).abs() < 1e-6 * (1.0 + fd.abs()));
        }
        for &r in &[0.9, 1.12, 1.8, 2.05, 2.6, 4.0] {
            let d = 1e-6;
            let fd = -(pot.intra((r + d) * (r + d)).energy - pot.intra((r - d) * (r - d)).energy)
                / (2.0 * d);
            assert!(
                (fd - pot.intra(r * r).force_over_r * r).abs() < 1e-6 * (1.0 + fd.abs()),
                "r={r}"
            );
        }
    }

    #[test]
    fn intercellular_minimum_and_cut_values() {
        let pot = Potentials::new(&ModelParameters::default());
        let r_min = 2f64.powf(1.0 / 6.0) * 5.0 - 4.5;
        assert!(pot.inter(r_min * r_min).force_over_r.abs() < 1e-12);
        assert!((pot.inter(r_min * r_min).energy + 40.0).abs() < 1e-12);
        let at_cut = pot.inter(1.5 * 1.5).energy;
        assert!(
            (at_cut - 160.0 * ((5.0f64 / 6.0).powi(12) - (5.0f64 / 6.0).powi(6))).abs() < 1e-12
        );
    }
}
