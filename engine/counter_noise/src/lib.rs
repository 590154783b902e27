//! Counter-based Gaussian noise: the random force on particle i at step n is a pure function of
//! (seed, i, n), so a trajectory is bitwise the same on any number of threads and after a resume.
//!
//! The key (seed, particle, step) is mixed by SplitMix64 finalisers into the state of a short
//! SplitMix64 stream, which feeds rand_distr's ziggurat `StandardNormal` (a handful of draws per
//! particle-step). A per-particle ChaCha stream with `set_word_pos` gives the same guarantee but
//! costs more than the whole force evaluation.
//!
//! [`fill_gaussian3`] gives the triples of a list of particles at once, bit for bit what the
//! scalar stream gives, about twice as fast on AVX-512 (7 against 14 ns per particle).

mod ziggurat_x;

use rand_core::{Infallible, TryRng};
use rand_distr::{Distribution, StandardNormal};
use ziggurat_x::ZIG_NORM_X;

#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^ (z >> 31)
}

const GOLDEN: u64 = 0x9e3779b97f4a7c15;
const STEP_OFFSET: u64 = 0x632be59bd9b4e019;

/// The stream key of (seed, particle, step), with the step's own mix done once by the caller.
#[inline(always)]
fn key(seed: u64, particle: u64, mixed_step: u64) -> u64 {
    mix(seed ^ mix(particle.wrapping_mul(GOLDEN) ^ mixed_step))
}

/// A SplitMix64 stream keyed by (seed, particle, step).
pub struct NoiseStream {
    state: u64,
}

impl NoiseStream {
    #[inline(always)]
    pub fn new(seed: u64, particle: u64, step: u64) -> Self {
        NoiseStream {
            state: key(seed, particle, mix(step.wrapping_add(STEP_OFFSET))),
        }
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

    /// A uniform deviate in [0, 1): the top 53 bits of the next draw, scaled by 2⁻⁵³ (every
    /// value a multiple of 2⁻⁵³, as rand's `StandardUniform` for f64).
    #[inline(always)]
    pub fn uniform(&mut self) -> f64 {
        let Ok(bits) = self.try_next_u64();
        (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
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

/// `out[axis][k] = NoiseStream::new(seed, particles[k], step).gaussian3()[axis]` for every k of
/// the three slices, as long as `particles`, bit for bit.
///
/// rand_distr's ziggurat (ZIGNOR) turns one 64-bit draw into x = u · x_i, u in [−1, 1), and
/// returns it at once when |x| < x_(i+1), about 98.5 % of draws. On AVX-512 (which multiplies
/// 64-bit lanes) the particles go eight at a time: the first three draws of all eight streams in
/// vector lanes, the layer bounds by gathers; a lane keeps its three values when all three pass
/// that test, which is exactly what the scalar sampler returns; the other lanes (4.4 % of 2
/// million particle-steps) and the remainder of the slices are computed by the scalar stream.
/// Elsewhere every particle takes the scalar stream.
pub fn fill_gaussian3(seed: u64, particles: &[u32], step: u64, mut out: [&mut [f64]; 3]) {
    let n = particles.len();
    assert!(
        out.iter().all(|v| v.len() == n),
        "three slices as long as the particle list"
    );
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512dq")
    {
        // SAFETY: the CPU has the features the function is compiled for.
        done = unsafe { fill_batches_avx512(seed, particles, step, &mut out) };
    }
    for (k, &particle) in particles.iter().enumerate().skip(done) {
        store(
            &mut out,
            k,
            NoiseStream::new(seed, particle as u64, step).gaussian3(),
        );
    }
}

/// One particle's triple into the component slices at `k`.
#[inline(always)]
fn store(out: &mut [&mut [f64]; 3], k: usize, triple: [f64; 3]) {
    for (values, v) in out.iter_mut().zip(triple) {
        values[k] = v;
    }
}

/// Particles per vector batch.
#[cfg(target_arch = "x86_64")]
const BATCH: usize = 8;

/// The whole batches of [`fill_gaussian3`]; returns how many particles it filled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq")]
fn fill_batches_avx512(seed: u64, ids: &[u32], step: u64, out: &mut [&mut [f64]; 3]) -> usize {
    use std::arch::x86_64::*;
    let splat = |v: u64| _mm512_set1_epi64(v as i64);
    let mix8 = |z: __m512i| {
        let z = _mm512_mullo_epi64(
            _mm512_xor_si512(z, _mm512_srli_epi64::<30>(z)),
            splat(0xbf58476d1ce4e5b9),
        );
        let z = _mm512_mullo_epi64(
            _mm512_xor_si512(z, _mm512_srli_epi64::<27>(z)),
            splat(0x94d049bb133111eb),
        );
        _mm512_xor_si512(z, _mm512_srli_epi64::<31>(z))
    };
    let mixed_step = splat(mix(step.wrapping_add(STEP_OFFSET)));
    let batches = ids.len() / BATCH;
    // Lanes with a rejected draw, per block of batches: (batch, accepted-lane mask).
    const BLOCK: usize = 64;
    let mut rejected = [(0u32, 0u8); BLOCK];
    for block in (0..batches).step_by(BLOCK) {
        let mut rejected_count = 0;
        let end = (block + BLOCK).min(batches);
        // The keys of the block first, then the draws: two short dependency chains per batch
        // instead of one long one, so more batches overlap in the pipeline.
        let mut keys = [_mm512_setzero_si512(); BLOCK];
        for (b, key) in (block..end).zip(&mut keys) {
            // SAFETY: the batch's eight ids lie within `ids`.
            let particles = _mm512_cvtepu32_epi64(unsafe {
                _mm256_loadu_si256(ids.as_ptr().add(b * BATCH) as *const __m256i)
            });
            *key = mix8(_mm512_xor_si512(
                splat(seed),
                mix8(_mm512_xor_si512(
                    _mm512_mullo_epi64(particles, splat(GOLDEN)),
                    mixed_step,
                )),
            ));
        }
        for (b, &keys) in (block..end).zip(&keys) {
            let mut accepted: __mmask8 = 0xff;
            for (draw, values) in (1u64..).zip(out.iter_mut()) {
                let bits = mix8(_mm512_add_epi64(keys, splat(draw.wrapping_mul(GOLDEN))));
                let layer = _mm512_and_si512(bits, splat(0xff));
                // (bits >> 12) as the fraction of a double in [2, 4), shifted to [-1, 1): rand's
                // `into_float_with_exponent(1) - 3.0`.
                let u = _mm512_sub_pd(
                    _mm512_castsi512_pd(_mm512_or_si512(
                        _mm512_srli_epi64::<12>(bits),
                        splat(1024 << 52),
                    )),
                    _mm512_set1_pd(3.0),
                );
                // SAFETY: layer ≤ 255 and the table holds 257 entries; `values` holds the batch.
                unsafe {
                    let width = _mm512_i64gather_pd::<8>(layer, ZIG_NORM_X.as_ptr());
                    let next = _mm512_i64gather_pd::<8>(layer, ZIG_NORM_X.as_ptr().add(1));
                    let x = _mm512_mul_pd(u, width);
                    accepted &= _mm512_cmp_pd_mask::<_CMP_LT_OQ>(_mm512_abs_pd(x), next);
                    _mm512_storeu_pd(values.as_mut_ptr().add(b * BATCH), x);
                }
            }
            // Collected rejections, redone after the loop: a branch here would stall the pipeline
            // of independent batches at every mispredicted one.
            rejected[rejected_count] = (b as u32, accepted);
            rejected_count += usize::from(accepted != 0xff);
        }
        for &(b, accepted) in &rejected[..rejected_count] {
            for k in (0..BATCH).filter(|k| accepted & (1 << k) == 0) {
                let slot = b as usize * BATCH + k;
                let triple = NoiseStream::new(seed, ids[slot] as u64, step).gaussian3();
                store(out, slot, triple);
            }
        }
    }
    batches * BATCH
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

    #[test]
    fn filled_triples_equal_the_scalar_stream() {
        let mut rejected = 0;
        for step in 0..2000u64 {
            // Lengths 0–20: whole vector batches and scalar remainders; ids in no order, up to
            // the largest u32.
            let (seed, n) = (step.wrapping_mul(0x1234_5678_9abc), step as usize % 21);
            let particles: Vec<u32> = (0..n as u64)
                .map(|k| (mix(step * 64 + k) >> 32) as u32)
                .collect();
            let mut out = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
            let [x, y, z] = &mut out;
            fill_gaussian3(seed, &particles, step, [x, y, z]);
            let triples = out[0].iter().zip(&out[1]).zip(&out[2]);
            for (&particle, ((&x, &y), &z)) in particles.iter().zip(triples) {
                let particle = particle as u64;
                let mut stream = NoiseStream::new(seed, particle, step);
                let scalar = stream.gaussian3();
                assert_eq!(
                    [x, y, z].map(f64::to_bits),
                    scalar.map(f64::to_bits),
                    "seed {seed}, particle {particle}, step {step}"
                );
                // A stream that drew more than three numbers rejected one of them.
                let mut fresh = NoiseStream::new(seed, particle, step);
                let fourth = (0..4).map(|_| fresh.try_next_u64().unwrap()).last();
                rejected += usize::from(stream.try_next_u64().ok() != fourth);
            }
        }
        // About 20,000 particles: the scalar fallback ran for hundreds of them.
        assert!(rejected > 300, "{rejected} particles with a rejected draw");
    }
}
