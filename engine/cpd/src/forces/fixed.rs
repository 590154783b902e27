//! 64-bit fixed-point sums of the intercellular pair terms.
//!
//! Each pair's force components and energy are rounded to integer multiples of 2^−k and summed as
//! integers. Integer addition is associative, so a particle's total does not depend on the order
//! in which its pairs are met: not on the list (rebuilt at other steps after a resume), the memory
//! slots, the half list's choice of which side computes a pair, or the threads whose partial sums
//! are added. This is how OpenMM makes its GPU forces deterministic (there with k = 32).
//!
//! k is chosen from the potential: the largest |F| and |U| of one pair at any r ≥ MIN_DISTANCE
//! (the kernels never evaluate closer) times 2^k stays below 2^51, which leaves 2^12 pair terms
//! per sum before an i64 could overflow. At Table 2.1 (|F| ≤ 1.1e3 at r = 0) k = 40: a pair term
//! is rounded by at most 2^−41 ≈ 4.5e-13. For parameters whose pair force has no such bound
//! (δ = 0 at r → 0), k stops at 10 and terms beyond the bound saturate; such a force moves a
//! particle by more than the blow-up limit in any step after start-up.

use crate::potential::{MIN_DISTANCE, Potentials};

/// The scale 2^k of the pair terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct FixedPoint {
    pub(super) scale: f64,
    pub(super) inverse_scale: f64,
}

/// The largest |term| × 2^k.
const TERM_BOUND: f64 = (1u64 << 51) as f64;
/// 1.5 · 2^52: adding it to |x| ≤ 2^51 rounds x to an integer (ties to even, the rounding of the
/// addition) held in the low mantissa bits, so the conversion is two vector instructions.
const ROUNDING_OFFSET: f64 = 6755399441055744.0;
const FINEST: i32 = 44;
const COARSEST: i32 = 10;

impl FixedPoint {
    pub(super) fn new(pot: &Potentials) -> Self {
        // |F| and |U| of Eq. 2.1a on a fine grid of r in [MIN_DISTANCE, r_c], plus 10 % for what
        // falls between the grid points.
        let samples = 4096;
        let largest = (0..=samples)
            .map(|k| {
                let r =
                    MIN_DISTANCE + (pot.cutoff_inter - MIN_DISTANCE) * k as f64 / samples as f64;
                let term = pot.inter(r * r);
                (term.force_over_r * r).abs().max(term.energy.abs())
            })
            .fold(0.0, f64::max)
            * 1.1;
        let k = if largest.is_finite() && largest > 0.0 {
            ((TERM_BOUND / largest).log2().floor() as i32).clamp(COARSEST, FINEST)
        } else {
            COARSEST
        };
        let scale = 2f64.powi(k);
        FixedPoint {
            scale,
            inverse_scale: 1.0 / scale,
        }
    }

    /// One term in units of 2^−k, rounded to nearest (ties to even), saturated at the bound (a
    /// NaN term gives the lower bound: the intracellular force of that particle is NaN as well,
    /// which the integrator reports as a blow-up).
    #[inline(always)]
    pub(super) fn of(&self, term: f64) -> i64 {
        let x = term * self.scale;
        let x = if x > -TERM_BOUND { x } else { -TERM_BOUND };
        let x = if x < TERM_BOUND { x } else { TERM_BOUND };
        ((x + ROUNDING_OFFSET).to_bits() as i64).wrapping_sub(ROUNDING_OFFSET.to_bits() as i64)
    }

    /// A sum back in double precision.
    #[inline(always)]
    pub(super) fn value(&self, sum: i64) -> f64 {
        sum as f64 * self.inverse_scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ModelParameters;

    #[test]
    fn table_2_1_gets_k_40_and_sums_in_any_order() {
        let fixed = FixedPoint::new(&Potentials::new(&ModelParameters::default()));
        assert_eq!(fixed.scale, 2f64.powi(40));
        let terms = [1e3, -3.7e-5, 2.5, -999.75, 1e-14, 0.1];
        let forward = terms.iter().map(|&t| fixed.of(t)).sum::<i64>();
        let backward = terms.iter().rev().map(|&t| fixed.of(t)).sum::<i64>();
        assert_eq!(forward, backward);
        let exact: f64 = terms.iter().sum();
        assert!((fixed.value(forward) - exact).abs() < 6.0 * 2f64.powi(-41));
        assert_eq!(fixed.of(f64::INFINITY), TERM_BOUND as i64);
        // Rounding to nearest, ties to even, both signs.
        let unit = 1.0 / fixed.scale;
        assert_eq!(fixed.of(2.5 * unit), 2);
        assert_eq!(fixed.of(3.5 * unit), 4);
        assert_eq!(fixed.of(-2.5 * unit), -2);
        assert_eq!(fixed.of(-2.6 * unit), -3);
    }

    #[test]
    fn an_unbounded_core_saturates_instead_of_wrapping() {
        let params = ModelParameters {
            delta: 0.0,
            ..Default::default()
        };
        let fixed = FixedPoint::new(&Potentials::new(&params));
        assert_eq!(fixed.scale, 2f64.powi(COARSEST));
        assert_eq!(fixed.of(1e300), TERM_BOUND as i64);
        assert_eq!(fixed.of(-1e300), -(TERM_BOUND as i64));
    }
}
