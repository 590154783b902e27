//! Time per force group on the FS bilayer (37,001 atoms) at the thesis settings, 1 and 2 threads,
//! the pair-list build and the cutoff pair sum in both precisions, and the mixed-precision error
//! against double: `cargo bench -p md --bench forces`. With `-- --kernel-only [REPEATS
//! [BUFFER_NM]]` only the mixed-precision pair sum (the fastest kernel, forces only) over a list
//! of radius r_c + BUFFER_NM (default md.run's 0.1), on 1 and 2 threads: the best and the median
//! of REPEATS (default 30) timed calls, and a hash of the forces' bits, to compare kernel
//! variants and list radii.

use std::time::Instant;

use md::evaluator::{Evaluation, ForceEvaluator, ForceGroup, ForceSettings, Precision};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::nonbonded::{CutoffPairs, CutoffSettings, MixedKernel};
use md::pairlist::{ExclusionTable, PairList};
use md::pdb::PdbStructure;
use md::vector::Vec3;

/// Mean wall time of `f` over `repeats` calls after one warm-up call, ms.
fn time_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
    let start = Instant::now();
    for _ in 0..repeats {
        f();
    }
    start.elapsed().as_secs_f64() * 1e3 / repeats as f64
}

/// The mixed-precision pair sum's forces-only time on 1 and 2 threads, best and median of
/// `repeats` calls, with a hash of the forces' bits.
fn time_kernel_only(
    system: &md::system::System,
    list: &PairList,
    positions: &[Vec3],
    cutoff: CutoffSettings,
    repeats: usize,
) {
    use std::hash::{Hash, Hasher};
    let n = system.n_atoms();
    for threads in [1, 2] {
        pool(threads).install(|| {
            let mut pairs = CutoffPairs::with_precision(cutoff, n, Precision::Mixed);
            pairs.set_mixed_kernel(MixedKernel::detect()).unwrap();
            let mut forces = vec![[0.0; 3]; n];
            let mut virial = [[0.0; 3]; 3];
            pairs.compute_forces(list, system, positions, &mut forces, &mut virial);
            let mut times: Vec<f64> = (0..repeats)
                .map(|_| {
                    let start = Instant::now();
                    pairs.compute_forces(list, system, positions, &mut forces, &mut virial);
                    start.elapsed().as_secs_f64() * 1e3
                })
                .collect();
            times.sort_by(f64::total_cmp);
            let mut hasher = std::collections::hash_map::DefaultHasher::new();
            for f in &forces {
                f.map(f64::to_bits).hash(&mut hasher);
            }
            println!(
                "{threads} thread(s): {:?} forces only: best {:.1} ms, median {:.1} ms of {repeats}; forces hash {:016x}",
                MixedKernel::detect(),
                times[0],
                times[repeats / 2],
                hasher.finish()
            );
        });
    }
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

fn rms(forces: &[Vec3]) -> f64 {
    (forces.iter().map(|f| md::vector::dot(*f, *f)).sum::<f64>() / forces.len() as f64).sqrt()
}

fn main() {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.trim());
    let pdb = PdbStructure::parse(md::structures::FS_BILAYER_PDB).unwrap();
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    let positions = pdb.positions_nm();
    let n = system.n_atoms();
    let settings = ForceSettings::thesis(system.box_nm);
    println!("FS bilayer, {n} atoms, {settings:?}");
    let evaluator = ForceEvaluator::new(system.clone(), settings).unwrap();
    let cutoff = CutoffSettings {
        cutoff_nm: settings.cutoff_nm,
        switch: settings.switch,
        ewald_alpha_per_nm: evaluator.ewald_alpha_per_nm(),
    };
    let exclusions = ExclusionTable::new(n, &system.exclusions);
    let list = PairList::build(
        &positions,
        system.box_nm,
        settings.cutoff_nm,
        settings.pair_buffer_nm,
        &exclusions,
    )
    .unwrap();
    println!(
        "pair list: {} pairs within {} nm in {} 8×8 cluster pairs ({:.0}% of the tile slots, \
         {} 8-lane rows), {} clusters",
        list.n_pairs(),
        list.list_radius_nm,
        list.n_cluster_pairs(),
        100.0 * list.n_pairs() as f64 / (64 * list.n_cluster_pairs()) as f64,
        list.n_tile_rows(),
        list.n_clusters()
    );

    // Mixed against double, once.
    let pair_sum = |precision: Precision, kernel: MixedKernel| {
        let mut pairs = CutoffPairs::with_precision(cutoff, n, precision);
        pairs.set_mixed_kernel(kernel).unwrap();
        let mut forces = vec![[0.0; 3]; n];
        let mut virial = [[0.0; 3]; 3];
        let e = pairs.compute(&list, &system, &positions, &mut forces, &mut virial);
        (e, forces, virial)
    };
    let args: Vec<String> = std::env::args().collect();
    if let Some(at) = args.iter().position(|a| a == "--kernel-only") {
        let repeats = args.get(at + 1).and_then(|r| r.parse().ok()).unwrap_or(30);
        // The list radius r_c + buffer: the md.run default 0.1 nm unless given.
        let buffer = args
            .get(at + 2)
            .and_then(|b| b.parse().ok())
            .unwrap_or(settings.pair_buffer_nm);
        let list = PairList::build(
            &positions,
            system.box_nm,
            settings.cutoff_nm,
            buffer,
            &exclusions,
        )
        .unwrap();
        println!(
            "list radius {:.3} nm: {} pairs, {} 8-lane rows",
            list.list_radius_nm,
            list.n_pairs(),
            list.n_tile_rows()
        );
        time_kernel_only(&system, &list, &positions, cutoff, repeats);
        return;
    }
    let (double, f_double, w_double) = pair_sum(Precision::Double, MixedKernel::Portable);
    let force_rms = rms(&f_double);
    let mut kernels = vec![MixedKernel::Portable];
    if MixedKernel::detect() == MixedKernel::Avx2Fma {
        kernels.push(MixedKernel::Avx2Fma);
    }
    for &kernel in &kernels {
        let (mixed, f_mixed, w_mixed) = pair_sum(Precision::Mixed, kernel);
        let errors: Vec<Vec3> = f_mixed
            .iter()
            .zip(&f_double)
            .map(|(a, b)| md::vector::sub(*a, *b))
            .collect();
        let max = errors
            .iter()
            .map(|e| md::vector::norm(*e))
            .fold(0.0, f64::max);
        let trace = |w: &[[f64; 3]; 3]| w[0][0] + w[1][1] + w[2][2];
        println!(
            "mixed ({kernel:?}) − double: LJ {:+.4} kJ/mol (of {:.2}), real-space Coulomb {:+.4} kJ/mol (of {:.2}), \
             force error max {:.2e} RMS {:.2e} × force RMS {force_rms:.1} kJ/mol/nm, virial trace {:+.3} (of {:.1}) kJ/mol",
            mixed.lennard_jones - double.lennard_jones,
            double.lennard_jones,
            mixed.coulomb_real_space - double.coulomb_real_space,
            double.coulomb_real_space,
            max / force_rms,
            rms(&errors) / force_rms,
            trace(&w_mixed) - trace(&w_double),
            trace(&w_double),
        );
    }

    for threads in [1, 2] {
        pool(threads).install(|| {
            for (atom_lists, what) in [
                (false, "cluster pairs (mixed precision)"),
                (true, "cluster pairs + per-atom lists (double precision)"),
            ] {
                let mut list = PairList::new(atom_lists);
                let build = time_ms(5, || {
                    list.rebuild(
                        &positions,
                        system.box_nm,
                        settings.cutoff_nm,
                        settings.pair_buffer_nm,
                        &exclusions,
                    )
                    .unwrap();
                });
                println!("{threads} thread(s): pair-list build, {what}: {build:.1} ms");
            }
            for (precision, kernel, repeats) in [
                (Precision::Double, MixedKernel::Portable, 2),
                (Precision::Mixed, MixedKernel::Portable, 5),
                (Precision::Mixed, MixedKernel::Avx2Fma, 20),
            ] {
                if !kernels.contains(&kernel) {
                    continue;
                }
                let mut pairs = CutoffPairs::with_precision(cutoff, n, precision);
                pairs.set_mixed_kernel(kernel).unwrap();
                let mut forces = vec![[0.0; 3]; n];
                let mut virial = [[0.0; 3]; 3];
                let ms = time_ms(repeats, || {
                    pairs.compute(&list, &system, &positions, &mut forces, &mut virial);
                });
                let path = match precision {
                    Precision::Double => String::new(),
                    Precision::Mixed => format!(" ({kernel:?})"),
                };
                println!(
                    "{threads} thread(s): LJ + real-space Coulomb, {precision:?}{path}: {ms:.1} ms"
                );
                let forces_only_ms = time_ms(repeats, || {
                    pairs.compute_forces(&list, &system, &positions, &mut forces, &mut virial);
                });
                println!(
                    "{threads} thread(s): LJ + real-space Coulomb, {precision:?}{path}, forces only \
                     (the steps between energy reports): {forces_only_ms:.1} ms"
                );
            }
            for precision in [Precision::Double, Precision::Mixed] {
                let settings = ForceSettings {
                    precision,
                    ..settings
                };
                let mut evaluator = ForceEvaluator::new(system.clone(), settings).unwrap();
                let mut out = Evaluation::new(n);
                let start = Instant::now();
                evaluator
                    .evaluate(&positions, &[ForceGroup::ShortRange], &mut out)
                    .unwrap();
                println!(
                    "{threads} thread(s), evaluator {precision:?}: first short-range evaluation with the pair-list build: {:.1} ms",
                    start.elapsed().as_secs_f64() * 1e3
                );
                for group in ForceGroup::ALL {
                    let repeats = if precision == Precision::Double && group == ForceGroup::ShortRange {
                        2
                    } else {
                        5
                    };
                    let ms = time_ms(repeats, || {
                        evaluator.evaluate(&positions, &[group], &mut out).unwrap();
                    });
                    println!("{threads} thread(s), evaluator {precision:?}: {group:?}: {ms:.1} ms");
                }
            }
        });
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.trim());
}
