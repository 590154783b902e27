//! The local pressure profile (thesis Eq. 3.5) on the TIP3P water box (3,471 atoms) at md.run's
//! force settings ([`ForceSettings::thesis`]: 12 Å cutoff, PME on a ≤ 1 Å grid, mixed-precision
//! pair sum): `cargo bench -p md --bench pressure_profile [-- --flat-ps 20 --equilibrate-ps 10
//! --fs]`.
//!
//! 1. **Cost**, 1 and 2 threads: one force evaluation (every group; mixed and double precision),
//!    one Langevin step at 2 fs, and one profile evaluation (slabs of 0.2 nm, every term, f64),
//!    the first (which builds the profile's pair list and mesh) and the steady state (its list
//!    reused while valid, as between profiles a few steps apart); the overhead of a profile every
//!    10 steps is the profile over ten steps. `--fs` adds the FS bilayer (37,001 atoms).
//! 2. **Flatness in bulk** (the long check the tests cannot afford): Langevin at 303 K for
//!    `--equilibrate-ps` (default 5), then `--flat-ps` (default 10) with a profile every 0.1 ps:
//!    P_∥ − P_⊥ per slab with block errors (10 blocks), Σ z²/n of the slab means about the box
//!    mean (≈ 1 when flat within the errors), and the whole-box σ with its block error, which
//!    must vanish in bulk.

use std::time::Instant;

use md::constraints::Constraints;
use md::evaluator::{Evaluation, ForceEvaluator, ForceGroup, ForceSettings, Precision};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::integrator::{Dynamics, DynamicsState, IntegratorSettings, Thermostat};
use md::pdb::PdbStructure;
use md::pressure_profile::tension::{block_average, surface_tension_mn_per_m};
use md::pressure_profile::{DEFAULT_SLAB_NM, LocalPressure, Slabs};
use md::system::System;
use md::vector::Vec3;
use md::velocities::maxwell_boltzmann;

/// Mean wall time of `f` over `repeats` calls after one warm-up call, ms.
fn time_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
    let start = Instant::now();
    for _ in 0..repeats {
        f();
    }
    start.elapsed().as_secs_f64() * 1e3 / repeats as f64
}

fn argument(args: &[String], name: &str, default: f64) -> f64 {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map_or(default, |v| v.parse().expect("a number"))
}

fn load(pdb_text: &str) -> (System, Vec<Vec3>) {
    let pdb = PdbStructure::parse(pdb_text).unwrap();
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    (system, pdb.positions_nm())
}

fn langevin_2fs() -> IntegratorSettings {
    IntegratorSettings {
        dt_ps: 0.002,
        thermostat: Thermostat::Langevin {
            temperature_k: 303.0,
            friction_per_ps: 1.0,
        },
        short_range_every: 1,
        long_range_every: 1,
        remove_com_every: 100,
        seed: 3,
    }
}

fn dynamics(system: &System, positions: Vec<Vec3>, settings: ForceSettings) -> Dynamics {
    let constraints = Constraints::new(system, 1e-10).unwrap();
    let velocities =
        maxwell_boltzmann(&system.masses_amu, &positions, &constraints, 303.0, 1).unwrap();
    let evaluator = ForceEvaluator::new(system.clone(), settings).unwrap();
    let state = DynamicsState {
        step: 0,
        positions_nm: positions,
        velocities_nm_per_ps: velocities,
    };
    Dynamics::start(evaluator, constraints, langevin_2fs(), state).unwrap()
}

/// Force evaluation, step and profile times of one system.
fn cost(name: &str, system: &System, positions: &[Vec3]) {
    let settings = ForceSettings::thesis(system.box_nm);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut d = dynamics(system, positions.to_vec(), settings);
            for _ in 0..5 {
                d.step().unwrap();
            }
            let x = d.state.positions_nm.clone();
            let mut out = Evaluation::new(x.len());
            let mut force_ms = [0.0; 2];
            for (slot, precision) in [Precision::Mixed, Precision::Double]
                .into_iter()
                .enumerate()
            {
                let mut evaluator = ForceEvaluator::new(
                    system.clone(),
                    ForceSettings {
                        precision,
                        ..settings
                    },
                )
                .unwrap();
                force_ms[slot] = time_ms(3, || {
                    evaluator.evaluate(&x, &ForceGroup::ALL, &mut out).unwrap()
                });
            }
            let step_ms = time_ms(10, || d.step().unwrap());
            let start = Instant::now();
            let mut local = LocalPressure::new(&d, DEFAULT_SLAB_NM).unwrap();
            local.compute(&d).unwrap();
            let first_ms = start.elapsed().as_secs_f64() * 1e3;
            let steady_ms = time_ms(3, || {
                local.compute(&d).unwrap();
            });
            println!(
                "{name}, {threads} thread(s): force evaluation {:.1} ms mixed, {:.1} ms double; \
                 Langevin step {step_ms:.1} ms; profile {first_ms:.1} ms first, {steady_ms:.1} ms \
                 steady = {:.2} mixed / {:.2} double force evaluations; a profile every 10 steps \
                 adds {:.0} %",
                force_ms[0],
                force_ms[1],
                steady_ms / force_ms[0],
                steady_ms / force_ms[1],
                100.0 * steady_ms / (10.0 * step_ms),
            );
        });
    }
}

fn flatness(system: &System, positions: &[Vec3], equilibrate_ps: f64, sample_ps: f64) {
    let (every, frames) = (50, (sample_ps / 0.1).round() as usize);
    if frames < 10 {
        eprintln!(
            "--flat-ps {sample_ps} gives {frames} profiles; the block errors of the flatness check \
             need at least 10 (1 ps): flatness not checked"
        );
        return;
    }
    let settings = ForceSettings::thesis(system.box_nm);
    let mut d = dynamics(system, positions.to_vec(), settings);
    let start = Instant::now();
    for _ in 0..(equilibrate_ps / 0.002).round() as usize {
        d.step().unwrap();
    }
    let mut local = LocalPressure::new(&d, DEFAULT_SLAB_NM).unwrap();

    let mut differences: Vec<Vec<f64>> = Vec::new();
    let mut sigmas = Vec::new();
    for _ in 0..frames {
        for _ in 0..every {
            d.step().unwrap();
        }
        let profile = local.compute(&d).unwrap();
        differences.push(profile.lateral_minus_normal_bar());
        sigmas.push(surface_tension_mn_per_m(&profile, None).unwrap());
    }
    let slabs = Slabs::new(system.box_nm[2], DEFAULT_SLAB_NM).unwrap();
    let n_slabs = slabs.n;
    let all_mean = differences.iter().flatten().sum::<f64>() / (frames as f64 * n_slabs as f64);
    let mut chi2 = 0.0;
    let mut worst: f64 = 0.0;
    for k in 0..n_slabs {
        let series: Vec<f64> = differences.iter().map(|d| d[k]).collect();
        let b = block_average(&series, 10).unwrap();
        let z = (b.mean - all_mean) / b.standard_error;
        println!(
            "  slab {k:2} (z = {:.2} nm): P_∥ − P_⊥ = {:7.1} ± {:5.1} bar",
            slabs.centre_nm(k),
            b.mean,
            b.standard_error
        );
        chi2 += z * z / n_slabs as f64;
        worst = worst.max(z.abs());
    }
    let sigma = block_average(&sigmas, 10).unwrap();
    println!(
        "bulk water, {equilibrate_ps} ps equilibrated, {sample_ps} ps sampled ({frames} profiles, \
         10 blocks): box mean P_∥ − P_⊥ {all_mean:.1} bar; slab means about it Σ z²/n = {chi2:.2} \
         over {n_slabs} slabs, worst |z| {worst:.2}; σ over the box {:.1} ± {:.1} mN/m; {:.0} s",
        sigma.mean,
        sigma.standard_error,
        start.elapsed().as_secs_f64()
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let machine = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", machine.trim());
    let (water, water_positions) = load(md::structures::WATER_BOX_PDB);
    cost("water box (3,471 atoms)", &water, &water_positions);
    if args.iter().any(|a| a == "--fs") {
        let (fs, fs_positions) = load(md::structures::FS_BILAYER_PDB);
        cost("FS bilayer (37,001 atoms)", &fs, &fs_positions);
    }
    let sample_ps = argument(&args, "--flat-ps", 10.0);
    if sample_ps > 0.0 {
        let equilibrate_ps = argument(&args, "--equilibrate-ps", 5.0);
        flatness(&water, &water_positions, equilibrate_ps, sample_ps);
    }
}
