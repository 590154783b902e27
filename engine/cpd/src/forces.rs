//! Forces of Eq. 2.1 on every particle: the 45 intracellular pairs of each cell (fixed list) and
//! the intercellular pairs of the Verlet list within r_c.
//!
//! Parallel over fixed chunks of particles; each particle sums its own force, so the force loop
//! writes disjoint memory. Both sums — the in-range pairs of the neighbour list and the nine cell
//! mates — run in batches of four lanes with masks instead of branches; lane partial sums are
//! reduced in a fixed order. Division and square root are exact IEEE operations and no multiply-add is
//! contracted, so the AVX2 path (chosen at run time where the CPU has it) and the portable path
//! give the same bits, on any number of threads. Energies are summed per chunk, then over chunks
//! in order.

use crate::neighbor::{CHUNK, VerletList};
use crate::params::PARTICLES_PER_CELL;
use crate::potential::{MIN_DISTANCE, Potentials};
use crate::system::{ParticleState, SimulationBox};
use rayon::prelude::*;

/// Forces (SoA) of the last evaluation.
#[derive(Debug, Default, Clone)]
pub struct ForceField {
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub fz: Vec<f64>,
    chunk_energy: Vec<[f64; 2]>,
}

/// Potential energy split (each pair counted once).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Energies {
    pub intercellular: f64,
    pub intracellular: f64,
}

const LANES: usize = 4;

/// Lane partial sums reduced in one fixed order, shared by every kernel so that all paths give
/// the same bits.
#[inline(always)]
fn sum_lanes(a: [f64; LANES]) -> f64 {
    (a[0] + a[1]) + (a[2] + a[3])
}

/// What one chunk's kernel needs.
struct Inputs<'a> {
    x: &'a [f64],
    y: &'a [f64],
    z: &'a [f64],
    offsets: &'a [u32],
    neighbors: &'a [u32],
    bounds: SimulationBox,
    pot: &'a Potentials,
}

#[inline(always)]
fn delta<const PERIODIC: bool>(b: &SimulationBox, axis: usize, d: f64) -> f64 {
    if PERIODIC { b.wrap_delta(axis, d) } else { d }
}

/// The intercellular pairs of particle i that lie within r_c, in list order, handed to `process`
/// in batches of four (the last padded with r² = ∞). Only in-range pairs take lanes, so the lane
/// and order of every pair — and so every bit of the sum — do not depend on which out-of-range
/// pairs the list happens to hold (a list rebuilt at another step holds others).
#[inline(always)]
fn for_each_batch<const PERIODIC: bool>(
    inp: &Inputs,
    i: usize,
    mut process: impl FnMut(&[f64; LANES], &[f64; LANES], &[f64; LANES], &[f64; LANES]),
) {
    let (xi, yi, zi) = (inp.x[i], inp.y[i], inp.z[i]);
    let list = &inp.neighbors[inp.offsets[i] as usize..inp.offsets[i + 1] as usize];
    let cut2 = inp.pot.cutoff_inter_sq;
    let (mut dx, mut dy, mut dz, mut r2) = (
        [0.0; LANES],
        [0.0; LANES],
        [0.0; LANES],
        [f64::INFINITY; LANES],
    );
    let mut n = 0;
    for &j in list {
        let j = j as usize;
        let ex = delta::<PERIODIC>(&inp.bounds, 0, xi - inp.x[j]);
        let ey = delta::<PERIODIC>(&inp.bounds, 1, yi - inp.y[j]);
        let ez = delta::<PERIODIC>(&inp.bounds, 2, zi - inp.z[j]);
        let rr = ex * ex + ey * ey + ez * ez;
        if rr < cut2 {
            (dx[n], dy[n], dz[n], r2[n]) = (ex, ey, ez, rr);
            n += 1;
            if n == LANES {
                process(&dx, &dy, &dz, &r2);
                n = 0;
            }
        }
    }
    if n > 0 {
        for l in n..LANES {
            (dx[l], dy[l], dz[l], r2[l]) = (0.0, 0.0, 0.0, f64::INFINITY);
        }
        process(&dx, &dy, &dz, &r2);
    }
}

/// Intercellular force and energy on particle i (lanes of four, masked).
#[inline(always)]
fn intercellular<const PERIODIC: bool>(inp: &Inputs, i: usize) -> ([f64; 3], f64) {
    let pot = inp.pot;
    let (mut ax, mut ay, mut az, mut ae) = ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
    for_each_batch::<PERIODIC>(inp, i, |dx, dy, dz, r2| {
        let inside: [bool; LANES] = std::array::from_fn(|l| r2[l] < pot.cutoff_inter_sq);
        let safe: [f64; LANES] = std::array::from_fn(|l| if inside[l] { r2[l] } else { 1.0 });
        let safe: [f64; LANES] = std::array::from_fn(|l| {
            if safe[l] > MIN_DISTANCE * MIN_DISTANCE {
                safe[l]
            } else {
                MIN_DISTANCE * MIN_DISTANCE
            }
        });
        for l in 0..LANES {
            let r = safe[l].sqrt();
            let shifted = r + pot.delta;
            let inv2 = 1.0 / (shifted * shifted);
            let s6 = pot.sigma6_inter * inv2 * inv2 * inv2;
            let f = pot.four_eps_inter * (12.0 * s6 * s6 - 6.0 * s6) / (shifted * r);
            let e = pot.four_eps_inter * (s6 * s6 - s6);
            let (f, e) = if inside[l] { (f, e) } else { (0.0, 0.0) };
            ax[l] += f * dx[l];
            ay[l] += f * dy[l];
            az[l] += f * dz[l];
            ae[l] += e;
        }
    });
    ([sum_lanes(ax), sum_lanes(ay), sum_lanes(az)], sum_lanes(ae))
}

/// The nine cell mates of particle i in three batches of four lanes (the particle itself and
/// the two padding lanes carry r² = ∞ and are masked out).
#[inline(always)]
fn for_each_mate_batch<const PERIODIC: bool>(
    inp: &Inputs,
    i: usize,
    mut process: impl FnMut(&[f64; LANES], &[f64; LANES], &[f64; LANES], &[f64; LANES]),
) {
    let (xi, yi, zi) = (inp.x[i], inp.y[i], inp.z[i]);
    let first = i - i % PARTICLES_PER_CELL;
    for batch in 0..PARTICLES_PER_CELL.div_ceil(LANES) {
        let (mut dx, mut dy, mut dz, mut r2) = (
            [0.0; LANES],
            [0.0; LANES],
            [0.0; LANES],
            [f64::INFINITY; LANES],
        );
        for l in 0..LANES {
            let j = first + batch * LANES + l;
            if j < first + PARTICLES_PER_CELL && j != i {
                dx[l] = delta::<PERIODIC>(&inp.bounds, 0, xi - inp.x[j]);
                dy[l] = delta::<PERIODIC>(&inp.bounds, 1, yi - inp.y[j]);
                dz[l] = delta::<PERIODIC>(&inp.bounds, 2, zi - inp.z[j]);
                r2[l] = dx[l] * dx[l] + dy[l] * dy[l] + dz[l] * dz[l];
            }
        }
        process(&dx, &dy, &dz, &r2);
    }
}

/// Intracellular force and energy on particle i from the nine others of its cell (Eq. 2.1b).
#[inline(always)]
fn intracellular<const PERIODIC: bool>(inp: &Inputs, i: usize) -> ([f64; 3], f64) {
    let pot = inp.pot;
    let (mut ax, mut ay, mut az, mut ae) = ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
    for_each_mate_batch::<PERIODIC>(inp, i, |dx, dy, dz, r2| {
        for l in 0..LANES {
            let mate = r2[l] < f64::INFINITY;
            let rr = if mate { r2[l] } else { 1.0 };
            let rr = if rr > MIN_DISTANCE * MIN_DISTANCE {
                rr
            } else {
                MIN_DISTANCE * MIN_DISTANCE
            };
            let inv2 = 1.0 / rr;
            let s6 = pot.sigma6_intra * inv2 * inv2 * inv2;
            let s12 = s6 * s6;
            let r = rr.sqrt();
            let stretch = r - pot.cell_diameter;
            let stretch = if stretch > 0.0 { stretch } else { 0.0 };
            let f = pot.four_eps_intra * (12.0 * s12 - 6.0 * s6) * inv2 - pot.spring * stretch / r;
            let e = pot.four_eps_intra * (s12 - s6) + 0.5 * pot.spring * stretch * stretch;
            let (f, e) = if mate { (f, e) } else { (0.0, 0.0) };
            ax[l] += f * dx[l];
            ay[l] += f * dy[l];
            az[l] += f * dz[l];
            ae[l] += e;
        }
    });
    ([sum_lanes(ax), sum_lanes(ay), sum_lanes(az)], sum_lanes(ae))
}

/// `intracellular` with AVX2 intrinsics: the same operations in the same order per lane.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn intracellular_avx2<const PERIODIC: bool>(inp: &Inputs, i: usize) -> ([f64; 3], f64) {
    use std::arch::x86_64::*;
    let pot = inp.pot;
    let (inf, one, zero) = (
        _mm256_set1_pd(f64::INFINITY),
        _mm256_set1_pd(1.0),
        _mm256_setzero_pd(),
    );
    let min2 = _mm256_set1_pd(MIN_DISTANCE * MIN_DISTANCE);
    let (sig6, eps4) = (
        _mm256_set1_pd(pot.sigma6_intra),
        _mm256_set1_pd(pot.four_eps_intra),
    );
    let (twelve, six, half) = (
        _mm256_set1_pd(12.0),
        _mm256_set1_pd(6.0),
        _mm256_set1_pd(0.5),
    );
    let (xi_cell, spring) = (
        _mm256_set1_pd(pot.cell_diameter),
        _mm256_set1_pd(pot.spring),
    );
    let (mut ax, mut ay, mut az, mut ae) = (zero, zero, zero, zero);
    for_each_mate_batch::<PERIODIC>(inp, i, |dx, dy, dz, r2| {
        // SAFETY: unaligned loads of four f64 from arrays of four.
        let (vdx, vdy, vdz, vr2) = unsafe {
            (
                _mm256_loadu_pd(dx.as_ptr()),
                _mm256_loadu_pd(dy.as_ptr()),
                _mm256_loadu_pd(dz.as_ptr()),
                _mm256_loadu_pd(r2.as_ptr()),
            )
        };
        let mate = _mm256_cmp_pd::<_CMP_LT_OQ>(vr2, inf);
        let rr = _mm256_max_pd(_mm256_blendv_pd(one, vr2, mate), min2);
        let inv2 = _mm256_div_pd(one, rr);
        let s6 = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(sig6, inv2), inv2), inv2);
        let s12 = _mm256_mul_pd(s6, s6);
        let r = _mm256_sqrt_pd(rr);
        let stretch = _mm256_max_pd(_mm256_sub_pd(r, xi_cell), zero);
        let lj = _mm256_mul_pd(
            _mm256_mul_pd(
                eps4,
                _mm256_sub_pd(_mm256_mul_pd(twelve, s12), _mm256_mul_pd(six, s6)),
            ),
            inv2,
        );
        let f = _mm256_and_pd(
            _mm256_sub_pd(lj, _mm256_div_pd(_mm256_mul_pd(spring, stretch), r)),
            mate,
        );
        let e_lj = _mm256_mul_pd(eps4, _mm256_sub_pd(s12, s6));
        let e_spring = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(half, spring), stretch), stretch);
        let e = _mm256_and_pd(_mm256_add_pd(e_lj, e_spring), mate);
        ax = _mm256_add_pd(ax, _mm256_mul_pd(f, vdx));
        ay = _mm256_add_pd(ay, _mm256_mul_pd(f, vdy));
        az = _mm256_add_pd(az, _mm256_mul_pd(f, vdz));
        ae = _mm256_add_pd(ae, e);
    });
    let lanes = |v: __m256d| {
        let mut a = [0.0; LANES];
        // SAFETY: an unaligned store of four f64 into an array of four.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        sum_lanes(a)
    };
    ([lanes(ax), lanes(ay), lanes(az)], lanes(ae))
}

/// One chunk: forces of particles `start..start + fx.len()` from the per-particle
/// (intracellular, intercellular) sums, returning [inter, intra] energies.
#[inline(always)]
fn chunk_sums(
    start: usize,
    fx: &mut [f64],
    fy: &mut [f64],
    fz: &mut [f64],
    mut sums: impl FnMut(usize) -> (([f64; 3], f64), ([f64; 3], f64)),
) -> [f64; 2] {
    let (mut e_inter, mut e_intra) = (0.0, 0.0);
    for k in 0..fx.len() {
        let ((fa, ea), (fb, eb)) = sums(start + k);
        fx[k] = fa[0] + fb[0];
        fy[k] = fa[1] + fb[1];
        fz[k] = fa[2] + fb[2];
        e_intra += 0.5 * ea;
        e_inter += 0.5 * eb;
    }
    [e_inter, e_intra]
}

fn chunk_portable(
    inp: &Inputs,
    start: usize,
    fx: &mut [f64],
    fy: &mut [f64],
    fz: &mut [f64],
) -> [f64; 2] {
    if inp.bounds.periodic.iter().any(|&p| p) {
        chunk_sums(start, fx, fy, fz, |i| {
            (intracellular::<true>(inp, i), intercellular::<true>(inp, i))
        })
    } else {
        chunk_sums(start, fx, fy, fz, |i| {
            (
                intracellular::<false>(inp, i),
                intercellular::<false>(inp, i),
            )
        })
    }
}

/// The intercellular sum of `intercellular` with AVX2 intrinsics: the same IEEE operations in
/// the same order per lane, so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn intercellular_avx2<const PERIODIC: bool>(inp: &Inputs, i: usize) -> ([f64; 3], f64) {
    use std::arch::x86_64::*;
    let pot = inp.pot;
    let (cut2, one, zero) = (
        _mm256_set1_pd(pot.cutoff_inter_sq),
        _mm256_set1_pd(1.0),
        _mm256_setzero_pd(),
    );
    let (min2, shift) = (
        _mm256_set1_pd(MIN_DISTANCE * MIN_DISTANCE),
        _mm256_set1_pd(pot.delta),
    );
    let (sig6, eps4) = (
        _mm256_set1_pd(pot.sigma6_inter),
        _mm256_set1_pd(pot.four_eps_inter),
    );
    let (twelve, six) = (_mm256_set1_pd(12.0), _mm256_set1_pd(6.0));
    let (mut ax, mut ay, mut az, mut ae) = (zero, zero, zero, zero);
    for_each_batch::<PERIODIC>(inp, i, |dx, dy, dz, r2| {
        // SAFETY: unaligned loads of four f64 from arrays of four.
        let (vdx, vdy, vdz, vr2) = unsafe {
            (
                _mm256_loadu_pd(dx.as_ptr()),
                _mm256_loadu_pd(dy.as_ptr()),
                _mm256_loadu_pd(dz.as_ptr()),
                _mm256_loadu_pd(r2.as_ptr()),
            )
        };
        let inside = _mm256_cmp_pd::<_CMP_LT_OQ>(vr2, cut2);
        let safe = _mm256_max_pd(_mm256_blendv_pd(one, vr2, inside), min2);
        let r = _mm256_sqrt_pd(safe);
        let shifted = _mm256_add_pd(r, shift);
        let inv2 = _mm256_div_pd(one, _mm256_mul_pd(shifted, shifted));
        let s6 = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(sig6, inv2), inv2), inv2);
        let bracket = _mm256_sub_pd(
            _mm256_mul_pd(_mm256_mul_pd(twelve, s6), s6),
            _mm256_mul_pd(six, s6),
        );
        let f = _mm256_and_pd(
            _mm256_div_pd(_mm256_mul_pd(eps4, bracket), _mm256_mul_pd(shifted, r)),
            inside,
        );
        let e = _mm256_and_pd(
            _mm256_mul_pd(eps4, _mm256_sub_pd(_mm256_mul_pd(s6, s6), s6)),
            inside,
        );
        ax = _mm256_add_pd(ax, _mm256_mul_pd(f, vdx));
        ay = _mm256_add_pd(ay, _mm256_mul_pd(f, vdy));
        az = _mm256_add_pd(az, _mm256_mul_pd(f, vdz));
        ae = _mm256_add_pd(ae, e);
    });
    let lanes = |v: __m256d| {
        let mut a = [0.0; LANES];
        // SAFETY: an unaligned store of four f64 into an array of four.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        sum_lanes(a)
    };
    ([lanes(ax), lanes(ay), lanes(az)], lanes(ae))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2(
    inp: &Inputs,
    start: usize,
    fx: &mut [f64],
    fy: &mut [f64],
    fz: &mut [f64],
) -> [f64; 2] {
    if inp.bounds.periodic.iter().any(|&p| p) {
        chunk_sums(start, fx, fy, fz, |i| {
            (
                intracellular_avx2::<true>(inp, i),
                intercellular_avx2::<true>(inp, i),
            )
        })
    } else {
        chunk_sums(start, fx, fy, fz, |i| {
            (
                intracellular_avx2::<false>(inp, i),
                intercellular_avx2::<false>(inp, i),
            )
        })
    }
}

fn chunk(inp: &Inputs, start: usize, fx: &mut [f64], fy: &mut [f64], fz: &mut [f64]) -> [f64; 2] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { chunk_avx2(inp, start, fx, fy, fz) };
    }
    chunk_portable(inp, start, fx, fy, fz)
}

impl ForceField {
    /// Evaluates all forces; returns the energies.
    pub fn compute(
        &mut self,
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
    ) -> Energies {
        let n = state.len();
        self.fx.resize(n, 0.0);
        self.fy.resize(n, 0.0);
        self.fz.resize(n, 0.0);
        self.chunk_energy.resize(n.div_ceil(CHUNK), [0.0; 2]);
        let inputs = Inputs {
            x: &state.x,
            y: &state.y,
            z: &state.z,
            offsets: &list.offsets,
            neighbors: &list.neighbors,
            bounds: state.bounds,
            pot,
        };
        self.fx
            .par_chunks_mut(CHUNK)
            .zip(self.fy.par_chunks_mut(CHUNK))
            .zip(self.fz.par_chunks_mut(CHUNK))
            .zip(self.chunk_energy.par_iter_mut())
            .enumerate()
            .for_each(|(c, (((fx, fy), fz), energy))| {
                *energy = chunk(&inputs, c * CHUNK, fx, fy, fz)
            });
        let mut total = Energies::default();
        for e in &self.chunk_energy {
            total.intercellular += e[0];
            total.intracellular += e[1];
        }
        total
    }

    /// The portable path alone (for the test that both paths agree bitwise).
    pub fn compute_portable(
        &mut self,
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
    ) -> Energies {
        let n = state.len();
        self.fx.resize(n, 0.0);
        self.fy.resize(n, 0.0);
        self.fz.resize(n, 0.0);
        let inputs = Inputs {
            x: &state.x,
            y: &state.y,
            z: &state.z,
            offsets: &list.offsets,
            neighbors: &list.neighbors,
            bounds: state.bounds,
            pot,
        };
        let mut total = Energies::default();
        for (c, ((fx, fy), fz)) in self
            .fx
            .chunks_mut(CHUNK)
            .zip(self.fy.chunks_mut(CHUNK))
            .zip(self.fz.chunks_mut(CHUNK))
            .enumerate()
        {
            let e = chunk_portable(&inputs, c * CHUNK, fx, fy, fz);
            total.intercellular += e[0];
            total.intracellular += e[1];
        }
        total
    }
}
