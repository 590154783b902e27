//! md.run's `segments` through the real server, on the water box: a free part, the slab's
//! waters restrained where they are when it starts, then the slab drained by a force on a
//! dynamic selection, as one run (the thesis's history as one job). series.csv gains the
//! `segment` column and the drain's counts; the summary lists the segments; the restraint
//! refers to the positions of its first step (the row there is the free run's, bit for bit);
//! a run killed with -9 inside the second segment resumes to the bytes of an uninterrupted
//! `cpdmd run`; a selection empty at its segment's start fails the job naming the segment;
//! bad segments are 422s naming the field.

mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::{Value, json};

/// The slab: the water oxygens below 10 Å, wrapped into [0, 32.6 Å).
const SLAB: &str = "water and name O and z < 10";

fn water_box(segments: Value) -> Value {
    json!({"kind": "md.run", "structure": {"preset": "water-box"},
           "integrator": {"time_step_fs": 2.0, "short_range_every": 1, "long_range_every": 2, "seed": 11},
           "report_interval_ps": 0.02,
           "trajectory": {"interval_ps": 0.1},
           "segments": segments,
           "checkpoint_interval_s": 1})
}

/// 0.1 ps free, 0.6 ps with the slab's waters restrained (long enough for a checkpoint
/// inside it), 0.3 ps of the drain, chosen every 0.01 ps: 500 steps of 2 fs.
fn history() -> Value {
    water_box(json!([
        {"label": "free", "duration_ps": 0.1},
        {"label": "restrained", "duration_ps": 0.6,
         "restraints": [{"selection": format!("same residue as ({SLAB})"), "k_kcal_mol_angstrom2": 5.0}]},
        {"label": "drain", "duration_ps": 0.3,
         "forces": [{"selection": SLAB, "force_kcal_mol_angstrom": [0.0, 0.0, -0.4],
                     "reselect_interval_ps": 0.01}]},
    ]))
}

fn series(csv: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let header = csv.lines().next().unwrap().split(',').map(String::from);
    let rows = (csv.lines().skip(1))
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header.collect(), rows)
}

fn run_alone(spec: &Value, dir: &std::path::Path) -> (Value, std::path::PathBuf) {
    std::fs::create_dir_all(dir).unwrap();
    let spec_path = dir.join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let out = dir.join("out");
    let (summary, _) = run_cli(&spec_path, &out, &dir.join("var"));
    (summary, out)
}

/// Waits for a checkpoint taken in segment `index` or later, and returns the segment it was
/// taken in.
fn wait_segment_checkpoint(s: &Server, id: &str, index: u64) -> u64 {
    let path = s.data.join("jobs").join(id).join(".checkpoint");
    let waited = Instant::now();
    loop {
        assert!(waited.elapsed() < Duration::from_secs(120), "no checkpoint");
        let taken = std::fs::read(&path).ok();
        let checkpoint = taken.and_then(|b| serde_json::from_slice::<Value>(&b).ok());
        let at = checkpoint.and_then(|c| c["state"]["segments"]["index"].as_u64());
        if let Some(at) = at.filter(|&at| at >= index) {
            return at;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn segments_run_as_one_and_resume_after_kill_inside_the_second() {
    let spec = history();
    let dir = temp_dir();
    let (straight, out) = run_alone(&spec, &dir.path().join("straight"));
    let csv = std::fs::read_to_string(out.join("series.csv")).unwrap();
    let (header, rows) = series(&csv);
    let n = header.len();
    assert_eq!(
        header[n - 3..],
        [
            "segments[2].forces[0]_atoms",
            "segments[2].forces[0]_entered",
            "segment"
        ]
    );
    assert_eq!(rows.len(), 51);
    // Rows every 10 steps: segment 1 from step 50 (t = 0.1 ps), segment 2 from step 350.
    for (k, row) in rows.iter().enumerate() {
        let segment = match k {
            0..5 => 0.0,
            5..35 => 1.0,
            _ => 2.0,
        };
        assert_eq!(row[n - 1], segment, "row {k}");
        assert_eq!(row[n - 3].is_nan(), segment != 2.0, "row {k}");
    }
    let drained = rows[35][n - 3];
    assert!((200.0..500.0).contains(&drained), "{drained}");
    assert!(rows.last().unwrap()[n - 2] >= drained);

    let segments = &straight["segments"];
    assert_eq!(segments.as_array().unwrap().len(), 3, "{segments}");
    let steps = |k: usize| {
        let g = &segments[k];
        [&g["first_step"], &g["last_step"]].map(|v| v.as_u64().unwrap())
    };
    assert_eq!(
        [steps(0), steps(1), steps(2)],
        [[0, 49], [50, 349], [350, 499]]
    );
    assert_eq!(segments[1]["label"], "restrained");
    assert_eq!(segments[1]["start_ps"], 0.1);
    assert_eq!(segments[2]["end_ps"], 1.0);
    let restrained = segments[1]["restrained_atoms"].as_u64().unwrap();
    assert!(restrained > 600 && restrained % 3 == 0, "{restrained}");
    assert_eq!(segments[0]["restrained_atoms"], 0);
    assert_eq!(segments[2]["pushed_atoms"].as_f64().unwrap(), drained);
    assert_eq!(straight["dynamic_forces"][0]["selection"], SLAB);

    // The restraint refers to the positions of its first step: there it adds nothing, and the
    // row is that of a free run's last, bit for bit.
    let free = json!({"kind": "md.run", "structure": {"preset": "water-box"},
        "integrator": spec["integrator"], "report_interval_ps": 0.02,
        "trajectory": {"interval_ps": 0.0}, "duration_ps": 0.1});
    let (_, free_out) = run_alone(&free, &dir.path().join("free"));
    let (_, free_rows) = series(&std::fs::read_to_string(free_out.join("series.csv")).unwrap());
    let at_start = free_rows.last().unwrap();
    let bits = |row: &[f64]| row[..15].iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&rows[5]), bits(at_start));
    assert_ne!(rows[6][1], free_rows[0][1]);

    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(&dir.path().join("server"), &opts);
    let id = s.submit(&spec.to_string());
    let killed_in = wait_segment_checkpoint(&s, &id, 1);
    println!("killed after a checkpoint in segment {killed_in}");
    let (s, summary) = s.kill_and_resume(&id, &opts);
    println!("resumed from step {}", summary["resumed_from_step"]);
    assert_eq!(summary["final"], straight["final"], "resumed run differs");
    assert_eq!(summary["segments"], straight["segments"]);
    assert_eq!(summary["dynamic_forces"], straight["dynamic_forces"]);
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
fn a_segment_selecting_nothing_at_its_start_fails_naming_it() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let spec = water_box(json!([
        {"label": "free", "duration_ps": 0.02},
        {"label": "above", "duration_ps": 0.02,
         "restraints": [{"selection": "water and z > 100"}]},
    ]));
    let id = s.submit(&spec.to_string());
    let job = s.wait_finished(&id, Duration::from_secs(120));
    assert_eq!(job["status"], "failed", "{job}");
    let error = job["error"].as_str().unwrap();
    assert!(error.contains("segment 1 (\"above\")"), "{error}");
    assert!(
        error.contains("segments[1].restraints[0].selection"),
        "{error}"
    );
}

#[test]
fn bad_segments_name_the_field() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let segment = |label: &str, duration: f64| json!({"label": label, "duration_ps": duration});
    let with = |kind: &str, mut spec: Value, field: &str, value: Value| {
        spec["kind"] = json!(kind);
        spec[field] = value;
        spec
    };
    let two = water_box(json!([segment("a", 0.1), segment("b", 0.1)]));
    let mut specs = vec![
        (water_box(json!([])), "segments"),
        (
            water_box(json!(
                (0..17)
                    .map(|i| segment(&i.to_string(), 0.1))
                    .collect::<Vec<_>>()
            )),
            "segments",
        ),
        (water_box(json!([segment(" ", 0.1)])), "segments[0].label"),
        (
            water_box(json!([segment("a", 0.1), segment("a", 0.1)])),
            "segments[1].label",
        ),
        // 1.5 steps; then one step, not a whole PME interval of 2.
        (
            water_box(json!([segment("a", 0.003)])),
            "segments[0].duration_ps",
        ),
        (
            water_box(json!([segment("a", 0.1), segment("b", 0.002)])),
            "segments[1].duration_ps",
        ),
        (
            water_box(json!([segment("a", -0.1)])),
            "segments[0].duration_ps",
        ),
        (
            with("md.run", two.clone(), "duration_ps", json!(0.3)),
            "duration_ps",
        ),
        (
            with(
                "md.run",
                two.clone(),
                "restraints",
                json!([{"selection": "water"}]),
            ),
            "restraints",
        ),
        (
            water_box(json!([segment("a", 0.1),
                {"label": "b", "duration_ps": 0.1, "restraints": [{"selection": "z <"}]}])),
            "segments[1].restraints[0].selection",
        ),
        (
            water_box(json!([{"label": "a", "duration_ps": 0.1,
                "forces": [{"selection": SLAB, "force_kcal_mol_angstrom": [0, 0, 1],
                            "reselect_interval_ps": 0.003}]}])),
            "segments[0].forces[0].reselect_interval_ps",
        ),
        (
            with("md.export", two.clone(), "kind", json!("md.export")),
            "segments",
        ),
    ];
    let mut no_duration = two;
    no_duration.as_object_mut().unwrap().remove("segments");
    specs.push((no_duration, "duration_ps"));
    for (spec, field) in specs {
        let r = s.post("/api/jobs", &spec.to_string());
        let problem = r.problem(422);
        assert_eq!(problem["field"], field, "{spec}: {problem}");
        println!("{field}: {}", problem["detail"]);
    }
    // The sum given as well is accepted.
    let both = with(
        "md.run",
        water_box(json!([segment("a", 0.1), segment("b", 0.1)])),
        "duration_ps",
        json!(0.2),
    );
    assert_eq!(s.post("/api/jobs", &both.to_string()).status, 202);
}
