//! The Monte Carlo barostat's trial inside the dynamics: the energy before, the box and the
//! molecule centres scaled, every force group evaluated in the new box, and the trial accepted
//! (the new forces become the step's) or rejected (positions, box, pair list and forces put
//! back as they were, bit for bit).

use super::{BlowUp, Dynamics, Thermostat};
use crate::barostat::{BarostatSettings, BarostatState, MonteCarloBarostat, Trial};
use crate::evaluator::{Evaluation, ForceGroup};
use crate::units::BOLTZMANN_KJ_PER_MOL_K;
use crate::vector::Vec3;

/// A barostat with the scratch space of its trials (allocated once).
pub(super) struct BarostatRun {
    barostat: MonteCarloBarostat,
    /// The forces of a trial, by group; they become the step's when it is accepted.
    trial_groups: [Evaluation; 3],
    /// The positions before a trial.
    saved_positions: Vec<Vec3>,
}

impl BarostatRun {
    /// Whether a trial follows step `step`.
    pub(super) fn is_due(&self, step: u64) -> bool {
        self.barostat.is_due(step)
    }
}

impl Dynamics {
    /// Adds a Monte Carlo barostat at the Langevin thermostat's temperature, continuing `state`
    /// (a checkpoint's; None: a fresh start on the current box). The first trial follows the
    /// first step that is a multiple of its interval.
    pub fn with_barostat(
        mut self,
        settings: BarostatSettings,
        state: Option<BarostatState>,
    ) -> Result<Self, String> {
        if !matches!(self.settings.thermostat, Thermostat::Langevin { .. }) {
            return Err(
                "a Monte Carlo barostat samples at a temperature: it needs the Langevin thermostat"
                    .into(),
            );
        }
        let barostat = MonteCarloBarostat::new(settings, &self.evaluator.system, state)?;
        let n = self.evaluator.system.n_atoms();
        self.barostat = Some(Box::new(BarostatRun {
            barostat,
            trial_groups: std::array::from_fn(|_| Evaluation::new(n)),
            saved_positions: Vec::with_capacity(n),
        }));
        Ok(self)
    }

    /// The barostat's settings and state (what a checkpoint stores), when the run has one.
    pub fn barostat(&self) -> Option<&MonteCarloBarostat> {
        self.barostat.as_deref().map(|run| &run.barostat)
    }

    /// One trial when the barostat has one due after the step just taken.
    pub(super) fn barostat_trial_if_due(&mut self) -> Result<(), BlowUp> {
        let due =
            (self.barostat.as_deref()).is_some_and(|run| run.barostat.is_due(self.state.step));
        if !due {
            return Ok(());
        }
        let mut run = self.barostat.take().expect("a barostat is due");
        let result = self.barostat_trial(&mut run);
        self.barostat = Some(run);
        result
    }

    /// The total potential energy at the current positions, kJ/mol: the groups evaluated at
    /// this step give their energies (a trial step is an energy step, `Dynamics::evaluate_due`);
    /// under MTS the slow groups, last evaluated at an earlier step, are evaluated anew into
    /// `scratch` (OpenMM's barostat asks its context for the current energy).
    fn potential_now(&mut self, scratch: &mut [Evaluation; 3]) -> Result<f64, BlowUp> {
        let step = self.state.step;
        let mut total = 0.0;
        for (index, (group, evaluation)) in ForceGroup::ALL
            .into_iter()
            .zip(scratch.iter_mut())
            .enumerate()
        {
            if self.weight(group, step).is_some() {
                total += self.groups[index].energies.total();
                continue;
            }
            self.evaluator
                .evaluate(&self.state.positions_nm, &[group], evaluation)
                .map_err(|cause| BlowUp {
                    step,
                    atom: 0,
                    cause,
                })?;
            total += evaluation.energies.total();
        }
        Ok(total)
    }

    /// Proposes, evaluates and accepts or rejects one trial (module documentation of
    /// [`crate::barostat`]).
    fn barostat_trial(&mut self, run: &mut BarostatRun) -> Result<(), BlowUp> {
        let Thermostat::Langevin { temperature_k, .. } = self.settings.thermostat else {
            unreachable!("with_barostat requires the Langevin thermostat");
        };
        let kt_kj = BOLTZMANN_KJ_PER_MOL_K * temperature_k;
        let initial_kj = self.potential_now(&mut run.trial_groups)?;
        let old_box = self.evaluator.system.box_nm;
        let barostat = &run.barostat;
        let trial = barostat.propose(old_box, self.settings.seed, self.state.step);
        // A box narrower than two pair-list radii is never entered: the trial is rejected.
        let accepted = match self.evaluator.set_box(trial.new_box_nm) {
            Err(_) => false,
            Ok(replaced) => {
                run.saved_positions.clone_from(&self.state.positions_nm);
                let molecules = &barostat.molecules;
                molecules.scale_centres(&mut self.state.positions_nm, old_box, trial.edge_scale);
                let mut final_kj = 0.0;
                for (index, group) in ForceGroup::ALL.into_iter().enumerate() {
                    final_kj += match self.evaluator.evaluate(
                        &self.state.positions_nm,
                        &[group],
                        &mut run.trial_groups[index],
                    ) {
                        Ok(()) => run.trial_groups[index].energies.total(),
                        Err(_) => f64::NAN,
                    };
                }
                let w_kj = trial.work_kj(
                    &barostat.settings,
                    final_kj - initial_kj,
                    molecules.len(),
                    kt_kj,
                );
                let accepted = trial.accepts(w_kj, kt_kj);
                if accepted {
                    std::mem::swap(&mut self.groups, &mut run.trial_groups);
                } else {
                    std::mem::swap(&mut self.state.positions_nm, &mut run.saved_positions);
                    self.evaluator.restore_box(replaced);
                }
                accepted
            }
        };
        run.barostat
            .state
            .record(trial.box_move, accepted, Trial::volume_nm3(old_box));
        Ok(())
    }
}
