//! Water self-diffusion in 3-D, with the Yeh–Hummer finite-size correction (the bulk values the
//! thesis compares with: D_exp = 2.33 × 10⁻⁵ cm²/s [63, 64], 2.65 × 10⁻⁵ cm²/s from earlier MD
//! with the same Langevin damping [15, 65]; chapter3.md O13).
//!
//! MSD(τ) = ⟨|r(t + τ) − r(t)|²⟩ of the water oxygens (the oxygen rather than the molecule's
//! centre of mass: the thesis's site for water, Fig. 3.22; the two differ by an intramolecular
//! offset of under 0.01 nm, which does not change the slope), averaged over every time origin
//! t and every water, for lags up to the end of the longest fit window (the lags the fits use;
//! [`crate::msd::DEFAULT_MAX_LAG_PS`] without a window): MDAnalysis `EinsteinMSD`'s average up
//! to that lag (equal to its FFT to round-off), GROMACS `gmx msd` with `-trestart` one frame and
//! `-maxtau` that lag, summed streaming over a window of the last frames
//! ([`crate::msd_window`]). Positions are unwrapped by minimum-image
//! steps between consecutive frames, and the centre of mass of all atoms, unwrapped the same
//! way, is subtracted at every frame ([`crate::tracking`]): that removes the system's drift and,
//! along z, the frame's recentring on the bilayer. D_PBC = slope / 6 from a least-squares line
//! (slope and intercept) over each lag window given, in 10⁻⁵ cm²/s (1 nm²/ps = 10³ × 10⁻⁵
//! cm²/s). Its standard error is the SD of the waters' own fitted D over √(waters), as in
//! [`crate::msd`].
//!
//! The finite-size correction of Yeh and Hummer (J. Phys. Chem. B 108, 15873 (2004)) for a
//! cubic periodic box of edge L, with the solvent's shear viscosity η at temperature T:
//!
//! D∞ = D_PBC + ξ k_B T / (6π η L),  ξ = 2.837297,
//!
//! T and η are inputs ([`YehHummer`]); [`TIP3P_SHEAR_VISCOSITY_MPA_S`] is the literature value
//! for TIP3P. L = ⟨V⟩^{1/3} from the mean box volume over the frames: exact for a cubic box, an
//! approximation for any other orthorhombic box, where the correction depends on the aspect
//! ratio (the result says whether every box was cubic). The correction is derived for a
//! homogeneous liquid; for the water of a bilayer system, where the membrane changes the
//! hydrodynamic flow, it is indicative only.
//!
//! The waters are those of the group given, one atom per water; every water counts, wherever it
//! is (in a bilayer system the hydration water inside the headgroups lowers the mean: pass the
//! oxygens of a water box, or read the bulk-layer lateral D of [`crate::water_layers`]). Frames
//! must be equally spaced in time.
//!
//! Memory does not grow with the run beyond the maximum lag M (in frames): each water's
//! drift-corrected position at the last M frames, as f32 (f32 keeps ~10⁻⁶ nm on positions of tens
//! of nm, far below any displacement that enters a fit), and a sum per water and lag: 20 bytes
//! per water per lag (7299 waters with the default 20 ps at 0.02 ps frames, M = 1000, is
//! 146 MB; at the thesis's 5 ps frames, M = 4, 0.6 MB); everything else is O(atoms). The work per
//! frame is O(waters × M).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::msd::{DEFAULT_MAX_LAG_PS, E5_CM2_S_PER_NM2_PS};
use crate::msd_window::WindowedMsd;
use crate::stats::linear_fit;
use crate::system::BilayerSystem;
use crate::tracking::{CentreOfMassDrift, FrameClock, Unwrapped, coordinates};

/// ξ of Yeh and Hummer (2004) for a cubic lattice of periodic images.
pub const YEH_HUMMER_XI: f64 = 2.837297;

/// Boltzmann's constant (SI 2019, exact), J/K.
pub const BOLTZMANN_J_PER_K: f64 = 1.380_649e-23;

/// The shear viscosity of TIP3P at 298 K and 1 bar, mPa·s: González and Abascal, "The shear
/// viscosity of rigid water models", J. Chem. Phys. 132, 096101 (2010) (against 0.896 mPa·s for
/// real water). It is the original rigid TIP3P; CHARMM's TIP3P with Lennard-Jones hydrogens and
/// other temperatures (the thesis runs at 303 K) differ somewhat, so pass a value for them when
/// one is known.
pub const TIP3P_SHEAR_VISCOSITY_MPA_S: f64 = 0.321;

/// The inputs of the Yeh–Hummer correction.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct YehHummer {
    pub temperature_k: f64,
    pub viscosity_mpa_s: f64,
}

impl YehHummer {
    pub fn new(temperature_k: f64, viscosity_mpa_s: f64) -> Result<Self, AnalysisError> {
        if !(temperature_k.is_finite()
            && temperature_k > 0.0
            && viscosity_mpa_s.is_finite()
            && viscosity_mpa_s > 0.0)
        {
            return Err(AnalysisError::Parameter(format!(
                "Yeh–Hummer correction: temperature {temperature_k} K and viscosity \
                 {viscosity_mpa_s} mPa·s must be positive and finite"
            )));
        }
        Ok(Self {
            temperature_k,
            viscosity_mpa_s,
        })
    }

    /// At `temperature_k` with [`TIP3P_SHEAR_VISCOSITY_MPA_S`].
    pub fn tip3p(temperature_k: f64) -> Result<Self, AnalysisError> {
        Self::new(temperature_k, TIP3P_SHEAR_VISCOSITY_MPA_S)
    }

    /// ξ k_B T / (6π η L) for a cubic box of edge `box_edge_nm`, 10⁻⁵ cm²/s.
    pub fn correction_1e5_cm2_s(&self, box_edge_nm: f64) -> f64 {
        let viscosity_pa_s = 1e-3 * self.viscosity_mpa_s;
        let edge_m = 1e-9 * box_edge_nm;
        let d_m2_s = YEH_HUMMER_XI * BOLTZMANN_J_PER_K * self.temperature_k
            / (6.0 * std::f64::consts::PI * viscosity_pa_s * edge_m);
        // 1 m²/s = 10⁴ cm²/s = 10⁹ × 10⁻⁵ cm²/s.
        d_m2_s * 1e9
    }
}

/// 3-D MSD of water oxygens and D, with an optional finite-size correction.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WaterSelfDiffusion {
    group: String,
    atoms: Vec<usize>,
    fit_windows_ps: Vec<(f64, f64)>,
    max_lag_ps: f64,
    finite_size: Option<YehHummer>,
    drift: Option<CentreOfMassDrift<3>>,
    state: Option<DiffusionTracking>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct DiffusionTracking {
    clock: FrameClock,
    waters: Unwrapped<3>,
    /// The drift-corrected positions of the waters.
    msd: WindowedMsd<f32, 3>,
    volume_sum_nm3: f64,
    cubic: bool,
}

/// A line through the MSD over a lag window.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelfDiffusionFit {
    /// Lags inside the window that entered the fit.
    pub lags: usize,
    pub slope_nm2_per_ps: f64,
    pub intercept_nm2: f64,
    /// D_PBC = slope / 6.
    pub d_pbc_1e5_cm2_s: f64,
    /// SD of the waters' own D over √waters; `None` for a single water.
    pub standard_error_1e5_cm2_s: Option<f64>,
    /// D_PBC plus the Yeh–Hummer correction; `None` without one.
    pub d_infinite_1e5_cm2_s: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelfDiffusionWindow {
    pub from_ps: f64,
    pub to_ps: f64,
    /// `None` when fewer than two lags of the run fall in the window.
    pub fit: Option<SelfDiffusionFit>,
}

/// The correction applied to every fit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FiniteSizeCorrection {
    pub temperature_k: f64,
    pub viscosity_mpa_s: f64,
    /// L = ⟨V⟩^{1/3}.
    pub box_edge_nm: f64,
    /// Whether every frame's box was cubic (edges equal to 10⁻⁶); if not, the correction is
    /// approximate.
    pub cubic_box: bool,
    /// ξ k_B T / (6π η L).
    pub correction_1e5_cm2_s: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WaterDiffusion {
    pub group: String,
    pub time_step_ps: f64,
    /// Lags 0, Δt, …, up to the maximum lag or (frames − 1) Δt, whichever is shorter.
    pub lag_ps: Vec<f64>,
    /// The longest lag computed when the run is long enough: the end of the longest fit window.
    pub max_lag_ps: f64,
    /// 3-D MSD at each lag, averaged over waters and origins.
    pub msd_nm2: Vec<f64>,
    pub fits: Vec<SelfDiffusionWindow>,
    pub finite_size: Option<FiniteSizeCorrection>,
    pub waters: usize,
    pub frames: usize,
    /// The choices made where the thesis is silent, in words.
    pub conventions: Vec<String>,
}

/// Waters per block of the parallel conclusion.
const WATERS_PER_BLOCK: usize = 64;

impl WaterSelfDiffusion {
    /// The self-diffusion of the waters whose tracked atoms are `atoms` (the group `group`, one
    /// atom per water: `water_oxygen`), fitted over each lag window (from, to) in ps, with the
    /// Yeh–Hummer correction when `finite_size` is given; the MSD at lags up to the end of the
    /// longest window ([`DEFAULT_MAX_LAG_PS`] without one).
    pub fn new(
        group: &str,
        atoms: Vec<usize>,
        fit_windows_ps: Vec<(f64, f64)>,
        finite_size: Option<YehHummer>,
    ) -> Result<Self, AnalysisError> {
        for &(from, to) in &fit_windows_ps {
            if !(from.is_finite() && to.is_finite() && from >= 0.0 && to > from) {
                return Err(AnalysisError::Parameter(format!(
                    "water diffusion fit window {from}–{to} ps: needs 0 ≤ from < to"
                )));
            }
        }
        let max_lag_ps = fit_windows_ps
            .iter()
            .map(|&(_, to)| to)
            .reduce(f64::max)
            .unwrap_or(DEFAULT_MAX_LAG_PS);
        Ok(Self {
            group: group.to_string(),
            atoms,
            fit_windows_ps,
            max_lag_ps,
            finite_size,
            drift: None,
            state: None,
        })
    }

    fn conventions(&self, finite_size: Option<&FiniteSizeCorrection>) -> Vec<String> {
        let mut conventions = vec![
            format!(
                "3-D MSD of the tracked atom of each water (group {:?}: the oxygen), averaged \
                 over every time origin and every water, lags up to {} ps (the end of the \
                 longest fit window; 50 ns without one), summed directly in a window of the last \
                 frames (EinsteinMSD's average, equal to its FFT to round-off; gmx msd with \
                 -trestart one frame, -maxtau {} ps)",
                self.group, self.max_lag_ps, self.max_lag_ps
            ),
            "positions unwrapped by minimum-image steps between frames, minus the centre of \
             mass of all atoms (the system's drift and the frame's recentring removed)"
                .into(),
            "D_PBC = slope / 6 of a least-squares line with intercept over each lag window; its \
             standard error is the SD of the waters' own D over √waters"
                .into(),
        ];
        if let Some(c) = finite_size {
            conventions.push(format!(
                "D∞ = D_PBC + ξ k_B T / (6π η L) (Yeh and Hummer 2004), ξ = {YEH_HUMMER_XI}, \
                 T = {} K, η = {} mPa·s, L = ⟨V⟩^(1/3) = {:.4} nm{}",
                c.temperature_k,
                c.viscosity_mpa_s,
                c.box_edge_nm,
                if c.cubic_box {
                    ""
                } else {
                    "; the box is not cubic, so the correction is approximate"
                }
            ));
        }
        conventions
    }
}

impl Observable for WaterSelfDiffusion {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        let what = format!("water diffusion group {:?}", self.group);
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
        let now = self.atoms.iter().map(|&a| coordinates(frame, a));
        match self.state.as_mut() {
            Some(state) => {
                state.clock.tick(frame, "water diffusion")?;
                state.waters.step(now, frame.box_nm);
            }
            None => {
                self.state = Some(DiffusionTracking {
                    clock: FrameClock::start(frame),
                    waters: Unwrapped::new(now),
                    msd: WindowedMsd::new(self.atoms.len(), self.max_lag_ps),
                    volume_sum_nm3: 0.0,
                    cubic: true,
                })
            }
        }
        let state = self.state.as_mut().expect("started above");
        let corrected: Vec<[f32; 3]> = state
            .waters
            .positions()
            .iter()
            .map(|p| std::array::from_fn(|d| (p[d] - centre[d]) as f32))
            .collect();
        state.msd.push(corrected, state.clock.time_step_ps());
        let [lx, ly, lz] = frame.box_nm;
        state.volume_sum_nm3 += frame.volume_nm3();
        let tolerance = 1e-6 * lx;
        state.cubic &= (ly - lx).abs() <= tolerance && (lz - lx).abs() <= tolerance;
        Ok(())
    }
}

impl Conclude for WaterSelfDiffusion {
    type Output = WaterDiffusion;

    fn conclude(&self) -> Result<WaterDiffusion, AnalysisError> {
        let got = self.state.as_ref().map_or(0, |s| s.clock.frames());
        let Some(state) = self.state.as_ref().filter(|s| s.clock.frames() >= 2) else {
            return Err(AnalysisError::NotEnoughFrames { needed: 2, got });
        };
        let n = got;
        let dt = state.clock.time_step_ps().unwrap_or(0.0);
        let lag_count = state.msd.lags();
        let lag_ps: Vec<f64> = (0..lag_count).map(|m| m as f64 * dt).collect();
        let windows: Vec<Vec<usize>> = self
            .fit_windows_ps
            .iter()
            .map(|&(from, to)| {
                (0..lag_count)
                    .filter(|&m| lag_ps[m] >= from && lag_ps[m] <= to)
                    .collect()
            })
            .collect();
        let window_lag_ps: Vec<Vec<f64>> = windows
            .iter()
            .map(|lags| lags.iter().map(|&m| lag_ps[m]).collect())
            .collect();
        let d_of = |slope: f64| slope / 6.0 * E5_CM2_S_PER_NM2_PS;
        let waters = self.atoms.len();
        // Per block of waters: the sum of their MSD curves and, per window, each one's D.
        let blocks: Vec<(Vec<f64>, Vec<Vec<f64>>)> = (0..waters.div_ceil(WATERS_PER_BLOCK))
            .into_par_iter()
            .map(|block| {
                let mut sum = vec![0.0; lag_count];
                let mut water_d = vec![Vec::new(); windows.len()];
                let first = block * WATERS_PER_BLOCK;
                for water in first..(first + WATERS_PER_BLOCK).min(waters) {
                    let msd = state.msd.particle_msd_nm2(water);
                    sum.iter_mut().zip(&msd).for_each(|(s, m)| *s += m);
                    for ((lags, t), d) in windows.iter().zip(&window_lag_ps).zip(&mut water_d) {
                        let y: Vec<f64> = lags.iter().map(|&m| msd[m]).collect();
                        if let Some((slope, _)) = linear_fit(t, &y) {
                            d.push(d_of(slope));
                        }
                    }
                }
                (sum, water_d)
            })
            .collect();
        let mut msd_nm2 = vec![0.0; lag_count];
        for (sum, _) in &blocks {
            msd_nm2
                .iter_mut()
                .zip(sum)
                .for_each(|(a, s)| *a += s / waters as f64);
        }
        let finite_size = self.finite_size.map(|yh| {
            let box_edge_nm = (state.volume_sum_nm3 / n as f64).cbrt();
            FiniteSizeCorrection {
                temperature_k: yh.temperature_k,
                viscosity_mpa_s: yh.viscosity_mpa_s,
                box_edge_nm,
                cubic_box: state.cubic,
                correction_1e5_cm2_s: yh.correction_1e5_cm2_s(box_edge_nm),
            }
        });
        let fits = self
            .fit_windows_ps
            .iter()
            .zip(windows.iter().zip(&window_lag_ps))
            .enumerate()
            .map(|(k, (&(from_ps, to_ps), (lags, t)))| {
                let y: Vec<f64> = lags.iter().map(|&m| msd_nm2[m]).collect();
                let fit = linear_fit(t, &y).map(|(slope, intercept)| {
                    let water_d: Vec<f64> = blocks
                        .iter()
                        .flat_map(|(_, d)| d[k].iter().copied())
                        .collect();
                    let count = water_d.len() as f64;
                    let mean = water_d.iter().sum::<f64>() / count;
                    let standard_error_1e5_cm2_s = (water_d.len() > 1).then(|| {
                        let variance =
                            water_d.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (count - 1.0);
                        (variance / count).sqrt()
                    });
                    let d_pbc_1e5_cm2_s = d_of(slope);
                    SelfDiffusionFit {
                        lags: lags.len(),
                        slope_nm2_per_ps: slope,
                        intercept_nm2: intercept,
                        d_pbc_1e5_cm2_s,
                        standard_error_1e5_cm2_s,
                        d_infinite_1e5_cm2_s: finite_size
                            .map(|c| d_pbc_1e5_cm2_s + c.correction_1e5_cm2_s),
                    }
                });
                SelfDiffusionWindow {
                    from_ps,
                    to_ps,
                    fit,
                }
            })
            .collect();
        Ok(WaterDiffusion {
            group: self.group.clone(),
            time_step_ps: dt,
            lag_ps,
            max_lag_ps: self.max_lag_ps,
            msd_nm2,
            fits,
            conventions: self.conventions(finite_size.as_ref()),
            finite_size,
            waters,
            frames: n,
        })
    }
}
