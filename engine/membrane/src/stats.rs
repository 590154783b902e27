//! Statistics the observables share: streaming mean and SD, block-averaged standard errors,
//! least-squares lines and Gaussians.

use serde::{Deserialize, Serialize};

/// Streaming mean and variance (Welford), O(1) memory.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunningStats {
    count: u64,
    mean: f64,
    sum_squared_deviations: f64,
}

impl RunningStats {
    pub fn add(&mut self, x: f64) {
        self.count += 1;
        let delta = x - self.mean;
        self.mean += delta / self.count as f64;
        self.sum_squared_deviations += delta * (x - self.mean);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// The mean; 0 before any value.
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// The standard deviation with 1/N (NumPy's default `ddof = 0`); 0 for fewer than 2 values.
    pub fn population_sd(&self) -> f64 {
        if self.count < 2 {
            0.0
        } else {
            (self.sum_squared_deviations / self.count as f64).sqrt()
        }
    }
}

/// A time average with its block-averaged standard error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockEstimate {
    /// The mean over all frames.
    pub mean: f64,
    /// The standard deviation over frames (1/N).
    pub sd: f64,
    /// The standard error of the mean from blocks of `block_frames` frames; `None` with fewer
    /// than [`MIN_BLOCKS`] frames.
    pub standard_error: Option<f64>,
    pub block_frames: usize,
    pub blocks: usize,
    /// Whether the standard error reached its plateau; `false` means the run is too short
    /// for the correlation time and the error is a lower bound.
    pub converged: bool,
    pub frames: usize,
}

/// The fewest blocks a standard error is estimated from.
pub const MIN_BLOCKS: u64 = 4;

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct BlockLevel {
    stats: RunningStats,
    pending: Option<f64>,
}

/// Flyvbjerg–Petersen blocking (J. Chem. Phys. 91, 461 (1989)), streamed: level k holds the
/// means of consecutive blocks of 2^k frames, so memory is O(log frames). The standard error at
/// level k is √(var_k / (n_k − 1)) with its own uncertainty √(1 / (2 (n_k − 1))) relative; the
/// estimate reported is the first level whose next level does not exceed it by more than that
/// uncertainty (the plateau), among levels with at least [`MIN_BLOCKS`] blocks. Without a
/// plateau the largest estimate (the last level with enough blocks) is reported, marked not
/// converged. A tail shorter than a block is left out of that level.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct BlockAverage {
    levels: Vec<BlockLevel>,
}

impl BlockAverage {
    pub fn add(&mut self, mut x: f64) {
        let mut level = 0;
        loop {
            if self.levels.len() == level {
                self.levels.push(BlockLevel::default());
            }
            let slot = &mut self.levels[level];
            slot.stats.add(x);
            match slot.pending.take() {
                None => {
                    slot.pending = Some(x);
                    return;
                }
                Some(previous) => {
                    x = 0.5 * (previous + x);
                    level += 1;
                }
            }
        }
    }

    pub fn frames(&self) -> usize {
        self.levels.first().map_or(0, |l| l.stats.count() as usize)
    }

    pub fn estimate(&self) -> BlockEstimate {
        let all = self.levels.first().map(|l| l.stats).unwrap_or_default();
        let standard_error = |s: &RunningStats| {
            let n = s.count() as f64;
            let variance = s.population_sd().powi(2);
            (
                (variance / (n - 1.0)).sqrt(),
                (1.0 / (2.0 * (n - 1.0))).sqrt(),
            )
        };
        let usable: Vec<(usize, &BlockLevel)> = self
            .levels
            .iter()
            .enumerate()
            .filter(|(_, l)| l.stats.count() >= MIN_BLOCKS)
            .collect();
        let mut chosen = None;
        for pair in usable.windows(2) {
            let (k, level) = pair[0];
            let (error, relative) = standard_error(&level.stats);
            let (next, _) = standard_error(&pair[1].1.stats);
            if next <= error * (1.0 + relative) {
                chosen = Some((k, error, true));
                break;
            }
        }
        if chosen.is_none()
            && let Some(&(k, level)) = usable.last()
        {
            chosen = Some((k, standard_error(&level.stats).0, false));
        }
        let (block_frames, blocks, standard_error, converged) = match chosen {
            Some((k, error, converged)) => (
                1usize << k,
                self.levels[k].stats.count() as usize,
                Some(error),
                converged,
            ),
            None => (1, all.count() as usize, None, false),
        };
        BlockEstimate {
            mean: all.mean(),
            sd: all.population_sd(),
            standard_error,
            block_frames,
            blocks,
            converged,
            frames: all.count() as usize,
        }
    }
}

/// Least-squares line y = slope · x + intercept; `None` for fewer than two distinct x.
pub fn linear_fit(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    let n = x.len().min(y.len());
    if n < 2 {
        return None;
    }
    let mean_x = x[..n].iter().sum::<f64>() / n as f64;
    let mean_y = y[..n].iter().sum::<f64>() / n as f64;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (xi, yi) in x[..n].iter().zip(&y[..n]) {
        sxx += (xi - mean_x) * (xi - mean_x);
        sxy += (xi - mean_x) * (yi - mean_y);
    }
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    Some((slope, mean_y - slope * mean_x))
}

/// A fitted Gaussian a · exp(−(x − μ)² / 2σ²).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GaussianFit {
    pub amplitude: f64,
    pub mean: f64,
    pub sigma: f64,
    /// Full width at half maximum, 2 √(2 ln 2) σ.
    pub fwhm: f64,
}

/// 2 √(2 ln 2): FWHM / σ of a Gaussian.
pub const FWHM_PER_SIGMA: f64 = 2.354_820_045_030_949_3;

fn gaussian_terms(p: [f64; 3], x: f64) -> (f64, [f64; 3]) {
    let [a, mu, sigma] = p;
    let u = (x - mu) / sigma;
    let e = (-0.5 * u * u).exp();
    (a * e, [e, a * e * u / sigma, a * e * u * u / sigma])
}

fn sum_squared_residuals(p: [f64; 3], x: &[f64], y: &[f64]) -> f64 {
    x.iter()
        .zip(y)
        .map(|(&xi, &yi)| (yi - gaussian_terms(p, xi).0).powi(2))
        .sum()
}

/// Solves the 3 × 3 system m · v = b by Gaussian elimination with partial pivoting.
fn solve3(mut m: [[f64; 3]; 3], mut b: [f64; 3]) -> Option<[f64; 3]> {
    for col in 0..3 {
        let pivot = (col..3).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[pivot][col].abs() < 1e-300 {
            return None;
        }
        m.swap(col, pivot);
        b.swap(col, pivot);
        let pivot_row = m[col];
        for row in col + 1..3 {
            let f = m[row][col] / pivot_row[col];
            for (x, p) in m[row][col..].iter_mut().zip(&pivot_row[col..]) {
                *x -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut v = [0.0; 3];
    for row in (0..3).rev() {
        let s: f64 = (row + 1..3).map(|k| m[row][k] * v[k]).sum();
        v[row] = (b[row] - s) / m[row][row];
    }
    Some(v)
}

/// Least-squares Gaussian through the points (x, y) (a histogram: bin centres and densities),
/// by Levenberg–Marquardt from the moments of y, as `scipy.optimize.curve_fit` would fit it.
/// `None` with fewer than three points above zero or when the fit does not give a finite,
/// positive width.
pub fn gaussian_fit(x: &[f64], y: &[f64]) -> Option<GaussianFit> {
    if y.iter().filter(|&&v| v > 0.0).count() < 3 {
        return None;
    }
    let total: f64 = y.iter().sum();
    let mean = x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>() / total;
    let variance = x
        .iter()
        .zip(y)
        .map(|(a, b)| b * (a - mean).powi(2))
        .sum::<f64>()
        / total;
    let peak = y.iter().copied().fold(0.0, f64::max);
    let mut p = [peak, mean, variance.sqrt().max(1e-12)];
    let mut cost = sum_squared_residuals(p, x, y);
    let mut lambda = 1e-3;
    for _ in 0..500 {
        let mut jtj = [[0.0; 3]; 3];
        let mut jtr = [0.0; 3];
        for (&xi, &yi) in x.iter().zip(y) {
            let (f, j) = gaussian_terms(p, xi);
            for r in 0..3 {
                jtr[r] += j[r] * (yi - f);
                for c in 0..3 {
                    jtj[r][c] += j[r] * j[c];
                }
            }
        }
        let mut damped = jtj;
        for (d, row) in damped.iter_mut().enumerate() {
            row[d] += lambda * jtj[d][d].max(1e-300);
        }
        let Some(step) = solve3(damped, jtr) else {
            break;
        };
        let trial = [p[0] + step[0], p[1] + step[1], p[2] + step[2]];
        let trial_cost = sum_squared_residuals(trial, x, y);
        if trial_cost.is_finite() && trial_cost <= cost {
            let converged = cost - trial_cost <= 1e-15 * cost.max(1e-300);
            p = trial;
            cost = trial_cost;
            lambda = (lambda / 10.0).max(1e-12);
            if converged {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    let sigma = p[2].abs();
    (sigma.is_finite() && sigma > 0.0 && p[0].is_finite() && p[1].is_finite()).then_some(
        GaussianFit {
            amplitude: p[0],
            mean: p[1],
            sigma,
            fwhm: FWHM_PER_SIGMA * sigma,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welford_matches_the_two_pass_formulas() {
        let data = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        let mut s = RunningStats::default();
        data.iter().for_each(|&x| s.add(x));
        assert_eq!(s.mean(), 5.0);
        assert!((s.population_sd() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_gaussian_is_fitted_exactly() {
        let x: Vec<f64> = (0..60).map(|i| -3.0 + 0.1 * i as f64).collect();
        let y: Vec<f64> = x
            .iter()
            .map(|&v| 2.5 * (-0.5 * ((v - 0.3) / 0.7f64).powi(2)).exp())
            .collect();
        let fit = gaussian_fit(&x, &y).unwrap();
        assert!((fit.amplitude - 2.5).abs() < 1e-8, "{fit:?}");
        assert!((fit.mean - 0.3).abs() < 1e-8, "{fit:?}");
        assert!((fit.sigma - 0.7).abs() < 1e-8, "{fit:?}");
        assert!((fit.fwhm - 0.7 * 2.0 * (2.0 * 2f64.ln()).sqrt()).abs() < 1e-8);
        assert!(gaussian_fit(&x[..2], &y[..2]).is_none());
    }

    #[test]
    fn a_line_is_fitted_exactly() {
        let x = [0.0, 1.0, 2.0, 3.0];
        let y = [1.0, 3.0, 5.0, 7.0];
        assert_eq!(linear_fit(&x, &y), Some((2.0, 1.0)));
        assert_eq!(linear_fit(&x[..1], &y[..1]), None);
    }

    /// Uncorrelated data: the error is σ/√N at the first level. An AR(1) series with
    /// φ = 0.9: the error plateaus at σ √((1 + φ)/(1 − φ)) / √N.
    #[test]
    fn blocking_finds_the_error_of_correlated_data() {
        let mut state = 0x1234_5678_u64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        // Sums of 12 uniforms minus 6: near-normal, unit variance.
        let mut normal = move || (0..12).map(|_| uniform()).sum::<f64>() - 6.0;
        let n = 1 << 16;
        let mut white = BlockAverage::default();
        let mut red = BlockAverage::default();
        let phi: f64 = 0.9;
        let mut x = 0.0;
        for _ in 0..n {
            white.add(normal());
            x = phi * x + (1.0 - phi * phi).sqrt() * normal();
            red.add(x);
        }
        let expected = 1.0 / (n as f64).sqrt();
        let w = white.estimate();
        let se = w.standard_error.unwrap();
        assert!((se / expected - 1.0).abs() < 0.1, "{w:?}");
        let r = red.estimate();
        let expected_red = expected * ((1.0 + phi) / (1.0 - phi)).sqrt();
        let se = r.standard_error.unwrap();
        assert!(r.converged, "{r:?}");
        assert!(
            (se / expected_red - 1.0).abs() < 0.3,
            "{r:?} vs {expected_red}"
        );
        let mut one = BlockAverage::default();
        one.add(1.0);
        assert_eq!(one.estimate().standard_error, None);
    }
}
