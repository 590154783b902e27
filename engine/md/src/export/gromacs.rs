//! The model as a GROMACS deck: `topol.top` (every parameter explicit, no force-field include),
//! `conf.gro` (positions to 1e-9 nm, velocities of a continued run), `posre.gro` (restraint
//! references), `grompp.mdp` and `index.ndx`.
//!
//! Conventions mapped (the GROMACS 2022 manual's topology file format and interaction
//! functions):
//! - Lennard-Jones by type pair as C6, C12 (`comb-rule 1`, every pair in `[ nonbond_params ]`),
//!   so a table that is not Lorentz–Berthelot (NBFIX) carries over too.
//! - Bonds: type 1, ½ k (r − b0)². Urey–Bradley: bond type 6 (the same harmonic, but it creates
//!   no exclusion and no connection, as a 1-3 spring must not).
//! - Angles: type 1, ½ k (θ − θ0)², θ0 in degrees.
//! - Proper dihedrals: type 9 (several terms on one quartet), k (1 + cos(nφ − φs)).
//! - CHARMM impropers: type 2, ½ k' (ξ − ξ0)² with k' = 2k, since CHARMM's E = k (ψ − ψ0)² has no ½.
//! - 1-4 pairs: type 1 with explicit C6, C12 and fudgeQQ 1 (CHARMM scales nothing); a pair whose
//!   charge product is not q_i q_j gets type 2 with its own charges.
//! - Exclusions: `nrexcl 0` and every excluded pair listed, so GROMACS excludes exactly this
//!   engine's pairs, whatever its bond graph would generate.
//! - Rigid TIP3P waters: `[ settles ]`; other constraints `[ constraints ]` type 1.
//! - Position restraints: `[ position_restraints ]` type 1 with per-axis k; references from
//!   `posre.gro` (`grompp -r`).

use std::fmt::Write as _;

use super::molecules::{Molecule, Molecules, molecules};
use super::{AtomName, Dynamics, ExportError, Model, Thermostat, exact};
use crate::evaluator::Electrostatics;
use crate::nonbonded::LennardJonesSwitch;
use crate::system::System;
use crate::vector::Vec3;

/// The files of a deck, by name.
pub struct Deck {
    pub files: Vec<(&'static str, String)>,
    /// The command lines that prepare and run it.
    pub commands: Vec<String>,
}

/// Writes the whole deck.
pub fn deck(model: &Model, dynamics: &Dynamics) -> Result<Deck, ExportError> {
    let (restraints, references) = model.merged_restraints()?;
    let labels = model.labels();
    let split = molecules(model.system, &labels, &restraints);
    let settled = settled_type(model.system, &split);
    let triangles = split.types.iter().enumerate().any(|(t, &m)| {
        settled != Some(t) && settle_distances(model.system, &split.molecules[m]).is_some()
    });
    let pull = pull_groups(model);
    let mut files = vec![
        ("topol.top", topology(model, &split, &restraints, settled)),
        (
            "conf.gro",
            coordinates(
                "cpdmd export: start positions",
                model.names,
                model.positions_nm,
                model.velocities_nm_per_ps,
                model.system.box_nm,
            ),
        ),
        ("grompp.mdp", parameters(model, dynamics, &pull, triangles)),
        ("index.ndx", index(model, dynamics, &pull)),
    ];
    let mut grompp = "gmx grompp -f grompp.mdp -c conf.gro -p topol.top -n index.ndx".to_string();
    if !restraints.is_empty() {
        files.push((
            "posre.gro",
            coordinates(
                "cpdmd export: position-restraint references",
                model.names,
                &references,
                None,
                model.system.box_nm,
            ),
        ));
        grompp.push_str(" -r posre.gro");
    }
    // grompp warns that an absolute pull reference and centre-of-mass removal together give
    // artifacts: this engine removes the centre-of-mass motion under the same forces too.
    if !pull.is_empty() && dynamics.remove_com_every > 0 {
        grompp.push_str(" -maxwarn 1");
    }
    grompp.push_str(" -o run.tpr");
    Ok(Deck {
        files,
        commands: vec![grompp, "gmx mdrun -deffnm run".into()],
    })
}

/// σ-free Lennard-Jones as GROMACS's C6 = B, C12 = A (V = C12/r¹² − C6/r⁶).
fn lennard_jones_types(system: &System, out: &mut String) {
    let lj = &system.lennard_jones;
    let n = lj.n_types;
    let mut mass_of_type = vec![0.0; n];
    for (i, &t) in lj.type_of_atom.iter().enumerate() {
        mass_of_type[t as usize] = system.masses_amu[i];
    }
    out.push_str(
        "[ defaults ]\n; nbfunc  comb-rule  gen-pairs  fudgeLJ  fudgeQQ\n  1        1          no         1.0      1.0\n\n",
    );
    out.push_str(
        "[ atomtypes ]\n; name  mass  charge  ptype  C6 (kJ nm^6/mol)  C12 (kJ nm^12/mol)\n",
    );
    for (t, mass) in mass_of_type.iter().enumerate() {
        let d = t * n + t;
        let _ = writeln!(
            out,
            "  LJ{t}  {}  0.0  A  {}  {}",
            exact(*mass),
            exact(lj.b_kj_nm6[d]),
            exact(lj.a_kj_nm12[d])
        );
    }
    out.push_str("\n[ nonbond_params ]\n; i  j  func  C6  C12\n");
    for a in 0..n {
        for b in a + 1..n {
            let k = a * n + b;
            let _ = writeln!(
                out,
                "  LJ{a}  LJ{b}  1  {}  {}",
                exact(lj.b_kj_nm6[k]),
                exact(lj.a_kj_nm12[k])
            );
        }
    }
    out.push('\n');
}

/// A molecule type's name: its residue name (made unique with a number where several types
/// share one), characters GROMACS accepts.
fn type_names(model: &Model, split: &Molecules) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for &m in &split.types {
        let first = split.molecules[m].atoms.start;
        let base: String = model.names[first]
            .residue_name
            .chars()
            .filter(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        let base = if base.is_empty() {
            "MOL".to_string()
        } else {
            base
        };
        let mut name = base.clone();
        let mut k = 2;
        while names.contains(&name) {
            name = format!("{base}_{k}");
            k += 1;
        }
        names.push(name);
    }
    names
}

fn topology(
    model: &Model,
    split: &Molecules,
    restraints: &[super::molecules::AtomRestraint],
    settled: Option<usize>,
) -> String {
    let system = model.system;
    let mut out = String::from(
        "; GROMACS topology written by cpdmd's md.export: every parameter as cpdmd uses it\n\
         ; (units nm, kJ/mol, rad -> degrees where GROMACS wants them, e, amu).\n\n",
    );
    lennard_jones_types(system, &mut out);
    let names = type_names(model, split);
    for (t, &m) in split.types.iter().enumerate() {
        let molecule = &split.molecules[m];
        molecule_type(
            model,
            molecule,
            &names[t],
            restraints,
            settled == Some(t),
            &mut out,
        );
    }
    out.push_str("[ system ]\ncpdmd export\n\n[ molecules ]\n; name  count\n");
    for run in &split.runs {
        let _ = writeln!(out, "{}  {}", names[run.type_index], run.count);
    }
    out
}

/// Whether a 3-atom molecule's constraints are a rigid water GROMACS can SETTLE: the first atom
/// bound to the other two at one distance, plus the H–H distance. Returns (d_OH, d_HH).
fn settle_distances(system: &System, m: &Molecule) -> Option<(f64, f64)> {
    if m.atoms.len() != 3 || m.constraints.len() != 3 {
        return None;
    }
    let o = m.atoms.start;
    let (mut d_oh, mut d_hh) = (Vec::new(), None);
    for &c in &m.constraints {
        let k = &system.constraints[c];
        if k.atoms.contains(&o) {
            d_oh.push(k.distance_nm);
        } else {
            d_hh = Some(k.distance_nm);
        }
    }
    match (d_oh.as_slice(), d_hh) {
        ([a, b], Some(hh)) if a == b => Some((*a, hh)),
        _ => None,
    }
}

/// The one molecule type GROMACS may SETTLE: mdrun allows `[ settles ]` in a single block of
/// `[ molecules ]`, so the rigid-water type with the most molecules in one block (a type that
/// restraints split into several blocks cannot be it). Other rigid waters get three
/// constraints.
fn settled_type(system: &System, split: &Molecules) -> Option<usize> {
    split
        .types
        .iter()
        .enumerate()
        .filter(|(_, m)| settle_distances(system, &split.molecules[**m]).is_some())
        .filter_map(|(t, _)| {
            let mut runs = split.runs.iter().filter(|r| r.type_index == t);
            let run = runs.next()?;
            runs.next().is_none().then_some((run.count, t))
        })
        .max()
        .map(|(_, t)| t)
}

fn molecule_type(
    model: &Model,
    m: &Molecule,
    name: &str,
    restraints: &[super::molecules::AtomRestraint],
    settle: bool,
    out: &mut String,
) {
    let system = model.system;
    let start = m.atoms.start;
    let l = |i: usize| i - start + 1;
    let _ = writeln!(out, "[ moleculetype ]\n; name  nrexcl\n{name}  0\n");
    out.push_str("[ atoms ]\n; nr  type  resnr  residue  atom  cgnr  charge  mass\n");
    let first_residue = model.names[start].residue_number;
    for i in m.atoms.clone() {
        let a = &model.names[i];
        let _ = writeln!(
            out,
            "  {}  LJ{}  {}  {}  {}  {}  {}  {}",
            l(i),
            system.lennard_jones.type_of_atom[i],
            a.residue_number - first_residue + 1,
            gro_field(&a.residue_name),
            gro_field(&a.name),
            l(i),
            exact(system.charges_e[i]),
            exact(system.masses_amu[i])
        );
    }
    let section = |out: &mut String, header: &str, lines: Vec<String>| {
        if !lines.is_empty() {
            let _ = writeln!(out, "\n[ {header} ]");
            for line in lines {
                out.push_str(&line);
                out.push('\n');
            }
        }
    };
    let bonds = m.bonds.iter().map(|&t| {
        let b = &system.bonds[t];
        format!(
            "  {}  {}  1  {}  {}",
            l(b.atoms[0]),
            l(b.atoms[1]),
            exact(b.length_nm),
            exact(b.k_kj_per_mol_nm2)
        )
    });
    let urey_bradley = m.urey_bradley.iter().map(|&t| {
        let b = &system.urey_bradley[t];
        format!(
            "  {}  {}  6  {}  {}",
            l(b.atoms[0]),
            l(b.atoms[1]),
            exact(b.length_nm),
            exact(b.k_kj_per_mol_nm2)
        )
    });
    section(out, "bonds", bonds.chain(urey_bradley).collect());
    let pairs = m.pairs14.iter().map(|&t| {
        let p = &system.pairs14[t];
        let [i, j] = p.atoms;
        let s6 = p.sigma_nm.powi(6);
        let (c6, c12) = (
            4.0 * p.epsilon_kj_per_mol * s6,
            4.0 * p.epsilon_kj_per_mol * s6 * s6,
        );
        let product = system.charges_e[i] * system.charges_e[j];
        if p.charge_product_e2 == product {
            format!("  {}  {}  1  {}  {}", l(i), l(j), exact(c6), exact(c12))
        } else {
            format!(
                "  {}  {}  2  1.0  1.0  {}  {}  {}",
                l(i),
                l(j),
                exact(p.charge_product_e2),
                exact(c6),
                exact(c12)
            )
        }
    });
    section(out, "pairs", pairs.collect());
    let angles = m.angles.iter().map(|&t| {
        let a = &system.angles[t];
        format!(
            "  {}  {}  {}  1  {}  {}",
            l(a.atoms[0]),
            l(a.atoms[1]),
            l(a.atoms[2]),
            exact(a.angle_rad.to_degrees()),
            exact(a.k_kj_per_mol_rad2)
        )
    });
    section(out, "angles", angles.collect());
    let propers = m.torsions.iter().map(|&t| {
        let d = &system.torsions[t];
        let [i, j, k, q] = d.atoms.map(l);
        format!(
            "  {i}  {j}  {k}  {q}  9  {}  {}  {}",
            exact(d.phase_rad.to_degrees()),
            exact(d.k_kj_per_mol),
            d.periodicity
        )
    });
    let impropers = m.impropers.iter().map(|&t| {
        let d = &system.impropers[t];
        let [i, j, k, q] = d.atoms.map(l);
        format!(
            "  {i}  {j}  {k}  {q}  2  {}  {}",
            exact(d.angle_rad.to_degrees()),
            exact(2.0 * d.k_kj_per_mol_rad2)
        )
    });
    section(out, "dihedrals", propers.chain(impropers).collect());
    match settle_distances(system, m).filter(|_| settle) {
        Some((d_oh, d_hh)) => section(
            out,
            "settles",
            vec![format!("  1  1  {}  {}", exact(d_oh), exact(d_hh))],
        ),
        None => {
            let constraints = m.constraints.iter().map(|&t| {
                let c = &system.constraints[t];
                format!(
                    "  {}  {}  1  {}",
                    l(c.atoms[0]),
                    l(c.atoms[1]),
                    exact(c.distance_nm)
                )
            });
            section(out, "constraints", constraints.collect());
        }
    }
    let mut excluded: Vec<Vec<usize>> = vec![Vec::new(); m.atoms.len()];
    for &t in &m.exclusions {
        let [i, j] = system.exclusions[t];
        excluded[i.min(j) - start].push(l(i.max(j)));
    }
    let exclusions = excluded
        .iter()
        .enumerate()
        .filter(|(_, js)| !js.is_empty())
        .map(|(i, js)| {
            let mut line = format!("  {}", i + 1);
            for j in js {
                let _ = write!(line, "  {j}");
            }
            line
        });
    section(out, "exclusions", exclusions.collect());
    let position_restraints = m.restraints.iter().map(|&t| {
        let r = &restraints[t];
        let [kx, ky, kz] = r.k_kj_per_mol_nm2.map(exact);
        format!("  {}  1  {kx}  {ky}  {kz}", l(r.atom))
    });
    section(out, "position_restraints", position_restraints.collect());
    out.push('\n');
}

/// A name cut to GROMACS's 5-character columns.
fn gro_field(name: &str) -> String {
    let name = if name.is_empty() { "X" } else { name };
    name.chars().take(5).collect()
}

/// A `.gro` file with nine decimals (GROMACS reads the precision from the spacing of the decimal
/// points of the first atom line): positions to 1e-9 nm, velocities to 1e-10 nm/ps.
pub fn coordinates(
    title: &str,
    names: &[AtomName],
    positions_nm: &[Vec3],
    velocities_nm_per_ps: Option<&[Vec3]>,
    box_nm: Vec3,
) -> String {
    let mut out = format!("{title}\n{:5}\n", positions_nm.len());
    for (i, (a, r)) in names.iter().zip(positions_nm).enumerate() {
        let _ = write!(
            out,
            "{:>5}{:<5}{:>5}{:>5}{:14.9}{:14.9}{:14.9}",
            a.residue_number.rem_euclid(100_000),
            gro_field(&a.residue_name),
            gro_field(&a.name),
            (i + 1) % 100_000,
            r[0],
            r[1],
            r[2]
        );
        if let Some(v) = velocities_nm_per_ps {
            let _ = write!(out, "{:14.10}{:14.10}{:14.10}", v[i][0], v[i][1], v[i][2]);
        }
        out.push('\n');
    }
    let _ = writeln!(
        out,
        "{:14.9}{:14.9}{:14.9}",
        box_nm[0], box_nm[1], box_nm[2]
    );
    out
}

/// One pull group per (constant force, atom mass): GROMACS spreads a pull force over a group by
/// mass, so within a group of equal masses each atom gets the same force.
pub struct PullGroup {
    pub name: String,
    pub atoms: Vec<usize>,
    /// The group's atom nearest its centre (minimum image from its first atom).
    pub central_atom: usize,
    /// Total force on the group, kJ/mol/nm.
    pub force_kj_per_mol_nm: Vec3,
}

fn pull_groups(model: &Model) -> Vec<PullGroup> {
    let mut groups = Vec::new();
    for (f, term) in model.constant_forces.iter().enumerate() {
        let mut by_mass: Vec<(f64, Vec<usize>)> = Vec::new();
        for &atom in &term.atoms {
            let mass = model.system.masses_amu[atom];
            match by_mass.iter_mut().find(|(m, _)| *m == mass) {
                Some((_, atoms)) => atoms.push(atom),
                None => by_mass.push((mass, vec![atom])),
            }
        }
        if term.force_kj_per_mol_nm == [0.0; 3] {
            continue;
        }
        for (g, (_, atoms)) in by_mass.into_iter().enumerate() {
            let n = atoms.len() as f64;
            groups.push(PullGroup {
                name: format!("Force{}_mass{}", f + 1, g + 1),
                central_atom: central_atom(&atoms, model.positions_nm, model.system.box_nm),
                force_kj_per_mol_nm: term.force_kj_per_mol_nm.map(|x| x * n),
                atoms,
            });
        }
    }
    groups
}

/// The atom of `atoms` nearest their centre, positions taken as minimum images of the first.
fn central_atom(atoms: &[usize], positions: &[Vec3], box_nm: Vec3) -> usize {
    let origin = positions[atoms[0]];
    let image = |i: usize| -> Vec3 {
        std::array::from_fn(|a| {
            let d = positions[i][a] - origin[a];
            d - box_nm[a] * (d / box_nm[a]).round()
        })
    };
    let n = atoms.len() as f64;
    let mut centre = [0.0; 3];
    for &i in atoms {
        let r = image(i);
        for a in 0..3 {
            centre[a] += r[a] / n;
        }
    }
    let distance2 = |i: usize| {
        let r = image(i);
        (0..3).map(|a| (r[a] - centre[a]).powi(2)).sum::<f64>()
    };
    *atoms
        .iter()
        .min_by(|&&i, &&j| distance2(i).total_cmp(&distance2(j)))
        .expect("a pull group has atoms")
}

fn index(model: &Model, dynamics: &Dynamics, pull: &[PullGroup]) -> String {
    let mut out = String::new();
    let mut group = |name: &str, atoms: &[usize]| {
        let _ = writeln!(out, "[ {name} ]");
        for chunk in atoms.chunks(15) {
            let line: Vec<String> = chunk.iter().map(|a| (a + 1).to_string()).collect();
            let _ = writeln!(out, "{}", line.join(" "));
        }
        out.push('\n');
    };
    let all: Vec<usize> = (0..model.system.n_atoms()).collect();
    group("System", &all);
    if dynamics.frame_every_steps > 0 {
        group("Trajectory", &dynamics.frame_atoms);
    }
    for (name, atoms) in &model.groups {
        group(name, atoms);
    }
    for p in pull {
        group(&p.name, &p.atoms);
    }
    out
}

/// Whether a bond joins atoms more than half a box edge apart in the stored positions: a
/// molecule bonded to its own periodic image (md.assemble's and silica.anneal's slabs).
fn has_periodic_molecule(model: &Model) -> bool {
    let box_nm = model.system.box_nm;
    (model.system.bonds.iter()).any(|bond| {
        let [i, j] = bond.atoms;
        (0..3)
            .any(|a| (model.positions_nm[i][a] - model.positions_nm[j][a]).abs() > 0.5 * box_nm[a])
    })
}

/// A run setting (a cutoff, a temperature) to 12 significant digits: 1.2, not the
/// 1.2000000000000002 of 12 Å × 0.1.
fn setting(x: f64) -> String {
    exact(format!("{x:.11e}").parse().unwrap_or(x))
}

fn parameters(model: &Model, dynamics: &Dynamics, pull: &[PullGroup], triangles: bool) -> String {
    let s = &model.settings;
    let mut out = String::from("; GROMACS run parameters written by cpdmd's md.export\n");
    let mut set = |key: &str, value: String| {
        let _ = writeln!(out, "{key:<24} = {value}");
    };
    let dt = dynamics.time_step_ps;
    let mts_factor = dynamics.short_range_every.max(1);
    match dynamics.thermostat {
        Thermostat::Langevin => {
            set("integrator", "sd".into());
            set("tc-grps", "System".into());
            set("tau-t", setting(1.0 / dynamics.friction_per_ps));
            set("ref-t", setting(dynamics.temperature_k));
            set("ld-seed", (dynamics.seed % (i32::MAX as u64)).to_string());
        }
        Thermostat::None => {
            set("integrator", "md".into());
            set("tcoupl", "no".into());
        }
    }
    set("dt", setting(dt));
    set("nsteps", dynamics.steps.to_string());
    if dynamics.long_range_every > 1 {
        let level2 = if mts_factor > 1 {
            "longrange-nonbonded nonbonded pair"
        } else {
            "longrange-nonbonded"
        };
        set("mts", "yes".into());
        set("mts-levels", "2".into());
        set("mts-level2-forces", level2.into());
        set(
            "mts-level2-factor",
            (if mts_factor > 1 {
                mts_factor
            } else {
                dynamics.long_range_every
            })
            .to_string(),
        );
    }
    match model.velocities_nm_per_ps {
        Some(_) => {
            set("continuation", "yes".into());
            set("gen-vel", "no".into());
        }
        None => {
            set("gen-vel", "yes".into());
            set("gen-temp", setting(dynamics.temperature_k));
            set("gen-seed", (dynamics.seed % (i32::MAX as u64)).to_string());
        }
    }
    if dynamics.remove_com_every > 0 {
        set("comm-mode", "Linear".into());
        set("nstcomm", dynamics.remove_com_every.to_string());
    } else {
        set("comm-mode", "None".into());
    }
    set("nstcalcenergy", dynamics.report_every_steps.to_string());
    set("nstenergy", dynamics.report_every_steps.to_string());
    set("nstlog", dynamics.report_every_steps.to_string());
    if dynamics.frame_every_steps > 0 {
        set("nstxout-compressed", dynamics.frame_every_steps.to_string());
        set("compressed-x-grps", "Trajectory".into());
    }
    set("pbc", "xyz".into());
    if has_periodic_molecule(model) {
        // A silica slab bonded across the lateral boundaries is one infinite molecule: GROMACS
        // takes its bonds at the minimum image only with periodic-molecules.
        set("periodic-molecules", "yes".into());
    }
    set("cutoff-scheme", "Verlet".into());
    set("rcoulomb", setting(s.cutoff_nm));
    set("rvdw", setting(s.cutoff_nm));
    set("vdwtype", "Cut-off".into());
    match s.switch {
        LennardJonesSwitch::Potential { switch_nm } | LennardJonesSwitch::Namd { switch_nm } => {
            set("vdw-modifier", "Potential-switch".into());
            set("rvdw-switch", setting(switch_nm));
        }
        LennardJonesSwitch::None => set("vdw-modifier", "None".into()),
    }
    set("DispCorr", "no".into());
    match s.electrostatics {
        Electrostatics::Pme {
            grid,
            order,
            ewald_tolerance,
        } => {
            set("coulombtype", "PME".into());
            // No shift of the real-space Coulomb at the cutoff: this engine has none.
            set("coulomb-modifier", "None".into());
            set("ewald-rtol", setting(ewald_tolerance));
            set("pme-order", order.to_string());
            set("fourier-nx", grid[0].to_string());
            set("fourier-ny", grid[1].to_string());
            set("fourier-nz", grid[2].to_string());
        }
        Electrostatics::None => {
            set("coulombtype", "Cut-off".into());
            set("coulomb-modifier", "None".into());
        }
    }
    set("constraints", "none".into());
    set("constraint-algorithm", "lincs".into());
    if triangles {
        // Rigid waters beyond the SETTLE block are constraint triangles.
        set("lincs-order", "8".into());
        set("lincs-iter", "2".into());
    }
    if !model.restraints.is_empty() {
        set("refcoord-scaling", "no".into());
    }
    if !pull.is_empty() {
        set("pull", "yes".into());
        set("pull-pbc-ref-prev-step-com", "yes".into());
        set("pull-ngroups", pull.len().to_string());
        set("pull-ncoords", pull.len().to_string());
        for (g, p) in pull.iter().enumerate() {
            let n = g + 1;
            let f = p.force_kj_per_mol_nm;
            let magnitude = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            set(&format!("pull-group{n}-name"), p.name.clone());
            // A group may span the box: its centre is followed from the previous step's, with
            // the atom nearest its centre as the first reference.
            set(
                &format!("pull-group{n}-pbcatom"),
                (p.central_atom + 1).to_string(),
            );
            set(&format!("pull-coord{n}-type"), "constant-force".into());
            set(&format!("pull-coord{n}-geometry"), "direction".into());
            set(&format!("pull-coord{n}-groups"), format!("0 {n}"));
            set(&format!("pull-coord{n}-origin"), "0 0 0".into());
            set(
                &format!("pull-coord{n}-vec"),
                format!("{} {} {}", exact(f[0]), exact(f[1]), exact(f[2])),
            );
            // The pull potential is k x along the vector: k = −|F| pushes along it.
            set(&format!("pull-coord{n}-k"), exact(-magnitude));
        }
    }
    out
}
