//! `md.export`: an md.run spec handed to GROMACS and OpenMM. The job builds the run's model
//! exactly as md.run would (structure, force field, constraints, nonbonded settings, restraints,
//! constant forces, a chained start's positions and velocities) and writes it as a GROMACS deck
//! and an OpenMM System XML with a runnable script, each file an artifact and all of them in
//! one archive, with a README that says what carries over exactly and what does not.

use super::load::{Loaded, load};
use super::run::{
    Plan, RunSpec, Scheme, check_trajectory, checked_plan, external, this_engine_only,
};
use super::state::Start;
use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::parse;
use md::export::{AtomName, Dynamics, Model, Thermostat, gromacs, openmm};
use md::selection::Selection;
use serde_json::{Value, json};

/// The archive of every exported file, under `md_export/`.
pub const ARCHIVE: &str = "md_export.tar.gz";

pub fn validate(spec: &Value, _limits: &Limits) -> Result<(), FieldError> {
    let s: RunSpec = parse(spec)?;
    checked_plan(&s)?;
    this_engine_only(&s, "the exported GROMACS and OpenMM decks")?;
    if s.barostat.is_some() {
        return Err(FieldError::new(
            "barostat",
            "the export writes constant-volume decks: the barostat runs on this engine only",
        ));
    }
    Ok(())
}

fn failed(message: impl Into<String>) -> JobError {
    JobError::Failed(message.into())
}

/// An md.run's model written for the other engines, and what the run needs to follow it.
pub(super) struct Exported {
    pub loaded: Loaded,
    pub plan: Plan,
    /// The deck's files by name: the GROMACS deck, the OpenMM System and script, the README.
    pub files: Vec<(&'static str, String)>,
    pub gromacs_commands: Vec<String>,
    pub differences: Vec<String>,
    /// The atoms of the trajectory selection, in order.
    pub frame_atoms: Vec<usize>,
}

/// Builds the model of md.run spec `s` as md.run would and writes it for GROMACS and OpenMM.
pub(super) fn exported(s: &RunSpec, ctx: &JobContext) -> Result<Exported, JobError> {
    let plan = checked_plan(s).map_err(|e| failed(e.to_string()))?;
    let loaded = load(&s.structure, &s.parameters, &s.constraints, ctx)?;
    let frame_atoms = Selection::parse(&s.trajectory.selection)
        .map_err(|e| failed(format!("trajectory.selection: {e}")))?
        .atoms(&loaded.pdb, &loaded.positions);
    check_trajectory(frame_atoms.len(), &plan).map_err(|e| failed(e.to_string()))?;
    let (restraints, forces) = external(s, &loaded)?;
    // A chained start: the final state's positions and velocities (restraints keep referring to
    // the chain's reference positions), or a frame's positions.
    let (positions, velocities) = match &loaded.start {
        Some(Start::Continue(state)) => (
            state.positions_nm.clone(),
            Some(state.velocities_nm_per_ps.clone()),
        ),
        _ => (loaded.positions.clone(), None),
    };
    let names: Vec<AtomName> = loaded
        .pdb
        .atoms
        .iter()
        .map(|a| AtomName {
            name: a.name.clone(),
            residue_name: a.residue_name.clone(),
            residue_number: a.residue_number,
        })
        .collect();
    let mut groups = Vec::new();
    for (i, r) in restraints.iter().enumerate() {
        groups.push((format!("Restraint{}", i + 1), r.atoms.clone()));
    }
    for (i, f) in forces.iter().enumerate() {
        groups.push((format!("Force{}", i + 1), f.atoms.clone()));
    }
    let model = Model {
        system: &loaded.system,
        names: &names,
        positions_nm: &positions,
        velocities_nm_per_ps: velocities.as_deref(),
        settings: s
            .nonbonded
            .settings(loaded.system.box_nm, super::spec::PrecisionSpec::Double),
        restraints: &restraints,
        constant_forces: &forces,
        groups,
    };
    let i = &s.integrator;
    let dynamics = Dynamics {
        thermostat: match i.scheme {
            Scheme::Langevin => Thermostat::Langevin,
            Scheme::Verlet => Thermostat::None,
        },
        time_step_ps: plan.settings.dt_ps,
        steps: plan.total_steps,
        temperature_k: i.temperature_k,
        friction_per_ps: i.friction_per_ps,
        short_range_every: i.short_range_every,
        long_range_every: i.long_range_every,
        remove_com_every: i.remove_com_every,
        seed: i.seed,
        report_every_steps: plan.report_steps,
        frame_every_steps: plan.frame_steps,
        frame_atoms: frame_atoms.clone(),
    };
    let deck = gromacs::deck(&model, &dynamics).map_err(|e| failed(e.to_string()))?;
    let system_xml = openmm::system_xml(&model).map_err(|e| failed(e.to_string()))?;
    let mut differences = model.differences(&dynamics);
    if s.minimize.max_iterations > 0 {
        differences.push(format!(
            "Minimisation: this run first minimises for at most {} steepest-descent steps; \
             the decks do not. Minimise first (GROMACS `integrator = steep`, OpenMM \
             `simulation.minimizeEnergy()`).",
            s.minimize.max_iterations
        ));
    }
    if s.pressure_profile.is_some() {
        differences.push(
            "Pressure profile: neither deck computes the local pressure tensor; run md.run \
             with `pressure_profile` here."
                .into(),
        );
    }
    if s.observables.is_some() {
        differences.push(
            "Observables: neither deck computes membrane observables on the fly; analyse \
             its trajectory with membrane.analyze (an upload of the XTC or DCD)."
                .into(),
        );
    }
    let settings_json = openmm::run_settings(&model, &dynamics);
    let mut files: Vec<(&'static str, String)> = deck.files;
    files.push(("system.xml", system_xml));
    files.push(("structure.pdb", loaded.pdb_text.clone()));
    files.push((
        "openmm_run.json",
        serde_json::to_string_pretty(&settings_json).map_err(|e| failed(e.to_string()))?,
    ));
    files.push(("run_openmm.py", openmm::RUN_SCRIPT.to_string()));
    files.push((
        "README.md",
        readme(
            &loaded.source,
            &deck.commands,
            velocities.is_some(),
            &differences,
        ),
    ));
    Ok(Exported {
        loaded,
        plan,
        files,
        gromacs_commands: deck.commands,
        differences,
        frame_atoms,
    })
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: RunSpec = parse(spec).map_err(|e| failed(e.to_string()))?;
    ctx.progress(0.1);
    let exported = exported(&s, ctx)?;
    ctx.progress(0.7);
    for (name, text) in &exported.files {
        ctx.write_artifact(name, content_type(name), text.as_bytes())?;
    }
    let archive =
        archive(&exported.files).map_err(|e| failed(format!("writing {ARCHIVE}: {e}")))?;
    ctx.write_artifact(ARCHIVE, "application/gzip", &archive)?;
    let summary = json!({
        "atoms": exported.loaded.system.n_atoms(),
        "source": exported.loaded.source,
        "steps": exported.plan.total_steps,
        "files": exported.files.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
        "archive": ARCHIVE,
        "gromacs_commands": exported.gromacs_commands,
        "openmm_command": "python3 run_openmm.py",
        "differences": exported.differences,
    });
    output::json(
        ctx,
        "results.json",
        &json!({"kind": "md.export", "spec": spec, "summary": summary}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}

fn content_type(name: &str) -> &'static str {
    match name.rsplit('.').next() {
        Some("xml") => "application/xml",
        Some("json") => "application/json",
        Some("md") => "text/markdown",
        Some("py") => "text/x-python",
        _ => "text/plain",
    }
}

/// Every file under `md_export/` in one gzipped tar.
fn archive(files: &[(&str, String)]) -> std::io::Result<Vec<u8>> {
    let gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    let mut tar = tar::Builder::new(gz);
    for (name, text) in files {
        let mut header = tar::Header::new_gnu();
        header.set_size(text.len() as u64);
        header.set_mode(if name.ends_with(".py") { 0o755 } else { 0o644 });
        header.set_cksum();
        tar.append_data(&mut header, format!("md_export/{name}"), text.as_bytes())?;
    }
    tar.into_inner()?.finish()
}

fn readme(
    source: &str,
    gromacs_commands: &[String],
    with_velocities: bool,
    differences: &[String],
) -> String {
    let mut text = format!(
        "# cpdmd md.export\n\n\
         The model of an md.run ({source}) for GROMACS and OpenMM, every parameter as cpdmd uses \
         it: no force-field files are looked up on the other side.\n\n\
         ## GROMACS (2021 or later)\n\n\
         `topol.top` (explicit parameters; molecule types written once), `conf.gro` (positions \
         to 1e-9 nm{}), `grompp.mdp`, `index.ndx` (the trajectory selection, restraint and force \
         groups){}.\n\n```sh\n",
        if with_velocities {
            " and the continued run's velocities"
        } else {
            ""
        },
        if gromacs_commands[0].contains("posre.gro") {
            ", `posre.gro` (position-restraint references)"
        } else {
            ""
        },
    );
    for command in gromacs_commands {
        text.push_str(command);
        text.push('\n');
    }
    text.push_str(
        "```\n\nOn a cluster, replace the last line by your site's launcher, e.g. \
         `srun gmx_mpi mdrun -deffnm run -cpi run.cpt` (`-cpi` continues from the checkpoint).\n\n\
         ## OpenMM (8.1 or later)\n\n\
         `system.xml` (the System: one force group per term), `structure.pdb` (topology), \
         `openmm_run.json` (integrator, intervals, seed, restraints, constant forces) and \
         `run_openmm.py`, which runs it and continues from `checkpoint.chk` when run again:\n\n\
         ```sh\npython3 run_openmm.py                  # fastest platform\n\
         python3 run_openmm.py --platform CUDA\n\
         python3 run_openmm.py --energies       # each force group's energy, kJ/mol\n```\n\n\
         ## Bringing the results back\n\n\
         Upload a topology of the trajectory's atoms (`structure.pdb` when the trajectory \
         selection is `all`) to `POST /api/structures`, then the trajectory (`run.xtc` from \
         GROMACS, `trajectory.dcd` from OpenMM) to \
         `POST /api/trajectories?structure=<id>&format=xtc|dcd`, and submit a \
         `membrane.analyze` job with `{\"trajectory\": \"<id>\"}`.\n\n\
         ## What differs from cpdmd\n\n",
    );
    for d in differences {
        text.push_str("- ");
        text.push_str(d);
        text.push('\n');
    }
    text
}
