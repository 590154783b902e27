//! Geometry of one volume- and length-conserving truncated cylinder (Eq. 2.33, Fig. 2.3).
//!
//! The transaxial cross section is a circle of radius R cut by the contact plane at half-angle θ;
//! it keeps the area R²(π − θ + sin θ cos θ). Holding it at π R0² gives Eq. 2.33,
//! ρ0c(θ) = (1 − θ/π + sin 2θ/(2π))^{-1/2} = P(θ)^{-1/2}.
//!
//! Its free perimeter is 2R(π − θ), so the free surface relative to 2π R0 L0 is
//! f_c(θ) = (1 − θ/π) ρ0c(θ) (Eq. 2.35 with z = 1).
//!
//! Closed forms (c = cos θ, s = sin θ), from P' = −2s²/π:
//! - d ln ρ0c/dθ = s²/(π P)
//! - g_c(θ) = (1/ρ0c) d(ρ0c cos θ)/dθ = −s(π − θ)/(π P)
//! - f_c'(θ) = −ρ0c c [(π − θ)c + s]/(π² P), which vanishes at θ = π/2 (the merged circle).

use std::f64::consts::PI;

/// P(θ) = 1 − θ/π + sin 2θ/(2π): the kept cross-section area in units of π R².
fn area_fraction(theta: f64) -> f64 {
    (PI - theta + theta.sin() * theta.cos()) / PI
}

/// ρ0c(θ) = R/R0, Eq. 2.33.
pub fn radius_ratio(theta: f64) -> f64 {
    area_fraction(theta).powf(-0.5)
}

/// f_c(θ) = (1 − θ/π) ρ0c(θ).
pub fn surface_ratio(theta: f64) -> f64 {
    (1.0 - theta / PI) * radius_ratio(theta)
}

/// f_c'(θ).
pub fn surface_ratio_slope(theta: f64) -> f64 {
    let (s, c) = theta.sin_cos();
    let p = area_fraction(theta);
    -p.powf(-0.5) * c * ((PI - theta) * c + s) / (PI * PI * p)
}

/// g_c(θ) = −sin θ (π − θ)/(π P).
pub fn strain_factor(theta: f64) -> f64 {
    -theta.sin() * (PI - theta) / (PI * area_fraction(theta))
}

/// g_c(θ)/θ, finite at θ = 0 (→ −1): lets the contraction ODE start exactly at θ = 0.
pub fn strain_factor_over_angle(theta: f64) -> f64 {
    let sinc = if theta.abs() < 1e-8 {
        1.0 - theta * theta / 6.0
    } else {
        theta.sin() / theta
    };
    -sinc * (PI - theta) / (PI * area_fraction(theta))
}

/// (f_c, f_c', g_c/θ) together, sharing one sin, cos and P: the right-hand side of the
/// contraction ODE needs all three at every stage.
pub fn balance_terms(theta: f64) -> (f64, f64, f64) {
    let (s, c) = theta.sin_cos();
    let p = (PI - theta + s * c) / PI;
    let rho = 1.0 / p.sqrt();
    let surface = (1.0 - theta / PI) * rho;
    let slope = -rho * c * ((PI - theta) * c + s) / (PI * PI * p);
    let sinc = if theta.abs() < 1e-8 {
        1.0 - theta * theta / 6.0
    } else {
        s / theta
    };
    (surface, slope, -sinc * (PI - theta) / (PI * p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn half_circle_radius_is_root_two() {
        assert!((radius_ratio(FRAC_PI_2) - 2f64.sqrt()).abs() < 1e-15);
        assert!(surface_ratio_slope(FRAC_PI_2).abs() < 1e-15);
    }

    #[test]
    fn closed_form_slopes_match_finite_differences() {
        for &theta in &[0.1, 0.7, 1.3, 1.9] {
            let d = 1e-6;
            let fd = (surface_ratio(theta + d) - surface_ratio(theta - d)) / (2.0 * d);
            assert!((fd - surface_ratio_slope(theta)).abs() < 1e-8);
            let rho_cos = |t: f64| radius_ratio(t) * t.cos();
            let g_fd = (rho_cos(theta + d) - rho_cos(theta - d)) / (2.0 * d) / radius_ratio(theta);
            assert!((g_fd - strain_factor(theta)).abs() < 1e-8);
            assert!((strain_factor_over_angle(theta) * theta - strain_factor(theta)).abs() < 1e-14);
            let (f, fp, g) = balance_terms(theta);
            assert!(
                (f - surface_ratio(theta)).abs() < 1e-14
                    && (fp - surface_ratio_slope(theta)).abs() < 1e-14
            );
            assert!((g - strain_factor_over_angle(theta)).abs() < 1e-14);
        }
    }

    /// The no-contraction limit −2g_c²/f_c' of Eq. 2.37 is (π−θ)² sin θ tan θ /((π−θ)cos θ + sin θ)
    /// × P^{-1/2} × 2: one power of sin θ less than the integrand of Eq. 2.40 as printed.
    #[test]
    fn conserving_integrand_closed_form() {
        for &theta in &[0.1, 0.8, 1.4] {
            let g = strain_factor(theta);
            let lhs = -2.0 * g * g / surface_ratio_slope(theta);
            let (s, c) = theta.sin_cos();
            let rhs = 2.0 * (PI - theta).powi(2) * s * theta.tan()
                / ((PI - theta) * c + s)
                / area_fraction(theta).sqrt();
            assert!((lhs - rhs).abs() < 1e-12 * rhs);
        }
    }
}
