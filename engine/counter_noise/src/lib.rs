//! Counter-based Gaussian noise: the random force on particle i at step n is a pure function of
//! (seed, i, n), so a trajectory is bitwise the same on any number of threads and after a resume.
//!
//! The key (seed, particle, step) is mixed by SplitMix64 finalisers into the state of a short
//! SplitMix64 stream, which feeds rand_distr's ziggurat `StandardNormal` (a handful of draws per
//! particle-step). A per-particle ChaCha stream with `set_word_pos` gives the same guarantee but
//! costs more than the whole force evaluation.

use rand_core::{Infallible, TryRng};
use rand_distr::{Distribution, StandardNormal};

#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^ (z >> 31)
}

const GOLDEN: u64 = 0x9e3779b97f4a7c15;

/// A SplitMix64 stream keyed by (seed, particle, step).
pub struct NoiseStream {
    state: u64,
}

impl NoiseStream {
    #[inline(always)]
    pub fn new(seed: u64, particle: u64, step: u64) -> Self {
        let key =
            mix(seed
                ^ mix(particle.wrapping_mul(GOLDEN) ^ mix(step.wrapping_add(0x632be59bd9b4e019))));
        NoiseStream { state: key }
    }

    /// Three independent standard normal deviates.
    #[inline(always)]
    pub fn gaussian3(&mut self) -> [f64; 3] {
        [
            StandardNormal.sample(self),
            StandardNormal.sample(self),
            StandardNormal.sample(self),
        ]
    }
}

impl TryRng for NoiseStream {
    type Error = Infallible;

    #[inline(always)]
    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        Ok((self.try_next_u64()? >> 32) as u32)
    }

    #[inline(always)]
    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        self.state = self.state.wrapping_add(GOLDEN);
        Ok(mix(self.state))
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        for chunk in dst.chunks_mut(8) {
            let v = self.try_next_u64()?.to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_and_independence() {
        let n = 200_000;
        let (mut sum, mut sum2, mut cross) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let g = NoiseStream::new(7, i % 1000, i / 1000).gaussian3();
            sum += g[0];
            sum2 += g[0] * g[0];
            cross += g[0] * g[1];
        }
        let n = n as f64;
        assert!((sum / n).abs() < 0.01);
        assert!((sum2 / n - 1.0).abs() < 0.01);
        assert!((cross / n).abs() < 0.01);
        // Same key, same numbers; neighbouring keys differ.
        assert_eq!(
            NoiseStream::new(1, 2, 3).gaussian3(),
            NoiseStream::new(1, 2, 3).gaussian3()
        );
        assert_ne!(
            NoiseStream::new(1, 2, 3).gaussian3(),
            NoiseStream::new(1, 3, 3).gaussian3()
        );
        assert_ne!(
            NoiseStream::new(1, 2, 3).gaussian3(),
            NoiseStream::new(1, 2, 4).gaussian3()
        );
    }
}
