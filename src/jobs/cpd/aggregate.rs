//! `cpd.aggregate`: builds a spherical aggregate of N cells and equilibrates it, reporting the
//! radius of the fitted surface, Rg and √(5/3)·Rg along the way (the thesis's 500 cells give
//! R0 ≈ 10.2).

use super::run::{advance_to, slab_projection, to_json};
use super::spec::{ParametersSpec, check_cells, steps_for};
use crate::jobs::context::JobContext;
use crate::jobs::fusion::output::{self, check_cancel};
use crate::jobs::fusion::spec::parse;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::plots::snapshot::Snapshot;
use crate::plots::xy::{Curve, XyChart};
use cpd::integrator::Simulation;
use cpd::scene::spherical_aggregate;
use cpd::shape::{single_aggregate_radius, uniform_ball_radius};
use cpd::system::ParticleState;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::time::Instant;

fn one() -> u64 {
    1
}

fn default_equilibration() -> f64 {
    20.0
}

fn default_record() -> f64 {
    1.0
}

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AggregateSpec {
    /// Number of cells (10 CPs each), 10..50000.
    pub cells: usize,
    #[serde(default = "one")]
    pub seed: u64,
    /// Equilibration time (CPD units, default 20).
    #[serde(default = "default_equilibration")]
    pub equilibration_time: f64,
    /// Interval between radius records (CPD units, default 1).
    #[serde(default = "default_record")]
    pub record_interval: f64,
    #[serde(default)]
    pub parameters: ParametersSpec,
}

pub fn validate(spec: &Value, limits: &Limits) -> Result<(), FieldError> {
    let s: AggregateSpec = parse(spec)?;
    check_cells("cells", s.cells)?;
    s.parameters.validate("parameters")?;
    steps_for(
        "equilibration_time",
        s.equilibration_time,
        s.parameters.time_step,
        s.cells * 10,
        limits.max_job_size,
    )?;
    crate::jobs::fusion::spec::check_positive("record_interval", s.record_interval, 1e6)
}

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    spec: Value,
    state: ParticleState,
    step: u64,
    records: Vec<[f64; 3]>,
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: AggregateSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let params = s.parameters.model();
    let settings = s.parameters.integrator();
    let total = (s.equilibration_time / params.time_step).round() as u64;
    let record_steps = ((s.record_interval / params.time_step).round() as u64).max(1);
    let resumed = ctx
        .load_checkpoint()
        .and_then(|b| serde_json::from_slice::<Checkpoint>(&b).ok())
        .filter(|c| &c.spec == spec);
    let (state, step, mut records) = match resumed {
        Some(c) => (c.state, c.step, c.records),
        None => (spherical_aggregate(s.cells, s.seed), 0, Vec::new()),
    };
    let mut sim = Simulation::new(state, params, settings, s.seed, step);
    let started = Instant::now();
    let start_step = sim.step;
    let mut last_checkpoint = Instant::now();
    while sim.step < total {
        check_cancel(ctx)?;
        let until = ((sim.step / record_steps + 1) * record_steps).min(total);
        let records_ref = &records;
        let mut save = |sim: &Simulation| -> Result<(), JobError> {
            let c = Checkpoint {
                spec: spec.clone(),
                state: sim.state.clone(),
                step: sim.step,
                records: records_ref.clone(),
            };
            Ok(ctx.save_checkpoint(&to_json(&c)?)?)
        };
        advance_to(
            &mut sim,
            until,
            ctx,
            (0.0, 0.95, total),
            &mut last_checkpoint,
            &mut save,
        )?;
        let (radius, rg) = single_aggregate_radius(&sim.state.positions());
        records.push([sim.time(), radius, rg]);
    }
    let elapsed = started.elapsed().as_secs_f64();
    let positions = sim.state.positions();
    let (radius, rg) = single_aggregate_radius(&positions);
    let energies = sim.energies();
    let labels = sim.state.particle_aggregates();
    let centre = cpd::scene::centre(&sim.state);
    let circle: Vec<[f64; 2]> = (0..=120)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 120.0;
            [radius * a.cos(), radius * a.sin()]
        })
        .collect();
    output::svg(
        ctx,
        "snapshot.svg",
        crate::plots::snapshot::render(&Snapshot {
            title: format!(
                "{} cells after t = {:.1}: slab |z| < 1.5 with the fitted radius {radius:.3}",
                s.cells,
                sim.time()
            ),
            particles: slab_projection(
                &positions,
                &labels,
                (centre, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
                1.5,
            ),
            contours: vec![circle],
        }),
    )?;
    output::svg(
        ctx,
        "radius.svg",
        crate::plots::xy::render(&XyChart {
            title: "Relaxation of the aggregate".into(),
            x_label: "t / T".into(),
            y_label: "radius / σ".into(),
            curves: vec![
                Curve {
                    label: "fitted surface radius".into(),
                    points: records.iter().map(|r| (r[0], r[1])).collect(),
                    dashed: false,
                },
                Curve {
                    label: "√(5/3) Rg".into(),
                    points: records
                        .iter()
                        .map(|r| (r[0], uniform_ball_radius(r[2])))
                        .collect(),
                    dashed: true,
                },
            ],
            points: vec![],
            y_range: None,
        }),
    )?;
    output::csv(
        ctx,
        "radius.csv",
        &["t", "radius", "radius_of_gyration"],
        records.iter().map(|r| r.to_vec()),
    )?;
    output::csv(
        ctx,
        "positions.csv",
        &["x", "y", "z", "cell"],
        (0..sim.state.len()).map(|i| {
            vec![
                sim.state.x[i],
                sim.state.y[i],
                sim.state.z[i],
                (i / 10) as f64,
            ]
        }),
    )?;
    let volume = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    let summary = json!({
        "cells": s.cells,
        "particles": sim.state.len(),
        "equilibration_time": s.equilibration_time,
        "steps": sim.step,
        "radius": radius,
        "radius_of_gyration": rg,
        "uniform_ball_radius": uniform_ball_radius(rg),
        "number_density": sim.state.len() as f64 / volume,
        "energy_intercellular": energies.intercellular,
        "energy_intracellular": energies.intracellular,
        "particle_steps_per_s": (sim.step - start_step) as f64 * sim.state.len() as f64 / elapsed.max(1e-9),
        "compute_s": elapsed,
    });
    output::json(
        ctx,
        "results.json",
        &json!({"kind": "cpd.aggregate", "spec": spec, "summary": summary, "records": records}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}
