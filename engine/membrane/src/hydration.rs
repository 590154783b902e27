//! The water on a silica slab without a bilayer (thesis 3.3.2, Fig. 3.4): the mass density of
//! water and of silica along z, measured from the slab's centre, averaged over frames; the
//! slab's two 50 % surfaces ([`md::mass_profile`], as the substrate observable and the scene
//! assembly place them); the bulk water density away from the slab, the adsorption peak next to
//! each face and the water inside the slab (its pore). The thesis's values: bulk 1.03 g/cm³,
//! an adsorption peak at the surface and water in the slab from its pore.
//!
//! Conventions (the thesis is silent): per frame the slab's centre is the circular mean of its
//! atoms' z (unweighted; a slab across the periodic boundary is found whole) and every atom's z
//! is measured from it, wrapped into [−L_z/2, L_z/2); the surfaces are found on slabs of at
//! least [`SURFACE_BIN_NM`]; "bulk" is the mean water density over the
//! slabs whose centres lie more than [`BULK_DISTANCE_NM`] outside both silica surfaces (through
//! the periodic boundary: the water between the slab and its image); the adsorption peak is the
//! largest water density within that distance outside each face.

use md::mass_profile::half_density_surface;
use serde::{Deserialize, Serialize};

use crate::conventions::wrap_centred;
use crate::error::AnalysisError;

/// Water this far or farther from both silica surfaces counts as bulk, nm.
pub const BULK_DISTANCE_NM: f64 = 1.0;

/// g/cm³ per amu/nm³ (1.66054 × 10⁻²⁴ g per 10⁻²¹ cm³).
const G_CM3_PER_AMU_NM3: f64 = 1.660_539_066_60e-3;

/// The silica's surfaces are found on slabs at least this wide, nm (those of the substrate
/// observable and the assembly): finer slabs resolve a crystal's atomic layers, whose empty
/// gaps would read as surfaces.
pub const SURFACE_BIN_NM: f64 = 0.1;

/// Accumulates the profiles frame by frame.
#[derive(Clone, Debug)]
pub struct HydrationProfile {
    bin_nm: f64,
    silica: Vec<usize>,
    water: Vec<usize>,
    masses_amu: Vec<f64>,
    box_nm: Option<[f64; 3]>,
    /// Summed over frames, per slab from −L_z/2: silica and water mass, amu.
    silica_amu: Vec<f64>,
    water_amu: Vec<f64>,
    frames: usize,
}

/// The averaged profiles and what they give.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hydration {
    pub frames: usize,
    /// Slab centres, nm from the silica's centre.
    pub z_nm: Vec<f64>,
    pub water_g_cm3: Vec<f64>,
    pub silica_g_cm3: Vec<f64>,
    /// The 50 % surfaces of the time-averaged silica profile (lower, upper), nm.
    pub silica_surfaces_nm: Option<[f64; 2]>,
    pub bulk_water_g_cm3: Option<f64>,
    /// The largest water density within [`BULK_DISTANCE_NM`] outside each face (lower, upper):
    /// (z nm, g/cm³).
    pub adsorption_peaks: Option<[(f64, f64); 2]>,
    /// Mean water mass between the two surfaces, in waters (18.015 amu each).
    pub waters_in_slab: Option<f64>,
    pub conventions: Vec<String>,
}

const CONVENTIONS: &[&str] = &[
    "z from the silica's centre: the circular mean of its atoms' z per frame, unweighted",
    "silica surfaces: the 50 % points of the time-averaged silica mass profile (md::mass_profile)",
    "bulk water: the mean over slabs more than 1 nm outside both silica surfaces",
    "adsorption peak: the largest water density within 1 nm outside each face",
];

impl HydrationProfile {
    /// Profiles of the `silica` and `water` atoms (indices into `masses_amu`) in slabs of
    /// `bin_nm`.
    pub fn new(
        silica: Vec<usize>,
        water: Vec<usize>,
        masses_amu: Vec<f64>,
        bin_nm: f64,
    ) -> Result<Self, AnalysisError> {
        if silica.is_empty() {
            return Err(AnalysisError::Topology(
                "the structure has no silica atoms".into(),
            ));
        }
        if !(bin_nm.is_finite() && bin_nm > 0.0) {
            return Err(AnalysisError::Topology(format!(
                "bin width {bin_nm} nm must be positive"
            )));
        }
        Ok(Self {
            bin_nm,
            silica,
            water,
            masses_amu,
            box_nm: None,
            silica_amu: Vec::new(),
            water_amu: Vec::new(),
            frames: 0,
        })
    }

    /// Adds one frame (positions of every atom, nm; a fixed box).
    pub fn add_frame(&mut self, positions_nm: &[[f64; 3]], box_nm: [f64; 3]) {
        let lz = box_nm[2];
        if self.box_nm.is_none() {
            let bins = (lz / self.bin_nm).ceil() as usize;
            self.silica_amu = vec![0.0; bins];
            self.water_amu = vec![0.0; bins];
            self.box_nm = Some(box_nm);
        }
        let (mut c, mut s) = (0.0, 0.0);
        for &i in &self.silica {
            let angle = std::f64::consts::TAU * positions_nm[i][2] / lz;
            c += angle.cos();
            s += angle.sin();
        }
        let centre = lz * s.atan2(c) / std::f64::consts::TAU;
        let bins = self.silica_amu.len();
        let bin = |z: f64| {
            let from_bottom = wrap_centred(z - centre, lz) + 0.5 * lz;
            ((from_bottom / self.bin_nm) as usize).min(bins - 1)
        };
        for &i in &self.silica {
            self.silica_amu[bin(positions_nm[i][2])] += self.masses_amu[i];
        }
        for &i in &self.water {
            self.water_amu[bin(positions_nm[i][2])] += self.masses_amu[i];
        }
        self.frames += 1;
    }

    pub fn finish(self) -> Result<Hydration, AnalysisError> {
        let box_nm = self
            .box_nm
            .ok_or_else(|| AnalysisError::Topology("no frames".into()))?;
        let lz = box_nm[2];
        let w = self.bin_nm;
        let frames = self.frames as f64;
        let slab_volume = box_nm[0] * box_nm[1] * w;
        let density = |amu: &[f64]| -> Vec<f64> {
            (amu.iter())
                .map(|m| m / frames / slab_volume * G_CM3_PER_AMU_NM3)
                .collect()
        };
        let z_nm: Vec<f64> = (0..self.silica_amu.len())
            .map(|k| -0.5 * lz + (k as f64 + 0.5) * w)
            .collect();
        let (water, silica) = (density(&self.water_amu), density(&self.silica_amu));
        // The silica profile in slabs of `merge` bins for its surfaces.
        let merge = ((SURFACE_BIN_NM / w - 1e-9).ceil() as usize).max(1);
        let coarse: Vec<f64> = (self.silica_amu.chunks(merge))
            .map(|c| c.iter().sum())
            .collect();
        let coarse_w = merge as f64 * w;
        let first = -0.5 * lz + 0.5 * coarse_w;
        let surfaces = half_density_surface(first, coarse_w, &coarse, -1.0)
            .zip(half_density_surface(first, coarse_w, &coarse, 1.0))
            .map(|(lower, upper)| [lower, upper]);
        let (bulk, peaks, in_slab) = match surfaces {
            Some([lower, upper]) => {
                let outside = |z: f64| (lower - z).max(z - upper);
                let mean = |values: Vec<f64>| {
                    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
                };
                let bulk = mean(
                    (z_nm.iter().zip(&water))
                        .filter(|(z, _)| outside(**z) > BULK_DISTANCE_NM)
                        .map(|(_, rho)| *rho)
                        .collect(),
                );
                let peak = |face: f64, side: f64| {
                    (z_nm.iter().zip(&water))
                        .filter(|(z, _)| {
                            let d = side * (**z - face);
                            d > 0.0 && d <= BULK_DISTANCE_NM
                        })
                        .map(|(z, rho)| (*z, *rho))
                        .max_by(|a, b| a.1.total_cmp(&b.1))
                };
                let peaks = peak(lower, -1.0).zip(peak(upper, 1.0)).map(|(l, u)| [l, u]);
                let in_slab: f64 = (z_nm.iter().zip(&self.water_amu))
                    .filter(|(z, _)| **z > lower && **z < upper)
                    .map(|(_, m)| m / frames / 18.015)
                    .sum();
                (bulk, peaks, Some(in_slab))
            }
            None => (None, None, None),
        };
        Ok(Hydration {
            frames: self.frames,
            z_nm,
            water_g_cm3: water,
            silica_g_cm3: silica,
            silica_surfaces_nm: surfaces,
            bulk_water_g_cm3: bulk,
            adsorption_peaks: peaks,
            waters_in_slab: in_slab,
            conventions: CONVENTIONS.iter().map(|c| c.to_string()).collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A uniform slab of "silica" across the periodic boundary and uniform "water" elsewhere.
    #[test]
    fn a_slab_across_the_boundary_is_centred_and_its_water_is_bulk() {
        let box_nm = [2.0, 2.0, 6.0];
        let mut positions = Vec::new();
        let mut masses = Vec::new();
        let (mut silica, mut water) = (Vec::new(), Vec::new());
        // Silica in z ∈ [5, 6) ∪ [0, 1): centred at z = 0 through the boundary.
        for k in 0..200 {
            let z = (5.0 + 2.0 * (k as f64 + 0.5) / 200.0).rem_euclid(6.0);
            silica.push(positions.len());
            positions.push([0.1, 0.1, z]);
            masses.push(30.0);
        }
        for k in 0..400 {
            let z = 1.0 + 4.0 * (k as f64 + 0.5) / 400.0;
            water.push(positions.len());
            positions.push([0.1, 0.1, z]);
            masses.push(18.0);
        }
        let mut profile = HydrationProfile::new(silica, water, masses, 0.1).unwrap();
        profile.add_frame(&positions, box_nm);
        let h = profile.finish().unwrap();
        let [lower, upper] = h.silica_surfaces_nm.unwrap();
        assert!(
            (lower + 1.0).abs() < 0.06 && (upper - 1.0).abs() < 0.06,
            "{lower} {upper}"
        );
        // 400 × 18 amu over 2 × 2 × 4 nm³: 450 amu/nm³ = 0.7472 g/cm³.
        let expected = 450.0 * 1.660_539_066_60e-24 / 1e-21;
        let bulk = h.bulk_water_g_cm3.unwrap();
        assert!(
            (bulk - expected).abs() < 1e-9 * expected,
            "{bulk} vs {expected}"
        );
        assert!(h.waters_in_slab.unwrap() < 1e-12);
    }
}
