//! End-to-end CPD jobs through the real server: a small aggregate equilibrates, a small fusion
//! pair gives its frames and plots, a small tube wall (in single precision) its profile and
//! snapshots; a bad CPD spec is a 422 naming the field.

mod common;

use std::time::Duration;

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
}
