//! End-to-end CPD jobs through the real server: a small aggregate equilibrates, a small fusion
//! pair gives its frames and plots, a small tube wall (in single precision) its profile and
//! snapshots; cpd.export writes a fusion scene's LAMMPS deck; a fusion job killed mid-run
//! resumes to the same bits, from a cached aggregate, and so does one of inertial Langevin
//! dynamics; aggregates and tubes run those dynamics too; a running job cancels; a bad CPD spec
//! is a 422 naming the field.

mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::json;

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
        "dump trajectory all custom 2500 lammps_trajectory.dump id mol type x y z",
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
    let r = s.post("/api/jobs", r#"{"kind": "cpd.fusion", "geometry": "spheres", "cells": [40, 10], "equilibration_time": 1.0, "time": 1.0, "frame_interval": 0.5, "snapshot_times": [0.5, 2.0]}"#);
    assert_eq!(r.problem(422)["field"], "snapshot_times[1]");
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
    // Inertial dynamics: an unknown equation of motion, a mass or damping time that is not
    // positive or is given for overdamped motion, a damping time below the step, kT of 0.
    for (parameters, field) in [
        (r#"{"dynamics": "verlet"}"#, "parameters.dynamics"),
        (r#"{"dynamics": "langevin", "mass": 0}"#, "parameters.mass"),
        (r#"{"dynamics": "langevin", "mass": -1}"#, "parameters.mass"),
        (
            r#"{"dynamics": "langevin", "damping_time": 0}"#,
            "parameters.damping_time",
        ),
        (
            r#"{"dynamics": "langevin", "damping_time": 1e-5}"#,
            "parameters.damping_time",
        ),
        (r#"{"mass": 1}"#, "parameters.mass"),
        (r#"{"damping_time": 1}"#, "parameters.damping_time"),
        (
            r#"{"dynamics": "langevin", "mass": 1e-5}"#,
            "parameters.time_step",
        ),
        (r#"{"kt": 0}"#, "parameters.kt"),
    ] {
        for kind in [
            r#""kind": "cpd.aggregate", "cells": 50"#,
            r#""kind": "cpd.fusion", "geometry": "spheres", "cells": [20, 20], "equilibration_time": 1.0, "time": 1.0, "frame_interval": 0.5"#,
            r#""kind": "cpd.tube", "geometry": "spheres", "cells": 20, "ring": 3, "equilibration_time": 1.0, "time": 1.0, "frame_interval": 0.5"#,
            r#""kind": "cpd.export", "geometry": "spheres", "cells": [20, 20], "equilibration_time": 1.0, "time": 1.0, "frame_interval": 0.5"#,
        ] {
            let spec = format!(r#"{{{kind}, "parameters": {parameters}}}"#);
            let problem = s.post("/api/jobs", &spec).problem(422);
            assert_eq!(problem["field"], field, "{spec}: {problem}");
        }
    }
}

/// RESUMED_FUSION with inertial Langevin dynamics (m = 1, τ_d = 1), aggregates included.
const RESUMED_LANGEVIN_FUSION: &str = r#"{"kind": "cpd.fusion", "geometry": "spheres", "cells": [60, 40], "seed": 5, "equilibration_time": 0.3, "time": 3.0, "frame_interval": 0.25, "trajectory_every": 2, "checkpoint_interval_s": 1.0, "parameters": {"dynamics": "langevin", "mass": 1.0, "damping_time": 1.0}}"#;

/// An inertial fusion killed (SIGKILL) after a checkpoint and resumed gives the frames, fit and
/// trajectory of `cpdmd run`, bit for bit: the velocities travel in the checkpoint. Its frames
/// are not the overdamped run's.
#[test]
fn a_langevin_fusion_resumes_after_kill_to_the_same_bits() {
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, RESUMED_LANGEVIN_FUSION).unwrap();
    let out_dir = dir.path().join("out");
    let (straight, _) = run_cli(&spec_path, &out_dir, &dir.path().join("var"));
    let overdamped_path = dir.path().join("overdamped.json");
    std::fs::write(&overdamped_path, RESUMED_FUSION).unwrap();
    let overdamped_dir = dir.path().join("overdamped");
    run_cli(&overdamped_path, &overdamped_dir, &dir.path().join("var"));
    let frames = std::fs::read(out_dir.join("frames.csv")).unwrap();
    assert_ne!(
        std::fs::read(overdamped_dir.join("frames.csv")).unwrap(),
        frames
    );

    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(&dir.path().join("server"), &opts);
    let id = s.submit(RESUMED_LANGEVIN_FUSION);
    s.wait_checkpoint(&id);
    let (s, summary) = s.kill_and_resume(&id, &opts);
    for field in [
        "frames",
        "final_theta1_deg",
        "final_theta2_deg",
        "tau",
        "t0",
    ] {
        assert_eq!(
            summary[field], straight[field],
            "{field} differs after the resume"
        );
    }
    assert_eq!(s.artifact(&id, "frames.csv"), frames, "frames.csv differs");
    let (_, resumed) = traj::read_trajectory(&s.artifact(&id, "trajectory.mcap")).unwrap();
    let (_, uninterrupted) =
        traj::read_trajectory(&std::fs::read(out_dir.join("trajectory.mcap")).unwrap()).unwrap();
    assert_eq!(resumed.len(), uninterrupted.len());
    for (a, b) in resumed.iter().zip(&uninterrupted) {
        assert_eq!(a.positions, b.positions, "positions at step {}", a.step);
    }
}

/// The other stepping kinds take inertial dynamics too: an aggregate (its final state carries
/// the velocities a later run continues) and a tube wall.
#[test]
fn langevin_aggregates_and_tubes_run() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let aggregate = s.submit(
        r#"{"kind": "cpd.aggregate", "cells": 30, "seed": 2, "equilibration_time": 0.2, "record_interval": 0.1, "parameters": {"dynamics": "langevin", "mass": 0.5, "damping_time": 0.2, "kt": 0.75}}"#,
    );
    let tube = s.submit(
        r#"{"kind": "cpd.tube", "geometry": "spheres", "cells": 20, "ring": 3, "seed": 1, "equilibration_time": 0.2, "time": 0.5, "frame_interval": 0.25, "parameters": {"dynamics": "langevin"}}"#,
    );
    for id in [&aggregate, &tube] {
        let job = s.wait_finished(id, Duration::from_secs(300));
        assert_eq!(job["status"], "succeeded", "{job}");
    }
    let state: serde_json::Value =
        serde_json::from_slice(&s.artifact(&aggregate, "final_state.json")).unwrap();
    let velocities = &state["particles"]["velocities"];
    assert_eq!(
        velocities["x"].as_array().map(Vec::len),
        Some(300),
        "{velocities}"
    );
}

/// The kill-and-resume pair: 60 + 40 cells for 3 T (about 5 s of fusion on 2 cores), a checkpoint
/// every second.
const RESUMED_FUSION: &str = r#"{"kind": "cpd.fusion", "geometry": "spheres", "cells": [60, 40], "seed": 5, "equilibration_time": 0.3, "time": 3.0, "frame_interval": 0.25, "trajectory_every": 2, "checkpoint_interval_s": 1.0, "snapshot_times": [0, 1.1, 3.0]}"#;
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
    // The strip of snapshots at t = 0, 1 (the frame nearest 1.1) and 3, the same after the
    // resume (the snapshots before the kill come from the checkpoint).
    for name in [
        "snapshot_1.svg",
        "snapshot_2.svg",
        "snapshot_3.svg",
        "snapshot_strip.svg",
    ] {
        let uninterrupted = std::fs::read(out_dir.join(name)).unwrap();
        assert!(s.artifact(&id, name) == uninterrupted, "{name} differs");
    }
    let strip = String::from_utf8(s.artifact(&id, "snapshot_strip.svg")).unwrap();
    assert!(
        ["t = 0.0", "t = 1.0", "t = 3.0"]
            .iter()
            .all(|t| strip.contains(t)),
        "the strip's titles"
    );
    s.assert_declared_artifacts(&id);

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

/// The rows of a frames.csv (after its header).
fn csv_rows(bytes: &[u8]) -> Vec<Vec<f64>> {
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    text.lines()
        .skip(1)
        .map(|line| line.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Asserts that two frames.csv agree row by row and column by column to `tolerance` (relative
/// to the column's largest magnitude, for the columns that pass through zero).
fn assert_same_frames(analysed: &[u8], fused: &[u8], tolerance: f64) {
    let (a, f) = (csv_rows(analysed), csv_rows(fused));
    assert_eq!(a.len(), f.len(), "frames");
    for column in 0..f[0].len() {
        let scale = f.iter().map(|r| r[column].abs()).fold(1e-12, f64::max);
        for (k, (ra, rf)) in a.iter().zip(&f).enumerate() {
            let d = (ra[column] - rf[column]).abs() / scale;
            assert!(
                d <= tolerance,
                "frame {k}, column {column}: {} against cpd.fusion's {} (relative {d:e})",
                ra[column],
                rf[column]
            );
        }
    }
}

/// The frames of a cpd.fusion trajectory: each particle's cell and aggregate, and per frame
/// the step and the positions (the f32 the trajectory stores).
struct FusionFrames {
    cell: Vec<u32>,
    aggregate: Vec<u32>,
    frames: Vec<(u64, Vec<[f64; 3]>)>,
}

fn fusion_frames(bytes: &[u8]) -> FusionFrames {
    let (topology, frames) = traj::read_trajectory(bytes).unwrap();
    FusionFrames {
        cell: topology.labels["cell"].clone(),
        aggregate: topology.labels["aggregate"].clone(),
        frames: frames
            .iter()
            .map(|f| {
                let positions = f
                    .positions
                    .chunks(3)
                    .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
                    .collect();
                (f.step, positions)
            })
            .collect(),
    }
}

/// The frames as the LAMMPS dump the cpd.export deck writes (plus a `type` column =
/// aggregate + 1), atoms in reverse id order; z periodic with `periodic_z` (the cylinders'
/// length), else every axis shrink-wrapped.
fn as_lammps_dump(f: &FusionFrames, periodic_z: Option<f64>) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    for (step, positions) in &f.frames {
        let n = positions.len();
        let z_flag = if periodic_z.is_some() { "pp" } else { "mm" };
        let _ = write!(
            out,
            "ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS mm mm {z_flag}\n"
        );
        for axis in 0..3 {
            let values = positions.iter().map(|p| p[axis]);
            let lo = values.clone().fold(f64::INFINITY, f64::min);
            let hi = values.fold(f64::NEG_INFINITY, f64::max);
            match periodic_z {
                Some(length) if axis == 2 => writeln!(out, "0 {length}"),
                _ => writeln!(out, "{} {}", lo - 1.0, hi + 1.0),
            }
            .unwrap();
        }
        out.push_str("ITEM: ATOMS id mol type x y z\n");
        for i in (0..n).rev() {
            let p = positions[i];
            let _ = writeln!(
                out,
                "{} {} {} {} {} {}",
                i + 1,
                f.cell[i] + 1,
                f.aggregate[i] + 1,
                p[0],
                p[1],
                p[2]
            );
        }
    }
    out
}

/// The same frames as extended XYZ without a type column (the aggregates from `cells`).
fn as_xyz(dump: &str) -> String {
    let mut out = String::new();
    for frame in dump.split("ITEM: TIMESTEP\n").skip(1) {
        let lines: Vec<&str> = frame.lines().collect();
        let atoms = &lines[8..];
        out.push_str(&format!(
            "{}\nProperties=species:S:1:pos:R:3:id:I:1:cell:I:1 step={}\n",
            atoms.len(),
            lines[0]
        ));
        for line in atoms {
            let v: Vec<&str> = line.split(' ').collect();
            out.push_str(&format!(
                "CP {} {} {} {} {}\n",
                v[3], v[4], v[5], v[0], v[1]
            ));
        }
    }
    out
}

const FUSION_WITH_TRAJECTORY: &str = r#"{"kind": "cpd.fusion", "geometry": "spheres", "cells": [12, 10], "seed": 2, "equilibration_time": 0.2, "time": 1.0, "frame_interval": 0.25, "trajectory_every": 1}"#;

/// cpd.analyze on cpd.fusion's own frames, uploaded with curl as a LAMMPS dump (aggregates from
/// its type column) and as extended XYZ (aggregates from `cells`), gives cpd.fusion's
/// frames.csv to the f32 precision of the trajectory (printed in full), and its R10, R20 and b; a cut dump is a
/// 422 naming the frame and the line and leaves no file behind; bad uploads and specs name the
/// field.
#[test]
fn analyze_gives_the_fusion_frames_of_an_uploaded_dump() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let fusion = s.submit(FUSION_WITH_TRAJECTORY);
    let fused = s.wait_finished(&fusion, Duration::from_secs(120));
    assert_eq!(fused["status"], "succeeded", "{fused}");
    let dump = as_lammps_dump(
        &fusion_frames(&s.artifact(&fusion, "trajectory.mcap")),
        None,
    );
    let files = temp_dir();
    let dump_path = files.path().join("fusion.dump");
    std::fs::write(&dump_path, &dump).unwrap();

    let r = s.upload(
        "/api/trajectories?format=lammps-dump&name=fusion",
        &dump_path,
    );
    assert_eq!(r.status, 201, "{}", r.text());
    let view = r.json();
    assert_eq!(
        (
            &view["structure"],
            &view["atoms"],
            &view["frames"],
            &view["cells"],
            &view["first_step"],
            &view["last_step"],
            &view["has_types"]
        ),
        (
            &json!(null),
            &json!(220),
            &json!(5),
            &json!(22),
            &json!(0),
            &json!(10000),
            &json!(true)
        ),
        "{view}"
    );
    assert_eq!(
        view["box"]["periodic"],
        json!([false, false, false]),
        "{view}"
    );
    let id = view["id"].as_str().unwrap().to_string();
    let analyze = s.submit(&format!(
        r#"{{"kind": "cpd.analyze", "trajectory": "{id}", "geometry": "spheres"}}"#
    ));
    let job = s.wait_finished(&analyze, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    s.assert_declared_artifacts(&analyze);
    let (summary, fused) = (&job["summary"], &fused["summary"]);
    assert_eq!(
        (&summary["frames"], &summary["aggregates_from"]),
        (&json!(5), &json!("type"))
    );
    for key in ["r10", "r20", "b"] {
        let (a, f) = (summary[key].as_f64().unwrap(), fused[key].as_f64().unwrap());
        assert!((a / f - 1.0).abs() < 1e-6, "{key}: {a} against {f}");
    }
    let fused_frames = s.artifact(&fusion, "frames.csv");
    assert_same_frames(&s.artifact(&analyze, "frames.csv"), &fused_frames, 1e-5);

    // The same frames as extended XYZ, labelled by cell counts.
    let xyz_path = files.path().join("fusion.xyz");
    std::fs::write(&xyz_path, as_xyz(&dump)).unwrap();
    let r = s.upload("/api/trajectories?format=xyz", &xyz_path);
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["has_types"], false);
    let xyz = r.json()["id"].as_str().unwrap().to_string();
    let spec = format!(
        r#"{{"kind": "cpd.analyze", "trajectory": "{xyz}", "geometry": "spheres", "cells": [12, 10]}}"#
    );
    let by_cells = s.submit(&spec);
    let job = s.wait_finished(&by_cells, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_same_frames(&s.artifact(&by_cells, "frames.csv"), &fused_frames, 1e-5);
    // Without a type column the aggregates must come from `cells`.
    let untyped = s.submit(&format!(
        r#"{{"kind": "cpd.analyze", "trajectory": "{xyz}", "geometry": "spheres"}}"#
    ));
    let job = s.wait_finished(&untyped, Duration::from_secs(120));
    assert_eq!(job["status"], "failed", "{job}");
    assert!(
        job["error"].as_str().unwrap().contains("give cells"),
        "{job}"
    );

    // A dump cut inside frame 3 (of 0..4): 422 naming the frame and the line, no file kept.
    let cut_at = dump.match_indices("ITEM: TIMESTEP").nth(3).unwrap().0 + 400;
    let cut = files.path().join("cut.dump");
    std::fs::write(&cut, &dump[..cut_at]).unwrap();
    let p = s
        .upload("/api/trajectories?format=lammps-dump", &cut)
        .problem(422);
    let detail = p["detail"].as_str().unwrap();
    assert!(
        detail.contains("frame 3") && detail.contains("line") && detail.contains("truncated"),
        "{p}"
    );
    let stored = std::fs::read_dir(dir.path().join("trajectories"))
        .unwrap()
        .count();
    assert_eq!(stored, 2, "the cut upload left a file behind");
    // Parameters: a structure for a CPD format, an MD format without one; bad specs.
    let r = s.upload(
        "/api/trajectories?format=lammps-dump&structure=00000000-0000-4000-8000-000000000000",
        &dump_path,
    );
    assert_eq!(r.problem(422)["field"], "format");
    let r = s.upload("/api/trajectories?format=xtc", &dump_path);
    assert_eq!(r.problem(422)["field"], "structure");
    let r = s.post(
        "/api/jobs",
        &format!(r#"{{"kind": "cpd.analyze", "trajectory": "{id}", "geometry": "spheres", "cells": [2, 20]}}"#),
    );
    assert_eq!(r.problem(422)["field"], "cells[0]");
    let r = s.post(
        "/api/jobs",
        r#"{"kind": "cpd.analyze", "trajectory": "00000000-0000-4000-8000-000000000000", "geometry": "spheres"}"#,
    );
    assert_eq!(r.problem(422)["field"], "trajectory");
}

/// LAMMPS: `$CPDMD_LMP` (which must work), else `bench/lammps/.venv/bin/lmp`
/// (`bash bench/lammps/setup.sh`); `Err` says why there is none.
fn find_lammps() -> Result<std::path::PathBuf, String> {
    if let Some(path) = std::env::var_os("CPDMD_LMP") {
        let path = std::path::PathBuf::from(path);
        assert!(
            path.is_file(),
            "CPDMD_LMP = {} is not a file",
            path.display()
        );
        return Ok(path);
    }
    let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/lammps/.venv/bin/lmp");
    if venv.is_file() {
        Ok(venv)
    } else {
        Err("CPDMD_LMP unset and no bench/lammps/.venv/bin/lmp (bash bench/lammps/setup.sh)".into())
    }
}

const EXPORT_SHORT: &str = r#"{"kind": "cpd.export", "geometry": "spheres", "cells": [12, 10], "seed": 2, "equilibration_time": 0.2, "time": 0.03, "frame_interval": 0.01}"#;

/// The cpd.export deck run in LAMMPS for 300 steps, its dump uploaded and analysed with the
/// aggregates from its type column: 4 frames at t = 0, 0.01, 0.02, 0.03, the first exactly cpd.fusion's first
/// frame of the same scene (LAMMPS starts from our bits and dumps them with 17 digits; later
/// frames differ by the noise stream). Skipped, saying why, without LAMMPS.
#[test]
fn analyze_reads_the_dump_of_the_exported_deck_run_in_lammps() {
    let lmp = match find_lammps() {
        Ok(lmp) => lmp,
        Err(why) => {
            println!("skipped: LAMMPS not found ({why})");
            return;
        }
    };
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let export = s.submit(EXPORT_SHORT);
    let job = s.wait_finished(&export, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["summary"]["cells"], json!([12, 10]), "{job}");
    let fusion = s.submit(&EXPORT_SHORT.replace("cpd.export", "cpd.fusion"));
    let deck = temp_dir();
    for file in ["lammps_data.cpd", "lammps_bond_table.txt", "lammps_in.cpd"] {
        std::fs::write(deck.path().join(file), s.artifact(&export, file)).unwrap();
    }
    let out = std::process::Command::new(&lmp)
        .args([
            "-in",
            "lammps_in.cpd",
            "-log",
            "log.lammps",
            "-screen",
            "none",
            "-nocite",
        ])
        .current_dir(deck.path())
        .env("OMP_NUM_THREADS", "1")
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", lmp.display()));
    let log = std::fs::read_to_string(deck.path().join("log.lammps")).unwrap_or_default();
    assert!(
        out.status.success(),
        "LAMMPS ({}) failed:\n{log}\n{}",
        lmp.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let r = s.upload(
        "/api/trajectories?format=lammps-dump",
        &deck.path().join("lammps_trajectory.dump"),
    );
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(
        (
            &r.json()["frames"],
            &r.json()["last_step"],
            &r.json()["has_types"]
        ),
        (&json!(4), &json!(300), &json!(true))
    );
    // The dump's type column names the aggregates: no `cells` needed.
    let id = r.json()["id"].as_str().unwrap().to_string();
    let analyze = s.submit(&format!(
        r#"{{"kind": "cpd.analyze", "trajectory": "{id}", "geometry": "spheres"}}"#
    ));
    let job = s.wait_finished(&analyze, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    let analysed = csv_rows(&s.artifact(&analyze, "frames.csv"));
    let times: Vec<f64> = analysed.iter().map(|r| r[0]).collect();
    assert_eq!(times.len(), 4);
    for (t, want) in times.iter().zip([0.0, 0.01, 0.02, 0.03]) {
        assert!((t - want).abs() < 1e-12, "{times:?}");
    }
    let fused = s.wait_finished(&fusion, Duration::from_secs(120));
    assert_eq!(fused["status"], "succeeded", "{fused}");
    let first = &csv_rows(&s.artifact(&fusion, "frames.csv"))[0];
    for (column, (a, f)) in analysed[0].iter().zip(first).enumerate() {
        assert!(
            (a - f).abs() <= 1e-9 * f.abs().max(1.0),
            "column {column} of the first frame: {a} from LAMMPS's dump, {f} from cpd.fusion"
        );
    }
    // LAMMPS moved the particles: the later frames are its own.
    assert!(
        analysed[1..]
            .iter()
            .all(|r| r[3] != analysed[0][3] && r[8].is_finite()),
        "{analysed:?}"
    );
}

/// Cylinders: cpd.analyze finds the cylinder axis as the dump's periodic axis (z, `pp`, the
/// length cpd.export's data file gives) and gives cpd.fusion's frames of the cylinder pair,
/// energies across the periodic boundary included. The first frame comes from the export's
/// data file, at full precision: the cylinders start exactly `gap` apart, where the
/// cross-section fit moves by 1e-3 when the positions are rounded to f32 as the trajectory
/// stores them.
#[test]
fn analyze_gives_the_fusion_frames_of_cylinders_along_the_periodic_axis() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let fusion = s.submit(&CYLINDER_PAIR.replace("}", r#", "trajectory_every": 1}"#));
    let export = s.submit(&CYLINDER_PAIR.replace("cpd.fusion", "cpd.export"));
    let fused = s.wait_finished(&fusion, Duration::from_secs(120));
    assert_eq!(fused["status"], "succeeded", "{fused}");
    let exported = s.wait_finished(&export, Duration::from_secs(120));
    assert_eq!(exported["status"], "succeeded", "{exported}");
    let data = String::from_utf8(s.artifact(&export, "lammps_data.cpd")).unwrap();
    let length: f64 = data
        .lines()
        .find_map(|l| l.strip_suffix(" zlo zhi"))
        .and_then(|l| l.split(' ').nth(1))
        .unwrap()
        .parse()
        .unwrap();
    let atoms = data
        .split("Atoms # bond\n\n")
        .nth(1)
        .and_then(|rest| rest.split("\n\nBonds").next())
        .unwrap();
    let start: Vec<[f64; 3]> = atoms
        .lines()
        .map(|l| {
            let v: Vec<f64> = l
                .split(' ')
                .skip(3)
                .take(3)
                .map(|x| x.parse().unwrap())
                .collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let mut frames = fusion_frames(&s.artifact(&fusion, "trajectory.mcap"));
    frames.frames[0].1 = start;
    let files = temp_dir();
    let path = files.path().join("cylinders.dump");
    std::fs::write(&path, as_lammps_dump(&frames, Some(length))).unwrap();
    let r = s.upload("/api/trajectories?format=lammps-dump", &path);
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["box"]["periodic"], json!([false, false, true]));
    let id = r.json()["id"].as_str().unwrap().to_string();
    let analyze = s.submit(&format!(
        r#"{{"kind": "cpd.analyze", "trajectory": "{id}", "geometry": "cylinders"}}"#
    ));
    let job = s.wait_finished(&analyze, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["summary"]["cylinder_axis"], "z", "{job}");
    assert_same_frames(
        &s.artifact(&analyze, "frames.csv"),
        &s.artifact(&fusion, "frames.csv"),
        1e-5,
    );
}

/// cpd.fusion through `"engine": "lammps"`: refused where the operator configured no LAMMPS;
/// run, cancelled and continued from its restart file, the server killed with -9 mid-run and
/// the job re-attached to the LAMMPS that kept running; its dump analysed into cpd.fusion's
/// frames and fit.
#[test]
fn fusion_on_lammps_cancels_resumes_and_survives_a_killed_server() {
    let lmp = match find_lammps() {
        Ok(lmp) => lmp,
        Err(why) => {
            println!("skipped: LAMMPS not found ({why})");
            return;
        }
    };
    let dir = temp_dir();
    let spec = json!({"kind": "cpd.fusion", "engine": "lammps", "geometry": "spheres",
                      "cells": [12, 10], "seed": 2, "equilibration_time": 0.2, "time": 16.0,
                      "frame_interval": 0.05});
    let plain = Server::start(&dir.path().join("plain"));
    let refused = plain.post("/api/jobs", &spec.to_string()).problem(422);
    assert_eq!(refused["field"], "engine", "{refused}");
    plain.kill();

    let lmp = lmp.display().to_string();
    let extra = ["--lammps", lmp.as_str()];
    let opts = Options {
        workers: 1,
        extra: &extra,
        ..Options::default()
    };
    let s = Server::start_with(&dir.path().join("server"), &opts);
    let id = s.submit(&spec.to_string());
    let finished =
        |j: &serde_json::Value| !matches!(j["status"].as_str(), Some("queued" | "running"));
    let engine_dir = s.data.join("jobs").join(&id).join("engine");
    // Cancel once LAMMPS has written its first restart file (the aggregates' equilibration
    // before it reports progress too).
    let job = s.wait_job(&id, Duration::from_secs(120), |j| {
        engine_dir.join("lammps_restart.a").exists() || finished(j)
    });
    if finished(&job) {
        println!("the LAMMPS run ended before its cancel: {job}");
    } else {
        s.post(&format!("/api/jobs/{id}/cancel"), "");
        let cancelled = s.wait_finished(&id, Duration::from_secs(120));
        assert_eq!(cancelled["status"], "cancelled", "{cancelled}");
        assert!(
            engine_dir.join("lammps_restart.a").exists(),
            "no restart file"
        );
        let r = s.post(&format!("/api/jobs/{id}/resume"), "");
        assert_eq!(r.status, 202, "{}", r.text());
        s.wait_job(&id, Duration::from_secs(120), |j| {
            engine_dir.join("lammps_continue.cpd").exists() && j["status"] == "running"
                || finished(j)
        });
    }
    let data = s.data.clone();
    let running = s.job(&id)["status"] == "running";
    let pid = std::fs::read_to_string(engine_dir.join("engine.pid")).ok();
    s.kill();
    if running {
        let pid: i32 = pid
            .expect("a running job keeps its engine's pid")
            .trim()
            .parse()
            .unwrap();
        // SAFETY: signal 0 only tests that the process exists.
        assert_eq!(
            unsafe { libc::kill(pid, 0) },
            0,
            "LAMMPS died with the server"
        );
    } else {
        println!("the LAMMPS run ended before the kill: nothing to re-attach to");
    }
    let s = Server::start_with(&data, &opts);
    let done = s.wait_finished(&id, Duration::from_secs(300));
    assert_eq!(done["status"], "succeeded", "{done}\n{}", s.log());
    s.assert_declared_artifacts(&id);
    assert_eq!(done["summary"]["engine"], "lammps", "{done}");
    let frames = String::from_utf8(s.artifact(&id, "frames.csv")).unwrap();
    assert_eq!(
        frames.lines().count(),
        1 + 321,
        "one row per frame, t = 0 .. 16"
    );
    assert!(
        done["summary"]["tau"].as_f64().is_some() || done["summary"]["fit_error"].is_string(),
        "{done}"
    );
    // As a native run: snapshots, and the first and every 4th frame in trajectory.mcap.
    s.assert_artifacts(
        &id,
        &["snapshot_start.svg", "snapshot_end.svg", "trajectory.mcap"],
    );
    let (_, stored) = traj::read_trajectory(&s.artifact(&id, "trajectory.mcap")).unwrap();
    assert_eq!(stored.len(), 81);
    assert_eq!(stored[0].positions.len(), 3 * 220);
}

/// A small pair (12 + 10 cells) fused for 6 T by inertial Langevin dynamics (m = 1, τ_d = 1)
/// here and in LAMMPS (`fix nve` + `fix langevin`, cpd.export's deck via `"engine": "lammps"`),
/// `SEEDS` seeds each from the same scene (our equilibration, the same starting velocities), and
/// overdamped here for contrast (about 30 s on 2 cores). Per run, over the frames after t = 0:
/// the mean contact angle θ = (θ1 + θ2)/2 and the mean intercellular energy (the aggregates'
/// relaxation and their contact, a smooth observable). The two engines' means over seeds agree
/// within 4 standard errors of their difference (the noise streams differ, so they agree only
/// statistically; the seeds are fixed, so the verdict is too), and the overdamped pair's θ is
/// further from either than they are from each other.
#[test]
fn langevin_fusion_agrees_with_lammps_fix_langevin() {
    const SEEDS: u64 = 4;
    let lmp = match find_lammps() {
        Ok(lmp) => lmp,
        Err(why) => {
            println!("skipped: LAMMPS not found ({why})");
            return;
        }
    };
    let lmp = lmp.display().to_string();
    let extra = ["--lammps", lmp.as_str()];
    let opts = Options {
        workers: 2,
        extra: &extra,
        ..Options::default()
    };
    let dir = temp_dir();
    let s = Server::start_with(dir.path(), &opts);
    let spec = |seed: u64, engine: &str, dynamics: &str| {
        let parameters = match dynamics {
            "langevin" => json!({"dynamics": "langevin", "mass": 1.0, "damping_time": 1.0}),
            _ => json!({}),
        };
        json!({"kind": "cpd.fusion", "engine": engine, "geometry": "spheres", "cells": [12, 10],
               "seed": seed, "equilibration_time": 0.2, "time": 6.0, "frame_interval": 0.5,
               "parameters": parameters})
        .to_string()
    };
    let variants = [
        ("cpdmd", "langevin"),
        ("lammps", "langevin"),
        ("cpdmd", "overdamped"),
    ];
    let jobs: Vec<Vec<String>> = variants
        .iter()
        .map(|(engine, dynamics)| {
            (1..=SEEDS)
                .map(|seed| s.submit(&spec(seed, engine, dynamics)))
                .collect()
        })
        .collect();
    // Per run: mean θ (degrees) and mean intercellular energy over the frames after t = 0.
    let run_means = |id: &String| {
        let job = s.wait_finished(id, Duration::from_secs(600));
        assert_eq!(job["status"], "succeeded", "{job}");
        let rows = csv_rows(&s.artifact(id, "frames.csv"));
        let later = &rows[1..];
        let n = later.len() as f64;
        [
            later.iter().map(|r| 0.5 * (r[1] + r[2])).sum::<f64>() / n,
            later.iter().map(|r| r[8]).sum::<f64>() / n,
        ]
    };
    let mean_and_error = |values: &[f64]| {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, (var / n).sqrt())
    };
    // Per variant, [θ, energy] as (mean, standard error) over seeds.
    let stats: Vec<[(f64, f64); 2]> = jobs
        .iter()
        .map(|ids| {
            let runs: Vec<[f64; 2]> = ids.iter().map(run_means).collect();
            std::array::from_fn(|k| mean_and_error(&runs.iter().map(|r| r[k]).collect::<Vec<_>>()))
        })
        .collect();
    for ((engine, dynamics), [theta, energy]) in variants.iter().zip(&stats) {
        println!(
            "{engine} {dynamics}: over t in (0, 6], mean theta {:.2} +- {:.2} deg, mean \
             intercellular energy {:.0} +- {:.0} ({SEEDS} seeds)",
            theta.0, theta.1, energy.0, energy.1
        );
    }
    for (k, name) in ["theta", "intercellular energy"].iter().enumerate() {
        let ((ours, ours_se), (lammps, lammps_se)) = (stats[0][k], stats[1][k]);
        assert!(
            (ours - lammps).abs() < 4.0 * ours_se.hypot(lammps_se),
            "{name}: ours {ours} +- {ours_se}, LAMMPS {lammps} +- {lammps_se}"
        );
    }
    let (ours, lammps, overdamped) = (stats[0][0].0, stats[1][0].0, stats[2][0].0);
    assert!(
        (overdamped - ours).abs() > (ours - lammps).abs()
            && (overdamped - lammps).abs() > (ours - lammps).abs(),
        "theta: overdamped {overdamped}, ours {ours}, LAMMPS {lammps}"
    );
}
