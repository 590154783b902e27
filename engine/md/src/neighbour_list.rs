//! A Verlet neighbour list for the short-range silica terms ([`crate::buckingham`]): for every
//! atom, every other atom within the cutoff plus a buffer, kept until some atom has moved more
//! than half the buffer since the list was built (then no pair can have come from beyond the
//! buffer to inside the cutoff). A 5.5 Å cell search visits the 27 cells around an atom, 4.6
//! times the volume of the 5.5 + 0.8 Å sphere the list keeps (cells of 5.64 Å in a 62 Å box),
//! so between rebuilds each evaluation looks at about a fifth of the candidates.
//!
//! Lists are full (both i → j and j → i), built from a [`CellList`] in parallel over atoms, each
//! atom's neighbours in the cell list's fixed visiting order: the sums over them are bitwise the
//! same for any number of threads. Displacements and distances are minimum-image; the box is
//! fixed (every edge at least twice the cutoff plus buffer). Units: nm.

use rayon::prelude::*;

use crate::cell_list::CellList;
use crate::pairlist::minimum_image;
use crate::vector::{Vec3, norm, sub};

/// The neighbours of every atom within `cutoff + buffer` of the positions of the last build.
#[derive(Clone, Debug)]
pub struct NeighbourList {
    cutoff_nm: f64,
    buffer_nm: f64,
    box_nm: Vec3,
    reference: Vec<Vec3>,
    /// Neighbours of atom i are `neighbours[first[i]..first[i + 1]]`.
    first: Vec<usize>,
    neighbours: Vec<u32>,
}

impl NeighbourList {
    /// An empty list for a fixed box; the first [`NeighbourList::update`] builds it.
    pub fn new(cutoff_nm: f64, buffer_nm: f64, box_nm: Vec3) -> Result<Self, String> {
        if !(buffer_nm.is_finite() && buffer_nm >= 0.0) {
            return Err(format!(
                "neighbour-list buffer {buffer_nm} nm must not be negative"
            ));
        }
        CellList::new(&[], box_nm, cutoff_nm + buffer_nm)
            .map_err(|e| format!("neighbour list: {e}"))?;
        Ok(Self {
            cutoff_nm,
            buffer_nm,
            box_nm,
            reference: Vec::new(),
            first: vec![0],
            neighbours: Vec::new(),
        })
    }

    /// Rebuilds the list if it was never built, the number of atoms changed or some atom moved
    /// more than half the buffer since the last build; an error for a position that is not
    /// finite.
    pub fn update(&mut self, positions: &[Vec3]) -> Result<(), String> {
        let half_buffer = 0.5 * self.buffer_nm;
        let stale = self.reference.len() != positions.len()
            || (positions.par_iter().zip(&self.reference)).any(|(r, r0)| {
                let moved = norm(minimum_image(sub(*r, *r0), self.box_nm));
                moved.is_nan() || moved > half_buffer
            });
        if stale {
            self.build(positions)?;
        }
        Ok(())
    }

    fn build(&mut self, positions: &[Vec3]) -> Result<(), String> {
        let range = self.cutoff_nm + self.buffer_nm;
        let cells = CellList::new(positions, self.box_nm, range)
            .map_err(|e| format!("neighbour list: {e}"))?;
        let box_nm = self.box_nm;
        let per_atom: Vec<Vec<u32>> = (0..positions.len())
            .into_par_iter()
            .map(|i| {
                let mut near = Vec::new();
                cells.for_each_candidate(positions[i], |j| {
                    if j != i
                        && norm(minimum_image(sub(positions[i], positions[j]), box_nm)) < range
                    {
                        near.push(j as u32);
                    }
                });
                near
            })
            .collect();
        self.first.clear();
        self.first.push(0);
        self.neighbours.clear();
        for near in &per_atom {
            self.neighbours.extend_from_slice(near);
            self.first.push(self.neighbours.len());
        }
        self.reference = positions.to_vec();
        Ok(())
    }

    /// The neighbours of atom `i` (within cutoff + buffer at the last build).
    pub fn neighbours(&self, i: usize) -> &[u32] {
        &self.neighbours[self.first[i]..self.first[i + 1]]
    }

    pub fn box_nm(&self) -> Vec3 {
        self.box_nm
    }
}
