//! External terms: harmonic position restraints and constant (steering) forces.
//!
//! Both act on a list of atoms chosen by the caller, typically with a [`crate::selection`]
//! text, and both follow the engine's term convention (see [`crate::bonded`]): `compute` adds
//! forces (kJ/mol/nm) into `forces`, the virial W_ab = Σ_i F_i,a r_i,b = −∂E/∂ε_ab into
//! `virial`, and returns the energy (kJ/mol).
//!
//! # The virial of an external term
//! A restraint ties atoms to points fixed in space, so its forces do not sum to zero and its
//! virial is not translation invariant: it depends on where the coordinate origin is. We take
//! the **reference positions as fixed** under the homogeneous strain r → (1 + ε) r that defines
//! the virial — they do not scale with the box (GROMACS's `refcoord-scaling = no`). This is
//! what OpenMM's Monte Carlo barostat does with a `CustomExternalForce` restraint whose
//! reference coordinates are per-particle parameters, so a barostat trial move sees, to first
//! order, exactly the energy change this virial predicts. The virial therefore uses the
//! atoms' absolute positions (for a restraint, the periodic image nearest to its reference), and
//! a restrained system's pressure depends on the origin of the box: restrain in z only (the
//! `axes` flags) and couple the barostat in x/y only where that matters, as supported-bilayer
//! setups do.
//!
//! # Dynamic selections
//! A [`Reselection`] chooses a constant force's atoms anew every so many steps from the current
//! positions: the steered drain of thesis section 3.3.3 pushes the waters that are inside the
//! pore region now, not those that were there at the start (grid-steered MD after Wells,
//! Abramkina & Aksimentiev 2007, run there with NAMD tclForces re-evaluating the selection). The
//! engine applies the choice at the step boundary, before the forces of that step are evaluated
//! ([`crate::evaluator::ForceEvaluator::reselect_due`]), so every force of a step acts on one atom
//! set, and a barostat trial, the energies and the pressure profile of that step see the same set.

use std::fmt;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::pdb::PdbStructure;
use crate::selection::Selection;
use crate::units::{KJ_PER_KCAL, NM_PER_ANGSTROM};
use crate::vector::{Tensor3, Vec3};

/// The thesis's position restraints, 20 kcal/mol/Å² (sections 3.2.2 and 3.3.3), as the k of
/// [`PositionRestraints`] (E = ½ k d²), kJ/mol/nm². The thesis ran NAMD, whose harmonic
/// restraints are E = k d² with no ½ (NAMD's `constraints`/`consexp 2`), so its 20 is
/// ½ k here: k = 2 · 20 · 4.184 / 0.1² = 16,736.
pub const THESIS_RESTRAINT_K_KJ_PER_MOL_NM2: f64 =
    2.0 * 20.0 * KJ_PER_KCAL / (NM_PER_ANGSTROM * NM_PER_ANGSTROM);

/// Why a restraint or force cannot be applied to a system.
#[derive(Clone, Debug, PartialEq)]
pub struct RestraintError(pub String);

impl fmt::Display for RestraintError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RestraintError {}

fn check_atoms(atoms: &[usize], n_atoms: usize, what: &str) -> Result<(), RestraintError> {
    if let Some(&bad) = atoms.iter().find(|&&i| i >= n_atoms) {
        return Err(RestraintError(format!(
            "{what}: atom index {bad} is out of range for {n_atoms} atoms"
        )));
    }
    let mut sorted = atoms.to_vec();
    sorted.sort_unstable();
    if let Some(pair) = sorted.windows(2).find(|p| p[0] == p[1]) {
        return Err(RestraintError(format!(
            "{what}: atom {} is listed twice",
            pair[0]
        )));
    }
    Ok(())
}

/// Harmonic position restraints,
/// E = ½ k Σ_i Σ_{a ∈ axes} (r_i,a − r_ref,i,a)²,
/// with k in kJ/mol/nm² (GROMACS's and OpenMM's convention; [`THESIS_RESTRAINT_K_KJ_PER_MOL_NM2`]
/// for the thesis's 20 kcal/mol/Å² in NAMD's E = k d², which is k = 40 kcal/mol/Å² here).
///
/// Only the axes whose flag is set are restrained (`[false, false, true]`: a supported
/// bilayer's silica held in z and free to slide in x and y). The displacement r_i − r_ref,i is
/// minimum-imaged in the box along every periodic axis (box edge > 0), so an atom that crosses a
/// periodic boundary — or is stored wrapped while its reference is not — feels no jump. The
/// reference positions are fixed in space (see the module documentation for the virial).
#[derive(Clone, Debug, PartialEq)]
pub struct PositionRestraints {
    /// Restrained atoms (indices into the system), each listed once.
    pub atoms: Vec<usize>,
    /// Reference position of each restrained atom, nm, in the order of `atoms`.
    pub reference_nm: Vec<Vec3>,
    /// Force constant k, kJ/mol/nm².
    pub k_kj_per_mol_nm2: f64,
    /// Which of x, y, z are restrained.
    pub axes: [bool; 3],
}

impl PositionRestraints {
    /// Restrains `atoms` in all three axes to their current `positions` (one per system atom).
    pub fn at_current_positions(
        atoms: Vec<usize>,
        positions: &[Vec3],
        k_kj_per_mol_nm2: f64,
    ) -> Self {
        let reference_nm = atoms.iter().map(|&i| positions[i]).collect();
        PositionRestraints {
            atoms,
            reference_nm,
            k_kj_per_mol_nm2,
            axes: [true; 3],
        }
    }

    /// The same restraints on the given axes only.
    pub fn with_axes(mut self, axes: [bool; 3]) -> Self {
        self.axes = axes;
        self
    }

    /// Checks the restraints against a system of `n_atoms` atoms: indices in range and distinct,
    /// one finite reference per atom, a finite k ≥ 0.
    pub fn validate(&self, n_atoms: usize) -> Result<(), RestraintError> {
        check_atoms(&self.atoms, n_atoms, "position restraints")?;
        if self.reference_nm.len() != self.atoms.len() {
            return Err(RestraintError(format!(
                "position restraints: {} reference positions for {} atoms",
                self.reference_nm.len(),
                self.atoms.len()
            )));
        }
        if self.reference_nm.iter().flatten().any(|v| !v.is_finite()) {
            return Err(RestraintError(
                "position restraints: a reference position is not finite".into(),
            ));
        }
        if !(self.k_kj_per_mol_nm2.is_finite() && self.k_kj_per_mol_nm2 >= 0.0) {
            return Err(RestraintError(format!(
                "position restraints: k = {} kJ/mol/nm² must be finite and ≥ 0",
                self.k_kj_per_mol_nm2
            )));
        }
        Ok(())
    }

    /// Adds forces and virial, returns the energy (kJ/mol). `box_nm` is the orthorhombic box; an
    /// edge ≤ 0 (or not finite) marks a non-periodic axis, which is not imaged.
    pub fn compute(
        &self,
        positions: &[Vec3],
        box_nm: Vec3,
        forces: &mut [Vec3],
        virial: &mut Tensor3,
    ) -> f64 {
        assert_eq!(
            self.atoms.len(),
            self.reference_nm.len(),
            "one reference position per restrained atom"
        );
        let k = self.k_kj_per_mol_nm2;
        let mut energy = 0.0;
        for (&atom, reference) in self.atoms.iter().zip(&self.reference_nm) {
            // The image of the atom nearest to its reference, along the restrained axes.
            let mut image = positions[atom];
            let mut force = [0.0; 3];
            for a in 0..3 {
                if !self.axes[a] {
                    continue;
                }
                let mut d = image[a] - reference[a];
                let edge = box_nm[a];
                if edge > 0.0 && edge.is_finite() {
                    let shift = edge * (d / edge).round();
                    d -= shift;
                    image[a] -= shift;
                }
                energy += 0.5 * k * d * d;
                force[a] = -k * d;
            }
            forces[atom] = [
                forces[atom][0] + force[0],
                forces[atom][1] + force[1],
                forces[atom][2] + force[2],
            ];
            // Reference fixed: −∂E/∂ε_ab = F_a r_b with r the image nearest the reference.
            for a in 0..3 {
                for b in 0..3 {
                    virial[a][b] += force[a] * image[b];
                }
            }
        }
        energy
    }
}

/// A constant force on every listed atom, E = −F · Σ_i r_i, F in kJ/mol/nm (the steered
/// drain of water through a pore pushes a water selection this way). Each atom feels the whole
/// F; the total force on the selection is n F.
///
/// The energy is defined up to a constant and depends on the positions as stored: it changes by
/// F · L when an atom is wrapped through a periodic boundary of edge L, so it is meaningful
/// (work done, energy conservation) only on unwrapped positions, which the engine keeps (it
/// never wraps single atoms). The forces, and so the dynamics, do not depend on that choice.
/// The virial is W_ab = Σ_i F_a r_i,b on the same positions (the module documentation says why
/// an external term's virial depends on the origin).
#[derive(Clone, Debug, PartialEq)]
pub struct ConstantForce {
    /// Atoms pushed, each listed once.
    pub atoms: Vec<usize>,
    /// The force on each atom, kJ/mol/nm.
    pub force_kj_per_mol_nm: Vec3,
}

impl ConstantForce {
    /// Checks the term against a system of `n_atoms` atoms: indices in range and distinct, a
    /// finite force.
    pub fn validate(&self, n_atoms: usize) -> Result<(), RestraintError> {
        check_atoms(&self.atoms, n_atoms, "constant force")?;
        if self.force_kj_per_mol_nm.iter().any(|v| !v.is_finite()) {
            return Err(RestraintError(
                "constant force: the force is not finite".into(),
            ));
        }
        Ok(())
    }

    /// Adds forces and virial, returns the energy (kJ/mol). The box is not used (the term has no
    /// periodic images); it is an argument so that every external term has one signature.
    pub fn compute(
        &self,
        positions: &[Vec3],
        _box_nm: Vec3,
        forces: &mut [Vec3],
        virial: &mut Tensor3,
    ) -> f64 {
        let f = self.force_kj_per_mol_nm;
        let mut sum = [0.0; 3];
        for &atom in &self.atoms {
            let r = positions[atom];
            for a in 0..3 {
                forces[atom][a] += f[a];
                sum[a] += r[a];
            }
        }
        for a in 0..3 {
            for b in 0..3 {
                virial[a][b] += f[a] * sum[b];
            }
        }
        -(f[0] * sum[0] + f[1] * sum[1] + f[2] * sum[2])
    }
}

/// What a checkpoint keeps of a [`Reselection`]: the atoms selected now and every atom selected
/// since the run started, each sorted.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelectionState {
    pub atoms: Vec<usize>,
    pub entered: Vec<usize>,
}

/// The rule that chooses the atoms of one constant force anew while the dynamics run (module
/// documentation, "Dynamic selections"): at every step that is a multiple of `every_steps` the
/// force's atoms become those `selection` matches with each position wrapped into the box
/// ([`Selection::atoms_in_box`]: the engine keeps unwrapped positions). A choice may be empty:
/// the force then acts on no atom until a later choice finds some. It also records which atoms
/// have ever been chosen since the run started ([`Reselection::entered`]).
#[derive(Clone, Debug)]
pub struct Reselection {
    /// Index of the force among the evaluator's constant forces.
    pub force: usize,
    pub selection: Selection,
    /// The structure the selection's names and residues refer to.
    pub structure: Arc<PdbStructure>,
    /// Steps between choices (at least 1).
    pub every_steps: u64,
    /// Whether each atom has been chosen since the run started.
    entered: Vec<bool>,
    entered_count: usize,
}

impl Reselection {
    pub fn new(
        force: usize,
        selection: Selection,
        structure: Arc<PdbStructure>,
        every_steps: u64,
    ) -> Self {
        let entered = vec![false; structure.atoms.len()];
        Reselection {
            force,
            selection,
            structure,
            every_steps,
            entered,
            entered_count: 0,
        }
    }

    /// Checks the rule against a system of `n_atoms` atoms and `n_forces` constant forces.
    pub fn validate(&self, n_atoms: usize, n_forces: usize) -> Result<(), RestraintError> {
        let what = format!("dynamic selection of constant force {}", self.force);
        if self.force >= n_forces {
            return Err(RestraintError(format!(
                "{what}: there are {n_forces} constant forces"
            )));
        }
        if self.structure.atoms.len() != n_atoms {
            return Err(RestraintError(format!(
                "{what}: its structure has {} atoms, the system {n_atoms}",
                self.structure.atoms.len()
            )));
        }
        if self.every_steps == 0 {
            return Err(RestraintError(format!(
                "{what}: the interval must be at least one step"
            )));
        }
        Ok(())
    }

    /// Whether the atoms are chosen anew at `step`.
    pub fn is_due(&self, step: u64) -> bool {
        step.is_multiple_of(self.every_steps)
    }

    /// Sets `force`'s atoms to the selection at `positions_nm` wrapped into `box_nm`, and
    /// records them as entered.
    pub fn choose(&mut self, force: &mut ConstantForce, positions_nm: &[Vec3], box_nm: Vec3) {
        force.atoms = self
            .selection
            .atoms_in_box(&self.structure, positions_nm, box_nm);
        for &atom in &force.atoms {
            if !self.entered[atom] {
                self.entered[atom] = true;
                self.entered_count += 1;
            }
        }
    }

    /// Forgets the atoms recorded as entered (a run's start).
    pub fn forget_entries(&mut self) {
        self.entered.fill(false);
        self.entered_count = 0;
    }

    /// How many distinct atoms have been chosen since the run started.
    pub fn entered(&self) -> usize {
        self.entered_count
    }

    /// The state of the rule with `force`'s current atoms, for a checkpoint.
    pub fn state(&self, force: &ConstantForce) -> SelectionState {
        SelectionState {
            atoms: force.atoms.clone(),
            entered: (self.entered.iter().enumerate())
                .filter_map(|(i, &e)| e.then_some(i))
                .collect(),
        }
    }

    /// Puts back a checkpoint's state: `force`'s atoms and the atoms entered.
    pub fn restore(
        &mut self,
        force: &mut ConstantForce,
        state: SelectionState,
    ) -> Result<(), RestraintError> {
        let n = self.entered.len();
        check_atoms(&state.atoms, n, "dynamic selection's atoms")?;
        check_atoms(&state.entered, n, "dynamic selection's entered atoms")?;
        self.forget_entries();
        for &atom in &state.entered {
            self.entered[atom] = true;
        }
        self.entered_count = state.entered.len();
        if let Some(&atom) = state.atoms.iter().find(|&&i| !self.entered[i]) {
            return Err(RestraintError(format!(
                "dynamic selection: atom {atom} is selected but not recorded as entered"
            )));
        }
        force.atoms = state.atoms;
        Ok(())
    }
}
