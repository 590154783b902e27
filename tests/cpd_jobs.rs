//! End-to-end CPD jobs through the real server: a small aggregate equilibrates, a small fusion
//! pair gives its frames and plots, a small tube wall (in single precision) its profile and
//! snapshots; cpd.export writes a fusion scene's LAMMPS deck; a fusion job killed mid-run
//! resumes to the same bits, from a cached aggregate; a running job cancels; a bad CPD spec is a
//! 422 naming the field.

mod common;

use std::time::{Duration, Instant};

use common::*;

const AGGREGATE: &str = r#"{"kind": "cpd.aggregate", "cells": 30, "seed": 3, "equilibration_time": 0.5, "record_interval": 0.25}"#;
const FUSION: &str = r#"{"kind": "cpd.fusion", "geometry": "spheres", "cells": [12, 10], "seed": 2, "equilibration_time": 0.2, "time": 1.0, "frame_interval": 0.25}"#;

#[test]
fn aggregate_and_fusion_jobs_write_their_artifacts() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let aggregate = s.submit(AGGREGATE);
    let fusion = s.submit(FUSION);
    let job = s.wait_finished(&aggregate, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    let radius = job["summary"]["radius"].as_f64().unwrap();
    assert!(radius > 1.5 && radius < 6.0, "{job}");
    assert_eq!(job["summary"]["particles"], 300);
    let svg = s.get(&format!("/api/jobs/{aggregate}/artifacts/snapshot.svg"));
    assert_eq!(svg.status, 200);
    assert!(svg.text().starts_with("<svg"));

    let job = s.wait_finished(&fusion, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["summary"]["frames"], 5, "{job}");
    s.assert_artifacts(
        &fusion,
        &[
            "results.json",
            "frames.csv",
            "fusion.svg",
            "radius.svg",
            "volume.svg",
            "snapshot_start.svg",
            "snapshot_end.svg",
        ],
    );
}

const EXPORT: &str = r#"{"kind": "cpd.export", "geometry": "spheres", "cells": [12, 10], "seed": 2, "equilibration_time": 0.2, "time": 1.0, "frame_interval": 0.25}"#;

/// cpd.export writes the LAMMPS deck of the scene its cpd.fusion spec names (220 particles,
/// 45 bonds per cell, the fusion seed 2 + 2 for fix brownian, a dump every frame); the same
/// spec again takes both aggregates from the cache and gives the same bytes; a seed LAMMPS
/// cannot take is a 422 naming it.
#[test]
fn export_writes_the_lammps_deck_of_a_fusion_scene() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let first = s.submit(EXPORT);
    let job = s.wait_finished(&first, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["summary"]["particles"], 220, "{job}");
    assert_eq!(job["summary"]["lammps_seed"], 4, "{job}");
    s.assert_artifacts(
        &first,
        &[
            "results.json",
            "README.md",
            "lammps_data.cpd",
            "lammps_bond_table.txt",
            "lammps_in.cpd",
        ],
    );
    let data = String::from_utf8(s.artifact(&first, "lammps_data.cpd")).unwrap();
    assert!(
        data.contains("\n220 atoms\n2 atom types\n990 bonds\n"),
        "{data}"
    );
    let atoms = data
        .split("Atoms # bond\n\n")
        .nth(1)
        .and_then(|rest| rest.split("\n\nBonds").next())
        .unwrap();
    assert_eq!(atoms.lines().count(), 220);
    let input = String::from_utf8(s.artifact(&first, "lammps_in.cpd")).unwrap();
    for line in [
        "read_data lammps_data.cpd",
        "bond_coeff 1 lammps_bond_table.txt CPD_INTRA",
        "fix cpd all brownian 1 4 gamma_t 1 rng gaussian",
        "dump trajectory all custom 2500 lammps_trajectory.dump id mol x y z",
        "run 10000",
    ] {
        assert!(input.contains(line), "{line:?} missing:\n{input}");
    }
    let readme = String::from_utf8(s.artifact(&first, "README.md")).unwrap();
    assert!(
        readme.contains("## Differs") && readme.contains("streams"),
        "{readme}"
    );

    let again = s.submit(EXPORT);
    let job = s.wait_finished(&again, Duration::from_secs(120));
    assert_eq!(job["summary"]["aggregates_from_cache"], 2, "{job}");
    assert_eq!(s.artifact(&again, "lammps_data.cpd"), data.as_bytes());

    let r = s.post(
        "/api/jobs",
        &EXPORT.replace(r#""seed": 2"#, r#""seed": 899999999"#),
    );
    assert_eq!(r.problem(422)["field"], "seed");
}

const TUBE: &str = r#"{"kind": "cpd.tube", "geometry": "spheres", "cells": 10, "ring": 5, "layers": 2, "seed": 4, "equilibration_time": 0.2, "time": 1.0, "frame_interval": 0.25, "parameters": {"precision": "single"}}"#;

const CYLINDER: &str = r#"{"kind": "cpd.aggregate", "geometry": "cylinders", "cells": 80, "length": 8.0, "seed": 3, "equilibration_time": 0.5, "record_interval": 0.25}"#;
const CYLINDER_PAIR: &str = r#"{"kind": "cpd.fusion", "geometry": "cylinders", "cells": [40, 40], "length": 8.0, "seed": 2, "equilibration_time": 0.2, "time": 0.5, "frame_interval": 0.25}"#;

/// A cylinder given by its cells reports the radius of its cross section, close to the uniform
/// disc of the same Rg⊥; a cylinder pair given by cells fuses.
#[test]
fn cylinders_by_cell_count() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let single = s.submit(CYLINDER);
    let pair = s.submit(CYLINDER_PAIR);
    let job = s.wait_finished(&single, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    let summary = &job["summary"];
    assert_eq!(summary["geometry"], "cylinders");
    assert_eq!(summary["particles"], 800);
    let (fit, disc) = (
        summary["radius"].as_f64().unwrap(),
        summary["uniform_solid_radius"].as_f64().unwrap(),
    );
    assert!((fit / disc - 1.0).abs() < 0.2, "{summary}");
    let job = s.wait_finished(&pair, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["summary"]["particles"], 800, "{job}");
}

#[test]
fn tube_job_writes_profile_and_snapshots() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let tube = s.submit(TUBE);
    // Progress counts the whole run: it never falls back between the frame blocks.
    let mut seen: Vec<f64> = Vec::new();
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while std::time::Instant::now() < deadline {
        let job = s.job(&tube);
        if let Some(p) = job["progress"].as_f64() {
            seen.push(p);
        }
        if job["status"] != "queued" && job["status"] != "running" {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        seen.windows(2).all(|w| w[1] >= w[0]),
        "progress fell back: {seen:?}"
    );
    let job = s.wait_finished(&tube, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    let summary = &job["summary"];
    assert_eq!(summary["aggregates"], 10, "{job}");
    assert_eq!(summary["particles"], 1000, "{job}");
    assert_eq!(summary["frames"], 5, "{job}");
    let (inner, outer) = (
        summary["inner_radius_start"].as_f64().unwrap(),
        summary["outer_radius_start"].as_f64().unwrap(),
    );
    assert!(0.0 < inner && inner < outer, "{job}");
    s.assert_artifacts(
        &tube,
        &[
            "results.json",
            "frames.csv",
            "radii.svg",
            "fusion.svg",
            "cross_section_start.svg",
            "cross_section_end.svg",
            "side_start.svg",
            "side_end.svg",
            "trajectory.mcap",
        ],
    );
}

#[test]
fn bad_cpd_specs_name_the_field() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let r = s.post("/api/jobs", r#"{"kind": "cpd.aggregate", "cells": 5}"#);
    assert_eq!(r.problem(422)["field"], "cells");
    let r = s.post(
        "/api/jobs",
        r#"{"kind": "cpd.aggregate", "cells": 50, "parameters": {"time_step": 1.0}}"#,
    );
    assert_eq!(r.problem(422)["field"], "parameters.time_step");
    let r = s.post("/api/jobs", r#"{"kind": "cpd.fusion", "geometry": "spheres", "cells": [10, 40], "equilibration_time": 1.0, "time": 1.0, "frame_interval": 0.5}"#);
    assert_eq!(r.problem(422)["field"], "cells[1]");
    let r = s.post("/api/jobs", r#"{"kind": "cpd.tube", "geometry": "cylinders", "radius": 3.0, "length": 8.0, "ring": 5, "layers": 2, "equilibration_time": 1.0, "time": 1.0, "frame_interval": 0.5}"#);
    assert_eq!(r.problem(422)["field"], "layers");
    let r = s.post("/api/jobs", r#"{"kind": "cpd.tube", "geometry": "spheres", "cells": 20, "ring": 2, "equilibration_time": 1.0, "time": 1.0, "frame_interval": 0.5}"#);
    assert_eq!(r.problem(422)["field"], "ring");
    let r = s.post(
        "/api/jobs",
        r#"{"kind": "cpd.aggregate", "cells": 50, "parameters": {"precision": "half"}}"#,
    );
    assert_eq!(r.problem(422)["field"], "parameters.precision");
    let r = s.post(
        "/api/jobs",
        r#"{"kind": "cpd.aggregate", "cells": 50, "checkpoint_interval_s": 0.1}"#,
    );
    assert_eq!(r.problem(422)["field"], "checkpoint_interval_s");
}

/// The kill-and-resume pair: 60 + 40 cells for 3 T (about 5 s of fusion on 2 cores), a checkpoint
/// every second.
const RESUMED_FUSION: &str = r#"{"kind": "cpd.fusion", "geometry": "spheres", "cells": [60, 40], "seed": 5, "equilibration_time": 0.3, "time": 3.0, "frame_interval": 0.25, "trajectory_every": 2, "checkpoint_interval_s": 1.0}"#;
/// The same first aggregate alone: its job fills the aggregate cache.
const FIRST_AGGREGATE: &str = r#"{"kind": "cpd.aggregate", "cells": 60, "seed": 5, "equilibration_time": 0.3, "record_interval": 0.1}"#;

/// `cpdmd run` (no cache) against a server job whose first aggregate comes from a
/// `cpd.aggregate` job's cache and which is killed (SIGKILL) after a checkpoint: the resumed run
/// gives the same frames, fit and trajectory, bit for bit, with no frame twice.
#[test]
fn fusion_resumes_after_kill_to_the_same_bits_from_a_cached_aggregate() {
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, RESUMED_FUSION).unwrap();
    let out_dir = dir.path().join("out");
    let (straight, _) = run_cli(&spec_path, &out_dir, &dir.path().join("var"));
    assert_eq!(straight["aggregates_from_cache"], 0, "{straight}");

    let data = dir.path().join("server");
    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(&data, &opts);
    let aggregate = s.submit(FIRST_AGGREGATE);
    let job = s.wait_finished(&aggregate, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    let id = s.submit(RESUMED_FUSION);
    s.wait_checkpoint(&id);
    let (s, summary) = s.kill_and_resume(&id, &opts);
    assert_eq!(summary["aggregates_from_cache"], 1, "{summary}");
    for field in [
        "frames",
        "final_theta1_deg",
        "final_theta2_deg",
        "r10",
        "r20",
        "tau",
        "t0",
    ] {
        assert_eq!(
            summary[field], straight[field],
            "{field} differs after the resume"
        );
    }
    let frames = std::fs::read(out_dir.join("frames.csv")).unwrap();
    assert_eq!(s.artifact(&id, "frames.csv"), frames, "frames.csv differs");

    // The trajectory: every second analysed frame (0, 0.5, ..., 3 T), each once, with the cell
    // and aggregate of every particle.
    let (topology, resumed) = traj::read_trajectory(&s.artifact(&id, "trajectory.mcap")).unwrap();
    let (_, uninterrupted) =
        traj::read_trajectory(&std::fs::read(out_dir.join("trajectory.mcap")).unwrap()).unwrap();
    let times: Vec<f64> = resumed.iter().map(|f| f.time).collect();
    assert_eq!(times.len(), 7, "{times:?}");
    assert!(times.windows(2).all(|w| w[1] > w[0]), "{times:?}");
    assert_eq!(resumed.len(), uninterrupted.len());
    for (a, b) in resumed.iter().zip(&uninterrupted) {
        assert_eq!(a.step, b.step);
        assert_eq!(a.positions, b.positions, "positions at step {}", a.step);
    }
    assert_eq!(topology.particle.len(), 1000);
    let cells = &topology.labels["cell"];
    let aggregates = &topology.labels["aggregate"];
    assert_eq!((cells[0], cells[9], cells[10], cells[999]), (0, 0, 1, 99));
    assert_eq!(aggregates.iter().filter(|&&a| a == 0).count(), 600);
    assert_eq!(aggregates.iter().filter(|&&a| a == 1).count(), 400);
}

/// A fusion job cancelled after a checkpoint keeps what it computed (frames, plots, the
/// trajectory so far and a summary saying where it stopped) and its checkpoint; `POST
/// /api/jobs/{id}/resume` continues it, and it ends with the same frames and trajectory, bit for
/// bit, as an uninterrupted run.
#[test]
fn a_cancelled_fusion_keeps_its_results_and_resumes_to_the_same_bits() {
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, RESUMED_FUSION).unwrap();
    let out_dir = dir.path().join("out");
    let (straight, _) = run_cli(&spec_path, &out_dir, &dir.path().join("var"));

    let s = Server::start_with(
        &dir.path().join("server"),
        &Options {
            workers: 1,
            ..Options::default()
        },
    );
    let id = s.submit(RESUMED_FUSION);
    s.wait_checkpoint(&id);
    let r = s.post(&format!("/api/jobs/{id}/cancel"), "");
    assert!(r.status < 300, "{}", r.text());
    let job = s.wait_finished(&id, Duration::from_secs(30));
    if job["status"] == "succeeded" {
        println!("the job finished before its cancel; nothing to resume");
        return;
    }
    assert_eq!(job["status"], "cancelled", "{job}");
    let summary = &job["summary"];
    assert_eq!(summary["stopped"]["reason"], "cancelled", "{summary}");
    assert_eq!(
        summary["stopped"]["resumable_from_checkpoint"], true,
        "{summary}"
    );
    assert!(summary["frames"].as_u64().unwrap() >= 1, "{summary}");
    assert!(
        summary["stopped_at_step"].as_u64().unwrap() > 0,
        "{summary}"
    );
    s.assert_artifacts(
        &id,
        &[
            "results.json",
            "frames.csv",
            "fusion.svg",
            "trajectory.mcap",
        ],
    );
    let partial = String::from_utf8(s.artifact(&id, "frames.csv")).unwrap();
    let all = std::fs::read_to_string(out_dir.join("frames.csv")).unwrap();
    assert!(
        all.starts_with(&partial),
        "the partial frames are the run's first frames"
    );

    // Only a cancelled or failed job resumes; a failed one only with a changed spec.
    let r = s.post(&format!("/api/jobs/{id}/resume"), "");
    assert_eq!(r.status, 202, "{}", r.text());
    let done = s.wait_finished(&id, Duration::from_secs(120));
    assert_eq!(done["status"], "succeeded", "{done}");
    assert!(
        done["summary"]["resumed_from_step"].as_u64().unwrap() > 0,
        "{done}"
    );
    assert!(done["summary"].get("stopped").is_none(), "{done}");
    for field in ["frames", "final_theta1_deg", "tau", "t0"] {
        assert_eq!(done["summary"][field], straight[field], "{field}");
    }
    assert_eq!(
        s.artifact(&id, "frames.csv"),
        all.as_bytes(),
        "frames.csv differs"
    );
    let (_, resumed) = traj::read_trajectory(&s.artifact(&id, "trajectory.mcap")).unwrap();
    let (_, uninterrupted) =
        traj::read_trajectory(&std::fs::read(out_dir.join("trajectory.mcap")).unwrap()).unwrap();
    assert_eq!(resumed.len(), uninterrupted.len());
    for (a, b) in resumed.iter().zip(&uninterrupted) {
        assert_eq!((a.step, &a.positions), (b.step, &b.positions));
    }
    let r = s.post(&format!("/api/jobs/{id}/resume"), "");
    assert_eq!(r.problem(409)["status"], 409);
}

/// A running fusion job stops within a second of its cancel; its summary says where.
#[test]
fn a_running_fusion_job_cancels() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let long = RESUMED_FUSION.replace(r#""time": 3.0"#, r#""time": 200.0"#);
    let id = s.submit(&long);
    s.wait_job(&id, Duration::from_secs(60), |j| {
        j["progress"].as_f64().unwrap_or(0.0) > 0.1
    });
    let asked = Instant::now();
    let r = s.post(&format!("/api/jobs/{id}/cancel"), "");
    assert!(r.status < 300, "{}", r.text());
    let job = s.wait_job(&id, Duration::from_secs(10), |j| j["status"] == "cancelled");
    assert!(
        asked.elapsed() < Duration::from_secs(2),
        "cancel took {:?}",
        asked.elapsed()
    );
    assert_eq!(job["summary"]["stopped"]["reason"], "cancelled", "{job}");
}

/// CPD runs start from a cpd.aggregate's final state: an aggregate relaxed further continues its
/// dynamics (steps counted on, bit for bit the run of the summed time), a fusion and a tube take
/// their aggregates from it; references to other kinds and fields that conflict with a job's
/// aggregate are refused at submit, naming the field.
#[test]
fn cpd_runs_start_from_an_aggregate_job() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let aggregate = s.submit(AGGREGATE);
    let job = s.wait_finished(&aggregate, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    let steps = job["summary"]["steps"].as_u64().unwrap();

    let more = s.submit(&format!(
        r#"{{"kind": "cpd.aggregate", "cells": 30, "seed": 3, "equilibration_time": 0.5, "record_interval": 0.25, "start": {{"job": "{aggregate}"}}}}"#
    ));
    let longer = s.submit(&AGGREGATE.replace(
        r#""equilibration_time": 0.5"#,
        r#""equilibration_time": 1.0"#,
    ));
    let fusion = s.submit(&format!(
        r#"{{"kind": "cpd.fusion", "geometry": "spheres", "aggregates": [{{"job": "{aggregate}"}}], "seed": 2, "time": 0.5, "frame_interval": 0.25}}"#
    ));
    let tube = s.submit(&format!(
        r#"{{"kind": "cpd.tube", "geometry": "spheres", "aggregate": {{"job": "{aggregate}"}}, "ring": 4, "seed": 4, "time": 0.25, "frame_interval": 0.25}}"#
    ));
    let job = s.wait_finished(&more, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["summary"]["first_step"], steps, "{job}");
    assert_eq!(job["summary"]["steps"], 2 * steps, "{job}");
    let job = s.wait_finished(&longer, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(
        s.artifact(&more, "positions.csv"),
        s.artifact(&longer, "positions.csv"),
        "two chained runs are not the one longer run"
    );
    let job = s.wait_finished(&fusion, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["summary"]["particles"], 600, "{job}");
    assert_eq!(job["summary"]["aggregates_from_jobs"][0], aggregate);
    let job = s.wait_finished(&tube, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");

    let r = s.post("/api/jobs", &format!(
        r#"{{"kind": "cpd.fusion", "geometry": "spheres", "cells": [30, 30], "aggregates": [{{"job": "{aggregate}"}}], "time": 0.5, "frame_interval": 0.25}}"#
    ));
    assert_eq!(r.problem(422)["field"], "cells");
    let r = s.post("/api/jobs", &format!(
        r#"{{"kind": "cpd.fusion", "geometry": "spheres", "aggregates": [{{"job": "{fusion}"}}], "time": 0.5, "frame_interval": 0.25}}"#
    ));
    assert_eq!(r.problem(422)["field"], "aggregates[0].job");
    let r = s.post(
        "/api/jobs",
        r#"{"kind": "cpd.tube", "geometry": "spheres", "cells": 10, "ring": 4, "time": 0.5, "frame_interval": 0.25}"#,
    );
    assert_eq!(r.problem(422)["field"], "equilibration_time");
}

/// A cancelled aggregate keeps its radius series so far and its summary says where it stopped.
#[test]
fn a_cancelled_aggregate_keeps_its_radius_series() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let id = s.submit(
        r#"{"kind": "cpd.aggregate", "cells": 200, "seed": 3, "equilibration_time": 400.0, "record_interval": 0.05}"#,
    );
    // 0.2 % of the run is 0.8 time units, 16 radius rows; a loaded CI machine (the tests run
    // two at a time) reaches it within seconds where 1 % took over a minute.
    s.wait_job(&id, Duration::from_secs(180), |j| {
        j["progress"].as_f64().unwrap_or(0.0) > 0.002
    });
    let r = s.post(&format!("/api/jobs/{id}/cancel"), "");
    assert!(r.status < 300, "{}", r.text());
    let job = s.wait_job(&id, Duration::from_secs(30), |j| j["status"] == "cancelled");
    assert_eq!(job["summary"]["stopped"]["reason"], "cancelled", "{job}");
    let csv = String::from_utf8(s.artifact(&id, "radius.csv")).unwrap();
    assert!(csv.lines().count() > 2, "{csv}");
    s.assert_declared_artifacts(&id);
}

/// A stopped aggregate resumed with a halved time step continues from its checkpoint at the same
/// simulated time (its steps rebased, the radius series going on without a restart); resumed
/// with another seed it starts again from the beginning and says why.
#[test]
fn a_resumed_aggregate_continues_across_a_smaller_time_step() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let spec = r#"{"kind": "cpd.aggregate", "cells": 200, "seed": 3, "equilibration_time": 1.0, "record_interval": 0.05, "checkpoint_interval_s": 1.0}"#;
    let stop_after_a_checkpoint = |id: &str| {
        s.wait_checkpoint(id);
        let r = s.post(&format!("/api/jobs/{id}/cancel"), "");
        assert!(r.status < 300, "{}", r.text());
        s.wait_job(id, Duration::from_secs(30), |j| j["status"] != "running")
    };
    let id = s.submit(spec);
    let stopped = stop_after_a_checkpoint(&id);
    if stopped["status"] != "cancelled" {
        eprintln!("skipped: the run ended before its cancel ({stopped})");
        return;
    }
    let finer = spec.replace(
        r#""checkpoint_interval_s": 1.0}"#,
        r#""checkpoint_interval_s": 1.0, "parameters": {"time_step": 5e-5}}"#,
    );
    let r = s.post(&format!("/api/jobs/{id}/resume"), &finer);
    assert_eq!(r.status, 202, "{}", r.text());
    let job = s.wait_finished(&id, Duration::from_secs(180));
    assert_eq!(job["status"], "succeeded", "{job}");
    let summary = &job["summary"];
    assert_eq!(
        summary["continued_from_checkpoint"]["time_step"],
        serde_json::json!([1e-4, 5e-5]),
        "{summary}"
    );
    assert_eq!(summary["steps"], 20_000, "{summary}");
    let csv = String::from_utf8(s.artifact(&id, "radius.csv")).unwrap();
    let times: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(times.len(), 20, "{csv}");
    for (k, t) in times.iter().enumerate() {
        assert!((t - 0.05 * (k + 1) as f64).abs() < 1e-9, "row {k}: {t}");
    }

    let other = s.submit(spec);
    let stopped = stop_after_a_checkpoint(&other);
    if stopped["status"] == "cancelled" {
        let reseeded = spec.replace(r#""seed": 3"#, r#""seed": 4"#);
        let r = s.post(&format!("/api/jobs/{other}/resume"), &reseeded);
        assert_eq!(r.status, 202, "{}", r.text());
        let job = s.wait_finished(&other, Duration::from_secs(180));
        assert_eq!(job["status"], "succeeded", "{job}");
        let why = job["summary"]["restarted"].as_str().unwrap_or_default();
        assert!(why.contains("/seed"), "{job}");
    }
}
