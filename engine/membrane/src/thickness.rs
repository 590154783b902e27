//! Bilayer thickness and area per lipid (thesis Eq. 3.3, Table 3.2, Fig. 3.9).
//!
//! Per frame, Δz = ⟨z_i⟩_upper − ⟨z_i⟩_lower (Eq. 3.3), where z_i is lipid i's reference z from
//! the bilayer centre — its P atom (Δz_P–P) or the centre of mass of a group of its atoms
//! (Δz_HG–HG with the `headgroup` group; the thesis does not name the headgroup's atoms) — and
//! the leaflet is the lipid's in that frame ([`crate::frame::BilayerFrame::leaflets`]). The
//! area per lipid is L_x L_y / (N_lipids / 2): the box area over the lipids of one leaflet of a
//! symmetric bilayer (62² / 64 = 60.06 Å² for the thesis's FS box).
//!
//! The result has the per-frame series (stored: 7 numbers a frame, the thesis's Fig. 3.9a–f),
//! the mean, the SD over frames (the thesis's ± in Table 3.2 is called a standard deviation in
//! the Fig. 3.9 caption, over a window it does not state) and the block-averaged standard error
//! of the mean ([`crate::stats::BlockAverage`]).
//!
//! With the phosphocholine `headgroup` group of [`crate::groups`], Δz_HG–HG comes out larger
//! than Δz_P–P (the FS structure: 3.64 against 3.52 nm), since the choline sits outside the
//! phosphate; the thesis's Δz_HG–HG is 2.5 Å *smaller* (33.2 against 35.7 Å), so its
//! "headgroup" must include atoms below P (glycerol, ester groups). Pass that group to
//! [`BilayerThickness::centre_of_mass`] to compare with Table 3.2.

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::conventions::wrap_centred;
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::stats::{BlockAverage, BlockEstimate};
use crate::system::{BilayerSystem, Leaflet};

#[derive(Clone, Debug, Serialize, Deserialize)]
enum Reference {
    HeadgroupAtom,
    CentreOfMass { group: String, atoms: Vec<usize> },
}

/// Δz per frame, with its statistics.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BilayerThickness {
    reference: Reference,
    /// Per lipid (index into the system's lipids): its reference atoms and their masses.
    reference_atoms: Vec<(usize, Vec<(usize, f64)>)>,
    lipids: usize,
    samples: Vec<ThicknessSample>,
    thickness: BlockAverage,
    upper: BlockAverage,
    lower: BlockAverage,
    area_per_lipid: BlockAverage,
}

/// One frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThicknessSample {
    pub time_ps: f64,
    pub thickness_nm: f64,
    /// ⟨z⟩ of the upper and lower leaflet in the profiles' frame (from the bilayer centre, or
    /// in the SP frame from the silica's centre of mass: Fig. 3.9 d–f, "with respect to the
    /// silica support").
    pub upper_z_nm: f64,
    pub lower_z_nm: f64,
    pub area_per_lipid_nm2: f64,
    pub upper_lipids: usize,
    pub lower_lipids: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Thickness {
    /// "P" or the group whose per-lipid centre of mass was used.
    pub reference: String,
    pub samples: Vec<ThicknessSample>,
    pub thickness_nm: BlockEstimate,
    pub upper_z_nm: BlockEstimate,
    pub lower_z_nm: BlockEstimate,
    pub area_per_lipid_nm2: BlockEstimate,
    pub lipids: usize,
}

impl BilayerThickness {
    fn with_reference(reference: Reference) -> Self {
        Self {
            reference,
            reference_atoms: Vec::new(),
            lipids: 0,
            samples: Vec::new(),
            thickness: BlockAverage::default(),
            upper: BlockAverage::default(),
            lower: BlockAverage::default(),
            area_per_lipid: BlockAverage::default(),
        }
    }

    /// Δz_P–P: each lipid's headgroup atom as given to [`BilayerSystem::new`] (P).
    pub fn phosphorus() -> Self {
        Self::with_reference(Reference::HeadgroupAtom)
    }

    /// Δz between the leaflets' mean per-lipid centres of mass of `atoms` (e.g. the
    /// `headgroup` group for Δz_HG–HG). Atoms outside lipids are refused.
    pub fn centre_of_mass(group: &str, atoms: Vec<usize>) -> Self {
        Self::with_reference(Reference::CentreOfMass {
            group: group.to_string(),
            atoms,
        })
    }
}

impl Observable for BilayerThickness {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        let masses = system.masses_amu();
        let reference_atoms = match &self.reference {
            Reference::HeadgroupAtom => system
                .lipids()
                .iter()
                .enumerate()
                .map(|(l, lipid)| (l, vec![(lipid.headgroup_atom, 1.0)]))
                .collect(),
            Reference::CentreOfMass { group, atoms } => {
                system.check_group(&format!("thickness group {group:?}"), atoms)?;
                let mut per_lipid = vec![Vec::new(); system.lipids().len()];
                for &a in atoms {
                    let lipid = system.lipid_of_atom(a).ok_or_else(|| {
                        AnalysisError::Topology(format!(
                            "thickness group {group:?}: atom {a} belongs to no lipid"
                        ))
                    })?;
                    per_lipid[lipid].push((a, masses[a]));
                }
                per_lipid
                    .into_iter()
                    .enumerate()
                    .filter(|(_, atoms)| !atoms.is_empty())
                    .collect()
            }
        };
        *self = Self::with_reference(self.reference.clone());
        self.reference_atoms = reference_atoms;
        self.lipids = system.lipids().len();
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let lz = frame.box_nm[2];
        let (mut upper, mut lower) = ((0.0, 0usize), (0.0, 0usize));
        for (lipid, atoms) in &self.reference_atoms {
            let (mut mz, mut m) = (0.0, 0.0);
            for &(a, mass) in atoms {
                mz += mass * frame.positions_nm[a][2];
                m += mass;
            }
            let z = wrap_centred(mz / m, lz);
            let side = match frame.leaflets[*lipid] {
                Leaflet::Upper => &mut upper,
                Leaflet::Lower => &mut lower,
            };
            side.0 += z;
            side.1 += 1;
        }
        if upper.1 == 0 || lower.1 == 0 {
            return Err(AnalysisError::Frame {
                index: frame.index,
                reason: format!(
                    "a leaflet is empty ({} upper, {} lower lipids): no bilayer to measure",
                    upper.1, lower.1
                ),
            });
        }
        let (upper_z, lower_z) = (upper.0 / upper.1 as f64, lower.0 / lower.1 as f64);
        let sample = ThicknessSample {
            time_ps: frame.time_ps,
            thickness_nm: upper_z - lower_z,
            upper_z_nm: upper_z + frame.profile_offset_nm,
            lower_z_nm: lower_z + frame.profile_offset_nm,
            area_per_lipid_nm2: frame.area_nm2() / (0.5 * self.lipids as f64),
            upper_lipids: upper.1,
            lower_lipids: lower.1,
        };
        self.thickness.add(sample.thickness_nm);
        self.upper.add(sample.upper_z_nm);
        self.lower.add(sample.lower_z_nm);
        self.area_per_lipid.add(sample.area_per_lipid_nm2);
        self.samples.push(sample);
        Ok(())
    }
}

impl Conclude for BilayerThickness {
    type Output = Thickness;

    fn conclude(&self) -> Result<Thickness, AnalysisError> {
        if self.samples.is_empty() {
            return Err(AnalysisError::NotEnoughFrames { needed: 1, got: 0 });
        }
        Ok(Thickness {
            reference: match &self.reference {
                Reference::HeadgroupAtom => "P".to_string(),
                Reference::CentreOfMass { group, .. } => group.clone(),
            },
            samples: self.samples.clone(),
            thickness_nm: self.thickness.estimate(),
            upper_z_nm: self.upper.estimate(),
            lower_z_nm: self.lower.estimate(),
            area_per_lipid_nm2: self.area_per_lipid.estimate(),
            lipids: self.lipids,
        })
    }
}
