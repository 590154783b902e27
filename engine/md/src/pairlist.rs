//! Cluster pair list (GROMACS nbnxm-style) for the cutoff nonbonded terms in an orthorhombic box.
//!
//! **Clusters.** At a build every atom is wrapped into the box (its image, an integer vector, is
//! kept so that later positions are wrapped the same way), the box is cut into a grid of columns
//! along x and y about as wide as a cluster of [`CLUSTER_SIZE`] atoms is tall, each column is
//! sorted by z and cut into clusters of `CLUSTER_SIZE` consecutive atoms (the last one padded).
//! Slot `8c + a` holds atom `a` of cluster `c`: spatially sorted, so the kernels read neighbours
//! from contiguous memory. Clusters are ordered column by column (x major), each column from
//! low z to high z.
//!
//! **Cluster pairs.** For every i-cluster the j-clusters are searched in the columns that reach
//! within r_list = r_c + buffer of its bounding box. Each stencil column, and each z image of it,
//! carries one periodic image shift S = k ⊙ L (k ∈ {−1, 0, 1}³), fixed per column: no division
//! or rounding per candidate. A candidate whose bounding box lies within r_list is kept with a
//! 64-bit mask whose bit 8a + b says that atom a of the i-cluster and atom b of the j-cluster
//! (seen at p_j + S) are within r_list at the build, are not excluded (1-2, 1-3, 1-4) and are not
//! padding. Pairs farther than r_list at the build cannot come within r_c before the next
//! rebuild, so the masks list exactly the pairs within r_list, each once, and the kernels never
//! look at anything else.
//!
//! **Each pair once.** The unordered cluster pair {c, c'} (c ≠ c') is stored on the side of c
//! when c < c' and c + c' is even, or c > c' and c + c' is odd: every i-cluster carries about
//! half of its neighbours wherever it sits in the sorted order (storing at the lower index would
//! give the first x-rows all their periodic neighbours and the last ones none). A cluster and its
//! own image: S = 0 keeps the upper triangle b > a; of S and −S only the one with the larger
//! shift index is kept. A box edge of at least 2 r_list makes at most one image of any atom pair
//! lie within r_list.
//!
//! **Chunks.** The i-clusters are split into a fixed number of contiguous chunks (a function of
//! the cluster count only). A chunk is built in parallel and evaluated in parallel with its own
//! force buffer; the kernels reduce the buffers in chunk order, so lists and forces are bitwise
//! the same on any thread count. Every buffer a build fills is kept for the next one.
//!
//! **Per-atom lists** (optional, for the double-precision sum): the same pairs regrouped by atom,
//! the pair {i, j} stored at i when i < j and i + j is even or i > j and i + j is odd (balanced
//! list lengths), partners ascending. This order depends only on which pairs lie within r_list,
//! so a sum over it that skips pairs beyond r_c gives the same bits whenever the list was built:
//! a run resumed from a checkpoint (which rebuilds its list from other positions) continues
//! bitwise.
//!
//! **Rebuild policy.** Exact: the list stays valid while no atom has moved more than buffer/2
//! since the build ([`PairList::needs_rebuild`]). Scheduled (GROMACS's Verlet-buffer scheme,
//! [`crate::verlet_buffer`]): the list is built with whole tile rows
//! ([`PairList::set_row_masks`]) every so many steps and pruned to an inner radius in between
//! ([`PairList::prune`]); pairs that come within r_c before the next build or prune are missed,
//! at the energy drift the schedule was chosen for.

use rayon::prelude::*;

use crate::vector::Vec3;

/// Atoms per cluster; a cluster pair is an 8 × 8 tile of atom pairs.
pub const CLUSTER_SIZE: usize = 8;
/// Force pages (the grain of the per-chunk force buffers) are this many clusters.
pub(crate) const PAGE_CLUSTERS: usize = 32;
/// Slots per force page.
pub(crate) const PAGE_SLOTS: usize = PAGE_CLUSTERS * CLUSTER_SIZE;
/// Upper bound on the number of chunks (parallel grain of build and kernels).
const MAX_CHUNKS: usize = 16;
/// Index of the zero shift among the 27 image shifts (k + 1 in base 3, x major).
pub const ZERO_SHIFT: u32 = 13;
/// The atom of a padding slot.
pub(crate) const NO_ATOM: u32 = u32::MAX;
/// Bits 8a + b with b > a: the upper triangle of a cluster with itself.
const UPPER_TRIANGLE: u64 = {
    let mut mask = 0u64;
    let mut a = 0;
    while a < 8 {
        let mut b = a + 1;
        while b < 8 {
            mask |= 1 << (8 * a + b);
            b += 1;
        }
        a += 1;
    }
    mask
};

/// Sorted excluded partners of every atom (both directions), CSR layout.
#[derive(Clone, Debug)]
pub struct ExclusionTable {
    start: Vec<usize>,
    partners: Vec<usize>,
}

impl ExclusionTable {
    pub fn new(n_atoms: usize, exclusions: &[[usize; 2]]) -> Self {
        let mut count = vec![0usize; n_atoms + 1];
        for &[i, j] in exclusions {
            count[i + 1] += 1;
            count[j + 1] += 1;
        }
        for a in 0..n_atoms {
            count[a + 1] += count[a];
        }
        let mut fill = count.clone();
        let mut partners = vec![0; count[n_atoms]];
        for &[i, j] in exclusions {
            partners[fill[i]] = j;
            fill[i] += 1;
            partners[fill[j]] = i;
            fill[j] += 1;
        }
        for a in 0..n_atoms {
            partners[count[a]..count[a + 1]].sort_unstable();
        }
        Self {
            start: count,
            partners,
        }
    }

    #[inline]
    pub fn excludes(&self, i: usize, j: usize) -> bool {
        self.partners(i).binary_search(&j).is_ok()
    }

    /// The excluded partners of atom i, ascending.
    #[inline]
    pub fn partners(&self, i: usize) -> &[usize] {
        &self.partners[self.start[i]..self.start[i + 1]]
    }
}

/// Minimum-image displacement r_i − r_j in an orthorhombic box.
#[inline]
pub fn minimum_image(d: Vec3, box_nm: Vec3) -> Vec3 {
    let mut out = d;
    for a in 0..3 {
        out[a] -= box_nm[a] * (d[a] / box_nm[a]).round();
    }
    out
}

/// The image vector k of shift index `shift` (0..27): S = k ⊙ L.
#[inline]
pub fn shift_image(shift: u32) -> [i32; 3] {
    let s = shift as i32;
    [s / 9 - 1, (s / 3) % 3 - 1, s % 3 - 1]
}

/// The 27 shift vectors k ⊙ L of a box, by shift index.
pub fn shift_vectors(box_nm: Vec3) -> [Vec3; 27] {
    std::array::from_fn(|s| {
        let k = shift_image(s as u32);
        std::array::from_fn(|a| k[a] as f64 * box_nm[a])
    })
}

/// One cluster pair: the i-cluster of its entry against cluster `j_cluster` at image `shift`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClusterPair {
    pub j_cluster: u32,
    /// Index of the image shift S added to the j positions (see [`shift_image`]).
    pub shift: u32,
    /// Bit 8a + b: atom a of the i-cluster with atom b of the j-cluster is in the list.
    pub mask: u64,
}

/// An i-cluster with its cluster pairs `pairs[first_pair..end_pair]` of the same chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClusterEntry {
    pub i_cluster: u32,
    pub first_pair: u32,
    pub end_pair: u32,
}

/// A contiguous range of i-clusters with their cluster pairs.
#[derive(Clone, Debug, Default)]
pub struct ListChunk {
    pub entries: Vec<ClusterEntry>,
    pub pairs: Vec<ClusterPair>,
    /// Force pages (of [`PAGE_SLOTS`] slots) that this chunk's pairs write to, ascending.
    pub(crate) pages: Vec<u32>,
    /// The same pages as a bit set.
    page_bits: Vec<u64>,
    n_pairs: usize,
    /// Build scratch: exclusion bits of the current i-cluster against every cluster (all zero
    /// between i-clusters) and the clusters whose bits are set.
    exclusion_bits: Vec<u64>,
    excluded_clusters: Vec<u32>,
}

/// Atoms per block of the parallel sort of the per-atom lists.
const SORT_BLOCK: usize = 512;

/// Sorts `values` ascending by `passes` LSD radix passes of 8 bits (every value < 2^(8 passes)).
fn radix_sort(values: &mut [u32], scratch: &mut Vec<u32>, passes: u32) {
    if values.len() <= 64 {
        values.sort_unstable();
        return;
    }
    if scratch.len() < values.len() {
        scratch.resize(values.len(), 0);
    }
    let scratch = &mut scratch[..values.len()];
    let pass = |source: &[u32], target: &mut [u32], shift: u32| {
        let mut count = [0u32; 256];
        for &v in source {
            count[(v >> shift & 255) as usize] += 1;
        }
        let mut sum = 0;
        for c in &mut count {
            (*c, sum) = (sum, sum + *c);
        }
        for &v in source {
            let digit = (v >> shift & 255) as usize;
            target[count[digit] as usize] = v;
            count[digit] += 1;
        }
    };
    for k in 0..passes {
        if k % 2 == 0 {
            pass(values, scratch, 8 * k);
        } else {
            pass(scratch, values, 8 * k);
        }
    }
    if passes % 2 == 1 {
        values.copy_from_slice(scratch);
    }
}

/// A pointer into a slice that parallel tasks write at disjoint indices.
#[derive(Clone, Copy)]
struct SharedSlice(*mut u32);
// SAFETY: every use writes disjoint elements (see the call sites).
unsafe impl Send for SharedSlice {}
unsafe impl Sync for SharedSlice {}

impl SharedSlice {
    /// The pointer (a method, so that closures capture the `Sync` wrapper, not its field).
    fn at(self, index: usize) -> *mut u32 {
        // SAFETY: callers index inside the slice the pointer came from.
        unsafe { self.0.add(index) }
    }
}

impl ListChunk {
    /// Calls `f(i, j)` with the atoms of every pair of this chunk.
    fn for_each_atom_pair(&self, slot_atom: &[u32], mut f: impl FnMut(usize, usize)) {
        for entry in &self.entries {
            let i0 = entry.i_cluster as usize * CLUSTER_SIZE;
            for pair in &self.pairs[entry.first_pair as usize..entry.end_pair as usize] {
                let j0 = pair.j_cluster as usize * CLUSTER_SIZE;
                let mut mask = pair.mask;
                while mask != 0 {
                    let bit = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    f(
                        slot_atom[i0 + bit / 8] as usize,
                        slot_atom[j0 + bit % 8] as usize,
                    );
                }
            }
        }
    }

    #[inline]
    pub(crate) fn touches_page(&self, page: usize) -> bool {
        self.page_bits
            .get(page / 64)
            .is_some_and(|w| w >> (page % 64) & 1 == 1)
    }
}

/// The sorted clusters of one build (read-only while the chunks are built and evaluated).
#[derive(Clone, Debug, Default)]
struct Clusters {
    /// Columns along x and y and their widths, nm.
    columns: [usize; 2],
    column_width: [f64; 2],
    /// Clusters of column c are `column_start[c]..column_start[c + 1]`.
    column_start: Vec<u32>,
    /// Atom of every slot, [`NO_ATOM`] for padding; slot of every atom.
    slot_atom: Vec<u32>,
    atom_slot: Vec<u32>,
    /// Real atoms of every cluster (the first slots; the rest is padding).
    cluster_atoms: Vec<u8>,
    /// Wrapped build positions by slot (padding at 0), nm.
    slot_x: Vec<f64>,
    slot_y: Vec<f64>,
    slot_z: Vec<f64>,
    /// Bounding box of every cluster at the build (wrapped positions), nm.
    lower: Vec<Vec3>,
    upper: Vec<Vec3>,
    /// Centre of every cluster's bounding box: the origin of the mixed-precision coordinates.
    origin: Vec<Vec3>,
}

#[derive(Clone, Debug, Default)]
pub struct PairList {
    pub list_radius_nm: f64,
    /// The canonical per-atom lists (built only when asked for, see [`PairList::new`]):
    /// neighbours of atom i are `partners[start[i]..start[i + 1]]`, ascending; the pair {i, j} is
    /// stored at i when i < j and i + j is even or i > j and i + j is odd. They depend only on
    /// which pairs lie within the list radius, not on where the clusters fell, so a pair sum over
    /// them that skips pairs beyond the cutoff is the same whenever the list was built.
    pub start: Vec<usize>,
    pub partners: Vec<u32>,
    atom_lists: bool,
    /// Build scratch of the atom lists: per chunk, pairs per owning atom, then fill offsets;
    /// per block of atoms, the radix sort's buffer.
    chunk_counts: Vec<Vec<u32>>,
    sort_scratch: Vec<Vec<u32>>,
    buffer_nm: f64,
    clusters: Clusters,
    /// Image of every atom at the build: position − image ⊙ box lies in the box.
    atom_image: Vec<[i32; 3]>,
    chunks: Vec<ListChunk>,
    n_pairs: usize,
    reference_positions: Vec<Vec3>,
    /// Whole tile rows: a row (one i atom against a j-cluster) lists every pair it may hold once
    /// one of them is within r_list, so that the buffer estimate may count the cluster's extra
    /// reach ([`crate::verlet_buffer::ROW_LIST`]). The kernels evaluate whole rows anyway.
    row_masks: bool,
    /// The inner list, pruned from `chunks` ([`PairList::prune`]) and used in their place until
    /// the next build, with the positions it was pruned from.
    inner: Vec<ListChunk>,
    pruned_from: Option<Vec<Vec3>>,
    /// Prune scratch: the wrapped positions by slot.
    prune_x: Vec<f64>,
    prune_y: Vec<f64>,
    prune_z: Vec<f64>,
    /// Build scratch: (column, z bits, atom) of every atom, sorted.
    sort_keys: Vec<(u32, u64, u32)>,
    wrapped: Vec<Vec3>,
}

impl PairList {
    /// An empty list (call [`PairList::rebuild`]) with the cluster pairs, and with the per-atom
    /// lists if `atom_lists` (the double-precision kernel needs them; they cost about as much
    /// again to build).
    pub fn new(atom_lists: bool) -> Self {
        Self {
            atom_lists,
            ..Self::default()
        }
    }

    /// Builds the list, cluster pairs and per-atom lists. Fails if the box is narrower than two
    /// list radii along any axis (the minimum image would then be ambiguous).
    pub fn build(
        positions: &[Vec3],
        box_nm: Vec3,
        cutoff_nm: f64,
        buffer_nm: f64,
        exclusions: &ExclusionTable,
    ) -> Result<Self, String> {
        let mut list = Self::new(true);
        list.rebuild(positions, box_nm, cutoff_nm, buffer_nm, exclusions)?;
        Ok(list)
    }

    /// Whether the per-atom lists `start` and `partners` are built.
    pub fn has_atom_lists(&self) -> bool {
        self.atom_lists
    }

    /// Lists whole tile rows from the next build on (see the field); the per-atom lists, which
    /// hold exactly the pairs within r_list, rule it out.
    pub fn set_row_masks(&mut self, row_masks: bool) -> Result<(), String> {
        if row_masks && self.atom_lists {
            return Err("row-granular pair lists have no per-atom lists (double precision)".into());
        }
        self.row_masks = row_masks;
        Ok(())
    }

    /// Builds the list again in place, reusing every buffer of the previous build.
    pub fn rebuild(
        &mut self,
        positions: &[Vec3],
        box_nm: Vec3,
        cutoff_nm: f64,
        buffer_nm: f64,
        exclusions: &ExclusionTable,
    ) -> Result<(), String> {
        let r_list = cutoff_nm + buffer_nm;
        for (a, &edge) in box_nm.iter().enumerate() {
            if edge.is_nan() || edge < 2.0 * r_list {
                return Err(format!(
                    "box edge {} = {edge} nm is shorter than twice the pair-list radius {r_list} nm",
                    ["x", "y", "z"][a]
                ));
            }
        }
        self.list_radius_nm = r_list;
        self.buffer_nm = buffer_nm;
        self.pruned_from = None;
        self.reference_positions.clear();
        self.reference_positions.extend_from_slice(positions);
        self.sort_into_clusters(positions, box_nm);
        let n_clusters = self.clusters.lower.len();
        let n_chunks = MAX_CHUNKS.min(n_clusters);
        self.chunks.resize_with(n_chunks, ListChunk::default);
        let (clusters, row_masks) = (&self.clusters, self.row_masks);
        self.chunks
            .par_iter_mut()
            .enumerate()
            .for_each(|(k, chunk)| {
                let range = k * n_clusters / n_chunks..(k + 1) * n_clusters / n_chunks;
                build_chunk(
                    chunk, range, clusters, exclusions, box_nm, r_list, row_masks,
                );
            });
        self.n_pairs = self.chunks.iter().map(|c| c.n_pairs).sum();
        if self.atom_lists {
            self.build_atom_lists(positions.len());
        }
        Ok(())
    }

    /// The per-atom lists from the cluster pairs: a counting sort by owning atom (per chunk,
    /// then offsets in chunk order, so the fill is parallel and deterministic), then every
    /// atom's partners sorted.
    fn build_atom_lists(&mut self, n: usize) {
        // i when (i < j) == (i + j even), else j: branch-free, as the choice is a coin flip.
        let owner = |i: usize, j: usize| {
            let at_i = (((i < j) as usize) ^ ((i + j) & 1)).wrapping_neg();
            j ^ ((i ^ j) & at_i)
        };
        let slot_atom = &self.clusters.slot_atom;
        self.chunk_counts.resize_with(self.chunks.len(), Vec::new);
        self.chunk_counts
            .par_iter_mut()
            .zip(&self.chunks)
            .for_each(|(counts, chunk)| {
                counts.clear();
                counts.resize(n, 0);
                chunk.for_each_atom_pair(slot_atom, |i, j| counts[owner(i, j)] += 1);
            });
        self.start.clear();
        self.start.resize(n + 1, 0);
        for atom in 0..n {
            let mut running = 0;
            for counts in &mut self.chunk_counts {
                let count = counts[atom];
                counts[atom] = running;
                running += count;
            }
            self.start[atom + 1] = self.start[atom] + running as usize;
        }
        self.partners.clear();
        self.partners.resize(self.start[n], 0);
        let partners = SharedSlice(self.partners.as_mut_ptr());
        let start = &self.start;
        self.chunk_counts
            .par_iter_mut()
            .zip(&self.chunks)
            .for_each(|(offsets, chunk)| {
                chunk.for_each_atom_pair(slot_atom, |i, j| {
                    let o = owner(i, j);
                    // SAFETY: chunk k writes entries start[o] + (pairs of o in chunks < k) + m,
                    // m < (pairs of o in chunk k): disjoint between chunks, inside `partners`.
                    unsafe { *partners.at(start[o] + offsets[o] as usize) = (i + j - o) as u32 };
                    offsets[o] += 1;
                });
            });
        // Radix passes of 8 bits over atom indices below n.
        let passes = (usize::BITS - n.saturating_sub(1).leading_zeros()).div_ceil(8);
        self.sort_scratch
            .resize_with(n.div_ceil(SORT_BLOCK), Vec::new);
        self.sort_scratch
            .par_iter_mut()
            .enumerate()
            .for_each(|(block, scratch)| {
                for atom in block * SORT_BLOCK..((block + 1) * SORT_BLOCK).min(n) {
                    let (first, end) = (start[atom], start[atom + 1]);
                    // SAFETY: the ranges of distinct atoms are disjoint and inside `partners`.
                    let list =
                        unsafe { std::slice::from_raw_parts_mut(partners.at(first), end - first) };
                    radix_sort(list, scratch, passes);
                }
            });
    }

    /// Wraps the atoms, sorts them into columns and clusters, and computes the bounding boxes.
    fn sort_into_clusters(&mut self, positions: &[Vec3], box_nm: Vec3) {
        let n = positions.len();
        let c = &mut self.clusters;
        self.wrapped.resize(n, [0.0; 3]);
        self.atom_image.resize(n, [0; 3]);
        positions
            .par_iter()
            .zip(self.wrapped.par_iter_mut())
            .zip(self.atom_image.par_iter_mut())
            .for_each(|((x, p), image)| {
                for a in 0..3 {
                    let k = (x[a] / box_nm[a]).floor();
                    image[a] = k as i32;
                    p[a] = x[a] - k * box_nm[a];
                }
            });
        // Columns about as wide as a cluster is tall at the mean density.
        let volume = box_nm[0] * box_nm[1] * box_nm[2];
        let edge = (CLUSTER_SIZE as f64 * volume / n.max(1) as f64).cbrt();
        c.columns = std::array::from_fn(|a| ((box_nm[a] / edge).round() as usize).max(1));
        c.column_width = std::array::from_fn(|a| box_nm[a] / c.columns[a] as f64);
        let (columns, width) = (c.columns, c.column_width);
        let wrapped = &self.wrapped;
        self.sort_keys.resize(n, (0, 0, 0));
        self.sort_keys
            .par_iter_mut()
            .enumerate()
            .for_each(|(atom, key)| {
                let p = wrapped[atom];
                let cx = ((p[0] / width[0]) as usize).min(columns[0] - 1);
                let cy = ((p[1] / width[1]) as usize).min(columns[1] - 1);
                // Non-negative f64 order as their bits do.
                *key = (
                    (cx * columns[1] + cy) as u32,
                    p[2].max(0.0).to_bits(),
                    atom as u32,
                );
            });
        self.sort_keys.par_sort_unstable();
        let n_columns = columns[0] * columns[1];
        c.column_start.clear();
        c.column_start.resize(n_columns + 1, 0);
        for key in &self.sort_keys {
            c.column_start[key.0 as usize + 1] += 1;
        }
        // Atoms per column -> clusters per column -> first cluster of each column.
        let mut total = 0u32;
        for column in 0..n_columns {
            let atoms = c.column_start[column + 1];
            c.column_start[column] = total;
            total += atoms.div_ceil(CLUSTER_SIZE as u32);
        }
        c.column_start[n_columns] = total;
        let n_clusters = total as usize;
        let n_slots = n_clusters * CLUSTER_SIZE;
        c.slot_atom.clear();
        c.slot_atom.resize(n_slots, NO_ATOM);
        c.atom_slot.resize(n, 0);
        c.cluster_atoms.clear();
        c.cluster_atoms.resize(n_clusters, 0);
        let mut first_key = 0;
        for column in 0..n_columns {
            let mut slot = c.column_start[column] as usize * CLUSTER_SIZE;
            while first_key < n && self.sort_keys[first_key].0 as usize == column {
                let atom = self.sort_keys[first_key].2;
                c.slot_atom[slot] = atom;
                c.atom_slot[atom as usize] = slot as u32;
                c.cluster_atoms[slot / CLUSTER_SIZE] += 1;
                slot += 1;
                first_key += 1;
            }
        }
        for v in [&mut c.slot_x, &mut c.slot_y, &mut c.slot_z] {
            v.resize(n_slots, 0.0);
        }
        c.lower.resize(n_clusters, [0.0; 3]);
        c.upper.resize(n_clusters, [0.0; 3]);
        c.origin.resize(n_clusters, [0.0; 3]);
        let slot_atom = &c.slot_atom;
        (
            c.slot_x.par_chunks_mut(CLUSTER_SIZE),
            c.slot_y.par_chunks_mut(CLUSTER_SIZE),
            c.slot_z.par_chunks_mut(CLUSTER_SIZE),
            slot_atom.par_chunks(CLUSTER_SIZE),
        )
            .into_par_iter()
            .zip(c.lower.par_iter_mut())
            .zip(c.upper.par_iter_mut())
            .zip(c.origin.par_iter_mut())
            .for_each(|((((x, y, z, atoms), lower), upper), origin)| {
                *lower = [f64::INFINITY; 3];
                *upper = [f64::NEG_INFINITY; 3];
                for b in 0..CLUSTER_SIZE {
                    let p = match atoms[b] {
                        NO_ATOM => [0.0; 3],
                        atom => {
                            let p = wrapped[atom as usize];
                            for a in 0..3 {
                                lower[a] = lower[a].min(p[a]);
                                upper[a] = upper[a].max(p[a]);
                            }
                            p
                        }
                    };
                    (x[b], y[b], z[b]) = (p[0], p[1], p[2]);
                }
                *origin = std::array::from_fn(|a| 0.5 * (lower[a] + upper[a]));
            });
    }

    /// Prunes the list built last to the rows with a pair within `inner_radius_nm` at
    /// `positions` (GROMACS's dynamic pruning, at row granularity): the kernels then run over
    /// the inner list until the next build or prune. Pruning keeps the order of the list and the
    /// rows whole, so the forces are the same bits as over the full list as long as the inner
    /// list misses no pair within the cutoff. With `box_nm` the box of the build.
    pub fn prune(&mut self, positions: &[Vec3], box_nm: Vec3, inner_radius_nm: f64) {
        let n_slots = self.clusters.slot_atom.len();
        let (slot_atom, image) = (&self.clusters.slot_atom, &self.atom_image);
        for (axis, v) in [&mut self.prune_x, &mut self.prune_y, &mut self.prune_z]
            .into_iter()
            .enumerate()
        {
            v.resize(n_slots, 0.0);
            v.par_iter_mut().zip(slot_atom).for_each(|(x, &atom)| {
                *x = match atom {
                    NO_ATOM => 0.0,
                    atom => {
                        let atom = atom as usize;
                        positions[atom][axis] - image[atom][axis] as f64 * box_nm[axis]
                    }
                }
            });
        }
        let now = SlotPositions {
            slot_x: &self.prune_x,
            slot_y: &self.prune_y,
            slot_z: &self.prune_z,
            cluster_atoms: &self.clusters.cluster_atoms,
        };
        let r2 = inner_radius_nm * inner_radius_nm;
        let avx2 = crate::pair_kernels::avx2_available();
        let shifts = shift_vectors(box_nm);
        self.inner
            .resize_with(self.chunks.len(), ListChunk::default);
        self.inner
            .par_iter_mut()
            .zip(&self.chunks)
            .for_each(|(inner, outer)| {
                inner.entries.clear();
                inner.pairs.clear();
                inner.n_pairs = 0;
                for entry in &outer.entries {
                    let first_pair = inner.pairs.len();
                    let ci = entry.i_cluster as usize;
                    for pair in &outer.pairs[entry.first_pair as usize..entry.end_pair as usize] {
                        let s = shifts[pair.shift as usize];
                        let within = tile_mask(now, ci, pair.j_cluster as usize, s, r2, avx2);
                        let mask = fill_rows(within & pair.mask) & pair.mask;
                        if mask != 0 {
                            inner.n_pairs += mask.count_ones() as usize;
                            inner.pairs.push(ClusterPair { mask, ..*pair });
                        }
                    }
                    if inner.pairs.len() > first_pair {
                        inner.entries.push(ClusterEntry {
                            i_cluster: entry.i_cluster,
                            first_pair: first_pair as u32,
                            end_pair: inner.pairs.len() as u32,
                        });
                    }
                }
                // The outer list's pages: a superset, each zeroed and summed as before.
                inner.pages.clone_from(&outer.pages);
                inner.page_bits.clone_from(&outer.page_bits);
            });
        match &mut self.pruned_from {
            Some(from) => from.copy_from_slice(positions),
            None => self.pruned_from = Some(positions.to_vec()),
        }
    }

    /// The positions of the last prune since the build, if any.
    pub fn pruned_from(&self) -> Option<&[Vec3]> {
        self.pruned_from.as_deref()
    }

    /// True once some atom has moved more than half the buffer since the build.
    pub fn needs_rebuild(&self, positions: &[Vec3]) -> bool {
        moved_more_than(positions, &self.reference_positions, 0.5 * self.buffer_nm)
    }

    /// True once the list is pruned and some atom has moved more than half of `inner_buffer_nm`
    /// (the inner radius beyond the cutoff) since the prune.
    pub fn needs_prune(&self, positions: &[Vec3], inner_buffer_nm: f64) -> bool {
        self.pruned_from
            .as_deref()
            .is_some_and(|from| moved_more_than(positions, from, 0.5 * inner_buffer_nm))
    }

    /// The positions of the last build.
    pub fn reference_positions(&self) -> &[Vec3] {
        &self.reference_positions
    }

    /// Atom pairs in the list the kernels use: with per-pair masks exactly the non-excluded
    /// pairs within the list radius at the build; with row masks, whole rows; after a prune,
    /// those of the inner list.
    pub fn n_pairs(&self) -> usize {
        if self.pruned_from.is_some() {
            self.inner.iter().map(|c| c.n_pairs).sum()
        } else {
            self.n_pairs
        }
    }

    /// Cluster pairs (8 × 8 tiles) in the list the kernels use.
    pub fn n_cluster_pairs(&self) -> usize {
        self.chunks().iter().map(|c| c.pairs.len()).sum()
    }

    /// Tile rows (one i atom against the 8 atoms of a j-cluster) with at least one pair: the
    /// 8-lane vectors the mixed kernel evaluates.
    pub fn n_tile_rows(&self) -> usize {
        let rows = |mask: u64| (0..8).filter(|a| (mask >> (8 * a)) & 0xff != 0).count();
        self.chunks()
            .iter()
            .flat_map(|c| &c.pairs)
            .map(|p| rows(p.mask))
            .sum()
    }

    pub fn n_clusters(&self) -> usize {
        self.clusters.lower.len()
    }

    /// Every atom pair of the list as (i, j) atom indices, in list order (for tests and
    /// diagnostics; allocates).
    pub fn atom_pairs(&self) -> Vec<[usize; 2]> {
        let mut out = Vec::with_capacity(self.n_pairs());
        for chunk in self.chunks() {
            chunk.for_each_atom_pair(&self.clusters.slot_atom, |i, j| out.push([i, j]));
        }
        out
    }

    /// The distinct atom pairs of the list as (i < j), sorted: a row-granular list may carry a
    /// pair at two images of a j-cluster (at most one within r_c). For tests and diagnostics.
    pub fn distinct_atom_pairs(&self) -> Vec<[usize; 2]> {
        let mut pairs: Vec<[usize; 2]> = self
            .atom_pairs()
            .into_iter()
            .map(|[i, j]| [i.min(j), i.max(j)])
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        pairs
    }

    /// The chunks the kernels run over: the inner list after a prune, else the built one.
    pub(crate) fn chunks(&self) -> &[ListChunk] {
        if self.pruned_from.is_some() {
            &self.inner
        } else {
            &self.chunks
        }
    }

    pub(crate) fn n_slots(&self) -> usize {
        self.clusters.slot_atom.len()
    }

    pub(crate) fn slot_atom(&self) -> &[u32] {
        &self.clusters.slot_atom
    }

    pub(crate) fn atom_image(&self) -> &[[i32; 3]] {
        &self.atom_image
    }

    pub(crate) fn cluster_origin(&self) -> &[Vec3] {
        &self.clusters.origin
    }
}

/// Whether `positions` and `from` differ in length or some atom lies more than `distance` from
/// its place in `from`.
fn moved_more_than(positions: &[Vec3], from: &[Vec3], distance: f64) -> bool {
    let limit2 = distance * distance;
    positions.len() != from.len()
        || positions.par_iter().zip(from).any(|(p, q)| {
            let d = crate::vector::sub(*p, *q);
            crate::vector::dot(d, d) > limit2
        })
}

/// Squared distance between two intervals, [lo_a, hi_a] and [lo_b, hi_b] (0 if they overlap).
#[inline]
fn gap2(lo_a: f64, hi_a: f64, lo_b: f64, hi_b: f64) -> f64 {
    let gap = (lo_b - hi_a).max(lo_a - hi_b).max(0.0);
    gap * gap
}

/// Wrapped positions by slot (padding at 0), nm, with the real atoms of every cluster: the
/// build's, or a later step's for pruning.
#[derive(Clone, Copy)]
struct SlotPositions<'a> {
    slot_x: &'a [f64],
    slot_y: &'a [f64],
    slot_z: &'a [f64],
    cluster_atoms: &'a [u8],
}

impl Clusters {
    fn build_positions(&self) -> SlotPositions<'_> {
        SlotPositions {
            slot_x: &self.slot_x,
            slot_y: &self.slot_y,
            slot_z: &self.slot_z,
            cluster_atoms: &self.cluster_atoms,
        }
    }
}

/// Every byte of `mask` that has a bit set, filled: whole tile rows.
#[inline]
fn fill_rows(mask: u64) -> u64 {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    let nonzero_high = ((mask & LOW7).wrapping_add(LOW7) | mask) & !LOW7;
    (nonzero_high >> 7) * 0xff
}

/// Bits 8a + b of the atom pairs of clusters ci and cj (at image S) within √r2_max, padding
/// left out.
#[inline(always)]
fn tile_mask(c: SlotPositions, ci: usize, cj: usize, shift: Vec3, r2_max: f64, avx2: bool) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller detected AVX2; the slots of both clusters lie inside the arrays.
        return unsafe { tile_mask_avx2(c, ci, cj, shift, r2_max) };
    }
    let _ = avx2;
    tile_mask_portable(c, ci, cj, shift, r2_max)
}

fn tile_mask_portable(c: SlotPositions, ci: usize, cj: usize, shift: Vec3, r2_max: f64) -> u64 {
    let (i0, j0) = (ci * CLUSTER_SIZE, cj * CLUSTER_SIZE);
    let xj: [f64; CLUSTER_SIZE] = std::array::from_fn(|b| c.slot_x[j0 + b]);
    let yj: [f64; CLUSTER_SIZE] = std::array::from_fn(|b| c.slot_y[j0 + b]);
    let zj: [f64; CLUSTER_SIZE] = std::array::from_fn(|b| c.slot_z[j0 + b]);
    let mut mask = 0u64;
    for a in 0..c.cluster_atoms[ci] as usize {
        let (xi, yi, zi) = (
            c.slot_x[i0 + a] - shift[0],
            c.slot_y[i0 + a] - shift[1],
            c.slot_z[i0 + a] - shift[2],
        );
        let mut row = 0u64;
        for b in 0..CLUSTER_SIZE {
            let (dx, dy, dz) = (xi - xj[b], yi - yj[b], zi - zj[b]);
            row |= ((dx * dx + dy * dy + dz * dz < r2_max) as u64) << b;
        }
        mask |= row << (8 * a);
    }
    // Padding columns of the j-cluster.
    let real_j = (1u64 << c.cluster_atoms[cj]) - 1;
    mask & (real_j * 0x0101_0101_0101_0101)
}

/// [`tile_mask_portable`] four j atoms per f64 vector: the same operations in the same order
/// (no fused multiply–add), so the same bits, and the list stays exact.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn tile_mask_avx2(c: SlotPositions, ci: usize, cj: usize, shift: Vec3, r2_max: f64) -> u64 {
    use std::arch::x86_64::*;
    let (i0, j0) = (ci * CLUSTER_SIZE, cj * CLUSTER_SIZE);
    let load = |v: &[f64], at: usize| {
        let lanes = &v[at..at + 4];
        // SAFETY: four f64 in bounds.
        unsafe { _mm256_loadu_pd(lanes.as_ptr()) }
    };
    let (xj, yj, zj) = (
        [load(c.slot_x, j0), load(c.slot_x, j0 + 4)],
        [load(c.slot_y, j0), load(c.slot_y, j0 + 4)],
        [load(c.slot_z, j0), load(c.slot_z, j0 + 4)],
    );
    let limit = _mm256_set1_pd(r2_max);
    let mut mask = 0u64;
    for a in 0..c.cluster_atoms[ci] as usize {
        let xi = _mm256_set1_pd(c.slot_x[i0 + a] - shift[0]);
        let yi = _mm256_set1_pd(c.slot_y[i0 + a] - shift[1]);
        let zi = _mm256_set1_pd(c.slot_z[i0 + a] - shift[2]);
        let mut row = 0u64;
        for half in 0..2 {
            let (dx, dy, dz) = (
                _mm256_sub_pd(xi, xj[half]),
                _mm256_sub_pd(yi, yj[half]),
                _mm256_sub_pd(zi, zj[half]),
            );
            let r2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            let inside = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, limit)) as u64;
            row |= inside << (4 * half);
        }
        mask |= row << (8 * a);
    }
    let real_j = (1u64 << c.cluster_atoms[cj]) - 1;
    mask & (real_j * 0x0101_0101_0101_0101)
}

/// Builds one chunk: the cluster pairs of i-clusters `range`.
fn build_chunk(
    chunk: &mut ListChunk,
    range: std::ops::Range<usize>,
    c: &Clusters,
    exclusions: &ExclusionTable,
    box_nm: Vec3,
    r_list: f64,
    row_masks: bool,
) {
    chunk.entries.clear();
    chunk.pairs.clear();
    chunk.n_pairs = 0;
    let n_clusters = c.lower.len();
    chunk.exclusion_bits.resize(n_clusters, 0);
    let r2 = r_list * r_list;
    let avx2 = crate::pair_kernels::avx2_available();
    let shifts = shift_vectors(box_nm);
    let [nx, ny] = c.columns;
    let [wx, wy] = c.column_width;
    for ci in range {
        // Exclusion bits of this i-cluster against every cluster they touch.
        for a in 0..c.cluster_atoms[ci] as usize {
            let atom = c.slot_atom[ci * CLUSTER_SIZE + a] as usize;
            for &partner in exclusions.partners(atom) {
                let slot = c.atom_slot[partner] as usize;
                let cluster = slot / CLUSTER_SIZE;
                if chunk.exclusion_bits[cluster] == 0 {
                    chunk.excluded_clusters.push(cluster as u32);
                }
                chunk.exclusion_bits[cluster] |= 1 << (8 * a + slot % CLUSTER_SIZE);
            }
        }
        let first_pair = chunk.pairs.len();
        let (lo, hi) = (c.lower[ci], c.upper[ci]);
        let x_columns =
            ((lo[0] - r_list) / wx).floor() as i64..=((hi[0] + r_list) / wx).floor() as i64;
        for column_x in x_columns {
            let kx = column_x.div_euclid(nx as i64);
            let cx = column_x.rem_euclid(nx as i64) as usize;
            let sx = kx as f64 * box_nm[0];
            let gx = gap2(lo[0], hi[0], cx as f64 * wx + sx, (cx + 1) as f64 * wx + sx);
            if gx >= r2 {
                continue;
            }
            let y_columns =
                ((lo[1] - r_list) / wy).floor() as i64..=((hi[1] + r_list) / wy).floor() as i64;
            for column_y in y_columns {
                let ky = column_y.div_euclid(ny as i64);
                let cy = column_y.rem_euclid(ny as i64) as usize;
                let sy = ky as f64 * box_nm[1];
                let gy = gap2(lo[1], hi[1], cy as f64 * wy + sy, (cy + 1) as f64 * wy + sy);
                if gx + gy >= r2 {
                    continue;
                }
                let column = cx * ny + cy;
                let (first, end) = (
                    c.column_start[column] as usize,
                    c.column_start[column + 1] as usize,
                );
                let z_images = ((lo[2] - r_list) / box_nm[2]).floor() as i64
                    ..=((hi[2] + r_list) / box_nm[2]).floor() as i64;
                for kz in z_images {
                    let shift = ((kx + 1) * 9 + (ky + 1) * 3 + (kz + 1)) as u32;
                    let s = shifts[shift as usize];
                    // j-clusters of this column whose z range, shifted, reaches the window.
                    let (window_lo, window_hi) = (lo[2] - r_list - s[2], hi[2] + r_list - s[2]);
                    let start = first + c.upper[first..end].partition_point(|u| u[2] < window_lo);
                    for cj in start..end {
                        if c.lower[cj][2] > window_hi {
                            break;
                        }
                        let keep = if cj == ci {
                            shift >= ZERO_SHIFT
                        } else {
                            (ci < cj) == (ci + cj).is_multiple_of(2)
                        };
                        if !keep {
                            continue;
                        }
                        let (lj, uj) = (c.lower[cj], c.upper[cj]);
                        let d2 = gap2(lo[0], hi[0], lj[0] + s[0], uj[0] + s[0])
                            + gap2(lo[1], hi[1], lj[1] + s[1], uj[1] + s[1])
                            + gap2(lo[2], hi[2], lj[2] + s[2], uj[2] + s[2]);
                        if d2 >= r2 {
                            continue;
                        }
                        let mut allowed = !chunk.exclusion_bits[cj];
                        if cj == ci && shift == ZERO_SHIFT {
                            allowed &= UPPER_TRIANGLE;
                        }
                        let mut mask =
                            tile_mask(c.build_positions(), ci, cj, s, r2, avx2) & allowed;
                        if row_masks {
                            // Real atoms only: padding rows have no bits, padding columns none.
                            let real_j = (1u64 << c.cluster_atoms[cj]) - 1;
                            mask = fill_rows(mask) & allowed & (real_j * 0x0101_0101_0101_0101);
                        }
                        if mask != 0 {
                            chunk.n_pairs += mask.count_ones() as usize;
                            chunk.pairs.push(ClusterPair {
                                j_cluster: cj as u32,
                                shift,
                                mask,
                            });
                        }
                    }
                }
            }
        }
        if chunk.pairs.len() > first_pair {
            chunk.entries.push(ClusterEntry {
                i_cluster: ci as u32,
                first_pair: first_pair as u32,
                end_pair: chunk.pairs.len() as u32,
            });
        }
        for &cluster in &chunk.excluded_clusters {
            chunk.exclusion_bits[cluster as usize] = 0;
        }
        chunk.excluded_clusters.clear();
    }
    // Force pages written: those of the i-clusters and of every j-cluster.
    let n_pages = n_clusters.div_ceil(PAGE_CLUSTERS);
    chunk.page_bits.clear();
    chunk.page_bits.resize(n_pages.div_ceil(64), 0);
    let mut mark = |cluster: u32| {
        let page = cluster as usize / PAGE_CLUSTERS;
        chunk.page_bits[page / 64] |= 1 << (page % 64);
    };
    for entry in &chunk.entries {
        mark(entry.i_cluster);
    }
    for pair in &chunk.pairs {
        mark(pair.j_cluster);
    }
    chunk.pages.clear();
    for page in 0..n_pages {
        if chunk.page_bits[page / 64] >> (page % 64) & 1 == 1 {
            chunk.pages.push(page as u32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 tile masks are those of the scalar code, bit for bit, on every candidate tile of
    /// a random box (the list's exactness rests on both).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn vector_tile_masks_equal_the_scalar_ones() {
        if !crate::pair_kernels::avx2_available() {
            return;
        }
        let box_nm = [3.1, 2.9, 3.3];
        let mut state = 17u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let positions: Vec<Vec3> = (0..2000)
            .map(|_| std::array::from_fn(|a| box_nm[a] * (1.4 * uniform() - 0.2)))
            .collect();
        let mut list = PairList::new(false);
        list.rebuild(
            &positions,
            box_nm,
            1.0,
            0.1,
            &ExclusionTable::new(2000, &[]),
        )
        .unwrap();
        let c = list.clusters.build_positions();
        let n_clusters = list.clusters.lower.len();
        let shifts = shift_vectors(box_nm);
        let (mut tiles, mut pairs) = (0, 0);
        for ci in 0..n_clusters {
            for cj in 0..n_clusters {
                for &shift in &[shifts[ZERO_SHIFT as usize], shifts[4], shifts[22]] {
                    let scalar = tile_mask_portable(c, ci, cj, shift, 1.21);
                    // SAFETY: AVX2 detected above.
                    let vector = unsafe { tile_mask_avx2(c, ci, cj, shift, 1.21) };
                    assert_eq!(scalar, vector, "clusters {ci}, {cj}");
                    tiles += 1;
                    pairs += scalar.count_ones();
                }
            }
        }
        assert!(pairs > 100_000, "{pairs} pairs in {tiles} tiles");
    }
}
