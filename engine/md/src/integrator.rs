//! Time integration: velocity Verlet (NVE) and Langevin dynamics in the BAOAB splitting (NVT),
//! with holonomic constraints and impulse multiple time stepping (MTS).
//!
//! **Impulse MTS** (Verlet-I / r-RESPA, as NAMD's `nonbondedFreq` and `fullElectFrequency`): a
//! force group evaluated every k steps is applied as an impulse of weight k at the steps where it
//! is evaluated, so every velocity kick of a step of length dt uses
//! F_eff(x_n) = F_bonded + [n mod k_s = 0] k_s F_short + [n mod k_l = 0] k_l F_long.
//! The thesis scheme (section 3.2.1) is dt = 1 fs, k_s = 2, k_l = 4; plain dynamics has k = 1.
//!
//! **Velocity Verlet** (NVE), one step from (x_n, v_n) with a = F_eff(x_n)/m: v += a dt/2 →
//! x += v dt (positions constrained, the correction folded into v) → forces at x_{n+1} →
//! v += a dt/2 → velocities constrained (RATTLE/SETTLE). Velocities are full-step velocities.
//!
//! **Langevin** (NVT) is OpenMM's `LangevinMiddleIntegrator` (the BAOAB splitting of Leimkuhler &
//! Matthews 2013 in leapfrog form, Zhang et al. 2019), the peer this engine is compared with:
//! v += a dt, velocities constrained → x' = x + v dt/2 → O: v ← e^{−γ dt} v +
//! √((1 − e^{−2γ dt}) k_B T/m) ξ → x' += v dt/2 → x' constrained → v = (x' − x)/dt. Velocities
//! are those of the half steps, and the kinetic energy from them samples k_B T/2 per degree of
//! freedom without the O(dt²) deficit of full-step BAOAB velocities (1–2 % at 2 fs in water,
//! measured). The Gaussian ξ of atom i at step n is a pure function of (seed, i, n)
//! (counter-based), so a trajectory is bitwise the same on any number of threads and after a
//! resume from a checkpoint.
//!
//! At constant pressure a Monte Carlo barostat ([`crate::barostat`], added with
//! [`Dynamics::with_barostat`]) tries a box change after every `interval_steps`-th step.
//!
//! Centre-of-mass motion is removed every `remove_com_every` steps. Every step checks for a
//! blow-up: a non-finite or excessive force or a displacement beyond 0.1 nm ends the run with the
//! step, atom, force group and value.

mod barostat_trial;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::constraints::{ConstraintError, Constraints};
use crate::evaluator::{EnergyTerms, Evaluation, ForceEvaluator, ForceGroup};
use crate::restraints::{ConstantForce, PositionRestraints, Reselection};
use crate::units::BOLTZMANN_KJ_PER_MOL_K;
use crate::vector::{Tensor3, Vec3, add_tensor};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Thermostat {
    /// Constant energy (velocity Verlet).
    None,
    /// Langevin dynamics, BAOAB splitting.
    Langevin {
        temperature_k: f64,
        friction_per_ps: f64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IntegratorSettings {
    pub dt_ps: f64,
    pub thermostat: Thermostat,
    /// Short-range forces every this many steps (impulse MTS; 1 = every step).
    pub short_range_every: u64,
    /// Long-range (PME) forces every this many steps; a multiple of `short_range_every`.
    pub long_range_every: u64,
    /// Remove centre-of-mass motion every this many steps (0 = never).
    pub remove_com_every: u64,
    pub seed: u64,
}

/// Why a run stopped early.
#[derive(Clone, Debug, PartialEq)]
pub struct BlowUp {
    pub step: u64,
    pub atom: usize,
    pub cause: String,
}

impl std::fmt::Display for BlowUp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "step {}: atom {}: {}", self.step, self.atom, self.cause)
    }
}

impl std::error::Error for BlowUp {}

/// Largest force accepted, kJ/mol/nm: 100 times the largest force on any atom of a minimised
/// bilayer (about 1e4). Beyond it the step is surely unstable.
pub const MAX_FORCE_KJ_PER_MOL_NM: f64 = 1e6;
/// Largest displacement of an atom in one step, nm.
pub const MAX_STEP_DISPLACEMENT_NM: f64 = 0.1;

/// Positions, velocities and the step counter: everything a checkpoint needs (the noise is a
/// function of the seed and step, and forces are recomputed bitwise-identically on resume).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DynamicsState {
    pub step: u64,
    pub positions_nm: Vec<Vec3>,
    pub velocities_nm_per_ps: Vec<Vec3>,
}

/// The thermodynamic state at a full step: energies, temperature, pressure tensor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ThermodynamicState {
    pub step: u64,
    pub time_ps: f64,
    pub potential_kj: f64,
    pub kinetic_kj: f64,
    pub temperature_k: f64,
    /// Pressure tensor (kinetic + virial of every term, PME and constraints included), bar.
    pub pressure_bar: Tensor3,
    pub energies: EnergyTerms,
    /// The periodic box edges, nm (they change under a barostat).
    pub box_nm: Vec3,
}

/// kJ/mol/nm³ in bar.
pub const BAR_PER_KJ_MOL_NM3: f64 = 16.605_390_671_738_466;

pub struct Dynamics {
    pub evaluator: ForceEvaluator,
    pub constraints: Constraints,
    pub settings: IntegratorSettings,
    pub state: DynamicsState,
    inverse_masses: Vec<f64>,
    groups: [Evaluation; 3],
    reference: Vec<Vec3>,
    degrees_of_freedom: usize,
    /// The cutoff pairs' energies are summed at the multiples of this many steps only
    /// ([`Dynamics::set_energy_interval`]; 1 = every step).
    energy_every: u64,
    /// The Monte Carlo barostat, when the run is at constant pressure
    /// ([`Dynamics::with_barostat`]).
    barostat: Option<Box<barostat_trial::BarostatRun>>,
}

impl Dynamics {
    /// Starts a new run: the state's positions and velocities are made to satisfy the
    /// constraints, the dynamic constant forces choose their atoms
    /// ([`ForceEvaluator::start_reselections`]), then the forces of step `state.step` are
    /// evaluated.
    pub fn start(
        mut evaluator: ForceEvaluator,
        constraints: Constraints,
        settings: IntegratorSettings,
        mut state: DynamicsState,
    ) -> Result<Self, String> {
        let reference = state.positions_nm.clone();
        constraints
            .apply_positions(
                &reference,
                &mut state.positions_nm,
                None,
                settings.dt_ps,
                None,
            )
            .map_err(|e| e.to_string())?;
        constraints
            .apply_velocities(
                &state.positions_nm,
                &mut state.velocities_nm_per_ps,
                settings.dt_ps,
                None,
            )
            .map_err(|e| e.to_string())?;
        evaluator.start_reselections(&state.positions_nm);
        Self::resume(evaluator, constraints, settings, state)
    }

    /// Continues from a state exactly as saved (a checkpoint): nothing in it is changed, and the
    /// forces of step `state.step` are recomputed, bitwise the same as before the stop. The
    /// dynamic constant forces keep the atoms the evaluator holds (a checkpoint's, put back with
    /// [`ForceEvaluator::restore_reselections`]) until their next step.
    pub fn resume(
        evaluator: ForceEvaluator,
        constraints: Constraints,
        settings: IntegratorSettings,
        state: DynamicsState,
    ) -> Result<Self, String> {
        let n = evaluator.system.n_atoms();
        if state.positions_nm.len() != n || state.velocities_nm_per_ps.len() != n {
            return Err(format!(
                "state has {} positions and {} velocities for {n} atoms",
                state.positions_nm.len(),
                state.velocities_nm_per_ps.len()
            ));
        }
        if !(settings.dt_ps > 0.0 && settings.dt_ps.is_finite()) {
            return Err(format!("time step {} ps must be positive", settings.dt_ps));
        }
        if settings.short_range_every == 0
            || settings.long_range_every == 0
            || !settings
                .long_range_every
                .is_multiple_of(settings.short_range_every)
        {
            return Err(format!(
                "MTS intervals {} (short range) and {} (long range) must be positive, the second a multiple of the first",
                settings.short_range_every, settings.long_range_every
            ));
        }
        if let Thermostat::Langevin {
            temperature_k,
            friction_per_ps,
        } = settings.thermostat
            && !(temperature_k >= 0.0 && friction_per_ps >= 0.0)
        {
            return Err("Langevin temperature and friction must not be negative".into());
        }
        let masses = &evaluator.system.masses_amu;
        if let Some(i) = masses.iter().position(|&m| m.is_nan() || m <= 0.0) {
            return Err(format!(
                "atom {i} has mass {} amu: massless (virtual) sites are not supported",
                masses[i]
            ));
        }
        let inverse_masses = masses.iter().map(|m| 1.0 / m).collect();
        let degrees_of_freedom = constraints.degrees_of_freedom(n, settings.remove_com_every > 0);
        let mut dynamics = Self {
            groups: std::array::from_fn(|_| Evaluation::new(n)),
            reference: vec![[0.0; 3]; n],
            evaluator,
            constraints,
            settings,
            state,
            inverse_masses,
            degrees_of_freedom,
            energy_every: 1,
            barostat: None,
        };
        dynamics
            .evaluate_due(dynamics.state.step, true)
            .map_err(|e| e.to_string())?;
        Ok(dynamics)
    }

    /// Sums the cutoff pairs' energies only where a step that is a multiple of `steps` needs
    /// them: a group evaluated at step s with interval k sums them when some multiple of
    /// `steps` lies in [s, s + k), so [`Dynamics::thermodynamic_state`] at such a step is
    /// complete. The forces, and so the trajectory, are the same bits whatever the interval; the
    /// mixed kernel skips erfc and exp on the other steps. A run that reads the energies at any
    /// other step calls [`Dynamics::refresh_energies`] first.
    pub fn set_energy_interval(&mut self, steps: u64) {
        self.energy_every = steps.max(1);
    }

    /// Evaluates every group at the current positions with its energies, as a start or resume
    /// does (for the energies of a run's last step when it is not an energy step). Under MTS it
    /// replaces the slow groups' forces of an earlier step, so it belongs after a run's last step.
    pub fn refresh_energies(&mut self) -> Result<(), BlowUp> {
        self.evaluate_due(self.state.step, true)
    }

    pub fn degrees_of_freedom(&self) -> usize {
        self.degrees_of_freedom
    }

    /// The periodic box edges, nm (they change under a barostat).
    pub fn box_nm(&self) -> Vec3 {
        self.evaluator.system.box_nm
    }

    /// Whether `group` is evaluated at step n, and its impulse weight.
    fn weight(&self, group: ForceGroup, step: u64) -> Option<f64> {
        let every = match group {
            ForceGroup::Bonded => 1,
            ForceGroup::ShortRange => self.settings.short_range_every,
            ForceGroup::LongRange => self.settings.long_range_every,
        };
        step.is_multiple_of(every).then_some(every as f64)
    }

    /// The forces of the step just reached: the dynamic constant forces due at it choose their
    /// atoms at its positions, then the groups due are evaluated. A start, a resume and
    /// [`Dynamics::refresh_energies`] evaluate without choosing: a checkpoint's atoms were chosen
    /// before the barostat trial that may have moved its positions.
    fn forces_of_new_step(&mut self) -> Result<(), BlowUp> {
        let step = self.state.step;
        self.evaluator.reselect_due(step, &self.state.positions_nm);
        self.evaluate_due(step, false)
    }

    /// Evaluates the groups due at `step` (all of them when `all`), checking for blow-ups.
    fn evaluate_due(&mut self, step: u64, all: bool) -> Result<(), BlowUp> {
        for (index, group) in ForceGroup::ALL.into_iter().enumerate() {
            if all || self.weight(group, step).is_some() {
                self.evaluate_group(index, group, step, all)?;
            }
        }
        Ok(())
    }

    /// Evaluates `group` (`ForceGroup::ALL[index]`) at `step`, with its energies when `all` or
    /// when a series or barostat step needs them, checking for blow-ups.
    fn evaluate_group(
        &mut self,
        index: usize,
        group: ForceGroup,
        step: u64,
        all: bool,
    ) -> Result<(), BlowUp> {
        self.evaluator.set_step(step);
        let positions = &self.state.positions_nm;
        let every = self.weight(group, step).unwrap_or(1.0) as u64;
        let barostat_trial = (self.barostat.as_deref()).is_some_and(|run| run.is_due(step));
        let energies = all
            || barostat_trial
            || step.div_ceil(self.energy_every) * self.energy_every < step + every;
        let evaluate = if energies {
            ForceEvaluator::evaluate
        } else {
            ForceEvaluator::evaluate_forces
        };
        evaluate(
            &mut self.evaluator,
            positions,
            &[group],
            &mut self.groups[index],
        )
        .map_err(|cause| BlowUp {
            step,
            atom: 0,
            cause,
        })?;
        if let Err(mut blow_up) = check_forces(&self.groups[index].forces, step, group) {
            if !energies {
                // The same forces with their energies: a blown-up run's summary reads them.
                let _ = self.evaluator.evaluate(
                    &self.state.positions_nm,
                    &[group],
                    &mut self.groups[index],
                );
            }
            if let Some((term, force)) =
                self.evaluator
                    .dominant_term(&self.state.positions_nm, group, blow_up.atom)
            {
                blow_up.cause = format!(
                    "{}; the largest term on it: {term} ({force:.3e} kJ/mol/nm)",
                    blow_up.cause
                );
            }
            return Err(blow_up);
        }
        Ok(())
    }

    /// Replaces the external terms at the current step, between two steps of a run (its next
    /// segment; [`ForceEvaluator::replace_external`], dynamic selections chosen at the current
    /// positions), and evaluates the bonded group, which holds them, anew. The other groups'
    /// forces are untouched, so the run goes on bit for bit as one resumed at this step with
    /// these terms (whose every group is evaluated anew at the same positions) would.
    pub fn replace_external(
        &mut self,
        restraints: Vec<PositionRestraints>,
        constant_forces: Vec<ConstantForce>,
        reselections: Vec<Reselection>,
    ) -> Result<(), String> {
        self.evaluator.replace_external(
            restraints,
            constant_forces,
            reselections,
            &self.state.positions_nm,
        )?;
        let bonded = ForceGroup::ALL
            .iter()
            .position(|&g| g == ForceGroup::Bonded);
        let index = bonded.expect("the bonded group is one of ALL");
        self.evaluate_group(index, ForceGroup::Bonded, self.state.step, false)
            .map_err(|b| b.to_string())
    }

    /// v += (fraction · dt) F_eff/m with the impulse weights of the current step.
    fn kick(&mut self, fraction: f64) {
        let step = self.state.step;
        let kick_dt = fraction * self.settings.dt_ps;
        let weights: [Option<f64>; 3] =
            ForceGroup::ALL.map(|group| self.weight(group, step).map(|w| w * kick_dt));
        let groups = &self.groups;
        let inverse_masses = &self.inverse_masses;
        self.state
            .velocities_nm_per_ps
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, v)| {
                for (weight, evaluation) in weights.iter().zip(groups) {
                    if let Some(w) = weight {
                        let s = w * inverse_masses[i];
                        for (component, force) in v.iter_mut().zip(evaluation.forces[i]) {
                            *component += s * force;
                        }
                    }
                }
            });
    }

    fn drift(&mut self, fraction: f64) {
        let dt = fraction * self.settings.dt_ps;
        let velocities = &self.state.velocities_nm_per_ps;
        self.state
            .positions_nm
            .par_iter_mut()
            .zip(velocities)
            .for_each(|(x, v)| {
                for a in 0..3 {
                    x[a] += dt * v[a];
                }
            });
    }

    /// The exact Ornstein–Uhlenbeck velocity update of the O step.
    fn thermalise(&mut self, temperature_k: f64, friction_per_ps: f64) {
        let dt = self.settings.dt_ps;
        let damping = (-friction_per_ps * dt).exp();
        let spread = ((1.0 - damping * damping) * BOLTZMANN_KJ_PER_MOL_K * temperature_k).sqrt();
        let (seed, step) = (self.settings.seed, self.state.step);
        let inverse_masses = &self.inverse_masses;
        self.state
            .velocities_nm_per_ps
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, v)| {
                let xi = counter_noise::NoiseStream::new(seed, i as u64, step).gaussian3();
                let s = spread * inverse_masses[i].sqrt();
                for a in 0..3 {
                    v[a] = damping * v[a] + s * xi[a];
                }
            });
    }

    /// Advances one step.
    pub fn step(&mut self) -> Result<(), BlowUp> {
        match self.settings.thermostat {
            Thermostat::None => self.velocity_verlet_step()?,
            Thermostat::Langevin {
                temperature_k,
                friction_per_ps,
            } => self.langevin_middle_step(temperature_k, friction_per_ps)?,
        }
        let every = self.settings.remove_com_every;
        if every > 0 && self.state.step.is_multiple_of(every) {
            self.remove_com_motion();
        }
        self.barostat_trial_if_due()
    }

    fn blow_up(&self, atom: usize, cause: String) -> BlowUp {
        BlowUp {
            step: self.state.step + 1,
            atom,
            cause,
        }
    }

    /// Constrains the drifted positions against `reference`, folding the correction into the
    /// velocities, and checks the displacement.
    fn constrain_drift(&mut self) -> Result<(), BlowUp> {
        self.constraints
            .apply_positions(
                &self.reference,
                &mut self.state.positions_nm,
                Some(&mut self.state.velocities_nm_per_ps),
                self.settings.dt_ps,
                None,
            )
            .map_err(|e| self.blow_up(constraint_atom(&e), e.to_string()))?;
        if let Some((atom, moved)) = largest_displacement(&self.reference, &self.state.positions_nm)
            && (moved.is_nan() || moved > MAX_STEP_DISPLACEMENT_NM)
        {
            return Err(self.blow_up(
                atom,
                format!(
                    "moved {moved:.3e} nm in one step (limit {MAX_STEP_DISPLACEMENT_NM} nm): the time step is too large or the structure overlaps"
                ),
            ));
        }
        Ok(())
    }

    fn constrain_velocities(&mut self, impulse_time_ps: f64) -> Result<(), BlowUp> {
        self.constraints
            .apply_velocities(
                &self.state.positions_nm,
                &mut self.state.velocities_nm_per_ps,
                impulse_time_ps,
                None,
            )
            .map_err(|e| self.blow_up(constraint_atom(&e), e.to_string()))
    }

    fn velocity_verlet_step(&mut self) -> Result<(), BlowUp> {
        self.kick(0.5);
        self.reference.clone_from(&self.state.positions_nm);
        self.drift(1.0);
        self.constrain_drift()?;
        self.state.step += 1;
        self.forces_of_new_step()?;
        self.kick(0.5);
        self.constrain_velocities(0.5 * self.settings.dt_ps)
    }

    fn langevin_middle_step(
        &mut self,
        temperature_k: f64,
        friction_per_ps: f64,
    ) -> Result<(), BlowUp> {
        self.kick(1.0);
        self.constrain_velocities(self.settings.dt_ps)?;
        self.reference.clone_from(&self.state.positions_nm);
        self.drift(0.5);
        self.thermalise(temperature_k, friction_per_ps);
        self.drift(0.5);
        // Constraining the positions and setting v = (x' − x)/dt are one operation: the
        // correction divided by dt is added to the velocities that made the drift.
        self.constrain_drift()?;
        self.state.step += 1;
        self.forces_of_new_step()
    }

    /// Subtracts the centre-of-mass velocity.
    pub fn remove_com_motion(&mut self) {
        let masses = &self.evaluator.system.masses_amu;
        let mut momentum = [0.0; 3];
        let mut total_mass = 0.0;
        for (v, m) in self.state.velocities_nm_per_ps.iter().zip(masses) {
            for a in 0..3 {
                momentum[a] += m * v[a];
            }
            total_mass += m;
        }
        let drift = momentum.map(|p| p / total_mass);
        for v in &mut self.state.velocities_nm_per_ps {
            for a in 0..3 {
                v[a] -= drift[a];
            }
        }
    }

    /// Kinetic energy (kJ/mol) and its tensor Σ m v v.
    fn kinetic(&self) -> (f64, Tensor3) {
        let masses = &self.evaluator.system.masses_amu;
        let mut tensor = [[0.0; 3]; 3];
        for (v, m) in self.state.velocities_nm_per_ps.iter().zip(masses) {
            for a in 0..3 {
                for b in 0..3 {
                    tensor[a][b] += m * v[a] * v[b];
                }
            }
        }
        (0.5 * (tensor[0][0] + tensor[1][1] + tensor[2][2]), tensor)
    }

    /// The virial of the constraint forces that go with the current forces and velocities:
    /// the static part (the forces' components that the constraints cancel, from projecting
    /// F h/m onto the constraint manifold) plus the centrifugal part (from constraining a drift
    /// x + v h), each as W = Σ F_c ⊗ r with F_c = m Δv/h or m Δx/h². Computed this way the
    /// pressure does not depend on the integrator's splitting or on the MTS phase, where the
    /// constraint impulses of a step carry the weighted slow forces.
    fn constraint_virial(&self, forces: &[Vec3]) -> Result<Tensor3, ConstraintError> {
        let h = self.settings.dt_ps;
        let positions = &self.state.positions_nm;
        let mut virial = [[0.0; 3]; 3];
        let mut kicks: Vec<Vec3> = forces
            .iter()
            .zip(&self.inverse_masses)
            .map(|(f, w)| f.map(|x| x * h * w))
            .collect();
        self.constraints
            .apply_velocities(positions, &mut kicks, h, Some(&mut virial))?;
        let mut drifted: Vec<Vec3> = positions
            .iter()
            .zip(&self.state.velocities_nm_per_ps)
            .map(|(x, v)| std::array::from_fn(|a| x[a] + v[a] * h))
            .collect();
        self.constraints
            .apply_positions(positions, &mut drifted, None, h, Some(&mut virial))?;
        Ok(virial)
    }

    /// The sum of the latest evaluation of each force group (unweighted: under MTS the slow
    /// groups are those of their last evaluation), kJ/mol/nm: the forces the constraint virial
    /// of [`Dynamics::thermodynamic_state`] goes with.
    pub fn latest_forces(&self) -> Vec<Vec3> {
        let mut forces = vec![[0.0; 3]; self.state.positions_nm.len()];
        for evaluation in &self.groups {
            for (total, f) in forces.iter_mut().zip(&evaluation.forces) {
                for a in 0..3 {
                    total[a] += f[a];
                }
            }
        }
        forces
    }

    /// The constraint virial that [`Dynamics::thermodynamic_state`] adds to the pressure, kJ/mol.
    pub fn constraint_virial_now(&self) -> Result<Tensor3, ConstraintError> {
        self.constraint_virial(&self.latest_forces())
    }

    /// The constraint force on every atom (kJ/mol/nm) whose virial Σ F ⊗ r is
    /// [`Dynamics::constraint_virial_now`]: the static part m Δv/h of constraining the kicks
    /// F h/m plus the centrifugal part m Δx/h² of constraining the drift x + v h (see
    /// `constraint_virial`). A separate computation for the pressure profile; dynamics does not
    /// use it.
    pub fn constraint_forces(&self) -> Result<Vec<Vec3>, ConstraintError> {
        let h = self.settings.dt_ps;
        let positions = &self.state.positions_nm;
        let kicks: Vec<Vec3> = (self.latest_forces().iter())
            .zip(&self.inverse_masses)
            .map(|(f, w)| f.map(|x| x * h * w))
            .collect();
        let mut constrained_kicks = kicks.clone();
        self.constraints
            .apply_velocities(positions, &mut constrained_kicks, h, None)?;
        let drifted: Vec<Vec3> = (positions.iter())
            .zip(&self.state.velocities_nm_per_ps)
            .map(|(x, v)| std::array::from_fn(|a| x[a] + v[a] * h))
            .collect();
        let mut constrained_drift = drifted.clone();
        self.constraints
            .apply_positions(positions, &mut constrained_drift, None, h, None)?;
        let masses = &self.evaluator.system.masses_amu;
        Ok((0..positions.len())
            .map(|i| {
                std::array::from_fn(|a| {
                    masses[i]
                        * ((constrained_kicks[i][a] - kicks[i][a]) / h
                            + (constrained_drift[i][a] - drifted[i][a]) / (h * h))
                })
            })
            .collect())
    }

    /// The thermodynamic state at the current step. The potential energy and virial sum the latest
    /// evaluation of each group (under MTS the slow groups are those of their last evaluation).
    pub fn thermodynamic_state(&self) -> ThermodynamicState {
        let mut energies = EnergyTerms::default();
        let mut virial = [[0.0; 3]; 3];
        for evaluation in &self.groups {
            energies += evaluation.energies;
            add_tensor(&mut virial, &evaluation.virial);
        }
        let forces = self.latest_forces();
        // A constraint failure here would already have stopped the step that led here.
        if let Ok(constraint) = self.constraint_virial(&forces) {
            add_tensor(&mut virial, &constraint);
        }
        let (kinetic_kj, kinetic_tensor) = self.kinetic();
        let box_nm = self.evaluator.system.box_nm;
        let volume = box_nm[0] * box_nm[1] * box_nm[2];
        let pressure_bar = std::array::from_fn(|a| {
            std::array::from_fn(|b| {
                BAR_PER_KJ_MOL_NM3 * (kinetic_tensor[a][b] + virial[a][b]) / volume
            })
        });
        ThermodynamicState {
            step: self.state.step,
            time_ps: self.state.step as f64 * self.settings.dt_ps,
            potential_kj: energies.total(),
            kinetic_kj,
            temperature_k: 2.0 * kinetic_kj
                / (self.degrees_of_freedom as f64 * BOLTZMANN_KJ_PER_MOL_K),
            pressure_bar,
            energies,
            box_nm,
        }
    }
}

/// Energy conservation of a constant-energy run: the least-squares line through samples of the
/// total energy (potential + kinetic) against time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergyDrift {
    /// Slope of the line, kJ/mol/ps.
    pub slope_kj_per_mol_ps: f64,
    /// RMS of the samples about the line (the fluctuation with the drift taken out), kJ/mol.
    pub rms_kj_per_mol: f64,
}

impl EnergyDrift {
    /// Fits `(time_ps, total_energy_kj_per_mol)` samples; NaN without two distinct times.
    pub fn fit(samples: &[(f64, f64)]) -> EnergyDrift {
        let n = samples.len() as f64;
        let (mean_t, mean_e) = samples
            .iter()
            .fold((0.0, 0.0), |(a, b), (t, e)| (a + t / n, b + e / n));
        let (mut stt, mut ste) = (0.0, 0.0);
        for (t, e) in samples {
            stt += (t - mean_t) * (t - mean_t);
            ste += (t - mean_t) * (e - mean_e);
        }
        let slope = ste / stt;
        let rms = (samples
            .iter()
            .map(|(t, e)| (e - mean_e - slope * (t - mean_t)).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        EnergyDrift {
            slope_kj_per_mol_ps: slope,
            rms_kj_per_mol: rms,
        }
    }

    /// The drift in kJ/mol per ns per degree of freedom: comparable across system sizes.
    pub fn per_ns_per_dof(&self, degrees_of_freedom: usize) -> f64 {
        self.slope_kj_per_mol_ps * 1000.0 / degrees_of_freedom as f64
    }
}

fn check_forces(forces: &[Vec3], step: u64, group: ForceGroup) -> Result<(), BlowUp> {
    let worst = forces
        .par_iter()
        .enumerate()
        .map(|(i, f)| {
            let magnitude = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            (
                if magnitude.is_nan() {
                    f64::INFINITY
                } else {
                    magnitude
                },
                i,
            )
        })
        .reduce(
            || (0.0, 0),
            |a, b| {
                if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                    b
                } else {
                    a
                }
            },
        );
    if worst.0 > MAX_FORCE_KJ_PER_MOL_NM {
        return Err(BlowUp {
            step,
            atom: worst.1,
            cause: format!(
                "{group:?} force {:.3e} kJ/mol/nm exceeds {MAX_FORCE_KJ_PER_MOL_NM:.0e} (overlapping atoms, a hot start or too large a time step)",
                worst.0
            ),
        });
    }
    Ok(())
}

fn largest_displacement(before: &[Vec3], after: &[Vec3]) -> Option<(usize, f64)> {
    before
        .par_iter()
        .zip(after)
        .enumerate()
        .map(|(i, (p, q))| {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            (i, if d.is_nan() { f64::INFINITY } else { d })
        })
        .reduce_with(|a, b| {
            if b.1 > a.1 || (b.1 == a.1 && b.0 < a.0) {
                b
            } else {
                a
            }
        })
}

/// The first atom a constraint failure names.
fn constraint_atom(error: &ConstraintError) -> usize {
    match error {
        ConstraintError::Settle { atoms, .. } => atoms[0],
        ConstraintError::Shake { atoms, .. } | ConstraintError::NotConverged { atoms, .. } => {
            atoms[0]
        }
        ConstraintError::WrongLength { .. } | ConstraintError::InvalidTimeStep { .. } => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::EnergyDrift;

    #[test]
    fn energy_drift_is_the_least_squares_line() {
        // 2 + 0.5 t with residuals +1, −1, −1, +1 (orthogonal to t and to 1).
        let samples = [(0.0, 3.0), (1.0, 1.5), (2.0, 2.0), (3.0, 4.5)];
        let drift = EnergyDrift::fit(&samples);
        assert!((drift.slope_kj_per_mol_ps - 0.5).abs() < 1e-12, "{drift:?}");
        assert!((drift.rms_kj_per_mol - 1.0).abs() < 1e-12, "{drift:?}");
        assert!((drift.per_ns_per_dof(1000) - 0.5).abs() < 1e-12);
    }
}
