//! Density profiles along the bilayer normal (thesis Figs 3.3, 3.4, 3.11, 3.14).
//!
//! For each group, slab k of width w (in the profiles' frame, [`BilayerFrame::profile_z_nm`]:
//! from the bilayer centre, or in the SP frame from the silica's centre of mass;
//! [`crate::bins`]) collects over the frames f
//!
//! ρ_k = Σ_f Σ_{i ∈ group, z_i ∈ k} w_i / Σ_f V_kf,  V_kf = L_x L_y · |slab k ∩ W_f|
//!
//! where W_f is the window of height L_z the box spans in frame f
//! ([`BilayerFrame::profile_window_nm`]), with w_i = 1 (number density, nm⁻³), m_i (mass density, reported in g/cm³ as the thesis
//! plots it) or Z_i − q_i (electron density, e/nm³, GROMACS `gmx density -dens electron`;
//! only when the system has partial charges). For a constant box this is the frame average of
//! the per-frame densities; with a box that changes (NPT) each frame weighs by its slab volume,
//! and the slabs a shorter box does not reach take only the frames that reach them. A slab no
//! frame reached has density 0, not NaN. z is each atom's own, wrapped into the window: the
//! profile is periodic. Bin width: a parameter (the thesis does not state its own).

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::bins::ZBins;
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::system::BilayerSystem;

/// g/cm³ per amu/nm³ (1.66053906660e-24 g per amu, 1e-21 cm³ per nm³).
pub const G_CM3_PER_AMU_NM3: f64 = 1.660_539_066_60e-3;

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct SlabSums {
    atoms: u64,
    mass_amu: f64,
    electrons: f64,
}

/// Number, mass and electron density profiles of named index groups.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DensityProfile {
    groups: Vec<(String, Vec<usize>)>,
    bin_width_nm: f64,
    masses_amu: Vec<f64>,
    electrons: Option<Vec<f64>>,
    volume_nm3: ZBins<f64>,
    sums: Vec<ZBins<SlabSums>>,
    frames: usize,
}

/// The profiles of one group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroupDensity {
    pub group: String,
    pub atoms: usize,
    pub number_density_nm3: Vec<f64>,
    pub mass_density_g_cm3: Vec<f64>,
    /// Σ (Z − q) per volume; present when the system has partial charges.
    pub electron_density_e_nm3: Option<Vec<f64>>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DensityProfiles {
    pub bin_width_nm: f64,
    /// Slab centres in the profiles' frame ([`BilayerFrame::profile_z_nm`]).
    pub z_nm: Vec<f64>,
    /// The mean volume of each slab inside the box, Σ_f V_kf / frames: Σ_k ρ_k V_k is the
    /// mean number (mass, electrons) of the group in the box, also for the partial slabs at
    /// the box edges and for boxes that change.
    pub mean_slab_volume_nm3: Vec<f64>,
    pub groups: Vec<GroupDensity>,
    pub frames: usize,
}

impl DensityProfile {
    /// Profiles of `groups` (name, atom indices) in slabs of `bin_width_nm`.
    pub fn new(
        groups: Vec<(String, Vec<usize>)>,
        bin_width_nm: f64,
    ) -> Result<Self, AnalysisError> {
        Ok(Self {
            volume_nm3: ZBins::new(bin_width_nm, 0.0)?,
            sums: Vec::new(),
            groups,
            bin_width_nm,
            masses_amu: Vec::new(),
            electrons: None,
            frames: 0,
        })
    }
}

impl Observable for DensityProfile {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        for (name, atoms) in &self.groups {
            system.check_group(&format!("density group {name:?}"), atoms)?;
        }
        self.masses_amu = system.masses_amu().to_vec();
        self.electrons = system.charges_e().map(|q| {
            system
                .atomic_numbers()
                .iter()
                .zip(q)
                .map(|(&z, &q)| z as f64 - q)
                .collect()
        });
        self.volume_nm3 = ZBins::new(self.bin_width_nm, 0.0)?;
        self.sums = vec![ZBins::new(self.bin_width_nm, SlabSums::default())?; self.groups.len()];
        self.frames = 0;
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let window = frame.profile_window_nm();
        let area = frame.area_nm2();
        self.volume_nm3.cover(window);
        for k in self.volume_nm3.indices_in(window) {
            let overlap = self.volume_nm3.overlap_nm(k, window);
            *self.volume_nm3.at_mut(k) += area * overlap;
        }
        for ((_, atoms), sums) in self.groups.iter().zip(&mut self.sums) {
            sums.cover(window);
            for &a in atoms {
                let slab = sums.at_z_mut(frame.profile_z_nm(a));
                slab.atoms += 1;
                slab.mass_amu += self.masses_amu[a];
                if let Some(e) = &self.electrons {
                    slab.electrons += e[a];
                }
            }
        }
        self.frames += 1;
        Ok(())
    }
}

impl Conclude for DensityProfile {
    type Output = DensityProfiles;

    fn conclude(&self) -> Result<DensityProfiles, AnalysisError> {
        let volumes = self.volume_nm3.map(|&v| v);
        let per_volume = |values: Vec<f64>| -> Vec<f64> {
            values
                .iter()
                .zip(&volumes)
                .map(|(&x, &v)| if v > 0.0 { x / v } else { 0.0 })
                .collect()
        };
        let groups = self
            .groups
            .iter()
            .zip(&self.sums)
            .map(|((name, atoms), sums)| GroupDensity {
                group: name.clone(),
                atoms: atoms.len(),
                number_density_nm3: per_volume(sums.map(|s| s.atoms as f64)),
                mass_density_g_cm3: per_volume(sums.map(|s| s.mass_amu * G_CM3_PER_AMU_NM3)),
                electron_density_e_nm3: self
                    .electrons
                    .as_ref()
                    .map(|_| per_volume(sums.map(|s| s.electrons))),
            })
            .collect();
        Ok(DensityProfiles {
            bin_width_nm: self.bin_width_nm,
            z_nm: self.volume_nm3.centres_nm(),
            mean_slab_volume_nm3: volumes
                .iter()
                .map(|v| {
                    if self.frames > 0 {
                        v / self.frames as f64
                    } else {
                        0.0
                    }
                })
                .collect(),
            groups,
            frames: self.frames,
        })
    }
}
