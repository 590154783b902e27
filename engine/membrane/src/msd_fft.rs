//! The window-averaged mean square displacement of a whole series at every lag by FFT: the
//! reference the streaming [`crate::msd_window`] is tested against (it is not used in a pass: it
//! needs each particle's whole series, which grows with the run).
//!
//! For a series x₀ … x_{n−1} (one coordinate of one particle, unwrapped, one value per equally
//! spaced frame), MSD(m) = 1/(n − m) Σ_{k=0}^{n−m−1} (x_{k+m} − x_k)², averaged over every time
//! origin k. With S1(m) = 1/(n − m) Σ_k (x_{k+m}² + x_k²) and the autocorrelation
//! S2(m) = 1/(n − m) Σ_k x_{k+m} x_k, MSD(m) = S1(m) − 2 S2(m): S2 from a zero-padded real FFT
//! of length 2n (Wiener–Khinchin), S1 by its recursion, O(n log n) for all lags at once
//! (Calandrini et al., Collection SFN 12, 201 (2011); MDAnalysis `EinsteinMSD` with
//! `fft=True`). The mean of the series is subtracted first, which leaves the MSD unchanged and
//! keeps the cancellation in S1 − 2 S2 small.

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};

/// The FFT plans for series of one length, shared by every thread.
#[derive(Clone)]
pub struct MsdFft {
    frames: usize,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn ComplexToReal<f64>>,
}

/// Per-thread work space of [`MsdFft::add`].
#[derive(Clone, Debug)]
pub struct MsdFftBuffers {
    real: Vec<f64>,
    spectrum: Vec<Complex<f64>>,
    squares: Vec<f64>,
}

impl std::fmt::Debug for MsdFft {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MsdFft")
            .field("frames", &self.frames)
            .finish()
    }
}

impl MsdFft {
    /// Plans for series of `frames` values.
    pub fn new(frames: usize) -> Self {
        let mut planner = RealFftPlanner::<f64>::new();
        Self {
            frames,
            forward: planner.plan_fft_forward(2 * frames),
            inverse: planner.plan_fft_inverse(2 * frames),
        }
    }

    pub fn buffers(&self) -> MsdFftBuffers {
        MsdFftBuffers {
            real: self.forward.make_input_vec(),
            spectrum: self.forward.make_output_vec(),
            squares: vec![0.0; self.frames],
        }
    }

    /// Adds the MSD of the series `x` (`frames` values) at every lag 0 … frames − 1 to `msd`.
    pub fn add<T: Copy + Into<f64>>(&self, x: &[T], buffers: &mut MsdFftBuffers, msd: &mut [f64]) {
        let n = self.frames;
        assert!(
            x.len() == n && msd.len() == n,
            "series and MSD sized by the plan"
        );
        let mean = x.iter().map(|&v| v.into()).sum::<f64>() / n as f64;
        let MsdFftBuffers {
            real,
            spectrum,
            squares,
        } = buffers;
        real.fill(0.0);
        for ((r, s), &v) in real.iter_mut().zip(squares.iter_mut()).zip(x) {
            *r = v.into() - mean;
            *s = *r * *r;
        }
        self.forward
            .process(real, spectrum)
            .expect("buffers sized by the plan");
        for c in spectrum.iter_mut() {
            *c = Complex::new(c.norm_sqr(), 0.0);
        }
        self.inverse
            .process(spectrum, real)
            .expect("buffers sized by the plan");
        let scale = 1.0 / (2 * n) as f64;
        let mut q = 2.0 * squares.iter().sum::<f64>();
        for m in 0..n {
            if m > 0 {
                q -= squares[m - 1] + squares[n - m];
            }
            let pairs = (n - m) as f64;
            msd[m] += q / pairs - 2.0 * real[m] * scale / pairs;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The FFT algorithm against the direct double sum over time origins, for f64 and f32
    /// series.
    #[test]
    fn fft_msd_matches_the_direct_sum() {
        let x: Vec<f64> = (0..37)
            .map(|i| (i as f64 * 0.7).sin() * 3.0 + 0.1 * i as f64)
            .collect();
        let n = x.len();
        let plan = MsdFft::new(n);
        let mut buffers = plan.buffers();
        let mut msd = vec![0.0; n];
        plan.add(&x, &mut buffers, &mut msd);
        for (m, &value) in msd.iter().enumerate() {
            let direct =
                (0..n - m).map(|k| (x[k + m] - x[k]).powi(2)).sum::<f64>() / (n - m) as f64;
            assert!(
                (value - direct).abs() < 1e-9 * (1.0 + direct),
                "lag {m}: {value} vs {direct}"
            );
        }
        let single: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let mut from_single = vec![0.0; n];
        plan.add(&single, &mut buffers, &mut from_single);
        for (a, b) in msd.iter().zip(&from_single) {
            assert!((a - b).abs() < 1e-5 * (1.0 + a), "{a} vs {b}");
        }
    }
}
