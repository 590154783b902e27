//! The local pressure profiles of md.run sources (their `pressure_profile.csv`, thesis Eq. 3.5)
//! in the membrane frame, as Fig. 3.12 overlays FS, SP14 and SP9: each source's mean
//! P_∥ − P_⊥ moved so that its bilayer centre (the circular mean over the analysed frames of the
//! centre the pass finds per frame) is at z = 0, the running integral σ(z) from the bottom of
//! that frame, and σ per profile over time with its block-averaged mean.

use std::path::Path;

use md::pressure_profile::tension::{BlockAverage, MN_PER_M_PER_BAR_NM, block_average};
use membrane::conventions::wrap_centred;
use membrane::{AnalysisError, BilayerFrame, BilayerSystem, Conclude, Observable};
use serde::{Deserialize, Serialize};

use crate::jobs::kind::JobError;

/// Blocks of the σ series for its standard error (as md.run's summary).
const BLOCKS: usize = 5;

/// The circular mean of the bilayer centre's z in the box frame over the frames of a pass.
#[derive(Default, Serialize, Deserialize)]
pub struct BilayerCentre {
    cos_sum: f64,
    sin_sum: f64,
    box_z_nm: f64,
}

impl Observable for BilayerCentre {
    fn prepare(&mut self, _system: &BilayerSystem) -> Result<(), AnalysisError> {
        *self = Self::default();
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let lz = frame.box_nm[2];
        let phase = std::f64::consts::TAU * frame.centre_z_nm / lz;
        self.cos_sum += phase.cos();
        self.sin_sum += phase.sin();
        self.box_z_nm = lz;
        Ok(())
    }
}

impl Conclude for BilayerCentre {
    /// The mean centre z in [0, L_z), nm; None before any frame.
    type Output = Option<f64>;

    fn conclude(&self) -> Result<Self::Output, AnalysisError> {
        if self.box_z_nm == 0.0 {
            return Ok(None);
        }
        let phase = self.sin_sum.atan2(self.cos_sum);
        Ok(Some(
            (phase / std::f64::consts::TAU * self.box_z_nm).rem_euclid(self.box_z_nm),
        ))
    }
}

/// One source's profiles, in the membrane frame.
#[derive(Debug, Serialize)]
pub struct MembranePressure {
    /// The bilayer centre the profile was moved by, nm in the box frame.
    pub centre_z_nm: f64,
    /// Slab centres from the bilayer centre, ascending over one box height, nm.
    pub z_nm: Vec<f64>,
    /// Mean P_∥ − P_⊥ over the profiles, bar.
    pub lateral_minus_normal_bar: Vec<f64>,
    /// σ(z) = −∫ from the bottom of the frame up to the top of each slab, mN/m.
    pub running_tension_mn_m: Vec<f64>,
    /// Time of each profile, ps, and its whole-box σ, mN/m.
    pub time_ps: Vec<f64>,
    pub tension_mn_m: Vec<f64>,
    /// The mean σ, mN/m, and its block-averaged error (with at least 5 profiles).
    pub tension_mean_mn_m: f64,
    pub tension_block_average: Option<BlockAverage>,
}

/// Reads `path` (md.run's `pressure_profile.csv`: time_ps, z_nm, P_xx, P_yy, P_zz,
/// P_∥ − P_⊥, then the terms', per slab and profile) and moves its mean profile into the membrane frame.
pub fn read(path: &Path, centre_z_nm: f64, field: &str) -> Result<MembranePressure, JobError> {
    let failed = |why: String| JobError::Failed(format!("{field}: pressure_profile.csv: {why}"));
    let text = std::fs::read_to_string(path).map_err(|e| failed(e.to_string()))?;
    let mut profiles: Vec<(f64, Vec<(f64, f64)>)> = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let values: Vec<f64> = line
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| failed(format!("line {}: {e}", n + 1)))?;
        let [time, z, _, _, _, difference, ..] = values[..] else {
            return Err(failed(format!(
                "line {}: {} columns, not at least 6",
                n + 1,
                values.len()
            )));
        };
        match profiles.last_mut() {
            Some((t, slabs)) if *t == time => slabs.push((z, difference)),
            _ => profiles.push((time, vec![(z, difference)])),
        }
    }
    let Some((_, first)) = profiles.first() else {
        return Err(failed("no profile".into()));
    };
    let slabs = first.len();
    if slabs < 2 || profiles.iter().any(|(_, s)| s.len() != slabs) {
        return Err(failed("profiles of unequal slab counts".into()));
    }
    let width = first[1].0 - first[0].0;
    let box_z = width * slabs as f64;
    let mean: Vec<f64> = (0..slabs)
        .map(|k| profiles.iter().map(|(_, s)| s[k].1).sum::<f64>() / profiles.len() as f64)
        .collect();
    // Slab k's centre from the bilayer centre, in [−L/2, L/2), then ascending.
    let mut shifted: Vec<(f64, f64)> = (0..slabs)
        .map(|k| (wrap_centred(first[k].0 - centre_z_nm, box_z), mean[k]))
        .collect();
    shifted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut sigma = 0.0;
    let running_tension_mn_m = shifted
        .iter()
        .map(|(_, d)| {
            sigma -= MN_PER_M_PER_BAR_NM * d * width;
            sigma
        })
        .collect();
    let tension_mn_m: Vec<f64> = profiles
        .iter()
        .map(|(_, s)| -MN_PER_M_PER_BAR_NM * width * s.iter().map(|(_, d)| d).sum::<f64>())
        .collect();
    Ok(MembranePressure {
        centre_z_nm,
        z_nm: shifted.iter().map(|(z, _)| *z).collect(),
        lateral_minus_normal_bar: shifted.iter().map(|(_, d)| *d).collect(),
        running_tension_mn_m,
        time_ps: profiles.iter().map(|(t, _)| *t).collect(),
        tension_block_average: block_average(&tension_mn_m, BLOCKS),
        tension_mean_mn_m: tension_mn_m.iter().sum::<f64>() / tension_mn_m.len() as f64,
        tension_mn_m,
    })
}
