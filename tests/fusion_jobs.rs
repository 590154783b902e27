//! End-to-end runs of real jobs (`fusion.curve`, `fusion.sweep`): submit, poll, artifacts,
//! cancellation, restart after kill -9, fifty jobs at once, `cpdmd run`.

mod common;

use std::process::Command;
use std::time::{Duration, Instant};

use common::*;

#[test]
fn submit_poll_and_fetch_svg() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let r = s.post("/api/jobs", CURVE);
    assert_eq!(r.status, 202, "{}", r.text());
    let queued = r.json();
    assert!(
        matches!(queued["status"].as_str(), Some("queued" | "running")),
        "{queued}"
    );
    let id = queued["id"].as_str().unwrap().to_string();

    let job = s.wait_finished(&id, Duration::from_secs(60));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(job["progress"], 1.0);
    assert_eq!(job["kind"], "fusion.curve");
    assert_eq!(job["spec"]["tau"], 1.0);
    assert!(job["summary"].is_object(), "{job}");
    assert!(
        job["created_at"].is_string()
            && job["started_at"].is_string()
            && job["finished_at"].is_string()
    );
    assert!(job["elapsed_s"].as_f64().unwrap() >= 0.0);

    let list = s.get(&format!("/api/jobs/{id}/artifacts")).json();
    let items = list["items"].as_array().unwrap();
    let names: Vec<&str> = items.iter().map(|a| a["name"].as_str().unwrap()).collect();
    for want in ["results.json", "curve.csv", "curve.svg"] {
        assert!(names.contains(&want), "missing {want} in {names:?}");
    }
    let svg_entry = items.iter().find(|a| a["name"] == "curve.svg").unwrap();
    assert_eq!(svg_entry["content_type"], "image/svg+xml");
    let svg = s.get(svg_entry["url"].as_str().unwrap());
    assert_eq!(svg.status, 200);
    assert_eq!(svg.header("content-type").as_deref(), Some("image/svg+xml"));
    assert_eq!(svg.body.len() as u64, svg_entry["bytes"].as_u64().unwrap());
    assert!(svg.text().contains("<svg"), "not an SVG");
    let results = s.get(&format!("/api/jobs/{id}/artifacts/results.json"));
    assert_eq!(results.status, 200);
    results.json();

    // Names are looked up, never joined into a path.
    s.get(&format!("/api/jobs/{id}/artifacts/..%2F..%2Fetc%2Fpasswd"))
        .problem(404);
    s.get(&format!("/api/jobs/{id}/artifacts/..%2Fcpdmd.sqlite"))
        .problem(404);
    s.get(&format!("/api/jobs/{id}/artifacts/.checkpoint"))
        .problem(404);
    s.get(&format!("/api/jobs/{id}/artifacts/nope.svg"))
        .problem(404);

    // Filters.
    let page = s.get("/api/jobs?kind=fusion.curve&status=succeeded").json();
    assert_eq!(page["total"], 1);
    assert_eq!(s.get("/api/jobs?kind=fusion.sweep").json()["total"], 0);

    // A finished job cannot be cancelled (409); DELETE removes it and its files (204).
    s.post(&format!("/api/jobs/{id}/cancel"), "").problem(409);
    assert!(dir.path().join("jobs").join(&id).join("curve.svg").exists());
    let d = s.delete(&format!("/api/jobs/{id}"));
    assert_eq!(d.status, 204, "{}", d.text());
    s.get(&format!("/api/jobs/{id}")).problem(404);
    s.get(&format!("/api/jobs/{id}/artifacts/curve.svg"))
        .problem(404);
    assert!(!dir.path().join("jobs").join(&id).exists());
}

#[test]
fn invalid_values_name_the_field() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let bad_b = CURVE.replace(r#""b":1.0"#, r#""b":0.5"#);
    let p = s.post("/api/jobs", &bad_b).problem(422);
    assert_eq!(p["field"], "model.b", "{p}");
    let bad_tau = CURVE.replace(r#""tau":1.0"#, r#""tau":"x""#);
    let p = s.post("/api/jobs", &bad_tau).problem(422);
    assert_eq!(p["field"], "tau", "{p}");
    assert_eq!(
        s.get("/api/jobs").json()["total"],
        0,
        "refused specs are not stored"
    );
}

#[test]
fn cancel_a_running_job() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let id = s.submit(LONG_SWEEP);
    let running = s.wait_job(&id, Duration::from_secs(60), |j| {
        j["status"] == "running" && j["progress"].as_f64().unwrap() > 0.0 && j["eta_s"].is_number()
    });
    assert!(running["eta_s"].as_f64().unwrap() >= 0.0, "{running}");
    assert!(running["elapsed_s"].as_f64().unwrap() >= 0.0, "{running}");
    let p = running["progress"].as_f64().unwrap();
    assert!(p > 0.0 && p < 1.0, "{running}");

    let t0 = Instant::now();
    let r = s.delete(&format!("/api/jobs/{id}"));
    assert_eq!(r.status, 202, "{}", r.text());
    assert_eq!(r.json()["id"], id.as_str());
    let job = s.wait_finished(&id, Duration::from_secs(5));
    assert_eq!(job["status"], "cancelled", "{job}");
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "cancel took {:?}",
        t0.elapsed()
    );
    // The rows done before the cancel are kept: the map so far, its table and results.json.
    let summary = &job["summary"];
    let rows = summary["rows_done"].as_u64().unwrap();
    assert!((1..96).contains(&rows), "{summary}");
    assert_eq!(summary["stopped"]["reason"], "cancelled", "{summary}");
    let table = String::from_utf8(s.artifact(&id, "sweep.csv")).unwrap();
    assert_eq!(
        table.lines().count() as u64,
        1 + rows * 96,
        "one line per cell done"
    );
    s.assert_artifacts(&id, &["results.json", "sweep.svg"]);

    s.post(&format!("/api/jobs/{id}/cancel"), "").problem(409);
    assert_eq!(s.delete(&format!("/api/jobs/{id}")).status, 204);

    // Queued jobs are cancelled at once; running ones within a second.
    let a = s.submit(LONG_SWEEP);
    let b = s.submit(LONG_SWEEP);
    let c = s.submit(LONG_SWEEP);
    let r = s.post(&format!("/api/jobs/{c}/cancel"), "");
    assert_eq!(r.status, 202, "{}", r.text());
    assert_eq!(r.json()["status"], "cancelled");
    for id in [a, b] {
        let t0 = Instant::now();
        let r = s.delete(&format!("/api/jobs/{id}"));
        assert_eq!(r.status, 202, "{}", r.text());
        s.wait_job(&id, Duration::from_secs(5), |j| j["status"] == "cancelled");
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "cancel took {:?}",
            t0.elapsed()
        );
    }
}

#[test]
fn restart_after_kill_requeues_and_finishes() {
    let dir = temp_dir();
    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(dir.path(), &opts);
    let id = s.submit(LONG_SWEEP);
    let queued = s.submit(SMALL_SWEEP);
    s.wait_job(&id, Duration::from_secs(60), |j| {
        j["status"] == "running" && j["progress"].as_f64().unwrap() > 0.1
    });
    s.kill(); // SIGKILL: the job is left `running` in the database

    let s = Server::start_with(dir.path(), &opts);
    let job = s.job(&id);
    assert!(
        matches!(job["status"].as_str(), Some("queued" | "running")),
        "{job}"
    );
    let job = s.wait_finished(&id, Duration::from_secs(240));
    assert_eq!(job["status"], "succeeded", "{job}");
    let other = s.wait_finished(&queued, Duration::from_secs(60));
    assert_eq!(
        other["status"], "succeeded",
        "the queued job runs after the restart too: {other}"
    );
    if let Some(rows) = job["summary"]["resumed_rows"].as_u64() {
        assert!(rows > 0, "the job resumed from its checkpoint: {job}");
    }
    let artifacts = s.get(&format!("/api/jobs/{id}/artifacts")).json();
    assert!(!artifacts["items"].as_array().unwrap().is_empty());
    assert!(
        !dir.path()
            .join("jobs")
            .join(&id)
            .join(".checkpoint")
            .exists(),
        "checkpoint removed"
    );
}

#[test]
fn fifty_jobs_at_once_while_listing_stays_fast() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let ids: Vec<String> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..50)
            .map(|_| scope.spawn(|| s.submit(SMALL_SWEEP)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(ids.len(), 50);
    let start = Instant::now();
    let mut slowest = Duration::ZERO;
    loop {
        let t = Instant::now();
        let r = s.get("/api/jobs?limit=100");
        let took = t.elapsed();
        slowest = slowest.max(took);
        assert_eq!(r.status, 200);
        assert!(
            took < Duration::from_millis(500),
            "GET /api/jobs took {took:?}"
        );
        let page = r.json();
        assert_eq!(page["total"], 50);
        let items = page["items"].as_array().unwrap();
        assert!(items.iter().all(|j| j["status"] != "failed"), "{page}");
        if items.iter().all(|j| j["status"] == "succeeded") {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "fifty jobs did not finish"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!(
        "fifty jobs in {:?}, slowest listing {slowest:?}",
        start.elapsed()
    );
    let page = s
        .get("/api/jobs?status=succeeded&limit=20&offset=40")
        .json();
    assert_eq!(page["items"].as_array().unwrap().len(), 10);
    assert_eq!(page["next_offset"], serde_json::Value::Null);
}

#[test]
fn run_subcommand_writes_the_same_artifacts() {
    let dir = temp_dir();
    let spec = dir.path().join("curve.json");
    std::fs::write(&spec, CURVE).unwrap();
    let out_dir = dir.path().join("out");
    let out = Command::new(BIN)
        .arg("run")
        .arg(&spec)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary.is_object());
    for f in ["results.json", "curve.csv", "curve.svg"] {
        assert!(out_dir.join(f).exists(), "missing {f}");
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("100.0%"), "progress on stderr: {stderr}");
}
