//! Handing a run to other engines: the same model written as a GROMACS deck (topology,
//! coordinates, run parameters, index groups) and as an OpenMM System XML with its run
//! settings, so that a user who outgrows one machine runs exactly this engine's model there.
//!
//! Every term is written with its parameters as this engine uses them (no force-field lookup on
//! the other side), numbers in Rust's shortest round-trip form so that both sides read the same
//! doubles. What cannot be carried over exactly is listed by [`Model::differences`] for the
//! archive's README.

pub mod gromacs;
pub mod molecules;
pub mod openmm;

use crate::evaluator::{Electrostatics, ForceSettings};
use crate::nonbonded::LennardJonesSwitch;
use crate::restraints::{ConstantForce, PositionRestraints};
use crate::system::System;
use crate::vector::Vec3;
use molecules::AtomRestraint;

/// The names GROMACS and OpenMM show for an atom.
#[derive(Clone, Debug, PartialEq)]
pub struct AtomName {
    pub name: String,
    pub residue_name: String,
    pub residue_number: i64,
}

/// How the dynamics integrate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Thermostat {
    /// Langevin dynamics at a temperature and friction (this engine's BAOAB).
    Langevin,
    /// None: velocity Verlet, NVE.
    None,
}

/// The run settings that travel with the model.
#[derive(Clone, Debug, PartialEq)]
pub struct Dynamics {
    pub thermostat: Thermostat,
    pub time_step_ps: f64,
    pub steps: u64,
    pub temperature_k: f64,
    pub friction_per_ps: f64,
    /// Multiple time stepping: short-range pairs every this many steps, PME every
    /// `long_range_every` (a multiple of it).
    pub short_range_every: u64,
    pub long_range_every: u64,
    /// Centre-of-mass motion removed every this many steps (0: never).
    pub remove_com_every: u64,
    pub seed: u64,
    pub report_every_steps: u64,
    /// Trajectory frames every this many steps (0: none) of the atoms in `frame_atoms`.
    pub frame_every_steps: u64,
    pub frame_atoms: Vec<usize>,
}

/// The model as this engine runs it: parameters, coordinates and external terms.
pub struct Model<'a> {
    pub system: &'a System,
    pub names: &'a [AtomName],
    pub positions_nm: &'a [Vec3],
    /// Velocities of a continued run (otherwise the other engine draws them at the temperature).
    pub velocities_nm_per_ps: Option<&'a [Vec3]>,
    pub settings: ForceSettings,
    pub restraints: &'a [PositionRestraints],
    pub constant_forces: &'a [ConstantForce],
    /// Named atom groups (selections) for the index file, 0-based atom indices.
    pub groups: Vec<(String, Vec<usize>)>,
}

/// Why a model cannot be written.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportError(pub String);

impl std::fmt::Display for ExportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ExportError {}

impl Model<'_> {
    /// One restraint per restrained atom with the force constants of every term on it summed
    /// per axis, and the reference positions (the start positions elsewhere). Two terms on one
    /// atom with different references cannot be one GROMACS restraint and are refused.
    pub fn merged_restraints(&self) -> Result<(Vec<AtomRestraint>, Vec<Vec3>), ExportError> {
        let n = self.system.n_atoms();
        let mut k = vec![[0.0; 3]; n];
        let mut reference: Vec<Option<Vec3>> = vec![None; n];
        for term in self.restraints {
            for (&atom, &r0) in term.atoms.iter().zip(&term.reference_nm) {
                if let Some(previous) = reference[atom]
                    && previous != r0
                {
                    return Err(ExportError(format!(
                        "atom {} is restrained to two different reference positions",
                        atom + 1
                    )));
                }
                reference[atom] = Some(r0);
                for (k_axis, restrained) in k[atom].iter_mut().zip(term.axes) {
                    if restrained {
                        *k_axis += term.k_kj_per_mol_nm2;
                    }
                }
            }
        }
        let restraints = (0..n)
            .filter(|&i| reference[i].is_some())
            .map(|atom| AtomRestraint {
                atom,
                k_kj_per_mol_nm2: k[atom],
            })
            .collect();
        let positions = (0..n)
            .map(|i| reference[i].unwrap_or(self.positions_nm[i]))
            .collect();
        Ok((restraints, positions))
    }

    /// Atom labels for the molecule identity: residue and atom names.
    pub fn labels(&self) -> Vec<String> {
        self.names
            .iter()
            .map(|a| format!("{} {}", a.residue_name, a.name))
            .collect()
    }

    /// What the other engines do differently from this one, in sentences for the README.
    pub fn differences(&self, dynamics: &Dynamics) -> Vec<String> {
        let mut notes = Vec::new();
        if let LennardJonesSwitch::Namd { switch_nm } = self.settings.switch {
            notes.push(format!(
                "Lennard-Jones: this run uses NAMD's switch in r² from {switch_nm} nm; neither \
                 GROMACS nor OpenMM has it, so both decks use the potential switch \
                 (1 − 10x³ + 15x⁴ − 6x⁵) over the same range: energies differ between the \
                 switch and the cutoff."
            ));
        }
        if dynamics.thermostat == Thermostat::Langevin {
            notes.push(
                "Thermostat: this engine integrates Langevin dynamics with BAOAB (OpenMM's \
                 LangevinMiddleIntegrator, which the OpenMM script uses, so there the \
                 discretisation is the same); GROMACS's `sd` integrator is a leap-frog Langevin \
                 scheme with the same friction (tau-t = 1/γ) and temperature, equal in \
                 distribution but not step by step."
                    .into(),
            );
        }
        if dynamics.short_range_every > 1 && dynamics.long_range_every > dynamics.short_range_every
        {
            notes.push(format!(
                "Multiple time stepping: this run evaluates bonded terms every step, short-range \
                 pairs every {} and PME every {} steps. OpenMM's MTSLangevinIntegrator does the \
                 same three levels. GROMACS has two levels only: the deck evaluates PME with \
                 the short-range pairs, every {} steps (more often than this run's {}).",
                dynamics.short_range_every,
                dynamics.long_range_every,
                dynamics.short_range_every,
                dynamics.long_range_every
            ));
        }
        if !self.constant_forces.is_empty() {
            notes.push(
                "Constant forces: GROMACS applies a constant force to a pull group's centre of \
                 mass, distributed over its atoms by mass. The deck splits each force's atoms \
                 into groups of equal mass, so every atom feels exactly this run's force; the \
                 pull energy's zero differs from this engine's −F·r. OpenMM's script applies the \
                 force per atom, as here."
                    .into(),
            );
        }
        if let Electrostatics::Pme { order, .. } = self.settings.electrostatics
            && order != 5
        {
            notes.push(format!(
                "PME: this run uses B-splines of order {order}; OpenMM's PME has order 5 only, \
                 so the OpenMM System's reciprocal-space energy differs at the level of PME's \
                 discretisation error (same grid and α). GROMACS gets order {order}."
            ));
        }
        if self.settings.electrostatics == Electrostatics::None {
            notes.push(
                "Electrostatics: none (the system is uncharged); GROMACS gets plain cut-off \
                 Coulomb on zero charges, OpenMM a periodic cutoff."
                    .into(),
            );
        }
        notes.push(
            "Random numbers: the seed is passed on, but each engine draws its own stream: runs \
             agree in distribution, not trajectory by trajectory."
                .into(),
        );
        notes.push(
            "Constraints: GROMACS uses SETTLE for the rigid waters of one block and LINCS for \
             other constraints (order 4, one iteration; order 8, two iterations where other \
             rigid waters make constraint triangles), OpenMM SETTLE and CCMA at its default \
             tolerance 1e-5; this engine SETTLE and SHAKE/RATTLE to its own tolerance."
                .into(),
        );
        notes
    }
}

/// A number as Rust's shortest string that reads back to the same double (both GROMACS's and
/// OpenMM's parsers use strtod, which is exact).
pub(crate) fn exact(x: f64) -> String {
    let s = format!("{x}");
    if s == "-0" { "0".into() } else { s }
}
