//! Radial distribution function and coordination numbers (thesis Fig. 3.15, Table 3.5): water
//! around the lipid P atoms, or any selection around any reference group.
//!
//! Per frame f, with n_kf the number of (reference, selection) pairs at minimum-image distance
//! in shell k = [k w, (k + 1) w), and the ideal-gas count of that shell at the frame's density,
//!
//! g_k = ⟨ n_kf / (P_f / V_f · 4π/3 (r_{k+1}³ − r_k³)) ⟩_f,  P_f = Σ_{i ∈ ref} (N_sel − [i ∈ sel])
//!
//! (MDAnalysis `InterRDF` with `norm="rdf"`, but normalised per frame so that a changing box
//! enters with its own volume). An atom is never paired with itself. The running coordination
//! number is n(r) = Σ_{k : r_{k+1} ≤ r} Σ_f n_kf / Σ_f N_ref,f: the mean number of selection
//! atoms within r of a reference atom. The cutoff must not exceed half the shortest box edge
//! (minimum image); a frame whose box is smaller is refused.
//!
//! The distinct coordination number n_distinct(r) counts each selection atom once: the mean over
//! frames of the number of selection atoms within r of at least one reference atom, per
//! reference atom (from each selection atom's distance to its nearest reference atom). Where
//! reference atoms are closer than 2r (P atoms of neighbouring lipids are ~0.8 nm apart) it is
//! smaller than n(r), which counts a water shared by two lipids twice.
//!
//! The thesis's "water molecules per lipid" (Table 3.5) are waters "summed into two bins"
//! bounded by the g(r) minima, 0 < r < 4.4 Å and 0 < r < 6.8 Å (the second cumulative;
//! chapter3.md O9, item 10), without saying whether a shared water counts once. On the FS
//! structure (one frame, water oxygens) n_distinct gives 5.36 and 13.4 against the thesis's
//! 5.3 and 13.0, while n(r) gives 6.16 and 23.2: the thesis's numbers are the distinct counts.
//! `shells` gives the first two minima found on g(r) with both counts there, and
//! [`RdfCurve::coordination_at`] and [`RdfCurve::distinct_coordination_at`] the counts at the
//! thesis's radii. Which water site the thesis used is not stated; the `water_oxygen` group is
//! this crate's choice.
//!
//! When every reference atom belongs to a lipid, the curves are also given per leaflet (the
//! thesis's upper/lower columns), each reference atom in its lipid's leaflet of the frame.
//! Pairs are found with a cell list rebuilt every frame (NPT boxes change): the selection atoms
//! sorted into a periodic grid of cells at least r_max wide, each reference atom paired with the
//! atoms of its own and the adjacent cells (along an axis of fewer than 3 cells, all of them,
//! each once), the distance the minimum image as before. It finds exactly the pairs, and the
//! same squared distances bit for bit, as the all-pairs loop it replaced (kept in the tests as
//! the reference). Pairs are counted in parallel over fixed chunks of reference atoms, in
//! integers and minima merged in order, so the result does not depend on the number of threads.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::analysis::{Conclude, Observable};
use crate::error::AnalysisError;
use crate::frame::BilayerFrame;
use crate::system::{BilayerSystem, Leaflet};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RadialDistribution {
    reference_group: String,
    reference: Vec<usize>,
    selection_group: String,
    selection: Vec<usize>,
    bin_width_nm: f64,
    bins: usize,
    /// Per reference atom: its lipid, when every reference atom has one.
    reference_lipid: Option<Vec<usize>>,
    /// Per reference atom: whether it is in the selection too.
    self_pair: Vec<bool>,
    /// Per channel (all, upper, lower): Σ_f n_kf / ideal_kf, Σ_f n_kf, Σ_f N_ref,f and the
    /// frames with at least one pair partner.
    channels: [Channel; 3],
    frames: usize,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Channel {
    g_sum: Vec<f64>,
    counts: Vec<u64>,
    /// Selection atoms by the shell of their nearest reference atom.
    nearest_counts: Vec<u64>,
    reference_atoms: u64,
    frames: u64,
}

/// Where a coordination shell ends.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShellBoundary {
    /// The minimum of g(r) that bounds the shell.
    pub r_nm: f64,
    /// Selection atoms within `r_nm` of a reference atom, on average.
    pub coordination: f64,
    /// Selection atoms within `r_nm` of any reference atom, counted once, per reference atom.
    pub distinct_coordination: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RdfCurve {
    /// `None` for all reference atoms, else the reference atoms of one leaflet.
    pub leaflet: Option<Leaflet>,
    /// Shell centres.
    pub r_nm: Vec<f64>,
    /// g(r); 0 in a shell no frame had a partner for.
    pub g: Vec<f64>,
    /// Outer shell edges, at which `coordination` is counted.
    pub coordination_r_nm: Vec<f64>,
    pub coordination: Vec<f64>,
    pub distinct_coordination: Vec<f64>,
    /// The first (up to) two minima of g(r) and the coordination there.
    pub shells: Vec<ShellBoundary>,
}

/// `values` (given at `edges`, 0 at r = 0) at `r_nm`, interpolated linearly; beyond the last
/// edge, the last value.
fn interpolate(edges: &[f64], values: &[f64], r_nm: f64) -> f64 {
    let mut previous = (0.0, 0.0);
    for (&r, &n) in edges.iter().zip(values) {
        if r_nm <= r {
            let (r0, n0) = previous;
            return n0 + (n - n0) * (r_nm - r0).max(0.0) / (r - r0);
        }
        previous = (r, n);
    }
    previous.1
}

impl RdfCurve {
    /// The running coordination number n(r) at `r_nm`, interpolated linearly between shell
    /// edges (0 at r = 0); beyond the cutoff, its value at the cutoff.
    pub fn coordination_at(&self, r_nm: f64) -> f64 {
        interpolate(&self.coordination_r_nm, &self.coordination, r_nm)
    }

    /// The distinct coordination number at `r_nm`, as [`RdfCurve::coordination_at`].
    pub fn distinct_coordination_at(&self, r_nm: f64) -> f64 {
        interpolate(&self.coordination_r_nm, &self.distinct_coordination, r_nm)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rdf {
    pub reference: String,
    pub selection: String,
    pub bin_width_nm: f64,
    pub r_max_nm: f64,
    /// All reference atoms, then (when they are lipid atoms) the upper and lower leaflet's.
    pub curves: Vec<RdfCurve>,
    pub frames: usize,
}

impl RadialDistribution {
    /// g(r) of `selection` around `reference` (named groups), in shells of `bin_width_nm` up to
    /// `r_max_nm`.
    pub fn new(
        reference: (&str, Vec<usize>),
        selection: (&str, Vec<usize>),
        bin_width_nm: f64,
        r_max_nm: f64,
    ) -> Result<Self, AnalysisError> {
        if !(bin_width_nm.is_finite() && bin_width_nm > 0.0 && r_max_nm.is_finite())
            || r_max_nm < bin_width_nm
        {
            return Err(AnalysisError::Parameter(format!(
                "RDF shells of {bin_width_nm} nm up to {r_max_nm} nm: the width must be positive \
                 and at most the cutoff"
            )));
        }
        let bins = (r_max_nm / bin_width_nm).round() as usize;
        Ok(Self {
            reference_group: reference.0.to_string(),
            reference: reference.1,
            selection_group: selection.0.to_string(),
            selection: selection.1,
            bin_width_nm,
            bins,
            reference_lipid: None,
            self_pair: Vec::new(),
            channels: Default::default(),
            frames: 0,
        })
    }

    fn r_max_nm(&self) -> f64 {
        self.bins as f64 * self.bin_width_nm
    }
}

/// Whether s[i] is the extreme (largest if `maximum`, else smallest) of s over i ± `half`;
/// the end points never are.
fn is_extremum(s: &[f64], i: usize, half: usize, maximum: bool) -> bool {
    if i == 0 || i + 1 >= s.len() {
        return false;
    }
    let window = &s[i.saturating_sub(half)..(i + half + 1).min(s.len())];
    window
        .iter()
        .all(|&v| if maximum { v <= s[i] } else { v >= s[i] })
}

/// The first two minima of g: each after a peak, as window-local extrema over ±0.05 nm of g
/// smoothed by a 3-point running mean. The first peak must exceed 1.
fn shell_minima(g: &[f64], bin_width_nm: f64) -> Vec<usize> {
    let smoothed: Vec<f64> = (0..g.len())
        .map(|i| {
            let window = &g[i.saturating_sub(1)..(i + 2).min(g.len())];
            window.iter().sum::<f64>() / window.len() as f64
        })
        .collect();
    let half = ((0.05 / bin_width_nm).round() as usize).max(1);
    let mut minima: Vec<usize> = Vec::new();
    let mut from = 0;
    while minima.len() < 2 {
        // A peak above 1 (the first) or above the last minimum (the next).
        let floor = minima.last().map_or(1.0, |&m| smoothed[m]);
        let Some(peak) = (from..smoothed.len())
            .find(|&i| smoothed[i] > floor && is_extremum(&smoothed, i, half, true))
        else {
            break;
        };
        let Some(minimum) =
            (peak + 1..smoothed.len()).find(|&i| is_extremum(&smoothed, i, half, false))
        else {
            break;
        };
        minima.push(minimum);
        from = minimum + 1;
    }
    minima
}

/// The shells of the histogram: `bins` of `width_nm` up to `r_max_nm`.
struct Shells {
    bins: usize,
    width_nm: f64,
    r_max_nm: f64,
}

impl Shells {
    /// The shell of a pair at squared distance `r2_nm2` < r_max².
    #[inline]
    fn of(&self, r2_nm2: f64) -> usize {
        ((r2_nm2.sqrt() / self.width_nm) as usize).min(self.bins - 1)
    }
}

/// The pairs of one frame: counts per (channel, shell), index channel · bins + shell, and per
/// (channel, selection atom), index channel · N_sel + s, the squared distance to the nearest
/// reference atom of the channel (r_max² when none is within r_max). Channel 0 takes every
/// pair besides its own channel's.
#[derive(Clone, Debug, PartialEq)]
struct PairTally {
    histogram: Vec<u64>,
    nearest_r2: Vec<f64>,
}

impl PairTally {
    fn empty(shells: &Shells, selection_atoms: usize) -> Self {
        Self {
            histogram: vec![0; 3 * shells.bins],
            nearest_r2: vec![shells.r_max_nm * shells.r_max_nm; 3 * selection_atoms],
        }
    }

    /// Counts the pair of a reference atom of `channel` with selection atom `s` at squared
    /// distance `r2_nm2` < r_max².
    #[inline]
    fn add(&mut self, shells: &Shells, channel: usize, s: usize, r2_nm2: f64) {
        self.histogram[channel * shells.bins + shells.of(r2_nm2)] += 1;
        let selection_atoms = self.nearest_r2.len() / 3;
        for ch in [0, channel] {
            let slot = &mut self.nearest_r2[ch * selection_atoms + s];
            *slot = slot.min(r2_nm2);
        }
    }

    /// Adds the pairs of `other` (integer counts and minima: exact in any order).
    fn merge(mut self, other: Self) -> Self {
        self.histogram
            .iter_mut()
            .zip(other.histogram)
            .for_each(|(a, b)| *a += b);
        self.nearest_r2
            .iter_mut()
            .zip(other.nearest_r2)
            .for_each(|(a, b)| *a = a.min(b));
        self
    }
}

/// ⌊t⌋, exactly, for |t| < 2⁶³: by truncation, without the libm call that `f64::floor` is on
/// the baseline x86-64 target.
#[inline]
fn floor_exact(t: f64) -> f64 {
    let truncated = t as i64 as f64;
    if truncated > t {
        truncated - 1.0
    } else {
        truncated
    }
}

/// The squared minimum-image distance from `a` to `b`: bit for bit
/// [`crate::conventions::wrap_centred`] on each component, summed x, y, z.
#[inline]
fn minimum_image_r2_nm2(a: [f64; 3], b: [f64; 3], box_nm: [f64; 3]) -> f64 {
    let wrap = |x: f64, l: f64| x - l * floor_exact(x / l + 0.5);
    let dx = wrap(b[0] - a[0], box_nm[0]);
    let dy = wrap(b[1] - a[1], box_nm[1]);
    let dz = wrap(b[2] - a[2], box_nm[2]);
    dx * dx + dy * dy + dz * dz
}

/// Cells are at least (1 + this) r_max wide, so that round-off in placing an atom cannot put
/// a partner within r_max two cells away.
const CELL_EDGE_MARGIN: f64 = 1e-9;

/// A selection atom in its cell.
#[derive(Clone, Copy, Debug)]
struct CellMember {
    selection_index: usize,
    atom: usize,
    position_nm: [f64; 3],
}

/// The selection atoms of one frame sorted into a periodic grid of cells at least r_max wide
/// along each axis of the frame's orthorhombic box (rebuilt every frame, as NPT boxes change):
/// every pair within r_max (minimum image) lies in the same or in adjacent cells, periodically.
/// Along an axis with fewer than 3 cells the adjacent cells are all of them, each visited once.
/// At most ⌈N_sel^⅓⌉ cells per axis (wider cells), so that the grid never outgrows the atoms.
struct SelectionCells {
    cells_per_axis: [usize; 3],
    cell_edge_nm: [f64; 3],
    box_nm: [f64; 3],
    /// The members of cell c are `members[first[c]..first[c + 1]]`; c = (i_x n_y + i_y) n_z + i_z.
    first: Vec<usize>,
    members: Vec<CellMember>,
}

impl SelectionCells {
    fn new(
        positions_nm: &[[f64; 3]],
        selection: &[usize],
        box_nm: [f64; 3],
        r_max_nm: f64,
    ) -> Self {
        let most_per_axis = ((selection.len() as f64).cbrt().ceil() as usize).max(1);
        let cells_per_axis = box_nm.map(|l| {
            ((l / (r_max_nm * (1.0 + CELL_EDGE_MARGIN))) as usize).clamp(1, most_per_axis)
        });
        let cell_edge_nm = std::array::from_fn(|d| box_nm[d] / cells_per_axis[d] as f64);
        let mut grid = Self {
            cells_per_axis,
            cell_edge_nm,
            box_nm,
            first: Vec::new(),
            members: Vec::new(),
        };
        let cell_of: Vec<usize> = selection
            .iter()
            .map(|&a| grid.cell_index(grid.cell_of(positions_nm[a])))
            .collect();
        // Counting sort by cell, the selection order kept within each cell.
        let n_cells = cells_per_axis.iter().product::<usize>();
        let mut first = vec![0; n_cells + 1];
        for &c in &cell_of {
            first[c + 1] += 1;
        }
        for c in 0..n_cells {
            first[c + 1] += first[c];
        }
        let mut next = first.clone();
        let placeholder = CellMember {
            selection_index: 0,
            atom: 0,
            position_nm: [0.0; 3],
        };
        let mut members = vec![placeholder; selection.len()];
        for (s, (&atom, &c)) in selection.iter().zip(&cell_of).enumerate() {
            members[next[c]] = CellMember {
                selection_index: s,
                atom,
                position_nm: positions_nm[atom],
            };
            next[c] += 1;
        }
        grid.first = first;
        grid.members = members;
        grid
    }

    /// The cell of a position, wrapped into the box.
    fn cell_of(&self, position_nm: [f64; 3]) -> [usize; 3] {
        std::array::from_fn(|d| {
            let l = self.box_nm[d];
            let wrapped = position_nm[d] - l * floor_exact(position_nm[d] / l);
            // `as` saturates: a round-off below 0 is cell 0, one at L the last cell.
            (floor_exact(wrapped / self.cell_edge_nm[d]) as usize).min(self.cells_per_axis[d] - 1)
        })
    }

    fn cell_index(&self, cell: [usize; 3]) -> usize {
        let [_, ny, nz] = self.cells_per_axis;
        (cell[0] * ny + cell[1]) * nz + cell[2]
    }

    /// The distinct cells c − 1, c, c + 1 along an axis of `n` cells, periodically.
    fn adjacent(c: usize, n: usize) -> ([usize; 3], usize) {
        match n {
            1 => ([0; 3], 1),
            2 => ([0, 1, 0], 2),
            _ => ([(c + n - 1) % n, c, (c + 1) % n], 3),
        }
    }

    /// Calls `visit` with every selection atom in the cells around `position_nm`.
    #[inline]
    fn for_each_near(&self, position_nm: [f64; 3], mut visit: impl FnMut(&CellMember)) {
        let home = self.cell_of(position_nm);
        let [nx, ny, nz] = self.cells_per_axis;
        let (xs, x_count) = Self::adjacent(home[0], nx);
        let (ys, y_count) = Self::adjacent(home[1], ny);
        let (zs, z_count) = Self::adjacent(home[2], nz);
        for &x in &xs[..x_count] {
            for &y in &ys[..y_count] {
                for &z in &zs[..z_count] {
                    let c = self.cell_index([x, y, z]);
                    self.members[self.first[c]..self.first[c + 1]]
                        .iter()
                        .for_each(&mut visit);
                }
            }
        }
    }
}

/// Reference atoms per parallel task of [`tally_pairs`].
const REFERENCES_PER_CHUNK: usize = 16;

/// Every (reference, selection) pair within r_max of one frame, found through `cells`; an atom
/// is never paired with itself. In parallel over fixed chunks of reference atoms, the chunks'
/// tallies merged in order.
fn tally_pairs(
    positions_nm: &[[f64; 3]],
    box_nm: [f64; 3],
    (reference, channel_of): (&[usize], &[usize]),
    cells: &SelectionCells,
    shells: &Shells,
) -> PairTally {
    let r_max2 = shells.r_max_nm * shells.r_max_nm;
    let selection_atoms = cells.members.len();
    let chunks: Vec<PairTally> = reference
        .par_chunks(REFERENCES_PER_CHUNK)
        .zip(channel_of.par_chunks(REFERENCES_PER_CHUNK))
        .map(|(atoms, channels)| {
            let mut tally = PairTally::empty(shells, selection_atoms);
            for (&i, &channel) in atoms.iter().zip(channels) {
                let ri = positions_nm[i];
                cells.for_each_near(ri, |member| {
                    if member.atom == i {
                        return;
                    }
                    let r2 = minimum_image_r2_nm2(ri, member.position_nm, box_nm);
                    if r2 < r_max2 {
                        tally.add(shells, channel, member.selection_index, r2);
                    }
                });
            }
            tally
        })
        .collect();
    chunks
        .into_iter()
        .reduce(PairTally::merge)
        .unwrap_or_else(|| PairTally::empty(shells, selection_atoms))
}

impl Observable for RadialDistribution {
    fn prepare(&mut self, system: &BilayerSystem) -> Result<(), AnalysisError> {
        system.check_group(
            &format!("RDF reference {:?}", self.reference_group),
            &self.reference,
        )?;
        system.check_group(
            &format!("RDF selection {:?}", self.selection_group),
            &self.selection,
        )?;
        let lipids: Option<Vec<usize>> = self
            .reference
            .iter()
            .map(|&a| system.lipid_of_atom(a))
            .collect();
        self.reference_lipid = lipids;
        let mut in_selection = vec![false; system.n_atoms()];
        for &a in &self.selection {
            in_selection[a] = true;
        }
        self.self_pair = self.reference.iter().map(|&a| in_selection[a]).collect();
        let channel = Channel {
            g_sum: vec![0.0; self.bins],
            counts: vec![0; self.bins],
            nearest_counts: vec![0; self.bins],
            ..Default::default()
        };
        self.channels = [channel.clone(), channel.clone(), channel];
        self.frames = 0;
        Ok(())
    }

    fn accumulate(&mut self, frame: &BilayerFrame) -> Result<(), AnalysisError> {
        let b = frame.box_nm;
        let r_max = self.r_max_nm();
        let shortest = b[0].min(b[1]).min(b[2]);
        if r_max > 0.5 * shortest {
            return Err(AnalysisError::Frame {
                index: frame.index,
                reason: format!(
                    "RDF cutoff {r_max} nm exceeds half the shortest box edge {shortest} nm"
                ),
            });
        }
        let shells = Shells {
            bins: self.bins,
            width_nm: self.bin_width_nm,
            r_max_nm: r_max,
        };
        // Channel of each reference atom in this frame: 1 upper, 2 lower, 0 without leaflets.
        let channel_of: Vec<usize> = match &self.reference_lipid {
            Some(lipids) => lipids
                .iter()
                .map(|&l| match frame.leaflets[l] {
                    Leaflet::Upper => 1,
                    Leaflet::Lower => 2,
                })
                .collect(),
            None => vec![0; self.reference.len()],
        };
        let cells = SelectionCells::new(&frame.positions_nm, &self.selection, b, r_max);
        let PairTally {
            histogram,
            nearest_r2: nearest,
        } = tally_pairs(
            &frame.positions_nm,
            b,
            (&self.reference, &channel_of),
            &cells,
            &shells,
        );
        let (bins, width, r_max2) = (shells.bins, shells.width_nm, r_max * r_max);
        let n_sel = self.selection.len();
        let volume = frame.volume_nm3();
        let n_selection = n_sel as u64;
        for (c, channel) in self.channels.iter_mut().enumerate() {
            // Channel 0 is every reference atom: the sum of the leaflet channels when split.
            let members = |ch: usize| c == 0 || ch == c;
            let (mut partners, mut references) = (0u64, 0u64);
            for (&ch, &self_pair) in channel_of.iter().zip(&self.self_pair) {
                if members(ch) {
                    references += 1;
                    partners += n_selection - self_pair as u64;
                }
            }
            let counts: Vec<u64> = (0..bins)
                .map(|k| {
                    (0..3)
                        .filter(|&ch| members(ch))
                        .map(|ch| histogram[ch * bins + k])
                        .sum()
                })
                .collect();
            channel.reference_atoms += references;
            for &r2 in &nearest[c * n_sel..(c + 1) * n_sel] {
                if r2 < r_max2 {
                    channel.nearest_counts[((r2.sqrt() / width) as usize).min(bins - 1)] += 1;
                }
            }
            if partners == 0 {
                continue;
            }
            channel.frames += 1;
            let density = partners as f64 / volume;
            for (k, &n) in counts.iter().enumerate() {
                let (r0, r1) = (k as f64 * width, (k + 1) as f64 * width);
                let ideal = density * 4.0 / 3.0 * std::f64::consts::PI * (r1.powi(3) - r0.powi(3));
                channel.g_sum[k] += n as f64 / ideal;
                channel.counts[k] += n;
            }
        }
        self.frames += 1;
        Ok(())
    }
}

impl Conclude for RadialDistribution {
    type Output = Rdf;

    fn conclude(&self) -> Result<Rdf, AnalysisError> {
        if self.frames == 0 {
            return Err(AnalysisError::NotEnoughFrames { needed: 1, got: 0 });
        }
        let width = self.bin_width_nm;
        let r_nm: Vec<f64> = (0..self.bins).map(|k| (k as f64 + 0.5) * width).collect();
        let coordination_r_nm: Vec<f64> = (0..self.bins).map(|k| (k + 1) as f64 * width).collect();
        let leaflets: &[Option<Leaflet>] = if self.reference_lipid.is_some() {
            &[None, Some(Leaflet::Upper), Some(Leaflet::Lower)]
        } else {
            &[None]
        };
        let curves = leaflets
            .iter()
            .zip(&self.channels)
            .map(|(&leaflet, channel)| {
                let g: Vec<f64> = channel
                    .g_sum
                    .iter()
                    .map(|&s| {
                        if channel.frames > 0 {
                            s / channel.frames as f64
                        } else {
                            0.0
                        }
                    })
                    .collect();
                let cumulative_per_reference = |counts: &[u64]| -> Vec<f64> {
                    let mut running = 0u64;
                    counts
                        .iter()
                        .map(|&n| {
                            running += n;
                            if channel.reference_atoms > 0 {
                                running as f64 / channel.reference_atoms as f64
                            } else {
                                0.0
                            }
                        })
                        .collect()
                };
                let coordination = cumulative_per_reference(&channel.counts);
                let distinct_coordination = cumulative_per_reference(&channel.nearest_counts);
                let mut curve = RdfCurve {
                    leaflet,
                    r_nm: r_nm.clone(),
                    g,
                    coordination_r_nm: coordination_r_nm.clone(),
                    coordination,
                    distinct_coordination,
                    shells: Vec::new(),
                };
                curve.shells = shell_minima(&curve.g, width)
                    .into_iter()
                    .map(|k| ShellBoundary {
                        r_nm: r_nm[k],
                        coordination: curve.coordination_at(r_nm[k]),
                        distinct_coordination: curve.distinct_coordination_at(r_nm[k]),
                    })
                    .collect();
                curve
            })
            .collect();
        Ok(Rdf {
            reference: self.reference_group.clone(),
            selection: self.selection_group.clone(),
            bin_width_nm: width,
            r_max_nm: self.r_max_nm(),
            curves,
            frames: self.frames,
        })
    }
}

#[cfg(test)]
mod tests {
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    use super::*;
    use crate::conventions::wrap_centred;
    use crate::groups::{Groups, dmpc_tip3p_groups};

    /// The all-pairs loop the RDF had before the cell list, kept as the reference: every
    /// (reference, selection) pair's minimum-image distance.
    fn all_pairs_tally(
        positions_nm: &[[f64; 3]],
        b: [f64; 3],
        (reference, channel_of): (&[usize], &[usize]),
        selection: &[usize],
        shells: &Shells,
    ) -> PairTally {
        let (bins, width, r_max2) = (shells.bins, shells.width_nm, shells.r_max_nm.powi(2));
        let n_sel = selection.len();
        let mut histogram = vec![0u64; 3 * bins];
        let mut nearest = vec![r_max2; 3 * n_sel];
        for (&i, &channel) in reference.iter().zip(channel_of) {
            let ri = positions_nm[i];
            for (s, &j) in selection.iter().enumerate() {
                if j == i {
                    continue;
                }
                let rj = positions_nm[j];
                let dx = wrap_centred(rj[0] - ri[0], b[0]);
                let dy = wrap_centred(rj[1] - ri[1], b[1]);
                let dz = wrap_centred(rj[2] - ri[2], b[2]);
                let r2 = dx * dx + dy * dy + dz * dz;
                if r2 < r_max2 {
                    let k = ((r2.sqrt() / width) as usize).min(bins - 1);
                    histogram[channel * bins + k] += 1;
                    for ch in [0, channel] {
                        let slot = &mut nearest[ch * n_sel + s];
                        *slot = slot.min(r2);
                    }
                }
            }
        }
        PairTally {
            histogram,
            nearest_r2: nearest,
        }
    }

    /// The cell list's tally equals the all-pairs one exactly; returns the pairs found and the
    /// cells per axis.
    fn assert_cells_find_every_pair(
        positions_nm: &[[f64; 3]],
        box_nm: [f64; 3],
        (reference, channel_of): (&[usize], &[usize]),
        selection: &[usize],
        r_max_nm: f64,
    ) -> (u64, [usize; 3]) {
        let shells = Shells {
            bins: (r_max_nm / 0.01).round() as usize,
            width_nm: 0.01,
            r_max_nm,
        };
        let cells = SelectionCells::new(positions_nm, selection, box_nm, r_max_nm);
        let fast = tally_pairs(
            positions_nm,
            box_nm,
            (reference, channel_of),
            &cells,
            &shells,
        );
        let all = all_pairs_tally(
            positions_nm,
            box_nm,
            (reference, channel_of),
            selection,
            &shells,
        );
        assert!(
            fast == all,
            "cell list {box_nm:?} r_max {r_max_nm}: tallies differ"
        );
        (all.histogram.iter().sum(), cells.cells_per_axis)
    }

    #[test]
    fn floor_by_truncation_is_floor() {
        let mut rng = StdRng::seed_from_u64(3);
        let special = [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e15 + 0.5, -7.0];
        let random = (0..10_000).map(|_| rng.random_range(-1e6..1e6));
        for t in special.into_iter().chain(random) {
            assert_eq!(floor_exact(t), t.floor(), "{t}");
        }
    }

    #[test]
    fn the_cell_list_finds_the_all_pairs_tally_on_random_frames() {
        let mut rng = StdRng::seed_from_u64(15);
        let r_max = 1.2;
        // Many cells; 2 per axis; 1 along x (L = 2 r_max) and 2 along y; a flat slab.
        let boxes = [
            [6.4, 6.4, 9.07],
            [2.5, 2.5, 2.5],
            [2.4, 3.5, 7.0],
            [9.0, 8.0, 2.41],
        ];
        for (case, box_nm) in boxes.into_iter().enumerate() {
            // Positions up to a box edge outside the box, as whole molecules have them.
            let positions: Vec<[f64; 3]> = (0..600)
                .map(|_| std::array::from_fn(|d| rng.random_range(-box_nm[d]..2.0 * box_nm[d])))
                .collect();
            // References 0..60, the selection 40..600: 20 atoms are both (no self pair).
            let reference: Vec<usize> = (0..60).collect();
            let selection: Vec<usize> = (40..600).collect();
            let leaflets: Vec<usize> = reference
                .iter()
                .map(|_| rng.random_range(1..3usize))
                .collect();
            let unsplit = vec![0; reference.len()];
            for channels in [&leaflets, &unsplit] {
                let (pairs, cells) = assert_cells_find_every_pair(
                    &positions,
                    box_nm,
                    (&reference, channels),
                    &selection,
                    r_max,
                );
                assert!(pairs > 100, "case {case}: {pairs} pairs");
                let expected: [usize; 3] = match case {
                    0 => [5, 5, 7],
                    1 => [2, 2, 2],
                    2 => [1, 2, 5],
                    _ => [7, 6, 2],
                };
                assert_eq!(cells, expected, "case {case}");
            }
        }
    }

    #[test]
    fn the_cell_list_finds_the_all_pairs_tally_with_atoms_on_cell_boundaries() {
        // Edges of 3 and 4 cutoffs: cells exactly r_max wide would be 3 and 4, the margin
        // makes them 2 and 3; atoms on a lattice of r_max / 2 sit on every cell boundary, at the
        // box faces and at exactly r_max from one another.
        let r_max = 1.0;
        for box_nm in [[3.0, 4.0, 3.0], [4.0, 4.0, 4.0], [2.0, 3.0, 5.0]] {
            let mut positions = Vec::new();
            for i in 0..=(2.0 * box_nm[0]) as usize {
                for j in 0..=(2.0 * box_nm[1]) as usize {
                    for k in 0..=(2.0 * box_nm[2]) as usize {
                        positions.push([0.5 * i as f64, 0.5 * j as f64, 0.5 * k as f64]);
                    }
                }
            }
            // And on the exact boundaries of the cells the grid draws, L / n.
            for d in 0..3 {
                let n = ((box_nm[d] / (r_max * (1.0 + CELL_EDGE_MARGIN))) as usize).max(1);
                for c in 0..=n {
                    let mut p = [0.3, 0.7, 1.1];
                    p[d] = c as f64 * box_nm[d] / n as f64;
                    positions.push(p);
                }
            }
            let atoms: Vec<usize> = (0..positions.len()).collect();
            let channels: Vec<usize> = atoms.iter().map(|a| 1 + a % 2).collect();
            let (pairs, _) = assert_cells_find_every_pair(
                &positions,
                box_nm,
                (&atoms, &channels),
                &atoms,
                r_max,
            );
            assert!(pairs > 1000, "{box_nm:?}: {pairs} pairs");
        }
    }

    #[test]
    fn the_cell_list_finds_the_all_pairs_tally_on_the_fs_bilayer() {
        let pdb = md::pdb::PdbStructure::parse(md::structures::FS_BILAYER_PDB).unwrap();
        let groups = Groups::resolve(&pdb, &dmpc_tip3p_groups()).unwrap();
        let phosphorus = groups.get("P").unwrap();
        let oxygens = groups.get("water_oxygen").unwrap();
        let box_nm = pdb.box_nm.unwrap();
        let positions = pdb.positions_nm();
        let leaflets: Vec<usize> = phosphorus
            .iter()
            .map(|&p| {
                if positions[p][2] > 0.5 * box_nm[2] {
                    1
                } else {
                    2
                }
            })
            .collect();
        // The file's frame, and the same frame moved by box vectors atom by atom.
        let moved: Vec<[f64; 3]> = positions
            .iter()
            .enumerate()
            .map(|(a, p)| {
                std::array::from_fn(|d| p[d] + ((a + d) % 3) as f64 * box_nm[d] - box_nm[d])
            })
            .collect();
        for frame in [&positions, &moved] {
            for r_max in [1.2, 0.5] {
                let (pairs, _) = assert_cells_find_every_pair(
                    frame,
                    box_nm,
                    (phosphorus, &leaflets),
                    oxygens,
                    r_max,
                );
                assert!(pairs > 1_000, "{pairs} pairs within {r_max} nm");
            }
        }
        // Phosphorus around phosphorus: reference and selection the same atoms.
        let unsplit = vec![0; phosphorus.len()];
        assert_cells_find_every_pair(&positions, box_nm, (phosphorus, &unsplit), phosphorus, 1.2);
    }

    #[test]
    fn minima_follow_the_peaks() {
        let w = 0.01;
        let g: Vec<f64> = (0..150)
            .map(|k| {
                let r = (k as f64 + 0.5) * w;
                if r < 0.3 {
                    0.0
                } else {
                    1.0 + 1.5 * (-(r - 0.38f64).powi(2) / 0.001).exp()
                        - 0.5 * (-(r - 0.44f64).powi(2) / 0.001).exp()
                        + 0.3 * (-(r - 0.6f64).powi(2) / 0.002).exp()
                        - 0.3 * (-(r - 0.68f64).powi(2) / 0.002).exp()
                }
            })
            .collect();
        let minima = shell_minima(&g, w);
        assert_eq!(minima.len(), 2, "{minima:?}");
        let r: Vec<f64> = minima.iter().map(|&k| (k as f64 + 0.5) * w).collect();
        assert!((r[0] - 0.45).abs() < 0.02, "{r:?}");
        assert!((r[1] - 0.69).abs() < 0.03, "{r:?}");
        assert!(shell_minima(&vec![1.0; 50], w).is_empty());
    }
}
