//! `cpd.export`: the LAMMPS deck of the scene a `cpd.fusion` spec names — the same two
//! aggregates (built and equilibrated as cpd.fusion does, from the cache when it holds them, or
//! taken from cpd.aggregate jobs), placed `gap` apart, with the model (Eq. 2.1, Table 2.1 or the
//! spec's overrides), the dynamics (Eq. 2.2) and the fusion run's seed — for a run of `time`
//! with a dump and thermo line every `frame_interval`. The files come from
//! [`cpd::lammps_export`]; a README says what carries over exactly and what differs.

use super::fusion::{FusionSpec, aggregates};
use crate::jobs::artifacts::{self as output, check_cancel};
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{GeometrySpec, parse};
use cpd::lammps_export::{
    BOND_TABLE_FILE, DATA_FILE, INPUT_FILE, LammpsDeck, LammpsRun, LammpsScene, TRAJECTORY_FILE,
    export, lammps_seed,
};
use cpd::scene::fusion_pair;
use cpd::system::ParticleState;
use serde_json::{Value, json};

/// The README artifact.
pub const README: &str = "README.md";

/// A cpd.fusion spec, and a fusion seed that LAMMPS's `fix brownian` can take.
pub fn validate(spec: &Value, limits: &Limits) -> Result<(), FieldError> {
    super::fusion::validate(spec, limits)?;
    let s: FusionSpec = parse(spec)?;
    lammps_seed(s.dynamics_seed())
        .map(|_| ())
        .map_err(|why| FieldError::new("seed", format!("the fusion run's seed is seed + 2: {why}")))
}

/// The LAMMPS deck of a cpd.fusion spec's scene, and what it was made from.
pub(super) struct SceneDeck {
    pub deck: LammpsDeck,
    pub run: LammpsRun,
    pub pair: ParticleState,
    pub cells: [usize; 2],
    pub from_cache: usize,
}

/// Builds the two aggregates as cpd.fusion does (from the cache or from jobs), places them and
/// writes the deck; restart files every `restart_every_frames` dump frames (0: none).
pub(super) fn scene_deck(
    s: &FusionSpec,
    spec: &Value,
    ctx: &mut JobContext,
    restart_every_frames: u64,
) -> Result<SceneDeck, JobError> {
    let params = s.parameters.model();
    let settings = s.parameters.integrator();
    let (states, from_cache) = aggregates(s, spec, ctx, &params, &settings)?;
    check_cancel(ctx)?;
    let pair = fusion_pair(&states[0], &states[1], s.gap);
    let frame_steps = ((s.frame_interval / params.time_step).round() as u64).max(1);
    let run = LammpsRun {
        steps: (s.time / params.time_step).round() as u64,
        thermo_every_steps: frame_steps,
        dump_every_steps: frame_steps,
        restart_every_steps: restart_every_frames * frame_steps,
    };
    let scene = LammpsScene {
        state: &pair,
        params: &params,
        settings: &settings,
        seed: s.dynamics_seed(),
    };
    let deck =
        export(&scene, &run).map_err(|why| JobError::Failed(format!("LAMMPS export: {why}")))?;
    Ok(SceneDeck {
        deck,
        run,
        cells: [states[0].cells(), states[1].cells()],
        pair,
        from_cache,
    })
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: FusionSpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let SceneDeck {
        deck,
        run,
        pair,
        cells,
        from_cache,
    } = scene_deck(&s, spec, ctx, 0)?;
    ctx.write_artifact(DATA_FILE, "text/plain", deck.data.as_bytes())?;
    ctx.write_artifact(BOND_TABLE_FILE, "text/plain", deck.bond_table.as_bytes())?;
    ctx.write_artifact(INPUT_FILE, "text/plain", deck.input.as_bytes())?;
    let readme = readme(&s, &pair, cells, &deck, &run);
    ctx.write_artifact(README, "text/markdown", readme.as_bytes())?;
    let summary = json!({
        "geometry": s.geometry,
        "particles": pair.len(),
        "cells": cells,
        "steps": run.steps,
        "dump_every_steps": run.dump_every_steps,
        "thermo_every_steps": run.thermo_every_steps,
        "frames": run.steps / run.dump_every_steps + 1,
        "lammps_seed": deck.lammps_seed,
        "bond_table": {
            "knots": deck.table.knots,
            "spacing": deck.table.spacing,
            "first_knot": deck.table.first_knot,
            "last_knot": deck.table.last_knot(),
        },
        "ghost_cutoff": deck.ghost_cutoff,
        "files": [DATA_FILE, BOND_TABLE_FILE, INPUT_FILE],
        "aggregates_from_cache": from_cache,
        "aggregates_from_jobs": s.aggregates.as_ref().map(|jobs| jobs.iter().map(|r| r.job.clone()).collect::<Vec<_>>()),
        "exact": deck.exact,
        "differences": deck.differences,
    });
    output::json(
        ctx,
        "results.json",
        &json!({"kind": "cpd.export", "spec": spec, "summary": summary}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}

/// How the scene was made, how to run the deck, what it writes, and what carries over.
fn readme(
    s: &FusionSpec,
    pair: &ParticleState,
    cells: [usize; 2],
    deck: &LammpsDeck,
    run: &LammpsRun,
) -> String {
    let shape = match s.geometry {
        GeometrySpec::Spheres => "two spheres".to_string(),
        GeometrySpec::Cylinders => format!(
            "two cylinders periodic along z (L = {})",
            pair.bounds.lengths[2]
        ),
    };
    let origin = match &s.aggregates {
        Some(jobs) => format!(
            "the final states of the cpd.aggregate job(s) {}",
            jobs.iter()
                .map(|r| r.job.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        None => format!(
            "built with seeds {} and {} and equilibrated alone for {} T each, as cpd.fusion does",
            s.seed,
            s.seed.wrapping_add(1),
            s.equilibration_time.unwrap_or_default()
        ),
    };
    let list = |lines: &[String]| lines.iter().map(|l| format!("- {l}\n")).collect::<String>();
    format!(
        "# LAMMPS deck of a CPD fusion scene

The scene of this cpd.fusion spec: {shape}, {} + {} cells ({} particles, 10 per cell), {origin}; \
placed {} sigma apart along x. The fusion run's seed ({}) is LAMMPS's {} seed. \
Model: thesis Eq. 2.1 with the spec's parameters (Table 2.1 by default), {}, time step {}, {} \
steps (time {}).

## Run

    lmp -in {INPUT_FILE}                  # in the directory of the three files
    mpirun -np 4 lmp -in {INPUT_FILE}     # a different noise stream per rank count

LAMMPS 22 Jul 2025 or later with the packages BROWNIAN (`fix brownian`), EXTRA-PAIR \
(`lj/expand`) and MOLECULE (`bond_style table`), e.g. `pip install lammps==2025.7.22.4.0 mpich`. \
LAMMPS warns that 2 table forces are inconsistent with -dE/dr: the two knots at the spring's kink \
r = xi, expected.

## Files

- `{DATA_FILE}`: atoms `id mol type x y z ix iy iz` (atom id = particle + 1, molecule = cell + 1, \
type = aggregate + 1, image flags keeping each cell whole) and the 45 bonds of every cell.
- `{BOND_TABLE_FILE}`: the intracellular potential Eq. 2.1b, energy and force at {} knots {:e} \
apart from r = {} to {}, from this engine's own potential.
- `{INPUT_FILE}`: the input script; its comments repeat the lists below.

It writes `{TRAJECTORY_FILE}` (`id mol type x y z`, sorted by id, every {} steps = frame_interval, \
t = step x time step; periodic coordinates can lie up to half a skin outside [0, L) between \
neighbour-list builds, so fold them before analysis) and a thermo line (step, time, pe, \
evdwl = intercellular, ebond = intracellular energy, totals) every {} steps in `log.lammps`.

## Carries over exactly

{}
## Differs

{}
## Checked

`engine/cpd/tests/lammps_export.rs` runs LAMMPS `run 0` on exported scenes (two spheres; two \
cylinders periodic along z): every particle's force equals this engine's to within the bond \
table's interpolation bound (about 1e-6 of the force RMS), the intercellular energy to round-off, \
the intracellular energy within the table's bound.
",
        cells[0],
        cells[1],
        pair.len(),
        s.gap,
        deck.lammps_seed,
        deck.noise_fix,
        deck.dynamics,
        s.parameters.time_step,
        run.steps,
        s.time,
        deck.table.knots,
        deck.table.spacing,
        deck.table.first_knot,
        deck.table.last_knot(),
        run.dump_every_steps,
        run.thermo_every_steps,
        list(&deck.exact),
        list(&deck.differences),
    )
}
