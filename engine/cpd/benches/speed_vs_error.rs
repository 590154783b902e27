//! Speed against error of the CPD integration: the time step (0.5e-4 to 4e-4) and the kernel
//! precision (f64, f32). Run: `cargo bench -p cpd --bench speed_vs_error`.
//!
//! Observable: the stationary mean intercellular and intracellular energy per cell of an
//! equilibrated 200-cell aggregate (Euler–Maruyama has an O(Δt) bias in stationary averages).
//! Every run starts from the same equilibrated state, discards `BURN_IN` of CPD time, then
//! averages over `MEASURE`, sampling every 0.01 T; the standard error comes from 8 block means.
//! The error of a run is its mean minus that of the reference (Δt = 0.5e-4, f64). Speed is CPD
//! time simulated per wall-clock hour inside a rayon pool of `RAYON_NUM_THREADS` threads (default
//! all cores).
//! A second table gives the f32 kernel's force error against f64 on the 10,000-CP pair scene.

use common::{never, relaxed_pair};
use cpd::forces::{ForceField, Precision};
use cpd::integrator::{IntegratorSettings, RunError, Simulation};
use cpd::neighbor::VerletList;
use cpd::params::ModelParameters;
use cpd::potential::Potentials;
use cpd::scene::{equilibrate, spherical_aggregate};
use std::time::Instant;

mod common;

const BURN_IN: f64 = 0.5;
const MEASURE: f64 = 4.0;
const SAMPLE_EVERY: f64 = 0.01;
const BLOCKS: usize = 8;

/// Mean and standard error (from `BLOCKS` block means) of a series.
fn mean_and_error(series: &[f64]) -> (f64, f64) {
    let per_block = series.len() / BLOCKS;
    let blocks: Vec<f64> = series
        .chunks_exact(per_block)
        .take(BLOCKS)
        .map(|b| b.iter().sum::<f64>() / b.len() as f64)
        .collect();
    let mean = blocks.iter().sum::<f64>() / BLOCKS as f64;
    let var = blocks.iter().map(|b| (b - mean).powi(2)).sum::<f64>() / (BLOCKS - 1) as f64;
    (mean, (var / BLOCKS as f64).sqrt())
}

struct Measurement {
    inter: (f64, f64),
    intra: (f64, f64),
    hours_per_t: f64,
}

/// The measurement, or the blow-up that ended the run (too large a time step).
fn measure(
    start: &cpd::system::ParticleState,
    time_step: f64,
    precision: Precision,
) -> Result<Measurement, RunError> {
    let params = ModelParameters {
        time_step,
        ..ModelParameters::default()
    };
    let settings = IntegratorSettings {
        precision,
        startup_steps: 0,
        ..IntegratorSettings::default()
    };
    let mut sim = Simulation::new(start.clone(), params, settings, 11, 0);
    let steps_of = |t: f64| (t / time_step).round() as u64;
    sim.run(steps_of(BURN_IN), &never, 1000)?;
    let cells = start.cells() as f64;
    let (mut inter, mut intra) = (Vec::new(), Vec::new());
    let clock = Instant::now();
    for _ in 0..(MEASURE / SAMPLE_EVERY).round() as usize {
        sim.run(steps_of(SAMPLE_EVERY), &never, 1000)?;
        let e = sim.energies();
        inter.push(e.intercellular / cells);
        intra.push(e.intracellular / cells);
    }
    Ok(Measurement {
        inter: mean_and_error(&inter),
        intra: mean_and_error(&intra),
        hours_per_t: clock.elapsed().as_secs_f64() / 3600.0 / MEASURE,
    })
}

fn main() {
    // Inside a pool, as the service runs jobs: from outside, each parallel pass of a step would
    // pay a hand-off to the pool, which for 2,000 CPs is a large part of the step.
    let pool = rayon::ThreadPoolBuilder::new()
        .build()
        .expect("a rayon pool");
    pool.install(speed_against_error);
}

fn speed_against_error() {
    let threads = rayon::current_num_threads();
    let aggregate = equilibrate(
        spherical_aggregate(200, 3),
        ModelParameters::default(),
        IntegratorSettings::default(),
        3,
        3.0,
        &never,
    )
    .expect("equilibration");
    println!(
        "# 200-cell aggregate ({} CPs), {threads} threads; burn-in {BURN_IN} T, average over {MEASURE} T",
        aggregate.len()
    );
    let runs: Vec<(f64, Precision)> = [0.5e-4, 1e-4, 2e-4, 4e-4]
        .into_iter()
        .flat_map(|dt| [(dt, Precision::Double), (dt, Precision::Single)])
        .collect();
    let results: Vec<Result<Measurement, RunError>> = runs
        .iter()
        .map(|&(dt, precision)| measure(&aggregate, dt, precision))
        .collect();
    let reference = results[0].as_ref().expect("the reference run is stable");
    println!(
        "| dt | precision | E_inter/cell | error | E_intra/cell | error | CPD T per wall hour |"
    );
    println!("|---|---|---|---|---|---|---|");
    for ((dt, precision), m) in runs.iter().zip(&results) {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                println!("| {dt:.1e} | {precision:?} | unstable: {e} | | | | |");
                continue;
            }
        };
        let combined = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0, (a.1 * a.1 + b.1 * b.1).sqrt());
        let (d_inter, s_inter) = combined(m.inter, reference.inter);
        let (d_intra, s_intra) = combined(m.intra, reference.intra);
        println!(
            "| {dt:.1e} | {precision:?} | {:.3} ± {:.3} | {d_inter:+.3} ± {s_inter:.3} | {:.4} ± {:.4} | {d_intra:+.4} ± {s_intra:.4} | {:.0} |",
            m.inter.0,
            m.inter.1,
            m.intra.0,
            m.intra.1,
            1.0 / m.hours_per_t
        );
    }

    // The f32 kernel's force error on the pair scene of the throughput bench.
    let pair = relaxed_pair();
    let params = ModelParameters::default();
    let pot = Potentials::new(&params);
    let mut list = VerletList::new(params.cutoff_inter, 0.6);
    list.build(&pair);
    let (mut double, mut single) = (ForceField::default(), ForceField::default());
    let e64 = double.compute_with(&pair, &list, &pot, Precision::Double);
    let e32 = single.compute_with(&pair, &list, &pot, Precision::Single);
    let n = pair.len();
    let (mut worst, mut sum_sq_err, mut sum_sq) = (0.0f64, 0.0, 0.0);
    for i in 0..n {
        let err = [
            single.fx[i] - double.fx[i],
            single.fy[i] - double.fy[i],
            single.fz[i] - double.fz[i],
        ];
        let e2 = err.iter().map(|v| v * v).sum::<f64>();
        worst = worst.max(e2.sqrt());
        sum_sq_err += e2;
        sum_sq += double.fx[i].powi(2) + double.fy[i].powi(2) + double.fz[i].powi(2);
    }
    println!(
        "\n# f32 against f64 forces, {n} CPs: max |dF| {worst:.3e}, RMS dF / RMS F {:.3e}; \
         E_inter {:.6} vs {:.6} (rel {:.2e}), E_intra {:.6} vs {:.6} (rel {:.2e})",
        (sum_sq_err / sum_sq).sqrt(),
        e32.intercellular,
        e64.intercellular,
        (e32.intercellular / e64.intercellular - 1.0).abs(),
        e32.intracellular,
        e64.intracellular,
        (e32.intracellular / e64.intracellular - 1.0).abs(),
    );
}
