//! The set of membrane observables one pass feeds, with their parameters: what
//! `membrane.analyze` computes per source and what an md.run computes on the fly
//! (`observables`). The set is resolved once against a topology (the observables whose atoms
//! it lacks are skipped, and the set says why), fed frame by frame through
//! [`ObservableSet::add_frame`], concluded at any point, and serializable as a whole (every
//! accumulator), so a checkpointed job resumes the pass where it stopped.

use std::collections::HashMap;

use md::pdb::PdbStructure;
use membrane::density::{DensityProfile, DensityProfiles};
use membrane::dipole::{DipoleProfile, WaterDipoleProfile};
use membrane::fluctuations::{Fluctuations, OutOfPlaneFluctuations};
use membrane::groups::{Groups, dmpc_tip3p_groups, silica_group};
use membrane::msd::{LateralMsd, Msd};
use membrane::order::{OrderParameter, OrderParameters};
use membrane::pn_angle::{PnAngleProfile, PnOrientation};
use membrane::profile_frame::{BilayerHeight, ProfileFrame};
use membrane::rdf::{RadialDistribution, Rdf};
use membrane::substrate::{SilicaSeparation, Substrate};
use membrane::thickness::{BilayerThickness, Thickness};
use membrane::water_diffusion::{WaterDiffusion, WaterSelfDiffusion, YehHummer};
use membrane::water_layers::{
    self, ExclusionRegion, LayerDefinition, WaterLayerDynamics, WaterLayers,
};
use membrane::{AnalysisError, BilayerSystem, Conclude, FrameInput, Observable, Pass};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::pressure::BilayerCentre;
use crate::jobs::kind::FieldError;
use crate::jobs::spec::{check, check_count};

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
    /// Table 3.8, SP14, at their distances from the silica surface (`silica_surface_z_nm`).
    #[serde(rename = "sp14-i")]
    Sp14I,
    /// Table 3.10, SP14, placed as sp14-i.
    #[serde(rename = "sp14-ii")]
    Sp14Ii,
    /// Table 3.8, SP9, placed as sp14-i.
    #[serde(rename = "sp9-i")]
    Sp9I,
    /// Table 3.10, SP9, placed as sp14-i.
    #[serde(rename = "sp9-ii")]
    Sp9Ii,
}

/// The frame of the profiles (density, water dipole, P→N angle, the leaflets' heights).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, JsonSchema, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum FrameChoice {
    /// SP when the structure has silica atoms, else FS.
    #[default]
    Auto,
    /// z from the bilayer centre (the thesis's FS figures).
    Fs,
    /// z from the silica's centre of mass (the thesis's SP figures: the silica surface at half
    /// its slab's thickness, 12.3 Å in the thesis).
    Sp,
}

/// A region whose waters are in no layer (the thesis leaves out the silica pore water and the
/// hydration water below the silica, Fig. 3.20): the slab [from_nm, to_nm) of z from the
/// bilayer centre, or with a pore only the part of it within `pore_radius_nm` of the axis
/// along z through `pore_axis_xy_nm`.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExclusionSpec {
    pub name: String,
    pub from_nm: f64,
    pub to_nm: f64,
    /// x, y of the pore's axis, nm (with `pore_radius_nm`).
    #[serde(default)]
    pub pore_axis_xy_nm: Option<[f64; 2]>,
    #[serde(default)]
    pub pore_radius_nm: Option<f64>,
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
    /// Where the SP presets put the silica surface, nm from the bilayer centre (default the
    /// thesis's geometry: −3.22 for SP14, −2.77 for SP9; the substrate observable measures it).
    #[serde(default)]
    pub silica_surface_z_nm: Option<f64>,
    /// Regions whose waters are in no layer (default none).
    #[serde(default)]
    pub exclude: Vec<ExclusionSpec>,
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

/// The observables' parameters (flattened into `membrane.analyze` and md.run's `observables`).
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
pub struct ObservableSpec {
    /// The profiles' frame: `fs` (z from the bilayer centre), `sp` (z from the silica's centre
    /// of mass; the structure must have silica) or `auto` (default: `sp` when it has silica).
    /// The bilayer-centred observables (thickness, fluctuations, water layers, z′) are the
    /// same in both.
    #[serde(default)]
    pub frame: FrameChoice,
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
    /// a window the run does not reach has no fit). The MSD keeps the frames of the longest
    /// window's end: shorter windows keep less.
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
        let surface = |thesis: f64| self.silica_surface_z_nm.unwrap_or(thesis);
        let (sp14, sp9) = (
            water_layers::SP14_SILICA_SURFACE_Z_NM,
            water_layers::SP9_SILICA_SURFACE_Z_NM,
        );
        match self.preset.unwrap_or(LayerPreset::FsI) {
            LayerPreset::FsI => water_layers::fs_layers_i(),
            LayerPreset::FsIi => water_layers::fs_layers_ii(),
            LayerPreset::Sp14I => water_layers::sp14_layers_i(surface(sp14)),
            LayerPreset::Sp14Ii => water_layers::sp14_layers_ii(surface(sp14)),
            LayerPreset::Sp9I => water_layers::sp9_layers_i(surface(sp9)),
            LayerPreset::Sp9Ii => water_layers::sp9_layers_ii(surface(sp9)),
        }
    }

    fn exclusions(&self) -> Vec<ExclusionRegion> {
        self.exclude
            .iter()
            .map(|e| ExclusionRegion {
                slab: LayerDefinition::new(&e.name, e.from_nm, e.to_nm),
                pore: e.pore_axis_xy_nm.zip(e.pore_radius_nm),
            })
            .collect()
    }
}

impl ObservableSpec {
    /// Checks every parameter; `prefix` is the path of the object that holds them ("" at
    /// the top of a spec, "observables." inside md.run's).
    pub fn check(&self, prefix: &str) -> Result<(), FieldError> {
        let path = |field: &str| format!("{prefix}{field}");
        check(&path("profile_bin_nm"), self.profile_bin_nm, 0.005, 2.0)?;
        check(&path("height_bin_nm"), self.height_bin_nm, 0.005, 2.0)?;
        check(&path("rdf_bin_nm"), self.rdf_bin_nm, 0.001, 0.5)?;
        check(
            &path("rdf_max_nm"),
            self.rdf_max_nm,
            self.rdf_bin_nm * 2.0,
            5.0,
        )?;
        check_windows(&path("msd_fit_windows_ps"), &self.msd_fit_windows_ps)?;
        check(&path("pn_bin_nm"), self.pn_bin_nm, 0.001, 2.0)?;
        if let Some(w) = &self.water_layers {
            if w.preset.is_some() && !w.layers.is_empty() {
                return Err(FieldError::new(
                    path("water_layers"),
                    "give a preset or layers, not both",
                ));
            }
            check_count(&path("water_layers.layers"), w.layers.len(), 0, 16)?;
            for (i, l) in w.layers.iter().enumerate() {
                let layer = path(&format!("water_layers.layers[{i}]"));
                check(&format!("{layer}.from_nm"), l.from_nm, -100.0, 100.0)?;
                check(&format!("{layer}.to_nm"), l.to_nm, -100.0, 100.0)?;
            }
            check_count(
                &path("water_layers.max_lag_frames"),
                w.max_lag_frames,
                1,
                100_000,
            )?;
            check_count(
                &path("water_layers.origin_stride_frames"),
                w.origin_stride_frames,
                1,
                100_000,
            )?;
            check_windows(&path("water_layers.fit_windows_ps"), &w.fit_windows_ps)?;
            if let Some(z) = w.silica_surface_z_nm {
                check(&path("water_layers.silica_surface_z_nm"), z, -100.0, 100.0)?;
            }
            check_count(&path("water_layers.exclude"), w.exclude.len(), 0, 16)?;
            for (i, e) in w.exclude.iter().enumerate() {
                let region = path(&format!("water_layers.exclude[{i}]"));
                check(&format!("{region}.from_nm"), e.from_nm, -100.0, 100.0)?;
                check(&format!("{region}.to_nm"), e.to_nm, -100.0, 100.0)?;
                if e.from_nm == e.to_nm {
                    return Err(FieldError::new(region, "from_nm and to_nm are equal"));
                }
                match (e.pore_axis_xy_nm, e.pore_radius_nm) {
                    (Some(axis), Some(radius)) => {
                        check(&format!("{region}.pore_radius_nm"), radius, 1e-3, 100.0)?;
                        for (d, x) in axis.iter().enumerate() {
                            check(&format!("{region}.pore_axis_xy_nm[{d}]"), *x, -1e3, 1e3)?;
                        }
                    }
                    (None, None) => {}
                    _ => {
                        return Err(FieldError::new(
                            region,
                            "a pore needs both pore_axis_xy_nm and pore_radius_nm",
                        ));
                    }
                }
            }
        }
        if let Some(w) = &self.water_diffusion {
            check_windows(&path("water_diffusion.fit_windows_ps"), &w.fit_windows_ps)?;
            check(
                &path("water_diffusion.temperature_k"),
                w.temperature_k,
                1.0,
                2_000.0,
            )?;
            check(
                &path("water_diffusion.viscosity_mpa_s"),
                w.viscosity_mpa_s,
                1e-3,
                1e3,
            )?;
        }
        Ok(())
    }
}

/// The topology an observable set is resolved against.
pub struct Topology<'a> {
    pub pdb: &'a PdbStructure,
    /// Per atom, where the source knows them (else the system's defaults).
    pub masses_amu: Option<Vec<f64>>,
    pub charges_e: Option<Vec<f64>>,
    /// Whether the frames hold every atom of the structure (a trajectory of a selection has
    /// `pdb` restricted to its atoms, and its "all" density is only what it stores).
    pub every_atom: bool,
}

/// Every observable a spec asks for that the topology's atoms allow, with the frames fed so
/// far.
#[derive(Serialize, Deserialize)]
pub struct ObservableSet {
    density: Option<DensityProfile>,
    thickness: Option<BilayerThickness>,
    order: Option<OrderParameter>,
    fluctuations: Option<OutOfPlaneFluctuations>,
    rdf: Option<RadialDistribution>,
    msds: Vec<LateralMsd>,
    dipole: Option<WaterDipoleProfile>,
    pn_angle: Option<PnOrientation>,
    layers: Option<WaterLayerDynamics>,
    water_diffusion: Option<WaterSelfDiffusion>,
    /// z′, the waters between and HLT, when the structure has silica.
    substrate: Option<SilicaSeparation>,
    /// The bilayer centre in the box frame, for the pressure profiles' membrane frame.
    centre: Option<BilayerCentre>,
    /// The profiles' frame and the bilayer centre's height in it; None in the checkpoints of
    /// versions before the SP frame, whose profiles are all from the bilayer centre
    /// ([`ObservableSet::restored`]).
    #[serde(default)]
    profile_frame: Option<BilayerHeight>,
    /// What was not computed and why.
    pub skipped: Vec<String>,
    /// Frames fed so far.
    pub frames: usize,
    /// Times of the first and the last frame fed, ps.
    first_time_ps: Option<f64>,
    last_time_ps: f64,
}

/// Every observable of a set, concluded.
#[derive(Debug, Serialize)]
pub struct Concluded {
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
    pub substrate: Option<Substrate>,
    /// The frame of the profiles and the bilayer centre's height in it.
    pub profile_frame: ProfileFrame,
    /// The mean bilayer centre z in the box frame, nm (when the set follows it).
    pub centre_z_nm: Option<f64>,
    pub frames: usize,
    /// Time spanned by the frames, ps.
    pub span_ps: f64,
}

impl ObservableSet {
    /// The bilayer system of `topology` and the observables of `spec` it allows, prepared;
    /// `with_centre` also follows the bilayer centre (for pressure profiles).
    pub fn new(
        topology: Topology<'_>,
        spec: &ObservableSpec,
        with_centre: bool,
    ) -> Result<(BilayerSystem, Self), AnalysisError> {
        let pdb = topology.pdb;
        // Each group alone: a trajectory of a selection lacks some, and what needs them is
        // skipped.
        let groups: HashMap<String, Vec<usize>> = dmpc_tip3p_groups()
            .into_iter()
            .chain([silica_group()])
            .filter_map(|definition| {
                let name = definition.0.clone();
                Groups::resolve(pdb, &[definition]).ok().map(|g| {
                    (
                        name.clone(),
                        g.get(&name).map(<[usize]>::to_vec).unwrap_or_default(),
                    )
                })
            })
            .collect();
        let group = |name: &str| groups.get(name).cloned();
        let lipid = group("lipid").ok_or_else(|| {
            AnalysisError::Topology("no DMPC lipid among the stored atoms".into())
        })?;
        let mut system = BilayerSystem::new(pdb.clone(), &lipid, "P")?;
        if let Some(masses) = topology.masses_amu {
            system = system.with_masses(masses)?;
        }
        if let Some(charges) = topology.charges_e {
            system = system.with_charges(charges)?;
        }
        let silica = group("silica").filter(|atoms| !atoms.is_empty());
        match (spec.frame, silica.clone()) {
            (FrameChoice::Sp | FrameChoice::Auto, Some(silica)) => {
                system = system.with_substrate_origin(silica)?;
            }
            (FrameChoice::Sp, None) => {
                return Err(AnalysisError::Topology(
                    "frame \"sp\" measures the profiles from the silica, and the stored atoms \
                     have none (give frame \"fs\")"
                        .into(),
                ));
            }
            (FrameChoice::Fs, _) | (FrameChoice::Auto, None) => {}
        }
        let mut skipped = Vec::new();
        let mut lacking = |what: &str, needs: &str| {
            skipped.push(format!("{what}: the trajectory stores no {needs}"));
        };
        let mut profile_names = vec!["lipid", "water", "P", "N", "headgroup", "tails", "silica"];
        if topology.every_atom {
            profile_names.insert(0, "all");
        }
        let profile_groups: Vec<(String, Vec<usize>)> = profile_names
            .iter()
            .filter_map(|name| Some((name.to_string(), group(name)?)))
            .collect();
        let density = Some(DensityProfile::new(profile_groups, spec.profile_bin_nm)?);
        let phosphorus = group("P");
        let thickness = phosphorus.as_ref().map(|_| BilayerThickness::phosphorus());
        let fluctuations = match &phosphorus {
            Some(_) => Some(OutOfPlaneFluctuations::new(spec.height_bin_nm)?),
            None => None,
        };
        let tail_hydrogens = group("tails").is_some_and(|atoms| {
            atoms
                .iter()
                .any(|&a| pdb.atoms[a].element.eq_ignore_ascii_case("H"))
        });
        let order = tail_hydrogens.then(OrderParameter::dmpc);
        if !tail_hydrogens {
            lacking("order parameter S_CD", "acyl-chain C-H pair");
        }
        let rdf = match (&phosphorus, group("water_oxygen")) {
            (Some(p), Some(o)) => Some(RadialDistribution::new(
                ("P", p.clone()),
                ("water_oxygen", o),
                spec.rdf_bin_nm,
                spec.rdf_max_nm,
            )?),
            _ => {
                lacking("P-water RDF", "P or water oxygen");
                None
            }
        };
        let windows: Vec<(f64, f64)> = spec
            .msd_fit_windows_ps
            .iter()
            .map(|w| (w[0], w[1]))
            .collect();
        // P, and the terminal carbon of each chain (the thesis's CT does not say which chain).
        let msds: Vec<LateralMsd> = ["P", "terminal_sn1", "terminal_sn2"]
            .iter()
            .filter_map(|name| Some(LateralMsd::new(name, group(name)?, windows.clone())))
            .collect();
        let dipole = match group("water") {
            Some(water) => Some(WaterDipoleProfile::new(
                "water",
                water,
                spec.profile_bin_nm,
            )?),
            None => {
                lacking("water dipole profile", "water");
                None
            }
        };
        if phosphorus.is_none() {
            lacking("thickness and P fluctuations", "lipid P");
        }
        let pn_angle = match group("N") {
            Some(_) => Some(PnOrientation::new(spec.pn_bin_nm)?),
            None => {
                lacking("P→N angle", "lipid N");
                None
            }
        };
        let water_oxygen = group("water_oxygen");
        let layers = match (&spec.water_layers, &water_oxygen) {
            (Some(w), Some(oxygens)) => Some(
                WaterLayerDynamics::new(
                    "water_oxygen",
                    oxygens.clone(),
                    w.definitions(),
                    w.max_lag_frames,
                    w.origin_stride_frames,
                    w.fit_windows_ps.iter().map(|w| (w[0], w[1])).collect(),
                )?
                .excluding(w.exclusions())?,
            ),
            (Some(_), None) => {
                lacking("water layers", "water oxygen");
                None
            }
            (None, _) => None,
        };
        let water_diffusion = match (&spec.water_diffusion, &water_oxygen) {
            (Some(w), Some(oxygens)) => Some(WaterSelfDiffusion::new(
                "water_oxygen",
                oxygens.clone(),
                w.fit_windows_ps.iter().map(|w| (w[0], w[1])).collect(),
                Some(YehHummer::new(w.temperature_k, w.viscosity_mpa_s)?),
            )?),
            (Some(_), None) => {
                lacking("water diffusion", "water oxygen");
                None
            }
            (None, _) => None,
        };
        // A supported bilayer: the silica's separation from it and the waters between.
        let substrate = match (silica, &water_oxygen, group("tails")) {
            (Some(silica), Some(oxygens), Some(tails)) => Some(SilicaSeparation::new(
                silica,
                oxygens.clone(),
                tails,
                spec.profile_bin_nm,
            )?),
            _ => None,
        };
        let mut set = Self {
            substrate,
            density,
            thickness,
            order,
            fluctuations,
            rdf,
            msds,
            dipole,
            pn_angle,
            layers,
            water_diffusion,
            centre: with_centre.then(BilayerCentre::default),
            profile_frame: Some(BilayerHeight::default()),
            skipped,
            frames: 0,
            first_time_ps: None,
            last_time_ps: 0.0,
        };
        for observable in set.observables() {
            observable.prepare(&system)?;
        }
        Ok((system, set))
    }

    fn observables(&mut self) -> Vec<&mut dyn Observable> {
        let mut all: Vec<&mut dyn Observable> = Vec::new();
        macro_rules! push {
            ($($field:ident),*) => {$(
                if let Some(o) = self.$field.as_mut() {
                    all.push(o);
                }
            )*};
        }
        push!(density, thickness, order, fluctuations, rdf);
        for o in self.msds.iter_mut() {
            all.push(o);
        }
        push!(
            dipole,
            pn_angle,
            layers,
            water_diffusion,
            substrate,
            centre,
            profile_frame
        );
        all
    }

    /// A set read from a checkpoint, with the system [`ObservableSet::new`] made for its spec.
    /// A set a version before the SP frame saved accumulated its profiles from the bilayer
    /// centre: it goes on in that frame (its system without the substrate origin), so that the
    /// frames before and after the resume add up in one frame.
    pub fn restored(mut self, system: BilayerSystem) -> (BilayerSystem, Self) {
        if self.profile_frame.is_some() {
            return (system, self);
        }
        self.profile_frame = Some(BilayerHeight::default());
        (system.without_substrate_origin(), self)
    }

    /// Feeds one frame to every observable (one step of a pass over `system`, the system the
    /// set was made with).
    pub fn add_frame(
        &mut self,
        system: &BilayerSystem,
        frame: &FrameInput<'_>,
    ) -> Result<(), AnalysisError> {
        let frames = self.frames;
        Pass::continuing(system, self.observables(), frames).add_frame(frame)?;
        self.frames += 1;
        self.first_time_ps.get_or_insert(frame.time_ps);
        self.last_time_ps = frame.time_ps;
        Ok(())
    }

    /// Every observable's result over the frames so far.
    pub fn conclude(&self) -> Result<Concluded, AnalysisError> {
        fn each<T: Conclude>(o: &Option<T>) -> Result<Option<T::Output>, AnalysisError> {
            o.as_ref().map(Conclude::conclude).transpose()
        }
        Ok(Concluded {
            density: each(&self.density)?,
            thickness: each(&self.thickness)?,
            order: each(&self.order)?,
            fluctuations: each(&self.fluctuations)?,
            rdf: each(&self.rdf)?,
            msd: self
                .msds
                .iter()
                .map(Conclude::conclude)
                .collect::<Result<_, _>>()?,
            dipole: each(&self.dipole)?,
            pn_angle: each(&self.pn_angle)?,
            water_layers: each(&self.layers)?,
            water_diffusion: each(&self.water_diffusion)?,
            substrate: each(&self.substrate)?,
            profile_frame: self
                .profile_frame
                .as_ref()
                .map_or_else(|| BilayerHeight::default().conclude(), Conclude::conclude)?,
            centre_z_nm: each(&self.centre)?.flatten(),
            frames: self.frames,
            span_ps: self.last_time_ps - self.first_time_ps.unwrap_or(self.last_time_ps),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use md::pdb::PdbAtom;
    use membrane::profile_frame::ProfileOrigin;

    /// The FS bilayer with a layer of silica atoms put into the water below it: the set finds
    /// the silica, computes its separation from the lower leaflet and adds its density.
    #[test]
    fn a_structure_with_silica_gets_the_substrate_observables() {
        let fs = PdbStructure::parse(md::structures::FS_BILAYER_PDB).unwrap();
        let box_nm = fs.box_nm.unwrap();
        let mut atoms = fs.atoms.clone();
        // A slab 1 nm thick whose top is 1 nm below the lowest P, on a lateral grid.
        let positions = fs.positions_nm();
        let lowest_p = (fs.atoms.iter().zip(&positions))
            .filter(|(a, _)| a.name == "P")
            .map(|(_, p)| p[2])
            .fold(f64::INFINITY, f64::min);
        let top = lowest_p - 1.0;
        for i in 0..20 {
            for j in 0..20 {
                for k in 0..10 {
                    let (name, element) = if (i + j + k) % 3 == 0 {
                        ("SI", "Si")
                    } else {
                        ("O", "O")
                    };
                    let serial = atoms.len() as i64 + 1;
                    atoms.push(PdbAtom {
                        serial,
                        name: name.into(),
                        residue_name: format!("{name}4"),
                        chain: "S".into(),
                        residue_number: serial,
                        element: element.into(),
                        position_nm: [
                            (i as f64 + 0.5) * box_nm[0] / 20.0,
                            (j as f64 + 0.5) * box_nm[1] / 20.0,
                            top - 0.1 * k as f64 - 0.05,
                        ],
                    });
                }
            }
        }
        let pdb = PdbStructure::from_atoms(atoms, Some(box_nm), Vec::new());
        let observed = observe(&pdb, "{}").unwrap();
        let substrate = observed.substrate.expect("the silica is found");
        let sample = substrate.samples[0];
        // The slab's top is 1 nm below the lowest P: z′ from the lower leaflet's mean P is more.
        let lower_p = sample.facing_phosphorus_z_nm;
        assert!(
            (sample.z_prime_nm - (lower_p - (sample.silica_surface_z_nm))).abs() < 1e-12
                && (1.0..2.0).contains(&sample.z_prime_nm),
            "{sample:?}"
        );
        assert!(substrate.hydrophilic_layer_thickness_nm.unwrap() > sample.z_prime_nm);
        let density = observed.density.as_ref().unwrap();
        assert!(density.groups.iter().any(|g| g.group == "silica"));

        // The SP frame (the default with silica): the slab's centre of mass, 0.5 nm below its
        // top, is z = 0, its top surface near +0.5 nm and the bilayer centre above it.
        let sp = &observed.profile_frame;
        assert_eq!(sp.origin, ProfileOrigin::SubstrateCentre);
        let lipid_centre = mean_z(density, "lipid");
        assert!(
            mean_z(density, "silica").abs() < 1e-3,
            "{}",
            mean_z(density, "silica")
        );
        let height = sp.bilayer_centre_z_nm.mean;
        assert!(
            (height - (lipid_centre)).abs() < 0.05
                && (height - (-sample.silica_surface_z_nm + 0.5)).abs() < 0.1,
            "bilayer centre {height} nm above the silica, lipids' profile mean {lipid_centre}"
        );
        let surface = substrate.surface_in_profiles_nm.mean;
        assert!((surface - (sample.silica_surface_z_nm + height)).abs() < 1e-9);
        assert!((0.4..0.6).contains(&surface), "{surface}");

        // The FS frame: the same bilayer-centred observables, the profiles from the bilayer
        // centre.
        let fs = observe(&pdb, r#"{"frame": "fs"}"#).unwrap();
        assert_eq!(fs.profile_frame.origin, ProfileOrigin::BilayerCentre);
        assert_eq!(fs.profile_frame.bilayer_centre_z_nm.mean, 0.0);
        assert_eq!(fs.substrate.as_ref().unwrap().samples, substrate.samples);
        let (fs_thickness, sp_thickness) = (fs.thickness.unwrap(), observed.thickness.unwrap());
        assert_eq!(fs_thickness.thickness_nm, sp_thickness.thickness_nm);
        // The leaflets' heights move with the frame (Fig. 3.9 d–f).
        let moved = sp_thickness.lower_z_nm.mean - fs_thickness.lower_z_nm.mean;
        assert!((moved - height).abs() < 1e-9, "{moved} {height}");
        let fs_density = fs.density.as_ref().unwrap();
        assert!(mean_z(fs_density, "lipid").abs() < 0.05);
        assert!((mean_z(fs_density, "silica") + height).abs() < 0.05);
        // A set saved by a version before the SP frame goes on in the FS frame.
        let spec: ObservableSpec = serde_json::from_str("{}").unwrap();
        let topology = Topology {
            pdb: &pdb,
            masses_amu: None,
            charges_e: None,
            every_atom: true,
        };
        let (system, set) = ObservableSet::new(topology, &spec, false).unwrap();
        assert!(system.substrate_atoms().is_some());
        let mut saved = serde_json::to_value(&set).unwrap();
        saved.as_object_mut().unwrap().remove("profile_frame");
        let old: ObservableSet = serde_json::from_value(saved).unwrap();
        let (system, mut old) = old.restored(system);
        assert!(system.substrate_atoms().is_none());
        let positions = pdb.positions_nm();
        for time_ps in [0.0, 1.0] {
            let frame = FrameInput::new(time_ps, &positions, pdb.box_nm.unwrap());
            old.add_frame(&system, &frame).unwrap();
        }
        assert_eq!(
            old.conclude().unwrap().profile_frame.origin,
            ProfileOrigin::BilayerCentre
        );
        // "sp" needs silica.
        let bilayer = PdbStructure::parse(md::structures::FS_BILAYER_PDB).unwrap();
        let error = observe(&bilayer, r#"{"frame": "sp"}"#).err().unwrap();
        assert!(error.to_string().contains("silica"), "{error}");
        assert_eq!(
            observe(&bilayer, "{}").unwrap().profile_frame.origin,
            ProfileOrigin::BilayerCentre
        );
    }

    /// Every observable of `spec` over two copies of `pdb`'s own frame.
    fn observe(pdb: &PdbStructure, spec: &str) -> Result<Concluded, AnalysisError> {
        let spec: ObservableSpec = serde_json::from_str(spec).unwrap();
        let topology = Topology {
            pdb,
            masses_amu: None,
            charges_e: None,
            every_atom: true,
        };
        let (system, mut set) = ObservableSet::new(topology, &spec, false)?;
        let positions = pdb.positions_nm();
        let box_nm = pdb.box_nm.unwrap();
        for time_ps in [0.0, 1.0] {
            set.add_frame(&system, &FrameInput::new(time_ps, &positions, box_nm))?;
        }
        set.conclude()
    }

    /// The mass-weighted mean z of a group's density profile.
    fn mean_z(density: &DensityProfiles, group: &str) -> f64 {
        let g = density.groups.iter().find(|g| g.group == group).unwrap();
        let (mut mz, mut m) = (0.0, 0.0);
        for ((z, rho), v) in density
            .z_nm
            .iter()
            .zip(&g.mass_density_g_cm3)
            .zip(&density.mean_slab_volume_nm3)
        {
            mz += z * rho * v;
            m += rho * v;
        }
        mz / m
    }
}
