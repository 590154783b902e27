//! A stepwise temperature schedule for Langevin NVT: a list of (temperature, duration) stages run
//! one after the other, the thermostat's target switched at each stage's first step (no ramp).
//! The thesis anneals its silica this way (section 3.2.2): 7000 K (20 ps) → 5000 K (20 ps) →
//! 2000 K (50 ps) → 300 K (50 ps), Langevin damping 5 ps⁻¹, 1 fs steps, a 5.5 Å cutoff. The
//! thesis does not say whether the stages are stepped or ramped (chapter3.md §1.3 item 4); it
//! reads as stepwise, which is what this runs.
//!
//! The force field is the caller's. [`run_temperature_schedule`] drives the CHARMM
//! [`Dynamics`]; the silica annealing with BKS (Vollmayr's modification) has its own driver,
//! [`crate::annealing`], which takes its stages from [`stage_steps`].

use crate::integrator::{Dynamics, Thermostat};
use crate::run::{Reporter, RunControl, RunStop};

/// One stage: the thermostat's target and how long it holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemperatureStage {
    pub temperature_k: f64,
    pub duration_ps: f64,
}

/// The thesis's silica annealing stages (section 3.2.2), 140 ps in all.
pub const THESIS_SILICA_ANNEALING: [TemperatureStage; 4] = [
    TemperatureStage {
        temperature_k: 7000.0,
        duration_ps: 20.0,
    },
    TemperatureStage {
        temperature_k: 5000.0,
        duration_ps: 20.0,
    },
    TemperatureStage {
        temperature_k: 2000.0,
        duration_ps: 50.0,
    },
    TemperatureStage {
        temperature_k: 300.0,
        duration_ps: 50.0,
    },
];

/// The thesis's Langevin damping for the annealing, ps⁻¹.
pub const THESIS_ANNEALING_FRICTION_PER_PS: f64 = 5.0;

/// The steps of each stage at time step `dt_ps`; an error unless every duration is a positive
/// whole number of steps (to 1e-9 of a step) and every temperature positive and finite.
pub fn stage_steps(stages: &[TemperatureStage], dt_ps: f64) -> Result<Vec<u64>, String> {
    stages
        .iter()
        .enumerate()
        .map(|(i, stage)| {
            let steps = stage.duration_ps / dt_ps;
            if !(stage.temperature_k.is_finite() && stage.temperature_k > 0.0) {
                return Err(format!(
                    "stage {i}: temperature {} K is not positive",
                    stage.temperature_k
                ));
            }
            if !(steps.is_finite() && steps >= 1.0 && (steps - steps.round()).abs() < 1e-9) {
                return Err(format!(
                    "stage {i}: {} ps is not a whole number of {dt_ps} ps steps",
                    stage.duration_ps
                ));
            }
            Ok(steps.round() as u64)
        })
        .collect()
}

/// Runs `stages` one after the other from the dynamics' current step, each with Langevin at its
/// temperature and `friction_per_ps`; the reporters and control as in
/// [`Dynamics::run_until`]. The thermostat is left at the last stage's.
pub fn run_temperature_schedule<E>(
    dynamics: &mut Dynamics,
    stages: &[TemperatureStage],
    friction_per_ps: f64,
    reporters: &mut [&mut dyn Reporter<E>],
    control: &mut dyn RunControl<E>,
) -> Result<(), RunStop<E>>
where
    E: From<String>,
{
    let steps = stage_steps(stages, dynamics.settings.dt_ps)
        .map_err(|reason| RunStop::Stopped(E::from(reason)))?;
    for (stage, steps) in stages.iter().zip(steps) {
        dynamics.settings.thermostat = Thermostat::Langevin {
            temperature_k: stage.temperature_k,
            friction_per_ps,
        };
        let end = dynamics.state.step + steps;
        dynamics.run_until(end, reporters, control)?;
    }
    Ok(())
}
