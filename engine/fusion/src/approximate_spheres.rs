//! The analytical approximation of even-sphere fusion, Eq. 2.28: sin²θ ≈ 1 − e^{−t/τ_s}.
//!
//! ## Derivation (from Eq. 2.27)
//! For b = 1 the law is 2∫0^θ ρ0s(φ) tan φ dφ = t/τ_s (Eq. 2.27). Setting ρ0s(φ) ≈ 1, the
//! integral is −2 ln cos θ = −ln(1 − sin²θ), so sin²θ = 1 − e^{−t/τ_s} (Eq. 2.28). Since
//! ρ0s(φ) = 1 + O(φ⁴) grows to 2^{1/3} at π/2, the exact law is the slower one: at equal τ its
//! angle lags, and a fit of Eq. 2.28 to the same data gives the larger τ.
//!
//! ## Volume loss
//! The substitution that gives Eq. 2.22 (R0 → a(t)R0, S0 → a²(t)S0 in Eq. 2.14) changes only the
//! clock: t/τ_s becomes s(t)/τ_s with s(t) = ∫0^t dt'/a(t') (Eq. 2.23), so
//! sin²θ ≈ 1 − e^{−s(t)/τ_s}. Without a volume law s(t) = t and this is Eq. 2.28 itself.
//!
//! ## Radii
//! The approximation is one of the dynamics only: the caps keep their volume, so the radii are
//! those of the geometry at the approximate angle, R/R0 = a(t) ρ0s(θ) (Eqs 2.9, 2.20).

use crate::relaxation::Relaxation;
use crate::spheres::{SpherePair, SpherePairState};
use crate::spherical_cap as cap;

/// Two even spheres fusing by Eq. 2.28, with an optional volume law a(t) (Eq. 2.19).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproximateEvenSpheres {
    volume: Relaxation,
}

impl ApproximateEvenSpheres {
    /// `volume` = a(t) (Relaxation::NONE conserves volume: Eq. 2.28 as printed).
    pub fn new(volume: Relaxation) -> Self {
        ApproximateEvenSpheres { volume }
    }

    pub fn volume_law(&self) -> Relaxation {
        self.volume
    }

    /// sin²θ at Δt = t − t0: 1 − e^{−s(Δt)/τ} (Eq. 2.28 with the clock of Eq. 2.23); 0 for
    /// Δt ≤ 0 (the aggregates touch at a point).
    pub fn sin2_contact_angle(&self, dt: f64, tau: f64) -> f64 {
        SpherePair::approximate_sin2(self.volume.inverse_clock(dt), tau)
    }

    /// θ at Δt, in [0, π/2].
    pub fn contact_angle(&self, dt: f64, tau: f64) -> f64 {
        self.sin2_contact_angle(dt, tau)
            .clamp(0.0, 1.0)
            .sqrt()
            .asin()
    }

    /// The state at Δt: θ of Eq. 2.28 and the radii of the caps at that angle.
    pub fn state(&self, dt: f64, tau: f64) -> SpherePairState {
        let theta = self.contact_angle(dt, tau);
        let radius_ratio = self.volume.value(dt) * cap::radius_ratio(theta);
        SpherePairState {
            theta1: theta,
            theta2: theta,
            radius1_ratio: radius_ratio,
            radius2_ratio: radius_ratio,
            neck_ratio: radius_ratio * theta.sin(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::separable::DEFAULT_CELLS;
    use std::f64::consts::FRAC_PI_2;

    /// Eq. 2.28 in closed form: sin²θ = 1/2 at t = τ ln 2, 1 − 1/e at t = τ, and the
    /// derivative 2 tan θ dθ = dt/τ of Eq. 2.27 with ρ0s = 1.
    #[test]
    fn the_law_is_its_closed_form() {
        let law = ApproximateEvenSpheres::new(Relaxation::NONE);
        let tau = 640.0;
        assert!((law.sin2_contact_angle(tau * 2f64.ln(), tau) - 0.5).abs() < 1e-15);
        for k in 1..=40 {
            let t = 0.1 * tau * k as f64;
            let closed_form = 1.0 - (-t / tau).exp();
            let sin2 = law.sin2_contact_angle(t, tau);
            assert!((sin2 - closed_form).abs() < 1e-15, "t = {t}");
            assert!((law.contact_angle(t, tau).sin().powi(2) - closed_form).abs() < 1e-14);
            let h = 1e-4 * tau;
            let slope = (law.contact_angle(t + h, tau) - law.contact_angle(t - h, tau)) / (2.0 * h);
            let theta = law.contact_angle(t, tau);
            let rate = 2.0 * theta.tan() * slope * tau;
            assert!((rate - 1.0).abs() < 1e-6, "t = {t}: 2 tan θ θ' τ = {rate}");
        }
    }

    /// Before contact θ = 0; as t → ∞, θ → π/2 and the pair is one sphere of twice the volume;
    /// as t → 0 the exact law (Eq. 2.27) agrees to O(t²) relative, and lags behind after.
    #[test]
    fn limits() {
        let law = ApproximateEvenSpheres::new(Relaxation::NONE);
        for dt in [-1e300, -1.0, 0.0] {
            let s = law.state(dt, 1.0);
            assert_eq!((s.theta1, s.neck_ratio, s.radius1_ratio), (0.0, 0.0, 1.0));
        }
        let late = law.state(60.0, 1.0);
        assert!((late.theta1 - FRAC_PI_2).abs() < 1e-9);
        assert!((late.radius1_ratio - 2f64.cbrt()).abs() < 1e-9);
        let exact = SpherePair::new(1.0, Relaxation::NONE, DEFAULT_CELLS).unwrap();
        for t in [1e-4, 1e-3, 1e-2] {
            let (a, e) = (law.contact_angle(t, 1.0), exact.contact_angles(t, 1.0).0);
            assert!(((a - e) / e).abs() < t * t, "t = {t}: {a} against {e}");
        }
        for t in [0.3, 1.0, 3.0] {
            assert!(
                law.contact_angle(t, 1.0) > exact.contact_angles(t, 1.0).0,
                "t = {t}"
            );
        }
    }

    /// With volume loss the clock is Eq. 2.23 as printed,
    /// s(t) = (λa a0)^{-1} ln[1 + a0(e^{λa t} − 1)], and the radii shrink by a(t).
    #[test]
    fn volume_loss_runs_the_clock_of_eq_2_23() {
        let (a0, rate) = (0.73, 1.0 / 50.0);
        let volume = Relaxation::volume(a0, rate).unwrap();
        let law = ApproximateEvenSpheres::new(volume);
        let tau = 48.0;
        for t in [1.0, 10.0, 48.0, 150.0] {
            let clock = (1.0 + a0 * ((rate * t).exp() - 1.0)).ln() / (rate * a0);
            let closed_form = 1.0 - (-clock / tau).exp();
            assert!((law.sin2_contact_angle(t, tau) - closed_form).abs() < 1e-12);
            let s = law.state(t, tau);
            let conserved = ApproximateEvenSpheres::new(Relaxation::NONE).state(clock, tau);
            assert!((s.theta1 - conserved.theta1).abs() < 1e-12);
            assert!((s.radius1_ratio - volume.value(t) * conserved.radius1_ratio).abs() < 1e-12);
        }
    }
}
