//! Hard inputs: θ near θmax, tiny and huge times, very uneven pairs, strong volume loss, fast
//! and slow relaxation, negative t0 — no NaN, no panic; out-of-domain parameters are errors.

use fusion::Relaxation;
use fusion::fit::{Aggregate, Observable, Series, fit_time_unit};
use fusion::model::{Accuracy, FusionModel};

fn all_finite(model: &FusionModel, tau: f64, t0: f64) {
    let times = [
        -1e9,
        t0 - 1.0,
        t0,
        t0 + 1e-12,
        t0 + 1e-6,
        t0 + 0.3 * tau,
        t0 + 3.0 * tau,
        t0 + 50.0 * tau,
        t0 + 1e6 * tau,
    ];
    let states = model.states(&times, tau, t0).unwrap();
    for s in states {
        for v in [
            s.theta1,
            s.theta2,
            s.radius1_ratio,
            s.radius2_ratio,
            s.neck_ratio,
            s.length_ratio,
            s.volume_ratio,
        ] {
            assert!(v.is_finite(), "{s:?}");
        }
        assert!(s.theta1 >= 0.0 && s.theta1 < std::f64::consts::PI);
    }
}

#[test]
fn spheres_over_the_whole_domain() {
    for &b in &[1.0, 1.000001, 1.7, 3.0, 10.0] {
        for &(a0, inverse_rate) in &[(1.0, 50.0), (0.2, 1.0), (0.2, 1000.0), (0.73, 50.0)] {
            let law = Relaxation::volume(a0, 1.0 / inverse_rate).unwrap();
            let model = FusionModel::spheres(b, law, Accuracy::default()).unwrap();
            all_finite(&model, 48.0, -20.0);
        }
    }
}

#[test]
fn contracting_cylinders_over_relaxation_times() {
    for &inverse_rate in &[1.0, 20.8, 1000.0] {
        for &(a0, b0) in &[(0.2, 0.2), (0.76, 0.4), (1.0, 1.0), (0.5, 0.05)] {
            let model = FusionModel::cylinders(
                Relaxation::volume(a0, 1.0 / inverse_rate).unwrap(),
                Relaxation::length(b0, 1.0 / inverse_rate).unwrap(),
                Accuracy::default(),
            )
            .unwrap();
            let times: Vec<f64> = (0..50).map(|k| -5.0 + 4.0 * k as f64).collect();
            let states = model.states(&times, 19.0, 5.2).unwrap();
            assert!(
                states
                    .iter()
                    .all(|s| s.theta1.is_finite() && s.radius1_ratio.is_finite()),
                "1/lambda={inverse_rate} a0={a0} b0={b0}"
            );
        }
    }
}

#[test]
fn out_of_domain_parameters_are_errors() {
    assert!(FusionModel::spheres(0.99, Relaxation::NONE, Accuracy::default()).is_err());
    assert!(FusionModel::spheres(11.0, Relaxation::NONE, Accuracy::default()).is_err());
    assert!(Relaxation::volume(0.0, 1.0).is_err());
    assert!(Relaxation::volume(0.5, f64::INFINITY).is_err());
    assert!(Relaxation::length(-1.0, 1.0).is_err());
    let model = FusionModel::spheres(1.0, Relaxation::NONE, Accuracy::default()).unwrap();
    assert!(model.states(&[1.0], 0.0, 0.0).is_err());
    assert!(model.states(&[1.0], f64::NAN, 0.0).is_err());
    assert!(model.states(&[1.0], 1.0, f64::INFINITY).is_err());
}

/// Section 2.4.4: fitting the simulation θ_S(Δt/T) directly onto the experiment recovers T and
/// the shift with no theory in between.
#[test]
fn direct_time_unit_fit_recovers_t_and_shift() {
    let model = FusionModel::spheres(1.0, Relaxation::NONE, Accuracy::default()).unwrap();
    let t_sim: Vec<f64> = (0..=300).map(|k| 10.0 * k as f64).collect();
    let theta_sim: Vec<f64> = model
        .states(&t_sim, 640.0, -190.0)
        .unwrap()
        .iter()
        .map(|s| s.theta1)
        .collect();
    let (unit, shift) = (0.065, -21.6);
    let t_exp: Vec<f64> = (0..25).map(|k| 4.0 * k as f64).collect();
    let sim_times: Vec<f64> = t_exp.iter().map(|t| (t - shift) / unit).collect();
    let theta_exp: Vec<f64> = model
        .states(&sim_times, 640.0, -190.0)
        .unwrap()
        .iter()
        .map(|s| s.theta1)
        .collect();
    let series = |t: Vec<f64>, y: Vec<f64>| Series {
        t,
        y,
        sigma: None,
        observable: Observable::ThetaRad,
        aggregate: Aggregate::Larger,
    };
    let fit = fit_time_unit(&series(t_sim, theta_sim), &series(t_exp, theta_exp), 0.05).unwrap();
    assert!((fit.time_unit.value - unit).abs() < 1e-3 * unit, "{fit:?}");
    assert!((fit.shift.value - shift).abs() < 0.05, "{fit:?}");
}
