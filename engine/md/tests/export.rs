//! md.export's decks against the engines they are for: the OpenMM System XML reads back into
//! the same System; GROMACS (`gmx_d grompp` + `mdrun -rerun`) and OpenMM's Reference platform
//! give every term's energy on the FS bilayer as this engine does.
//!
//! The peer checks need `gmx_d` (Debian's `gromacs` package; or the binary named by
//! CPDMD_GMX) and Python with `openmm` (or the interpreter named by CPDMD_PYTHON); where one is
//! absent the test prints why and passes (`.ci/run` installs both).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use md::evaluator::{Electrostatics, Evaluation, ForceEvaluator, ForceGroup, ForceSettings};
use md::export::{AtomName, Dynamics, Model, Thermostat, gromacs, openmm};
use md::nonbonded::{LennardJonesSwitch, Precision};
use md::pdb::PdbStructure;
use md::restraints::PositionRestraints;
use md::system::System;
use md::system_xml::{parse_system_xml, read_system_xml};
use md::vector::Vec3;

fn fs_system() -> System {
    read_system_xml(
        &common::reference_dir().join("fs_system_openmm.xml.gz"),
        1 << 30,
    )
    .unwrap()
}

fn fs_structure() -> PdbStructure {
    PdbStructure::parse(md::structures::FS_BILAYER_PDB).unwrap()
}

fn names(pdb: &PdbStructure) -> Vec<AtomName> {
    pdb.atoms
        .iter()
        .map(|a| AtomName {
            name: a.name.clone(),
            residue_name: a.residue_name.clone(),
            residue_number: a.residue_number,
        })
        .collect()
}

/// The reference settings of the FS energies: 12 Å cutoff switched from 10 Å, PME order 5 on
/// 64 × 64 × 96, erfc(α r_c) = 1e-6; in double precision.
fn settings() -> ForceSettings {
    ForceSettings {
        cutoff_nm: 1.2,
        switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
        pair_buffer_nm: 0.1,
        electrostatics: Electrostatics::Pme {
            grid: [64, 64, 96],
            order: 5,
            ewald_tolerance: 1e-6,
        },
        precision: Precision::Double,
    }
}

fn dynamics() -> Dynamics {
    Dynamics {
        thermostat: Thermostat::Langevin,
        time_step_ps: 0.002,
        steps: 0,
        temperature_k: 303.0,
        friction_per_ps: 5.0,
        short_range_every: 1,
        long_range_every: 1,
        remove_com_every: 100,
        seed: 1,
        report_every_steps: 1,
        frame_every_steps: 0,
        frame_atoms: Vec::new(),
    }
}

/// Positions as conf.gro stores them (nine decimals), so both engines see the same numbers.
fn rounded(positions: &[Vec3]) -> Vec<Vec3> {
    positions
        .iter()
        .map(|r| r.map(|x| (x * 1e9).round() / 1e9))
        .collect()
}

fn energies(
    system: &System,
    positions: &[Vec3],
    restraints: Vec<PositionRestraints>,
) -> Evaluation {
    let mut evaluator = ForceEvaluator::new(system.clone(), settings())
        .and_then(|e| e.with_external(restraints, Vec::new()))
        .unwrap();
    let mut out = Evaluation::new(system.n_atoms());
    evaluator
        .evaluate(positions, &ForceGroup::ALL, &mut out)
        .unwrap();
    out
}

/// A minimal PDB (OpenMM reads the topology from it; positions come from conf.gro).
fn pdb_text(pdb: &PdbStructure) -> String {
    let mut text = String::new();
    for (i, a) in pdb.atoms.iter().enumerate() {
        let r = a.position_nm.map(|x| x * 10.0);
        text.push_str(&format!(
            "ATOM  {:>5} {:<4} {:<4}{:>5}    {:8.3}{:8.3}{:8.3}  1.00  0.00\n",
            (i + 1) % 100_000,
            a.name,
            a.residue_name,
            a.residue_number % 10_000,
            r[0],
            r[1],
            r[2]
        ));
    }
    text.push_str("END\n");
    text
}

fn write_files(dir: &Path, files: &[(&str, String)]) {
    std::fs::create_dir_all(dir).unwrap();
    for (name, text) in files {
        std::fs::write(dir.join(name), text).unwrap();
    }
}

/// The model of `system` at `positions` with no restraints, forces or groups.
fn plain_model<'a>(system: &'a System, names: &'a [AtomName], positions: &'a [Vec3]) -> Model<'a> {
    Model {
        system,
        names,
        positions_nm: positions,
        velocities_nm_per_ps: None,
        settings: settings(),
        restraints: &[],
        constant_forces: &[],
        groups: Vec::new(),
    }
}

#[test]
fn the_system_xml_reads_back_to_the_same_system() {
    let system = fs_system();
    let pdb = fs_structure();
    let names = names(&pdb);
    let positions = pdb.positions_nm();
    let model = plain_model(&system, &names, &positions);
    let text = openmm::system_xml(&model).unwrap();
    let back = parse_system_xml(&text).unwrap();
    assert_eq!(back.box_nm, system.box_nm);
    assert_eq!(back.masses_amu, system.masses_amu);
    assert_eq!(back.charges_e, system.charges_e);
    assert_eq!(back.bonds, system.bonds);
    assert_eq!(back.urey_bradley, system.urey_bradley);
    assert_eq!(back.angles, system.angles);
    assert_eq!(back.torsions, system.torsions);
    assert_eq!(back.impropers, system.impropers);
    assert_eq!(back.exclusions, system.exclusions);
    assert_eq!(back.constraints, system.constraints);
    let sorted = |s: &System| {
        let mut p = s.pairs14.clone();
        p.sort_by_key(|p| p.atoms);
        p
    };
    assert_eq!(sorted(&back), sorted(&system));
    // The Lennard-Jones table (the reader merges types of equal σ, ε): every atom pair's A, B.
    let (a, b) = (&back.lennard_jones, &system.lennard_jones);
    let mut first_of_type = std::collections::BTreeMap::new();
    for i in 0..system.n_atoms() {
        first_of_type.entry(b.type_of_atom[i]).or_insert(i);
    }
    for &i in first_of_type.values() {
        for &j in first_of_type.values() {
            let ((a1, b1), (a2, b2)) = (a.pair(i, j), b.pair(i, j));
            assert!((a1 - a2).abs() <= 1e-12 * a2.abs(), "A {a1} vs {a2}");
            assert!((b1 - b2).abs() <= 1e-12 * b2.abs(), "B {b1} vs {b2}");
        }
    }
    for i in 0..system.n_atoms() {
        let j = first_of_type[&b.type_of_atom[i]];
        assert_eq!(a.pair(i, i), a.pair(j, j));
    }
}

#[test]
fn the_gromacs_topology_writes_each_molecule_type_once() {
    let system = fs_system();
    let pdb = fs_structure();
    let names = names(&pdb);
    let positions = pdb.positions_nm();
    let model = plain_model(&system, &names, &positions);
    let deck = gromacs::deck(&model, &dynamics()).unwrap();
    let top = &deck
        .files
        .iter()
        .find(|(n, _)| *n == "topol.top")
        .unwrap()
        .1;
    let molecules = top.split("[ molecules ]").nth(1).unwrap();
    let counts: Vec<(&str, usize)> = molecules
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with(';'))
        .map(|l| {
            let mut f = l.split_whitespace();
            (f.next().unwrap(), f.next().unwrap().parse().unwrap())
        })
        .collect();
    let atoms_of = |name: &str| {
        let block = top
            .split("[ moleculetype ]")
            .find(|b| b.lines().nth(2).is_some_and(|l| l.starts_with(name)))
            .unwrap();
        let atoms = block.split("[ atoms ]").nth(1).unwrap();
        atoms
            .split("\n\n")
            .next()
            .unwrap()
            .lines()
            .filter(|l| l.starts_with("  "))
            .count()
    };
    let total: usize = counts.iter().map(|(n, c)| c * atoms_of(n)).sum();
    assert_eq!(total, system.n_atoms(), "{counts:?}");
    assert_eq!(top.matches("[ moleculetype ]").count(), 2, "{counts:?}");
    assert!(top.contains("[ settles ]"));
}

/// A silica slab is one molecule bonded to its own lateral images: its deck asks GROMACS for
/// periodic molecules; the FS bilayer's, whose molecules are whole, does not.
#[test]
fn a_slab_bonded_across_the_box_is_a_periodic_molecule_for_gromacs() {
    let mdp = |system: &System, pdb: &PdbStructure| {
        let names = names(pdb);
        let positions = pdb.positions_nm();
        let model = plain_model(system, &names, &positions);
        let deck = gromacs::deck(&model, &dynamics()).unwrap();
        (deck.files.into_iter())
            .find(|(n, _)| *n == "grompp.mdp")
            .unwrap()
            .1
    };
    let slab = md::silica::beta_cristobalite_slab(&md::silica::SlabRequest {
        lateral_nm: 6.2,
        thickness_nm: 1.0,
        vacuum_nm: 3.0,
    })
    .unwrap()
    .structure;
    let ff = md::forcefield::ForceField::charmm36_dmpc_tip3p_wca_silica();
    let system = md::forcefield::build_system(&slab, &ff, &Default::default()).unwrap();
    assert!(mdp(&system, &slab).contains("periodic-molecules       = yes"));
    assert!(!mdp(&fs_system(), &fs_structure()).contains("periodic-molecules"));
}

/// A peer program: the one the environment variable `variable` names (which must then work:
/// `scripts/test` sets it after installing the peer), else `default`; `None` with a printed
/// reason when the default is absent.
fn peer(variable: &str, default: &str, probe: &[&str], install: &str) -> Option<String> {
    let named = std::env::var(variable).ok();
    let candidate = named.clone().unwrap_or_else(|| default.into());
    let works = Command::new(&candidate)
        .args(probe)
        .output()
        .is_ok_and(|out| out.status.success());
    match (works, named) {
        (true, _) => Some(candidate),
        (false, Some(_)) => panic!("{variable}={candidate} does not work ({probe:?} failed)"),
        (false, None) => {
            println!("skipped: {candidate} not found ({install}, or set {variable})");
            None
        }
    }
}

fn gromacs_binary() -> Option<String> {
    peer(
        "CPDMD_GMX",
        "gmx_d",
        &["--version"],
        "install Debian's gromacs",
    )
}

fn run(dir: &Path, program: &str, args: &[&str]) -> String {
    let out = Command::new(program)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{program} {args:?} failed:\n{text}");
    text
}

/// The energies of `names` (GROMACS's spelling with '-' for ' ') in the first frame of
/// `rerun.edr`, to full precision (`gmx energy -dp`).
fn gromacs_energies(dir: &Path, gmx: &str, names: &[&str]) -> Vec<(String, f64)> {
    use std::io::Write as _;
    let mut child = Command::new(gmx)
        .args(["energy", "-f", "rerun.edr", "-o", "energy.xvg", "-dp"])
        .current_dir(dir)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let selection = format!("{}\n\n", names.join("\n"));
    child
        .stdin
        .take()
        .unwrap()
        .write_all(selection.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "gmx energy failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The legend lines `@ s0 legend "Bond"` name the columns after time.
    let xvg = std::fs::read_to_string(dir.join("energy.xvg")).unwrap();
    let legends: Vec<String> = xvg
        .lines()
        .filter(|l| l.starts_with("@ s") && l.contains("legend"))
        .map(|l| l.split('"').nth(1).unwrap().replace(' ', "-"))
        .collect();
    let values: Vec<f64> = xvg
        .lines()
        .find(|l| !l.starts_with('#') && !l.starts_with('@'))
        .unwrap()
        .split_whitespace()
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect();
    legends.into_iter().zip(values).collect()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cpdmd-export-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn gromacs_rerun_gives_every_term_of_this_engine() {
    let Some(gmx) = gromacs_binary() else { return };
    compare_with_gromacs(&gmx, &|_| 1e-6);
}

/// The same in GROMACS's mixed precision (`gmx`, or CPDMD_GMX_MIXED), to the single-precision
/// level. Measured with GROMACS 2022.5: the bonded and Lennard-Jones terms within 1.7e-6 to
/// 5.2e-6 relative, Coulomb-14 4e-7; the position restraint 5e-5 (its 0.1 Å displacement is
/// known to f32's 1e-7 of the 6 nm coordinate); the Coulomb sum and the potential 6.3e-5 (single
/// precision PME and Ewald correction on −4.1e5 kJ/mol). The tolerances are 3–4× those.
#[test]
fn gromacs_mixed_precision_rerun_agrees_to_single_precision() {
    let Some(gmx) = peer(
        "CPDMD_GMX_MIXED",
        "gmx",
        &["--version"],
        "install Debian's gromacs",
    ) else {
        return;
    };
    compare_with_gromacs(&gmx, &|term| match term {
        "Position Rest." | "Coulomb (SR) + Coul. recip." | "Potential" => 2e-4,
        _ => 2e-5,
    });
}

/// md.export's deck of the FS bilayer (one phosphorus restrained in z and displaced) through
/// `grompp` and `mdrun -rerun` of `gmx`, every term against this engine's within
/// `tolerance(term)` relative.
fn compare_with_gromacs(gmx: &str, tolerance: &dyn Fn(&str) -> f64) {
    let system = fs_system();
    let pdb = fs_structure();
    let names = names(&pdb);
    let positions = rounded(&pdb.positions_nm());
    // Restrain a lipid's phosphorus in z, as a supported bilayer's silica would be.
    let restraints = vec![
        PositionRestraints::at_current_positions(vec![20], &positions, 8368.0)
            .with_axes([false, false, true]),
    ];
    let mut displaced = positions.clone();
    displaced[20][2] += 0.01;
    let model = Model {
        system: &system,
        names: &names,
        positions_nm: &displaced,
        velocities_nm_per_ps: None,
        settings: settings(),
        restraints: &restraints,
        constant_forces: &[],
        groups: Vec::new(),
    };
    let deck = gromacs::deck(&model, &dynamics()).unwrap();
    let dir = scratch(&format!(
        "gromacs-{}",
        gmx.rsplit('/').next().unwrap_or(gmx)
    ));
    write_files(&dir, &deck.files);
    run(
        &dir,
        gmx,
        &[
            "grompp",
            "-f",
            "grompp.mdp",
            "-c",
            "conf.gro",
            "-r",
            "posre.gro",
            "-p",
            "topol.top",
            "-n",
            "index.ndx",
            "-o",
            "rerun.tpr",
        ],
    );
    run(
        &dir,
        gmx,
        &[
            "mdrun",
            "-s",
            "rerun.tpr",
            "-rerun",
            "conf.gro",
            "-deffnm",
            "rerun",
            "-ntmpi",
            "1",
            "-ntomp",
            "2",
        ],
    );
    let names_wanted = [
        "Bond",
        "Harmonic-Pot.",
        "Angle",
        "Proper-Dih.",
        "Improper-Dih.",
        "LJ-14",
        "Coulomb-14",
        "LJ-(SR)",
        "Coulomb-(SR)",
        "Coul.-recip.",
        "Position-Rest.",
        "Potential",
    ];
    let theirs = gromacs_energies(&dir, gmx, &names_wanted);
    let term = |name: &str| {
        let key = name.replace(' ', "-");
        theirs
            .iter()
            .find(|(n, _)| *n == key)
            .unwrap_or_else(|| panic!("no {name} in gmx energy's output: {theirs:?}"))
            .1
    };
    let e = energies(&system, &displaced, restraints).energies;
    // One-to-one terms, and Coulomb as a whole: GROMACS puts the excluded-pair correction in
    // "Coulomb (SR)" and the self energy in "Coul. recip.", so only their sum compares.
    let pairs = [
        ("Bond", e.bond),
        ("Harmonic Pot.", e.urey_bradley),
        ("Angle", e.angle),
        ("Proper Dih.", e.dihedral),
        ("Improper Dih.", e.improper),
        ("LJ-14", e.lennard_jones_14),
        ("Coulomb-14", e.coulomb_14),
        ("LJ (SR)", e.lennard_jones),
        ("Position Rest.", e.restraint),
        (
            "Coulomb (SR) + Coul. recip.",
            e.coulomb_real_space
                + e.coulomb_exclusion_correction
                + e.coulomb_reciprocal_sum
                + e.coulomb_self,
        ),
        ("Potential", e.total()),
    ];
    for (name, ours) in pairs {
        let gmx_value = match name {
            "Coulomb (SR) + Coul. recip." => term("Coulomb (SR)") + term("Coul. recip."),
            _ => term(name),
        };
        let error = relative(gmx_value, ours);
        println!("{name:>28}: {gmx} {gmx_value:>18.6} cpdmd {ours:>18.6} relative {error:.2e}");
        assert!(
            error < tolerance(name),
            "{name}: {gmx} {gmx_value} cpdmd {ours}"
        );
    }
}

fn openmm_python() -> Option<String> {
    peer(
        "CPDMD_PYTHON",
        "python3",
        &["-c", "import openmm"],
        "pip install openmm",
    )
}

/// Eight lipids and 600 waters of the FS bilayer, in its box, parameterised by this engine's
/// CHARMM36 (OpenMM's Reference platform takes 40 s for all 37,001 atoms).
fn fs_patch() -> (PdbStructure, System) {
    let full = fs_structure();
    let lipids = full.residues.iter().filter(|r| r.name == "DMP").take(8);
    let waters = full.residues.iter().filter(|r| r.name == "HOH").take(600);
    let atoms: Vec<usize> = lipids.chain(waters).flat_map(|r| r.atoms.clone()).collect();
    let pdb = full.subset(&atoms);
    let system = md::forcefield::build_system(
        &pdb,
        &md::forcefield::ForceField::charmm36_dmpc_tip3p(),
        &md::forcefield::BuildOptions {
            rigid_water: true,
            constrain_bonds_to_hydrogen: true,
        },
    )
    .unwrap();
    (pdb, system)
}

#[test]
fn openmm_reference_gives_every_term_of_this_engine() {
    let Some(python) = openmm_python() else {
        return;
    };
    let (pdb, system) = fs_patch();
    assert!(!system.impropers.is_empty() && !system.urey_bradley.is_empty());
    let names = names(&pdb);
    let positions = rounded(&pdb.positions_nm());
    let model = plain_model(&system, &names, &positions);
    let dynamics = dynamics();
    let dir = scratch("openmm");
    write_files(
        &dir,
        &[
            ("system.xml", openmm::system_xml(&model).unwrap()),
            ("structure.pdb", pdb_text(&pdb)),
            (
                "conf.gro",
                gromacs::coordinates("FS", &names, &positions, None, system.box_nm),
            ),
            (
                "openmm_run.json",
                openmm::run_settings(&model, &dynamics).to_string(),
            ),
            ("run_openmm.py", openmm::RUN_SCRIPT.to_string()),
        ],
    );
    let out = run(
        &dir,
        &python,
        &["run_openmm.py", "--energies", "--platform", "Reference"],
    );
    let json_start = out.find('{').unwrap();
    let json_end = out.rfind('}').unwrap();
    let theirs: serde_json::Value = serde_json::from_str(&out[json_start..=json_end]).unwrap();
    let group = |g: u32| theirs[g.to_string()].as_f64().unwrap_or(0.0);
    let e = energies(&system, &positions, Vec::new()).energies;
    use openmm::groups;
    let pairs = [
        ("bonds", group(groups::BONDS), e.bond),
        ("Urey-Bradley", group(groups::UREY_BRADLEY), e.urey_bradley),
        ("angles", group(groups::ANGLES), e.angle),
        ("dihedrals", group(groups::DIHEDRALS), e.dihedral),
        ("impropers", group(groups::IMPROPERS), e.improper),
        (
            "nonbonded direct + LJ",
            group(groups::NONBONDED_DIRECT)
                + group(groups::LENNARD_JONES_TABLE)
                + group(groups::LENNARD_JONES_14),
            e.lennard_jones + e.lennard_jones_14 + e.coulomb_direct(),
        ),
        (
            "reciprocal",
            group(groups::RECIPROCAL),
            e.coulomb_reciprocal(),
        ),
        ("total", theirs["total"].as_f64().unwrap(), e.total()),
    ];
    for (name, openmm_value, ours) in pairs {
        let error = relative(openmm_value, ours);
        println!("{name:>24}: OpenMM {openmm_value:>18.8} cpdmd {ours:>18.8} relative {error:.2e}");
        assert!(error < 1e-8, "{name}: OpenMM {openmm_value} cpdmd {ours}");
    }
}
