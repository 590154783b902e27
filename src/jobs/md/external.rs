//! md.run on GROMACS or OpenMM: md.export's deck of the spec, run with the operator's command
//! in the job's `engine/` directory, followed for progress and ns/day, cancelled with SIGTERM
//! and resumed from the engine's own checkpoint (GROMACS `run.cpt`, OpenMM `checkpoint.chk`),
//! re-attached after a server restart; its outputs become this kind's artifacts: `series.csv`
//! and its plots, `trajectory.mcap` and `trajectory.dcd` of the trajectory selection.

use std::path::Path;
use std::time::Instant;

use super::export::{Exported, exported};
use super::reporters::{SERIES, SERIES_COLUMNS};
use super::run::{RunSpec, plot_series, topology};
use super::state::FinalState;
use crate::jobs::artifacts as output;
use crate::jobs::artifacts::FINAL_STATE;
use crate::jobs::context::JobContext;
use crate::jobs::external::{self, Ending, Engine, supervise};
use crate::jobs::kind::JobError;
use crate::jobs::series::SeriesFile;
use crate::jobs::trajectory::{DcdLayout, TrajectoryFiles};
use serde_json::{Value, json};
use traj::read::{Format, open};

/// The engines an md.run may go to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MdEngine {
    Gromacs,
    Openmm,
}

impl MdEngine {
    pub fn engine(self) -> Engine {
        match self {
            MdEngine::Gromacs => Engine::Gromacs,
            MdEngine::Openmm => Engine::Openmm,
        }
    }
}

fn failed(message: impl Into<String>) -> JobError {
    JobError::Failed(message.into())
}

/// Marks a deck written into the work directory (a resumed job keeps its files, checkpoint and
/// log, and must not overwrite them).
const DECK_WRITTEN: &str = "deck.written";

pub fn run(
    spec: &Value,
    s: &RunSpec,
    engine: MdEngine,
    ctx: &mut JobContext,
) -> Result<Value, JobError> {
    let engines = ctx.limits().engines;
    engines.check(engine.engine()).map_err(failed)?;
    let exported = exported(s, ctx)?;
    let dir = external::work_dir(ctx)?;
    if !dir.join(DECK_WRITTEN).exists() {
        for (name, text) in &exported.files {
            std::fs::write(dir.join(name), text)
                .map_err(|e| failed(format!("writing {name}: {e}")))?;
        }
        std::fs::write(dir.join(DECK_WRITTEN), "").map_err(|e| failed(e.to_string()))?;
    }
    let total_steps = exported.plan.total_steps;
    let dt_ps = exported.plan.settings.dt_ps;
    let started = Instant::now();
    let mut first_seen: Option<u64> = None;
    let mut report = |step: u64| {
        let first = *first_seen.get_or_insert(step);
        let seconds = started.elapsed().as_secs_f64();
        let fraction = (step as f64 / total_steps.max(1) as f64).min(1.0);
        if step > first && seconds > 0.0 {
            let ns_per_day = (step - first) as f64 * dt_ps * 1e-3 / (seconds / 86_400.0);
            ctx.progress_with_rate(fraction, ns_per_day, "ns/day");
        } else {
            ctx.progress(fraction);
        }
    };
    let (ending, log) = match engine {
        MdEngine::Gromacs => {
            if !dir.join("run.tpr").exists() {
                let mut grompp = engines.gmx("grompp");
                grompp.extend(
                    exported.gromacs_commands[0]
                        .split_whitespace()
                        .skip(2)
                        .map(String::from),
                );
                external::run_to_end(&dir, &grompp, "")?;
            }
            let mut mdrun = engines.mdrun();
            // The final configuration as GROMOS96, to 1e-9 nm with velocities: the final state.
            mdrun.extend(["-deffnm", "run", "-cpi", "run.cpt", "-c", FINAL_G96].map(String::from));
            let log = dir.join("mdrun.out");
            let run_log = dir.join("run.log");
            let ending = supervise(ctx, &dir, &mdrun, &log, || {
                if let Some(step) = gromacs_step(&run_log) {
                    report(step);
                }
            })?;
            (ending, run_log)
        }
        MdEngine::Openmm => {
            let mut python = engines.python();
            python.push("run_openmm.py".into());
            let log = dir.join("openmm.out");
            let outer = s.integrator.long_range_every;
            let ending = supervise(ctx, &dir, &python, &log, || {
                if let Some(step) = openmm_step(&log) {
                    report(step * outer);
                }
            })?;
            (ending, log)
        }
    };
    match ending {
        Ending::Cancelled => return Err(JobError::Cancelled),
        Ending::Failed(why) => return Err(failed(why)),
        Ending::Exited => {}
    }
    let finished = match engine {
        MdEngine::Gromacs => dir.join(FINAL_G96).exists(),
        MdEngine::Openmm => dir.join(OPENMM_FINISHED).exists(),
    };
    if !finished {
        return Err(failed(format!(
            "{} stopped before the end of the run; the end of {}:\n{}",
            engine.engine().name(),
            log.display(),
            external::log_tail(&log, 20)
        )));
    }
    ctx.progress(0.97);
    let rows = match engine {
        MdEngine::Gromacs => gromacs_series(&dir, engines)?,
        MdEngine::Openmm => openmm_series(
            &dir.join("openmm_series.csv"),
            dt_ps * s.integrator.long_range_every as f64,
        )?,
    };
    let mut series = SeriesFile::create(ctx.dir(), SERIES, &SERIES_COLUMNS)?;
    // The engines' rows end at the pressures: the box columns are left NaN.
    for row in &rows {
        let mut row = row.clone();
        row.resize(SERIES_COLUMNS.len(), f64::NAN);
        series.append(&row)?;
    }
    let rows = series.finish(ctx)?;
    plot_series(ctx, &rows)?;
    let frames = if exported.plan.frame_steps > 0 {
        let (path, format) = match engine {
            MdEngine::Gromacs => (dir.join("run.xtc"), Format::Xtc),
            MdEngine::Openmm => (dir.join("trajectory.dcd"), Format::Dcd),
        };
        ingest_trajectory(ctx, s, &exported, &path, format)?
    } else {
        0
    };
    let final_state = match engine {
        MdEngine::Gromacs => gromacs_final_state(&dir.join(FINAL_G96), total_steps, dt_ps)?,
        MdEngine::Openmm => openmm_final_state(&dir.join(OPENMM_FINAL_STATE))?,
    };
    if final_state.positions_nm.len() != exported.loaded.system.n_atoms() {
        return Err(failed(format!(
            "{}'s final configuration has {} atoms, the system {}",
            engine.engine().name(),
            final_state.positions_nm.len(),
            exported.loaded.system.n_atoms()
        )));
    }
    let state = FinalState {
        step: final_state.step,
        time_ps: final_state.time_ps,
        timestep_ps: dt_ps,
        seed: s.integrator.seed,
        box_nm: final_state.box_nm,
        positions_nm: final_state.positions_nm,
        velocities_nm_per_ps: final_state.velocities_nm_per_ps,
        pair_list_reference: None,
        pair_list_schedule: None,
        reference_positions_nm: exported.loaded.positions.clone(),
        barostat: None,
    };
    let bytes = serde_json::to_vec(&state).map_err(|e| failed(format!("final state: {e}")))?;
    ctx.write_artifact(FINAL_STATE, "application/json", &bytes)?;
    let summary = json!({
        "engine": engine.engine().name(),
        "atoms": exported.loaded.system.n_atoms(),
        "source": exported.loaded.source,
        "steps": total_steps,
        "series_rows": rows.len(),
        "frames": frames,
        "differences": exported.differences,
        "wall_seconds_this_session": started.elapsed().as_secs_f64(),
    });
    output::json(
        ctx,
        "results.json",
        &json!({"kind": "md.run", "spec": spec, "summary": summary}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}

/// What the OpenMM script writes when its run is complete.
const OPENMM_FINISHED: &str = "openmm_finished";
/// The OpenMM script's final positions, velocities, step and box.
const OPENMM_FINAL_STATE: &str = "openmm_final_state.json";
/// mdrun's final configuration.
const FINAL_G96: &str = "run.g96";

/// The end of an engine's run: what final_state.json needs from it.
#[derive(serde::Deserialize)]
struct EngineFinalState {
    step: u64,
    time_ps: f64,
    box_nm: [f64; 3],
    positions_nm: Vec<[f64; 3]>,
    velocities_nm_per_ps: Vec<[f64; 3]>,
}

fn openmm_final_state(path: &Path) -> Result<EngineFinalState, JobError> {
    let bytes =
        std::fs::read(path).map_err(|e| failed(format!("reading {}: {e}", path.display())))?;
    serde_json::from_slice(&bytes).map_err(|e| failed(format!("{}: {e}", path.display())))
}

/// mdrun's GROMOS96 final configuration (written at the end of the run's `steps` steps of
/// `dt_ps`): the POSITION, VELOCITY and BOX blocks (the last three numbers of each POSITION and
/// VELOCITY line; nm, nm/ps), and TIMESTEP where the file has one.
fn gromacs_final_state(path: &Path, steps: u64, dt_ps: f64) -> Result<EngineFinalState, JobError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| failed(format!("reading {}: {e}", path.display())))?;
    let bad = |why: &str| failed(format!("{}: {why}", path.display()));
    let mut block = "";
    let (mut step, mut time_ps, mut box_nm) = (None, None, None);
    let (mut positions, mut velocities) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let trimmed = line.trim();
        if block.is_empty() || trimmed == "END" {
            block = if trimmed == "END" { "" } else { trimmed };
            continue;
        }
        let numbers: Vec<f64> = trimmed
            .split_whitespace()
            .filter_map(|w| w.parse().ok())
            .collect();
        let last3 = || -> Result<[f64; 3], JobError> {
            numbers[numbers.len().saturating_sub(3)..]
                .try_into()
                .map_err(|_| {
                    bad(&format!(
                        "a {block} line without three numbers: {trimmed:?}"
                    ))
                })
        };
        match block {
            "TIMESTEP" if numbers.len() == 2 => {
                step = Some(numbers[0] as u64);
                time_ps = Some(numbers[1]);
            }
            "POSITION" | "POSITIONRED" => positions.push(last3()?),
            "VELOCITY" | "VELOCITYRED" => velocities.push(last3()?),
            "BOX" if numbers.len() >= 3 => box_nm = Some([numbers[0], numbers[1], numbers[2]]),
            _ => {}
        }
    }
    if velocities.len() != positions.len() {
        return Err(bad("the velocities do not match the positions"));
    }
    Ok(EngineFinalState {
        step: step.unwrap_or(steps),
        time_ps: time_ps.unwrap_or(steps as f64 * dt_ps),
        box_nm: box_nm.ok_or_else(|| bad("no BOX block"))?,
        positions_nm: positions,
        velocities_nm_per_ps: velocities,
    })
}

/// The last step GROMACS logged: the line under its last `Step  Time` header in `run.log`.
fn gromacs_step(run_log: &Path) -> Option<u64> {
    let text = external::log_end(run_log)?;
    let mut below: Option<&str> = None;
    for line in text.lines().rev() {
        let words: Vec<&str> = line.split_whitespace().collect();
        if words == ["Step", "Time"] {
            return below?.split_whitespace().next()?.parse().ok();
        }
        below = Some(line);
    }
    None
}

/// The last integrator step the OpenMM script printed (its progress reporter's CSV lines:
/// progress %, step, ns/day, time left).
fn openmm_step(log: &Path) -> Option<u64> {
    let text = external::log_end(log)?;
    text.lines()
        .rev()
        .find_map(|line| line.split(',').nth(1)?.trim().parse().ok())
}

/// GROMACS's energies as this kind's series rows (`gmx energy`, full precision).
fn gromacs_series(
    dir: &Path,
    engines: &external::EngineCommands,
) -> Result<Vec<Vec<f64>>, JobError> {
    // Columns of SERIES_COLUMNS after time, as GROMACS names them ('-' for ' ').
    const TERMS: [&str; 8] = [
        "Potential",
        "Kinetic-En.",
        "Total-Energy",
        "Temperature",
        "Pressure",
        "Pres-XX",
        "Pres-YY",
        "Pres-ZZ",
    ];
    let mut energy = engines.gmx("energy");
    energy.extend(["-f", "run.edr", "-o", "energy.xvg", "-dp"].map(String::from));
    external::run_to_end(dir, &energy, &format!("{}\n\n", TERMS.join("\n")))?;
    let xvg = std::fs::read_to_string(dir.join("energy.xvg"))
        .map_err(|e| failed(format!("reading energy.xvg: {e}")))?;
    let legends: Vec<String> = xvg
        .lines()
        .filter(|l| l.starts_with("@ s") && l.contains("legend"))
        .filter_map(|l| l.split('"').nth(1).map(|n| n.replace(' ', "-")))
        .collect();
    let column: Vec<Option<usize>> = TERMS
        .iter()
        .map(|t| legends.iter().position(|l| l == t))
        .collect();
    let mut rows = Vec::new();
    for line in xvg
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('@'))
    {
        let values: Vec<f64> = line
            .split_whitespace()
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect();
        let Some(&time) = values.first() else {
            continue;
        };
        let mut row = vec![time];
        row.extend(column.iter().map(|c| {
            c.and_then(|c| values.get(c + 1).copied())
                .unwrap_or(f64::NAN)
        }));
        rows.push(row);
    }
    Ok(rows)
}

/// The OpenMM script's series (`openmm_series.csv`: step, time, potential, kinetic, total,
/// temperature, speed); OpenMM reports no pressure, so those columns are NaN.
fn openmm_series(path: &Path, outer_step_ps: f64) -> Result<Vec<Vec<f64>>, JobError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| failed(format!("reading {}: {e}", path.display())))?;
    let mut rows = Vec::new();
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.trim().parse().unwrap_or(f64::NAN))
            .collect();
        if v.len() < 6 {
            continue;
        }
        let time_ps = v[0] * outer_step_ps;
        rows.push(vec![
            time_ps,
            v[2],
            v[3],
            v[4],
            v[5],
            f64::NAN,
            f64::NAN,
            f64::NAN,
            f64::NAN,
        ]);
    }
    Ok(rows)
}

/// The engine's trajectory (XTC or DCD of the trajectory selection) rewritten as this kind's
/// `trajectory.mcap` (and `trajectory.dcd`); returns the frames.
fn ingest_trajectory(
    ctx: &mut JobContext,
    s: &RunSpec,
    exported: &Exported,
    path: &Path,
    format: Format,
) -> Result<usize, JobError> {
    let loaded = &exported.loaded;
    let atoms = &exported.frame_atoms;
    let mut reader = open(path, format).map_err(|e| failed(format!("{}: {e}", path.display())))?;
    let topology = topology(loaded, atoms, &s.trajectory.selection);
    let dcd = s.trajectory.dcd.then_some(DcdLayout {
        atoms: atoms.len(),
        timestep_ps: exported.plan.settings.dt_ps,
        frame_steps: exported.plan.frame_steps,
        first_step: 0,
        box_nm: loaded.system.box_nm,
    });
    let mut files = TrajectoryFiles::create(ctx.dir(), &topology, dcd)?;
    let mut frames = 0;
    let mut frame = traj::read::InputFrame::default();
    while reader
        .read_next(&mut frame)
        .map_err(|e| failed(format!("{}: {e}", path.display())))?
    {
        if frame.positions_nm.len() != 3 * atoms.len() {
            return Err(failed(format!(
                "{}: frame {frames} has {} atoms, the trajectory selection {}",
                path.display(),
                frame.positions_nm.len() / 3,
                atoms.len()
            )));
        }
        files.append(&traj::Frame {
            time: frame.time_ps,
            step: frame.step.max(0) as u64,
            positions: std::mem::take(&mut frame.positions_nm),
        })?;
        frames += 1;
    }
    files.finish(ctx)?;
    Ok(frames)
}
