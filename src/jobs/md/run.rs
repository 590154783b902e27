//! `md.run`: molecular dynamics of a structure (thesis section 3.2.1 defaults: Langevin 303 K,
//! 5/ps, 1 fs steps with short-range forces every 2 fs and PME every 4 fs, 12/10 Å LJ, PME at
//! 1 Å), with progress in ns/day, cancel, checkpoints with exact resume (and a failed run's
//! continuation across a smaller time step or another thermostat, [`CONTINUABLE`]), a
//! trajectory of an atom selection as MCAP and DCD, and energy, temperature and pressure series
//! as CSV and SVG.

use super::barostat::{self, BarostatSpec, BoxMeasures};
use super::external::MdEngine;
use super::load::{Loaded, load};
use super::observed::OnTheFly;
use super::pressure::{
    self, PROFILE, PROFILE_COLUMNS, PressureProfileSpec, Profiles, profile_steps,
};
use super::reporters::{
    BOX_COLUMN, Checkpoints, DcdClock, Frames, JobControl, Observed, RunCheckpoint, SERIES,
    SeriesLayout, SeriesRows, StreamedOutputs,
};
use super::segments::{self, SegmentRun, SegmentSpec};
use super::spec::{ConstraintsSpec, NonbondedSpec, ParametersSpec, StructureSpec};
use super::state::{FinalState, Start};
use crate::jobs::artifacts::{self as output, FINAL_STATE};
use crate::jobs::checkpoint::{self, Resume};
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::membrane::observables::ObservableSpec;
use crate::jobs::series::SeriesFile;
use crate::jobs::spec::{check, check_count, known_fields, parse};
use crate::jobs::trajectory::{DcdLayout, TrajectoryFiles};
use crate::plots::xy::{Curve, XyChart};
use md::barostat::BarostatSettings;
use md::constraints::Constraints;
use md::evaluator::{ForceEvaluator, PairListSchedule};
use md::integrator::{Dynamics, DynamicsState, IntegratorSettings, Thermostat};
use md::minimize::{MinimizeError, MinimizeSettings, steepest_descent};
use md::pdb::PdbStructure;
use md::pressure_profile::LocalPressure;
use md::restraints::{ConstantForce, PositionRestraints, Reselection};
use md::run::{Reporter, RunStop};
use md::selection::Selection;
use md::units::KJ_PER_KCAL;
use md::vector::Vec3;
use md::verlet_buffer::{ListSchedule, ROW_LIST};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::cell::RefCell;
use std::sync::Arc;
use std::time::Duration;

/// The most coordinates (atoms × frames × 3) one trajectory may hold: 8 GB of f32 in each of
/// its files (frames are streamed to disk, so this bounds the disk, not the memory).
const MAX_TRAJECTORY_FLOATS: f64 = 2e9;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    /// OpenMM's LangevinMiddle (BAOAB) at `temperature_k` and `friction_per_ps`: NVT.
    #[default]
    Langevin,
    /// Velocity Verlet: NVE.
    Verlet,
}

fn thesis_dt() -> f64 {
    1.0
}
fn thesis_temperature() -> f64 {
    303.0
}
fn thesis_friction() -> f64 {
    5.0
}
/// Multiple time stepping of section 3.2.1: short-range forces every 2 fs, PME every 4 fs, at
/// 1 fs steps.
fn thesis_short_range_every() -> u64 {
    2
}
fn thesis_long_range_every() -> u64 {
    4
}
fn thesis_remove_com_every() -> u64 {
    100
}
fn default_seed() -> u64 {
    1
}

/// Integrator settings; the defaults are the thesis's (section 3.2.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct IntegratorSpec {
    #[serde(default)]
    pub scheme: Scheme,
    /// Time step, fs (default 1).
    #[serde(default = "thesis_dt")]
    pub time_step_fs: f64,
    /// Thermostat temperature and initial-velocity temperature, K (default 303).
    #[serde(default = "thesis_temperature")]
    pub temperature_k: f64,
    /// Langevin friction γ, 1/ps (default 5).
    #[serde(default = "thesis_friction")]
    pub friction_per_ps: f64,
    /// Short-range (LJ + real-space) forces every this many steps (default 2: every 2 fs).
    #[serde(default = "thesis_short_range_every")]
    pub short_range_every: u64,
    /// PME every this many steps, a multiple of `short_range_every` (default 4: every 4 fs).
    #[serde(default = "thesis_long_range_every")]
    pub long_range_every: u64,
    /// Remove centre-of-mass motion every this many steps (0: never; default 100).
    #[serde(default = "thesis_remove_com_every")]
    pub remove_com_every: u64,
    /// Seed of the initial velocities and the Langevin noise.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

impl Default for IntegratorSpec {
    fn default() -> Self {
        parse(&json!({})).expect("defaults parse")
    }
}

fn minimize_tolerance() -> f64 {
    1000.0
}

/// Steepest descent before the dynamics (default: none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MinimizeSpec {
    /// Iterations (0: no minimisation).
    #[serde(default)]
    pub max_iterations: usize,
    /// Stop when the largest force is below this, kJ/mol/nm (default 1000).
    #[serde(default = "minimize_tolerance")]
    pub force_tolerance_kj_mol_nm: f64,
}

impl Default for MinimizeSpec {
    fn default() -> Self {
        Self {
            max_iterations: 0,
            force_tolerance_kj_mol_nm: minimize_tolerance(),
        }
    }
}

fn thesis_frame_interval() -> f64 {
    5.0
}
fn every_atom() -> String {
    "all".into()
}
fn with_dcd() -> bool {
    true
}

/// Trajectory output: frames of an atom selection (grammar in `md::selection`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySpec {
    /// Interval between frames, ps (default 5, the thesis's); 0 writes no trajectory.
    #[serde(default = "thesis_frame_interval")]
    pub interval_ps: f64,
    /// Which atoms to store, e.g. `"all"`, `"not water"`, `"resname DMP and name P N"`.
    #[serde(default = "every_atom")]
    pub selection: String,
    /// Also write the frames as a CHARMM/NAMD DCD file (default true).
    #[serde(default = "with_dcd")]
    pub dcd: bool,
}

impl Default for TrajectorySpec {
    fn default() -> Self {
        Self {
            interval_ps: thesis_frame_interval(),
            selection: every_atom(),
            dcd: true,
        }
    }
}

fn thesis_restraint() -> f64 {
    20.0
}
fn all_axes() -> String {
    "xyz".into()
}

/// Harmonic restraints of a selection to its positions in the input structure (thesis 3.2.2:
/// the silica at 20 kcal/mol/Å²), E = k Σ d² with NAMD's k, which the thesis ran (no ½: the
/// engine's ½ k′ d² with k′ = 2k, [`restraint_k_kj_per_mol_nm2`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RestraintSpec {
    /// Atoms (grammar of `md::selection`).
    pub selection: String,
    /// Force constant k of NAMD's E = k d², kcal/mol/Å² (default 20, the thesis's); GROMACS's
    /// and OpenMM's ½ k′ d² is k′ = 2k.
    #[serde(default = "thesis_restraint")]
    pub k_kcal_mol_angstrom2: f64,
    /// Restrained axes: any of "x", "y", "z" (default "xyz").
    #[serde(default = "all_axes")]
    pub axes: String,
}

/// A constant force on every atom of a selection (the steered drain of thesis section 3.3.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ForceSpec {
    pub selection: String,
    /// Force on each selected atom, kcal/mol/Å.
    pub force_kcal_mol_angstrom: [f64; 3],
    /// Choose the atoms anew every this many ps (a whole number of steps) from the current
    /// positions, each wrapped into the box: a dynamic selection, such as the waters inside a
    /// pore (default none: the atoms selected once, at the structure's positions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reselect_interval_ps: Option<f64>,
}

/// Which engine integrates the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "lowercase")]
pub enum EngineName {
    /// This one.
    #[default]
    Cpdmd,
    /// GROMACS, as the server's operator configured it (`--gromacs`, `--gromacs-mdrun`).
    Gromacs,
    /// OpenMM, through the operator's `--openmm-python`.
    Openmm,
}

impl EngineName {
    /// The other engine, if the run goes to one.
    pub fn external(self) -> Option<MdEngine> {
        match self {
            EngineName::Cpdmd => None,
            EngineName::Gromacs => Some(MdEngine::Gromacs),
            EngineName::Openmm => Some(MdEngine::Openmm),
        }
    }
}

fn report_interval() -> f64 {
    0.1
}

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub structure: StructureSpec,
    #[serde(default)]
    pub parameters: ParametersSpec,
    #[serde(default)]
    pub nonbonded: NonbondedSpec,
    #[serde(default)]
    pub constraints: ConstraintsSpec,
    #[serde(default)]
    pub integrator: IntegratorSpec,
    #[serde(default)]
    pub minimize: MinimizeSpec,
    /// Simulated time, ps: required without `segments`; with them, their sum (or absent).
    #[serde(default)]
    pub duration_ps: Option<f64>,
    /// Interval of the energy, temperature and pressure series, ps (default 0.1).
    #[serde(default = "report_interval")]
    pub report_interval_ps: f64,
    #[serde(default)]
    pub trajectory: TrajectorySpec,
    /// Harmonic position restraints (default none).
    #[serde(default)]
    pub restraints: Vec<RestraintSpec>,
    /// Constant forces (default none).
    #[serde(default)]
    pub forces: Vec<ForceSpec>,
    /// The run in 1–16 parts, each with its own restraints and forces, which replace the
    /// previous part's at its first step (default none: one part with the top-level `restraints`
    /// and `forces`, which must be empty when segments are given).
    #[serde(default)]
    pub segments: Option<Vec<SegmentSpec>>,
    /// Wall-clock seconds between checkpoints (default 120).
    #[serde(default = "checkpoint_interval")]
    pub checkpoint_interval_s: f64,
    /// The local pressure tensor per z slab and the surface tension (Eq. 3.5; default none).
    #[serde(default)]
    pub pressure_profile: Option<PressureProfileSpec>,
    /// Membrane observables of the run's frames, computed while it runs (default none): the
    /// observables of membrane.analyze with its parameters, from every atom every
    /// `interval_ps`, whatever the trajectory stores; their accumulators go into the
    /// checkpoints, so a resumed run continues them.
    #[serde(default)]
    pub observables: Option<OnTheFlySpec>,
    /// Constant pressure by a Monte Carlo barostat (default none: constant volume). Needs the
    /// Langevin scheme; not with `pressure_profile` (whose slabs need a fixed box).
    #[serde(default)]
    pub barostat: Option<BarostatSpec>,
    /// The engine that integrates (default this one). `gromacs` and `openmm` run md.export's
    /// deck of this spec with the commands the server's operator configured, follow its
    /// progress, cancel and resume it from the engine's checkpoint, and turn its outputs into
    /// this kind's series, plots and trajectory.
    #[serde(default)]
    pub engine: EngineName,
}

/// md.run's `observables`: membrane.analyze's parameters and the interval between frames.
/// Unknown fields are refused by [`validate`] (serde cannot with the flattened parameters).
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
pub struct OnTheFlySpec {
    /// Interval between analysed frames, ps (a whole number of steps).
    pub interval_ps: f64,
    #[serde(flatten)]
    pub parameters: ObservableSpec,
}

/// Most restraint or constant-force terms a run takes.
const MAX_EXTERNAL_TERMS: usize = 64;

fn checkpoint_interval() -> f64 {
    120.0
}

pub(super) fn steps(path: &str, interval_ps: f64, dt_ps: f64) -> Result<u64, FieldError> {
    let steps = (interval_ps / dt_ps).round();
    if (steps * dt_ps - interval_ps).abs() > 1e-6 * interval_ps.max(dt_ps) {
        return Err(FieldError::new(
            path,
            format!("{interval_ps} ps is not a whole number of {dt_ps} ps steps"),
        ));
    }
    Ok(steps as u64)
}

pub(super) struct Plan {
    pub(super) total_steps: u64,
    /// Steps of each segment (none without `segments`).
    pub(super) segment_steps: Vec<u64>,
    pub(super) report_steps: u64,
    pub(super) frame_steps: u64,
    /// Steps between pressure profiles (0: none).
    profile_steps: u64,
    /// Steps between frames of the on-the-fly observables (0: none).
    observable_steps: u64,
    pub(super) settings: IntegratorSettings,
    /// The barostat, at constant pressure.
    barostat: Option<BarostatSettings>,
}

impl Plan {
    /// The DCD clock of a run of this plan whose frame 0 is at `first_step`.
    fn dcd_clock(&self, first_step: u64) -> DcdClock {
        DcdClock {
            timestep_ps: self.settings.dt_ps,
            frame_steps: self.frame_steps.max(1),
            first_step,
        }
    }
}

fn plan(s: &RunSpec) -> Result<Plan, FieldError> {
    let i = &s.integrator;
    check("integrator.time_step_fs", i.time_step_fs, 0.05, 8.0)?;
    check("integrator.temperature_k", i.temperature_k, 0.0, 20_000.0)?;
    check("integrator.friction_per_ps", i.friction_per_ps, 0.0, 1000.0)?;
    check_count(
        "integrator.short_range_every",
        i.short_range_every as usize,
        1,
        16,
    )?;
    check_count(
        "integrator.long_range_every",
        i.long_range_every as usize,
        1,
        64,
    )?;
    if !i.long_range_every.is_multiple_of(i.short_range_every) {
        return Err(FieldError::new(
            "integrator.long_range_every",
            "must be a multiple of short_range_every",
        ));
    }
    let dt_ps = i.time_step_fs * 1e-3;
    let (duration_ps, segment_steps) = segments::planned(s, dt_ps, i.long_range_every)?;
    let total_steps = if segment_steps.is_empty() {
        check("duration_ps", duration_ps, dt_ps, 1e6)?;
        steps("duration_ps", duration_ps, dt_ps)?
    } else {
        segment_steps.iter().sum()
    };
    check(
        "report_interval_ps",
        s.report_interval_ps,
        dt_ps,
        duration_ps,
    )?;
    let report_steps = steps("report_interval_ps", s.report_interval_ps, dt_ps)?;
    let frame_steps = if s.trajectory.interval_ps == 0.0 {
        0
    } else {
        check(
            "trajectory.interval_ps",
            s.trajectory.interval_ps,
            dt_ps,
            1e6,
        )?;
        steps("trajectory.interval_ps", s.trajectory.interval_ps, dt_ps)?
    };
    let profile_steps = match &s.pressure_profile {
        Some(p) => profile_steps(p, dt_ps, i.long_range_every, duration_ps)?,
        None => 0,
    };
    let observable_steps = match &s.observables {
        Some(o) => {
            check("observables.interval_ps", o.interval_ps, dt_ps, duration_ps)?;
            o.parameters.check("observables.")?;
            steps("observables.interval_ps", o.interval_ps, dt_ps)?
        }
        None => 0,
    };
    let barostat = s
        .barostat
        .as_ref()
        .map(BarostatSpec::settings)
        .transpose()?;
    if barostat.is_some() {
        if i.scheme != Scheme::Langevin {
            return Err(FieldError::new(
                "barostat",
                "a Monte Carlo barostat samples at the thermostat's temperature: it needs \
                 \"integrator\": {\"scheme\": \"langevin\"}",
            ));
        }
        if s.pressure_profile.is_some() {
            return Err(FieldError::new(
                "barostat",
                "the pressure profile's slabs need a fixed box: take it in an NVT run chained \
                 from this one ({\"structure\": {\"job\": id}})",
            ));
        }
    }
    Ok(Plan {
        total_steps,
        segment_steps,
        report_steps,
        frame_steps,
        profile_steps,
        observable_steps,
        settings: IntegratorSettings {
            dt_ps,
            thermostat: match i.scheme {
                Scheme::Langevin => Thermostat::Langevin {
                    temperature_k: i.temperature_k,
                    friction_per_ps: i.friction_per_ps,
                },
                Scheme::Verlet => Thermostat::None,
            },
            short_range_every: i.short_range_every,
            long_range_every: i.long_range_every,
            remove_com_every: i.remove_com_every,
            seed: i.seed,
        },
        barostat,
    })
}

pub fn validate(spec: &Value, limits: &Limits) -> Result<(), FieldError> {
    if let Some(observables) = spec.get("observables") {
        known_fields::<OnTheFlySpec>(observables, "observables.")?;
    }
    let s: RunSpec = parse(spec)?;
    let plan = checked_plan(&s)?;
    if let Some(engine) = s.engine.external() {
        let engine = engine.engine();
        limits
            .engines
            .check(engine)
            .map_err(|why| FieldError::new("engine", why))?;
        if s.pressure_profile.is_some() {
            return Err(FieldError::new(
                "pressure_profile",
                format!(
                    "the pressure profile is computed by this engine only, not by {}",
                    engine.name()
                ),
            ));
        }
        if s.barostat.is_some() {
            return Err(FieldError::new(
                "barostat",
                format!(
                    "the barostat runs on this engine only, not on {}",
                    engine.name()
                ),
            ));
        }
        this_engine_only(&s, engine.name())?;
        if s.observables.is_some() {
            return Err(FieldError::new(
                "observables",
                format!(
                    "on-the-fly observables are computed by this engine only, not by {}: \
                     analyse the run's trajectory with membrane.analyze",
                    engine.name()
                ),
            ));
        }
        if s.minimize.max_iterations > 0 {
            return Err(FieldError::new(
                "minimize.max_iterations",
                format!(
                    "minimisation runs on this engine only: minimise in an md.run first and \
                     start the {} run from it ({{\"structure\": {{\"job\": id}}}})",
                    engine.name()
                ),
            ));
        }
        // The engines' run lengths are not bounded by this server's job size.
        return Ok(());
    }
    // Job size in 1e9 atom-steps; presets know their atom count, uploads are checked at run.
    // Presets are checked here; uploads when the job has loaded them.
    let preset = match &s.structure {
        StructureSpec::Preset(super::spec::StructurePreset::FsBilayer) => {
            Some(md::structures::FS_BILAYER_PDB)
        }
        StructureSpec::Preset(super::spec::StructurePreset::WaterBox) => {
            Some(md::structures::WATER_BOX_PDB)
        }
        StructureSpec::Upload(_) | StructureSpec::Job { .. } | StructureSpec::Assemble(_) => None,
    };
    if let Some(text) = preset {
        let pdb = md::pdb::PdbStructure::parse(text)
            .map_err(|e| FieldError::new("structure", e.to_string()))?;
        let selection = Selection::parse(&s.trajectory.selection)
            .map_err(|e| FieldError::new("trajectory.selection", e.to_string()))?;
        let stored = selection.atoms(&pdb, &pdb.positions_nm()).len();
        check_job_size(pdb.atoms.len(), &plan, limits)?;
        check_trajectory(stored, &plan)?;
    }
    Ok(())
}

/// Every check of an md.run spec that does not depend on the server's limits or the structure's
/// size (what `md.export` shares), and the step plan.
pub(super) fn checked_plan(s: &RunSpec) -> Result<Plan, FieldError> {
    s.structure.validate("structure")?;
    s.nonbonded.validate("nonbonded")?;
    if s.nonbonded.verlet_buffer_tolerance.is_some()
        && s.nonbonded.precision == Some(super::spec::PrecisionSpec::Double)
    {
        return Err(FieldError::new(
            "nonbonded.verlet_buffer_tolerance",
            "needs \"precision\": \"mixed\": double precision is the reference arithmetic and \
             keeps the exact list",
        ));
    }
    check_count(
        "minimize.max_iterations",
        s.minimize.max_iterations,
        0,
        100_000,
    )?;
    check(
        "minimize.force_tolerance_kj_mol_nm",
        s.minimize.force_tolerance_kj_mol_nm,
        1e-3,
        1e7,
    )?;
    let plan = plan(s)?;
    check(
        "checkpoint_interval_s",
        s.checkpoint_interval_s,
        1.0,
        86_400.0,
    )?;
    Selection::parse(&s.trajectory.selection)
        .map_err(|e| FieldError::new("trajectory.selection", e.to_string()))?;
    check_external("", &s.restraints, &s.forces, plan.settings.dt_ps)?;
    Ok(plan)
}

/// The checks of `restraints` and `forces` at `prefix` (the spec's own: "", a segment's:
/// "segments[i].").
pub(super) fn check_external(
    prefix: &str,
    restraints: &[RestraintSpec],
    forces: &[ForceSpec],
    dt_ps: f64,
) -> Result<(), FieldError> {
    let restraints_path = format!("{prefix}restraints");
    check_count(&restraints_path, restraints.len(), 0, MAX_EXTERNAL_TERMS)?;
    for (i, r) in restraints.iter().enumerate() {
        let path = format!("{restraints_path}[{i}]");
        Selection::parse(&r.selection)
            .map_err(|e| FieldError::new(format!("{path}.selection"), e.to_string()))?;
        check(
            &format!("{path}.k_kcal_mol_angstrom2"),
            r.k_kcal_mol_angstrom2,
            0.0,
            1e6,
        )?;
        axes(&r.axes).map_err(|e| FieldError::new(format!("{path}.axes"), e))?;
    }
    let forces_path = format!("{prefix}forces");
    check_count(&forces_path, forces.len(), 0, MAX_EXTERNAL_TERMS)?;
    for (i, f) in forces.iter().enumerate() {
        let path = format!("{forces_path}[{i}]");
        Selection::parse(&f.selection)
            .map_err(|e| FieldError::new(format!("{path}.selection"), e.to_string()))?;
        for (a, v) in f.force_kcal_mol_angstrom.iter().enumerate() {
            check(
                &format!("{path}.force_kcal_mol_angstrom[{a}]"),
                *v,
                -1e4,
                1e4,
            )?;
        }
        reselect_steps(&path, f, dt_ps)?;
    }
    Ok(())
}

/// Steps between the choices of a dynamic selection (None: a static one).
fn reselect_steps(path: &str, f: &ForceSpec, dt_ps: f64) -> Result<Option<u64>, FieldError> {
    let Some(interval_ps) = f.reselect_interval_ps else {
        return Ok(None);
    };
    let path = format!("{path}.reselect_interval_ps");
    check(&path, interval_ps, dt_ps, 1e6)?;
    steps(&path, interval_ps, dt_ps).map(Some)
}

/// Segments and the first force with a dynamic selection, refused on `engine` (they run on
/// this one only).
pub(super) fn this_engine_only(s: &RunSpec, engine: &str) -> Result<(), FieldError> {
    segments::refused(s, engine)?;
    match s
        .forces
        .iter()
        .position(|f| f.reselect_interval_ps.is_some())
    {
        Some(i) => Err(FieldError::new(
            format!("forces[{i}].reselect_interval_ps"),
            format!("dynamic selections are chosen by this engine only, not by {engine}"),
        )),
        None => Ok(()),
    }
}

/// The job-size limit, in 1e9 atom-steps (checked for presets at submission; the size of an
/// upload is known only when the job reads it).
fn check_job_size(atoms: usize, plan: &Plan, limits: &Limits) -> Result<(), FieldError> {
    let size = atoms as f64 * plan.total_steps as f64 / 1e9;
    if size > limits.max_job_size as f64 {
        return Err(FieldError::new(
            "duration_ps",
            format!(
                "{size:.0} × 1e9 atom-steps exceeds this server's limit of {}",
                limits.max_job_size
            ),
        ));
    }
    Ok(())
}

/// The trajectory's size cap.
pub(super) fn check_trajectory(stored_atoms: usize, plan: &Plan) -> Result<(), FieldError> {
    if let Some(frames) = plan.total_steps.checked_div(plan.frame_steps) {
        let floats = stored_atoms as f64 * 3.0 * (frames + 1) as f64;
        if floats > MAX_TRAJECTORY_FLOATS {
            return Err(FieldError::new(
                "trajectory.interval_ps",
                format!(
                    "{floats:.1e} stored coordinates exceed {MAX_TRAJECTORY_FLOATS:.0e}: store fewer atoms or fewer frames"
                ),
            ));
        }
    }
    Ok(())
}

/// "xz" → [true, false, true].
fn axes(text: &str) -> Result<[bool; 3], String> {
    let mut axes = [false; 3];
    for c in text.chars() {
        match c {
            'x' => axes[0] = true,
            'y' => axes[1] = true,
            'z' => axes[2] = true,
            _ => return Err(format!("{c:?} is not an axis: use letters of \"xyz\"")),
        }
    }
    if axes == [false; 3] {
        return Err("name at least one of x, y, z".into());
    }
    Ok(axes)
}

/// kJ/mol/nm² per kcal/mol/Å², and kJ/mol/nm per kcal/mol/Å.
const KJ_NM2_PER_KCAL_A2: f64 = KJ_PER_KCAL * 100.0;
const KJ_NM_PER_KCAL_A: f64 = KJ_PER_KCAL * 10.0;

/// The engine's k′ (E = ½ k′ d², kJ/mol/nm²) of a spec's k (NAMD's E = k d², kcal/mol/Å²; the
/// thesis ran NAMD): k′ = 2k, so 20 kcal/mol/Å² is
/// [`md::restraints::THESIS_RESTRAINT_K_KJ_PER_MOL_NM2`].
pub(super) fn restraint_k_kj_per_mol_nm2(k_kcal_mol_angstrom2: f64) -> f64 {
    2.0 * k_kcal_mol_angstrom2 * KJ_NM2_PER_KCAL_A2
}

/// The restraints, constant forces and dynamic selections of a run or one of its segments.
pub(super) type ExternalTerms = (
    Vec<PositionRestraints>,
    Vec<ConstantForce>,
    Vec<Reselection>,
);

/// Where a set of terms is selected: the positions (which restraints refer to) and box, and
/// whether static selections see the positions wrapped into the box (dynamic ones always do).
pub(super) struct SelectedAt<'a> {
    pub positions_nm: &'a [Vec3],
    pub box_nm: Vec3,
    pub wrapped: bool,
}

/// The restraints and forces of the spec on this structure (references: its input positions).
/// A dynamic selection's atoms are chosen here at those positions wrapped into the box, as its
/// choices during the run are; at least one atom, as for a static one.
pub(super) fn external(
    s: &RunSpec,
    loaded: &Loaded,
) -> Result<(Vec<PositionRestraints>, Vec<ConstantForce>), JobError> {
    let (restraints, forces, _) = own_terms(s, loaded)?;
    Ok((restraints, forces))
}

/// The spec's own restraints and forces ([`external`]) with the dynamic forces' rules.
fn own_terms(s: &RunSpec, loaded: &Loaded) -> Result<ExternalTerms, JobError> {
    let at = SelectedAt {
        positions_nm: &loaded.positions,
        box_nm: loaded.system.box_nm,
        wrapped: false,
    };
    let dt_ps = s.integrator.time_step_fs * 1e-3;
    let structure = Arc::new(loaded.pdb.clone());
    terms("", &s.restraints, &s.forces, &structure, &at, dt_ps).map_err(failed)
}

/// The series' columns after the box's: the dynamic forces' counts (of each segment, in a
/// run with `segment_first_steps`), then the segment.
fn series_layout(s: &RunSpec, segment_first_steps: Option<Vec<u64>>) -> SeriesLayout {
    let dynamic_of = |k: usize, forces: &[ForceSpec]| -> Vec<(usize, usize)> {
        (forces.iter().enumerate())
            .filter(|(_, f)| f.reselect_interval_ps.is_some())
            .map(|(i, _)| (k, i))
            .collect()
    };
    let dynamic = match &s.segments {
        Some(segments) => (segments.iter().enumerate())
            .flat_map(|(k, g)| dynamic_of(k, &g.forces))
            .collect(),
        None => dynamic_of(0, &s.forces),
    };
    SeriesLayout {
        dynamic,
        segment_first_steps,
    }
}

/// The terms of `restraints` and `forces` (at `prefix` in the spec) selected `at`, with the
/// rules that choose the dynamic forces' atoms during the run, in the order of `forces`. Every
/// selection must select an atom.
pub(super) fn terms(
    prefix: &str,
    restraints: &[RestraintSpec],
    forces: &[ForceSpec],
    structure: &Arc<PdbStructure>,
    at: &SelectedAt,
    dt_ps: f64,
) -> Result<ExternalTerms, String> {
    let select = |path: String, text: &str, dynamic: bool| -> Result<Vec<usize>, String> {
        let selection = Selection::parse(text).map_err(|e| format!("{path}: {e}"))?;
        let atoms = if dynamic || at.wrapped {
            selection.atoms_in_box(structure, at.positions_nm, at.box_nm)
        } else {
            selection.atoms(structure, at.positions_nm)
        };
        if atoms.is_empty() {
            return Err(format!("{path} {text:?} selects no atom of this structure"));
        }
        Ok(atoms)
    };
    let mut restrained = Vec::new();
    for (i, r) in restraints.iter().enumerate() {
        let atoms = select(
            format!("{prefix}restraints[{i}].selection"),
            &r.selection,
            false,
        )?;
        restrained.push(
            PositionRestraints::at_current_positions(
                atoms,
                at.positions_nm,
                restraint_k_kj_per_mol_nm2(r.k_kcal_mol_angstrom2),
            )
            .with_axes(axes(&r.axes)?),
        );
    }
    let mut pushed = Vec::new();
    let mut reselections = Vec::new();
    for (i, f) in forces.iter().enumerate() {
        let path = format!("{prefix}forces[{i}]");
        let every_steps = reselect_steps(&path, f, dt_ps).map_err(|e| e.to_string())?;
        pushed.push(ConstantForce {
            atoms: select(
                format!("{path}.selection"),
                &f.selection,
                every_steps.is_some(),
            )?,
            force_kj_per_mol_nm: f.force_kcal_mol_angstrom.map(|x| x * KJ_NM_PER_KCAL_A),
        });
        if let Some(every_steps) = every_steps {
            let selection = Selection::parse(&f.selection).map_err(|e| format!("{path}: {e}"))?;
            reselections.push(Reselection::new(
                i,
                selection,
                structure.clone(),
                every_steps,
            ));
        }
    }
    Ok((restrained, pushed, reselections))
}

fn failed(message: impl Into<String>) -> JobError {
    JobError::Failed(message.into())
}

/// "atom 1234 (DMP 12 C21)".
fn describe_atom(loaded: &Loaded, atom: usize) -> String {
    match loaded.pdb.atoms.get(atom) {
        Some(a) => format!(
            "atom {atom} ({} {} {})",
            a.residue_name, a.residue_number, a.name
        ),
        None => format!("atom {atom}"),
    }
}

pub(super) fn topology(loaded: &Loaded, atoms: &[usize], selection: &str) -> traj::Topology {
    let mut labels = std::collections::BTreeMap::new();
    let residue_of: Vec<u32> = {
        let mut r = vec![0u32; loaded.pdb.atoms.len()];
        for (index, residue) in loaded.pdb.residues.iter().enumerate() {
            for atom in residue.atoms.clone() {
                r[atom] = index as u32;
            }
        }
        r
    };
    labels.insert(
        "residue".to_string(),
        atoms.iter().map(|&i| residue_of[i]).collect(),
    );
    traj::Topology {
        description: format!(
            "MD atoms (selection {selection:?}); positions in nm; labels.residue indexes the structure's residues"
        ),
        particle: atoms.iter().map(|&i| i as u32).collect(),
        labels,
    }
}

/// What a resumed md.run may change and still continue from its checkpoint: the settings a
/// blow-up is fixed with (a smaller time step, gentler multiple time stepping, a cooler or
/// more strongly coupled thermostat) and the checkpoint interval. They act only on the steps
/// still to come: the checkpoint's positions, velocities and pair list are a state of the same
/// system under any of them, and every force group is evaluated anew at the resumed step
/// (`Dynamics::resume`). Every other field is the system (structure, parameters, nonbonded,
/// constraints, restraints, forces), its noise (seed, scheme), its start (minimize) or what
/// the files already written are (duration, report and frame intervals, trajectory): under
/// another value the checkpoint is not the beginning of this spec's run.
const CONTINUABLE: [&str; 6] = [
    "/integrator/time_step_fs",
    "/integrator/short_range_every",
    "/integrator/long_range_every",
    "/integrator/temperature_k",
    "/integrator/friction_per_ps",
    "/checkpoint_interval_s",
];

/// Where a run starts, from its job's checkpoint.
struct Resumed {
    /// The checkpoint to continue from, its steps counted in this spec's time step (None: the
    /// run starts from the beginning).
    checkpoint: Option<RunCheckpoint>,
    /// What the summary says about a checkpoint taken under another spec: the run continued
    /// from it (`continued_from_checkpoint`) or could not (`restarted`, why).
    note: Option<(&'static str, Value)>,
}

/// The job's checkpoint for a run of `spec` (`s`, planned as `new`): continued as it is under
/// the same spec, rebased to a smaller time step ([`checkpoint::steps_per_old_step`]) under one changed
/// only where [`CONTINUABLE`] allows, and otherwise left for a start from the beginning.
/// Rebased, the run keeps its files: the series and the frames go on at the same times, the
/// DCD under the header it started with ([`DcdClock`]); the MCAP's frames carry their time and
/// the step they were taken at, counted in the time step of then.
fn from_checkpoint(
    ctx: &JobContext,
    spec: &Value,
    s: &RunSpec,
    new: &Plan,
) -> Result<Resumed, JobError> {
    let restarted = |why: String| Resumed {
        checkpoint: None,
        note: Some(("restarted", json!(why))),
    };
    let continued = match checkpoint::load_continuing::<RunCheckpoint>(
        ctx,
        spec,
        "run",
        &CONTINUABLE,
    )? {
        Resume::Fresh => {
            return Ok(Resumed {
                checkpoint: None,
                note: None,
            });
        }
        Resume::Restart { not_continuable } => {
            return Ok(restarted(format!(
                "the checkpoint was taken under a spec that differs at {}; a run continues from \
                 its checkpoint only across changes of {}",
                not_continuable.join(", "),
                CONTINUABLE.join(", ")
            )));
        }
        Resume::Continue(c) if c.changed.is_empty() => {
            return Ok(Resumed {
                checkpoint: Some(c.state),
                note: None,
            });
        }
        Resume::Continue(c) => c,
    };
    let unplanned = |e: FieldError| failed(format!("the spec of the job's checkpoint: {e}"));
    let old: RunSpec = parse(&continued.spec).map_err(unplanned)?;
    let old_plan = plan(&old).map_err(unplanned)?;
    let (old_fs, new_fs) = (old.integrator.time_step_fs, s.integrator.time_step_fs);
    let Some(r) = checkpoint::steps_per_old_step(old_fs, new_fs) else {
        return Ok(restarted(format!(
            "the time step changed from {old_fs} fs to {new_fs} fs; a run continues from its \
             checkpoint only with a step that divides the checkpoint's a whole number of times"
        )));
    };
    let mut c = continued.state;
    c.dcd_clock.get_or_insert(old_plan.dcd_clock(c.first_step));
    c.state.step *= r;
    c.first_step *= r;
    let mut note = json!({
        "step": c.state.step,
        "time_ps": c.state.step as f64 * new.settings.dt_ps,
        "changed": continued.changed,
    });
    if old_fs != new_fs {
        note["time_step_fs"] = json!([old_fs, new_fs]);
    }
    Ok(Resumed {
        checkpoint: Some(c),
        note: Some(("continued_from_checkpoint", note)),
    })
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: RunSpec = parse(spec).map_err(|e| failed(e.to_string()))?;
    if let Some(engine) = s.engine.external() {
        return super::external::run(spec, &s, engine, ctx);
    }
    let plan = plan(&s).map_err(|e| failed(e.to_string()))?;
    let mut loaded = load(&s.structure, &s.parameters, &s.constraints, ctx)?;
    let n = loaded.system.n_atoms();
    let selection = Selection::parse(&s.trajectory.selection)
        .map_err(|e| failed(format!("trajectory.selection: {e}")))?;
    let stored_atoms = selection.atoms(&loaded.pdb, &loaded.positions);
    check_trajectory(stored_atoms.len(), &plan).map_err(|e| failed(e.to_string()))?;
    if plan.frame_steps > 0 && stored_atoms.is_empty() {
        return Err(failed(format!(
            "trajectory.selection {:?} selects no atom of this structure",
            s.trajectory.selection
        )));
    }
    let settings = s
        .nonbonded
        .settings(loaded.system.box_nm, super::spec::PrecisionSpec::Mixed);
    let box_nm = loaded.system.box_nm;
    let constraints = Constraints::new(&loaded.system, 1e-8).map_err(failed)?;
    let box_measures = BoxMeasures::of(&loaded.pdb, &loaded.system.masses_amu);
    let Resumed {
        checkpoint: mut resumed,
        note,
    } = from_checkpoint(ctx, spec, &s, &plan)?;
    // A run continued from another job's final state counts its steps on from that state's.
    let first_step = match (&resumed, &loaded.start) {
        (Some(c), _) => c.first_step,
        (None, Some(Start::Continue(state))) => state.step,
        _ => 0,
    };
    let segment_state = resumed.as_mut().and_then(|c| c.segments.take());
    let segment_run = (s.segments.as_deref())
        .map(|segments| {
            let dt_ps = plan.settings.dt_ps;
            SegmentRun::new(
                segments,
                &plan.segment_steps,
                dt_ps,
                &loaded,
                first_step,
                segment_state,
            )
        })
        .map(RefCell::new);
    let (restraints, forces, reselections) = match &segment_run {
        Some(run) => run.borrow_mut().terms()?,
        None => own_terms(&s, &loaded)?,
    };
    let mut evaluator = ForceEvaluator::new(loaded.system.clone(), settings)
        .and_then(|e| e.with_external(restraints, forces))
        .and_then(|e| e.with_reselections(reselections))
        .map_err(failed)?;
    let list_schedule = s
        .nonbonded
        .verlet_buffer_tolerance
        .map(|tolerance| scheduled_pair_list(&mut evaluator, &loaded, &s, &plan, tolerance))
        .transpose()?;
    let layout = series_layout(
        &s,
        segment_run
            .as_ref()
            .map(|r| r.borrow().first_steps().to_vec()),
    );
    let series_columns = layout.columns();
    let series_header: Vec<&str> = series_columns.iter().map(String::as_str).collect();
    let topology = topology(&loaded, &stored_atoms, &s.trajectory.selection);
    let resumed_from_step = resumed.as_ref().map(|c| c.state.step);
    let end_step = first_step + plan.total_steps;
    let dcd_clock = resumed.as_ref().and_then(|c| c.dcd_clock);
    let clock = dcd_clock.unwrap_or(plan.dcd_clock(first_step));
    let dcd_layout = s.trajectory.dcd.then_some(DcdLayout {
        atoms: stored_atoms.len(),
        timestep_ps: clock.timestep_ps,
        frame_steps: clock.frame_steps,
        first_step: clock.first_step,
        box_nm,
    });
    let (mut dynamics, outputs, minimisation) = match resumed {
        Some(c) => {
            let trajectory = (plan.frame_steps > 0)
                .then(|| TrajectoryFiles::resume(ctx.dir(), &topology, dcd_layout, c.frames))
                .transpose()?;
            let series = SeriesFile::resume(ctx.dir(), SERIES, &series_header, c.series)?;
            let pressure_profile = match (plan.profile_steps, c.pressure_profile) {
                (0, _) => None,
                (_, Some(mark)) => Some(SeriesFile::resume(
                    ctx.dir(),
                    PROFILE,
                    &PROFILE_COLUMNS,
                    mark,
                )?),
                (_, None) => Some(SeriesFile::create(ctx.dir(), PROFILE, &PROFILE_COLUMNS)?),
            };
            // The checkpoint's box (a barostat's) before the pair list built in it.
            if let Some(box_nm) = c.box_nm {
                evaluator.set_box(box_nm).map_err(failed)?;
            }
            if let Some(reference) = &c.pair_list_reference {
                restore_pair_list(&mut evaluator, reference, c.pair_list_schedule.as_ref())?;
            }
            evaluator
                .restore_reselections(c.reselections)
                .map_err(|e| failed(format!("the checkpoint's dynamic selections: {e}")))?;
            let observables = s
                .observables
                .as_ref()
                .map(|o| OnTheFly::new(&loaded, o, c.observables))
                .transpose()?;
            let dynamics = Dynamics::resume(evaluator, constraints, plan.settings, c.state)
                .and_then(|d| with_barostat(d, &plan, c.barostat))
                .map_err(failed)?;
            let outputs = StreamedOutputs {
                series,
                trajectory,
                stored_atoms,
                pressure_profile,
                observables,
                box_measures,
                layout,
            };
            (dynamics, outputs, c.minimisation)
        }
        None => {
            let (dynamics, minimisation) = match loaded.start.take() {
                Some(Start::Continue(state)) => {
                    if let Some(reference) = &state.pair_list_reference {
                        restore_pair_list(
                            &mut evaluator,
                            reference,
                            state.pair_list_schedule.as_ref(),
                        )?;
                    }
                    evaluator.start_reselections(&state.positions_nm);
                    let barostat_state = state.barostat.map(|b| *b);
                    let state = DynamicsState {
                        step: state.step,
                        positions_nm: state.positions_nm,
                        velocities_nm_per_ps: state.velocities_nm_per_ps,
                    };
                    let dynamics = Dynamics::resume(evaluator, constraints, plan.settings, state)
                        .and_then(|d| with_barostat(d, &plan, barostat_state))
                        .map_err(failed)?;
                    (dynamics, None)
                }
                _ => fresh_start(&s, &plan, &loaded, evaluator, constraints, ctx)?,
            };
            let trajectory = (plan.frame_steps > 0)
                .then(|| TrajectoryFiles::create(ctx.dir(), &topology, dcd_layout))
                .transpose()?;
            let pressure_profile = (plan.profile_steps > 0)
                .then(|| SeriesFile::create(ctx.dir(), PROFILE, &PROFILE_COLUMNS))
                .transpose()?;
            let observables = s
                .observables
                .as_ref()
                .map(|o| OnTheFly::new(&loaded, o, None))
                .transpose()?;
            let mut outputs = StreamedOutputs {
                series: SeriesFile::create(ctx.dir(), SERIES, &series_header)?,
                trajectory,
                stored_atoms,
                pressure_profile,
                observables,
                box_measures,
                layout,
            };
            // The series, the trajectory and the observables start with the run's first state.
            outputs.append_row(&dynamics)?;
            outputs.append_frame(&dynamics)?;
            outputs.observe(&dynamics)?;
            (dynamics, outputs, minimisation)
        }
    };
    // Only the series rows read the energies.
    dynamics.set_energy_interval(plan.report_steps);
    let outputs = RefCell::new(outputs);
    let mut profiles = match &s.pressure_profile {
        Some(p) => Some(Profiles {
            every_steps: plan.profile_steps,
            local: LocalPressure::new(&dynamics, p.slab_nm)
                .map_err(|e| failed(format!("pressure_profile: {e}")))?,
            outputs: &outputs,
        }),
        None => None,
    };
    let mut control = JobControl::new(
        ctx,
        first_step,
        plan.total_steps,
        dynamics.state.step,
        segment_run.as_ref(),
    );
    let mut blown_up = false;
    // A cancel or a blow-up ends the run; the series, trajectory and summary so far are
    // written like a complete run's, and the job then ends with the error (checkpoint kept).
    let mut series_rows = SeriesRows {
        every_steps: plan.report_steps,
        outputs: &outputs,
    };
    let mut frames = Frames {
        every_steps: plan.frame_steps,
        outputs: &outputs,
    };
    let mut checkpoints = Checkpoints {
        every: Duration::from_secs_f64(s.checkpoint_interval_s),
        ctx,
        spec,
        first_step,
        minimisation: &minimisation,
        dcd_clock,
        outputs: &outputs,
        segments: segment_run.as_ref(),
    };
    let mut observed = Observed {
        every_steps: plan.observable_steps,
        outputs: &outputs,
    };
    let mut reporters: Vec<&mut dyn Reporter<JobError>> =
        vec![&mut series_rows, &mut frames, &mut observed];
    if let Some(p) = &mut profiles {
        reporters.push(p);
    }
    // Last: a checkpoint records what the reporters of its step wrote.
    reporters.push(&mut checkpoints);
    let stopped = dynamics
        .run_until(end_step, &mut reporters, &mut control)
        .err()
        .map(|stop| match stop {
            RunStop::BlowUp(b) => {
                blown_up = true;
                failed(format!(
                    "blow-up at step {}: {}: {}",
                    b.step,
                    describe_atom(&loaded, b.atom),
                    b.cause
                ))
            }
            RunStop::Stopped(why) => why,
        });
    let wall_s = control.started.elapsed().as_secs_f64();
    let ns_per_day = control.ns_per_day(&dynamics);
    let ns_per_day_second_half = control.ns_per_day_second_half(&dynamics);
    let start_step = control.start_step;
    drop(reporters);
    drop(profiles);
    let segment_run = segment_run.as_ref().map(RefCell::borrow);
    let outputs = outputs.into_inner();
    let trajectory_frames = outputs.frames();
    let stored = outputs.stored_atoms.len();
    if let Some(t) = outputs.trajectory {
        t.finish(ctx)?;
    }
    let series = outputs.series.finish(ctx)?;
    plot_series(ctx, &series)?;
    let barostat_summary = match dynamics.barostat() {
        Some(b) => {
            barostat::plot_box(ctx, &series, BOX_COLUMN)?;
            Some(barostat::summary(b, &series, BOX_COLUMN))
        }
        None => None,
    };
    let pressure_profile = match outputs.pressure_profile {
        Some(table) => {
            let rows = table.finish(ctx)?;
            Some(pressure::conclude(ctx, &rows)?)
        }
        None => None,
    };
    let observables = outputs
        .observables
        .map(|o| o.conclude(ctx, &loaded.source))
        .transpose()?;
    // After a blow-up the state is no state to continue from.
    if !blown_up {
        let state = FinalState {
            step: dynamics.state.step,
            time_ps: dynamics.state.step as f64 * plan.settings.dt_ps,
            timestep_ps: plan.settings.dt_ps,
            seed: s.integrator.seed,
            box_nm: dynamics.box_nm(),
            positions_nm: dynamics.state.positions_nm.clone(),
            velocities_nm_per_ps: dynamics.state.velocities_nm_per_ps.clone(),
            pair_list_reference: dynamics.evaluator.pair_list_reference().map(<[_]>::to_vec),
            pair_list_schedule: dynamics.evaluator.pair_list_schedule_state(),
            // A chained run continues the last segment: its restraints refer to where it began.
            reference_positions_nm: match &segment_run {
                Some(run) => run.state.start_positions_nm.clone(),
                None => loaded.positions.clone(),
            },
            barostat: dynamics.barostat().map(|b| Box::new(b.state.clone())),
        };
        let bytes = serde_json::to_vec(&state).map_err(|e| failed(format!("final state: {e}")))?;
        ctx.write_artifact(FINAL_STATE, "application/json", &bytes)?;
    }
    if !blown_up && !dynamics.state.step.is_multiple_of(plan.report_steps) {
        dynamics
            .refresh_energies()
            .map_err(|b| failed(format!("energies of the last step: {b}")))?;
    }
    let last = dynamics.thermodynamic_state();
    let tail = &series[series.len() / 2..];
    let mean = |column: usize| tail.iter().map(|r| r[column]).sum::<f64>() / tail.len() as f64;
    let mut summary = json!({
        "atoms": n,
        "source": loaded.source,
        "first_step": first_step,
        "steps": dynamics.state.step,
        "resumed_from_step": resumed_from_step,
        "simulated_ps": (dynamics.state.step - first_step) as f64 * plan.settings.dt_ps,
        "time_ps": dynamics.state.step as f64 * plan.settings.dt_ps,
        "ns_per_day": ns_per_day,
        "ns_per_day_second_half": ns_per_day_second_half,
        "wall_seconds": wall_s,
        "degrees_of_freedom": dynamics.degrees_of_freedom(),
        "pair_list_builds": dynamics.evaluator.pair_list_builds(),
        "pair_list": list_schedule,
        "precision": format!("{:?}", settings.precision).to_lowercase(),
        "final": {
            "potential_kJ_mol": last.potential_kj,
            "potential_kcal_mol": last.potential_kj / KJ_PER_KCAL,
            "kinetic_kJ_mol": last.kinetic_kj,
            "temperature_K": last.temperature_k,
            "energies_kJ_mol": last.energies.named().iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
        },
        "series": {"file": SERIES, "rows": series.len()},
        "second_half_means": {
            "temperature_K": mean(4),
            "pressure_bar": mean(5),
            "potential_kJ_mol": mean(1),
        },
        "minimisation": minimisation,
        "pressure_profile": pressure_profile,
        "observables": observables,
        "barostat": barostat_summary,
        "dynamic_forces": dynamic_forces_summary(
            segment_run.as_ref().map_or(&s.forces, |r| &r.current().forces),
            &dynamics,
        ),
        "segments": segment_run.as_ref().map(|r| r.summary(end_step)),
        "trajectory": {
            "frames": trajectory_frames,
            "atoms": stored,
            "selection": s.trajectory.selection,
        },
    });
    if let Some((key, value)) = note {
        summary[key] = value;
    }
    let summary = output::conclude(
        ctx,
        summary,
        stopped,
        Some(dynamics.state.step),
        |summary| json!({"kind": "md.run", "spec": spec, "summary": summary}),
    )?;
    if dynamics.state.step > start_step {
        ctx.progress_with_rate(1.0, ns_per_day, "ns/day");
    } else {
        ctx.progress(1.0);
    }
    Ok(summary)
}

/// Each dynamic selection at the end of the run (of `forces`, the spec's or the last segment's;
/// null without any): its force, selection, the atoms it pushes now and the distinct atoms it
/// has pushed since the run (or the segment) started.
fn dynamic_forces_summary(forces: &[ForceSpec], dynamics: &Dynamics) -> Value {
    let evaluator = &dynamics.evaluator;
    let forces: Vec<Value> = (evaluator.reselections().iter())
        .map(|r| {
            json!({
                "force": r.force,
                "selection": forces[r.force].selection,
                "reselect_interval_ps": forces[r.force].reselect_interval_ps,
                "atoms": evaluator.constant_forces()[r.force].atoms.len(),
                "entered": r.entered(),
            })
        })
        .collect();
    if forces.is_empty() {
        Value::Null
    } else {
        json!(forces)
    }
}

/// The dynamics with the plan's barostat (continuing `state`, a checkpoint's or a final
/// state's), or as they are at constant volume.
fn with_barostat(
    dynamics: Dynamics,
    plan: &Plan,
    state: Option<md::barostat::BarostatState>,
) -> Result<Dynamics, String> {
    match plan.barostat {
        Some(settings) => dynamics.with_barostat(settings, state),
        None => Ok(dynamics),
    }
}

/// Steepest descent of `positions` as `minimize` asks, polling the job's cancel; its report
/// for the summary.
pub(super) fn minimise(
    evaluator: &mut ForceEvaluator,
    constraints: &Constraints,
    positions: &mut [md::vector::Vec3],
    minimize: &MinimizeSpec,
    ctx: &JobContext,
) -> Result<Value, JobError> {
    let report = steepest_descent(
        evaluator,
        constraints,
        positions,
        &MinimizeSettings {
            force_tolerance: minimize.force_tolerance_kj_mol_nm,
            max_iterations: minimize.max_iterations,
            initial_step_nm: 0.01,
        },
        &|| ctx.is_cancelled(),
    )
    .map_err(|e| match e {
        MinimizeError::Cancelled { .. } => JobError::Cancelled,
        MinimizeError::Failed(why) => JobError::Failed(format!("minimisation: {why}")),
    })?;
    Ok(json!({
        "iterations": report.iterations,
        "initial_energy_kJ_mol": report.initial_energy_kj,
        "final_energy_kJ_mol": report.final_energy_kj,
        "max_force_kJ_mol_nm": report.max_force_kj_per_mol_nm,
        "converged": report.converged,
    }))
}

/// Puts the evaluator's pair list on the schedule GROMACS's Verlet-buffer estimate chooses at
/// `tolerance` (kJ/mol/ps per atom) for this system, temperature and time step, the density from
/// the structure's positions (so a resumed job chooses the same); returns what the summary
/// reports of it.
fn scheduled_pair_list(
    evaluator: &mut ForceEvaluator,
    loaded: &Loaded,
    s: &RunSpec,
    plan: &Plan,
    tolerance: f64,
) -> Result<Value, JobError> {
    let settings = &plan.settings;
    let model = evaluator.buffer_model(
        &loaded.positions,
        s.integrator.temperature_k,
        settings.dt_ps,
    );
    let schedule = ListSchedule::choose(&model, tolerance, settings.short_range_every, ROW_LIST);
    evaluator.set_pair_list_schedule(schedule).map_err(failed)?;
    let rc = evaluator.settings.cutoff_nm;
    Ok(json!({
        "verlet_buffer_tolerance_kJ_mol_ps": tolerance,
        "effective_density_per_nm3": model.density_per_nm3(),
        "outer_every_steps": schedule.outer_every_steps,
        "outer_radius_nm": schedule.outer_radius_nm,
        "outer_buffer_nm": schedule.outer_radius_nm - rc,
        "prune_every_steps": schedule.prune_every_steps,
        "inner_radius_nm": schedule.inner_radius_nm,
        "inner_buffer_nm": schedule.inner_radius_nm - rc,
        "estimated_drift_kJ_mol_ps": {"outer": schedule.outer_drift, "inner": schedule.inner_drift},
    }))
}

/// Rebuilds the pair list a checkpoint or final state left: with its schedule's prune when this
/// run has a schedule too, else from the build positions alone.
fn restore_pair_list(
    evaluator: &mut ForceEvaluator,
    reference: &[Vec3],
    schedule: Option<&PairListSchedule>,
) -> Result<(), JobError> {
    match schedule {
        Some(state) if evaluator.pair_list_schedule().is_some() => {
            evaluator.restore_pair_list_schedule(reference, state)
        }
        _ => evaluator.restore_pair_list(reference),
    }
    .map_err(failed)
}

/// A run from a structure's positions: steepest descent when asked, then Maxwell–Boltzmann
/// velocities at the thermostat's temperature from the run's seed.
fn fresh_start(
    s: &RunSpec,
    plan: &Plan,
    loaded: &Loaded,
    mut evaluator: ForceEvaluator,
    constraints: Constraints,
    ctx: &JobContext,
) -> Result<(Dynamics, Option<Value>), JobError> {
    let mut positions = loaded.positions.clone();
    let minimisation = if s.minimize.max_iterations > 0 {
        Some(minimise(
            &mut evaluator,
            &constraints,
            &mut positions,
            &s.minimize,
            ctx,
        )?)
    } else {
        None
    };
    let velocities = md::velocities::maxwell_boltzmann(
        &loaded.system.masses_amu,
        &positions,
        &constraints,
        s.integrator.temperature_k,
        s.integrator.seed,
    )
    .map_err(failed)?;
    let state = DynamicsState {
        step: 0,
        positions_nm: positions,
        velocities_nm_per_ps: velocities,
    };
    let dynamics = Dynamics::start(evaluator, constraints, plan.settings, state)
        .and_then(|d| with_barostat(d, plan, None))
        .map_err(failed)?;
    Ok((dynamics, minimisation))
}

/// Energy, temperature and pressure against time, from the rows of `series.csv`.
pub(super) fn plot_series(ctx: &mut JobContext, rows: &[Vec<f64>]) -> Result<(), JobError> {
    // An engine that reports no pressure leaves its columns NaN: those curves stay empty.
    let series = |label: &str, column: usize| Curve {
        label: label.into(),
        points: rows
            .iter()
            .filter(|r| r[column].is_finite())
            .map(|r| (r[0], r[column]))
            .collect(),
        dashed: false,
    };
    let chart = |title: &str, y_label: &str, curves: Vec<Curve>| XyChart {
        title: title.into(),
        x_label: "t / ps".into(),
        y_label: y_label.into(),
        curves,
        points: vec![],
        y_range: None,
    };
    output::svg(
        ctx,
        "energy.svg",
        crate::plots::xy::render(&chart(
            "Energy",
            "E / (kJ/mol)",
            vec![series("potential", 1), series("total", 3)],
        )),
    )?;
    output::svg(
        ctx,
        "temperature.svg",
        crate::plots::xy::render(&chart(
            "Temperature",
            "T / K",
            vec![series("kinetic temperature", 4)],
        )),
    )?;
    output::svg(
        ctx,
        "pressure.svg",
        crate::plots::xy::render(&chart(
            "Pressure (virial of every term, PME and constraints included)",
            "P / bar",
            vec![
                series("P", 5),
                series("P_xx", 6),
                series("P_yy", 7),
                series("P_zz", 8),
            ],
        )),
    )?;
    Ok(())
}
