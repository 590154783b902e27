//! cpd.fusion on LAMMPS: cpd.export's deck of the spec's scene, run with the operator's
//! `--lammps` command in the job's `engine/` directory, followed through `log.lammps` for
//! progress, cancelled with SIGTERM and continued from the newest of its alternating restart
//! files (a run whose process is still alive after a server restart is re-attached instead);
//! its dump is then analysed exactly as cpd.analyze analyses an uploaded one, into cpd.fusion's
//! frames.csv, fit, plots, snapshots and trajectory.mcap.

use std::path::Path;
use std::time::Instant;

use super::analyze::{AnalysisOptions, CellFile, analyse_file};
use super::export::scene_deck;
use super::fusion::FusionSpec;
use crate::jobs::context::JobContext;
use crate::jobs::external::{self, Ending, Engine, supervise};
use crate::jobs::kind::JobError;
use cpd::lammps_export::{INPUT_FILE, RESTART_FILES, TRAJECTORY_FILE, continuation_input};
use serde_json::Value;

fn failed(message: impl Into<String>) -> JobError {
    JobError::Failed(message.into())
}

/// Marks the deck written (a resumed job keeps its files, restarts, log and dump).
const DECK_WRITTEN: &str = "deck.written";
/// The input that continues from a restart file.
const CONTINUATION_FILE: &str = "lammps_continue.cpd";
/// Restart files every this many dump frames.
const RESTART_EVERY_FRAMES: u64 = 10;

pub fn run(spec: &Value, s: &FusionSpec, ctx: &mut JobContext) -> Result<Value, JobError> {
    let engines = ctx.limits().engines;
    engines.check(Engine::Lammps).map_err(failed)?;
    let scene = scene_deck(s, spec, ctx, RESTART_EVERY_FRAMES)?;
    let dir = external::work_dir(ctx)?;
    if !dir.join(DECK_WRITTEN).exists() {
        scene
            .deck
            .write_into(&dir)
            .map_err(|e| failed(format!("writing the LAMMPS deck: {e}")))?;
        std::fs::write(dir.join(DECK_WRITTEN), "").map_err(|e| failed(e.to_string()))?;
    }
    // A run stopped before its end continues from its newest restart file.
    let input = match newest_restart(&dir) {
        Some(restart) => {
            let text = continuation_input(&scene.deck.input, &restart);
            std::fs::write(dir.join(CONTINUATION_FILE), text)
                .map_err(|e| failed(format!("writing {CONTINUATION_FILE}: {e}")))?;
            CONTINUATION_FILE
        }
        None => INPUT_FILE,
    };
    let mut lmp = engines.lmp();
    lmp.extend(
        [
            "-in",
            input,
            "-log",
            "log.lammps",
            "-screen",
            "none",
            "-nocite",
        ]
        .map(String::from),
    );
    let total_steps = scene.run.steps.max(1);
    let started = Instant::now();
    let log = dir.join("log.lammps");
    let ending = supervise(ctx, &dir, &lmp, &dir.join("lammps.out"), || {
        if let Some(step) = lammps_step(&log) {
            let fraction = (step as f64 / total_steps as f64).min(1.0);
            let seconds = started.elapsed().as_secs_f64();
            if seconds > 0.0 && step > 0 {
                ctx.progress_with_rate(0.95 * fraction, step as f64 / seconds, "steps/s");
            } else {
                ctx.progress(0.95 * fraction);
            }
        }
    })?;
    match ending {
        Ending::Cancelled => return Err(JobError::Cancelled),
        Ending::Failed(why) => return Err(failed(why)),
        Ending::Exited => {}
    }
    if lammps_step(&log) != Some(scene.run.steps) {
        return Err(failed(format!(
            "LAMMPS stopped before step {}; the end of {}:\n{}",
            scene.run.steps,
            log.display(),
            external::log_tail(&log, 20)
        )));
    }
    let dump = dir.join(TRAJECTORY_FILE);
    let file = CellFile {
        path: &dump,
        format: traj::read::Format::LammpsDump,
        name: TRAJECTORY_FILE,
        frames: scene.run.steps / scene.run.dump_every_steps.max(1) + 1,
    };
    let options = AnalysisOptions {
        geometry: s.geometry,
        time_step: Some(s.parameters.model().time_step),
        cells: Some(scene.cells),
        parameters: &s.parameters,
        trajectory_every: s.trajectory_every,
    };
    let mut summary = analyse_file(ctx, spec, "cpd.fusion", &file, &options)?;
    summary["engine"] = "lammps".into();
    summary["lammps_seed"] = scene.deck.lammps_seed.into();
    summary["differences"] = scene.deck.differences.clone().into();
    Ok(summary)
}

/// The newer of the two restart files, if LAMMPS wrote one.
fn newest_restart(dir: &Path) -> Option<String> {
    RESTART_FILES
        .iter()
        .filter_map(|name| {
            let modified = std::fs::metadata(dir.join(name)).ok()?.modified().ok()?;
            Some((modified, name))
        })
        .max()
        .map(|(_, name)| name.to_string())
}

/// The last step of the thermo lines at the end of `log.lammps`: lines of the deck's five
/// thermo columns (step, time, pe, evdwl, ebond), all numbers, the first an integer (`run N
/// upto` counts on from the restart's step).
fn lammps_step(log: &Path) -> Option<u64> {
    let text = external::log_end(log)?;
    text.lines().rev().find_map(|line| {
        let fields: Vec<&str> = line.split_whitespace().collect();
        let numeric = fields.len() == 5 && fields.iter().all(|f| f.parse::<f64>().is_ok());
        numeric.then(|| fields[0].parse().ok()).flatten()
    })
}
