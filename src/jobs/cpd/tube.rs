//! `cpd.tube`: the wall of a tube built from many aggregates (thesis Fig. 2.16): rings of
//! spheres stacked in layers, or one ring of cylinders periodic along the tube's axis, fusing.
//! Every frame gives the tube profile (inner and outer radius, roundness, neck fill at the
//! junctions); snapshots show the transaxial cross section and, for stacked spheres, the side.

use super::cache::{AggregateKey, EquilibrationProgress, Scene, equilibrated};
use super::resume;
use super::spec::{
    ParametersSpec, check_cells, check_frame_run, default_checkpoint_interval, default_gap,
    default_seed, default_trajectory_every, refuse_with_job_aggregate, steps_for,
};
use super::state::{JobReference, read_aggregate};
use super::stepping::slab_projection;
use super::trajectory::{FrameRun, FrameSchedule, run_frames, write_trajectory};
use crate::jobs::artifacts::{self as output, check_cancel};
use crate::jobs::checkpoint;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{GeometrySpec, check, check_count, parse};
use crate::plots::snapshot::{Snapshot, circle};
use crate::plots::xy::{Curve, XyChart};
use cpd::integrator::Simulation;
use cpd::scene::tube;
use cpd::shape::single_aggregate_radius;
use cpd::system::ParticleState;
use cpd::tube::{TubeProfile, tube_profile};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// Azimuthal sectors of the tube profile.
const SECTORS: usize = 72;

fn one_layer() -> usize {
    1
}

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TubeSpec {
    pub geometry: GeometrySpec,
    /// Spheres: cells per aggregate (10..50000).
    #[serde(default)]
    pub cells: Option<usize>,
    /// Cylinders: radius of each cylinder (σ).
    #[serde(default)]
    pub radius: Option<f64>,
    /// Cylinders: periodic length along the tube axis z (σ).
    #[serde(default)]
    pub length: Option<f64>,
    /// Aggregates around the ring (3..64).
    pub ring: usize,
    /// Spheres: rings stacked along the axis (1..8; cylinders: 1).
    #[serde(default = "one_layer")]
    pub layers: usize,
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Equilibration of the aggregate alone (CPD time units); every copy is this aggregate.
    /// Not with `aggregate`.
    #[serde(default)]
    pub equilibration_time: Option<f64>,
    /// The aggregate from the final state of a cpd.aggregate job, instead of building and
    /// equilibrating it from `cells` or `radius` and `length`.
    #[serde(default)]
    pub aggregate: Option<JobReference>,
    /// Fusion run time (CPD time units).
    pub time: f64,
    /// Time between analysed frames.
    pub frame_interval: f64,
    /// Closest particle centres of ring (and layer) neighbours at the start (σ).
    #[serde(default = "default_gap")]
    pub gap: f64,
    /// Store every n-th analysed frame in trajectory.mcap (0: no trajectory; default 4).
    #[serde(default = "default_trajectory_every")]
    pub trajectory_every: usize,
    /// Wall-clock seconds between checkpoints (1..86400, default 30).
    #[serde(default = "default_checkpoint_interval")]
    pub checkpoint_interval_s: f64,
    #[serde(default)]
    pub parameters: ParametersSpec,
}

impl TubeSpec {
    fn aggregate_particles(&self) -> usize {
        match (self.geometry, self.cells, self.radius, self.length) {
            (GeometrySpec::Spheres, Some(c), _, _) => 10 * c,
            (GeometrySpec::Cylinders, _, Some(r), Some(l)) => {
                (10.0 * std::f64::consts::PI * r * r * l / cpd::scene::CELL_VOLUME) as usize
            }
            _ => 0,
        }
    }

    fn aggregate(&self, ctx: &JobContext, spec: &Value) -> Result<ParticleState, JobError> {
        if let Some(job) = &self.aggregate {
            let particles = read_aggregate(ctx, "aggregate", job, self.geometry)?.particles;
            steps_for(
                "time",
                self.time,
                self.parameters.time_step,
                particles.len() * self.ring * self.layers,
                ctx.limits().max_job_size,
            )
            .map_err(|e| JobError::Failed(e.to_string()))?;
            return Ok(particles);
        }
        let params = self.parameters.model();
        let settings = self.parameters.integrator();
        let scene = match self.geometry {
            GeometrySpec::Spheres => Scene::Sphere {
                cells: self.cells.unwrap_or(100),
            },
            GeometrySpec::Cylinders => Scene::Cylinder {
                radius: self.radius.unwrap_or(5.0),
                length: self.length.unwrap_or(20.0),
            },
        };
        let key = AggregateKey {
            scene,
            seed: self.seed,
            time: self.equilibration_time.unwrap_or_default(),
            params: &params,
            settings: &settings,
        };
        let progress = EquilibrationProgress {
            from: 0.0,
            span: 0.1,
            checkpoint_every: Duration::from_secs_f64(self.checkpoint_interval_s),
        };
        equilibrated(ctx, spec, key, progress).map(|(state, _)| state)
    }
}

pub fn validate(spec: &Value, limits: &Limits) -> Result<(), FieldError> {
    let s: TubeSpec = parse(spec)?;
    if s.aggregate.is_some() {
        refuse_with_job_aggregate(
            "aggregate",
            &[
                ("cells", s.cells.is_some()),
                ("radius", s.radius.is_some()),
                ("length", s.length.is_some()),
                ("equilibration_time", s.equilibration_time.is_some()),
            ],
        )?;
        if s.geometry == GeometrySpec::Cylinders && s.layers != 1 {
            return Err(FieldError::new(
                "layers",
                "cylinders make one ring: the periodic length is the tube's (layers = 1)",
            ));
        }
    } else {
        validate_built_aggregate(&s, limits)?;
    }
    check_count("ring", s.ring, 3, 64)?;
    check_count("layers", s.layers, 1, 8)?;
    if s.ring * s.layers > 256 {
        return Err(FieldError::new(
            "layers",
            format!(
                "ring x layers = {} exceeds 256 aggregates",
                s.ring * s.layers
            ),
        ));
    }
    s.parameters.validate("parameters")?;
    check_frame_run(
        (s.time, s.frame_interval, s.gap),
        s.parameters.time_step,
        s.aggregate_particles() * s.ring * s.layers,
        s.checkpoint_interval_s,
        limits,
    )
}

/// An aggregate built from `cells` (spheres) or `radius` and `length` (cylinders) and
/// equilibrated for `equilibration_time`.
fn validate_built_aggregate(s: &TubeSpec, limits: &Limits) -> Result<(), FieldError> {
    let equilibration_time = s.equilibration_time.ok_or_else(|| {
        FieldError::new(
            "equilibration_time",
            "required (or take the aggregate from a cpd.aggregate job: `aggregate`)",
        )
    })?;
    match s.geometry {
        GeometrySpec::Spheres => {
            let cells = s
                .cells
                .ok_or_else(|| FieldError::new("cells", "required for spheres"))?;
            check_cells("cells", cells)?;
        }
        GeometrySpec::Cylinders => {
            check(
                "radius",
                s.radius
                    .ok_or_else(|| FieldError::new("radius", "required for cylinders"))?,
                2.0,
                40.0,
            )?;
            check(
                "length",
                s.length
                    .ok_or_else(|| FieldError::new("length", "required for cylinders"))?,
                4.0,
                400.0,
            )?;
            if s.layers != 1 {
                return Err(FieldError::new(
                    "layers",
                    "cylinders make one ring: the periodic length is the tube's (layers = 1)",
                ));
            }
        }
    }
    steps_for(
        "equilibration_time",
        equilibration_time,
        s.parameters.time_step,
        s.aggregate_particles(),
        limits.max_job_size,
    )?;
    Ok(())
}

/// One analysed frame.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct Frame {
    t: f64,
    profile: TubeProfile,
    energy_inter: f64,
}

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    state: ParticleState,
    step: u64,
    aggregate_radius: f64,
    frames: Vec<Frame>,
}

fn analyse(sim: &mut Simulation, ring: usize) -> Frame {
    let energies = sim.energies();
    Frame {
        t: sim.time(),
        profile: tube_profile(sim.state(), SECTORS, ring),
        energy_inter: energies.intercellular,
    }
}

/// The cross section (a slab through the middle of the lowest ring, or of the periodic
/// length) and, for stacked rings, the side (a slab through the axis), with the profile's
/// inner and outer circles drawn over them.
fn snapshots(
    ctx: &mut JobContext,
    sim: &Simulation,
    profile: &TubeProfile,
    stage: &str,
) -> Result<(), JobError> {
    let st = sim.state();
    let positions = st.positions();
    let labels = st.particle_aggregates();
    let n = st.len().max(1) as f64;
    let (cx, cy) = (st.x.iter().sum::<f64>() / n, st.y.iter().sum::<f64>() / n);
    // The lowest ring's height is that of its first aggregate (aggregate 0).
    let slab_z = if st.bounds.periodic[2] {
        0.5 * st.bounds.lengths[2]
    } else {
        let (sum, count) = labels
            .iter()
            .zip(&st.z)
            .filter(|(l, _)| **l == 0)
            .fold((0.0, 0usize), |(sum, count), (_, z)| (sum + z, count + 1));
        sum / count.max(1) as f64
    };
    output::svg(
        ctx,
        &format!("cross_section_{stage}.svg"),
        crate::plots::snapshot::render(&Snapshot {
            title: format!(
                "t = {:.1}: cross section at z = {slab_z:.1}, mean inner and outer radius",
                sim.time()
            ),
            particles: slab_projection(
                &positions,
                &labels,
                ([cx, cy, slab_z], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
                1.5,
            ),
            contours: vec![
                circle([0.0, 0.0], profile.inner_radius),
                circle([0.0, 0.0], profile.outer_radius),
            ],
            axes: ["x / σ", "y / σ"],
        }),
    )?;
    if !st.bounds.periodic[2] && st.cell_aggregate.iter().any(|&a| a > 0) {
        output::svg(
            ctx,
            &format!("side_{stage}.svg"),
            crate::plots::snapshot::render(&Snapshot {
                title: format!("t = {:.1}: side view, slab through the axis", sim.time()),
                particles: slab_projection(
                    &positions,
                    &labels,
                    ([cx, cy, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
                    1.5,
                ),
                contours: vec![],
                axes: ["x / σ", "z / σ"],
            }),
        )?;
    }
    Ok(())
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: TubeSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let params = s.parameters.model();
    let settings = s.parameters.integrator();
    let mut resumed = resume::from_checkpoint::<Checkpoint>(ctx, spec)?;
    let rebase = resumed.steps_per_old_step;
    let started = Instant::now();
    let (mut sim, aggregate_radius, mut frames) = match resumed.checkpoint.take() {
        Some(c) => (
            Simulation::new(
                c.state,
                params,
                settings,
                s.seed.wrapping_add(2),
                c.step * rebase,
            ),
            c.aggregate_radius,
            c.frames,
        ),
        None => {
            let aggregate = s.aggregate(ctx, spec)?;
            ctx.progress(0.1);
            let radius = match s.geometry {
                GeometrySpec::Spheres => single_aggregate_radius(&aggregate.positions()).0,
                GeometrySpec::Cylinders => s.radius.unwrap_or(f64::NAN),
            };
            let wall = tube(&aggregate, s.ring, s.layers, s.gap).map_err(JobError::Failed)?;
            (
                Simulation::new(wall, params, settings, s.seed.wrapping_add(2), 0),
                radius,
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
    let fresh = frames.is_empty();
    if fresh {
        let frame = analyse(&mut sim, s.ring);
        snapshots(ctx, &sim, &frame.profile, "start")?;
        frames.push(frame);
    }
    let start_step = sim.step;
    let mut checkpoint = |sim: &Simulation, frames: &[Frame]| {
        checkpoint::encode(
            spec,
            "run",
            &Checkpoint {
                state: sim.state().clone(),
                step: sim.step,
                aggregate_radius,
                frames: frames.to_vec(),
            },
        )
    };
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
        &mut |sim| Ok(analyse(sim, s.ring)),
    )?;
    let elapsed = started.elapsed().as_secs_f64();
    let particle_steps_per_s =
        (sim.step - start_step) as f64 * sim.state().len() as f64 / elapsed.max(1e-9);
    ctx.progress(0.96);
    let (first, last) = match (frames.first(), frames.last()) {
        (Some(a), Some(b)) => (*a, *b),
        _ => return Err(JobError::Failed("no frames".into())),
    };
    // After a blow-up the state is not worth a snapshot: the frames before it are the result.
    if !matches!(stopped, Some(JobError::Failed(_))) {
        snapshots(ctx, &sim, &last.profile, "end")?;
    }
    let series = |label: &str, value: fn(&Frame) -> f64, dashed: bool| Curve {
        label: label.into(),
        points: frames.iter().map(|f| (f.t, value(f))).collect(),
        dashed,
    };
    output::svg(
        ctx,
        "radii.svg",
        crate::plots::xy::render(&XyChart {
            title: "Tube wall: inner (lumen) and outer radius about the axis".into(),
            x_label: "t / T".into(),
            y_label: "radius / σ".into(),
            curves: vec![
                series("outer radius", |f| f.profile.outer_radius, false),
                series("inner radius", |f| f.profile.inner_radius, true),
            ],
            points: vec![],
            y_range: None,
        }),
    )?;
    output::svg(
        ctx,
        "fusion.svg",
        crate::plots::xy::render(&XyChart {
            title: "Tube fusion: neck fill at the junctions and roundness of the wall".into(),
            x_label: "t / T".into(),
            y_label: "ratio".into(),
            curves: vec![
                series("neck fill", |f| f.profile.neck_fill, false),
                series("outer roundness", |f| f.profile.outer_roundness, true),
                series("inner roundness", |f| f.profile.inner_roundness, true),
            ],
            points: vec![],
            y_range: Some((0.0, 1.05)),
        }),
    )?;
    let trajectory_frames = write_trajectory(ctx, trajectory)?;
    output::csv(
        ctx,
        "frames.csv",
        &[
            "t",
            "inner_radius",
            "outer_radius",
            "outer_roundness",
            "inner_roundness",
            "neck_fill",
            "filled_sectors",
            "energy_intercellular",
        ],
        frames.iter().map(|f| {
            vec![
                f.t,
                f.profile.inner_radius,
                f.profile.outer_radius,
                f.profile.outer_roundness,
                f.profile.inner_roundness,
                f.profile.neck_fill,
                f.profile.filled_sectors as f64,
                f.energy_inter,
            ]
        }),
    )?;
    let mut summary = json!({
        "geometry": s.geometry,
        "aggregates": s.ring * s.layers,
        "cells": sim.state().cells(),
        "particles": sim.state().len(),
        "steps": sim.step,
        "frames": frames.len(),
        "trajectory_frames": trajectory_frames,
        "aggregate_radius": aggregate_radius,
        "inner_radius_start": first.profile.inner_radius,
        "inner_radius_end": last.profile.inner_radius,
        "outer_radius_start": first.profile.outer_radius,
        "outer_radius_end": last.profile.outer_radius,
        "neck_fill_start": first.profile.neck_fill,
        "neck_fill_end": last.profile.neck_fill,
        "outer_roundness_end": last.profile.outer_roundness,
        "particle_steps_per_s": particle_steps_per_s,
        "compute_s": elapsed,
    });
    resumed.annotate(&mut summary);
    let summary = output::conclude(
        ctx,
        summary,
        stopped,
        Some(sim.step),
        |summary| json!({"kind": "cpd.tube", "spec": spec, "summary": summary, "frames": frames}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}
