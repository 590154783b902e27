//! `membrane.analyze`: one streaming pass per source over the trajectory of a finished md.run
//! or an uploaded trajectory of another engine (every atom stored), feeding every observable of `engine/membrane` at once; the sources
//! overlay in each plot, as the thesis overlays FS, SP14 and SP9, and the thesis's FS numbers
//! stand beside the measured ones with the run length they came from.

use membrane::density::{DensityProfile, DensityProfiles};
use membrane::dipole::{DipoleProfile, WaterDipoleProfile};
use membrane::fluctuations::{Fluctuations, OutOfPlaneFluctuations};
use membrane::groups::{Groups, dmpc_tip3p_groups};
use membrane::msd::{LateralMsd, Msd};
use membrane::order::{OrderParameter, OrderParameters};
use membrane::pn_angle::{PnAngleProfile, PnOrientation};
use membrane::rdf::{RadialDistribution, Rdf};
use membrane::thickness::{BilayerThickness, Thickness};
use membrane::water_diffusion::{WaterDiffusion, WaterSelfDiffusion, YehHummer};
use membrane::water_layers::{self, LayerDefinition, WaterLayerDynamics, WaterLayers};
use std::collections::HashMap;

use membrane::{AnalysisError, BilayerSystem, Conclude, Observable, Pass};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::plots;
use super::pressure::{self, BilayerCentre, MembranePressure};
use super::source::{Source, SourceSpec};
use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{check, check_count, parse};

fn one() -> usize {
    1
}
fn profile_bin() -> f64 {
    0.1
}
fn rdf_bin() -> f64 {
    0.01
}
fn rdf_range() -> f64 {
    1.2
}
fn height_bin() -> f64 {
    0.05
}
/// The lag windows of Tables 3.6 and 3.7: 2–10 ns and 10–50 ns.
fn thesis_windows() -> Vec<[f64; 2]> {
    vec![[2_000.0, 10_000.0], [10_000.0, 50_000.0]]
}

fn pn_bin() -> f64 {
    0.025
}
fn max_lag_frames() -> usize {
    200
}
/// The thesis's water-layer fit windows (Table 3.9): lags up to 0.3 ns (layers 3, 4) and up to
/// 1 ns (layers 1, 2, 5, 6); the lower limit is not stated, 0 here.
fn layer_windows() -> Vec<[f64; 2]> {
    vec![[0.0, 300.0], [0.0, 1_000.0]]
}
fn water_windows() -> Vec<[f64; 2]> {
    vec![[2.0, 20.0]]
}
fn temperature() -> f64 {
    303.0
}
fn viscosity() -> f64 {
    membrane::water_diffusion::TIP3P_SHEAR_VISCOSITY_MPA_S
}

/// The thesis's layer definitions for the FS bilayer.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, JsonSchema, PartialEq)]
pub enum LayerPreset {
    /// Table 3.8, FS: regions 1 (|z| ≥ 2.8 nm, the table's 1 and 6 merged), 2–5.
    #[serde(rename = "fs-i")]
    FsI,
    /// Table 3.10, FS: 23, 45, 23+, 456.
    #[serde(rename = "fs-ii")]
    FsIi,
}

/// One water layer: waters whose oxygen has z (nm, from the bilayer centre) in [from_nm,
/// to_nm); from_nm > to_nm wraps across the periodic boundary.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LayerSpec {
    pub name: String,
    pub from_nm: f64,
    pub to_nm: f64,
}

/// Water layers (Tables 3.8–3.10): continuous residency and lateral D of resident waters.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WaterLayersSpec {
    /// The thesis's definitions (default fs-i), or none when `layers` are given.
    #[serde(default)]
    pub preset: Option<LayerPreset>,
    /// Layers of your own (instead of a preset).
    #[serde(default)]
    pub layers: Vec<LayerSpec>,
    /// Longest lag, frames (default 200).
    #[serde(default = "max_lag_frames")]
    pub max_lag_frames: usize,
    /// Every k-th frame is a time origin (default 1).
    #[serde(default = "one")]
    pub origin_stride_frames: usize,
    /// Lag windows [from, to] of the lateral D fits, ps (default the thesis's [0, 300] and
    /// [0, 1000]).
    #[serde(default = "layer_windows")]
    pub fit_windows_ps: Vec<[f64; 2]>,
}

/// Bulk water 3-D self-diffusion with the Yeh–Hummer finite-size correction.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WaterDiffusionSpec {
    /// Lag windows [from, to] of the fits, ps (default [2, 20]).
    #[serde(default = "water_windows")]
    pub fit_windows_ps: Vec<[f64; 2]>,
    /// Temperature of the Yeh–Hummer term, K (default the thesis's 303).
    #[serde(default = "temperature")]
    pub temperature_k: f64,
    /// Shear viscosity of the water model, mPa·s (default TIP3P's 0.321).
    #[serde(default = "viscosity")]
    pub viscosity_mpa_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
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
    /// Slab width of the density and water-dipole profiles, nm (default 0.1).
    #[serde(default = "profile_bin")]
    pub profile_bin_nm: f64,
    /// Bin width of the P z distributions, nm (default 0.05).
    #[serde(default = "height_bin")]
    pub height_bin_nm: f64,
    /// Bin width and range of the P–water-oxygen RDF, nm (defaults 0.01 and 1.2).
    #[serde(default = "rdf_bin")]
    pub rdf_bin_nm: f64,
    #[serde(default = "rdf_range")]
    pub rdf_max_nm: f64,
    /// Lag windows [from, to] of the MSD fits, ps (default the thesis's 2–10 ns and 10–50 ns;
    /// a window the run does not reach has no fit).
    #[serde(default = "thesis_windows")]
    pub msd_fit_windows_ps: Vec<[f64; 2]>,
    /// Slab width of the P→N angle profile, nm (default the thesis's 0.025).
    #[serde(default = "pn_bin")]
    pub pn_bin_nm: f64,
    /// Water layers (off unless given; `{}` takes the FS definitions I).
    #[serde(default)]
    pub water_layers: Option<WaterLayersSpec>,
    /// Bulk water self-diffusion (off unless given; its memory grows with waters × the longest fit lag).
    #[serde(default)]
    pub water_diffusion: Option<WaterDiffusionSpec>,
}

fn check_windows(path: &str, windows: &[[f64; 2]]) -> Result<(), FieldError> {
    check_count(path, windows.len(), 0, 8)?;
    for (i, [from, to]) in windows.iter().enumerate() {
        let path = format!("{path}[{i}]");
        check(&path, *from, 0.0, 1e9)?;
        if to <= from {
            return Err(FieldError::new(path, "the window ends before it starts"));
        }
    }
    Ok(())
}

impl WaterLayersSpec {
    fn definitions(&self) -> Vec<LayerDefinition> {
        if !self.layers.is_empty() {
            return self
                .layers
                .iter()
                .map(|l| LayerDefinition::new(&l.name, l.from_nm, l.to_nm))
                .collect();
        }
        match self.preset.unwrap_or(LayerPreset::FsI) {
            LayerPreset::FsI => water_layers::fs_layers_i(),
            LayerPreset::FsIi => water_layers::fs_layers_ii(),
        }
    }
}

pub fn validate(spec: &Value, _limits: &Limits) -> Result<(), FieldError> {
    let s: AnalyzeSpec = parse(spec)?;
    check_count("sources", s.sources.len(), 1, 8)?;
    for (i, source) in s.sources.iter().enumerate() {
        source.check(i)?;
    }
    check_count("stride", s.stride, 1, 1_000_000)?;
    if let Some(last) = s.last_frame
        && last < s.first_frame
    {
        return Err(FieldError::new(
            "last_frame",
            format!("before first_frame {}", s.first_frame),
        ));
    }
    check("profile_bin_nm", s.profile_bin_nm, 0.005, 2.0)?;
    check("height_bin_nm", s.height_bin_nm, 0.005, 2.0)?;
    check("rdf_bin_nm", s.rdf_bin_nm, 0.001, 0.5)?;
    check("rdf_max_nm", s.rdf_max_nm, s.rdf_bin_nm * 2.0, 5.0)?;
    check_windows("msd_fit_windows_ps", &s.msd_fit_windows_ps)?;
    check("pn_bin_nm", s.pn_bin_nm, 0.001, 2.0)?;
    if let Some(w) = &s.water_layers {
        if w.preset.is_some() && !w.layers.is_empty() {
            return Err(FieldError::new(
                "water_layers",
                "give a preset or layers, not both",
            ));
        }
        check_count("water_layers.layers", w.layers.len(), 0, 16)?;
        for (i, l) in w.layers.iter().enumerate() {
            check(
                &format!("water_layers.layers[{i}].from_nm"),
                l.from_nm,
                -100.0,
                100.0,
            )?;
            check(
                &format!("water_layers.layers[{i}].to_nm"),
                l.to_nm,
                -100.0,
                100.0,
            )?;
        }
        check_count("water_layers.max_lag_frames", w.max_lag_frames, 1, 100_000)?;
        check_count(
            "water_layers.origin_stride_frames",
            w.origin_stride_frames,
            1,
            100_000,
        )?;
        check_windows("water_layers.fit_windows_ps", &w.fit_windows_ps)?;
    }
    if let Some(w) = &s.water_diffusion {
        check_windows("water_diffusion.fit_windows_ps", &w.fit_windows_ps)?;
        check(
            "water_diffusion.temperature_k",
            w.temperature_k,
            1.0,
            2_000.0,
        )?;
        check(
            "water_diffusion.viscosity_mpa_s",
            w.viscosity_mpa_s,
            1e-3,
            1e3,
        )?;
    }
    Ok(())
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
    pub frames: usize,
    /// Time spanned by the analysed frames, ps.
    pub span_ps: f64,
    /// Each observable is computed where the trajectory stores the atoms it needs; `skipped`
    /// says why one is not.
    pub density: Option<DensityProfiles>,
    pub thickness: Option<Thickness>,
    pub order: Option<OrderParameters>,
    pub fluctuations: Option<Fluctuations>,
    pub rdf: Option<Rdf>,
    pub msd: Vec<Msd>,
    pub dipole: Option<DipoleProfile>,
    pub pn_angle: Option<PnAngleProfile>,
    pub water_layers: Option<WaterLayers>,
    pub water_diffusion: Option<WaterDiffusion>,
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
) -> Result<SourceResults, JobError> {
    let spec = &s.sources[index];
    let label = spec
        .label
        .clone()
        .unwrap_or_else(|| format!("source {}", index + 1));
    let failed = |e| analysis_failed(&label, e);
    let source = Source::resolve(ctx, spec, index)?;
    // Each group alone: a trajectory of a selection lacks some, and what needs them is skipped.
    let groups: HashMap<String, Vec<usize>> = dmpc_tip3p_groups()
        .into_iter()
        .filter_map(|definition| {
            let name = definition.0.clone();
            Groups::resolve(&source.pdb, &[definition]).ok().map(|g| {
                (
                    name.clone(),
                    g.get(&name).map(<[usize]>::to_vec).unwrap_or_default(),
                )
            })
        })
        .collect();
    let group = |name: &str| groups.get(name).cloned();
    let lipid = group("lipid").ok_or_else(|| {
        failed(AnalysisError::Topology(
            "no DMPC lipid among the stored atoms".into(),
        ))
    })?;
    let mut system = BilayerSystem::new(source.pdb.clone(), &lipid, "P").map_err(failed)?;
    if let Some(masses) = source.masses_amu.clone() {
        system = system.with_masses(masses).map_err(failed)?;
    }
    if let Some(charges) = source.charges_e.clone() {
        system = system.with_charges(charges).map_err(failed)?;
    }
    let mut skipped = Vec::new();
    let mut lacking = |what: &str, needs: &str| {
        skipped.push(format!("{what}: the trajectory stores no {needs}"));
    };
    // A subset's "all" is only what it stores; its density profiles are those of the groups.
    let mut profile_names = vec!["lipid", "water", "P", "N", "headgroup", "tails"];
    if source.stored.is_none() {
        profile_names.insert(0, "all");
    }
    let profile_groups: Vec<(String, Vec<usize>)> = profile_names
        .iter()
        .filter_map(|name| Some((name.to_string(), group(name)?)))
        .collect();
    let mut density = Some(DensityProfile::new(profile_groups, s.profile_bin_nm).map_err(failed)?);
    let phosphorus = group("P");
    let mut thickness = phosphorus.as_ref().map(|_| BilayerThickness::phosphorus());
    let mut fluctuations = match &phosphorus {
        Some(_) => Some(OutOfPlaneFluctuations::new(s.height_bin_nm).map_err(failed)?),
        None => None,
    };
    let tail_hydrogens = group("tails").is_some_and(|atoms| {
        atoms
            .iter()
            .any(|&a| source.pdb.atoms[a].element.eq_ignore_ascii_case("H"))
    });
    let mut order = tail_hydrogens.then(OrderParameter::dmpc);
    if !tail_hydrogens {
        lacking("order parameter S_CD", "acyl-chain C-H pair");
    }
    let mut rdf = match (&phosphorus, group("water_oxygen")) {
        (Some(p), Some(o)) => Some(
            RadialDistribution::new(
                ("P", p.clone()),
                ("water_oxygen", o),
                s.rdf_bin_nm,
                s.rdf_max_nm,
            )
            .map_err(failed)?,
        ),
        _ => {
            lacking("P-water RDF", "P or water oxygen");
            None
        }
    };
    let windows: Vec<(f64, f64)> = s.msd_fit_windows_ps.iter().map(|w| (w[0], w[1])).collect();
    // P, and the terminal carbon of each chain (the thesis's CT does not say which chain).
    let mut msds: Vec<LateralMsd> = ["P", "terminal_sn1", "terminal_sn2"]
        .iter()
        .filter_map(|name| Some(LateralMsd::new(name, group(name)?, windows.clone())))
        .collect();
    let mut dipole = match group("water") {
        Some(water) => {
            Some(WaterDipoleProfile::new("water", water, s.profile_bin_nm).map_err(failed)?)
        }
        None => {
            lacking("water dipole profile", "water");
            None
        }
    };
    if phosphorus.is_none() {
        lacking("thickness and P fluctuations", "lipid P");
    }
    let mut pn_angle = match group("N") {
        Some(_) => Some(PnOrientation::new(s.pn_bin_nm).map_err(failed)?),
        None => {
            lacking("P→N angle", "lipid N");
            None
        }
    };
    let water_oxygen = group("water_oxygen");
    let mut layers = match (&s.water_layers, &water_oxygen) {
        (Some(w), Some(oxygens)) => Some(
            WaterLayerDynamics::new(
                "water_oxygen",
                oxygens.clone(),
                w.definitions(),
                w.max_lag_frames,
                w.origin_stride_frames,
                w.fit_windows_ps.iter().map(|w| (w[0], w[1])).collect(),
            )
            .map_err(failed)?,
        ),
        (Some(_), None) => {
            lacking("water layers", "water oxygen");
            None
        }
        (None, _) => None,
    };
    let mut water_diffusion = match (&s.water_diffusion, &water_oxygen) {
        (Some(w), Some(oxygens)) => Some(
            WaterSelfDiffusion::new(
                "water_oxygen",
                oxygens.clone(),
                w.fit_windows_ps.iter().map(|w| (w[0], w[1])).collect(),
                Some(YehHummer::new(w.temperature_k, w.viscosity_mpa_s).map_err(failed)?),
            )
            .map_err(failed)?,
        ),
        (Some(_), None) => {
            lacking("water diffusion", "water oxygen");
            None
        }
        (None, _) => None,
    };
    let mut observables: Vec<&mut dyn Observable> = Vec::new();
    if let Some(o) = density.as_mut() {
        observables.push(o);
    }
    if let Some(o) = thickness.as_mut() {
        observables.push(o);
    }
    if let Some(o) = order.as_mut() {
        observables.push(o);
    }
    if let Some(o) = fluctuations.as_mut() {
        observables.push(o);
    }
    if let Some(o) = rdf.as_mut() {
        observables.push(o);
    }
    for o in msds.iter_mut() {
        observables.push(o);
    }
    if let Some(o) = dipole.as_mut() {
        observables.push(o);
    }
    if let Some(o) = pn_angle.as_mut() {
        observables.push(o);
    }
    if let Some(o) = layers.as_mut() {
        observables.push(o);
    }
    if let Some(o) = water_diffusion.as_mut() {
        observables.push(o);
    }
    let mut centre = BilayerCentre::default();
    if source.pressure_profile.is_some() {
        observables.push(&mut centre);
    }
    let mut pass = Pass::new(&system, observables).map_err(failed)?;
    let range = FrameRange {
        first: s.first_frame,
        last: s.last_frame,
        stride: s.stride,
    };
    let (mut first_time, mut last_time) = (None, 0.0);
    source.for_each_frame(|at, frame| {
        if ctx.is_cancelled() {
            return Err(JobError::Cancelled);
        }
        if range.takes(at) {
            pass.add_frame(frame).map_err(failed)?;
            first_time.get_or_insert(frame.time_ps);
            last_time = frame.time_ps;
            if pass.frames().is_multiple_of(10) {
                let (from, span) = progress;
                let done = range
                    .last
                    .map_or(0.5, |last| at as f64 / last.max(1) as f64);
                ctx.progress(from + span * done.min(1.0));
            }
        }
        Ok(())
    })?;
    let frames = pass.frames();
    drop(pass);
    if frames == 0 {
        return Err(JobError::Failed(format!(
            "{}: no frame of {} is in the range first_frame {} .. last_frame {:?}",
            source.field, source.origin, s.first_frame, s.last_frame
        )));
    }
    let pressure = match (&source.pressure_profile, centre.conclude().map_err(failed)?) {
        (Some(path), Some(centre_z_nm)) => Some(pressure::read(path, centre_z_nm, &source.field)?),
        _ => None,
    };
    Ok(SourceResults {
        pressure,
        label: label.clone(),
        origin: source.origin.clone(),
        structure: source.structure.clone(),
        stored_atoms: source.stored.clone(),
        frames,
        span_ps: last_time - first_time.unwrap_or(last_time),
        density: density.map(|o| o.conclude()).transpose().map_err(failed)?,
        thickness: thickness
            .map(|o| o.conclude())
            .transpose()
            .map_err(failed)?,
        order: order.map(|o| o.conclude()).transpose().map_err(failed)?,
        fluctuations: fluctuations
            .map(|o| o.conclude())
            .transpose()
            .map_err(failed)?,
        rdf: rdf.map(|o| o.conclude()).transpose().map_err(failed)?,
        msd: msds
            .into_iter()
            .map(|o| o.conclude())
            .collect::<Result<_, _>>()
            .map_err(failed)?,
        dipole: dipole.map(|o| o.conclude()).transpose().map_err(failed)?,
        pn_angle: pn_angle.map(|o| o.conclude()).transpose().map_err(failed)?,
        water_layers: layers.map(|o| o.conclude()).transpose().map_err(failed)?,
        water_diffusion: water_diffusion
            .map(|o| o.conclude())
            .transpose()
            .map_err(failed)?,
        skipped,
    })
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: AnalyzeSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let n = s.sources.len() as f64;
    let mut results = Vec::with_capacity(s.sources.len());
    for index in 0..s.sources.len() {
        let progress = (0.9 * index as f64 / n, 0.9 / n);
        results.push(analyse_source(ctx, &s, index, progress)?);
    }
    plots::write_all(ctx, &results)?;
    let comparison = plots::thesis_comparison(ctx, &results)?;
    let summary = json!({
        "sources": results.iter().map(|r| json!({
            "label": r.label,
            "source": r.origin,
            "structure": r.structure,
            "frames": r.frames,
            "span_ps": r.span_ps,
            "stored_atoms": r.stored_atoms,
            "thickness_nm": r.thickness.as_ref().map(|t| &t.thickness_nm),
            "area_per_lipid_nm2": r.thickness.as_ref().map(|t| t.area_per_lipid_nm2),
            "skipped": r.skipped,
        })).collect::<Vec<_>>(),
        "thesis_comparison": comparison,
        "conventions": CONVENTIONS,
        "observable_conventions": {
            "pn_angle": results.iter().find_map(|r| r.pn_angle.as_ref().map(|a| &a.conventions)),
            "water_layers": results.iter().find_map(|r| r.water_layers.as_ref().map(|w| &w.conventions)),
            "water_diffusion": results.iter().find_map(|r| r.water_diffusion.as_ref().map(|w| &w.conventions)),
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

/// What the thesis leaves unstated and this analysis chose (chapter3.md items 16–20).
const CONVENTIONS: &[&str] = &[
    "molecules made whole per residue (minimum image to the residue's first atom) before any intramolecular vector",
    "bilayer centre: centre of mass of the lipid atoms along z, found across the boundary by the circular mean; z measured from it (FS frame)",
    "leaflets: a lipid is upper when its P is above the centre, assigned per frame (the MSD keeps the first frame's)",
    "thickness: mean P z of the upper leaflet minus the lower per frame; the thesis's ± (a standard deviation) compares with `sd`",
    "S_CD = ½⟨3cos²θ − 1⟩ per carbon over its hydrogens and lipids, θ to the z axis; −S_CD plotted; sn-1 = C3x, sn-2 = C2x",
    "RDF: water oxygens around P, minimum image, normalised per frame by the ideal-gas shell count; shell counts count each water once (distinct) as Table 3.5 reads",
    "MSD: lateral, xy unwrapped, each leaflet's centre-of-mass drift removed, every time origin, lags up to the end of the longest fit window; D = slope/4 in 1e-7 cm²/s",
    "water dipole: O → H-midpoint direction, ⟨cos θ⟩ to +z per slab by the oxygen's z, and weighted by the water mass density",
];
