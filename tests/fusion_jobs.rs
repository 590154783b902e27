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

/// The spec of a preset, as `GET /api/presets/{name}` gives it.
fn preset(s: &Server, name: &str) -> serde_json::Value {
    let r = s.get(&format!("/api/presets/{name}"));
    assert_eq!(r.status, 200, "{}", r.text());
    r.json()["spec"].clone()
}

/// Submits a spec and waits for it to succeed; its id and summary.
fn run_to_success(s: &Server, spec: &serde_json::Value) -> (String, serde_json::Value) {
    let id = s.submit(&spec.to_string());
    let job = s.wait_finished(&id, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    (id, job["summary"].clone())
}

/// Replicates are the mean of m measurements: the fit weighs it by its standard error SD/√m
/// (the same τ ± error as the mean given with that sigma), draws the SD as error bars and says
/// so in the summary. The `cylinders-E2` preset (six replicates) used to be weighted by the SD:
/// reduced χ² 0.11 and τ errors √6 too large.
#[test]
fn replicates_are_weighted_by_the_standard_error_of_their_mean() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let spec = preset(&s, "cylinders-E2");
    let (id, replicated) = run_to_success(&s, &spec);
    let weighting = replicated["weighting"].as_str().unwrap();
    assert!(
        weighting.contains("the mean of 6 replicates, weighted by its standard error"),
        "{weighting}"
    );
    let reduced = replicated["reduced_chi_square"].as_f64().unwrap();
    assert!((0.3..3.0).contains(&reduced), "{replicated}");

    let reps: Vec<Vec<f64>> =
        serde_json::from_value(spec["series"][0]["replicates"].clone()).unwrap();
    let m = reps.len() as f64;
    let n = reps[0].len();
    let mean: Vec<f64> = (0..n)
        .map(|i| reps.iter().map(|r| r[i]).sum::<f64>() / m)
        .collect();
    let sd: Vec<f64> = (0..n)
        .map(|i| {
            let var = reps.iter().map(|r| (r[i] - mean[i]).powi(2)).sum::<f64>() / (m - 1.0);
            var.sqrt()
        })
        .collect();
    let mut given = spec.clone();
    given["series"][0] = serde_json::json!({
        "t": spec["series"][0]["t"],
        "y": mean,
        "sigma": sd.iter().map(|e| e / m.sqrt()).collect::<Vec<_>>(),
        "observable": "sin_theta",
    });
    let (_, by_hand) = run_to_success(&s, &given);
    for name in ["tau_h", "tau_h_err", "t0_h_err", "reduced_chi_square"] {
        let (a, b) = (
            replicated[name].as_f64().unwrap(),
            by_hand[name].as_f64().unwrap(),
        );
        assert!((a - b).abs() <= 1e-6 * b.abs(), "{name}: {a} against {b}");
    }

    // fit_data.csv: the fit's sigma (the standard error) and the error bar (the SD).
    let table = String::from_utf8(s.artifact(&id, "fit_data.csv")).unwrap();
    let mut lines = table.lines();
    assert_eq!(
        lines.next(),
        Some("series,t,dt,measured,sigma,error_bar,model")
    );
    let first: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!((first[4] - sd[0] / m.sqrt()).abs() < 1e-9 && (first[5] - sd[0]).abs() < 1e-9);
}

/// Replicates that agree exactly have a standard error of 0: the fit falls back to unweighted
/// (the errors of the single series) and says so, where it used to clamp σ to 1e-12 and report
/// τ = 640 ± 4e-10.
#[test]
fn identical_replicates_fall_back_to_an_unweighted_fit() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let single = preset(&s, "spheres-S1");
    let y = single["series"][0]["y"].clone();
    let mut identical = single.clone();
    identical["series"][0] = serde_json::json!({
        "t": single["series"][0]["t"],
        "replicates": [y, y, y],
        "observable": "sin2_theta",
    });
    let (_, replicated) = run_to_success(&s, &identical);
    let (_, alone) = run_to_success(&s, &single);
    let weighting = replicated["weighting"].as_str().unwrap();
    assert!(
        weighting.starts_with("unweighted") && weighting.contains("agree exactly"),
        "{weighting}"
    );
    let (tau, err) = (
        replicated["tau"].as_f64().unwrap(),
        replicated["tau_err"].as_f64().unwrap(),
    );
    assert!(err > 1e-3 * tau, "{replicated}");
    assert!(
        (err - alone["tau_err"].as_f64().unwrap()).abs() <= 1e-9 * err,
        "{alone}"
    );
}

/// Every range the fusion laws enforce is a 422 at submit naming the field and the range:
/// 1/λ below 1e-6 (a rate above the laws' 1e6) used to be accepted and fail the running job
/// with "lambda_a = 1e7 out of range", and so did fusion times that the six cylinder steps
/// derive beyond 1e12.
#[test]
fn ranges_the_laws_enforce_are_refused_at_submit() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let volume = r#"{"kind":"fusion.curve","model":{"geometry":"spheres","volume":{"a0":0.7,"lambda_a_inv":1e-7}},"tau":1.0,"t_end":3.0}"#;
    let p = s.post("/api/jobs", volume).problem(422);
    assert_eq!(p["field"], "model.volume.lambda_a_inv", "{p}");
    assert!(
        p["reason"]
            .as_str()
            .unwrap()
            .contains("[0.000001, 1000000000]"),
        "{p}"
    );
    let length = r#"{"kind":"fusion.curve","model":{"geometry":"cylinders","length":{"b0":0.4,"lambda_b_inv":5e-7}},"tau":1.0,"t_end":3.0}"#;
    let p = s.post("/api/jobs", length).problem(422);
    assert_eq!(p["field"], "model.length.lambda_b_inv", "{p}");
    let mut predict = preset(&s, "predict-cylinders-E2");
    predict["s1"]["tau"] = serde_json::json!(1e6);
    predict["t1_h"] = serde_json::json!(1e7);
    let p = s.post("/api/jobs", &predict.to_string()).problem(422);
    assert_eq!(p["field"], "t1_h", "{p}");
    assert!(p["reason"].as_str().unwrap().contains("1e12"), "{p}");
    // At the edge of the range both still run.
    let edge = volume.replace("1e-7", "1e-6");
    let id = s.submit(&edge);
    let job = s.wait_finished(&id, Duration::from_secs(60));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert_eq!(
        s.get("/api/jobs").json()["total"],
        1,
        "refused specs are not stored"
    );
}

/// A fit without a result says why in words: a series of zeros (no fusion seen) used to fail
/// with "least squares did not converge: User(\"residuals\")".
#[test]
fn a_fit_without_a_result_says_why_in_words() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let zeros = serde_json::json!({
        "kind": "fusion.fit",
        "model": {"geometry": "spheres"},
        "series": [{"t": (0..20).collect::<Vec<_>>(), "y": vec![0.0; 20], "observable": "sin2_theta"}],
    });
    let id = s.submit(&zeros.to_string());
    let job = s.wait_finished(&id, Duration::from_secs(60));
    assert_eq!(job["status"], "failed", "{job}");
    let error = job["error"].as_str().unwrap();
    assert!(
        !error.contains("User(") && !error.contains("Some("),
        "{error}"
    );
    assert!(
        error.contains("did not converge") || error.contains("does not determine tau"),
        "{error}"
    );
}

/// The approximate law of Eq. 2.28 (`"law": "eq_2_28"`) fits beside the exact law of Eq. 2.27:
/// on the thesis presets of even spheres the two τ differ by what the approximation costs
/// (printed), the summary says which law ran, and the exact law's τ of the same job is the
/// exact fit's. Eq. 2.28 reproduces the τ and t0 of series it generated itself, with and without
/// volume loss, and is refused (422, `law`) for uneven spheres and for cylinders.
#[test]
fn eq_2_28_fits_beside_the_exact_law() {
    use fusion::{FusionModel, Relaxation};
    let dir = temp_dir();
    let s = Server::start(dir.path());
    for (name, tau_name) in [
        ("spheres-S1", "tau"),
        ("spheres-E1-EHAM", "tau_h"),
        ("spheres-E1-SM", "tau_h"),
    ] {
        let exact_spec = preset(&s, name);
        let (_, exact) = run_to_success(&s, &exact_spec);
        assert!(exact.get("law").is_none(), "{exact}");
        let mut approximate_spec = exact_spec.clone();
        approximate_spec["law"] = serde_json::json!("eq_2_28");
        let (id, approximate) = run_to_success(&s, &approximate_spec);
        assert_eq!(approximate["law"], "eq_2_28", "{approximate}");
        let exact_law = tau_name.replace("tau", "tau_exact_law");
        let (tau_exact, tau_approximate) = (
            exact[tau_name].as_f64().unwrap(),
            approximate[tau_name].as_f64().unwrap(),
        );
        let beside = approximate[exact_law.as_str()].as_f64().unwrap();
        assert!(
            (beside - tau_exact).abs() <= 1e-9 * tau_exact,
            "{approximate}"
        );
        println!(
            "{name:<16} tau exact {tau_exact:9.3} ± {:.3}, Eq. 2.28 {tau_approximate:9.3} ± {:.3}: \
             {:+.2} %",
            exact[format!("{tau_name}_err")].as_f64().unwrap(),
            approximate[format!("{tau_name}_err")].as_f64().unwrap(),
            100.0 * (tau_approximate / tau_exact - 1.0)
        );
        let svg = String::from_utf8(s.artifact(&id, "fit.svg")).unwrap();
        assert!(
            svg.contains("Eq. 2.28 fit") && svg.contains("exact law"),
            "{name}"
        );
        let table = String::from_utf8(s.artifact(&id, "fit_curve.csv")).unwrap();
        assert!(
            table.lines().next().unwrap().ends_with("_exact_law"),
            "{name}"
        );
        let results: serde_json::Value =
            serde_json::from_slice(&s.artifact(&id, "results.json")).unwrap();
        assert!(
            results["exact_law_fit"]["tau"]["value"].is_number(),
            "{name}"
        );
    }

    // Series generated by Eq. 2.28 itself: S1's times (τ = 640, t0 = −190) and E1's with its
    // volume law enforced (τ = 48 h, t0 = 9.3 h, a0 = 0.73, 1/λa = 50 h).
    let cases = [
        (Relaxation::NONE, None, (640.0, -190.0), 0.0, 2800.0, "tau"),
        (
            Relaxation::volume(0.73, 1.0 / 50.0).unwrap(),
            Some(serde_json::json!({"a0": 0.73, "lambda_a_inv": 50.0})),
            (48.0, 9.3),
            10.0,
            100.0,
            "tau_h",
        ),
    ];
    for (volume, volume_spec, (tau, t0), t_first, t_last, tau_name) in cases {
        let t: Vec<f64> = (0..=28)
            .map(|k| t_first + (t_last - t_first) * k as f64 / 28.0)
            .collect();
        let y = FusionModel::approximate_even_spheres(volume)
            .reported(&t, tau, t0)
            .unwrap();
        let mut model = serde_json::json!({"geometry": "spheres"});
        if let Some(v) = volume_spec {
            model["volume"] = v;
        }
        let spec = serde_json::json!({
            "kind": "fusion.fit", "model": model, "law": "eq_2_28",
            "time_unit": if tau_name == "tau" { "cpd" } else { "h" },
            "series": [{"t": t, "y": y, "observable": "sin2_theta"}],
        });
        let (_, own) = run_to_success(&s, &spec);
        let t0_name = tau_name.replace("tau", "t0");
        let (tau_fit, t0_fit) = (
            own[tau_name].as_f64().unwrap(),
            own[t0_name.as_str()].as_f64().unwrap(),
        );
        assert!((tau_fit - tau).abs() < 1e-6 * tau, "{own}");
        assert!((t0_fit - t0).abs() < 1e-6 * tau, "{own}");
        assert!(own["rms_residual"].as_f64().unwrap() < 1e-9, "{own}");
    }

    let mut uneven = preset(&s, "spheres-S2");
    uneven["law"] = serde_json::json!("eq_2_28");
    let p = s.post("/api/jobs", &uneven.to_string()).problem(422);
    assert_eq!(p["field"], "law", "{p}");
    let mut cylinders = preset(&s, "cylinders-S2");
    cylinders["law"] = serde_json::json!("eq_2_28");
    let p = s.post("/api/jobs", &cylinders.to_string()).problem(422);
    assert_eq!(p["field"], "law", "{p}");
    assert!(
        p["reason"].as_str().unwrap().contains("even spheres"),
        "{p}"
    );
}

/// The direct time-unit fit of section 2.4.4 (`t1_fit` of `fusion.predict`): S1's contact
/// angles (the exact law at τ = 640, t0 = −190) rescaled with T1 = 3.9 min and shifted by
/// −21.6 h (Fig. 2.9b), perturbed by ±0.01 with sigma 0.01, give back T1 and the shift within
/// their errors; T1 then feeds T2 (Eq. 2.32) as a given `t1_h` does; the plot and its table are
/// written. Conflicting or mismatched fields are 422s naming them.
#[test]
fn the_direct_time_unit_fit_calibrates_t1() {
    use fusion::{FusionModel, Relaxation};
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let s1 = FusionModel::spheres(1.0, Relaxation::NONE, Default::default()).unwrap();
    let (t1_h, shift_h) = (3.9 / 60.0, -21.6);
    let t_sim: Vec<f64> = (0..=140).map(|k| 20.0 * k as f64).collect();
    let y_sim = s1.reported(&t_sim, 640.0, -190.0).unwrap();
    let t_exp: Vec<f64> = (0..=18).map(|k| 10.0 + 5.0 * k as f64).collect();
    let sim_times: Vec<f64> = t_exp.iter().map(|t| (t - shift_h) / t1_h).collect();
    let y_exp: Vec<f64> = s1
        .reported(&sim_times, 640.0, -190.0)
        .unwrap()
        .iter()
        .enumerate()
        .map(|(k, y)| y + if k % 2 == 0 { 0.01 } else { -0.01 })
        .collect();
    let t1_fit = serde_json::json!({
        "simulation": {"t": t_sim, "y": y_sim, "observable": "sin2_theta"},
        "experiment": {"t": t_exp, "y": y_exp, "sigma": vec![0.01; t_exp.len()], "observable": "sin2_theta"},
    });
    let mut spec = preset(&s, "predict-spheres-E2-EHAM");
    spec["t1_fit"] = t1_fit.clone();
    let (id, summary) = run_to_success(&s, &spec);
    let value = |name: &str| summary[name].as_f64().unwrap();
    println!(
        "direct fit: T1 = {:.4} ± {:.4} min (truth 3.9), shift = {:.3} ± {:.3} h (truth -21.6), \
         reduced chi2 {:.3}",
        value("t1_min"),
        value("t1_min_err"),
        value("t1_shift_h"),
        value("t1_shift_h_err"),
        value("t1_fit_reduced_chi_square")
    );
    let t1_err = value("t1_h_err");
    assert!(t1_err > 0.0 && t1_err < 0.05 * t1_h, "{summary}");
    assert!((value("t1_h") - t1_h).abs() < 3.0 * t1_err, "{summary}");
    assert!(
        (value("t1_min") - 60.0 * value("t1_h")).abs() < 1e-12,
        "{summary}"
    );
    let shift_err = value("t1_shift_h_err");
    assert!(
        (value("t1_shift_h") - shift_h).abs() < 3.0 * shift_err,
        "{summary}"
    );
    assert!(
        summary.get("tau_star_h").is_none(),
        "no Eq. 2.29: {summary}"
    );
    // T2,R of Eq. 2.32 from the fitted T1, as from the same T1 given.
    let mut given = preset(&s, "predict-spheres-E2-EHAM");
    given["t1_h"] = serde_json::json!(value("t1_h"));
    let (_, by_value) = run_to_success(&s, &given);
    assert!((by_value["t2_r_h"].as_f64().unwrap() - value("t2_r_h")).abs() < 1e-12);
    let table = String::from_utf8(s.artifact(&id, "time_unit_fit.csv")).unwrap();
    let mut lines = table.lines();
    assert_eq!(
        lines.next(),
        Some("series,t_h,t_cpd,value,sigma,error_bar,simulation")
    );
    let experiment_rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap())
                .collect::<Vec<f64>>()
        })
        .filter(|row| row[0] == 1.0)
        .collect();
    assert_eq!(experiment_rows.len(), 19);
    for row in &experiment_rows {
        assert!((row[3] - row[6]).abs() < 0.02, "{row:?}");
    }
    let svg = String::from_utf8(s.artifact(&id, "time_unit_fit.svg")).unwrap();
    assert!(svg.contains("T1 = 3."), "the title gives T1 in minutes");
    let results: serde_json::Value =
        serde_json::from_slice(&s.artifact(&id, "results.json")).unwrap();
    assert!(results["t1_fit"]["time_unit"]["error"].is_number());

    let mut both = spec.clone();
    both["t1_h"] = serde_json::json!(0.065);
    let p = s.post("/api/jobs", &both.to_string()).problem(422);
    assert_eq!(p["field"], "t1_fit", "{p}");
    let mut mismatched = spec.clone();
    mismatched["t1_fit"]["experiment"]["observable"] = serde_json::json!("sin_theta");
    let p = s.post("/api/jobs", &mismatched.to_string()).problem(422);
    assert_eq!(p["field"], "t1_fit.experiment.observable", "{p}");
    let mut backwards = spec.clone();
    backwards["t1_fit"]["simulation"]["t"][3] = serde_json::json!(0.0);
    let p = s.post("/api/jobs", &backwards.to_string()).problem(422);
    assert_eq!(p["field"], "t1_fit.simulation.t[3]", "{p}");
}
