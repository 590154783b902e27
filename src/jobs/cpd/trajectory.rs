//! The frame loop of the CPD fusion kinds and their MCAP trajectory: decimated frames of every
//! particle with cell and aggregate labels, streamed to `trajectory.mcap` as they are taken
//! (`jobs::trajectory`), so that a resumed job continues the file from its checkpoint's frames.

use super::stepping::{CheckpointClock, advance_to};
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use crate::jobs::trajectory::TrajectoryFiles;
use cpd::integrator::Simulation;
use cpd::system::ParticleState;

fn topology(state: &ParticleState) -> traj::Topology {
    let n = state.len();
    traj::Topology {
        description: "CPD particles; positions in sigma_intra, time in T".into(),
        particle: (0..n as u32).collect(),
        labels: std::collections::BTreeMap::from([
            ("cell".to_string(), (0..n as u32).map(|i| i / 10).collect()),
            (
                "aggregate".to_string(),
                state
                    .particle_aggregates()
                    .iter()
                    .map(|&a| a as u32)
                    .collect(),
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

/// How a CPD job samples its run: a frame analysed every `frame_steps` up to step `total`,
/// every `trajectory_every`-th of them kept in the trajectory (0: none).
pub struct FrameSchedule {
    pub frame_steps: u64,
    pub total: u64,
    pub trajectory_every: usize,
    /// Wall-clock time between checkpoints.
    pub checkpoint_every: std::time::Duration,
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

/// Saves the checkpoint of a frame loop, after making the trajectory so far durable.
fn save<F>(
    ctx: &JobContext,
    sim: &Simulation,
    frames: &[F],
    trajectory: &mut Option<TrajectoryFiles>,
    checkpoint: &mut CheckpointBytes<F>,
) -> Result<(), JobError> {
    if let Some(t) = trajectory {
        t.sync()?;
    }
    Ok(ctx.save_checkpoint(&checkpoint(sim, frames)?)?)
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

/// The frame loop of `cpd.fusion` and `cpd.tube`, after the caller has analysed the first frame
/// (a fresh run: the trajectory starts with the current state) or restored `frames` from a
/// checkpoint (`resumed`: the trajectory continues from the frames it held then). Runs to step
/// `total`; checkpoints (`checkpoint` gives their bytes) as `advance_to` schedules them. A
/// cancel or a blow-up ends the loop with the frames analysed so far; a trajectory that cannot
/// be opened or continued fails the job before it runs.
pub fn run_frames<F: Clone>(
    sim: &mut Simulation,
    ctx: &JobContext,
    schedule: &FrameSchedule,
    resumed: bool,
    frames: &mut Vec<F>,
    checkpoint: &mut CheckpointBytes<F>,
    analyse: &mut dyn FnMut(&mut Simulation) -> Result<F, JobError>,
) -> Result<FrameRun, JobError> {
    let keep = |frames: &[F]| {
        schedule.trajectory_every > 0
            && (frames.len() - 1).is_multiple_of(schedule.trajectory_every)
    };
    let mut trajectory = if schedule.trajectory_every == 0 {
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
    let mut clock = CheckpointClock::new(schedule.checkpoint_every);
    let mut frame_loop = || -> Result<(), JobError> {
        while sim.step < schedule.total {
            let until =
                ((sim.step / schedule.frame_steps + 1) * schedule.frame_steps).min(schedule.total);
            advance_to(
                sim,
                until,
                ctx,
                (0.1, 0.85, schedule.total),
                &mut clock,
                &mut |sim| save(ctx, sim, frames, &mut trajectory, checkpoint),
            )?;
            frames.push(analyse(sim)?);
            if keep(frames)
                && let Some(t) = &mut trajectory
            {
                t.append(&trajectory_frame(sim))?;
            }
            clock.save_if_due(sim, &mut |sim| {
                save(ctx, sim, frames, &mut trajectory, checkpoint)
            })?;
        }
        Ok(())
    };
    let stopped = frame_loop().err();
    Ok(FrameRun {
        trajectory,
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
