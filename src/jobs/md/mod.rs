//! The MD job kinds: `md.energy` (single-point evaluation of every term, forces as .npy),
//! `md.run` (dynamics with the thesis's settings, trajectories, series and checkpoints) and
//! `md.export` (an md.run's model as a GROMACS deck and an OpenMM System with its script) and
//! `silica.anneal` (the amorphous silica substrate of thesis section 3.2.2 and its slab) and
//! `md.assemble` (the slab in water, or a bilayer above it: the scenes of 3.3.2 and 3.3.3).

mod anneal;
pub mod assemble;
mod barostat;
mod energy;
mod export;
mod external;
mod hydration;
mod load;
mod observed;
pub mod pressure;
mod reporters;
mod run;
mod segments;
mod spec;
pub mod state;

use crate::jobs::context::JobContext;
use crate::jobs::kind::{ArtifactDoc, JobError, JobKind, Preset, always, only};
use serde_json::json;
use std::path::PathBuf;

/// What an analysis of a finished `md.run` needs beside its trajectory: the structure (the
/// job's own, followed back through its chain), the force field's masses and charges, the
/// structure's box, and where the trajectory is.
pub struct RunTopology {
    pub pdb: md::pdb::PdbStructure,
    pub masses_amu: Vec<f64>,
    pub charges_e: Vec<f64>,
    pub box_nm: [f64; 3],
    pub trajectory: PathBuf,
    /// The run had a barostat: its box changed, which its MCAP frames do not record (its DCD,
    /// `trajectory.dcd` beside them, does).
    pub box_varies: bool,
    /// Where the structure and parameters came from.
    pub source: String,
}

/// The topology of the trajectory of md.run job `id`, which `field` names.
pub fn run_topology(ctx: &JobContext, field: &str, id: &str) -> Result<RunTopology, JobError> {
    let (spec, dir) = ctx.finished_job(field, id)?;
    let failed = |why: String| JobError::Failed(format!("{field}: job {id}: {why}"));
    if spec["kind"] != "md.run" {
        return Err(failed(format!("is a {}, not an md.run", spec["kind"])));
    }
    let s: run::RunSpec = crate::jobs::spec::parse(&spec).map_err(|e| failed(e.to_string()))?;
    let loaded = load::load(&s.structure, &s.parameters, &s.constraints, ctx)?;
    Ok(RunTopology {
        pdb: loaded.pdb,
        masses_amu: loaded.system.masses_amu,
        charges_e: loaded.system.charges_e,
        box_nm: loaded.system.box_nm,
        trajectory: dir.join(crate::jobs::trajectory::MCAP),
        box_varies: s.barostat.is_some(),
        source: loaded.source,
    })
}

pub fn kinds() -> Vec<JobKind> {
    vec![
        JobKind {
            name: "md.energy",
            description: "Single-point CHARMM36 evaluation of a structure (preset, uploaded PDB, or PDB + OpenMM System XML): every term's energy in kJ/mol and kcal/mol, the virial, and the forces as .npy.",
            validate: energy::validate,
            run: energy::run,
            schema: || crate::jobs::spec::schema_with_kind::<energy::EnergySpec>("md.energy"),
            artifacts: MD_ENERGY_ARTIFACTS,
        },
        JobKind {
            name: "md.run",
            description: "All-atom MD (CHARMM36, TIP3P, PME, switched LJ) with the thesis's defaults: Langevin 303 K, 5/ps, 1 fs steps with short-range forces every 2 fs and PME every 4 fs; energy, temperature and pressure series, an MCAP and DCD trajectory of an atom selection, checkpoints with exact resume.",
            validate: run::validate,
            run: run::run,
            schema: || crate::jobs::spec::schema_with_kind::<run::RunSpec>("md.run"),
            artifacts: MD_RUN_ARTIFACTS,
        },
        JobKind {
            name: "md.export",
            description: "An md.run spec handed to GROMACS and OpenMM: the same model (every CHARMM36 parameter as this engine uses it, restraints, constant forces, a chained start) as a GROMACS deck (topol.top, conf.gro, grompp.mdp, index.ndx) and an OpenMM System XML with a runnable script, one archive, and a README of what differs.",
            validate: export::validate,
            run: export::run,
            schema: || crate::jobs::spec::schema_with_kind::<run::RunSpec>("md.export"),
            artifacts: MD_EXPORT_ARTIFACTS,
        },
        JobKind {
            name: "silica.anneal",
            description: "Amorphous silica as thesis 3.2.2 makes it: SiO2 placed at 2.2 g/cm3, annealed by Langevin NVT through 7000, 5000, 2000 and 300 K (20/20/50/50 ps, 1 fs, 5/ps) with BKS (Vollmayr's truncation at 5.5 A, PME) and the Eq. 3.1 grid keeping a pore open along z; structural checks (Si-O g(r), O-Si-O and Si-O-Si angles, fourfold Si, density, pore radius) and the annealed box and a cleaved, neutral SiO2 slab with the WCA residues and Si-O bonds within 2 A as PDB; checkpoints with exact resume.",
            validate: anneal::validate,
            run: anneal::run,
            schema: || crate::jobs::spec::schema_with_kind::<anneal::AnnealSpec>("silica.anneal"),
            artifacts: SILICA_ANNEAL_ARTIFACTS,
        },
        JobKind {
            name: "md.assemble",
            description: "The supported-bilayer scenes of thesis 3.3.2-3.3.3: a silica slab (a silica.anneal job's, an upload, or crystalline beta-cristobalite) in water, or a bilayer above it with the lower leaflet's mean P z at a chosen z' from the slab's 50 % surface (run A: 16 A), in a 62 x 62 x 122 A box filled with water by a stated overlap rule, then minimised with the silica restrained; a structure for md.run, md.energy and md.export.",
            validate: assemble::validate,
            run: assemble::run,
            schema: || crate::jobs::spec::schema_with_kind::<assemble::AssembleSpec>("md.assemble"),
            artifacts: MD_ASSEMBLE_ARTIFACTS,
        },
        JobKind {
            name: "silica.hydration",
            description: "The water on a silica slab (thesis 3.3.2, Fig. 3.4) from md.run trajectories of a hydrated slab: water and silica mass density from the slab's centre, its 50 % surfaces, the bulk water beside the thesis's 1.03 g/cm3, the adsorption peak at each face and the water in the pore.",
            validate: hydration::validate,
            run: hydration::run,
            schema: || {
                crate::jobs::spec::schema_with_kind::<hydration::HydrationSpec>("silica.hydration")
            },
            artifacts: SILICA_HYDRATION_ARTIFACTS,
        },
    ]
}

/// The FS bilayer under the semi-isotropic barostat at 1 atm and 303 K (a Monte Carlo trial
/// every 25 steps), 2 fs with H-bond constraints, every atom stored (the DCD records each
/// frame's box): the md-FS-npt presets.
fn fs_npt(duration_ps: f64, report_interval_ps: f64, frame_interval_ps: f64) -> serde_json::Value {
    json!({"kind": "md.run", "structure": {"preset": "fs-bilayer"},
           "constraints": {"rigid_water": true, "hydrogen_bonds": true},
           "integrator": {"time_step_fs": 2.0, "short_range_every": 1, "long_range_every": 1},
           "barostat": {"pressure_bar": 1.01325, "coupling": "semi_isotropic", "interval_steps": 25},
           "duration_ps": duration_ps, "report_interval_ps": report_interval_ps,
           "trajectory": {"interval_ps": frame_interval_ps}})
}

pub fn presets() -> Vec<Preset> {
    vec![
        Preset::new(
            "md-energy-FS",
            "Single point of the free-standing DMPC bilayer (thesis 3.3.1, 37,001 atoms) at the settings of the OpenMM reference: PME order 5 on a 64 x 64 x 96 grid, erfc(alpha rc) = 1e-6, LJ switched 10 -> 12 A.",
            json!({"kind": "md.energy", "structure": {"preset": "fs-bilayer"},
                   "nonbonded": {"pme": {"grid": [64, 64, 96], "order": 5}}}),
        ),
        Preset::new(
            "md-FS",
            "The free-standing DMPC bilayer production run of thesis 3.2.1/3.3.1 at full length: 150 ns NVT, Langevin 303 K and 5/ps, 1 fs steps, LJ and real space every 2 fs, PME every 4 fs, 12/10 A switched LJ, PME at 1 A; phosphorus and nitrogen positions every 5 ps.",
            json!({"kind": "md.run", "structure": {"preset": "fs-bilayer"}, "duration_ps": 150000.0,
                   "report_interval_ps": 5.0,
                   "trajectory": {"interval_ps": 5.0, "selection": "name P N"}}),
        ),
        Preset::new(
            "md-FS-short",
            "10 ps of the FS bilayer at the thesis settings, every atom stored each picosecond.",
            json!({"kind": "md.run", "structure": {"preset": "fs-bilayer"}, "duration_ps": 10.0,
                   "trajectory": {"interval_ps": 1.0}}),
        ),
        Preset::new(
            "md-FS-npt",
            "The FS bilayer's pre-equilibration (thesis 3.3.1: its box came from 100 ns of NPT then NPAT, the split not stated): 100 ns semi-isotropic NPT at 1 atm and 303 K (Monte Carlo membrane barostat, a trial every 25 steps), 2 fs with H-bond constraints, every atom every 100 ps in the DCD, which records each frame's box. Chain an NPAT run (coupling constant_area) from its final state for the second stage.",
            fs_npt(100_000.0, 10.0, 100.0),
        ),
        Preset::new(
            "md-FS-npt-short",
            "50 ps of md-FS-npt: the run of BENCHMARKS.md (area per lipid 60.06 -> about 61.0 A2 within 5 ps), about 40 min on 2 cores.",
            fs_npt(50.0, 1.0, 5.0),
        ),
        Preset::new(
            "md-water-box-small",
            "1 ps of the TIP3P water box at the thesis settings (303 K, 1 fs with MTS 2/4 fs): finishes in about a minute.",
            json!({"kind": "md.run", "structure": {"preset": "water-box"}, "duration_ps": 1.0,
                   "report_interval_ps": 0.02, "trajectory": {"interval_ps": 0.1}}),
        ),
        Preset::new(
            "silica-anneal",
            "The thesis's silica annealing (3.2.2) at full length: 62 x 62 x 60 A, 14,247 atoms (2.2 g/cm3 outside the pore), 7000 K 20 ps, 5000 K 20 ps, 2000 K 50 ps, 300 K 50 ps at 1 fs and 5/ps, a pore grid of 6 A radius, cleaved to a 25 A slab. 140,000 force evaluations: about 4.6 h at the 117 ms measured for 6,600 atoms on 2 cores, about 10 h if the cost grows with the atoms.",
            json!({"kind": "silica.anneal", "seed": 1}),
        ),
        Preset::new(
            "silica-anneal-small",
            "The silica annealing in an 18 A cube (327 atoms, a one-column pore grid of 1 A radius) with the thesis's stages at 5 % of their length (1 + 1 + 2.5 + 2.5 ps), cleaved to an 8 A slab: about a minute on 2 cores.",
            json!({"kind": "silica.anneal", "box_angstrom": [18.0, 18.0, 18.0], "seed": 11,
                   "stages": [{"temperature_k": 7000.0, "duration_ps": 1.0},
                              {"temperature_k": 5000.0, "duration_ps": 1.0},
                              {"temperature_k": 2000.0, "duration_ps": 2.5},
                              {"temperature_k": 300.0, "duration_ps": 2.5}],
                   "pore": {"grid_radius_angstrom": 1.0, "grid_spacing_angstrom": 2.0},
                   "slab_thickness_angstrom": 8.0, "slab_vacuum_angstrom": 15.0,
                   "report_interval_ps": 0.05, "checkpoint_interval_s": 10.0}),
        ),
        Preset::new(
            "assemble-hydrated-silica",
            "The hydrated silica of thesis 3.3.2 (Fig. 3.4): the vendored amorphous slab (silica.anneal at 10 % of the thesis's stage lengths, 5,934 atoms, 62 x 62 A) centred in a box of its atoms' extent + 60 A filled with water, minimised with the silica restrained. The thesis states no box or water count for this run: ours.",
            json!({"kind": "md.assemble", "slab": {"preset": "amorphous-short-anneal"}}),
        ),
        Preset::new(
            "assemble-sp-run-a",
            "The thesis's run A start (3.3.3): the FS bilayer above the vendored amorphous slab with the lower leaflet's mean P z 16 A above the slab's 50 % surface, in 62 x 62 x 122 A, the rest water, minimised with the silica restrained.",
            json!({"kind": "md.assemble", "slab": {"preset": "amorphous-short-anneal"},
                   "bilayer": {"preset": "fs-bilayer"}, "separation_angstrom": 16.0}),
        ),
        Preset::new(
            "assemble-sp14-shortcut",
            "A labelled shortcut, not the thesis's history: SP14 built directly at z' = 13.9 A (the thesis reaches it after 100 ns of run A), with the water the fill rule traps at that separation.",
            json!({"kind": "md.assemble", "slab": {"preset": "amorphous-short-anneal"},
                   "bilayer": {"preset": "fs-bilayer"}, "separation_angstrom": 13.9}),
        ),
        Preset::new(
            "md-hydrated-silica",
            "The thesis's hydrated-silica test (3.3.2) at full length: 10 ns NVT at the thesis settings (303 K, 1 fs, MTS 2/4 fs) of the vendored amorphous slab in water (assembled at the job's start), every silica atom restrained at 20 kcal/mol/A2; silica and water stored every 20 ps for silica.hydration (Fig. 3.4).",
            json!({"kind": "md.run",
                   "structure": {"assemble": {"slab": {"preset": "amorphous-short-anneal"}}},
                   "parameters": {"force_field": "charmm36-wca-silica"},
                   "restraints": [{"selection": "chain S", "k_kcal_mol_angstrom2": 20.0}],
                   "duration_ps": 10000.0, "report_interval_ps": 1.0,
                   "trajectory": {"interval_ps": 20.0, "selection": "chain S or water"}}),
        ),
        Preset::new(
            "md-hydrated-silica-short",
            "20 ps of the hydrated-silica test (the vendored amorphous slab in water, silica restrained), silica and water stored every picosecond: the start of the Fig. 3.4 profile on this machine.",
            json!({"kind": "md.run",
                   "structure": {"assemble": {"slab": {"preset": "amorphous-short-anneal"}}},
                   "parameters": {"force_field": "charmm36-wca-silica"},
                   "restraints": [{"selection": "chain S", "k_kcal_mol_angstrom2": 20.0}],
                   "duration_ps": 20.0, "report_interval_ps": 0.1,
                   "trajectory": {"interval_ps": 1.0, "selection": "chain S or water"}}),
        ),
        Preset::new(
            "md-sp-history",
            "The thesis's supported-bilayer history (3.3.3) as one run at full length: the FS bilayer assembled 16 A above the vendored amorphous slab (run A, 100 ns, free pore water), then SP14 (150 ns, the waters in the pore restrained where they are), the steered drain (2 ns, 0.4 kcal/mol/A along -z on the water oxygens in the pore, chosen anew every picosecond) and SP9 (150 ns); silica restrained at 20 kcal/mol/A2 (NAMD's E = k d2) throughout, 1 fs with MTS 2/4 fs. Every atom stored each 30 ps (1.8e9 coordinates, under md.run's 2e9; about 7 GB per file): membrane.analyze's SP observables need the lipid tails (HLT), the waters' hydrogens (dipole) and the silica. The pore region (axis x = y = 31 A, radius 13 A, z 18.3-43.2 A) is where this assembly puts the vendored slab.",
            json!({"kind": "md.run", "structure": {"assemble": sp_run_a()},
                   "parameters": {"force_field": "charmm36-wca-silica"},
                   "segments": sp_history_segments([100_000.0, 150_000.0, 2_000.0, 150_000.0]),
                   "report_interval_ps": 5.0,
                   "trajectory": {"interval_ps": 30.0}}),
        ),
        Preset::new(
            "md-sp-history-short",
            "The supported-bilayer history of md-sp-history with every segment shortened for this machine (run A 10 ps, SP14 10 ps, drain 4 ps, SP9 10 ps: about 40 min on 2 cores): it exercises every stage, but the drain moves a few waters, not the thesis's 600 in 2 ns. Every atom stored each picosecond.",
            json!({"kind": "md.run", "structure": {"assemble": sp_run_a()},
                   "parameters": {"force_field": "charmm36-wca-silica"},
                   "segments": sp_history_segments([10.0, 10.0, 4.0, 10.0]),
                   "report_interval_ps": 0.1, "trajectory": {"interval_ps": 1.0}}),
        ),
        Preset::new(
            "md-energy-water-box",
            "Single point of 1,157 TIP3P waters in a 32.6 A cube at the thesis settings (PME order 4, 1 A spacing).",
            json!({"kind": "md.energy", "structure": {"preset": "water-box"}}),
        ),
    ]
}

/// The thesis's run A start: the FS bilayer 16 Å above the vendored amorphous slab.
fn sp_run_a() -> serde_json::Value {
    json!({"slab": {"preset": "amorphous-short-anneal"}, "bilayer": {"preset": "fs-bilayer"},
           "separation_angstrom": 16.0})
}

/// The waters of the slab's pore in [`sp_run_a`]'s assembly: about the pore grid's axis (the
/// anneal box's centre, x = y = 31 Å) within 13 Å (the free radius is 10.2 Å; the rough wall
/// holds water out to 13 Å, beyond which only a few waters sit in pockets of the faces),
/// between the slab's 50 % surfaces there (18.3 and 43.2 Å; `cargo test --bin cpdmd
/// sp_history`).
const SP_PORE_WATER_OXYGENS: &str =
    "water and name O and cylinder 31 31 13 and z > 18.3 and z < 43.2";

/// The segments of the thesis's history (3.3.3) with the given durations, ps: run A with
/// free pore water, SP14 with the pore waters restrained, the steered drain, SP9.
fn sp_history_segments(durations_ps: [f64; 4]) -> serde_json::Value {
    let silica = json!({"selection": "chain S", "k_kcal_mol_angstrom2": 20.0});
    let pore_waters = json!({"selection": format!("same residue as ({SP_PORE_WATER_OXYGENS})"),
                             "k_kcal_mol_angstrom2": 20.0});
    json!([
        {"label": "run A", "duration_ps": durations_ps[0], "restraints": [silica]},
        {"label": "SP14", "duration_ps": durations_ps[1], "restraints": [silica, pore_waters]},
        {"label": "drain", "duration_ps": durations_ps[2], "restraints": [silica],
         "forces": [{"selection": SP_PORE_WATER_OXYGENS, "force_kcal_mol_angstrom": [0.0, 0.0, -0.4],
                     "reselect_interval_ps": 1.0}]},
        {"label": "SP9", "duration_ps": durations_ps[3], "restraints": [silica, pore_waters]},
    ])
}

/// What `md.energy` writes.
const MD_ENERGY_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("energies.json"),
    always("energies.svg"),
    always("energies.csv"),
    always("forces.npy"),
];

/// What `md.export` writes.
const MD_EXPORT_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always(export::ARCHIVE),
    always("README.md"),
    always("topol.top"),
    always("conf.gro"),
    only("posre.gro", "with restraints"),
    always("grompp.mdp"),
    always("index.ndx"),
    always("system.xml"),
    always("structure.pdb"),
    always("openmm_run.json"),
    always("run_openmm.py"),
];

/// What `silica.anneal` writes (a run that stops early: the series, its plots and
/// `results.json`).
const SILICA_ANNEAL_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("series.csv"),
    always("temperature.svg"),
    always("energy.svg"),
    always("si_o_rdf.svg"),
    always("si_o_rdf.csv"),
    always("o_si_o_angles.svg"),
    always("si_o_si_angles.svg"),
    always("angles.csv"),
    always("annealed.pdb"),
    always("slab.pdb"),
];

/// What `md.assemble` writes.
const MD_ASSEMBLE_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always(assemble::ASSEMBLED_PDB),
    always("density.svg"),
    always("density.csv"),
];

/// What `silica.hydration` writes.
const SILICA_HYDRATION_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("hydration.svg"),
    always("hydration.csv"),
];

/// When md.run writes the membrane observables' artifacts.
const OBSERVED: &str = "with observables";

/// What `md.run` writes.
const MD_RUN_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("series.csv"),
    always("energy.svg"),
    always("temperature.svg"),
    always("pressure.svg"),
    only("final_state.json", "unless it blew up"),
    only("box.svg", "with barostat"),
    only("pressure_profile.csv", "with pressure_profile"),
    only("pressure_profile.svg", "with pressure_profile"),
    only("pressure_profile_terms.svg", "with pressure_profile"),
    only("surface_tension.svg", "with pressure_profile"),
    only("observables.json", OBSERVED),
    only("thesis_comparison.csv", OBSERVED),
    only("density.svg", OBSERVED),
    only("density.csv", OBSERVED),
    only("thickness.svg", OBSERVED),
    only("leaflet_heights.svg", OBSERVED),
    only("thickness.csv", OBSERVED),
    only("order.svg", OBSERVED),
    only("order.csv", OBSERVED),
    only("fluctuations.svg", OBSERVED),
    only("fluctuations.csv", OBSERVED),
    only("rdf.svg", OBSERVED),
    only("rdf.csv", OBSERVED),
    only("msd.svg", OBSERVED),
    only("msd.csv", OBSERVED),
    only("dipole.svg", OBSERVED),
    only("dipole.csv", OBSERVED),
    only("pn_angle.svg", OBSERVED),
    only("pn_angle.csv", OBSERVED),
    only("water_residency.svg", "with observables.water_layers"),
    only("water_layer_msd.svg", "with observables.water_layers"),
    only("water_layers.csv", "with observables.water_layers"),
    only("water_diffusion.svg", "with observables.water_diffusion"),
    only("water_diffusion.csv", "with observables.water_diffusion"),
    only(
        "silica_separation.svg",
        "with observables, a structure with silica",
    ),
    only(
        "trapped_waters.svg",
        "with observables, a structure with silica",
    ),
    only("substrate.csv", "with observables, a structure with silica"),
    only("trajectory.mcap", "with trajectory.interval_ps > 0"),
    only(
        "trajectory.dcd",
        "with trajectory.interval_ps > 0 and trajectory.dcd",
    ),
];

#[cfg(test)]
mod tests {
    use super::*;
    use md::assembly::{
        AssemblyRequest, DEFAULT_SOLUTE_CLEARANCE_NM, DEFAULT_WATER_CLEARANCE_NM, assemble,
    };
    use md::pdb::PdbStructure;
    use md::selection::Selection;

    /// The history presets' pore region is where the run-A assembly puts the vendored slab's
    /// surfaces and pore, and it holds the pore's water.
    #[test]
    fn sp_history_pore_region_matches_the_assembly() {
        let parse = |text: &str| PdbStructure::parse(text).unwrap();
        let (slab, bilayer, water) = (
            parse(md::structures::SILICA_SLAB_SHORT_ANNEAL_PDB),
            parse(md::structures::FS_BILAYER_PDB),
            parse(md::structures::WATER_BOX_PDB),
        );
        let built = assemble(&AssemblyRequest {
            slab: &slab,
            bilayer: Some((&bilayer, 1.6)),
            water: &water,
            box_z_nm: 12.2,
            solute_clearance_nm: DEFAULT_SOLUTE_CLEARANCE_NM,
            water_clearance_nm: DEFAULT_WATER_CLEARANCE_NM,
        })
        .unwrap();
        let c = &built.composition;
        assert!((c.silica_surface_lower_nm - 1.83).abs() < 0.01, "{c:?}");
        assert!((c.silica_surface_upper_nm - 4.32).abs() < 0.01, "{c:?}");
        let s = &built.structure;
        let pore = Selection::parse(SP_PORE_WATER_OXYGENS)
            .unwrap()
            .atoms_in_box(s, &s.positions_nm(), s.box_nm.unwrap());
        // Nearly every water inside the slab is in the pore cylinder (281 of 309 at the
        // minimised positions; the rest in pockets of the rough faces).
        assert!(
            pore.len() as f64 > 0.85 * c.waters_in_slab as f64,
            "{} of {c:?}",
            pore.len()
        );
        assert!(pore.len() <= c.waters_in_slab);
    }
}
