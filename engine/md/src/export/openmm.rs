//! The model as an OpenMM System XML (what `XmlSerializer.serialize` writes, version 8 layout)
//! and the run settings the bundled script (`data/run_openmm.py`) reads.
//!
//! Force groups: one per term, so the script can print each term's energy, and so that
//! `MTSLangevinIntegrator` can run the bonded terms, the short-range pairs and PME at this
//! engine's three intervals. The Lennard-Jones table goes into the NonbondedForce's per-particle
//! σ, ε when it is Lorentz–Berthelot (to 1e-12 relative); otherwise, as OpenMM's CHARMM route
//! does for NBFIX, into a CustomNonbondedForce with `acoef`/`bcoef` tables and the 1-4
//! Lennard-Jones into a CustomBondForce. The file reads back into this engine through
//! [`crate::system_xml`] unchanged.

use std::fmt::Write as _;

use serde_json::{Value, json};

use super::{Dynamics, ExportError, Model, Thermostat, exact};
use crate::evaluator::Electrostatics;
use crate::nonbonded::LennardJonesSwitch;
use crate::pme::ewald_alpha_per_nm;
use crate::system::{LennardJonesTable, System};

/// The Python script that runs the exported model (reads `system.xml`, `structure.pdb`,
/// `conf.gro` and `openmm_run.json`).
pub const RUN_SCRIPT: &str = include_str!("../../data/run_openmm.py");

/// Force groups of the System, by term.
pub mod groups {
    pub const BONDS: u32 = 0;
    pub const UREY_BRADLEY: u32 = 1;
    pub const ANGLES: u32 = 2;
    pub const DIHEDRALS: u32 = 3;
    pub const IMPROPERS: u32 = 4;
    /// NonbondedForce direct space and its exceptions (1-4 Coulomb, and 1-4 LJ unless tabulated).
    pub const NONBONDED_DIRECT: u32 = 5;
    pub const RECIPROCAL: u32 = 6;
    pub const LENNARD_JONES_TABLE: u32 = 7;
    pub const LENNARD_JONES_14: u32 = 8;
    /// Restraints and constant forces (added by the script).
    pub const EXTERNAL: u32 = 9;
}

/// Per-type σ, ε when every entry of the table is their Lorentz–Berthelot combination.
fn lorentz_berthelot(table: &LennardJonesTable) -> Option<(Vec<f64>, Vec<f64>)> {
    let n = table.n_types;
    let (mut sigma, mut epsilon) = (vec![1.0; n], vec![0.0; n]);
    for t in 0..n {
        let (a, b) = (table.a_kj_nm12[t * n + t], table.b_kj_nm6[t * n + t]);
        if a > 0.0 && b > 0.0 {
            sigma[t] = (a / b).powf(1.0 / 6.0);
            epsilon[t] = b * b / (4.0 * a);
        } else if a != 0.0 || b != 0.0 {
            return None;
        }
    }
    let rebuilt =
        LennardJonesTable::lorentz_berthelot(table.type_of_atom.clone(), &sigma, &epsilon);
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * x.abs().max(y.abs());
    let same = rebuilt
        .a_kj_nm12
        .iter()
        .zip(&table.a_kj_nm12)
        .all(|(x, y)| close(*x, *y))
        && rebuilt
            .b_kj_nm6
            .iter()
            .zip(&table.b_kj_nm6)
            .all(|(x, y)| close(*x, *y));
    same.then_some((sigma, epsilon))
}

/// Writes the System XML.
pub fn system_xml(model: &Model) -> Result<String, ExportError> {
    let system = model.system;
    let s = &model.settings;
    let mut x = String::from("<?xml version=\"1.0\" ?>\n");
    x.push_str("<System openmmVersion=\"8.1\" type=\"System\" version=\"1\">\n");
    let [bx, by, bz] = system.box_nm.map(exact);
    let _ = writeln!(
        x,
        "\t<PeriodicBoxVectors>\n\t\t<A x=\"{bx}\" y=\"0\" z=\"0\"/>\n\t\t<B x=\"0\" y=\"{by}\" z=\"0\"/>\n\t\t<C x=\"0\" y=\"0\" z=\"{bz}\"/>\n\t</PeriodicBoxVectors>"
    );
    x.push_str("\t<Particles>\n");
    for m in &system.masses_amu {
        let _ = writeln!(x, "\t\t<Particle mass=\"{}\"/>", exact(*m));
    }
    x.push_str("\t</Particles>\n\t<Constraints>\n");
    for c in &system.constraints {
        let _ = writeln!(
            x,
            "\t\t<Constraint d=\"{}\" p1=\"{}\" p2=\"{}\"/>",
            exact(c.distance_nm),
            c.atoms[0],
            c.atoms[1]
        );
    }
    x.push_str("\t</Constraints>\n\t<Forces>\n");
    bonds(&mut x, system);
    angles_and_torsions(&mut x, system);
    let per_type = lorentz_berthelot(&system.lennard_jones);
    nonbonded(&mut x, model, per_type.as_ref())?;
    if per_type.is_none() {
        tabulated_lennard_jones(&mut x, system, s.cutoff_nm, s.switch);
    }
    x.push_str("\t</Forces>\n</System>\n");
    Ok(x)
}

fn force_open(x: &mut String, kind: &str, name: &str, group: u32, extra: &str) {
    let _ = writeln!(
        x,
        "\t\t<Force{extra} forceGroup=\"{group}\" name=\"{name}\" type=\"{kind}\" usesPeriodic=\"0\" version=\"{}\">",
        match kind {
            "HarmonicBondForce" | "HarmonicAngleForce" | "PeriodicTorsionForce" => 2,
            _ => 3,
        }
    );
}

fn bonds(x: &mut String, system: &System) {
    for (list, name, group) in [
        (&system.bonds, "HarmonicBondForce", groups::BONDS),
        (&system.urey_bradley, "UreyBradley", groups::UREY_BRADLEY),
    ] {
        force_open(x, "HarmonicBondForce", name, group, "");
        x.push_str("\t\t\t<Bonds>\n");
        for b in list {
            let _ = writeln!(
                x,
                "\t\t\t\t<Bond d=\"{}\" k=\"{}\" p1=\"{}\" p2=\"{}\"/>",
                exact(b.length_nm),
                exact(b.k_kj_per_mol_nm2),
                b.atoms[0],
                b.atoms[1]
            );
        }
        x.push_str("\t\t\t</Bonds>\n\t\t</Force>\n");
    }
}

/// CHARMM's improper energy k (ψ − ψ0)²; with ψ0 = 0 for every improper (DMPC's), ψ ∈ (−π, π]
/// needs no wrapping. Otherwise the difference is wrapped into [−π, π) as this engine does.
fn improper_energy(system: &System) -> &'static str {
    if system.impropers.iter().all(|d| d.angle_rad == 0.0) {
        "k*(theta-theta0)^2"
    } else {
        crate::system_xml::WRAPPED_IMPROPER_ENERGY
    }
}

fn angles_and_torsions(x: &mut String, system: &System) {
    force_open(
        x,
        "HarmonicAngleForce",
        "HarmonicAngleForce",
        groups::ANGLES,
        "",
    );
    x.push_str("\t\t\t<Angles>\n");
    for a in &system.angles {
        let [p1, p2, p3] = a.atoms;
        let _ = writeln!(
            x,
            "\t\t\t\t<Angle a=\"{}\" k=\"{}\" p1=\"{p1}\" p2=\"{p2}\" p3=\"{p3}\"/>",
            exact(a.angle_rad),
            exact(a.k_kj_per_mol_rad2)
        );
    }
    x.push_str("\t\t\t</Angles>\n\t\t</Force>\n");
    force_open(
        x,
        "PeriodicTorsionForce",
        "PeriodicTorsionForce",
        groups::DIHEDRALS,
        "",
    );
    x.push_str("\t\t\t<Torsions>\n");
    for d in &system.torsions {
        let [p1, p2, p3, p4] = d.atoms;
        let _ = writeln!(
            x,
            "\t\t\t\t<Torsion k=\"{}\" p1=\"{p1}\" p2=\"{p2}\" p3=\"{p3}\" p4=\"{p4}\" periodicity=\"{}\" phase=\"{}\"/>",
            exact(d.k_kj_per_mol),
            d.periodicity,
            exact(d.phase_rad)
        );
    }
    x.push_str("\t\t\t</Torsions>\n\t\t</Force>\n");
    let energy = format!(" energy=\"{}\"", improper_energy(system));
    force_open(
        x,
        "CustomTorsionForce",
        "CustomTorsionForce",
        groups::IMPROPERS,
        &energy,
    );
    x.push_str(
        "\t\t\t<PerTorsionParameters>\n\t\t\t\t<Parameter name=\"k\"/>\n\t\t\t\t<Parameter name=\"theta0\"/>\n\t\t\t</PerTorsionParameters>\n\t\t\t<GlobalParameters/>\n\t\t\t<EnergyParameterDerivatives/>\n\t\t\t<Torsions>\n",
    );
    for d in &system.impropers {
        let [p1, p2, p3, p4] = d.atoms;
        let _ = writeln!(
            x,
            "\t\t\t\t<Torsion p1=\"{p1}\" p2=\"{p2}\" p3=\"{p3}\" p4=\"{p4}\" param1=\"{}\" param2=\"{}\"/>",
            exact(d.k_kj_per_mol_rad2),
            exact(d.angle_rad)
        );
    }
    x.push_str("\t\t\t</Torsions>\n\t\t</Force>\n");
}

fn nonbonded(
    x: &mut String,
    model: &Model,
    per_type: Option<&(Vec<f64>, Vec<f64>)>,
) -> Result<(), ExportError> {
    let system = model.system;
    let s = &model.settings;
    let (switching, switch_nm) = match s.switch {
        LennardJonesSwitch::Potential { switch_nm } | LennardJonesSwitch::Namd { switch_nm } => {
            (1, switch_nm)
        }
        LennardJonesSwitch::None => (0, s.cutoff_nm),
    };
    let (method, alpha, grid, tolerance) = match s.electrostatics {
        Electrostatics::Pme {
            grid,
            ewald_tolerance,
            ..
        } => (
            4,
            ewald_alpha_per_nm(s.cutoff_nm, ewald_tolerance),
            grid,
            ewald_tolerance,
        ),
        Electrostatics::None => (2, 0.0, [0; 3], 5e-4),
    };
    let _ = writeln!(
        x,
        "\t\t<Force alpha=\"{}\" cutoff=\"{}\" dispersionCorrection=\"0\" ewaldTolerance=\"{}\" exceptionsUsePeriodic=\"0\" forceGroup=\"{}\" includeDirectSpace=\"1\" ljAlpha=\"0\" ljnx=\"0\" ljny=\"0\" ljnz=\"0\" method=\"{method}\" name=\"NonbondedForce\" nx=\"{}\" ny=\"{}\" nz=\"{}\" recipForceGroup=\"{}\" rfDielectric=\"78.3\" switchingDistance=\"{}\" type=\"NonbondedForce\" useSwitchingFunction=\"{switching}\" version=\"4\">",
        exact(alpha),
        exact(s.cutoff_nm),
        exact(tolerance),
        groups::NONBONDED_DIRECT,
        grid[0],
        grid[1],
        grid[2],
        groups::RECIPROCAL,
        exact(switch_nm)
    );
    x.push_str("\t\t\t<GlobalParameters/>\n\t\t\t<ParticleOffsets/>\n\t\t\t<ExceptionOffsets/>\n\t\t\t<Particles>\n");
    for (i, q) in system.charges_e.iter().enumerate() {
        let (sig, eps) = match per_type {
            Some((sigma, epsilon)) => {
                let t = system.lennard_jones.type_of_atom[i] as usize;
                (sigma[t], epsilon[t])
            }
            None => (1.0, 0.0),
        };
        let _ = writeln!(
            x,
            "\t\t\t\t<Particle eps=\"{}\" q=\"{}\" sig=\"{}\"/>",
            exact(eps),
            exact(*q),
            exact(sig)
        );
    }
    x.push_str("\t\t\t</Particles>\n\t\t\t<Exceptions>\n");
    let mut pair14 = std::collections::HashMap::new();
    for p in &system.pairs14 {
        pair14.insert([p.atoms[0].min(p.atoms[1]), p.atoms[0].max(p.atoms[1])], p);
    }
    for &[i, j] in &system.exclusions {
        let (q, sig, eps) = match pair14.remove(&[i.min(j), i.max(j)]) {
            Some(p) if per_type.is_some() => {
                (p.charge_product_e2, p.sigma_nm, p.epsilon_kj_per_mol)
            }
            Some(p) => (p.charge_product_e2, 1.0, 0.0),
            None => (0.0, 1.0, 0.0),
        };
        let _ = writeln!(
            x,
            "\t\t\t\t<Exception eps=\"{}\" p1=\"{i}\" p2=\"{j}\" q=\"{}\" sig=\"{}\"/>",
            exact(eps),
            exact(q),
            exact(sig)
        );
    }
    if !pair14.is_empty() {
        return Err(ExportError(format!(
            "{} 1-4 pairs are not excluded pairs: OpenMM computes a 1-4 pair as an exception of an excluded pair",
            pair14.len()
        )));
    }
    x.push_str("\t\t\t</Exceptions>\n\t\t</Force>\n");
    Ok(())
}

fn tabulated_lennard_jones(
    x: &mut String,
    system: &System,
    cutoff_nm: f64,
    switch: LennardJonesSwitch,
) {
    let (switching, switch_nm) = match switch {
        LennardJonesSwitch::Potential { switch_nm } | LennardJonesSwitch::Namd { switch_nm } => {
            (1, switch_nm)
        }
        LennardJonesSwitch::None => (0, cutoff_nm),
    };
    let _ = writeln!(
        x,
        "\t\t<Force cutoff=\"{}\" energy=\"acoef(type1, type2)/r^12 - bcoef(type1, type2)/r^6;\" forceGroup=\"{}\" method=\"2\" name=\"CustomNonbondedForce\" switchingDistance=\"{}\" type=\"CustomNonbondedForce\" useLongRangeCorrection=\"0\" useSwitchingFunction=\"{switching}\" version=\"3\">",
        exact(cutoff_nm),
        groups::LENNARD_JONES_TABLE,
        exact(switch_nm)
    );
    x.push_str("\t\t\t<PerParticleParameters>\n\t\t\t\t<Parameter name=\"type\"/>\n\t\t\t</PerParticleParameters>\n\t\t\t<GlobalParameters/>\n\t\t\t<ComputedValues/>\n\t\t\t<EnergyParameterDerivatives/>\n\t\t\t<Particles>\n");
    for t in &system.lennard_jones.type_of_atom {
        let _ = writeln!(x, "\t\t\t\t<Particle param1=\"{t}\"/>");
    }
    x.push_str("\t\t\t</Particles>\n\t\t\t<Exclusions>\n");
    for [i, j] in &system.exclusions {
        let _ = writeln!(x, "\t\t\t\t<Exclusion p1=\"{i}\" p2=\"{j}\"/>");
    }
    x.push_str("\t\t\t</Exclusions>\n\t\t\t<Functions>\n");
    let n = system.lennard_jones.n_types;
    for (name, values) in [
        ("acoef", &system.lennard_jones.a_kj_nm12),
        ("bcoef", &system.lennard_jones.b_kj_nm6),
    ] {
        let _ = writeln!(
            x,
            "\t\t\t\t<Function name=\"{name}\" type=\"Discrete2DFunction\" version=\"1\" xsize=\"{n}\" ysize=\"{n}\">\n\t\t\t\t\t<Values>"
        );
        // Discrete2DFunction is indexed x + xsize·y; the table is symmetric.
        for v in values.iter() {
            let _ = writeln!(x, "\t\t\t\t\t\t<Value v=\"{}\"/>", exact(*v));
        }
        x.push_str("\t\t\t\t\t</Values>\n\t\t\t\t</Function>\n");
    }
    x.push_str("\t\t\t</Functions>\n\t\t\t<InteractionGroups/>\n\t\t</Force>\n");
    force_open(
        x,
        "CustomBondForce",
        "CustomBondForce",
        groups::LENNARD_JONES_14,
        " energy=\"4*epsilon*((sigma/r)^12-(sigma/r)^6)\"",
    );
    x.push_str("\t\t\t<PerBondParameters>\n\t\t\t\t<Parameter name=\"sigma\"/>\n\t\t\t\t<Parameter name=\"epsilon\"/>\n\t\t\t</PerBondParameters>\n\t\t\t<GlobalParameters/>\n\t\t\t<EnergyParameterDerivatives/>\n\t\t\t<Bonds>\n");
    for p in &system.pairs14 {
        let _ = writeln!(
            x,
            "\t\t\t\t<Bond p1=\"{}\" p2=\"{}\" param1=\"{}\" param2=\"{}\"/>",
            p.atoms[0],
            p.atoms[1],
            exact(p.sigma_nm),
            exact(p.epsilon_kj_per_mol)
        );
    }
    x.push_str("\t\t\t</Bonds>\n\t\t</Force>\n");
}

/// The run settings the script reads (`openmm_run.json`): integrator, intervals, seed, the
/// force groups by level, the atoms of the trajectory, restraints and constant forces.
pub fn run_settings(model: &Model, dynamics: &Dynamics) -> Value {
    let restraints: Vec<Value> = model
        .restraints
        .iter()
        .map(|r| {
            json!({
                "atoms": r.atoms,
                "reference_nm": r.reference_nm,
                "k_kj_per_mol_nm2": r.k_kj_per_mol_nm2,
                "axes": r.axes,
            })
        })
        .collect();
    let forces: Vec<Value> = model
        .constant_forces
        .iter()
        .map(|f| json!({"atoms": f.atoms, "force_kj_per_mol_nm": f.force_kj_per_mol_nm}))
        .collect();
    json!({
        "integrator": match dynamics.thermostat {
            Thermostat::Langevin => "langevin",
            Thermostat::None => "verlet",
        },
        "time_step_ps": dynamics.time_step_ps,
        "steps": dynamics.steps,
        "temperature_k": dynamics.temperature_k,
        "friction_per_ps": dynamics.friction_per_ps,
        "short_range_every": dynamics.short_range_every,
        "long_range_every": dynamics.long_range_every,
        "remove_com_every": dynamics.remove_com_every,
        "seed": dynamics.seed,
        "report_every_steps": dynamics.report_every_steps,
        "frame_every_steps": dynamics.frame_every_steps,
        "frame_atoms": dynamics.frame_atoms,
        "velocities_in_conf_gro": model.velocities_nm_per_ps.is_some(),
        "force_groups": {
            "bonded": [groups::BONDS, groups::UREY_BRADLEY, groups::ANGLES, groups::DIHEDRALS,
                       groups::IMPROPERS, groups::EXTERNAL],
            "short_range": [groups::NONBONDED_DIRECT, groups::LENNARD_JONES_TABLE,
                            groups::LENNARD_JONES_14],
            "long_range": [groups::RECIPROCAL],
            "external": groups::EXTERNAL,
        },
        "restraints": restraints,
        "constant_forces": forces,
    })
}
