//! One type for every fusion law, so fits, effective times and the service treat them alike.

use crate::approximate_spheres::ApproximateEvenSpheres;
use crate::cylinders::{ConservingCylinders, ContractingCylinders};
use crate::error::Result;
use crate::relaxation::Relaxation;
use crate::spheres::{SpherePair, SpherePairState, check_tau};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Geometry {
    Spheres,
    Cylinders,
}

/// The shape at one instant. For cylinders θ2 = θ1 and R2 = R1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModelState {
    /// Δt = t − t0.
    pub dt: f64,
    pub theta1: f64,
    pub theta2: f64,
    pub radius1_ratio: f64,
    pub radius2_ratio: f64,
    /// r/R10.
    pub neck_ratio: f64,
    /// L/L0 (1 for spheres).
    pub length_ratio: f64,
    /// V/V0 = a³.
    pub volume_ratio: f64,
}

impl ModelState {
    /// The reported curve of the larger aggregate: sin²θ1 (spheres, Eq. 2.24) or sin θ (cylinders,
    /// Eq. 2.41).
    pub fn reported(&self, geometry: Geometry) -> f64 {
        reported_curve(geometry, self.theta1)
    }
}

pub fn reported_curve(geometry: Geometry, theta: f64) -> f64 {
    match geometry {
        Geometry::Spheres => theta.sin().powi(2),
        Geometry::Cylinders => theta.sin(),
    }
}

/// θ(Δt) of one law at one τ: a view of a tabulated law, or a solved contraction ODE. Shifting
/// t0 reuses it; only a new τ needs a new curve.
#[derive(Debug, Clone)]
pub enum AngleCurve<'a> {
    Spheres(&'a SpherePair, f64),
    ApproximateSpheres(&'a ApproximateEvenSpheres, f64),
    Cylinders(&'a ConservingCylinders, f64),
    Contracting(crate::cylinders::ContractingSolution),
}

impl AngleCurve<'_> {
    pub fn tau(&self) -> f64 {
        match self {
            AngleCurve::Spheres(_, tau)
            | AngleCurve::ApproximateSpheres(_, tau)
            | AngleCurve::Cylinders(_, tau) => *tau,
            AngleCurve::Contracting(solution) => solution.tau(),
        }
    }

    /// Whether Δt up to `dt_end` is covered.
    pub fn covers(&self, dt_end: f64) -> bool {
        match self {
            AngleCurve::Contracting(solution) => solution.end() >= dt_end,
            _ => true,
        }
    }

    /// (θ1, θ2) at Δt.
    pub fn contact_angles(&self, dt: f64) -> (f64, f64) {
        match self {
            AngleCurve::Spheres(pair, tau) => pair.contact_angles(dt, *tau),
            AngleCurve::ApproximateSpheres(law, tau) => {
                let a = law.contact_angle(dt, *tau);
                (a, a)
            }
            AngleCurve::Cylinders(law, tau) => {
                let a = law.contact_angle(dt, *tau);
                (a, a)
            }
            AngleCurve::Contracting(solution) => {
                let a = solution.contact_angle(dt);
                (a, a)
            }
        }
    }
}

#[derive(Debug, Clone)]
pub enum FusionModel {
    Spheres(SpherePair),
    /// Even spheres by the approximation of Eq. 2.28.
    ApproximateSpheres(ApproximateEvenSpheres),
    ConservingCylinders(ConservingCylinders),
    ContractingCylinders(ContractingCylinders),
}

/// Numerical settings: table cells of the separable laws, ODE tolerance of contracting cylinders.
#[derive(Debug, Clone, Copy)]
pub struct Accuracy {
    pub table_cells: usize,
    pub ode_tolerance: f64,
}

impl Default for Accuracy {
    fn default() -> Self {
        Accuracy {
            table_cells: crate::separable::DEFAULT_CELLS,
            ode_tolerance: crate::cylinders::DEFAULT_TOLERANCE,
        }
    }
}

impl FusionModel {
    /// Spheres with radius ratio b and volume law a(t) (Relaxation::NONE conserves volume).
    pub fn spheres(b: f64, volume: Relaxation, accuracy: Accuracy) -> Result<Self> {
        Ok(FusionModel::Spheres(SpherePair::new(
            b,
            volume,
            accuracy.table_cells,
        )?))
    }

    /// Even spheres by Eq. 2.28, sin²θ ≈ 1 − e^{−t/τ}, with volume law a(t) (see
    /// `approximate_spheres`).
    pub fn approximate_even_spheres(volume: Relaxation) -> Self {
        FusionModel::ApproximateSpheres(ApproximateEvenSpheres::new(volume))
    }

    /// Even cylinders with volume law a(t) and length law z(t).
    pub fn cylinders(volume: Relaxation, length: Relaxation, accuracy: Accuracy) -> Result<Self> {
        if volume.is_constant() && length.is_constant() {
            Ok(FusionModel::ConservingCylinders(ConservingCylinders::new(
                accuracy.table_cells,
            )?))
        } else {
            Ok(FusionModel::ContractingCylinders(
                ContractingCylinders::new(volume, length, accuracy.ode_tolerance)?,
            ))
        }
    }

    pub fn geometry(&self) -> Geometry {
        match self {
            FusionModel::Spheres(_) | FusionModel::ApproximateSpheres(_) => Geometry::Spheres,
            _ => Geometry::Cylinders,
        }
    }

    /// The same law with another ODE tolerance (only contracting cylinders integrate an ODE).
    pub fn with_ode_tolerance(&self, tolerance: f64) -> Result<FusionModel> {
        Ok(match self {
            FusionModel::ContractingCylinders(law) => FusionModel::ContractingCylinders(
                ContractingCylinders::new(law.volume_law(), law.length_law(), tolerance)?,
            ),
            other => other.clone(),
        })
    }

    /// The same geometry (same b, same law) with volume and length conserved: the law behind τ*
    /// and τ_c*.
    pub fn conserving(&self, accuracy: Accuracy) -> Result<FusionModel> {
        match self {
            FusionModel::Spheres(pair) => {
                FusionModel::spheres(pair.radius_ratio_b(), Relaxation::NONE, accuracy)
            }
            FusionModel::ApproximateSpheres(_) => {
                Ok(FusionModel::approximate_even_spheres(Relaxation::NONE))
            }
            _ => FusionModel::cylinders(Relaxation::NONE, Relaxation::NONE, accuracy),
        }
    }

    /// States at times `t` for fusion time τ and onset t0.
    pub fn states(&self, t: &[f64], tau: f64, t0: f64) -> Result<Vec<ModelState>> {
        check_tau(tau)?;
        check_onset(t0)?;
        let dts = t.iter().map(|&t| t - t0);
        match self {
            FusionModel::Spheres(pair) => {
                let volume = pair.volume_law();
                Ok(dts
                    .map(|dt| sphere_state(dt, pair.state(dt, tau), volume))
                    .collect())
            }
            FusionModel::ApproximateSpheres(law) => {
                let volume = law.volume_law();
                Ok(dts
                    .map(|dt| sphere_state(dt, law.state(dt, tau), volume))
                    .collect())
            }
            FusionModel::ConservingCylinders(law) => Ok(dts
                .map(|dt| cylinder_state(dt, law.state(dt, tau), 1.0))
                .collect()),
            FusionModel::ContractingCylinders(law) => {
                let dt_end = t.iter().map(|&t| t - t0).fold(0.0, f64::max);
                let solution = law.solve(tau, dt_end)?;
                let volume = law.volume_law();
                Ok(dts
                    .map(|dt| cylinder_state(dt, solution.state(dt), volume.value(dt).powi(3)))
                    .collect())
            }
        }
    }

    /// (θ1, θ2) at times `t` without the radii: the fast path of the fits.
    pub fn contact_angles(&self, t: &[f64], tau: f64, t0: f64) -> Result<Vec<(f64, f64)>> {
        check_onset(t0)?;
        let dt_end = t.iter().map(|&t| t - t0).fold(0.0, f64::max);
        let curve = self.angle_curve(tau, dt_end)?;
        Ok(t.iter().map(|&t| curve.contact_angles(t - t0)).collect())
    }

    /// θ(Δt) at fusion time τ for 0 ≤ Δt ≤ `dt_end` (tabulated laws cover every Δt).
    pub fn angle_curve(&self, tau: f64, dt_end: f64) -> Result<AngleCurve<'_>> {
        check_tau(tau)?;
        Ok(match self {
            FusionModel::Spheres(pair) => AngleCurve::Spheres(pair, tau),
            FusionModel::ApproximateSpheres(law) => AngleCurve::ApproximateSpheres(law, tau),
            FusionModel::ConservingCylinders(law) => AngleCurve::Cylinders(law, tau),
            FusionModel::ContractingCylinders(law) => {
                AngleCurve::Contracting(law.solve(tau, dt_end)?)
            }
        })
    }

    /// The reported curve (sin²θ1 or sin θ) at times `t`.
    pub fn reported(&self, t: &[f64], tau: f64, t0: f64) -> Result<Vec<f64>> {
        let g = self.geometry();
        Ok(self
            .contact_angles(t, tau, t0)?
            .iter()
            .map(|a| reported_curve(g, a.0))
            .collect())
    }
}

fn check_onset(t0: f64) -> Result<f64> {
    if t0.is_finite() {
        Ok(t0)
    } else {
        Err(crate::FusionError::Parameter {
            name: "t0",
            value: t0,
            allowed: "finite",
        })
    }
}

fn sphere_state(dt: f64, s: SpherePairState, volume: Relaxation) -> ModelState {
    ModelState {
        dt,
        theta1: s.theta1,
        theta2: s.theta2,
        radius1_ratio: s.radius1_ratio,
        radius2_ratio: s.radius2_ratio,
        neck_ratio: s.neck_ratio,
        length_ratio: 1.0,
        volume_ratio: volume.value(dt).powi(3),
    }
}

fn cylinder_state(
    dt: f64,
    s: crate::cylinders::CylinderPairState,
    volume_ratio: f64,
) -> ModelState {
    ModelState {
        dt,
        theta1: s.theta,
        theta2: s.theta,
        radius1_ratio: s.radius_ratio,
        radius2_ratio: s.radius_ratio,
        neck_ratio: s.neck_ratio,
        length_ratio: s.length_ratio,
        volume_ratio,
    }
}
