//! Water layers: residency and lateral diffusion of the water in slabs along z (thesis
//! Tables 3.8–3.10, Figs 3.20–3.22; chapter3.md O13, O14).
//!
//! A layer is a name and a z range [from, to) in nm, z measured from the bilayer centre and
//! wrapped into [−L_z/2, L_z/2) (the analysis frame, [`crate::frame`]); a range with
//! from > to wraps across the periodic z boundary (z ≥ from or z < to): the FS regions 1 and 6,
//! which the thesis merges because they touch across the boundary. A water is in a layer when
//! its tracked atom (the oxygen: the thesis's site for Fig. 3.22, unstated for Fig. 3.21) is.
//! Layers may overlap (definitions II: 23 and 23+); each is analysed on its own.
//!
//! For every time origin t₀ (every k-th frame from the first) and lag τ up to a maximum lag:
//!
//! - **Residency** (continuous): N(t₀, τ) is the number of waters in the layer at every frame
//!   from t₀ to t₀ + τ, N₀(t₀) = N(t₀, 0), and N(τ)/N₀ = ⟨N(t₀, τ) / N₀(t₀)⟩ over the origins
//!   with N₀ > 0 that reach lag τ within the run (MDAnalysis `SurvivalProbability`). Two
//!   residence times: τ_int = ∫₀^{τ_max} N/N₀ dτ by the trapezoidal rule over the lags computed
//!   (a lower bound of the full integral when N/N₀ has not decayed by the last lag), and τ_1/e,
//!   the first lag at which N/N₀ < 1/e, interpolated linearly between the two lags around it.
//! - **Lateral MSD** (Fig. 3.21a–c, 3.22a–c): MSD(τ) = ⟨(x(t₀ + τ) − x(t₀))² + (y(t₀ + τ) −
//!   y(t₀))²⟩ over the (water, origin) pairs continuously resident from t₀ to t₀ + τ: the
//!   thesis tracks each water "only … for as long as they stay in the water layer that they
//!   started in". x, y are unwrapped by minimum-image steps between consecutive frames, and the
//!   lateral drift of the centre of mass of all atoms is subtracted ([`crate::tracking`]).
//!   D = ¼ d MSD/dτ from an unweighted least-squares line (slope and intercept) over each lag
//!   window given (the thesis: lags up to 1 ns for layers 1, 2, 5, 6 and below 0.3 ns for 3
//!   and 4, with no lower bound stated), in 10⁻⁷ cm²/s as [`crate::msd`] and in 10⁻⁵ cm²/s as
//!   Table 3.9. A lag enters a fit when at least one pair is resident at it; `msd_pairs` says
//!   how many, since the pairs thin out quickly in thin layers.
//!
//! The thesis does not say whether brief excursions out of a layer are tolerated; here none is,
//! at the time resolution of the trajectory (a water seen outside the layer in one frame has
//! left it). Frames must be equally spaced in time.
//!
//! Memory does not grow with the number of frames: the drift-corrected x, y of every water at
//! the origins of the last `max_lag_frames` frames (a ring of ⌊max_lag / k⌋ + 1 origins, 16
//! bytes per water each), per layer and water the frame since which the water has been in the
//! layer (which settles continuity for every origin at once, in place of a ring of past
//! memberships) and per layer and origin N₀, sums per lag, and the positions of all atoms for
//! the centre of mass. The work per frame is O(resident waters × max_lag / k), in parallel
//! over fixed blocks of waters, summed in a fixed order, so results do not depend on the
//! number of threads.
//!
//! Presets give the thesis's layer definitions: [`fs_layers_i`], [`fs_layers_ii`] in the
//! FS frame, and the supported systems' [`sp14_layers_i`], [`sp14_layers_ii`],
//! [`sp9_layers_i`], [`sp9_layers_ii`] from the silica surface. Waters in the silica pore and
//! the hydration water below the silica, which the thesis leaves out of every layer (Fig.
//! 3.20), are left out with [`ExclusionRegion`]s: a water inside one is in no layer in that
//! frame (which ends its residency), as if it had left.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::conventions::wrap_centred;
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::msd::{E5_CM2_S_PER_NM2_PS, E7_CM2_S_PER_NM2_PS};
use crate::stats::linear_fit;
use crate::system::BilayerSystem;
use crate::tracking::{CentreOfMassDrift, FrameClock, Unwrapped, coordinates};

/// One layer: waters whose tracked atom has z (nm, from the bilayer centre) in [from, to), or,
/// with from > to, in [from, L_z/2) ∪ [−L_z/2, to).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayerDefinition {
    pub name: String,
    pub from_nm: f64,
    pub to_nm: f64,
}

impl LayerDefinition {
    pub fn new(name: &str, from_nm: f64, to_nm: f64) -> Self {
        Self {
            name: name.to_string(),
            from_nm,
            to_nm,
        }
    }

    /// Whether `z_nm` (from the bilayer centre, wrapped into [−L_z/2, L_z/2)) is in the layer.
    #[inline]
    pub fn contains(&self, z_nm: f64) -> bool {
        if self.from_nm < self.to_nm {
            z_nm >= self.from_nm && z_nm < self.to_nm
        } else {
            z_nm >= self.from_nm || z_nm < self.to_nm
        }
    }
}

/// Where waters are in no layer (the thesis's pore water and the hydration water below the
/// silica, Fig. 3.20): a slab of z from the bilayer centre, [from, to) as a layer's (wrapping
/// when from > to), or, with a pore, the part of that slab within its radius of its axis
/// along z (a cylindrical pore; lateral distances by minimum image).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExclusionRegion {
    pub slab: LayerDefinition,
    /// The pore's axis (x, y) and radius, nm; None: the whole slab.
    pub pore: Option<([f64; 2], f64)>,
}

impl ExclusionRegion {
    /// Whether a position (x, y in the box, z from the bilayer centre) is inside.
    fn contains(&self, xy_nm: [f64; 2], z_nm: f64, box_nm: [f64; 3]) -> bool {
        if !self.slab.contains(z_nm) {
            return false;
        }
        match self.pore {
            None => true,
            Some((axis, radius)) => {
                let dx = wrap_centred(xy_nm[0] - axis[0], box_nm[0]);
                let dy = wrap_centred(xy_nm[1] - axis[1], box_nm[1]);
                dx * dx + dy * dy < radius * radius
            }
        }
    }
}

/// FS, definitions I (Table 3.8, converted to nm): 2 [1.8, 2.8), 3 [0, 1.8), 4 [−1.8, 0),
/// 5 [−2.8, −1.8) and 1, the table's 1 and 6 merged as the thesis does for FS (Table 3.9's "*"):
/// |z| ≥ 2.8 nm, written [2.8, −2.8) across the periodic boundary. This holds whatever the box
/// height; the table's outer bound ±4.535 nm is the FS box's half height.
pub fn fs_layers_i() -> Vec<LayerDefinition> {
    vec![
        LayerDefinition::new("1", 2.8, -2.8),
        LayerDefinition::new("2", 1.8, 2.8),
        LayerDefinition::new("3", 0.0, 1.8),
        LayerDefinition::new("4", -1.8, 0.0),
        LayerDefinition::new("5", -2.8, -1.8),
    ]
}

/// FS, definitions II (Table 3.10, nm): 23 [0, 2.8), 45 [−2.8, 0), 23+ [0, 3.25),
/// 456 [−3.25, 0).
pub fn fs_layers_ii() -> Vec<LayerDefinition> {
    vec![
        LayerDefinition::new("23", 0.0, 2.8),
        LayerDefinition::new("45", -2.8, 0.0),
        LayerDefinition::new("23+", 0.0, 3.25),
        LayerDefinition::new("456", -3.25, 0.0),
    ]
}

/// Where the thesis's SP figures and tables put the silica surface (the 50 % silica density,
/// Eq. 3.2): z = 12.3 Å (Figs 3.9, 3.12).
pub const THESIS_SP_SILICA_SURFACE_ANGSTROM: f64 = 12.3;

/// The silica surface from the bilayer centre in SP14: 12.3 − 44.5 Å (the thesis's bilayer
/// centre, text near Table 3.8), nm.
pub const SP14_SILICA_SURFACE_Z_NM: f64 = -3.22;

/// The silica surface from the bilayer centre in SP9: 12.3 − 40 Å, nm.
pub const SP9_SILICA_SURFACE_Z_NM: f64 = -2.77;

/// Table 3.8, SP14 (Å, SP frame).
const SP14_I_ANGSTROM: [(&str, f64, f64); 6] = [
    ("1", 72.5, 103.0),
    ("2", 62.5, 72.5),
    ("3", 44.5, 62.5),
    ("4", 26.5, 44.5),
    ("5", 16.5, 26.5),
    ("6", 12.0, 16.5),
];

/// Table 3.8, SP9 (Å, SP frame; SP9 has no region 6).
const SP9_I_ANGSTROM: [(&str, f64, f64); 5] = [
    ("1", 68.0, 103.0),
    ("2", 58.0, 68.0),
    ("3", 40.0, 58.0),
    ("4", 22.0, 40.0),
    ("5", 12.0, 22.0),
];

/// Table 3.10, SP14 (Å, SP frame).
const SP14_II_ANGSTROM: [(&str, f64, f64); 5] = [
    ("23", 44.5, 72.5),
    ("45", 16.5, 44.5),
    ("23+", 44.5, 77.0),
    ("456", 12.0, 44.5),
    ("56", 12.0, 26.5),
];

/// Table 3.10, SP9 (Å, SP frame).
const SP9_II_ANGSTROM: [(&str, f64, f64); 2] = [("23", 40.0, 68.0), ("45", 12.0, 40.0)];

/// Layers given in the thesis's SP frame (Å, silica surface at 12.3 Å) moved into the analysis
/// frame, where the silica surface is at `silica_surface_z_nm`.
fn from_sp_frame(table: &[(&str, f64, f64)], silica_surface_z_nm: f64) -> Vec<LayerDefinition> {
    let to_nm = |z_angstrom: f64| {
        (z_angstrom - THESIS_SP_SILICA_SURFACE_ANGSTROM) / 10.0 + silica_surface_z_nm
    };
    table
        .iter()
        .map(|&(name, from, to)| LayerDefinition::new(name, to_nm(from), to_nm(to)))
        .collect()
}

/// SP14, definitions I (Table 3.8): the thesis's boundaries kept at their distances from the
/// silica surface (12.3 Å in its SP frame), with the surface at `silica_surface_z_nm` from the
/// bilayer centre ([`SP14_SILICA_SURFACE_Z_NM`] for the thesis's own geometry, which gives
/// 3 [0, 1.8) and 4 [−1.8, 0) as in FS). The analysis frame follows the bilayer, the thesis's
/// SP frame the silica: with a constant surface position the layers move with the bilayer,
/// which the thesis's restrained pore water keeps within a few Å of the silica (O2).
pub fn sp14_layers_i(silica_surface_z_nm: f64) -> Vec<LayerDefinition> {
    from_sp_frame(&SP14_I_ANGSTROM, silica_surface_z_nm)
}

/// SP9, definitions I (Table 3.8), placed as [`sp14_layers_i`] ([`SP9_SILICA_SURFACE_Z_NM`]).
pub fn sp9_layers_i(silica_surface_z_nm: f64) -> Vec<LayerDefinition> {
    from_sp_frame(&SP9_I_ANGSTROM, silica_surface_z_nm)
}

/// SP14, definitions II (Table 3.10), placed as [`sp14_layers_i`].
pub fn sp14_layers_ii(silica_surface_z_nm: f64) -> Vec<LayerDefinition> {
    from_sp_frame(&SP14_II_ANGSTROM, silica_surface_z_nm)
}

/// SP9, definitions II (Table 3.10), placed as [`sp14_layers_i`].
pub fn sp9_layers_ii(silica_surface_z_nm: f64) -> Vec<LayerDefinition> {
    from_sp_frame(&SP9_II_ANGSTROM, silica_surface_z_nm)
}

/// Marks a water that is not in the layer.
const NOT_RESIDENT: usize = usize::MAX;

/// Waters per block of the parallel per-frame work.
const WATERS_PER_BLOCK: usize = 256;

/// Residency and lateral MSD of the water in a set of layers.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WaterLayerDynamics {
    group: String,
    atoms: Vec<usize>,
    layers: Vec<LayerDefinition>,
    max_lag_frames: usize,
    origin_stride_frames: usize,
    fit_windows_ps: Vec<(f64, f64)>,
    exclusions: Vec<ExclusionRegion>,
    drift: Option<CentreOfMassDrift<2>>,
    state: Option<LayerTracking>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct LayerTracking {
    clock: FrameClock,
    waters: Unwrapped<2>,
    /// Drift-corrected x, y of every water at the frame being added.
    current: Vec<[f64; 2]>,
    /// Per origin slot (origin t₀ in slot (t₀ / k) mod slots), every water's `current` at t₀.
    origin_positions: Vec<[f64; 2]>,
    slots: usize,
    layers: Vec<LayerSums>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct LayerSums {
    /// Per water: the frame since which it has been in the layer without a break.
    resident_since: Vec<usize>,
    /// Per origin slot: N₀.
    origin_waters: Vec<u32>,
    /// Per lag: origins with N₀ > 0 that reached it, and Σ N(t₀, τ)/N₀(t₀) over them.
    origins_reached: Vec<u64>,
    resident_fraction: Vec<f64>,
    lags: LagSums,
}

/// Per lag: resident (water, origin) pairs and Σ of their squared lateral displacements.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct LagSums {
    pairs: Vec<u64>,
    squared_displacement_nm2: Vec<f64>,
}

impl LagSums {
    fn new(lags: usize) -> Self {
        Self {
            pairs: vec![0; lags],
            squared_displacement_nm2: vec![0.0; lags],
        }
    }

    fn add(&mut self, other: &LagSums) {
        for (a, b) in self.pairs.iter_mut().zip(&other.pairs) {
            *a += b;
        }
        for (a, b) in self
            .squared_displacement_nm2
            .iter_mut()
            .zip(&other.squared_displacement_nm2)
        {
            *a += b;
        }
    }
}

/// D from a line through the layer's MSD over a lag window.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LateralDiffusionFit {
    /// Lags in the window with resident pairs, which entered the fit.
    pub lags: usize,
    pub slope_nm2_per_ps: f64,
    pub intercept_nm2: f64,
    /// D = slope / 4.
    pub d_1e7_cm2_s: f64,
    /// The same D in the unit of Table 3.9.
    pub d_1e5_cm2_s: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayerWindowFit {
    pub from_ps: f64,
    pub to_ps: f64,
    /// `None` when fewer than two lags with resident pairs fall in the window.
    pub fit: Option<LateralDiffusionFit>,
}

/// One layer's residency and MSD. The curves run over the first lags of
/// [`WaterLayers::lag_ps`] at which they are defined, and are empty for a layer that never held
/// a water.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayerDynamics {
    pub name: String,
    pub from_nm: f64,
    pub to_nm: f64,
    /// Origins at which the layer held at least one water.
    pub origins: u64,
    /// Mean N₀ over those origins; 0 for a layer that never held a water.
    pub mean_initial_waters: f64,
    /// N(τ)/N₀, at the lags some origin with waters reached.
    pub residency: Vec<f64>,
    /// ∫ N/N₀ dτ over the lags of `residency` (trapezoidal); `None` with fewer than two lags.
    pub residence_time_integral_ps: Option<f64>,
    /// The first lag at which N/N₀ < 1/e, interpolated; `None` when it does not drop that far.
    pub residence_time_1_over_e_ps: Option<f64>,
    /// Lateral MSD of the resident waters, at the lags with at least one resident pair.
    pub msd_nm2: Vec<f64>,
    /// The (water, origin) pairs averaged at each lag of `msd_nm2`.
    pub msd_pairs: Vec<u64>,
    pub fits: Vec<LayerWindowFit>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WaterLayers {
    pub group: String,
    pub time_step_ps: f64,
    pub max_lag_frames: usize,
    pub origin_stride_frames: usize,
    /// Lags 0, Δt, …, min(max lag, frames − 1) Δt.
    pub lag_ps: Vec<f64>,
    pub layers: Vec<LayerDynamics>,
    pub waters: usize,
    pub frames: usize,
    /// The choices made where the thesis is silent, in words.
    pub conventions: Vec<String>,
}

impl WaterLayerDynamics {
    /// The layers `layers` of the waters whose tracked atoms are `atoms` (the group `group`,
    /// one atom per water: `water_oxygen`), with lags up to `max_lag_frames`, a time origin
    /// every `origin_stride_frames` frames and D fitted over each lag window (from, to) in ps.
    pub fn new(
        group: &str,
        atoms: Vec<usize>,
        layers: Vec<LayerDefinition>,
        max_lag_frames: usize,
        origin_stride_frames: usize,
        fit_windows_ps: Vec<(f64, f64)>,
    ) -> Result<Self, AnalysisError> {
        if layers.is_empty() {
            return Err(AnalysisError::Parameter("no water layer is defined".into()));
        }
        for (i, layer) in layers.iter().enumerate() {
            if !(layer.from_nm.is_finite() && layer.to_nm.is_finite())
                || layer.from_nm == layer.to_nm
            {
                return Err(AnalysisError::Parameter(format!(
                    "water layer {:?}: [{}, {}) nm needs finite, distinct bounds",
                    layer.name, layer.from_nm, layer.to_nm
                )));
            }
            if layers[..i].iter().any(|l| l.name == layer.name) {
                return Err(AnalysisError::Parameter(format!(
                    "water layer {:?} is defined twice",
                    layer.name
                )));
            }
        }
        if max_lag_frames == 0 || origin_stride_frames == 0 {
            return Err(AnalysisError::Parameter(format!(
                "water layers: the maximum lag ({max_lag_frames} frames) and the origin stride \
                 ({origin_stride_frames} frames) must be at least 1"
            )));
        }
        for &(from, to) in &fit_windows_ps {
            if !(from.is_finite() && to.is_finite() && from >= 0.0 && to > from) {
                return Err(AnalysisError::Parameter(format!(
                    "water layer fit window {from}–{to} ps: needs 0 ≤ from < to"
                )));
            }
        }
        Ok(Self {
            group: group.to_string(),
            atoms,
            layers,
            max_lag_frames,
            origin_stride_frames,
            fit_windows_ps,
            exclusions: Vec::new(),
            drift: None,
            state: None,
        })
    }

    /// Leaves the waters inside any of `regions` out of every layer.
    pub fn excluding(mut self, regions: Vec<ExclusionRegion>) -> Result<Self, AnalysisError> {
        for region in &regions {
            let (from, to) = (region.slab.from_nm, region.slab.to_nm);
            let pore_ok = region.pore.is_none_or(|(axis, radius)| {
                radius.is_finite() && radius > 0.0 && axis.iter().all(|x| x.is_finite())
            });
            if !(from.is_finite() && to.is_finite() && from != to && pore_ok) {
                return Err(AnalysisError::Parameter(format!(
                    "water layer exclusion {:?}: needs finite, distinct bounds and a positive \
                     pore radius",
                    region.slab.name
                )));
            }
        }
        self.exclusions = regions;
        Ok(self)
    }

    fn conventions(&self, dt: f64) -> Vec<String> {
        vec![
            format!(
                "a water is in a layer when its tracked atom (group {:?}) has z from the bilayer \
                 centre, wrapped into [−L_z/2, L_z/2), in [from, to); from > to wraps across the \
                 periodic z boundary; layers may overlap and are analysed separately",
                self.group
            ),
            "residency is continuous: a water counts at lag τ from origin t₀ only if it is in \
             the layer at every frame from t₀ to t₀ + τ (no excursion tolerated)"
                .into(),
            format!(
                "time origins every {} frames ({} ps), lags up to {} frames ({} ps)",
                self.origin_stride_frames,
                self.origin_stride_frames as f64 * dt,
                self.max_lag_frames,
                self.max_lag_frames as f64 * dt
            ),
            "N(τ)/N₀ is the mean over the origins with N₀ > 0 of N(t₀, τ)/N₀(t₀)".into(),
            "residence times: ∫ N/N₀ dτ over the lags computed (trapezoidal; a lower bound if \
             N/N₀ has not decayed by the last lag) and the first lag with N/N₀ < 1/e \
             (interpolated linearly)"
                .into(),
            "lateral MSD over (water, origin) pairs continuously resident from t₀ to t₀ + τ; x, \
             y unwrapped by minimum-image steps between frames, minus the lateral drift of the \
             centre of mass of all atoms"
                .into(),
            "D = slope / 4 of an unweighted least-squares line with intercept over each lag \
             window, using the lags with at least one resident pair"
                .into(),
            if self.exclusions.is_empty() {
                "no water is excluded from the layers (the thesis leaves out the silica pore \
                 water and the hydration water below the silica)"
                    .into()
            } else {
                format!(
                    "waters whose tracked atom is in an exclusion region ({}) are in no layer in \
                     that frame, which ends their residency",
                    self.exclusions
                        .iter()
                        .map(|e| {
                            let slab = format!(
                                "{} [{}, {}) nm",
                                e.slab.name, e.slab.from_nm, e.slab.to_nm
                            );
                            match e.pore {
                                None => slab,
                                Some((axis, r)) => {
                                    format!("{slab} within {r} nm of ({}, {})", axis[0], axis[1])
                                }
                            }
                        })
                        .collect::<Vec<_>>()
                        .join("; ")
                )
            },
        ]
    }

    fn start(&self, frame: &BilayerFrame) -> LayerTracking {
        let waters = self.atoms.len();
        let slots = self.max_lag_frames / self.origin_stride_frames + 1;
        let lags = self.max_lag_frames + 1;
        LayerTracking {
            clock: FrameClock::start(frame),
            waters: Unwrapped::new(self.atoms.iter().map(|&a| coordinates(frame, a))),
            current: Vec::with_capacity(waters),
            origin_positions: vec![[0.0; 2]; slots * waters],
            slots,
            layers: self
                .layers
                .iter()
                .map(|_| LayerSums {
                    resident_since: vec![NOT_RESIDENT; waters],
                    origin_waters: vec![0; slots],
                    origins_reached: vec![0; lags],
                    resident_fraction: vec![0.0; lags],
                    lags: LagSums::new(lags),
                })
                .collect(),
        }
    }
}

impl Observable for WaterLayerDynamics {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        let what = format!("water layer group {:?}", self.group);
        system.check_one_atom_per_molecule(&what, &self.atoms)?;
        self.drift = Some(CentreOfMassDrift::new(system));
        self.state = None;
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let drift = self
            .drift
            .as_mut()
            .expect("the pass prepares every observable");
        drift.follow(frame);
        let centre = drift.centre_nm();
        let xy = self.atoms.iter().map(|&a| coordinates(frame, a));
        match self.state.as_mut() {
            Some(state) => {
                state.clock.tick(frame, "water layers")?;
                state.waters.step(xy, frame.box_nm);
            }
            None => self.state = Some(self.start(frame)),
        }
        let state = self.state.as_mut().expect("started above");
        let n = state.clock.frames() - 1;
        let (stride, max_lag, slots) =
            (self.origin_stride_frames, self.max_lag_frames, state.slots);
        let waters = self.atoms.len();
        state.current.clear();
        state.current.extend(
            state
                .waters
                .positions()
                .iter()
                .map(|p| [p[0] - centre[0], p[1] - centre[1]]),
        );
        let origin_slot = n.is_multiple_of(stride).then_some((n / stride) % slots);
        if let Some(slot) = origin_slot {
            state.origin_positions[slot * waters..(slot + 1) * waters]
                .copy_from_slice(&state.current);
        }
        // An excluded water is in no layer: its height is NaN, which no layer contains.
        let heights: Vec<f64> = self
            .atoms
            .iter()
            .map(|&a| {
                let z = frame.z_nm(a);
                let xy = [frame.positions_nm[a][0], frame.positions_nm[a][1]];
                let excluded = self
                    .exclusions
                    .iter()
                    .any(|e| e.contains(xy, z, frame.box_nm));
                if excluded { f64::NAN } else { z }
            })
            .collect();
        // The origins within the maximum lag: t₀ = first, first + k, …, ≤ n.
        let first_origin = |lowest: usize| lowest.div_ceil(stride) * stride;
        let window_start = first_origin(n.saturating_sub(max_lag));
        let LayerTracking {
            current,
            origin_positions,
            layers,
            ..
        } = state;
        let (current, origin_positions) = (&*current, &*origin_positions);
        for (layer, sums) in self.layers.iter().zip(layers.iter_mut()) {
            let mut resident = 0u32;
            for (since, &z) in sums.resident_since.iter_mut().zip(&heights) {
                if layer.contains(z) {
                    if *since == NOT_RESIDENT {
                        *since = n;
                    }
                    resident += 1;
                } else {
                    *since = NOT_RESIDENT;
                }
            }
            if let Some(slot) = origin_slot {
                sums.origin_waters[slot] = resident;
            }
            // At frame n each lag τ has one origin, t₀ = n − τ: the pairs found at lag τ in
            // this frame are N(t₀, τ).
            let mut now = LagSums::new(max_lag + 1);
            let blocks: Vec<LagSums> = if resident == 0 {
                Vec::new()
            } else {
                sums.resident_since
                    .par_chunks(WATERS_PER_BLOCK)
                    .enumerate()
                    .map(|(block, since)| {
                        let mut lags = LagSums::new(max_lag + 1);
                        for (i, &since) in since.iter().enumerate() {
                            if since == NOT_RESIDENT {
                                continue;
                            }
                            let w = block * WATERS_PER_BLOCK + i;
                            let position = current[w];
                            for t0 in (first_origin(since.max(n.saturating_sub(max_lag)))..=n)
                                .step_by(stride)
                            {
                                let slot = (t0 / stride) % slots;
                                let then = origin_positions[slot * waters + w];
                                let (dx, dy) = (position[0] - then[0], position[1] - then[1]);
                                let lag = n - t0;
                                lags.pairs[lag] += 1;
                                lags.squared_displacement_nm2[lag] += dx * dx + dy * dy;
                            }
                        }
                        lags
                    })
                    .collect()
            };
            for block in &blocks {
                now.add(block);
            }
            for t0 in (window_start..=n).step_by(stride) {
                let initial = sums.origin_waters[(t0 / stride) % slots];
                if initial > 0 {
                    sums.origins_reached[n - t0] += 1;
                    sums.resident_fraction[n - t0] += now.pairs[n - t0] as f64 / initial as f64;
                }
            }
            sums.lags.add(&now);
        }
        Ok(())
    }
}

/// ∫ y dτ by the trapezoidal rule at spacing `dt`; `None` with fewer than two points.
fn trapezoid(y: &[f64], dt: f64) -> Option<f64> {
    (y.len() >= 2).then(|| y.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dt).sum())
}

/// The first τ at which `y` drops below `level`, interpolated between the lags around it.
fn first_below(y: &[f64], level: f64, dt: f64) -> Option<f64> {
    let k = y.iter().position(|&v| v < level)?;
    if k == 0 {
        return Some(0.0);
    }
    let (before, after) = (y[k - 1], y[k]);
    Some(dt * ((k - 1) as f64 + (before - level) / (before - after)))
}

impl Conclude for WaterLayerDynamics {
    type Output = WaterLayers;

    fn conclude(&self) -> Result<WaterLayers, AnalysisError> {
        let got = self.state.as_ref().map_or(0, |s| s.clock.frames());
        let Some(state) = self.state.as_ref().filter(|s| s.clock.frames() >= 2) else {
            return Err(AnalysisError::NotEnoughFrames { needed: 2, got });
        };
        let dt = state.clock.time_step_ps().unwrap_or(0.0);
        let lags = self.max_lag_frames.min(got - 1) + 1;
        let lag_ps: Vec<f64> = (0..lags).map(|m| m as f64 * dt).collect();
        let layers = self
            .layers
            .iter()
            .zip(&state.layers)
            .map(|(layer, sums)| {
                let reached = &sums.origins_reached[..lags];
                let residency: Vec<f64> = reached
                    .iter()
                    .take_while(|&&r| r > 0)
                    .zip(&sums.resident_fraction)
                    .map(|(&r, &f)| f / r as f64)
                    .collect();
                let msd_pairs: Vec<u64> = sums.lags.pairs[..lags]
                    .iter()
                    .copied()
                    .take_while(|&p| p > 0)
                    .collect();
                let msd_nm2: Vec<f64> = msd_pairs
                    .iter()
                    .zip(&sums.lags.squared_displacement_nm2)
                    .map(|(&p, &s)| s / p as f64)
                    .collect();
                let fits = self
                    .fit_windows_ps
                    .iter()
                    .map(|&(from_ps, to_ps)| {
                        let (t, y): (Vec<f64>, Vec<f64>) = lag_ps
                            .iter()
                            .zip(&msd_nm2)
                            .filter(|(t, _)| **t >= from_ps && **t <= to_ps)
                            .map(|(&t, &y)| (t, y))
                            .unzip();
                        let fit =
                            linear_fit(&t, &y).map(|(slope, intercept)| LateralDiffusionFit {
                                lags: t.len(),
                                slope_nm2_per_ps: slope,
                                intercept_nm2: intercept,
                                d_1e7_cm2_s: 0.25 * slope * E7_CM2_S_PER_NM2_PS,
                                d_1e5_cm2_s: 0.25 * slope * E5_CM2_S_PER_NM2_PS,
                            });
                        LayerWindowFit {
                            from_ps,
                            to_ps,
                            fit,
                        }
                    })
                    .collect();
                let origins = reached[0];
                LayerDynamics {
                    name: layer.name.clone(),
                    from_nm: layer.from_nm,
                    to_nm: layer.to_nm,
                    origins,
                    mean_initial_waters: if origins > 0 {
                        sums.lags.pairs[0] as f64 / origins as f64
                    } else {
                        0.0
                    },
                    residence_time_integral_ps: trapezoid(&residency, dt),
                    residence_time_1_over_e_ps: first_below(
                        &residency,
                        std::f64::consts::E.recip(),
                        dt,
                    ),
                    residency,
                    msd_nm2,
                    msd_pairs,
                    fits,
                }
            })
            .collect();
        Ok(WaterLayers {
            group: self.group.clone(),
            time_step_ps: dt,
            max_lag_frames: self.max_lag_frames,
            origin_stride_frames: self.origin_stride_frames,
            lag_ps,
            layers,
            waters: self.atoms.len(),
            frames: got,
            conventions: self.conventions(dt),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_supported_layers_sit_where_the_thesis_puts_them_from_the_bilayer_centre() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        let sp14 = sp14_layers_i(SP14_SILICA_SURFACE_Z_NM);
        let fs = fs_layers_i();
        // The thesis's SP14 inner and middle layers are the FS ones, moved by 44.5 Å.
        for name in ["2", "3", "4", "5"] {
            let a = sp14.iter().find(|l| l.name == name).unwrap();
            let b = fs.iter().find(|l| l.name == name).unwrap();
            assert!(
                close(a.from_nm, b.from_nm) && close(a.to_nm, b.to_nm),
                "{a:?} {b:?}"
            );
        }
        let six = &sp14[5];
        assert!(
            close(six.from_nm, -3.25) && close(six.to_nm, -2.8),
            "{six:?}"
        );
        let sp9 = sp9_layers_i(SP9_SILICA_SURFACE_Z_NM);
        assert_eq!(sp9.len(), 5);
        assert!(close(sp9[2].from_nm, 0.0) && close(sp9[2].to_nm, 1.8));
        assert!(close(sp9[4].from_nm, -2.8) && close(sp9[4].to_nm, -1.8));
        let ii = sp14_layers_ii(SP14_SILICA_SURFACE_Z_NM);
        assert!(
            close(ii[3].from_nm, -3.25) && close(ii[3].to_nm, 0.0),
            "456"
        );
        assert!(close(
            sp9_layers_ii(SP9_SILICA_SURFACE_Z_NM)[1].from_nm,
            -2.8
        ));
        assert_eq!(fs_layers_ii()[2].to_nm, 3.25);
        // The merged FS layer 1 wraps across the boundary.
        assert!(fs[0].contains(4.0) && fs[0].contains(-4.0) && !fs[0].contains(2.0));
        assert!(fs[2].contains(0.0) && !fs[2].contains(1.8));
    }

    #[test]
    fn the_residence_times_integrate_and_interpolate() {
        let y = [1.0, 1.0, 0.5, 0.0];
        assert_eq!(trapezoid(&y, 2.0), Some(2.0 * (1.0 + 0.75 + 0.25)));
        assert_eq!(trapezoid(&y[..1], 2.0), None);
        let level = std::f64::consts::E.recip();
        let t = first_below(&y, level, 2.0).unwrap();
        assert!((t - 2.0 * (2.0 + (0.5 - level) / 0.5)).abs() < 1e-12);
        assert_eq!(first_below(&[1.0, 0.9], level, 2.0), None);
    }
}
