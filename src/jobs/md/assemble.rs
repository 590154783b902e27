//! `md.assemble`: the scenes of the supported bilayers (issue 17 items 8 and 9): a silica slab
//! in water (thesis 3.3.2, Fig. 3.4) or a bilayer above the slab at a chosen separation z′
//! (3.3.3: run A starts at 16 Å), the box filled with water by the rule of [`md::assembly`],
//! then minimised by steepest descent with the silica held at its positions. Its
//! `assembled.pdb` is a structure for `md.run`, `md.energy` and `md.export`
//! (`{"job": "<id>"}`, with `"parameters": {"force_field": "charmm36-wca-silica"}`).
//!
//! The job is short (seconds to a few minutes); a restarted one builds again from the start,
//! which gives the same bits.

use super::load::load;
use super::spec::{
    ConstraintsSpec, NonbondedSpec, ParametersSpec, PrecisionSpec, StructurePreset,
    StructureSource, StructureSpec,
};
use super::state::Start;
use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{check as in_range, parse};
use crate::plots::xy::{Curve, XyChart, render};
use md::assembly::{
    Assembly, AssemblyRequest, Composition, DEFAULT_SOLUTE_CLEARANCE_NM,
    DEFAULT_WATER_CLEARANCE_NM, assemble,
};
use md::constraints::Constraints;
use md::evaluator::ForceEvaluator;
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::pdb::PdbStructure;
use md::restraints::PositionRestraints;
use md::silica::{SlabRequest, beta_cristobalite_slab};
use md::units::NM_PER_ANGSTROM;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

/// The assembled structure, which chained jobs read.
pub const ASSEMBLED_PDB: &str = "assembled.pdb";

/// Slabs the service can make without an anneal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SlabPreset {
    /// Crystalline β-cristobalite cut to a 25 Å slab of the bilayer's lateral box
    /// (`md::silica`): a labelled shortcut, not the thesis's amorphous silica.
    BetaCristobalite,
    /// The amorphous slab vendored with the service (`md::structures`): this engine's
    /// silica.anneal at 10 % of the thesis's stage lengths, 5,934 atoms, 62 × 62 Å.
    AmorphousShortAnneal,
}

/// Where the silica slab comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SlabSource {
    /// A finished `silica.anneal` job: its `slab.pdb`.
    Job(String),
    /// A PDB from `POST /api/structures` (Si and O atoms, a box).
    Upload(String),
    Preset(SlabPreset),
}

fn thesis_separation() -> f64 {
    16.0
}
fn default_solute_clearance() -> f64 {
    DEFAULT_SOLUTE_CLEARANCE_NM / NM_PER_ANGSTROM
}
fn default_water_clearance() -> f64 {
    DEFAULT_WATER_CLEARANCE_NM / NM_PER_ANGSTROM
}
fn thesis_silica_restraint() -> f64 {
    20.0
}

/// Steepest descent after the assembly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AssemblyMinimizeSpec {
    /// Iterations (default 500; 0: none).
    #[serde(default = "default_iterations")]
    pub max_iterations: usize,
    /// Stop when the largest force is below this, kJ/mol/nm (default 1000).
    #[serde(default = "default_tolerance")]
    pub force_tolerance_kj_mol_nm: f64,
}

fn default_iterations() -> usize {
    500
}
fn default_tolerance() -> f64 {
    1000.0
}

impl Default for AssemblyMinimizeSpec {
    fn default() -> Self {
        Self {
            max_iterations: default_iterations(),
            force_tolerance_kj_mol_nm: default_tolerance(),
        }
    }
}

/// The bilayer: a structure as md.run takes it (`preset`, `upload`, or `job` with an optional
/// `frame`), but not itself an assembly.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BilayerSource {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<StructurePreset>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upload: Option<String>,
    /// A finished md.run's id: its final positions and box (or a frame's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub job: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<usize>,
}

impl BilayerSource {
    /// The structure it names, or why it names none.
    pub fn structure(&self) -> Result<StructureSpec, String> {
        StructureSpec::try_from(StructureSource {
            preset: self.preset,
            upload: self.upload.clone(),
            job: self.job.clone(),
            frame: self.frame,
            assemble: None,
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AssembleSpec {
    pub slab: SlabSource,
    /// The bilayer to place above the slab (absent: the hydrated slab of thesis 3.3.2).
    #[serde(default)]
    pub bilayer: Option<BilayerSource>,
    /// z′: the lower leaflet's mean P z above the slab's 50 % surface, Å (default 16, the
    /// thesis's run A; with a bilayer only).
    #[serde(default)]
    pub separation_angstrom: Option<f64>,
    /// Box edge along z, Å (default: 122, the thesis's SP box, with a bilayer; the slab's
    /// atoms' extent + 60 Å without).
    #[serde(default)]
    pub box_z_angstrom: Option<f64>,
    /// No placed water atom nearer a silica or (for added waters) lipid atom, Å (default 2.4).
    #[serde(default = "default_solute_clearance")]
    pub solute_clearance_angstrom: f64,
    /// No placed water's oxygen nearer another's, Å (default 2.3).
    #[serde(default = "default_water_clearance")]
    pub water_clearance_angstrom: f64,
    #[serde(default)]
    pub minimize: AssemblyMinimizeSpec,
    /// The silica's restraint to its positions during the minimisation, kcal/mol/Å² in NAMD's
    /// convention E = k d² (default the thesis's 20).
    #[serde(default = "thesis_silica_restraint")]
    pub silica_restraint_kcal_mol_angstrom2: f64,
    /// Cutoffs and PME of the minimisation (default the thesis's).
    #[serde(default)]
    pub nonbonded: NonbondedSpec,
}

pub fn validate(spec: &Value, _limits: &Limits) -> Result<(), FieldError> {
    check(&parse(spec)?)
}

/// The checks of an assembly's fields (also those of md.run's `{"assemble": …}` structure).
pub fn check(s: &AssembleSpec) -> Result<(), FieldError> {
    if let Some(bilayer) = &s.bilayer {
        bilayer
            .structure()
            .map_err(|why| FieldError::new("bilayer", why))?;
    }
    match (&s.bilayer, s.separation_angstrom) {
        (None, Some(_)) => {
            return Err(FieldError::new(
                "separation_angstrom",
                "is the bilayer's height above the slab: give a bilayer",
            ));
        }
        (_, Some(z)) => in_range("separation_angstrom", z, 3.0, 100.0)?,
        _ => {}
    }
    if let Some(z) = s.box_z_angstrom {
        in_range("box_z_angstrom", z, 10.0, 1000.0)?;
    }
    in_range(
        "solute_clearance_angstrom",
        s.solute_clearance_angstrom,
        0.5,
        5.0,
    )?;
    in_range(
        "water_clearance_angstrom",
        s.water_clearance_angstrom,
        0.5,
        5.0,
    )?;
    in_range(
        "minimize.force_tolerance_kj_mol_nm",
        s.minimize.force_tolerance_kj_mol_nm,
        1e-3,
        1e9,
    )?;
    if s.minimize.max_iterations > 100_000 {
        return Err(FieldError::new(
            "minimize.max_iterations",
            "must be at most 100000",
        ));
    }
    in_range(
        "silica_restraint_kcal_mol_angstrom2",
        s.silica_restraint_kcal_mol_angstrom2,
        0.0,
        1e4,
    )?;
    s.nonbonded.validate("nonbonded")
}

fn failed(message: impl Into<String>) -> JobError {
    JobError::Failed(message.into())
}

/// The slab's structure, and where it came from.
fn slab_structure(
    source: &SlabSource,
    lateral_nm: f64,
    ctx: &JobContext,
) -> Result<(PdbStructure, String), JobError> {
    let parse_pdb = |text: &str, name: &str| {
        PdbStructure::parse(text).map_err(|e| failed(format!("slab: {name}: {e}")))
    };
    match source {
        SlabSource::Preset(SlabPreset::AmorphousShortAnneal) => Ok((
            parse_pdb(
                md::structures::SILICA_SLAB_SHORT_ANNEAL_PDB,
                "the vendored slab",
            )?,
            "preset amorphous-short-anneal (silica.anneal at 10 % of the thesis's stage lengths)"
                .into(),
        )),
        SlabSource::Job(id) => {
            let (spec, dir) = ctx.finished_job("slab.job", id)?;
            if spec["kind"] != "silica.anneal" {
                return Err(failed(format!(
                    "slab.job: job {id} is a {}, not a silica.anneal",
                    spec["kind"]
                )));
            }
            let text = std::fs::read_to_string(dir.join("slab.pdb"))
                .map_err(|e| failed(format!("slab.job: job {id} has no slab.pdb: {e}")))?;
            let name = format!("the slab of silica.anneal job {id}");
            Ok((parse_pdb(&text, &name)?, name))
        }
        SlabSource::Upload(id) => {
            let (path, _) = ctx.structure_file(id)?;
            let text = std::fs::read_to_string(&path)
                .map_err(|e| failed(format!("slab.upload: reading {id}: {e}")))?;
            let name = format!("uploaded slab {id}");
            Ok((parse_pdb(&text, &name)?, name))
        }
        SlabSource::Preset(SlabPreset::BetaCristobalite) => {
            let slab = beta_cristobalite_slab(&SlabRequest {
                lateral_nm,
                thickness_nm: 2.5,
                vacuum_nm: 3.0,
            })
            .map_err(|e| failed(format!("slab.preset: {e}")))?;
            Ok((
                slab.structure,
                "preset beta-cristobalite (crystalline, not the thesis's amorphous silica)".into(),
            ))
        }
    }
}

/// The bilayer's structure at the positions it starts from (another run's final state or
/// frame, or the structure's own) and its box.
fn bilayer_structure(
    spec: &StructureSpec,
    ctx: &JobContext,
) -> Result<(PdbStructure, String), JobError> {
    let loaded = load(
        spec,
        &ParametersSpec::default(),
        &ConstraintsSpec::default(),
        ctx,
    )
    .map_err(|e| match e {
        JobError::Failed(why) => failed(format!("bilayer: {why}")),
        other => other,
    })?;
    let positions = match &loaded.start {
        Some(Start::Continue(state)) => state.positions_nm.clone(),
        Some(Start::Positions(p)) => p.clone(),
        None => loaded.pdb.positions_nm(),
    };
    let mut pdb = loaded.pdb;
    for (atom, r) in pdb.atoms.iter_mut().zip(positions) {
        atom.position_nm = r;
    }
    pdb.box_nm = Some(loaded.system.box_nm);
    // The structure alone: the parameters are the assembly's, not CHARMM36's.
    Ok((pdb, loaded.structure_name))
}

/// An assembly built and minimised, and where its parts came from.
pub struct Built {
    pub structure: PdbStructure,
    pub composition: Composition,
    /// z′ after the minimisation (None without a bilayer).
    pub separation_after_nm: Option<f64>,
    pub minimisation: Value,
    pub slab_source: String,
    pub bilayer_source: Option<String>,
}

/// Builds and minimises the scene of `s` (module documentation).
pub fn build(s: &AssembleSpec, ctx: &JobContext) -> Result<Built, JobError> {
    let bilayer = match &s.bilayer {
        Some(b) => {
            let spec = b
                .structure()
                .map_err(|why| failed(format!("bilayer: {why}")))?;
            Some(bilayer_structure(&spec, ctx)?)
        }
        None => None,
    };
    let lateral_nm = bilayer
        .as_ref()
        .and_then(|(b, _)| b.box_nm)
        .map_or(6.2, |edges| edges[0]);
    let (slab, slab_source) = slab_structure(&s.slab, lateral_nm, ctx)?;
    let water = PdbStructure::parse(md::structures::WATER_BOX_PDB)
        .map_err(|e| failed(format!("the vendored water box: {e}")))?;
    let separation_nm = s.separation_angstrom.unwrap_or(thesis_separation()) * NM_PER_ANGSTROM;
    let box_z_nm = match (s.box_z_angstrom, &bilayer) {
        (Some(z), _) => z * NM_PER_ANGSTROM,
        (None, Some(_)) => 12.2,
        (None, None) => slab_extent_nm(&slab) + 6.0,
    };
    let Assembly {
        mut structure,
        composition,
    } = assemble(&AssemblyRequest {
        slab: &slab,
        bilayer: bilayer.as_ref().map(|(b, _)| (b, separation_nm)),
        water: &water,
        box_z_nm,
        solute_clearance_nm: s.solute_clearance_angstrom * NM_PER_ANGSTROM,
        water_clearance_nm: s.water_clearance_angstrom * NM_PER_ANGSTROM,
    })
    .map_err(|e| failed(format!("assembly: {e}")))?;
    if structure.atoms.len() > 99_999 {
        return Err(failed(format!(
            "assembly: {} atoms; a PDB holds at most 99,999",
            structure.atoms.len()
        )));
    }
    ctx.progress(0.15);
    let minimisation = minimise(s, &mut structure, ctx)?;
    Ok(Built {
        separation_after_nm: md::assembly::separation_after(&structure, &composition),
        structure,
        composition,
        minimisation,
        slab_source,
        bilayer_source: bilayer.map(|(_, source)| source),
    })
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: AssembleSpec = parse(spec).map_err(|e| failed(e.to_string()))?;
    ctx.progress(0.05);
    let built = build(&s, ctx)?;
    let text = md::silica_slab::pdb_text(&built.structure);
    ctx.write_artifact(ASSEMBLED_PDB, "chemical/x-pdb", text.as_bytes())?;
    write_density(ctx, &built.structure)?;
    let summary = summary(&built);
    output::json(
        ctx,
        "results.json",
        &json!({"kind": "md.assemble", "spec": spec, "summary": summary}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}

/// What was built, beside the thesis's SP numbers.
pub fn summary(built: &Built) -> Value {
    // Å to 10⁻⁹ Å, so that a 122 Å edge reads 122.
    let to_angstrom = |nm: f64| (nm / NM_PER_ANGSTROM * 1e9).round() / 1e9;
    let c = &built.composition;
    json!({
        "atoms": built.structure.atoms.len(),
        "lipids": c.lipids,
        "lipid_atoms": c.lipid_atoms,
        "waters": c.waters,
        "waters_from_bilayer": c.waters_from_bilayer,
        "bilayer_waters_dropped": c.bilayer_waters_dropped,
        "waters_added": c.waters_added,
        "silica_atoms": c.silicon + c.silica_oxygen,
        "silicon": c.silicon,
        "silica_oxygen": c.silica_oxygen,
        "box_angstrom": c.box_nm.map(to_angstrom),
        "slab_centre_z_angstrom": to_angstrom(c.slab_centre_z_nm),
        "silica_surfaces_angstrom": [to_angstrom(c.silica_surface_lower_nm), to_angstrom(c.silica_surface_upper_nm)],
        "slab_lateral_stretch": c.slab_lateral_stretch,
        "separation_built_angstrom": c.separation_nm.map(to_angstrom),
        "separation_after_minimisation_angstrom": built.separation_after_nm.map(to_angstrom),
        "waters_between_silica_and_leaflet": c.waters_between,
        "waters_in_slab": c.waters_in_slab,
        "minimisation": built.minimisation,
        "slab": built.slab_source,
        "bilayer": built.bilayer_source,
        "thesis": {
            "sp_atoms": 46_715, "sp_waters": 8_337, "sp_silica_atoms": 6_600,
            "sp_box_angstrom": [62.0, 62.0, 122.0], "run_a_separation_angstrom": 16.0,
            "sp14_separation_angstrom": 13.9, "sp9_separation_angstrom": 9.3,
            "silica_surface_z_angstrom": 12.3,
        },
        "rule": "md::assembly: the slab centred between its 50 % surfaces; the bilayer's lower-leaflet mean P z placed z' above the upper one; the bilayer's waters kept unless within the solute clearance of silica, then the water box tiled over the box, each water kept unless within the solute clearance of silica or lipid or its O within the water clearance of a kept water's O; silica restrained during the minimisation",
        "parameters": "charmm36-wca-silica",
    })
}

fn slab_extent_nm(slab: &PdbStructure) -> f64 {
    let z = slab.atoms.iter().map(|a| a.position_nm[2]);
    z.clone().fold(f64::NEG_INFINITY, f64::max) - z.fold(f64::INFINITY, f64::min)
}

/// Steepest descent of the assembled structure with CHARMM36 and the WCA silica, the silica
/// restrained to where it was placed.
fn minimise(
    s: &AssembleSpec,
    structure: &mut PdbStructure,
    ctx: &JobContext,
) -> Result<Value, JobError> {
    let ff = ForceField::charmm36_dmpc_tip3p_wca_silica();
    let system = build_system(structure, &ff, &BuildOptions::default())
        .map_err(|e| failed(format!("force field: {e}")))?;
    if s.minimize.max_iterations == 0 {
        return Ok(Value::Null);
    }
    let mut positions = structure.positions_nm();
    let silica: Vec<usize> = (structure.atoms.iter().enumerate())
        .filter(|(_, a)| a.chain == "S")
        .map(|(i, _)| i)
        .collect();
    let k = super::run::restraint_k_kj_per_mol_nm2(s.silica_restraint_kcal_mol_angstrom2);
    let restraints = vec![PositionRestraints::at_current_positions(
        silica, &positions, k,
    )];
    let constraints = Constraints::new(&system, 1e-8).map_err(failed)?;
    let settings = s.nonbonded.settings(system.box_nm, PrecisionSpec::Mixed);
    let mut evaluator = ForceEvaluator::new(system, settings)
        .and_then(|e| e.with_external(restraints, Vec::new()))
        .map_err(failed)?;
    let report = super::run::minimise(
        &mut evaluator,
        &constraints,
        &mut positions,
        &super::run::MinimizeSpec {
            max_iterations: s.minimize.max_iterations,
            force_tolerance_kj_mol_nm: s.minimize.force_tolerance_kj_mol_nm,
        },
        ctx,
    )?;
    for (atom, r) in structure.atoms.iter_mut().zip(positions) {
        atom.position_nm = r;
    }
    Ok(report)
}

/// Mass density of silica, lipids and water along z (1 Å slabs over the box window), g/cm³.
fn write_density(ctx: &mut JobContext, structure: &PdbStructure) -> Result<(), JobError> {
    let box_nm = structure.box_nm.expect("an assembly has a box");
    let z_lower = (structure.atoms.iter().map(|a| a.position_nm[2])).fold(f64::INFINITY, f64::min);
    let width = 0.1;
    let bins = (box_nm[2] / width).ceil() as usize + 1;
    let mut mass = vec![[0.0f64; 3]; bins];
    for atom in &structure.atoms {
        let part = match atom.chain.as_str() {
            "S" => 0,
            "L" => 1,
            _ => 2,
        };
        let k = (((atom.position_nm[2] - z_lower) / width) as usize).min(bins - 1);
        let (m, _) = membrane::system::element_mass_and_number(&atom.element).unwrap_or((0.0, 0));
        mass[k][part] += m;
    }
    // amu per nm³ to g/cm³.
    let to_g_cm3 = 1.660_539_066_60e-24 / (box_nm[0] * box_nm[1] * width * 1e-21);
    let rows: Vec<Vec<f64>> = (mass.iter().enumerate())
        .map(|(k, m)| {
            let z = (z_lower + (k as f64 + 0.5) * width) / NM_PER_ANGSTROM;
            vec![z, m[0] * to_g_cm3, m[1] * to_g_cm3, m[2] * to_g_cm3]
        })
        .collect();
    let curve = |label: &str, column: usize| Curve {
        label: label.into(),
        points: rows.iter().map(|r| (r[0], r[column])).collect(),
        dashed: false,
    };
    output::svg(
        ctx,
        "density.svg",
        render(&XyChart::of_curves(
            "Mass density of the assembled structure",
            "z (Å; slab centred at 0)",
            "ρ (g/cm³)",
            vec![curve("silica", 1), curve("lipids", 2), curve("water", 3)],
        )),
    )?;
    output::csv(
        ctx,
        "density.csv",
        &["z_angstrom", "silica_g_cm3", "lipid_g_cm3", "water_g_cm3"],
        rows,
    )
}
