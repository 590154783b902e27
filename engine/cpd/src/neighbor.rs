//! Verlet list of intercellular pairs with a skin, built from a cell list; rebuilt when some
//! particle has moved more than half the skin (less a small rounding margin) since the last build.
//!
//! The list is a half list over memory slots: a pair appears once, found from the half stencil of
//! bins (the home bin and the 13 after it, so each pair of bins is searched from one side), and
//! the force kernel applies it to both particles (Newton's third law). The kernel sums the pair
//! terms in fixed point (`forces::fixed`), so neither the order of a particle's partners nor the
//! side that holds a pair changes a bit of the force: the partners are kept in the order the bins
//! give them, unsorted, and a list rebuilt at another step (a checkpoint resume) gives the same
//! trajectory. The list buffers are kept between builds; the step loop itself never allocates.
//!
//! Each particle's partners are grouped into shells by their distance at the build (the
//! [`SHELLS`] slices of the skin). Between builds the force kernel visits only the shells of
//! particle i within r_c + D_i + D, D_i its own displacement since the build and D the largest,
//! which no pair farther apart can have closed: early after a build it visits little more than
//! the pairs in range, so a thick skin (rare builds) costs little per step. Which out-of-range
//! pairs are visited changes no bit.

use crate::params::PARTICLES_PER_CELL;
use crate::system::{ParticleState, SimulationBox};
use rayon::prelude::*;

/// Shells of the skin: a pair (i, j) that was farther than r_c + D_i + D_j apart at the build
/// cannot be in range now (D_i, D_j their displacements since), so the force kernel visits only
/// the shells of i within r_c + D_i + D (D the largest displacement) — the whole skin only just
/// before the next build.
pub const SHELLS: usize = 8;

/// Added to D_i + D when choosing the shells and to 2D when deciding a rebuild, so that every pair a
/// single-precision kernel may count within r_c is visited: 1e-4 plus 1e-6 of the largest
/// coordinate (f32 distances err by under 2.5e-7 of it).
const REACH_MARGIN: f64 = 1e-4;
const REACH_MARGIN_PER_COORDINATE: f64 = 1e-6;

/// The squared inner radii of shells 1 to SHELLS: (r_c + (k − 1)w)², w = skin/SHELLS. A partner
/// at squared distance r² at the build is in shell k when it lies between the k-th and the
/// (k + 1)-th of them (shell 0 below the first), so the shell is the count of bounds at or below
/// r²: no square root or floor per partner.
fn shell_bounds(cutoff: f64, width: f64) -> [f64; SHELLS] {
    std::array::from_fn(|k| (cutoff + k as f64 * width).powi(2))
}

#[inline(always)]
fn shell_of(r2: f64, bounds: &[f64; SHELLS]) -> u8 {
    bounds.iter().map(|&b| u8::from(r2 >= b)).sum()
}

/// The larger of two displacements, NaN if either is (also as the running value of a fold): a NaN
/// displacement must win, so that the list is rebuilt (and the force reports the NaN position).
#[inline(always)]
pub(crate) fn larger_or_nan(a: f64, b: f64) -> f64 {
    if b.is_nan() || b > a { b } else { a }
}

/// Particles per parallel chunk: fixed, so the work split never depends on the thread count, and
/// whole cells, so the per-cell intracellular kernel writes only its own chunk.
pub const CHUNK: usize = 50 * PARTICLES_PER_CELL;

/// Slots per parallel task of a list build: smaller than `CHUNK`, since partner counts vary
/// more between the surface and the bulk than the force work does, and the build's tasks are
/// joined only by concatenation.
const BUILD_CHUNK: usize = 10 * PARTICLES_PER_CELL;

/// The shells of each slot's partners that a force evaluation visits: those within
/// r_c + D_i + D + margin of it at the build.
#[derive(Clone, Copy)]
pub struct ShellReach<'a> {
    moved: &'a [f64],
    /// D + margin.
    base: f64,
    inverse_width: f64,
}

impl ShellReach<'_> {
    /// The last shell to visit for the particle in `slot` (shell k ≥ 1 starts at r_c + (k − 1)w,
    /// so the shells up to ⌊(D_i + D + margin)/w⌋ + 1 hold every pair that can be in range).
    #[inline(always)]
    pub fn last_shell(&self, slot: usize) -> usize {
        // The float-to-integer cast saturates (∞ gives every shell).
        (((self.moved[slot] + self.base) * self.inverse_width) as usize + 1).min(SHELLS)
    }
}

#[derive(Debug, Default, Clone)]
pub struct VerletList {
    /// CSR over memory slots (see `particle_at`): the partners of the particle in slot s are the
    /// slots `neighbors[offsets[s]..offsets[s + 1]]`, outside its cell; each pair once, held by
    /// the particle in the earlier bin, or in the earlier slot within a bin (or, where a periodic
    /// axis has fewer than three bins, always by the earlier slot).
    pub offsets: Vec<u32>,
    pub neighbors: Vec<u32>,
    /// Per slot, where each shell of its partners ends in `neighbors`: shell 0 holds the
    /// partners within r_c at the build, shell k the partners then between r_c + (k − 1)w and
    /// r_c + kw (w = skin/SHELLS). Partners are grouped by shell; within one, in bin order.
    pub shell_end: Vec<[u32; SHELLS + 1]>,
    /// Per slot, the displacement D_i since the build (minimum image).
    moved: Vec<f64>,
    /// The largest of them, D.
    largest: f64,
    /// `REACH_MARGIN` for the coordinates of the last build.
    margin: f64,
    /// The particle in each memory slot: whole cells (a cell's ten particles stay consecutive)
    /// in the Morton order of their first particle's bin, so that neighbours in space are near in
    /// memory for the force kernels; recomputed at every build.
    pub particle_at: Vec<u32>,
    /// The slot of each particle (inverse of `particle_at`).
    pub slot_of: Vec<u32>,
    chunk_lists: Vec<Vec<u32>>,
    /// Per particle of a chunk, the cumulative partner count at the end of each shell.
    chunk_counts: Vec<Vec<[u32; SHELLS + 1]>>,
    /// Each slot's position at the last build.
    reference: [Vec<f64>; 3],
    bin_start: Vec<u32>,
    /// Each particle's bin at the last build.
    bin_of: Vec<u32>,
    bin_particles: Vec<u32>,
    /// Positions and slots in bin order, so that a bin's candidates are contiguous in memory.
    binned: [Vec<f64>; 3],
    binned_slot: Vec<u32>,
    pub builds: usize,
    pub list_cutoff: f64,
    skin: f64,
}

/// The smallest and largest coordinate along each axis.
struct Extent {
    low: [f64; 3],
    high: [f64; 3],
}

impl Extent {
    /// One parallel pass over the positions (minimum and maximum do not depend on the order).
    fn of(state: &ParticleState) -> Extent {
        let empty = || Extent {
            low: [f64::INFINITY; 3],
            high: [f64::NEG_INFINITY; 3],
        };
        (0..state.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .fold(empty, |mut e, i| {
                for (a, v) in state.position(i).into_iter().enumerate() {
                    e.low[a] = e.low[a].min(v);
                    e.high[a] = e.high[a].max(v);
                }
                e
            })
            .reduce(empty, |a, b| Extent {
                low: std::array::from_fn(|k| a.low[k].min(b.low[k])),
                high: std::array::from_fn(|k| a.high[k].max(b.high[k])),
            })
    }
}

/// The bin grid of one build.
#[derive(Debug, Clone, Copy)]
struct Grid {
    origin: [f64; 3],
    bins: [usize; 3],
    width: [f64; 3],
}

impl Grid {
    fn bin_coords(&self, bounds: &SimulationBox, p: [f64; 3]) -> [usize; 3] {
        std::array::from_fn(|a| {
            let x = bounds.fold(a, p[a]) - self.origin[a];
            // Truncation is the floor for x ≥ 0 (and NaN casts to 0).
            ((x / self.width[a]).max(0.0) as usize).min(self.bins[a] - 1)
        })
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.bins[1] + c[1]) * self.bins[0] + c[0]
    }

    /// The bin `d` (−1, 0, 1) steps from `home` along `axis`: periodic axes wrap (with fewer
    /// than three bins each image bin is visited once), open axes stop at the edge.
    fn neighbour_bin(&self, periodic: bool, axis: usize, home: usize, d: i64) -> Option<usize> {
        let m = self.bins[axis] as i64;
        let v = home as i64 + d;
        if periodic {
            (m >= 3 || d == 0 || (m == 2 && d == -1)).then(|| v.rem_euclid(m) as usize)
        } else {
            (0..m).contains(&v).then_some(v as usize)
        }
    }

    /// Whether each pair of bins can be visited from one side only: every periodic axis has
    /// three bins or more, so a bin's forward and backward neighbours differ.
    fn has_half_stencil(&self, bounds: &SimulationBox) -> bool {
        (0..3).all(|a| !bounds.periodic[a] || self.bins[a] >= 3)
    }

    /// The candidates of the bins around `home`, as ranges of the binned arrays (bins
    /// consecutive along x are contiguous there, so each (y, z) row of the stencil is one range,
    /// two where x wraps). With `half`, only the home bin and the 13 neighbours after it (in z,
    /// then y, then x) are visited, so a pair of bins is seen from the earlier one only, and
    /// every candidate outside the particle's cell in a neighbour is a partner; otherwise all 27
    /// bins, each once, and only candidates in slots after the particle's cell are partners (as
    /// in the home bin of a half stencil). Writes `out` and returns how many.
    fn stencil(
        &self,
        bounds: &SimulationBox,
        home: [usize; 3],
        bin_start: &[u32],
        half: bool,
        out: &mut [StencilRange; 27],
    ) -> usize {
        let periodic = bounds.periodic;
        let mut count = 0;
        let mut push = |x0: usize, x1: usize, y: usize, z: usize, keeps_lower_slots: bool| {
            out[count] = StencilRange {
                candidates: bin_start[self.index([x0, y, z])] as usize
                    ..bin_start[self.index([x1, y, z]) + 1] as usize,
                keeps_lower_slots,
            };
            count += 1;
        };
        for dz in -1..=1 {
            let Some(z) = self.neighbour_bin(periodic[2], 2, home[2], dz) else {
                continue;
            };
            for dy in -1..=1 {
                let Some(y) = self.neighbour_bin(periodic[1], 1, home[1], dy) else {
                    continue;
                };
                if half && (dz, dy) < (0, 0) {
                    continue;
                }
                if half && (dz, dy) == (0, 0) {
                    push(home[0], home[0], y, z, false);
                    if let Some(x) = self.neighbour_bin(periodic[0], 0, home[0], 1) {
                        push(x, x, y, z, true);
                    }
                    continue;
                }
                // The x bins of the row in increasing order, merged into runs.
                let mut xs = [usize::MAX; 3];
                for (slot, d) in xs.iter_mut().zip(-1..=1) {
                    if let Some(x) = self.neighbour_bin(periodic[0], 0, home[0], d) {
                        *slot = x;
                    }
                }
                xs.sort_unstable();
                let mut run: Option<(usize, usize)> = None;
                for x in xs.into_iter().filter(|&x| x != usize::MAX) {
                    run = match run {
                        Some((x0, x1)) if x1 + 1 == x => Some((x0, x)),
                        Some((x0, x1)) => {
                            push(x0, x1, y, z, half);
                            Some((x, x))
                        }
                        None => Some((x, x)),
                    };
                }
                if let Some((x0, x1)) = run {
                    push(x0, x1, y, z, half);
                }
            }
        }
        count
    }
}

/// One range of a particle's stencil in the binned arrays.
#[derive(Clone, Default)]
struct StencilRange {
    candidates: std::ops::Range<usize>,
    /// Whether candidates in slots before the particle's cell are partners too (the neighbour
    /// bins of a half stencil).
    keeps_lower_slots: bool,
}

/// One particle's selected partners during a build: slots and squared distances.
#[derive(Default)]
struct Selected {
    slot: Vec<u32>,
    r2: Vec<f64>,
    shell: Vec<u8>,
}

impl Selected {
    fn reserve(&mut self, len: usize) {
        if self.slot.len() < len {
            self.slot.resize(len, 0);
            self.r2.resize(len, 0.0);
            self.shell.resize(len, 0);
        }
    }
}

/// The binned particles a build selects its partners from.
struct Candidates<'a> {
    x: &'a [f64],
    y: &'a [f64],
    z: &'a [f64],
    slot: &'a [u32],
    bounds: SimulationBox,
    cutoff_sq: f64,
}

impl Candidates<'_> {
    /// Slots an AVX-512 selection may write past the count.
    const GROUP: usize = 8;

    fn wide_available() -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("popcnt")
        }
        #[cfg(not(target_arch = "x86_64"))]
        false
    }

    /// Appends to `out` at `found` the slots and squared distances of the candidates of `range`
    /// within the list cutoff of `at` and outside the slots `excluded` (the particle's cell, and
    /// the slots before it where the stencil sees both sides of a pair); returns the new count.
    /// `out` has `range.len() + GROUP` free slots. Branch-free: every candidate is written, the
    /// count advances only for a partner.
    #[inline(always)]
    fn select(
        &self,
        at: [f64; 3],
        excluded: std::ops::Range<u32>,
        range: std::ops::Range<usize>,
        out: &mut Selected,
        mut found: usize,
        wide: bool,
    ) -> usize {
        #[cfg(target_arch = "x86_64")]
        if wide {
            // SAFETY: AVX-512F/VL are present (`wide`), and `out` has the free slots.
            return unsafe { self.select_avx512(at, excluded, range, out, found) };
        }
        let b = &self.bounds;
        for m in range {
            let dx = b.wrap_delta(0, at[0] - self.x[m]);
            let dy = b.wrap_delta(1, at[1] - self.y[m]);
            let dz = b.wrap_delta(2, at[2] - self.z[m]);
            let r2 = dx * dx + dy * dy + dz * dz;
            let slot = self.slot[m];
            out.slot[found] = slot;
            out.r2[found] = r2;
            found += usize::from(r2 < self.cutoff_sq && !excluded.contains(&slot));
        }
        found
    }

    /// `select` eight candidates at a time with compress stores (the minimum image of a periodic
    /// axis as in `SimulationBox::wrap_delta`, but rounding ties to even: a pair exactly half a
    /// box apart has the same distance either way).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,popcnt")]
    unsafe fn select_avx512(
        &self,
        at: [f64; 3],
        excluded: std::ops::Range<u32>,
        range: std::ops::Range<usize>,
        out: &mut Selected,
        mut found: usize,
    ) -> usize {
        use std::arch::x86_64::*;
        let (ax, ay, az) = (
            _mm512_set1_pd(at[0]),
            _mm512_set1_pd(at[1]),
            _mm512_set1_pd(at[2]),
        );
        let b = &self.bounds;
        let image = |axis: usize, d: __m512d| {
            if b.periodic[axis] {
                let length = _mm512_set1_pd(b.lengths[axis]);
                let turns = _mm512_roundscale_pd::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
                    _mm512_div_pd(d, length),
                );
                _mm512_sub_pd(d, _mm512_mul_pd(length, turns))
            } else {
                d
            }
        };
        let (cut, below, above) = (
            _mm512_set1_pd(self.cutoff_sq),
            _mm256_set1_epi32(excluded.start as i32),
            _mm256_set1_epi32(excluded.end as i32),
        );
        let mut m = range.start;
        while m < range.end {
            let lanes = ((1u32 << (range.end - m).min(8)) - 1) as __mmask8;
            // SAFETY: the masked loads read only indices below range.end; `out` has eight free
            // slots at `found` (the caller's contract).
            unsafe {
                let dx = image(
                    0,
                    _mm512_sub_pd(ax, _mm512_maskz_loadu_pd(lanes, self.x.as_ptr().add(m))),
                );
                let dy = image(
                    1,
                    _mm512_sub_pd(ay, _mm512_maskz_loadu_pd(lanes, self.y.as_ptr().add(m))),
                );
                let dz = image(
                    2,
                    _mm512_sub_pd(az, _mm512_maskz_loadu_pd(lanes, self.z.as_ptr().add(m))),
                );
                let r2 = _mm512_add_pd(
                    _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
                    _mm512_mul_pd(dz, dz),
                );
                let slots =
                    _mm256_maskz_loadu_epi32(lanes, self.slot.as_ptr().add(m) as *const i32);
                let keep = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(lanes, r2, cut)
                    & (_mm256_cmplt_epu32_mask(slots, below)
                        | _mm256_cmpge_epu32_mask(slots, above));
                _mm256_storeu_si256(
                    out.slot.as_mut_ptr().add(found) as *mut __m256i,
                    _mm256_maskz_compress_epi32(keep, slots),
                );
                _mm512_storeu_pd(
                    out.r2.as_mut_ptr().add(found),
                    _mm512_maskz_compress_pd(keep, r2),
                );
                found += keep.count_ones() as usize;
            }
            m += 8;
        }
        found
    }
}

impl VerletList {
    pub fn new(cutoff: f64, skin: f64) -> Self {
        VerletList {
            list_cutoff: cutoff + skin,
            skin,
            ..Default::default()
        }
    }

    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Orders the cells by the Morton code of their first particle's bin (ties by cell index).
    fn order_cells(&mut self, bin_of: &[u32], grid: &Grid, cells: usize) {
        let spread = |mut v: u64| {
            // Bits of v (< 2^21) three apart.
            v &= 0x1f_ffff;
            v = (v | v << 32) & 0x1f_0000_0000_ffff;
            v = (v | v << 16) & 0x1f_0000_ff00_00ff;
            v = (v | v << 8) & 0x100f_00f0_0f00_f00f;
            v = (v | v << 4) & 0x10c3_0c30_c30c_30c3;
            (v | v << 2) & 0x1249_2492_4924_9249
        };
        let mut keyed: Vec<(u64, u32)> = (0..cells)
            .map(|c| {
                let bin = bin_of[c * PARTICLES_PER_CELL] as usize;
                let (bx, by) = (grid.bins[0], grid.bins[1]);
                let coords = [bin % bx, (bin / bx) % by, bin / (bx * by)];
                let code = spread(coords[0] as u64)
                    | spread(coords[1] as u64) << 1
                    | spread(coords[2] as u64) << 2;
                (code, c as u32)
            })
            .collect();
        keyed.sort_unstable();
        self.particle_at.clear();
        self.particle_at.extend(keyed.iter().flat_map(|&(_, c)| {
            (0..PARTICLES_PER_CELL as u32).map(move |k| c * PARTICLES_PER_CELL as u32 + k)
        }));
        self.slot_of.clear();
        self.slot_of.resize(self.particle_at.len(), 0);
        for (slot, &p) in self.particle_at.iter().enumerate() {
            self.slot_of[p as usize] = slot as u32;
        }
    }

    /// Readies the list for the current positions: rebuilds it when some particle moved more
    /// than (skin − margin)/2 since the last build (minimum image), and otherwise sets `reach` to
    /// the shells the largest displacement D since then requires (pairs within r_c + 2D + margin
    /// at the build).
    pub fn refresh(&mut self, state: &ParticleState) {
        if self.reference[0].len() != state.len() {
            self.build(state);
            return;
        }
        let b = &state.bounds;
        let (reference, particle_at) = (&self.reference, &self.particle_at);
        self.moved
            .par_iter_mut()
            .with_min_len(CHUNK)
            .enumerate()
            .for_each(|(s, moved)| {
                let i = particle_at[s] as usize;
                let dx = b.wrap_delta(0, state.x[i] - reference[0][s]);
                let dy = b.wrap_delta(1, state.y[i] - reference[1][s]);
                let dz = b.wrap_delta(2, state.z[i] - reference[2][s]);
                *moved = (dx * dx + dy * dy + dz * dz).sqrt();
            });
        let largest = self.moved.iter().copied().fold(0.0, larger_or_nan);
        if !self.accept(largest) {
            self.build(state);
        }
    }

    /// Keeps the list for the displacements since the build now in `moved` (of which D is the
    /// largest), or returns false when it must be rebuilt (D beyond (skin − margin)/2, or NaN).
    pub fn accept(&mut self, largest_displacement: f64) -> bool {
        let keep = 2.0 * largest_displacement + self.margin <= self.skin;
        if keep {
            self.largest = largest_displacement;
        }
        keep
    }

    /// Each slot's position at the last build, per axis (the origin of the displacements), the
    /// particle in each slot, and each slot's displacement since the build (for the caller that
    /// moves the particles to write, before it calls `accept`).
    pub fn moving(&mut self) -> ([&[f64]; 3], &[u32], &mut [f64]) {
        let [x, y, z] = &self.reference;
        ([x, y, z], &self.particle_at, &mut self.moved)
    }

    /// Which shells of its partners a force evaluation must visit for each slot now.
    pub fn reach(&self) -> ShellReach<'_> {
        let width = self.skin / SHELLS as f64;
        ShellReach {
            moved: &self.moved,
            base: self.largest + self.margin,
            inverse_width: if width > 0.0 {
                1.0 / width
            } else {
                f64::INFINITY
            },
        }
    }

    pub fn build(&mut self, state: &ParticleState) {
        let n = state.len();
        let b = state.bounds;
        let rc = self.list_cutoff;
        let coords = [&state.x, &state.y, &state.z];
        let extent = Extent::of(state);
        let grid = Grid {
            origin: std::array::from_fn(|a| if b.periodic[a] { 0.0 } else { extent.low[a] }),
            bins: std::array::from_fn(|a| {
                let length = if b.periodic[a] {
                    b.lengths[a]
                } else {
                    (extent.high[a] - extent.low[a]).max(rc)
                };
                ((length / rc).floor() as usize).clamp(1, 1024)
            }),
            width: [0.0; 3],
        };
        let grid = Grid {
            width: std::array::from_fn(|a| {
                if b.periodic[a] {
                    b.lengths[a] / grid.bins[a] as f64
                } else {
                    ((extent.high[a] - grid.origin[a]) / grid.bins[a] as f64).max(rc)
                        * (1.0 + 1e-12)
                }
            }),
            ..grid
        };
        // Counting sort of particles into bins.
        let total_bins = grid.bins.iter().product::<usize>();
        self.bin_start.clear();
        self.bin_start.resize(total_bins + 1, 0);
        let mut bin_of = std::mem::take(&mut self.bin_of);
        (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| grid.index(grid.bin_coords(&b, state.position(i))) as u32)
            .collect_into_vec(&mut bin_of);
        for &bin in &bin_of {
            self.bin_start[bin as usize + 1] += 1;
        }
        for k in 0..total_bins {
            self.bin_start[k + 1] += self.bin_start[k];
        }
        self.bin_particles.clear();
        self.bin_particles.resize(n, 0);
        let mut fill = self.bin_start.clone();
        for (i, &bin) in bin_of.iter().enumerate() {
            self.bin_particles[fill[bin as usize] as usize] = i as u32;
            fill[bin as usize] += 1;
        }
        for (sorted, c) in self.binned.iter_mut().zip(coords) {
            sorted.clear();
            sorted.extend(self.bin_particles.iter().map(|&i| c[i as usize]));
        }
        self.order_cells(&bin_of, &grid, state.cells());
        self.bin_of = bin_of;
        self.binned_slot.clear();
        self.binned_slot
            .extend(self.bin_particles.iter().map(|&i| self.slot_of[i as usize]));
        let chunks = n.div_ceil(BUILD_CHUNK);
        self.chunk_lists.resize_with(chunks, Vec::new);
        self.chunk_counts.resize_with(chunks, Vec::new);
        let candidates = Candidates {
            x: &self.binned[0],
            y: &self.binned[1],
            z: &self.binned[2],
            slot: &self.binned_slot,
            bounds: b,
            cutoff_sq: rc * rc,
        };
        let bin_start = &self.bin_start;
        let bounds_sq = shell_bounds(rc - self.skin, self.skin / SHELLS as f64);
        let particle_at = &self.particle_at;
        let wide = Candidates::wide_available();
        let half = grid.has_half_stencil(&b);
        self.chunk_lists
            .par_iter_mut()
            .zip(self.chunk_counts.par_iter_mut())
            .enumerate()
            .for_each(|(c, (list, counts))| {
                list.clear();
                counts.clear();
                let mut selected = Selected::default();
                // The stencil's candidate ranges, reused while consecutive particles share a
                // home bin (slots follow the bins' Morton order, so they mostly do).
                let mut stencil: [StencilRange; 27] = Default::default();
                let mut ranges = 0;
                let mut last_home = None;
                let first = c * BUILD_CHUNK;
                let last = (first + BUILD_CHUNK).min(n);
                for (slot, &i) in (first..).zip(&particle_at[first..last]) {
                    let i = i as usize;
                    let home = grid.bin_coords(&b, state.position(i));
                    if last_home != Some(home) {
                        ranges = grid.stencil(&b, home, bin_start, half, &mut stencil);
                        let candidates_in_stencil = stencil[..ranges]
                            .iter()
                            .map(|r| r.candidates.len())
                            .sum::<usize>();
                        selected.reserve(candidates_in_stencil + Candidates::GROUP);
                        last_home = Some(home);
                    }
                    let cell_start = (slot / PARTICLES_PER_CELL * PARTICLES_PER_CELL) as u32;
                    let next_cell = cell_start + PARTICLES_PER_CELL as u32;
                    let mut found = 0;
                    for range in &stencil[..ranges] {
                        let excluded = if range.keeps_lower_slots {
                            cell_start..next_cell
                        } else {
                            0..next_cell
                        };
                        found = candidates.select(
                            state.position(i),
                            excluded,
                            range.candidates.clone(),
                            &mut selected,
                            found,
                            wide,
                        );
                    }
                    // Counting sort of the partners by shell.
                    let mut ends = [0u32; SHELLS + 1];
                    for k in 0..found {
                        let shell = shell_of(selected.r2[k], &bounds_sq);
                        selected.shell[k] = shell;
                        ends[shell as usize] += 1;
                    }
                    let mut start = [0usize; SHELLS + 1];
                    let mut total = 0;
                    for (shell, end) in ends.iter_mut().enumerate() {
                        start[shell] = list.len() + total as usize;
                        total += *end;
                        *end = total;
                    }
                    list.resize(list.len() + found, 0);
                    for k in 0..found {
                        let shell = selected.shell[k] as usize;
                        list[start[shell]] = selected.slot[k];
                        start[shell] += 1;
                    }
                    counts.push(ends);
                }
            });
        self.concatenate_chunks(n);
        let largest_coordinate = (0..3)
            .map(|a| extent.low[a].abs().max(extent.high[a].abs()))
            .fold(0.0, f64::max);
        self.margin = REACH_MARGIN + REACH_MARGIN_PER_COORDINATE * (largest_coordinate + self.skin);
        self.moved.clear();
        self.moved.resize(n, 0.0);
        self.largest = 0.0;
        let particle_at = &self.particle_at;
        for (r, c) in self.reference.iter_mut().zip(coords) {
            r.resize(n, 0.0);
            r.par_chunks_mut(CHUNK)
                .zip(particle_at.par_chunks(CHUNK))
                .for_each(|(r, slots)| {
                    for (r, &i) in r.iter_mut().zip(slots) {
                        *r = c[i as usize];
                    }
                });
        }
        self.builds += 1;
    }

    /// Joins the build tasks' partner lists and shell counts into the CSR arrays, each task's
    /// part copied in parallel at the offset of the partners of the tasks before it.
    fn concatenate_chunks(&mut self, n: usize) {
        let total: usize = self.chunk_lists.iter().map(Vec::len).sum();
        self.neighbors.resize(total, 0);
        self.offsets.resize(n + 1, 0);
        self.offsets[0] = 0;
        self.shell_end.resize(n, [0; SHELLS + 1]);
        let mut parts = Vec::with_capacity(self.chunk_lists.len());
        let (mut neighbors, mut offsets, mut shell_end) = (
            &mut self.neighbors[..],
            &mut self.offsets[1..],
            &mut self.shell_end[..],
        );
        let mut base = 0;
        for (list, counts) in self.chunk_lists.iter().zip(&self.chunk_counts) {
            let (these_neighbors, rest) = neighbors.split_at_mut(list.len());
            neighbors = rest;
            let (these_offsets, rest) = offsets.split_at_mut(counts.len());
            offsets = rest;
            let (these_ends, rest) = shell_end.split_at_mut(counts.len());
            shell_end = rest;
            parts.push((
                these_neighbors,
                these_offsets,
                these_ends,
                list,
                counts,
                base,
            ));
            base += list.len() as u32;
        }
        parts
            .into_par_iter()
            .for_each(|(neighbors, offsets, shell_end, list, counts, base)| {
                neighbors.copy_from_slice(list);
                let mut start = base;
                for ((offset, shell_end), ends) in offsets.iter_mut().zip(shell_end).zip(counts) {
                    *shell_end = ends.map(|e| start + e);
                    start += ends[SHELLS];
                    *offset = start;
                }
            });
    }
}
