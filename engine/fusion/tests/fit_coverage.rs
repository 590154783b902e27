//! Synthetic noisy series, seeded: for every law, 100 realisations fitted for (τ, t0); the
//! fraction whose true τ and t0 lie within two standard errors must lie in [0.9, 0.99]
//! (two-sided Gaussian coverage is 0.954).

use fusion::Relaxation;
use fusion::fit::{Aggregate, FitOptions, Observable, Series, fit_fusion, fit_relaxation};
use fusion::model::{Accuracy, FusionModel};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

const REALISATIONS: usize = 100;

fn coverage(
    model: &FusionModel,
    observable: Observable,
    tau: f64,
    t0: f64,
    noise: f64,
    seed: u64,
) -> (f64, f64) {
    let times: Vec<f64> = (0..30)
        .map(|k| t0 + 0.1 * tau + 0.1 * tau * k as f64)
        .collect();
    let clean: Vec<f64> = model
        .states(&times, tau, t0)
        .unwrap()
        .iter()
        .map(|s| observable.of_state(s, Aggregate::Larger))
        .collect();
    let mut rng = StdRng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise).unwrap();
    let (mut tau_in, mut t0_in) = (0, 0);
    for _ in 0..REALISATIONS {
        let y: Vec<f64> = clean.iter().map(|c| c + normal.sample(&mut rng)).collect();
        let series = Series {
            t: times.clone(),
            y,
            sigma: None,
            observable,
            aggregate: Aggregate::Larger,
        };
        let fit = fit_fusion(model, &[series], FitOptions::default()).unwrap();
        let t0_fit = fit.t0.unwrap();
        tau_in += ((fit.tau.value - tau).abs() <= 2.0 * fit.tau.error) as usize;
        t0_in += ((t0_fit.value - t0).abs() <= 2.0 * t0_fit.error) as usize;
    }
    (
        tau_in as f64 / REALISATIONS as f64,
        t0_in as f64 / REALISATIONS as f64,
    )
}

fn check(name: &str, model: FusionModel, observable: Observable, tau: f64, t0: f64, seed: u64) {
    let (tau_cov, t0_cov) = coverage(&model, observable, tau, t0, 0.02, seed);
    println!("{name:<28} tau within 2 SE: {tau_cov:.2}   t0 within 2 SE: {t0_cov:.2}");
    for c in [tau_cov, t0_cov] {
        assert!((0.9..=0.99).contains(&c), "{name}: coverage {c}");
    }
}

#[test]
fn even_spheres() {
    let m = FusionModel::spheres(1.0, Relaxation::NONE, Accuracy::default()).unwrap();
    check("even spheres", m, Observable::Sin2Theta, 640.0, -190.0, 1);
}

#[test]
fn uneven_spheres() {
    let m = FusionModel::spheres(1.7, Relaxation::NONE, Accuracy::default()).unwrap();
    check(
        "uneven spheres b = 1.7",
        m,
        Observable::Sin2Theta,
        1120.0,
        -190.0,
        2,
    );
}

#[test]
fn spheres_with_volume_loss() {
    let m = FusionModel::spheres(
        1.0,
        Relaxation::volume(0.73, 1.0 / 50.0).unwrap(),
        Accuracy::default(),
    )
    .unwrap();
    check(
        "spheres, volume loss",
        m,
        Observable::Sin2Theta,
        48.0,
        9.3,
        3,
    );
}

#[test]
fn conserving_cylinders() {
    let m =
        FusionModel::cylinders(Relaxation::NONE, Relaxation::NONE, Accuracy::default()).unwrap();
    check(
        "conserving cylinders",
        m,
        Observable::SinTheta,
        540.0,
        -30.0,
        4,
    );
}

#[test]
fn contracting_cylinders() {
    let m = FusionModel::cylinders(
        Relaxation::volume(0.76, 1.0 / 50.0).unwrap(),
        Relaxation::length(0.4, 1.0 / 20.8).unwrap(),
        Accuracy {
            ode_tolerance: 1e-9,
            ..Accuracy::default()
        },
    )
    .unwrap();
    check(
        "contracting cylinders",
        m,
        Observable::SinTheta,
        19.0,
        5.2,
        5,
    );
}

/// (a0, λa) from noisy volume data and (b0, λb) from noisy length data recover the truth.
#[test]
fn relaxation_laws_recover_parameters() {
    let mut rng = StdRng::seed_from_u64(9);
    let normal = Normal::new(0.0, 0.01).unwrap();
    let t: Vec<f64> = (0..=20).map(|k| 5.0 * k as f64).collect();
    let truth = Relaxation::volume(0.73, 1.0 / 50.0).unwrap();
    let v: Vec<f64> = t
        .iter()
        .map(|&t| truth.value(t).powi(3) + normal.sample(&mut rng))
        .collect();
    let fit = fit_relaxation(&t, &v, None, 3).unwrap();
    assert!(
        (fit.final_value.value - 0.73).abs() < 3.0 * fit.final_value.error + 0.005,
        "{fit:?}"
    );
    assert!(
        (fit.relaxation_time.value - 50.0).abs() < 3.0 * fit.relaxation_time.error,
        "{fit:?}"
    );
    let truth = Relaxation::length(0.4, 1.0 / 20.8).unwrap();
    let l: Vec<f64> = t
        .iter()
        .map(|&t| truth.value(t) + normal.sample(&mut rng))
        .collect();
    let fit = fit_relaxation(&t, &l, None, 1).unwrap();
    assert!(
        (fit.final_value.value - 0.4).abs() < 3.0 * fit.final_value.error,
        "{fit:?}"
    );
    assert!(
        (fit.relaxation_time.value - 20.8).abs() < 3.0 * fit.relaxation_time.error,
        "{fit:?}"
    );
}
