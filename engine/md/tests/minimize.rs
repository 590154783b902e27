//! Steepest descent untangles overlapping atoms: two waters 0.05 nm apart in the water box.

use md::constraints::Constraints;
use md::evaluator::{Electrostatics, ForceEvaluator, ForceSettings};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::minimize::{MinimizeSettings, steepest_descent};
use md::nonbonded::LennardJonesSwitch;
use md::pdb::PdbStructure;

#[test]
fn steepest_descent_removes_an_overlap() {
    let pdb = PdbStructure::parse(md::structures::WATER_BOX_PDB).unwrap();
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    let mut positions = pdb.positions_nm();
    // Move water 1 rigidly so that its oxygen sits 0.05 nm from water 0's oxygen.
    let shift: Vec<f64> = (0..3)
        .map(|a| positions[0][a] + if a == 0 { 0.05 } else { 0.0 } - positions[3][a])
        .collect();
    for position in &mut positions[3..6] {
        for (x, d) in position.iter_mut().zip(&shift) {
            *x += d;
        }
    }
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
    let mut evaluator = ForceEvaluator::new(system, settings).unwrap();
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
