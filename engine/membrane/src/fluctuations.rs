//! Out-of-plane lipid fluctuations (thesis Fig. 3.13, Table 3.4), by the two methods of the
//! thesis, from the z of each lipid's headgroup atom (P) measured from the bilayer centre:
//!
//! 1. the probability density p(z) of P z per leaflet (leaflet of each frame), normalised so
//!    that ∫ p dz = 1, with a least-squares Gaussian fit ([`crate::stats::gaussian_fit`]) giving
//!    its mean, σ and FWHM = 2 √(2 ln 2) σ (Fig. 3.13a–c; thesis FS: FWHM 6.6 Å upper, 6.5 Å
//!    lower). The thesis plots the lower leaflet with z multiplied by −1 and both aligned on
//!    their fitted centres; this result keeps the signed z (lower leaflet negative) and gives
//!    the fitted centres, from which a plot aligns them;
//! 2. per lipid, the time mean and SD (1/N) of its P z; then per leaflet the mean of the lipids'
//!    means and the mean of their SDs (Fig. 3.13d–f, Table 3.4; thesis FS: 17.8 / −17.8 Å and
//!    2.4 / 2.4 Å). A lipid's leaflet here is the sign of its time-mean z. The thesis notes that
//!    these SDs grow with run length and level off only after about 100 ns.
//!
//! Memory: one histogram per leaflet and three numbers per lipid.

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::bins::ZBins;
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::stats::{GaussianFit, RunningStats, gaussian_fit};
use crate::system::{BilayerSystem, Leaflet};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OutOfPlaneFluctuations {
    bin_width_nm: f64,
    headgroup_atoms: Vec<usize>,
    residues: Vec<usize>,
    /// [upper, lower] histograms of counts.
    histograms: [ZBins<u64>; 2],
    per_lipid: Vec<RunningStats>,
    frames: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeightDistribution {
    pub leaflet: Leaflet,
    /// Bin centres from the bilayer centre.
    pub z_nm: Vec<f64>,
    /// p(z), ∫ p dz = 1 over the bins; 0 where no P was found.
    pub probability_density_per_nm: Vec<f64>,
    pub samples: u64,
    /// The Gaussian fit of p(z) (amplitude per nm, mean, σ and FWHM in nm); `None` where fewer
    /// than three bins are filled or the fit fails.
    pub gaussian: Option<GaussianFit>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LipidHeight {
    /// Index into the structure's residues.
    pub residue: usize,
    pub leaflet: Leaflet,
    pub mean_z_nm: f64,
    pub sd_z_nm: f64,
}

/// Method 2's ensemble values of one leaflet (Table 3.4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeafletHeights {
    pub leaflet: Leaflet,
    pub lipids: usize,
    /// Mean over the leaflet's lipids of their time-mean z; 0 for an empty leaflet.
    pub mean_z_nm: f64,
    /// Mean over the leaflet's lipids of their time SD of z.
    pub mean_sd_z_nm: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fluctuations {
    pub bin_width_nm: f64,
    pub distributions: [HeightDistribution; 2],
    pub leaflets: [LeafletHeights; 2],
    pub lipids: Vec<LipidHeight>,
    pub frames: usize,
}

impl OutOfPlaneFluctuations {
    /// Histograms with bins of `bin_width_nm` (the thesis does not state its own).
    pub fn new(bin_width_nm: f64) -> Result<Self, AnalysisError> {
        Ok(Self {
            histograms: [ZBins::new(bin_width_nm, 0)?, ZBins::new(bin_width_nm, 0)?],
            bin_width_nm,
            headgroup_atoms: Vec::new(),
            residues: Vec::new(),
            per_lipid: Vec::new(),
            frames: 0,
        })
    }
}

impl Observable for OutOfPlaneFluctuations {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        *self = Self::new(self.bin_width_nm)?;
        self.headgroup_atoms = system.lipids().iter().map(|l| l.headgroup_atom).collect();
        self.residues = system.lipids().iter().map(|l| l.residue).collect();
        self.per_lipid = vec![RunningStats::default(); self.headgroup_atoms.len()];
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        for (l, &atom) in self.headgroup_atoms.iter().enumerate() {
            let z = frame.z_nm(atom);
            let side = match frame.leaflets[l] {
                Leaflet::Upper => 0,
                Leaflet::Lower => 1,
            };
            *self.histograms[side].at_z_mut(z) += 1;
            self.per_lipid[l].add(z);
        }
        self.frames += 1;
        Ok(())
    }
}

fn distribution(leaflet: Leaflet, histogram: &ZBins<u64>) -> HeightDistribution {
    let samples: u64 = histogram.map(|&c| c).iter().sum();
    let z_nm = histogram.centres_nm();
    let norm = if samples > 0 {
        1.0 / (samples as f64 * histogram.width_nm())
    } else {
        0.0
    };
    let probability_density_per_nm = histogram.map(|&c| c as f64 * norm);
    let gaussian = gaussian_fit(&z_nm, &probability_density_per_nm);
    HeightDistribution {
        leaflet,
        z_nm,
        probability_density_per_nm,
        samples,
        gaussian,
    }
}

impl Conclude for OutOfPlaneFluctuations {
    type Output = Fluctuations;

    fn conclude(&self) -> Result<Fluctuations, AnalysisError> {
        if self.frames == 0 {
            return Err(AnalysisError::NotEnoughFrames { needed: 1, got: 0 });
        }
        let lipids: Vec<LipidHeight> = self
            .per_lipid
            .iter()
            .zip(&self.residues)
            .map(|(stats, &residue)| LipidHeight {
                residue,
                leaflet: if stats.mean() > 0.0 {
                    Leaflet::Upper
                } else {
                    Leaflet::Lower
                },
                mean_z_nm: stats.mean(),
                sd_z_nm: stats.population_sd(),
            })
            .collect();
        let ensemble = |leaflet: Leaflet| {
            let members: Vec<&LipidHeight> =
                lipids.iter().filter(|l| l.leaflet == leaflet).collect();
            let n = members.len();
            let mean = |f: fn(&LipidHeight) -> f64| {
                if n == 0 {
                    0.0
                } else {
                    members.iter().map(|l| f(l)).sum::<f64>() / n as f64
                }
            };
            LeafletHeights {
                leaflet,
                lipids: n,
                mean_z_nm: mean(|l| l.mean_z_nm),
                mean_sd_z_nm: mean(|l| l.sd_z_nm),
            }
        };
        let leaflets = [ensemble(Leaflet::Upper), ensemble(Leaflet::Lower)];
        Ok(Fluctuations {
            bin_width_nm: self.bin_width_nm,
            distributions: [
                distribution(Leaflet::Upper, &self.histograms[0]),
                distribution(Leaflet::Lower, &self.histograms[1]),
            ],
            leaflets,
            lipids,
            frames: self.frames,
        })
    }
}
