//! Steepest-descent energy minimisation for building scenes (GROMACS's `integrator = steep`):
//! every iteration moves each atom along its force over its mass, the largest move being `step_nm`; a step that
//! lowers the energy is kept and grows the step by 1.2, one that raises it is undone and halves
//! the step. Constraints (rigid water, bonds to hydrogen) are applied after every move. It copes
//! with overlapping atoms, where the forces are huge, because the move is capped rather than
//! proportional to the force.
//!
//! With constraints (which project a move in the mass-weighted metric, as SHAKE and SETTLE do)
//! each atom moves along its force divided by its mass, so that the constrained move is a
//! descent direction: −F · P(M⁻¹F) = −‖P M⁻¹F‖²_M ≤ 0. Moving along the raw force instead is
//! not one (a rigid water's hydrogen force along its bond, projected, can raise the energy),
//! and stalled the descent on the FS bilayer after 15 iterations at 2,000 kJ/mol/nm. The
//! largest force, for the step and the convergence test, is that the constraints leave:
//! m_i |Δr_i| / s of a small constrained probe move Δr = P(s M⁻¹F).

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

/// `candidate` = the positions moved by `scale` × force / mass, then constrained.
fn constrained_move(
    constraints: &Constraints,
    positions: &[Vec3],
    forces: &[Vec3],
    inverse_masses: &[f64],
    scale: f64,
    candidate: &mut [Vec3],
) -> Result<(), MinimizeError> {
    for (((c, p), f), w) in candidate
        .iter_mut()
        .zip(positions)
        .zip(forces)
        .zip(inverse_masses)
    {
        for a in 0..3 {
            c[a] = p[a] + scale * w * f[a];
        }
    }
    constraints
        .apply_positions(positions, candidate, None, 1.0, None)
        .map_err(|e| MinimizeError::Failed(e.to_string()))
}

/// The largest move before the constraints, per unit of scale: max |F_i| / m_i.
fn largest_move_per_scale(forces: &[Vec3], inverse_masses: &[f64]) -> f64 {
    (forces.iter().zip(inverse_masses))
        .map(|(f, w)| w * (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt())
        .fold(0.0, f64::max)
}

/// How many times the step the move before the constraints may be: a rigid water's hydrogen
/// pulled along its bonds moves far before SETTLE takes the move back, and SETTLE cannot
/// project a distortion of the size of the molecule.
const MAX_UNCONSTRAINED_MOVES: f64 = 5.0;

/// What a small constrained probe move tells (module documentation): the largest force the
/// constraints leave (kJ/mol/nm), and the largest displacement per unit of the move's scale
/// (nm per (kJ/mol/nm/amu)) after and before the constraints, which turn a wanted largest
/// move into a scale.
fn constrained_probe(
    constraints: &Constraints,
    positions: &[Vec3],
    forces: &[Vec3],
    inverse_masses: &[f64],
) -> Result<(f64, f64, f64), MinimizeError> {
    let raw = largest_move_per_scale(forces, inverse_masses);
    if raw == 0.0 {
        return Ok((0.0, 0.0, 0.0));
    }
    // At most 10⁻⁴ nm before the constraints.
    let scale = 1e-4 / raw;
    let mut probe = positions.to_vec();
    constrained_move(
        constraints,
        positions,
        forces,
        inverse_masses,
        scale,
        &mut probe,
    )?;
    let (mut force, mut displacement) = (0.0f64, 0.0f64);
    for ((p, c), w) in positions.iter().zip(&probe).zip(inverse_masses) {
        let d = ((c[0] - p[0]).powi(2) + (c[1] - p[1]).powi(2) + (c[2] - p[2]).powi(2)).sqrt();
        displacement = displacement.max(d);
        if *w > 0.0 {
            force = force.max(d / (scale * w));
        }
    }
    Ok((force, displacement / scale, raw))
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
    let w: Vec<f64> = (evaluator.system.masses_amu.iter())
        .map(|&m| if m > 0.0 { 1.0 / m } else { 0.0 })
        .collect();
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
        let (f_max, reach, raw_reach) =
            constrained_probe(constraints, positions, &current.forces, &w)?;
        if f_max < settings.force_tolerance {
            break;
        }
        iterations += 1;
        // The constrained move's largest displacement is `step`; the move before the
        // constraints is capped at MAX_UNCONSTRAINED_MOVES steps, so that SETTLE can project it.
        let scale = (step / reach).min(MAX_UNCONSTRAINED_MOVES * step / raw_reach);
        // A move the constraints cannot project is a rejected step, as one that raises the energy.
        let moved = constrained_move(
            constraints,
            positions,
            &current.forces,
            &w,
            scale,
            &mut candidate,
        );
        let trial_energy = match moved {
            Ok(()) => {
                evaluator.evaluate(&candidate, &ForceGroup::ALL, &mut trial)?;
                trial.energies.total()
            }
            Err(_) => f64::INFINITY,
        };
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
    let (max_force_kj_per_mol_nm, _, _) =
        constrained_probe(constraints, positions, &current.forces, &w)?;
    Ok(MinimizeReport {
        iterations,
        initial_energy_kj,
        final_energy_kj: energy,
        max_force_kj_per_mol_nm,
        converged: max_force_kj_per_mol_nm < settings.force_tolerance,
    })
}
