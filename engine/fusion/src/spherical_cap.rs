//! Geometry of one volume-conserving spherical cap (thesis Fig. 2.3, Eqs 2.8, 2.10-2.16).
//!
//! A sphere of initial radius R0 truncated by the contact plane at polar angle θ (the contact
//! angle) keeps the volume (π R³/3)(1 + cos θ)²(2 − cos θ). Holding it at (4/3)π R0³ gives
//! Eq. 2.8, ρ0s(θ) = R/R0 = 2^{2/3}(1 + cos θ)^{-2/3}(2 − cos θ)^{-1/3}.
//!
//! The free surface of the cap is the sphere minus the removed cap, 2π R²(1 + cos θ), so relative
//! to S0 = 4π R0² it is
//!
//! f(θ) = ρ0s(θ)² (1 + cos θ)/2.
//!
//! This corrects Eq. 2.11 as printed (ρ0s to the first power): the area scales as R², and only
//! the square reproduces Eq. 2.27 (see `even_integrand_closed_form` in the tests).
//!
//! Closed forms used below (c = cos θ, s = sin θ), derived from ln ρ0s:
//! - d ln ρ0s/dθ = s(1 − c)/((1 + c)(2 − c))
//! - f'(θ) = −ρ0s² s c / (2(2 − c))
//! - g(θ) = (1/ρ0s) d(ρ0s cos θ)/dθ = −2 s/((1 + c)(2 − c))                  (Eq. 2.16)
//! - d(ρ0s sin θ)/dθ = ρ0s/(2 − c) > 0, so the neck radius r/R0 = ρ0s sin θ rises monotonically on
//!   [0, π) and fixes θ2 uniquely from θ1 through Eq. 2.7.
//!
//! 1 + cos θ is computed as 2cos²(θ/2) so that the small sphere's cap (θ2 → π) keeps its digits.

/// 1 + cos θ without cancellation near θ = π.
fn one_plus_cos(theta: f64) -> f64 {
    let c = (0.5 * theta).cos();
    2.0 * c * c
}

/// Everything the fusion integrand needs at one angle, from one sin/cos pair and one cube root.
#[derive(Debug, Clone, Copy)]
pub struct CapTerms {
    pub sin: f64,
    pub cos: f64,
    /// ρ0s(θ).
    pub rho: f64,
    one_plus_cos: f64,
}

impl CapTerms {
    #[inline]
    pub fn at(theta: f64) -> Self {
        let (sin, cos) = theta.sin_cos();
        let half = (0.5 * theta).cos();
        let one_plus_cos = 2.0 * half * half;
        let rho = (4.0 / (one_plus_cos * one_plus_cos * (2.0 - cos))).cbrt();
        CapTerms {
            sin,
            cos,
            rho,
            one_plus_cos,
        }
    }

    /// f'(θ).
    pub fn surface_slope(&self) -> f64 {
        -self.rho * self.rho * self.sin * self.cos / (2.0 * (2.0 - self.cos))
    }

    /// g(θ), Eq. 2.16.
    pub fn strain(&self) -> f64 {
        -2.0 * self.sin / (self.one_plus_cos * (2.0 - self.cos))
    }

    /// r/R0 = ρ0s sin θ.
    pub fn neck(&self) -> f64 {
        self.rho * self.sin
    }

    /// d(ρ0s sin θ)/dθ.
    pub fn neck_slope(&self) -> f64 {
        self.rho / (2.0 - self.cos)
    }
}

/// ρ0s(θ) = R/R0 of a volume-conserving cap, Eq. 2.8.
pub fn radius_ratio(theta: f64) -> f64 {
    let opc = one_plus_cos(theta);
    (4.0 / (opc * opc * (2.0 - theta.cos()))).cbrt()
}

/// Free surface relative to the initial sphere, f(θ) = ρ0s²(1 + cos θ)/2 (corrected Eq. 2.11).
pub fn surface_ratio(theta: f64) -> f64 {
    let rho = radius_ratio(theta);
    rho * rho * one_plus_cos(theta) / 2.0
}

/// f'(θ) = df/dθ = −ρ0s² sin θ cos θ / (2(2 − cos θ)).
pub fn surface_ratio_slope(theta: f64) -> f64 {
    let rho = radius_ratio(theta);
    let (s, c) = theta.sin_cos();
    -rho * rho * s * c / (2.0 * (2.0 - c))
}

/// g(θ) of Eq. 2.16, the strain rate per unit dθ/dt: g = −2 sin θ/((1 + cos θ)(2 − cos θ)).
pub fn strain_factor(theta: f64) -> f64 {
    -2.0 * theta.sin() / (one_plus_cos(theta) * (2.0 - theta.cos()))
}

/// Neck radius in units of the initial radius, r/R0 = ρ0s(θ) sin θ (Eq. 2.7).
pub fn neck_ratio(theta: f64) -> f64 {
    radius_ratio(theta) * theta.sin()
}

/// d(ρ0s sin θ)/dθ = ρ0s/(2 − cos θ).
pub fn neck_ratio_slope(theta: f64) -> f64 {
    radius_ratio(theta) / (2.0 - theta.cos())
}

/// The contact angle θ ∈ [0, π) whose cap has neck radius `neck` (in units of R0): the inverse of
/// `neck_ratio`, by safeguarded Newton iteration on a strictly increasing function.
pub fn angle_for_neck(neck: f64) -> f64 {
    angle_for_neck_from(neck, None)
}

/// `angle_for_neck` started from `guess` (a nearby solution), when one is known.
pub fn angle_for_neck_from(neck: f64, guess: Option<f64>) -> f64 {
    if neck <= 0.0 {
        return 0.0;
    }
    // Bracket: neck_ratio(0) = 0 and neck_ratio → ∞ as θ → π.
    let (mut lo, mut hi) = (0.0_f64, std::f64::consts::PI);
    // Start: r ≈ θ for small caps, and r ≈ (16/3)^{1/3} (π − θ)^{-1/3} near θ = π.
    let mut theta = if let Some(g) = guess.filter(|g| *g > 0.0 && *g < std::f64::consts::PI) {
        g
    } else if neck < 1.2 {
        neck.min(1.5)
    } else {
        std::f64::consts::PI - (1.7472 / neck).powi(3).min(1.0)
    };
    for _ in 0..100 {
        let terms = CapTerms::at(theta);
        let value = terms.neck() - neck;
        if value == 0.0 {
            return theta;
        }
        if value > 0.0 {
            hi = theta;
        } else {
            lo = theta;
        }
        let step = value / terms.neck_slope();
        if step.abs() <= 1e-15 * theta {
            return theta - step;
        }
        let mut next = theta - step;
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if hi - lo <= 1e-15 * hi {
            return next;
        }
        theta = next;
    }
    theta
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn hemisphere_radius_is_cube_root_of_two() {
        assert!((radius_ratio(FRAC_PI_2) - 2f64.cbrt()).abs() < 1e-15);
        assert!((radius_ratio(0.0) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn closed_form_slopes_match_finite_differences() {
        for &theta in &[0.1, 0.7, 1.3, 2.0, 2.9] {
            let d = 1e-6;
            let fd = |f: fn(f64) -> f64| (f(theta + d) - f(theta - d)) / (2.0 * d);
            assert!((fd(surface_ratio) - surface_ratio_slope(theta)).abs() < 1e-8);
            assert!((fd(neck_ratio) - neck_ratio_slope(theta)).abs() < 1e-8);
            let rho_cos = |t: f64| radius_ratio(t) * t.cos();
            let g_fd = (rho_cos(theta + d) - rho_cos(theta - d)) / (2.0 * d) / radius_ratio(theta);
            assert!((g_fd - strain_factor(theta)).abs() < 1e-8);
        }
    }

    #[test]
    fn neck_inverse_round_trips() {
        for &theta in &[1e-6, 0.3, 1.5, 2.5, 3.1] {
            let back = angle_for_neck(neck_ratio(theta));
            assert!(
                (back - theta).abs() < 1e-12 * (1.0 + theta),
                "{theta} -> {back}"
            );
        }
    }

    /// Eq. 2.27: −g²/f' = 2 ρ0s tan θ, which holds only with f = ρ0s²(1 + cos θ)/2.
    #[test]
    fn even_integrand_closed_form() {
        for &theta in &[0.05, 0.5, 1.0, 1.5] {
            let g = strain_factor(theta);
            let lhs = -g * g / surface_ratio_slope(theta);
            let rhs = 2.0 * radius_ratio(theta) * theta.tan();
            assert!((lhs - rhs).abs() < 1e-12 * rhs, "{lhs} vs {rhs}");
        }
    }
}
