//! # membrane — the observables of thesis chapter 3 from any bilayer trajectory
//!
//! One streaming pass over frames ([`analysis::Pass`]) feeds any set of observables, each a
//! type with prepare / accumulate / conclude steps (MDAnalysis's `AnalysisBase`):
//!
//! | module | observable | thesis |
//! |---|---|---|
//! | [`density`] | number, mass and electron density profiles along z | Figs 3.3, 3.4, 3.14 |
//! | [`thickness`] | Δz P–P (or HG–HG) per frame, mean, SD, block SE; area per lipid | Eq. 3.3, Table 3.2, Fig. 3.9 |
//! | [`order`] | S_CD per carbon, sn-1 and sn-2 | Eq. 3.4, Fig. 3.10 |
//! | [`fluctuations`] | P z distributions per leaflet with Gaussian FWHM; per-lipid mean and SD | Fig. 3.13, Table 3.4 |
//! | [`rdf`] | g(r) and coordination of water around P, per leaflet | Fig. 3.15, Table 3.5 |
//! | [`msd`] | lateral MSD per leaflet (every time origin, lags up to the longest fit window), D from linear fits | Eq. 3.7, Tables 3.6, 3.7, Figs 3.18, 3.19 |
//! | [`dipole`] | water dipole orientation ⟨cos θ⟩(z), unweighted and density-weighted | Eq. 3.6, Fig. 3.16 |
//! | [`pn_angle`] | P→N vector angle to the leaflet's outward normal, by the z of P; per-leaflet mean | Fig. 3.17 |
//! | [`water_layers`] | water layers by oxygen z: continuous residency N(t)/N₀, residence times, lateral MSD and D of resident waters | Tables 3.8–3.10, Figs 3.20–3.22 |
//! | [`substrate`] | silica–bilayer separation z′, waters between silica and bilayer, HLT | Eq. 3.2, Table 3.3, Figs 3.7, 3.11 |
//! | [`profile_frame`] | the profiles' frame (FS: from the bilayer centre; SP: from the silica's centre of mass) and the bilayer centre's height in it | Figs 3.4, 3.9, 3.11, 3.14 |
//! | [`hydration`] | water and silica mass density from a silica slab's centre (no bilayer), bulk water, adsorption peaks, pore water | Fig. 3.4 |
//! | [`water_diffusion`] | 3-D water self-diffusion (windowed MSD), D_PBC and the Yeh–Hummer D∞ | bulk water D compared with in O13 |
//!
//! The frame conventions ([`conventions`], [`frame`]), applied once per frame before any
//! observable sees it: molecules made whole; the bilayer centre is the centre of mass of the
//! lipid atoms along z, found across the periodic boundary by the circular mean; z is measured
//! from it (the FS frame, centre at z = 0); a lipid is in the upper leaflet when its headgroup
//! atom (P) has z > 0. The profiles of a supported bilayer may instead be measured from the
//! silica's centre of mass (the SP frame, [`profile_frame`]). The thesis states none of these (chapter3.md items 16–20); each
//! observable's documentation states the choices it makes where the thesis is silent (the
//! newer ones also in their results' `conventions`). Shared machinery: [`bins`] (z slabs),
//! [`stats`], [`msd_window`] (window-averaged MSD over every origin up to a maximum lag, in
//! memory that does not grow with the run) and [`tracking`] (equally spaced
//! frames, unwrapping, centre-of-mass drift).
//!
//! Units: lengths nm, times ps, masses amu, charges e, as the MD engine and its trajectories
//! use them; results carry their unit in their names (`_nm`, `_ps`, `_nm2`, `_g_cm3`, and
//! diffusion coefficients as the thesis tabulates them: lipids in 10⁻⁷ cm²/s, `_1e7_cm2_s`,
//! water in 10⁻⁵ cm²/s, `_1e5_cm2_s`).
//!
//! The topology is the MD engine's [`md::pdb::PdbStructure`]; index groups are resolved once
//! with its selection grammar ([`groups`]). Frames come from anywhere ([`frame::FrameInput`]),
//! each with its own box; [`analysis::analyze_mcap`] streams this engine's MCAP trajectories.

pub mod analysis;
pub mod bins;
pub mod conventions;
pub mod density;
pub mod dipole;
pub mod error;
mod flat_points;
pub mod fluctuations;
pub mod frame;
pub mod groups;
pub mod hydration;
pub mod msd;
#[cfg(test)]
mod msd_fft;
pub mod msd_window;
pub mod order;
pub mod pn_angle;
pub mod profile_frame;
pub mod rdf;
pub mod stats;
pub mod substrate;
pub mod system;
pub mod thickness;
pub mod topology;
pub mod tracking;
pub mod water_diffusion;
pub mod water_layers;

pub use analysis::{Conclude, Observable, Pass, analyze, analyze_mcap};
pub use error::AnalysisError;
pub use frame::{BilayerFrame, FrameInput};
pub use system::{BilayerSystem, Leaflet};
