//! The sources of `membrane.analyze`: a finished md.run of this server (its MCAP trajectory and
//! the structure and force field it ran), or an uploaded trajectory of another engine (DCD,
//! XTC, TRR) with its uploaded topology (PDB, GRO, PSF). Both become the same topology and the
//! same stream of frames.

use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;

use md::forcefield::{BuildOptions, ForceField, build_system};
use md::pdb::PdbStructure;
use membrane::FrameInput;
use membrane::topology::{parse_gro, parse_psf};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError};
use crate::jobs::md::{RunTopology, run_topology};
use crate::store::structures::StructureFormat;

/// A trajectory to analyse: exactly one of `job` and `trajectory`.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SourceSpec {
    /// A succeeded or cancelled md.run whose trajectory stores every atom.
    #[serde(default)]
    pub job: Option<String>,
    /// An uploaded trajectory (POST /api/trajectories) of every atom of its topology.
    #[serde(default)]
    pub trajectory: Option<String>,
    /// Its name in plots and tables (default "source k").
    #[serde(default)]
    pub label: Option<String>,
}

impl SourceSpec {
    pub fn check(&self, index: usize) -> Result<(), FieldError> {
        match (&self.job, &self.trajectory) {
            (Some(_), None) | (None, Some(_)) => Ok(()),
            _ => Err(FieldError::new(
                format!("sources[{index}]"),
                "name exactly one of job (a finished md.run) and trajectory (an upload)",
            )),
        }
    }
}

/// Where the frames are.
enum Frames {
    Mcap(PathBuf),
    Uploaded(PathBuf, traj::read::Format),
}

/// A source resolved: the topology the observables weight by and its frames.
pub struct Source {
    /// The spec field that names it, for messages (`sources[0].job`).
    pub field: String,
    /// "job <id>" or "trajectory <id>".
    pub origin: String,
    /// Where the structure and its masses and charges came from.
    pub structure: String,
    /// For a trajectory of a selection: which of the structure's atoms it stores (the
    /// topology below is theirs only).
    pub stored: Option<String>,
    pub pdb: PdbStructure,
    pub masses_amu: Option<Vec<f64>>,
    pub charges_e: Option<Vec<f64>>,
    /// The box of frames that have none (the structure's).
    box_nm: Option<[f64; 3]>,
    /// An md.run's local pressure profiles (`pressure_profile.csv`), when it took them.
    pub pressure_profile: Option<PathBuf>,
    frames: Frames,
}

/// The atoms (indices into the structure) an MCAP trajectory stores, when they are not all of
/// the structure's `n_atoms`.
fn stored_atoms(path: &std::path::Path, n_atoms: usize) -> Result<Option<Vec<usize>>, String> {
    let file = File::open(path).map_err(|e| e.to_string())?;
    let (topology, _) =
        traj::stream_frames(BufReader::new(file), 0, |_| Ok(())).map_err(|e| e.to_string())?;
    let atoms: Vec<usize> = topology.particle.iter().map(|&i| i as usize).collect();
    if atoms.iter().any(|&i| i >= n_atoms) || !atoms.windows(2).all(|w| w[0] < w[1]) {
        return Err(format!(
            "its topology message names atoms outside the structure's {n_atoms} or out of order"
        ));
    }
    Ok((atoms.len() < n_atoms).then_some(atoms))
}

/// Masses and charges of the bundled CHARMM36 DMPC/TIP3P force field where every residue of
/// `pdb` matches its templates; otherwise why not.
fn charmm36_masses_and_charges(pdb: &PdbStructure) -> Result<(Vec<f64>, Vec<f64>), String> {
    let ff = ForceField::charmm36_dmpc_tip3p();
    build_system(pdb, &ff, &BuildOptions::default())
        .map(|system| (system.masses_amu, system.charges_e))
        .map_err(|e| e.to_string())
}

impl Source {
    pub fn resolve(ctx: &JobContext, spec: &SourceSpec, index: usize) -> Result<Self, JobError> {
        if let Some(job) = &spec.job {
            let field = format!("sources[{index}].job");
            let RunTopology {
                pdb,
                masses_amu,
                charges_e,
                box_nm,
                trajectory,
                box_varies,
                source,
            } = run_topology(ctx, &field, job)?;
            let stored = stored_atoms(&trajectory, pdb.atoms.len()).map_err(|why| {
                JobError::Failed(format!(
                    "{field}: job {job} has no trajectory to analyse ({why}): run it with \
                     trajectory.interval_ps > 0"
                ))
            })?;
            let pressure_profile = trajectory
                .parent()
                .map(|dir| dir.join(crate::jobs::md::pressure::PROFILE))
                .filter(|path| path.is_file());
            // A barostat's box changes: the run's DCD records it per frame (its MCAP does not).
            let (frames, box_nm) = if box_varies {
                let dcd = trajectory.with_file_name("trajectory.dcd");
                if !dcd.is_file() {
                    return Err(JobError::Failed(format!(
                        "{field}: job {job} ran under a barostat and has no trajectory.dcd, which \
                         records each frame's box (its MCAP frames do not): run it with \
                         trajectory.dcd true"
                    )));
                }
                (Frames::Uploaded(dcd, traj::read::Format::Dcd), None)
            } else {
                (Frames::Mcap(trajectory), Some(box_nm))
            };
            let mut resolved = Self {
                pressure_profile,
                field,
                origin: format!("job {job}"),
                structure: source,
                stored: None,
                pdb,
                masses_amu: Some(masses_amu),
                charges_e: Some(charges_e),
                box_nm,
                frames,
            };
            if let Some(atoms) = stored {
                resolved.keep_only(&atoms);
            }
            return Ok(resolved);
        }
        let id = spec.trajectory.as_deref().unwrap_or_default();
        let field = format!("sources[{index}].trajectory");
        let failed = |why: String| JobError::Failed(format!("{field}: {why}"));
        let (path, record) = ctx.uploaded_trajectory(&field, id)?;
        if record.format.holds_cells() {
            return Err(failed(format!(
                "trajectory {id} is a {} of CPD particles: cpd.analyze takes it; \
                 membrane.analyze takes MD trajectories (dcd, xtc, trr) with a topology",
                record.format.name()
            )));
        }
        let (topology_path, format) = ctx.structure_file(&record.structure_id)?;
        let text = std::fs::read_to_string(&topology_path)
            .map_err(|e| failed(format!("reading topology {}: {e}", record.structure_id)))?;
        let topology = format!(
            "uploaded {} {}",
            format.format_name().to_uppercase(),
            record.structure_id
        );
        let (pdb, masses_amu, charges_e, structure) = match format {
            StructureFormat::Psf => {
                let psf = parse_psf(&text).map_err(|e| failed(e.to_string()))?;
                (
                    psf.structure,
                    Some(psf.masses_amu),
                    Some(psf.charges_e),
                    format!("{topology}: masses and charges from the PSF"),
                )
            }
            StructureFormat::Pdb | StructureFormat::Gro => {
                let pdb = if format == StructureFormat::Gro {
                    parse_gro(&text).map_err(|e| failed(e.to_string()))?
                } else {
                    PdbStructure::parse(&text).map_err(|e| failed(e.to_string()))?
                };
                match charmm36_masses_and_charges(&pdb) {
                    Ok((masses, charges)) => (
                        pdb,
                        Some(masses),
                        Some(charges),
                        format!("{topology}: masses and charges of CHARMM36 (DMPC, TIP3P)"),
                    ),
                    Err(why) => (
                        pdb,
                        None,
                        None,
                        format!(
                            "{topology}: element masses and neutral atoms (electron densities \
                             count Z per atom): it does not match the bundled CHARMM36 \
                             templates ({why})"
                        ),
                    ),
                }
            }
            StructureFormat::SystemXml | StructureFormat::SystemXmlGzip => {
                return Err(failed(format!(
                    "its topology {} is a System XML, which names no atoms",
                    record.structure_id
                )));
            }
        };
        let box_nm = pdb.box_nm;
        Ok(Self {
            field,
            origin: format!("trajectory {id}"),
            structure,
            stored: None,
            pdb,
            masses_amu,
            charges_e,
            box_nm,
            pressure_profile: None,
            frames: Frames::Uploaded(path, record.format),
        })
    }

    /// Narrows the topology to the atoms a trajectory of a selection stores.
    fn keep_only(&mut self, atoms: &[usize]) {
        let total = self.pdb.atoms.len();
        self.pdb = self.pdb.subset(atoms);
        let pick = |values: &Option<Vec<f64>>| {
            values
                .as_ref()
                .map(|v| atoms.iter().map(|&i| v[i]).collect())
        };
        self.masses_amu = pick(&self.masses_amu);
        self.charges_e = pick(&self.charges_e);
        self.stored = Some(format!("{} of the structure's {total} atoms", atoms.len()));
    }

    /// Calls `each` with every frame, in order, with its 0-based index in the file; stops at
    /// the first error `each` returns.
    pub fn for_each_frame(
        &self,
        mut each: impl FnMut(usize, &FrameInput<'_>) -> Result<(), JobError>,
    ) -> Result<(), JobError> {
        let n_atoms = self.pdb.atoms.len();
        let box_of = |frame_box: Option<[f64; 3]>, k: usize| {
            frame_box.or(self.box_nm).ok_or_else(|| {
                JobError::Failed(format!(
                    "{}: frame {k} has no box and the topology none",
                    self.field
                ))
            })
        };
        let stores_every_atom = |k: usize, coordinates: usize| {
            if coordinates == 3 * n_atoms {
                Ok(())
            } else {
                Err(JobError::Failed(format!(
                    "{}: {}'s frame {k} stores {} atoms where its topology has {n_atoms}",
                    self.field,
                    self.origin,
                    coordinates / 3
                )))
            }
        };
        match &self.frames {
            Frames::Mcap(path) => {
                let file = File::open(path).map_err(|e| {
                    JobError::Failed(format!(
                        "{}: {} has no trajectory to analyse ({e}): run it with trajectory.interval_ps > 0",
                        self.field, self.origin
                    ))
                })?;
                let mut stopped = None;
                let mut k = 0usize;
                let read = traj::stream_frames(BufReader::new(file), usize::MAX, |frame| {
                    let outcome = stores_every_atom(k, frame.positions.len())
                        .and_then(|()| box_of(None, k))
                        .and_then(|b| each(k, &FrameInput::from_traj(&frame, b)));
                    k += 1;
                    outcome.map_err(|e| {
                        let message = e.to_string();
                        stopped = Some(e);
                        traj::TrajError::Format(message)
                    })
                });
                if let Some(why) = stopped {
                    return Err(why);
                }
                read.map(|_| ()).map_err(|e| {
                    JobError::Failed(format!("{}: reading the trajectory: {e}", self.field))
                })
            }
            Frames::Uploaded(path, format) => {
                let mut reader = traj::read::open(path, *format).map_err(|e| {
                    JobError::Failed(format!("{}: reading the trajectory: {e}", self.field))
                })?;
                let mut frame = traj::read::InputFrame::default();
                let mut k = 0usize;
                while reader.read_next(&mut frame).map_err(|e| {
                    JobError::Failed(format!("{}: reading the trajectory: {e}", self.field))
                })? {
                    stores_every_atom(k, frame.positions_nm.len())?;
                    let input = FrameInput {
                        time_ps: frame.time_ps,
                        positions_nm: membrane::frame::PositionsNm::Flat(&frame.positions_nm),
                        box_nm: box_of(frame.box_nm, k)?,
                    };
                    each(k, &input)?;
                    k += 1;
                }
                Ok(())
            }
        }
    }
}
