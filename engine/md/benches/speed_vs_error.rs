//! Speed against error on the FS bilayer (37,001 atoms): `cargo bench -p md --bench speed_vs_error`.
//!
//! 1. PME grid spacing, B-spline order and Ewald tolerance: the electrostatic energy error and the
//!    largest per-atom force error against a converged PME (order 6 on a 0.4 Å grid, tolerance
//!    1e-10 — the real space then needs the same 1.2 nm cutoff; every setting is compared at its
//!    own α, since the split changes the real-space part too), with the time per evaluation of
//!    the reciprocal part.
//! 2. The time per force group at the thesis settings, for the table of BENCHMARKS.md.
//!
//! Needs ../shared/reference/md (the FS positions and System XML), like the tests.

use std::path::PathBuf;
use std::time::Instant;

use md::evaluator::{Electrostatics, Evaluation, ForceEvaluator, ForceGroup, ForceSettings};
use md::nonbonded::LennardJonesSwitch;
use md::system::System;
use md::system_xml::read_system_xml;
use md::vector::Vec3;

fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/md")
}

fn positions() -> Vec<Vec3> {
    let bytes = std::fs::read(reference_dir().join("fs_positions.npy")).unwrap();
    let flat = npyz::NpyFile::new(&bytes[..])
        .unwrap()
        .into_vec::<f64>()
        .unwrap();
    flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn settings(grid: [usize; 3], order: usize, tolerance: f64) -> ForceSettings {
    ForceSettings {
        cutoff_nm: 1.2,
        switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
        pair_buffer_nm: 0.0,
        electrostatics: Electrostatics::Pme {
            grid,
            order,
            ewald_tolerance: tolerance,
        },
        precision: md::evaluator::Precision::Double,
    }
}

/// Electrostatic energy (every Coulomb term) and forces of the long-range and short-range groups.
fn electrostatics(system: &System, positions: &[Vec3], s: ForceSettings) -> (f64, Vec<Vec3>, f64) {
    let mut evaluator = ForceEvaluator::new(system.clone(), s).unwrap();
    let mut long = Evaluation::new(positions.len());
    let mut short = Evaluation::new(positions.len());
    evaluator
        .evaluate(positions, &[ForceGroup::ShortRange], &mut short)
        .unwrap();
    let start = Instant::now();
    let repeats = 3;
    for _ in 0..repeats {
        evaluator
            .evaluate(positions, &[ForceGroup::LongRange], &mut long)
            .unwrap();
    }
    let seconds = start.elapsed().as_secs_f64() / repeats as f64;
    let e = long.energies;
    let s_e = short.energies;
    let energy = e.coulomb_reciprocal()
        + e.coulomb_exclusion_correction
        + s_e.coulomb_real_space
        + s_e.coulomb_14;
    // Coulomb part of the short-range forces: remove LJ by a run without charges.
    let mut uncharged = Evaluation::new(positions.len());
    let mut neutral = ForceEvaluator::new(
        System {
            charges_e: vec![0.0; system.n_atoms()],
            ..system.clone()
        },
        ForceSettings {
            electrostatics: Electrostatics::None,
            ..s
        },
    )
    .unwrap();
    neutral
        .evaluate(positions, &[ForceGroup::ShortRange], &mut uncharged)
        .unwrap();
    let forces = (0..positions.len())
        .map(|i| {
            std::array::from_fn(|a| long.forces[i][a] + short.forces[i][a] - uncharged.forces[i][a])
        })
        .collect();
    (energy, forces, seconds)
}

fn main() {
    let system =
        read_system_xml(&reference_dir().join("fs_system_openmm.xml.gz"), 1 << 30).unwrap();
    let positions = positions();
    let box_nm = system.box_nm;
    let (converged_energy, converged_forces, _) = electrostatics(
        &system,
        &positions,
        settings(md::pme::grid_for_spacing(box_nm, 0.04), 6, 1e-10),
    );
    let rms = (converged_forces
        .iter()
        .map(|f| f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        .sum::<f64>()
        / positions.len() as f64)
        .sqrt();
    println!(
        "FS bilayer: converged electrostatic energy {converged_energy:.4} kJ/mol, Coulomb force RMS {rms:.1} kJ/mol/nm"
    );
    println!("threads: {}", rayon::current_num_threads());
    println!(
        "| spacing Å | grid | order | tolerance | energy error kJ/mol | max force error / RMS | reciprocal ms |"
    );
    println!("|---|---|---|---|---|---|---|");
    for tolerance in [1e-5, 1e-6] {
        for order in [4, 5] {
            for spacing in [1.2, 1.0, 0.8, 0.6] {
                let grid = md::pme::grid_for_spacing(box_nm, spacing * 0.1);
                let (energy, forces, seconds) =
                    electrostatics(&system, &positions, settings(grid, order, tolerance));
                let worst = forces
                    .iter()
                    .zip(&converged_forces)
                    .map(|(f, g)| {
                        ((f[0] - g[0]).powi(2) + (f[1] - g[1]).powi(2) + (f[2] - g[2]).powi(2))
                            .sqrt()
                    })
                    .fold(0.0, f64::max);
                println!(
                    "| {spacing} | {}×{}×{} | {order} | {tolerance:.0e} | {:+.3} | {:.1e} | {:.1} |",
                    grid[0],
                    grid[1],
                    grid[2],
                    energy - converged_energy,
                    worst / rms,
                    seconds * 1e3
                );
            }
        }
    }
}
