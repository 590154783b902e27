//! Resolving a job's structure and parameters into an engine `System` with positions.

use super::spec::{
    ConstraintsSpec, ForceFieldName, ParametersSpec, StructurePreset, StructureSpec,
};
use super::state::{Start, start_from};
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use md::forcefield::{ForceField, build_system};
use md::pdb::PdbStructure;
use md::system::System;
use md::vector::Vec3;

pub struct Loaded {
    pub pdb: PdbStructure,
    /// The structure's PDB text, as uploaded or as the preset holds it.
    pub pdb_text: String,
    pub system: System,
    pub positions: Vec<Vec3>,
    /// Where the structure and parameters came from, for the summary.
    pub source: String,
    /// Where the structure alone came from (the first part of `source`).
    pub structure_name: String,
    /// For a structure from another job: its final state to continue, or a frame's positions.
    /// `positions` are what restraints and coordinate selections refer to: the frame's, or
    /// those the continued run referred to.
    pub start: Option<Start>,
}

/// Most links in a chain of runs each started from the one before.
const MAX_CHAIN: usize = 256;

/// The PDB text of a structure, its name, and whether a run starts at its positions (every
/// source but an md.run, whose final state or frame it continues from); a job's structure is
/// that job's own, followed back through the chain to a preset, an upload or an assembly.
fn structure_text(
    structure: &StructureSpec,
    ctx: &JobContext,
    links: usize,
) -> Result<(String, String, bool), JobError> {
    let (text, name) = match structure {
        StructureSpec::Preset(StructurePreset::FsBilayer) => (
            md::structures::FS_BILAYER_PDB.to_string(),
            "preset fs-bilayer".to_string(),
        ),
        StructureSpec::Preset(StructurePreset::WaterBox) => (
            md::structures::WATER_BOX_PDB.to_string(),
            "preset water-box".to_string(),
        ),
        StructureSpec::Upload(id) => {
            let bytes = read_upload(ctx, id, "structure")?;
            let text = String::from_utf8(bytes)
                .map_err(|_| failed(format!("uploaded structure {id} is not UTF-8 text")))?;
            (text, format!("upload {id}"))
        }
        StructureSpec::Assemble(spec) => {
            let built = super::assemble::build(spec, ctx).map_err(|e| match e {
                JobError::Failed(why) => failed(format!("structure.assemble: {why}")),
                other => other,
            })?;
            let name = match &built.bilayer_source {
                Some(bilayer) => format!("assembled from {} and {bilayer}", built.slab_source),
                None => format!("assembled from {} in water", built.slab_source),
            };
            (md::silica_slab::pdb_text(&built.structure), name)
        }
        StructureSpec::Job { id, frame } => {
            if links >= MAX_CHAIN {
                return Err(failed(format!(
                    "structure.job: a chain of more than {MAX_CHAIN} runs"
                )));
            }
            let (spec, dir) = ctx.finished_job("structure.job", id)?;
            if spec["kind"] == "md.assemble" {
                if frame.is_some() {
                    return Err(failed(format!(
                        "structure.frame: job {id} is an md.assemble, which has no trajectory"
                    )));
                }
                let path = dir.join(super::assemble::ASSEMBLED_PDB);
                let text = std::fs::read_to_string(&path).map_err(|e| {
                    failed(format!(
                        "structure.job: job {id} has no assembled structure: {e}"
                    ))
                })?;
                return Ok((text, format!("the assembly of job {id}"), true));
            }
            let source: StructureSpec = serde_json::from_value(spec["structure"].clone())
                .map_err(|e| failed(format!("structure.job: job {id} has no MD structure: {e}")))?;
            let (text, name, _) = structure_text(&source, ctx, links + 1)?;
            let start = match frame {
                Some(k) => format!("frame {k} of job {id}"),
                None => format!("the final state of job {id}"),
            };
            return Ok((text, format!("{start} ({name})"), false));
        }
    };
    Ok((text, name, true))
}

fn failed(message: impl Into<String>) -> JobError {
    JobError::Failed(message.into())
}

fn read_upload(ctx: &JobContext, id: &str, what: &str) -> Result<Vec<u8>, JobError> {
    let (path, format) = ctx.structure_file(id)?;
    if format.is_trajectory_topology_only() {
        return Err(failed(format!(
            "uploaded structure {id} is a {} topology, which only uploaded trajectories use; \
             md jobs take a PDB (and an OpenMM System XML)",
            format.format_name().to_uppercase()
        )));
    }
    std::fs::read(&path).map_err(|e| failed(format!("reading the uploaded {what} {id}: {e}")))
}

pub fn load(
    structure: &StructureSpec,
    parameters: &ParametersSpec,
    constraints: &ConstraintsSpec,
    ctx: &JobContext,
) -> Result<Loaded, JobError> {
    let (text, structure_name, own_positions) = structure_text(structure, ctx, 0)?;
    let pdb = PdbStructure::parse(&text).map_err(|e| failed(format!("structure: {e}")))?;
    if pdb.atoms.is_empty() {
        return Err(failed("structure: the PDB has no atoms"));
    }
    let (mut system, parameters_name) = match parameters {
        ParametersSpec::ForceField(name) => {
            let (ff, label) = match name {
                ForceFieldName::Charmm36 => (
                    ForceField::charmm36_dmpc_tip3p(),
                    "CHARMM36 (DMPC, TIP3P) from OpenMM 8.6.1",
                ),
                ForceFieldName::Charmm36WcaSilica => (
                    ForceField::charmm36_dmpc_tip3p_wca_silica(),
                    "CHARMM36 (DMPC, TIP3P) from OpenMM 8.6.1 with the WCA silica of Table 3.1",
                ),
            };
            let system = build_system(&pdb, &ff, &constraints.build_options())
                .map_err(|e| failed(format!("force field: {e}")))?;
            (system, label.to_string())
        }
        ParametersSpec::SystemXml(upload) => {
            let bytes = read_upload(ctx, &upload.upload, "System XML")?;
            let system =
                md::system_xml::parse_system_xml_bytes(&bytes, ctx.limits().max_unpacked_bytes)
                    .map_err(|e| failed(e.to_string()))?;
            if system.n_atoms() != pdb.atoms.len() {
                return Err(failed(format!(
                    "the System XML has {} particles but the structure {} atoms",
                    system.n_atoms(),
                    pdb.atoms.len()
                )));
            }
            (
                system,
                format!("OpenMM System XML upload {}", upload.upload),
            )
        }
    };
    let mut positions = pdb.positions_nm();
    let start = match structure {
        StructureSpec::Job { id, frame } if !own_positions => {
            let start = start_from(ctx, id, *frame, pdb.atoms.len())?;
            match &start {
                Start::Positions(p) => positions.clone_from(p),
                Start::Continue(state) => {
                    positions.clone_from(&state.reference_positions_nm);
                    // The box the state ended in (a barostat's), not the structure's.
                    system.box_nm = state.box_nm;
                }
            }
            Some(start)
        }
        _ => None,
    };
    Ok(Loaded {
        pdb,
        pdb_text: text,
        system,
        positions,
        source: format!("{structure_name}; {parameters_name}"),
        structure_name,
        start,
    })
}
