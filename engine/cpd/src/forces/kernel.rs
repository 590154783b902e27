//! The per-chunk kernels: intracellular pairs per cell, intercellular pairs per particle.

use super::fixed::FixedPoint;
use super::real::{Real, above};
use crate::neighbor::{SHELLS, ShellReach};
use crate::params::PARTICLES_PER_CELL;
use crate::potential::{MIN_DISTANCE, Potentials};
use crate::system::SimulationBox;

/// Width of a batch: 16 f32 or 2 × 8 f64 fill AVX-512 registers (AVX2 and SSE take 2 or 4
/// instructions per batch, with the same per-lane operations).
pub(super) const LANES: usize = 16;

/// The intercellular pair stream is evaluated whenever it holds this many pairs (a multiple of
/// `LANES`), so batches run full across particles.
pub(super) const BUFFER: usize = 64;

/// The potential constants in the kernel's precision.
#[derive(Clone, Copy)]
pub(super) struct Constants<T> {
    pub(super) four_eps_inter: T,
    pub(super) sigma6_inter: T,
    pub(super) delta: T,
    pub(super) cutoff_inter_sq: T,
    pub(super) four_eps_intra: T,
    pub(super) sigma6_intra: T,
    pub(super) spring: T,
    pub(super) cell_diameter: T,
    pub(super) min_distance_sq: T,
    pub(super) lengths: [T; 3],
    pub(super) inverse_lengths: [T; 3],
    pub(super) fixed: FixedPoint,
}

impl<T: Real> Constants<T> {
    pub(super) fn new(pot: &Potentials, bounds: &SimulationBox, fixed: FixedPoint) -> Self {
        Constants {
            four_eps_inter: T::of(pot.four_eps_inter),
            sigma6_inter: T::of(pot.sigma6_inter),
            delta: T::of(pot.delta),
            cutoff_inter_sq: T::of(pot.cutoff_inter_sq),
            four_eps_intra: T::of(pot.four_eps_intra),
            sigma6_intra: T::of(pot.sigma6_intra),
            spring: T::of(pot.spring),
            cell_diameter: T::of(pot.cell_diameter),
            min_distance_sq: T::of(MIN_DISTANCE * MIN_DISTANCE),
            lengths: bounds.lengths.map(T::of),
            inverse_lengths: std::array::from_fn(|a| {
                T::of(if bounds.periodic[a] {
                    1.0 / bounds.lengths[a]
                } else {
                    0.0
                })
            }),
            fixed,
        }
    }

    /// Minimum image along one axis; `PERIODIC` is false for an open scene, and an open axis of
    /// a periodic scene has inverse length 0 (round(0) = 0 leaves d unchanged).
    #[inline(always)]
    fn image<const PERIODIC: bool>(&self, axis: usize, d: T) -> T {
        if PERIODIC {
            d - self.lengths[axis] * (d * self.inverse_lengths[axis]).round()
        } else {
            d
        }
    }

    /// Intercellular f/r and energy (Eq. 2.1a) at r² (≥ the minimum distance²): one division,
    /// q = 1/((r + δ)² r), gives both 1/(r + δ)² = q r and 1/((r + δ) r) = q (r + δ).
    #[inline(always)]
    fn inter(&self, r2: T) -> (T, T) {
        let r = r2.sqrt();
        let shifted = r + self.delta;
        let q = T::ONE / (shifted * shifted * r);
        let inv2 = q * r;
        let s6 = self.sigma6_inter * inv2 * inv2 * inv2;
        let s12 = s6 * s6;
        let twelve = T::of(12.0);
        let six = T::of(6.0);
        let force_over_r = self.four_eps_inter * (twelve * s12 - six * s6) * (q * shifted);
        (force_over_r, self.four_eps_inter * (s12 - s6))
    }

    /// Intracellular f/r and energy (Eq. 2.1b) at r² (≥ the minimum distance²).
    #[inline(always)]
    fn intra(&self, r2: T) -> (T, T) {
        let inv2 = T::ONE / r2;
        let s6 = self.sigma6_intra * inv2 * inv2 * inv2;
        let s12 = s6 * s6;
        let r = r2.sqrt();
        let stretch = above(r - self.cell_diameter, T::ZERO);
        let twelve = T::of(12.0);
        let six = T::of(6.0);
        let half = T::of(0.5);
        let force_over_r = self.four_eps_intra * (twelve * s12 - six * s6) * inv2
            - self.spring * stretch * (r * inv2);
        let energy = self.four_eps_intra * (s12 - s6) + half * self.spring * stretch * stretch;
        (force_over_r, energy)
    }
}

/// What one chunk's kernel reads.
pub(super) struct Inputs<'a, T> {
    pub(super) x: &'a [T],
    pub(super) y: &'a [T],
    pub(super) z: &'a [T],
    pub(super) offsets: &'a [u32],
    pub(super) neighbors: &'a [u32],
    /// Per slot, the end in `neighbors` of each shell of its partners.
    pub(super) shell_end: &'a [[u32; SHELLS + 1]],
    /// The shells to visit now.
    pub(super) reach: ShellReach<'a>,
    pub(super) constants: Constants<T>,
}

/// Integer sum of lanes (any order gives the same result).
#[inline(always)]
fn total(lanes: &[i64; LANES]) -> i64 {
    lanes.iter().fold(0, |a: i64, &b| a.wrapping_add(b))
}

/// Fixed-point intercellular force (x, y, z) per memory slot: each thread adds its chunks'
/// pairs, both sides of each, into its own copy; the copies are added (and cleared) at the end.
#[derive(Debug, Default)]
pub(super) struct SlotSums {
    /// (x, y, z, 0): four lanes, so each update is one 256-bit vector addition.
    pub(super) force: Vec<[i64; 4]>,
}

impl SlotSums {
    /// `n` slots; new ones are zero.
    pub(super) fn ensure_len(&mut self, n: usize) {
        if self.force.len() != n {
            self.force.clear();
            self.force.resize(n, [0; 4]);
        }
    }

    #[inline(always)]
    fn add(&mut self, slot: usize, q: [i64; 4]) {
        add_lanes(&mut self.force[slot], q);
    }
}

/// `total += q`, lane by lane, as integers.
#[inline(always)]
pub(super) fn add_lanes(total: &mut [i64; 4], q: [i64; 4]) {
    for axis in 0..4 {
        total[axis] = total[axis].wrapping_add(q[axis]);
    }
}

/// In-range intercellular pairs awaiting evaluation: separation, r² and the two slots.
/// `BUFFER` slots plus room for one AVX-512 group past it.
pub(super) struct PairBuffer<T> {
    pub(super) dx: [T; BUFFER + LANES],
    pub(super) dy: [T; BUFFER + LANES],
    pub(super) dz: [T; BUFFER + LANES],
    pub(super) r2: [T; BUFFER + LANES],
    pub(super) owner: [u32; BUFFER + LANES],
    pub(super) partner: [u32; BUFFER + LANES],
}

impl<T: Real> PairBuffer<T> {
    fn new() -> Self {
        PairBuffer {
            dx: [T::ZERO; BUFFER + LANES],
            dy: [T::ZERO; BUFFER + LANES],
            dz: [T::ZERO; BUFFER + LANES],
            r2: [T::ZERO; BUFFER + LANES],
            owner: [0; BUFFER + LANES],
            partner: [0; BUFFER + LANES],
        }
    }

    /// Moves the pairs past the first `BUFFER` (already evaluated) to the front.
    fn shift_overflow(&mut self, count: usize) -> usize {
        for v in [&mut self.dx, &mut self.dy, &mut self.dz, &mut self.r2] {
            v.copy_within(BUFFER..count, 0);
        }
        self.owner.copy_within(BUFFER..count, 0);
        self.partner.copy_within(BUFFER..count, 0);
        count - BUFFER
    }
}

/// One batch of `LANES` pairs: f/r and energy per lane, zero beyond the first `valid` lanes.
/// Each step is its own loop over fixed-size arrays, which the compiler vectorises.
#[inline(always)]
fn batch<T: Real>(
    r2: &[T; LANES],
    valid: usize,
    min_distance_sq: T,
    term: impl Fn(T) -> (T, T),
) -> ([T; LANES], [T; LANES]) {
    let mut safe = [T::ONE; LANES];
    for l in 0..LANES {
        safe[l] = if l < valid {
            above(r2[l], min_distance_sq)
        } else {
            T::ONE
        };
    }
    let mut force_over_r = [T::ZERO; LANES];
    let mut energy = [T::ZERO; LANES];
    for l in 0..LANES {
        let (f, e) = term(safe[l]);
        force_over_r[l] = if l < valid { f } else { T::ZERO };
        energy[l] = if l < valid { e } else { T::ZERO };
    }
    (force_over_r, energy)
}

/// The lanes `k..k + LANES` of a buffer.
#[inline(always)]
fn lanes_at<T>(values: &[T], k: usize) -> &[T; LANES] {
    values[k..k + LANES].try_into().expect("a whole batch")
}

/// Evaluates the first `count` pairs of the buffer: each pair's force on both slots (Newton's
/// third law) into `sums`, its energy into the lanes.
#[inline(always)]
fn evaluate_inter<T: Real>(
    c: &Constants<T>,
    buf: &PairBuffer<T>,
    count: usize,
    energy: &mut [i64; LANES],
    sums: &mut SlotSums,
) {
    for b in 0..count.div_ceil(LANES) {
        let k = b * LANES;
        let (f, e) = batch(lanes_at(&buf.r2, k), count - k, c.min_distance_sq, |r2| {
            c.inter(r2)
        });
        let (dx, dy, dz) = (
            lanes_at(&buf.dx, k),
            lanes_at(&buf.dy, k),
            lanes_at(&buf.dz, k),
        );
        // Each pair's (x, y, z, 0) fixed-point force, so each slot update is one vector addition.
        let mut q = [[0i64; 4]; LANES];
        for l in 0..LANES {
            q[l] = [
                c.fixed.of((f[l] * dx[l]).wide()),
                c.fixed.of((f[l] * dy[l]).wide()),
                c.fixed.of((f[l] * dz[l]).wide()),
                0,
            ];
            energy[l] = energy[l].wrapping_add(c.fixed.of(e[l].wide()));
        }
        let valid = (count - k).min(LANES);
        let slots = buf.owner[k..k + valid]
            .iter()
            .zip(&buf.partner[k..k + valid]);
        for (pair, (&owner, &partner)) in q.iter().zip(slots) {
            sums.add(owner as usize, *pair);
            sums.add(partner as usize, pair.map(i64::wrapping_neg));
        }
    }
}

/// Appends the in-range half-list pairs of the particle in slot `i` to the stream at `count`,
/// evaluating full fills on the way; returns the new count (below `BUFFER`).
#[inline(always)]
fn intercellular<T: Real, const PERIODIC: bool, const WIDE: bool>(
    inp: &Inputs<T>,
    i: usize,
    buf: &mut PairBuffer<T>,
    mut count: usize,
    energy: &mut [i64; LANES],
    sums: &mut SlotSums,
) -> usize {
    let c = &inp.constants;
    let (xi, yi, zi) = (inp.x[i], inp.y[i], inp.z[i]);
    let list =
        &inp.neighbors[inp.offsets[i] as usize..inp.shell_end[i][inp.reach.last_shell(i)] as usize];
    if cfg!(target_arch = "x86_64") && WIDE {
        #[cfg(target_arch = "x86_64")]
        for group in list.chunks(T::GROUP) {
            buf.owner[count..count + T::GROUP].fill(i as u32);
            // SAFETY: WIDE is set only in the AVX-512 build, the list indices are slots, and
            // after each group the count is brought back below BUFFER.
            count = unsafe { T::compact_avx512::<PERIODIC>(inp, [xi, yi, zi], group, buf, count) };
            if count >= BUFFER {
                evaluate_inter(c, buf, BUFFER, energy, sums);
                count = buf.shift_overflow(count);
            }
        }
    } else {
        for &j in list {
            let j = j as usize;
            let dx = c.image::<PERIODIC>(0, xi - inp.x[j]);
            let dy = c.image::<PERIODIC>(1, yi - inp.y[j]);
            let dz = c.image::<PERIODIC>(2, zi - inp.z[j]);
            let r2 = dx * dx + dy * dy + dz * dz;
            buf.dx[count] = dx;
            buf.dy[count] = dy;
            buf.dz[count] = dz;
            buf.r2[count] = r2;
            buf.owner[count] = i as u32;
            buf.partner[count] = j as u32;
            count += usize::from(r2 < c.cutoff_inter_sq);
            if count == BUFFER {
                evaluate_inter(c, buf, BUFFER, energy, sums);
                count = 0;
            }
        }
    }
    count
}

/// Cells per intracellular group, one cell per lane.
const CELL_GROUP: usize = 8;

/// The intracellular forces and energies (Eq. 2.1b) of the `cells` (1 to `CELL_GROUP`) cells from
/// `first_cell` on, one cell per lane: each of the 45 pairs (a, b), a < b, once in that order
/// for all lanes, its force added to a and subtracted from b (Newton's third law). Lanes past
/// `cells` repeat the last cell and are not written. Writes the group's slots: the forces, and
/// each cell's energy on its first slot (0 on the others).
#[inline(always)]
fn intracellular_group<T: Real, const PERIODIC: bool>(
    inp: &Inputs<T>,
    first_cell: usize,
    cells: usize,
    force: [&mut [f64]; 3],
    intra: &mut [f64],
) {
    const N: usize = PARTICLES_PER_CELL;
    const G: usize = CELL_GROUP;
    let c = &inp.constants;
    let last = first_cell + cells - 1;
    // Filled in place: `array::map` and `from_fn` of arrays this large compile to copies.
    let mut p = [[[T::ZERO; G]; N]; 3];
    for (axis, v) in [inp.x, inp.y, inp.z].into_iter().enumerate() {
        for a in 0..N {
            for l in 0..G {
                p[axis][a][l] = v[(first_cell + l).min(last) * N + a];
            }
        }
    }
    let mut f = [[[T::ZERO; G]; N]; 3];
    let mut energy = [0.0f64; G];
    for a in 0..N {
        for b in a + 1..N {
            let mut d = [[T::ZERO; G]; 3];
            for axis in 0..3 {
                for l in 0..G {
                    d[axis][l] = c.image::<PERIODIC>(axis, p[axis][a][l] - p[axis][b][l]);
                }
            }
            let mut r2 = [T::ZERO; G];
            for l in 0..G {
                r2[l] = above(
                    d[0][l] * d[0][l] + d[1][l] * d[1][l] + d[2][l] * d[2][l],
                    c.min_distance_sq,
                );
            }
            let mut force_over_r = [T::ZERO; G];
            for l in 0..G {
                let (fr, e) = c.intra(r2[l]);
                force_over_r[l] = fr;
                energy[l] += e.wide();
            }
            for axis in 0..3 {
                for l in 0..G {
                    let q = force_over_r[l] * d[axis][l];
                    f[axis][a][l] += q;
                    f[axis][b][l] -= q;
                }
            }
        }
    }
    for l in 0..cells {
        for a in 0..N {
            for axis in 0..3 {
                force[axis][l * N + a] = f[axis][a][l].wide();
            }
            intra[l * N + a] = if a == 0 { energy[l] } else { 0.0 };
        }
    }
}

/// What one chunk writes, in slot order.
pub(super) struct Outputs<'a> {
    /// The intracellular forces.
    pub(super) force: [&'a mut [f64]; 3],
    /// Each cell's intracellular energy on its first slot, 0 on the others.
    pub(super) intra: &'a mut [f64],
}

/// One chunk of whole cells starting at slot `start`: their intracellular forces and energy into
/// `out`, the intercellular forces of their half-list pairs (both sides) into `sums`; returns the
/// intercellular energy of those pairs (fixed point).
#[inline(always)]
pub(super) fn chunk_kernel<T: Real, const PERIODIC: bool, const WIDE: bool>(
    inp: &Inputs<T>,
    start: usize,
    out: Outputs,
    sums: &mut SlotSums,
) -> i64 {
    const N: usize = PARTICLES_PER_CELL;
    let first_cell = start / N;
    let [fx, fy, fz] = out.force;
    let mut buf = PairBuffer::new();
    let (mut count, mut energy) = (0, [0i64; LANES]);
    let chunk_cells = fx.len() / N;
    for group in (0..chunk_cells).step_by(CELL_GROUP) {
        let cells = CELL_GROUP.min(chunk_cells - group);
        let slots = group * N..(group + cells) * N;
        intracellular_group::<T, PERIODIC>(
            inp,
            first_cell + group,
            cells,
            [
                &mut fx[slots.clone()],
                &mut fy[slots.clone()],
                &mut fz[slots.clone()],
            ],
            &mut out.intra[slots.clone()],
        );
        for local in slots {
            count = intercellular::<T, PERIODIC, WIDE>(
                inp,
                start + local,
                &mut buf,
                count,
                &mut energy,
                sums,
            );
        }
    }
    evaluate_inter(&inp.constants, &buf, count, &mut energy, sums);
    total(&energy)
}
