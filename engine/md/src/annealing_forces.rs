//! The force field of the silica annealing (thesis section 3.2.2) as one small evaluator: the
//! BKS potential of B. W. H. van Beest, G. J. Kramer and R. A. van Santen, Phys. Rev. Lett. 64,
//! 1955 (1990), with the truncation of K. Vollmayr, W. Kob and K. Binder, Phys. Rev. B 54, 15808
//! (1996), plus the Eq. 3.1 pore grid that keeps the pore open.
//!
//! # Terms ([`AnnealingTerm::ALL`])
//! - [`AnnealingTerm::Buckingham`]: A exp(−b r) − C/r⁶ for Si–O and O–O, shifted to zero at
//!   5.5 Å, with our r⁻¹² wall at short range ([`crate::buckingham`]), over a Verlet neighbour
//!   list ([`crate::neighbour_list`]);
//! - [`AnnealingTerm::Coulomb`]: the BKS charges (Si +2.4 e, O −1.2 e) through the engine's
//!   smooth PME ([`crate::evaluator::ForceEvaluator`] on a system that has charges and nothing
//!   else): real space truncated at the same 5.5 Å, the reciprocal sum and the self energy;
//! - [`AnnealingTerm::PoreGrid`]: Eq. 3.1 between every atom and the points of a cylindrical pore
//!   ([`crate::pore_grid`]), when the scene has a pore.
//!
//! This is the "model only what a scene needs" evaluator: no bonds, no Lennard-Jones, no force
//! groups or multiple time stepping (the thesis gives none for the annealing), so it is kept apart
//! from the CHARMM evaluator, whose energy terms are the service's `md.run` output.
//!
//! # Coulomb settings (our choice, the thesis is silent: chapter3.md §1.3 item 2)
//! [`EwaldSettings::annealing`]: erfc(α r_c) = 1e-5 at r_c = 5.5 Å (α = 5.68 nm⁻¹), a PME grid
//! of at most 0.07 nm spacing, B-splines of order 5, a Verlet buffer of 0.08 nm (for the
//! Buckingham neighbour list too), the pair sum in double precision. Against a converged plain
//! Ewald sum on a 219-atom melt (tests/annealing.rs) the energy is off by 5.5e-5 of itself
//! (0.1 kJ/mol per atom) and the worst force by 4.5e-4 of the largest: far below the thermal
//! noise of the melt and the quench. [`Precision::Mixed`] makes the real-space part several
//! times faster (examples/silica_anneal.rs times both) but its f32 pair energies are too coarse
//! for the finite-difference test.
//!
//! Units: nm, ps, kJ/mol, kJ/mol/nm, e, amu ([`crate::units`]). Every term adds its forces and the
//! virial W_ab = Σ F_a r_b and returns its energy; the sums are bitwise the same on any thread
//! count (each term's own guarantee).

use serde::{Deserialize, Serialize};

use crate::buckingham::{BKS_CUTOFF_NM, BksShortRange, BksSpecies};
use crate::evaluator::{Electrostatics, Evaluation, ForceEvaluator, ForceGroup, ForceSettings};
use crate::neighbour_list::NeighbourList;
use crate::nonbonded::{LennardJonesSwitch, Precision};
use crate::pme::grid_for_spacing;
use crate::pore_grid::PoreGrid;
use crate::system::System;
use crate::vector::{Tensor3, Vec3, add, add_tensor, norm};

/// How the Coulomb part is summed: smooth PME, real space truncated at the BKS cutoff.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EwaldSettings {
    /// erfc(α r_c) at the cutoff, which fixes α.
    pub ewald_tolerance: f64,
    /// Largest PME grid spacing, nm.
    pub grid_spacing_nm: f64,
    /// B-spline order.
    pub order: usize,
    /// Verlet buffer of the real-space pair list and of the Buckingham neighbour list, nm.
    pub pair_buffer_nm: f64,
    /// Arithmetic of the real-space pair sum.
    pub precision: Precision,
}

impl EwaldSettings {
    /// Our settings for the annealing (module documentation).
    pub fn annealing() -> Self {
        Self {
            ewald_tolerance: 1e-5,
            grid_spacing_nm: 0.07,
            order: 5,
            pair_buffer_nm: 0.08,
            precision: Precision::Double,
        }
    }
}

/// One term of the annealing force field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnnealingTerm {
    Buckingham,
    Coulomb,
    PoreGrid,
}

impl AnnealingTerm {
    /// Every term, in the order their forces are summed.
    pub const ALL: [AnnealingTerm; 3] = [Self::Buckingham, Self::Coulomb, Self::PoreGrid];

    pub fn name(self) -> &'static str {
        match self {
            Self::Buckingham => "bks_buckingham",
            Self::Coulomb => "bks_coulomb",
            Self::PoreGrid => "pore_grid",
        }
    }
}

/// The energy of each term, kJ/mol.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AnnealingEnergies {
    pub buckingham_kj_mol: f64,
    /// Real space + reciprocal sum + self energy.
    pub coulomb_kj_mol: f64,
    pub pore_grid_kj_mol: f64,
}

impl AnnealingEnergies {
    pub fn total_kj_mol(&self) -> f64 {
        self.buckingham_kj_mol + self.coulomb_kj_mol + self.pore_grid_kj_mol
    }

    fn entry(&mut self, term: AnnealingTerm) -> &mut f64 {
        match term {
            AnnealingTerm::Buckingham => &mut self.buckingham_kj_mol,
            AnnealingTerm::Coulomb => &mut self.coulomb_kj_mol,
            AnnealingTerm::PoreGrid => &mut self.pore_grid_kj_mol,
        }
    }
}

/// Forces (kJ/mol/nm), virial (kJ/mol) and energies of one evaluation.
#[derive(Clone, Debug)]
pub struct AnnealingEvaluation {
    pub energies: AnnealingEnergies,
    pub forces: Vec<Vec3>,
    pub virial: Tensor3,
}

impl AnnealingEvaluation {
    pub fn new(n_atoms: usize) -> Self {
        Self {
            energies: AnnealingEnergies::default(),
            forces: vec![[0.0; 3]; n_atoms],
            virial: [[0.0; 3]; 3],
        }
    }

    fn clear(&mut self) {
        self.energies = AnnealingEnergies::default();
        self.forces.iter_mut().for_each(|f| *f = [0.0; 3]);
        self.virial = [[0.0; 3]; 3];
    }
}

/// BKS silica (Buckingham + PME Coulomb) with an optional pore grid, in a fixed periodic box.
pub struct AnnealingForces {
    pub short_range: BksShortRange,
    pub pore_grid: Option<PoreGrid>,
    short_range_list: NeighbourList,
    /// The Verlet buffer of both pair lists, nm.
    pair_buffer_nm: f64,
    coulomb: ForceEvaluator,
    coulomb_scratch: Evaluation,
}

impl AnnealingForces {
    /// The annealing force field of `species` in `box_nm`, the pore grid (if any) built for the
    /// same box.
    pub fn new(
        species: Vec<BksSpecies>,
        box_nm: Vec3,
        ewald: EwaldSettings,
        pore_grid: Option<PoreGrid>,
    ) -> Result<Self, String> {
        let n = species.len();
        let short_range = BksShortRange::vollmayr(species);
        short_range.validate(n, box_nm)?;
        if let Some(grid) = &pore_grid {
            grid.validate(n)?;
            if grid.box_nm() != box_nm {
                return Err(format!(
                    "the pore grid was built for the box {:?} nm, the silica is in {box_nm:?} nm",
                    grid.box_nm()
                ));
            }
        }
        let settings = ForceSettings {
            cutoff_nm: BKS_CUTOFF_NM,
            switch: LennardJonesSwitch::None,
            pair_buffer_nm: ewald.pair_buffer_nm,
            electrostatics: Electrostatics::Pme {
                grid: grid_for_spacing(box_nm, ewald.grid_spacing_nm),
                order: ewald.order,
                ewald_tolerance: ewald.ewald_tolerance,
            },
            precision: ewald.precision,
        };
        let coulomb = ForceEvaluator::new(charges_only(&short_range, box_nm), settings)?;
        let short_range_list =
            NeighbourList::new(short_range.cutoff_nm(), ewald.pair_buffer_nm, box_nm)?;
        Ok(Self {
            short_range_list,
            pair_buffer_nm: ewald.pair_buffer_nm,
            short_range,
            pore_grid,
            coulomb,
            coulomb_scratch: Evaluation::new(n),
        })
    }

    pub fn n_atoms(&self) -> usize {
        self.short_range.species.len()
    }

    pub fn species(&self) -> &[BksSpecies] {
        &self.short_range.species
    }

    pub fn box_nm(&self) -> Vec3 {
        self.coulomb.system.box_nm
    }

    pub fn masses_amu(&self) -> &[f64] {
        &self.coulomb.system.masses_amu
    }

    /// The Ewald splitting parameter of the Coulomb term, nm⁻¹.
    pub fn ewald_alpha_per_nm(&self) -> f64 {
        self.coulomb.ewald_alpha_per_nm()
    }

    /// Builds the Buckingham neighbour list and the Coulomb pair list anew from `positions`, as
    /// a fresh force field's first evaluation builds them: the evaluations that follow are
    /// those of a run started or resumed at these positions.
    pub fn rebuild_pair_lists(&mut self, positions: &[Vec3]) -> Result<(), String> {
        self.short_range_list = NeighbourList::new(
            self.short_range.cutoff_nm(),
            self.pair_buffer_nm,
            self.box_nm(),
        )?;
        self.short_range_list.update(positions)?;
        self.coulomb.restore_pair_list(positions)
    }

    /// Adds the forces and virial of `term` alone and returns its energy (kJ/mol; 0 for a pore
    /// grid the scene does not have). An error only where the Coulomb pair list cannot be built
    /// (a position that is not finite).
    pub fn compute_term(
        &mut self,
        term: AnnealingTerm,
        positions: &[Vec3],
        forces: &mut [Vec3],
        virial: &mut Tensor3,
    ) -> Result<f64, String> {
        let box_nm = self.box_nm();
        match term {
            AnnealingTerm::Buckingham => {
                if let Some(i) = positions
                    .iter()
                    .position(|r| r.iter().any(|x| !x.is_finite()))
                {
                    return Err(format!("atom {i} has a position that is not finite"));
                }
                self.short_range_list.update(positions)?;
                let list = &self.short_range_list;
                Ok(self
                    .short_range
                    .compute_listed(positions, list, forces, virial))
            }
            AnnealingTerm::Coulomb => {
                let out = &mut self.coulomb_scratch;
                self.coulomb.evaluate(positions, &ForceGroup::ALL, out)?;
                for (f, g) in forces.iter_mut().zip(&out.forces) {
                    *f = add(*f, *g);
                }
                add_tensor(virial, &out.virial);
                Ok(out.energies.total())
            }
            AnnealingTerm::PoreGrid => Ok(match &self.pore_grid {
                Some(grid) => grid.compute(positions, box_nm, forces, virial),
                None => 0.0,
            }),
        }
    }

    /// Every term into `out` (cleared first).
    pub fn evaluate(
        &mut self,
        positions: &[Vec3],
        out: &mut AnnealingEvaluation,
    ) -> Result<(), String> {
        out.clear();
        for term in AnnealingTerm::ALL {
            let energy = self.compute_term(term, positions, &mut out.forces, &mut out.virial)?;
            *out.energies.entry(term) = energy;
        }
        Ok(())
    }

    /// Which term puts the largest force on `atom`, and its magnitude (kJ/mol/nm, NaN counted as
    /// infinite): the diagnosis of a blow-up, so it recomputes every term.
    pub fn dominant_term(&mut self, positions: &[Vec3], atom: usize) -> (&'static str, f64) {
        let mut dominant = ("none", 0.0);
        for term in AnnealingTerm::ALL {
            let mut forces = vec![[0.0; 3]; positions.len()];
            let magnitude =
                match self.compute_term(term, positions, &mut forces, &mut [[0.0; 3]; 3]) {
                    Ok(_) => norm(forces[atom]),
                    Err(_) => f64::NAN,
                };
            let magnitude = if magnitude.is_nan() {
                f64::INFINITY
            } else {
                magnitude
            };
            if magnitude > dominant.1 {
                dominant = (term.name(), magnitude);
            }
        }
        dominant
    }
}

/// The BKS charges and masses as a system with no other term, for the engine's PME.
fn charges_only(short_range: &BksShortRange, box_nm: Vec3) -> System {
    System::point_charges(
        box_nm,
        short_range.species.iter().map(|s| s.mass_amu()).collect(),
        short_range.charges_e(),
    )
}
