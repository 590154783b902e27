//! The final state of an `md.run` (`final_state.json`), and where a chained run starts: another
//! job's final state (the dynamics continue) or one of its trajectory frames (new velocities).
//! This is how the thesis's sequence is expressed: a run, SP14 from its frame at 100 ns, the
//! drain from SP14's end, SP9 from the drain's end.

use md::vector::Vec3;
use serde::{Deserialize, Serialize};

use crate::jobs::artifacts::FINAL_STATE;
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;

/// Everything that continues a run bit for bit: the step (the Langevin noise is a function of
/// seed, step and atom), the box, positions, velocities, the pair list's reference positions
/// and a barostat's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinalState {
    pub step: u64,
    pub time_ps: f64,
    pub timestep_ps: f64,
    /// The seed of the run's velocities and noise.
    pub seed: u64,
    /// Orthorhombic box edges at the end, nm (a barostat's last box).
    pub box_nm: [f64; 3],
    pub positions_nm: Vec<Vec3>,
    pub velocities_nm_per_ps: Vec<Vec3>,
    /// Positions at the last pair-list build: restoring them gives the same forces bit for bit.
    pub pair_list_reference: Option<Vec<Vec3>>,
    /// A scheduled pair list's steps and prune positions (runs with a Verlet-buffer tolerance).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pair_list_schedule: Option<md::evaluator::PairListSchedule>,
    /// The positions the run's restraints and coordinate selections referred to (where its
    /// chain started): a run continuing this state refers to them too, so that it is one
    /// longer run.
    pub reference_positions_nm: Vec<Vec3>,
    /// The barostat's steps and counters, when the run had one: a run continuing this state
    /// with a barostat goes on with them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub barostat: Option<Box<md::barostat::BarostatState>>,
}

/// Where a chained run starts.
pub enum Start {
    /// The source job's final state: positions, velocities, step.
    Continue(FinalState),
    /// Positions from a trajectory frame (nm); velocities are drawn anew.
    Positions(Vec<Vec3>),
}

/// Reads what job `id` left for a run to start from: its final state, or frame `frame` of its
/// trajectory (which must hold all `atoms` atoms, in order).
pub fn start_from(
    ctx: &JobContext,
    id: &str,
    frame: Option<usize>,
    atoms: usize,
) -> Result<Start, JobError> {
    let (_, dir) = ctx.finished_job("structure.job", id)?;
    match frame {
        None => {
            let bytes = std::fs::read(dir.join(FINAL_STATE)).map_err(|e| {
                JobError::Failed(format!("structure.job: job {id} has no {FINAL_STATE}: {e}"))
            })?;
            let state: FinalState = serde_json::from_slice(&bytes).map_err(|e| {
                JobError::Failed(format!("structure.job: {FINAL_STATE} of job {id}: {e}"))
            })?;
            if state.positions_nm.len() != atoms
                || state.velocities_nm_per_ps.len() != atoms
                || state.reference_positions_nm.len() != atoms
            {
                return Err(JobError::Failed(format!(
                    "structure.job: the final state of job {id} has {} atoms; its structure {atoms}",
                    state.positions_nm.len()
                )));
            }
            Ok(Start::Continue(state))
        }
        Some(k) => {
            let file =
                std::fs::File::open(dir.join(crate::jobs::trajectory::MCAP)).map_err(|e| {
                    JobError::Failed(format!("structure.frame: job {id} has no trajectory: {e}"))
                })?;
            let mut wanted = None;
            let mut index = 0;
            let (topology, read) = traj::stream_frames(std::io::BufReader::new(file), k + 1, |f| {
                if index == k {
                    wanted = Some(f);
                }
                index += 1;
                Ok(())
            })
            .map_err(|e| JobError::Failed(format!("structure.frame: job {id}: {e}")))?;
            let all_atoms = topology.particle.len() == atoms
                && topology
                    .particle
                    .iter()
                    .enumerate()
                    .all(|(i, &p)| p as usize == i);
            if !all_atoms {
                return Err(JobError::Failed(format!(
                    "structure.frame: the trajectory of job {id} stores {} of the {atoms} atoms; \
                     a run starts only from frames of every atom (trajectory.selection \"all\")",
                    topology.particle.len()
                )));
            }
            let frame = wanted.ok_or_else(|| {
                JobError::Failed(format!(
                    "structure.frame: job {id} has {read} frames; there is no frame {k}"
                ))
            })?;
            Ok(Start::Positions(
                frame
                    .positions
                    .chunks_exact(3)
                    .map(|p| [p[0], p[1], p[2]].map(f64::from))
                    .collect(),
            ))
        }
    }
}
