//! The CPD model parameters of Table 2.1 (reduced units of Eq. 2.3), every one overridable,
//! and the equation of motion: the thesis's overdamped Langevin equation (Eq. 2.2) or the
//! inertial Langevin equation (see [`Dynamics`]).

use serde::{Deserialize, Serialize};

/// Table 2.1 and the integration settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelParameters {
    /// ε_inter, depth of the intercellular LJ (Eq. 2.1a): 40.
    pub epsilon_inter: f64,
    /// σ_inter: 5.
    pub sigma_inter: f64,
    /// δ, the shift of the intercellular LJ (Eq. 2.1c): 4.5.
    pub delta: f64,
    /// r_c, intercellular cutoff: 1.5 (= 1.5 σ_intra).
    pub cutoff_inter: f64,
    /// ε_intra (Eq. 2.1b): 1.48.
    pub epsilon_intra: f64,
    /// σ_intra, the CP diameter and the length unit: 1.
    pub sigma_intra: f64,
    /// k, the confining spring: 10.
    pub spring: f64,
    /// ξ, the cell diameter beyond which the spring acts: 2.
    pub cell_diameter: f64,
    /// D, the CP diffusion coefficient: 1.
    pub diffusion: f64,
    /// μ, the friction coefficient: 1.
    pub friction: f64,
    /// Time step: 1e-4 T.
    pub time_step: f64,
    /// k_BT in units of E_T = μD: 1, the Einstein relation of Eq. 2.2's noise (variance 2Dμ²
    /// per component). The overdamped noise is √(2 kT D Δt) per component, the inertial one
    /// draws at k_BT = kT·μD.
    pub kt: f64,
    /// The equation of motion: overdamped (Eq. 2.2, the thesis's) by default.
    pub dynamics: Dynamics,
}

/// The equation of motion of the CPs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Dynamics {
    /// Eq. 2.2, μ ṙ = −∇U + f, by Euler–Maruyama (LAMMPS `fix brownian`).
    #[default]
    Overdamped,
    /// m r̈ = −∇U − γ ṙ + f with γ = m/τ_d (`damping_time`) and ⟨f f⟩ = 2 γ k_BT δ(t), by the
    /// BAOAB splitting of Leimkuhler and Matthews (LAMMPS `fix nve` + `fix langevin` with
    /// damp = τ_d). Its overdamped limit m/γ → 0 at γ = μ is Eq. 2.2 with D = kT/μ.
    Langevin {
        /// m, the CP mass (CPD units: E_T T²/σ², i.e. μ T).
        mass: f64,
        /// τ_d = m/γ, the velocity relaxation time (T).
        damping_time: f64,
    },
}

impl Default for ModelParameters {
    fn default() -> Self {
        ModelParameters {
            epsilon_inter: 40.0,
            sigma_inter: 5.0,
            delta: 4.5,
            cutoff_inter: 1.5,
            epsilon_intra: 1.48,
            sigma_intra: 1.0,
            spring: 10.0,
            cell_diameter: 2.0,
            diffusion: 1.0,
            friction: 1.0,
            time_step: 1e-4,
            kt: 1.0,
            dynamics: Dynamics::Overdamped,
        }
    }
}

/// Particles per cell (section 2.2).
pub const PARTICLES_PER_CELL: usize = 10;

/// The largest time step that stays stable with Table 2.1's parameters: the speed-against-error
/// benchmark (BENCHMARKS.md) ran 2e-4 without a blow-up and blew up at 4e-4 (the stiff
/// intracellular core, F ≈ 1100 at r = 0.8 σ, overshoots in one Euler–Maruyama step).
pub const STABLE_TIME_STEP_TABLE_2_1: f64 = 2e-4;

impl ModelParameters {
    /// k_BT = kT·μD in the energy units of the potentials (E_T = μD).
    pub fn thermal_energy(&self) -> f64 {
        self.kt * self.friction * self.diffusion
    }

    /// The largest accepted time step for these parameters: [`STABLE_TIME_STEP_TABLE_2_1`]
    /// scaled by how much slower the stiffest part of the model moves than with Table 2.1's
    /// values. An Euler step of overdamped motion is stable while Δt · (1/μ) · K stays below a
    /// bound, with K the core's stiffness, ∝ ε_intra/σ_intra²; so the limit scales with μ and
    /// σ_intra²/ε_intra. Capped at 1e-2 (a model without a core).
    ///
    /// Inertial dynamics: a velocity-Verlet (B and A) step is stable while Δt ω < 2, ω² = K/m,
    /// whatever the friction (BAOAB's O step is exact). Reading the overdamped limit as the Euler
    /// bound Δt_od = 2μ/K gives K = 2μ/Δt_od and Δt < √(2 m Δt_od/μ); the limit taken is
    /// √(m Δt_od/μ), a further √2 below (derived, not measured as the overdamped one was).
    pub fn max_stable_time_step(&self) -> f64 {
        let reference = ModelParameters::default();
        let stiffness = |p: &ModelParameters| p.epsilon_intra / (p.sigma_intra * p.sigma_intra);
        let scale = (self.friction / reference.friction) * stiffness(&reference) / stiffness(self);
        let overdamped = STABLE_TIME_STEP_TABLE_2_1 * scale;
        let limit = match self.dynamics {
            Dynamics::Overdamped => overdamped,
            Dynamics::Langevin { mass, .. } => (mass * overdamped / self.friction).sqrt(),
        };
        if limit.is_finite() {
            limit.min(1e-2)
        } else {
            1e-2
        }
    }

    /// Checks every parameter's range; the error names the parameter.
    pub fn validate(&self) -> Result<(), String> {
        let checks: [(&str, f64, f64, f64); 11] = [
            ("epsilon_inter", self.epsilon_inter, 0.0, 1e4),
            ("sigma_inter", self.sigma_inter, 1e-3, 100.0),
            ("delta", self.delta, 0.0, 100.0),
            ("cutoff_inter", self.cutoff_inter, 0.1, 10.0),
            ("epsilon_intra", self.epsilon_intra, 0.0, 1e4),
            ("sigma_intra", self.sigma_intra, 0.1, 10.0),
            ("spring", self.spring, 0.0, 1e5),
            ("cell_diameter", self.cell_diameter, 0.1, 100.0),
            ("diffusion", self.diffusion, 1e-6, 1e3),
            ("friction", self.friction, 1e-6, 1e3),
            ("kt", self.kt, 1e-6, 1e3),
        ];
        let in_range = |(name, v, lo, hi): (&str, f64, f64, f64)| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!("{name} = {v} is out of range [{lo}, {hi}]"))
            }
        };
        checks.into_iter().try_for_each(in_range)?;
        if let Dynamics::Langevin { mass, damping_time } = self.dynamics {
            in_range(("mass", mass, 1e-6, 1e6))?;
            in_range(("damping_time", damping_time, 1e-6, 1e6))?;
            if self.time_step > damping_time {
                return Err(format!(
                    "damping_time = {damping_time} is below the time step {}: BAOAB then \
                     relaxes velocities within one step and its motion runs on the time scale \
                     dt^2/(2 damping_time), not the dynamics' own",
                    self.time_step
                ));
            }
        }
        let max_step = self.max_stable_time_step();
        let dt = self.time_step;
        if !(dt.is_finite() && (1e-7..=max_step).contains(&dt)) {
            return Err(format!(
                "time_step = {dt} is out of range [1e-7, {max_step:.3e}]: larger steps are not \
                 stable for this model (Table 2.1's parameters blow up from 4e-4; the limit \
                 scales with friction and sigma_intra^2/epsilon_intra, and for langevin \
                 dynamics as sqrt(mass limit/friction))"
            ));
        }
        Ok(())
    }
}
