//! Speed against error of every fusion law: θ(t) at 1,000 times (table build or ODE solve
//! included, so the time per evaluation is amortised) and a full (τ, t0) fit of 30 noisy points,
//! over table resolutions (separable laws) or ODE tolerances (contracting cylinders). The error is
//! the largest |θ − θ_ref| over the 1,000 times against a tight reference (65,536 cells or
//! tolerance 1e-13). Run: `cargo bench -p fusion --bench speed_vs_error`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use fusion::Relaxation;
use fusion::fit::{Aggregate, FitOptions, Observable, Series, fit_fusion};
use fusion::model::{Accuracy, FusionModel};
use std::hint::black_box;
use std::time::Duration;

struct Law {
    name: &'static str,
    tau: f64,
    t0: f64,
    /// Builds the law at a setting (cells or tolerance).
    build: fn(Accuracy) -> FusionModel,
    /// Whether the setting is an ODE tolerance (else table cells).
    ode: bool,
}

fn laws() -> Vec<Law> {
    vec![
        Law {
            name: "even_spheres",
            tau: 640.0,
            t0: -190.0,
            ode: false,
            build: |a| FusionModel::spheres(1.0, Relaxation::NONE, a).unwrap(),
        },
        Law {
            name: "uneven_spheres_b1.7",
            tau: 1120.0,
            t0: -190.0,
            ode: false,
            build: |a| FusionModel::spheres(1.7, Relaxation::NONE, a).unwrap(),
        },
        Law {
            name: "spheres_volume_loss",
            tau: 48.0,
            t0: 9.3,
            ode: false,
            build: |a| {
                FusionModel::spheres(1.0, Relaxation::volume(0.73, 1.0 / 50.0).unwrap(), a).unwrap()
            },
        },
        Law {
            name: "conserving_cylinders",
            tau: 540.0,
            t0: -30.0,
            ode: false,
            build: |a| FusionModel::cylinders(Relaxation::NONE, Relaxation::NONE, a).unwrap(),
        },
        Law {
            name: "contracting_cylinders",
            tau: 19.0,
            t0: 5.2,
            ode: true,
            build: |a| {
                FusionModel::cylinders(
                    Relaxation::volume(0.76, 1.0 / 50.0).unwrap(),
                    Relaxation::length(0.4, 1.0 / 20.8).unwrap(),
                    a,
                )
                .unwrap()
            },
        },
    ]
}

fn accuracy(law: &Law, setting: f64) -> Accuracy {
    if law.ode {
        Accuracy {
            ode_tolerance: setting,
            ..Accuracy::default()
        }
    } else {
        Accuracy {
            table_cells: setting as usize,
            ..Accuracy::default()
        }
    }
}

fn settings(law: &Law) -> Vec<f64> {
    if law.ode {
        vec![1e-4, 1e-6, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12]
    } else {
        vec![16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1024.0]
    }
}

fn times(law: &Law) -> Vec<f64> {
    (1..=1000)
        .map(|k| law.t0 + 5.0 * law.tau * k as f64 / 1000.0)
        .collect()
}

fn angles(model: &FusionModel, law: &Law, times: &[f64]) -> Vec<f64> {
    model
        .states(times, law.tau, law.t0)
        .unwrap()
        .iter()
        .map(|s| s.theta1)
        .collect()
}

/// 30 points of the reported curve with a fixed pseudo-random perturbation (±0.02).
fn noisy_series(law: &Law) -> Series {
    let model = (law.build)(Accuracy::default());
    let observable = if law.ode || law.name.contains("cylinders") {
        Observable::SinTheta
    } else {
        Observable::Sin2Theta
    };
    let t: Vec<f64> = (0..30)
        .map(|k| law.t0 + 0.1 * law.tau * (k + 1) as f64)
        .collect();
    let y = model
        .states(&t, law.tau, law.t0)
        .unwrap()
        .iter()
        .enumerate()
        .map(|(k, s)| observable.of_state(s, Aggregate::Larger) + 0.02 * ((k as f64 * 2.399).sin()))
        .collect();
    Series {
        t,
        y,
        sigma: None,
        observable,
        aggregate: Aggregate::Larger,
    }
}

fn bench(c: &mut Criterion) {
    println!("law,setting,max_theta_error_rad");
    for law in laws() {
        let ts = times(&law);
        let reference_setting = if law.ode { 1e-13 } else { 65536.0 };
        let reference = angles(&(law.build)(accuracy(&law, reference_setting)), &law, &ts);
        let series = noisy_series(&law);
        let mut group = c.benchmark_group(law.name);
        for setting in settings(&law) {
            let acc = accuracy(&law, setting);
            let theta = angles(&(law.build)(acc), &law, &ts);
            let error = theta
                .iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            println!("{},{setting:e},{error:.3e}", law.name);
            group.bench_with_input(
                BenchmarkId::new("theta_1000_times", setting),
                &acc,
                |b, &acc| b.iter(|| black_box(angles(&(law.build)(acc), &law, &ts))),
            );
            let model = (law.build)(acc);
            group.bench_with_input(
                BenchmarkId::new("fit_tau_t0", setting),
                &model,
                |b, model| {
                    b.iter(|| {
                        black_box(
                            fit_fusion(model, std::slice::from_ref(&series), FitOptions::default())
                                .unwrap(),
                        )
                    })
                },
            );
        }
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
