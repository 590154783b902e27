//! The frame loop of the CPD fusion kinds and their MCAP trajectory: decimated frames of every
//! particle with cell and aggregate labels, streamed to `trajectory.mcap` as they are taken
//! (`jobs::trajectory`), so that a resumed job continues the file from its checkpoint's frames.

use super::stepping::{Checkpoints, JobProgress};
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use crate::jobs::trajectory::TrajectoryFiles;
use cpd::integrator::Simulation;
use cpd::run::{Reporter, Schedule};
use cpd::system::ParticleState;
use std::cell::RefCell;

fn topology(state: &ParticleState) -> traj::Topology {
    particle_topology(&state.particle_aggregates())
}

/// The topology of CPD particles in cell order (ten per cell) with their aggregate labels.
pub(super) fn particle_topology(aggregates: &[u8]) -> traj::Topology {
    let n = aggregates.len();
    traj::Topology {
        description: "CPD particles; positions in sigma_intra, time in T".into(),
        particle: (0..n as u32).collect(),
        labels: std::collections::BTreeMap::from([
            ("cell".to_string(), (0..n as u32).map(|i| i / 10).collect()),
            (
                "aggregate".to_string(),
                aggregates.iter().map(|&a| a as u32).collect(),
            ),
        ]),
    }
}

fn trajectory_frame(sim: &Simulation) -> traj::Frame {
    let st = sim.state();
    let positions = (0..st.len())
        .flat_map(|i| [st.x[i] as f32, st.y[i] as f32, st.z[i] as f32])
        .collect();
    traj::Frame {
        time: sim.time(),
        step: sim.step,
        positions,
    }
}

/// How a CPD job samples its run: a frame analysed at every multiple of `frame_steps` up to step `total`,
/// every `trajectory_every`-th of them kept in the trajectory (0: none).
pub struct FrameSchedule {
    pub frame_steps: u64,
    pub total: u64,
    pub trajectory_every: usize,
    /// Wall-clock time between checkpoints.
    pub checkpoint_every: std::time::Duration,
}

impl FrameSchedule {
    /// A run of `time` (CPD time units) in steps of `time_step`, a frame every
    /// `frame_interval` (at least one step).
    pub fn new(
        time: f64,
        frame_interval: f64,
        time_step: f64,
        trajectory_every: usize,
        checkpoint_interval_s: f64,
    ) -> Self {
        Self {
            frame_steps: ((frame_interval / time_step).round() as u64).max(1),
            total: (time / time_step).round() as u64,
            trajectory_every,
            checkpoint_every: std::time::Duration::from_secs_f64(checkpoint_interval_s),
        }
    }

    /// The step of the run's last analysed frame.
    pub fn last_frame_step(&self) -> u64 {
        self.total / self.frame_steps * self.frame_steps
    }
}

/// Trajectory frames among the first `analysed` analysed frames: the first, then every
/// `trajectory_every`-th.
fn kept_frames(analysed: usize, trajectory_every: usize) -> usize {
    if trajectory_every == 0 || analysed == 0 {
        0
    } else {
        (analysed - 1) / trajectory_every + 1
    }
}

/// The checkpoint of a frame loop: its bytes from the simulation and the frames so far.
pub type CheckpointBytes<'a, F> = dyn FnMut(&Simulation, &[F]) -> Result<Vec<u8>, JobError> + 'a;

/// What a frame loop leaves: the trajectory files (when the job keeps one), and why it stopped
/// early (cancelled, or a blow-up) when it did. The caller writes its outputs from the frames
/// it has either way.
pub struct FrameRun {
    pub trajectory: Option<TrajectoryFiles>,
    pub stopped: Option<JobError>,
}

/// The analysed frames of a run and its trajectory: what the analysis reporter appends to and
/// the checkpoint records.
struct FrameOutputs<'a, F> {
    frames: &'a mut Vec<F>,
    trajectory: Option<TrajectoryFiles>,
}

/// Analyses a frame every `every_steps`, keeping the first and every `trajectory_every`-th
/// analysed frame in the trajectory.
struct FrameAnalysis<'a, 'o, F> {
    every_steps: u64,
    trajectory_every: usize,
    outputs: &'o RefCell<FrameOutputs<'a, F>>,
    analyse: &'o mut dyn FnMut(&mut Simulation) -> Result<F, JobError>,
}

impl<F> Reporter<JobError> for FrameAnalysis<'_, '_, F> {
    fn schedule(&self) -> Schedule {
        Schedule::EverySteps(self.every_steps)
    }
    fn report(&mut self, sim: &mut Simulation) -> Result<(), JobError> {
        let frame = (self.analyse)(sim)?;
        let mut outputs = self.outputs.borrow_mut();
        outputs.frames.push(frame);
        let analysed = outputs.frames.len();
        if let Some(t) = &mut outputs.trajectory
            && (analysed - 1).is_multiple_of(self.trajectory_every)
        {
            t.append(&trajectory_frame(sim))?;
        }
        Ok(())
    }
}

/// The frame loop of `cpd.fusion` and `cpd.tube`, after the caller has analysed the first frame
/// (a fresh run: the trajectory starts with the current state) or restored `frames` from a
/// checkpoint (`resumed`: the trajectory continues from the frames it held then). Runs to step
/// `total`, checkpointing (`checkpoint` gives the bytes) on the schedule's wall-clock interval
/// after making the trajectory so far durable. A cancel or a blow-up ends the loop with the
/// frames analysed so far; a trajectory that cannot be opened or continued fails the job
/// before it runs.
pub fn run_frames<F: Clone>(
    sim: &mut Simulation,
    ctx: &JobContext,
    schedule: &FrameSchedule,
    resumed: bool,
    frames: &mut Vec<F>,
    checkpoint: &mut CheckpointBytes<F>,
    analyse: &mut dyn FnMut(&mut Simulation) -> Result<F, JobError>,
) -> Result<FrameRun, JobError> {
    let trajectory = if schedule.trajectory_every == 0 {
        None
    } else if resumed {
        let kept = kept_frames(frames.len(), schedule.trajectory_every);
        Some(TrajectoryFiles::resume(
            ctx.dir(),
            &topology(sim.state()),
            None,
            kept,
        )?)
    } else {
        let mut files = TrajectoryFiles::create(ctx.dir(), &topology(sim.state()), None)?;
        files.append(&trajectory_frame(sim))?;
        Some(files)
    };
    let outputs = RefCell::new(FrameOutputs { frames, trajectory });
    let mut analysis = FrameAnalysis {
        every_steps: schedule.frame_steps,
        trajectory_every: schedule.trajectory_every,
        outputs: &outputs,
        analyse,
    };
    let mut checkpoints = Checkpoints {
        every: schedule.checkpoint_every,
        save: |sim: &Simulation| {
            let mut outputs = outputs.borrow_mut();
            if let Some(t) = &mut outputs.trajectory {
                t.sync()?;
            }
            Ok(ctx.save_checkpoint(&checkpoint(sim, outputs.frames)?)?)
        },
    };
    let mut control = JobProgress {
        ctx,
        from: 0.1,
        span: 0.85,
        total: schedule.total,
    };
    let stopped = sim
        .run_until(
            schedule.total,
            &mut [&mut analysis, &mut checkpoints],
            &mut control,
        )
        .err()
        .map(JobError::from);
    Ok(FrameRun {
        trajectory: outputs.into_inner().trajectory,
        stopped,
    })
}

/// Completes `trajectory.mcap` (when the job keeps one) and registers it; a job that stopped
/// early completes it too, with its frames so far.
pub fn write_trajectory(
    ctx: &mut JobContext,
    trajectory: Option<TrajectoryFiles>,
) -> Result<usize, JobError> {
    match trajectory {
        Some(t) => {
            let frames = t.frames();
            t.finish(ctx)?;
            Ok(frames)
        }
        None => Ok(0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_and_every_nth_analysed_frame_is_kept() {
        assert_eq!(kept_frames(0, 2), 0);
        assert_eq!(kept_frames(1, 2), 1);
        assert_eq!(kept_frames(2, 2), 1);
        assert_eq!(kept_frames(3, 2), 2);
        assert_eq!(kept_frames(7, 2), 4);
        assert_eq!(kept_frames(7, 0), 0);
        assert_eq!(kept_frames(7, 1), 7);
    }
}
