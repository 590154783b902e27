//! Calibration of the CPD time unit in experimental hours (sections 2.4.2, 2.4.4, 2.5.4).

use crate::effective_time::{Protocol, effective_fusion_time, volume_loss_rule};
use crate::error::{FusionError, Result};
use crate::model::{Accuracy, FusionModel};
use crate::relaxation::Relaxation;
use serde::Serialize;

/// Eq. 2.29: T = τ*_E/τ_S, experimental time per CPD time unit (τ*_E the effective fusion time
/// of the experiment, τ_S the simulation's fusion time in CPD units).
pub fn time_unit(tau_experiment_effective: f64, tau_simulation: f64) -> f64 {
    tau_experiment_effective / tau_simulation
}

/// Eq. 2.31: T2,τ ≈ T1 τ_E2 τ_S1/(τ_E1 τ_S2).
pub fn time_unit_by_fusion_times(
    t1: f64,
    tau_e1: f64,
    tau_e2: f64,
    tau_s1: f64,
    tau_s2: f64,
) -> f64 {
    t1 * tau_e2 * tau_s1 / (tau_e1 * tau_s2)
}

/// Eq. 2.32: T2,R ≈ T1 R10,E2 R0,S1/(R0,E1 R10,S2), assuming η/γ is the same in both experiments.
pub fn time_unit_by_radii(t1: f64, r0_e1: f64, r10_e2: f64, r0_s1: f64, r10_s2: f64) -> f64 {
    t1 * r10_e2 * r0_s1 / (r0_e1 * r10_s2)
}

/// The characteristic fusion time τ whose effective time under the protocol equals `tau_star`
/// (the inverse of τ ↦ τ*(τ) for a given volume law a(t); λa in inverse time units).
pub fn fusion_time_from_effective(
    tau_star: f64,
    volume: Relaxation,
    protocol: Protocol,
    accuracy: Accuracy,
) -> Result<f64> {
    let model = FusionModel::spheres(1.0, volume, accuracy)?;
    let mismatch = |tau: f64| -> Result<f64> {
        Ok(effective_fusion_time(&model, tau, protocol, accuracy)?.tau_star - tau_star)
    };
    // Secant iteration from the rule τ = τ*/((1 + a0)/2); τ*(τ) is smooth and increasing.
    let mut x0 = tau_star / volume_loss_rule(volume.final_value);
    let mut x1 = x0 * 1.01;
    let (mut f0, mut f1) = (mismatch(x0)?, mismatch(x1)?);
    for _ in 0..50 {
        if (f1 - f0).abs() < 1e-300 {
            break;
        }
        let x2 = x1 - f1 * (x1 - x0) / (f1 - f0);
        if !(x2.is_finite() && x2 > 0.0) {
            break;
        }
        (x0, f0) = (x1, f1);
        x1 = x2;
        f1 = mismatch(x1)?;
        if f1.abs() < 1e-12 * tau_star {
            return Ok(x1);
        }
    }
    Err(FusionError::Numerical(
        "inverse of the effective fusion time did not converge".into(),
    ))
}

/// How step 3 of section 2.5.4 turns τ*_E1 into τ_E1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EffectiveTimeMethod {
    /// Invert the effective-time protocol (the default everywhere).
    #[default]
    Protocol,
    /// The thesis's rule τ = τ*/((1 + a0)/2).
    Rule,
}

/// Inputs of the six-step cylinder calibration of section 2.5.4 (times in hours, radii in µm).
#[derive(Debug, Clone, Copy)]
pub struct CylinderCalibrationInput {
    /// Step 1: T1 in h per CPD unit (from the direct S1 → E1 fit).
    pub t1_h: f64,
    /// τ_S1 (CPD units).
    pub tau_s1: f64,
    /// Volume law of the sphere experiment E1 (rate in 1/h).
    pub volume_e1: Relaxation,
    pub r0_e1_um: f64,
    pub r0_e2_um: f64,
    /// Volume and length laws of the cylinder experiment E2 (rates in 1/h).
    pub volume_e2: Relaxation,
    pub length_e2: Relaxation,
    /// τ_S2 of the cylinder simulation (CPD units).
    pub tau_s2: f64,
    pub method: EffectiveTimeMethod,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CylinderCalibration {
    pub t1_h: f64,
    /// Step 2: τ*_E1 = τ_S1 T1.
    pub tau_e1_star_h: f64,
    /// Step 3: τ_E1 from τ*_E1.
    pub tau_e1_h: f64,
    /// Step 4: τ_E2 = τ_E1 R0,E2/R0,E1.
    pub tau_e2_h: f64,
    /// Step 5: τ*_E2 by the protocol on the contracting-cylinder law.
    pub tau_e2_star_h: f64,
    /// Step 6: T2 = τ*_E2/τ_S2.
    pub t2_h: f64,
}

pub fn cylinder_calibration(
    input: &CylinderCalibrationInput,
    protocol: Protocol,
    accuracy: Accuracy,
) -> Result<CylinderCalibration> {
    let tau_e1_star_h = input.tau_s1 * input.t1_h;
    let tau_e1_h = match input.method {
        EffectiveTimeMethod::Rule => tau_e1_star_h / volume_loss_rule(input.volume_e1.final_value),
        EffectiveTimeMethod::Protocol => {
            fusion_time_from_effective(tau_e1_star_h, input.volume_e1, protocol, accuracy)?
        }
    };
    let tau_e2_h = tau_e1_h * input.r0_e2_um / input.r0_e1_um;
    let model = FusionModel::cylinders(input.volume_e2, input.length_e2, accuracy)?;
    let tau_e2_star_h = effective_fusion_time(&model, tau_e2_h, protocol, accuracy)?.tau_star;
    Ok(CylinderCalibration {
        t1_h: input.t1_h,
        tau_e1_star_h,
        tau_e1_h,
        tau_e2_h,
        tau_e2_star_h,
        t2_h: time_unit(tau_e2_star_h, input.tau_s2),
    })
}
