//! Time per force group on the FS bilayer (37,001 atoms) at the thesis settings, 1 and 2 threads:
//! `cargo bench -p md --bench forces`.

use std::time::Instant;

use md::evaluator::{Evaluation, ForceEvaluator, ForceGroup, ForceSettings};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::pdb::PdbStructure;

fn main() {
    let pdb = PdbStructure::parse(md::structures::FS_BILAYER_PDB).unwrap();
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    let positions = pdb.positions_nm();
    let settings = ForceSettings::thesis(system.box_nm);
    println!("FS bilayer, {} atoms, {settings:?}", system.n_atoms());
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut evaluator = ForceEvaluator::new(system.clone(), settings).unwrap();
            let mut out = Evaluation::new(system.n_atoms());
            let start = Instant::now();
            evaluator.evaluate(&positions, &[ForceGroup::ShortRange], &mut out).unwrap();
            println!("{threads} thread(s): first short-range evaluation with the pair-list build: {:.1} ms", start.elapsed().as_secs_f64() * 1e3);
            for group in ForceGroup::ALL {
                let repeats = 5;
                let start = Instant::now();
                for _ in 0..repeats {
                    evaluator.evaluate(&positions, &[group], &mut out).unwrap();
                }
                println!(
                    "{threads} thread(s): {group:?}: {:.1} ms",
                    start.elapsed().as_secs_f64() * 1e3 / repeats as f64
                );
            }
        });
    }
}
