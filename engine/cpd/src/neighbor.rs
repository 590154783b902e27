//! Verlet list of intercellular pairs with a skin, built from a cell list; rebuilt when some
//! particle has moved more than half the skin since the last build.
//!
//! The list is full (each pair appears for both particles), so every particle sums its own force
//! and the force loop writes disjoint memory: no atomics, no reductions, and a result that does
//! not depend on the number of threads. Each particle's neighbours are sorted by index, so the
//! summation order — and therefore every bit of the force — does not depend on when the list was
//! built (a checkpoint resume rebuilds it at another step and must give the same trajectory).
//! The list buffers are kept between builds; the step loop itself never allocates.

use crate::params::PARTICLES_PER_CELL;
use crate::system::{ParticleState, SimulationBox};
use rayon::prelude::*;

/// Particles per parallel chunk (fixed, so the work split never depends on the thread count).
pub const CHUNK: usize = 512;

#[derive(Debug, Default, Clone)]
pub struct VerletList {
    /// CSR: neighbours of particle i are `neighbors[offsets[i]..offsets[i + 1]]`.
    pub offsets: Vec<u32>,
    pub neighbors: Vec<u32>,
    chunk_lists: Vec<Vec<u32>>,
    chunk_counts: Vec<Vec<u32>>,
    reference: [Vec<f64>; 3],
    bin_start: Vec<u32>,
    bin_particles: Vec<u32>,
    /// Positions in bin order, so that a bin's candidates are contiguous in memory.
    binned: [Vec<f64>; 3],
    pub builds: usize,
    pub list_cutoff: f64,
    skin: f64,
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
            ((x / self.width[a]).floor().max(0.0) as usize).min(self.bins[a] - 1)
        })
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.bins[1] + c[1]) * self.bins[0] + c[0]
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

    /// Whether any particle moved more than skin/2 since the last build (minimum image).
    pub fn needs_rebuild(&self, state: &ParticleState) -> bool {
        if self.reference[0].len() != state.len() {
            return true;
        }
        let limit = 0.25 * self.skin * self.skin;
        let b = &state.bounds;
        (0..state.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .any(|i| {
                let dx = b.wrap_delta(0, state.x[i] - self.reference[0][i]);
                let dy = b.wrap_delta(1, state.y[i] - self.reference[1][i]);
                let dz = b.wrap_delta(2, state.z[i] - self.reference[2][i]);
                dx * dx + dy * dy + dz * dz > limit
            })
    }

    pub fn build(&mut self, state: &ParticleState) {
        let n = state.len();
        let b = state.bounds;
        let rc = self.list_cutoff;
        let coords = [&state.x, &state.y, &state.z];
        let grid = Grid {
            origin: std::array::from_fn(|a| {
                if b.periodic[a] {
                    0.0
                } else {
                    coords[a].iter().copied().fold(f64::INFINITY, f64::min)
                }
            }),
            bins: std::array::from_fn(|a| {
                let extent = if b.periodic[a] {
                    b.lengths[a]
                } else {
                    let (lo, hi) = coords[a]
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                            (l.min(v), h.max(v))
                        });
                    (hi - lo).max(rc)
                };
                ((extent / rc).floor() as usize).clamp(1, 1024)
            }),
            width: [0.0; 3],
        };
        let grid = Grid {
            width: std::array::from_fn(|a| {
                if b.periodic[a] {
                    b.lengths[a] / grid.bins[a] as f64
                } else {
                    let hi = coords[a].iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    ((hi - grid.origin[a]) / grid.bins[a] as f64).max(rc) * (1.0 + 1e-12)
                }
            }),
            ..grid
        };
        // Counting sort of particles into bins.
        let total_bins = grid.bins.iter().product::<usize>();
        self.bin_start.clear();
        self.bin_start.resize(total_bins + 1, 0);
        let bin_of: Vec<u32> = (0..n)
            .map(|i| grid.index(grid.bin_coords(&b, state.position(i))) as u32)
            .collect();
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
        let chunks = n.div_ceil(CHUNK);
        self.chunk_lists.resize_with(chunks, Vec::new);
        self.chunk_counts.resize_with(chunks, Vec::new);
        let rc2 = rc * rc;
        let (bin_start, bin_particles) = (&self.bin_start, &self.bin_particles);
        let [bx, by, bz] = &self.binned;
        let periodic = b.periodic.iter().any(|&p| p);
        self.chunk_lists
            .par_iter_mut()
            .zip(self.chunk_counts.par_iter_mut())
            .enumerate()
            .for_each(|(c, (list, counts))| {
                list.clear();
                counts.clear();
                let mut scratch: Vec<u32> = Vec::new();
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    let cell_i = i / PARTICLES_PER_CELL;
                    let home = grid.bin_coords(&b, state.position(i));
                    scratch.clear();
                    for dz in -1i64..=1 {
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                let d = [dx, dy, dz];
                                let mut nb = [0usize; 3];
                                let mut skip = false;
                                for a in 0..3 {
                                    let m = grid.bins[a] as i64;
                                    let v = home[a] as i64 + d[a];
                                    if b.periodic[a] {
                                        // Fewer than 3 bins: visit each image bin once.
                                        if m < 3 && d[a] != 0 && (m == 1 || d[a] == 1) {
                                            skip = true;
                                        }
                                        nb[a] = v.rem_euclid(m) as usize;
                                    } else if v < 0 || v >= m {
                                        skip = true;
                                    } else {
                                        nb[a] = v as usize;
                                    }
                                }
                                if skip {
                                    continue;
                                }
                                let k = grid.index(nb);
                                let (xi, yi, zi) = (state.x[i], state.y[i], state.z[i]);
                                for m in bin_start[k] as usize..bin_start[k + 1] as usize {
                                    let (mut ddx, mut ddy, mut ddz) =
                                        (xi - bx[m], yi - by[m], zi - bz[m]);
                                    if periodic {
                                        ddx = b.wrap_delta(0, ddx);
                                        ddy = b.wrap_delta(1, ddy);
                                        ddz = b.wrap_delta(2, ddz);
                                    }
                                    let j = bin_particles[m];
                                    if ddx * ddx + ddy * ddy + ddz * ddz < rc2
                                        && j as usize / PARTICLES_PER_CELL != cell_i
                                    {
                                        scratch.push(j);
                                    }
                                }
                            }
                        }
                    }
                    scratch.sort_unstable();
                    scratch.dedup();
                    counts.push(scratch.len() as u32);
                    list.extend_from_slice(&scratch);
                }
            });
        self.offsets.clear();
        self.offsets.push(0);
        self.neighbors.clear();
        for (list, counts) in self.chunk_lists.iter().zip(&self.chunk_counts) {
            for &c in counts {
                let last = *self.offsets.last().expect("starts with 0");
                self.offsets.push(last + c);
            }
            self.neighbors.extend_from_slice(list);
        }
        for (r, c) in self.reference.iter_mut().zip(coords) {
            r.clear();
            r.extend_from_slice(c);
        }
        self.builds += 1;
    }
}
