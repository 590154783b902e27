//! Particle-steps per second of the CPD kernels on the two-500-cell-aggregate scene (10,000 CPs),
//! on 1 and 2 threads, in both precisions and at several skins, after a start-up relaxation. Run:
//! `cargo bench -p cpd --bench throughput [-- --scene-out FILE --skins 0.4,0.6]`.
//!
//! `--scene-out FILE` writes the relaxed scene as `x,y,z,cell` (the `positions.csv` format that
//! `bench/lammps/cpd_lammps.py` reads), so LAMMPS can time the very same configuration.

use common::{never, relaxed_pair};
use cpd::forces::Precision;
use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::ModelParameters;
use std::time::Instant;

mod common;

/// The value after `--name` on the command line.
fn argument(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|k| args.get(k + 1).cloned())
}

fn write_scene(path: &str, state: &cpd::system::ParticleState) {
    let mut csv = String::from("x,y,z,cell\n");
    for i in 0..state.len() {
        let [x, y, z] = state.position(i);
        csv += &format!("{x:.6},{y:.6},{z:.6},{}\n", i / 10);
    }
    std::fs::write(path, csv).expect("scene file written");
}

/// The fastest of `repeats` timings of `f` (the least disturbed by other work on the machine).
fn fastest(repeats: usize, mut f: impl FnMut()) -> std::time::Duration {
    (0..repeats)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed()
        })
        .min()
        .expect("at least one repeat")
}

/// `CPD_PHASES=1`: the force evaluation, the list build and the whole step timed apart, each the
/// fastest of 30 repeats, in a rayon pool of `RAYON_NUM_THREADS` threads (default: all cores).
fn phases(relaxed: &cpd::system::ParticleState) {
    let mut sim = Simulation::new(
        relaxed.clone(),
        ModelParameters::default(),
        IntegratorSettings::default(),
        7,
        3000,
    );
    sim.run(200, &never, 1000).unwrap();
    let evaluation = fastest(30, || {
        for _ in 0..10 {
            std::hint::black_box(sim.energies());
        }
    }) / 10;
    println!("forces: {evaluation:?} per evaluation (list as built)");
    let mut list = cpd::neighbor::VerletList::new(1.5, IntegratorSettings::default().skin);
    let build = fastest(30, || list.build(relaxed));
    println!(
        "list build: {build:?}; {:.1} neighbours per particle",
        list.neighbors.len() as f64 / relaxed.len() as f64
    );
    let step = fastest(30, || sim.run(50, &never, 1000).unwrap()) / 50;
    println!("step: {step:?}");
}

fn main() {
    let relaxed = relaxed_pair();
    println!("particles {}", relaxed.len());
    if let Some(path) = argument("--scene-out") {
        write_scene(&path, &relaxed);
        println!("scene written to {path}");
    }
    let skins: Vec<f64> = argument("--skins")
        .unwrap_or_else(|| "0.3,0.4,0.6".into())
        .split(',')
        .map(|s| s.parse().expect("a skin"))
        .collect();
    if std::env::var("CPD_PHASES").is_ok() {
        // Inside the pool, as the service runs jobs: a caller outside it pays a hand-off for
        // every parallel pass.
        let pool = rayon::ThreadPoolBuilder::new().build().unwrap();
        pool.install(|| phases(&relaxed));
        return;
    }
    for (skin, precision) in skins
        .iter()
        .flat_map(|&s| [(s, Precision::Double), (s, Precision::Single)])
    {
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let settings = IntegratorSettings {
                skin,
                precision,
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
                "skin {skin} {precision:?} threads {threads}: {:.2} M particle-steps/s ({builds} list builds)",
                rate / 1e6
            );
        }
    }
}
