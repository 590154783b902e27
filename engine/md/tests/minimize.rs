//! Steepest descent untangles overlapping atoms (two waters 0.05 nm apart in the water box) and,
//! with rigid waters, converges to a tight tolerance: the mass-weighted constrained move is a
//! descent direction.

use md::constraints::Constraints;
use md::evaluator::{Electrostatics, ForceEvaluator, ForceSettings};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::minimize::{MinimizeSettings, steepest_descent};
use md::nonbonded::LennardJonesSwitch;
use md::pdb::PdbStructure;

/// The water box preset's system and positions.
fn water_box() -> (md::system::System, Vec<[f64; 3]>) {
    let pdb = PdbStructure::parse(md::structures::WATER_BOX_PDB).unwrap();
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    (system, pdb.positions_nm())
}

/// Double precision, 0.9 nm cutoff, PME on 32³.
fn water_box_evaluator(system: md::system::System) -> (ForceEvaluator, Constraints) {
    let settings = ForceSettings {
        cutoff_nm: 0.9,
        switch: LennardJonesSwitch::Potential { switch_nm: 0.75 },
        pair_buffer_nm: 0.1,
        electrostatics: Electrostatics::Pme {
            grid: [32, 32, 32],
            order: 4,
            ewald_tolerance: 1e-5,
        },
        precision: md::evaluator::Precision::Double,
    };
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    (ForceEvaluator::new(system, settings).unwrap(), constraints)
}

#[test]
fn steepest_descent_removes_an_overlap() {
    let (system, mut positions) = water_box();
    // Move water 1 rigidly so that its oxygen sits 0.05 nm from water 0's oxygen.
    let shift: Vec<f64> = (0..3)
        .map(|a| positions[0][a] + if a == 0 { 0.05 } else { 0.0 } - positions[3][a])
        .collect();
    for position in &mut positions[3..6] {
        for (x, d) in position.iter_mut().zip(&shift) {
            *x += d;
        }
    }
    let (mut evaluator, constraints) = water_box_evaluator(system);
    let report = steepest_descent(
        &mut evaluator,
        &constraints,
        &mut positions,
        &MinimizeSettings {
            force_tolerance: 2000.0,
            max_iterations: 300,
            initial_step_nm: 0.01,
        },
        &|| false,
    )
    .unwrap();
    println!("{report:?}");
    assert!(
        report.initial_energy_kj > 1e6,
        "the overlap is not severe: {report:?}"
    );
    assert!(report.final_energy_kj < -40_000.0, "{report:?}");
    let d: f64 = (0..3)
        .map(|a| (positions[0][a] - positions[3][a]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d > 0.2, "the oxygens are still {d} nm apart");
}

#[test]
fn rigid_waters_minimise_to_a_tight_tolerance() {
    let (system, mut positions) = water_box();
    // Each water moved rigidly by up to 0.03 nm, deterministically.
    for (k, water) in positions.chunks_exact_mut(3).enumerate() {
        let k = k as f64;
        let shift = [(1.3 * k).sin(), (0.7 * k).cos(), (2.1 * k).sin()].map(|x| 0.03 * x);
        for atom in water {
            for a in 0..3 {
                atom[a] += shift[a];
            }
        }
    }
    let (mut evaluator, constraints) = water_box_evaluator(system);
    let report = steepest_descent(
        &mut evaluator,
        &constraints,
        &mut positions,
        &MinimizeSettings {
            force_tolerance: 200.0,
            max_iterations: 2000,
            initial_step_nm: 0.01,
        },
        &|| false,
    )
    .unwrap();
    println!("{report:?}");
    // Moving along the raw forces (before 2026-12-25) stalled here after 23 iterations with
    // the largest raw force at 2,362 kJ/mol/nm, most of it along the rigid O–H bonds.
    assert!(report.converged, "{report:?}");
    assert!(
        report.final_energy_kj < report.initial_energy_kj,
        "{report:?}"
    );
}
