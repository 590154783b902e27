//! The whole evaluator against OpenMM's Reference platform on the FS bilayer, at the reference's
//! settings (PME order 5, 64 × 64 × 96 grid, erfc(α r_c) = 1e-6, switch 1.0 → 1.2 nm).

mod common;

use common::*;
use md::evaluator::{
    Electrostatics, Evaluation, ForceEvaluator, ForceGroup, ForceSettings, Precision,
};
use md::nonbonded::LennardJonesSwitch;
use md::system_xml::read_system_xml;

#[test]
fn every_group_and_the_total_match_openmm() {
    let system =
        read_system_xml(&reference_dir().join("fs_system_openmm.xml.gz"), 1 << 30).unwrap();
    let positions = read_npy("fs_positions.npy");
    let n = positions.len();
    let settings = ForceSettings {
        cutoff_nm: 1.2,
        switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
        pair_buffer_nm: 0.0,
        electrostatics: Electrostatics::Pme {
            grid: [64, 64, 96],
            order: 5,
            ewald_tolerance: 1e-6,
        },
        precision: Precision::Double,
    };
    let mut evaluator = ForceEvaluator::new(system, settings).unwrap();
    assert!((evaluator.ewald_alpha_per_nm() - 2.882425614399584).abs() < 1e-9);
    let mut out = Evaluation::new(n);
    let start = std::time::Instant::now();
    evaluator
        .evaluate(&positions, &ForceGroup::ALL, &mut out)
        .unwrap();
    println!(
        "one full evaluation: {:.2} s",
        start.elapsed().as_secs_f64()
    );
    let e = out.energies;
    let pairs = [
        ("bond", e.bond),
        ("urey_bradley", e.urey_bradley),
        ("angle", e.angle),
        ("dihedral", e.dihedral),
        ("improper", e.improper),
        ("coulomb_direct", e.coulomb_direct()),
        ("coulomb_reciprocal", e.coulomb_reciprocal()),
        ("lj", e.lennard_jones),
        ("lj14", e.lennard_jones_14),
        ("total", e.total()),
    ];
    for (name, energy) in pairs {
        let reference = reference_energy(name);
        println!(
            "{name:>18}: {energy:.6} vs {reference:.6} (Δ {:+.2e} kJ/mol)",
            energy - reference
        );
        assert!((energy - reference).abs() < 0.02, "{name}");
    }
    let reference_forces = read_npy("fs_forces.npy");
    let force_rms = rms(&reference_forces);
    let error = max_error(&out.forces, &reference_forces);
    println!(
        "max per-atom force error {error:.3e} kJ/mol/nm = {:.2e} × RMS {force_rms:.1}",
        error / force_rms
    );
    assert!(error < 1e-4 * force_rms);
}
