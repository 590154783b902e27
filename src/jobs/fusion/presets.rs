//! Presets: the parameter sets of the thesis (Tables 2.3 and 2.5, sections 2.4.4 and 2.5.4) as
//! ready-to-POST specs. Names say geometry and origin because the thesis reuses its labels
//! (S2 is the uneven spheres in Table 2.3 and the cylinders in Table 2.5). The thesis prints no raw
//! data points, so every fit preset carries a series generated from the model at the thesis's
//! parameters with seeded Gaussian noise, and says so.

use crate::jobs::kind::Preset;
use fusion::FusionModel;
use fusion::fit::Observable;
use fusion::model::Accuracy;
use fusion::relaxation::Relaxation;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use serde_json::json;

/// A seeded noisy sample of `observable` of `model` at `times`, rounded to 4 decimals.
fn synthetic(
    model: &FusionModel,
    times: &[f64],
    (tau, t0): (f64, f64),
    observable: Observable,
    larger: bool,
    noise: f64,
    seed: u64,
) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise).expect("noise >= 0");
    let states = model.states(times, tau, t0).unwrap_or_default();
    states
        .iter()
        .map(|s| {
            let theta = if larger { s.theta1 } else { s.theta2 };
            let v = observable.of_angle(theta) + normal.sample(&mut rng);
            (v * 1e4).round() / 1e4
        })
        .collect()
}

fn law_sample(law: Relaxation, times: &[f64], power: i32, noise: f64, seed: u64) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise).expect("noise >= 0");
    times
        .iter()
        .map(|&t| ((law.value(t).powi(power) + normal.sample(&mut rng)) * 1e4).round() / 1e4)
        .collect()
}

fn range(a: f64, b: f64, step: f64) -> Vec<f64> {
    let n = ((b - a) / step).round() as usize;
    (0..=n).map(|k| a + step * k as f64).collect()
}

fn spheres(b: f64, volume: Relaxation) -> FusionModel {
    FusionModel::spheres(b, volume, Accuracy::default()).expect("thesis parameters are in range")
}

fn cylinders(volume: Relaxation, length: Relaxation) -> FusionModel {
    FusionModel::cylinders(volume, length, Accuracy::default())
        .expect("thesis parameters are in range")
}

fn volume(a0: f64, inv: f64) -> Relaxation {
    Relaxation {
        final_value: a0,
        rate: 1.0 / inv,
    }
}

pub fn presets() -> Vec<Preset> {
    let mut out = Vec::new();
    let sin2 = Observable::Sin2Theta;

    out.push(Preset::new(
        "curve-spheres-S2",
        "Model curves of the uneven sphere simulation S2 (Table 2.3: b = 1.7, tau = 1120, t0 = -190 CPD units): both contact angles, radii and neck.",
        json!({"kind": "fusion.curve", "model": {"geometry": "spheres", "b": 1.7}, "tau": 1120.0, "t0": -190.0, "t_end": 4000.0, "points": 300, "time_unit": "cpd"}),
    ));
    out.push(Preset::new(
        "curve-cylinders-E2",
        "Model curves of the cylinder experiment E2 (Table 2.5: tau = 19 h, t0 = 5.2 h, a0 = 0.76, 1/lambda_a = 50 h, b0 = 0.4, 1/lambda_b = 20.8 h), with tau_c* by the protocol; sin(theta) passes its maximum as theta passes 90 degrees.",
        json!({"kind": "fusion.curve", "model": {"geometry": "cylinders", "volume": {"a0": 0.76, "lambda_a_inv": 50.0}, "length": {"b0": 0.4, "lambda_b_inv": 20.8}}, "tau": 19.0, "t0": 5.2, "t_end": 80.0, "time_unit": "h"}),
    ));

    // S1: even spheres, tau = 640, t0 = -190 (Table 2.3).
    let t = range(0.0, 2800.0, 100.0);
    let y = synthetic(
        &spheres(1.0, Relaxation::NONE),
        &t,
        (640.0, -190.0),
        sin2,
        true,
        0.015,
        1,
    );
    out.push(Preset::new(
        "spheres-S1",
        "Fit of the even sphere simulation S1 (Table 2.3: tau = 640, t0 = -190 CPD units). The thesis prints no data points: the series is generated from the volume-conserving law at these values with seeded noise (sd 0.015 in sin^2 theta).",
        json!({"kind": "fusion.fit", "model": {"geometry": "spheres"}, "time_unit": "cpd", "series": [{"t": t, "y": y, "observable": "sin2_theta"}]}),
    ));

    // E1 (EHAM): tau = 48 h, t0 = 9.3 h, a0 = 0.73, 1/lambda_a = 50 h; three replicates.
    let law = volume(0.73, 50.0);
    let model = spheres(1.0, law);
    let t = range(10.0, 100.0, 5.0);
    let reps: Vec<Vec<f64>> = (0..3)
        .map(|k| synthetic(&model, &t, (48.0, 9.3), sin2, true, 0.03, 10 + k))
        .collect();
    let tv = range(0.0, 100.0, 10.0);
    let v = law_sample(law, &tv, 3, 0.01, 20);
    out.push(Preset::new(
        "spheres-E1-EHAM",
        "Fit of the even sphere experiment E1 with EHAM aggregates (Table 2.3: tau = 48 h, t0 = 9.3 h, a0 = 0.73, 1/lambda_a = 50 h, R0 = 274 um). No raw data are printed: three replicate series and the volume data are generated from the volume-loss law with seeded noise; (a0, lambda_a) are fitted to the volume data first, then (tau, t0), with tau* by the protocol.",
        json!({"kind": "fusion.fit", "model": {"geometry": "spheres"}, "time_unit": "h", "series": [{"t": t, "replicates": reps, "observable": "sin2_theta"}], "volume_data": {"t": tv, "value": v}}),
    ));

    // S2: uneven spheres b = 1.7, tau = 1120, t0 = -190.
    let model = spheres(1.7, Relaxation::NONE);
    let t = range(0.0, 4000.0, 160.0);
    let y1 = synthetic(&model, &t, (1120.0, -190.0), sin2, true, 0.012, 30);
    let y2 = synthetic(&model, &t, (1120.0, -190.0), sin2, false, 0.012, 31);
    out.push(Preset::new(
        "spheres-S2",
        "Fit of the uneven sphere simulation S2 (Table 2.3: b = 1.7, R10 = 15.9, tau = 1120, t0 = -190 CPD units) to both contact angles. Series generated from the conserving uneven law with seeded noise (no raw data in the thesis).",
        json!({"kind": "fusion.fit", "model": {"geometry": "spheres", "b": 1.7}, "time_unit": "cpd", "series": [{"t": t, "y": y1, "observable": "sin2_theta", "aggregate": "larger"}, {"t": t, "y": y2, "observable": "sin2_theta", "aggregate": "smaller"}]}),
    ));

    // E2 (EHAM): b = 1.7, tau = 48.9 h, t0 = -3.03 h, a0 = 0.67, 1/lambda_a = 52.6 h.
    let law = volume(0.67, 52.6);
    let model = spheres(1.7, law);
    let t = range(0.0, 120.0, 6.0);
    let y1 = synthetic(&model, &t, (48.9, -3.03), sin2, true, 0.02, 40);
    let y2 = synthetic(&model, &t, (48.9, -3.03), sin2, false, 0.02, 41);
    out.push(Preset::new(
        "spheres-E2-EHAM",
        "Fit of the uneven sphere experiment E2 with EHAM aggregates (Table 2.3: b = 1.7, R10 = 302 um, R20 = 178 um, tau = 48.9 h, t0 = -3.03 h, a0 = 0.67, 1/lambda_a = 52.6 h enforced). Series generated from the volume-loss law with seeded noise.",
        json!({"kind": "fusion.fit", "model": {"geometry": "spheres", "b": 1.7, "volume": {"a0": 0.67, "lambda_a_inv": 52.6}}, "time_unit": "h", "series": [{"t": t, "y": y1, "observable": "sin2_theta", "aggregate": "larger"}, {"t": t, "y": y2, "observable": "sin2_theta", "aggregate": "smaller"}]}),
    ));

    // E1 (SM): tau = 25 h, t0 = 6.9 h, a0 = 0.76, 1/lambda_a = 50 h.
    let law = volume(0.76, 50.0);
    let model = spheres(1.0, law);
    let t = range(8.0, 60.0, 4.0);
    let reps: Vec<Vec<f64>> = (0..3)
        .map(|k| synthetic(&model, &t, (25.0, 6.9), sin2, true, 0.03, 50 + k))
        .collect();
    out.push(Preset::new(
        "spheres-E1-SM",
        "Fit of the even sphere experiment E1 with sausage-method aggregates (Table 2.5: tau = 25 h, t0 = 6.9 h, R0 = 220 um, a0 = 0.76, 1/lambda_a = 50 h enforced). Three replicate series generated with seeded noise (mean +- sd as in Fig. 2.11).",
        json!({"kind": "fusion.fit", "model": {"geometry": "spheres", "volume": {"a0": 0.76, "lambda_a_inv": 50.0}}, "time_unit": "h", "series": [{"t": t, "replicates": reps, "observable": "sin2_theta"}]}),
    ));

    // S2 (cylinders): tau = 540, t0 = -30.
    let model = cylinders(Relaxation::NONE, Relaxation::NONE);
    let t = range(0.0, 2000.0, 80.0);
    let y = synthetic(
        &model,
        &t,
        (540.0, -30.0),
        Observable::SinTheta,
        true,
        0.01,
        60,
    );
    out.push(Preset::new(
        "cylinders-S2",
        "Fit of the even cylinder simulation S2 (Table 2.5: 1535 cells each, R0 = 10.2, tau = 540, t0 = -30 CPD units) with the conserving cylinder law (Eq. 2.40 corrected). Series generated with seeded noise.",
        json!({"kind": "fusion.fit", "model": {"geometry": "cylinders"}, "time_unit": "cpd", "series": [{"t": t, "y": y, "observable": "sin_theta"}]}),
    ));

    // E2 (cylinders): tau = 19 h, t0 = 5.2 h, a0 = 0.76*, 1/lambda_a = 50 h*, b0 = 0.4, 1/lambda_b = 20.8 h.
    let vol = volume(0.76, 50.0);
    let len = Relaxation {
        final_value: 0.4,
        rate: 1.0 / 20.8,
    };
    let model = cylinders(vol, len);
    let t = range(6.0, 48.0, 3.0);
    let reps: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            synthetic(
                &model,
                &t,
                (19.0, 5.2),
                Observable::SinTheta,
                true,
                0.04,
                70 + k,
            )
        })
        .collect();
    let tl = range(0.0, 60.0, 5.0);
    let l = law_sample(len, &tl, 1, 0.02, 80);
    out.push(Preset::new(
        "cylinders-E2",
        "Fit of the even cylinder experiment E2 (Table 2.5: R0 = 225 um, tau = 19 h, t0 = 5.2 h; a0 = 0.76 and 1/lambda_a = 50 h enforced; b0 = 0.4, 1/lambda_b = 20.8 h fitted from length data). Six replicate series and the length data generated with seeded noise; tau_c* by the protocol (thesis: 10 h).",
        json!({"kind": "fusion.fit", "model": {"geometry": "cylinders", "volume": {"a0": 0.76, "lambda_a_inv": 50.0}}, "time_unit": "h", "series": [{"t": t, "replicates": reps, "observable": "sin_theta"}], "length_data": {"t": tl, "value": l}}),
    ));

    out.push(Preset::new(
        "predict-spheres-E2-EHAM",
        "Section 2.4.4: T1 from S1 (tau = 640, R0 = 10.2) and E1 (tau = 48 h, a0 = 0.73, 1/lambda_a = 50 h, R0 = 274 um) by Eq. 2.29 with tau_star_h by the protocol; T2 by Eqs 2.31 and 2.32; contours of S2 (b = 1.7, tau = 1120, t0 = -190) drawn for E2 (R10 = 302 um, R20 = 178 um, a0 = 0.67, 1/lambda_a = 52.6 h) with T2,R, scaled by a(t) (solid) and unscaled (dashed).",
        json!({"kind": "fusion.predict", "geometry": "spheres",
               "s1": {"tau": 640.0, "r0": 10.2},
               "e1": {"tau_h": 48.0, "r0_um": 274.0, "volume": {"a0": 0.73, "lambda_a_inv": 50.0}},
               "s2": {"tau": 1120.0, "t0": -190.0, "b": 1.7, "r10": 15.9},
               "e2": {"r10_um": 302.0, "r20_um": 178.0, "tau_h": 48.9, "volume": {"a0": 0.67, "lambda_a_inv": 52.6}},
               "times_h": [0.0, 10.0, 25.0, 50.0, 100.0]}),
    ));
    out.push(Preset::new(
        "predict-cylinders-E2",
        "Section 2.5.4, the six steps: T1 = 0.035 h (step 1, from the S1 -> E1 fit), tau*_E1, tau_E1 by the (1 + a0)/2 rule as the thesis does, tau_E2 from the radii (220 -> 225 um), tau*_E2 of the contracting cylinder law (a0 = 0.76, 1/lambda_a = 50 h, b0 = 0.4, 1/lambda_b = 20.8 h), T2 = tau*_E2/tau_S2 (tau_S2 = 540); contours of S2 in E2 scaled by a^1.5 z^-0.5.",
        json!({"kind": "fusion.predict", "geometry": "cylinders", "t1_h": 0.035, "method": "rule",
               "s1": {"tau": 640.0, "r0": 10.2},
               "e1": {"r0_um": 220.0, "volume": {"a0": 0.76, "lambda_a_inv": 50.0}},
               "s2": {"tau": 540.0, "t0": -30.0, "r10": 10.2},
               "e2": {"r10_um": 225.0, "volume": {"a0": 0.76, "lambda_a_inv": 50.0}, "length": {"b0": 0.4, "lambda_b_inv": 20.8}},
               "times_h": [0.0, 2.0, 5.0, 10.0, 20.0]}),
    ));

    out.push(Preset::new(
        "sweep-spheres",
        "tau*/tau of even spheres over a0 in [0.2, 1] x lambda_a tau in [0.05, 20] (160 x 160 grid) under the effective-time protocol: the full map behind Eq. 2.26; 32 s on 2 cores (cpdmd run, dev build).",
        json!({"kind": "fusion.sweep", "geometry": "spheres", "a0": {"min": 0.2, "max": 1.0, "n": 160}, "lambda_a_tau": {"min": 0.05, "max": 20.0, "n": 160}}),
    ));
    out.push(Preset::new(
        "sweep-spheres-small",
        "A 3 x 3 corner of the sphere sweep, finishing in well under a second.",
        json!({"kind": "fusion.sweep", "geometry": "spheres", "a0": {"min": 0.3, "max": 1.0, "n": 3}, "lambda_a_tau": {"min": 0.1, "max": 10.0, "n": 3}}),
    ));
    out.push(Preset::new(
        "sweep-cylinders",
        "tau_c*/tau_c of contracting cylinders over b0 in [0.2, 1] x lambda_b tau_c in [0.1, 5] at the thesis's a0 = 0.76, lambda_a tau_c = 19/50 (24 x 24 grid).",
        json!({"kind": "fusion.sweep", "geometry": "cylinders", "a0": {"min": 0.76, "max": 0.76, "n": 1}, "lambda_a_tau": {"min": 0.38, "max": 0.38, "n": 1}, "b0": {"min": 0.2, "max": 1.0, "n": 24}, "lambda_b_tau": {"min": 0.1, "max": 5.0, "n": 24}}),
    ));
    out
}
