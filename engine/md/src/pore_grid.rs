//! The repulsive grid that keeps the annealing silica out of its pore (thesis section 3.2.2,
//! Eq. 3.1): grid-steered molecular dynamics (D. B. Wells, V. Abramkina and A. Aksimentiev,
//! J. Chem. Phys. 127, 125101 (2007)) as the construction of J. R. Comer, D. B. Wells and
//! A. Aksimentiev, "Case Study: Modeling Nanopores for Sequencing DNA" (2010; thesis ref. [31])
//! uses it, with points filling a cylinder along z.
//!
//! # The force, Eq. 3.1
//! Between a selected atom i (Si or O) and a grid point j at distance r_ij,
//!
//! ```text
//! F_ij = F₀ e_ij                      r_ij ≤ R
//!      = F₀ (1 − (r_ij − R)/σ) e_ij    R < r_ij < R + σ
//!      = 0                            otherwise,
//! ```
//!
//! with the thesis's R = 3 Å, σ = 3 Å, F₀ = 8 kcal/mol/Å ([`GridRepulsion::thesis`]). The thesis
//! does not state the direction of e_ij nor how the points combine (chapter3.md §1.3 item 3); our
//! reading, which is what "repulses atoms when they enter the pore region" needs: e_ij is the unit
//! vector **from the grid point to the atom**, (r_i − p_j)/r_ij, and the force on atom i is the
//! **sum over every grid point**, F_i = Σ_j F_ij. An atom deep inside a grid of spacing h has
//! ≈ (4π/3)(R + σ)³/h³ points in range whose forces cancel by symmetry; the net push, outward,
//! arises near the pore's wall and ends, where the points lie on one side, and its strength grows
//! as 1/h³, so the spacing is part of the model.
//!
//! # The energy
//! Eq. 3.1 is a central force, so it is −∂U/∂r of the pair energy that vanishes beyond R + σ,
//! U(r) = ∫_r^∞ F(s) ds:
//!
//! ```text
//! U(r) = F₀ (R + σ/2 − r)             r ≤ R
//!      = F₀ (R + σ − r)² / (2σ)       R < r < R + σ
//!      = 0                            otherwise,
//! ```
//!
//! continuous (F₀σ/2 at R, 0 at R + σ), as Eq. 3.1 is. The term's energy is Σ_i Σ_j U(r_ij). An
//! atom exactly on a grid point (r_ij = 0, where e_ij is undefined) gets that point's energy
//! F₀ (R + σ/2) and no force from it.
//!
//! # The grid (our choices)
//! The thesis gives the pore's shape only as "a pore through the center along ẑ". A
//! [`CylindricalPore`] puts points on a cubic lattice of spacing h aligned with the axis: columns
//! at (x₀ + a h, y₀ + b h) for integer a, b with (a h)² + (b h)² ≤ radius², layers at
//! z_min + k h for k = 0, 1, … while ≤ z_max (both bounds inclusive, to 1e-9 of a spacing).
//! Radius, z range and spacing are the caller's.
//!
//! # Boxes, images and the virial
//! The annealing is periodic in x, y and z: atom–point distances are minimum-image, found with a
//! cell list over the points ([`crate::cell_list`]), and [`PoreGrid::new`] refuses
//! - a box edge shorter than 2 (R + σ) (two images of an atom would see one point);
//! - a pore whose points plus their range span the lateral box, 2 (radius + R + σ) ≥ L_x or L_y:
//!   such a grid excludes every atom from everywhere, and the error says so;
//! - a z range of at least L_z (two layers would be the same points of the periodic box).
//!
//! The points are fixed in space, like the references of [`crate::restraints`]: the virial is
//! W_ab = Σ_ij F_ij,a (p_j + d_ij)_b with d_ij the minimum-image r_i − p_j, i.e. the position of
//! the image of atom i that point j sees; the forces do not sum to zero. Units: nm, kJ/mol,
//! kJ/mol/nm. Each atom sums its points in a fixed order (in parallel over atoms) and the
//! per-atom sums are added in the order of the atom list: bitwise the same for any number of
//! threads.

use rayon::prelude::*;

use crate::cell_list::CellList;
use crate::pairlist::minimum_image;
use crate::units::{KJ_PER_KCAL, NM_PER_ANGSTROM};
use crate::vector::{Tensor3, Vec3, add, add_tensor, sub};

/// The Eq. 3.1 profile of one atom–point pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridRepulsion {
    /// R: full force F₀ within this distance, nm.
    pub plateau_nm: f64,
    /// σ: the force falls linearly to zero over this width beyond R, nm.
    pub ramp_nm: f64,
    /// F₀, kJ/mol/nm.
    pub force_kj_per_mol_nm: f64,
}

impl GridRepulsion {
    /// The thesis's R = 3 Å, σ = 3 Å, F₀ = 8 kcal/mol/Å = 334.72 kJ/mol/nm.
    pub fn thesis() -> Self {
        Self {
            // 3 Å, written as the nearest double to 0.3 nm (3 × 0.1 rounds one ulp above it).
            plateau_nm: 0.3,
            ramp_nm: 0.3,
            force_kj_per_mol_nm: 8.0 * KJ_PER_KCAL / NM_PER_ANGSTROM,
        }
    }

    /// R + σ, beyond which a point does nothing, nm.
    pub fn range_nm(&self) -> f64 {
        self.plateau_nm + self.ramp_nm
    }

    /// U(r) (kJ/mol) and the magnitude of F (kJ/mol/nm, along e_ij) at distance `r_nm`.
    pub fn energy_and_force(&self, r_nm: f64) -> (f64, f64) {
        let (r0, sigma, f0) = (self.plateau_nm, self.ramp_nm, self.force_kj_per_mol_nm);
        if r_nm <= r0 {
            (f0 * (r0 + 0.5 * sigma - r_nm), f0)
        } else if r_nm < r0 + sigma {
            let left = r0 + sigma - r_nm;
            (f0 * left * left / (2.0 * sigma), f0 * left / sigma)
        } else {
            (0.0, 0.0)
        }
    }

    fn validate(&self) -> Result<(), String> {
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let force_ok = self.force_kj_per_mol_nm.is_finite() && self.force_kj_per_mol_nm >= 0.0;
        if !(positive(self.plateau_nm) && positive(self.ramp_nm) && force_ok) {
            return Err(format!(
                "pore grid: R = {} nm and σ = {} nm must be positive, F₀ = {} kJ/mol/nm ≥ 0",
                self.plateau_nm, self.ramp_nm, self.force_kj_per_mol_nm
            ));
        }
        Ok(())
    }
}

/// A cylindrical pore along z filled with grid points (module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylindricalPore {
    /// (x, y) of the pore axis, nm.
    pub axis_xy_nm: [f64; 2],
    /// Points lie within this distance of the axis, nm.
    pub radius_nm: f64,
    /// Lowest layer, nm.
    pub z_min_nm: f64,
    /// No layer above this, nm.
    pub z_max_nm: f64,
    /// Lattice spacing h, nm.
    pub spacing_nm: f64,
}

impl CylindricalPore {
    /// The grid points, layer by layer from z_min, each layer by increasing x then y.
    pub fn grid_points(&self) -> Result<Vec<Vec3>, String> {
        let Self {
            axis_xy_nm: [x0, y0],
            radius_nm,
            z_min_nm,
            z_max_nm,
            spacing_nm: h,
        } = *self;
        let finite = [x0, y0, radius_nm, z_min_nm, z_max_nm, h]
            .iter()
            .all(|v| v.is_finite());
        if !(finite && h > 0.0 && radius_nm >= 0.0 && z_max_nm >= z_min_nm) {
            return Err(format!(
                "pore grid: needs a finite axis, radius ≥ 0, z_max ≥ z_min and spacing > 0 \
                 (got {self:?})"
            ));
        }
        // In lattice units, with a margin of 1e-9 so that a point on the boundary (a radius or
        // z range that is a whole number of spacings) is kept despite round-off.
        let radius = radius_nm / h;
        let reach = (radius + 1e-9).floor() as i64;
        let mut columns = Vec::new();
        for a in -reach..=reach {
            for b in -reach..=reach {
                if ((a * a + b * b) as f64) <= radius * radius + 1e-9 {
                    columns.push([x0 + a as f64 * h, y0 + b as f64 * h]);
                }
            }
        }
        let layers = ((z_max_nm - z_min_nm) / h + 1e-9).floor() as usize + 1;
        Ok((0..layers)
            .flat_map(|k| {
                let z = z_min_nm + k as f64 * h;
                columns.iter().map(move |&[x, y]| [x, y, z])
            })
            .collect())
    }
}

/// Eq. 3.1 between a set of atoms and the points of a pore grid, in a fixed periodic box.
#[derive(Clone, Debug)]
pub struct PoreGrid {
    /// The repelled atoms, each listed once.
    pub atoms: Vec<usize>,
    pub repulsion: GridRepulsion,
    points_nm: Vec<Vec3>,
    cells: CellList,
}

impl PoreGrid {
    /// The grid of `pore` acting on `atoms` in the periodic box `box_nm`; refuses the grids and
    /// boxes listed in the module documentation.
    pub fn new(
        pore: &CylindricalPore,
        repulsion: GridRepulsion,
        atoms: Vec<usize>,
        box_nm: Vec3,
    ) -> Result<Self, String> {
        repulsion.validate()?;
        let points_nm = pore.grid_points()?;
        let range = repulsion.range_nm();
        let lateral = 2.0 * (pore.radius_nm + range);
        if lateral >= box_nm[0].min(box_nm[1]) {
            return Err(format!(
                "pore grid excludes every atom: the pore of radius {} nm with its range of {range} \
                 nm spans {lateral} nm, the box only {} × {} nm",
                pore.radius_nm, box_nm[0], box_nm[1]
            ));
        }
        if pore.z_max_nm - pore.z_min_nm >= box_nm[2] {
            return Err(format!(
                "pore grid: the z range [{}, {}] nm is not shorter than the periodic box's {} nm",
                pore.z_min_nm, pore.z_max_nm, box_nm[2]
            ));
        }
        let cells =
            CellList::new(&points_nm, box_nm, range).map_err(|e| format!("pore grid: {e}"))?;
        let mut sorted = atoms.clone();
        sorted.sort_unstable();
        if sorted.windows(2).any(|w| w[0] == w[1]) {
            return Err("pore grid: an atom is listed twice".into());
        }
        Ok(Self {
            atoms,
            repulsion,
            points_nm,
            cells,
        })
    }

    /// The grid points, nm.
    pub fn points_nm(&self) -> &[Vec3] {
        &self.points_nm
    }

    /// The box the grid was built for.
    pub fn box_nm(&self) -> Vec3 {
        self.cells.box_nm()
    }

    /// Checks the atom indices against a system of `n_atoms` atoms.
    pub fn validate(&self, n_atoms: usize) -> Result<(), String> {
        match self.atoms.iter().find(|&&i| i >= n_atoms) {
            Some(bad) => Err(format!(
                "pore grid: atom index {bad} is out of range for {n_atoms} atoms"
            )),
            None => Ok(()),
        }
    }

    /// Adds forces and virial, returns the energy (kJ/mol). `box_nm` must be the grid's box (the
    /// annealing runs at constant volume); panics otherwise.
    pub fn compute(
        &self,
        positions: &[Vec3],
        box_nm: Vec3,
        forces: &mut [Vec3],
        virial: &mut Tensor3,
    ) -> f64 {
        assert_eq!(
            box_nm,
            self.box_nm(),
            "the pore grid was built for another box"
        );
        let range = self.repulsion.range_nm();
        // Atoms are independent: each sums its points in parallel, the results are added in the
        // order of `atoms`, so the sum does not depend on the number of threads.
        let per_atom: Vec<(f64, Vec3, Tensor3)> = self
            .atoms
            .par_iter()
            .map(|&atom| {
                let r = positions[atom];
                let mut energy = 0.0;
                let mut force = [0.0; 3];
                let mut virial = [[0.0; 3]; 3];
                self.cells.for_each_candidate(r, |j| {
                    let p = self.points_nm[j];
                    let d = minimum_image(sub(r, p), box_nm);
                    let distance = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    if distance >= range {
                        return;
                    }
                    let (u, f) = self.repulsion.energy_and_force(distance);
                    energy += u;
                    if distance == 0.0 {
                        return;
                    }
                    for a in 0..3 {
                        let fa = f * d[a] / distance;
                        force[a] += fa;
                        for b in 0..3 {
                            virial[a][b] += fa * (p[b] + d[b]);
                        }
                    }
                });
                (energy, force, virial)
            })
            .collect();
        let mut energy = 0.0;
        for (&atom, (e, atom_force, atom_virial)) in self.atoms.iter().zip(&per_atom) {
            energy += e;
            forces[atom] = add(forces[atom], *atom_force);
            add_tensor(virial, atom_virial);
        }
        energy
    }
}
