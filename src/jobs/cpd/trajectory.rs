//! The MCAP trajectory of a CPD job: decimated frames of every particle with cell and aggregate
//! labels, kept beside the checkpoint while the job runs so that a resumed job continues it.

use super::run::{CheckpointClock, advance_to};
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use crate::store::files::write_atomic;
use cpd::integrator::Simulation;
use cpd::system::ParticleState;

/// The partial trajectory kept beside the checkpoint, so that a resumed job continues it.
const PARTIAL_TRAJECTORY: &str = "trajectory.partial.mcap";
/// The finished trajectory artifact.
const TRAJECTORY: &str = "trajectory.mcap";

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

fn encode_trajectory(state: &ParticleState, frames: &[traj::Frame]) -> Result<Vec<u8>, JobError> {
    traj::write_trajectory(&topology(state), frames, &std::collections::BTreeMap::new())
        .map_err(|e| JobError::Failed(e.to_string()))
}

/// Writes the frames so far beside the checkpoint, atomically (a resumed job continues from
/// them).
fn save_partial(
    ctx: &JobContext,
    state: &ParticleState,
    frames: &[traj::Frame],
) -> Result<(), JobError> {
    if frames.is_empty() {
        return Ok(());
    }
    write_atomic(
        ctx.dir(),
        PARTIAL_TRAJECTORY,
        &encode_trajectory(state, frames)?,
    )
    .map_err(|e| JobError::Failed(format!("partial trajectory: {e}")))
}

/// The frames saved by `save_partial` up to the checkpoint's step, or none. The copy is written
/// just before the checkpoint: after a kill between the two it holds frames past the checkpoint,
/// which the resumed run records again. A job killed after writing `trajectory.mcap` (which
/// drops the copy) but before it finished resumes from that file, cut the same way.
fn load_partial(ctx: &JobContext, checkpoint_step: u64) -> Vec<traj::Frame> {
    let read = |name: &str| {
        std::fs::read(ctx.dir().join(name))
            .ok()
            .and_then(|b| traj::read_trajectory(&b).ok())
            .map(|t| t.1)
    };
    let mut frames = read(PARTIAL_TRAJECTORY)
        .or_else(|| read(TRAJECTORY))
        .unwrap_or_default();
    frames.retain(|f| f.step <= checkpoint_step);
    frames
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

/// Saves the checkpoint of a frame loop, the trajectory so far beside it.
fn save<F>(
    ctx: &JobContext,
    sim: &Simulation,
    frames: &[F],
    trajectory: &[traj::Frame],
    checkpoint: &mut CheckpointBytes<F>,
) -> Result<(), JobError> {
    save_partial(ctx, sim.state(), trajectory)?;
    Ok(ctx.save_checkpoint(&checkpoint(sim, frames)?)?)
}

/// The checkpoint of a frame loop: its bytes from the simulation and the frames so far.
pub type CheckpointBytes<'a, F> = dyn FnMut(&Simulation, &[F]) -> Result<Vec<u8>, JobError> + 'a;

/// What a frame loop leaves: the trajectory frames kept, and why it stopped early (cancelled,
/// or a blow-up) when it did. The caller writes its outputs from the frames it has either way.
pub struct FrameRun {
    pub trajectory: Vec<traj::Frame>,
    pub stopped: Option<JobError>,
}

/// The frame loop of `cpd.fusion` and `cpd.tube`, after the caller has analysed the first frame
/// (a fresh run: the trajectory starts with the current state) or restored `frames` from a
/// checkpoint (`resumed`: the trajectory continues from the copy saved beside it). Runs to step
/// `total`; checkpoints (`checkpoint` gives their bytes) as `advance_to` schedules them, each with
/// the trajectory so far. A cancel or a blow-up ends the loop with the frames analysed so far;
/// `trajectory.mcap` is written by [`write_trajectory`].
pub fn run_frames<F: Clone>(
    sim: &mut Simulation,
    ctx: &JobContext,
    schedule: &FrameSchedule,
    resumed: bool,
    frames: &mut Vec<F>,
    checkpoint: &mut CheckpointBytes<F>,
    analyse: &mut dyn FnMut(&mut Simulation) -> Result<F, JobError>,
) -> FrameRun {
    let keep = |frames: &[F]| {
        schedule.trajectory_every > 0
            && (frames.len() - 1).is_multiple_of(schedule.trajectory_every)
    };
    let mut trajectory = if resumed {
        load_partial(ctx, sim.step)
    } else if schedule.trajectory_every > 0 {
        vec![trajectory_frame(sim)]
    } else {
        Vec::new()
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
                &mut |sim| save(ctx, sim, frames, &trajectory, checkpoint),
            )?;
            frames.push(analyse(sim)?);
            if keep(frames) {
                trajectory.push(trajectory_frame(sim));
            }
            clock.save_if_due(sim, &mut |sim| {
                save(ctx, sim, frames, &trajectory, checkpoint)
            })?;
        }
        Ok(())
    };
    let stopped = frame_loop().err();
    FrameRun {
        trajectory,
        stopped,
    }
}

/// Writes `trajectory.mcap` (when there are frames). The partial copy beside the checkpoint is
/// dropped when the run is complete and kept when it `stopped` early, for its resume.
pub fn write_trajectory(
    ctx: &mut JobContext,
    state: &ParticleState,
    trajectory: &[traj::Frame],
    stopped: bool,
) -> Result<(), JobError> {
    if !trajectory.is_empty() {
        ctx.write_artifact(
            TRAJECTORY,
            "application/x-mcap",
            &encode_trajectory(state, trajectory)?,
        )?;
        if !stopped {
            let _ = std::fs::remove_file(ctx.dir().join(PARTIAL_TRAJECTORY));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::context::RunState;
    use std::sync::Arc;

    fn frame(step: u64) -> traj::Frame {
        traj::Frame {
            time: step as f64 * 1e-4,
            step,
            positions: vec![step as f32; 30],
        }
    }

    /// A resume reads the partial copy, or the finished trajectory where the job got that far,
    /// and keeps only the frames up to the checkpoint's step.
    #[test]
    fn a_resume_keeps_the_frames_up_to_the_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let mut ctx = JobContext::for_terminal(
            "run",
            dir.path().to_path_buf(),
            Arc::new(RunState::default()),
        );
        let state = cpd::scene::spherical_aggregate(1, 1);
        let frames: Vec<_> = [0, 100, 200].map(frame).into();
        save_partial(&ctx, &state, &frames).unwrap();
        let steps = |f: Vec<traj::Frame>| f.iter().map(|f| f.step).collect::<Vec<_>>();
        assert_eq!(steps(load_partial(&ctx, 150)), [0, 100]);
        // Killed after trajectory.mcap replaced the partial copy, before the job finished.
        write_trajectory(&mut ctx, &state, &frames, false).unwrap();
        assert!(!dir.path().join(PARTIAL_TRAJECTORY).exists());
        assert_eq!(steps(load_partial(&ctx, 100)), [0, 100]);
        assert_eq!(steps(load_partial(&ctx, 200)), [0, 100, 200]);
    }
}
