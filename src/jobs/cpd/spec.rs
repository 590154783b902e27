//! Specs of the CPD job kinds: Table 2.1 overrides, integration settings, scenes.

use crate::jobs::kind::{FieldError, Limits};
use crate::jobs::spec::{check, check_count};
use cpd::forces::Precision;
use cpd::integrator::IntegratorSettings;
use cpd::params::{Dynamics, ModelParameters};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Table 2.1 and the time step; every field defaults to the thesis value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct ParametersSpec {
    /// ε_inter (40).
    pub epsilon_inter: f64,
    /// σ_inter (5).
    pub sigma_inter: f64,
    /// δ (4.5).
    pub delta: f64,
    /// r_c (1.5).
    pub cutoff_inter: f64,
    /// ε_intra (1.48).
    pub epsilon_intra: f64,
    /// σ_intra (1).
    pub sigma_intra: f64,
    /// k (10).
    pub spring: f64,
    /// ξ (2).
    pub cell_diameter: f64,
    /// D (1).
    pub diffusion: f64,
    /// μ (1).
    pub friction: f64,
    /// Δt (1e-4).
    pub time_step: f64,
    /// Verlet skin (0.8).
    pub skin: f64,
    /// Pair-kernel arithmetic: "double" (default) or "single" (faster; its error is in
    /// BENCHMARKS.md).
    pub precision: PrecisionSpec,
    /// k_BT in units of E_T = μD (1: the thesis's noise; overdamped motion then diffuses with
    /// kt·D).
    pub kt: f64,
    /// The equation of motion: "overdamped" (Eq. 2.2, default) or "langevin" (inertial,
    /// m r̈ = F − (m/τ_d) ṙ + noise, by BAOAB).
    pub dynamics: DynamicsSpec,
    /// m, the CP mass (langevin only; 1, in μT).
    pub mass: Option<f64>,
    /// τ_d = m/γ, the velocity relaxation time (langevin only; 1 T; LAMMPS `fix langevin`'s
    /// damp). The overdamped limit is m, τ_d → 0 at m/τ_d = μ.
    pub damping_time: Option<f64>,
}

/// The equation of motion of a CPD run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum DynamicsSpec {
    #[default]
    Overdamped,
    Langevin,
}

/// The mass and damping time of `dynamics: "langevin"` when the spec gives none (issue 20's
/// m = 1, damping 1: γ = μ of Table 2.1).
const DEFAULT_MASS: f64 = 1.0;
const DEFAULT_DAMPING_TIME: f64 = 1.0;

/// Arithmetic of the CPD pair kernels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum PrecisionSpec {
    #[default]
    Double,
    Single,
}

impl From<PrecisionSpec> for Precision {
    fn from(p: PrecisionSpec) -> Precision {
        match p {
            PrecisionSpec::Double => Precision::Double,
            PrecisionSpec::Single => Precision::Single,
        }
    }
}

impl Default for ParametersSpec {
    fn default() -> Self {
        let p = ModelParameters::default();
        ParametersSpec {
            epsilon_inter: p.epsilon_inter,
            sigma_inter: p.sigma_inter,
            delta: p.delta,
            cutoff_inter: p.cutoff_inter,
            epsilon_intra: p.epsilon_intra,
            sigma_intra: p.sigma_intra,
            spring: p.spring,
            cell_diameter: p.cell_diameter,
            diffusion: p.diffusion,
            friction: p.friction,
            time_step: p.time_step,
            skin: IntegratorSettings::default().skin,
            precision: PrecisionSpec::Double,
            kt: p.kt,
            dynamics: DynamicsSpec::Overdamped,
            mass: None,
            damping_time: None,
        }
    }
}

impl ParametersSpec {
    pub fn model(&self) -> ModelParameters {
        ModelParameters {
            epsilon_inter: self.epsilon_inter,
            sigma_inter: self.sigma_inter,
            delta: self.delta,
            cutoff_inter: self.cutoff_inter,
            epsilon_intra: self.epsilon_intra,
            sigma_intra: self.sigma_intra,
            spring: self.spring,
            cell_diameter: self.cell_diameter,
            diffusion: self.diffusion,
            friction: self.friction,
            time_step: self.time_step,
            kt: self.kt,
            dynamics: match self.dynamics {
                DynamicsSpec::Overdamped => Dynamics::Overdamped,
                DynamicsSpec::Langevin => Dynamics::Langevin {
                    mass: self.mass.unwrap_or(DEFAULT_MASS),
                    damping_time: self.damping_time.unwrap_or(DEFAULT_DAMPING_TIME),
                },
            },
        }
    }

    pub fn integrator(&self) -> IntegratorSettings {
        IntegratorSettings {
            skin: self.skin,
            precision: self.precision.into(),
            ..IntegratorSettings::default()
        }
    }

    pub fn validate(&self, path: &str) -> Result<(), FieldError> {
        if self.dynamics == DynamicsSpec::Overdamped {
            for (name, given) in [("mass", self.mass), ("damping_time", self.damping_time)] {
                if given.is_some() {
                    return Err(FieldError::new(
                        format!("{path}.{name}"),
                        "only with \"dynamics\": \"langevin\" (overdamped motion has no inertia)",
                    ));
                }
            }
        }
        self.model().validate().map_err(|reason| {
            let name = reason.split(' ').next().unwrap_or("").to_string();
            FieldError::new(format!("{path}.{name}"), reason)
        })?;
        check(&format!("{path}.skin"), self.skin, 0.05, 2.0)
    }
}

/// Number of integration steps for a time span, checked against the job size limit, counted
/// for CPD in units of 10⁹ particle-steps (the full-length S2 is about 1,150 of them).
pub fn steps_for(
    path: &str,
    time: f64,
    dt: f64,
    particles: usize,
    max_job_size: usize,
) -> Result<u64, FieldError> {
    check(path, time, 0.0, 1e7)?;
    let steps = (time / dt).round();
    let giga_particle_steps = steps * particles as f64 / 1e9;
    if giga_particle_steps > max_job_size as f64 {
        return Err(FieldError::new(
            path,
            format!(
                "{steps} steps x {particles} particles = {giga_particle_steps:.0} G particle-steps exceed the job size limit {max_job_size} G"
            ),
        ));
    }
    Ok(steps as u64)
}

pub fn check_cells(path: &str, cells: usize) -> Result<(), FieldError> {
    check_count(path, cells, 10, 50_000)
        .map_err(|_| FieldError::new(path, format!("must be in [10, 50000] (got {cells})")))
}

/// Serde defaults shared by the CPD specs: seed 1, a gap of one CP diameter between aggregates,
/// every fourth analysed frame into the trajectory.
pub fn default_seed() -> u64 {
    1
}

pub fn default_gap() -> f64 {
    1.0
}

pub fn default_trajectory_every() -> usize {
    4
}

/// Wall-clock seconds between checkpoints (default 30).
pub fn default_checkpoint_interval() -> f64 {
    30.0
}

pub fn check_checkpoint_interval(seconds: f64) -> Result<(), FieldError> {
    check("checkpoint_interval_s", seconds, 1.0, 86_400.0)
}

/// The run of a frame-analysing CPD kind (fusion, tube): its `time` within the job-size limit for
/// `particles`, its frames within the series limit, its checkpoint interval and start-up gap.
pub fn check_frame_run(
    (time, frame_interval, gap): (f64, f64, f64),
    time_step: f64,
    particles: usize,
    checkpoint_interval_s: f64,
    limits: &Limits,
) -> Result<(), FieldError> {
    steps_for("time", time, time_step, particles, limits.max_job_size)?;
    crate::jobs::spec::check_positive("frame_interval", frame_interval, time.max(1e-9))?;
    check_checkpoint_interval(checkpoint_interval_s)?;
    if time / frame_interval > limits.max_series_points as f64 {
        return Err(FieldError::new(
            "frame_interval",
            "too many frames for the series limit",
        ));
    }
    check("gap", gap, 0.0, 5.0)
}

/// Refuses the fields that describe how to build an aggregate when it comes from a job
/// (`source`, the field naming the job): each `(field, given)`.
pub fn refuse_with_job_aggregate(source: &str, fields: &[(&str, bool)]) -> Result<(), FieldError> {
    match fields.iter().find(|(_, given)| *given) {
        Some((field, _)) => Err(FieldError::new(
            *field,
            format!("not with `{source}`: it comes built and equilibrated from its job"),
        )),
        None => Ok(()),
    }
}
