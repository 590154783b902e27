//! `membrane.analyze`: one streaming pass per source over the trajectory of a finished md.run
//! or an uploaded trajectory of another engine (every atom stored), feeding every observable of `engine/membrane` at once; the sources
//! overlay in each plot, as the thesis overlays FS, SP14 and SP9, and the thesis's FS numbers
//! stand beside the measured ones with the run length they came from.

use membrane::AnalysisError;
use membrane::profile_frame::{ProfileFrame, ProfileOrigin};
use membrane::substrate::Substrate;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::observables::{Concluded, ObservableSet, ObservableSpec, Topology};
use super::pass_checkpoint::{PassCheckpoints, Start};
use super::plots;
use super::pressure::{self, MembranePressure};
use super::source::{Source, SourceSpec};
use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{check, check_count, known_fields, parse};

fn one() -> usize {
    1
}

/// Unknown fields are refused by [`validate`] (serde cannot with the flattened parameters).
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
pub struct AnalyzeSpec {
    /// The trajectories (1..8), overlaid in every plot.
    pub sources: Vec<SourceSpec>,
    /// The first frame analysed (default 0).
    #[serde(default)]
    pub first_frame: usize,
    /// The last frame analysed (default: the trajectory's last).
    #[serde(default)]
    pub last_frame: Option<usize>,
    /// Every `stride`-th frame from `first_frame` (default 1).
    #[serde(default = "one")]
    pub stride: usize,
    /// Wall-clock seconds between checkpoints of the pass (default 120).
    #[serde(default = "checkpoint_interval")]
    pub checkpoint_interval_s: f64,
    /// The observables' parameters.
    #[serde(flatten)]
    pub observables: ObservableSpec,
}

fn checkpoint_interval() -> f64 {
    120.0
}

pub fn validate(spec: &Value, _limits: &Limits) -> Result<(), FieldError> {
    known_fields::<AnalyzeSpec>(spec, "")?;
    let s: AnalyzeSpec = parse(spec)?;
    check_count("sources", s.sources.len(), 1, 8)?;
    for (i, source) in s.sources.iter().enumerate() {
        source.check(i)?;
    }
    check_count("stride", s.stride, 1, 1_000_000)?;
    check("checkpoint_interval_s", s.checkpoint_interval_s, 0.0, 1e6)?;
    if let Some(last) = s.last_frame
        && last < s.first_frame
    {
        return Err(FieldError::new(
            "last_frame",
            format!("before first_frame {}", s.first_frame),
        ));
    }
    s.observables.check("")
}

/// Every observable of one source, concluded.
#[derive(Debug, Serialize)]
pub struct SourceResults {
    pub label: String,
    /// "job <id>" or "trajectory <id>".
    pub origin: String,
    pub structure: String,
    /// For a trajectory of a selection, which atoms it stores.
    pub stored_atoms: Option<String>,
    /// Each observable is computed where the trajectory stores the atoms it needs; `skipped`
    /// says why one is not.
    #[serde(flatten)]
    pub observed: Concluded,
    /// The md.run's pressure profiles in the membrane frame (Fig. 3.12), when it took them.
    pub pressure: Option<MembranePressure>,
    pub skipped: Vec<String>,
}

fn analysis_failed(label: &str, e: AnalysisError) -> JobError {
    JobError::Failed(format!("{label}: {e}"))
}

/// The frames of the pass: `first`, then every `stride`-th, up to `last`.
struct FrameRange {
    first: usize,
    last: Option<usize>,
    stride: usize,
}

impl FrameRange {
    fn takes(&self, index: usize) -> bool {
        index >= self.first
            && self.last.is_none_or(|last| index <= last)
            && (index - self.first).is_multiple_of(self.stride)
    }
}

/// One pass over the trajectory of `source`, every observable fed at once.
fn analyse_source(
    ctx: &JobContext,
    s: &AnalyzeSpec,
    index: usize,
    progress: (f64, f64),
    checkpoints: &mut PassCheckpoints<'_>,
) -> Result<SourceResults, JobError> {
    let spec = &s.sources[index];
    let label = spec
        .label
        .clone()
        .unwrap_or_else(|| format!("source {}", index + 1));
    let failed = |e| analysis_failed(&label, e);
    let source = Source::resolve(ctx, spec, index)?;
    let topology = Topology {
        pdb: &source.pdb,
        masses_amu: source.masses_amu.clone(),
        charges_e: source.charges_e.clone(),
        every_atom: source.stored.is_none(),
    };
    let (system, fresh) =
        ObservableSet::new(topology, &s.observables, source.pressure_profile.is_some())
            .map_err(failed)?;
    let (system, mut set, done_until) = match checkpoints.start(index)? {
        Start::Fresh => (system, fresh, None),
        Start::After(last_frame, set) => {
            let (system, set) = set.restored(system);
            (system, set, Some(last_frame))
        }
        Start::Finished(set) => {
            let (system, set) = set.restored(system);
            (system, set, Some(usize::MAX))
        }
    };
    let range = FrameRange {
        first: s.first_frame,
        last: s.last_frame,
        stride: s.stride,
    };
    if done_until != Some(usize::MAX) {
        source.for_each_frame(|at, frame| {
            if ctx.is_cancelled() {
                return Err(JobError::Cancelled);
            }
            if range.takes(at) && done_until.is_none_or(|done| at > done) {
                set.add_frame(&system, frame).map_err(failed)?;
                checkpoints.after_frame(&set, at)?;
                if set.frames.is_multiple_of(10) {
                    let (from, span) = progress;
                    let done = range
                        .last
                        .map_or(0.5, |last| at as f64 / last.max(1) as f64);
                    ctx.progress(from + span * done.min(1.0));
                }
            }
            Ok(())
        })?;
        checkpoints.finish_source(index, &set)?;
    }
    if set.frames == 0 {
        return Err(JobError::Failed(format!(
            "{}: no frame of {} is in the range first_frame {} .. last_frame {:?}",
            source.field, source.origin, s.first_frame, s.last_frame
        )));
    }
    let observed = set.conclude().map_err(failed)?;
    let pressure = match (&source.pressure_profile, observed.centre_z_nm) {
        (Some(path), Some(centre_z_nm)) => Some(pressure::read(path, centre_z_nm, &source.field)?),
        _ => None,
    };
    Ok(SourceResults {
        label,
        origin: source.origin.clone(),
        structure: source.structure.clone(),
        stored_atoms: source.stored.clone(),
        observed,
        pressure,
        skipped: set.skipped,
    })
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: AnalyzeSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let n = s.sources.len() as f64;
    let mut results = Vec::with_capacity(s.sources.len());
    let mut checkpoints = PassCheckpoints::load(ctx, spec, s.checkpoint_interval_s)?;
    for index in 0..s.sources.len() {
        let progress = (0.9 * index as f64 / n, 0.9 / n);
        results.push(analyse_source(ctx, &s, index, progress, &mut checkpoints)?);
    }
    let resumed_at = checkpoints.resumed_at;
    plots::write_all(ctx, &results)?;
    let comparison = plots::thesis_comparison(ctx, &results)?;
    let summary = json!({
        "sources": results.iter().map(|r| json!({
            "label": r.label,
            "source": r.origin,
            "structure": r.structure,
            "frames": r.observed.frames,
            "span_ps": r.observed.span_ps,
            "stored_atoms": r.stored_atoms,
            "thickness_nm": r.observed.thickness.as_ref().map(|t| &t.thickness_nm),
            "area_per_lipid_nm2": r.observed.thickness.as_ref().map(|t| t.area_per_lipid_nm2),
            "profile_frame": r.observed.profile_frame,
            "substrate": r.observed.substrate.as_ref().map(|s| substrate_summary(s, &r.observed.profile_frame)),
            "skipped": r.skipped,
        })).collect::<Vec<_>>(),
        "thesis_comparison": comparison,
        "resumed_at": resumed_at.map(|(source, frame)| json!({"source": source, "after_frame": frame})),
        "conventions": CONVENTIONS,
        "observable_conventions": {
            "pn_angle": results.iter().find_map(|r| r.observed.pn_angle.as_ref().map(|a| &a.conventions)),
            "water_layers": results.iter().find_map(|r| r.observed.water_layers.as_ref().map(|w| &w.conventions)),
            "water_diffusion": results.iter().find_map(|r| r.observed.water_diffusion.as_ref().map(|w| &w.conventions)),
        },
    });
    output::json(
        ctx,
        "results.json",
        &json!({"kind": "membrane.analyze", "spec": spec, "summary": summary, "results": results}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}

/// A supported bilayer's z′, HLT and waters between, and in the SP frame the silica surface
/// and the bilayer centre, beside the thesis's SP14 and SP9 values (Table 3.3, Figs 3.7, 3.9,
/// the text near Table 3.8; 150 ns runs).
pub fn substrate_summary(s: &Substrate, frame: &ProfileFrame) -> Value {
    let in_sp_frame = frame.origin == ProfileOrigin::SubstrateCentre;
    json!({
        "facing_leaflet": s.facing_leaflet,
        "silica_surface_sp_frame_nm": in_sp_frame.then_some(s.surface_in_profiles_nm),
        "bilayer_centre_sp_frame_nm": in_sp_frame.then_some(frame.bilayer_centre_z_nm),
        "z_prime_nm": s.z_prime_nm,
        "mean_profile_z_prime_nm": s.mean_profile_z_prime_nm,
        "hydrophilic_layer_thickness_nm": s.hydrophilic_layer_thickness_nm,
        "waters_to_leaflet": s.waters_to_leaflet,
        "waters_to_centre": s.waters_to_centre,
        "thesis_150ns": {
            "silica_surface_sp_frame_nm": 1.23,
            "bilayer_centre_sp_frame_nm": {"SP14": 4.45, "SP9": 4.0},
            "z_prime_nm": {"SP14": 1.39, "SP9": 0.93},
            "hydrophilic_layer_thickness_nm": {"SP14": 1.90, "SP9": 1.43},
            "waters_between_run_a_50_100ns": 1840,
        },
    })
}

/// What the thesis leaves unstated and this analysis chose (chapter3.md items 16–20).
const CONVENTIONS: &[&str] = &[
    "molecules made whole per residue (minimum image to the residue's first atom) before any intramolecular vector",
    "bilayer centre: centre of mass of the lipid atoms along z, found across the boundary by the circular mean; z measured from it (FS frame)",
    "profiles (density, water dipole, P→N angle, leaflet heights) of a structure with silica: z from the silica's centre of mass (SP frame, `frame`), the box's height centred on the bilayer centre; the thesis's SP figures put the silica surface at 12.3 Å, half its slab",
    "leaflets: a lipid is upper when its P is above the centre, assigned per frame (the MSD keeps the first frame's)",
    "thickness: mean P z of the upper leaflet minus the lower per frame; the thesis's ± (a standard deviation) compares with `sd`",
    "S_CD = ½⟨3cos²θ − 1⟩ per carbon over its hydrogens and lipids, θ to the z axis; −S_CD plotted; sn-1 = C3x, sn-2 = C2x",
    "RDF: water oxygens around P, minimum image, normalised per frame by the ideal-gas shell count; shell counts count each water once (distinct) as Table 3.5 reads",
    "MSD: lateral, xy unwrapped, each leaflet's centre-of-mass drift removed, every time origin, lags up to the end of the longest fit window; D = slope/4 in 1e-7 cm²/s",
    "water dipole: O → H-midpoint direction, ⟨cos θ⟩ to +z per slab by the oxygen's z, and weighted by the water mass density",
];
