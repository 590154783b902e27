//! The MD job kinds: `md.energy` (single-point evaluation of every term, forces as .npy).

mod energy;
mod load;
mod spec;

use crate::jobs::kind::{JobKind, Preset};
use serde_json::{Value, json};

pub fn kinds() -> Vec<JobKind> {
    vec![JobKind {
        name: "md.energy",
        description: "Single-point CHARMM36 evaluation of a structure (preset, uploaded PDB, or PDB + OpenMM System XML): every term's energy in kJ/mol and kcal/mol, the virial, and the forces as .npy.",
        validate: energy::validate,
        run: energy::run,
        schema: || crate::jobs::fusion::spec::schema_with_kind::<energy::EnergySpec>("md.energy"),
    }]
}

fn preset(name: &str, description: &str, spec: Value) -> Preset {
    Preset {
        name: name.into(),
        kind: spec["kind"].as_str().unwrap_or_default().into(),
        description: description.into(),
        spec,
    }
}

pub fn presets() -> Vec<Preset> {
    vec![
        preset(
            "md-energy-FS",
            "Single point of the free-standing DMPC bilayer (thesis 3.3.1, 37,001 atoms) at the settings of the OpenMM reference: PME order 5 on a 64 x 64 x 96 grid, erfc(alpha rc) = 1e-6, LJ switched 10 -> 12 A.",
            json!({"kind": "md.energy", "structure": {"preset": "fs-bilayer"},
                   "nonbonded": {"pme": {"grid": [64, 64, 96], "order": 5}}}),
        ),
        preset(
            "md-energy-water-box",
            "Single point of 1,157 TIP3P waters in a 32.6 A cube at the thesis settings (PME order 4, 1 A spacing).",
            json!({"kind": "md.energy", "structure": {"preset": "water-box"}}),
        ),
    ]
}
