//! The substrate of a supported bilayer (thesis section 3.3.3): the silica–bilayer separation
//! z′ (Eq. 3.2, Table 3.3), the waters between the silica and the bilayer over time (Fig. 3.7)
//! in both readings of its counting region, and the hydrophilic layer thickness HLT (Table
//! 3.3, Fig. 3.11).
//!
//! - **z′ = ⟨z_P⟩_facing − z_silica,50%** (Eq. 3.2): ⟨z_P⟩ is the mean z of the P atoms of the
//!   leaflet facing the silica (the lower leaflet when the silica is below the bilayer centre),
//!   z_silica,50% the z of the silica surface facing it, where the silica's mass density has
//!   fallen to half its bulk value. Per frame, and from the time-averaged profile.
//! - **The waters between** per frame, counted by oxygen z in the two readings of chapter3.md
//!   (inconsistency 1): from the silica surface to the facing leaflet's ⟨z_P⟩ (the thesis's
//!   text; 1840 waters at bulk density fill exactly z′ = 13.9 Å over 62 × 62 Å, which favours
//!   it) and from the silica surface to the bilayer centre (the Fig. 3.7 caption).
//! - **HLT**: from z_silica,50% to the z where the lipid-tail mass density, on the silica's
//!   side of the centre, has fallen to half its maximum, both from the time-averaged profiles.
//!
//! Conventions of this module where the thesis is silent (also in the result's
//! `conventions`): the silica's "bulk value" is its mean mass density over the slabs that lie
//! wholly between the 25 % and 75 % points of its cumulative mass along z (the middle half of
//! the slab, away from both surfaces and from where the pore ends); the 50 % point is
//! interpolated linearly between the centres of the last slab at or above half the bulk
//! value and the first below it, walking out of the middle half towards the bilayer. The
//! silica is placed whole about its circular-mean z, so a slab across the periodic boundary
//! is measured whole; the facing side is the one towards the bilayer centre. The thesis's
//! values: z′ = 13.9 Å (SP14) and 9.3 Å (SP9), HLT = 19.0 and 14.3 Å (Table 3.3).

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::bins::ZBins;
use crate::conventions::wrap_centred;
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::stats::{BlockAverage, BlockEstimate};
use crate::system::{BilayerSystem, Leaflet};
use md::mass_profile::{MIN_BULK_SLABS, falls_below, half_density_surface};

/// One frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SubstrateSample {
    pub time_ps: f64,
    /// z_silica,50% of the surface facing the bilayer, nm from the bilayer centre.
    pub silica_surface_z_nm: f64,
    /// ⟨z_P⟩ of the facing leaflet, nm from the bilayer centre.
    pub facing_phosphorus_z_nm: f64,
    pub z_prime_nm: f64,
    /// Waters whose oxygen lies between the silica surface and the facing leaflet's ⟨z_P⟩.
    pub waters_to_leaflet: usize,
    /// Waters whose oxygen lies between the silica surface and the bilayer centre.
    pub waters_to_centre: usize,
}

/// The silica–bilayer separation, the waters between and the hydrophilic layer thickness.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SilicaSeparation {
    bin_width_nm: f64,
    silica: Vec<usize>,
    water_oxygens: Vec<usize>,
    tails: Vec<usize>,
    silica_masses_amu: Vec<f64>,
    tail_masses_amu: Vec<f64>,
    /// Per lipid of the system: its headgroup atom (P).
    headgroup_atoms: Vec<usize>,
    /// +1 when the silica is below the bilayer centre, −1 above; fixed by the first frame.
    facing: Option<f64>,
    samples: Vec<SubstrateSample>,
    z_prime: BlockAverage,
    waters_to_leaflet: BlockAverage,
    waters_to_centre: BlockAverage,
    /// The silica surface in the profiles' frame ([`BilayerFrame::profile_z_nm`]), per frame
    /// (absent from the checkpoints of earlier versions).
    #[serde(default)]
    surface_in_profiles: BlockAverage,
    /// Summed over frames, by z from the bilayer centre: silica mass (the silica placed whole)
    /// and lipid-tail mass.
    silica_mass_amu: ZBins<f64>,
    tail_mass_amu: ZBins<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Substrate {
    /// The leaflet that faces the silica.
    pub facing_leaflet: Leaflet,
    pub samples: Vec<SubstrateSample>,
    pub z_prime_nm: BlockEstimate,
    pub waters_to_leaflet: BlockEstimate,
    pub waters_to_centre: BlockEstimate,
    /// The silica surface facing the bilayer in the profiles' frame, frame by frame: where
    /// the density and orientation profiles draw it (in the SP frame, the slab's half
    /// thickness above its centre of mass; the thesis's 12.3 Å).
    pub surface_in_profiles_nm: BlockEstimate,
    /// From the time-averaged profiles: the silica surface, the tails' 50 % edge on the
    /// silica's side, and HLT = their distance (None where a profile has no such point).
    pub mean_silica_surface_z_nm: Option<f64>,
    pub tail_edge_z_nm: Option<f64>,
    pub hydrophilic_layer_thickness_nm: Option<f64>,
    /// z′ from the time-averaged silica surface and the mean facing ⟨z_P⟩.
    pub mean_profile_z_prime_nm: Option<f64>,
    /// The time-averaged mass profiles behind them: z (nm, bin centres), silica and tail
    /// mass per frame (amu per slab).
    pub profile_z_nm: Vec<f64>,
    pub silica_amu_per_frame: Vec<f64>,
    pub tails_amu_per_frame: Vec<f64>,
    pub conventions: Vec<String>,
}

const CONVENTIONS: &[&str] = &[
    "z' = <z_P> of the leaflet facing the silica minus z_silica,50% (Eq. 3.2), per frame and from the time-averaged profile",
    "z_silica,50%: where the silica mass density, walking from the middle half of the slab towards the bilayer, falls below half its bulk value (the mean over the slabs wholly between the 25 % and 75 % points of its cumulative mass), interpolated linearly between slab centres",
    "waters between: oxygens between the silica surface and the facing leaflet's <z_P> (the thesis's text) and between the silica surface and the bilayer centre (the Fig. 3.7 caption), over the whole box area",
    "HLT: from z_silica,50% to where the lipid-tail mass density on the silica's side falls below half its maximum on that side, both time-averaged",
];

impl SilicaSeparation {
    /// The separation of the `silica` atoms from the bilayer, counting `water_oxygens`, with
    /// the HLT from the `tails` atoms; profiles in slabs of `bin_width_nm`.
    pub fn new(
        silica: Vec<usize>,
        water_oxygens: Vec<usize>,
        tails: Vec<usize>,
        bin_width_nm: f64,
    ) -> Result<Self, AnalysisError> {
        Ok(Self {
            bin_width_nm,
            silica,
            water_oxygens,
            tails,
            silica_masses_amu: Vec::new(),
            tail_masses_amu: Vec::new(),
            headgroup_atoms: Vec::new(),
            facing: None,
            samples: Vec::new(),
            z_prime: BlockAverage::default(),
            waters_to_leaflet: BlockAverage::default(),
            waters_to_centre: BlockAverage::default(),
            surface_in_profiles: BlockAverage::default(),
            silica_mass_amu: ZBins::new(bin_width_nm, 0.0)?,
            tail_mass_amu: ZBins::new(bin_width_nm, 0.0)?,
        })
    }
}

/// Where a profile falls below half its maximum over the slabs on the side `side` of z = 0
/// (−1: z < 0), walking from that maximum away from the centre.
fn half_maximum_edge(
    first_centre_nm: f64,
    width_nm: f64,
    masses: &[f64],
    side: f64,
) -> Option<f64> {
    let centre = |k: usize| first_centre_nm + k as f64 * width_nm;
    let (peak, &maximum) = masses
        .iter()
        .enumerate()
        .filter(|&(k, _)| centre(k) * side > 0.0)
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if maximum <= 0.0 {
        return None;
    }
    let step: isize = if side > 0.0 { 1 } else { -1 };
    Some(falls_below(
        first_centre_nm,
        width_nm,
        masses,
        peak as isize,
        step,
        0.5 * maximum,
    ))
}

/// `(first bin centre, masses)` of a ZBins of masses.
fn profile(bins: &ZBins<f64>) -> (f64, Vec<f64>) {
    let first = bins.iter().next().map_or(0.0, |(z, _)| z);
    (first, bins.map(|m| *m))
}

impl Observable for SilicaSeparation {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        system.check_group("silica", &self.silica)?;
        system.check_group("water oxygens", &self.water_oxygens)?;
        system.check_group("tails", &self.tails)?;
        if self.silica.is_empty() {
            return Err(AnalysisError::Topology("the silica group is empty".into()));
        }
        let masses = system.masses_amu();
        let fresh = Self::new(
            std::mem::take(&mut self.silica),
            std::mem::take(&mut self.water_oxygens),
            std::mem::take(&mut self.tails),
            self.bin_width_nm,
        )?;
        *self = fresh;
        self.silica_masses_amu = self.silica.iter().map(|&a| masses[a]).collect();
        self.tail_masses_amu = self.tails.iter().map(|&a| masses[a]).collect();
        self.headgroup_atoms = system.lipids().iter().map(|l| l.headgroup_atom).collect();
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let lz = frame.box_nm[2];
        let frame_error = |reason: String| AnalysisError::Frame {
            index: frame.index,
            reason,
        };
        // The silica whole about its mass-weighted circular mean z.
        let (mut cos, mut sin) = (0.0, 0.0);
        for (&a, &m) in self.silica.iter().zip(&self.silica_masses_amu) {
            let phase = std::f64::consts::TAU * frame.z_nm(a) / lz;
            cos += m * phase.cos();
            sin += m * phase.sin();
        }
        let silica_centre = wrap_centred(sin.atan2(cos) / std::f64::consts::TAU * lz, lz);
        let towards_bilayer = wrap_centred(-silica_centre, lz);
        if towards_bilayer.abs() < self.bin_width_nm {
            return Err(frame_error(
                "the silica's centre is at the bilayer centre: no side faces the bilayer".into(),
            ));
        }
        let direction = towards_bilayer.signum();
        let facing = *self.facing.get_or_insert(direction);
        if facing != direction {
            return Err(frame_error(
                "the silica crossed the bilayer centre to the other side".into(),
            ));
        }
        let w = self.bin_width_nm;
        let mut frame_profile = ZBins::new(w, 0.0)?;
        for (&a, &m) in self.silica.iter().zip(&self.silica_masses_amu) {
            let z = silica_centre + wrap_centred(frame.z_nm(a) - silica_centre, lz);
            *frame_profile.at_z_mut(z) += m;
            *self.silica_mass_amu.at_z_mut(z) += m;
        }
        for (&a, &m) in self.tails.iter().zip(&self.tail_masses_amu) {
            *self.tail_mass_amu.at_z_mut(frame.z_nm(a)) += m;
        }
        let (first, masses) = profile(&frame_profile);
        let surface = half_density_surface(first, w, &masses, direction).ok_or_else(|| {
            frame_error(format!(
                "the silica's middle half spans fewer than {MIN_BULK_SLABS} slabs of {w} nm: no bulk density"
            ))
        })?;
        let facing_leaflet = if direction > 0.0 {
            Leaflet::Lower
        } else {
            Leaflet::Upper
        };
        let (mut sum, mut count) = (0.0, 0usize);
        for (leaflet, &p) in frame.leaflets.iter().zip(&self.headgroup_atoms) {
            if *leaflet == facing_leaflet {
                sum += frame.z_nm(p);
                count += 1;
            }
        }
        if count == 0 {
            return Err(frame_error("the leaflet facing the silica is empty".into()));
        }
        let phosphorus = sum / count as f64;
        let between = |z: f64, a: f64, b: f64| z > a.min(b) && z < a.max(b);
        let (mut to_leaflet, mut to_centre) = (0, 0);
        for &o in &self.water_oxygens {
            let z = frame.z_nm(o);
            to_leaflet += usize::from(between(z, surface, phosphorus));
            to_centre += usize::from(between(z, surface, 0.0));
        }
        let sample = SubstrateSample {
            time_ps: frame.time_ps,
            silica_surface_z_nm: surface,
            facing_phosphorus_z_nm: phosphorus,
            z_prime_nm: direction * (phosphorus - surface),
            waters_to_leaflet: to_leaflet,
            waters_to_centre: to_centre,
        };
        self.z_prime.add(sample.z_prime_nm);
        self.waters_to_leaflet.add(to_leaflet as f64);
        self.waters_to_centre.add(to_centre as f64);
        self.surface_in_profiles
            .add(surface + frame.profile_offset_nm);
        self.samples.push(sample);
        Ok(())
    }
}

impl Conclude for SilicaSeparation {
    type Output = Substrate;

    fn conclude(&self) -> Result<Substrate, AnalysisError> {
        let (Some(direction), false) = (self.facing, self.samples.is_empty()) else {
            return Err(AnalysisError::NotEnoughFrames { needed: 1, got: 0 });
        };
        let frames = self.samples.len() as f64;
        let w = self.bin_width_nm;
        let (silica_first, silica) = profile(&self.silica_mass_amu);
        let (tail_first, tails) = profile(&self.tail_mass_amu);
        let surface = half_density_surface(silica_first, w, &silica, direction);
        let edge = half_maximum_edge(tail_first, w, &tails, -direction);
        let mean_phosphorus = self
            .samples
            .iter()
            .map(|s| s.facing_phosphorus_z_nm)
            .sum::<f64>()
            / frames;
        // One z grid for both profiles.
        let first = silica_first.min(tail_first);
        let last =
            (silica_first + w * silica.len() as f64).max(tail_first + w * tails.len() as f64);
        let n = ((last - first) / w).round() as usize;
        let on_grid = |from: f64, values: &[f64]| -> Vec<f64> {
            let offset = ((from - first) / w).round() as usize;
            (0..n)
                .map(|k| {
                    k.checked_sub(offset)
                        .and_then(|i| values.get(i))
                        .map_or(0.0, |m| m / frames)
                })
                .collect()
        };
        Ok(Substrate {
            facing_leaflet: if direction > 0.0 {
                Leaflet::Lower
            } else {
                Leaflet::Upper
            },
            samples: self.samples.clone(),
            z_prime_nm: self.z_prime.estimate(),
            waters_to_leaflet: self.waters_to_leaflet.estimate(),
            waters_to_centre: self.waters_to_centre.estimate(),
            surface_in_profiles_nm: self.surface_in_profiles.estimate(),
            mean_silica_surface_z_nm: surface,
            tail_edge_z_nm: edge,
            hydrophilic_layer_thickness_nm: surface.zip(edge).map(|(s, e)| direction * (e - s)),
            mean_profile_z_prime_nm: surface.map(|s| direction * (mean_phosphorus - s)),
            profile_z_nm: (0..n).map(|k| first + k as f64 * w).collect(),
            silica_amu_per_frame: on_grid(silica_first, &silica),
            tails_amu_per_frame: on_grid(tail_first, &tails),
            conventions: CONVENTIONS.iter().map(|c| c.to_string()).collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_half_maximum_edge_is_interpolated_on_the_asked_side() {
        // A tent peaked at z = −1 (value 4) on the negative side, and a higher peak at +1.
        let first = -2.95;
        let masses: Vec<f64> = (0..60)
            .map(|k| {
                let z = first + 0.1 * k as f64;
                if z < 0.0 {
                    (4.0 - 4.0 * (z + 1.0).abs()).max(0.0)
                } else {
                    (8.0 - 8.0 * (z - 1.0).abs()).max(0.0)
                }
            })
            .collect();
        // Walking down from the negative peak, half of 3.8 (the top bin holds z = −1.05)…
        let edge = half_maximum_edge(first, 0.1, &masses, -1.0).unwrap();
        assert!((edge - (-1.525)).abs() < 0.03, "{edge}");
        let upper = half_maximum_edge(first, 0.1, &masses, 1.0).unwrap();
        assert!(upper > 1.4 && upper < 1.6, "{upper}");
    }
}
