//! The thesis numbers that the theory alone fixes (sections 2.4.2–2.5.5), asserted as the values
//! this code computes under the effective-time protocol, each printed beside the thesis value and
//! the deviation (`cargo test -p fusion --test thesis_numbers -- --nocapture`).

use fusion::Relaxation;
use fusion::calibration::{
    CylinderCalibrationInput, EffectiveTimeMethod, cylinder_calibration, time_unit,
    time_unit_by_fusion_times, time_unit_by_radii,
};
use fusion::effective_time::{Protocol, effective_fusion_time, volume_loss_rule};
use fusion::model::{Accuracy, FusionModel};

fn volume(a0: f64, inverse_rate_h: f64) -> Relaxation {
    Relaxation::volume(a0, 1.0 / inverse_rate_h).unwrap()
}

fn length(b0: f64, inverse_rate_h: f64) -> Relaxation {
    Relaxation::length(b0, 1.0 / inverse_rate_h).unwrap()
}

fn report(name: &str, computed: f64, thesis: f64) {
    println!(
        "{name:<38} computed {computed:>12.6}  thesis {thesis:>9.4}  deviation {:+.2} %",
        100.0 * (computed / thesis - 1.0)
    );
}

fn assert_close(computed: f64, expected: f64, rel: f64) {
    assert!(
        (computed - expected).abs() <= rel * expected.abs(),
        "{computed} != {expected}"
    );
}

fn tau_star_e1() -> f64 {
    let acc = Accuracy::default();
    let model = FusionModel::spheres(1.0, volume(0.73, 50.0), acc).unwrap();
    effective_fusion_time(&model, 48.0, Protocol::default(), acc)
        .unwrap()
        .tau_star
}

fn tau_c_star(tau_c: f64) -> f64 {
    let acc = Accuracy::default();
    let model = FusionModel::cylinders(volume(0.76, 50.0), length(0.4, 20.8), acc).unwrap();
    effective_fusion_time(&model, tau_c, Protocol::default(), acc)
        .unwrap()
        .tau_star
}

#[test]
fn effective_fusion_time_of_e1_eham() {
    let tau_star = tau_star_e1();
    report("tau*_E1 (h), tau = 48 h, a0 = 0.73", tau_star, 41.8);
    report("  (1 + a0)/2 rule (h)", 48.0 * volume_loss_rule(0.73), 41.8);
    assert_close(tau_star, 42.715509, 1e-6);
}

#[test]
fn effective_fusion_times_of_contracting_cylinders() {
    let at_19 = tau_c_star(19.0);
    let at_26 = tau_c_star(26.0);
    report("tau_c*_E2 (h), tau_c = 19 h", at_19, 10.0);
    report("tau_c*_E2 (h), tau_c = 26 h", at_26, 11.6);
    assert_close(at_19, 9.012546, 1e-6);
    assert_close(at_26, 11.476408, 1e-6);
}

/// Eqs 2.29, 2.31, 2.32 with the EHAM numbers of Table 2.3.
#[test]
fn sphere_time_units() {
    let t1 = time_unit(tau_star_e1(), 640.0);
    let t2_tau = time_unit_by_fusion_times(t1, 48.0, 48.9, 640.0, 1120.0);
    let t2_r = time_unit_by_radii(t1, 274.0, 302.0, 10.2, 15.9);
    report("T1 (min), Eq. 2.29", 60.0 * t1, 3.9);
    report("T2,tau (min), Eq. 2.31", 60.0 * t2_tau, 2.3);
    report("T2,R (min), Eq. 2.32", 60.0 * t2_r, 2.7);
    // With the thesis's own T1 = 3.9 min, Eq. 2.32 gives 2.75 min, not the printed 2.7.
    let t2_r_printed_t1 = time_unit_by_radii(3.9, 274.0, 302.0, 10.2, 15.9);
    report(
        "T2,R (min) from the thesis's T1 = 3.9",
        t2_r_printed_t1,
        2.7,
    );
    assert_close(60.0 * t1, 4.004579, 1e-6);
    assert_close(60.0 * t2_tau, 2.331237, 1e-6);
    assert_close(60.0 * t2_r, 2.831498, 1e-6);
    assert_close(t2_r_printed_t1, 2.757554, 1e-6);
}

fn six_steps(method: EffectiveTimeMethod) -> fusion::calibration::CylinderCalibration {
    let input = CylinderCalibrationInput {
        t1_h: 0.035,
        tau_s1: 640.0,
        volume_e1: volume(0.76, 50.0),
        r0_e1_um: 220.0,
        r0_e2_um: 225.0,
        volume_e2: volume(0.76, 50.0),
        length_e2: length(0.4, 20.8),
        tau_s2: 540.0,
        method,
    };
    cylinder_calibration(&input, Protocol::default(), Accuracy::default()).unwrap()
}

/// Section 2.5.4. Step 3 gives 25.5 h only when τ*_E1 is divided by (1 + a0)/2 (the printed
/// formula multiplies); step 6 computes to 0.0213 h with our τ*_E2 (0.0215 h with the thesis's
/// 11.6 h), not the printed 0.022 h.
#[test]
fn six_step_cylinder_calibration() {
    let rule = six_steps(EffectiveTimeMethod::Rule);
    report("step 2: tau*_E1 (h)", rule.tau_e1_star_h, 22.4);
    report("step 3: tau_E1 (h), rule", rule.tau_e1_h, 25.5);
    report(
        "  printed formula tau*_E1 (1 + a0)/2 (h)",
        rule.tau_e1_star_h * volume_loss_rule(0.76),
        25.5,
    );
    report("step 4: tau_E2 (h)", rule.tau_e2_h, 26.0);
    report("step 5: tau*_E2 (h)", rule.tau_e2_star_h, 11.6);
    report("step 6: T2 (h)", rule.t2_h, 0.022);
    report("  step 6 from the thesis's 11.6 h", 11.6 / 540.0, 0.022);
    report("application: 620 T1 (h)", 620.0 * 0.035, 21.7);
    report("application: 620 T2 (h)", 620.0 * rule.t2_h, 13.6);
    assert_close(rule.tau_e1_star_h, 22.4, 1e-12);
    assert_close(rule.tau_e1_h, 25.454545, 1e-6);
    assert_close(rule.tau_e2_h, 26.033058, 1e-6);
    assert_close(rule.tau_e2_star_h, 11.487884, 1e-6);
    assert_close(rule.t2_h, 0.021273859, 1e-6);
    let protocol = six_steps(EffectiveTimeMethod::Protocol);
    report(
        "step 3: tau_E1 (h), protocol inverse",
        protocol.tau_e1_h,
        25.5,
    );
    report("step 6: T2 (h), protocol throughout", protocol.t2_h, 0.022);
    assert_close(protocol.tau_e1_h, 23.841406, 1e-6);
    assert_close(protocol.t2_h, 0.020211156, 1e-6);
}
