//! `md.assemble` through the real server: the supported bilayer on the crystalline slab built,
//! minimised, run for a few steps and measured by membrane.analyze (z′ and the trapped water as
//! the observables read them); the hydrated slab evaluated by md.energy, built inline, and run
//! with its silica restrained and profiled by silica.hydration (Fig. 3.4); a z′ too small failing
//! with the atoms that clash; bad specs answered 422 naming their field.

mod common;

use std::time::Duration;

use common::*;
use serde_json::{Value, json};

fn succeeded(s: &Server, spec: Value, timeout_s: u64) -> (String, Value) {
    let id = s.submit(&spec.to_string());
    let done = s.wait_finished(&id, Duration::from_secs(timeout_s));
    assert_eq!(done["status"], "succeeded", "{spec}: {done}");
    (id, done["summary"].clone())
}

#[test]
fn a_supported_bilayer_is_built_at_its_separation_and_the_observables_measure_it() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let (built, summary) = succeeded(
        &s,
        json!({"kind": "md.assemble", "slab": {"preset": "beta-cristobalite"},
               "bilayer": {"preset": "fs-bilayer"}, "separation_angstrom": 13.9,
               "minimize": {"max_iterations": 20}}),
        300,
    );
    println!("{summary:#}");
    assert_eq!(summary["lipids"], 128);
    assert_eq!(summary["box_angstrom"], json!([62.0, 62.0, 122.0]));
    let waters = summary["waters"].as_u64().unwrap();
    let atoms = summary["atoms"].as_u64().unwrap();
    assert_eq!(
        atoms,
        15_104 + 3 * waters + summary["silica_atoms"].as_u64().unwrap()
    );
    assert_eq!(summary["minimisation"]["iterations"], 20);
    let after = summary["separation_after_minimisation_angstrom"]
        .as_f64()
        .unwrap();
    assert!(
        (after - 13.9).abs() < 0.5,
        "z' after minimisation {after} Å"
    );
    s.assert_declared_artifacts(&built);
    let pdb = String::from_utf8(s.artifact(&built, "assembled.pdb")).unwrap();
    assert!(pdb.starts_with("CRYST1   62.000   62.000  122.000"));

    // A few steps from it, every atom stored, then the membrane observables.
    let (run, _) = succeeded(
        &s,
        json!({"kind": "md.run", "structure": {"job": built},
               "parameters": {"force_field": "charmm36-wca-silica"},
               "duration_ps": 0.008, "report_interval_ps": 0.004,
               "trajectory": {"interval_ps": 0.004}}),
        300,
    );
    let (_, analysis) = succeeded(
        &s,
        json!({"kind": "membrane.analyze", "sources": [{"job": run, "label": "SP14 (crystalline)"}]}),
        300,
    );
    let substrate = &analysis["sources"][0]["substrate"];
    let measured = substrate["z_prime_nm"]["mean"].as_f64().unwrap() * 10.0;
    println!("membrane.analyze: z' {measured:.2} Å; {substrate:#}");
    // The observable's surface comes from the time-averaged profile in 1 Å slabs, the
    // assembly's from 1 Å slabs of the slab alone: they agree within a slab.
    assert!((measured - after).abs() < 1.0, "{measured} vs {after}");
    // The profiles are in the SP frame: the slab centred at z = 0, its surface at half its
    // thickness, the bilayer centre z′ and half the P–P thickness above that surface.
    let source = &analysis["sources"][0];
    assert_eq!(source["profile_frame"]["origin"], "SP", "{source}");
    let mean = |v: &Value| v["mean"].as_f64().unwrap();
    let surface = mean(&substrate["silica_surface_sp_frame_nm"]);
    let centre = mean(&substrate["bilayer_centre_sp_frame_nm"]);
    let half_thickness = 0.5 * mean(&source["thickness_nm"]);
    assert!((1.0..1.5).contains(&surface), "{surface}");
    assert!(
        (centre - surface - 0.1 * measured - half_thickness).abs() < 0.05,
        "bilayer centre {centre} nm, surface {surface} nm, z′ {measured} Å, half P–P {half_thickness} nm"
    );
}

#[test]
fn the_hydrated_slab_evaluates_and_a_separation_too_small_fails_naming_the_clash() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let (built, summary) = succeeded(
        &s,
        json!({"kind": "md.assemble", "slab": {"preset": "beta-cristobalite"},
               "box_z_angstrom": 60.0, "minimize": {"max_iterations": 0}}),
        120,
    );
    assert_eq!(summary["lipids"], 0);
    assert!(summary["separation_built_angstrom"].is_null());
    let (_, energy) = succeeded(
        &s,
        json!({"kind": "md.energy", "structure": {"job": built},
               "parameters": {"force_field": "charmm36-wca-silica"}}),
        120,
    );
    assert!(energy["total_kJ_mol"].as_f64().unwrap().is_finite());
    let plain = s.submit(&json!({"kind": "md.energy", "structure": {"job": built}}).to_string());
    let done = s.wait_finished(&plain, Duration::from_secs(60));
    assert_eq!(done["status"], "failed");
    assert!(
        done["error"].as_str().unwrap().contains("force field"),
        "{done}"
    );

    // The same scene inline: md.energy builds it at its start, to the same energy.
    let (_, inline) = succeeded(
        &s,
        json!({"kind": "md.energy",
               "structure": {"assemble": {"slab": {"preset": "beta-cristobalite"},
                                          "box_z_angstrom": 60.0, "minimize": {"max_iterations": 0}}},
               "parameters": {"force_field": "charmm36-wca-silica"}}),
        120,
    );
    assert_eq!(inline["total_kJ_mol"], energy["total_kJ_mol"]);
    assert!(
        inline["source"]
            .as_str()
            .unwrap()
            .contains("beta-cristobalite"),
        "{inline}"
    );

    let clash = s.submit(
        &json!({"kind": "md.assemble", "slab": {"preset": "beta-cristobalite"},
                "bilayer": {"preset": "fs-bilayer"}, "separation_angstrom": 3.0})
        .to_string(),
    );
    let done = s.wait_finished(&clash, Duration::from_secs(120));
    assert_eq!(done["status"], "failed");
    let error = done["error"].as_str().unwrap();
    assert!(
        error.contains("z′ is too small") && error.contains("DMP"),
        "{error}"
    );
}

#[test]
fn bad_specs_are_422_naming_the_field() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let base = json!({"kind": "md.assemble", "slab": {"preset": "beta-cristobalite"},
                      "bilayer": {"preset": "fs-bilayer"}});
    for (change, field) in [
        (json!({"separation_angstrom": 1.0}), "separation_angstrom"),
        (json!({"box_z_angstrom": 5.0}), "box_z_angstrom"),
        (
            json!({"solute_clearance_angstrom": -1.0}),
            "solute_clearance_angstrom",
        ),
        (
            json!({"water_clearance_angstrom": 9.0}),
            "water_clearance_angstrom",
        ),
        (
            json!({"minimize": {"max_iterations": 1_000_000}}),
            "minimize.max_iterations",
        ),
        (
            json!({"silica_restraint_kcal_mol_angstrom2": -2.0}),
            "silica_restraint_kcal_mol_angstrom2",
        ),
    ] {
        let mut spec = base.clone();
        for (k, v) in change.as_object().unwrap() {
            spec[k] = v.clone();
        }
        let p = s.post("/api/jobs", &spec.to_string()).problem(422);
        assert_eq!(p["field"], field, "{spec}: {p}");
    }
    let p = s
        .post(
            "/api/jobs",
            &json!({"kind": "md.assemble", "slab": {"preset": "beta-cristobalite"},
                    "separation_angstrom": 16.0})
            .to_string(),
        )
        .problem(422);
    assert_eq!(p["field"], "separation_angstrom", "{p}");
    let p = s
        .post(
            "/api/jobs",
            &json!({"kind": "md.run", "duration_ps": 1.0,
                    "structure": {"assemble": {"slab": {"preset": "beta-cristobalite"},
                                               "box_z_angstrom": 3.0}}})
            .to_string(),
        )
        .problem(422);
    assert_eq!(p["field"], "structure.assemble.box_z_angstrom", "{p}");
    let p = s
        .post(
            "/api/jobs",
            &json!({"kind": "md.assemble", "slab": {"preset": "quartz"}}).to_string(),
        )
        .problem(422);
    println!("{p}");
}

#[test]
fn a_hydrated_slab_runs_restrained_and_its_water_profile_is_bulk_away_from_the_faces() {
    let dir = temp_dir();
    let s = Server::start(dir.path());
    let (run, summary) = succeeded(
        &s,
        json!({"kind": "md.run",
               "structure": {"assemble": {"slab": {"preset": "beta-cristobalite"},
                                          "box_z_angstrom": 60.0, "minimize": {"max_iterations": 30}}},
               "parameters": {"force_field": "charmm36-wca-silica"},
               "restraints": [{"selection": "chain S"}],
               "duration_ps": 0.02, "report_interval_ps": 0.004,
               "trajectory": {"interval_ps": 0.004, "selection": "chain S or water"}}),
        300,
    );
    println!("{}", summary["source"]);
    let (_, profile) = succeeded(
        &s,
        json!({"kind": "silica.hydration", "sources": [{"job": run, "label": "cristobalite"}]}),
        120,
    );
    println!("{profile:#}");
    let source = &profile["sources"][0];
    assert_eq!(source["frames"], 6);
    let faces = source["silica_surfaces_angstrom"].as_array().unwrap();
    let (lower, upper) = (faces[0].as_f64().unwrap(), faces[1].as_f64().unwrap());
    assert!(
        (lower + 12.5).abs() < 1.0 && (upper - 12.5).abs() < 1.0,
        "{faces:?}"
    );
    let bulk = source["bulk_water_g_cm3"].as_f64().unwrap();
    assert!((0.9..1.1).contains(&bulk), "bulk water {bulk} g/cm³");
    let peak = source["adsorption_peaks"][1]["g_cm3"].as_f64().unwrap();
    assert!(peak > bulk, "no adsorption peak: {peak} vs {bulk}");
    // Crystalline β-cristobalite has no pore.
    assert!(source["waters_in_slab"].as_f64().unwrap() < 10.0);
    let p = s
        .post(
            "/api/jobs",
            &json!({"kind": "silica.hydration", "sources": [{"job": run}], "bin_angstrom": 0.0})
                .to_string(),
        )
        .problem(422);
    assert_eq!(p["field"], "bin_angstrom", "{p}");
}
