//! Orientation of the headgroup P→N vector (thesis Fig. 3.17, chapter3.md O11).
//!
//! Per lipid and frame, v = r_N − r_P (the molecule is whole, so the plain difference), and
//! θ the angle of v to the leaflet's outward normal n̂ (+ẑ for the upper leaflet, −ẑ for the
//! lower): cos θ = (v · n̂) / |v|, θ in degrees in [0°, 180°]. θ < 90° points the choline away
//! from the bilayer centre, into the water; θ > 90° is the inverted orientation the thesis sees
//! for SP9 lipids near the silica. The samples are binned by the z of the P atom in the
//! profiles' frame ([`BilayerFrame::profile_z_nm`]; bin width a parameter: the thesis's slabs are 0.25 Å, 0.025 nm), and each
//! bin gives the mean of θ with its SD (1/N) and ⟨cos θ⟩ over its samples; each leaflet gives
//! the same over all its samples (the thesis: "relatively constant near 71°" in the region
//! z = ±(18 ± 3) Å).
//!
//! The thesis does not say which reference direction and sign it uses per leaflet, nor whether
//! it reports the mean of the angles or the angle of the mean vector. The outward normal makes
//! the two leaflets of a symmetric bilayer give the same angle. The angle of the mean *vector*
//! would be close to 0° or 180° in a bilayer whose headgroups point in every lateral direction
//! (the lateral components average out), so the thesis's ~71° must be a mean of per-lipid
//! angles, which is what this observable reports; arccos ⟨cos θ⟩ is the other common
//! convention, and ⟨cos θ⟩ is given for it.
//!
//! The P and N atoms are the lipid's atoms named `P` and `N` (CHARMM36 phosphatidylcholines:
//! the phosphorus and the choline nitrogen); each lipid must have exactly one of each. The
//! leaflet of a lipid is its leaflet in each frame ([`crate::frame::BilayerFrame::leaflets`]:
//! by the sign of its headgroup atom's z). Memory: one small accumulator per bin.

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::bins::ZBins;
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::stats::RunningStats;
use crate::system::{BilayerSystem, Leaflet, Lipid};

/// The phosphorus atom's name.
pub const PHOSPHORUS_NAME: &str = "P";
/// The choline nitrogen's name.
pub const NITROGEN_NAME: &str = "N";

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct AngleSums {
    angle_deg: RunningStats,
    cos_theta: f64,
}

impl AngleSums {
    fn add(&mut self, angle_deg: f64, cos_theta: f64) {
        self.angle_deg.add(angle_deg);
        self.cos_theta += cos_theta;
    }

    fn mean_cos_theta(&self) -> f64 {
        match self.angle_deg.count() {
            0 => 0.0,
            n => self.cos_theta / n as f64,
        }
    }
}

/// The P→N angle profile.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PnOrientation {
    bin_width_nm: f64,
    /// Per lipid (the system's lipids, in order): its P and N atoms.
    pn_atoms: Vec<(usize, usize)>,
    bins: ZBins<AngleSums>,
    /// [upper, lower].
    leaflets: [AngleSums; 2],
    frames: usize,
}

/// One leaflet's angle over all its samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PnLeafletAngle {
    pub leaflet: Leaflet,
    /// Lipid-frames of the leaflet.
    pub samples: u64,
    /// Mean of θ; 0 for an empty leaflet.
    pub mean_angle_deg: f64,
    /// SD of θ over the samples (1/N).
    pub sd_angle_deg: f64,
    /// ⟨cos θ⟩; 0 for an empty leaflet.
    pub mean_cos_theta: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PnAngleProfile {
    pub bin_width_nm: f64,
    /// Centres of the bins that hold at least one P atom, in the profiles' frame, in order of
    /// z; the other columns are per bin in the same order.
    pub z_nm: Vec<f64>,
    pub mean_angle_deg: Vec<f64>,
    /// SD of θ in the bin (1/N).
    pub sd_angle_deg: Vec<f64>,
    pub mean_cos_theta: Vec<f64>,
    /// Lipid-frames in the bin.
    pub samples: Vec<u64>,
    /// Upper, lower.
    pub leaflets: [PnLeafletAngle; 2],
    pub lipids: usize,
    pub frames: usize,
    /// The choices made where the thesis is silent, in words.
    pub conventions: Vec<String>,
}

impl PnOrientation {
    /// The profile in bins of `bin_width_nm` along z (the thesis: 0.025 nm).
    pub fn new(bin_width_nm: f64) -> Result<Self, AnalysisError> {
        Ok(Self {
            bins: ZBins::new(bin_width_nm, AngleSums::default())?,
            bin_width_nm,
            pn_atoms: Vec::new(),
            leaflets: [AngleSums::default(); 2],
            frames: 0,
        })
    }
}

/// The only atom of `lipid` named `name`.
fn atom_named(system: &BilayerSystem, lipid: &Lipid, name: &str) -> Result<usize, AnalysisError> {
    let structure = system.structure();
    let mut found = lipid
        .atoms
        .clone()
        .filter(|&a| structure.atoms[a].name == name);
    match (found.next(), found.next()) {
        (Some(a), None) => Ok(a),
        (first, _) => {
            let residue = &structure.residues[lipid.residue];
            Err(AnalysisError::Topology(format!(
                "P→N angle: lipid residue {} {} (chain {:?}) has {} atoms named {name:?}; \
                 exactly one is needed",
                residue.name,
                residue.number,
                residue.chain,
                if first.is_some() { "several" } else { "no" }
            )))
        }
    }
}

impl Observable for PnOrientation {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        *self = Self::new(self.bin_width_nm)?;
        self.pn_atoms = system
            .lipids()
            .iter()
            .map(|lipid| {
                Ok((
                    atom_named(system, lipid, PHOSPHORUS_NAME)?,
                    atom_named(system, lipid, NITROGEN_NAME)?,
                ))
            })
            .collect::<Result<_, AnalysisError>>()?;
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let p = &frame.positions_nm;
        for (&(phosphorus, nitrogen), &leaflet) in self.pn_atoms.iter().zip(&frame.leaflets) {
            let v: [f64; 3] = std::array::from_fn(|d| p[nitrogen][d] - p[phosphorus][d]);
            let length = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if length == 0.0 {
                return Err(AnalysisError::Frame {
                    index: frame.index,
                    reason: format!("atoms {phosphorus} (P) and {nitrogen} (N) coincide"),
                });
            }
            let (side, outward) = match leaflet {
                Leaflet::Upper => (0, 1.0),
                Leaflet::Lower => (1, -1.0),
            };
            let cos_theta = (outward * v[2] / length).clamp(-1.0, 1.0);
            let angle_deg = cos_theta.acos().to_degrees();
            self.bins
                .at_z_mut(frame.profile_z_nm(phosphorus))
                .add(angle_deg, cos_theta);
            self.leaflets[side].add(angle_deg, cos_theta);
        }
        self.frames += 1;
        Ok(())
    }
}

impl Conclude for PnOrientation {
    type Output = PnAngleProfile;

    fn conclude(&self) -> Result<PnAngleProfile, AnalysisError> {
        if self.frames == 0 {
            return Err(AnalysisError::NotEnoughFrames { needed: 1, got: 0 });
        }
        let filled: Vec<(f64, &AngleSums)> = self
            .bins
            .iter()
            .filter(|(_, s)| s.angle_deg.count() > 0)
            .collect();
        let column =
            |f: fn(&AngleSums) -> f64| -> Vec<f64> { filled.iter().map(|(_, s)| f(s)).collect() };
        let leaflet = |leaflet: Leaflet, s: &AngleSums| PnLeafletAngle {
            leaflet,
            samples: s.angle_deg.count(),
            mean_angle_deg: s.angle_deg.mean(),
            sd_angle_deg: s.angle_deg.population_sd(),
            mean_cos_theta: s.mean_cos_theta(),
        };
        Ok(PnAngleProfile {
            bin_width_nm: self.bin_width_nm,
            z_nm: filled.iter().map(|(z, _)| *z).collect(),
            mean_angle_deg: column(|s| s.angle_deg.mean()),
            sd_angle_deg: column(|s| s.angle_deg.population_sd()),
            mean_cos_theta: column(AngleSums::mean_cos_theta),
            samples: filled.iter().map(|(_, s)| s.angle_deg.count()).collect(),
            leaflets: [
                leaflet(Leaflet::Upper, &self.leaflets[0]),
                leaflet(Leaflet::Lower, &self.leaflets[1]),
            ],
            lipids: self.pn_atoms.len(),
            frames: self.frames,
            conventions: vec![
                format!(
                    "θ is the angle of the {PHOSPHORUS_NAME}→{NITROGEN_NAME} vector of each \
                     lipid to its leaflet's outward normal: +z for the upper leaflet, −z for the \
                     lower; θ < 90° points the {NITROGEN_NAME} into the water"
                ),
                "a lipid's leaflet is its leaflet in each frame (the sign of its headgroup \
                 atom's z from the bilayer centre)"
                    .into(),
                format!(
                    "samples are binned by the z of the {PHOSPHORUS_NAME} atom in the profiles' \
                     frame (from the bilayer centre, or in the SP frame from the silica's centre \
                     of mass) in bins of {} nm; only bins with samples are listed",
                    self.bin_width_nm
                ),
                "the mean angle is the mean of the per-lipid angles over lipids and frames, its \
                 SD with 1/N; ⟨cos θ⟩ is given for arccos ⟨cos θ⟩"
                    .into(),
            ],
        })
    }
}
