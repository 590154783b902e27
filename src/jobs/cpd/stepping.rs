//! Running a CPD simulation inside a job: steps in blocks with progress, cancellation within a
//! fraction of a second, and checkpoints at the job's wall-clock interval (30 s by default).

use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use cpd::integrator::{RunError, Simulation};
use std::time::{Duration, Instant};

/// When a running job saves its checkpoint: `every` of wall time after `last`.
pub struct CheckpointClock {
    every: Duration,
    last: Instant,
}

impl CheckpointClock {
    pub fn new(every: Duration) -> Self {
        CheckpointClock {
            every,
            last: Instant::now(),
        }
    }

    /// Calls `save` when the interval has passed since the last checkpoint.
    pub fn save_if_due(
        &mut self,
        sim: &Simulation,
        save: &mut dyn FnMut(&Simulation) -> Result<(), JobError>,
    ) -> Result<(), JobError> {
        if self.last.elapsed() >= self.every {
            save(sim)?;
            self.last = Instant::now();
        }
        Ok(())
    }
}

/// Steps per block between progress reports and cancellation checks.
pub const BLOCK: u64 = 500;

impl From<RunError> for JobError {
    fn from(err: RunError) -> Self {
        match err {
            RunError::Cancelled { .. } => JobError::Cancelled,
            RunError::BlowUp { .. } => JobError::Failed(err.to_string()),
        }
    }
}

/// Advances `sim` to step `until`, reporting progress `from + span·(step/total)` (the job's
/// whole run, also across the frame blocks and after a resume), and calling `checkpoint` whenever
/// the clock's interval has passed, except at `until` itself: the caller analyses that step
/// first (a checkpoint there would resume past the analysis and lose it), then checkpoints
/// with [`CheckpointClock::save_if_due`].
pub fn advance_to(
    sim: &mut Simulation,
    until: u64,
    ctx: &JobContext,
    (from, span, total): (f64, f64, u64),
    clock: &mut CheckpointClock,
    checkpoint: &mut dyn FnMut(&Simulation) -> Result<(), JobError>,
) -> Result<(), JobError> {
    let cancelled = || ctx.is_cancelled();
    while sim.step < until {
        let block = BLOCK.min(until - sim.step);
        sim.run(block, &cancelled, 1)?;
        let done = sim.step as f64 / total.max(1) as f64;
        ctx.progress(from + span * done.min(1.0));
        if sim.step < until {
            clock.save_if_due(sim, checkpoint)?;
        }
    }
    Ok(())
}

/// Projects positions onto the plane spanned by `axis` and `perp` through `origin`, keeping the
/// slab |w| < `half_width` along the third direction.
pub fn slab_projection(
    positions: &[[f64; 3]],
    labels: &[u8],
    (origin, axis, perp): ([f64; 3], [f64; 3], [f64; 3]),
    half_width: f64,
) -> Vec<([f64; 2], u8)> {
    let normal = [
        axis[1] * perp[2] - axis[2] * perp[1],
        axis[2] * perp[0] - axis[0] * perp[2],
        axis[0] * perp[1] - axis[1] * perp[0],
    ];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    positions
        .iter()
        .zip(labels)
        .filter_map(|(p, &l)| {
            let d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
            (dot(d, normal).abs() < half_width).then(|| ([dot(d, axis), dot(d, perp)], l))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::context::RunState;
    use cpd::integrator::IntegratorSettings;
    use cpd::params::ModelParameters;
    use std::sync::Arc;

    /// With checkpoints due after every block, they come at every block end but the last: the
    /// step the caller analyses next is never one a resume would start from.
    #[test]
    fn no_checkpoint_at_the_step_the_caller_analyses() {
        let dir = tempfile::tempdir().unwrap();
        let ctx = JobContext::for_terminal(
            "run",
            dir.path().to_path_buf(),
            Arc::new(RunState::default()),
        );
        let mut sim = Simulation::new(
            cpd::scene::spherical_aggregate(10, 1),
            ModelParameters::default(),
            IntegratorSettings::default(),
            1,
            0,
        );
        let mut clock = CheckpointClock::new(Duration::ZERO);
        let mut saved = Vec::new();
        let until = 3 * BLOCK;
        advance_to(
            &mut sim,
            until,
            &ctx,
            (0.0, 1.0, until),
            &mut clock,
            &mut |sim| {
                saved.push(sim.step);
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(saved, [BLOCK, 2 * BLOCK]);
        clock
            .save_if_due(&sim, &mut |sim| {
                saved.push(sim.step);
                Ok(())
            })
            .unwrap();
        assert_eq!(saved, [BLOCK, 2 * BLOCK, until]);
    }
}
