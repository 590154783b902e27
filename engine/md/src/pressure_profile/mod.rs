//! The local pressure tensor per slab along z, term by term: the pressure profile behind the
//! thesis's surface tension σ = −∫ (P_∥ − P_⊥) dz (Eq. 3.5, Fig. 3.12), computed through slabs
//! as Gullingsrud & Schulten, Biophys. J. 86, 3496 (2004) do and NAMD's `pressureProfile`
//! implements, with the long-range electrostatics included (below).
//!
//! # What a profile is
//! The box is cut into n slabs of width w = L_z/n along z ([`Slabs`]: n = round(L_z/w_asked),
//! default w_asked = 0.2 nm, the thesis's 2 Å). For every slab k and term t the profile holds
//!
//! ```text
//! P^t_aa(k) = (K^t_aa(k) + W^t_aa(k)) / (L_x L_y w)        (bar; a = x, y, z)
//! ```
//!
//! where K is the kinetic tensor Σ m v_a v_a and W the virial Σ F_a r_a in the engine's
//! convention ([`crate::bonded`]), each split over the slabs along a contour stated below. Every
//! contour conserves the term's total, so the slab sum reproduces the engine's global virial
//! pressure term by term: Σ_k P^t(k) L_x L_y w = (K^t + W^t) · 16.6054 bar nm³ mol/kJ, i.e. the
//! mean over slabs is the global pressure diagonal of
//! [`crate::integrator::ThermodynamicState`] (tested to 1e-9 relative per term).
//!
//! # Terms and contours ([`ProfileTerm`], [`Contour`])
//! - **Kinetic**: m v_a² of each atom in its slab. The full atomic tensor, as the engine's
//!   global pressure uses it: the degrees of freedom removed by the constraints enter through
//!   the constraint virial (for a rigid molecule its centripetal part cancels, in the trace, the
//!   kinetic energy of the atoms' motion relative to each other), not through a rescaled kinetic
//!   term, so the profile's kinetic and constraint terms add up to the global ones. Velocities are the integrator's (half-step ones under Langevin). The
//!   thermostat's friction and noise carry no virial, here as in the engine.
//! - **Pair forces** — cutoff Lennard-Jones with the engine's switch, real-space Coulomb
//!   (erfc), 1-4 pairs, PME's excluded-pair correction, bonds and Urey–Bradley springs:
//!   the Irving–Kirkwood contour (Irving & Kirkwood, J. Chem. Phys. 18, 817 (1950)). A pair's
//!   tensor f ⊗ d is spread along the straight segment between its atoms (the minimum image for
//!   cutoff pairs and exclusions, the positions as stored for 1-4 and bonded pairs, as the
//!   engine computes them) in proportion to the segment's length in each slab. (NAMD spreads a
//!   pair evenly over the slabs it touches; the share by length is the exact IK line integral.)
//! - **Angles, dihedrals**: the bond chain. Because a term's forces sum to zero, Σ_a F_a ⊗ r_a
//!   is exactly Σ_bonds g ⊗ (r_from − r_to) with g the force carried through each bond of the
//!   chain: F_i across i–j and F_k across j–k for an angle i–j–k; F_i, F_i + F_j and −F_l across
//!   i–j, j–k, k–l for a dihedral (the chain of NAMD's pressure profile, which spreads f1·r12,
//!   f2·r23, f3·r34). Each bond's tensor is then spread like an IK pair.
//! - **Impropers** (CHARMM, central atom first): the star of bonds from the central atom i,
//!   F_a across i–a for a = j, k, l (NAMD uses its i–j–k–l chain here too, whose middle
//!   segments are not bonds).
//!
//!   Neither is the central-force decomposition (Vanegas, Torres-Sánchez & Arroyo, J. Chem.
//!   Theory Comput. 10, 691 (2014)), which would rewrite each many-body term as pair forces
//!   between all its atoms; it moves stress by fractions of a bond length and is ill-conditioned
//!   for near-planar impropers. The choice moves stress within a molecule only: the whole-box
//!   integral does not depend on it in any frame (it is the global virial), and the ensemble
//!   average of the integral across a whole interface, from bulk to bulk, does not depend on
//!   the contour (Schofield & Henderson, Proc. R. Soc. Lond. A 379, 231 (1982)).
//! - **Constraints** (SETTLE, SHAKE/RATTLE): the constraint force on each atom, as the
//!   integrator's global virial defines it ([`crate::integrator::Dynamics::constraint_forces`]:
//!   the static part of constraining F h/m plus the centrifugal part of constraining x + v h, from
//!   the latest forces), is written as pair forces λ_k d_k along the constraints of its group
//!   (exact for forces along the bonds, which SETTLE's and SHAKE's are; least squares
//!   otherwise), and λ_k d_k ⊗ d_k is spread along constraint k: Irving–Kirkwood again.
//! - **PME reciprocal space**: the Harasima contour (Harasima, Adv. Chem. Phys. 1, 203 (1958)):
//!   each wave vector's stress shared among the atoms by their share of the structure factor
//!   and put in each atom's slab (the Harasima treatment of the reciprocal sum: Sonne, Jensen &
//!   Brandt, J. Chem. Phys. 122, 124903 (2005) for Ewald; Sega, Fábián & Jedlovszky, J. Chem.
//!   Theory Comput. 12, 4509 (2016) on a mesh; the formula is in `reciprocal`). It uses the
//!   engine's mesh, order and α, so its sum is the engine's reciprocal virial. Its P_zz is not
//!   the IK normal pressure and need not be constant across an interface even on average; the
//!   integral of P_∥ − P_⊥ across a whole interface is, as above, unaffected. The self energy
//!   has no virial.
//! - **Position restraints, constant forces**: each atom's F_a r_a in its slab, r as the engine's
//!   virial takes it (absolute positions; for a restraint the image nearest its reference, the
//!   reference fixed). An external body force has no stress contour; this attribution keeps the
//!   global identity and depends on the coordinate origin exactly as the engine's global
//!   pressure of a restrained system does. A z-only restraint (the SP silica) enters P_zz only.
//!   A constant force on a dynamic selection ([`crate::restraints::Reselection`]) enters with
//!   the atoms it pushes at the profile's step, those its forces of that step act on.
//!
//! Every term is always included (a term the system lacks is zero): the list in [`ProfileTerm`]
//! is the complete force field of [`crate::evaluator::ForceTerm`] plus the kinetic and
//! constraint terms.
//!
//! # Precision and multiple time stepping
//! The profile is computed in f64 at the current positions, every term afresh (a separate
//! path: the engine's forces are not touched). Its pair sum takes the real-space Coulomb force
//! from a cubic-Hermite table of erfc and exp (`ewald_table`, within 4e-12 of them), computes
//! each atom's partners four at a time where AVX2 and FMA exist (`pair_forces`) and puts each
//! pair into the slabs through its two end points in O(1) (`slabs::SegmentSums`). Under [`crate::evaluator::Precision::Mixed`]
//! the engine's reported pressure differs from the profile's slab sum by the mixed kernel's error
//! (about 1e-6 of the pair virial). The constraint term uses the integrator's latest forces, as
//! the reported pressure does; take profiles at steps that are multiples of `long_range_every`,
//! where every force group is fresh, and the slab sum is the reported pressure.
//!
//! Surface tension and its errors are in [`tension`].

mod ewald_table;
mod pair_forces;
mod reciprocal;
mod slabs;
pub mod tension;
mod terms;

use serde::Serialize;

use crate::evaluator::{Electrostatics, ForceTerm};
use crate::integrator::{BAR_PER_KJ_MOL_NM3, Dynamics};
use crate::nonbonded::CutoffSettings;
use crate::pairlist::{ExclusionTable, PairList};
use crate::vector::Vec3;
use ewald_table::EwaldForceTable;
use reciprocal::ReciprocalStress;
pub use slabs::Slabs;

/// The thesis's slab width, 2 Å (section 3.3, Eq. 3.5), nm.
pub const DEFAULT_SLAB_NM: f64 = 0.2;

/// How a term's tensor is shared among the slabs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Contour {
    /// Each atom's share in the slab that holds it (Harasima-like).
    PerAtom,
    /// Each pair's f ⊗ d along the straight segment between its atoms (Irving–Kirkwood).
    IrvingKirkwood,
    /// Σ F ⊗ r rewritten as the forces carried through the term's bonds, each along its bond.
    BondChain,
    /// Arms from the term's central atom to the others, each along its bond.
    Star,
}

/// One term of the profile.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum ProfileTerm {
    Kinetic,
    Bonds,
    UreyBradley,
    Angles,
    Dihedrals,
    Impropers,
    PositionRestraints,
    ConstantForces,
    LennardJones,
    CoulombRealSpace,
    Pairs14,
    Reciprocal,
    ExclusionCorrection,
    Constraints,
}

impl ProfileTerm {
    /// Every term, in the order of [`PressureProfile::terms`].
    pub const ALL: [ProfileTerm; 14] = [
        Self::Kinetic,
        Self::Bonds,
        Self::UreyBradley,
        Self::Angles,
        Self::Dihedrals,
        Self::Impropers,
        Self::PositionRestraints,
        Self::ConstantForces,
        Self::LennardJones,
        Self::CoulombRealSpace,
        Self::Pairs14,
        Self::Reciprocal,
        Self::ExclusionCorrection,
        Self::Constraints,
    ];

    /// The name (that of the engine's energy term where there is one).
    pub fn name(self) -> &'static str {
        match self {
            Self::Kinetic => "kinetic",
            Self::Bonds => "bond",
            Self::UreyBradley => "urey_bradley",
            Self::Angles => "angle",
            Self::Dihedrals => "dihedral",
            Self::Impropers => "improper",
            Self::PositionRestraints => "restraint",
            Self::ConstantForces => "constant_force",
            Self::LennardJones => "lennard_jones",
            Self::CoulombRealSpace => "coulomb_real_space",
            Self::Pairs14 => "pairs_14",
            Self::Reciprocal => "coulomb_reciprocal",
            Self::ExclusionCorrection => "coulomb_exclusion_correction",
            Self::Constraints => "constraints",
        }
    }

    /// The engine's force term this is (part of): None for the kinetic and constraint terms.
    pub fn force_term(self) -> Option<ForceTerm> {
        Some(match self {
            Self::Kinetic | Self::Constraints => return None,
            Self::Bonds => ForceTerm::Bonds,
            Self::UreyBradley => ForceTerm::UreyBradley,
            Self::Angles => ForceTerm::Angles,
            Self::Dihedrals => ForceTerm::Dihedrals,
            Self::Impropers => ForceTerm::Impropers,
            Self::PositionRestraints => ForceTerm::PositionRestraints,
            Self::ConstantForces => ForceTerm::ConstantForces,
            Self::LennardJones | Self::CoulombRealSpace => ForceTerm::ShortRangePairs,
            Self::Pairs14 => ForceTerm::Pairs14,
            Self::Reciprocal => ForceTerm::ReciprocalSpace,
            Self::ExclusionCorrection => ForceTerm::ExclusionCorrection,
        })
    }

    /// The contour the term is shared by (module documentation).
    pub fn contour(self) -> Contour {
        match self {
            Self::Kinetic | Self::PositionRestraints | Self::ConstantForces | Self::Reciprocal => {
                Contour::PerAtom
            }
            Self::Angles | Self::Dihedrals => Contour::BondChain,
            Self::Impropers => Contour::Star,
            Self::Bonds
            | Self::UreyBradley
            | Self::LennardJones
            | Self::CoulombRealSpace
            | Self::Pairs14
            | Self::ExclusionCorrection
            | Self::Constraints => Contour::IrvingKirkwood,
        }
    }
}

/// One term's local pressure: P_xx, P_yy, P_zz per slab, bar.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TermProfile {
    pub term: ProfileTerm,
    pub pressure_bar: Vec<Vec3>,
}

/// The local pressure tensor diagonal per slab of one configuration, term by term.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PressureProfile {
    pub step: u64,
    pub time_ps: f64,
    pub box_nm: Vec3,
    pub slabs: Slabs,
    /// Every term of [`ProfileTerm::ALL`], in that order.
    pub terms: Vec<TermProfile>,
}

impl PressureProfile {
    /// One term's P_xx, P_yy, P_zz per slab, bar.
    pub fn term_bar(&self, term: ProfileTerm) -> &[Vec3] {
        &self.terms[term as usize].pressure_bar
    }

    /// The sum of every term per slab, bar.
    pub fn total_bar(&self) -> Vec<Vec3> {
        let mut total = vec![[0.0; 3]; self.slabs.n];
        for term in &self.terms {
            for (t, p) in total.iter_mut().zip(&term.pressure_bar) {
                for a in 0..3 {
                    t[a] += p[a];
                }
            }
        }
        total
    }

    /// P_∥ − P_⊥ = (P_xx + P_yy)/2 − P_zz per slab, bar.
    pub fn lateral_minus_normal_bar(&self) -> Vec<f64> {
        (self.total_bar().iter())
            .map(|p| 0.5 * (p[0] + p[1]) - p[2])
            .collect()
    }

    /// The mean over slabs of a term's diagonal (of every term with None): its global pressure,
    /// bar.
    pub fn slab_mean_bar(&self, term: Option<ProfileTerm>) -> Vec3 {
        let per_slab = match term {
            Some(term) => self.term_bar(term).to_vec(),
            None => self.total_bar(),
        };
        let n = per_slab.len() as f64;
        std::array::from_fn(|a| per_slab.iter().map(|p| p[a]).sum::<f64>() / n)
    }

    /// Slab centres, nm from the box origin.
    pub fn slab_centres_nm(&self) -> Vec<f64> {
        (0..self.slabs.n).map(|k| self.slabs.centre_nm(k)).collect()
    }
}

/// Computes [`PressureProfile`]s of a running [`Dynamics`]; holds the profile's own pair list
/// (per-atom lists with the engine's buffer, rebuilt once an atom has moved half the buffer),
/// the reciprocal-stress mesh and the constraint groups.
pub struct LocalPressure {
    slab_nm: f64,
    exclusions: ExclusionTable,
    pair_list: PairList,
    /// The box the pair list was built in.
    pair_list_box: Vec3,
    reciprocal: Option<ReciprocalStress>,
    /// The real-space Coulomb force of the pair sum.
    ewald: EwaldForceTable,
    constraint_groups: Vec<Vec<usize>>,
}

impl LocalPressure {
    /// For the system of `dynamics`, slabs about `slab_nm` wide ([`DEFAULT_SLAB_NM`] is the
    /// thesis's).
    pub fn new(dynamics: &Dynamics, slab_nm: f64) -> Result<Self, String> {
        let evaluator = &dynamics.evaluator;
        let system = &evaluator.system;
        Slabs::new(system.box_nm[2], slab_nm)?;
        let alpha = evaluator.ewald_alpha_per_nm();
        let reciprocal = match evaluator.settings.electrostatics {
            Electrostatics::Pme { grid, order, .. } if alpha > 0.0 => {
                Some(ReciprocalStress::new(system.box_nm, grid, order, alpha)?)
            }
            _ => None,
        };
        Ok(Self {
            slab_nm,
            exclusions: ExclusionTable::new(system.n_atoms(), &system.exclusions),
            pair_list: PairList::new(true),
            pair_list_box: [0.0; 3],
            reciprocal,
            ewald: EwaldForceTable::new(alpha, evaluator.settings.cutoff_nm),
            constraint_groups: dynamics.constraints.coupled_groups().collect(),
        })
    }

    /// The profile of the current state of `dynamics`.
    pub fn compute(&mut self, dynamics: &Dynamics) -> Result<PressureProfile, String> {
        let evaluator = &dynamics.evaluator;
        let system = &evaluator.system;
        let box_nm = system.box_nm;
        let positions = &dynamics.state.positions_nm;
        let slabs = Slabs::new(box_nm[2], self.slab_nm)?;
        let mut shares = vec![vec![[0.0; 3]; slabs.n]; ProfileTerm::ALL.len()];
        use ProfileTerm as T;
        terms::kinetic(
            &slabs,
            &mut shares[T::Kinetic as usize],
            &system.masses_amu,
            positions,
            &dynamics.state.velocities_nm_per_ps,
        );
        terms::bonds(
            &slabs,
            &mut shares[T::Bonds as usize],
            &system.bonds,
            positions,
            box_nm,
        );
        terms::bonds(
            &slabs,
            &mut shares[T::UreyBradley as usize],
            &system.urey_bradley,
            positions,
            box_nm,
        );
        terms::angles(
            &slabs,
            &mut shares[T::Angles as usize],
            &system.angles,
            positions,
        );
        terms::dihedrals(
            &slabs,
            &mut shares[T::Dihedrals as usize],
            &system.torsions,
            positions,
        );
        terms::impropers(
            &slabs,
            &mut shares[T::Impropers as usize],
            &system.impropers,
            positions,
        );
        terms::position_restraints(
            &slabs,
            &mut shares[T::PositionRestraints as usize],
            evaluator.restraints(),
            positions,
            box_nm,
        );
        terms::constant_forces(
            &slabs,
            &mut shares[T::ConstantForces as usize],
            evaluator.constant_forces(),
            positions,
            box_nm,
        );
        let settings = &evaluator.settings;
        if self.pair_list_box != box_nm || self.pair_list.needs_rebuild(positions) {
            self.pair_list.rebuild(
                positions,
                box_nm,
                settings.cutoff_nm,
                settings.pair_buffer_nm,
                &self.exclusions,
            )?;
            self.pair_list_box = box_nm;
        }
        let cutoff = CutoffSettings {
            cutoff_nm: settings.cutoff_nm,
            switch: settings.switch,
            ewald_alpha_per_nm: evaluator.ewald_alpha_per_nm(),
        };
        let (lennard_jones, coulomb) = terms::cutoff_pairs(
            &slabs,
            &self.pair_list,
            system,
            &cutoff,
            &self.ewald,
            positions,
        );
        shares[T::LennardJones as usize] = lennard_jones;
        shares[T::CoulombRealSpace as usize] = coulomb;
        terms::pairs14(
            &slabs,
            &mut shares[T::Pairs14 as usize],
            &system.pairs14,
            positions,
            box_nm,
        );
        if let Some(reciprocal) = &mut self.reciprocal {
            let per_atom = reciprocal.per_atom_diagonal(box_nm, positions, &system.charges_e);
            terms::reciprocal(
                &slabs,
                &mut shares[T::Reciprocal as usize],
                &per_atom,
                positions,
            );
            terms::exclusion_correction(
                &slabs,
                &mut shares[T::ExclusionCorrection as usize],
                &system.exclusions,
                evaluator.ewald_alpha_per_nm(),
                &system.charges_e,
                positions,
                box_nm,
            );
        }
        let constraint_forces = dynamics.constraint_forces().map_err(|e| e.to_string())?;
        terms::constraints(
            &slabs,
            &mut shares[T::Constraints as usize],
            &self.constraint_groups,
            &system.constraints,
            positions,
            &constraint_forces,
        )?;
        let slab_volume_nm3 = box_nm[0] * box_nm[1] * slabs.width_nm;
        let terms = (ProfileTerm::ALL.iter())
            .zip(shares)
            .map(|(&term, share)| TermProfile {
                term,
                pressure_bar: (share.iter())
                    .map(|w| w.map(|x| BAR_PER_KJ_MOL_NM3 * x / slab_volume_nm3))
                    .collect(),
            })
            .collect();
        Ok(PressureProfile {
            step: dynamics.state.step,
            time_ps: dynamics.state.step as f64 * dynamics.settings.dt_ps,
            box_nm,
            slabs,
            terms,
        })
    }
}
