//! The whole force field on one configuration: every term's energy, the total forces and the
//! virial, by force group so that multiple time stepping can evaluate the groups at different
//! intervals.
//!
//! The terms are one list, [`ForceTerm::ALL`]: evaluation, the per-term energies and the
//! blow-up diagnosis ([`ForceEvaluator::dominant_term`]) all run over it. Groups (the thesis
//! scheme of section 3.2.1 evaluates them every 1, 2 and 4 fs):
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
use crate::restraints::{ConstantForce, PositionRestraints, Reselection, SelectionState};
use crate::system::System;
use crate::vector::{Tensor3, Vec3, add_tensor, norm, sub};
use crate::verlet_buffer::{self, BufferModel, ListSchedule};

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

/// The terms evaluated together, at one interval of multiple time stepping.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceGroup {
    /// The bonded terms and the external ones: fast, evaluated every step.
    Bonded,
    /// The cutoff pairs and the 1-4 pairs.
    ShortRange,
    /// PME's reciprocal space and its excluded-pair correction.
    LongRange,
}

impl ForceGroup {
    /// Every group, in the order of evaluation.
    pub const ALL: [ForceGroup; 3] = [Self::Bonded, Self::ShortRange, Self::LongRange];
}

/// One term of the force field as the evaluator computes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceTerm {
    /// Harmonic bonds.
    Bonds,
    /// CHARMM's Urey–Bradley 1-3 springs.
    UreyBradley,
    /// Harmonic angles.
    Angles,
    /// Periodic proper dihedrals.
    Dihedrals,
    /// Harmonic impropers.
    Impropers,
    /// Harmonic position restraints.
    PositionRestraints,
    /// Constant external forces.
    ConstantForces,
    /// Lennard-Jones and real-space Coulomb within the cutoff, one pass of the pair kernel.
    ShortRangePairs,
    /// The 1-4 pairs, Lennard-Jones and Coulomb in full.
    Pairs14,
    /// PME's reciprocal sum and self energy.
    ReciprocalSpace,
    /// PME's correction for the excluded pairs.
    ExclusionCorrection,
}

impl ForceTerm {
    /// Every term, in the order their forces and virials are summed.
    pub const ALL: [ForceTerm; 11] = [
        Self::Bonds,
        Self::UreyBradley,
        Self::Angles,
        Self::Dihedrals,
        Self::Impropers,
        Self::PositionRestraints,
        Self::ConstantForces,
        Self::ShortRangePairs,
        Self::Pairs14,
        Self::ReciprocalSpace,
        Self::ExclusionCorrection,
    ];

    /// The term's name (that of its energy in [`EnergyTerms::named`] where it has one energy).
    pub fn name(self) -> &'static str {
        match self {
            Self::Bonds => "bond",
            Self::UreyBradley => "urey_bradley",
            Self::Angles => "angle",
            Self::Dihedrals => "dihedral",
            Self::Impropers => "improper",
            Self::PositionRestraints => "restraint",
            Self::ConstantForces => "constant_force",
            Self::ShortRangePairs => "short_range_pairs",
            Self::Pairs14 => "pairs_14",
            Self::ReciprocalSpace => "coulomb_reciprocal",
            Self::ExclusionCorrection => "coulomb_exclusion_correction",
        }
    }

    /// The group the term is evaluated with.
    pub fn group(self) -> ForceGroup {
        match self {
            Self::Bonds
            | Self::UreyBradley
            | Self::Angles
            | Self::Dihedrals
            | Self::Impropers
            | Self::PositionRestraints
            | Self::ConstantForces => ForceGroup::Bonded,
            Self::ShortRangePairs | Self::Pairs14 => ForceGroup::ShortRange,
            Self::ReciprocalSpace | Self::ExclusionCorrection => ForceGroup::LongRange,
        }
    }

    /// The names of the term's Lennard-Jones and Coulomb parts, for the terms that have both: the
    /// blow-up diagnosis tells them apart (overlapping atoms show up as Lennard-Jones, collapsing
    /// charges as Coulomb).
    pub fn lennard_jones_and_coulomb(self) -> Option<[&'static str; 2]> {
        match self {
            Self::ShortRangePairs => Some(["lennard_jones", "coulomb_real_space"]),
            Self::Pairs14 => Some(["lennard_jones_14", "coulomb_14"]),
            _ => None,
        }
    }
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

/// The steps of a scheduled pair list: the step of the coming evaluations (set by the
/// dynamics, [`ForceEvaluator::set_step`]) and those of the last build and prune.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct ListClock {
    step: Option<u64>,
    /// None: built by an evaluation without a step (a minimiser's), rebuilt at the first step.
    built: Option<u64>,
    pruned: u64,
}

/// What continues a scheduled pair list bit for bit after the build positions
/// ([`ForceEvaluator::pair_list_reference`]): the steps of its build and prune and the positions
/// it was pruned from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairListSchedule {
    pub built_step: Option<u64>,
    pub pruned_step: u64,
    pub pruned_from: Option<Vec<Vec3>>,
}

/// The parameterised system with its pair list, PME grids and scratch space.
pub struct ForceEvaluator {
    pub system: System,
    pub settings: ForceSettings,
    exclusions: ExclusionTable,
    pair_list: Option<PairList>,
    /// When the list is built and pruned ([`ForceEvaluator::set_pair_list_schedule`]); without
    /// one it is rebuilt once an atom has moved half the buffer, and misses no pair.
    schedule: Option<ListSchedule>,
    list_clock: ListClock,
    pairs: CutoffPairs,
    pme: Option<ReciprocalPme>,
    alpha_per_nm: f64,
    pair_list_builds: usize,
    restraints: Vec<PositionRestraints>,
    constant_forces: Vec<ConstantForce>,
    /// The constant forces whose atoms are chosen anew during a run.
    reselections: Vec<Reselection>,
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
                let z_cutoff = alpha * settings.cutoff_nm;
                if settings.precision == Precision::Mixed
                    && z_cutoff > crate::pair_kernels::EWALD_FORCE_FIT_MAX_Z
                {
                    return Err(format!(
                        "Ewald tolerance {ewald_tolerance} puts α r_c = {z_cutoff:.2} beyond {}, \
                         the range of the mixed-precision Ewald force: use a tolerance of at \
                         least 1e-14 or double precision",
                        crate::pair_kernels::EWALD_FORCE_FIT_MAX_Z
                    ));
                }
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
            schedule: None,
            list_clock: ListClock::default(),
            pme,
            alpha_per_nm,
            pair_list_builds: 0,
            restraints: Vec::new(),
            constant_forces: Vec::new(),
            reselections: Vec::new(),
        })
    }

    /// Adds position restraints and constant forces (evaluated with the bonded group).
    pub fn with_external(
        mut self,
        restraints: Vec<PositionRestraints>,
        constant_forces: Vec<ConstantForce>,
    ) -> Result<Self, String> {
        validate_external(self.system.n_atoms(), &restraints, &constant_forces)?;
        self.restraints = restraints;
        self.constant_forces = constant_forces;
        Ok(self)
    }

    /// Makes constant forces added with [`ForceEvaluator::with_external`] dynamic: each
    /// [`Reselection`] chooses its force's atoms anew on its interval
    /// ([`ForceEvaluator::reselect_due`]); at most one per force.
    pub fn with_reselections(mut self, reselections: Vec<Reselection>) -> Result<Self, String> {
        let forces = self.constant_forces.len();
        validate_reselections(self.system.n_atoms(), forces, &reselections)?;
        self.reselections = reselections;
        Ok(self)
    }

    /// Replaces every external term between two steps (the next segment of a run, as a NAMD
    /// config changes its restraints between `run` commands): the restraints, the constant
    /// forces and their dynamic selections, which then choose their atoms at `positions_nm` in
    /// the current box with no atom entered before ([`ForceEvaluator::start_reselections`]).
    /// Checked as [`ForceEvaluator::with_external`] and [`ForceEvaluator::with_reselections`]
    /// check; on an error nothing is replaced. The caller evaluates the forces anew
    /// ([`crate::integrator::Dynamics::replace_external`]).
    pub fn replace_external(
        &mut self,
        restraints: Vec<PositionRestraints>,
        constant_forces: Vec<ConstantForce>,
        reselections: Vec<Reselection>,
        positions_nm: &[Vec3],
    ) -> Result<(), String> {
        let n = self.system.n_atoms();
        validate_external(n, &restraints, &constant_forces)?;
        validate_reselections(n, constant_forces.len(), &reselections)?;
        self.restraints = restraints;
        self.constant_forces = constant_forces;
        self.reselections = reselections;
        self.start_reselections(positions_nm);
        Ok(())
    }

    /// The dynamic selections added with [`ForceEvaluator::with_reselections`].
    pub fn reselections(&self) -> &[Reselection] {
        &self.reselections
    }

    /// A run's start: every dynamic force's atoms chosen at `positions_nm` in the current box,
    /// the atoms entered before forgotten.
    pub fn start_reselections(&mut self, positions_nm: &[Vec3]) {
        for r in &mut self.reselections {
            r.forget_entries();
        }
        self.reselect(positions_nm, |_| true);
    }

    /// The dynamic forces due at `step` choose their atoms at `positions_nm` (the positions of
    /// that step) in the current box; the dynamics call it before evaluating the step's forces.
    pub fn reselect_due(&mut self, step: u64, positions_nm: &[Vec3]) {
        self.reselect(positions_nm, |r| r.is_due(step));
    }

    fn reselect(&mut self, positions_nm: &[Vec3], due: impl Fn(&Reselection) -> bool) {
        let box_nm = self.system.box_nm;
        for r in self.reselections.iter_mut().filter(|r| due(r)) {
            r.choose(&mut self.constant_forces[r.force], positions_nm, box_nm);
        }
    }

    /// Each dynamic selection's state, in the order of [`ForceEvaluator::reselections`]: what a
    /// checkpoint keeps so that a resumed run pushes the same atoms.
    pub fn reselection_states(&self) -> Vec<SelectionState> {
        (self.reselections.iter())
            .map(|r| r.state(&self.constant_forces[r.force]))
            .collect()
    }

    /// Puts back the states of [`ForceEvaluator::reselection_states`].
    pub fn restore_reselections(&mut self, states: Vec<SelectionState>) -> Result<(), String> {
        if states.len() != self.reselections.len() {
            return Err(format!(
                "{} dynamic selection states for {} dynamic selections",
                states.len(),
                self.reselections.len()
            ));
        }
        for (r, state) in self.reselections.iter_mut().zip(states) {
            r.restore(&mut self.constant_forces[r.force], state)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    pub fn ewald_alpha_per_nm(&self) -> f64 {
        self.alpha_per_nm
    }

    /// The position restraints added with [`ForceEvaluator::with_external`].
    pub fn restraints(&self) -> &[PositionRestraints] {
        &self.restraints
    }

    /// The constant forces added with [`ForceEvaluator::with_external`].
    pub fn constant_forces(&self) -> &[ConstantForce] {
        &self.constant_forces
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

    /// Builds and prunes the pair list on `schedule` from now on: at the steps the dynamics
    /// give ([`ForceEvaluator::set_step`]) it is built every `outer_every_steps` steps to the
    /// outer radius, with whole tile rows, and pruned to the inner radius every
    /// `prune_every_steps`; pairs that come within the cutoff before the next build or prune are
    /// missed, at the energy drift the schedule was chosen for ([`crate::verlet_buffer`]).
    /// Evaluations without a step keep the list exact (rebuilt or re-pruned once an atom has
    /// moved half a buffer). Double precision (the reference arithmetic, whose per-atom lists
    /// hold exactly the pairs within r_list) refuses a schedule.
    pub fn set_pair_list_schedule(&mut self, schedule: ListSchedule) -> Result<(), String> {
        if self.settings.precision == Precision::Double {
            return Err(
                "a scheduled pair list needs mixed precision; double precision keeps the exact list"
                    .into(),
            );
        }
        let rc = self.settings.cutoff_nm;
        if !(schedule.inner_radius_nm >= rc && schedule.outer_radius_nm >= schedule.inner_radius_nm)
            || schedule.prune_every_steps == 0
            || schedule.outer_every_steps == 0
        {
            return Err(format!(
                "pair-list schedule {schedule:?} does not fit the cutoff {rc} nm"
            ));
        }
        self.schedule = Some(schedule);
        self.pair_list = None;
        Ok(())
    }

    /// The schedule of [`ForceEvaluator::set_pair_list_schedule`], if any.
    pub fn pair_list_schedule(&self) -> Option<ListSchedule> {
        self.schedule
    }

    /// The Verlet-buffer model of this system at `temperature_k` and time step `dt_ps`, the
    /// density from `positions`: what [`ListSchedule::choose`] needs.
    pub fn buffer_model(&self, positions: &[Vec3], temperature_k: f64, dt_ps: f64) -> BufferModel {
        let cutoff = verlet_buffer::CutoffModel {
            cutoff_nm: self.settings.cutoff_nm,
            switch: self.settings.switch,
            ewald_alpha_per_nm: self.pme.as_ref().map(|_| self.alpha_per_nm),
        };
        BufferModel::new(&self.system, positions, temperature_k, dt_ps, cutoff)
    }

    /// The step of the evaluations that follow (the dynamics call this before each): a
    /// scheduled pair list is built and pruned by it.
    pub fn set_step(&mut self, step: u64) {
        self.list_clock.step = Some(step);
    }

    /// The steps and prune positions of a scheduled list, for a checkpoint (None without a
    /// schedule or before the first build).
    pub fn pair_list_schedule_state(&self) -> Option<PairListSchedule> {
        let list = self.pair_list.as_ref()?;
        self.schedule?;
        Some(PairListSchedule {
            built_step: self.list_clock.built,
            pruned_step: self.list_clock.pruned,
            pruned_from: list.pruned_from().map(<[_]>::to_vec),
        })
    }

    /// Restores a scheduled list as a checkpoint left it: built from `reference`
    /// ([`ForceEvaluator::restore_pair_list`]), then pruned from the stored positions.
    pub fn restore_pair_list_schedule(
        &mut self,
        reference: &[Vec3],
        state: &PairListSchedule,
    ) -> Result<(), String> {
        let schedule = self
            .schedule
            .ok_or("the checkpoint's pair list was scheduled; this run's is not")?;
        self.restore_pair_list(reference)?;
        if let (Some(from), Some(list)) = (&state.pruned_from, self.pair_list.as_mut()) {
            if from.len() != reference.len() {
                return Err(format!(
                    "pair-list prune positions: {} for {} atoms",
                    from.len(),
                    reference.len()
                ));
            }
            list.prune(from, self.system.box_nm, schedule.inner_radius_nm);
        }
        self.list_clock.built = state.built_step;
        self.list_clock.pruned = state.pruned_step;
        Ok(())
    }

    /// The pairs within the cutoff at `positions` that the pair list of the last short-range
    /// evaluation lacks (a scheduled list's missed pairs; none for the exact list), and their
    /// Lennard-Jones plus real-space Coulomb energy in double precision, kJ/mol: a diagnostic
    /// for benchmarks and tests (it builds an exact list, so it is slow). None before a list
    /// exists.
    pub fn missed_pairs(&self, positions: &[Vec3]) -> Option<Result<(usize, f64), String>> {
        let list = self.pair_list.as_ref()?;
        let exact = match PairList::build(
            positions,
            self.system.box_nm,
            self.settings.cutoff_nm,
            0.0,
            &self.exclusions,
        ) {
            Ok(exact) => exact,
            Err(e) => return Some(Err(e)),
        };
        let listed = list.distinct_atom_pairs();
        let settings = nonbonded::CutoffSettings {
            cutoff_nm: self.settings.cutoff_nm,
            switch: self.settings.switch,
            ewald_alpha_per_nm: self.alpha_per_nm,
        };
        let two_alpha_over_sqrt_pi = 2.0 * self.alpha_per_nm / std::f64::consts::PI.sqrt();
        let (mut count, mut energy) = (0, 0.0);
        for [i, j] in exact.distinct_atom_pairs() {
            if listed.binary_search(&[i, j]).is_ok() {
                continue;
            }
            let d =
                crate::pairlist::minimum_image(sub(positions[i], positions[j]), self.system.box_nm);
            let r2 = crate::vector::dot(d, d);
            if r2 >= settings.cutoff_nm * settings.cutoff_nm {
                continue;
            }
            let charge_product = crate::units::COULOMB_KJ_NM_PER_MOL_E2
                * self.system.charges_e[i]
                * self.system.charges_e[j];
            let pair = nonbonded::cutoff_pair(
                self.system.lennard_jones.pair(i, j),
                charge_product,
                r2,
                &settings,
                two_alpha_over_sqrt_pi,
            );
            count += 1;
            energy += pair.lennard_jones_energy + pair.coulomb_energy;
        }
        Some(Ok((count, energy)))
    }

    /// The pair list's buffer beyond the cutoff: the schedule's outer one, or the settings'.
    fn list_buffer_nm(&self) -> f64 {
        match self.schedule {
            Some(schedule) => schedule.outer_radius_nm - self.settings.cutoff_nm,
            None => self.settings.pair_buffer_nm,
        }
    }

    /// Builds, prunes or keeps the pair list before a short-range evaluation at `positions`.
    fn refresh_pair_list(&mut self, positions: &[Vec3]) -> Result<(), String> {
        let Some(list) = &self.pair_list else {
            return self.build_pair_list(positions);
        };
        let clock = self.list_clock;
        match (self.schedule, clock.step) {
            (Some(schedule), Some(step)) => {
                let expired = clock
                    .built
                    .is_none_or(|built| step < built || step >= built + schedule.outer_every_steps);
                if expired {
                    self.build_pair_list(positions)
                } else {
                    if schedule.prunes() && step >= clock.pruned + schedule.prune_every_steps {
                        self.prune_pair_list(positions, schedule, step);
                    }
                    Ok(())
                }
            }
            (Some(schedule), None) => {
                let inner_buffer = schedule.inner_radius_nm - self.settings.cutoff_nm;
                if list.needs_rebuild(positions) {
                    self.build_pair_list(positions)
                } else {
                    if list.needs_prune(positions, inner_buffer) {
                        self.prune_pair_list(positions, schedule, clock.pruned);
                    }
                    Ok(())
                }
            }
            (None, _) if list.needs_rebuild(positions) => self.build_pair_list(positions),
            (None, _) => Ok(()),
        }
    }

    fn prune_pair_list(&mut self, positions: &[Vec3], schedule: ListSchedule, step: u64) {
        if let Some(list) = self.pair_list.as_mut() {
            list.prune(positions, self.system.box_nm, schedule.inner_radius_nm);
            self.list_clock.pruned = step;
        }
    }

    /// (Re)builds the pair list in place (it keeps its buffers from one build to the next);
    /// double precision needs its per-atom lists too. A scheduled list is built with whole
    /// rows to the outer radius and pruned at once.
    fn build_pair_list(&mut self, positions: &[Vec3]) -> Result<(), String> {
        let atom_lists = self.settings.precision == Precision::Double;
        let buffer = self.list_buffer_nm();
        let list = self
            .pair_list
            .get_or_insert_with(|| PairList::new(atom_lists));
        let built = list.set_row_masks(self.schedule.is_some()).and_then(|()| {
            list.rebuild(
                positions,
                self.system.box_nm,
                self.settings.cutoff_nm,
                buffer,
                &self.exclusions,
            )
        });
        if built.is_err() {
            self.pair_list = None;
            return built;
        }
        self.pair_list_builds += 1;
        self.list_clock.built = self.list_clock.step;
        if let Some(schedule) = self.schedule.filter(ListSchedule::prunes) {
            self.prune_pair_list(positions, schedule, self.list_clock.step.unwrap_or(0));
        }
        Ok(())
    }

    /// Which term of `group` puts the largest force on `atom`, and that force's magnitude
    /// (kJ/mol/nm; NaN counts as infinite): the diagnosis of a blow-up, so it may be slow. The
    /// short-range terms are those of the pair list of the last evaluation.
    pub fn dominant_term(
        &mut self,
        positions: &[Vec3],
        group: ForceGroup,
        atom: usize,
    ) -> Option<(&'static str, f64)> {
        self.forces_on_atom(positions, group, atom)
            .into_iter()
            .map(|(name, force)| {
                let magnitude = norm(force);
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

    /// The force on `atom` of each term of `group` alone, by name; a term with Lennard-Jones and
    /// Coulomb parts gives each (Lennard-Jones: the term without charges; Coulomb: the rest).
    fn forces_on_atom(
        &mut self,
        positions: &[Vec3],
        group: ForceGroup,
        atom: usize,
    ) -> Vec<(&'static str, Vec3)> {
        let mut found = Vec::new();
        for term in ForceTerm::ALL.into_iter().filter(|t| t.group() == group) {
            let force = self.term_forces(term, positions)[atom];
            match term.lennard_jones_and_coulomb() {
                None => found.push((term.name(), force)),
                Some([lennard_jones, coulomb]) => {
                    let uncharged = uncharged(&self.system);
                    let charged = std::mem::replace(&mut self.system, uncharged);
                    let lennard_jones_force = self.term_forces(term, positions)[atom];
                    self.system = charged;
                    found.push((lennard_jones, lennard_jones_force));
                    found.push((coulomb, sub(force, lennard_jones_force)));
                }
            }
        }
        found
    }

    /// The forces of `term` alone.
    fn term_forces(&mut self, term: ForceTerm, positions: &[Vec3]) -> Vec<Vec3> {
        let mut forces = vec![[0.0; 3]; positions.len()];
        self.compute_term(
            term,
            positions,
            &mut forces,
            &mut [[0.0; 3]; 3],
            &mut EnergyTerms::default(),
            false,
        );
        forces
    }

    /// Evaluates the given groups into `out` (cleared first).
    pub fn evaluate(
        &mut self,
        positions: &[Vec3],
        groups: &[ForceGroup],
        out: &mut Evaluation,
    ) -> Result<(), String> {
        self.evaluate_with(positions, groups, out, true)
    }

    /// As [`ForceEvaluator::evaluate`], the same forces and virial to the bit, but the energies
    /// of the cutoff pairs are not summed (left at zero): the steps between energy reports.
    pub fn evaluate_forces(
        &mut self,
        positions: &[Vec3],
        groups: &[ForceGroup],
        out: &mut Evaluation,
    ) -> Result<(), String> {
        self.evaluate_with(positions, groups, out, false)
    }

    fn evaluate_with(
        &mut self,
        positions: &[Vec3],
        groups: &[ForceGroup],
        out: &mut Evaluation,
        energies: bool,
    ) -> Result<(), String> {
        out.clear();
        if groups.contains(&ForceGroup::ShortRange) {
            self.refresh_pair_list(positions)?;
        }
        for term in ForceTerm::ALL {
            if groups.contains(&term.group()) {
                self.compute_term(
                    term,
                    positions,
                    &mut out.forces,
                    &mut out.virial,
                    &mut out.energies,
                    energies,
                );
            }
        }
        Ok(())
    }

    /// The forces, virial and energies of `term` alone into `out` (cleared first), the pair list
    /// built or refreshed as [`ForceEvaluator::evaluate`] would: a term-by-term view for checks
    /// (the pressure profile's global identity is tested term by term against it). Between steps
    /// of a run it may rebuild the list earlier than the run would, which in mixed precision
    /// changes the summation order of later steps: a diagnostic, not part of dynamics.
    pub fn evaluate_term(
        &mut self,
        term: ForceTerm,
        positions: &[Vec3],
        out: &mut Evaluation,
    ) -> Result<(), String> {
        out.clear();
        if term.group() == ForceGroup::ShortRange {
            self.refresh_pair_list(positions)?;
        }
        self.compute_term(
            term,
            positions,
            &mut out.forces,
            &mut out.virial,
            &mut out.energies,
            true,
        );
        Ok(())
    }

    /// Adds the forces and virial of `term`, and its energies to their entries of `energies`
    /// (which must start at zero). A term that does not apply adds nothing: the cutoff pairs
    /// before a pair list is built, PME's terms in a system without charges. Without
    /// `pair_energies` the cutoff pairs and the excluded-pair correction add their forces and
    /// virial only.
    fn compute_term(
        &mut self,
        term: ForceTerm,
        positions: &[Vec3],
        forces: &mut [Vec3],
        virial: &mut Tensor3,
        energies: &mut EnergyTerms,
        pair_energies: bool,
    ) {
        let s = &self.system;
        let (f, w, e) = (forces, virial, energies);
        match term {
            ForceTerm::Bonds => {
                e.bond = bonded::harmonic_bonds(&s.bonds, positions, s.box_nm, f, w)
            }
            ForceTerm::UreyBradley => {
                e.urey_bradley = bonded::harmonic_bonds(&s.urey_bradley, positions, s.box_nm, f, w);
            }
            ForceTerm::Angles => e.angle = bonded::harmonic_angles(&s.angles, positions, f, w),
            ForceTerm::Dihedrals => {
                e.dihedral = bonded::periodic_torsions(&s.torsions, positions, f, w);
            }
            ForceTerm::Impropers => {
                e.improper = bonded::harmonic_impropers(&s.impropers, positions, f, w);
            }
            ForceTerm::PositionRestraints => {
                for r in &self.restraints {
                    e.restraint += r.compute(positions, s.box_nm, f, w);
                }
            }
            ForceTerm::ConstantForces => {
                for c in &self.constant_forces {
                    e.constant_force += c.compute(positions, s.box_nm, f, w);
                }
            }
            ForceTerm::ShortRangePairs => {
                if let Some(list) = &self.pair_list {
                    if pair_energies {
                        let pair = self.pairs.compute(list, s, positions, f, w);
                        e.lennard_jones = pair.lennard_jones;
                        e.coulomb_real_space = pair.coulomb_real_space;
                    } else {
                        self.pairs.compute_forces(list, s, positions, f, w);
                    }
                }
            }
            ForceTerm::Pairs14 => {
                let p14 = nonbonded::pairs14(&s.pairs14, positions, s.box_nm, f, w);
                e.lennard_jones_14 = p14.lennard_jones;
                e.coulomb_14 = p14.coulomb;
            }
            ForceTerm::ReciprocalSpace => {
                if let Some(pme) = self.pme.as_mut() {
                    let mut recip_virial = [[0.0; 3]; 3];
                    e.coulomb_reciprocal_sum =
                        pme.compute(positions, &s.charges_e, f, &mut recip_virial);
                    add_tensor(w, &recip_virial);
                    e.coulomb_self = pme::self_energy_kj(&s.charges_e, self.alpha_per_nm);
                }
            }
            ForceTerm::ExclusionCorrection => {
                if self.pme.is_some() {
                    e.coulomb_exclusion_correction = nonbonded::exclusion_correction_with(
                        &s.exclusions,
                        self.alpha_per_nm,
                        &s.charges_e,
                        positions,
                        s.box_nm,
                        pair_energies,
                        f,
                        w,
                    );
                }
            }
        }
    }
}

/// What a box change replaces: the box and the pair list built in it, kept so that a rejected
/// barostat trial puts them back exactly ([`ForceEvaluator::restore_box`]).
pub struct ReplacedBox {
    box_nm: Vec3,
    pair_list: Option<PairList>,
    list_clock: ListClock,
}

/// Box changes (a barostat's trials).
impl ForceEvaluator {
    /// Changes the periodic box: the system's edges (which the bonded terms, the exclusion
    /// correction and the pair kernels' shift vectors read at each evaluation), PME's wave
    /// vectors and influence function ([`ReciprocalPme::set_box`], the grid kept), and the pair
    /// list, whose cluster images belong to the old box: it is set aside and the next
    /// short-range evaluation builds one anew. Refuses a box narrower than two pair-list radii
    /// along any axis (the list's own check) and leaves everything as it was.
    pub fn set_box(&mut self, box_nm: Vec3) -> Result<ReplacedBox, String> {
        let r_list = self.settings.cutoff_nm + self.list_buffer_nm();
        if let Some(a) = (0..3).find(|&a| box_nm[a].is_nan() || box_nm[a] < 2.0 * r_list) {
            return Err(format!(
                "box edge {} = {} nm is shorter than twice the pair-list radius {r_list} nm",
                ["x", "y", "z"][a],
                box_nm[a]
            ));
        }
        if let Some(pme) = self.pme.as_mut() {
            pme.set_box(box_nm)?;
        }
        let replaced = ReplacedBox {
            box_nm: self.system.box_nm,
            pair_list: self.pair_list.take(),
            list_clock: self.list_clock,
        };
        self.system.box_nm = box_nm;
        Ok(replaced)
    }

    /// Puts back the box and pair list that [`ForceEvaluator::set_box`] replaced: evaluations
    /// then give the bits they gave before the change.
    pub fn restore_box(&mut self, replaced: ReplacedBox) {
        if let Some(pme) = self.pme.as_mut() {
            pme.set_box(replaced.box_nm)
                .expect("the box PME had before is valid");
        }
        self.system.box_nm = replaced.box_nm;
        self.pair_list = replaced.pair_list;
        self.list_clock = ListClock {
            step: self.list_clock.step,
            ..replaced.list_clock
        };
    }
}

/// Checks restraints and constant forces against a system of `n_atoms` atoms.
fn validate_external(
    n_atoms: usize,
    restraints: &[PositionRestraints],
    constant_forces: &[ConstantForce],
) -> Result<(), String> {
    for r in restraints {
        r.validate(n_atoms).map_err(|e| e.to_string())?;
    }
    for f in constant_forces {
        f.validate(n_atoms).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Checks dynamic selections against `n_forces` constant forces: at most one per force.
fn validate_reselections(
    n_atoms: usize,
    n_forces: usize,
    reselections: &[Reselection],
) -> Result<(), String> {
    for (k, r) in reselections.iter().enumerate() {
        r.validate(n_atoms, n_forces).map_err(|e| e.to_string())?;
        if reselections[..k]
            .iter()
            .any(|earlier| earlier.force == r.force)
        {
            return Err(format!(
                "constant force {} has two dynamic selections",
                r.force
            ));
        }
    }
    Ok(())
}

/// The system with every charge switched off, the 1-4 charge products included: what is left of
/// a term is its Lennard-Jones part.
fn uncharged(system: &System) -> System {
    let mut uncharged = system.clone();
    uncharged.charges_e.fill(0.0);
    for pair in &mut uncharged.pairs14 {
        pair.charge_product_e2 = 0.0;
    }
    uncharged
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;
    use crate::forcefield::{BuildOptions, ForceField, build_system};
    use crate::pdb::{PdbStructure, Residue};
    use crate::structures::FS_BILAYER_PDB;

    /// The first lipid of the FS bilayer and the waters within 0.8 nm of its nitrogen, in the
    /// bilayer's box.
    fn lipid_in_water() -> (System, Vec<Vec3>) {
        let bilayer = PdbStructure::parse(FS_BILAYER_PDB).unwrap();
        let nitrogen = bilayer.atoms[0].position_nm;
        let near = |r: &Residue| {
            let d = sub(bilayer.atoms[r.atoms.start].position_nm, nitrogen);
            norm(d) < 0.8
        };
        let mut pdb = PdbStructure {
            atoms: Vec::new(),
            residues: Vec::new(),
            box_nm: bilayer.box_nm,
            bonds: Vec::new(),
        };
        let mut index = HashMap::new();
        for (i, residue) in bilayer.residues.iter().enumerate() {
            if i == 0 || residue.name == "HOH" && near(residue) {
                let start = pdb.atoms.len();
                for atom in residue.atoms.clone() {
                    index.insert(atom, pdb.atoms.len());
                    pdb.atoms.push(bilayer.atoms[atom].clone());
                }
                pdb.residues.push(Residue {
                    atoms: start..pdb.atoms.len(),
                    ..residue.clone()
                });
            }
        }
        pdb.bonds = (bilayer.bonds.iter())
            .filter_map(|[i, j]| Some([*index.get(i)?, *index.get(j)?]))
            .collect();
        let system = build_system(
            &pdb,
            &ForceField::charmm36_dmpc_tip3p(),
            &BuildOptions::default(),
        )
        .unwrap();
        (system, pdb.positions_nm())
    }

    /// The lipid in water with PME, restraints on three atoms (one 0.05 nm off its reference) and
    /// `pull` on atom 3: a small system with every term.
    fn evaluator(pull: Vec3) -> (ForceEvaluator, Vec<Vec3>) {
        let (system, positions) = lipid_in_water();
        let settings = ForceSettings {
            precision: Precision::Double,
            ..ForceSettings::thesis(system.box_nm)
        };
        let mut restraints =
            PositionRestraints::at_current_positions(vec![0, 5, 40], &positions, 5e3);
        restraints.reference_nm[1][2] += 0.05;
        let pull = ConstantForce {
            atoms: vec![3],
            force_kj_per_mol_nm: pull,
        };
        let evaluator = ForceEvaluator::new(system, settings)
            .unwrap()
            .with_external(vec![restraints], vec![pull])
            .unwrap();
        (evaluator, positions)
    }

    #[test]
    fn the_terms_one_by_one_make_the_evaluation() {
        let (mut evaluator, positions) = evaluator([10.0, -3.0, 2.5]);
        let n = positions.len();
        let mut total = Evaluation::new(n);
        evaluator
            .evaluate(&positions, &ForceGroup::ALL, &mut total)
            .unwrap();
        let mut energies = EnergyTerms::default();
        let mut forces = vec![[0.0; 3]; n];
        for term in ForceTerm::ALL {
            let mut own = EnergyTerms::default();
            let mut term_forces = vec![[0.0; 3]; n];
            evaluator.compute_term(
                term,
                &positions,
                &mut term_forces,
                &mut [[0.0; 3]; 3],
                &mut own,
                true,
            );
            assert_ne!(own, EnergyTerms::default(), "{term:?} has an energy");
            energies += own;
            for (f, g) in forces.iter_mut().zip(&term_forces) {
                *f = std::array::from_fn(|a| f[a] + g[a]);
            }
        }
        // Each term sets its own entries only, so their sum is the evaluation's, bit for bit.
        assert_eq!(energies, total.energies);
        let scale = total.forces.iter().map(|&f| norm(f)).fold(0.0, f64::max);
        for (f, g) in forces.iter().zip(&total.forces) {
            assert!(norm(sub(*f, *g)) < 1e-12 * scale);
        }
    }

    #[test]
    fn the_diagnosis_considers_every_term_of_the_group() {
        let (mut evaluator, positions) = evaluator([10.0, -3.0, 2.5]);
        let mut out = Evaluation::new(positions.len());
        evaluator
            .evaluate(&positions, &ForceGroup::ALL, &mut out)
            .unwrap();
        let diagnosed = |term: ForceTerm| match term.lennard_jones_and_coulomb() {
            Some(parts) => parts.to_vec(),
            None => vec![term.name()],
        };
        let unique = |mut names: Vec<&str>| {
            names.sort_unstable();
            names.windows(2).all(|w| w[0] != w[1])
        };
        assert!(unique(ForceTerm::ALL.map(ForceTerm::name).to_vec()));
        assert!(unique(
            ForceTerm::ALL.into_iter().flat_map(diagnosed).collect()
        ));
        for group in ForceGroup::ALL {
            let considered: Vec<_> = (evaluator.forces_on_atom(&positions, group, 3).iter())
                .map(|&(name, _)| name)
                .collect();
            let of_group: Vec<_> = (ForceTerm::ALL.into_iter())
                .filter(|t| t.group() == group)
                .flat_map(diagnosed)
                .collect();
            assert_eq!(considered, of_group, "{group:?}");
        }
    }

    #[test]
    fn a_huge_constant_force_is_named() {
        let (mut evaluator, positions) = evaluator([0.0, 0.0, 1e7]);
        let (term, force) = evaluator
            .dominant_term(&positions, ForceGroup::Bonded, 3)
            .unwrap();
        assert_eq!(term, "constant_force");
        assert_eq!(force, 1e7);
    }
}
