//! Least-squares fits: (τ, t0) of any fusion law to contact-angle series; (a0, λa) to volume data;
//! (b0, λb) to length data; and the direct time-unit fit of a simulation onto an experiment
//! (section 2.4.4). Every parameter has a standard error.
//!
//! Residuals are taken in the space the data were measured in (sin²θ, sin θ, or θ): no arcsin of
//! a measured value is ever taken, so the ambiguity of sin θ past π/2 (contracting cylinders, the
//! smaller sphere of an uneven pair) does not arise.
//!
//! A free t0 is fitted globally over the sample intervals (see `onset`): the law is zero before
//! contact, which gives the surface one local minimum per interval.

use crate::error::{FusionError, Result, check_range};
use crate::lsq;
use crate::model::{AngleCurve, FusionModel, ModelState};
use crate::onset::{SampleTimes, lowest_minimum};
use crate::relaxation::Relaxation;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

/// What a series measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observable {
    /// sin²θ = (r/R)², Eq. 2.24.
    Sin2Theta,
    /// sin θ = r/R, Eq. 2.41.
    SinTheta,
    ThetaRad,
    ThetaDeg,
}

/// Which aggregate's angle: the larger (θ1) or the smaller (θ2) of an uneven pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    #[default]
    Larger,
    Smaller,
}

/// The smallest one-sigma error a value may carry, relative to its observable's full scale: a
/// smaller one would weigh its point by more than 1e18.
pub const SMALLEST_RELATIVE_ERROR: f64 = 1e-9;

impl Observable {
    /// The full scale of the observable: 1 (sin²θ, sin θ), π (θ in rad) or 180 (θ in degrees).
    pub fn full_scale(self) -> f64 {
        match self {
            Observable::Sin2Theta | Observable::SinTheta => 1.0,
            Observable::ThetaRad => std::f64::consts::PI,
            Observable::ThetaDeg => 180.0,
        }
    }

    pub fn of_angle(self, theta: f64) -> f64 {
        match self {
            Observable::Sin2Theta => theta.sin().powi(2),
            Observable::SinTheta => theta.sin(),
            Observable::ThetaRad => theta,
            Observable::ThetaDeg => theta.to_degrees(),
        }
    }

    pub fn of_state(self, state: &ModelState, aggregate: Aggregate) -> f64 {
        self.of_angles((state.theta1, state.theta2), aggregate)
    }

    pub fn of_angles(self, angles: (f64, f64), aggregate: Aggregate) -> f64 {
        self.of_angle(match aggregate {
            Aggregate::Larger => angles.0,
            Aggregate::Smaller => angles.1,
        })
    }
}

/// One measured series: times, values, optional one-sigma errors.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub t: Vec<f64>,
    pub y: Vec<f64>,
    pub sigma: Option<Vec<f64>>,
    pub observable: Observable,
    pub aggregate: Aggregate,
}

impl Series {
    pub fn validate(&self, max_points: usize) -> Result<()> {
        let n = self.t.len();
        if n != self.y.len() {
            return Err(FusionError::Series(format!(
                "{n} times but {} values",
                self.y.len()
            )));
        }
        if n > max_points {
            return Err(FusionError::Series(format!(
                "{n} points exceed the limit {max_points}"
            )));
        }
        if let Some(s) = &self.sigma {
            if s.len() != n {
                return Err(FusionError::Series(format!(
                    "{n} values but {} errors",
                    s.len()
                )));
            }
            if s.iter().any(|&e| !(e.is_finite() && e > 0.0)) {
                return Err(FusionError::Series("errors must be finite and > 0".into()));
            }
        }
        if self.t.iter().chain(&self.y).any(|v| !v.is_finite()) {
            return Err(FusionError::Series(
                "times and values must be finite".into(),
            ));
        }
        Ok(())
    }

    /// The mean of replicate series measured at the same times (as in Figs 2.11 and 2.13),
    /// weighted by its standard error SD/√m: the error of a mean of m measurements, not the
    /// scatter SD of one (which made every τ error √m too large). Where the replicates agree
    /// exactly the standard error is 0, and the mean is left unweighted (see
    /// [`ReplicateWeighting::Identical`]).
    pub fn from_replicates(
        t: Vec<f64>,
        replicates: &[Vec<f64>],
        observable: Observable,
        aggregate: Aggregate,
    ) -> Result<ReplicateMean> {
        let n = t.len();
        if replicates.is_empty() || replicates.iter().any(|r| r.len() != n) {
            return Err(FusionError::Series(format!(
                "every replicate needs {n} values, one per time"
            )));
        }
        let count = replicates.len();
        let m = count as f64;
        let mean: Vec<f64> = (0..n)
            .map(|i| replicates.iter().map(|r| r[i]).sum::<f64>() / m)
            .collect();
        let standard_deviation: Option<Vec<f64>> = (count > 1).then(|| {
            (0..n)
                .map(|i| {
                    let var = replicates
                        .iter()
                        .map(|r| (r[i] - mean[i]).powi(2))
                        .sum::<f64>()
                        / (m - 1.0);
                    var.sqrt()
                })
                .collect()
        });
        let standard_error: Option<Vec<f64>> = standard_deviation
            .as_ref()
            .map(|sd| sd.iter().map(|s| s / m.sqrt()).collect());
        let smallest = SMALLEST_RELATIVE_ERROR * observable.full_scale();
        let agreeing = standard_error
            .as_ref()
            .map_or(0, |se| se.iter().filter(|&&e| e < smallest).count());
        let (sigma, weighting) = match standard_error {
            None => (None, ReplicateWeighting::Single),
            Some(_) if agreeing > 0 => (
                None,
                ReplicateWeighting::Identical {
                    replicates: count,
                    times: agreeing,
                },
            ),
            Some(se) => (
                Some(se),
                ReplicateWeighting::StandardError { replicates: count },
            ),
        };
        Ok(ReplicateMean {
            series: Series {
                t,
                y: mean,
                sigma,
                observable,
                aggregate,
            },
            standard_deviation,
            weighting,
        })
    }
}

/// The mean of replicate series, ready to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplicateMean {
    /// `y` the mean, `sigma` its standard error (None when the mean is unweighted).
    pub series: Series,
    /// The replicates' standard deviation at each time, their scatter (the error bars of
    /// Figs 2.11 and 2.13); None for a single replicate.
    pub standard_deviation: Option<Vec<f64>>,
    pub weighting: ReplicateWeighting,
}

/// How the mean of replicates is weighted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplicateWeighting {
    /// By the standard error of the mean of `replicates` series, SD/√replicates.
    StandardError { replicates: usize },
    /// One replicate: no error to weigh by.
    Single,
    /// The replicates agree at `times` times to within [`SMALLEST_RELATIVE_ERROR`] of the full
    /// scale: a standard error of 0 would weigh those points without bound (τ = 19 ± 4e-10 h
    /// from three identical series), so the mean is unweighted and the errors come from the
    /// scatter of the residuals.
    Identical { replicates: usize, times: usize },
}

impl ReplicateWeighting {
    /// The weighting in words, for a job's summary.
    pub fn description(self) -> String {
        match self {
            ReplicateWeighting::StandardError { replicates } => format!(
                "the mean of {replicates} replicates, weighted by its standard error \
                 (SD/√{replicates}); the error bars show the SD"
            ),
            ReplicateWeighting::Single => "one replicate, without errors".into(),
            ReplicateWeighting::Identical { replicates, times } => format!(
                "the mean of {replicates} replicates, unweighted: they agree exactly at {times} \
                 time(s), where their standard error is 0"
            ),
        }
    }
}

/// A fitted parameter with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub error: f64,
}

/// Goodness of fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Goodness {
    /// Σ (residual/σ)² (σ = 1 without errors).
    pub chi_square: f64,
    pub degrees_of_freedom: usize,
    pub reduced_chi_square: f64,
    /// RMS of the raw residuals.
    pub rms_residual: f64,
    /// 1 − SSR/SST on the raw values.
    pub r_squared: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FusionFit {
    pub tau: Estimate,
    /// None when t0 was held fixed.
    pub t0: Option<Estimate>,
    pub t0_value: f64,
    pub goodness: Goodness,
}

impl FusionFit {
    /// Whether the data determine τ: its standard error is finite and smaller than τ. A fit
    /// with τ = 1.2e7 ± 2.7e11 says only that the series does not fix τ.
    pub fn determines_tau(&self) -> bool {
        self.tau.error.is_finite() && self.tau.error < self.tau.value
    }

    /// Why the fit is no result, when [`FusionFit::determines_tau`] is false.
    pub fn undetermined_reason(&self) -> Option<String> {
        (!self.determines_tau()).then(|| {
            format!(
                "the series does not determine tau: the fit gives tau = {:.4e} +- {:.4e} (the \
                 error exceeds the value); a longer run, more frames or a smaller time step may",
                self.tau.value, self.tau.error
            )
        })
    }
}

/// Options of the (τ, t0) fit.
#[derive(Debug, Clone, Copy, Default)]
pub struct FitOptions {
    /// Hold t0 at this value instead of fitting it (a free t0 is fitted globally, `onset`).
    pub fixed_t0: Option<f64>,
    pub initial_tau: Option<f64>,
    pub initial_t0: Option<f64>,
}

fn goodness(series: &[&Series], raw: &[f64], weighted: &DVector<f64>, params: usize) -> Goodness {
    let values: Vec<f64> = series.iter().flat_map(|s| s.y.iter().copied()).collect();
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let sst: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
    let ssr: f64 = raw.iter().map(|r| r * r).sum();
    let dof = n.saturating_sub(params);
    let chi_square = weighted.norm_squared();
    Goodness {
        chi_square,
        degrees_of_freedom: dof,
        reduced_chi_square: chi_square / dof.max(1) as f64,
        rms_residual: (ssr / n as f64).sqrt(),
        r_squared: if sst > 0.0 { 1.0 - ssr / sst } else { 0.0 },
    }
}

/// The angle curve of the last τ, reused while only t0 moves (the grid's inner loop and the
/// t0 column of the Jacobian): for contracting cylinders each new τ is an ODE solve.
struct CurveCache<'a> {
    model: &'a FusionModel,
    t_max: f64,
    last: RefCell<Option<AngleCurve<'a>>>,
}

impl<'a> CurveCache<'a> {
    fn new(model: &'a FusionModel, series: &[&Series]) -> Self {
        let t_max = series
            .iter()
            .flat_map(|s| s.t.iter().copied())
            .fold(f64::NEG_INFINITY, f64::max);
        CurveCache {
            model,
            t_max,
            last: RefCell::new(None),
        }
    }

    /// Raw residuals model − data for all series, in order.
    fn residuals(&self, series: &[&Series], tau: f64, t0: f64) -> Result<Vec<f64>> {
        if !t0.is_finite() {
            return Err(FusionError::Parameter {
                name: "t0",
                value: t0,
                allowed: "finite",
            });
        }
        let dt_end = self.t_max - t0;
        let mut last = self.last.borrow_mut();
        let reuse = last
            .as_ref()
            .is_some_and(|c| c.tau() == tau && c.covers(dt_end));
        if !reuse {
            // Solve a little beyond the need, so that small t0 steps keep the curve.
            *last = Some(
                self.model
                    .angle_curve(tau, 1.25 * dt_end.max(0.0) + 0.1 * tau)?,
            );
        }
        let curve = last.as_ref().expect("set above");
        let mut out = Vec::new();
        for s in series {
            out.extend(s.t.iter().zip(&s.y).map(|(&t, y)| {
                s.observable
                    .of_angles(curve.contact_angles(t - t0), s.aggregate)
                    - y
            }));
        }
        Ok(out)
    }
}

fn weights(series: &[&Series]) -> (Vec<f64>, bool) {
    let has_errors = series.iter().all(|s| s.sigma.is_some());
    let w = series
        .iter()
        .flat_map(|s| match (&s.sigma, has_errors) {
            (Some(e), true) => e.iter().map(|e| 1.0 / e).collect::<Vec<_>>(),
            _ => vec![1.0; s.t.len()],
        })
        .collect();
    (w, has_errors)
}

/// The series of a simulated fusion, unweighted: `observable` of θ1 (the larger aggregate) at
/// times `t`, and of θ2 (the smaller) when `theta2` is given (an uneven pair).
pub fn contact_angle_series(
    observable: Observable,
    t: &[f64],
    theta1: &[f64],
    theta2: Option<&[f64]>,
) -> Vec<Series> {
    let series = |angles: &[f64], aggregate| Series {
        t: t.to_vec(),
        y: angles.iter().map(|&a| observable.of_angle(a)).collect(),
        sigma: None,
        observable,
        aggregate,
    };
    let mut all = vec![series(theta1, Aggregate::Larger)];
    all.extend(theta2.map(|angles| series(angles, Aggregate::Smaller)));
    all
}

/// Frames with the aggregates in contact (θ1 > 0) that a simulated fusion needs before its τ and
/// t0 are fitted: before contact the angle is 0 and says nothing about either.
pub const MIN_CONTACT_FRAMES: usize = 4;

/// `fit_fusion` of a simulation's contact-angle series (default options) once the first series
/// has [`MIN_CONTACT_FRAMES`] frames in contact; None before that or when the fit fails.
pub fn fit_simulated_fusion(model: &FusionModel, series: &[Series]) -> Option<FusionFit> {
    let in_contact = series
        .first()
        .map_or(0, |s| s.y.iter().filter(|&&y| y > 0.0).count());
    (in_contact >= MIN_CONTACT_FRAMES)
        .then(|| fit_fusion(model, series, FitOptions::default()).ok())
        .flatten()
}

/// Fits τ and t0 (or τ alone) of `model` to one or more series: the lowest χ² over every
/// onset (see `onset`), from the best point of a coarse grid, unless started elsewhere.
pub fn fit_fusion(
    model: &FusionModel,
    series: &[Series],
    options: FitOptions,
) -> Result<FusionFit> {
    fit_fusion_until(model, series, options, &|| false)
}

/// [`fit_fusion`], polling `cancelled` at every evaluation of the residuals (each a solve of
/// the law at every time): `FusionError::Cancelled` once it is true.
pub fn fit_fusion_until(
    model: &FusionModel,
    series: &[Series],
    options: FitOptions,
    cancelled: &dyn Fn() -> bool,
) -> Result<FusionFit> {
    let result = fit_fusion_polling(model, series, options, cancelled);
    if cancelled() {
        return Err(FusionError::Cancelled);
    }
    result
}

fn fit_fusion_polling(
    model: &FusionModel,
    series: &[Series],
    options: FitOptions,
    cancelled: &dyn Fn() -> bool,
) -> Result<FusionFit> {
    if series.is_empty() {
        return Err(FusionError::Series("no series to fit".into()));
    }
    for s in series {
        s.validate(usize::MAX)?;
    }
    let refs: Vec<&Series> = series.iter().collect();
    let (w, has_errors) = weights(&refs);
    let all_t: Vec<f64> = series.iter().flat_map(|s| s.t.iter().copied()).collect();
    let t_min = all_t.iter().copied().fold(f64::INFINITY, f64::min);
    let t_max = all_t.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = (t_max - t_min).max(1e-12);
    let cache = CurveCache::new(model, &refs);
    let weighted = |tau: f64, t0: f64| -> Result<DVector<f64>> {
        if cancelled() {
            return Err(FusionError::Cancelled);
        }
        let raw = cache.residuals(&refs, tau, t0)?;
        Ok(DVector::from_iterator(
            raw.len(),
            raw.iter().zip(&w).map(|(r, w)| r * w),
        ))
    };
    // Start from the best point of a coarse grid over ln τ and t0, unless given.
    // The grid only ranks starting points: an ODE law is solved there at a loose tolerance.
    let coarse_model = model.with_ode_tolerance(1e-6)?;
    let coarse_cache = CurveCache::new(&coarse_model, &refs);
    let coarse = |tau: f64, t0: f64| -> Result<f64> {
        if cancelled() {
            return Err(FusionError::Cancelled);
        }
        let raw = coarse_cache.residuals(&refs, tau, t0)?;
        Ok(raw.iter().zip(&w).map(|(r, w)| (r * w).powi(2)).sum())
    };
    let (tau_start, t0_start) = match (options.initial_tau, options.initial_t0.or(options.fixed_t0))
    {
        (Some(tau), Some(t0)) => (tau, t0),
        (tau_given, t0_given) => {
            let mut best = (f64::INFINITY, span, t_min);
            let taus: Vec<f64> = match tau_given {
                Some(t) => vec![t],
                None => (0..13)
                    .map(|k| span * 10f64.powf(-2.0 + 3.0 * k as f64 / 12.0))
                    .collect(),
            };
            let t0s: Vec<f64> = match t0_given {
                Some(t) => vec![t],
                None => (0..7)
                    .map(|k| t_min - span * (k as f64 / 6.0 - 0.25))
                    .collect(),
            };
            for &tau in &taus {
                for &t0 in &t0s {
                    if let Ok(ssr) = coarse(tau, t0)
                        && ssr < best.0
                    {
                        best = (ssr, tau, t0);
                    }
                }
            }
            (best.1, best.2)
        }
    };
    let tau_step = 1e-6;
    let t0_step = 1e-6 * span;
    let fit = match options.fixed_t0 {
        Some(t0) => lsq::minimize(|p| weighted(p[0].exp(), t0), &[tau_start.ln()], &[tau_step])?,
        None => {
            let local_fit = |ln_tau: f64, t0: f64| {
                lsq::minimize(
                    |p| weighted(p[0].exp(), p[1]),
                    &[ln_tau, t0],
                    &[tau_step, t0_step],
                )
            };
            let chi_square = |ln_tau: f64, t0: f64| Ok(weighted(ln_tau.exp(), t0)?.norm_squared());
            // Out of contact the law is 0 and a point's weighted residual is −y/σ.
            let samples = SampleTimes::new(
                series
                    .iter()
                    .flat_map(|s| s.t.iter().zip(&s.y))
                    .zip(&w)
                    .map(|((&t, &y), w)| (t, y * w)),
            );
            let first = local_fit(tau_start.ln(), t0_start)?;
            lowest_minimum(&samples, &chi_square, &local_fit, first)?
        }
    };
    let errors = fit.standard_errors(!has_errors);
    let tau = fit.params[0].exp();
    let t0_value = options.fixed_t0.unwrap_or_else(|| fit.params[1]);
    let raw = cache.residuals(&refs, tau, t0_value)?;
    let weighted_res = weighted(tau, t0_value)?;
    Ok(FusionFit {
        // σ_τ = τ σ_lnτ (delta method).
        tau: Estimate {
            value: tau,
            error: tau * errors[0],
        },
        t0: options.fixed_t0.is_none().then(|| Estimate {
            value: t0_value,
            error: errors[1],
        }),
        t0_value,
        goodness: goodness(&refs, &raw, &weighted_res, fit.params.len()),
    })
}

/// A fitted relaxation law x(t) = x∞ + (1 − x∞)e^{−λt}.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RelaxationFit {
    /// a0 or b0.
    pub final_value: Estimate,
    /// λ (inverse time).
    pub rate: Estimate,
    /// 1/λ (time), error by the delta method.
    pub relaxation_time: Estimate,
    pub goodness: Goodness,
}

impl RelaxationFit {
    pub fn law(&self) -> Relaxation {
        Relaxation {
            final_value: self.final_value.value,
            rate: self.rate.value,
        }
    }
}

/// Fits a relaxation law to (t, value) with value = x(t)^power: power 3 for volume data V/V0 = a³
/// (Eq. 2.19), 1 for length data L/L0 = z (Eq. 2.42) or for R_s/R_s0 = a. Times from the series'
/// own origin (the first measurement of V0 or L0 at t = 0).
pub fn fit_relaxation(
    t: &[f64],
    value: &[f64],
    sigma: Option<&[f64]>,
    power: i32,
) -> Result<RelaxationFit> {
    let series = Series {
        t: t.to_vec(),
        y: value.to_vec(),
        sigma: sigma.map(|s| s.to_vec()),
        observable: Observable::ThetaRad,
        aggregate: Aggregate::Larger,
    };
    series.validate(usize::MAX)?;
    if t.len() < 3 {
        return Err(FusionError::Series(
            "a relaxation law needs at least 3 points".into(),
        ));
    }
    let w: Vec<f64> = match sigma {
        Some(s) => s.iter().map(|e| 1.0 / e).collect(),
        None => vec![1.0; t.len()],
    };
    let span = t.iter().copied().fold(0.0, f64::max).max(1e-12);
    // Parameters: x∞ and ln λ.
    let raw = |p: &DVector<f64>| -> Vec<f64> {
        let law = Relaxation {
            final_value: p[0],
            rate: p[1].exp(),
        };
        t.iter()
            .zip(value)
            .map(|(&t, &v)| law.value(t).powi(power) - v)
            .collect()
    };
    let residual = |p: &DVector<f64>| -> Result<DVector<f64>> {
        Ok(DVector::from_iterator(
            t.len(),
            raw(p).iter().zip(&w).map(|(r, w)| r * w),
        ))
    };
    // Initial guess: the last value as the plateau, the mid-span as the relaxation time.
    let last = value
        .last()
        .copied()
        .unwrap_or(1.0)
        .max(1e-6)
        .powf(1.0 / power as f64);
    let mut best = (f64::INFINITY, [last, (2.0 / span).ln()]);
    for k in 0..20 {
        for x_inf in [0.5 * last, last, (last + 1.0) / 2.0, 0.9 * last] {
            let p = DVector::from_vec(vec![
                x_inf,
                (10f64.powf(-1.0 + 3.0 * k as f64 / 19.0) / span).ln(),
            ]);
            let ssr = residual(&p)?.norm_squared();
            if ssr < best.0 {
                best = (ssr, [p[0], p[1]]);
            }
        }
    }
    let fit = lsq::minimize(residual, &best.1, &[1e-7, 1e-6])?;
    let errors = fit.standard_errors(sigma.is_none());
    let rate = fit.params[1].exp();
    let raw_res = raw(&fit.params);
    let weighted = residual(&fit.params)?;
    Ok(RelaxationFit {
        final_value: Estimate {
            value: fit.params[0],
            error: errors[0],
        },
        rate: Estimate {
            value: rate,
            error: rate * errors[1],
        },
        relaxation_time: Estimate {
            value: 1.0 / rate,
            error: errors[1] / rate,
        },
        goodness: goodness(&[&series], &raw_res, &weighted, 2),
    })
}

/// The direct time-unit fit of section 2.4.4 (Fig. 2.9b): T (experiment time unit per
/// simulation time unit, T1 of Eq. 2.29 found without τ) and the shift (experiment time of
/// simulation time 0), with standard errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimeUnitFit {
    pub time_unit: Estimate,
    pub shift: Estimate,
    pub goodness: Goodness,
}

impl TimeUnitFit {
    /// The experiment time of a simulation time, t_E = shift + T t_S.
    pub fn experiment_time(&self, simulation_time: f64) -> f64 {
        self.shift.value + self.time_unit.value * simulation_time
    }

    /// The simulation time of an experiment time, t_S = (t_E − shift)/T.
    pub fn simulation_time(&self, experiment_time: f64) -> f64 {
        (experiment_time - self.shift.value) / self.time_unit.value
    }
}

/// A series' value at time `t` (its own time unit), interpolated linearly between its points
/// and held at its end values outside its range; the times must increase.
pub fn interpolate(series: &Series, t: f64) -> f64 {
    let (ts, ys) = (&series.t, &series.y);
    let k = ts.partition_point(|&x| x < t);
    if k == 0 {
        ys[0]
    } else if k >= ts.len() {
        ys[ts.len() - 1]
    } else {
        let f = (t - ts[k - 1]) / (ts[k] - ts[k - 1]);
        ys[k - 1] + f * (ys[k] - ys[k - 1])
    }
}

/// Fits experiment(t) ≈ simulation((t − shift)/T) for T and the shift (section 2.4.4), the
/// simulation interpolated by [`interpolate`]. The experiment's errors weigh the residuals when
/// given (covariance (JᵀJ)⁻¹), else the covariance is s²(JᵀJ)⁻¹ from the residuals' scatter;
/// the simulation series is taken as exact, so its own noise enters the errors only through
/// that scatter. T is fitted as ln T (error by the delta method), starting from the best point
/// of a grid over [0.1, 10] × `initial_time_unit` and shifts within ± the experiment's span.
pub fn fit_time_unit(
    simulation: &Series,
    experiment: &Series,
    initial_time_unit: f64,
) -> Result<TimeUnitFit> {
    check_range(
        "initial_time_unit",
        initial_time_unit,
        f64::MIN_POSITIVE,
        f64::MAX,
        "a finite number > 0",
    )?;
    simulation.validate(usize::MAX)?;
    experiment.validate(usize::MAX)?;
    if simulation.observable != experiment.observable {
        return Err(FusionError::Series(
            "simulation and experiment must measure the same observable".into(),
        ));
    }
    if simulation.t.len() < 2 || simulation.t.windows(2).any(|w| w[1] <= w[0]) {
        return Err(FusionError::Series("simulation times must increase".into()));
    }
    let sim_at = |t: f64| interpolate(simulation, t);
    let (w, has_errors) = weights(&[experiment]);
    let raw = |p: &DVector<f64>| -> Vec<f64> {
        let unit = p[0].exp();
        experiment
            .t
            .iter()
            .zip(&experiment.y)
            .map(|(&t, &y)| sim_at((t - p[1]) / unit) - y)
            .collect()
    };
    let residual = |p: &DVector<f64>| -> Result<DVector<f64>> {
        Ok(DVector::from_iterator(
            experiment.t.len(),
            raw(p).iter().zip(&w).map(|(r, w)| r * w),
        ))
    };
    let span_e = experiment
        .t
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        - experiment.t.iter().copied().fold(f64::INFINITY, f64::min);
    let mut best = (f64::INFINITY, [initial_time_unit.ln(), 0.0]);
    for k in 0..41 {
        let unit = initial_time_unit * 10f64.powf(-1.0 + k as f64 / 20.0);
        for j in 0..21 {
            let shift = span_e * (j as f64 / 10.0 - 1.0);
            let p = DVector::from_vec(vec![unit.ln(), shift]);
            let ssr = residual(&p)?.norm_squared();
            if ssr < best.0 {
                best = (ssr, [p[0], p[1]]);
            }
        }
    }
    let fit = lsq::minimize(residual, &best.1, &[1e-6, 1e-6 * span_e.max(1e-9)])?;
    let errors = fit.standard_errors(!has_errors);
    let unit = fit.params[0].exp();
    let raw_res = raw(&fit.params);
    let weighted = residual(&fit.params)?;
    Ok(TimeUnitFit {
        time_unit: Estimate {
            value: unit,
            error: unit * errors[0],
        },
        shift: Estimate {
            value: fit.params[1],
            error: errors[1],
        },
        goodness: goodness(&[experiment], &raw_res, &weighted, 2),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Relaxation;
    use crate::model::Accuracy;

    /// A simulated even pair: θ1 only; no fit before four frames in contact, τ recovered after.
    /// A cancel during a fit ends it with `Cancelled`, after as many residual evaluations as
    /// it took to notice, never with a result.
    #[test]
    fn a_fit_stops_when_cancelled() {
        let model = FusionModel::spheres(1.0, Relaxation::NONE, Accuracy::default()).unwrap();
        let t: Vec<f64> = (0..40).map(|k| k as f64).collect();
        let states = model.states(&t, 12.0, 2.0).unwrap();
        let theta1: Vec<f64> = states.iter().map(|s| s.theta1).collect();
        let series = contact_angle_series(Observable::Sin2Theta, &t, &theta1, None);
        for n in [0, 5, 60] {
            let calls = std::cell::Cell::new(0);
            let cancelled = || {
                calls.set(calls.get() + 1);
                calls.get() > n
            };
            let result = fit_fusion_until(&model, &series, FitOptions::default(), &cancelled);
            assert_eq!(result.map(|_| ()), Err(FusionError::Cancelled), "after {n}");
        }
        let done = fit_fusion_until(&model, &series, FitOptions::default(), &|| false).unwrap();
        assert!((done.tau.value - 12.0).abs() < 1e-6 * 12.0);
    }

    /// The mean of m replicates is weighted by SD/√m; replicates that agree exactly somewhere
    /// leave it unweighted, and one replicate has no errors.
    #[test]
    fn replicates_are_weighted_by_the_standard_error_of_their_mean() {
        let t = vec![1.0, 2.0, 3.0];
        let reps = vec![
            vec![0.1, 0.5, 0.8],
            vec![0.3, 0.5, 0.9],
            vec![0.2, 0.5, 1.0],
            vec![0.2, 0.5, 0.9],
        ];
        let mean =
            Series::from_replicates(t.clone(), &reps, Observable::SinTheta, Aggregate::Larger)
                .unwrap();
        assert_eq!(
            mean.weighting,
            ReplicateWeighting::Identical {
                replicates: 4,
                times: 1
            }
        );
        assert_eq!(mean.series.sigma, None);
        let sd = mean.standard_deviation.as_ref().unwrap();
        assert!((sd[0] - (0.02f64 / 3.0).sqrt()).abs() < 1e-15, "{sd:?}");
        let reps: Vec<Vec<f64>> = reps.iter().map(|r| vec![r[0], r[2]]).collect();
        let mean = Series::from_replicates(
            vec![1.0, 3.0],
            &reps,
            Observable::SinTheta,
            Aggregate::Larger,
        )
        .unwrap();
        assert_eq!(
            mean.weighting,
            ReplicateWeighting::StandardError { replicates: 4 }
        );
        let (sd, sigma) = (mean.standard_deviation.unwrap(), mean.series.sigma.unwrap());
        for (s, e) in sd.iter().zip(&sigma) {
            assert!((e - s / 2.0).abs() < 1e-16, "{sd:?} {sigma:?}");
        }
        let one = Series::from_replicates(
            vec![1.0, 3.0],
            &reps[..1],
            Observable::SinTheta,
            Aggregate::Larger,
        )
        .unwrap();
        assert_eq!(one.weighting, ReplicateWeighting::Single);
        assert_eq!((one.series.sigma, one.standard_deviation), (None, None));
        assert!(
            Series::from_replicates(t, &reps, Observable::SinTheta, Aggregate::Larger).is_err(),
            "two values for three times"
        );
    }

    #[test]
    fn simulated_fusion_is_fitted_once_in_contact() {
        let model = FusionModel::spheres(1.0, Relaxation::NONE, Accuracy::default()).unwrap();
        let t: Vec<f64> = (0..40).map(|k| k as f64).collect();
        let states = model.states(&t, 12.0, 2.0).unwrap();
        let theta1: Vec<f64> = states.iter().map(|s| s.theta1).collect();
        let series = contact_angle_series(Observable::Sin2Theta, &t, &theta1, None);
        assert_eq!(series.len(), 1);
        let fit = fit_simulated_fusion(&model, &series).expect("in contact");
        assert!(
            (fit.tau.value - 12.0).abs() < 1e-6 * 12.0,
            "{}",
            fit.tau.value
        );
        let early = contact_angle_series(Observable::Sin2Theta, &t[..5], &theta1[..5], None);
        assert!(fit_simulated_fusion(&model, &early).is_none());
    }
}
