//! `fusion.predict`: calibration of the CPD time unit and the predicted contour timeline of an
//! experiment (sections 2.4.4 and 2.5.4).
//!
//! T1 (hours per CPD time unit) is given (`t1_h`), fitted directly by rescaling S1's contact
//! angles onto E1's (`t1_fit`, section 2.4.4 and Fig. 2.9b; step 1 of section 2.5.4), or by
//! Eq. 2.29 with τ*_E1 of the even spheres E1 by the effective-time protocol. Spheres: then T2 by
//! Eq. 2.31 (when τ_E2 is known) and by Eq. 2.32; the contours of S2 are drawn at the requested
//! experimental times with T2. Cylinders: the six steps of section 2.5.4, then the contours of
//! the cylinder simulation with T2.

use super::fit::{
    MeasuredSeries, SeriesSpec, TIME_RANGE, axis_label, insert_estimate, to_series, validate_series,
};
use super::spec::{
    AccuracySpec, AggregateSpec, LengthLawSpec, ObservableSpec, VolumeLawSpec, check_radius_ratio,
    check_tau,
};
use crate::jobs::artifacts::{self as output, check_cancel};
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{GeometrySpec, check, check_count, check_each, check_positive, parse};
use crate::plots::contours::{Outline, OutlineChart};
use crate::plots::xy::{Curve, Points, XyChart};
use fusion::calibration::{
    self, CylinderCalibrationInput, EffectiveTimeMethod, cylinder_calibration,
};
use fusion::contour::{TimeMap, predict_timeline};
use fusion::effective_time::{Protocol, effective_fusion_time, volume_loss_rule};
use fusion::fit::{Series, TimeUnitFit, fit_time_unit, interpolate};
use fusion::{FusionModel, Relaxation};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

/// The even-sphere simulation S1 (CPD units).
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimulationS1 {
    pub tau: f64,
    /// Initial radius R0 (CPD length units).
    pub r0: f64,
}

/// The even-sphere experiment E1 (hours, µm).
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExperimentE1 {
    /// τ_E1 in hours (needed unless `t1_h` is given).
    #[serde(default)]
    pub tau_h: Option<f64>,
    pub r0_um: f64,
    /// Volume law of E1 (1/λa in hours); left out: volume conserved.
    #[serde(default)]
    pub volume: Option<VolumeLawSpec>,
}

/// S1's measured series for the direct time-unit fit: CPD time units.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimulationSeriesSpec {
    /// Increasing times (CPD time units).
    pub t: Vec<f64>,
    pub y: Vec<f64>,
    /// sin2_theta, sin_theta, theta_rad or theta_deg: the experiment's.
    pub observable: ObservableSpec,
}

/// The direct S1 → E1 fit of section 2.4.4 (Fig. 2.9b): E1(t) ≈ S1((t − shift)/T1) for T1 and
/// the shift, without τ or the continuum theory.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TimeUnitFitSpec {
    /// S1's contact angles against CPD time, interpolated linearly.
    pub simulation: SimulationSeriesSpec,
    /// E1's contact angles against hours: `y` with optional `sigma`, or `replicates` (their mean,
    /// weighted by its standard error), as in `fusion.fit`.
    pub experiment: SeriesSpec,
    /// Starting guess of T1 (h per CPD time unit): the fit starts from the best of a grid over
    /// [0.1, 10] times it. Default: the experiment's time span over the simulation's.
    #[serde(default)]
    pub initial_t1_h: Option<f64>,
}

/// The simulation to map onto the experiment (S2): CPD units.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimulationS2 {
    pub tau: f64,
    #[serde(default)]
    pub t0: f64,
    /// R10/R20 (spheres).
    #[serde(default = "one")]
    pub b: f64,
    /// Initial radius of the larger aggregate (CPD length units).
    pub r10: f64,
}

fn one() -> f64 {
    1.0
}

/// The experiment to predict (E2): hours, µm.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExperimentE2 {
    pub r10_um: f64,
    /// Smaller initial radius (spheres; default r10_um/b).
    #[serde(default)]
    pub r20_um: Option<f64>,
    /// τ_E2 in hours, for T2,τ (Eq. 2.31).
    #[serde(default)]
    pub tau_h: Option<f64>,
    #[serde(default)]
    pub volume: Option<VolumeLawSpec>,
    /// Length law (cylinders).
    #[serde(default)]
    pub length: Option<LengthLawSpec>,
}

/// Which estimate of T2 draws the spheres' contours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TimeUnitRule {
    /// T2,R of Eq. 2.32 (no theory).
    #[default]
    Radii,
    /// T2,τ of Eq. 2.31.
    FusionTimes,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MethodSpec {
    #[default]
    Protocol,
    Rule,
}

fn default_outline_points() -> usize {
    90
}

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PredictSpec {
    /// spheres (section 2.4.4) or cylinders (section 2.5.4).
    pub geometry: GeometrySpec,
    pub s1: SimulationS1,
    pub e1: ExperimentE1,
    /// T1 in hours per CPD time unit, from a direct S1 → E1 fit; left out, `t1_fit` or Eq. 2.29.
    #[serde(default)]
    pub t1_h: Option<f64>,
    /// Fit T1 (and the shift) directly, S1's series rescaled onto E1's (section 2.4.4).
    #[serde(default)]
    pub t1_fit: Option<TimeUnitFitSpec>,
    pub s2: SimulationS2,
    pub e2: ExperimentE2,
    #[serde(default)]
    pub time_unit_rule: TimeUnitRule,
    /// How τ* relates to τ: by the effective-time protocol (default) or the (1 + a0)/2 rule.
    #[serde(default)]
    pub method: MethodSpec,
    /// Experimental time (h) of simulation time 0; default 0.
    #[serde(default)]
    pub shift_h: f64,
    /// Experimental times (h) of the predicted contours.
    pub times_h: Vec<f64>,
    #[serde(default = "default_outline_points")]
    pub outline_points: usize,
    #[serde(default)]
    pub accuracy: AccuracySpec,
}

pub fn validate(spec: &Value, limits: &Limits) -> Result<(), FieldError> {
    let s: PredictSpec = parse(spec)?;
    check_tau("s1.tau", s.s1.tau)?;
    check_positive("s1.r0", s.s1.r0, 1e9)?;
    check_positive("e1.r0_um", s.e1.r0_um, 1e9)?;
    if let Some(v) = &s.e1.volume {
        v.validate("e1.volume")?;
    }
    match (s.t1_h, &s.t1_fit, s.e1.tau_h) {
        (Some(_), Some(_), _) => {
            return Err(FieldError::new(
                "t1_fit",
                "give t1_h or t1_fit, not both: each is a value of T1",
            ));
        }
        (Some(t1), None, _) => check_positive("t1_h", t1, 1e9)?,
        (None, Some(fit), _) => validate_time_unit_fit("t1_fit", fit, limits)?,
        (None, None, Some(tau)) => check_positive("e1.tau_h", tau, 1e9)?,
        (None, None, None) => {
            return Err(FieldError::new(
                "e1.tau_h",
                "give e1.tau_h, t1_h or t1_fit to calibrate T1",
            ));
        }
    }
    check_tau("s2.tau", s.s2.tau)?;
    check("s2.t0", s.s2.t0, -1e12, 1e12)?;
    check_positive("s2.r10", s.s2.r10, 1e9)?;
    check_radius_ratio("s2.b", s.s2.b)?;
    check_positive("e2.r10_um", s.e2.r10_um, 1e9)?;
    if let Some(r) = s.e2.r20_um {
        check_positive("e2.r20_um", r, s.e2.r10_um)?;
    }
    if let Some(tau) = s.e2.tau_h {
        check_positive("e2.tau_h", tau, 1e9)?;
    }
    if let Some(v) = &s.e2.volume {
        v.validate("e2.volume")?;
    }
    match s.geometry {
        GeometrySpec::Spheres => {
            if s.e2.length.is_some() {
                return Err(FieldError::new(
                    "e2.length",
                    "a length law applies to cylinders only",
                ));
            }
            if s.time_unit_rule == TimeUnitRule::FusionTimes && s.e2.tau_h.is_none() {
                return Err(FieldError::new(
                    "e2.tau_h",
                    "time_unit_rule fusion_times needs e2.tau_h",
                ));
            }
        }
        GeometrySpec::Cylinders => {
            if s.s2.b != 1.0 {
                return Err(FieldError::new("s2.b", "cylinders are even: b must be 1"));
            }
            if let Some(l) = &s.e2.length {
                l.validate("e2.length")?;
            }
            if s.t1_fit.is_none() {
                check_derived_fusion_times(&s)?;
            }
        }
    }
    check("shift_h", s.shift_h, -1e9, 1e9)?;
    check_count("times_h", s.times_h.len(), 1, 64)?;
    for (i, &t) in s.times_h.iter().enumerate() {
        check(&format!("times_h[{i}]"), t, -1e9, 1e9)?;
    }
    check_count(
        "outline_points",
        s.outline_points,
        8,
        2000.min(limits.max_series_points),
    )?;
    s.accuracy.validate("accuracy")
}

/// The points of a time-unit fit: S1 (at least 3, increasing times) and E1 (at least 3, at two
/// distinct times or more), measuring one observable.
fn validate_time_unit_fit(
    path: &str,
    fit: &TimeUnitFitSpec,
    limits: &Limits,
) -> Result<(), FieldError> {
    let sim = &fit.simulation;
    let p = format!("{path}.simulation");
    check_count(&format!("{p}.t"), sim.t.len(), 3, limits.max_series_points)?;
    check_each(&format!("{p}.t"), &sim.t, TIME_RANGE.0, TIME_RANGE.1)?;
    if let Some(k) = sim.t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(FieldError::new(
            format!("{p}.t[{}]", k + 1),
            "simulation times must increase",
        ));
    }
    if sim.y.len() != sim.t.len() {
        return Err(FieldError::new(
            format!("{p}.y"),
            format!("needs {} values, one per time", sim.t.len()),
        ));
    }
    let (lo, hi) = sim.observable.measurable_range();
    check_each(&format!("{p}.y"), &sim.y, lo, hi)?;
    let exp = &fit.experiment;
    let p = format!("{path}.experiment");
    validate_series(&p, exp, limits)?;
    check_count(&format!("{p}.t"), exp.t.len(), 3, limits.max_series_points)?;
    if exp.t.iter().all(|&t| t == exp.t[0]) {
        return Err(FieldError::new(
            format!("{p}.t"),
            "needs at least two distinct times",
        ));
    }
    if exp.observable != sim.observable {
        return Err(FieldError::new(
            format!("{p}.observable"),
            "must be the simulation's observable: the fit compares their values",
        ));
    }
    if exp.aggregate == AggregateSpec::Smaller {
        return Err(FieldError::new(
            format!("{p}.aggregate"),
            "S1 and E1 are even pairs: the smaller aggregate exists only for b > 1",
        ));
    }
    if let Some(t1) = fit.initial_t1_h {
        check_positive(&format!("{path}.initial_t1_h"), t1, 1e9)?;
    }
    Ok(())
}

/// The six steps of section 2.5.4 derive τ*_E1 = τ_S1 T1 (≤ e1.tau_h when T1 comes from E1),
/// τ_E1 ≈ τ*_E1/c_a with c_a ≈ (1 + a0)/2, and τ_E2 = τ_E1 R0,E2/R0,E1; each must be a fusion
/// time the laws take (0 < τ < 1e12, `fusion::spheres::TAU_BELOW`), with 25 % room for the
/// protocol's c_a and its inversion steps, or the job would fail on it after submit.
fn check_derived_fusion_times(s: &PredictSpec) -> Result<(), FieldError> {
    use fusion::spheres::TAU_BELOW;
    let (field, tau_e1_star) = match (s.t1_h, s.e1.tau_h) {
        (Some(t1), _) => ("t1_h", s.s1.tau * t1),
        (None, tau) => ("e1.tau_h", tau.unwrap_or(0.0)),
    };
    let c_a = volume_loss_rule(s.e1.volume.map_or(1.0, |v| v.a0));
    let radius_ratio = s.e2.r10_um / s.e1.r0_um;
    let tau_e2 = (
        tau_e1_star * radius_ratio,
        1.25 * tau_e1_star / c_a * radius_ratio,
    );
    if tau_e1_star > 0.0 && tau_e1_star < TAU_BELOW && tau_e2.0 > 0.0 && tau_e2.1 < TAU_BELOW {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!(
                "gives tau*_E1 = {tau_e1_star:e} h and tau_E2 up to {:e} h (through e2.r10_um / \
                 e1.r0_um = {radius_ratio:e}): fusion times must lie in (0, {TAU_BELOW:e})",
                tau_e2.1
            ),
        ))
    }
}

fn law(v: &Option<VolumeLawSpec>) -> Result<Relaxation, JobError> {
    Ok(v.map_or(Ok(Relaxation::NONE), |v| v.law())?)
}

/// T1 by the direct fit of section 2.4.4: the fit's numbers in the summary, its plot and table.
fn calibrate_by_direct_fit(
    ctx: &mut JobContext,
    spec: &TimeUnitFitSpec,
    summary: &mut Map<String, Value>,
) -> Result<TimeUnitFit, JobError> {
    let sim = &spec.simulation;
    let simulation = Series {
        t: sim.t.clone(),
        y: sim.y.clone(),
        sigma: None,
        observable: sim.observable.into(),
        aggregate: fusion::fit::Aggregate::Larger,
    };
    let experiment = to_series(&spec.experiment)?;
    let initial_t1_h = spec
        .initial_t1_h
        .unwrap_or_else(|| time_span(&experiment.series.t) / time_span(&simulation.t));
    let fit = fit_time_unit(&simulation, &experiment.series, initial_t1_h)?;
    let (t1, shift) = (fit.time_unit, fit.shift);
    insert_estimate(summary, "t1_h", t1.value, t1.error);
    summary.insert("t1_min_err".into(), json!(t1.error * 60.0));
    insert_estimate(summary, "t1_shift_h", shift.value, shift.error);
    let goodness = &fit.goodness;
    summary.insert("t1_fit_chi_square".into(), json!(goodness.chi_square));
    summary.insert(
        "t1_fit_reduced_chi_square".into(),
        json!(goodness.reduced_chi_square),
    );
    summary.insert(
        "t1_fit_degrees_of_freedom".into(),
        json!(goodness.degrees_of_freedom),
    );
    summary.insert("t1_fit_rms_residual".into(), json!(goodness.rms_residual));
    summary.insert("t1_fit_r_squared".into(), json!(goodness.r_squared));
    time_unit_fit_plot(ctx, &fit, &simulation, &experiment)?;
    Ok(fit)
}

/// The span of a series' times.
fn time_span(t: &[f64]) -> f64 {
    let (lo, hi) = t
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &t| {
            (lo.min(t), hi.max(t))
        });
    hi - lo
}

/// Fig. 2.9(b): S1's series rescaled onto E1's hours with the fitted T1 and shift, over E1's
/// points; and the table behind it (series 0: S1, series 1: E1 with S1 interpolated there).
fn time_unit_fit_plot(
    ctx: &mut JobContext,
    fit: &TimeUnitFit,
    simulation: &Series,
    experiment: &MeasuredSeries,
) -> Result<(), JobError> {
    let rescaled: Vec<(f64, f64)> = simulation
        .t
        .iter()
        .zip(&simulation.y)
        .map(|(&t, &y)| (fit.experiment_time(t), y))
        .collect();
    let e = &experiment.series;
    let (t1, shift) = (fit.time_unit, fit.shift);
    output::svg(
        ctx,
        "time_unit_fit.svg",
        crate::plots::xy::render(&XyChart {
            title: format!(
                "S1 fitted onto E1 (section 2.4.4): T1 = {:.3} ± {:.3} min, shift = {:.2} ± {:.2} h",
                t1.value * 60.0,
                t1.error * 60.0,
                shift.value,
                shift.error
            ),
            x_label: "t / h".into(),
            y_label: axis_label(e.observable).into(),
            curves: vec![Curve {
                label: "S1 at t = shift + T1 t_S1".into(),
                points: rescaled.clone(),
                dashed: false,
            }],
            points: vec![Points {
                label: "E1".into(),
                points: e.t.iter().copied().zip(e.y.iter().copied()).collect(),
                errors: experiment.error_bars.clone(),
            }],
            y_range: None,
        }),
    )?;
    let simulation_rows = simulation
        .t
        .iter()
        .zip(&rescaled)
        .map(|(&t, &(t_h, y))| vec![0.0, t_h, t, y, 0.0, 0.0, y]);
    let experiment_rows = e.t.iter().enumerate().map(|(k, &t_h)| {
        let t = fit.simulation_time(t_h);
        vec![
            1.0,
            t_h,
            t,
            e.y[k],
            e.sigma.as_ref().map_or(0.0, |s| s[k]),
            experiment.error_bars.as_ref().map_or(0.0, |s| s[k]),
            interpolate(simulation, t),
        ]
    });
    output::csv(
        ctx,
        "time_unit_fit.csv",
        &[
            "series",
            "t_h",
            "t_cpd",
            "value",
            "sigma",
            "error_bar",
            "simulation",
        ],
        simulation_rows.chain(experiment_rows).collect::<Vec<_>>(),
    )
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: PredictSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let accuracy = s.accuracy.accuracy();
    let protocol = Protocol::default();
    let method = match s.method {
        MethodSpec::Protocol => EffectiveTimeMethod::Protocol,
        MethodSpec::Rule => EffectiveTimeMethod::Rule,
    };
    let mut summary = Map::new();
    let volume_e1 = law(&s.e1.volume)?;
    // Step 1 / Eq. 2.29: T1 = τ*_E1/τ_S1, unless given or fitted directly (section 2.4.4).
    let mut direct_fit = None;
    let t1_h = match (s.t1_h, &s.t1_fit, s.e1.tau_h) {
        (Some(t1), _, _) => t1,
        (None, Some(spec), _) => {
            let fit = calibrate_by_direct_fit(ctx, spec, &mut summary)?;
            direct_fit = Some(fit);
            fit.time_unit.value
        }
        (None, None, Some(tau_e1)) => {
            let tau_star = match method {
                EffectiveTimeMethod::Protocol => {
                    let model = FusionModel::spheres(1.0, volume_e1, accuracy)?;
                    effective_fusion_time(&model, tau_e1, protocol, accuracy)?.tau_star
                }
                EffectiveTimeMethod::Rule => tau_e1 * volume_loss_rule(volume_e1.final_value),
            };
            summary.insert("tau_star_h".into(), json!(tau_star));
            summary.insert("c_a".into(), json!(tau_star / tau_e1));
            calibration::time_unit(tau_star, s.s1.tau)
        }
        (None, None, None) => return Err(JobError::Failed("no calibration of T1".into())),
    };
    summary.insert("t1_h".into(), json!(t1_h));
    summary.insert("t1_min".into(), json!(t1_h * 60.0));
    ctx.progress(0.2);
    check_cancel(ctx)?;
    let volume_e2 = law(&s.e2.volume)?;
    let length_e2 = s.e2.length.map_or(Ok(Relaxation::NONE), |l| l.law())?;
    let (t2_h, model, r20_um) = match s.geometry {
        GeometrySpec::Spheres => {
            let t2_r =
                calibration::time_unit_by_radii(t1_h, s.e1.r0_um, s.e2.r10_um, s.s1.r0, s.s2.r10);
            summary.insert("t2_r_h".into(), json!(t2_r));
            summary.insert("t2_r_min".into(), json!(t2_r * 60.0));
            let t2_tau = match (s.e1.tau_h, s.e2.tau_h) {
                (Some(e1), Some(e2)) => {
                    let t =
                        calibration::time_unit_by_fusion_times(t1_h, e1, e2, s.s1.tau, s.s2.tau);
                    summary.insert("t2_tau_h".into(), json!(t));
                    summary.insert("t2_tau_min".into(), json!(t * 60.0));
                    Some(t)
                }
                _ => None,
            };
            let t2 = match (s.time_unit_rule, t2_tau) {
                (TimeUnitRule::FusionTimes, Some(t)) => t,
                _ => t2_r,
            };
            let model = FusionModel::spheres(s.s2.b, Relaxation::NONE, accuracy)?;
            (t2, model, s.e2.r20_um.unwrap_or(s.e2.r10_um / s.s2.b))
        }
        GeometrySpec::Cylinders => {
            let steps = cylinder_calibration(
                &CylinderCalibrationInput {
                    t1_h,
                    tau_s1: s.s1.tau,
                    volume_e1,
                    r0_e1_um: s.e1.r0_um,
                    r0_e2_um: s.e2.r10_um,
                    volume_e2,
                    length_e2,
                    tau_s2: s.s2.tau,
                    method,
                },
                protocol,
                accuracy,
            )?;
            summary.insert("tau_e1_star_h".into(), json!(steps.tau_e1_star_h));
            summary.insert("tau_e1_h".into(), json!(steps.tau_e1_h));
            summary.insert("tau_e2_h".into(), json!(steps.tau_e2_h));
            summary.insert("tau_e2_star_h".into(), json!(steps.tau_e2_star_h));
            let model = FusionModel::cylinders(Relaxation::NONE, Relaxation::NONE, accuracy)?;
            (steps.t2_h, model, s.e2.r10_um)
        }
    };
    summary.insert("t2_h".into(), json!(t2_h));
    summary.insert("t2_min".into(), json!(t2_h * 60.0));
    ctx.progress(0.5);
    check_cancel(ctx)?;
    let map = TimeMap {
        time_unit_h: t2_h,
        shift_h: s.shift_h,
    };
    let frames = predict_timeline(
        &model,
        s.s2.tau,
        s.s2.t0,
        map,
        s.e2.r10_um,
        r20_um,
        volume_e2,
        length_e2,
        &s.times_h,
        s.outline_points,
    )?;
    // Contours: one colour per time, solid with and dashed without the volume scaling.
    let outlines = frames
        .iter()
        .enumerate()
        .map(|(i, f)| Outline {
            label: if f.scaled {
                format!("{:.1} h", f.time_h)
            } else {
                String::new()
            },
            points: f.outline_um.clone(),
            color: i / 2,
            dashed: !f.scaled,
        })
        .collect();
    let geometry_name = match s.geometry {
        GeometrySpec::Spheres => "spheres",
        GeometrySpec::Cylinders => "cylinders (transaxial section)",
    };
    output::svg(
        ctx,
        "contours.svg",
        crate::plots::contours::render(&OutlineChart {
            title: format!("Predicted contours of {geometry_name}: solid scaled, dashed unscaled"),
            unit: "µm".into(),
            outlines,
        }),
    )?;
    let contour_rows = frames.iter().flat_map(|f| {
        f.outline_um
            .iter()
            .map(move |p| vec![f.time_h, f.scaled as u8 as f64, p[0], p[1]])
    });
    output::csv(
        ctx,
        "contours.csv",
        &["time_h", "scaled", "x_um", "y_um"],
        contour_rows.collect::<Vec<_>>(),
    )?;
    let timeline_rows = frames.iter().map(|f| {
        vec![
            f.time_h,
            f.scaled as u8 as f64,
            f.simulation_time,
            f.theta1_deg,
            f.theta2_deg,
            f.radius1_um,
            f.radius2_um,
            f.neck_radius_um,
        ]
    });
    output::csv(
        ctx,
        "timeline.csv",
        &[
            "time_h",
            "scaled",
            "simulation_time",
            "theta1_deg",
            "theta2_deg",
            "r1_um",
            "r2_um",
            "neck_um",
        ],
        timeline_rows.collect::<Vec<_>>(),
    )?;
    // The predicted reported curve in experimental hours.
    let t_end = s.times_h.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let onset_h = s.shift_h + t2_h * s.s2.t0;
    let hours = crate::jobs::artifacts::linspace(onset_h, t_end.max(onset_h + 1e-9), 200);
    let sim_times: Vec<f64> = hours.iter().map(|h| (h - s.shift_h) / t2_h).collect();
    let reported = model.reported(&sim_times, s.s2.tau, s.s2.t0)?;
    let q_name = if s.geometry == GeometrySpec::Spheres {
        "sin²θ₁"
    } else {
        "sin θ"
    };
    output::svg(
        ctx,
        "predicted_curve.svg",
        crate::plots::xy::render(&XyChart {
            title: format!("Predicted {q_name} of the experiment (T2 = {:.5} h)", t2_h),
            x_label: "t / h".into(),
            y_label: q_name.into(),
            curves: vec![Curve {
                label: "simulation law mapped with T2".into(),
                points: hours
                    .iter()
                    .copied()
                    .zip(reported.iter().copied())
                    .collect(),
                dashed: false,
            }],
            points: vec![],
            y_range: None,
        }),
    )?;
    output::csv(
        ctx,
        "predicted_curve.csv",
        &["time_h", "reported"],
        hours.iter().zip(&reported).map(|(&h, &q)| vec![h, q]),
    )?;
    let summary = Value::Object(summary);
    let mut results =
        json!({ "kind": "fusion.predict", "spec": spec, "summary": summary, "frames": frames });
    if let Some(fit) = direct_fit {
        results["t1_fit"] = json!(fit);
    }
    output::json(ctx, "results.json", &results)?;
    ctx.progress(1.0);
    Ok(summary)
}
