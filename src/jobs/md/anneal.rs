//! `silica.anneal`: the amorphous silica of thesis section 3.2.2 (issue 17 item 7): O and Si in
//! a 2:1 ratio placed in a periodic box at 2.2 g/cm³, melted and quenched by Langevin NVT with
//! the stepwise schedule (7000 → 5000 → 2000 → 300 K for 20, 20, 50 and 50 ps; 1 fs, 5 ps⁻¹), BKS
//! with Vollmayr's truncation and the Eq. 3.1 grid keeping a pore along z open
//! ([`md::annealing`]), then checked ([`md::silica_checks`]) and cleaved to a neutral SiO₂ slab
//! whose residues are the WCA silica templates of Table 3.1 ([`md::silica_slab`]).
//!
//! The job streams the temperature and energy series, reports progress and rate, polls cancel
//! every few steps and checkpoints on its wall-clock interval at a progress step, where the
//! engine rebuilds its pair lists ([`md::annealing::AnnealingSettings::progress_every_steps`]),
//! so that a resumed job ends with the bits of one that never stopped.

mod outputs;

use crate::jobs::artifacts as output;
use crate::jobs::checkpoint;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::series::{SeriesFile, SeriesMark};
use crate::jobs::spec::{check, check_count, parse};
use md::annealing::{
    Annealing, AnnealingPore, AnnealingSettings, AnnealingState, MinimumSeparations,
    SilicaAnnealing, THESIS_ANNEALING_BOX_NM, THESIS_SILICA_DENSITY_G_PER_CM3,
    silicon_count_for_density,
};
use md::annealing_forces::EwaldSettings;
use md::temperature_schedule::{
    THESIS_ANNEALING_FRICTION_PER_PS, THESIS_SILICA_ANNEALING, TemperatureStage, stage_steps,
};
use md::units::NM_PER_ANGSTROM;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// One stage of the schedule: the thermostat's target, held for a duration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    pub temperature_k: f64,
    /// A whole number of time steps, ps.
    pub duration_ps: f64,
}

fn thesis_box() -> [f64; 3] {
    THESIS_ANNEALING_BOX_NM.map(|x| x / NM_PER_ANGSTROM)
}
fn default_seed() -> u64 {
    1
}
fn thesis_stages() -> Vec<StageSpec> {
    (THESIS_SILICA_ANNEALING.iter())
        .map(|s| StageSpec {
            temperature_k: s.temperature_k,
            duration_ps: s.duration_ps,
        })
        .collect()
}
fn thesis_time_step() -> f64 {
    1.0
}
fn thesis_friction() -> f64 {
    THESIS_ANNEALING_FRICTION_PER_PS
}
fn default_grid_radius() -> f64 {
    6.0
}
fn default_grid_spacing() -> f64 {
    md::annealing::DEFAULT_PORE_GRID_SPACING_NM / NM_PER_ANGSTROM
}
fn default_pore() -> Option<PoreSpec> {
    Some(PoreSpec {
        grid_radius_angstrom: default_grid_radius(),
        grid_spacing_angstrom: default_grid_spacing(),
    })
}
fn thesis_slab_thickness() -> f64 {
    25.0
}
fn default_vacuum() -> f64 {
    35.0
}
fn report_interval() -> f64 {
    0.1
}
fn checkpoint_interval() -> f64 {
    120.0
}

/// The pore: grid points filling a cylinder about the box's central z axis, each repelling
/// every atom with the thesis's Eq. 3.1 (R = 3 Å, σ = 3 Å, F₀ = 8 kcal/mol/Å).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoreSpec {
    /// Radius of the cylinder the grid points fill, Å (default 6, our choice: the thesis gives
    /// no pore size). No atom is placed within it plus R.
    #[serde(default = "default_grid_radius")]
    pub grid_radius_angstrom: f64,
    /// Spacing of the grid points, Å (default 2, our choice).
    #[serde(default = "default_grid_spacing")]
    pub grid_spacing_angstrom: f64,
}

/// A silica annealing; the defaults are the thesis's (section 3.2.2) where it states them.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AnnealSpec {
    /// Periodic box, Å (default 62 × 62 × 60). It holds as many SiO₂ as give 2.2 g/cm³
    /// outside the pore.
    #[serde(default = "thesis_box")]
    pub box_angstrom: [f64; 3],
    /// Seed of the placement, the initial velocities and the Langevin noise.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The schedule, run stepwise (default 7000 K 20 ps, 5000 K 20 ps, 2000 K 50 ps, 300 K
    /// 50 ps).
    #[serde(default = "thesis_stages")]
    pub stages: Vec<StageSpec>,
    /// Time step, fs (default 1).
    #[serde(default = "thesis_time_step")]
    pub time_step_fs: f64,
    /// Langevin friction, 1/ps (default 5).
    #[serde(default = "thesis_friction")]
    pub friction_per_ps: f64,
    /// The pore grid (default on); `null` anneals without a pore.
    #[serde(default = "default_pore")]
    pub pore: Option<PoreSpec>,
    /// The slab cleaved from the annealed box, Å (default 25, the thesis's "~25 Å"): the
    /// SiO₂ nearest the box's middle plane, as many as this fraction of the box height holds.
    #[serde(default = "thesis_slab_thickness")]
    pub slab_thickness_angstrom: f64,
    /// Empty space added to the slab's thickness in its box, Å (default 35, our choice).
    #[serde(default = "default_vacuum")]
    pub slab_vacuum_angstrom: f64,
    /// Interval of the series, ps (default 0.1).
    #[serde(default = "report_interval")]
    pub report_interval_ps: f64,
    /// Wall-clock seconds between checkpoints (default 120).
    #[serde(default = "checkpoint_interval")]
    pub checkpoint_interval_s: f64,
}

/// The most atoms a box may hold: PDB atom serials have five digits.
const MAX_ATOMS: usize = 99_999;

/// Steps between polls of cancel and progress at most (and the engine's pair-list rebuilds,
/// where a checkpoint may be taken).
const POLL_STEPS: u64 = 10;

/// The engine's annealing and the job's step plan.
struct Plan {
    scene: SilicaAnnealing,
    total_steps: u64,
    report_steps: u64,
    slab_silicon: usize,
}

impl Plan {
    fn atoms(&self) -> usize {
        3 * self.scene.n_silicon
    }
}

fn whole_steps(path: &str, interval_ps: f64, dt_ps: f64) -> Result<u64, FieldError> {
    let steps = (interval_ps / dt_ps).round();
    if steps < 1.0 || (steps * dt_ps - interval_ps).abs() > 1e-6 * interval_ps.max(dt_ps) {
        return Err(FieldError::new(
            path,
            format!("{interval_ps} ps is not a whole number of {dt_ps} ps steps"),
        ));
    }
    Ok(steps as u64)
}

fn greatest_common_divisor(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        greatest_common_divisor(b, a % b)
    }
}

fn plan(s: &AnnealSpec) -> Result<Plan, FieldError> {
    // Every edge at least twice the 5.5 Å cutoff plus the 0.8 Å pair buffer.
    for (a, &edge) in s.box_angstrom.iter().enumerate() {
        check(&format!("box_angstrom[{a}]"), edge, 13.0, 150.0)?;
    }
    let box_nm = s.box_angstrom.map(|x| x * NM_PER_ANGSTROM);
    check("time_step_fs", s.time_step_fs, 0.05, 4.0)?;
    check("friction_per_ps", s.friction_per_ps, 0.0, 1000.0)?;
    let dt_ps = s.time_step_fs * 1e-3;
    check_count("stages", s.stages.len(), 1, 16)?;
    for (i, stage) in s.stages.iter().enumerate() {
        check(
            &format!("stages[{i}].temperature_k"),
            stage.temperature_k,
            1.0,
            20_000.0,
        )?;
        check(
            &format!("stages[{i}].duration_ps"),
            stage.duration_ps,
            dt_ps,
            10_000.0,
        )?;
        whole_steps(
            &format!("stages[{i}].duration_ps"),
            stage.duration_ps,
            dt_ps,
        )?;
    }
    let stages: Vec<TemperatureStage> = (s.stages.iter())
        .map(|stage| TemperatureStage {
            temperature_k: stage.temperature_k,
            duration_ps: stage.duration_ps,
        })
        .collect();
    let total_steps: u64 = stage_steps(&stages, dt_ps)
        .map_err(|e| FieldError::new("stages", e))?
        .iter()
        .sum();
    let total_ps = total_steps as f64 * dt_ps;
    check("report_interval_ps", s.report_interval_ps, dt_ps, total_ps)?;
    let report_steps = whole_steps("report_interval_ps", s.report_interval_ps, dt_ps)?;
    check(
        "checkpoint_interval_s",
        s.checkpoint_interval_s,
        1.0,
        86_400.0,
    )?;
    let lateral_angstrom = s.box_angstrom[0].min(s.box_angstrom[1]);
    let pore = match &s.pore {
        Some(p) => {
            check(
                "pore.grid_radius_angstrom",
                p.grid_radius_angstrom,
                0.0,
                0.25 * lateral_angstrom,
            )?;
            check(
                "pore.grid_spacing_angstrom",
                p.grid_spacing_angstrom,
                0.5,
                10.0,
            )?;
            Some(AnnealingPore {
                grid_radius_nm: p.grid_radius_angstrom * NM_PER_ANGSTROM,
                grid_spacing_nm: p.grid_spacing_angstrom * NM_PER_ANGSTROM,
            })
        }
        None => None,
    };
    let excluded_nm = pore.map_or(0.0, |p| p.excluded_cylinder(box_nm).radius_nm);
    let n_silicon = silicon_count_for_density(box_nm, THESIS_SILICA_DENSITY_G_PER_CM3, excluded_nm);
    if !(1..=MAX_ATOMS / 3).contains(&n_silicon) {
        return Err(FieldError::new(
            "box_angstrom",
            format!(
                "holds {} atoms at 2.2 g/cm³; between 3 and {MAX_ATOMS} fit a PDB",
                3 * n_silicon
            ),
        ));
    }
    check(
        "slab_thickness_angstrom",
        s.slab_thickness_angstrom,
        3.0,
        s.box_angstrom[2],
    )?;
    check("slab_vacuum_angstrom", s.slab_vacuum_angstrom, 0.0, 200.0)?;
    let slab_silicon = ((n_silicon as f64 * s.slab_thickness_angstrom / s.box_angstrom[2]).round()
        as usize)
        .clamp(1, n_silicon);
    let scene = SilicaAnnealing {
        box_nm,
        n_silicon,
        separations: MinimumSeparations::DEFAULT,
        pore,
        stages,
        settings: AnnealingSettings {
            dt_ps,
            friction_per_ps: s.friction_per_ps,
            seed: s.seed,
            progress_every_steps: greatest_common_divisor(report_steps, POLL_STEPS),
        },
        ewald: EwaldSettings::annealing(),
    };
    Ok(Plan {
        scene,
        total_steps,
        report_steps,
        slab_silicon,
    })
}

pub fn validate(spec: &Value, limits: &Limits) -> Result<(), FieldError> {
    let s: AnnealSpec = parse(spec)?;
    let plan = plan(&s)?;
    // Job size in 1e9 atom-steps, as md.run counts it.
    let size = plan.atoms() as f64 * plan.total_steps as f64 / 1e9;
    if size > limits.max_job_size as f64 {
        return Err(FieldError::new(
            "stages",
            format!(
                "{size:.0} × 1e9 atom-steps exceeds this server's limit of {}",
                limits.max_job_size
            ),
        ));
    }
    Ok(())
}

/// What a resumed job continues from.
#[derive(Serialize, Deserialize)]
struct AnnealCheckpoint {
    state: AnnealingState,
    series: SeriesMark,
}

fn failed(message: impl Into<String>) -> JobError {
    JobError::Failed(message.into())
}

/// "atom 12 (O)".
fn describe_atom(n_silicon: usize, atom: usize) -> String {
    let element = if atom < n_silicon { "Si" } else { "O" };
    format!("atom {atom} ({element})")
}

/// A row of the series at the run's current step.
fn series_row(annealing: &Annealing, target_temperature_k: f64) -> [f64; 7] {
    let e = annealing.energies();
    [
        annealing.step as f64 * annealing.settings.dt_ps,
        target_temperature_k,
        annealing.kinetic_temperature_k(),
        e.total_kj_mol(),
        e.buckingham_kj_mol,
        e.coulomb_kj_mol,
        e.pore_grid_kj_mol,
    ]
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: AnnealSpec = parse(spec).map_err(|e| failed(e.to_string()))?;
    let plan = plan(&s).map_err(|e| failed(e.to_string()))?;
    let scene = &plan.scene;
    output::check_cancel(ctx)?;
    let resumed = checkpoint::load::<AnnealCheckpoint>(ctx, spec, "run")?;
    let resumed_from_step = resumed.as_ref().map(|c| c.state.step);
    let (mut annealing, mut series) = match resumed {
        Some(c) => (
            scene.resume(c.state).map_err(failed)?,
            SeriesFile::resume(
                ctx.dir(),
                outputs::SERIES,
                &outputs::SERIES_COLUMNS,
                c.series,
            )?,
        ),
        None => {
            let annealing = scene.start().map_err(failed)?;
            let mut series =
                SeriesFile::create(ctx.dir(), outputs::SERIES, &outputs::SERIES_COLUMNS)?;
            let first_k = scene.stages[0].temperature_k;
            series.append(&series_row(&annealing, first_k))?;
            (annealing, series)
        }
    };
    let start_step = annealing.step;
    let started = Instant::now();
    let every = Duration::from_secs_f64(s.checkpoint_interval_s);
    let mut last_checkpoint = Instant::now();
    let mut stop: Option<JobError> = None;
    let job: &JobContext = ctx;
    let ns_per_day = |step: u64| {
        let wall_s = started.elapsed().as_secs_f64();
        let steps = step.saturating_sub(start_step);
        (wall_s > 0.0).then(|| steps as f64 * scene.settings.dt_ps * 1e-3 / wall_s * 86_400.0)
    };
    let ran = annealing.continue_schedule(&scene.stages, &mut |progress, run| {
        let mut report = || -> Result<(), JobError> {
            output::check_cancel(job)?;
            if progress.step.is_multiple_of(plan.report_steps) {
                series.append(&series_row(run, progress.target_temperature_k))?;
            }
            let fraction = progress.step as f64 / progress.total_steps as f64;
            match ns_per_day(progress.step) {
                Some(rate) => job.progress_with_rate(fraction, rate, "ns/day"),
                None => job.progress(fraction),
            }
            if last_checkpoint.elapsed() >= every {
                let state = AnnealCheckpoint {
                    state: run.state(),
                    series: series.sync()?,
                };
                checkpoint::save(job, spec, "run", &state)?;
                last_checkpoint = Instant::now();
            }
            Ok(())
        };
        report().map_err(|e| {
            let message = e.to_string();
            stop = Some(e);
            message
        })
    });
    let rate = ns_per_day(annealing.step);
    let (stages, stopped) = match ran {
        Ok(stages) => (Some(stages), None),
        Err(md::run::RunStop::BlowUp(b)) => (
            None,
            Some(failed(format!(
                "blow-up at step {}: {}: {}",
                b.step,
                describe_atom(scene.n_silicon, b.atom),
                b.cause
            ))),
        ),
        Err(md::run::RunStop::Stopped(why)) => (None, Some(stop.take().unwrap_or(failed(why)))),
    };
    let rows = series.finish(ctx)?;
    outputs::plot_series(ctx, &rows)?;
    let mut summary = json!({
        "atoms": plan.atoms(),
        "silicon": scene.n_silicon,
        "oxygen": 2 * scene.n_silicon,
        "box_angstrom": s.box_angstrom,
        "steps": annealing.step,
        "total_steps": plan.total_steps,
        "simulated_ps": annealing.step as f64 * scene.settings.dt_ps,
        "resumed_from_step": resumed_from_step,
        "wall_seconds": started.elapsed().as_secs_f64(),
        "ns_per_day": rate,
        "series": {"file": outputs::SERIES, "rows": rows.len()},
    });
    if let Some(stages) = stages {
        let annealed = scene
            .conclude(&annealing, stages)
            .map_err(|e| failed(format!("checks: {e}")))?;
        let slab = md::silica_slab::cleave_slab(
            &annealed,
            plan.slab_silicon,
            s.slab_vacuum_angstrom * NM_PER_ANGSTROM,
        )
        .map_err(|e| failed(format!("slab: {e}")))?;
        let results = outputs::write_structure(ctx, &annealed, &slab)?;
        let map = summary.as_object_mut().expect("an object");
        for (key, value) in results {
            map.insert(key, value);
        }
    }
    let summary = output::conclude(
        ctx,
        summary,
        stopped,
        Some(annealing.step),
        |summary| json!({"kind": "silica.anneal", "spec": spec, "summary": summary}),
    )?;
    match rate {
        Some(rate) => ctx.progress_with_rate(1.0, rate, "ns/day"),
        None => ctx.progress(1.0),
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The thesis's defaults: 62 × 62 × 60 Å, 140 ps at 1 fs, 14k atoms, a slab of about the
    /// 2,200 SiO₂ of the SP systems.
    #[test]
    fn the_defaults_are_the_thesis_scene() {
        let s: AnnealSpec = parse(&json!({"kind": "silica.anneal"})).unwrap();
        let plan = plan(&s).unwrap();
        assert_eq!(plan.total_steps, 140_000);
        assert_eq!(plan.report_steps, 100);
        assert_eq!(plan.scene.settings.progress_every_steps, 10);
        assert_eq!(plan.atoms(), 14_247);
        assert!(
            (1_900..2_100).contains(&plan.slab_silicon),
            "{}",
            plan.slab_silicon
        );
        assert!((plan.scene.pore.unwrap().grid_radius_nm - 0.6).abs() < 1e-12);
    }
}
