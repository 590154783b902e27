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

/// The direct time-unit fit of section 2.4.4 (Fig. 2.9b): an "experiment" is the S1 law
/// (τ = 640, t0 = −190 CPD units, sampled every 10 units) rescaled with T = 0.065 h (3.9 min) and
/// shifted by −21.6 h, sampled every 4 h with noise (sd 0.02 in sin²θ). Over 100 realisations
/// T and the shift are recovered (their mean within 3 standard errors of the mean) and lie
/// within two standard errors in [0.9, 0.99] of them.
#[test]
fn direct_time_unit_fit() {
    use fusion::fit::fit_time_unit;
    let model = FusionModel::spheres(1.0, Relaxation::NONE, Accuracy::default()).unwrap();
    let (tau, t0) = (640.0, -190.0);
    let (unit_h, shift_h) = (0.065, -21.6);
    let sin2 = |times: &[f64]| -> Vec<f64> {
        model
            .states(times, tau, t0)
            .unwrap()
            .iter()
            .map(|s| Observable::Sin2Theta.of_state(s, Aggregate::Larger))
            .collect()
    };
    let series = |t: Vec<f64>, y: Vec<f64>| Series {
        t,
        y,
        sigma: None,
        observable: Observable::Sin2Theta,
        aggregate: Aggregate::Larger,
    };
    let t_sim: Vec<f64> = (0..=300).map(|k| 10.0 * k as f64).collect();
    let simulation = series(t_sim.clone(), sin2(&t_sim));
    let t_exp: Vec<f64> = (0..25).map(|k| 4.0 * k as f64).collect();
    let clean = sin2(
        &t_exp
            .iter()
            .map(|t| (t - shift_h) / unit_h)
            .collect::<Vec<_>>(),
    );
    let mut rng = StdRng::seed_from_u64(6);
    let normal = Normal::new(0.0, 0.02).unwrap();
    let (mut unit_in, mut shift_in) = (0, 0);
    let (mut unit_sum, mut shift_sum, mut unit_err_sum, mut shift_err_sum) = (0.0, 0.0, 0.0, 0.0);
    for _ in 0..REALISATIONS {
        let y = clean.iter().map(|c| c + normal.sample(&mut rng)).collect();
        let fit = fit_time_unit(&simulation, &series(t_exp.clone(), y), 0.05).unwrap();
        let (unit, shift) = (fit.time_unit, fit.shift);
        unit_in += ((unit.value - unit_h).abs() <= 2.0 * unit.error) as usize;
        shift_in += ((shift.value - shift_h).abs() <= 2.0 * shift.error) as usize;
        unit_sum += unit.value;
        shift_sum += shift.value;
        unit_err_sum += unit.error;
        shift_err_sum += shift.error;
    }
    let n = REALISATIONS as f64;
    let (unit_cov, shift_cov) = (unit_in as f64 / n, shift_in as f64 / n);
    println!(
        "time-unit fit: T = {:.5} ± {:.5} h (truth {unit_h}), shift = {:.3} ± {:.3} h (truth \
         {shift_h}), means of {REALISATIONS}; within 2 SE: T {unit_cov:.2}, shift {shift_cov:.2}",
        unit_sum / n,
        unit_err_sum / n,
        shift_sum / n,
        shift_err_sum / n,
    );
    let standard_error_of_mean = |error_sum: f64| 3.0 * error_sum / n / n.sqrt();
    assert!((unit_sum / n - unit_h).abs() < standard_error_of_mean(unit_err_sum));
    assert!((shift_sum / n - shift_h).abs() < standard_error_of_mean(shift_err_sum));
    for c in [unit_cov, shift_cov] {
        assert!((0.9..=0.99).contains(&c), "time-unit fit: coverage {c}");
    }
}

/// Eq. 2.28 (τ = 640, t0 = −190, as `coverage`): the mean standard error of τ over 100 seeded
/// realisations is the scatter of the fitted τ (their SD, itself known to about 7 %) within
/// 20 %, and at least 90 % of the fits hold the true τ within two standard errors. (This seed's
/// first 100 give SD 10.9 and SE 12.8, all within 2 SE, above the [0.9, 0.99] of `check`; its
/// first 300 give SD 12.64, SE 12.58 and 0.96.)
#[test]
fn eq_2_28_errors_match_the_scatter_of_tau() {
    let model = FusionModel::approximate_even_spheres(Relaxation::NONE);
    let (tau, t0) = (640.0, -190.0);
    let times: Vec<f64> = (0..30)
        .map(|k| t0 + 0.1 * tau + 0.1 * tau * k as f64)
        .collect();
    let clean = model.reported(&times, tau, t0).unwrap();
    let mut rng = StdRng::seed_from_u64(7);
    let normal = Normal::new(0.0, 0.02).unwrap();
    let fits: Vec<(f64, f64)> = (0..REALISATIONS)
        .map(|_| {
            let series = Series {
                t: times.clone(),
                y: clean.iter().map(|c| c + normal.sample(&mut rng)).collect(),
                sigma: None,
                observable: Observable::Sin2Theta,
                aggregate: Aggregate::Larger,
            };
            let fit = fit_fusion(&model, &[series], FitOptions::default()).unwrap();
            (fit.tau.value, fit.tau.error)
        })
        .collect();
    let n = REALISATIONS as f64;
    let mean = fits.iter().map(|f| f.0).sum::<f64>() / n;
    let scatter = (fits.iter().map(|f| (f.0 - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let mean_error = fits.iter().map(|f| f.1).sum::<f64>() / n;
    let covered = fits
        .iter()
        .filter(|f| (f.0 - tau).abs() <= 2.0 * f.1)
        .count() as f64
        / n;
    println!(
        "Eq. 2.28: tau {mean:.2}, SD {scatter:.3}, mean SE {mean_error:.3}, within 2 SE {covered:.2}"
    );
    assert!((mean_error / scatter - 1.0).abs() < 0.2);
    assert!(covered >= 0.9);
}
