//! The window-averaged mean square displacement over every time origin, for lags up to a
//! maximum, in one streaming pass: shared by the lateral lipid MSD ([`crate::msd`]) and the 3-D
//! water MSD ([`crate::water_diffusion`]).
//!
//! For the positions r₀ … r_{n−1} of a particle (unwrapped, one per equally spaced frame),
//!
//! MSD(m) = 1/(n − m) Σ_{k=0}^{n−m−1} |r_{k+m} − r_k|²,  m = 0 … min(n − 1, M),
//!
//! averaged over every time origin k of the run, as MDAnalysis `EinsteinMSD` averages (with or
//! without `fft`), for lags up to a maximum M: GROMACS `gmx msd` with restarts every frame
//! (`-trestart` = Δt) and `-maxtau` = M Δt. Lags beyond M are not computed. M is given in ps
//! and becomes ⌊M_ps / Δt⌋ frames (at least 1) once the second frame gives Δt.
//!
//! At frame t, each lag m ≤ M gains its one new origin t − m: a ring of the last M frames of
//! positions and a running sum of squared displacements per (lag, particle). Memory and work per
//! frame are O(particles × M) and do not grow with the run once it is M frames long. The sums
//! are direct, without the S1 − 2 S2 cancellation of the FFT algorithm (Calandrini et al.,
//! Collection SFN 12, 201 (2011), MDAnalysis's `fft=True`), which needs each particle's whole
//! series; the two agree to round-off at every lag ≤ M (the tests keep the FFT as the
//! reference). No FFT path is kept for short runs: a run of at most M + 1 frames gets every lag
//! from the same sums. The sums run in parallel over lags, each lag's row its own, so the result
//! does not depend on the number of threads.

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

use rayon::prelude::*;

/// Squared displacements per parallel task, at least (lags × particles).
const WORK_PER_TASK: usize = 8192;

/// The running window-averaged MSD of `particles` particles in `D` dimensions, positions kept
/// as `T` (f64, or f32 where memory counts).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound(serialize = "T: Serialize", deserialize = "T: Deserialize<'de> + Copy"))]
pub struct WindowedMsd<T, const D: usize> {
    particles: usize,
    max_lag_ps: f64,
    /// M in frames, known from the second frame on.
    max_lag_frames: Option<usize>,
    frames: usize,
    /// The positions of the last min(frames, M) frames, oldest first.
    #[serde(with = "crate::flat_points::frames")]
    recent: VecDeque<Vec<[T; D]>>,
    /// Σ over the origins so far of |r(k + m) − r(k)|², at (m − 1) · particles + particle.
    squared_displacement_sums_nm2: Vec<f64>,
}

/// M in frames: the lags m with m Δt ≤ `max_lag_ps` (to 10⁻⁴ Δt, the spacing frames are held
/// to), at least one.
pub fn max_lag_frames(max_lag_ps: f64, time_step_ps: f64) -> usize {
    ((max_lag_ps / time_step_ps + 1e-4).floor() as usize).max(1)
}

impl<T: Copy + Into<f64> + Send + Sync, const D: usize> WindowedMsd<T, D> {
    /// For `particles` particles, lags up to `max_lag_ps`.
    pub fn new(particles: usize, max_lag_ps: f64) -> Self {
        Self {
            particles,
            max_lag_ps,
            max_lag_frames: None,
            frames: 0,
            recent: VecDeque::new(),
            squared_displacement_sums_nm2: Vec::new(),
        }
    }

    /// Adds the next frame's positions (one per particle, in order); `time_step_ps` is the
    /// frame spacing, `None` at the first frame.
    pub fn push(&mut self, positions: Vec<[T; D]>, time_step_ps: Option<f64>) {
        assert_eq!(positions.len(), self.particles, "one position per particle");
        if let (None, Some(dt)) = (self.max_lag_frames, time_step_ps) {
            self.max_lag_frames = Some(max_lag_frames(self.max_lag_ps, dt));
        }
        let particles = self.particles.max(1);
        // Lags 1 … reached each gain the origin `reached − m` frames back in `recent`.
        let reached = self.recent.len();
        self.squared_displacement_sums_nm2
            .resize(reached * self.particles, 0.0);
        let recent = &self.recent;
        self.squared_displacement_sums_nm2
            .par_chunks_mut(particles)
            .enumerate()
            .with_min_len((WORK_PER_TASK / particles).max(1))
            .for_each(|(lag_index, sums)| {
                let then = &recent[reached - 1 - lag_index];
                for ((sum, now), then) in sums.iter_mut().zip(&positions).zip(then) {
                    *sum += squared_distance_nm2(now, then);
                }
            });
        let full = self
            .max_lag_frames
            .is_some_and(|lags| self.recent.len() >= lags);
        if full {
            self.recent.pop_front();
        }
        self.recent.push_back(positions);
        self.frames += 1;
    }

    pub fn frames(&self) -> usize {
        self.frames
    }

    /// M in frames; `None` before the second frame.
    pub fn max_lag_frames(&self) -> Option<usize> {
        self.max_lag_frames
    }

    /// The lags computed, 0 … min(frames − 1, M): how many.
    pub fn lags(&self) -> usize {
        self.max_lag_frames
            .map_or(self.frames, |lags| self.frames.min(lags + 1))
    }

    /// MSD(m) of one particle at every lag computed, nm² (0 at lag 0).
    pub fn particle_msd_nm2(&self, particle: usize) -> Vec<f64> {
        (0..self.lags())
            .map(|m| {
                if m == 0 {
                    0.0
                } else {
                    self.squared_displacement_sums_nm2[(m - 1) * self.particles + particle]
                        / (self.frames - m) as f64
                }
            })
            .collect()
    }
}

#[inline]
fn squared_distance_nm2<T: Copy + Into<f64>, const D: usize>(a: &[T; D], b: &[T; D]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = x.into() - y.into();
            d * d
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    use super::*;
    use crate::msd_fft::MsdFft;

    /// Every particle's MSD at every lag of the run by the FFT algorithm (all origins).
    fn fft_reference<T: Copy + Into<f64>, const D: usize>(series: &[Vec<[T; D]>]) -> Vec<Vec<f64>> {
        let n = series.len();
        let plan = MsdFft::new(n);
        let mut buffers = plan.buffers();
        (0..series[0].len())
            .map(|p| {
                let mut msd = vec![0.0; n];
                for d in 0..D {
                    let axis: Vec<f64> = series.iter().map(|frame| frame[p][d].into()).collect();
                    plan.add(&axis, &mut buffers, &mut msd);
                }
                msd
            })
            .collect()
    }

    fn windowed<T: Copy + Into<f64> + Send + Sync, const D: usize>(
        series: &[Vec<[T; D]>],
        max_lag_ps: f64,
        dt_ps: f64,
    ) -> WindowedMsd<T, D> {
        let mut msd = WindowedMsd::new(series[0].len(), max_lag_ps);
        for (f, frame) in series.iter().enumerate() {
            msd.push(frame.clone(), (f > 0).then_some(dt_ps));
        }
        msd
    }

    /// The windowed MSD equals the FFT's at every lag ≤ M, to `relative` of the MSD (plus
    /// `absolute_nm2`), for an M shorter than the run and one longer.
    fn assert_matches_fft<T: Copy + Into<f64> + Send + Sync, const D: usize>(
        series: &[Vec<[T; D]>],
        relative: f64,
        absolute_nm2: f64,
    ) {
        let n = series.len();
        let reference = fft_reference(series);
        let dt = 0.5;
        for max_lag in [7, n - 1, 3 * n] {
            let msd = windowed(series, max_lag as f64 * dt, dt);
            assert_eq!(msd.max_lag_frames(), Some(max_lag));
            assert_eq!(msd.lags(), (max_lag + 1).min(n));
            for (p, fft) in reference.iter().enumerate() {
                let ours = msd.particle_msd_nm2(p);
                for (m, (&a, &b)) in ours.iter().zip(fft).enumerate() {
                    assert!(
                        (a - b).abs() <= relative * b.abs() + absolute_nm2,
                        "M {max_lag}, particle {p}, lag {m}: {a} vs FFT {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_random_walk_has_the_fft_msd_at_every_lag_up_to_the_maximum() {
        let mut rng = StdRng::seed_from_u64(7);
        let mut walkers = [[1.0f64, 2.0]; 5];
        let series: Vec<Vec<[f64; 2]>> = (0..60)
            .map(|_| {
                for w in &mut walkers {
                    for x in w.iter_mut() {
                        *x += rng.random_range(-0.1..0.1);
                    }
                }
                walkers.to_vec()
            })
            .collect();
        assert_matches_fft(&series, 1e-9, 1e-13);
        // In 3-D, kept as f32 as the water MSD keeps it: the FFT of the same f32 values.
        let mut waters = [[3.0f32, -1.0, 7.5]; 4];
        let series: Vec<Vec<[f32; 3]>> = (0..45)
            .map(|_| {
                for w in &mut waters {
                    for x in w.iter_mut() {
                        *x += rng.random_range(-0.2f32..0.2);
                    }
                }
                waters.to_vec()
            })
            .collect();
        assert_matches_fft(&series, 1e-9, 1e-11);
    }

    #[test]
    fn ballistic_motion_has_msd_v_squared_tau_squared() {
        // r(t) = r₀ + v t at Δt = 0.25 ps: MSD(m) = |v|² (m Δt)² at every origin.
        let (dt, v) = (0.25, [0.3, -0.4]);
        let series: Vec<Vec<[f64; 2]>> = (0..40)
            .map(|f| {
                let t = f as f64 * dt;
                vec![[1.0 + v[0] * t, 2.0 + v[1] * t], [5.0 - v[0] * t, v[1] * t]]
            })
            .collect();
        let msd = windowed(&series, 3.0, dt);
        assert_eq!(msd.lags(), 13);
        for p in 0..2 {
            for (m, value) in msd.particle_msd_nm2(p).into_iter().enumerate() {
                let exact = 0.25 * (m as f64 * dt).powi(2);
                assert!((value - exact).abs() < 1e-14, "lag {m}: {value} vs {exact}");
            }
        }
        assert_matches_fft(&series, 1e-9, 1e-13);
    }

    #[test]
    fn the_window_keeps_m_frames_and_the_lag_count_follows_the_run() {
        let mut msd = WindowedMsd::<f64, 1>::new(1, 2.0);
        assert_eq!(msd.lags(), 0);
        msd.push(vec![[0.0]], None);
        assert_eq!((msd.lags(), msd.max_lag_frames()), (1, None));
        for f in 1..10 {
            msd.push(vec![[f as f64]], Some(0.5));
            assert!(msd.recent.len() <= 4);
        }
        assert_eq!((msd.lags(), msd.max_lag_frames()), (5, Some(4)));
        assert_eq!(msd.particle_msd_nm2(0), vec![0.0, 1.0, 4.0, 9.0, 16.0]);
        assert_eq!(max_lag_frames(0.4, 0.02), 20);
        assert_eq!(max_lag_frames(0.01, 0.02), 1);
    }
}
