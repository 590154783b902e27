//! Inner loops of the mixed-precision cutoff pair sum over the 8 × 8 cluster tiles of a
//! [`PairList`] chunk: Lennard-Jones with a switch plus real-space Ewald Coulomb (formulas in
//! [`crate::nonbonded`]).
//!
//! (The double-precision sum runs over the per-atom lists instead, in
//! [`crate::nonbonded::CutoffPairs`].)
//!
//! - [`mixed_chunk_portable`] and, on x86-64 with AVX2 and FMA, `avx2::mixed_chunk`: pair
//!   arithmetic in f32 on positions relative to the cluster origins (so f32 keeps ~1e-7 nm in a
//!   box of any size), r and 1/r² correctly rounded (f32 sqrt and division, the same bits on
//!   every x86 CPU, where reciprocal-square-root estimates differ between vendors). The
//!   real-space Coulomb force comes from the rational fit [`ewald_force_h`] (no exp, no erfc);
//!   its energy, summed only when asked for (`PairParams::energies`: the steps of an energy
//!   report), from [`erfc_f32`]. The forces are the same bits with or without energies. A tile
//!   row (one i atom, the 8 j atoms) is one 8-lane vector. Per tile the j forces and the
//!   energies are summed in f32 over the (at most 8) rows and then added in f64; the i forces
//!   are summed per lane in f32 over one i-cluster's tiles and then added in f64; the virial
//!   comes from the f64 forces (see [`crate::nonbonded`]). The polynomials are evaluated in
//!   Estrin's scheme: a row is latency-bound, and Horner's chain of eight fused multiply–adds
//!   was its longest path.
//!
//! Forces go to the chunk's own f64 buffers in slot order; `shift_force[s]` collects the force
//! on the i atoms of the tiles at image shift s ≠ 0, which the virial needs.
//!
//! [`PairList`]: crate::pairlist::PairList

use crate::nonbonded::LennardJonesSwitch;
use crate::pairlist::{CLUSTER_SIZE, ListChunk, ZERO_SHIFT};
use crate::vector::Vec3;

/// Per-slot arrays in list order, refreshed every evaluation.
#[derive(Clone, Debug, Default)]
pub(crate) struct SlotArrays {
    /// Wrapped positions (position − build image ⊙ box), nm: the virial's positions.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    /// Positions relative to the slot's cluster origin, nm.
    pub x32: Vec<f32>,
    pub y32: Vec<f32>,
    pub z32: Vec<f32>,
    /// Charge × √C (C the Coulomb constant), so that q_i q_j is C q_i q_j.
    pub q32: Vec<f32>,
    /// Lennard-Jones type (0 for padding).
    pub types: Vec<i32>,
}

/// Parameters of the pair sum for one evaluation.
pub(crate) struct PairParams<'a> {
    pub cutoff_nm: f64,
    pub switch: LennardJonesSwitch,
    pub alpha_per_nm: f64,
    /// The 27 image shifts of the current box.
    pub shifts: [Vec3; 27],
    /// Cluster origins of the list (f64), nm.
    pub origin: &'a [Vec3],
    /// The f32 tables, rows of `stride32` ≥ n_types entries (16 when n_types ≤ 16).
    pub a32: &'a [f32],
    pub b32: &'a [f32],
    pub stride32: usize,
    /// Whether the energies are summed (the forces are the same bits either way).
    pub energies: bool,
}

/// What one chunk adds: forces by slot (only on its pages), energies, shift forces.
#[derive(Clone, Debug, Default)]
pub(crate) struct ChunkForces {
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub fz: Vec<f64>,
    pub lennard_jones: f64,
    pub coulomb: f64,
    pub shift_force: [Vec3; 27],
}

/// The constant of the erfc approximation: t = 1/(1 + p x).
pub const ERFC_P: f32 = 0.4;
/// erfc(x) ≈ t · P(t) · exp(−x²) with t = 1/(1 + 0.4 x) and P of degree 7 (coefficients from
/// t⁰ up): a least-squares fit of the relative error, iterated to minimax (Lawson), on
/// x ∈ [0, 4.5] in 30-digit arithmetic. The relative error of the formula is 2.9e-8 there
/// (4e-6 at x = 6, where erfc is 2e-17); evaluated in f32 it is within a few ulp.
pub const ERFC_COEFFICIENTS: [f32; 8] = [
    0.224_811_02,
    0.237_962_73,
    0.132_761_64,
    0.425_654_24,
    -0.398_169_46,
    0.704_855_2,
    -0.404_025_22,
    0.076_149_8,
];
/// exp(f) ≈ 1 + f + f² Q(f) on |f| ≤ ln2/2, Q of degree 4 (relative error 3e-9), fitted the same way.
const EXP_COEFFICIENTS: [f32; 5] = [
    0.499_999_93,
    0.166_665_2,
    0.041_668_39,
    0.008_368_71,
    0.001_381_461,
];
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// Smallest argument of [`exp_f32`]: keeps 2ⁿ a normal number.
const EXP_MIN_ARGUMENT: f32 = -87.0;

/// The real-space Ewald force without exp or erfc (the idea of GROMACS's analytical Ewald
/// correction). With z = αr, the force over r of q_i q_j erfc(αr)/r is
/// q_i q_j [1/r³ − α³ h(z)], h(z) = (erf z − (2/√π) z e^(−z²))/z³, a smooth even function
/// (h(0) = 4/(3√π)). h(z) ≈ N(z²)/D(z²), N of degree 7 and D of degree 6 (D(0) = 1, coefficients
/// from w⁰ up): a rational fit of the relative error, iterated to minimax (Loeb–Lawson), on
/// z ∈ [0, 5.5], which covers every Ewald tolerance down to erfc(α r_c) = 1e-14. Its relative
/// error is 4.7e-8 (7.8e-8 with the coefficients rounded to f32); `engine/md/fits/ewald_force.py`
/// reproduces the fit. The energy (when asked for) still comes from [`erfc_f32_with_exp`]: the
/// subtraction 1/r − α erf(z)/z would carry a systematic fit error into a sum over 10⁷ pairs.
/// The largest αr of the fit: α r_c beyond it (an Ewald tolerance below about 1e-14) is
/// refused in mixed precision ([`crate::evaluator::ForceEvaluator::new`]).
pub const EWALD_FORCE_FIT_MAX_Z: f64 = 5.5;
pub const EWALD_FORCE_NUMERATOR: [f32; 8] = [
    7.522_527_6e-1,
    -1.018_203_5e-2,
    1.987_660_3e-2,
    3.146_990_5e-4,
    1.177_735_5e-4,
    1.224_619_4e-6,
    -1.157_983_6e-9,
    -1.215_489_3e-11,
];
/// D of degree 6, padded with a zero w⁷ coefficient (exact: 0·w + b₆ = b₆) to share
/// [`estrin7`].
pub const EWALD_FORCE_DENOMINATOR: [f32; 8] = [
    1.0,
    5.864_629e-1,
    1.640_247e-1,
    2.869_472e-2,
    3.472_575_7e-3,
    2.839_125_2e-4,
    1.939_486_7e-5,
    0.0,
];

/// c₀ + c₁x + … + c₇x⁷ in Estrin's scheme (a dependency chain of 3 instead of Horner's 8), as
/// the vector code groups it.
#[inline(always)]
fn estrin7(c: [f32; 8], x: f32) -> f32 {
    let (x2, x4) = (x * x, x * x * (x * x));
    (c[0] + c[1] * x) + (c[2] + c[3] * x) * x2 + ((c[4] + c[5] * x) + (c[6] + c[7] * x) * x2) * x4
}

/// h(z) of [`EWALD_FORCE_NUMERATOR`] at w = z², in f32.
#[inline(always)]
pub fn ewald_force_h(w: f32) -> f32 {
    estrin7(EWALD_FORCE_NUMERATOR, w) / estrin7(EWALD_FORCE_DENOMINATOR, w)
}

/// exp(y) for y ≤ 0 in f32: y = n ln2 + f, 2ⁿ from the exponent bits. Portable reference of the
/// vector code, without fused multiply–adds.
#[inline(always)]
pub fn exp_f32(y: f32) -> f32 {
    let y = y.max(EXP_MIN_ARGUMENT);
    let n = (y * std::f32::consts::LOG2_E).round_ties_even();
    let f = y - n * LN2_HI;
    let f = f - n * LN2_LO;
    let c = EXP_COEFFICIENTS;
    let f2 = f * f;
    let q = (c[0] + c[1] * f) + (c[2] + c[3] * f + c[4] * f2) * f2;
    let e = 1.0 + (f + f2 * q);
    e * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// erfc(x) for x ≥ 0 in f32, from exp(−x²) (which the force needs too).
#[inline(always)]
pub fn erfc_f32_with_exp(x: f32, exp_minus_x2: f32) -> f32 {
    let t = 1.0 / (1.0 + ERFC_P * x);
    t * estrin7(ERFC_COEFFICIENTS, t) * exp_minus_x2
}

/// erfc(x) for x ≥ 0 in f32.
pub fn erfc_f32(x: f32) -> f32 {
    erfc_f32_with_exp(x, exp_f32(-x * x))
}

/// Switch constants in f32: Potential (r_s, 1/(r_c − r_s)), NAMD (r_s², r_c², 1/(r_c² − r_s²)³).
#[derive(Clone, Copy)]
struct Switch32 {
    rs: f32,
    inv_width: f32,
    rs2: f32,
    rc2: f32,
    inv_den: f32,
}

impl Switch32 {
    fn new(switch: LennardJonesSwitch, cutoff: f64) -> Self {
        let mut s = Self {
            rs: 0.0,
            inv_width: 0.0,
            rs2: 0.0,
            rc2: (cutoff * cutoff) as f32,
            inv_den: 0.0,
        };
        match switch {
            LennardJonesSwitch::Potential { switch_nm } => {
                s.rs = switch_nm as f32;
                s.inv_width = (1.0 / (cutoff - switch_nm)) as f32;
            }
            LennardJonesSwitch::Namd { switch_nm } => {
                s.rs2 = (switch_nm * switch_nm) as f32;
                s.inv_den = (1.0 / (cutoff * cutoff - switch_nm * switch_nm).powi(3)) as f32;
            }
            LennardJonesSwitch::None => {}
        }
        s
    }
}

/// Which switch a monomorphised mixed kernel applies.
const SWITCH_NONE: u8 = 0;
const SWITCH_POTENTIAL: u8 = 1;
const SWITCH_NAMD: u8 = 2;

fn switch_kind(switch: LennardJonesSwitch) -> u8 {
    match switch {
        LennardJonesSwitch::None => SWITCH_NONE,
        LennardJonesSwitch::Potential { .. } => SWITCH_POTENTIAL,
        LennardJonesSwitch::Namd { .. } => SWITCH_NAMD,
    }
}

/// Zeroes the chunk's buffers on the pages it writes.
pub(crate) fn clear_chunk(chunk: &ListChunk, out: &mut ChunkForces) {
    let n = out.fx.len();
    for &page in &chunk.pages {
        let range = page as usize * crate::pairlist::PAGE_SLOTS
            ..((page as usize + 1) * crate::pairlist::PAGE_SLOTS).min(n);
        out.fx[range.clone()].fill(0.0);
        out.fy[range.clone()].fill(0.0);
        out.fz[range].fill(0.0);
    }
    out.lennard_jones = 0.0;
    out.coulomb = 0.0;
    out.shift_force = [[0.0; 3]; 27];
}

/// f32 constants of the mixed kernels.
#[derive(Clone, Copy)]
struct Mixed32 {
    rc2: f32,
    alpha: f32,
    alpha2: f32,
    alpha3: f32,
    switch: Switch32,
}

impl Mixed32 {
    fn new(params: &PairParams) -> Self {
        let alpha = params.alpha_per_nm;
        Self {
            rc2: (params.cutoff_nm * params.cutoff_nm) as f32,
            alpha: alpha as f32,
            alpha2: (alpha * alpha) as f32,
            alpha3: (alpha * alpha * alpha) as f32,
            switch: Switch32::new(params.switch, params.cutoff_nm),
        }
    }
}

/// One pair in f32 (portable reference of the vector code): (E_LJ, E_Coulomb, −(dE/dr)/r).
#[inline(always)]
fn mixed_pair<const SWITCH: u8>(
    k: &Mixed32,
    r2: f32,
    qq: f32,
    a12: f32,
    b6: f32,
) -> (f32, f32, f32) {
    let r = r2.sqrt();
    let rinv2 = 1.0 / r2;
    let rinv = r * rinv2;
    let rinv6 = rinv2 * rinv2 * rinv2;
    let ar6 = a12 * rinv6;
    let e_raw = (ar6 - b6) * rinv6;
    let f_raw = (12.0 * ar6 - 6.0 * b6) * rinv6 * rinv2;
    let sw = &k.switch;
    let (e_lj, f_lj) = match SWITCH {
        SWITCH_POTENTIAL => {
            let x = ((r - sw.rs) * sw.inv_width).clamp(0.0, 1.0);
            let x2 = x * x;
            let s = 1.0 + x2 * x * (-10.0 + x * (15.0 - 6.0 * x));
            let ds = x2 * (-30.0 + x * (60.0 - 30.0 * x)) * sw.inv_width;
            (s * e_raw, s * f_raw - e_raw * ds * rinv)
        }
        SWITCH_NAMD => {
            let r2c = r2.max(sw.rs2);
            let u = sw.rc2 - r2c;
            let s = u * u * (sw.rc2 + 2.0 * r2c - 3.0 * sw.rs2) * sw.inv_den;
            let ds_over_r = 12.0 * u * (sw.rs2 - r2c) * sw.inv_den;
            (s * e_raw, s * f_raw - e_raw * ds_over_r)
        }
        _ => (e_raw, f_raw),
    };
    let f_c = qq * (rinv * rinv2 - k.alpha3 * ewald_force_h(k.alpha2 * r2));
    let e_c = qq * erfc_f32_with_exp(k.alpha * r, exp_f32(-k.alpha2 * r2)) * rinv;
    (e_lj, e_c, f_lj + f_c)
}

/// The mixed-precision kernel in plain Rust (any target): the same arithmetic as the AVX2 code
/// up to rounding (no fused multiply–adds; lanes summed in another order).
pub(crate) fn mixed_chunk_portable(
    chunk: &ListChunk,
    slots: &SlotArrays,
    params: &PairParams,
    out: &mut ChunkForces,
) {
    match switch_kind(params.switch) {
        SWITCH_POTENTIAL => mixed_portable::<SWITCH_POTENTIAL>(chunk, slots, params, out),
        SWITCH_NAMD => mixed_portable::<SWITCH_NAMD>(chunk, slots, params, out),
        _ => mixed_portable::<SWITCH_NONE>(chunk, slots, params, out),
    }
}

fn mixed_portable<const SWITCH: u8>(
    chunk: &ListChunk,
    slots: &SlotArrays,
    params: &PairParams,
    out: &mut ChunkForces,
) {
    clear_chunk(chunk, out);
    let k = Mixed32::new(params);
    let stride = params.stride32;
    let (mut e_lj, mut e_coulomb) = (0.0f64, 0.0f64);
    for entry in &chunk.entries {
        let ci = entry.i_cluster as usize;
        let i0 = ci * CLUSTER_SIZE;
        let oi = params.origin[ci];
        // i forces per row and lane, f32 over this i-cluster's tiles.
        let mut fi = [[[0.0f32; CLUSTER_SIZE]; 3]; CLUSTER_SIZE];
        for pair in &chunk.pairs[entry.first_pair as usize..entry.end_pair as usize] {
            let cj = pair.j_cluster as usize;
            let j0 = cj * CLUSTER_SIZE;
            let (oj, s) = (params.origin[cj], params.shifts[pair.shift as usize]);
            let delta: [f32; 3] = std::array::from_fn(|a| (oi[a] - oj[a] - s[a]) as f32);
            let xj: [f32; 8] = std::array::from_fn(|b| slots.x32[j0 + b] - delta[0]);
            let yj: [f32; 8] = std::array::from_fn(|b| slots.y32[j0 + b] - delta[1]);
            let zj: [f32; 8] = std::array::from_fn(|b| slots.z32[j0 + b] - delta[2]);
            let mut fj = [[0.0f32; CLUSTER_SIZE]; 3];
            let (mut tile_lj, mut tile_c) = ([0.0f32; 8], [0.0f32; 8]);
            for (a, fi_row) in fi.iter_mut().enumerate() {
                let row = (pair.mask >> (8 * a)) & 0xff;
                if row == 0 {
                    continue;
                }
                let i = i0 + a;
                let (xi, yi, zi, qi) = (slots.x32[i], slots.y32[i], slots.z32[i], slots.q32[i]);
                let table_row = slots.types[i] as usize * stride;
                for b in 0..CLUSTER_SIZE {
                    if (row >> b) & 1 == 0 {
                        continue;
                    }
                    let (dx, dy, dz) = (xi - xj[b], yi - yj[b], zi - zj[b]);
                    let r2 = dx * dx + dy * dy + dz * dz;
                    if r2 >= k.rc2 {
                        continue;
                    }
                    let j = j0 + b;
                    let t = table_row + slots.types[j] as usize;
                    let (elj, ec, fr) = mixed_pair::<SWITCH>(
                        &k,
                        r2,
                        qi * slots.q32[j],
                        params.a32[t],
                        params.b32[t],
                    );
                    tile_lj[b] += elj;
                    tile_c[b] += ec;
                    let f = [fr * dx, fr * dy, fr * dz];
                    for c in 0..3 {
                        fi_row[c][b] += f[c];
                        fj[c][b] -= f[c];
                    }
                }
            }
            let mut tile_force = [0.0f64; 3];
            for b in 0..CLUSTER_SIZE {
                let j = j0 + b;
                out.fx[j] += fj[0][b] as f64;
                out.fy[j] += fj[1][b] as f64;
                out.fz[j] += fj[2][b] as f64;
                for c in 0..3 {
                    tile_force[c] -= fj[c][b] as f64;
                }
                e_lj += tile_lj[b] as f64;
                e_coulomb += tile_c[b] as f64;
            }
            if pair.shift != ZERO_SHIFT {
                let total = &mut out.shift_force[pair.shift as usize];
                *total = crate::vector::add(*total, tile_force);
            }
        }
        for (a, fi_row) in fi.iter().enumerate() {
            let i = i0 + a;
            let sum = |lanes: &[f32; 8]| lanes.iter().map(|&f| f as f64).sum::<f64>();
            out.fx[i] += sum(&fi_row[0]);
            out.fy[i] += sum(&fi_row[1]);
            out.fz[i] += sum(&fi_row[2]);
        }
    }
    out.lennard_jones = e_lj;
    out.coulomb = e_coulomb;
}

/// True where the AVX2 + FMA kernel can run.
pub fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The AVX2 + FMA mixed kernel; the caller checks [`avx2_available`].
#[cfg(target_arch = "x86_64")]
pub(crate) fn mixed_chunk_avx2(
    chunk: &ListChunk,
    slots: &SlotArrays,
    params: &PairParams,
    out: &mut ChunkForces,
) {
    assert!(avx2_available());
    clear_chunk(chunk, out);
    if params.energies {
        mixed_chunk_avx2_with::<true>(chunk, slots, params, out);
    } else {
        mixed_chunk_avx2_with::<false>(chunk, slots, params, out);
    }
}

#[cfg(target_arch = "x86_64")]
fn mixed_chunk_avx2_with<const ENERGY: bool>(
    chunk: &ListChunk,
    slots: &SlotArrays,
    params: &PairParams,
    out: &mut ChunkForces,
) {
    use avx2::mixed_chunk as kernel;
    // SAFETY: the caller checked AVX2 and FMA; the kernels index the slot arrays only within
    // the clusters of the list, which `CutoffPairs` sized to the list.
    unsafe {
        match (switch_kind(params.switch), params.stride32 == 16) {
            (SWITCH_POTENTIAL, true) => {
                kernel::<SWITCH_POTENTIAL, true, ENERGY>(chunk, slots, params, out)
            }
            (SWITCH_POTENTIAL, false) => {
                kernel::<SWITCH_POTENTIAL, false, ENERGY>(chunk, slots, params, out)
            }
            (SWITCH_NAMD, true) => kernel::<SWITCH_NAMD, true, ENERGY>(chunk, slots, params, out),
            (SWITCH_NAMD, false) => kernel::<SWITCH_NAMD, false, ENERGY>(chunk, slots, params, out),
            (_, true) => kernel::<SWITCH_NONE, true, ENERGY>(chunk, slots, params, out),
            (_, false) => kernel::<SWITCH_NONE, false, ENERGY>(chunk, slots, params, out),
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::*;

    /// exp(y) for y ≤ 0, 8 lanes (the vector form of [`exp_f32`]).
    #[inline(always)]
    unsafe fn exp_ps(y: __m256) -> __m256 {
        unsafe {
            let y = _mm256_max_ps(y, _mm256_set1_ps(EXP_MIN_ARGUMENT));
            let n = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
                _mm256_mul_ps(y, _mm256_set1_ps(std::f32::consts::LOG2_E)),
            );
            let f = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_HI), y);
            let f = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_LO), f);
            let c = EXP_COEFFICIENTS;
            let cc = |k: usize| _mm256_set1_ps(c[k]);
            let f2 = _mm256_mul_ps(f, f);
            let q = _mm256_fmadd_ps(
                _mm256_fmadd_ps(cc(4), f2, _mm256_fmadd_ps(cc(3), f, cc(2))),
                f2,
                _mm256_fmadd_ps(cc(1), f, cc(0)),
            );
            let e = _mm256_add_ps(_mm256_fmadd_ps(f2, q, f), _mm256_set1_ps(1.0));
            let pow2 = _mm256_slli_epi32::<23>(_mm256_add_epi32(
                _mm256_cvtps_epi32(n),
                _mm256_set1_epi32(127),
            ));
            _mm256_mul_ps(e, _mm256_castsi256_ps(pow2))
        }
    }

    /// [`estrin7`], 8 lanes.
    #[inline(always)]
    unsafe fn estrin7_ps(c: [f32; 8], x: __m256) -> __m256 {
        unsafe {
            let c = |k: usize| _mm256_set1_ps(c[k]);
            let x2 = _mm256_mul_ps(x, x);
            let x4 = _mm256_mul_ps(x2, x2);
            _mm256_fmadd_ps(
                _mm256_fmadd_ps(
                    _mm256_fmadd_ps(c(7), x, c(6)),
                    x2,
                    _mm256_fmadd_ps(c(5), x, c(4)),
                ),
                x4,
                _mm256_fmadd_ps(
                    _mm256_fmadd_ps(c(3), x, c(2)),
                    x2,
                    _mm256_fmadd_ps(c(1), x, c(0)),
                ),
            )
        }
    }

    /// erfc(x) for x ≥ 0 from exp(−x²), 8 lanes (the vector form of [`erfc_f32_with_exp`]).
    #[inline(always)]
    unsafe fn erfc_ps(x: __m256, exp_minus_x2: __m256) -> __m256 {
        unsafe {
            let one = _mm256_set1_ps(1.0);
            let t = _mm256_div_ps(one, _mm256_fmadd_ps(_mm256_set1_ps(ERFC_P), x, one));
            let p = estrin7_ps(ERFC_COEFFICIENTS, t);
            _mm256_mul_ps(_mm256_mul_ps(t, p), exp_minus_x2)
        }
    }

    /// h(z) at w = z², 8 lanes (the vector form of [`ewald_force_h`]).
    #[inline(always)]
    unsafe fn ewald_force_h_ps(w: __m256) -> __m256 {
        unsafe {
            _mm256_div_ps(
                estrin7_ps(EWALD_FORCE_NUMERATOR, w),
                estrin7_ps(EWALD_FORCE_DENOMINATOR, w),
            )
        }
    }

    /// Sum of 8 f32 lanes, in f64.
    #[inline(always)]
    unsafe fn sum_pd(v: __m256) -> f64 {
        unsafe {
            let lo = _mm256_cvtps_pd(_mm256_castps256_ps128(v));
            let hi = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v));
            let s = _mm256_add_pd(lo, hi);
            let s2 = _mm_add_pd(_mm256_castpd256_pd128(s), _mm256_extractf128_pd::<1>(s));
            _mm_cvtsd_f64(_mm_add_sd(s2, _mm_unpackhi_pd(s2, s2)))
        }
    }

    /// out[0..8] += v (f32 lanes added in f64).
    #[inline(always)]
    unsafe fn add_to_f64(out: *mut f64, v: __m256) {
        unsafe {
            let lo = _mm256_cvtps_pd(_mm256_castps256_ps128(v));
            let hi = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v));
            _mm256_storeu_pd(out, _mm256_add_pd(_mm256_loadu_pd(out), lo));
            _mm256_storeu_pd(out.add(4), _mm256_add_pd(_mm256_loadu_pd(out.add(4)), hi));
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn mixed_chunk<const SWITCH: u8, const TABLE16: bool, const ENERGY: bool>(
        chunk: &ListChunk,
        slots: &SlotArrays,
        params: &PairParams,
        out: &mut ChunkForces,
    ) {
        unsafe {
            let k = Mixed32::new(params);
            let stride = params.stride32;
            let (px, py, pz) = (slots.x32.as_ptr(), slots.y32.as_ptr(), slots.z32.as_ptr());
            let (pq, pt) = (slots.q32.as_ptr(), slots.types.as_ptr());
            let (pa, pb) = (params.a32.as_ptr(), params.b32.as_ptr());
            let (ofx, ofy, ofz) = (
                out.fx.as_mut_ptr(),
                out.fy.as_mut_ptr(),
                out.fz.as_mut_ptr(),
            );
            let lane_bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
            let rc2 = _mm256_set1_ps(k.rc2);
            let (one, two) = (_mm256_set1_ps(1.0), _mm256_set1_ps(2.0));
            let (six, twelve) = (_mm256_set1_ps(6.0), _mm256_set1_ps(12.0));
            let (alpha, alpha2) = (_mm256_set1_ps(k.alpha), _mm256_set1_ps(k.alpha2));
            let alpha3 = _mm256_set1_ps(k.alpha3);
            let sw = k.switch;
            let (rs, inv_width) = (_mm256_set1_ps(sw.rs), _mm256_set1_ps(sw.inv_width));
            let (rs2, sw_rc2, inv_den) = (
                _mm256_set1_ps(sw.rs2),
                _mm256_set1_ps(sw.rc2),
                _mm256_set1_ps(sw.inv_den),
            );
            let mut e_lj = _mm256_setzero_pd();
            let mut e_coulomb = _mm256_setzero_pd();
            for entry in &chunk.entries {
                let ci = entry.i_cluster as usize;
                let i0 = ci * CLUSTER_SIZE;
                let oi = *params.origin.get_unchecked(ci);
                let mut fi = [_mm256_setzero_ps(); 3 * CLUSTER_SIZE];
                let pairs = chunk
                    .pairs
                    .get_unchecked(entry.first_pair as usize..entry.end_pair as usize);
                for pair in pairs {
                    let cj = pair.j_cluster as usize;
                    let j0 = cj * CLUSTER_SIZE;
                    let oj = *params.origin.get_unchecked(cj);
                    let s = *params.shifts.get_unchecked(pair.shift as usize);
                    // j positions relative to the i-cluster origin.
                    let xj = _mm256_sub_ps(
                        _mm256_loadu_ps(px.add(j0)),
                        _mm256_set1_ps((oi[0] - oj[0] - s[0]) as f32),
                    );
                    let yj = _mm256_sub_ps(
                        _mm256_loadu_ps(py.add(j0)),
                        _mm256_set1_ps((oi[1] - oj[1] - s[1]) as f32),
                    );
                    let zj = _mm256_sub_ps(
                        _mm256_loadu_ps(pz.add(j0)),
                        _mm256_set1_ps((oi[2] - oj[2] - s[2]) as f32),
                    );
                    let qj = _mm256_loadu_ps(pq.add(j0));
                    let tj = _mm256_loadu_si256(pt.add(j0) as *const __m256i);
                    // Bit 3 of the j types in the sign bits.
                    let tj_high = _mm256_castsi256_ps(_mm256_slli_epi32::<28>(tj));
                    let (mut fjx, mut fjy, mut fjz) = (
                        _mm256_setzero_ps(),
                        _mm256_setzero_ps(),
                        _mm256_setzero_ps(),
                    );
                    let (mut tile_lj, mut tile_c) = (_mm256_setzero_ps(), _mm256_setzero_ps());
                    let mut mask = pair.mask;
                    let mut a = 0usize;
                    while mask != 0 {
                        let row = (mask & 0xff) as i32;
                        mask >>= 8;
                        let i = i0 + a;
                        a += 1;
                        if row == 0 {
                            continue;
                        }
                        let listed = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
                            _mm256_and_si256(_mm256_set1_epi32(row), lane_bits),
                            lane_bits,
                        ));
                        let dx = _mm256_sub_ps(_mm256_broadcast_ss(&*px.add(i)), xj);
                        let dy = _mm256_sub_ps(_mm256_broadcast_ss(&*py.add(i)), yj);
                        let dz = _mm256_sub_ps(_mm256_broadcast_ss(&*pz.add(i)), zj);
                        let r2 =
                            _mm256_fmadd_ps(dx, dx, _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dz, dz)));
                        let inside = _mm256_and_ps(listed, _mm256_cmp_ps::<_CMP_LT_OQ>(r2, rc2));
                        if _mm256_movemask_ps(inside) == 0 {
                            continue;
                        }
                        // r and 1/r correctly rounded: the divider is otherwise idle, and an
                        // estimate with Newton steps costs more and is biased low.
                        let r = _mm256_sqrt_ps(r2);
                        let rinv2 = _mm256_div_ps(one, r2);
                        let rinv = _mm256_mul_ps(r, rinv2);
                        // Lennard-Jones.
                        let ti = *pt.add(i) as usize * stride;
                        let (a12, b6) = if TABLE16 {
                            // Entries tj of a 16-wide row: two permutes, blended on bit 3.
                            let select = |row: *const f32| {
                                _mm256_blendv_ps(
                                    _mm256_permutevar8x32_ps(_mm256_loadu_ps(row), tj),
                                    _mm256_permutevar8x32_ps(_mm256_loadu_ps(row.add(8)), tj),
                                    tj_high,
                                )
                            };
                            (select(pa.add(ti)), select(pb.add(ti)))
                        } else {
                            (
                                _mm256_i32gather_ps::<4>(pa.add(ti), tj),
                                _mm256_i32gather_ps::<4>(pb.add(ti), tj),
                            )
                        };
                        let rinv6 = _mm256_mul_ps(_mm256_mul_ps(rinv2, rinv2), rinv2);
                        let ar6 = _mm256_mul_ps(a12, rinv6);
                        let e_raw = _mm256_mul_ps(_mm256_sub_ps(ar6, b6), rinv6);
                        let f_raw = _mm256_mul_ps(
                            _mm256_mul_ps(
                                _mm256_fmsub_ps(twelve, ar6, _mm256_mul_ps(six, b6)),
                                rinv6,
                            ),
                            rinv2,
                        );
                        let (elj, flj) = match SWITCH {
                            SWITCH_POTENTIAL => {
                                let x = _mm256_min_ps(
                                    _mm256_max_ps(
                                        _mm256_mul_ps(_mm256_sub_ps(r, rs), inv_width),
                                        _mm256_setzero_ps(),
                                    ),
                                    one,
                                );
                                let x2 = _mm256_mul_ps(x, x);
                                let inner = _mm256_fmadd_ps(
                                    _mm256_fmadd_ps(_mm256_set1_ps(-6.0), x, _mm256_set1_ps(15.0)),
                                    x,
                                    _mm256_set1_ps(-10.0),
                                );
                                let s = _mm256_fmadd_ps(_mm256_mul_ps(x2, x), inner, one);
                                let ds = _mm256_mul_ps(
                                    _mm256_mul_ps(
                                        x2,
                                        _mm256_fmadd_ps(
                                            _mm256_fmadd_ps(
                                                _mm256_set1_ps(-30.0),
                                                x,
                                                _mm256_set1_ps(60.0),
                                            ),
                                            x,
                                            _mm256_set1_ps(-30.0),
                                        ),
                                    ),
                                    inv_width,
                                );
                                (
                                    _mm256_mul_ps(s, e_raw),
                                    _mm256_fmsub_ps(
                                        s,
                                        f_raw,
                                        _mm256_mul_ps(_mm256_mul_ps(e_raw, ds), rinv),
                                    ),
                                )
                            }
                            SWITCH_NAMD => {
                                let r2c = _mm256_max_ps(r2, rs2);
                                let u = _mm256_sub_ps(sw_rc2, r2c);
                                let s = _mm256_mul_ps(
                                    _mm256_mul_ps(_mm256_mul_ps(u, u), inv_den),
                                    _mm256_fmadd_ps(
                                        two,
                                        r2c,
                                        _mm256_fnmadd_ps(_mm256_set1_ps(3.0), rs2, sw_rc2),
                                    ),
                                );
                                let ds_over_r = _mm256_mul_ps(
                                    _mm256_mul_ps(_mm256_set1_ps(12.0), u),
                                    _mm256_mul_ps(_mm256_sub_ps(rs2, r2c), inv_den),
                                );
                                (
                                    _mm256_mul_ps(s, e_raw),
                                    _mm256_fmsub_ps(s, f_raw, _mm256_mul_ps(e_raw, ds_over_r)),
                                )
                            }
                            _ => (e_raw, f_raw),
                        };
                        // Real-space Coulomb: the force from h(αr), the energy from erfc.
                        let qq = _mm256_mul_ps(_mm256_broadcast_ss(&*pq.add(i)), qj);
                        let w = _mm256_mul_ps(alpha2, r2);
                        let fc = _mm256_mul_ps(
                            qq,
                            _mm256_fnmadd_ps(
                                alpha3,
                                ewald_force_h_ps(w),
                                _mm256_mul_ps(rinv, rinv2),
                            ),
                        );
                        if ENERGY {
                            let expm = exp_ps(_mm256_sub_ps(_mm256_setzero_ps(), w));
                            let x = _mm256_mul_ps(alpha, r);
                            let ec = _mm256_mul_ps(qq, _mm256_mul_ps(erfc_ps(x, expm), rinv));
                            tile_lj = _mm256_add_ps(tile_lj, _mm256_and_ps(inside, elj));
                            tile_c = _mm256_add_ps(tile_c, _mm256_and_ps(inside, ec));
                        }
                        let fr = _mm256_and_ps(inside, _mm256_add_ps(flj, fc));
                        let (fx, fy, fz) = (
                            _mm256_mul_ps(fr, dx),
                            _mm256_mul_ps(fr, dy),
                            _mm256_mul_ps(fr, dz),
                        );
                        let row_force = fi.get_unchecked_mut(3 * (i - i0)..3 * (i - i0) + 3);
                        row_force[0] = _mm256_add_ps(row_force[0], fx);
                        row_force[1] = _mm256_add_ps(row_force[1], fy);
                        row_force[2] = _mm256_add_ps(row_force[2], fz);
                        fjx = _mm256_sub_ps(fjx, fx);
                        fjy = _mm256_sub_ps(fjy, fy);
                        fjz = _mm256_sub_ps(fjz, fz);
                    }
                    add_to_f64(ofx.add(j0), fjx);
                    add_to_f64(ofy.add(j0), fjy);
                    add_to_f64(ofz.add(j0), fjz);
                    if ENERGY {
                        e_lj = _mm256_add_pd(
                            e_lj,
                            _mm256_add_pd(
                                _mm256_cvtps_pd(_mm256_castps256_ps128(tile_lj)),
                                _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(tile_lj)),
                            ),
                        );
                        e_coulomb = _mm256_add_pd(
                            e_coulomb,
                            _mm256_add_pd(
                                _mm256_cvtps_pd(_mm256_castps256_ps128(tile_c)),
                                _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(tile_c)),
                            ),
                        );
                    }
                    if pair.shift != ZERO_SHIFT {
                        let f = &mut out.shift_force[pair.shift as usize];
                        f[0] -= sum_pd(fjx);
                        f[1] -= sum_pd(fjy);
                        f[2] -= sum_pd(fjz);
                    }
                }
                for a in 0..CLUSTER_SIZE {
                    *ofx.add(i0 + a) += sum_pd(fi[3 * a]);
                    *ofy.add(i0 + a) += sum_pd(fi[3 * a + 1]);
                    *ofz.add(i0 + a) += sum_pd(fi[3 * a + 2]);
                }
            }
            let mut lanes = [0.0f64; 4];
            _mm256_storeu_pd(lanes.as_mut_ptr(), e_lj);
            out.lennard_jones = lanes.iter().sum();
            _mm256_storeu_pd(lanes.as_mut_ptr(), e_coulomb);
            out.coulomb = lanes.iter().sum();
        }
    }
}
