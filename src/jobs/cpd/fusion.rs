//! `cpd.fusion`: two aggregates (spheres or cylinders periodic along their axis) equilibrated
//! apart, placed one CP diameter apart and fused; every frame the two-cap contour is fitted
//! (θ1, θ2, R1, R2, neck r, volume, mixing), and at the end τ and t0 are fitted with the
//! fusion engine's conserving law (section 2.4.2).

use std::cell::RefCell;

use super::cache::{AggregateKey, EquilibrationProgress, Scene, Source, equilibrated};
use super::resume;
use super::spec::{
    ParametersSpec, check_cells, check_frame_run, default_checkpoint_interval, default_gap,
    default_seed, default_trajectory_every, refuse_with_job_aggregate, steps_for,
};
use super::state::{JobReference, read_aggregate};
use super::stepping::slab_projection;
use super::trajectory::{FrameRun, FrameSchedule, run_frames, write_trajectory};
use crate::jobs::artifacts::{self as output, check_cancel, linspace};
use crate::jobs::checkpoint;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{GeometrySpec, check, check_count, check_each, parse};
use crate::plots::snapshot::{Snapshot, circle};
use crate::plots::xy::{Curve, Points, XyChart};
use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::ModelParameters;
use cpd::scene::fusion_pair;
use cpd::shape::{
    ShapeGeometry, TwoCapShape, fit_two_caps, mixing_index, single_aggregate_radius, two_cap_volume,
};
use cpd::system::ParticleState;
use fusion::fit::{FusionFit, Observable, contact_angle_series, fit_simulated_fusion};
use fusion::model::Accuracy;
use fusion::{FusionModel, Relaxation};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// The engine of a cpd.fusion run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum CpdEngine {
    #[default]
    Cpdmd,
    Lammps,
}

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FusionSpec {
    pub geometry: GeometrySpec,
    /// Cells of the two aggregates [larger, smaller] (10..50000 each): required for spheres;
    /// for cylinders the alternative to `radius` (the thesis gives 1,535 cells).
    #[serde(default)]
    pub cells: Option<[usize; 2]>,
    /// Cylinders: radius of both cylinders (σ), or give `cells`.
    #[serde(default)]
    pub radius: Option<f64>,
    /// Cylinders: periodic length along z (σ).
    #[serde(default)]
    pub length: Option<f64>,
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Equilibration of each aggregate alone (CPD time units); not with `aggregates`.
    #[serde(default)]
    pub equilibration_time: Option<f64>,
    /// The two aggregates from the final states of cpd.aggregate jobs, [larger, smaller] (one
    /// entry: two copies of it), instead of building and equilibrating them from `cells`,
    /// `radius` and `length`.
    #[serde(default)]
    pub aggregates: Option<Vec<JobReference>>,
    /// Fusion run time (CPD time units).
    pub time: f64,
    /// Time between analysed frames.
    pub frame_interval: f64,
    /// Closest particle centres of the two aggregates at the start (σ; one CP diameter).
    #[serde(default = "default_gap")]
    pub gap: f64,
    /// Times (CPD time units, 0 ..= time; at most 12) of a strip of slab snapshots like Figs
    /// 2.4, 2.6 and 2.12: each at the analysed frame nearest to it, `snapshot_<k>.svg` (k = 1,
    /// 2, … in time order) and all of them on one scale in `snapshot_strip.svg`.
    #[serde(default)]
    pub snapshot_times: Vec<f64>,
    /// Store every n-th analysed frame in trajectory.mcap (0: no trajectory; default 4).
    #[serde(default = "default_trajectory_every")]
    pub trajectory_every: usize,
    /// Wall-clock seconds between checkpoints (1..86400, default 30).
    #[serde(default = "default_checkpoint_interval")]
    pub checkpoint_interval_s: f64,
    #[serde(default)]
    pub parameters: ParametersSpec,
    /// The engine that runs the fusion: this one (default) or `lammps`, cpd.export's deck run
    /// with the command the server's operator configured (`--lammps`), its dump analysed as
    /// this kind's frames (no trajectory.mcap, no snapshots).
    #[serde(default)]
    pub engine: CpdEngine,
}

impl FusionSpec {
    /// Aggregate k (0: the first, larger one).
    fn aggregate_scene(&self, k: usize) -> Scene {
        let length = self.length.unwrap_or(20.0);
        match (self.geometry, self.cells) {
            (GeometrySpec::Spheres, cells) => Scene::Sphere {
                cells: cells.unwrap_or([100, 100])[k],
            },
            (GeometrySpec::Cylinders, Some(cells)) => Scene::CylinderOfCells {
                cells: cells[k],
                length,
            },
            (GeometrySpec::Cylinders, None) => Scene::Cylinder {
                radius: self.radius.unwrap_or(5.0),
                length,
            },
        }
    }

    /// The seed of the fusion run's noise (the aggregates are built and equilibrated with
    /// `seed` and `seed + 1`).
    pub(super) fn dynamics_seed(&self) -> u64 {
        self.seed.wrapping_add(2)
    }

    fn particles(&self) -> usize {
        match (self.geometry, self.cells, self.radius, self.length) {
            (_, Some([a, b]), _, _) => 10 * (a + b),
            (GeometrySpec::Cylinders, _, Some(r), Some(l)) => {
                (2.0 * 10.0 * std::f64::consts::PI * r * r * l / cpd::scene::CELL_VOLUME) as usize
            }
            _ => 0,
        }
    }
}

pub fn validate(spec: &Value, limits: &Limits) -> Result<(), FieldError> {
    let s: FusionSpec = parse(spec)?;
    if s.engine == CpdEngine::Lammps {
        limits
            .engines
            .check(crate::jobs::external::Engine::Lammps)
            .map_err(|why| FieldError::new("engine", why))?;
        cpd::lammps_export::lammps_seed(s.dynamics_seed()).map_err(|why| {
            FieldError::new("seed", format!("the fusion run's seed is seed + 2: {why}"))
        })?;
    }
    match &s.aggregates {
        Some(jobs) => validate_aggregate_jobs(&s, jobs)?,
        None => validate_built_aggregates(&s, limits)?,
    }
    s.parameters.validate("parameters")?;
    check_count("snapshot_times", s.snapshot_times.len(), 0, MAX_SNAPSHOTS)?;
    if s.engine == CpdEngine::Lammps && !s.snapshot_times.is_empty() {
        return Err(FieldError::new(
            "snapshot_times",
            "a LAMMPS run's dump is analysed without snapshots",
        ));
    }
    check_each("snapshot_times", &s.snapshot_times, 0.0, s.time)?;
    check_frame_run(
        (s.time, s.frame_interval, s.gap),
        s.parameters.time_step,
        s.particles(),
        s.checkpoint_interval_s,
        limits,
    )
}

/// Aggregates from jobs come with their cells, shape and equilibration.
fn validate_aggregate_jobs(s: &FusionSpec, jobs: &[JobReference]) -> Result<(), FieldError> {
    check_count("aggregates", jobs.len(), 1, 2)?;
    refuse_with_job_aggregate(
        "aggregates",
        &[
            ("cells", s.cells.is_some()),
            ("radius", s.radius.is_some()),
            ("length", s.length.is_some()),
            ("equilibration_time", s.equilibration_time.is_some()),
        ],
    )
}

/// Aggregates built from `cells` (or a cylinder `radius`) and equilibrated for
/// `equilibration_time`.
fn validate_built_aggregates(s: &FusionSpec, limits: &Limits) -> Result<(), FieldError> {
    let equilibration_time = s.equilibration_time.ok_or_else(|| {
        FieldError::new(
            "equilibration_time",
            "required (or take the aggregates from cpd.aggregate jobs: `aggregates`)",
        )
    })?;
    match s.geometry {
        GeometrySpec::Spheres => {
            let [a, b] = s.cells.ok_or_else(|| {
                FieldError::new("cells", "required for spheres: [larger, smaller]")
            })?;
            check_cells("cells[0]", a)?;
            check_cells("cells[1]", b)?;
            if b > a {
                return Err(FieldError::new(
                    "cells[1]",
                    "the second aggregate is the smaller one: cells[1] <= cells[0]",
                ));
            }
        }
        GeometrySpec::Cylinders => {
            match (s.radius, s.cells) {
                (Some(r), None) => check("radius", r, 2.0, 40.0)?,
                (None, Some([a, b])) => {
                    check_cells("cells[0]", a)?;
                    check_cells("cells[1]", b)?;
                }
                (Some(_), Some(_)) => {
                    return Err(FieldError::new(
                        "cells",
                        "give the cylinders' radius or their cells, not both",
                    ));
                }
                (None, None) => {
                    return Err(FieldError::new(
                        "radius",
                        "required for cylinders (or give cells)",
                    ));
                }
            }
            let l = s
                .length
                .ok_or_else(|| FieldError::new("length", "required for cylinders"))?;
            check("length", l, 4.0, 400.0)?;
        }
    }
    steps_for(
        "equilibration_time",
        equilibration_time,
        s.parameters.time_step,
        s.particles(),
        limits.max_job_size,
    )?;
    Ok(())
}

/// One analysed frame (cpd.fusion's and cpd.analyze's).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub(super) struct Frame {
    pub t: f64,
    pub theta1: f64,
    pub theta2: f64,
    pub radius1: f64,
    pub radius2: f64,
    pub neck: f64,
    pub volume: f64,
    pub mixing: f64,
    pub energy_inter: f64,
}

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    state: ParticleState,
    step: u64,
    initial_radii: [f64; 2],
    initial_volume: f64,
    frames: Vec<Frame>,
    /// How many of the two aggregates came from the cache.
    #[serde(default)]
    aggregates_from_cache: usize,
    /// The strip's snapshots taken so far.
    #[serde(default)]
    snapshots: Vec<StripPanel>,
}

/// Most snapshots in a strip.
const MAX_SNAPSHOTS: usize = 12;

/// One snapshot of the strip: the slab projection at an analysed frame.
#[derive(Serialize, Deserialize, Clone)]
struct StripPanel {
    time: f64,
    particles: Vec<([f64; 2], u8)>,
    contours: Vec<Vec<[f64; 2]>>,
}

impl StripPanel {
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            title: format!("t = {:.1}", self.time),
            particles: self.particles.clone(),
            contours: self.contours.clone(),
            axes: SNAPSHOT_AXES,
        }
    }
}

const SNAPSHOT_AXES: [&str; 2] = ["along the axis / σ", "across / σ"];

/// The shape geometry of cpd.fusion's scenes: cylinders are periodic along z.
fn shape_geometry(g: GeometrySpec) -> ShapeGeometry {
    match g {
        GeometrySpec::Spheres => ShapeGeometry::Spheres,
        GeometrySpec::Cylinders => ShapeGeometry::Cylinders { axis: 2 },
    }
}

/// The two-cap contour fitted to the particles at `positions` (aggregate label 0 or 1 each) at
/// time `t`.
pub(super) fn fit_shape(
    t: f64,
    positions: &[[f64; 3]],
    labels: &[u8],
    geometry: ShapeGeometry,
) -> Result<TwoCapShape, JobError> {
    fit_two_caps(positions, labels, geometry)
        .map_err(|e| JobError::Failed(format!("shape analysis at t = {t}: {e:?}")))
}

/// The frame of a fitted shape: its angles, radii, neck and volume, the mixing of the labels,
/// and the intercellular energy of the particles.
pub(super) fn shape_frame(
    t: f64,
    positions: &[[f64; 3]],
    labels: &[u8],
    shape: &TwoCapShape,
    energy_inter: f64,
) -> Frame {
    Frame {
        t,
        theta1: shape.theta1,
        theta2: shape.theta2,
        radius1: shape.radius1,
        radius2: shape.radius2,
        neck: shape.neck_radius,
        volume: two_cap_volume(shape),
        mixing: mixing_index(positions, labels, shape),
        energy_inter,
    }
}

fn analyse(sim: &mut Simulation, geometry: GeometrySpec) -> Result<(Frame, TwoCapShape), JobError> {
    let positions = sim.state().positions();
    let labels = sim.state().particle_aggregates();
    let shape = fit_shape(sim.time(), &positions, &labels, shape_geometry(geometry))?;
    let energies = sim.energies();
    let frame = shape_frame(
        sim.time(),
        &positions,
        &labels,
        &shape,
        energies.intercellular,
    );
    Ok((frame, shape))
}

pub(super) fn snapshot(
    positions: &[[f64; 3]],
    labels: &[u8],
    shape: &TwoCapShape,
    title: String,
) -> Result<String, crate::plots::PlotError> {
    let panel = StripPanel::new(0.0, positions, labels, shape);
    crate::plots::snapshot::render(&Snapshot {
        title,
        ..panel.snapshot()
    })
}

impl StripPanel {
    /// The particles of the slab through the axis at `time`, projected, and the fitted
    /// contours.
    fn new(time: f64, positions: &[[f64; 3]], labels: &[u8], shape: &TwoCapShape) -> Self {
        let contours = if shape.touching {
            let upper = shape.contour(80);
            let mut outline: Vec<[f64; 2]> = upper.clone();
            outline.extend(upper.iter().rev().map(|p| [p[0], -p[1]]));
            vec![outline]
        } else {
            // Not yet touching: the two fitted circles apart.
            vec![
                circle([shape.centre1_x, 0.0], shape.radius1),
                circle([shape.centre2_x, 0.0], shape.radius2),
            ]
        };
        let particles = slab_projection(
            positions,
            labels,
            (shape.origin, shape.axis, shape.perp),
            1.5,
        );
        Self {
            time,
            particles,
            contours,
        }
    }
}

/// `snapshot_<k>.svg` for each snapshot of the strip (in time order) and all of them on one
/// scale in `snapshot_strip.svg`.
fn write_strip(ctx: &mut JobContext, panels: &[StripPanel]) -> Result<(), JobError> {
    if panels.is_empty() {
        return Ok(());
    }
    let snapshots: Vec<Snapshot> = panels.iter().map(StripPanel::snapshot).collect();
    for (k, snapshot) in snapshots.iter().enumerate() {
        output::svg(
            ctx,
            &format!("snapshot_{}.svg", k + 1),
            crate::plots::snapshot::render(snapshot),
        )?;
    }
    output::svg(
        ctx,
        "snapshot_strip.svg",
        crate::plots::snapshot::render_strip(&snapshots),
    )
}

/// The τ, t0 fit of a fusion's frames, or why there is none, with the size ratio b of the two
/// aggregates it took.
pub(super) struct FittedFusion {
    pub b: f64,
    pub fit: Option<FusionFit>,
    pub no_fit_reason: Option<String>,
}

impl FittedFusion {
    /// Adds the fit (τ and t0 with their errors, R²), or why there is none, to a summary.
    pub fn annotate(&self, summary: &mut Value) {
        if let (Some(reason), Some(map)) = (&self.no_fit_reason, summary.as_object_mut()) {
            map.insert("no_fit".into(), json!(reason));
        }
        if let (Some(f), Some(map)) = (&self.fit, summary.as_object_mut()) {
            map.insert("tau".into(), json!(f.tau.value));
            map.insert("tau_err".into(), json!(f.tau.error));
            if let Some(t0) = f.t0 {
                map.insert("t0".into(), json!(t0.value));
                map.insert("t0_err".into(), json!(t0.error));
            }
            map.insert("r_squared".into(), json!(f.goodness.r_squared));
        }
    }
}

/// Fits τ and t0 to the frames' contact angles with the conserving law of the fusion engine
/// (b from the aggregates' initial radii R10, R20), and writes fusion.svg (the angles against
/// the fitted law), radius.svg (R/R0 against the volume-conserving ρ0(θ)) and volume.svg (V/V0
/// of the first frame's volume, and the mixing index).
pub(super) fn fit_and_plot(
    ctx: &mut JobContext,
    geometry: GeometrySpec,
    frames: &[Frame],
    initial_radii: [f64; 2],
    initial_volume: f64,
) -> Result<FittedFusion, JobError> {
    let b = (initial_radii[0] / initial_radii[1]).clamp(1.0, 10.0);
    let model = match geometry {
        GeometrySpec::Spheres => FusionModel::spheres(
            if b.is_finite() { b } else { 1.0 },
            Relaxation::NONE,
            Accuracy::default(),
        )?,
        GeometrySpec::Cylinders => {
            FusionModel::cylinders(Relaxation::NONE, Relaxation::NONE, Accuracy::default())?
        }
    };
    let observable = if geometry == GeometrySpec::Spheres {
        Observable::Sin2Theta
    } else {
        Observable::SinTheta
    };
    let t: Vec<f64> = frames.iter().map(|f| f.t).collect();
    let theta1: Vec<f64> = frames.iter().map(|f| f.theta1).collect();
    let theta2: Vec<f64> = frames.iter().map(|f| f.theta2).collect();
    let uneven = geometry == GeometrySpec::Spheres && b > 1.05;
    let series = contact_angle_series(observable, &t, &theta1, uneven.then_some(&theta2[..]));
    let fitted = fit_simulated_fusion(&model, &series);
    let no_fit_reason = fitted.as_ref().and_then(|f| f.undetermined_reason());
    let fit = fitted.filter(|f| f.determines_tau());
    ctx.progress(0.97);
    // Figures.
    let q_label = if geometry == GeometrySpec::Spheres {
        "sin²θ"
    } else {
        "sin θ"
    };
    let mut curves = Vec::new();
    if let Some(f) = &fit {
        let grid = linspace(f.t0_value, t.last().copied().unwrap_or(1.0), 300);
        let states = model.states(&grid, f.tau.value, f.t0_value)?;
        curves.push(Curve {
            label: format!(
                "theory: τ = {:.1} ± {:.1}, t0 = {:.1}",
                f.tau.value, f.tau.error, f.t0_value
            ),
            points: grid
                .iter()
                .zip(&states)
                .map(|(g, st)| (g - f.t0_value, observable.of_angle(st.theta1)))
                .collect(),
            dashed: false,
        });
        if series.len() > 1 {
            curves.push(Curve {
                label: "theory, smaller aggregate".into(),
                points: grid
                    .iter()
                    .zip(&states)
                    .map(|(g, st)| (g - f.t0_value, observable.of_angle(st.theta2)))
                    .collect(),
                dashed: true,
            });
        }
    }
    let t0 = fit.as_ref().map_or(0.0, |f| f.t0_value);
    let points = series
        .iter()
        .map(|x| Points {
            label: format!("CPD {:?}", x.aggregate).to_lowercase(),
            points: x
                .t
                .iter()
                .map(|t| t - t0)
                .zip(x.y.iter().copied())
                .collect(),
            errors: None,
        })
        .collect();
    output::svg(
        ctx,
        "fusion.svg",
        crate::plots::xy::render(&XyChart {
            title: format!("CPD fusion: {q_label} against Δt"),
            x_label: "Δt = t − t0 / T".into(),
            y_label: q_label.into(),
            curves,
            points,
            y_range: None,
        }),
    )?;
    // R/R0 against the conserving ρ0 of the same θ.
    let rho0 = |theta: f64| match geometry {
        GeometrySpec::Spheres => fusion::spherical_cap::radius_ratio(theta),
        GeometrySpec::Cylinders => fusion::truncated_cylinder::radius_ratio(theta),
    };
    output::svg(
        ctx,
        "radius.svg",
        crate::plots::xy::render(&XyChart {
            title: "R/R₀ against the volume-conserving ρ₀(θ)".into(),
            x_label: "t / T".into(),
            y_label: "R/R₀".into(),
            curves: vec![Curve {
                label: "ρ₀(θ₁) (theory)".into(),
                points: frames.iter().map(|f| (f.t, rho0(f.theta1))).collect(),
                dashed: true,
            }],
            points: vec![
                Points {
                    label: "R₁/R₁₀".into(),
                    points: frames
                        .iter()
                        .map(|f| (f.t, f.radius1 / initial_radii[0]))
                        .collect(),
                    errors: None,
                },
                Points {
                    label: "R₂/R₂₀".into(),
                    points: frames
                        .iter()
                        .map(|f| (f.t, f.radius2 / initial_radii[1]))
                        .collect(),
                    errors: None,
                },
            ],
            y_range: None,
        }),
    )?;
    output::svg(
        ctx,
        "volume.svg",
        crate::plots::xy::render(&XyChart {
            title: "Volume of the fitted two-cap shape and cell mixing".into(),
            x_label: "t / T".into(),
            y_label: "V/V₀, mixing index".into(),
            curves: vec![
                Curve {
                    label: "V/V₀".into(),
                    points: frames
                        .iter()
                        .map(|f| (f.t, f.volume / initial_volume))
                        .collect(),
                    dashed: false,
                },
                Curve {
                    label: "mixing index".into(),
                    points: frames.iter().map(|f| (f.t, f.mixing)).collect(),
                    dashed: true,
                },
            ],
            points: vec![],
            y_range: None,
        }),
    )?;
    Ok(FittedFusion {
        b,
        fit,
        no_fit_reason,
    })
}

/// frames.csv: one row per analysed frame.
pub(super) fn write_frames_csv(ctx: &mut JobContext, frames: &[Frame]) -> Result<(), JobError> {
    output::csv(
        ctx,
        "frames.csv",
        &[
            "t",
            "theta1_deg",
            "theta2_deg",
            "radius1",
            "radius2",
            "neck_radius",
            "volume",
            "mixing_index",
            "energy_intercellular",
        ],
        frames.iter().map(|f| {
            vec![
                f.t,
                f.theta1.to_degrees(),
                f.theta2.to_degrees(),
                f.radius1,
                f.radius2,
                f.neck,
                f.volume,
                f.mixing,
                f.energy_inter,
            ]
        }),
    )?;
    Ok(())
}

/// The two aggregates of the fusion, from the jobs `aggregates` names or built and equilibrated
/// (from the cache when an earlier job equilibrated the same), with how many came from the
/// cache.
pub(super) fn aggregates(
    s: &FusionSpec,
    spec: &Value,
    ctx: &JobContext,
    params: &ModelParameters,
    settings: &IntegratorSettings,
) -> Result<(Vec<ParticleState>, usize), JobError> {
    if let Some(jobs) = &s.aggregates {
        let mut states = Vec::with_capacity(2);
        for k in 0..2 {
            let j = k.min(jobs.len() - 1);
            let field = format!("aggregates[{j}]");
            states.push(read_aggregate(ctx, &field, &jobs[j], s.geometry)?.particles);
        }
        let particles = states.iter().map(ParticleState::len).sum();
        steps_for(
            "time",
            s.time,
            params.time_step,
            particles,
            ctx.limits().max_job_size,
        )
        .map_err(|e| JobError::Failed(e.to_string()))?;
        return Ok((states, 0));
    }
    let mut from_cache = 0;
    let mut states = Vec::with_capacity(2);
    for k in 0..2 {
        let key = AggregateKey {
            scene: s.aggregate_scene(k),
            seed: s.seed.wrapping_add(k as u64),
            time: s.equilibration_time.unwrap_or_default(),
            params,
            settings,
        };
        let progress = EquilibrationProgress {
            from: 0.05 * k as f64,
            span: 0.05,
            checkpoint_every: Duration::from_secs_f64(s.checkpoint_interval_s),
        };
        let (state, source) = equilibrated(ctx, spec, key, progress)?;
        from_cache += usize::from(source == Source::Cache);
        states.push(state);
        ctx.progress(0.05 * (k + 1) as f64);
    }
    Ok((states, from_cache))
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: FusionSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    if s.engine == CpdEngine::Lammps {
        return super::external::run(spec, &s, ctx);
    }
    let params = s.parameters.model();
    let settings = s.parameters.integrator();
    let mut resumed = resume::from_checkpoint::<Checkpoint>(ctx, spec)?;
    let rebase = resumed.steps_per_old_step;
    let started = Instant::now();
    let (mut sim, initial_radii, mut initial_volume, mut frames, from_cache, panels) =
        match resumed.checkpoint.take() {
            Some(c) => (
                Simulation::new(
                    c.state,
                    params,
                    settings,
                    s.dynamics_seed(),
                    c.step * rebase,
                ),
                c.initial_radii,
                c.initial_volume,
                c.frames,
                c.aggregates_from_cache,
                c.snapshots,
            ),
            None => {
                let (aggregates, from_cache) = aggregates(&s, spec, ctx, &params, &settings)?;
                let [first, second] = [&aggregates[0], &aggregates[1]];
                ctx.progress(0.1);
                let radii = match s.geometry {
                    GeometrySpec::Spheres => [
                        single_aggregate_radius(&first.positions()).0,
                        single_aggregate_radius(&second.positions()).0,
                    ],
                    GeometrySpec::Cylinders => [0.0, 0.0],
                };
                let pair = fusion_pair(first, second, s.gap);
                (
                    Simulation::new(pair, params, settings, s.dynamics_seed(), 0),
                    radii,
                    f64::NAN,
                    Vec::new(),
                    from_cache,
                    Vec::new(),
                )
            }
        };
    check_cancel(ctx)?;
    let schedule = FrameSchedule::new(
        s.time,
        s.frame_interval,
        params.time_step,
        s.trajectory_every,
        s.checkpoint_interval_s,
    );
    // The steps of the strip's snapshots: the analysed frame nearest each time.
    let last_frame_step = schedule.last_frame_step();
    let snapshot_steps: Vec<u64> = (s.snapshot_times.iter())
        .map(|t| {
            ((t / s.frame_interval).round() as u64 * schedule.frame_steps).min(last_frame_step)
        })
        .collect();
    let panels = RefCell::new(panels);
    let take_panel = |sim: &Simulation, shape: &TwoCapShape| {
        let mut panels = panels.borrow_mut();
        if snapshot_steps.contains(&sim.step) && !panels.iter().any(|p| p.time == sim.time()) {
            let state = sim.state();
            panels.push(StripPanel::new(
                sim.time(),
                &state.positions(),
                &state.particle_aggregates(),
                shape,
            ));
        }
    };
    let fresh = frames.is_empty();
    let start_step = sim.step;
    // The first frame fixes the initial volume (and the cylinders' radii), which the
    // checkpoints record.
    if fresh {
        let (frame, shape) = analyse(&mut sim, s.geometry)?;
        initial_volume = frame.volume;
        frames.push(frame);
        take_panel(&sim, &shape);
        output::svg(
            ctx,
            "snapshot_start.svg",
            snapshot(
                &sim.state().positions(),
                &sim.state().particle_aggregates(),
                &shape,
                "start: slab through the axis, fitted contour".into(),
            ),
        )?;
    }
    let mut initial_radii = initial_radii;
    if s.geometry == GeometrySpec::Cylinders && initial_radii[0] == 0.0 {
        initial_radii = [frames[0].radius1, frames[0].radius2];
    }
    let mut checkpoint = |sim: &Simulation, frames: &[Frame]| {
        checkpoint::encode(
            spec,
            "run",
            &Checkpoint {
                state: sim.state().clone(),
                step: sim.step,
                initial_radii,
                initial_volume,
                frames: frames.to_vec(),
                aggregates_from_cache: from_cache,
                snapshots: panels.borrow().clone(),
            },
        )
    };
    let mut last_shape = None;
    let mut shapes = |sim: &mut Simulation| -> Result<Frame, JobError> {
        let (frame, shape) = analyse(sim, s.geometry)?;
        take_panel(sim, &shape);
        last_shape = Some(shape);
        Ok(frame)
    };
    // A cancel or a blow-up ends the loop with the frames so far: they are analysed, fitted and
    // written like a complete run's, and the job then ends with the error (its checkpoint kept).
    let FrameRun {
        trajectory,
        stopped,
    } = run_frames(
        &mut sim,
        ctx,
        &schedule,
        !fresh,
        &mut frames,
        &mut checkpoint,
        &mut shapes,
    )?;
    let elapsed = started.elapsed().as_secs_f64();
    let particle_steps_per_s =
        (sim.step - start_step) as f64 * sim.state().len() as f64 / elapsed.max(1e-9);
    // Fit τ, t0 with the conserving law of the fusion engine (b from the equilibrated radii).
    let geometry = s.geometry;
    let fitted = fit_and_plot(ctx, geometry, &frames, initial_radii, initial_volume)?;
    // A job resumed from a checkpoint after its last frame has no shape of this run yet. After
    // a blow-up the state is not worth a snapshot: the frames before it are the result.
    let blown_up = matches!(stopped, Some(JobError::Failed(_)));
    if !blown_up {
        let shape = match last_shape {
            Some(shape) => shape,
            None => analyse(&mut sim, s.geometry)?.1,
        };
        output::svg(
            ctx,
            "snapshot_end.svg",
            snapshot(
                &sim.state().positions(),
                &sim.state().particle_aggregates(),
                &shape,
                format!(
                    "t = {:.1}: slab through the axis, fitted contour",
                    sim.time()
                ),
            ),
        )?;
    }
    let mut panels = panels.into_inner();
    panels.sort_by(|a, b| a.time.total_cmp(&b.time));
    write_strip(ctx, &panels)?;
    let trajectory_frames = write_trajectory(ctx, trajectory)?;
    write_frames_csv(ctx, &frames)?;
    let last = frames
        .last()
        .copied()
        .ok_or_else(|| JobError::Failed("no frames".into()))?;
    let mut summary = json!({
        "geometry": geometry,
        "particles": sim.state().len(),
        "steps": sim.step,
        "frames": frames.len(),
        "trajectory_frames": trajectory_frames,
        "r10": initial_radii[0],
        "r20": initial_radii[1],
        "b": fitted.b,
        "final_theta1_deg": last.theta1.to_degrees(),
        "final_theta2_deg": last.theta2.to_degrees(),
        "final_mixing_index": last.mixing,
        "volume_ratio_final": last.volume / initial_volume,
        "particle_steps_per_s": particle_steps_per_s,
        "compute_s": elapsed,
        "aggregates_from_cache": from_cache,
        "aggregates_from_jobs": s.aggregates.as_ref().map(|jobs| jobs.iter().map(|r| r.job.clone()).collect::<Vec<_>>()),
        "resumed_from_step": start_step,
    });
    resumed.annotate(&mut summary);
    fitted.annotate(&mut summary);
    let fit = &fitted.fit;
    let summary = output::conclude(
        ctx,
        summary,
        stopped,
        Some(sim.step),
        |summary| json!({"kind": "cpd.fusion", "spec": spec, "summary": summary, "frames": frames, "fit": fit}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}
