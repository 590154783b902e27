//! Points binned into the cells of a periodic orthorhombic box, to find every point within a
//! range of a position without looking at all of them: the pair search of the short-range
//! silica terms ([`crate::buckingham`]) and the atom–grid search of the pore repulsion
//! ([`crate::pore_grid`]).
//!
//! The box is cut into n_a = ⌊L_a / range⌋ cells per axis, so each cell is at least `range`
//! wide and every point within `range` of a position lies in the 3 × 3 × 3 block of cells around
//! it (wrapped periodically). Where an axis has fewer than three cells the block wraps onto
//! itself; its cells are then visited once each. The visiting order is fixed (cells in ascending
//! index, points in the order given), so sums over the candidates are bitwise reproducible.
//!
//! Distances are minimum-image, which is exact only if no two images of a point are both within
//! range: [`CellList::new`] therefore requires every box edge to be at least twice the range.

use crate::vector::Vec3;

/// The points of each cell of a periodic box, in a fixed order.
#[derive(Clone, Debug)]
pub struct CellList {
    box_nm: Vec3,
    cells_per_axis: [usize; 3],
    /// Points of cell c are `members[first[c]..first[c + 1]]`, in ascending point index.
    first: Vec<usize>,
    members: Vec<usize>,
}

impl CellList {
    /// Bins `points` (nm, any periodic image) into cells at least `range_nm` wide. Every edge of
    /// `box_nm` must be finite and at least 2 `range_nm`.
    pub fn new(points: &[Vec3], box_nm: Vec3, range_nm: f64) -> Result<Self, String> {
        if !(range_nm.is_finite() && range_nm > 0.0) {
            return Err(format!("cell range {range_nm} nm must be positive"));
        }
        if let Some(edge) = box_nm
            .iter()
            .find(|&&edge| !(edge.is_finite() && edge >= 2.0 * range_nm))
        {
            return Err(format!(
                "box edge {edge} nm is shorter than twice the range {range_nm} nm \
                 (the cell search needs a periodic box at least that large on every axis)"
            ));
        }
        if points.iter().flatten().any(|x| !x.is_finite()) {
            return Err("a position is not finite".into());
        }
        let cells_per_axis = box_nm.map(|edge| ((edge / range_nm).floor() as usize).max(1));
        let n_cells = cells_per_axis.iter().product::<usize>();
        let mut list = CellList {
            box_nm,
            cells_per_axis,
            first: vec![0; n_cells + 1],
            members: vec![0; points.len()],
        };
        let cell_of: Vec<usize> = points.iter().map(|&p| list.cell_of(p)).collect();
        for &c in &cell_of {
            list.first[c + 1] += 1;
        }
        for c in 0..n_cells {
            list.first[c + 1] += list.first[c];
        }
        let mut next = list.first.clone();
        for (point, &c) in cell_of.iter().enumerate() {
            list.members[next[c]] = point;
            next[c] += 1;
        }
        Ok(list)
    }

    /// The box the cells cut.
    pub fn box_nm(&self) -> Vec3 {
        self.box_nm
    }

    /// The index of the cell holding `position` (wrapped into the box).
    fn cell_of(&self, position: Vec3) -> usize {
        let index: [usize; 3] = std::array::from_fn(|a| {
            let n = self.cells_per_axis[a];
            let fraction = (position[a] / self.box_nm[a]).rem_euclid(1.0);
            ((fraction * n as f64) as usize).min(n - 1)
        });
        (index[0] * self.cells_per_axis[1] + index[1]) * self.cells_per_axis[2] + index[2]
    }

    /// Calls `visit` on every point of the 27 cells around `position`, each point once, in the
    /// fixed order of the module documentation. Every point within the range is among them.
    pub fn for_each_candidate(&self, position: Vec3, mut visit: impl FnMut(usize)) {
        let n = self.cells_per_axis;
        let home = self.cell_of(position);
        let centre = [home / (n[1] * n[2]), (home / n[2]) % n[1], home % n[2]];
        let mut cells = Vec::with_capacity(27);
        for dx in [-1i64, 0, 1] {
            for dy in [-1i64, 0, 1] {
                for dz in [-1i64, 0, 1] {
                    let wrap = |a: usize, d: i64| (centre[a] as i64 + d).rem_euclid(n[a] as i64);
                    let (x, y, z) = (wrap(0, dx), wrap(1, dy), wrap(2, dz));
                    cells.push(((x as usize) * n[1] + y as usize) * n[2] + z as usize);
                }
            }
        }
        cells.sort_unstable();
        cells.dedup();
        for c in cells {
            for &point in &self.members[self.first[c]..self.first[c + 1]] {
                visit(point);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pairlist::minimum_image;
    use crate::vector::norm;

    fn points(n: usize, box_nm: Vec3) -> Vec<Vec3> {
        (0..n)
            .map(|i| {
                let t = i as f64;
                // Some points outside the box, to check the wrapping.
                std::array::from_fn(|a| {
                    ((t * (0.618_034 + 0.1 * a as f64)).fract() * 1.4 - 0.2) * box_nm[a]
                })
            })
            .collect()
    }

    #[test]
    fn candidates_hold_every_point_in_range_once() {
        for box_nm in [[2.0, 2.3, 2.6], [1.1, 1.6, 3.0]] {
            let range = 0.5;
            let pts = points(300, box_nm);
            let cells = CellList::new(&pts, box_nm, range).unwrap();
            for &p in pts.iter().take(40) {
                let mut seen = Vec::new();
                cells.for_each_candidate(p, |j| seen.push(j));
                let mut unique = seen.clone();
                unique.sort_unstable();
                unique.dedup();
                assert_eq!(unique.len(), seen.len(), "each candidate once");
                for (j, &q) in pts.iter().enumerate() {
                    if norm(minimum_image(
                        [p[0] - q[0], p[1] - q[1], p[2] - q[2]],
                        box_nm,
                    )) < range
                    {
                        assert!(seen.contains(&j));
                    }
                }
            }
        }
    }

    #[test]
    fn a_box_shorter_than_twice_the_range_is_refused() {
        let error = CellList::new(&[], [1.0, 2.0, 2.0], 0.55).unwrap_err();
        assert!(error.contains("twice the range"), "{error}");
    }
}
