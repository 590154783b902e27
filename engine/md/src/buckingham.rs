//! The short-range part of the BKS silica potential with the Vollmayr modification, the force
//! field of the substrate's annealing (thesis section 3.2.2: "the van Beest, Kramer and van Santen
//! (BKS) force field [32] with the Vollmayr modification [33]", cutoff 5.5 Å).
//!
//! # The potential
//! BKS (B. W. H. van Beest, G. J. Kramer and R. A. van Santen, Phys. Rev. Lett. 64, 1955 (1990))
//! writes the interaction of ions i, j as Coulomb plus a Buckingham term,
//!
//! ```text
//! φ_ij(r) = q_i q_j / (4πε0 r) + A_ij exp(−b_ij r) − C_ij / r⁶,
//! ```
//!
//! with q_Si = +2.4 e, q_O = −1.2 e and (eV and Å, as published)
//!
//! | pair | A (eV) | b (Å⁻¹) | C (eV Å⁶) |
//! |---|---|---|---|
//! | Si–O | 18003.7572 | 4.87318 | 133.5381 |
//! | O–O | 1388.7730 | 2.76000 | 175.0000 |
//! | Si–Si | 0 | – | 0 |
//!
//! This module is the Buckingham part only; the Coulomb part goes through the engine's Ewald/PME
//! with the charges of [`BksSpecies::charge_e`] in the system. The thesis does not say how the
//! Coulomb part was treated (chapter3.md §1.3 item 2); our choice is PME with its real-space
//! part cut at the same 5.5 Å (tests/bks.rs measures that path against a converged Ewald sum).
//!
//! # The Vollmayr modification: truncation and shift at 5.5 Å
//! K. Vollmayr, W. Kob and K. Binder, Phys. Rev. B 54, 15808 (1996) truncate the Buckingham part
//! at r_c = 5.5 Å and shift it to zero there, V(r) = φ_B(r) − φ_B(r_c) for r < r_c, 0 beyond
//! (a truncated-and-shifted potential: the force −φ_B′ is not shifted and jumps by φ_B′(r_c),
//! 5.3 × 10⁻³ eV/Å for Si–O and 5.9 × 10⁻³ eV/Å for O–O, as with LAMMPS's `pair_modify shift
//! yes`). The thesis
//! states the 5.5 Å cutoff (section 3.2.2); chapter3.md §1.3 item 2 notes that it gives neither the
//! parameters nor the form of the modification, which are taken from the two papers.
//!
//! # The short-distance repair (our form)
//! φ_B has a maximum and falls to −∞ as r → 0 (the −C/r⁶ term wins over the exponential): the
//! Si–O Buckingham term turns over at 1.10 Å, the O–O one at 1.50 Å, and with the Si–O Coulomb
//! attraction the Si–O pair potential already peaks at 1.19 Å. At 7000 K a pair can cross that
//! barrier and collapse. Users of BKS at high temperature therefore replace the potential below
//! a distance of order 1.2–1.5 Å by a repulsive form. We could not check the exact form Vollmayr
//! et al. use against their paper's text (it is not in this project's library), so the form
//! below, its joining distances and its exponent are **our choice** (the thesis is silent,
//! chapter3.md §4 item 24):
//!
//! ```text
//! V(r) = V(r_w) + D [(r_w / r)¹² − 1],   D = −r_w V′(r_w) / 12 > 0,   r < r_w,
//! ```
//!
//! joined to the shifted Buckingham term at r_w with the same value and slope (C¹), strictly
//! repulsive below r_w, and steep enough (force ∝ r⁻¹³) to beat the Coulomb attraction (∝ r⁻²)
//! at every shorter distance. The joining distances, also our choice, lie just outside the
//! Buckingham maxima, where V′ < 0: **r_w = 1.2 Å for Si–O, 1.6 Å for O–O**
//! ([`BKS_SI_O_WALL_NM`], [`BKS_O_O_WALL_NM`]). Typical distances are untouched: Si–O bonds sit
//! at 1.6 Å and O–O neighbours at 2.6 Å. The wall's coefficients are D = 2.961 eV (Si–O) and
//! D = 0.960 eV (O–O). With the Si–O Coulomb attraction the net Si–O force at 1.2 Å is still
//! repulsive (0.8 eV/Å), and it stays so at every shorter distance.
//!
//! # Units and conventions
//! nm and kJ/mol, 1 eV = [`KJ_PER_MOL_PER_EV`] kJ/mol. The term follows the engine's external-term
//! convention ([`crate::restraints`]): `compute` adds forces (kJ/mol/nm) and the virial
//! W_ab = Σ_pairs F_ij,a (r_i − r_j)_b = −∂E/∂ε_ab, and returns the energy. Pairs are found with a
//! cell list ([`crate::cell_list`]) in a periodic orthorhombic box of every edge ≥ 2 r_c. Each
//! atom sums its own pairs in a fixed order (in parallel over atoms) and the per-atom sums are
//! added in atom order, so the result is bitwise the same for any number of threads.

use rayon::prelude::*;

use crate::cell_list::CellList;
use crate::neighbour_list::NeighbourList;
use crate::pairlist::minimum_image;
use crate::vector::{Tensor3, Vec3, add, add_tensor, sub};

/// 1 eV per particle in kJ/mol, from the exact SI e and N_A (96.485 332 12).
pub const KJ_PER_MOL_PER_EV: f64 = 1.602_176_634e-19 * 6.022_140_76e23 / 1000.0;

/// Vollmayr, Kob & Binder's truncation of the Buckingham part, 5.5 Å (the thesis's annealing
/// cutoff).
pub const BKS_CUTOFF_NM: f64 = 0.55;

/// Where the Si–O repulsive wall takes over (our choice, module documentation).
pub const BKS_SI_O_WALL_NM: f64 = 0.12;

/// Where the O–O repulsive wall takes over (our choice, module documentation).
pub const BKS_O_O_WALL_NM: f64 = 0.16;

/// Standard atomic weight of silicon, amu (the mass of the WCA silica Si type).
pub const SILICON_MASS_AMU: f64 = 28.0855;
/// Standard atomic weight of oxygen, amu (the mass of the WCA silica O type).
pub const OXYGEN_MASS_AMU: f64 = 15.9994;

/// An atom of BKS silica.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BksSpecies {
    Silicon,
    Oxygen,
}

impl BksSpecies {
    /// The BKS charge: +2.4 e for Si, −1.2 e for O (van Beest et al. 1990).
    pub fn charge_e(self) -> f64 {
        match self {
            Self::Silicon => 2.4,
            Self::Oxygen => -1.2,
        }
    }

    /// The atom's mass, amu.
    pub fn mass_amu(self) -> f64 {
        match self {
            Self::Silicon => SILICON_MASS_AMU,
            Self::Oxygen => OXYGEN_MASS_AMU,
        }
    }
}

/// The Buckingham form A exp(−b r) − C / r⁶.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Buckingham {
    pub a_kj_per_mol: f64,
    pub b_per_nm: f64,
    pub c_kj_per_mol_nm6: f64,
}

impl Buckingham {
    /// From A in eV, b in Å⁻¹ and C in eV Å⁶, the units of BKS's Table I.
    pub fn from_ev_angstrom(a_ev: f64, b_per_angstrom: f64, c_ev_angstrom6: f64) -> Self {
        Self {
            a_kj_per_mol: a_ev * KJ_PER_MOL_PER_EV,
            b_per_nm: b_per_angstrom * 10.0,
            c_kj_per_mol_nm6: c_ev_angstrom6 * KJ_PER_MOL_PER_EV * 1e-6,
        }
    }

    /// BKS Si–O.
    pub fn bks_si_o() -> Self {
        Self::from_ev_angstrom(18003.7572, 4.87318, 133.5381)
    }

    /// BKS O–O.
    pub fn bks_o_o() -> Self {
        Self::from_ev_angstrom(1388.7730, 2.76000, 175.0000)
    }

    /// φ(r), kJ/mol.
    pub fn energy_kj_per_mol(&self, r_nm: f64) -> f64 {
        self.a_kj_per_mol * (-self.b_per_nm * r_nm).exp() - self.c_kj_per_mol_nm6 / r_nm.powi(6)
    }

    /// dφ/dr, kJ/mol/nm.
    pub fn derivative_kj_per_mol_nm(&self, r_nm: f64) -> f64 {
        -self.b_per_nm * self.a_kj_per_mol * (-self.b_per_nm * r_nm).exp()
            + 6.0 * self.c_kj_per_mol_nm6 / r_nm.powi(7)
    }
}

/// One pair's short-range potential as the term evaluates it: the Buckingham form shifted to
/// zero at the cutoff, with the r⁻¹² wall below its joining distance (module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RepairedBuckingham {
    pub buckingham: Buckingham,
    cutoff_nm: f64,
    wall_nm: f64,
    /// φ(r_c), subtracted inside the cutoff.
    shift_kj_per_mol: f64,
    /// V(r_w) = φ(r_w) − φ(r_c).
    wall_value_kj_per_mol: f64,
    /// D = −r_w φ′(r_w) / 12.
    wall_coefficient_kj_per_mol: f64,
}

impl RepairedBuckingham {
    /// The pair shifted at `cutoff_nm` and walled below `wall_nm`; the Buckingham form must
    /// still be repulsive at `wall_nm` (φ′ < 0) and 0 < `wall_nm` < `cutoff_nm`.
    pub fn new(buckingham: Buckingham, cutoff_nm: f64, wall_nm: f64) -> Result<Self, String> {
        if !(wall_nm > 0.0 && wall_nm < cutoff_nm && cutoff_nm.is_finite()) {
            return Err(format!(
                "wall distance {wall_nm} nm must lie between 0 and the cutoff {cutoff_nm} nm"
            ));
        }
        let slope = buckingham.derivative_kj_per_mol_nm(wall_nm);
        if slope.is_nan() || slope >= 0.0 {
            return Err(format!(
                "the Buckingham term is not repulsive at the wall distance {wall_nm} nm \
                 (dφ/dr = {slope} kJ/mol/nm): join the wall farther out"
            ));
        }
        let shift_kj_per_mol = buckingham.energy_kj_per_mol(cutoff_nm);
        Ok(Self {
            buckingham,
            cutoff_nm,
            wall_nm,
            shift_kj_per_mol,
            wall_value_kj_per_mol: buckingham.energy_kj_per_mol(wall_nm) - shift_kj_per_mol,
            wall_coefficient_kj_per_mol: -wall_nm * slope / 12.0,
        })
    }

    pub fn cutoff_nm(&self) -> f64 {
        self.cutoff_nm
    }

    /// The joining distance r_w of the wall.
    pub fn wall_nm(&self) -> f64 {
        self.wall_nm
    }

    /// The wall's D, kJ/mol.
    pub fn wall_coefficient_kj_per_mol(&self) -> f64 {
        self.wall_coefficient_kj_per_mol
    }

    /// V(r) (kJ/mol) and −dV/dr (kJ/mol/nm, positive when repulsive); both 0 from the cutoff on.
    pub fn energy_and_force(&self, r_nm: f64) -> (f64, f64) {
        if r_nm >= self.cutoff_nm {
            (0.0, 0.0)
        } else if r_nm >= self.wall_nm {
            (
                self.buckingham.energy_kj_per_mol(r_nm) - self.shift_kj_per_mol,
                -self.buckingham.derivative_kj_per_mol_nm(r_nm),
            )
        } else {
            let d = self.wall_coefficient_kj_per_mol;
            let s12 = (self.wall_nm / r_nm).powi(12);
            (
                self.wall_value_kj_per_mol + d * (s12 - 1.0),
                12.0 * d * s12 / r_nm,
            )
        }
    }
}

/// The Buckingham part of BKS silica with the Vollmayr truncation and our short-distance wall,
/// over every Si–O and O–O pair within the cutoff (Si–Si has none).
#[derive(Clone, Debug, PartialEq)]
pub struct BksShortRange {
    /// The species of every atom of the system, in system order.
    pub species: Vec<BksSpecies>,
    pub silicon_oxygen: RepairedBuckingham,
    pub oxygen_oxygen: RepairedBuckingham,
}

impl BksShortRange {
    /// The thesis's annealing potential: BKS parameters, cutoff 5.5 Å, walls at 1.2 Å (Si–O) and
    /// 1.6 Å (O–O).
    pub fn vollmayr(species: Vec<BksSpecies>) -> Self {
        let pair = |buckingham, wall_nm| {
            RepairedBuckingham::new(buckingham, BKS_CUTOFF_NM, wall_nm)
                .expect("BKS is repulsive at its wall distances")
        };
        Self {
            species,
            silicon_oxygen: pair(Buckingham::bks_si_o(), BKS_SI_O_WALL_NM),
            oxygen_oxygen: pair(Buckingham::bks_o_o(), BKS_O_O_WALL_NM),
        }
    }

    /// The BKS charge of every atom, for the system's Coulomb term.
    pub fn charges_e(&self) -> Vec<f64> {
        self.species.iter().map(|s| s.charge_e()).collect()
    }

    /// The largest cutoff of the pairs, nm.
    pub fn cutoff_nm(&self) -> f64 {
        self.silicon_oxygen
            .cutoff_nm()
            .max(self.oxygen_oxygen.cutoff_nm())
    }

    fn pair(&self, a: BksSpecies, b: BksSpecies) -> Option<&RepairedBuckingham> {
        match (a, b) {
            (BksSpecies::Silicon, BksSpecies::Silicon) => None,
            (BksSpecies::Oxygen, BksSpecies::Oxygen) => Some(&self.oxygen_oxygen),
            _ => Some(&self.silicon_oxygen),
        }
    }

    /// Checks the term against a system of `n_atoms` atoms in `box_nm`: one species per atom, a
    /// periodic box of every edge at least twice the cutoff.
    pub fn validate(&self, n_atoms: usize, box_nm: Vec3) -> Result<(), String> {
        if self.species.len() != n_atoms {
            return Err(format!(
                "BKS: {} species for {n_atoms} atoms",
                self.species.len()
            ));
        }
        CellList::new(&[], box_nm, self.cutoff_nm()).map(|_| ())
    }

    /// Adds forces and virial, returns the energy (kJ/mol). Panics if the box fails
    /// [`BksShortRange::validate`].
    pub fn compute(
        &self,
        positions: &[Vec3],
        box_nm: Vec3,
        forces: &mut [Vec3],
        virial: &mut Tensor3,
    ) -> f64 {
        let cells = CellList::new(positions, box_nm, self.cutoff_nm())
            .unwrap_or_else(|e| panic!("BKS pair search: {e}"));
        self.sum_pairs(positions, box_nm, forces, virial, |i, visit| {
            cells.for_each_candidate(positions[i], visit)
        })
    }

    /// [`BksShortRange::compute`] over the pairs of a neighbour list that is current for
    /// `positions` ([`NeighbourList::update`]) and was built with at least this term's cutoff:
    /// the same pairs, fewer candidates. Panics if the list is for another box.
    pub fn compute_listed(
        &self,
        positions: &[Vec3],
        list: &NeighbourList,
        forces: &mut [Vec3],
        virial: &mut Tensor3,
    ) -> f64 {
        self.sum_pairs(positions, list.box_nm(), forces, virial, |i, visit| {
            list.neighbours(i).iter().for_each(|&j| visit(j as usize))
        })
    }

    /// The sum over every pair within the cutoff among the candidates `for_each_candidate(i, _)`
    /// visits for each atom i.
    fn sum_pairs(
        &self,
        positions: &[Vec3],
        box_nm: Vec3,
        forces: &mut [Vec3],
        virial: &mut Tensor3,
        for_each_candidate: impl Fn(usize, &mut dyn FnMut(usize)) + Sync,
    ) -> f64 {
        assert_eq!(self.species.len(), positions.len(), "one species per atom");
        let cutoff = self.cutoff_nm();
        // Each atom sums its own pairs (both orders of every pair, half the energy and virial
        // each), in parallel; the per-atom results are then added serially in atom order, so
        // the sum does not depend on the number of threads.
        let per_atom: Vec<(f64, Vec3, Tensor3)> = (0..positions.len())
            .into_par_iter()
            .map(|i| {
                let ri = positions[i];
                let mut energy = 0.0;
                let mut force = [0.0; 3];
                let mut virial = [[0.0; 3]; 3];
                for_each_candidate(i, &mut |j| {
                    if j == i {
                        return;
                    }
                    let Some(pair) = self.pair(self.species[i], self.species[j]) else {
                        return;
                    };
                    let d = minimum_image(sub(ri, positions[j]), box_nm);
                    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    if r2 >= cutoff * cutoff {
                        return;
                    }
                    let r = r2.sqrt();
                    let (e, f) = pair.energy_and_force(r);
                    let f_over_r = f / r;
                    energy += 0.5 * e;
                    for a in 0..3 {
                        let fa = f_over_r * d[a];
                        force[a] += fa;
                        for b in 0..3 {
                            virial[a][b] += 0.5 * fa * d[b];
                        }
                    }
                });
                (energy, force, virial)
            })
            .collect();
        let mut energy = 0.0;
        for (f, (e, atom_force, atom_virial)) in forces.iter_mut().zip(&per_atom) {
            energy += e;
            *f = add(*f, *atom_force);
            add_tensor(virial, atom_virial);
        }
        energy
    }
}
