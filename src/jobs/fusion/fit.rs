//! `fusion.fit`: fits τ and t0 (with standard errors) of a chosen law to measured series, after
//! fitting (a0, λa) to volume data and (b0, λb) to length data when the model leaves them open.
//! `law: eq_2_28` fits the even-sphere approximation of Eq. 2.28 instead of the exact law, and
//! the exact law beside it, so that the thesis's procedure and its difference can be seen.
//! Plots in the manner of Figs 2.4–2.7 and 2.11–2.14.

use super::spec::{
    AccuracySpec, AggregateSpec, GeometrySpec, ModelSpec, ObservableSpec, TimeUnit, check_tau,
};
use crate::jobs::artifacts::{self as output, check_cancel, linspace};
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{check, check_count, check_each, parse};
use crate::plots::xy::{Curve, Points, XyChart};
use fusion::effective_time::{Protocol, effective_fusion_time};
use fusion::fit::{
    Aggregate, FitOptions, Observable, RelaxationFit, ReplicateWeighting, SMALLEST_RELATIVE_ERROR,
    Series, fit_fusion_until, fit_relaxation,
};
use fusion::model::Accuracy;
use fusion::{FusionError, FusionModel, Geometry, Relaxation};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

/// One measured contact-angle series: either `y` (optionally with `sigma`) or `replicates`
/// (several measurements at the same times, reduced to their mean, fitted with its standard
/// error SD/√m and drawn with the SD).
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SeriesSpec {
    pub t: Vec<f64>,
    #[serde(default)]
    pub y: Option<Vec<f64>>,
    #[serde(default)]
    pub sigma: Option<Vec<f64>>,
    #[serde(default)]
    pub replicates: Option<Vec<Vec<f64>>>,
    /// sin2_theta, sin_theta, theta_rad or theta_deg.
    pub observable: ObservableSpec,
    /// larger (θ1, default) or smaller (θ2) aggregate of an uneven pair.
    #[serde(default)]
    pub aggregate: AggregateSpec,
}

/// Volume (V/V0) or length (L/L0) measurements against time from their own origin.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LawDataSpec {
    pub t: Vec<f64>,
    pub value: Vec<f64>,
    #[serde(default)]
    pub sigma: Option<Vec<f64>>,
}

/// Measured radii R1/R10 against time (plotted with ρ0s and ρs).
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RadiusDataSpec {
    pub t: Vec<f64>,
    pub r_over_r0: Vec<f64>,
}

/// The contact-angle law a fit uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub enum FitLaw {
    /// The law of the model: Eqs 2.17 and 2.27 for spheres, 2.40 for cylinders, solved exactly.
    #[serde(rename = "exact")]
    Exact,
    /// Even spheres by the approximation of Eq. 2.28, sin²θ ≈ 1 − e^{−t/τ} (with a volume law,
    /// t → s(t) of Eq. 2.23); the exact law is fitted beside it for comparison.
    #[serde(rename = "eq_2_28")]
    Eq228,
}

impl FitLaw {
    pub fn name(self) -> &'static str {
        match self {
            FitLaw::Exact => "exact",
            FitLaw::Eq228 => "eq_2_28",
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FitSpec {
    /// The law to fit. A volume (length) law given here is enforced; left out, it is fitted to
    /// `volume_data` (`length_data`) when those are given, else volume (length) is conserved.
    pub model: ModelSpec,
    /// `exact` (default) or `eq_2_28` (even spheres only).
    #[serde(default)]
    pub law: Option<FitLaw>,
    #[serde(default)]
    pub time_unit: TimeUnit,
    pub series: Vec<SeriesSpec>,
    #[serde(default)]
    pub volume_data: Option<LawDataSpec>,
    #[serde(default)]
    pub length_data: Option<LawDataSpec>,
    #[serde(default)]
    pub radius_data: Option<RadiusDataSpec>,
    /// Hold t0 at this value.
    #[serde(default)]
    pub fixed_t0: Option<f64>,
    #[serde(default)]
    pub initial_tau: Option<f64>,
    #[serde(default)]
    pub initial_t0: Option<f64>,
    #[serde(default)]
    pub accuracy: AccuracySpec,
}

/// Times of measurements, in either time unit.
pub(super) const TIME_RANGE: (f64, f64) = (-1e12, 1e12);
/// Ratios to an initial value (V/V0, L/L0, R/R0).
const RATIO_RANGE: (f64, f64) = (0.0, 100.0);

fn validate_law_data(path: &str, d: &LawDataSpec, limits: &Limits) -> Result<(), FieldError> {
    check_count(&format!("{path}.t"), d.t.len(), 3, limits.max_series_points)?;
    check_each(&format!("{path}.t"), &d.t, TIME_RANGE.0, TIME_RANGE.1)?;
    if d.value.len() != d.t.len() {
        return Err(FieldError::new(
            format!("{path}.value"),
            format!("needs {} values, one per time", d.t.len()),
        ));
    }
    check_each(
        &format!("{path}.value"),
        &d.value,
        RATIO_RANGE.0,
        RATIO_RANGE.1,
    )?;
    if let Some(s) = &d.sigma {
        validate_sigma(&format!("{path}.sigma"), s, d.t.len(), 1.0)?;
    }
    Ok(())
}

/// One-sigma errors of values of full scale `scale`: in [1e-9, 10] × scale (a smaller one
/// would weigh its point by more than 1e18, `fusion::fit::SMALLEST_RELATIVE_ERROR`; a larger
/// one says nothing).
fn validate_sigma(path: &str, sigma: &[f64], n: usize, scale: f64) -> Result<(), FieldError> {
    if sigma.len() != n {
        return Err(FieldError::new(
            path,
            format!("needs {n} errors, one per time"),
        ));
    }
    check_each(path, sigma, SMALLEST_RELATIVE_ERROR * scale, 10.0 * scale)
}

/// Eq. 2.28 is the law of even spheres (b = 1, Eq. 2.27).
fn validate_law(law: Option<FitLaw>, model: &ModelSpec) -> Result<(), FieldError> {
    let even_spheres = model.geometry == GeometrySpec::Spheres && model.b == 1.0;
    if law == Some(FitLaw::Eq228) && !even_spheres {
        return Err(FieldError::new(
            "law",
            "eq_2_28 is the law of even spheres (Eq. 2.27 with rho = 1): it needs \
             model.geometry spheres and model.b = 1",
        ));
    }
    Ok(())
}

/// One measured series at `p`: its times, and `y` (with `sigma`) or `replicates`, within the
/// observable's measurable range.
pub(super) fn validate_series(
    p: &str,
    series: &SeriesSpec,
    limits: &Limits,
) -> Result<(), FieldError> {
    let n = series.t.len();
    check_count(&format!("{p}.t"), n, 1, limits.max_series_points)?;
    check_each(&format!("{p}.t"), &series.t, TIME_RANGE.0, TIME_RANGE.1)?;
    let (lo, hi) = series.observable.measurable_range();
    match (&series.y, &series.replicates) {
        (Some(y), None) => {
            if y.len() != n {
                return Err(FieldError::new(
                    format!("{p}.y"),
                    format!("needs {n} values, one per time"),
                ));
            }
            check_each(&format!("{p}.y"), y, lo, hi)?;
            if let Some(sigma) = &series.sigma {
                validate_sigma(&format!("{p}.sigma"), sigma, n, series.observable.scale())?;
            }
        }
        (None, Some(reps)) => {
            check_count(&format!("{p}.replicates"), reps.len(), 1, 1000)?;
            for (j, r) in reps.iter().enumerate() {
                if r.len() != n {
                    return Err(FieldError::new(
                        format!("{p}.replicates[{j}]"),
                        format!("needs {n} values, one per time"),
                    ));
                }
                check_each(&format!("{p}.replicates[{j}]"), r, lo, hi)?;
            }
            if series.sigma.is_some() {
                return Err(FieldError::new(
                    format!("{p}.sigma"),
                    "replicates give their own errors: leave sigma out",
                ));
            }
        }
        _ => return Err(FieldError::new(p, "give exactly one of y or replicates")),
    }
    Ok(())
}

pub fn validate(spec: &Value, limits: &Limits) -> Result<(), FieldError> {
    let s: FitSpec = parse(spec)?;
    s.model.validate("model")?;
    validate_law(s.law, &s.model)?;
    check_count("series", s.series.len(), 1, 64)?;
    let mut total = 0;
    for (i, series) in s.series.iter().enumerate() {
        let p = format!("series[{i}]");
        total += series.t.len();
        validate_series(&p, series, limits)?;
        if series.aggregate == AggregateSpec::Smaller && s.model.b == 1.0 {
            return Err(FieldError::new(
                format!("{p}.aggregate"),
                "the smaller aggregate exists only for b > 1",
            ));
        }
    }
    if total < if s.fixed_t0.is_some() { 2 } else { 3 } {
        return Err(FieldError::new(
            "series",
            "need at least 3 points in all (2 with fixed_t0)",
        ));
    }
    if let Some(d) = &s.volume_data {
        validate_law_data("volume_data", d, limits)?;
    }
    if let Some(d) = &s.length_data {
        if s.model.geometry != GeometrySpec::Cylinders {
            return Err(FieldError::new(
                "length_data",
                "length data apply to cylinders only",
            ));
        }
        validate_law_data("length_data", d, limits)?;
    }
    if let Some(r) = &s.radius_data {
        check_count("radius_data.t", r.t.len(), 1, limits.max_series_points)?;
        check_each("radius_data.t", &r.t, TIME_RANGE.0, TIME_RANGE.1)?;
        if r.r_over_r0.len() != r.t.len() {
            return Err(FieldError::new(
                "radius_data.r_over_r0",
                "needs one value per time",
            ));
        }
        check_each(
            "radius_data.r_over_r0",
            &r.r_over_r0,
            RATIO_RANGE.0,
            RATIO_RANGE.1,
        )?;
    }
    for (name, v) in [("fixed_t0", s.fixed_t0), ("initial_t0", s.initial_t0)] {
        if let Some(v) = v {
            check(name, v, -1e12, 1e12)?;
        }
    }
    if let Some(tau) = s.initial_tau {
        check_tau("initial_tau", tau)?;
    }
    s.accuracy.validate("accuracy")
}

/// A series ready to fit, with the error bars it is drawn with and, for replicates, how their
/// mean is weighted.
pub(super) struct MeasuredSeries {
    pub(super) series: Series,
    /// σ as given, or the replicates' SD (the fit weighs their mean by SD/√m).
    pub(super) error_bars: Option<Vec<f64>>,
    replicates: Option<ReplicateWeighting>,
}

pub(super) fn to_series(s: &SeriesSpec) -> Result<MeasuredSeries, JobError> {
    match (&s.y, &s.replicates) {
        (Some(y), _) => Ok(MeasuredSeries {
            series: Series {
                t: s.t.clone(),
                y: y.clone(),
                sigma: s.sigma.clone(),
                observable: s.observable.into(),
                aggregate: s.aggregate.into(),
            },
            error_bars: s.sigma.clone(),
            replicates: None,
        }),
        (None, Some(reps)) => {
            let mean = Series::from_replicates(
                s.t.clone(),
                reps,
                s.observable.into(),
                s.aggregate.into(),
            )?;
            Ok(MeasuredSeries {
                series: mean.series,
                error_bars: mean.standard_deviation,
                replicates: Some(mean.weighting),
            })
        }
        (None, None) => Err(JobError::Failed("series without values".into())),
    }
}

/// How the fit weighs its series, in words: weighted only when every series has errors.
fn weighting(measured: &[MeasuredSeries]) -> String {
    let overall = if measured.iter().all(|m| m.series.sigma.is_some()) {
        "weighted by the errors of every series"
    } else if measured.iter().any(|m| m.series.sigma.is_some()) {
        "unweighted (not every series has errors; tau_err from the scatter of the residuals)"
    } else {
        "unweighted (tau_err from the scatter of the residuals)"
    };
    let each = measured.iter().enumerate().map(|(i, m)| {
        let what = match (m.replicates, &m.series.sigma) {
            (Some(r), _) => r.description(),
            (None, Some(_)) => "y with its sigma".into(),
            (None, None) => "y without errors".into(),
        };
        format!("series[{i}]: {what}")
    });
    std::iter::once(overall.to_string())
        .chain(each)
        .collect::<Vec<_>>()
        .join("; ")
}

/// The axis label of an observable.
pub(super) fn axis_label(observable: Observable) -> &'static str {
    match observable {
        Observable::Sin2Theta => "sin²θ",
        Observable::SinTheta => "sin θ",
        Observable::ThetaRad => "θ / rad",
        Observable::ThetaDeg => "θ / degrees",
    }
}

pub(super) fn insert_estimate(map: &mut Map<String, Value>, name: &str, value: f64, error: f64) {
    map.insert(name.to_string(), json!(value));
    map.insert(format!("{name}_err"), json!(error));
}

fn insert_law(map: &mut Map<String, Value>, unit: TimeUnit, prefix: &str, fit: &RelaxationFit) {
    insert_estimate(map, prefix, fit.final_value.value, fit.final_value.error);
    let tname = unit.name(&format!("lambda_{}_inv", &prefix[..1]));
    insert_estimate(
        map,
        &tname,
        fit.relaxation_time.value,
        fit.relaxation_time.error,
    );
}

fn law_plot(
    ctx: &mut JobContext,
    name: &str,
    (title, y_label): (&str, &str),
    data: &LawDataSpec,
    law: Relaxation,
    power: i32,
    unit: TimeUnit,
) -> Result<(), JobError> {
    let t_end = data.t.iter().copied().fold(0.0, f64::max);
    let ts = linspace(0.0, t_end, 200);
    let model: Vec<(f64, f64)> = ts.iter().map(|&t| (t, law.value(t).powi(power))).collect();
    output::svg(
        ctx,
        &format!("{name}.svg"),
        crate::plots::xy::render(&XyChart {
            title: title.into(),
            x_label: format!("t / {}", unit.axis()),
            y_label: y_label.into(),
            curves: vec![Curve {
                label: format!(
                    "x∞ = {:.4}, 1/λ = {:.4}",
                    law.final_value,
                    1.0 / law.rate.max(1e-300)
                ),
                points: model,
                dashed: false,
            }],
            points: vec![Points {
                label: "data".into(),
                points: data
                    .t
                    .iter()
                    .copied()
                    .zip(data.value.iter().copied())
                    .collect(),
                errors: data.sigma.clone(),
            }],
            y_range: None,
        }),
    )?;
    let rows = data
        .t
        .iter()
        .zip(&data.value)
        .map(|(&t, &v)| vec![t, v, law.value(t).powi(power)]);
    output::csv(
        ctx,
        &format!("{name}.csv"),
        &["t", "measured", "model"],
        rows,
    )
}

/// The model of `law` with the given volume and length laws.
fn build_model(
    law: FitLaw,
    model: &ModelSpec,
    (volume, length): (Relaxation, Relaxation),
    accuracy: Accuracy,
) -> Result<FusionModel, FusionError> {
    match law {
        FitLaw::Exact => model.build_with(volume, length, accuracy),
        FitLaw::Eq228 => Ok(FusionModel::approximate_even_spheres(volume)),
    }
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: FitSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let accuracy = s.accuracy.accuracy();
    let unit = s.time_unit;
    let mut summary = Map::new();
    // Volume and length laws: enforced by the model, else fitted to the data, else conserved.
    let volume_fit = match (&s.model.volume, &s.volume_data) {
        (None, Some(d)) => Some(fit_relaxation(&d.t, &d.value, d.sigma.as_deref(), 3)?),
        _ => None,
    };
    let length_fit = match (&s.model.length, &s.length_data) {
        (None, Some(d)) => Some(fit_relaxation(&d.t, &d.value, d.sigma.as_deref(), 1)?),
        _ => None,
    };
    let volume = match &volume_fit {
        Some(f) => f.law(),
        None => s.model.volume_law()?,
    };
    let length = match &length_fit {
        Some(f) => f.law(),
        None => s.model.length_law()?,
    };
    if let Some(f) = &volume_fit {
        insert_law(&mut summary, unit, "a0", f);
    }
    if let Some(f) = &length_fit {
        insert_law(&mut summary, unit, "b0", f);
    }
    ctx.progress(0.1);
    check_cancel(ctx)?;
    let law = s.law.unwrap_or(FitLaw::Exact);
    let model = build_model(law, &s.model, (volume, length), accuracy)?;
    let geometry = model.geometry();
    let measured: Vec<MeasuredSeries> = s.series.iter().map(to_series).collect::<Result<_, _>>()?;
    let series: Vec<Series> = measured.iter().map(|m| m.series.clone()).collect();
    let options = FitOptions {
        fixed_t0: s.fixed_t0,
        initial_tau: s.initial_tau,
        initial_t0: s.initial_t0,
    };
    let fit = fit_fusion_until(&model, &series, options, &|| ctx.is_cancelled())?;
    if let Some(reason) = fit.undetermined_reason() {
        return Err(JobError::Failed(reason));
    }
    ctx.progress(0.5);
    check_cancel(ctx)?;
    insert_estimate(
        &mut summary,
        &unit.name("tau"),
        fit.tau.value,
        fit.tau.error,
    );
    match fit.t0 {
        Some(t0) => insert_estimate(&mut summary, &unit.name("t0"), t0.value, t0.error),
        None => {
            summary.insert(unit.name("t0"), json!(fit.t0_value));
        }
    }
    if let Some(law) = s.law {
        summary.insert("law".into(), json!(law.name()));
    }
    summary.insert("weighting".into(), json!(weighting(&measured)));
    summary.insert("chi_square".into(), json!(fit.goodness.chi_square));
    summary.insert(
        "reduced_chi_square".into(),
        json!(fit.goodness.reduced_chi_square),
    );
    summary.insert(
        "degrees_of_freedom".into(),
        json!(fit.goodness.degrees_of_freedom),
    );
    summary.insert("rms_residual".into(), json!(fit.goodness.rms_residual));
    summary.insert("r_squared".into(), json!(fit.goodness.r_squared));
    let has_laws = !volume.is_constant() || !length.is_constant();
    let conserving = model.conserving(accuracy)?;
    // With volume or length laws: τ* by the protocol, and the conserving law fitted to the same
    // data (the "effective fusion time obtained from fitting q0", Fig. 2.5).
    let conserving_fit = if has_laws {
        let e = effective_fusion_time(&model, fit.tau.value, Protocol::default(), accuracy)?;
        summary.insert(unit.name("tau_star"), json!(e.tau_star));
        summary.insert("tau_star_over_tau".into(), json!(e.ratio));
        let cf = fit_fusion_until(&conserving, &series, options, &|| ctx.is_cancelled())?;
        insert_estimate(
            &mut summary,
            &unit.name("tau_conserving_fit"),
            cf.tau.value,
            cf.tau.error,
        );
        Some(cf)
    } else {
        None
    };
    // Eq. 2.28: the exact law with the same volume law fitted to the same data, beside it.
    let exact_law_fit = if law == FitLaw::Eq228 {
        let exact = s.model.build_with(volume, length, accuracy)?;
        let ef = fit_fusion_until(&exact, &series, options, &|| ctx.is_cancelled())?;
        insert_estimate(
            &mut summary,
            &unit.name("tau_exact_law"),
            ef.tau.value,
            ef.tau.error,
        );
        Some((exact, ef))
    } else {
        None
    };
    ctx.progress(0.7);
    check_cancel(ctx)?;
    // Figures: the measured observable with the fitted law (and the conserving law).
    let all_t: Vec<f64> = series.iter().flat_map(|x| x.t.iter().copied()).collect();
    let t_min = all_t
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .min(fit.t0_value);
    let t_max = all_t.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let grid = linspace(fit.t0_value.max(t_min), t_max, 300);
    let states = model.states(&grid, fit.tau.value, fit.t0_value)?;
    let observables: Vec<(Observable, Aggregate)> = {
        let mut v: Vec<_> = series.iter().map(|x| (x.observable, x.aggregate)).collect();
        v.dedup();
        v
    };
    let mut curves = Vec::new();
    let mut curve_rows: Vec<Vec<f64>> = grid
        .iter()
        .zip(&states)
        .map(|(&t, st)| {
            vec![
                t,
                t - fit.t0_value,
                st.radius1_ratio,
                st.radius2_ratio,
                st.neck_ratio,
            ]
        })
        .collect();
    let mut header = vec![
        "t".to_string(),
        "dt".into(),
        "r1_over_r10".into(),
        "r2_over_r20".into(),
        "neck_over_r10".into(),
    ];
    for &(obs, agg) in &observables {
        let name = format!("{obs:?}_{agg:?}").to_lowercase();
        let values: Vec<f64> = states.iter().map(|st| obs.of_state(st, agg)).collect();
        curves.push(Curve {
            label: format!(
                "{}: τ = {:.4} ± {:.2}",
                if law == FitLaw::Eq228 {
                    "Eq. 2.28 fit"
                } else {
                    "fit"
                },
                fit.tau.value,
                fit.tau.error
            ),
            points: grid
                .iter()
                .map(|t| t - fit.t0_value)
                .zip(values.iter().copied())
                .collect(),
            dashed: false,
        });
        for (row, v) in curve_rows.iter_mut().zip(&values) {
            row.push(*v);
        }
        header.push(name.clone());
        if let Some(cf) = &conserving_fit {
            let cs = conserving.states(&grid, cf.tau.value, cf.t0_value)?;
            let cvalues: Vec<f64> = cs.iter().map(|st| obs.of_state(st, agg)).collect();
            curves.push(Curve {
                label: format!("conserving law: τ = {:.4}", cf.tau.value),
                points: grid
                    .iter()
                    .map(|t| t - fit.t0_value)
                    .zip(cvalues.iter().copied())
                    .collect(),
                dashed: true,
            });
            for (row, v) in curve_rows.iter_mut().zip(&cvalues) {
                row.push(*v);
            }
            header.push(format!("{name}_conserving"));
        }
        if let Some((exact, ef)) = &exact_law_fit {
            let es = exact.states(&grid, ef.tau.value, ef.t0_value)?;
            let evalues: Vec<f64> = es.iter().map(|st| obs.of_state(st, agg)).collect();
            curves.push(Curve {
                label: format!("exact law: τ = {:.4} ± {:.2}", ef.tau.value, ef.tau.error),
                points: grid
                    .iter()
                    .map(|t| t - fit.t0_value)
                    .zip(evalues.iter().copied())
                    .collect(),
                dashed: true,
            });
            for (row, v) in curve_rows.iter_mut().zip(&evalues) {
                row.push(*v);
            }
            header.push(format!("{name}_exact_law"));
        }
    }
    let points: Vec<Points> = series
        .iter()
        .zip(&measured)
        .enumerate()
        .map(|(i, (x, m))| Points {
            label: format!("series {} ({:?}, {:?})", i + 1, x.observable, x.aggregate)
                .to_lowercase(),
            points: x
                .t
                .iter()
                .map(|t| t - fit.t0_value)
                .zip(x.y.iter().copied())
                .collect(),
            errors: m.error_bars.clone(),
        })
        .collect();
    let y_label = axis_label(series[0].observable);
    let title = match geometry {
        Geometry::Spheres => format!(
            "Fusion of spheres (b = {}): {y_label} against Δt",
            s.model.b
        ),
        Geometry::Cylinders => format!("Fusion of cylinders: {y_label} against Δt"),
    };
    output::svg(
        ctx,
        "fit.svg",
        crate::plots::xy::render(&XyChart {
            title,
            x_label: format!("Δt = t − t0 / {}", unit.axis()),
            y_label: y_label.into(),
            curves,
            points,
            y_range: None,
        }),
    )?;
    let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
    output::csv(ctx, "fit_curve.csv", &header_refs, curve_rows)?;
    let data_rows = series
        .iter()
        .zip(&measured)
        .enumerate()
        .flat_map(|(i, (x, measured))| {
            let model_states = model
                .states(&x.t, fit.tau.value, fit.t0_value)
                .unwrap_or_default();
            x.t.iter().enumerate().map(move |(k, &t)| {
                let m = model_states
                    .get(k)
                    .map_or(f64::NAN, |st| x.observable.of_state(st, x.aggregate));
                vec![
                    i as f64,
                    t,
                    t - fit.t0_value,
                    x.y[k],
                    x.sigma.as_ref().map_or(0.0, |e| e[k]),
                    measured.error_bars.as_ref().map_or(0.0, |e| e[k]),
                    m,
                ]
            })
        });
    output::csv(
        ctx,
        "fit_data.csv",
        &[
            "series",
            "t",
            "dt",
            "measured",
            "sigma",
            "error_bar",
            "model",
        ],
        data_rows.collect::<Vec<_>>(),
    )?;
    // R/R0 against Δt: the volume-changing law ρs (or ρc) and the conserving ρ0.
    let conserving_states = conserving.states(&grid, fit.tau.value, fit.t0_value)?;
    let mut radius_curves = vec![Curve {
        label: "R₁/R₁₀, fitted law".into(),
        points: grid
            .iter()
            .zip(&states)
            .map(|(t, st)| (t - fit.t0_value, st.radius1_ratio))
            .collect(),
        dashed: false,
    }];
    if has_laws {
        radius_curves.push(Curve {
            label: "R₁/R₁₀, conserving (ρ0)".into(),
            points: grid
                .iter()
                .zip(&conserving_states)
                .map(|(t, st)| (t - fit.t0_value, st.radius1_ratio))
                .collect(),
            dashed: true,
        });
    }
    let radius_points = s.radius_data.as_ref().map(|r| Points {
        label: "measured R/R₀".into(),
        points: r
            .t
            .iter()
            .map(|t| t - fit.t0_value)
            .zip(r.r_over_r0.iter().copied())
            .collect(),
        errors: None,
    });
    output::svg(
        ctx,
        "radius.svg",
        crate::plots::xy::render(&XyChart {
            title: "R/R₀ against Δt".into(),
            x_label: format!("Δt / {}", unit.axis()),
            y_label: "R/R₀".into(),
            curves: radius_curves,
            points: radius_points.into_iter().collect(),
            y_range: None,
        }),
    )?;
    if let Some(d) = &s.volume_data {
        law_plot(
            ctx,
            "volume",
            ("Volume against time (Eq. 2.19)", "V/V₀"),
            d,
            volume,
            3,
            unit,
        )?;
    }
    if let Some(d) = &s.length_data {
        law_plot(
            ctx,
            "length",
            ("Length against time (Eq. 2.42)", "L/L₀"),
            d,
            length,
            1,
            unit,
        )?;
    }
    summary.insert("points".into(), json!(all_t.len()));
    let summary = Value::Object(summary);
    let mut results = json!({
        "kind": "fusion.fit",
        "spec": spec,
        "summary": summary,
        "fit": fit,
        "conserving_fit": conserving_fit,
        "volume_fit": volume_fit,
        "length_fit": length_fit,
    });
    if let Some((_, ef)) = &exact_law_fit {
        results["exact_law_fit"] = json!(ef);
    }
    output::json(ctx, "results.json", &results)?;
    ctx.progress(1.0);
    Ok(summary)
}
