//! The MCAP trajectory of a CPD job: decimated frames of every particle with cell and aggregate
//! labels, kept beside the checkpoint while the job runs so that a resumed job continues it.

use crate::jobs::kind::JobError;
use cpd::integrator::Simulation;
use cpd::system::ParticleState;

/// The partial trajectory kept beside the checkpoint, so that a resumed job continues it.
pub const PARTIAL_TRAJECTORY: &str = "trajectory.partial.mcap";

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

pub fn trajectory_frame(sim: &Simulation) -> traj::Frame {
    let st = &sim.state;
    let positions = (0..st.len())
        .flat_map(|i| [st.x[i] as f32, st.y[i] as f32, st.z[i] as f32])
        .collect();
    traj::Frame {
        time: sim.time(),
        step: sim.step,
        positions,
    }
}

pub fn encode_trajectory(
    state: &ParticleState,
    frames: &[traj::Frame],
) -> Result<Vec<u8>, JobError> {
    traj::write_trajectory(&topology(state), frames, &std::collections::BTreeMap::new())
        .map_err(|e| JobError::Failed(e.to_string()))
}

/// Writes the frames so far beside the checkpoint (a resumed job continues from them).
pub fn save_partial(
    path: &std::path::Path,
    state: &ParticleState,
    frames: &[traj::Frame],
) -> Result<(), JobError> {
    if frames.is_empty() {
        return Ok(());
    }
    std::fs::write(path, encode_trajectory(state, frames)?)
        .map_err(|e| JobError::Failed(format!("partial trajectory: {e}")))
}

/// The frames saved by `save_partial`, or none.
pub fn load_partial(path: &std::path::Path) -> Vec<traj::Frame> {
    std::fs::read(path)
        .ok()
        .and_then(|b| traj::read_trajectory(&b).ok())
        .map(|t| t.1)
        .unwrap_or_default()
}
