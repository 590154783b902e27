//! md.run's constant force on a dynamic selection (the steered drain of thesis section 3.3.3)
//! through the real server: the water oxygens of the slab below 10 Å (wrapped into the box),
//! pushed down with 0.4 kcal/mol/Å and chosen anew every 0.014 ps, with a `cylinder` of
//! restrained waters; series.csv counts the atoms pushed and entered; a run killed with -9
//! after a checkpoint resumes to the bytes of an uninterrupted `cpdmd run`; bad intervals are
//! 422s naming `forces[i].reselect_interval_ps`.

mod common;

use common::*;
use serde_json::{Value, json};

/// The slab the drain pushes: its water oxygens wrapped into [0, 32.6 Å).
const SLAB: &str = "water and name O and z < 10";

/// 1 ps of the water box at 2 fs (500 steps, a choice every 7: checkpoints, taken at the
/// multiples of the 10-step poll, fall between choices): long enough to checkpoint every second.
fn drain_run() -> Value {
    json!({"kind": "md.run", "structure": {"preset": "water-box"},
           "integrator": {"time_step_fs": 2.0, "short_range_every": 1, "long_range_every": 1, "seed": 7},
           "duration_ps": 1.0, "report_interval_ps": 0.02,
           "trajectory": {"interval_ps": 0.1},
           "restraints": [{"selection": "same residue as (water and name O and cylinder 0 0 4)"}],
           "forces": [
               {"selection": "name H1 and index 0-30", "force_kcal_mol_angstrom": [0.1, 0.0, 0.0]},
               {"selection": SLAB, "force_kcal_mol_angstrom": [0.0, 0.0, -0.4],
                "reselect_interval_ps": 0.014}],
           "checkpoint_interval_s": 1})
}

/// The series' header and rows.
fn series(csv: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let header = csv.lines().next().unwrap().split(',').map(String::from);
    let rows = (csv.lines().skip(1))
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header.collect(), rows)
}

#[test]
fn a_drain_counts_its_atoms_and_resumes_after_kill_to_the_same_bits() {
    let spec = drain_run();
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let out = dir.path().join("out");
    let (straight, _) = run_cli(&spec_path, &out, &dir.path().join("var"));
    let csv = std::fs::read_to_string(out.join("series.csv")).unwrap();
    let (header, rows) = series(&csv);
    // Only the dynamic force (index 1) has count columns, after the box's.
    assert_eq!(
        header[header.len() - 2..],
        ["forces[1]_atoms", "forces[1]_entered"]
    );
    let (atoms, entered) = (header.len() - 2, header.len() - 1);
    assert_eq!(rows.len(), 51);
    let first = rows[0][atoms];
    assert!(
        (200.0..500.0).contains(&first),
        "{first} oxygens in the slab"
    );
    assert_eq!(rows[0][entered], first);
    for pair in rows.windows(2) {
        assert!(pair[1][entered] >= pair[0][entered], "entered never falls");
    }
    for row in &rows {
        assert!(row[entered] >= row[atoms]);
    }
    let last = rows.last().unwrap();
    assert!(last[entered] > first, "waters came in: {}", last[entered]);
    assert!(
        rows.iter().any(|r| r[atoms] != first),
        "the count follows the slab"
    );
    let drain = &straight["dynamic_forces"][0];
    assert_eq!(drain["force"], 1, "{drain}");
    assert_eq!(drain["atoms"].as_f64().unwrap(), last[atoms]);
    assert_eq!(drain["entered"].as_f64().unwrap(), last[entered]);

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
    assert_eq!(summary["dynamic_forces"], straight["dynamic_forces"]);
    for name in ["series.csv", "final_state.json", "trajectory.dcd"] {
        assert!(
            s.artifact(&id, name) == std::fs::read(out.join(name)).unwrap(),
            "{name} differs from the uninterrupted run's"
        );
    }
}

#[test]
fn bad_reselect_intervals_name_the_field() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let run = |kind: &str, force: Value| {
        json!({"kind": kind, "structure": {"preset": "water-box"}, "duration_ps": 1.0,
               "forces": [{"selection": "water", "force_kcal_mol_angstrom": [0, 0, 1]}, force]})
    };
    let drain = |interval: Value| {
        json!({"selection": SLAB, "force_kcal_mol_angstrom": [0, 0, -0.4],
               "reselect_interval_ps": interval})
    };
    for (spec, field) in [
        (
            run("md.run", drain(json!(0))),
            "forces[1].reselect_interval_ps",
        ),
        (
            run("md.run", drain(json!(-0.1))),
            "forces[1].reselect_interval_ps",
        ),
        (
            run("md.run", drain(json!(0.0015))),
            "forces[1].reselect_interval_ps",
        ),
        (
            run("md.run", drain(json!("often"))),
            "forces[1].reselect_interval_ps",
        ),
        (
            run("md.export", drain(json!(0.1))),
            "forces[1].reselect_interval_ps",
        ),
        (
            run(
                "md.run",
                json!({"selection": "cylinder 0 0 -4", "force_kcal_mol_angstrom": [0, 0, -0.4],
                       "reselect_interval_ps": 0.1}),
            ),
            "forces[1].selection",
        ),
    ] {
        let r = s.post("/api/jobs", &spec.to_string());
        let problem = r.problem(422);
        assert!(
            problem["field"].as_str().unwrap_or("").starts_with(field),
            "{spec}: {problem}"
        );
        println!("{field}: {}", problem["detail"]);
    }
}
