//! The whole force field on one configuration: every term's energy, the total forces and the
//! virial, by force group so that multiple time stepping can evaluate the groups at different
//! intervals.
//!
//! Groups (the thesis scheme of section 3.2.1 evaluates them every 1, 2 and 4 fs):
//! - [`ForceGroup::Bonded`]: bonds, Urey–Bradley, angles, dihedrals, impropers, and the external
//!   terms (position restraints, constant forces) added with [`ForceEvaluator::with_external`];
//! - [`ForceGroup::ShortRange`]: cutoff Lennard-Jones, real-space Coulomb, 1-4 pairs;
//! - [`ForceGroup::LongRange`]: PME reciprocal sum, self energy and the excluded-pair correction
//!   (the smooth, slowly varying part of the electrostatics).
//!
//! A system without charges gets no PME at all.

use serde::Serialize;

use crate::bonded;
pub use crate::nonbonded::Precision;
use crate::nonbonded::{self, CutoffPairs, CutoffSettings, LennardJonesSwitch};
use crate::pairlist::{ExclusionTable, PairList};
use crate::pme::{self, PmeSettings, ReciprocalPme};
use crate::restraints::{ConstantForce, PositionRestraints};
use crate::system::System;
use crate::vector::{Tensor3, Vec3, add_tensor};

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Electrostatics {
    /// Smooth PME with the real-space part truncated at the cutoff.
    Pme {
        /// Grid points per axis.
        grid: [usize; 3],
        /// B-spline order (4 or 5 usual).
        order: usize,
        /// erfc(α r_c) = tolerance fixes α (NAMD's PMETolerance convention).
        ewald_tolerance: f64,
    },
    /// No electrostatics (uncharged systems).
    None,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceSettings {
    pub cutoff_nm: f64,
    pub switch: LennardJonesSwitch,
    /// Verlet buffer of the pair list, nm.
    pub pair_buffer_nm: f64,
    pub electrostatics: Electrostatics,
    /// Arithmetic of the cutoff pair sum: [`Precision::Double`] (the default) reproduces OpenMM's
    /// Reference platform, [`Precision::Mixed`] runs f32 SIMD kernels with f64 sums.
    pub precision: Precision,
}

impl ForceSettings {
    /// The thesis's settings (section 3.2.1): 12 Å cutoff, switch from 10 Å, PME with ~1 Å grid
    /// spacing, order 4, tolerance 1e-6; the pair sum in mixed precision, as production MD runs
    /// on OpenMM's CPU platform.
    pub fn thesis(box_nm: Vec3) -> Self {
        Self {
            cutoff_nm: 1.2,
            switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
            pair_buffer_nm: 0.1,
            electrostatics: Electrostatics::Pme {
                grid: pme::grid_for_spacing(box_nm, 0.1),
                order: 4,
                ewald_tolerance: 1e-6,
            },
            precision: Precision::Mixed,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceGroup {
    Bonded,
    ShortRange,
    LongRange,
}

impl ForceGroup {
    pub const ALL: [ForceGroup; 3] = [Self::Bonded, Self::ShortRange, Self::LongRange];
}

/// Energy of every term, kJ/mol. Terms of groups not evaluated are zero.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct EnergyTerms {
    pub bond: f64,
    pub urey_bradley: f64,
    pub angle: f64,
    pub dihedral: f64,
    pub improper: f64,
    pub lennard_jones: f64,
    pub lennard_jones_14: f64,
    pub coulomb_real_space: f64,
    pub coulomb_14: f64,
    pub coulomb_exclusion_correction: f64,
    pub coulomb_reciprocal_sum: f64,
    pub coulomb_self: f64,
    /// Harmonic position restraints.
    pub restraint: f64,
    /// Constant external forces (E = −F·Σr, defined up to a constant).
    pub constant_force: f64,
}

impl std::ops::AddAssign for EnergyTerms {
    fn add_assign(&mut self, other: Self) {
        self.bond += other.bond;
        self.urey_bradley += other.urey_bradley;
        self.angle += other.angle;
        self.dihedral += other.dihedral;
        self.improper += other.improper;
        self.lennard_jones += other.lennard_jones;
        self.lennard_jones_14 += other.lennard_jones_14;
        self.coulomb_real_space += other.coulomb_real_space;
        self.coulomb_14 += other.coulomb_14;
        self.coulomb_exclusion_correction += other.coulomb_exclusion_correction;
        self.coulomb_reciprocal_sum += other.coulomb_reciprocal_sum;
        self.coulomb_self += other.coulomb_self;
        self.restraint += other.restraint;
        self.constant_force += other.constant_force;
    }
}

impl EnergyTerms {
    /// OpenMM's `coulomb_direct` group: real space + exclusion correction + 1-4 Coulomb.
    pub fn coulomb_direct(&self) -> f64 {
        self.coulomb_real_space + self.coulomb_exclusion_correction + self.coulomb_14
    }

    /// OpenMM's `coulomb_reciprocal` group: reciprocal sum + self energy.
    pub fn coulomb_reciprocal(&self) -> f64 {
        self.coulomb_reciprocal_sum + self.coulomb_self
    }

    pub fn total(&self) -> f64 {
        self.named().iter().map(|(_, e)| e).sum()
    }

    /// Every term with its name, in a fixed order.
    pub fn named(&self) -> [(&'static str, f64); 14] {
        [
            ("bond", self.bond),
            ("urey_bradley", self.urey_bradley),
            ("angle", self.angle),
            ("dihedral", self.dihedral),
            ("improper", self.improper),
            ("lennard_jones", self.lennard_jones),
            ("lennard_jones_14", self.lennard_jones_14),
            ("coulomb_real_space", self.coulomb_real_space),
            ("coulomb_14", self.coulomb_14),
            (
                "coulomb_exclusion_correction",
                self.coulomb_exclusion_correction,
            ),
            ("coulomb_reciprocal_sum", self.coulomb_reciprocal_sum),
            ("coulomb_self", self.coulomb_self),
            ("restraint", self.restraint),
            ("constant_force", self.constant_force),
        ]
    }
}

/// Forces (kJ/mol/nm), virial (kJ/mol) and energies of one evaluation.
#[derive(Clone, Debug)]
pub struct Evaluation {
    pub energies: EnergyTerms,
    pub forces: Vec<Vec3>,
    pub virial: Tensor3,
}

impl Evaluation {
    pub fn new(n_atoms: usize) -> Self {
        Self {
            energies: EnergyTerms::default(),
            forces: vec![[0.0; 3]; n_atoms],
            virial: [[0.0; 3]; 3],
        }
    }

    fn clear(&mut self) {
        self.energies = EnergyTerms::default();
        self.forces.iter_mut().for_each(|f| *f = [0.0; 3]);
        self.virial = [[0.0; 3]; 3];
    }
}

/// The parameterised system with its pair list, PME grids and scratch space.
pub struct ForceEvaluator {
    pub system: System,
    pub settings: ForceSettings,
    exclusions: ExclusionTable,
    pair_list: Option<PairList>,
    pairs: CutoffPairs,
    pme: Option<ReciprocalPme>,
    alpha_per_nm: f64,
    pair_list_builds: usize,
    restraints: Vec<PositionRestraints>,
    constant_forces: Vec<ConstantForce>,
}

impl ForceEvaluator {
    pub fn new(system: System, settings: ForceSettings) -> Result<Self, String> {
        let n = system.n_atoms();
        let charged = system.charges_e.iter().any(|&q| q != 0.0);
        let (pme, alpha_per_nm) = match settings.electrostatics {
            Electrostatics::Pme {
                grid,
                order,
                ewald_tolerance,
            } if charged => {
                if !(ewald_tolerance > 0.0 && ewald_tolerance < 1.0) {
                    return Err(format!(
                        "Ewald tolerance {ewald_tolerance} must lie in (0, 1)"
                    ));
                }
                let alpha = pme::ewald_alpha_per_nm(settings.cutoff_nm, ewald_tolerance);
                let pme = ReciprocalPme::new(
                    system.box_nm,
                    PmeSettings {
                        grid,
                        order,
                        alpha_per_nm: alpha,
                    },
                )?;
                (Some(pme), alpha)
            }
            Electrostatics::None if charged => {
                return Err("the system is charged: electrostatics must be PME".into());
            }
            _ => (None, 0.0),
        };
        if let LennardJonesSwitch::Potential { switch_nm } | LennardJonesSwitch::Namd { switch_nm } =
            settings.switch
            && !(switch_nm > 0.0 && switch_nm < settings.cutoff_nm)
        {
            return Err(format!(
                "switch distance {switch_nm} nm must lie between 0 and the cutoff {} nm",
                settings.cutoff_nm
            ));
        }
        let cutoff = CutoffSettings {
            cutoff_nm: settings.cutoff_nm,
            switch: settings.switch,
            ewald_alpha_per_nm: alpha_per_nm,
        };
        Ok(Self {
            exclusions: ExclusionTable::new(n, &system.exclusions),
            pairs: CutoffPairs::with_precision(cutoff, n, settings.precision),
            system,
            settings,
            pair_list: None,
            pme,
            alpha_per_nm,
            pair_list_builds: 0,
            restraints: Vec::new(),
            constant_forces: Vec::new(),
        })
    }

    /// Adds position restraints and constant forces (evaluated with the bonded group).
    pub fn with_external(
        mut self,
        restraints: Vec<PositionRestraints>,
        constant_forces: Vec<ConstantForce>,
    ) -> Result<Self, String> {
        let n = self.system.n_atoms();
        for r in &restraints {
            r.validate(n).map_err(|e| e.to_string())?;
        }
        for f in &constant_forces {
            f.validate(n).map_err(|e| e.to_string())?;
        }
        self.restraints = restraints;
        self.constant_forces = constant_forces;
        Ok(self)
    }

    pub fn ewald_alpha_per_nm(&self) -> f64 {
        self.alpha_per_nm
    }

    /// How many times the pair list has been built.
    pub fn pair_list_builds(&self) -> usize {
        self.pair_list_builds
    }

    /// The positions the pair list was last built from (None before the first short-range
    /// evaluation). In double precision the forces do not depend on them; in mixed precision the
    /// summation order does (clusters are sorted from these positions), so a checkpoint that
    /// stores them and a resume that calls [`ForceEvaluator::restore_pair_list`] continue a
    /// trajectory bitwise.
    pub fn pair_list_reference(&self) -> Option<&[Vec3]> {
        self.pair_list.as_ref().map(PairList::reference_positions)
    }

    /// Builds the pair list from `reference` (positions of an earlier build, see
    /// [`ForceEvaluator::pair_list_reference`]): evaluations then proceed exactly as after that
    /// build, until some atom has moved more than half the buffer from it.
    pub fn restore_pair_list(&mut self, reference: &[Vec3]) -> Result<(), String> {
        if reference.len() != self.system.n_atoms() {
            return Err(format!(
                "pair-list reference has {} positions for {} atoms",
                reference.len(),
                self.system.n_atoms()
            ));
        }
        self.build_pair_list(reference)
    }

    /// (Re)builds the pair list in place (it keeps its buffers from one build to the next);
    /// double precision needs its per-atom lists too.
    fn build_pair_list(&mut self, positions: &[Vec3]) -> Result<(), String> {
        let atom_lists = self.settings.precision == Precision::Double;
        let list = self
            .pair_list
            .get_or_insert_with(|| PairList::new(atom_lists));
        let built = list.rebuild(
            positions,
            self.system.box_nm,
            self.settings.cutoff_nm,
            self.settings.pair_buffer_nm,
            &self.exclusions,
        );
        if built.is_err() {
            self.pair_list = None;
        } else {
            self.pair_list_builds += 1;
        }
        built
    }

    /// Which term of `group` puts the largest force on `atom`, and that force's magnitude
    /// (kJ/mol/nm): the diagnosis of a blow-up, so it may be slow.
    pub fn dominant_term(
        &mut self,
        positions: &[Vec3],
        group: ForceGroup,
        atom: usize,
    ) -> Option<(&'static str, f64)> {
        let n = positions.len();
        let s = self.system.clone();
        let mut terms: Vec<(&'static str, Vec<Vec3>)> = Vec::new();
        let forces_of = |term: &mut dyn FnMut(&mut [Vec3], &mut Tensor3)| {
            let mut f = vec![[0.0; 3]; n];
            let mut w = [[0.0; 3]; 3];
            term(&mut f, &mut w);
            f
        };
        match group {
            ForceGroup::Bonded => {
                terms.push((
                    "bond",
                    forces_of(&mut |f, w| {
                        bonded::harmonic_bonds(&s.bonds, positions, f, w);
                    }),
                ));
                terms.push((
                    "urey_bradley",
                    forces_of(&mut |f, w| {
                        bonded::harmonic_bonds(&s.urey_bradley, positions, f, w);
                    }),
                ));
                terms.push((
                    "angle",
                    forces_of(&mut |f, w| {
                        bonded::harmonic_angles(&s.angles, positions, f, w);
                    }),
                ));
                terms.push((
                    "dihedral",
                    forces_of(&mut |f, w| {
                        bonded::periodic_torsions(&s.torsions, positions, f, w);
                    }),
                ));
                terms.push((
                    "improper",
                    forces_of(&mut |f, w| {
                        bonded::harmonic_impropers(&s.impropers, positions, f, w);
                    }),
                ));
                let restraints = &self.restraints;
                terms.push((
                    "restraint",
                    forces_of(&mut |f, w| {
                        for r in restraints {
                            r.compute(positions, s.box_nm, f, w);
                        }
                    }),
                ));
            }
            ForceGroup::ShortRange => {
                let list = self.pair_list.as_ref()?;
                let uncharged = System {
                    charges_e: vec![0.0; n],
                    ..s.clone()
                };
                let pairs = &mut self.pairs;
                let mut lj = vec![[0.0; 3]; n];
                let mut both = vec![[0.0; 3]; n];
                let mut w = [[0.0; 3]; 3];
                pairs.compute(list, &uncharged, positions, &mut lj, &mut w);
                pairs.compute(list, &s, positions, &mut both, &mut w);
                let coulomb = both
                    .iter()
                    .zip(&lj)
                    .map(|(a, b)| std::array::from_fn(|k| a[k] - b[k]))
                    .collect();
                terms.push(("lennard_jones", lj));
                terms.push(("coulomb_real_space", coulomb));
                terms.push((
                    "pairs_14",
                    forces_of(&mut |f, w| {
                        nonbonded::pairs14(&s.pairs14, positions, f, w);
                    }),
                ));
            }
            ForceGroup::LongRange => {
                if let Some(pme) = self.pme.as_mut() {
                    let mut f = vec![[0.0; 3]; n];
                    let mut w = [[0.0; 3]; 3];
                    pme.compute(positions, &s.charges_e, &mut f, &mut w);
                    terms.push(("coulomb_reciprocal_sum", f));
                }
                let alpha = self.alpha_per_nm;
                terms.push((
                    "coulomb_exclusion_correction",
                    forces_of(&mut |f, w| {
                        nonbonded::exclusion_correction(
                            &s.exclusions,
                            alpha,
                            &s.charges_e,
                            positions,
                            s.box_nm,
                            f,
                            w,
                        );
                    }),
                ));
            }
        }
        terms
            .into_iter()
            .map(|(name, f)| {
                let v = f[atom];
                let magnitude = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                (
                    name,
                    if magnitude.is_nan() {
                        f64::INFINITY
                    } else {
                        magnitude
                    },
                )
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Evaluates the given groups into `out` (cleared first).
    pub fn evaluate(
        &mut self,
        positions: &[Vec3],
        groups: &[ForceGroup],
        out: &mut Evaluation,
    ) -> Result<(), String> {
        out.clear();
        if groups.contains(&ForceGroup::ShortRange)
            && self
                .pair_list
                .as_ref()
                .is_none_or(|list| list.needs_rebuild(positions))
        {
            self.build_pair_list(positions)?;
        }
        let s = &self.system;
        let e = &mut out.energies;
        let (f, w) = (&mut out.forces[..], &mut out.virial);
        if groups.contains(&ForceGroup::Bonded) {
            e.bond = bonded::harmonic_bonds(&s.bonds, positions, f, w);
            e.urey_bradley = bonded::harmonic_bonds(&s.urey_bradley, positions, f, w);
            e.angle = bonded::harmonic_angles(&s.angles, positions, f, w);
            e.dihedral = bonded::periodic_torsions(&s.torsions, positions, f, w);
            e.improper = bonded::harmonic_impropers(&s.impropers, positions, f, w);
            for r in &self.restraints {
                e.restraint += r.compute(positions, s.box_nm, f, w);
            }
            for c in &self.constant_forces {
                e.constant_force += c.compute(positions, s.box_nm, f, w);
            }
        }
        if groups.contains(&ForceGroup::ShortRange) {
            let list = self.pair_list.as_ref().expect("pair list just built");
            let pair = self.pairs.compute(list, s, positions, f, w);
            e.lennard_jones = pair.lennard_jones;
            e.coulomb_real_space = pair.coulomb_real_space;
            let p14 = nonbonded::pairs14(&s.pairs14, positions, f, w);
            e.lennard_jones_14 = p14.lennard_jones;
            e.coulomb_14 = p14.coulomb;
        }
        if groups.contains(&ForceGroup::LongRange)
            && let Some(pme) = self.pme.as_mut()
        {
            let mut recip_virial = [[0.0; 3]; 3];
            e.coulomb_reciprocal_sum = pme.compute(positions, &s.charges_e, f, &mut recip_virial);
            add_tensor(w, &recip_virial);
            e.coulomb_self = pme::self_energy_kj(&s.charges_e, self.alpha_per_nm);
            e.coulomb_exclusion_correction = nonbonded::exclusion_correction(
                &s.exclusions,
                self.alpha_per_nm,
                &s.charges_e,
                positions,
                s.box_nm,
                f,
                w,
            );
        }
        Ok(())
    }
}
