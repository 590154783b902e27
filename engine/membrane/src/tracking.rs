//! Following particles through a trajectory, for the time-dependent observables (the lateral
//! lipid MSD, the water layers, the water self-diffusion): frames equally spaced in time,
//! positions unwrapped across the periodic boundaries, and the drift of the system's centre of
//! mass.
//!
//! Unwrapping adds each frame's minimum-image displacement from the previous frame, so frames
//! must be close enough that no particle moves half a box edge between two of them (water at
//! 300 K moves about 0.4 nm in 5 ps, the thesis's output interval, against half-edges of 3 nm
//! and more); for NPT boxes this is the simple scheme, not the box-rescaling-aware one of
//! von Bülow et al. 2020. The frames of a pass ([`crate::frame`]) shift each molecule by box
//! vectors and measure z from the bilayer centre of the frame; minimum-image steps undo the
//! shifts, and differences of unwrapped positions within one frame (a particle against the
//! centre of mass) cancel the recentring along z.

use crate::conventions::wrap_centred;
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::system::BilayerSystem;
use serde::{Deserialize, Serialize};

/// Checks that frames come equally spaced in increasing time: the time step is the interval
/// between the first two frames, and frame k must be at t₀ + k Δt within 10⁻⁴ Δt.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrameClock {
    first_time_ps: f64,
    time_step_ps: Option<f64>,
    frames: usize,
}

impl FrameClock {
    /// A clock started at `frame`, the first frame.
    pub fn start(frame: &BilayerFrame) -> Self {
        Self {
            first_time_ps: frame.time_ps,
            time_step_ps: None,
            frames: 1,
        }
    }

    /// Counts the next frame; an error names it when it is not at the next time step.
    /// `observable` names who needs the spacing, for the message.
    pub fn tick(&mut self, frame: &BilayerFrame, observable: &str) -> Result<(), AnalysisError> {
        let elapsed = frame.time_ps - self.first_time_ps;
        let step = *self.time_step_ps.get_or_insert(elapsed);
        let expected = self.frames as f64 * step;
        if step.is_nan() || step <= 0.0 || (elapsed - expected).abs() > 1e-4 * step {
            return Err(AnalysisError::Frame {
                index: frame.index,
                reason: format!(
                    "{observable} needs equally spaced frames in increasing time: t = {} ps, \
                     expected {} ps",
                    frame.time_ps,
                    self.first_time_ps + expected
                ),
            });
        }
        self.frames += 1;
        Ok(())
    }

    /// Frames counted, the first included.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Δt; `None` before the second frame.
    pub fn time_step_ps(&self) -> Option<f64> {
        self.time_step_ps
    }
}

/// Points followed across the periodic boundaries in their first `D` coordinates (2: x, y; 3:
/// x, y, z), each moved by the minimum image of its step from the previous frame.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Unwrapped<const D: usize> {
    #[serde(with = "crate::flat_points")]
    previous: Vec<[f64; D]>,
    #[serde(with = "crate::flat_points")]
    unwrapped: Vec<[f64; D]>,
}

impl<const D: usize> Unwrapped<D> {
    /// Starts at the positions of the first frame.
    pub fn new(positions: impl IntoIterator<Item = [f64; D]>) -> Self {
        let previous: Vec<[f64; D]> = positions.into_iter().collect();
        Self {
            unwrapped: previous.clone(),
            previous,
        }
    }

    /// Moves every point by the minimum image of its step to `now` (in the same order).
    pub fn step(&mut self, now: impl IntoIterator<Item = [f64; D]>, box_nm: [f64; 3]) {
        for ((u, p), now) in self.unwrapped.iter_mut().zip(&mut self.previous).zip(now) {
            for d in 0..D {
                u[d] += wrap_centred(now[d] - p[d], box_nm[d]);
            }
            *p = now;
        }
    }

    pub fn positions(&self) -> &[[f64; D]] {
        &self.unwrapped
    }
}

/// The first `D` coordinates of an atom in a frame.
#[inline]
pub fn coordinates<const D: usize>(frame: &BilayerFrame, atom: usize) -> [f64; D] {
    std::array::from_fn(|d| frame.positions_nm[atom][d])
}

/// The centre of mass of every atom of the system, unwrapped atom by atom: subtracting it from
/// unwrapped positions removes the drift of the whole system (and, along z, the frame's
/// recentring on the bilayer).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CentreOfMassDrift<const D: usize> {
    masses_amu: Vec<f64>,
    total_mass_amu: f64,
    atoms: Option<Unwrapped<D>>,
}

impl<const D: usize> CentreOfMassDrift<D> {
    /// The centre of mass of the system's atoms with their masses.
    pub fn new(system: &BilayerSystem) -> Self {
        let masses_amu = system.masses_amu().to_vec();
        Self {
            total_mass_amu: masses_amu.iter().sum(),
            masses_amu,
            atoms: None,
        }
    }

    /// Follows the atoms to `frame`; the first call starts them there.
    pub fn follow(&mut self, frame: &BilayerFrame) {
        let now = (0..self.masses_amu.len()).map(|a| coordinates(frame, a));
        match self.atoms.as_mut() {
            Some(atoms) => atoms.step(now, frame.box_nm),
            None => self.atoms = Some(Unwrapped::new(now)),
        }
    }

    /// The unwrapped centre of mass at the last frame followed (0 before the first).
    pub fn centre_nm(&self) -> [f64; D] {
        let mut sum = [0.0; D];
        let Some(atoms) = &self.atoms else {
            return sum;
        };
        for (p, &m) in atoms.positions().iter().zip(&self.masses_amu) {
            for d in 0..D {
                sum[d] += m * p[d];
            }
        }
        sum.map(|s| s / self.total_mass_amu)
    }
}
