//! The real-space Ewald force of the profile's pair sum from a table instead of `erfc` and `exp`
//! per pair (half the cost of a profile when both were called, BENCHMARKS.md).
//!
//! A pair's real-space Coulomb force is F_i = C q_i q_j h(r) / r³ · d with
//!
//! ```text
//! h(r) = erfc(α r) + (2α/√π) r e^{−α² r²},   h'(r) = −(4α³/√π) r² e^{−α² r²},
//! ```
//!
//! bounded and smooth from r = 0 (h(0) = 1) to the cutoff. h is tabulated on a uniform grid of
//! spacing Δ and interpolated by cubic Hermite polynomials through its values and slopes, whose
//! error is at most Δ⁴/384 · max|h⁗| (Burden & Faires, Numerical Analysis, Thm 3.9). With u = αr,
//! h⁗ = −(4/√π) α⁴ d³/du³ (u² e^{−u²}), and |d³/du³ (u² e^{−u²})| ≤ 6.31, so |h⁗| ≤ 14.3 α⁴.
//! At Δ = 1 pm and the thesis's α ≈ 3.12 nm⁻¹ the bound is 3.5e-12 of h(0): the profile's slab
//! sums equal the engine's f64 virial, which calls `erfc`, far within the 1e-9 the tests ask
//! (`tests/pressure_profile.rs`). The table of a 1.2 nm cutoff is 1,201 intervals, 38 kB.

use crate::units::COULOMB_KJ_NM_PER_MOL_E2;

/// Grid spacing, nm.
const SPACING_NM: f64 = 1e-3;

/// h(r) for r in [0, r_max], as cubic polynomials in t = (r − r_k)/Δ per interval k.
pub struct EwaldForceTable {
    /// The largest r tabulated, nm.
    r_max_nm: f64,
    inverse_spacing_per_nm: f64,
    /// a0 + a1 t + a2 t² + a3 t³ per interval.
    coefficients: Vec<[f64; 4]>,
}

impl EwaldForceTable {
    /// The table of splitting parameter `alpha_per_nm` up to `r_max_nm` (the cutoff).
    pub fn new(alpha_per_nm: f64, r_max_nm: f64) -> Self {
        let c = 2.0 * alpha_per_nm / std::f64::consts::PI.sqrt();
        let value =
            |r: f64| libm::erfc(alpha_per_nm * r) + c * r * (-(alpha_per_nm * r).powi(2)).exp();
        let slope = |r: f64| {
            -2.0 * c * alpha_per_nm * alpha_per_nm * r * r * (-(alpha_per_nm * r).powi(2)).exp()
        };
        let intervals = (r_max_nm / SPACING_NM).ceil() as usize + 1;
        let coefficients = (0..intervals)
            .map(|k| {
                let (r0, r1) = (k as f64 * SPACING_NM, (k + 1) as f64 * SPACING_NM);
                let (h0, h1) = (value(r0), value(r1));
                let (s0, s1) = (SPACING_NM * slope(r0), SPACING_NM * slope(r1));
                [
                    h0,
                    s0,
                    3.0 * (h1 - h0) - 2.0 * s0 - s1,
                    2.0 * (h0 - h1) + s0 + s1,
                ]
            })
            .collect();
        Self {
            r_max_nm,
            inverse_spacing_per_nm: 1.0 / SPACING_NM,
            coefficients,
        }
    }

    /// h(r) for 0 ≤ r ≤ r_max.
    #[inline]
    pub fn h(&self, r_nm: f64) -> f64 {
        let x = r_nm * self.inverse_spacing_per_nm;
        let k = x as usize;
        let t = x - k as f64;
        let [a0, a1, a2, a3] = self.coefficients[k];
        ((a3 * t + a2) * t + a1) * t + a0
    }

    /// The largest r tabulated (the cutoff it was built for), nm.
    pub fn r_max_nm(&self) -> f64 {
        self.r_max_nm
    }

    /// 1/Δ and the polynomials, for vectorised lookups.
    pub fn raw(&self) -> (f64, &[[f64; 4]]) {
        (self.inverse_spacing_per_nm, &self.coefficients)
    }

    /// −(dE/dr)/r of a pair of charges q_i q_j (e²) at distance r with 1/r: the factor of d in
    /// its real-space force, kJ/(mol nm²).
    #[inline]
    pub fn force_over_r(&self, charge_product_e2: f64, r_nm: f64, inverse_r: f64) -> f64 {
        COULOMB_KJ_NM_PER_MOL_E2
            * charge_product_e2
            * self.h(r_nm)
            * inverse_r
            * inverse_r
            * inverse_r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Within the bound of the module documentation (3.7e-14 α⁴ at Δ = 1 pm) of erfc's h
    /// everywhere, for α of a coarse and of a fine PME.
    #[test]
    fn the_table_matches_erfc_and_exp() {
        for alpha in [2.5, 3.12, 4.0] {
            let table = EwaldForceTable::new(alpha, 1.2);
            let c = 2.0 * alpha / std::f64::consts::PI.sqrt();
            let mut worst: f64 = 0.0;
            for i in 0..=240_007 {
                let r = 1.2 * i as f64 / 240_007.0;
                let exact = libm::erfc(alpha * r) + c * r * (-(alpha * r).powi(2)).exp();
                worst = worst.max((table.h(r) - exact).abs());
            }
            let bound = SPACING_NM.powi(4) / 384.0 * 14.3 * alpha.powi(4);
            assert!(
                worst < bound,
                "α {alpha}: worst error {worst:e}, bound {bound:e}"
            );
        }
    }
}
