//! Steepest-descent energy minimisation for building scenes (GROMACS's `integrator = steep`):
//! every iteration moves each atom along its force, the largest move being `step_nm`; a step that
//! lowers the energy is kept and grows the step by 1.2, one that raises it is undone and halves
//! the step. Constraints (rigid water, bonds to hydrogen) are applied after every move. It copes
//! with overlapping atoms, where the forces are huge, because the move is capped rather than
//! proportional to the force.

use crate::constraints::Constraints;
use crate::evaluator::{Evaluation, ForceEvaluator, ForceGroup};
use crate::vector::Vec3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MinimizeSettings {
    /// Stop when the largest force is below this, kJ/mol/nm.
    pub force_tolerance: f64,
    pub max_iterations: usize,
    /// Initial largest move, nm.
    pub initial_step_nm: f64,
}

impl Default for MinimizeSettings {
    fn default() -> Self {
        Self {
            force_tolerance: 1000.0,
            max_iterations: 500,
            initial_step_nm: 0.01,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MinimizeReport {
    pub iterations: usize,
    pub initial_energy_kj: f64,
    pub final_energy_kj: f64,
    pub max_force_kj_per_mol_nm: f64,
    pub converged: bool,
}

fn max_force(forces: &[Vec3]) -> f64 {
    forces
        .iter()
        .map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt())
        .fold(0.0, f64::max)
}

/// Why a minimisation stopped without a report.
#[derive(Clone, Debug, PartialEq)]
pub enum MinimizeError {
    /// `cancelled()` was true before iteration `iteration`; the positions are those of the
    /// last accepted move.
    Cancelled { iteration: usize },
    /// An energy is not finite even at the smallest step, or a constraint or force failed.
    Failed(String),
}

impl std::fmt::Display for MinimizeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MinimizeError::Cancelled { iteration } => {
                write!(f, "minimisation cancelled at iteration {iteration}")
            }
            MinimizeError::Failed(why) => f.write_str(why),
        }
    }
}

impl std::error::Error for MinimizeError {}

impl From<String> for MinimizeError {
    fn from(why: String) -> Self {
        MinimizeError::Failed(why)
    }
}

/// Minimises in place, polling `cancelled` before every iteration (one force evaluation).
/// Fails only if an energy is not finite even at the smallest step.
pub fn steepest_descent(
    evaluator: &mut ForceEvaluator,
    constraints: &Constraints,
    positions: &mut [Vec3],
    settings: &MinimizeSettings,
    cancelled: &dyn Fn() -> bool,
) -> Result<MinimizeReport, MinimizeError> {
    let n = positions.len();
    let mut current = Evaluation::new(n);
    let mut trial = Evaluation::new(n);
    let reference = positions.to_vec();
    constraints
        .apply_positions(&reference, positions, None, 1.0, None)
        .map_err(|e| e.to_string())?;
    evaluator.evaluate(positions, &ForceGroup::ALL, &mut current)?;
    let initial_energy_kj = current.energies.total();
    let mut energy = initial_energy_kj;
    let mut step = settings.initial_step_nm;
    let mut candidate = positions.to_vec();
    let mut iterations = 0;
    while iterations < settings.max_iterations {
        if cancelled() {
            return Err(MinimizeError::Cancelled {
                iteration: iterations,
            });
        }
        let f_max = max_force(&current.forces);
        if f_max < settings.force_tolerance {
            break;
        }
        iterations += 1;
        let scale = step / f_max;
        for ((c, p), f) in candidate
            .iter_mut()
            .zip(positions.iter())
            .zip(&current.forces)
        {
            for a in 0..3 {
                c[a] = p[a] + scale * f[a];
            }
        }
        constraints
            .apply_positions(positions, &mut candidate, None, 1.0, None)
            .map_err(|e| e.to_string())?;
        evaluator.evaluate(&candidate, &ForceGroup::ALL, &mut trial)?;
        let trial_energy = trial.energies.total();
        if trial_energy.is_finite() && trial_energy < energy {
            positions.copy_from_slice(&candidate);
            std::mem::swap(&mut current, &mut trial);
            energy = trial_energy;
            step *= 1.2;
        } else {
            step *= 0.5;
            // Below 1e-6 nm the energy change is smaller than the noise of pairs crossing the
            // truncated real-space cutoff: no further descent can be measured.
            if step < 1e-6 {
                if !energy.is_finite() {
                    return Err(MinimizeError::Failed(
                        "minimisation: the energy is not finite".into(),
                    ));
                }
                break;
            }
        }
    }
    let max_force_kj_per_mol_nm = max_force(&current.forces);
    Ok(MinimizeReport {
        iterations,
        initial_energy_kj,
        final_energy_kj: energy,
        max_force_kj_per_mol_nm,
        converged: max_force_kj_per_mol_nm < settings.force_tolerance,
    })
}
