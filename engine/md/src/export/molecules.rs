//! A [`System`] cut into molecules, and runs of identical molecules: what a GROMACS topology
//! needs (`[ moleculetype ]` blocks and the `[ molecules ]` counts).
//!
//! A molecule is a contiguous range of atoms that no term links to an atom outside it: the
//! connected components of every bonded term, 1-4 pair, exclusion, constraint and restraint,
//! merged where their index ranges overlap (GROMACS needs each molecule to be one range). Two
//! molecules are of one type when every per-atom value and every term, in local indices, is
//! equal bit for bit, so that writing a type once and repeating it loses nothing.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::ops::Range;

use crate::system::System;

/// A harmonic position restraint on one atom, per axis force constant (0 where the axis is
/// free), kJ/mol/nm²; the reference position is the structure's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AtomRestraint {
    pub atom: usize,
    pub k_kj_per_mol_nm2: [f64; 3],
}

/// The atoms of one molecule and the indices (into the system's lists) of its terms.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Molecule {
    pub atoms: Range<usize>,
    pub bonds: Vec<usize>,
    pub urey_bradley: Vec<usize>,
    pub angles: Vec<usize>,
    pub torsions: Vec<usize>,
    pub impropers: Vec<usize>,
    pub pairs14: Vec<usize>,
    pub exclusions: Vec<usize>,
    pub constraints: Vec<usize>,
    pub restraints: Vec<usize>,
}

/// Consecutive molecules of one type: `count` copies starting at `molecules[first]`.
#[derive(Clone, Debug, PartialEq)]
pub struct MoleculeRun {
    /// Index of the type (the first molecule of its kind, in order of appearance).
    pub type_index: usize,
    pub first: usize,
    pub count: usize,
}

/// The system's molecules, their distinct types and the runs that spell the system out.
#[derive(Clone, Debug, PartialEq)]
pub struct Molecules {
    pub molecules: Vec<Molecule>,
    /// For each type, the index of a molecule of it (its first occurrence).
    pub types: Vec<usize>,
    pub runs: Vec<MoleculeRun>,
}

/// Union–find with path halving.
struct Components(Vec<usize>);

impl Components {
    fn root(&mut self, mut i: usize) -> usize {
        while self.0[i] != i {
            self.0[i] = self.0[self.0[i]];
            i = self.0[i];
        }
        i
    }

    fn join(&mut self, atoms: &[usize]) {
        let first = self.root(atoms[0]);
        for &a in &atoms[1..] {
            let r = self.root(a);
            if r != first {
                self.0[r] = first;
            }
        }
    }
}

/// Every term's atoms, list by list, in the order of [`Molecule`]'s fields.
fn term_atoms<'a>(
    system: &'a System,
    restraints: &'a [AtomRestraint],
) -> [Box<dyn Iterator<Item = Vec<usize>> + 'a>; 9] {
    [
        Box::new(system.bonds.iter().map(|t| t.atoms.to_vec())),
        Box::new(system.urey_bradley.iter().map(|t| t.atoms.to_vec())),
        Box::new(system.angles.iter().map(|t| t.atoms.to_vec())),
        Box::new(system.torsions.iter().map(|t| t.atoms.to_vec())),
        Box::new(system.impropers.iter().map(|t| t.atoms.to_vec())),
        Box::new(system.pairs14.iter().map(|t| t.atoms.to_vec())),
        Box::new(system.exclusions.iter().map(|t| t.to_vec())),
        Box::new(system.constraints.iter().map(|t| t.atoms.to_vec())),
        Box::new(restraints.iter().map(|r| vec![r.atom])),
    ]
}

/// The molecule ranges: components of the term graph, merged where their ranges overlap.
fn molecule_ranges(system: &System, restraints: &[AtomRestraint]) -> Vec<Range<usize>> {
    let n = system.n_atoms();
    let mut components = Components((0..n).collect());
    for list in term_atoms(system, restraints) {
        for atoms in list {
            components.join(&atoms);
        }
    }
    // The last atom of each component; a range ends where no atom before it reaches further.
    let mut last = vec![0; n];
    for i in 0..n {
        let r = components.root(i);
        last[r] = last[r].max(i);
    }
    let mut ranges = Vec::new();
    let (mut start, mut reach) = (0, 0);
    for i in 0..n {
        reach = reach.max(last[components.root(i)]);
        if reach == i {
            ranges.push(start..i + 1);
            start = i + 1;
        }
    }
    ranges
}

/// Cuts `system` into molecules and finds the runs of identical ones. `atom_labels` (atom and
/// residue names, one per atom) take part in the identity, so that a written type also carries
/// the right names; `restraints` are the restrained atoms.
pub fn molecules(
    system: &System,
    atom_labels: &[String],
    restraints: &[AtomRestraint],
) -> Molecules {
    let ranges = molecule_ranges(system, restraints);
    let mut molecule_of = vec![0; system.n_atoms()];
    for (m, range) in ranges.iter().enumerate() {
        molecule_of[range.clone()].fill(m);
    }
    let mut molecules: Vec<Molecule> = ranges
        .into_iter()
        .map(|atoms| Molecule {
            atoms,
            ..Default::default()
        })
        .collect();
    for (list, atoms_of_terms) in term_atoms(system, restraints).into_iter().enumerate() {
        for (term, atoms) in atoms_of_terms.enumerate() {
            let m = &mut molecules[molecule_of[atoms[0]]];
            let field = match list {
                0 => &mut m.bonds,
                1 => &mut m.urey_bradley,
                2 => &mut m.angles,
                3 => &mut m.torsions,
                4 => &mut m.impropers,
                5 => &mut m.pairs14,
                6 => &mut m.exclusions,
                7 => &mut m.constraints,
                _ => &mut m.restraints,
            };
            field.push(term);
        }
    }
    let signatures: Vec<Signature> = molecules
        .iter()
        .map(|m| Signature::of(system, atom_labels, restraints, m))
        .collect();
    let mut types: Vec<usize> = Vec::new();
    let mut runs: Vec<MoleculeRun> = Vec::new();
    for (m, signature) in signatures.iter().enumerate() {
        if let Some(run) = runs.last_mut()
            && signatures[types[run.type_index]] == *signature
        {
            run.count += 1;
            continue;
        }
        let type_index = match types.iter().position(|&t| signatures[t] == *signature) {
            Some(t) => t,
            None => {
                types.push(m);
                types.len() - 1
            }
        };
        runs.push(MoleculeRun {
            type_index,
            first: m,
            count: 1,
        });
    }
    Molecules {
        molecules,
        types,
        runs,
    }
}

/// Everything that makes a molecule what it is, in local atom indices, with every number as its
/// bits. A hash speeds up the comparison; equality compares the full content.
#[derive(PartialEq)]
struct Signature {
    hash: u64,
    content: Vec<u64>,
    labels: Vec<String>,
}

impl Signature {
    fn of(system: &System, labels: &[String], restraints: &[AtomRestraint], m: &Molecule) -> Self {
        let start = m.atoms.start;
        let local = |i: usize| (i - start) as u64;
        // A pair, angle or dihedral read backwards is the same term; impropers keep their order
        // (the first atom is the centre).
        let forwards = |atoms: &[usize]| -> Vec<u64> {
            let mut a: Vec<u64> = atoms.iter().map(|&i| local(i)).collect();
            if a.first() > a.last() {
                a.reverse();
            }
            a
        };
        let mut c: Vec<u64> = vec![m.atoms.len() as u64];
        for i in m.atoms.clone() {
            c.extend([
                system.masses_amu[i].to_bits(),
                system.charges_e[i].to_bits(),
                system.lennard_jones.type_of_atom[i] as u64,
            ]);
        }
        // Each list as a sorted set of records: molecules whose terms are listed in another
        // order are still of one type.
        let mut section = |mut records: Vec<Vec<u64>>| {
            records.sort_unstable();
            c.push(u64::MAX - records.len() as u64);
            c.extend(records.into_iter().flatten());
        };
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
        let record = |atoms: Vec<u64>, values: &[f64]| [atoms, bits(values)].concat();
        section(
            m.bonds
                .iter()
                .map(|&t| {
                    let b = &system.bonds[t];
                    record(forwards(&b.atoms), &[b.length_nm, b.k_kj_per_mol_nm2])
                })
                .collect(),
        );
        section(
            m.urey_bradley
                .iter()
                .map(|&t| {
                    let b = &system.urey_bradley[t];
                    record(forwards(&b.atoms), &[b.length_nm, b.k_kj_per_mol_nm2])
                })
                .collect(),
        );
        section(
            m.angles
                .iter()
                .map(|&t| {
                    let a = &system.angles[t];
                    record(forwards(&a.atoms), &[a.angle_rad, a.k_kj_per_mol_rad2])
                })
                .collect(),
        );
        section(
            m.torsions
                .iter()
                .map(|&t| {
                    let d = &system.torsions[t];
                    let mut r = record(forwards(&d.atoms), &[d.phase_rad, d.k_kj_per_mol]);
                    r.push(d.periodicity as u64);
                    r
                })
                .collect(),
        );
        section(
            m.impropers
                .iter()
                .map(|&t| {
                    let d = &system.impropers[t];
                    let atoms = d.atoms.iter().map(|&i| local(i)).collect();
                    record(atoms, &[d.angle_rad, d.k_kj_per_mol_rad2])
                })
                .collect(),
        );
        section(
            m.pairs14
                .iter()
                .map(|&t| {
                    let p = &system.pairs14[t];
                    let values = [p.charge_product_e2, p.sigma_nm, p.epsilon_kj_per_mol];
                    record(forwards(&p.atoms), &values)
                })
                .collect(),
        );
        section(
            m.exclusions
                .iter()
                .map(|&t| forwards(&system.exclusions[t]))
                .collect(),
        );
        section(
            m.constraints
                .iter()
                .map(|&t| {
                    let k = &system.constraints[t];
                    record(forwards(&k.atoms), &[k.distance_nm])
                })
                .collect(),
        );
        section(
            m.restraints
                .iter()
                .map(|&t| {
                    let r = &restraints[t];
                    record(vec![local(r.atom)], &r.k_kj_per_mol_nm2)
                })
                .collect(),
        );
        let labels = labels[m.atoms.clone()].to_vec();
        let mut hasher = DefaultHasher::new();
        c.hash(&mut hasher);
        labels.hash(&mut hasher);
        Signature {
            hash: hasher.finish(),
            content: c,
            labels,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forcefield::{BuildOptions, ForceField, build_system};
    use crate::pdb::PdbStructure;

    fn water_box() -> (System, Vec<String>) {
        let pdb = PdbStructure::parse(crate::structures::WATER_BOX_PDB).unwrap();
        let system = build_system(
            &pdb,
            &ForceField::charmm36_dmpc_tip3p(),
            &BuildOptions::default(),
        )
        .unwrap();
        let labels = pdb
            .atoms
            .iter()
            .map(|a| format!("{} {}", a.residue_name, a.name))
            .collect();
        (system, labels)
    }

    #[test]
    fn a_water_box_is_one_run_of_one_water_type() {
        let (system, labels) = water_box();
        let m = molecules(&system, &labels, &[]);
        assert_eq!(m.molecules.len(), system.n_atoms() / 3);
        assert_eq!(m.types.len(), 1);
        assert_eq!(m.runs.len(), 1);
        assert_eq!(m.runs[0].count, m.molecules.len());
        let water = &m.molecules[0];
        assert_eq!(water.atoms, 0..3);
        assert_eq!(water.constraints.len(), 3);
        assert_eq!(water.exclusions.len(), 3);
    }

    #[test]
    fn a_restrained_molecule_is_its_own_type_and_splits_the_run() {
        let (system, labels) = water_box();
        let restraints = [AtomRestraint {
            atom: 30,
            k_kj_per_mol_nm2: [0.0, 0.0, 1000.0],
        }];
        let m = molecules(&system, &labels, &restraints);
        assert_eq!(m.types.len(), 2);
        let counts: Vec<(usize, usize)> = m.runs.iter().map(|r| (r.type_index, r.count)).collect();
        assert_eq!(counts, vec![(0, 10), (1, 1), (0, m.molecules.len() - 11)]);
        assert_eq!(m.molecules[10].restraints, vec![0]);
    }

    #[test]
    fn terms_that_reach_back_merge_ranges_into_one_molecule() {
        let (mut system, labels) = water_box();
        // A (made-up) exclusion between the first and the third water joins the three.
        system.exclusions.push([0, 6]);
        let m = molecules(&system, &labels, &[]);
        assert_eq!(m.molecules[0].atoms, 0..9);
        assert_eq!(m.molecules[1].atoms, 9..12);
        assert_eq!(m.molecules.len(), system.n_atoms() / 3 - 2);
    }
}
