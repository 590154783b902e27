//! A constant force on a dynamic selection (the steered drain of thesis section 3.3.3) on the
//! TIP3P water box: the atoms are chosen at the start and anew at every multiple of the
//! interval, from the positions of that step wrapped into the box, and kept in between; the
//! atoms entered accumulate; the pressure profile's constant-force term is that of the atoms
//! pushed now; a run resumed from the evaluator's selection states continues bit for bit. A
//! 0.9 nm cutoff keeps the runs short.

use std::sync::Arc;

use md::constraints::Constraints;
use md::evaluator::{Electrostatics, ForceEvaluator, ForceSettings, Precision};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::integrator::{BAR_PER_KJ_MOL_NM3, Dynamics, DynamicsState, IntegratorSettings, Thermostat};
use md::nonbonded::LennardJonesSwitch;
use md::pdb::PdbStructure;
use md::pressure_profile::{LocalPressure, ProfileTerm};
use md::restraints::{ConstantForce, Reselection};
use md::selection::Selection;
use md::velocities::maxwell_boltzmann;

/// The water oxygens in the slab below 10 Å (the box spans [0, 32.6 Å) once wrapped).
const SLAB: &str = "water and name O and z < 10";
/// Steps between choices.
const EVERY: u64 = 5;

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

/// The water box with a downward force of 0.4 kcal/mol/Å (16.7 kJ/mol/nm) on the slab's
/// oxygens, chosen every [`EVERY`] steps: the evaluator, constraints and integrator settings of
/// the run, and its start at 303 K.
fn drain() -> (
    ForceEvaluator,
    Constraints,
    IntegratorSettings,
    DynamicsState,
) {
    let pdb = Arc::new(PdbStructure::parse(md::structures::WATER_BOX_PDB).unwrap());
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let pull = ConstantForce {
        atoms: vec![],
        force_kj_per_mol_nm: [0.0, 0.0, -0.4 * 41.84],
    };
    let positions = pdb.positions_nm();
    let velocities =
        maxwell_boltzmann(&system.masses_amu, &positions, &constraints, 303.0, 1).unwrap();
    let start = DynamicsState {
        step: 0,
        positions_nm: positions,
        velocities_nm_per_ps: velocities,
    };
    let reselection = Reselection::new(0, Selection::parse(SLAB).unwrap(), pdb, EVERY);
    let evaluator = ForceEvaluator::new(system.clone(), settings(system.box_nm))
        .and_then(|e| e.with_external(vec![], vec![pull]))
        .and_then(|e| e.with_reselections(vec![reselection]))
        .unwrap();
    let integrator = IntegratorSettings {
        dt_ps: 0.002,
        thermostat: Thermostat::Langevin {
            temperature_k: 303.0,
            friction_per_ps: 5.0,
        },
        short_range_every: 1,
        long_range_every: 2,
        remove_com_every: 0,
        seed: 5,
    };
    (evaluator, constraints, integrator, start)
}

fn started() -> Dynamics {
    let (evaluator, constraints, integrator, start) = drain();
    Dynamics::start(evaluator, constraints, integrator, start).unwrap()
}

/// The slab's oxygens at the dynamics' current positions, wrapped into the box.
fn in_slab(dynamics: &Dynamics) -> Vec<usize> {
    let pdb = &dynamics.evaluator.reselections()[0].structure;
    Selection::parse(SLAB).unwrap().atoms_in_box(
        pdb,
        &dynamics.state.positions_nm,
        dynamics.box_nm(),
    )
}

fn pushed(dynamics: &Dynamics) -> &[usize] {
    &dynamics.evaluator.constant_forces()[0].atoms
}

#[test]
fn the_atoms_are_those_in_the_region_at_each_reselect_step() {
    let mut dynamics = started();
    let first = in_slab(&dynamics);
    assert!(
        (200..500).contains(&first.len()),
        "{} oxygens below 10 Å",
        first.len()
    );
    assert_eq!(pushed(&dynamics), first);
    assert_eq!(dynamics.evaluator.reselections()[0].entered(), first.len());
    dynamics.step().unwrap();
    // Every atom shifted up by 5 Å (the forces do not change): the slab holds other waters
    // now, but the force keeps its atoms until the next multiple of the interval.
    for r in &mut dynamics.state.positions_nm {
        r[2] += 0.5;
    }
    while dynamics.state.step < EVERY - 1 {
        dynamics.step().unwrap();
        assert_eq!(pushed(&dynamics), first, "step {}", dynamics.state.step);
    }
    assert_ne!(in_slab(&dynamics), first);
    dynamics.step().unwrap();
    let second = in_slab(&dynamics);
    assert_eq!(pushed(&dynamics), second, "chosen anew at step {EVERY}");
    let union = first
        .iter()
        .chain(&second)
        .collect::<std::collections::BTreeSet<_>>();
    assert!(union.len() > first.len());
    assert_eq!(dynamics.evaluator.reselections()[0].entered(), union.len());
}

#[test]
fn a_resumed_run_pushes_the_same_atoms_to_the_same_bits() {
    let mut straight = started();
    for _ in 0..23 {
        straight.step().unwrap();
    }
    let saved = straight.evaluator.reselection_states();
    assert_eq!(saved.len(), 1);
    assert!(saved[0].entered.len() > saved[0].atoms.len());
    let state = straight.state.clone();
    let reference = straight.evaluator.pair_list_reference().unwrap().to_vec();
    for _ in 0..12 {
        straight.step().unwrap();
    }
    let (mut evaluator, constraints, integrator, _) = drain();
    evaluator.restore_pair_list(&reference).unwrap();
    evaluator.restore_reselections(saved.clone()).unwrap();
    let mut resumed = Dynamics::resume(evaluator, constraints, integrator, state).unwrap();
    assert_eq!(resumed.evaluator.reselection_states(), saved);
    for _ in 0..12 {
        resumed.step().unwrap();
    }
    assert_eq!(resumed.state, straight.state);
    assert_eq!(
        resumed.evaluator.reselection_states(),
        straight.evaluator.reselection_states()
    );
}

#[test]
fn the_pressure_profile_takes_the_atoms_pushed_now() {
    let mut dynamics = started();
    let mut local = LocalPressure::new(&dynamics, 0.2).unwrap();
    for _ in 0..2 * EVERY {
        dynamics.step().unwrap();
    }
    let atoms = in_slab(&dynamics);
    assert_eq!(pushed(&dynamics), atoms);
    let profile = local.compute(&dynamics).unwrap();
    let pull = ConstantForce {
        atoms,
        ..dynamics.evaluator.constant_forces()[0].clone()
    };
    let box_nm = dynamics.box_nm();
    let n = dynamics.state.positions_nm.len();
    let mut virial = [[0.0; 3]; 3];
    pull.compute(
        &dynamics.state.positions_nm,
        box_nm,
        &mut vec![[0.0; 3]; n],
        &mut virial,
    );
    let to_bar = BAR_PER_KJ_MOL_NM3 / (box_nm[0] * box_nm[1] * box_nm[2]);
    let mean = profile.slab_mean_bar(Some(ProfileTerm::ConstantForces));
    let zz = virial[2][2] * to_bar;
    assert!(zz != 0.0);
    assert!(
        (mean[2] - zz).abs() <= 1e-9 * zz.abs(),
        "{mean:?} against {zz}"
    );
}
