//! Particle-steps per second of the CPD kernels on the two-500-cell-aggregate scene (10,000 CPs),
//! on 1 and 2 threads, after a start-up relaxation. Run:
//! `cargo bench -p cpd --bench throughput`.

use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::ModelParameters;
use cpd::scene::{fusion_pair, spherical_aggregate};
use std::time::Instant;

fn never() -> bool {
    false
}

fn main() {
    let pair = fusion_pair(
        &spherical_aggregate(500, 1),
        &spherical_aggregate(500, 2),
        1.0,
    );
    let mut warm = Simulation::new(
        pair,
        ModelParameters::default(),
        IntegratorSettings::default(),
        7,
        0,
    );
    warm.run(3000, &never, 1000).expect("start-up");
    let relaxed = warm.state.clone();
    println!("particles {}", relaxed.len());
    if std::env::var("CPD_PHASES").is_ok() {
        let mut sim = Simulation::new(
            relaxed.clone(),
            ModelParameters::default(),
            IntegratorSettings::default(),
            7,
            3000,
        );
        sim.energies();
        let start = Instant::now();
        for _ in 0..100 {
            std::hint::black_box(sim.energies());
        }
        println!("forces: {:?} per evaluation", start.elapsed() / 100);
        let mut list = cpd::neighbor::VerletList::new(1.5, 0.4);
        let start = Instant::now();
        for _ in 0..20 {
            list.build(&relaxed);
        }
        println!(
            "list build: {:?}; {} neighbours per particle",
            start.elapsed() / 20,
            list.neighbors.len() as f64 / relaxed.len() as f64
        );
        let start = Instant::now();
        sim.run(100, &never, 1000).unwrap();
        println!("step: {:?}", start.elapsed() / 100);
        return;
    }
    for skin in [0.2, 0.3, 0.4, 0.6] {
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let settings = IntegratorSettings {
                skin,
                ..IntegratorSettings::default()
            };
            let (rate, builds) = pool.install(|| {
                let mut sim = Simulation::new(
                    relaxed.clone(),
                    ModelParameters::default(),
                    settings,
                    7,
                    3000,
                );
                sim.run(200, &never, 1000).unwrap();
                let steps = 2000;
                let start = Instant::now();
                sim.run(steps, &never, 1000).unwrap();
                let secs = start.elapsed().as_secs_f64();
                (
                    relaxed.len() as f64 * steps as f64 / secs,
                    sim.neighbour_builds(),
                )
            });
            println!(
                "skin {skin} threads {threads}: {:.2} M particle-steps/s ({builds} list builds)",
                rate / 1e6
            );
        }
    }
}
