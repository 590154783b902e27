//! Gather, minimum image, r² and compaction of in-range pairs (with their partner slots) with
//! AVX-512: the same IEEE operations per lane as the scalar loop in `kernel::intercellular`, so
//! the same bits.

use super::kernel::{Inputs, PairBuffer};
use std::arch::x86_64::*;

const NEAREST: i32 = _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC;

#[target_feature(enable = "avx512f,avx512vl,popcnt")]
pub(super) unsafe fn compact_f64<const PERIODIC: bool>(
    inp: &Inputs<f64>,
    at: [f64; 3],
    js: &[u32],
    buf: &mut PairBuffer<f64>,
    count: usize,
) -> usize {
    let c = &inp.constants;
    let lanes: __mmask8 = ((1u32 << js.len()) - 1) as __mmask8;
    // SAFETY: `js` holds `js.len()` indices, all in range (the caller's contract), and
    // `buf` has eight free slots at `count`.
    unsafe {
        let idx = _mm256_maskz_loadu_epi32(lanes, js.as_ptr() as *const i32);
        let coordinate = |axis: usize, positions: &[f64]| {
            let g =
                _mm512_mask_i32gather_pd::<8>(_mm512_setzero_pd(), lanes, idx, positions.as_ptr());
            let d = _mm512_sub_pd(_mm512_set1_pd(at[axis]), g);
            if PERIODIC {
                let turns = _mm512_roundscale_pd::<NEAREST>(_mm512_mul_pd(
                    d,
                    _mm512_set1_pd(c.inverse_lengths[axis]),
                ));
                _mm512_sub_pd(d, _mm512_mul_pd(_mm512_set1_pd(c.lengths[axis]), turns))
            } else {
                d
            }
        };
        let dx = coordinate(0, inp.x);
        let dy = coordinate(1, inp.y);
        let dz = coordinate(2, inp.z);
        let r2 = _mm512_add_pd(
            _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
            _mm512_mul_pd(dz, dz),
        );
        let inside =
            _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(lanes, r2, _mm512_set1_pd(c.cutoff_inter_sq));
        for (v, out) in [
            (dx, &mut buf.dx),
            (dy, &mut buf.dy),
            (dz, &mut buf.dz),
            (r2, &mut buf.r2),
        ] {
            _mm512_storeu_pd(
                out.as_mut_ptr().add(count),
                _mm512_maskz_compress_pd(inside, v),
            );
        }
        _mm256_storeu_si256(
            buf.partner.as_mut_ptr().add(count) as *mut __m256i,
            _mm256_maskz_compress_epi32(inside, idx),
        );
        count + inside.count_ones() as usize
    }
}

#[target_feature(enable = "avx512f,avx512vl,popcnt")]
pub(super) unsafe fn compact_f32<const PERIODIC: bool>(
    inp: &Inputs<f32>,
    at: [f32; 3],
    js: &[u32],
    buf: &mut PairBuffer<f32>,
    count: usize,
) -> usize {
    let c = &inp.constants;
    let lanes: __mmask16 = ((1u32 << js.len()) - 1) as __mmask16;
    // SAFETY: as in `compact_f64`, with sixteen lanes.
    unsafe {
        let idx = _mm512_maskz_loadu_epi32(lanes, js.as_ptr() as *const i32);
        let coordinate = |axis: usize, positions: &[f32]| {
            let g =
                _mm512_mask_i32gather_ps::<4>(_mm512_setzero_ps(), lanes, idx, positions.as_ptr());
            let d = _mm512_sub_ps(_mm512_set1_ps(at[axis]), g);
            if PERIODIC {
                let turns = _mm512_roundscale_ps::<NEAREST>(_mm512_mul_ps(
                    d,
                    _mm512_set1_ps(c.inverse_lengths[axis]),
                ));
                _mm512_sub_ps(d, _mm512_mul_ps(_mm512_set1_ps(c.lengths[axis]), turns))
            } else {
                d
            }
        };
        let dx = coordinate(0, inp.x);
        let dy = coordinate(1, inp.y);
        let dz = coordinate(2, inp.z);
        let r2 = _mm512_add_ps(
            _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
            _mm512_mul_ps(dz, dz),
        );
        let inside =
            _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(lanes, r2, _mm512_set1_ps(c.cutoff_inter_sq));
        for (v, out) in [
            (dx, &mut buf.dx),
            (dy, &mut buf.dy),
            (dz, &mut buf.dz),
            (r2, &mut buf.r2),
        ] {
            _mm512_storeu_ps(
                out.as_mut_ptr().add(count),
                _mm512_maskz_compress_ps(inside, v),
            );
        }
        _mm512_storeu_si512(
            buf.partner.as_mut_ptr().add(count) as *mut __m512i,
            _mm512_maskz_compress_epi32(inside, idx),
        );
        count + inside.count_ones() as usize
    }
}
