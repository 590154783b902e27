//! Fusion laws that separate, I(θ) = ∫0^θ F(φ) dφ = s/τ (Eqs 2.17, 2.22, 2.27, 2.40), and their
//! fast, accurate inversion θ(s/τ).
//!
//! F = −N/D has a simple pole where the free surface is minimal, D(θmax) = 0, so I diverges
//! logarithmically as θ → θmax (t → ∞). We split off the pole exactly:
//!
//! I(θ) = K·L(θ) + J(θ),  L = −ln(1 − θ/θmax),  K = N(θmax)/D'(θmax),
//!
//! where J is the integral of the smooth remainder F − K/(θmax − θ). J is tabulated once per model
//! on `cells` equal cells of [0, θmax] (Gauss–Legendre per cell, degree 4: its error, O(h⁹) per cell, stays far below the Hermite interpolation's O(h⁴)) together with its
//! derivative, and interpolated by cubic Hermite polynomials (error ∝ cells⁻⁴: the knob the
//! benchmark turns). Inversion solves K L + J(θmax(1 − e^{−L})) = x for L ≥ 0 by safeguarded Newton;
//! the bracket [(x − Jmax)/K, (x − Jmin)/K] follows from the bounds of J, so every finite x ≥ 0
//! converges, however close θ is to θmax.

use crate::error::{FusionError, Result};
use gauss_quad::legendre::GaussLegendre;

/// The integrand of a separable law as N(θ)/(−D(θ)), with the angle of minimal surface.
pub trait SeparableIntegrand {
    /// Numerator N(θ) > 0 (dissipation).
    fn numerator(&self, theta: f64) -> f64;
    /// Denominator D(θ) < 0 on (0, θmax), D(θmax) = 0 (rate of change of the free surface).
    fn denominator(&self, theta: f64) -> f64;
    /// θmax.
    fn max_angle(&self) -> f64;

    /// F = −N/D; both vanish at the touching state, where F → 0 (F ∝ θ for spheres, θ² for
    /// cylinders).
    fn integrand(&self, theta: f64) -> f64 {
        if theta <= 0.0 {
            0.0
        } else {
            -self.numerator(theta) / self.denominator(theta)
        }
    }
}

/// Default table resolution: at 256 cells the θ error is below 1e-10 for every model (measured by
/// the convergence test and the benchmark).
pub const DEFAULT_CELLS: usize = 256;

#[derive(Debug, Clone)]
pub struct SeparableTable {
    theta_max: f64,
    pole_strength: f64,
    cell_width: f64,
    /// J at the nodes θ_j = j·θmax/cells, j = 0..=cells.
    remainder: Vec<f64>,
    /// dJ/dθ at the nodes.
    remainder_slope: Vec<f64>,
    remainder_min: f64,
    remainder_max: f64,
    /// I(θ_j) at the nodes j = 1..cells−1 (θ_cells = θmax has I = ∞), increasing.
    node_integral: Vec<f64>,
}

impl SeparableTable {
    pub fn build(integrand: &impl SeparableIntegrand, cells: usize) -> Result<Self> {
        if !(4..=1_000_000).contains(&cells) {
            return Err(FusionError::Parameter {
                name: "table_cells",
                value: cells as f64,
                allowed: "4 <= cells <= 1e6",
            });
        }
        let theta_max = integrand.max_angle();
        // D'(θmax) by a fourth-order central difference; D is analytic there.
        let d = 1e-4 * theta_max;
        let dd = |x: f64| integrand.denominator(x);
        let slope = (-dd(theta_max + 2.0 * d) + 8.0 * dd(theta_max + d) - 8.0 * dd(theta_max - d)
            + dd(theta_max - 2.0 * d))
            / (12.0 * d);
        let pole_strength = integrand.numerator(theta_max) / slope;
        if !(pole_strength.is_finite() && pole_strength > 0.0) {
            return Err(FusionError::Numerical(format!(
                "pole strength K = {pole_strength} at theta_max = {theta_max}"
            )));
        }
        let smooth = |theta: f64| integrand.integrand(theta) - pole_strength / (theta_max - theta);
        let cell_width = theta_max / cells as f64;
        let gauss = GaussLegendre::new(4.try_into().expect("nonzero degree"));
        let mut remainder = Vec::with_capacity(cells + 1);
        let mut remainder_slope = Vec::with_capacity(cells + 1);
        let mut total = 0.0;
        remainder.push(0.0);
        remainder_slope.push(smooth(0.0));
        for j in 0..cells {
            let (a, b) = (j as f64 * cell_width, (j + 1) as f64 * cell_width);
            total += gauss.integrate(a, b, smooth);
            remainder.push(total);
            remainder_slope.push(if j + 1 < cells {
                smooth(b)
            } else {
                // The limit at θmax by cubic extrapolation from inside (the pole cancels there).
                let h = 1e-3 * cell_width.min(0.01);
                4.0 * smooth(theta_max - h) - 6.0 * smooth(theta_max - 2.0 * h)
                    + 4.0 * smooth(theta_max - 3.0 * h)
                    - smooth(theta_max - 4.0 * h)
            });
        }
        if remainder
            .iter()
            .chain(&remainder_slope)
            .any(|v| !v.is_finite())
        {
            return Err(FusionError::Numerical(
                "non-finite fusion integral table".into(),
            ));
        }
        let remainder_min = remainder.iter().copied().fold(f64::INFINITY, f64::min);
        let remainder_max = remainder.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let node_integral = (1..cells)
            .map(|j| pole_strength * -(-(j as f64) / cells as f64).ln_1p() + remainder[j])
            .collect();
        Ok(SeparableTable {
            theta_max,
            pole_strength,
            cell_width,
            remainder,
            remainder_slope,
            remainder_min,
            remainder_max,
            node_integral,
        })
    }

    pub fn max_angle(&self) -> f64 {
        self.theta_max
    }

    /// J(θ) and dJ/dθ by cubic Hermite interpolation.
    fn remainder_at(&self, theta: f64) -> (f64, f64) {
        let cells = self.remainder.len() - 1;
        let u = (theta / self.cell_width).clamp(0.0, cells as f64);
        let j = (u as usize).min(cells - 1);
        let t = u - j as f64;
        let h = self.cell_width;
        let (y0, y1) = (self.remainder[j], self.remainder[j + 1]);
        let (m0, m1) = (self.remainder_slope[j] * h, self.remainder_slope[j + 1] * h);
        let t2 = t * t;
        let t3 = t2 * t;
        let value = (2.0 * t3 - 3.0 * t2 + 1.0) * y0
            + (t3 - 2.0 * t2 + t) * m0
            + (-2.0 * t3 + 3.0 * t2) * y1
            + (t3 - t2) * m1;
        let slope = ((6.0 * t2 - 6.0 * t) * y0
            + (3.0 * t2 - 4.0 * t + 1.0) * m0
            + (-6.0 * t2 + 6.0 * t) * y1
            + (3.0 * t2 - 2.0 * t) * m1)
            / h;
        (value, slope)
    }

    /// I(θ) for 0 ≤ θ < θmax.
    pub fn integral(&self, theta: f64) -> f64 {
        let l = -(-theta / self.theta_max).ln_1p();
        self.pole_strength * l + self.remainder_at(theta).0
    }

    /// dI/dθ = F(θ) from the table.
    pub fn integrand(&self, theta: f64) -> f64 {
        self.pole_strength / (self.theta_max - theta) + self.remainder_at(theta).1
    }

    /// θ with I(θ) = x, for x ≥ 0 (x ≤ 0 gives 0). Never returns NaN for finite x.
    ///
    /// The start comes from the tabulated I at the nodes (binary search, then interpolation in L,
    /// or the local power law I ∝ θ^k in the first cell), so Newton needs two or three steps.
    pub fn angle(&self, x: f64) -> f64 {
        if x.is_nan() || x <= 0.0 {
            return 0.0;
        }
        let k = self.pole_strength;
        let mut lo = ((x - self.remainder_max) / k).max(0.0);
        let mut hi = ((x - self.remainder_min) / k).max(lo);
        if !hi.is_finite() {
            return self.theta_max;
        }
        let theta_of = |l: f64| -self.theta_max * (-l).exp_m1();
        let mut l = self.initial_pole_coordinate(x).clamp(lo, hi);
        for _ in 0..100 {
            let theta = theta_of(l);
            let (j, dj) = self.remainder_at(theta);
            let residual = k * l + j - x;
            // Near θ = 0 the pole term K·L and J nearly cancel; below their rounding floor the
            // residual is noise and θ is as good as it gets.
            if residual.abs() <= 4.0 * f64::EPSILON * (k * l + j.abs() + x) {
                return theta;
            }
            if residual > 0.0 {
                hi = l;
            } else {
                lo = l;
            }
            // dI/dL = K + J'(θ)(θmax − θ)
            let step = residual / (k + dj * (self.theta_max - theta));
            // Quadratic convergence: after a step below 1e-9 L the next error is below 1e-17 L.
            if step.abs() <= 1e-9 * l {
                return theta_of(l - step);
            }
            let mut next = l - step;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if hi - lo <= 1e-15 * hi {
                return theta_of(next);
            }
            l = next;
        }
        theta_of(l)
    }

    /// A starting L for `angle` from the node values I_j = K L_j + J_j.
    fn initial_pole_coordinate(&self, x: f64) -> f64 {
        let cells = self.node_integral.len();
        let j = self.node_integral.partition_point(|&v| v < x);
        let node_l = |j: usize| -(-(j as f64) / cells as f64).ln_1p();
        if j == 0 {
            // First cell: I ≈ I_1 (θ/θ_1)^k with the local exponent k from I_1, I_2.
            let (i1, i2) = (self.node_integral[0], self.node_integral[1]);
            let exponent = (i2 / i1).ln() / 2f64.ln();
            let theta = self.cell_width * (x / i1).powf(1.0 / exponent);
            -(-theta / self.theta_max).ln_1p()
        } else if j >= cells {
            // Beyond the last finite node: the pole dominates.
            (x - self.remainder[cells]) / self.pole_strength
        } else {
            let (i0, i1) = (self.node_integral[j - 1], self.node_integral[j]);
            let (l0, l1) = (node_l(j), node_l(j + 1));
            l0 + (x - i0) / (i1 - i0) * (l1 - l0)
        }
    }
}
