//! The streaming framework, after MDAnalysis's `AnalysisBase`: an observable resolves what it
//! needs against the system once ([`Observable::prepare`]), folds each frame into accumulators
//! ([`Observable::accumulate`]) and turns them into a typed result with units
//! ([`Conclude::conclude`]). One [`Pass`] over the frames feeds any set of observables: the
//! conventions of [`crate::frame`] are applied once per frame, then the observables accumulate
//! it in parallel (rayon), each in its own state, so the results do not depend on the number of
//! threads. Memory does not grow with the number of frames, except where an observable says so
//! (the thickness time series, the lipid MSD's per-atom lateral positions, the water
//! self-diffusion's per-water positions).
//!
//! ```
//! use md::pdb::PdbStructure;
//! use membrane::analysis::{Conclude, Pass};
//! use membrane::frame::FrameInput;
//! use membrane::groups::{Groups, dmpc_tip3p_groups};
//! use membrane::system::BilayerSystem;
//! use membrane::thickness::BilayerThickness;
//!
//! let pdb = PdbStructure::parse(md::structures::FS_BILAYER_PDB).unwrap();
//! let groups = Groups::resolve(&pdb, &dmpc_tip3p_groups()).unwrap();
//! let box_nm = pdb.box_nm.unwrap();
//! let positions = pdb.positions_nm();
//! let system = BilayerSystem::new(pdb, groups.get("lipid").unwrap(), "P").unwrap();
//! let mut thickness = BilayerThickness::phosphorus();
//! let mut pass = Pass::new(&system, vec![&mut thickness]).unwrap();
//! pass.add_frame(&FrameInput::new(0.0, &positions, box_nm)).unwrap();
//! drop(pass);
//! let result = thickness.conclude().unwrap();
//! assert!((3.0..4.2).contains(&result.thickness_nm.mean));
//! ```

use rayon::prelude::*;

use crate::error::AnalysisError;
use crate::frame::{BilayerFrame, FrameInput};
use crate::system::BilayerSystem;

/// The per-frame half of an observable: object safe, so a pass holds any set of them.
pub trait Observable: Send {
    /// Resolves index groups against the system and sizes the accumulators. Called once by
    /// [`Pass::new`], before any frame; calling it again starts the observable afresh.
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError>;

    /// Folds one frame into the accumulators.
    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError>;
}

/// The result half: what the accumulators mean. Callable at any point of a pass (a progress
/// report or a checkpointed partial result), it does not consume the accumulators.
pub trait Conclude {
    type Output;

    fn conclude(&self) -> Result<Self::Output, AnalysisError>;
}

/// One pass over a trajectory, frame by frame: push-style, so it runs inside a streaming
/// reader's callback (`traj::stream_frames`) or an MD run's reporter as well as over an
/// iterator ([`analyze`]).
pub struct Pass<'a> {
    system: &'a BilayerSystem,
    observables: Vec<&'a mut dyn Observable>,
    frame: BilayerFrame,
    frames: usize,
}

impl<'a> Pass<'a> {
    /// Prepares every observable against `system`.
    pub fn new(
        system: &'a BilayerSystem,
        mut observables: Vec<&'a mut dyn Observable>,
    ) -> Result<Self, AnalysisError> {
        for observable in &mut observables {
            observable.prepare(system)?;
        }
        Ok(Self {
            system,
            observables,
            frame: BilayerFrame::default(),
            frames: 0,
        })
    }

    /// A pass that goes on after `frames` frames its observables have already accumulated
    /// (restored from a checkpoint, or fed by an earlier pass): nothing is prepared again, and
    /// the next frame is frame `frames` of the pass.
    pub fn continuing(
        system: &'a BilayerSystem,
        observables: Vec<&'a mut dyn Observable>,
        frames: usize,
    ) -> Self {
        Self {
            system,
            observables,
            frame: BilayerFrame::default(),
            frames,
        }
    }

    /// Applies the frame conventions to `input` and hands the frame to every observable. An
    /// error names the frame; the first observable's error (in the order given to
    /// [`Pass::new`]) is returned when several fail.
    pub fn add_frame(&mut self, input: &FrameInput<'_>) -> Result<(), AnalysisError> {
        self.frame.fill(self.system, input, self.frames)?;
        let frame = &self.frame;
        let outcomes: Vec<Result<(), AnalysisError>> = self
            .observables
            .par_iter_mut()
            .map(|observable| observable.accumulate(frame))
            .collect();
        outcomes.into_iter().collect::<Result<(), _>>()?;
        self.frames += 1;
        Ok(())
    }

    /// Frames accumulated so far.
    pub fn frames(&self) -> usize {
        self.frames
    }
}

/// Runs one pass over `frames`; returns the number of frames.
pub fn analyze<'a, 'f>(
    system: &'a BilayerSystem,
    frames: impl IntoIterator<Item = FrameInput<'f>>,
    observables: Vec<&'a mut dyn Observable>,
) -> Result<usize, AnalysisError> {
    let mut pass = Pass::new(system, observables)?;
    for frame in frames {
        pass.add_frame(&frame)?;
    }
    Ok(pass.frames())
}

/// Runs one pass over an MCAP trajectory of this engine (`traj`), streamed chunk by chunk, with
/// the fixed box `box_nm` (md.run is NVT and its frames carry no box). The trajectory must hold
/// every atom of the structure in order (`Topology::particle` = 0, 1, …, N − 1): a frame with
/// another atom count stops the pass at that frame, and a topology that lists other particles
/// is refused after the pass. Returns the number of frames.
pub fn analyze_mcap<'a, R: std::io::Read>(
    system: &'a BilayerSystem,
    source: R,
    box_nm: [f64; 3],
    observables: Vec<&'a mut dyn Observable>,
) -> Result<usize, AnalysisError> {
    let mut pass = Pass::new(system, observables)?;
    let mut failure = None;
    let read = traj::stream_frames(source, usize::MAX, |frame| {
        pass.add_frame(&FrameInput::from_traj(&frame, box_nm))
            .map_err(|e| {
                let message = e.to_string();
                failure = Some(e);
                traj::TrajError::Format(message)
            })
    });
    if let Some(e) = failure {
        return Err(e);
    }
    let (topology, frames) = read.map_err(|e| AnalysisError::Trajectory(e.to_string()))?;
    let n = system.n_atoms();
    let all_atoms = topology.particle.len() == n
        && topology
            .particle
            .iter()
            .enumerate()
            .all(|(i, &p)| p as usize == i);
    if !all_atoms {
        return Err(AnalysisError::Trajectory(format!(
            "the trajectory stores {} particles, not the structure's {n} atoms in order; \
             analyse a trajectory of all atoms",
            topology.particle.len()
        )));
    }
    Ok(frames)
}
