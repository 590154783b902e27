//! The MD job kinds through the real server: md.energy on a preset and on an uploaded PDB with
//! its OpenMM System XML (both against OpenMM's Reference numbers), md.run on the water box with
//! its series and trajectories, bad specs, and a kill -9 in the middle of a run that resumes from
//! its checkpoint to the same bits as an uninterrupted `cpdmd run`.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::*;
use serde_json::{Value, json};

fn reference(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/reference/md")
        .join(name)
}

fn reference_total() -> f64 {
    let text = std::fs::read_to_string(reference("fs_reference.json")).unwrap();
    let json: Value = serde_json::from_str(&text).unwrap();
    json["energies"]["total"]["kJ_mol"].as_f64().unwrap()
}

fn npy_rows(bytes: &[u8]) -> Vec<f64> {
    npyz::NpyFile::new(bytes)
        .unwrap()
        .into_vec::<f64>()
        .unwrap()
}

fn upload(s: &Server, query: &str, file: &Path) -> String {
    let body = format!("@{}", file.display());
    let url = s.url(&format!("/api/structures?{query}"));
    let r = curl(&[
        "-X",
        "POST",
        "-H",
        "Content-Type: application/octet-stream",
        "--data-binary",
        &body,
        &url,
    ]);
    assert_eq!(r.status, 201, "{}", r.text());
    r.json()["id"].as_str().unwrap().to_string()
}

#[test]
fn md_energy_matches_openmm_on_the_preset_and_on_an_upload() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let preset = s.get("/api/presets/md-energy-FS").json();
    let id = s.submit(&preset["spec"].to_string());
    let pdb = upload(&s, "format=pdb", &reference("fs_system.pdb"));
    let xml = upload(
        &s,
        "format=openmm-system-xml",
        &reference("fs_system_openmm.xml.gz"),
    );
    let spec = json!({"kind": "md.energy", "structure": {"upload": pdb},
                      "parameters": {"system_xml": {"upload": xml}},
                      "nonbonded": {"pme": {"grid": [64, 64, 96], "order": 5}}});
    let uploaded = s.submit(&spec.to_string());
    let expected = reference_total();
    let forces = npy_rows(&std::fs::read(reference("fs_forces.npy")).unwrap());
    let rms = (forces.iter().map(|f| f * f).sum::<f64>() / (forces.len() / 3) as f64).sqrt();
    for job in [&id, &uploaded] {
        let done = s.wait_finished(job, Duration::from_secs(120));
        assert_eq!(done["status"], "succeeded", "{done}");
        let total = done["summary"]["total_kJ_mol"].as_f64().unwrap();
        assert!((total - expected).abs() < 0.02, "{total} vs {expected}");
        let energies: Value = serde_json::from_slice(&s.artifact(job, "energies.json")).unwrap();
        let kcal = energies["total"]["kcal_mol"].as_f64().unwrap();
        assert!((kcal * 4.184 - total).abs() < 1e-6);
        let ours = npy_rows(&s.artifact(job, "forces.npy"));
        assert_eq!(ours.len(), forces.len());
        let worst = ours
            .chunks(3)
            .zip(forces.chunks(3))
            .map(|(a, b)| {
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .fold(0.0, f64::max);
        assert!(worst < 1e-4 * rms, "force error {worst}");
    }
}

/// 0.2 ps of the water box at 2 fs: short enough for a test, long enough to checkpoint.
fn water_run(checkpoint_interval_s: f64) -> Value {
    json!({"kind": "md.run", "structure": {"preset": "water-box"},
           "integrator": {"time_step_fs": 2.0, "short_range_every": 1, "long_range_every": 1, "seed": 5},
           "duration_ps": 0.2, "report_interval_ps": 0.01,
           "trajectory": {"interval_ps": 0.05, "selection": "element O"},
           "restraints": [{"selection": "element O and z < 0", "axes": "z"}],
           "forces": [{"selection": "water and element O and z > 10", "force_kcal_mol_angstrom": [0.0, 0.0, -0.5]}],
           "checkpoint_interval_s": checkpoint_interval_s})
}

/// [`water_run`] long enough (500 steps, several wall seconds on a fast machine) to write a
/// checkpoint every second before it ends, for the tests that interrupt it; its pair list on
/// the Verlet-buffer schedule, whose build and prune positions a resume must restore.
fn interrupted_water_run() -> Value {
    let mut spec = water_run(1.0);
    spec["duration_ps"] = json!(1.0);
    spec["nonbonded"] = json!({"verlet_buffer_tolerance": 0.005});
    spec
}

#[test]
fn md_run_writes_series_plots_and_trajectories() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let id = s.submit(&water_run(120.0).to_string());
    let done = s.wait_finished(&id, Duration::from_secs(300));
    assert_eq!(done["status"], "succeeded", "{done}");
    let summary = &done["summary"];
    assert_eq!(summary["steps"], 100);
    assert!(summary["pair_list"].is_null(), "the exact list: {summary}");
    assert!(summary["ns_per_day"].as_f64().unwrap() > 0.0);
    assert!(
        summary["ns_per_day_second_half"].as_f64().unwrap() > 0.0,
        "{summary}"
    );
    // The rate of the live progress is kept when the job ends: the run's ns/day.
    assert_eq!(done["rate"]["unit"], "ns/day", "{done}");
    assert_eq!(done["rate"]["value"], summary["ns_per_day"], "{done}");
    assert_eq!(summary["trajectory"]["frames"], 5);
    assert_eq!(summary["trajectory"]["atoms"], 1157);
    let energies = &summary["final"]["energies_kJ_mol"];
    assert!(energies["restraint"].as_f64().unwrap() > 0.0, "{energies}");
    assert!(
        energies["constant_force"].as_f64().unwrap() != 0.0,
        "{energies}"
    );
    let t = summary["final"]["temperature_K"].as_f64().unwrap();
    // From the minimised box the kinetic energy first flows into the potential (equipartition).
    assert!(t > 200.0 && t < 350.0, "temperature {t}");
    let csv = String::from_utf8(s.artifact(&id, "series.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 21, "{csv}");
    for plot in ["energy.svg", "temperature.svg", "pressure.svg"] {
        assert!(
            String::from_utf8(s.artifact(&id, plot))
                .unwrap()
                .contains("<svg")
        );
    }
    let mcap = s.artifact(&id, "trajectory.mcap");
    assert_eq!(&mcap[..8], b"\x89MCAP0\r\n");
    let dcd = s.artifact(&id, "trajectory.dcd");
    assert_eq!(&dcd[4..8], b"CORD");
}

#[test]
fn bad_md_specs_name_the_field() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    for (spec, field) in [
        (
            json!({"kind": "md.energy", "structure": {"preset": "water-box"},
                "nonbonded": {"cutoff_angstrom": 50}}),
            "nonbonded.cutoff_angstrom",
        ),
        (
            json!({"kind": "md.energy", "structure": {"preset": "fs"}}),
            "structure",
        ),
        (
            json!({"kind": "md.run", "structure": {"preset": "water-box"}, "duration_ps": 1.0,
                "integrator": {"short_range_every": 2, "long_range_every": 3}}),
            "integrator.long_range_every",
        ),
        (
            json!({"kind": "md.run", "structure": {"preset": "water-box"}, "duration_ps": 1.0,
                "trajectory": {"selection": "name P and ("}}),
            "trajectory.selection",
        ),
        (
            json!({"kind": "md.run", "structure": {"preset": "water-box"}, "duration_ps": 0.0015}),
            "duration_ps",
        ),
        (
            json!({"kind": "md.run", "structure": {"preset": "water-box"}, "duration_ps": 1.0,
                "nonbonded": {"precision": "double", "verlet_buffer_tolerance": 0.005}}),
            "nonbonded.verlet_buffer_tolerance",
        ),
        (
            json!({"kind": "md.run", "structure": {"preset": "water-box"}, "duration_ps": 1.0,
                "nonbonded": {"verlet_buffer_tolerance": 0.0}}),
            "nonbonded.verlet_buffer_tolerance",
        ),
        (
            json!({"kind": "md.energy", "structure": {"preset": "water-box"},
                "nonbonded": {"verlet_buffer_tolerance": 0.005}}),
            "nonbonded.verlet_buffer_tolerance",
        ),
    ] {
        let r = s.post("/api/jobs", &spec.to_string());
        let problem = r.problem(422);
        assert!(
            problem["field"].as_str().unwrap().starts_with(field),
            "{spec}: {problem}"
        );
    }
}

#[test]
fn md_run_resumes_after_kill_to_the_same_bits() {
    let spec = interrupted_water_run();
    // The uninterrupted run, by `cpdmd run`.
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let (straight, stderr) = run_cli(&spec_path, &dir.path().join("out"), &dir.path().join("var"));
    assert!(
        stderr
            .lines()
            .any(|l| l.contains("100.0%") && l.ends_with(" ns/day")),
        "the last progress line ends with the rate: {stderr}"
    );
    let list = &straight["pair_list"];
    assert!(
        list["outer_every_steps"].as_u64().unwrap() > list["prune_every_steps"].as_u64().unwrap(),
        "{list}"
    );

    let data = dir.path().join("server");
    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(&data, &opts);
    let id = s.submit(&spec.to_string());
    s.wait_checkpoint(&id);
    // A second into the run (running, or just finished): progress comes with ns/day.
    let live = s.job(&id);
    assert_eq!(live["rate"]["unit"], "ns/day", "{live}");
    assert!(live["rate"]["value"].as_f64().unwrap() > 0.0, "{live}");
    let (s, summary) = s.kill_and_resume(&id, &opts);
    assert_eq!(summary["final"], straight["final"], "resumed run differs");
    assert_same_files(&s, &id, &dir.path().join("out"));

    // `cpdmd run` cancelled by SIGTERM after a checkpoint keeps it; run again into the same
    // directory, it resumes to the same end.
    let out = dir.path().join("cancelled");
    let child = std::process::Command::new(BIN)
        .arg("run")
        .arg(&spec_path)
        .arg("--out")
        .arg(&out)
        .arg("--data")
        .arg(dir.path().join("var"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !out.join(".checkpoint").exists() && started.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let term = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(term.success());
    let ended = child.wait_with_output().unwrap();
    if ended.status.success() {
        println!("the run ended before its SIGTERM; nothing to resume");
        return;
    }
    let stderr = String::from_utf8_lossy(&ended.stderr);
    assert!(stderr.contains("job cancelled"), "{stderr}");
    assert!(out.join(".checkpoint").exists() && out.join("series.csv").exists());
    let (resumed, _) = run_cli(&spec_path, &out, &dir.path().join("var"));
    assert!(
        resumed["resumed_from_step"].as_u64().unwrap() > 0,
        "{resumed}"
    );
    assert_eq!(resumed["final"], straight["final"], "resumed run differs");
}

/// The streamed trajectories, the series and the final state of a job are the bytes of the
/// uninterrupted run in `out`.
fn assert_same_files(s: &Server, id: &str, out: &std::path::Path) {
    for name in [
        "trajectory.mcap",
        "trajectory.dcd",
        "series.csv",
        "final_state.json",
    ] {
        assert!(
            s.artifact(id, name) == std::fs::read(out.join(name)).unwrap(),
            "{name} differs from the uninterrupted run's"
        );
    }
}

/// A run cancelled after a checkpoint keeps its series, trajectory (valid files of the frames
/// so far), results and final state, and `POST /api/jobs/{id}/resume` finishes it to the bytes
/// of an uninterrupted run.
#[test]
fn md_run_cancelled_keeps_its_results_and_resumes_to_the_same_bits() {
    let spec = interrupted_water_run();
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let out = dir.path().join("out");
    run_cli(&spec_path, &out, &dir.path().join("var"));
    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(&dir.path().join("server"), &opts);
    let id = s.submit(&spec.to_string());
    s.wait_checkpoint(&id);
    s.post(&format!("/api/jobs/{id}/cancel"), "");
    let job = s.wait_finished(&id, Duration::from_secs(60));
    if job["status"] == "succeeded" {
        println!("the run ended before its cancel; nothing to resume");
        return;
    }
    assert_eq!(job["status"], "cancelled", "{job}");
    let summary = &job["summary"];
    assert_eq!(
        summary["stopped"]["resumable_from_checkpoint"], true,
        "{summary}"
    );
    let frames = summary["trajectory"]["frames"].as_u64().unwrap();
    let (_, stored) = traj::read_trajectory(&s.artifact(&id, "trajectory.mcap")).unwrap();
    assert_eq!(
        stored.len() as u64,
        frames,
        "the partial MCAP is a valid file"
    );
    let dcd = s.artifact(&id, "trajectory.dcd");
    assert_eq!(
        i32::from_le_bytes(dcd[8..12].try_into().unwrap()) as u64,
        frames,
        "the partial DCD counts its frames"
    );
    let series = String::from_utf8(s.artifact(&id, "series.csv")).unwrap();
    let all = std::fs::read_to_string(out.join("series.csv")).unwrap();
    assert!(
        all.starts_with(&series),
        "the partial series is the run's first rows"
    );
    s.assert_artifacts(&id, &["results.json", "final_state.json", "energy.svg"]);
    let r = s.post(&format!("/api/jobs/{id}/resume"), "");
    assert_eq!(r.status, 202, "{}", r.text());
    let done = s.wait_finished(&id, Duration::from_secs(120));
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_same_files(&s, &id, &out);
}

/// A run that blows up (a force of 10⁴ kcal/mol/Å on some oxygens) fails naming the step,
/// the atom and the cause, and keeps its series and the frames before the failing step; it has
/// no final state to continue from, and resumes only with a changed spec.
#[test]
fn md_run_blow_up_keeps_the_frames_before_it() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let spec = json!({"kind": "md.run", "structure": {"preset": "water-box"},
           "integrator": {"time_step_fs": 2.0, "short_range_every": 1, "long_range_every": 1},
           "duration_ps": 0.2, "report_interval_ps": 0.01,
           "trajectory": {"interval_ps": 0.01, "selection": "element O"},
           "forces": [{"selection": "element O and z > 10", "force_kcal_mol_angstrom": [0.0, 0.0, 1.0e4]}]});
    let id = s.submit(&spec.to_string());
    let job = s.wait_finished(&id, Duration::from_secs(120));
    assert_eq!(job["status"], "failed", "{job}");
    let error = job["error"].as_str().unwrap();
    assert!(error.contains("blow-up at step"), "{error}");
    assert!(error.contains("HOH") || error.contains("atom"), "{error}");
    let failing: u64 = error
        .split("blow-up at step ")
        .nth(1)
        .and_then(|r| r.split(':').next())
        .and_then(|n| n.trim().parse().ok())
        .expect("the step in the message");
    let (_, frames) = traj::read_trajectory(&s.artifact(&id, "trajectory.mcap")).unwrap();
    assert!(!frames.is_empty());
    assert!(
        frames.iter().all(|f| f.step < failing),
        "frames up to step {failing}"
    );
    assert_eq!(
        job["summary"]["trajectory"]["frames"].as_u64().unwrap(),
        frames.len() as u64
    );
    assert!(
        s.get(&format!("/api/jobs/{id}/artifacts/final_state.json"))
            .status
            == 404
    );
    let r = s.post(&format!("/api/jobs/{id}/resume"), "");
    assert_eq!(r.problem(409)["status"], 409);
    let r = s.post(&format!("/api/jobs/{id}/resume"), &spec.to_string());
    assert_eq!(r.problem(422)["field"], ".");
}

/// A run started from another's final state continues the dynamics: 0.1 ps and then 0.1 ps
/// more end bit for bit where one 0.2 ps run ends. A run from a frame of a trajectory of all
/// atoms starts there with new velocities; job references that cannot work are 422.
#[test]
fn chained_runs_continue_the_dynamics_bit_for_bit() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let run = |duration: f64, structure: Value| {
        let mut spec = water_run(120.0);
        spec["duration_ps"] = json!(duration);
        spec["structure"] = structure;
        spec["trajectory"] = json!({"interval_ps": 0.05, "selection": "all"});
        spec
    };
    let long = s.submit(&run(0.2, json!({"preset": "water-box"})).to_string());
    let first = s.submit(&run(0.1, json!({"preset": "water-box"})).to_string());
    let first_done = s.wait_finished(&first, Duration::from_secs(120));
    assert_eq!(first_done["status"], "succeeded", "{first_done}");
    let second = s.submit(&run(0.1, json!({"job": first})).to_string());
    let from_frame = s.submit(&run(0.1, json!({"job": first, "frame": 1})).to_string());
    for id in [&long, &second, &from_frame] {
        let done = s.wait_finished(id, Duration::from_secs(120));
        assert_eq!(done["status"], "succeeded", "{done}");
    }
    let state = |id: &str| -> Value {
        serde_json::from_slice(&s.artifact(id, "final_state.json")).unwrap()
    };
    let (a, b) = (state(&long), state(&second));
    assert_eq!(a["step"], 100);
    assert_eq!(b["step"], 100);
    for key in ["positions_nm", "velocities_nm_per_ps"] {
        assert!(
            a[key] == b[key],
            "{key} of the chained run differ from the long run's"
        );
    }
    let chained = s.job(&second);
    assert_eq!(chained["summary"]["first_step"], 50, "{chained}");
    assert!(
        chained["summary"]["source"]
            .as_str()
            .unwrap()
            .contains(&first)
    );
    let from_frame = s.job(&from_frame);
    assert_eq!(from_frame["summary"]["first_step"], 0, "{from_frame}");

    for (structure, why) in [
        (
            json!({"job": "00000000-0000-4000-8000-000000000000"}),
            "no job",
        ),
        (json!({"job": first, "preset": "water-box"}), "exactly one"),
        (json!({"frame": 1}), "needs a `job`"),
    ] {
        let r = s.post("/api/jobs", &run(0.1, structure).to_string());
        let p = r.problem(422);
        assert!(p["detail"].as_str().unwrap().contains(why), "{p}");
    }
}

/// The water box at 500 K and 8 fs steps with 8 Å cutoffs (a quick step): it blows up at step
/// 210 (1.68 ps, a water turning too far in one step for SETTLE), a few seconds in, after its
/// first checkpoint; at 4 fs it runs through. Frames every 0.064 ps (8 steps of 8 fs), rows
/// every 0.032 ps.
fn blowing_up_run(time_step_fs: f64) -> Value {
    json!({"kind": "md.run", "structure": {"preset": "water-box"},
           "nonbonded": {"cutoff_angstrom": 8, "switch_angstrom": 7,
                         "pme": {"spacing_angstrom": 2.0, "order": 4}},
           "integrator": {"time_step_fs": time_step_fs, "temperature_k": 500,
                          "short_range_every": 1, "long_range_every": 1, "seed": 5},
           "duration_ps": 1.92, "report_interval_ps": 0.032,
           "trajectory": {"interval_ps": 0.064, "selection": "element O"},
           "checkpoint_interval_s": 1})
}

/// The time of a row of a series (its `time_ps` column).
fn row_time(row: &str) -> f64 {
    row.split(',').next().unwrap().parse().unwrap()
}

/// The times of the rows of a series.
fn series_times(csv: &str) -> Vec<f64> {
    csv.lines().skip(1).map(row_time).collect()
}

/// The rows of a series up to `until_ps`.
fn rows_until(csv: &str, until_ps: f64) -> Vec<&str> {
    csv.lines()
        .skip(1)
        .filter(|&row| row_time(row) <= until_ps + 1e-9)
        .collect()
}

/// Asserts that `times` are 0, `interval`, 2 `interval`, … up to `end`: no gap and no restart.
fn assert_grid(times: &[f64], interval: f64, end: f64, what: &str) {
    let expected = (end / interval).round() as usize + 1;
    assert_eq!(times.len(), expected, "{what}: {times:?}");
    for (k, t) in times.iter().enumerate() {
        assert!(
            (t - k as f64 * interval).abs() < 1e-9,
            "{what}: time {k} is {t}, not {}: {times:?}",
            k as f64 * interval
        );
    }
}

/// A failed run resumed with half its time step continues from its checkpoint at the same
/// simulated time (its steps counted anew, twice as many): its series is the failed run's up
/// to the checkpoint and then goes on without a gap, its trajectory has a frame at every
/// interval (the DCD keeps the header it started with: 8 steps of 8 fs between frames, still
/// 0.064 ps). A resume that also changes the seed and the duration cannot continue: it starts
/// from the beginning and says why.
#[test]
fn md_run_failed_resumes_from_its_checkpoint_with_a_smaller_time_step() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let failing = blowing_up_run(8.0);
    let continued = s.submit(&failing.to_string());
    let restarted = s.submit(&failing.to_string());
    for id in [&continued, &restarted] {
        let job = s.wait_finished(id, Duration::from_secs(120));
        assert_eq!(job["status"], "failed", "{job}");
        assert!(
            job["error"].as_str().unwrap().contains("blow-up at step"),
            "{job}"
        );
        if job["summary"]["stopped"]["resumable_from_checkpoint"] != true {
            println!("the run blew up before its first checkpoint (a fast machine); skipped");
            return;
        }
    }
    let failed_series = String::from_utf8(s.artifact(&continued, "series.csv")).unwrap();

    let half = blowing_up_run(4.0);
    let r = s.post(&format!("/api/jobs/{continued}/resume"), &half.to_string());
    assert_eq!(r.status, 202, "{}", r.text());
    let mut other = half.clone();
    other["integrator"]["seed"] = json!(6);
    other["duration_ps"] = json!(0.384);
    let r = s.post(&format!("/api/jobs/{restarted}/resume"), &other.to_string());
    assert_eq!(r.status, 202, "{}", r.text());

    let done = s.wait_finished(&continued, Duration::from_secs(120));
    assert_eq!(done["status"], "succeeded", "{done}");
    let summary = &done["summary"];
    let from = &summary["continued_from_checkpoint"];
    assert_eq!(
        from["changed"],
        json!(["/integrator/time_step_fs"]),
        "{summary}"
    );
    assert_eq!(from["time_step_fs"], json!([8.0, 4.0]), "{summary}");
    let step = from["step"].as_u64().unwrap();
    // Rebased: twice the checkpoint's 8 fs steps, before the blow-up at 8 fs step 210.
    assert!(
        step > 0 && step.is_multiple_of(2) && step < 420,
        "{summary}"
    );
    assert_eq!(summary["resumed_from_step"], step, "{summary}");
    assert_eq!(summary["steps"], 480, "{summary}");
    assert!(summary.get("restarted").is_none(), "{summary}");
    let checkpoint_ps = step as f64 * 0.004;

    let series = String::from_utf8(s.artifact(&continued, "series.csv")).unwrap();
    assert_grid(&series_times(&series), 0.032, 1.92, "series.csv");
    assert_eq!(
        rows_until(&series, checkpoint_ps),
        rows_until(&failed_series, checkpoint_ps),
        "the series begins with the failed run's rows up to the checkpoint"
    );

    let (_, frames) = traj::read_trajectory(&s.artifact(&continued, "trajectory.mcap")).unwrap();
    let times: Vec<f64> = frames.iter().map(|f| f.time).collect();
    assert_grid(&times, 0.064, 1.92, "trajectory.mcap");
    let dcd = s.artifact(&continued, "trajectory.dcd");
    let int = |offset: usize| i32::from_le_bytes(dcd[offset..offset + 4].try_into().unwrap());
    let delta = f32::from_le_bytes(dcd[44..48].try_into().unwrap());
    assert_eq!(
        (int(8), int(12), int(16)),
        (31, 0, 8),
        "NSET, ISTART, NSAVC"
    );
    let spacing_ps = 8.0 * f64::from(delta) * traj::dcd::PS_PER_AKMA;
    assert!(
        (spacing_ps - 0.064).abs() < 1e-6,
        "DCD frame spacing {spacing_ps} ps"
    );

    let done = s.wait_finished(&restarted, Duration::from_secs(120));
    assert_eq!(done["status"], "succeeded", "{done}");
    let summary = &done["summary"];
    let why = summary["restarted"].as_str().expect("why it restarted");
    assert!(
        why.contains("/duration_ps") && why.contains("/integrator/seed"),
        "{why}"
    );
    assert!(
        summary.get("continued_from_checkpoint").is_none(),
        "{summary}"
    );
    assert!(summary["resumed_from_step"].is_null(), "{summary}");
    let series = String::from_utf8(s.artifact(&restarted, "series.csv")).unwrap();
    assert_grid(
        &series_times(&series),
        0.032,
        0.384,
        "the restarted series.csv",
    );
}

/// The pressure profile of an md.run: every profile's slab mean is the pressure the series
/// reports at that step (every term is in the profile, the mixed-precision pair sum of the run
/// against the profile's f64 being the only difference), and the surface tension is summarised.
#[test]
fn md_run_pressure_profiles_add_up_to_the_series_pressure() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let mut spec = water_run(120.0);
    spec["duration_ps"] = json!(0.1);
    spec["report_interval_ps"] = json!(0.02);
    spec["pressure_profile"] = json!({"interval_ps": 0.02});
    let id = s.submit(&spec.to_string());
    let done = s.wait_finished(&id, Duration::from_secs(300));
    assert_eq!(done["status"], "succeeded", "{done}");
    let profile = &done["summary"]["pressure_profile"];
    assert_eq!(profile["profiles"], 5, "{profile}");
    assert_eq!(profile["slabs"], 16, "{profile}");
    assert!(
        profile["surface_tension_mN_m"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    let table = |name: &str| -> Vec<Vec<f64>> {
        String::from_utf8(s.artifact(&id, name))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
            .collect()
    };
    let series = table("series.csv");
    let profiles = table("pressure_profile.csv");
    assert_eq!(profiles.len(), 5 * 16);
    for slabs in profiles.chunks(16) {
        let t = slabs[0][0];
        let mean: f64 = slabs
            .iter()
            .map(|r| (r[2] + r[3] + r[4]) / 3.0)
            .sum::<f64>()
            / 16.0;
        let row = series
            .iter()
            .find(|r| (r[0] - t).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no series row at {t}"));
        assert!(
            (mean - row[5]).abs() < 0.5,
            "t = {t}: slab mean {mean} bar, series {} bar",
            row[5]
        );
        // The 14 terms' P_∥ − P_⊥ add up to the total in every slab.
        for r in slabs {
            let terms: f64 = r[6..].iter().sum();
            assert_eq!(r.len(), 20);
            assert!((terms - r[5]).abs() <= 1e-9 * (1.0 + r[5].abs()), "{r:?}");
        }
    }
    let by_term: f64 = profile["surface_tension_by_term_mN_m"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_f64().unwrap())
        .sum();
    let total = profile["surface_tension_mN_m"].as_f64().unwrap();
    assert!(
        (by_term - total).abs() <= 1e-9 * (1.0 + total.abs()),
        "{profile}"
    );
    s.assert_declared_artifacts(&id);
    let r = s.post("/api/jobs", &{
        let mut bad = water_run(120.0);
        bad["integrator"]["long_range_every"] = json!(2);
        bad["pressure_profile"] = json!({"interval_ps": 0.002});
        bad.to_string()
    });
    assert_eq!(r.problem(422)["field"], "pressure_profile.interval_ps");
}

/// `gmx` (or the binary CPDMD_GMX names, which must then work); `None` with a printed reason
/// when GROMACS is absent.
fn gromacs() -> Option<String> {
    let named = std::env::var("CPDMD_GMX").ok();
    let candidate = named.clone().unwrap_or_else(|| "gmx".into());
    let works = std::process::Command::new(&candidate)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    match (works, named) {
        (true, _) => Some(candidate),
        (false, Some(_)) => panic!("CPDMD_GMX={candidate} does not run"),
        (false, None) => {
            println!("skipped the GROMACS run: gmx not found (install Debian's gromacs)");
            None
        }
    }
}

#[test]
fn md_export_hands_a_continued_run_with_restraints_and_forces_to_gromacs() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let mut first = water_run(120.0);
    first["duration_ps"] = json!(0.02);
    let first = s.submit(&first.to_string());
    let done = s.wait_finished(&first, Duration::from_secs(120));
    assert_eq!(done["status"], "succeeded", "{done}");
    let mut spec = water_run(120.0);
    spec["kind"] = json!("md.export");
    spec["structure"] = json!({"job": first});
    spec["duration_ps"] = json!(0.04);
    spec["restraints"] = json!([{"selection": "resid 1 to 3", "axes": "z"}]);
    spec["forces"] =
        json!([{"selection": "resid 10 to 20", "force_kcal_mol_angstrom": [0, 0, -0.5]}]);
    let id = s.submit(&spec.to_string());
    let job = s.wait_finished(&id, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    s.assert_declared_artifacts(&id);
    // The continued run's velocities travel in conf.gro: 9 columns after the names.
    let gro = String::from_utf8(s.artifact(&id, "conf.gro")).unwrap();
    let atom_line = gro.lines().nth(2).unwrap();
    assert_eq!(atom_line.len(), 20 + 6 * 14, "{atom_line:?}");
    let mdp = String::from_utf8(s.artifact(&id, "grompp.mdp")).unwrap();
    for line in [
        "continuation             = yes",
        "pull                     = yes",
    ] {
        assert!(mdp.contains(line), "{line} not in\n{mdp}");
    }
    // The archive holds every file under md_export/.
    let archive = s.artifact(&id, "md_export.tar.gz");
    let mut tar = tar::Archive::new(flate2::read::GzDecoder::new(&archive[..]));
    let names: Vec<String> = tar
        .entries()
        .unwrap()
        .map(|e| e.unwrap().path().unwrap().display().to_string())
        .collect();
    for file in job["summary"]["files"].as_array().unwrap() {
        let want = format!("md_export/{}", file.as_str().unwrap());
        assert!(names.contains(&want), "{want} not in {names:?}");
    }
    let bad = s.post(
        "/api/jobs",
        &json!({"kind": "md.export", "structure": {"preset": "water-box"}, "duration_ps": 0.0})
            .to_string(),
    );
    assert_eq!(bad.problem(422)["field"], "duration_ps");

    let Some(gmx) = gromacs() else { return };
    let deck = dir.path().join("deck");
    std::fs::create_dir_all(&deck).unwrap();
    for name in [
        "topol.top",
        "conf.gro",
        "posre.gro",
        "grompp.mdp",
        "index.ndx",
    ] {
        std::fs::write(deck.join(name), s.artifact(&id, name)).unwrap();
    }
    let commands = job["summary"]["gromacs_commands"].as_array().unwrap();
    for command in commands {
        let mut words = command.as_str().unwrap().split_whitespace().skip(1);
        let mut args: Vec<&str> = words.by_ref().collect();
        if args[0] == "mdrun" {
            args.extend(["-nt", "2"]);
        }
        let out = std::process::Command::new(&gmx)
            .args(&args)
            .current_dir(&deck)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "gmx {args:?}:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(deck.join("run.xtc").exists() && deck.join("run.gro").exists());
}

/// Python with OpenMM: CPDMD_PYTHON (which must then work), else `python3` if it imports
/// openmm; `None` with a printed reason otherwise.
fn openmm_python() -> Option<String> {
    let named = std::env::var("CPDMD_PYTHON").ok();
    let candidate = named.clone().unwrap_or_else(|| "python3".into());
    let works = std::process::Command::new(&candidate)
        .args(["-c", "import openmm"])
        .output()
        .is_ok_and(|o| o.status.success());
    match (works, named) {
        (true, _) => Some(candidate),
        (false, Some(_)) => panic!("CPDMD_PYTHON={candidate} cannot import openmm"),
        (false, None) => {
            println!("skipped the OpenMM run: python3 cannot import openmm");
            None
        }
    }
}

fn progress(job: &Value) -> f64 {
    job["progress"].as_f64().unwrap_or(0.0)
}

fn finished(job: &Value) -> bool {
    !matches!(job["status"].as_str(), Some("queued" | "running"))
}

/// An md.run on GROMACS through the REST API: refused where the operator configured none; run,
/// followed, cancelled and continued from GROMACS's checkpoint; the server killed with -9
/// mid-run and the job re-attached to the mdrun that kept running; its outputs as md.run's.
#[test]
fn md_run_on_gromacs_cancels_resumes_and_survives_a_killed_server() {
    let Some(gmx) = gromacs() else { return };
    let dir = temp_dir();
    let spec = json!({"kind": "md.run", "engine": "gromacs", "structure": {"preset": "water-box"},
                      "duration_ps": 2.0, "report_interval_ps": 0.05,
                      "trajectory": {"interval_ps": 0.1}});
    let plain = Server::start(&dir.path().join("plain"));
    let refused = plain.post("/api/jobs", &spec.to_string()).problem(422);
    assert_eq!(refused["field"], "engine", "{refused}");
    plain.kill();

    let extra = ["--gromacs", gmx.as_str()];
    let opts = Options {
        workers: 1,
        extra: &extra,
        ..Options::default()
    };
    let s = Server::start_with(&dir.path().join("server"), &opts);
    let id = s.submit(&spec.to_string());
    let job = s.wait_job(&id, Duration::from_secs(120), |j| {
        progress(j) > 0.1 || finished(j)
    });
    assert_eq!(job["status"], "running", "{job}");
    assert_eq!(job["rate"]["unit"], "ns/day", "{job}");
    s.post(&format!("/api/jobs/{id}/cancel"), "");
    let cancelled = s.wait_finished(&id, Duration::from_secs(120));
    assert_eq!(cancelled["status"], "cancelled", "{cancelled}");
    let engine_dir = s.data.join("jobs").join(&id).join("engine");
    assert!(
        engine_dir.join("run.cpt").exists(),
        "mdrun left no checkpoint"
    );
    let r = s.post(&format!("/api/jobs/{id}/resume"), "");
    assert_eq!(r.status, 202, "{}", r.text());
    let at = progress(&cancelled);
    s.wait_job(&id, Duration::from_secs(120), |j| {
        (j["status"] == "running" && progress(j) > at + 0.05) || finished(j)
    });
    let pid: i32 = std::fs::read_to_string(engine_dir.join("engine.pid"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let data = s.data.clone();
    s.kill();
    // SAFETY: signal 0 only tests that the process exists.
    assert_eq!(
        unsafe { libc::kill(pid, 0) },
        0,
        "mdrun died with the server"
    );
    let s = Server::start_with(&data, &opts);
    let done = s.wait_finished(&id, Duration::from_secs(300));
    assert_eq!(done["status"], "succeeded", "{done}\n{}", s.log());
    s.assert_declared_artifacts(&id);
    assert_eq!(done["summary"]["engine"], "gromacs");
    assert_eq!(done["summary"]["frames"], 21, "{done}");
    let series = String::from_utf8(s.artifact(&id, "series.csv")).unwrap();
    let times = series_times(&series);
    assert_eq!(times.len(), 41, "{series}");
    assert!((times[40] - 2.0).abs() < 1e-9);
    let (_, frames) = traj::read_trajectory(&s.artifact(&id, "trajectory.mcap")).unwrap();
    assert_eq!(frames.len(), 21);
    assert_eq!(frames[0].positions.len(), 3 * 3471);
    // GROMACS's final configuration is a final state this engine continues from.
    let state: Value = serde_json::from_slice(&s.artifact(&id, "final_state.json")).unwrap();
    assert_eq!(state["step"], 2000, "{}", state["time_ps"]);
    assert_eq!(
        state["velocities_nm_per_ps"].as_array().unwrap().len(),
        3471
    );
    let mut next = water_run(120.0);
    next["duration_ps"] = json!(0.02);
    next["structure"] = json!({"job": id});
    let next = s.submit(&next.to_string());
    let chained = s.wait_finished(&next, Duration::from_secs(120));
    assert_eq!(chained["status"], "succeeded", "{chained}");
    assert_eq!(chained["summary"]["first_step"], 2000, "{chained}");
}

/// The same through OpenMM's script: a short run whose outputs are md.run's.
#[test]
fn md_run_on_openmm_gives_the_series_and_trajectory() {
    let Some(python) = openmm_python() else {
        return;
    };
    let dir = temp_dir();
    let extra = ["--openmm-python", python.as_str()];
    let opts = Options {
        workers: 1,
        extra: &extra,
        ..Options::default()
    };
    let s = Server::start_with(dir.path(), &opts);
    let spec = json!({"kind": "md.run", "engine": "openmm", "structure": {"preset": "water-box"},
                      "duration_ps": 0.2, "report_interval_ps": 0.02,
                      "trajectory": {"interval_ps": 0.04, "selection": "name O"}});
    let id = s.submit(&spec.to_string());
    let done = s.wait_finished(&id, Duration::from_secs(300));
    assert_eq!(done["status"], "succeeded", "{done}\n{}", s.log());
    s.assert_declared_artifacts(&id);
    let series = String::from_utf8(s.artifact(&id, "series.csv")).unwrap();
    let times = series_times(&series);
    assert_eq!(times.len(), 10, "{series}");
    let (_, frames) = traj::read_trajectory(&s.artifact(&id, "trajectory.mcap")).unwrap();
    assert_eq!(frames.len(), 5);
    assert_eq!(frames[0].positions.len(), 3 * 1157);
    let state: Value = serde_json::from_slice(&s.artifact(&id, "final_state.json")).unwrap();
    assert_eq!(state["step"], 200);
    assert_eq!(state["positions_nm"].as_array().unwrap().len(), 3471);
}
