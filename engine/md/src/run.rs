//! The run loop: advances a [`Dynamics`] to a target step and calls each reporter on its own
//! schedule (thermodynamic series, trajectory frames, checkpoints), in the manner of OpenMM's
//! reporters. Progress and cancel go through a [`RunControl`]; a reporter's error or a control's
//! refusal ends the run with the caller's own error type `E`, a blow-up with [`BlowUp`].

use std::time::{Duration, Instant};

use crate::integrator::{BlowUp, Dynamics};

/// When a reporter is called.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Schedule {
    /// At every step that is a multiple of this many steps (0: never).
    EverySteps(u64),
    /// At the first poll after this much wall time has passed since its last report (or since
    /// the run started), but never at the run's target step: the caller concludes the run there
    /// and a checkpoint at that step would resume past its conclusion.
    EveryWallTime(Duration),
}

/// Something the run calls at the steps its schedule names, after the step's dynamics.
/// Reporters due at the same step are called in the order they were given.
pub trait Reporter<E> {
    fn schedule(&self) -> Schedule;
    fn report(&mut self, dynamics: &Dynamics) -> Result<(), E>;
}

/// Progress and cancel of a run.
pub trait RunControl<E> {
    /// Steps between polls (at least 1).
    fn poll_interval_steps(&self) -> u64 {
        10
    }
    /// Called before the steps that are multiples of the poll interval: reports progress, and
    /// an `Err` (a cancel) stops the run before the step.
    fn poll(&mut self, dynamics: &Dynamics) -> Result<(), E>;
    /// Called after every step, before the reporters of the step reached: a change of the
    /// model there (md.run's next segment, [`Dynamics::replace_external`]) is what they see.
    fn after_step(&mut self, _dynamics: &mut Dynamics) -> Result<(), E> {
        Ok(())
    }
}

/// Why a run ended before its target step.
#[derive(Debug)]
pub enum RunStop<E> {
    BlowUp(BlowUp),
    /// A reporter or the control stopped it.
    Stopped(E),
}

impl Dynamics {
    /// Steps until `end_step`, calling the reporters on their schedules.
    pub fn run_until<E>(
        &mut self,
        end_step: u64,
        reporters: &mut [&mut dyn Reporter<E>],
        control: &mut dyn RunControl<E>,
    ) -> Result<(), RunStop<E>> {
        let poll = control.poll_interval_steps().max(1);
        let mut last_report = vec![Instant::now(); reporters.len()];
        while self.state.step < end_step {
            if self.state.step.is_multiple_of(poll) {
                control.poll(self).map_err(RunStop::Stopped)?;
            }
            self.step().map_err(RunStop::BlowUp)?;
            control.after_step(self).map_err(RunStop::Stopped)?;
            let step = self.state.step;
            let at_poll = step.is_multiple_of(poll) && step < end_step;
            for (reporter, last) in reporters.iter_mut().zip(&mut last_report) {
                let due = match reporter.schedule() {
                    Schedule::EverySteps(every) => every > 0 && step.is_multiple_of(every),
                    Schedule::EveryWallTime(every) => at_poll && last.elapsed() >= every,
                };
                if due {
                    reporter.report(self).map_err(RunStop::Stopped)?;
                    *last = Instant::now();
                }
            }
        }
        Ok(())
    }
}
