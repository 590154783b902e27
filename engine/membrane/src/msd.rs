//! Lateral mean square displacement and diffusion coefficient per leaflet (thesis Eq. 3.7,
//! Tables 3.6, 3.7, Figs 3.18, 3.19).
//!
//! MSD(τ) = ⟨(x(t + τ) − x(t))² + (y(t + τ) − y(t))²⟩, averaged over every time origin t of the
//! run ("window averaged") and over the tracked atoms of a leaflet, for lags τ up to a maximum
//! lag: by default the end of the longest fit window (with no window, [`DEFAULT_MAX_LAG_PS`]),
//! the lags the fits use. This is MDAnalysis `EinsteinMSD`'s average (every origin) up to that
//! lag, and GROMACS `gmx msd` with `-trestart` one frame and `-maxtau` the maximum lag; it is
//! computed streaming ([`crate::msd_window`]), equal to the FFT algorithm of `EinsteinMSD`
//! (`fft=True`) to round-off at every lag computed. D = ¼ d MSD/dτ (Eq. 3.7), from a
//! least-squares line over a stated lag window (the thesis: 2–10 ns, Table 3.6; 10–50 ns,
//! Table 3.7), reported in 10⁻⁷ cm²/s (1 nm²/ps = 10⁵ × 10⁻⁷ cm²/s; 10⁻⁷ cm²/s = 1 Å²/ns).
//! Its standard error is the spread of the tracked atoms' own fitted D over √(atoms): the mean
//! of the atoms' slopes is the slope of the mean MSD, and the atoms' curves are nearly
//! independent where time origins overlap.
//!
//! Conventions the thesis leaves open (chapter3.md O12, item 20), chosen here:
//! - x, y are unwrapped across the periodic boundaries by adding each frame's minimum-image
//!   displacement from the previous frame ([`crate::tracking`]: frames must be close enough
//!   that no atom moves half a box edge between them; for NPT boxes this is the simple scheme,
//!   not the box-rescaling-aware one of von Bülow et al. 2020);
//! - the lateral drift of each leaflet's centre of mass (all atoms of its lipids, unwrapped the
//!   same way through each lipid's centre of mass) is subtracted from its atoms at every frame;
//! - an atom's leaflet is its lipid's in the first frame, for the whole run;
//! - frames must be equally spaced in time.
//!
//! Memory does not grow with the run beyond the maximum lag M: the drift-corrected x, y of every
//! tracked atom at the last M frames and a sum per atom and lag (24 bytes per atom per lag: 128
//! P atoms with the thesis's 50 ns at 5 ps frames, M = 10,000, is 31 MB), reached once the run is
//! M frames long; everything else is O(atoms). The work per frame is O(atoms × M).

use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::msd_window::WindowedMsd;
use crate::stats::linear_fit;
use crate::system::{BilayerSystem, Leaflet};
use crate::tracking::{FrameClock, Unwrapped};

/// 10⁻⁷ cm²/s per nm²/ps (1 nm²/ps = 10⁻² cm²/s).
pub const E7_CM2_S_PER_NM2_PS: f64 = 1e5;

/// 10⁻⁵ cm²/s per nm²/ps, the unit the thesis tabulates water diffusion in (Table 3.9).
pub const E5_CM2_S_PER_NM2_PS: f64 = 1e3;

/// The maximum lag when no fit window is given: the end of the thesis's longest window, 50 ns
/// (Table 3.7), ps.
pub const DEFAULT_MAX_LAG_PS: f64 = 50_000.0;

/// Lateral MSD of a group of lipid atoms, one curve per leaflet.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LateralMsd {
    group: String,
    atoms: Vec<usize>,
    fit_windows_ps: Vec<(f64, f64)>,
    max_lag_ps: f64,
    lipid_of_atom: Vec<usize>,
    /// Per lipid: its atoms and their masses, for its centre of mass.
    lipid_atoms: Vec<Vec<(usize, f64)>>,
    lipid_mass: Vec<f64>,
    state: Option<Tracking>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Tracking {
    leaflet_of_lipid: Vec<Leaflet>,
    clock: FrameClock,
    atoms: Unwrapped<2>,
    lipids: Unwrapped<2>,
    /// The drift-corrected x, y of the tracked atoms.
    msd: WindowedMsd<f64, 2>,
}

/// A linear fit of MSD(τ) over a lag window.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiffusionFit {
    /// Lags inside the window that entered the fit.
    pub lags: usize,
    pub slope_nm2_per_ps: f64,
    pub intercept_nm2: f64,
    /// D = slope / 4 (Eq. 3.7).
    pub d_1e7_cm2_s: f64,
    /// SD of the atoms' own D over √atoms; `None` for a single atom.
    pub standard_error_1e7_cm2_s: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowFit {
    pub from_ps: f64,
    pub to_ps: f64,
    /// `None` when fewer than two lags of the run fall in the window (a run too short).
    pub fit: Option<DiffusionFit>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeafletMsd {
    pub leaflet: Leaflet,
    pub atoms: usize,
    /// MSD at each lag of [`Msd::lag_ps`].
    pub msd_nm2: Vec<f64>,
    pub fits: Vec<WindowFit>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Msd {
    pub group: String,
    pub time_step_ps: f64,
    /// Lags 0, Δt, 2Δt, …, up to the maximum lag or (frames − 1) Δt, whichever is shorter.
    pub lag_ps: Vec<f64>,
    /// The leaflets that have tracked atoms, upper first.
    pub leaflets: Vec<LeafletMsd>,
    pub frames: usize,
    /// The longest lag computed when the run is long enough: the end of the longest fit window.
    pub max_lag_ps: f64,
    /// How the MSD is averaged, in words.
    pub conventions: Vec<String>,
}

impl LateralMsd {
    /// The MSD of `atoms` (the group called `group`; each atom must belong to a lipid), with D
    /// fitted over each lag window (from, to) in ps, at lags up to the end of the longest window
    /// ([`DEFAULT_MAX_LAG_PS`] without one).
    pub fn new(group: &str, atoms: Vec<usize>, fit_windows_ps: Vec<(f64, f64)>) -> Self {
        let max_lag_ps = fit_windows_ps
            .iter()
            .map(|&(_, to)| to)
            .reduce(f64::max)
            .unwrap_or(DEFAULT_MAX_LAG_PS);
        Self {
            group: group.to_string(),
            atoms,
            fit_windows_ps,
            max_lag_ps,
            lipid_of_atom: Vec::new(),
            lipid_atoms: Vec::new(),
            lipid_mass: Vec::new(),
            state: None,
        }
    }

    fn lipid_centres(&self, frame: &BilayerFrame) -> Vec<[f64; 2]> {
        self.lipid_atoms
            .iter()
            .zip(&self.lipid_mass)
            .map(|(atoms, &mass)| {
                let (mut x, mut y) = (0.0, 0.0);
                for &(a, m) in atoms {
                    x += m * frame.positions_nm[a][0];
                    y += m * frame.positions_nm[a][1];
                }
                [x / mass, y / mass]
            })
            .collect()
    }
}

impl Observable for LateralMsd {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        system.check_group(&format!("MSD group {:?}", self.group), &self.atoms)?;
        if self.atoms.is_empty() {
            return Err(AnalysisError::Topology(format!(
                "MSD group {:?} is empty",
                self.group
            )));
        }
        for &(from, to) in &self.fit_windows_ps {
            if !(from.is_finite() && to.is_finite() && from >= 0.0 && to > from) {
                return Err(AnalysisError::Parameter(format!(
                    "MSD fit window {from}–{to} ps: needs 0 ≤ from < to"
                )));
            }
        }
        self.lipid_of_atom = self
            .atoms
            .iter()
            .map(|&a| {
                system.lipid_of_atom(a).ok_or_else(|| {
                    AnalysisError::Topology(format!(
                        "MSD group {:?}: atom {a} belongs to no lipid",
                        self.group
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
        let masses = system.masses_amu();
        self.lipid_atoms = system
            .lipids()
            .iter()
            .map(|l| l.atoms.clone().map(|a| (a, masses[a])).collect())
            .collect();
        self.lipid_mass = self
            .lipid_atoms
            .iter()
            .map(|atoms: &Vec<(usize, f64)>| atoms.iter().map(|&(_, m)| m).sum())
            .collect();
        self.state = None;
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let atoms_xy: Vec<[f64; 2]> = self
            .atoms
            .iter()
            .map(|&a| [frame.positions_nm[a][0], frame.positions_nm[a][1]])
            .collect();
        let lipids_xy = self.lipid_centres(frame);
        let Some(state) = self.state.as_mut() else {
            self.state = Some(Tracking {
                leaflet_of_lipid: frame.leaflets.clone(),
                clock: FrameClock::start(frame),
                atoms: Unwrapped::new(atoms_xy),
                lipids: Unwrapped::new(lipids_xy),
                msd: WindowedMsd::new(self.atoms.len(), self.max_lag_ps),
            });
            self.record();
            return Ok(());
        };
        state.clock.tick(frame, "MSD")?;
        state.atoms.step(atoms_xy, frame.box_nm);
        state.lipids.step(lipids_xy, frame.box_nm);
        self.record();
        Ok(())
    }
}

impl LateralMsd {
    /// Adds the drift-corrected unwrapped positions of the tracked atoms to the MSD.
    fn record(&mut self) {
        let state = self
            .state
            .as_mut()
            .expect("tracking starts at the first frame");
        // Each leaflet's centre of mass: [upper, lower] of (Σ m x, Σ m y, Σ m).
        let mut centre = [[0.0; 3]; 2];
        for ((xy, &mass), leaflet) in state
            .lipids
            .positions()
            .iter()
            .zip(&self.lipid_mass)
            .zip(&state.leaflet_of_lipid)
        {
            let c = &mut centre[(*leaflet == Leaflet::Lower) as usize];
            c[0] += mass * xy[0];
            c[1] += mass * xy[1];
            c[2] += mass;
        }
        let corrected: Vec<[f64; 2]> = self
            .lipid_of_atom
            .iter()
            .zip(state.atoms.positions())
            .map(|(&lipid, xy)| {
                let c = centre[(state.leaflet_of_lipid[lipid] == Leaflet::Lower) as usize];
                [xy[0] - c[0] / c[2], xy[1] - c[1] / c[2]]
            })
            .collect();
        state.msd.push(corrected, state.clock.time_step_ps());
    }

    fn conventions(&self) -> Vec<String> {
        vec![
            format!(
                "lateral MSD averaged over every time origin of the run and the leaflet's atoms, \
                 lags up to {} ps (the end of the longest fit window; 50 ns without one), \
                 summed directly in a window of the last frames (EinsteinMSD's average, equal \
                 to its FFT to round-off; gmx msd with -trestart one frame, -maxtau {} ps)",
                self.max_lag_ps, self.max_lag_ps
            ),
            "x, y unwrapped by minimum-image steps between frames, minus the lateral centre of \
             mass of the atom's leaflet (its lipids, first-frame leaflets)"
                .into(),
            "D = slope / 4 of a least-squares line with intercept over each lag window; its \
             standard error is the SD of the atoms' own D over √atoms"
                .into(),
        ]
    }
}

impl Conclude for LateralMsd {
    type Output = Msd;

    fn conclude(&self) -> Result<Msd, AnalysisError> {
        let got = self.state.as_ref().map_or(0, |s| s.clock.frames());
        let Some(state) = self.state.as_ref().filter(|s| s.clock.frames() >= 2) else {
            return Err(AnalysisError::NotEnoughFrames { needed: 2, got });
        };
        let n = state.clock.frames();
        let dt = state.clock.time_step_ps().unwrap_or(0.0);
        let lag_count = state.msd.lags();
        let lag_ps: Vec<f64> = (0..lag_count).map(|m| m as f64 * dt).collect();
        let per_atom: Vec<Vec<f64>> = (0..self.atoms.len())
            .map(|a| state.msd.particle_msd_nm2(a))
            .collect();
        let mut leaflets = Vec::new();
        for leaflet in [Leaflet::Upper, Leaflet::Lower] {
            let members: Vec<&Vec<f64>> = per_atom
                .iter()
                .zip(&self.lipid_of_atom)
                .filter(|(_, l)| state.leaflet_of_lipid[**l] == leaflet)
                .map(|(msd, _)| msd)
                .collect();
            if members.is_empty() {
                continue;
            }
            let count = members.len() as f64;
            let mut msd_nm2 = vec![0.0; lag_count];
            for curve in &members {
                msd_nm2
                    .iter_mut()
                    .zip(curve.iter())
                    .for_each(|(a, b)| *a += b / count);
            }
            let fits = self
                .fit_windows_ps
                .iter()
                .map(|&(from_ps, to_ps)| {
                    let lags: Vec<usize> = (0..lag_count)
                        .filter(|&m| lag_ps[m] >= from_ps && lag_ps[m] <= to_ps)
                        .collect();
                    let t: Vec<f64> = lags.iter().map(|&m| lag_ps[m]).collect();
                    let curve: Vec<f64> = lags.iter().map(|&m| msd_nm2[m]).collect();
                    let fit = linear_fit(&t, &curve).map(|(slope, intercept)| {
                        let d_of = |slope: f64| 0.25 * slope * E7_CM2_S_PER_NM2_PS;
                        let atom_d: Vec<f64> = members
                            .iter()
                            .filter_map(|c| {
                                let y: Vec<f64> = lags.iter().map(|&m| c[m]).collect();
                                linear_fit(&t, &y).map(|(s, _)| d_of(s))
                            })
                            .collect();
                        let mean = atom_d.iter().sum::<f64>() / atom_d.len() as f64;
                        let standard_error = (atom_d.len() > 1).then(|| {
                            let variance = atom_d.iter().map(|d| (d - mean).powi(2)).sum::<f64>()
                                / (atom_d.len() - 1) as f64;
                            (variance / atom_d.len() as f64).sqrt()
                        });
                        DiffusionFit {
                            lags: lags.len(),
                            slope_nm2_per_ps: slope,
                            intercept_nm2: intercept,
                            d_1e7_cm2_s: d_of(slope),
                            standard_error_1e7_cm2_s: standard_error,
                        }
                    });
                    WindowFit {
                        from_ps,
                        to_ps,
                        fit,
                    }
                })
                .collect();
            leaflets.push(LeafletMsd {
                leaflet,
                atoms: members.len(),
                msd_nm2,
                fits,
            });
        }
        Ok(Msd {
            group: self.group.clone(),
            time_step_ps: dt,
            lag_ps,
            leaflets,
            frames: n,
            max_lag_ps: self.max_lag_ps,
            conventions: self.conventions(),
        })
    }
}
