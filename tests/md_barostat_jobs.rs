//! md.run's `barostat` through the real server: a semi-isotropic run of the water box killed
//! with -9 after a checkpoint resumes to the bytes of an uninterrupted `cpdmd run` (series with
//! the box columns, final state with the box and the barostat's counters, DCD with the box of
//! every frame), and bad barostat specs are 422s naming `barostat.<field>`.

mod common;

use common::*;
use serde_json::{Value, json};

/// 1 ps of the water box at 2 fs under semi-isotropic coupling, a trial every 5 steps (100
/// trials): long enough to checkpoint every second.
fn npt_water_run() -> Value {
    json!({"kind": "md.run", "structure": {"preset": "water-box"},
           "integrator": {"time_step_fs": 2.0, "short_range_every": 1, "long_range_every": 1, "seed": 3},
           "duration_ps": 1.0, "report_interval_ps": 0.02,
           "trajectory": {"interval_ps": 0.1},
           "barostat": {"pressure_bar": 1.0, "coupling": "semi_isotropic", "interval_steps": 5},
           "checkpoint_interval_s": 1})
}

#[test]
fn an_npt_run_resumes_after_kill_to_the_same_bits() {
    let spec = npt_water_run();
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let out = dir.path().join("out");
    let (straight, _) = run_cli(&spec_path, &out, &dir.path().join("var"));
    let barostat = &straight["barostat"];
    let trials = &barostat["trials"];
    assert_eq!(
        trials["lateral"].as_u64().unwrap() + trials["normal"].as_u64().unwrap(),
        100,
        "{barostat}"
    );
    assert!(
        barostat["accepted"]["lateral"].as_u64().unwrap() > 0,
        "{barostat}"
    );
    // The box columns follow the barostat: x = y throughout, z on its own.
    let csv = std::fs::read_to_string(out.join("series.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|&h| h == name).unwrap();
    let (x, y, z) = (column("box_x_nm"), column("box_y_nm"), column("box_z_nm"));
    let rows: Vec<Vec<f64>> = (csv.lines().skip(1))
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.iter().all(|r| r[x] == r[y]), "x = y");
    let last = rows.last().unwrap();
    assert_ne!(last[x], rows[0][x], "the lateral box moved");
    assert_ne!(last[z], last[x], "z moved on its own");
    let density = last[column("density_g_cm3")];
    assert!((0.9..1.1).contains(&density), "density {density}");
    let state: Value =
        serde_json::from_slice(&std::fs::read(out.join("final_state.json")).unwrap()).unwrap();
    assert_eq!(state["box_nm"][0].as_f64().unwrap(), last[x]);
    assert_eq!(
        state["barostat"]["attempted"],
        json!([0, trials["lateral"], trials["normal"]])
    );
    assert!(out.join("box.svg").exists());

    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(&dir.path().join("server"), &opts);
    let id = s.submit(&spec.to_string());
    s.wait_checkpoint(&id);
    let (s, summary) = s.kill_and_resume(&id, &opts);
    println!("resumed from step {}", summary["resumed_from_step"]);
    assert_eq!(summary["final"], straight["final"], "resumed run differs");
    assert_eq!(summary["barostat"], straight["barostat"]);
    for name in [
        "series.csv",
        "final_state.json",
        "trajectory.dcd",
        "trajectory.mcap",
    ] {
        assert!(
            s.artifact(&id, name) == std::fs::read(out.join(name)).unwrap(),
            "{name} differs from the uninterrupted run's"
        );
    }
}

#[test]
fn bad_barostat_specs_name_the_field() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let run = |barostat: Value, extra: Value| {
        let mut spec = json!({"kind": "md.run", "structure": {"preset": "water-box"},
                              "duration_ps": 1.0, "barostat": barostat});
        for (k, v) in extra.as_object().unwrap() {
            spec[k] = v.clone();
        }
        spec
    };
    let iso = |field: &str, value: Value| {
        let mut b = json!({"coupling": "isotropic"});
        b[field] = value;
        b
    };
    for (spec, field) in [
        (
            run(iso("pressure_bar", json!(1e6)), json!({})),
            "barostat.pressure_bar",
        ),
        (
            run(iso("interval_steps", json!(0)), json!({})),
            "barostat.interval_steps",
        ),
        (
            run(json!({"coupling": "anisotropic"}), json!({})),
            "barostat.coupling",
        ),
        (run(json!({"pressure_bar": 1.0}), json!({})), "barostat"),
        (
            run(iso("surface_tension_bar_nm", json!(10.0)), json!({})),
            "barostat.surface_tension_bar_nm",
        ),
        (
            run(iso("piston_period_ps", json!(1.0)), json!({})),
            "barostat.piston_period_ps",
        ),
        (
            run(
                json!({"coupling": "semi_isotropic"}),
                json!({"integrator": {"scheme": "verlet"}}),
            ),
            "barostat",
        ),
        (
            run(
                json!({"coupling": "semi_isotropic"}),
                json!({"pressure_profile": {"interval_ps": 0.1}}),
            ),
            "barostat",
        ),
    ] {
        let r = s.post("/api/jobs", &spec.to_string());
        let problem = r.problem(422);
        assert!(
            problem["field"].as_str().unwrap().starts_with(field),
            "{spec}: {problem}"
        );
        println!("{field}: {}", problem["detail"]);
    }
}
