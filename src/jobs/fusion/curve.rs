//! `fusion.curve`: model curves for given parameters — θ, the reported curve, radii, neck, volume
//! and length against time, and τ* when the model has volume or length laws.

use super::spec::{AccuracySpec, ModelSpec, TimeUnit, check_tau};
use crate::jobs::artifacts::{self as output, check_cancel, linspace};
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{check, check_count, parse};
use crate::plots::xy::{Curve, XyChart};
use fusion::Geometry;
use fusion::effective_time::{Protocol, effective_fusion_time};
use fusion::spheres::{SpherePair, max_contact_angle};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::json;

fn default_points() -> usize {
    200
}

/// Model curves θ(t), R(t), r(t) for a fusion law at fusion time τ and onset t0.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CurveSpec {
    pub model: ModelSpec,
    /// Characteristic fusion time τ (Eq. 2.18 / 2.36), job time unit.
    pub tau: f64,
    /// Onset t0 (default 0).
    #[serde(default)]
    pub t0: f64,
    /// Last time of the curve (> t0); the curve runs from t0 to t_end.
    pub t_end: f64,
    /// Number of times, 2..max_series_points (default 200).
    #[serde(default = "default_points")]
    pub points: usize,
    #[serde(default)]
    pub time_unit: TimeUnit,
    #[serde(default)]
    pub accuracy: AccuracySpec,
}

pub fn validate(spec: &serde_json::Value, limits: &Limits) -> Result<(), FieldError> {
    let s: CurveSpec = parse(spec)?;
    s.model.validate("model")?;
    check_tau("tau", s.tau)?;
    check("t0", s.t0, -1e12, 1e12)?;
    check("t_end", s.t_end, -1e12, 1e12)?;
    if s.t_end <= s.t0 {
        return Err(FieldError::new(
            "t_end",
            format!("must exceed t0 = {}", s.t0),
        ));
    }
    check_count("points", s.points, 2, limits.max_series_points)?;
    s.accuracy.validate("accuracy")
}

pub fn run(spec: &serde_json::Value, ctx: &mut JobContext) -> Result<serde_json::Value, JobError> {
    let s: CurveSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let accuracy = s.accuracy.accuracy();
    let model = s.model.build(accuracy)?;
    ctx.progress(0.1);
    let times = linspace(s.t0, s.t_end, s.points);
    let states = model.states(&times, s.tau, s.t0)?;
    check_cancel(ctx)?;
    ctx.progress(0.5);
    let geometry = model.geometry();
    let unit = s.time_unit;
    let has_laws = s.model.volume.is_some() || s.model.length.is_some();
    let effective = if has_laws {
        Some(effective_fusion_time(
            &model,
            s.tau,
            Protocol::default(),
            accuracy,
        )?)
    } else {
        None
    };
    let q_name = match geometry {
        Geometry::Spheres => "sin²θ",
        Geometry::Cylinders => "sin θ",
    };
    let dts: Vec<f64> = states.iter().map(|st| st.dt).collect();
    let mut curves = vec![Curve {
        label: format!("{q_name}₁ (τ = {:.4})", s.tau),
        points: dts
            .iter()
            .zip(&states)
            .map(|(&x, st)| (x, st.reported(geometry)))
            .collect(),
        dashed: false,
    }];
    if s.model.b > 1.0 {
        curves.push(Curve {
            label: format!("{q_name}₂ (smaller aggregate)"),
            points: dts
                .iter()
                .zip(&states)
                .map(|(&x, st)| (x, st.theta2.sin().powi(2)))
                .collect(),
            dashed: false,
        });
    }
    if let Some(e) = effective {
        let conserving = model
            .conserving(accuracy)?
            .reported(&times, e.tau_star, s.t0)?;
        curves.push(Curve {
            label: format!("conserving law at τ* = {:.4}", e.tau_star),
            points: dts.iter().copied().zip(conserving).collect(),
            dashed: true,
        });
    }
    if geometry == Geometry::Spheres && s.model.b == 1.0 && !has_laws {
        curves.push(Curve {
            label: "Eq. 2.28: 1 − exp(−Δt/τ)".into(),
            points: dts
                .iter()
                .map(|&x| (x, SpherePair::approximate_sin2(x, s.tau)))
                .collect(),
            dashed: true,
        });
    }
    let x_label = format!("Δt / {}", unit.axis());
    output::svg(
        ctx,
        "curve.svg",
        crate::plots::xy::render(&XyChart {
            title: format!("{q_name} against Δt"),
            x_label: x_label.clone(),
            y_label: q_name.into(),
            curves,
            points: vec![],
            y_range: None,
        }),
    )?;
    let mut radius_curves = vec![Curve {
        label: "R₁/R₁₀".into(),
        points: dts
            .iter()
            .zip(&states)
            .map(|(&x, st)| (x, st.radius1_ratio))
            .collect(),
        dashed: false,
    }];
    if s.model.b > 1.0 {
        radius_curves.push(Curve {
            label: "R₂/R₂₀".into(),
            points: dts
                .iter()
                .zip(&states)
                .map(|(&x, st)| (x, st.radius2_ratio))
                .collect(),
            dashed: false,
        });
    }
    radius_curves.push(Curve {
        label: "r/R₁₀ (neck)".into(),
        points: dts
            .iter()
            .zip(&states)
            .map(|(&x, st)| (x, st.neck_ratio))
            .collect(),
        dashed: true,
    });
    if has_laws {
        radius_curves.push(Curve {
            label: "V/V₀".into(),
            points: dts
                .iter()
                .zip(&states)
                .map(|(&x, st)| (x, st.volume_ratio))
                .collect(),
            dashed: true,
        });
        if geometry == Geometry::Cylinders {
            radius_curves.push(Curve {
                label: "L/L₀".into(),
                points: dts
                    .iter()
                    .zip(&states)
                    .map(|(&x, st)| (x, st.length_ratio))
                    .collect(),
                dashed: true,
            });
        }
    }
    output::svg(
        ctx,
        "radius.svg",
        crate::plots::xy::render(&XyChart {
            title: "Radii, neck, volume and length against Δt".into(),
            x_label,
            y_label: "ratio to initial value".into(),
            curves: radius_curves,
            points: vec![],
            y_range: None,
        }),
    )?;
    let rows = times.iter().zip(&states).map(|(&t, st)| {
        vec![
            t,
            st.dt,
            st.theta1.to_degrees(),
            st.theta2.to_degrees(),
            st.reported(geometry),
            st.radius1_ratio,
            st.radius2_ratio,
            st.neck_ratio,
            st.length_ratio,
            st.volume_ratio,
        ]
    });
    let header = [
        "t",
        "dt",
        "theta1_deg",
        "theta2_deg",
        "reported",
        "r1_over_r10",
        "r2_over_r20",
        "neck_over_r10",
        "l_over_l0",
        "v_over_v0",
    ];
    output::csv(ctx, "curve.csv", &header, rows)?;
    let last = states
        .last()
        .copied()
        .ok_or_else(|| JobError::Failed("empty curve".into()))?;
    let theta_max = match geometry {
        Geometry::Spheres => max_contact_angle(s.model.b),
        Geometry::Cylinders => std::f64::consts::FRAC_PI_2,
    };
    let mut summary = json!({
        "geometry": geometry,
        "b": s.model.b,
        "points": s.points,
        "theta_max_deg": theta_max.to_degrees(),
        "final_theta1_deg": last.theta1.to_degrees(),
        "final_theta2_deg": last.theta2.to_degrees(),
        "final_reported": last.reported(geometry),
        "final_r1_over_r10": last.radius1_ratio,
    });
    let object = summary.as_object_mut().expect("object");
    object.insert(unit.name("tau"), json!(s.tau));
    object.insert(unit.name("t0"), json!(s.t0));
    if let Some(e) = effective {
        object.insert(unit.name("tau_star"), json!(e.tau_star));
        object.insert("tau_star_over_tau".into(), json!(e.ratio));
        object.insert("tau_star_rms_residual".into(), json!(e.rms_residual));
    }
    let results =
        json!({ "kind": "fusion.curve", "spec": spec, "summary": summary, "states": states });
    output::json(ctx, "results.json", &results)?;
    ctx.progress(1.0);
    Ok(summary)
}
