//! A full data disk: the server runs on a small tmpfs of its own (skipped, with the reason
//! printed, where no such mount can be made), the test fills it. A job is claimed exactly once
//! or not at all, `/api/health` says when the store cannot be written, deleting a finished job
//! frees its files while the disk is full, and once space is back every job ends, each having
//! run once.

mod common;

use std::io::Write;
use std::time::{Duration, Instant};

use common::*;

/// Fills the filesystem of `dir` with a file of zeros until it is full; returns the file, or
/// None (with the reason printed) where this process cannot reach the server's mount.
fn fill(dir: &std::path::Path) -> Option<std::path::PathBuf> {
    let path = dir.join("filler");
    let mut file = match std::fs::File::create(&path) {
        Ok(f) => f,
        Err(e) => {
            println!("skipped: the server's tmpfs is not reachable through /proc here: {e}");
            return None;
        }
    };
    let block = vec![0u8; 16 * 1024];
    while file.write_all(&block).is_ok() {}
    let _ = file.flush();
    Some(path)
}

fn starts_of(log: &str, id: &str) -> usize {
    log.lines()
        .filter(|l| l.contains("job started") && l.contains(id))
        .count()
}

#[test]
fn a_full_disk_pauses_the_queue_and_loses_nothing() {
    let dir = temp_dir();
    let data = dir.path().join("data");
    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let Some(s) = Server::start_in_tmpfs(&data, 4096, &opts) else {
        return;
    };
    let finished = s.submit(CURVE);
    assert_eq!(
        s.wait_finished(&finished, Duration::from_secs(60))["status"],
        "succeeded"
    );
    // The only worker is busy with a long job while three more wait in the queue; then the
    // disk fills.
    let long = s.submit(LONG_SWEEP);
    s.wait_job(&long, Duration::from_secs(60), |j| j["status"] == "running");
    let mut accepted: Vec<String> = (0..3).map(|_| s.submit(CURVE)).collect();
    let Some(filler) = fill(&s.data_from_outside()) else {
        return;
    };

    // While the disk is full a submit is accepted (the database may still have room in its
    // log) or refused with 507, never a 5xx of another kind.
    let r = s.post("/api/jobs", CURVE);
    match r.status {
        202 => accepted.push(r.json()["id"].as_str().unwrap().to_string()),
        507 => {
            let p = r.problem(507);
            assert!(p["detail"].as_str().unwrap().contains("full"), "{p}");
        }
        other => panic!("submit on a full disk: {other} {}", r.text()),
    }
    // The long job fails writing its checkpoint; the queued ones cannot be claimed.
    let waited = Instant::now();
    let mut degraded = false;
    while waited.elapsed() < Duration::from_secs(20) {
        let health = s.get("/api/health");
        assert_eq!(health.status, 200, "{}", health.text());
        let health = health.json();
        if health["status"] == "degraded" {
            assert_eq!(health["store_writable"], false, "{health}");
            assert!(health["store_error"].is_string(), "{health}");
            degraded = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(2));
    let log = s.log();
    for id in &accepted {
        assert!(
            starts_of(&log, id) <= 1,
            "job {id} started {} times on a full disk",
            starts_of(&log, id)
        );
    }
    let stuck = accepted
        .iter()
        .filter(|id| s.job(id)["status"] == "queued")
        .count();
    println!(
        "full disk: health degraded {degraded}, {stuck} of {} jobs still queued",
        accepted.len()
    );
    if stuck > 0 {
        assert!(degraded, "jobs wait in the queue but the health says ok");
    }

    // Deleting a finished job frees its files even now.
    let r = s.delete(&format!("/api/jobs/{finished}"));
    assert!(matches!(r.status, 204 | 507), "{} {}", r.status, r.text());
    assert!(
        !s.data_from_outside().join("jobs").join(&finished).exists(),
        "the files of the deleted job are still there"
    );

    std::fs::remove_file(&filler).unwrap();
    let waited = Instant::now();
    s.wait_finished(&long, Duration::from_secs(120));
    for id in &accepted {
        let job = s.wait_finished(id, Duration::from_secs(60));
        assert!(
            matches!(job["status"].as_str(), Some("succeeded" | "failed")),
            "{job}"
        );
    }
    let log = s.log();
    for id in &accepted {
        assert_eq!(starts_of(&log, id), 1, "job {id} did not run exactly once");
    }
    // The queue runs again: a new job succeeds, and the health is ok.
    let again = s.submit(CURVE);
    assert_eq!(
        s.wait_finished(&again, Duration::from_secs(60))["status"],
        "succeeded"
    );
    assert_eq!(s.get("/api/health").json()["status"], "ok");
    let long = s.job(&long);
    println!(
        "the long job ended {} ({}); {} queued jobs all ended {:.1?} after space came back",
        long["status"],
        long["error"],
        accepted.len(),
        waited.elapsed()
    );
}
