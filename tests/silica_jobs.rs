//! `silica.anneal` through the real server: the small preset end to end (series, checks, the
//! annealed box and the cleaved slab, which uploads as a structure), a kill -9 after a
//! checkpoint that resumes to the bits of an uninterrupted `cpdmd run`, and bad specs answered
//! 422 naming their field.

mod common;

use std::time::Duration;

use common::*;
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::pdb::PdbStructure;
use serde_json::{Value, json};

fn csv_rows(bytes: &[u8]) -> (String, Vec<Vec<f64>>) {
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

#[test]
fn the_small_preset_anneals_tetrahedral_silica_and_a_slab_that_uploads() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let preset = s.get("/api/presets/silica-anneal-small").json();
    let started = std::time::Instant::now();
    let id = s.submit(&preset["spec"].to_string());
    let done = s.wait_finished(&id, Duration::from_secs(400));
    assert_eq!(done["status"], "succeeded", "{done}");
    let summary = &done["summary"];
    let c = &summary["checks"];
    println!(
        "{} atoms, {} steps in {:.1} s ({:.1} s with the server); checks {c:#}; slab {:#}",
        summary["atoms"],
        summary["steps"],
        summary["wall_seconds"].as_f64().unwrap(),
        started.elapsed().as_secs_f64(),
        summary["slab"]
    );
    assert_eq!(summary["atoms"], 327);
    assert_eq!(summary["steps"], 7000);
    let peak = c["si_o_first_peak_angstrom"].as_f64().unwrap();
    assert!((1.55..1.70).contains(&peak), "Si–O peak {peak} Å");
    let fourfold = c["fraction_fourfold_silicon"].as_f64().unwrap();
    assert!(fourfold > 0.75, "fourfold Si {fourfold}");
    let o_si_o = c["o_si_o_mean_deg"].as_f64().unwrap();
    assert!((104.0..115.0).contains(&o_si_o), "O–Si–O {o_si_o}°");
    let density = c["density_outside_pore_g_cm3"].as_f64().unwrap();
    assert!((1.9..2.7).contains(&density), "density {density}");
    assert!(c["pore_free_radius_angstrom"].as_f64().unwrap() > 2.0);
    let last_stage = &summary["stages"][3];
    assert_eq!(last_stage["temperature_K"], 300.0);
    let t = last_stage["second_half_mean_temperature_K"]
        .as_f64()
        .unwrap();
    assert!((200.0..450.0).contains(&t), "{t} K");

    let (header, rows) = csv_rows(&s.artifact(&id, "series.csv"));
    assert!(header.starts_with("time_ps,target_temperature_K,temperature_K"));
    assert_eq!(rows.len(), 141, "a row every 0.05 ps of 7 ps, and t = 0");
    assert!(rows.iter().flatten().all(|x| x.is_finite()));
    let (_, rdf) = csv_rows(&s.artifact(&id, "si_o_rdf.csv"));
    assert!(rdf.iter().any(|r| r[1] > 5.0), "a sharp first Si–O peak");
    let (_, angles) = csv_rows(&s.artifact(&id, "angles.csv"));
    let total: f64 = angles.iter().map(|r| r[1]).sum();
    assert!((total - 1.0).abs() < 1e-9, "{total}");
    for svg in [
        "temperature.svg",
        "energy.svg",
        "si_o_rdf.svg",
        "o_si_o_angles.svg",
        "si_o_si_angles.svg",
    ] {
        assert!(
            String::from_utf8(s.artifact(&id, svg))
                .unwrap()
                .contains("<svg")
        );
    }

    // The annealed box and the slab read back; the slab is neutral SiO₂ whose every residue
    // is a WCA silica template.
    let annealed =
        PdbStructure::parse(&String::from_utf8(s.artifact(&id, "annealed.pdb")).unwrap()).unwrap();
    assert_eq!(annealed.atoms.len(), 327);
    let slab_pdb = s.artifact(&id, "slab.pdb");
    let slab = PdbStructure::parse(&String::from_utf8(slab_pdb.clone()).unwrap()).unwrap();
    assert_eq!(json!(slab.atoms.len()), summary["slab"]["atoms"]);
    assert_eq!(json!(slab.bonds.len()), summary["slab"]["si_o_bonds"]);
    let system = build_system(
        &slab,
        &ForceField::charmm36_dmpc_tip3p_wca_silica(),
        &BuildOptions::default(),
    )
    .unwrap();
    assert!(system.charges_e.iter().sum::<f64>().abs() < 1e-9);

    // Uploaded as a structure it is a PDB of its atoms and box: plain CHARMM36 has no silica
    // templates, CHARMM36 with the WCA silica runs on it (a cutoff the small box allows).
    let path = dir.path().join("slab.pdb");
    std::fs::write(&path, &slab_pdb).unwrap();
    let uploaded = s.upload("/api/structures?format=pdb&name=slab", &path);
    assert_eq!(uploaded.status, 201, "{}", uploaded.text());
    let structure = uploaded.json();
    assert_eq!(json!(slab.atoms.len()), structure["atoms"]);
    let energy = s.submit(
        &json!({"kind": "md.energy", "structure": {"upload": structure["id"]}}).to_string(),
    );
    let energy = s.wait_finished(&energy, Duration::from_secs(60));
    assert_eq!(energy["status"], "failed", "{energy}");
    assert!(
        energy["error"].as_str().unwrap().contains("SI"),
        "{}",
        energy["error"]
    );
    let energy = s.submit(
        &json!({"kind": "md.energy", "structure": {"upload": structure["id"]},
                "parameters": {"force_field": "charmm36-wca-silica"},
                "nonbonded": {"cutoff_angstrom": 6.0, "switch_angstrom": 5.0,
                              "pair_buffer_angstrom": 0.5}})
        .to_string(),
    );
    let energy = s.wait_finished(&energy, Duration::from_secs(60));
    assert_eq!(energy["status"], "succeeded", "{energy}");
    let total = energy["summary"]["total_kJ_mol"].clone();
    println!("md.energy on the uploaded slab with WCA silica: {total}");
}

/// A short anneal of 219 atoms: 1.6 ps, a row every 10 fs, a checkpoint every second.
fn short_anneal() -> Value {
    json!({"kind": "silica.anneal", "box_angstrom": [16.0, 16.0, 16.0], "seed": 7,
           "stages": [{"temperature_k": 7000.0, "duration_ps": 2.0},
                      {"temperature_k": 300.0, "duration_ps": 2.0}],
           "pore": {"grid_radius_angstrom": 1.0},
           "slab_thickness_angstrom": 6.0, "slab_vacuum_angstrom": 10.0,
           "report_interval_ps": 0.01, "checkpoint_interval_s": 1.0})
}

#[test]
fn an_anneal_killed_after_a_checkpoint_resumes_to_the_same_bits() {
    let spec = short_anneal();
    let dir = temp_dir();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let out = dir.path().join("out");
    let (straight, _) = run_cli(&spec_path, &out, &dir.path().join("var"));
    let opts = Options {
        workers: 1,
        ..Options::default()
    };
    let s = Server::start_with(&dir.path().join("server"), &opts);
    let id = s.submit(&spec.to_string());
    s.wait_checkpoint(&id);
    let (s, summary) = s.kill_and_resume(&id, &opts);
    println!(
        "resumed from step {} of {}",
        summary["resumed_from_step"], summary["total_steps"]
    );
    for key in ["checks", "stages", "slab"] {
        assert_eq!(summary[key], straight[key], "{key} differs");
    }
    for name in [
        "series.csv",
        "annealed.pdb",
        "slab.pdb",
        "si_o_rdf.csv",
        "angles.csv",
    ] {
        assert!(
            s.artifact(&id, name) == std::fs::read(out.join(name)).unwrap(),
            "{name} differs from the uninterrupted run's"
        );
    }
}

#[test]
fn bad_specs_are_422_naming_the_field() {
    let dir = temp_dir();
    let s = Server::start_with(
        dir.path(),
        &Options {
            extra: &["--max-job-size", "1"],
            ..Options::default()
        },
    );
    let stage = |t: f64, ps: f64| json!([{"temperature_k": t, "duration_ps": ps}]);
    for (change, field) in [
        (
            json!({"box_angstrom": [5.0, 62.0, 60.0]}),
            "box_angstrom[0]",
        ),
        (json!({"stages": []}), "stages"),
        (
            json!({"stages": stage(7000.0, 0.0005)}),
            "stages[0].duration_ps",
        ),
        (
            json!({"stages": stage(7000.0, 1.0005)}),
            "stages[0].duration_ps",
        ),
        (
            json!({"stages": stage(-1.0, 1.0)}),
            "stages[0].temperature_k",
        ),
        (json!({"time_step_fs": 10.0}), "time_step_fs"),
        (json!({"friction_per_ps": -1.0}), "friction_per_ps"),
        (
            json!({"pore": {"grid_spacing_angstrom": 0.0}}),
            "pore.grid_spacing_angstrom",
        ),
        (
            json!({"pore": {"grid_radius_angstrom": 30.0}}),
            "pore.grid_radius_angstrom",
        ),
        (
            json!({"slab_thickness_angstrom": 100.0}),
            "slab_thickness_angstrom",
        ),
        (
            json!({"slab_vacuum_angstrom": -1.0}),
            "slab_vacuum_angstrom",
        ),
        (json!({"report_interval_ps": 0.00015}), "report_interval_ps"),
        (
            json!({"checkpoint_interval_s": 0.0}),
            "checkpoint_interval_s",
        ),
        (json!({"seed": -1}), "seed"),
        // The thesis's 14,247 atoms × 140,000 steps are 2 × 1e9 atom-steps.
        (json!({}), "stages"),
    ] {
        let mut spec = json!({"kind": "silica.anneal"});
        for (k, v) in change.as_object().unwrap() {
            spec[k] = v.clone();
        }
        let p = s.post("/api/jobs", &spec.to_string()).problem(422);
        assert_eq!(p["field"], field, "{spec}: {p}");
    }
}

/// 4 fs steps at 20,000 K: the job fails within a few steps naming the step, the atom and the
/// cause, keeping the series and results.json but writing no structure.
#[test]
fn a_blow_up_fails_the_job_naming_step_atom_and_cause() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let id = s.submit(
        &json!({"kind": "silica.anneal", "box_angstrom": [16.0, 16.0, 16.0], "seed": 3,
                "time_step_fs": 4.0, "stages": [{"temperature_k": 20000.0, "duration_ps": 2.0}],
                "pore": null, "slab_thickness_angstrom": 6.0, "report_interval_ps": 0.04})
        .to_string(),
    );
    let done = s.wait_finished(&id, Duration::from_secs(60));
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap();
    println!("{error}");
    assert!(error.starts_with("blow-up at step "), "{error}");
    assert!(
        error.contains("(O)") || error.contains("(Si)"),
        "names the atom: {error}"
    );
    assert!(error.contains("the largest term on it"), "{error}");
    s.assert_artifacts(&id, &["series.csv", "temperature.svg", "results.json"]);
    let listed = s.get(&format!("/api/jobs/{id}/artifacts")).text();
    assert!(!listed.contains("slab.pdb"), "{listed}");
}
