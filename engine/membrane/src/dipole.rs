//! Water dipole orientation profile (thesis Eq. 3.6, Fig. 3.16).
//!
//! cos θ = p_z / |p| (Eq. 3.6) for each water, with p the dipole direction, from the oxygen to
//! the midpoint of the two hydrogens. For any three-site water whose hydrogens carry equal
//! charges (TIP3P, SPC) this is exactly the direction of the charge dipole Σ q r, whatever the
//! charges; the thesis does not say which it used (chapter3.md O10). Waters are binned by the z
//! of their oxygen in the profiles' frame ([`BilayerFrame::profile_z_nm`]: from the bilayer
//! centre, or in the SP frame from the silica's centre of mass), and each slab gives ⟨cos θ⟩ over its waters and
//! frames (0 where no water was found). z is not flipped for the lower leaflet: the profile is
//! odd about the centre when both leaflets orient water alike.
//!
//! The density-weighted profile is ⟨cos θ⟩(z) · ρ_w(z), with ρ_w the water mass density by
//! oxygen position (molecular mass in the oxygen's slab, per slab volume, g/cm³); the thesis
//! weights "with the corresponding water mass density" to show where the oriented water is
//! (Fig. 3.16a), without stating a normalisation, so ρ is kept in g/cm³.

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::bins::ZBins;
use crate::density::G_CM3_PER_AMU_NM3;
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::system::BilayerSystem;

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct SlabSums {
    cos_theta: f64,
    waters: u64,
    mass_amu: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WaterDipoleProfile {
    group: String,
    atoms: Vec<usize>,
    bin_width_nm: f64,
    /// Per water: oxygen, hydrogen, hydrogen, and its mass.
    waters: Vec<([usize; 3], f64)>,
    sums: ZBins<SlabSums>,
    volume_nm3: ZBins<f64>,
    frames: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DipoleProfile {
    pub bin_width_nm: f64,
    /// Slab centres in the profiles' frame ([`BilayerFrame::profile_z_nm`]).
    pub z_nm: Vec<f64>,
    pub mean_cos_theta: Vec<f64>,
    pub water_mass_density_g_cm3: Vec<f64>,
    /// ⟨cos θ⟩ · ρ_w, g/cm³.
    pub weighted_cos_theta_g_cm3: Vec<f64>,
    pub waters: usize,
    pub frames: usize,
}

impl WaterDipoleProfile {
    /// The profile of the water molecules whose atoms are `atoms` (the `water` group), in slabs
    /// of `bin_width_nm`. Every residue with an atom in the group must have, within the group,
    /// exactly one oxygen and two hydrogens (by element).
    pub fn new(group: &str, atoms: Vec<usize>, bin_width_nm: f64) -> Result<Self, AnalysisError> {
        Ok(Self {
            group: group.to_string(),
            atoms,
            bin_width_nm,
            waters: Vec::new(),
            sums: ZBins::new(bin_width_nm, SlabSums::default())?,
            volume_nm3: ZBins::new(bin_width_nm, 0.0)?,
            frames: 0,
        })
    }
}

impl Observable for WaterDipoleProfile {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        system.check_group(&format!("water group {:?}", self.group), &self.atoms)?;
        let structure = system.structure();
        let mut in_group = vec![false; system.n_atoms()];
        for &a in &self.atoms {
            in_group[a] = true;
        }
        let masses = system.masses_amu();
        let mut waters = Vec::new();
        for residue in &structure.residues {
            let atoms: Vec<usize> = residue.atoms.clone().filter(|&a| in_group[a]).collect();
            if atoms.is_empty() {
                continue;
            }
            let of_element = |e: &str| -> Vec<usize> {
                atoms
                    .iter()
                    .copied()
                    .filter(|&a| structure.atoms[a].element.eq_ignore_ascii_case(e))
                    .collect()
            };
            let (oxygens, hydrogens) = (of_element("O"), of_element("H"));
            if oxygens.len() != 1 || hydrogens.len() != 2 {
                return Err(AnalysisError::Topology(format!(
                    "water group {:?}: residue {} {} has {} oxygens and {} hydrogens in the \
                     group; a water needs one and two",
                    self.group,
                    residue.name,
                    residue.number,
                    oxygens.len(),
                    hydrogens.len()
                )));
            }
            let molecule = [oxygens[0], hydrogens[0], hydrogens[1]];
            waters.push((molecule, molecule.iter().map(|&a| masses[a]).sum()));
        }
        self.waters = waters;
        self.sums = ZBins::new(self.bin_width_nm, SlabSums::default())?;
        self.volume_nm3 = ZBins::new(self.bin_width_nm, 0.0)?;
        self.frames = 0;
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let window = frame.profile_window_nm();
        let area = frame.area_nm2();
        self.volume_nm3.cover(window);
        self.sums.cover(window);
        for k in self.volume_nm3.indices_in(window) {
            let overlap = self.volume_nm3.overlap_nm(k, window);
            *self.volume_nm3.at_mut(k) += area * overlap;
        }
        let p = &frame.positions_nm;
        for &([o, h1, h2], mass) in &self.waters {
            let dipole: Vec<f64> = (0..3)
                .map(|d| 0.5 * (p[h1][d] + p[h2][d]) - p[o][d])
                .collect();
            let length =
                (dipole[0] * dipole[0] + dipole[1] * dipole[1] + dipole[2] * dipole[2]).sqrt();
            let slab = self.sums.at_z_mut(frame.profile_z_nm(o));
            slab.cos_theta += dipole[2] / length;
            slab.waters += 1;
            slab.mass_amu += mass;
        }
        self.frames += 1;
        Ok(())
    }
}

impl Conclude for WaterDipoleProfile {
    type Output = DipoleProfile;

    fn conclude(&self) -> Result<DipoleProfile, AnalysisError> {
        let mean_cos_theta = self.sums.map(|s| {
            if s.waters > 0 {
                s.cos_theta / s.waters as f64
            } else {
                0.0
            }
        });
        let water_mass_density_g_cm3: Vec<f64> = self
            .sums
            .map(|s| s.mass_amu)
            .iter()
            .zip(self.volume_nm3.map(|&v| v))
            .map(|(&m, v)| {
                if v > 0.0 {
                    m / v * G_CM3_PER_AMU_NM3
                } else {
                    0.0
                }
            })
            .collect();
        let weighted_cos_theta_g_cm3 = mean_cos_theta
            .iter()
            .zip(&water_mass_density_g_cm3)
            .map(|(c, rho)| c * rho)
            .collect();
        Ok(DipoleProfile {
            bin_width_nm: self.bin_width_nm,
            z_nm: self.sums.centres_nm(),
            mean_cos_theta,
            water_mass_density_g_cm3,
            weighted_cos_theta_g_cm3,
            waters: self.waters.len(),
            frames: self.frames,
        })
    }
}
