//! Verlet pair list from a cell list, for the cutoff nonbonded terms in an orthorhombic box.
//!
//! Cells are at least half the list radius wide and a stencil reaches two cells each way, so every
//! pair within the list radius r_list = r_c + buffer is found. Each pair is stored once, in the
//! list of i for i < j when i + j is even and of j otherwise: this balances list lengths across
//! atoms, where "store in the lower index" would give the first atoms twice the average.
//! Excluded pairs (1-2, 1-3, 1-4) never enter the list.
//!
//! Rebuild policy: the list stays valid while no atom has moved more than buffer/2 since the
//! build ([`PairList::needs_rebuild`]).

use rayon::prelude::*;

use crate::vector::Vec3;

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
        self.partners[self.start[i]..self.start[i + 1]]
            .binary_search(&j)
            .is_ok()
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

#[derive(Clone, Debug)]
pub struct PairList {
    pub list_radius_nm: f64,
    /// Neighbours of atom i are `partners[start[i]..start[i + 1]]`.
    pub start: Vec<usize>,
    pub partners: Vec<u32>,
    reference_positions: Vec<Vec3>,
    buffer_nm: f64,
}

impl PairList {
    /// Builds the list. Fails if the box is narrower than two list radii along any axis (the
    /// minimum image would then be ambiguous).
    pub fn build(
        positions: &[Vec3],
        box_nm: Vec3,
        cutoff_nm: f64,
        buffer_nm: f64,
        exclusions: &ExclusionTable,
    ) -> Result<Self, String> {
        let r_list = cutoff_nm + buffer_nm;
        for (a, &edge) in box_nm.iter().enumerate() {
            if edge < 2.0 * r_list {
                return Err(format!(
                    "box edge {} = {edge} nm is shorter than twice the pair-list radius {r_list} nm",
                    ["x", "y", "z"][a]
                ));
            }
        }
        let n = positions.len();
        let cells: [usize; 3] =
            std::array::from_fn(|a| ((box_nm[a] / (0.5 * r_list)).floor() as usize).max(1));
        let cell_of = |p: &Vec3| -> [usize; 3] {
            std::array::from_fn(|a| {
                let f = p[a] / box_nm[a];
                let f = f - f.floor();
                ((f * cells[a] as f64) as usize).min(cells[a] - 1)
            })
        };
        let flat = |c: [usize; 3]| (c[0] * cells[1] + c[1]) * cells[2] + c[2];
        let n_cells = cells[0] * cells[1] * cells[2];
        let atom_cells: Vec<[usize; 3]> = positions.iter().map(cell_of).collect();
        let mut cell_start = vec![0usize; n_cells + 1];
        for c in &atom_cells {
            cell_start[flat(*c) + 1] += 1;
        }
        for c in 0..n_cells {
            cell_start[c + 1] += cell_start[c];
        }
        let mut fill = cell_start.clone();
        let mut cell_atoms = vec![0usize; n];
        for (i, c) in atom_cells.iter().enumerate() {
            let f = flat(*c);
            cell_atoms[fill[f]] = i;
            fill[f] += 1;
        }
        // Stencil offsets: two cells each way; along an axis with fewer than five cells, every
        // cell once.
        let offsets: Vec<Vec<i64>> = (0..3)
            .map(|a| {
                if cells[a] >= 5 {
                    (-2..=2).collect()
                } else {
                    (0..cells[a] as i64).collect()
                }
            })
            .collect();
        let mut stencil = Vec::new();
        for &dx in &offsets[0] {
            for &dy in &offsets[1] {
                for &dz in &offsets[2] {
                    stencil.push([dx, dy, dz]);
                }
            }
        }
        let r_list2 = r_list * r_list;
        let lists: Vec<Vec<u32>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let ci = atom_cells[i];
                let mut mine = Vec::new();
                for offset in &stencil {
                    let c: [usize; 3] = std::array::from_fn(|a| {
                        (ci[a] as i64 + offset[a]).rem_euclid(cells[a] as i64) as usize
                    });
                    let f = flat(c);
                    for &j in &cell_atoms[cell_start[f]..cell_start[f + 1]] {
                        if j == i || ((i < j) != ((i + j) % 2 == 0)) {
                            continue;
                        }
                        let d =
                            minimum_image(crate::vector::sub(positions[i], positions[j]), box_nm);
                        if crate::vector::dot(d, d) < r_list2 && !exclusions.excludes(i, j) {
                            mine.push(j as u32);
                        }
                    }
                }
                mine.sort_unstable();
                mine
            })
            .collect();
        let mut start = Vec::with_capacity(n + 1);
        start.push(0);
        let mut partners = Vec::with_capacity(lists.iter().map(Vec::len).sum());
        for list in lists {
            partners.extend_from_slice(&list);
            start.push(partners.len());
        }
        Ok(Self {
            list_radius_nm: r_list,
            start,
            partners,
            reference_positions: positions.to_vec(),
            buffer_nm,
        })
    }

    /// True once some atom has moved more than half the buffer since the build.
    pub fn needs_rebuild(&self, positions: &[Vec3]) -> bool {
        let limit2 = 0.25 * self.buffer_nm * self.buffer_nm;
        positions
            .par_iter()
            .zip(&self.reference_positions)
            .any(|(p, q)| {
                let d = crate::vector::sub(*p, *q);
                crate::vector::dot(d, d) > limit2
            })
    }

    pub fn n_pairs(&self) -> usize {
        self.partners.len()
    }
}
