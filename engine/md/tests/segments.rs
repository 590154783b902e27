//! External terms replaced between two steps (md.run's segments, as a NAMD config changes its
//! restraints between `run` commands) on the TIP3P water box: the new restraints refer to the
//! positions of the step they start at (no energy there), a dynamic selection starts anew, the
//! run goes on bit for bit as one resumed at that step with the new terms, and a bad term is
//! refused with nothing replaced. A 0.9 nm cutoff keeps the runs short.

use std::sync::Arc;

use md::constraints::Constraints;
use md::evaluator::{Electrostatics, ForceEvaluator, ForceSettings, Precision};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::integrator::{Dynamics, DynamicsState, IntegratorSettings, Thermostat};
use md::nonbonded::LennardJonesSwitch;
use md::pdb::PdbStructure;
use md::restraints::{ConstantForce, PositionRestraints, Reselection};
use md::selection::Selection;
use md::velocities::maxwell_boltzmann;

/// The water oxygens in the slab below 10 Å, wrapped into the box.
const SLAB: &str = "water and name O and z < 10";

fn settings(box_nm: [f64; 3]) -> ForceSettings {
    ForceSettings {
        cutoff_nm: 0.9,
        switch: LennardJonesSwitch::Potential { switch_nm: 0.75 },
        pair_buffer_nm: 0.1,
        electrostatics: Electrostatics::Pme {
            grid: md::pme::grid_for_spacing(box_nm, 0.1),
            order: 4,
            ewald_tolerance: 1e-5,
        },
        precision: Precision::Mixed,
    }
}

struct Setup {
    pdb: Arc<PdbStructure>,
    evaluator: ForceEvaluator,
    constraints: Constraints,
    integrator: IntegratorSettings,
    start: DynamicsState,
}

/// The free water box at 303 K (no external term), 2 fs steps with PME every 2.
fn water_box() -> Setup {
    let pdb = Arc::new(PdbStructure::parse(md::structures::WATER_BOX_PDB).unwrap());
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let positions = pdb.positions_nm();
    let velocities =
        maxwell_boltzmann(&system.masses_amu, &positions, &constraints, 303.0, 1).unwrap();
    Setup {
        evaluator: ForceEvaluator::new(system.clone(), settings(system.box_nm)).unwrap(),
        pdb,
        constraints,
        integrator: IntegratorSettings {
            dt_ps: 0.002,
            thermostat: Thermostat::Langevin {
                temperature_k: 303.0,
                friction_per_ps: 5.0,
            },
            short_range_every: 1,
            long_range_every: 2,
            remove_com_every: 0,
            seed: 5,
        },
        start: DynamicsState {
            step: 0,
            positions_nm: positions,
            velocities_nm_per_ps: velocities,
        },
    }
}

/// The second segment's terms at `dynamics`' positions: the slab's oxygens restrained there
/// at 1,000 kJ/mol/nm², and pushed down by 0.4 kcal/mol/Å, chosen anew every 3 steps.
fn second_segment(
    pdb: &Arc<PdbStructure>,
    dynamics: &Dynamics,
) -> (
    Vec<PositionRestraints>,
    Vec<ConstantForce>,
    Vec<Reselection>,
) {
    let slab = Selection::parse(SLAB).unwrap();
    let atoms = slab.atoms_in_box(pdb, &dynamics.state.positions_nm, dynamics.box_nm());
    let restraint =
        PositionRestraints::at_current_positions(atoms, &dynamics.state.positions_nm, 1e3);
    let pull = ConstantForce {
        atoms: vec![],
        force_kj_per_mol_nm: [0.0, 0.0, -0.4 * 41.84],
    };
    let reselection = Reselection::new(0, slab, pdb.clone(), 3);
    (vec![restraint], vec![pull], vec![reselection])
}

#[test]
fn replaced_terms_start_at_the_step_and_continue_as_a_resumed_run() {
    let Setup {
        pdb,
        evaluator,
        constraints,
        integrator,
        start,
    } = water_box();
    let mut straight = Dynamics::start(evaluator, constraints, integrator, start).unwrap();
    for _ in 0..10 {
        straight.step().unwrap();
    }
    let (restraints, forces, reselections) = second_segment(&pdb, &straight);
    let restrained = restraints[0].atoms.clone();
    assert!(
        (200..500).contains(&restrained.len()),
        "{}",
        restrained.len()
    );
    straight
        .replace_external(restraints.clone(), forces.clone(), reselections.clone())
        .unwrap();
    // At its first step the restraint is at its references; the force pushes the slab now.
    let now = straight.thermodynamic_state();
    assert_eq!(now.energies.restraint, 0.0);
    assert_ne!(now.energies.constant_force, 0.0);
    assert_eq!(straight.evaluator.constant_forces()[0].atoms, restrained);
    assert_eq!(
        straight.evaluator.reselections()[0].entered(),
        restrained.len()
    );
    let state = straight.state.clone();
    let selections = straight.evaluator.reselection_states();
    let reference = straight.evaluator.pair_list_reference().unwrap().to_vec();
    for _ in 0..13 {
        straight.step().unwrap();
    }
    assert!(straight.thermodynamic_state().energies.restraint > 0.0);

    let mut evaluator = ForceEvaluator::new(
        straight.evaluator.system.clone(),
        straight.evaluator.settings,
    )
    .and_then(|e| e.with_external(restraints, forces))
    .and_then(|e| e.with_reselections(reselections))
    .unwrap();
    evaluator.restore_pair_list(&reference).unwrap();
    evaluator.restore_reselections(selections).unwrap();
    let constraints = Constraints::new(&straight.evaluator.system, 1e-10).unwrap();
    let mut resumed = Dynamics::resume(evaluator, constraints, integrator, state).unwrap();
    for _ in 0..13 {
        resumed.step().unwrap();
    }
    assert_eq!(resumed.state, straight.state);
    assert_eq!(
        resumed.evaluator.reselection_states(),
        straight.evaluator.reselection_states()
    );
}

#[test]
fn a_bad_replacement_changes_nothing() {
    let Setup {
        pdb,
        evaluator,
        constraints,
        integrator,
        start,
    } = water_box();
    let mut dynamics = Dynamics::start(evaluator, constraints, integrator, start).unwrap();
    let (restraints, forces, mut reselections) = second_segment(&pdb, &dynamics);
    reselections[0].force = 1;
    let refused = dynamics.replace_external(restraints.clone(), forces.clone(), reselections);
    assert!(refused.unwrap_err().contains("1 constant forces"));
    let mut outside = restraints;
    outside[0].atoms[0] = pdb.atoms.len();
    assert!(dynamics.replace_external(outside, forces, vec![]).is_err());
    assert!(dynamics.evaluator.restraints().is_empty());
    assert!(dynamics.evaluator.constant_forces().is_empty());
}
