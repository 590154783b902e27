//! Streamed trajectory output shared by the CPD and MD kinds: `trajectory.mcap` (and, for MD,
//! `trajectory.dcd`) written frame by frame as the engine produces them, so memory does not
//! grow with the number of frames and a checkpoint costs an fsync, not a re-encoding.
//!
//! A checkpoint records [`TrajectoryFiles::frames`] after [`TrajectoryFiles::sync`]; after a
//! kill, a cancel or a failure each file holds at least those frames, readable as they stand
//! (the MCAP up to its last whole frame, the DCD with its frame count patched per frame). A
//! resume continues from exactly those frames ([`TrajectoryFiles::resume`]): the DCD is cut
//! after them, the MCAP's first frames are copied into a fresh file (the MCAP writer cannot
//! append to a file it did not start), and the finished files are the bytes of a run that
//! never stopped. A file that holds fewer frames than its checkpoint fails the resume with
//! the counts, never silently losing frames.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufReader, BufWriter};
use std::path::Path;

use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use traj::dcd::DcdWriter;
use traj::{Frame, Topology, TrajectoryWriter};

/// The MCAP trajectory's artifact name and content type.
pub const MCAP: &str = "trajectory.mcap";
const MCAP_TYPE: &str = "application/x-mcap";
/// The DCD trajectory's artifact name and content type.
pub const DCD: &str = "trajectory.dcd";
const DCD_TYPE: &str = "application/x-dcd";

/// What a DCD needs beyond the frames: atoms, time step and frame spacing in steps, the step
/// of frame 0 and the (orthorhombic) box of its first frames ([`TrajectoryFiles::set_unit_cell`]
/// changes it).
#[derive(Debug, Clone, Copy)]
pub struct DcdLayout {
    pub atoms: usize,
    pub timestep_ps: f64,
    pub frame_steps: u64,
    pub first_step: u64,
    pub box_nm: [f64; 3],
}

/// The trajectory files of one job, open for appending.
pub struct TrajectoryFiles {
    mcap: TrajectoryWriter<BufWriter<File>>,
    /// A second handle on the MCAP file, to make it durable.
    mcap_file: File,
    dcd: Option<(DcdWriter<File>, [f64; 3])>,
}

fn io_failure(what: &str, e: impl std::fmt::Display) -> JobError {
    JobError::Failed(format!("{what}: {e}"))
}

fn open_mcap(
    path: &Path,
    topology: &Topology,
) -> Result<(TrajectoryWriter<BufWriter<File>>, File), JobError> {
    let file = File::create(path).map_err(|e| io_failure("creating the trajectory", e))?;
    let handle = file
        .try_clone()
        .map_err(|e| io_failure("opening the trajectory", e))?;
    let writer = TrajectoryWriter::new(BufWriter::new(file), topology, &BTreeMap::new())
        .map_err(|e| io_failure("writing the trajectory", e))?;
    Ok((writer, handle))
}

impl TrajectoryFiles {
    /// Starts the files of a fresh run in `dir` (replacing any).
    pub fn create(
        dir: &Path,
        topology: &Topology,
        dcd: Option<DcdLayout>,
    ) -> Result<Self, JobError> {
        let (mcap, mcap_file) = open_mcap(&dir.join(MCAP), topology)?;
        let dcd = match dcd {
            Some(d) => {
                let file = File::create(dir.join(DCD)).map_err(|e| io_failure("DCD", e))?;
                let writer =
                    DcdWriter::new(file, d.atoms, d.timestep_ps, d.frame_steps, d.first_step)
                        .map_err(|e| io_failure("DCD", e))?;
                Some((writer, d.box_nm))
            }
            None => None,
        };
        Ok(TrajectoryFiles {
            mcap,
            mcap_file,
            dcd,
        })
    }

    /// Continues the files of a run whose checkpoint recorded `frames` frames.
    pub fn resume(
        dir: &Path,
        topology: &Topology,
        dcd: Option<DcdLayout>,
        frames: usize,
    ) -> Result<Self, JobError> {
        let damaged = |what: &str, e: &dyn std::fmt::Display| {
            JobError::Failed(format!(
                "cannot resume: {what} in {}: {e} (delete the job and run it again)",
                dir.display()
            ))
        };
        let old = File::open(dir.join(MCAP)).map_err(|e| damaged(MCAP, &e))?;
        let copy = dir.join(format!("{MCAP}.resuming"));
        let (mut mcap, mcap_file) = open_mcap(&copy, topology)?;
        let mut copy_error = None;
        let (stored, read) = traj::stream_frames(BufReader::new(old), frames, |frame| {
            mcap.write_frame(&frame).inspect_err(|e| {
                copy_error = Some(e.to_string());
            })
        })
        .map_err(|e| damaged(MCAP, &e))?;
        if let Some(e) = copy_error {
            return Err(io_failure("copying the trajectory", e));
        }
        if stored != *topology {
            return Err(damaged(MCAP, &"its topology is not this run's"));
        }
        if read < frames {
            return Err(damaged(
                MCAP,
                &format!("it holds {read} readable frames; the checkpoint needs {frames}"),
            ));
        }
        std::fs::rename(&copy, dir.join(MCAP)).map_err(|e| io_failure("trajectory", e))?;
        let dcd = match dcd {
            Some(d) => {
                let file = OpenOptions::new()
                    .read(true)
                    .write(true)
                    .open(dir.join(DCD))
                    .map_err(|e| damaged(DCD, &e))?;
                let writer = DcdWriter::resume(
                    file,
                    d.atoms,
                    d.timestep_ps,
                    d.frame_steps,
                    d.first_step,
                    frames,
                )
                .map_err(|e| damaged(DCD, &e))?;
                Some((writer, d.box_nm))
            }
            None => None,
        };
        Ok(TrajectoryFiles {
            mcap,
            mcap_file,
            dcd,
        })
    }

    /// The box the DCD's next frames record (a barostat changes it; the MCAP frames carry no
    /// box).
    pub fn set_unit_cell(&mut self, box_nm: [f64; 3]) {
        if let Some((_, cell)) = &mut self.dcd {
            *cell = box_nm;
        }
    }

    /// Appends a frame to every file.
    pub fn append(&mut self, frame: &Frame) -> Result<(), JobError> {
        self.mcap
            .write_frame(frame)
            .map_err(|e| io_failure("writing the trajectory", e))?;
        if let Some((dcd, box_nm)) = &mut self.dcd {
            dcd.write_frame_f32(&frame.positions, *box_nm)
                .map_err(|e| io_failure("writing the DCD", e))?;
        }
        Ok(())
    }

    /// Frames in the files.
    pub fn frames(&self) -> usize {
        self.mcap.frames()
    }

    /// Makes every frame written so far durable: call before a checkpoint records
    /// [`TrajectoryFiles::frames`].
    pub fn sync(&mut self) -> Result<(), JobError> {
        self.mcap_file
            .sync_data()
            .map_err(|e| io_failure("trajectory", e))?;
        if let Some((dcd, _)) = &self.dcd {
            dcd.sink().sync_data().map_err(|e| io_failure("DCD", e))?;
        }
        Ok(())
    }

    /// Completes the files (the MCAP's summary and footer) and registers them as artifacts.
    /// A run that stopped early finishes its files too: they hold its frames so far, and a
    /// resume continues from its checkpoint's frames.
    pub fn finish(self, ctx: &mut JobContext) -> Result<(), JobError> {
        self.mcap
            .finish()
            .map_err(|e| io_failure("finishing the trajectory", e))?;
        self.mcap_file
            .sync_data()
            .map_err(|e| io_failure("trajectory", e))?;
        ctx.register_file_artifact(MCAP, MCAP_TYPE)?;
        if let Some((dcd, _)) = self.dcd {
            let file = dcd.finish().map_err(|e| io_failure("DCD", e))?;
            file.sync_data().map_err(|e| io_failure("DCD", e))?;
            ctx.register_file_artifact(DCD, DCD_TYPE)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::context::RunState;
    use std::sync::Arc;

    fn topology() -> Topology {
        Topology {
            description: "test".into(),
            particle: vec![0, 1],
            labels: BTreeMap::new(),
        }
    }

    fn frame(k: u64) -> Frame {
        Frame {
            time: k as f64,
            step: 10 * k,
            positions: (0..6).map(|i| (i as u64 * k) as f32 * 0.1).collect(),
        }
    }

    fn layout() -> Option<DcdLayout> {
        Some(DcdLayout {
            atoms: 2,
            timestep_ps: 0.001,
            frame_steps: 10,
            first_step: 0,
            box_nm: [2.0, 2.0, 2.0],
        })
    }

    /// A run checkpointed at 3 frames that wrote 2 more before it was killed resumes to the
    /// bytes of an uninterrupted run; a resume asking for more frames than the files hold
    /// fails naming the counts.
    #[test]
    fn a_resume_continues_to_the_bytes_of_an_uninterrupted_run() {
        let straight = tempfile::tempdir().unwrap();
        let mut files = TrajectoryFiles::create(straight.path(), &topology(), layout()).unwrap();
        let state = Arc::new(RunState::default());
        let mut ctx = JobContext::for_terminal("run", straight.path().into(), state.clone());
        for k in 0..6 {
            files.append(&frame(k)).unwrap();
        }
        files.finish(&mut ctx).unwrap();
        assert_eq!(ctx.artifacts(), [MCAP, DCD]);

        let stopped = tempfile::tempdir().unwrap();
        let mut files = TrajectoryFiles::create(stopped.path(), &topology(), layout()).unwrap();
        for k in 0..5 {
            files.append(&frame(k)).unwrap();
            if k == 2 {
                files.sync().unwrap();
            }
        }
        // Killed: no finish.
        std::mem::forget(files);
        let err = TrajectoryFiles::resume(stopped.path(), &topology(), layout(), 9)
            .map(|_| ())
            .unwrap_err();
        assert!(err.to_string().contains("5 readable frames"), "{err}");
        let mut files = TrajectoryFiles::resume(stopped.path(), &topology(), layout(), 3).unwrap();
        assert_eq!(files.frames(), 3);
        for k in 3..6 {
            files.append(&frame(k)).unwrap();
        }
        let mut ctx = JobContext::for_terminal("run", stopped.path().into(), state);
        files.finish(&mut ctx).unwrap();
        for name in [MCAP, DCD] {
            assert_eq!(
                std::fs::read(stopped.path().join(name)).unwrap(),
                std::fs::read(straight.path().join(name)).unwrap(),
                "{name}"
            );
        }
        let other = Topology {
            particle: vec![0, 1, 2],
            ..topology()
        };
        assert!(TrajectoryFiles::resume(stopped.path(), &other, None, 2).is_err());
    }
}
