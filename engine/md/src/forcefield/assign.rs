//! Building the [`System`]: parameters for every bond, angle, torsion and atom of a matched
//! topology, by the rules of OpenMM's force generators (`app/forcefield.py`):
//!
//! - **Bonds** (`HarmonicBondGenerator`): the first entry in file order whose two types match the
//!   bond in either direction; entries with k = 0 give no term. A constrained bond gives a
//!   constraint at the entry's length and no term.
//! - **Angles** (`HarmonicAngleGenerator`): every i–j–k with i, k bonded to j (stored i < k); the
//!   first entry with the middle type and the end types in either direction. A constrained angle
//!   (rigid water) gives the constraint i–k at √(l₁² + l₂² − 2 l₁ l₂ cos θ₀) from its two bond
//!   lengths, and no term.
//! - **Urey–Bradley** (`AmoebaUreyBradleyGenerator`): for every unconstrained angle, the first
//!   entry whose three types equal the angle's, forwards or backwards; a spring i–k of length d and
//!   constant 2k.
//! - **Proper torsions** (`PeriodicTorsionGenerator`): every path i–j–k–l of distinct atoms (stored
//!   i < l); the first matching entry without wildcards, else the first with; one term per
//!   (periodicity, phase, k) with k ≠ 0. (OpenMM walks bond and proper entries in the order of a
//!   Python set of their indices, not always file order; it decides only between entries that match
//!   the same types with different parameters, and the vendored file has none.)
//! - **Impropers** (`_matchImproper`): for every atom with three or more neighbours, every three of
//!   its neighbours (central atom first); the entry whose first type is the central atom's and
//!   whose other three match the neighbours in some order (tried in itertools' permutation order).
//!   The last entry without wildcards in file order wins, else the first with wildcards. The atoms
//!   are then ordered by the entry's `ordering`: CHARMM (central atom first, the others in the
//!   entry's order) or OpenMM's default, AMBER-like rule (central atom third; of the two before it,
//!   equal elements by index, else carbon first, else the lighter last, masses from the atom
//!   types). Periodic impropers reuse, for four atoms of the same types, the atom order found for
//!   the first (OpenMM's cache).
//! - **CMAP**: any five-atom chain an entry matches makes the build fail (not supported).
//! - **Charges** from the templates (or the NonbondedForce per type); **Lennard-Jones** from the
//!   LennardJonesForce per type (or the NonbondedForce's σ, ε), types with equal (σ, ε) merged
//!   unless an NBFixPair names them; an NBFixPair whose two types both occur makes the build fail.
//! - **Exclusions**: every pair within three bonds. **1-4 pairs**: those three bonds apart and not
//!   closer, with charge product `coulomb14scale · q_i q_j` and σ = (σ14_i + σ14_j)/2,
//!   ε = `lj14scale` · √(ε14_i ε14_j).

use std::collections::{HashMap, HashSet};

use super::templates::{Matching, is_water_name, match_residues};
use super::{
    BuildOptions, ForceField, ForceFieldError, ImproperOrdering, LennardJonesType, TypeSet,
};
use crate::pdb::PdbStructure;
use crate::system::{
    DistanceConstraint, HarmonicAngle, HarmonicBond, HarmonicImproper, LennardJonesTable, Pair14,
    PeriodicTorsion, System,
};

/// The matched topology with per-atom types: what the generators read.
struct Topology<'a> {
    ff: &'a ForceField,
    /// Atom type of each atom.
    types: Vec<usize>,
    /// Element symbol of each atom (upper case), from its atom type.
    elements: Vec<String>,
    bonds: Vec<[usize; 2]>,
    /// Sorted neighbour lists.
    neighbours: Vec<Vec<usize>>,
}

impl Topology<'_> {
    fn mass(&self, atom: usize) -> f64 {
        self.ff.atom_types[self.types[atom]].mass_amu
    }
}

/// Applies a force field to a PDB structure (positions are not used; the box comes from CRYST1).
pub fn build_system(
    pdb: &PdbStructure,
    ff: &ForceField,
    options: &BuildOptions,
) -> Result<System, ForceFieldError> {
    let box_nm = pdb.box_nm.ok_or_else(|| {
        ForceFieldError::Build("the PDB has no CRYST1 record, so no periodic box".into())
    })?;
    let Matching {
        template_of_residue,
        template_atom,
        bonds,
    } = match_residues(pdb, ff)?;
    let n = pdb.atoms.len();

    let mut types = vec![0usize; n];
    let mut template_charges = vec![None; n];
    let mut rigid_atom = vec![false; n];
    for (r, residue) in pdb.residues.iter().enumerate() {
        let template = &ff.templates[template_of_residue[r]];
        let rigid = options.rigid_water && template.rigid_water && is_water_name(&residue.name);
        for a in residue.atoms.clone() {
            let atom = &template.atoms[template_atom[a]];
            types[a] = atom.type_index;
            template_charges[a] = atom.charge_e;
            rigid_atom[a] = rigid;
        }
    }
    let elements: Vec<String> = types
        .iter()
        .map(|&t| ff.atom_types[t].element.to_ascii_uppercase())
        .collect();
    let mut neighbours = vec![Vec::new(); n];
    for &[a, b] in &bonds {
        neighbours[a].push(b);
        neighbours[b].push(a);
    }
    for list in &mut neighbours {
        list.sort_unstable();
        list.dedup();
    }
    let topology = Topology {
        ff,
        types,
        elements,
        bonds,
        neighbours,
    };

    let angles = unique_angles(&topology.neighbours);
    let propers = unique_propers(&topology.neighbours);
    refuse_cmap(&topology, &propers)?;

    let mut constraints = Constraints::default();
    let bond_constrained: Vec<bool> = topology
        .bonds
        .iter()
        .map(|&[a, b]| {
            (rigid_atom[a] && rigid_atom[b])
                || (options.constrain_bonds_to_hydrogen
                    && (topology.elements[a] == "H" || topology.elements[b] == "H"))
        })
        .collect();
    let (bond_terms, bond_lengths) = assign_bonds(&topology, &bond_constrained, &mut constraints)?;
    let angle_constrained: Vec<bool> = angles
        .iter()
        .map(|angle| angle.iter().all(|&a| rigid_atom[a]))
        .collect();
    let angle_terms = assign_angles(
        &topology,
        &angles,
        &angle_constrained,
        &bond_lengths,
        &mut constraints,
    )?;
    let urey_bradley = assign_urey_bradley(&topology, &angles, &angle_constrained);
    let mut torsions = assign_propers(&topology, &propers);
    let improper_sites = improper_sites(&topology.neighbours);
    torsions.extend(assign_periodic_impropers(&topology, &improper_sites));
    let impropers = assign_harmonic_impropers(&topology, &improper_sites);

    let charges = charges(&topology, &template_charges)?;
    let lj = lennard_jones_per_atom(&topology)?;
    let lennard_jones = lennard_jones_table(&topology, &lj)?;
    let (exclusions, one_four) = exclusions_and_14(&topology.neighbours);
    let (coulomb14scale, lj14scale) = scales(ff);
    let pairs14 = one_four
        .iter()
        .map(|&[i, j]| {
            let (a, b) = (&lj[i], &lj[j]);
            Pair14 {
                atoms: [i, j],
                charge_product_e2: coulomb14scale * charges[i] * charges[j],
                sigma_nm: 0.5 * (a.sigma14_nm + b.sigma14_nm),
                epsilon_kj_per_mol: lj14scale * (a.epsilon14_kj * b.epsilon14_kj).sqrt(),
            }
        })
        .collect();

    Ok(System {
        box_nm,
        masses_amu: (0..n).map(|a| topology.mass(a)).collect(),
        charges_e: charges,
        lennard_jones,
        bonds: bond_terms,
        urey_bradley,
        angles: angle_terms,
        torsions,
        impropers,
        pairs14,
        exclusions,
        constraints: constraints.list,
    })
}

/// Constraints without duplicates (OpenMM's `_SystemData.addConstraint`).
#[derive(Default)]
struct Constraints {
    list: Vec<DistanceConstraint>,
    index: HashMap<[usize; 2], usize>,
}

impl Constraints {
    fn add(&mut self, a: usize, b: usize, distance_nm: f64) -> Result<(), ForceFieldError> {
        let key = [a.min(b), a.max(b)];
        if let Some(&i) = self.index.get(&key) {
            if self.list[i].distance_nm != distance_nm {
                return Err(ForceFieldError::Build(format!(
                    "two constraints between atoms {a} and {b} with different distances"
                )));
            }
            return Ok(());
        }
        self.index.insert(key, self.list.len());
        self.list.push(DistanceConstraint {
            atoms: [a, b],
            distance_nm,
        });
        Ok(())
    }
}

/// Every angle i–j–k (j the vertex, i < k), sorted: the set OpenMM builds from the bonds.
fn unique_angles(neighbours: &[Vec<usize>]) -> Vec<[usize; 3]> {
    let mut angles = Vec::new();
    for (j, list) in neighbours.iter().enumerate() {
        for (x, &i) in list.iter().enumerate() {
            for &k in &list[x + 1..] {
                angles.push([i, j, k]);
            }
        }
    }
    angles.sort_unstable();
    angles
}

/// Every path i–j–k–l of four distinct atoms, written with i < l, sorted.
fn unique_propers(neighbours: &[Vec<usize>]) -> Vec<[usize; 4]> {
    let mut propers = Vec::new();
    for (j, list) in neighbours.iter().enumerate() {
        for &k in list {
            if k <= j {
                continue;
            }
            for &i in &neighbours[j] {
                if i == k {
                    continue;
                }
                for &l in &neighbours[k] {
                    if l == j || l == i {
                        continue;
                    }
                    propers.push(if i < l { [i, j, k, l] } else { [l, k, j, i] });
                }
            }
        }
    }
    propers.sort_unstable();
    propers
}

/// (central atom, three of its neighbours) for every atom with three or more neighbours, in
/// itertools.combinations order.
fn improper_sites(neighbours: &[Vec<usize>]) -> Vec<[usize; 4]> {
    let mut sites = Vec::new();
    for (atom, list) in neighbours.iter().enumerate() {
        let m = list.len();
        if m < 3 {
            continue;
        }
        for a in 0..m {
            for b in a + 1..m {
                for c in b + 1..m {
                    sites.push([atom, list[a], list[b], list[c]]);
                }
            }
        }
    }
    sites
}

fn type_names(topology: &Topology, atoms: &[usize]) -> String {
    atoms
        .iter()
        .map(|&a| topology.ff.atom_types[topology.types[a]].name.as_str())
        .collect::<Vec<_>>()
        .join("-")
}

/// Bond terms, and each topology bond's length (None without parameters), in topology order.
fn assign_bonds(
    topology: &Topology,
    constrained: &[bool],
    constraints: &mut Constraints,
) -> Result<(Vec<HarmonicBond>, Vec<Option<f64>>), ForceFieldError> {
    let mut terms = Vec::with_capacity(topology.bonds.len());
    let mut lengths = Vec::with_capacity(topology.bonds.len());
    let mut cache: HashMap<[usize; 2], Option<usize>> = HashMap::new();
    for (b, &[i, j]) in topology.bonds.iter().enumerate() {
        let (ti, tj) = (topology.types[i], topology.types[j]);
        let def = *cache.entry([ti.min(tj), ti.max(tj)]).or_insert_with(|| {
            topology.ff.bonds.iter().position(|d| {
                (d.types[0].contains(ti) && d.types[1].contains(tj))
                    || (d.types[0].contains(tj) && d.types[1].contains(ti))
            })
        });
        let Some(def) = def.map(|d| &topology.ff.bonds[d]) else {
            lengths.push(None);
            continue;
        };
        lengths.push(Some(def.length_nm));
        if constrained[b] {
            constraints.add(i, j, def.length_nm)?;
        } else if def.k != 0.0 {
            terms.push(HarmonicBond {
                atoms: [i, j],
                length_nm: def.length_nm,
                k_kj_per_mol_nm2: def.k,
            });
        }
    }
    Ok((terms, lengths))
}

fn assign_angles(
    topology: &Topology,
    angles: &[[usize; 3]],
    constrained: &[bool],
    bond_lengths: &[Option<f64>],
    constraints: &mut Constraints,
) -> Result<Vec<HarmonicAngle>, ForceFieldError> {
    let bond_index: HashMap<[usize; 2], usize> = topology
        .bonds
        .iter()
        .enumerate()
        .map(|(b, &[i, j])| ([i.min(j), i.max(j)], b))
        .collect();
    let length = |a: usize, b: usize| {
        bond_index
            .get(&[a.min(b), a.max(b)])
            .and_then(|&index| bond_lengths[index])
    };
    let mut terms = Vec::with_capacity(angles.len());
    let mut cache: HashMap<[usize; 3], Option<usize>> = HashMap::new();
    for (index, &[i, j, k]) in angles.iter().enumerate() {
        let (ti, tj, tk) = (topology.types[i], topology.types[j], topology.types[k]);
        let def = *cache
            .entry([ti.min(tk), tj, ti.max(tk)])
            .or_insert_with(|| {
                topology.ff.angles.iter().position(|d| {
                    d.types[1].contains(tj)
                        && ((d.types[0].contains(ti) && d.types[2].contains(tk))
                            || (d.types[0].contains(tk) && d.types[2].contains(ti)))
                })
            });
        let Some(def) = def.map(|d| &topology.ff.angles[d]) else {
            continue;
        };
        if constrained[index] {
            if let (Some(l1), Some(l2)) = (length(i, j), length(j, k)) {
                let distance = (l1 * l1 + l2 * l2 - 2.0 * l1 * l2 * def.angle_rad.cos()).sqrt();
                constraints.add(i, k, distance)?;
            }
        } else if def.k != 0.0 {
            terms.push(HarmonicAngle {
                atoms: [i, j, k],
                angle_rad: def.angle_rad,
                k_kj_per_mol_rad2: def.k,
            });
        }
    }
    Ok(terms)
}

fn assign_urey_bradley(
    topology: &Topology,
    angles: &[[usize; 3]],
    constrained: &[bool],
) -> Vec<HarmonicBond> {
    let mut terms = Vec::new();
    let mut cache: HashMap<[usize; 3], Option<usize>> = HashMap::new();
    for (index, &[i, j, k]) in angles.iter().enumerate() {
        if constrained[index] {
            continue;
        }
        let t = [topology.types[i], topology.types[j], topology.types[k]];
        let def = *cache.entry(t).or_insert_with(|| {
            topology.ff.urey_bradley.iter().position(|d| {
                (0..3).all(|x| d.types[x].contains(t[x]))
                    || (0..3).all(|x| d.types[x].contains(t[2 - x]))
            })
        });
        if let Some(def) = def.map(|d| &topology.ff.urey_bradley[d])
            && def.k != 0.0
        {
            terms.push(HarmonicBond {
                atoms: [i, k],
                length_nm: def.d_nm,
                k_kj_per_mol_nm2: 2.0 * def.k,
            });
        }
    }
    terms
}

fn assign_propers(topology: &Topology, propers: &[[usize; 4]]) -> Vec<PeriodicTorsion> {
    let mut terms = Vec::with_capacity(propers.len());
    let mut cache: HashMap<[usize; 4], Option<usize>> = HashMap::new();
    for &atoms in propers {
        let t = atoms.map(|a| topology.types[a]);
        let reversed = [t[3], t[2], t[1], t[0]];
        let key = t.min(reversed);
        let def = *cache.entry(key).or_insert_with(|| {
            let mut found = None;
            for (index, d) in topology.ff.propers.iter().enumerate() {
                let forward = (0..4).all(|x| d.types[x].contains(t[x]));
                let backward = (0..4).all(|x| d.types[x].contains(t[3 - x]));
                if forward || backward {
                    if !d.has_wildcard() {
                        return Some(index);
                    }
                    found.get_or_insert(index);
                }
            }
            found
        });
        if let Some(def) = def.map(|d| &topology.ff.propers[d]) {
            for term in def.terms.iter().filter(|term| term.k != 0.0) {
                terms.push(PeriodicTorsion {
                    atoms,
                    periodicity: term.periodicity,
                    phase_rad: term.phase_rad,
                    k_kj_per_mol: term.k,
                });
            }
        }
    }
    terms
}

/// itertools.permutations of the positions 1, 2, 3.
const PERMUTATIONS: [[usize; 3]; 6] = [
    [1, 2, 3],
    [1, 3, 2],
    [2, 1, 3],
    [2, 3, 1],
    [3, 1, 2],
    [3, 2, 1],
];

/// OpenMM's `_matchImproper`: the ordered atoms and the index of the winning entry. `types_of`
/// gives an entry's four type sets, `wildcard` whether it has a wildcard, `ordering` its ordering.
fn match_improper<'d, D: 'd>(
    topology: &Topology,
    site: [usize; 4],
    defs: impl Iterator<Item = &'d D>,
    types_of: impl Fn(&D) -> &[TypeSet; 4],
    ordering_of: impl Fn(&D) -> ImproperOrdering,
) -> Option<([usize; 4], usize)> {
    let t = site.map(|a| topology.types[a]);
    let mut found: Option<([usize; 4], usize)> = None;
    for (index, def) in defs.enumerate() {
        let types = types_of(def);
        let wildcard = types.iter().any(TypeSet::is_wildcard);
        if found.is_some() && wildcard {
            continue;
        }
        if !types[0].contains(t[0]) {
            continue;
        }
        for [p2, p3, p4] in PERMUTATIONS {
            if !(types[1].contains(t[p2]) && types[2].contains(t[p3]) && types[3].contains(t[p4])) {
                continue;
            }
            let atoms = if ordering_of(def) == ImproperOrdering::Charmm && !wildcard {
                [site[0], site[p2], site[p3], site[p4]]
            } else {
                // AMBER's rule for the two atoms that come before the central one.
                let (mut a1, mut a2) = (site[p2], site[p3]);
                let (e1, e2) = (&topology.elements[a1], &topology.elements[a2]);
                if e1 == e2 {
                    if a1 > a2 {
                        std::mem::swap(&mut a1, &mut a2);
                    }
                } else if e1 != "C" && (e2 == "C" || topology.mass(a1) < topology.mass(a2)) {
                    std::mem::swap(&mut a1, &mut a2);
                }
                [a1, a2, site[0], site[p4]]
            };
            found = Some((atoms, index));
            break;
        }
    }
    found
}

fn assign_periodic_impropers(topology: &Topology, sites: &[[usize; 4]]) -> Vec<PeriodicTorsion> {
    let defs = &topology.ff.periodic_impropers;
    let mut terms = Vec::new();
    if defs.is_empty() {
        return terms;
    }
    // OpenMM caches, per type quadruple, the positions of the atoms in the matched order.
    let mut cache: HashMap<[usize; 4], Option<([usize; 4], usize)>> = HashMap::new();
    for &site in sites {
        let key = site.map(|a| topology.types[a]);
        let found = match cache.get(&key) {
            Some(&cached) => cached.map(|(positions, def)| (positions.map(|p| site[p]), def)),
            None => {
                let found =
                    match_improper(topology, site, defs.iter(), |d| &d.types, |d| d.ordering);
                let positions = found.map(|(atoms, def)| {
                    (
                        atoms.map(|a| site.iter().position(|&s| s == a).expect("site atom")),
                        def,
                    )
                });
                cache.insert(key, positions);
                found
            }
        };
        if let Some((atoms, def)) = found {
            for term in defs[def].terms.iter().filter(|term| term.k != 0.0) {
                terms.push(PeriodicTorsion {
                    atoms,
                    periodicity: term.periodicity,
                    phase_rad: term.phase_rad,
                    k_kj_per_mol: term.k,
                });
            }
        }
    }
    terms
}

fn assign_harmonic_impropers(topology: &Topology, sites: &[[usize; 4]]) -> Vec<HarmonicImproper> {
    let defs = &topology.ff.harmonic_impropers;
    let mut terms = Vec::new();
    if defs.is_empty() {
        return terms;
    }
    for &site in sites {
        if let Some((atoms, def)) =
            match_improper(topology, site, defs.iter(), |d| &d.types, |d| d.ordering)
        {
            terms.push(HarmonicImproper {
                atoms,
                angle_rad: defs[def].theta0_rad,
                k_kj_per_mol_rad2: defs[def].k,
            });
        }
    }
    terms
}

/// Refuses a system in which a CMAP entry matches a five-atom chain (not supported).
fn refuse_cmap(topology: &Topology, propers: &[[usize; 4]]) -> Result<(), ForceFieldError> {
    let defs = &topology.ff.cmap;
    if defs.is_empty() {
        return Ok(());
    }
    let mut checked: HashSet<[usize; 5]> = HashSet::new();
    for &[i, j, k, l] in propers {
        let extended = topology.neighbours[i]
            .iter()
            .filter(|&&h| h != j)
            .map(move |&h| [h, i, j, k, l])
            .chain(
                topology.neighbours[l]
                    .iter()
                    .filter(|&&m| m != k)
                    .map(move |&m| [i, j, k, l, m]),
            );
        for chain in extended {
            let t = chain.map(|a| topology.types[a]);
            if !checked.insert(t) {
                continue;
            }
            let matches = defs.iter().any(|d| {
                (0..5).all(|x| d.types[x].contains(t[x]))
                    || (0..5).all(|x| d.types[x].contains(t[4 - x]))
            });
            if matches {
                return Err(ForceFieldError::Build(format!(
                    "the CMAP term of types {} applies to atoms {chain:?}: CMAP is not supported",
                    type_names(topology, &chain)
                )));
            }
        }
    }
    Ok(())
}

fn charges(
    topology: &Topology,
    template_charges: &[Option<f64>],
) -> Result<Vec<f64>, ForceFieldError> {
    let nonbonded =
        topology.ff.nonbonded.as_ref().ok_or_else(|| {
            ForceFieldError::Build("the force field has no NonbondedForce".into())
        })?;
    (0..topology.types.len())
        .map(|a| {
            let t = topology.types[a];
            let type_name = &topology.ff.atom_types[t].name;
            let per_type = nonbonded.per_type.get(&t).ok_or_else(|| {
                ForceFieldError::Build(format!(
                    "NonbondedForce has no parameters for atom type {type_name} (atom {a})"
                ))
            })?;
            let charge = if nonbonded.charge_from_residue {
                template_charges[a]
            } else {
                per_type.charge_e
            };
            charge.ok_or_else(|| {
                ForceFieldError::Build(format!("no charge for atom {a} (type {type_name})"))
            })
        })
        .collect()
}

fn scales(ff: &ForceField) -> (f64, f64) {
    let nonbonded = ff.nonbonded.as_ref().expect("checked by charges()");
    match &ff.lennard_jones {
        Some(lj) => (nonbonded.coulomb14scale, lj.lj14scale),
        None => (nonbonded.coulomb14scale, nonbonded.lj14scale),
    }
}

/// Each atom's Lennard-Jones parameters: from the LennardJonesForce when there is one (whose
/// NonbondedForce then must carry no Lennard-Jones), else from the NonbondedForce.
fn lennard_jones_per_atom(topology: &Topology) -> Result<Vec<LennardJonesType>, ForceFieldError> {
    let ff = topology.ff;
    let nonbonded = ff.nonbonded.as_ref().expect("checked by charges()");
    let mut per_type: HashMap<usize, LennardJonesType> = HashMap::new();
    for &t in &topology.types {
        if per_type.contains_key(&t) {
            continue;
        }
        let name = &ff.atom_types[t].name;
        let nonbonded_type = *nonbonded.per_type.get(&t).ok_or_else(|| {
            ForceFieldError::Build(format!(
                "NonbondedForce has no parameters for atom type {name}"
            ))
        })?;
        let params = match &ff.lennard_jones {
            Some(lj) => {
                if nonbonded_type.epsilon_kj != 0.0 {
                    return Err(ForceFieldError::Unsupported(format!(
                        "atom type {name} has Lennard-Jones in both NonbondedForce and \
                         LennardJonesForce"
                    )));
                }
                *lj.per_type.get(&t).ok_or_else(|| {
                    ForceFieldError::Build(format!(
                        "LennardJonesForce has no parameters for atom type {name}"
                    ))
                })?
            }
            None => {
                let nb = nonbonded_type;
                LennardJonesType {
                    sigma_nm: nb.sigma_nm,
                    epsilon_kj: nb.epsilon_kj,
                    sigma14_nm: nb.sigma_nm,
                    epsilon14_kj: nb.epsilon_kj,
                }
            }
        };
        per_type.insert(t, params);
    }
    Ok(topology.types.iter().map(|t| per_type[t]).collect())
}

/// The Lennard-Jones table, with OpenMM's merging of types of equal (σ, ε) (types an NBFixPair
/// names are never merged); refuses NBFIX pairs that apply.
fn lennard_jones_table(
    topology: &Topology,
    lj: &[LennardJonesType],
) -> Result<LennardJonesTable, ForceFieldError> {
    let ff = topology.ff;
    let nbfix = ff
        .lennard_jones
        .as_ref()
        .map(|l| l.nbfix.as_slice())
        .unwrap_or(&[]);
    let mut present: Vec<usize> = Vec::new();
    let mut seen = HashSet::new();
    for &t in &topology.types {
        if seen.insert(t) {
            present.push(t);
        }
    }
    for def in nbfix {
        for &a in &present {
            for &b in &present {
                if def.types[0].contains(a) && def.types[1].contains(b) {
                    return Err(ForceFieldError::Build(format!(
                        "the NBFixPair {}-{} applies to atoms of this system: NBFIX is not supported",
                        ff.atom_types[a].name, ff.atom_types[b].name
                    )));
                }
            }
        }
    }
    let named_by_nbfix = |t: usize| nbfix.iter().any(|d| d.types.iter().any(|s| s.contains(t)));
    let mut merged_params: Vec<(f64, f64)> = Vec::new();
    let mut merged_of_type: HashMap<usize, u16> = HashMap::new();
    for (a, &t) in topology.types.iter().enumerate() {
        if merged_of_type.contains_key(&t) {
            continue;
        }
        let params = (lj[a].sigma_nm, lj[a].epsilon_kj);
        let existing = if named_by_nbfix(t) {
            None
        } else {
            merged_params.iter().position(|&p| p == params)
        };
        let index = existing.unwrap_or_else(|| {
            merged_params.push(params);
            merged_params.len() - 1
        });
        let index = u16::try_from(index)
            .map_err(|_| ForceFieldError::Build("more than 65,535 Lennard-Jones types".into()))?;
        merged_of_type.insert(t, index);
    }
    let m = merged_params.len();
    let mut a_table = vec![0.0; m * m];
    let mut b_table = vec![0.0; m * m];
    for x in 0..m {
        for y in 0..m {
            // OpenMM's LennardJonesGenerator: Lorentz-Berthelot, sigma**6 as a float power.
            let sigma = 0.5 * (merged_params[x].0 + merged_params[y].0);
            let epsilon = (merged_params[x].1 * merged_params[y].1).sqrt();
            let sigma6 = sigma.powf(6.0);
            a_table[x * m + y] = 4.0 * epsilon * sigma6 * sigma6;
            b_table[x * m + y] = 4.0 * epsilon * sigma6;
        }
    }
    Ok(LennardJonesTable {
        type_of_atom: topology.types.iter().map(|t| merged_of_type[t]).collect(),
        n_types: m,
        a_kj_nm12: a_table,
        b_kj_nm6: b_table,
    })
}

/// All pairs within three bonds (sorted, i < j), and among them the 1-4 pairs (three bonds apart
/// and no closer).
fn exclusions_and_14(neighbours: &[Vec<usize>]) -> (Vec<[usize; 2]>, Vec<[usize; 2]>) {
    let n = neighbours.len();
    let mut exclusions = Vec::new();
    let mut one_four = Vec::new();
    let mut distance: HashMap<usize, u8> = HashMap::new();
    let mut shell = Vec::new();
    let mut next_shell = Vec::new();
    for i in 0..n {
        distance.clear();
        distance.insert(i, 0);
        shell.clear();
        shell.push(i);
        for d in 1..=3u8 {
            next_shell.clear();
            for &a in &shell {
                for &b in &neighbours[a] {
                    if let std::collections::hash_map::Entry::Vacant(e) = distance.entry(b) {
                        e.insert(d);
                        next_shell.push(b);
                    }
                }
            }
            std::mem::swap(&mut shell, &mut next_shell);
        }
        let mut partners: Vec<(usize, u8)> = distance
            .iter()
            .filter(|&(&j, _)| j > i)
            .map(|(&j, &d)| (j, d))
            .collect();
        partners.sort_unstable();
        for (j, d) in partners {
            exclusions.push([i, j]);
            if d == 3 {
                one_four.push([i, j]);
            }
        }
    }
    (exclusions, one_four)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_of_a_chain() {
        // 0-1-2-3-4 plus a branch 5 on 1.
        let mut neighbours = vec![Vec::new(); 6];
        for [a, b] in [[0, 1], [1, 2], [2, 3], [3, 4], [1, 5]] {
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
        for l in &mut neighbours {
            l.sort_unstable();
        }
        assert_eq!(
            unique_angles(&neighbours),
            vec![[0, 1, 2], [0, 1, 5], [1, 2, 3], [2, 1, 5], [2, 3, 4]]
        );
        assert_eq!(
            unique_propers(&neighbours),
            vec![[0, 1, 2, 3], [1, 2, 3, 4], [3, 2, 1, 5]]
        );
        assert_eq!(improper_sites(&neighbours), vec![[1, 0, 2, 5]]);
        let (exclusions, one_four) = exclusions_and_14(&neighbours);
        assert_eq!(one_four, vec![[0, 3], [1, 4], [3, 5]]);
        assert_eq!(exclusions.len(), 5 + 5 + 3);
    }
}
