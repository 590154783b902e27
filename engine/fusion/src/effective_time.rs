//! Effective fusion times τ* (Eq. 2.26, spheres) and τ_c* (Eq. 2.45, cylinders).
//!
//! ## The protocol (used everywhere unless a request overrides it)
//! The target curve q (sin²θ1 for spheres, sin θ for cylinders) of the model with volume loss
//! and/or length contraction is sampled at `points` = 200 equally spaced times on (0, 3τ]
//! (t_k = 3τ k/200, k = 1..200) with t0 = 0; the volume-and-length-conserving curve of the same
//! geometry (same b) q0(t/τ*) is fitted to it by unweighted least squares in τ* alone, with the same
//! time origin. τ* depends on the window and on whether t0 is freed (by several per cent), so the
//! window is never tuned per number: the thesis values are compared under this protocol.

use crate::error::Result;
use crate::lsq;
use crate::model::{Accuracy, FusionModel};
use nalgebra::DVector;

#[derive(Debug, Clone, Copy)]
pub struct Protocol {
    pub points: usize,
    /// The window end in units of τ.
    pub window_over_tau: f64,
}

impl Default for Protocol {
    fn default() -> Self {
        Protocol {
            points: 200,
            window_over_tau: 3.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EffectiveTime {
    /// τ* (same time unit as τ).
    pub tau_star: f64,
    /// τ*/τ (c_a for spheres).
    pub ratio: f64,
    /// RMS of q0(t/τ*) − q over the window.
    pub rms_residual: f64,
}

/// τ* of `model` at characteristic time `tau`.
pub fn effective_fusion_time(
    model: &FusionModel,
    tau: f64,
    protocol: Protocol,
    accuracy: Accuracy,
) -> Result<EffectiveTime> {
    crate::spheres::check_tau(tau)?;
    let n = protocol.points.max(2);
    let times: Vec<f64> = (1..=n)
        .map(|k| protocol.window_over_tau * tau * k as f64 / n as f64)
        .collect();
    let target = DVector::from_vec(model.reported(&times, tau, 0.0)?);
    let conserving = model.conserving(accuracy)?;
    // Fit ln τ* so that τ* stays positive.
    let residual = |p: &DVector<f64>| -> Result<DVector<f64>> {
        let q0 = conserving.reported(&times, p[0].exp(), 0.0)?;
        Ok(DVector::from_vec(q0) - &target)
    };
    let fit = lsq::minimize(residual, &[tau.ln()], &[1e-6])?;
    let tau_star = fit.params[0].exp();
    Ok(EffectiveTime {
        tau_star,
        ratio: tau_star / tau,
        rms_residual: (fit.sum_of_squares / n as f64).sqrt(),
    })
}

/// The thesis's rule of thumb c_a ≈ (1 + a0)/2 (Eq. 2.26).
pub fn volume_loss_rule(a0: f64) -> f64 {
    (1.0 + a0) / 2.0
}
