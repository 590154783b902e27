//! membrane.analyze through the real server: a few steps of the FS bilayer with every atom
//! stored, analysed with every observable (artifacts, plausible values, the thesis table); the
//! same frames uploaded as a DCD with the PDB as topology give the same numbers; uploads that
//! do not match their topology are 422s naming what; a trajectory of the P atoms gives what
//! needs only them and names what it skips; a run under a barostat is read from its DCD with
//! each frame's box; bad specs are 422s naming the field.

mod common;

use std::time::Duration;

use common::*;
use serde_json::Value;

/// 16 fs of the FS bilayer (no minimisation), every atom every 4 fs: 5 frames, in MCAP and DCD.
const FS_FRAMES: &str = r#"{"kind": "md.run", "structure": {"preset": "fs-bilayer"}, "duration_ps": 0.016, "report_interval_ps": 0.004, "trajectory": {"interval_ps": 0.004}}"#;

/// md.run's on-the-fly observables with the water layers and diffusion of the analysis below.
const ON_THE_FLY: &str = r#"{"interval_ps": 0.004, "water_layers": {"max_lag_frames": 4}, "water_diffusion": {"fit_windows_ps": [[0.004, 0.016]]}}"#;

/// `a` and `b` have the same shape and their numbers agree to 1e-5 (absolute, or relative to
/// the larger): f32 against f64 positions.
fn assert_close(a: &Value, b: &Value, path: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-5 * x.abs().max(y.abs()).max(1.0),
                "{path}: {x} against {y}"
            );
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}: lengths");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert_close(x, y, &format!("{path}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{path}: fields"
            );
            for (key, x) in x {
                assert_close(x, &y[key], &format!("{path}.{key}"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

fn repo_file(path: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// Uploads `file` as a structure of `format`, returning its id.
fn upload_structure(s: &Server, file: &std::path::Path, format: &str) -> String {
    let r = s.upload(&format!("/api/structures?format={format}"), file);
    assert_eq!(r.status, 201, "{}", r.text());
    r.json()["id"].as_str().unwrap().to_string()
}

#[test]
fn the_fs_bilayer_is_analysed_with_every_observable() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    // Every atom, with the observables also computed on the fly.
    let all = s.submit(&FS_FRAMES.replace(
        r#""interval_ps": 0.004}"#,
        &format!(r#""interval_ps": 0.004}}, "observables": {ON_THE_FLY}"#),
    ));
    // The P atoms only, with the local pressure profile at every frame.
    let phosphorus = s.submit(&FS_FRAMES.replace(
        r#""interval_ps": 0.004}"#,
        r#""interval_ps": 0.004, "dcd": false, "selection": "name P"}, "pressure_profile": {"interval_ps": 0.004}"#,
    ));
    let job = s.wait_finished(&all, Duration::from_secs(300));
    assert_eq!(job["status"], "succeeded", "{job}");

    // The run's own DCD, uploaded with the preset's PDB as its topology.
    let dir_files = temp_dir();
    let dcd = dir_files.path().join("fs.dcd");
    std::fs::write(&dcd, s.artifact(&all, "trajectory.dcd")).unwrap();
    let pdb = upload_structure(
        &s,
        &repo_file("engine/md/data/structures/fs_bilayer.pdb"),
        "pdb",
    );
    let r = s.upload(
        &format!("/api/trajectories?structure={pdb}&format=dcd&name=FS"),
        &dcd,
    );
    assert_eq!(r.status, 201, "{}", r.text());
    let uploaded = r.json();
    assert_eq!(
        (
            &uploaded["atoms"],
            &uploaded["frames"],
            &uploaded["has_box"]
        ),
        (&37001.into(), &5.into(), &true.into()),
        "{uploaded}"
    );
    let trajectory = uploaded["id"].as_str().unwrap().to_string();

    let analysis_spec = format!(
        r#"{{"kind": "membrane.analyze", "sources": [{{"job": "{all}", "label": "FS"}}, {{"trajectory": "{trajectory}", "label": "FS (DCD upload)"}}], "water_layers": {{"max_lag_frames": 4, "exclude": [{{"name": "pore", "from_nm": -4.0, "to_nm": -3.0, "pore_axis_xy_nm": [3.1, 3.1], "pore_radius_nm": 0.6}}]}}, "water_diffusion": {{"fit_windows_ps": [[0.004, 0.016]]}}}}"#
    );
    let analysis = s.submit(&analysis_spec);
    let job = s.wait_finished(&analysis, Duration::from_secs(300));
    assert_eq!(job["status"], "succeeded", "{job}");
    let summary = &job["summary"];
    let source = &summary["sources"][0];
    assert_eq!(source["frames"], 5, "{summary}");
    let thickness = source["thickness_nm"]["mean"].as_f64().unwrap();
    // The DCD holds the same frames in f32 Å: the same thickness to f32 rounding, the same
    // times, and the CHARMM36 masses and charges found for the uploaded PDB.
    let from_dcd = &summary["sources"][1];
    assert_eq!(from_dcd["frames"], 5, "{summary}");
    let dcd_thickness = from_dcd["thickness_nm"]["mean"].as_f64().unwrap();
    assert!((dcd_thickness - thickness).abs() < 1e-5, "{summary}");
    assert!(
        (from_dcd["span_ps"].as_f64().unwrap() - 0.016).abs() < 1e-6,
        "{summary}"
    );
    assert!(
        from_dcd["structure"].as_str().unwrap().contains("CHARMM36"),
        "{summary}"
    );
    // Thesis 3.57 nm over 150 ns; 16 fs from the vendored structure, so a generous range.
    assert!((3.2..4.0).contains(&thickness), "{summary}");
    let rows = summary["thesis_comparison"].as_array().unwrap();
    assert!(
        rows.iter()
            .any(|r| r["quantity"] == "thickness P-P (Table 3.2)" && r["thesis_fs_150ns"] == 3.57),
        "{summary}"
    );
    // 16 fs reach no lag of the thesis's D windows: no D is claimed.
    assert!(
        rows.iter()
            .filter(|r| r["quantity"].as_str().unwrap().starts_with("D of P"))
            .all(|r| r["measured"].is_null()),
        "{summary}"
    );
    // The P→N angle of the FS structure is near the thesis's 71°; the water layers of the FS
    // definitions I and the bulk water D are written and compared where the thesis has them.
    let angle = rows
        .iter()
        .find(|r| r["quantity"] == "P→N angle to the outward normal, upper (Fig. 3.17)")
        .unwrap_or_else(|| panic!("{summary}"));
    assert!(
        (60.0..80.0).contains(&angle["measured"].as_f64().unwrap()),
        "{angle}"
    );
    assert!(
        rows.iter()
            .any(|r| r["quantity"] == "D water layer 3, FS definitions I (Table 3.9)"),
        "{summary}"
    );
    for artifact in [
        "pn_angle.svg",
        "water_residency.svg",
        "water_layer_msd.svg",
        "water_diffusion.csv",
    ] {
        assert_eq!(
            s.get(&format!("/api/jobs/{analysis}/artifacts/{artifact}"))
                .status,
            200,
            "{artifact}"
        );
    }
    // The run's on-the-fly observables (f64 positions) are the analysis of its trajectory (f32).
    let analysed: Value = serde_json::from_slice(&s.artifact(&analysis, "results.json")).unwrap();
    let on_the_fly: Value = serde_json::from_slice(&s.artifact(&all, "observables.json")).unwrap();
    for observable in ["thickness", "order", "msd", "water_diffusion"] {
        assert!(!on_the_fly["results"][observable].is_null(), "{observable}");
        assert_close(
            &on_the_fly["results"][observable],
            &analysed["results"][0][observable],
            observable,
        );
    }
    let svg = s.get(&format!("/api/jobs/{analysis}/artifacts/order.svg"));
    assert!(svg.text().starts_with("<svg"));
    let table = String::from_utf8(s.artifact(&analysis, "thesis_comparison.csv")).unwrap();
    assert!(
        table.starts_with("quantity,unit,thesis_fs_150ns"),
        "{table}"
    );

    let job = s.wait_finished(&phosphorus, Duration::from_secs(300));
    assert_eq!(job["status"], "succeeded", "{job}");
    // A trajectory of the phosphorus atoms only: what needs P is computed (the same thickness:
    // each leaflet's mean P z does not depend on where the centre is), the rest is skipped.
    let partial = s.submit(&format!(
        r#"{{"kind": "membrane.analyze", "sources": [{{"job": "{phosphorus}"}}]}}"#
    ));
    let job = s.wait_finished(&partial, Duration::from_secs(120));
    assert_eq!(job["status"], "succeeded", "{job}");
    let only_p = &job["summary"]["sources"][0];
    assert_eq!(
        only_p["stored_atoms"], "128 of the structure's 37001 atoms",
        "{only_p}"
    );
    let p_thickness = only_p["thickness_nm"]["mean"].as_f64().unwrap();
    assert!((p_thickness - thickness).abs() < 1e-4, "{only_p}");
    let skipped = only_p["skipped"].to_string();
    assert!(
        skipped.contains("order parameter") && skipped.contains("water dipole"),
        "{skipped}"
    );
    assert_eq!(
        s.get(&format!("/api/jobs/{partial}/artifacts/order.svg"))
            .status,
        404
    );
    // Its pressure profiles in the membrane frame (Fig. 3.12), σ beside the thesis's 8.6.
    for artifact in [
        "pressure_profile.svg",
        "surface_tension_running.svg",
        "surface_tension_series.svg",
    ] {
        assert_eq!(
            s.get(&format!("/api/jobs/{partial}/artifacts/{artifact}"))
                .status,
            200,
            "{artifact}"
        );
    }
    let profile = String::from_utf8(s.artifact(&partial, "pressure_profile.csv")).unwrap();
    let z: Vec<f64> = profile
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(
        z.windows(2).all(|w| w[0] < w[1]) && z[0] < -4.4 && *z.last().unwrap() > 4.4,
        "{profile}"
    );
    let tension = job["summary"]["thesis_comparison"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| {
            r["quantity"] == "surface tension, whole box (Eq. 3.5; spread: block-averaged SE)"
        })
        .cloned()
        .unwrap_or_default();
    assert!(
        tension["measured"].is_f64() && tension["thesis_fs_150ns"] == 8.6,
        "{tension}"
    );

    let r = s.post(
        "/api/jobs",
        r#"{"kind": "membrane.analyze", "sources": [{"job": "00000000-0000-4000-8000-000000000000"}]}"#,
    );
    assert_eq!(r.problem(422)["field"], "sources[0].job");
    let r = s.post(
        "/api/jobs",
        &format!(r#"{{"kind": "membrane.analyze", "sources": [{{"job": "{all}"}}], "stride": 0}}"#),
    );
    assert_eq!(r.problem(422)["field"], "stride");
    let r = s.post(
        "/api/jobs",
        &format!(r#"{{"kind": "membrane.analyze", "sources": [{{"job": "{all}"}}], "water_layers": {{"exclude": [{{"name": "pore", "from_nm": -4, "to_nm": -2, "pore_radius_nm": 0.6}}]}}}}"#),
    );
    assert_eq!(r.problem(422)["field"], "water_layers.exclude[0]");
    let r = s.post(
        "/api/jobs",
        r#"{"kind": "membrane.analyze", "sources": []}"#,
    );
    assert_eq!(r.problem(422)["field"], "sources");
    let r = s.post(
        "/api/jobs",
        &format!(r#"{{"kind": "membrane.analyze", "sources": [{{"job": "{all}", "trajectory": "{trajectory}"}}]}}"#),
    );
    assert_eq!(r.problem(422)["field"], "sources[0]");
    let r = s.post(
        "/api/jobs",
        r#"{"kind": "membrane.analyze", "sources": [{"trajectory": "00000000-0000-4000-8000-000000000000"}]}"#,
    );
    assert_eq!(r.problem(422)["field"], "sources[0].trajectory");

    // Uploads that do not match: the atom count, a cut file, no box anywhere, bad parameters.
    let water = upload_structure(
        &s,
        &repo_file("engine/md/data/structures/water_box.pdb"),
        "pdb",
    );
    let r = s.upload(
        &format!("/api/trajectories?structure={water}&format=dcd"),
        &dcd,
    );
    let p = r.problem(422);
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("37001 atoms per frame")
            && p["detail"].as_str().unwrap().contains("3471"),
        "{p}"
    );
    let bytes = std::fs::read(&dcd).unwrap();
    let cut = dir_files.path().join("cut.dcd");
    std::fs::write(&cut, &bytes[..bytes.len() - 1000]).unwrap();
    let r = s.upload(
        &format!("/api/trajectories?structure={pdb}&format=dcd"),
        &cut,
    );
    let p = r.problem(422);
    assert!(
        p["detail"].as_str().unwrap().contains("frame 4")
            && p["detail"].as_str().unwrap().contains("truncated"),
        "{p}"
    );
    let r = s.upload(
        &format!("/api/trajectories?structure={pdb}&format=xyz"),
        &dcd,
    );
    assert_eq!(r.problem(422)["field"], "format");
    let r = s.upload("/api/trajectories?format=dcd", &dcd);
    assert_eq!(r.problem(422)["field"], "structure");
    assert_eq!(s.get("/api/trajectories").json()["total"], 1);

    // A GRO topology with a GROMACS XTC of its 648 atoms.
    let data = repo_file("engine/traj/tests/data");
    let gro = upload_structure(&s, &data.join("water216.gro"), "gro");
    let r = s.upload(
        &format!("/api/trajectories?structure={gro}&format=xtc"),
        &data.join("water216.xtc"),
    );
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(
        (&r.json()["frames"], &r.json()["last_time_ps"]),
        (&3.into(), &4.0.into())
    );
    // The topology stays while a trajectory needs it; the trajectory can go.
    assert_eq!(s.delete(&format!("/api/structures/{gro}")).status, 409);
    let xtc = r.json()["id"].as_str().unwrap().to_string();
    assert_eq!(s.delete(&format!("/api/trajectories/{xtc}")).status, 204);
    assert_eq!(s.delete(&format!("/api/structures/{gro}")).status, 204);
    assert_eq!(s.get(&format!("/api/trajectories/{xtc}")).status, 404);

    // The first analysis again, checkpointed after every frame, the server killed in the
    // middle of its pass: the restarted server resumes it and it ends with the results of the
    // uninterrupted pass, to the bit.
    let again = s.submit(&analysis_spec.replace(
        r#""kind": "membrane.analyze","#,
        r#""kind": "membrane.analyze", "checkpoint_interval_s": 0,"#,
    ));
    s.wait_checkpoint(&again);
    s.kill();
    let s = Server::start(dir.path());
    let job = s.wait_finished(&again, Duration::from_secs(300));
    assert_eq!(job["status"], "succeeded", "{job}");
    assert!(
        job["summary"]["resumed_at"].is_object(),
        "the pass did not resume from its checkpoint: {}",
        job["summary"]
    );
    let resumed: Value = serde_json::from_slice(&s.artifact(&again, "results.json")).unwrap();
    assert!(
        resumed["results"] == analysed["results"],
        "the resumed analysis differs from the uninterrupted one"
    );
}

/// An md.run with on-the-fly observables and no trajectory, killed after a checkpoint and
/// resumed by the restarted server, ends with the observables of the uninterrupted run, to the
/// bit: every accumulator is in the checkpoint.
#[test]
fn on_the_fly_observables_resume_after_kill_to_the_same_results() {
    let spec = format!(
        r#"{{"kind": "md.run", "structure": {{"preset": "fs-bilayer"}}, "duration_ps": 0.08, "report_interval_ps": 0.004, "trajectory": {{"interval_ps": 0}}, "checkpoint_interval_s": 1, "observables": {ON_THE_FLY}}}"#
    );
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, &spec).unwrap();
    let (straight, _) = run_cli(&spec_path, &dir.path().join("out"), &dir.path().join("var"));
    assert_eq!(straight["observables"]["frames"], 21, "{straight}");
    let results = |bytes: &[u8]| {
        let mut v: Value = serde_json::from_slice(bytes).unwrap();
        v["results"]["origin"] = Value::Null;
        v
    };
    let expected = results(&std::fs::read(dir.path().join("out/observables.json")).unwrap());

    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(&dir.path().join("server"), &opts);
    let id = s.submit(&spec);
    s.wait_checkpoint(&id);
    let (s, summary) = s.kill_and_resume(&id, &opts);
    assert_eq!(summary["observables"]["frames"], 21, "{summary}");
    assert!(
        results(&s.artifact(&id, "observables.json")) == expected,
        "the resumed run's observables differ from the uninterrupted run's"
    );
    s.assert_artifacts(&id, &["density.svg", "order.svg", "water_residency.svg"]);
    // A field the observables do not have is a 422 naming it.
    let r = s.post(
        "/api/jobs",
        &spec.replace(
            r#""interval_ps": 0.004,"#,
            r#""interval_ps": 0.004, "bin_nm": 1,"#,
        ),
    );
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(r.text().contains("observables.bin_nm"), "{}", r.text());
}

/// An md.run under a barostat is analysed from its DCD, which records each frame's box: the
/// area per lipid follows the box the run's series reports.
#[test]
fn a_run_under_a_barostat_is_analysed_with_the_box_of_each_frame() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let run = s.submit(
        r#"{"kind": "md.run", "structure": {"preset": "fs-bilayer"}, "duration_ps": 0.04,
            "report_interval_ps": 0.01, "trajectory": {"interval_ps": 0.01},
            "constraints": {"hydrogen_bonds": true},
            "integrator": {"time_step_fs": 2.0, "short_range_every": 1, "long_range_every": 1},
            "barostat": {"pressure_bar": 1.0, "coupling": "semi_isotropic", "interval_steps": 2}}"#,
    );
    let done = s.wait_finished(&run, Duration::from_secs(300));
    assert_eq!(done["status"], "succeeded", "{done}");
    let id = s.submit(&format!(
        r#"{{"kind": "membrane.analyze", "sources": [{{"job": "{run}"}}]}}"#
    ));
    let analysed = s.wait_finished(&id, Duration::from_secs(120));
    assert_eq!(analysed["status"], "succeeded", "{analysed}");
    let source = &analysed["summary"]["sources"][0];
    assert_eq!(source["frames"], 5);
    let apl = &source["area_per_lipid_nm2"];
    // The box of each frame: the lateral trials change the area, so the per-frame values vary
    // (an analysis with the structure's fixed box would give 0.600625 nm² with SD 0).
    assert!(apl["sd"].as_f64().unwrap() > 0.0, "{apl}");
    // The same area per lipid as the run's series at the frames' times (0, 10, …, 40 fs).
    let series = String::from_utf8(s.artifact(&run, "series.csv")).unwrap();
    let areas: Vec<f64> = (series.lines().skip(1))
        .map(|row| row.rsplit(',').next().unwrap().parse::<f64>().unwrap() / 100.0)
        .collect();
    assert_eq!(areas.len(), 5);
    let mean = areas.iter().sum::<f64>() / 5.0;
    let measured = apl["mean"].as_f64().unwrap();
    assert!(
        (measured - mean).abs() < 1e-6,
        "{measured} against the series' {mean}"
    );
}
