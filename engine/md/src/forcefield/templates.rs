//! Matching the residues of a PDB structure to residue templates.
//!
//! As in OpenMM (`ForceField._getResidueTemplateMatches`, `compiled.matchResidueToTemplate`), a
//! residue matches a template when there is a one-to-one map of their atoms that keeps elements,
//! bonds inside the residue and the number of bonds to other residues; names play no part, so the
//! truncated names of a PDB file (`0C21` for `C210`) and a residue name cut to three columns
//! (`DMP` for `DMPC`) do not matter. Every template with the residue's element counts is tried;
//! several matches are accepted only when they give every atom the same type and charge.
//!
//! Where the PDB has no bonds inside a residue (OpenMM's PDB reader would add the bonds of standard
//! residues such as water from its own tables), the residue is matched by atom names — exactly, or
//! through OpenMM's `pdbNames.xml` aliases for water — or, failing that, by elements alone when
//! the template's atoms of each element are interchangeable (same type and charge, and any swap of
//! them maps the template's bonds onto themselves). The template's bonds are then added to the
//! topology.

use std::collections::{BTreeMap, HashMap};

use super::{ForceField, ForceFieldError, ResidueTemplate};
use crate::pdb::{PdbStructure, Residue};

/// Residue names OpenMM's PDB reader turns into HOH (`pdbNames.xml`).
pub(super) const WATER_NAMES: [&str; 9] = [
    "HOH", "H2O", "WAT", "SOL", "TIP3", "TP3", "TIP", "T4P", "SPC",
];

/// Atom-name aliases of water (`pdbNames.xml`): each group names one atom.
const WATER_ATOM_ALIASES: [&[&str]; 3] = [&["O", "OW", "OH2"], &["H1", "HW1"], &["H2", "HW2"]];

pub(super) fn is_water_name(name: &str) -> bool {
    WATER_NAMES.contains(&name)
}

/// The first name of a water atom's alias group (`OW` and `OH2` give `O`); other names unchanged.
fn water_atom_name(name: &str) -> &str {
    WATER_ATOM_ALIASES
        .iter()
        .find(|g| g.contains(&name))
        .map_or(name, |g| g[0])
}

/// What matching gives: each atom's template atom, and the bonds of the topology.
pub(super) struct Matching {
    /// Template (index into `ForceField::templates`) of each residue of the PDB.
    pub template_of_residue: Vec<usize>,
    /// Template atom (index into that template's `atoms`) of each atom of the PDB.
    pub template_atom: Vec<usize>,
    /// The topology's bonds: the PDB's CONECT bonds, then the template bonds added to residues that
    /// had none, each as (i < j).
    pub bonds: Vec<[usize; 2]>,
}

/// A template prepared for matching.
struct Prepared {
    elements: Vec<String>,
    neighbours: Vec<Vec<usize>>,
    /// `adjacent[a * n + b]`: whether template atoms a and b are bonded.
    adjacent: Vec<bool>,
    signature: Vec<(String, usize)>,
}

fn signature(elements: &[String]) -> Vec<(String, usize)> {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for e in elements {
        *counts.entry(e.as_str()).or_default() += 1;
    }
    counts
        .into_iter()
        .map(|(e, n)| (e.to_string(), n))
        .collect()
}

fn normalise_element(element: &str) -> String {
    element.trim().to_ascii_uppercase()
}

fn prepare(ff: &ForceField, template: &ResidueTemplate) -> Prepared {
    let n = template.atoms.len();
    let elements: Vec<String> = template
        .atoms
        .iter()
        .map(|atom| normalise_element(&ff.atom_types[atom.type_index].element))
        .collect();
    let mut neighbours = vec![Vec::new(); n];
    let mut adjacent = vec![false; n * n];
    for &[a, b] in &template.bonds {
        if !adjacent[a * n + b] {
            neighbours[a].push(b);
            neighbours[b].push(a);
            adjacent[a * n + b] = true;
            adjacent[b * n + a] = true;
        }
    }
    for list in &mut neighbours {
        list.sort_unstable();
    }
    let signature = signature(&elements);
    Prepared {
        elements,
        neighbours,
        adjacent,
        signature,
    }
}

/// One residue seen as a graph.
#[derive(Clone, PartialEq, Eq, Hash)]
struct ResidueGraph {
    names: Vec<String>,
    elements: Vec<String>,
    /// Bonds inside the residue, local indices (i < j), sorted.
    bonds: Vec<[usize; 2]>,
    /// Bonds to atoms of other residues, per atom.
    external: Vec<u32>,
    /// Whether the residue is named as a water (for the atom-name aliases).
    water_named: bool,
}

impl ResidueGraph {
    fn neighbours(&self) -> Vec<Vec<usize>> {
        let mut neighbours = vec![Vec::new(); self.names.len()];
        for &[a, b] in &self.bonds {
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
        for list in &mut neighbours {
            list.sort_unstable();
        }
        neighbours
    }
}

/// The outcome of matching one residue: template, template atom of each residue atom, and
/// whether the template's bonds must be added (the residue had none).
#[derive(Clone)]
struct ResidueMatch {
    template: usize,
    atoms: Vec<usize>,
    add_template_bonds: bool,
}

pub(super) fn match_residues(
    pdb: &PdbStructure,
    ff: &ForceField,
) -> Result<Matching, ForceFieldError> {
    let prepared: Vec<Prepared> = ff.templates.iter().map(|t| prepare(ff, t)).collect();
    let n_atoms = pdb.atoms.len();
    let mut pdb_neighbours = vec![Vec::new(); n_atoms];
    for &[a, b] in &pdb.bonds {
        pdb_neighbours[a].push(b);
        pdb_neighbours[b].push(a);
    }
    let mut residue_of_atom = vec![0usize; n_atoms];
    for (r, residue) in pdb.residues.iter().enumerate() {
        for a in residue.atoms.clone() {
            residue_of_atom[a] = r;
        }
    }

    let mut cache: HashMap<ResidueGraph, ResidueMatch> = HashMap::new();
    let mut template_of_residue = Vec::with_capacity(pdb.residues.len());
    let mut template_atom = vec![0usize; n_atoms];
    let mut bonds = pdb.bonds.clone();
    for (r, residue) in pdb.residues.iter().enumerate() {
        let graph = residue_graph(pdb, residue, r, &pdb_neighbours, &residue_of_atom);
        let found = match cache.get(&graph) {
            Some(found) => found.clone(),
            None => {
                let found = match_residue(ff, &prepared, residue, &graph)?;
                cache.insert(graph, found.clone());
                found
            }
        };
        let start = residue.atoms.start;
        for (i, &t) in found.atoms.iter().enumerate() {
            template_atom[start + i] = t;
        }
        if found.add_template_bonds {
            let mut atom_of_template = vec![0usize; found.atoms.len()];
            for (i, &t) in found.atoms.iter().enumerate() {
                atom_of_template[t] = start + i;
            }
            for &[a, b] in &ff.templates[found.template].bonds {
                let (i, j) = (atom_of_template[a], atom_of_template[b]);
                bonds.push([i.min(j), i.max(j)]);
            }
        }
        template_of_residue.push(found.template);
    }
    Ok(Matching {
        template_of_residue,
        template_atom,
        bonds,
    })
}

fn residue_graph(
    pdb: &PdbStructure,
    residue: &Residue,
    r: usize,
    pdb_neighbours: &[Vec<usize>],
    residue_of_atom: &[usize],
) -> ResidueGraph {
    let start = residue.atoms.start;
    let mut bonds = Vec::new();
    let mut external = Vec::with_capacity(residue.atoms.len());
    for a in residue.atoms.clone() {
        let mut outside = 0;
        for &b in &pdb_neighbours[a] {
            if residue_of_atom[b] != r {
                outside += 1;
            } else if b > a {
                bonds.push([a - start, b - start]);
            }
        }
        external.push(outside);
    }
    bonds.sort_unstable();
    ResidueGraph {
        names: pdb.atoms[residue.atoms.clone()]
            .iter()
            .map(|a| a.name.clone())
            .collect(),
        elements: pdb.atoms[residue.atoms.clone()]
            .iter()
            .map(|a| normalise_element(&a.element))
            .collect(),
        bonds,
        external,
        water_named: is_water_name(&residue.name),
    }
}

fn match_residue(
    ff: &ForceField,
    prepared: &[Prepared],
    residue: &Residue,
    graph: &ResidueGraph,
) -> Result<ResidueMatch, ForceFieldError> {
    let n = graph.names.len();
    let residue_signature = signature(&graph.elements);
    let bondless = n > 1 && graph.bonds.is_empty();
    let neighbours = graph.neighbours();
    let mut matches: Vec<ResidueMatch> = Vec::new();
    for (t, p) in prepared.iter().enumerate() {
        if p.signature != residue_signature {
            continue;
        }
        let template = &ff.templates[t];
        let atoms = if bondless {
            name_match(graph, template, p, false)
                .or_else(|| name_match(graph, template, p, true))
                .or_else(|| symmetric_element_match(graph, template, p))
                .filter(|m| externals_agree(graph, template, m))
        } else {
            name_match(graph, template, p, false)
                .filter(|m| bonds_agree(graph, template, p, m))
                .or_else(|| graph_match(graph, &neighbours, template, p))
        };
        if let Some(atoms) = atoms {
            matches.push(ResidueMatch {
                template: t,
                atoms,
                add_template_bonds: bondless,
            });
        }
    }
    if matches.is_empty() {
        return Err(ForceFieldError::NoTemplate {
            residue: residue.name.clone(),
            number: residue.number,
            chain: residue.chain.clone(),
            reason: explain_mismatch(ff, prepared, residue, graph, &residue_signature),
        });
    }
    // Several matches are fine only if they assign the same types and charges (OpenMM's rule).
    let first = &matches[0];
    let same = |m: &ResidueMatch| {
        (0..n).all(|i| {
            let a = &ff.templates[first.template].atoms[first.atoms[i]];
            let b = &ff.templates[m.template].atoms[m.atoms[i]];
            a.type_index == b.type_index && a.charge_e == b.charge_e
        })
    };
    if !matches.iter().all(same) {
        return Err(ForceFieldError::AmbiguousTemplate {
            residue: residue.name.clone(),
            number: residue.number,
            chain: residue.chain.clone(),
            templates: matches
                .iter()
                .map(|m| ff.templates[m.template].name.clone())
                .collect(),
        });
    }
    let found = matches.swap_remove(0);
    let template = &ff.templates[found.template];
    if let Some(atom) = template
        .atoms
        .iter()
        .find(|a| ff.atom_types[a.type_index].element.is_empty())
    {
        return Err(ForceFieldError::Unsupported(format!(
            "residue {} {} matches template {}, whose atom {} is an extra particle without \
             element (virtual sites and Drude particles are not supported)",
            residue.name, residue.number, template.name, atom.name
        )));
    }
    Ok(found)
}

/// Maps atoms by name (with `aliases`, through the water aliases when the residue is named as a
/// water); elements must agree.
fn name_match(
    graph: &ResidueGraph,
    template: &ResidueTemplate,
    p: &Prepared,
    aliases: bool,
) -> Option<Vec<usize>> {
    if aliases && !graph.water_named {
        return None;
    }
    let canonical = |name: &str| -> String {
        if aliases {
            water_atom_name(name).to_string()
        } else {
            name.to_string()
        }
    };
    let by_name: HashMap<String, usize> = template
        .atoms
        .iter()
        .enumerate()
        .map(|(i, a)| (canonical(&a.name), i))
        .collect();
    if by_name.len() != template.atoms.len() {
        return None;
    }
    let mut used = vec![false; template.atoms.len()];
    let mut atoms = Vec::with_capacity(graph.names.len());
    for (i, name) in graph.names.iter().enumerate() {
        let &t = by_name.get(&canonical(name))?;
        if used[t] || p.elements[t] != graph.elements[i] {
            return None;
        }
        used[t] = true;
        atoms.push(t);
    }
    Some(atoms)
}

fn externals_agree(graph: &ResidueGraph, template: &ResidueTemplate, atoms: &[usize]) -> bool {
    atoms
        .iter()
        .enumerate()
        .all(|(i, &t)| graph.external[i] == template.external_bonds[t])
}

/// Whether a map of atoms carries the residue's bonds onto exactly the template's bonds.
fn bonds_agree(
    graph: &ResidueGraph,
    template: &ResidueTemplate,
    p: &Prepared,
    atoms: &[usize],
) -> bool {
    let n = atoms.len();
    let template_bonds = p.neighbours.iter().map(Vec::len).sum::<usize>() / 2;
    graph.bonds.len() == template_bonds
        && graph
            .bonds
            .iter()
            .all(|&[a, b]| p.adjacent[atoms[a] * n + atoms[b]])
        && externals_agree(graph, template, atoms)
}

/// For a residue without bonds: maps atoms by element alone, which is unambiguous only when the
/// template's atoms of each element are interchangeable (same type and charge, and swapping any
/// two of them keeps the template's bonds).
fn symmetric_element_match(
    graph: &ResidueGraph,
    template: &ResidueTemplate,
    p: &Prepared,
) -> Option<Vec<usize>> {
    let n = template.atoms.len();
    let mut by_element: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (t, e) in p.elements.iter().enumerate() {
        by_element.entry(e.as_str()).or_default().push(t);
    }
    for group in by_element.values() {
        for (x, &a) in group.iter().enumerate() {
            for &b in &group[x + 1..] {
                let (ta, tb) = (&template.atoms[a], &template.atoms[b]);
                if ta.type_index != tb.type_index
                    || ta.charge_e != tb.charge_e
                    || template.external_bonds[a] != template.external_bonds[b]
                {
                    return None;
                }
                // The transposition (a b) must be an automorphism of the bond graph.
                let swap = |i: usize| {
                    if i == a {
                        b
                    } else if i == b {
                        a
                    } else {
                        i
                    }
                };
                if !template
                    .bonds
                    .iter()
                    .all(|&[i, j]| p.adjacent[swap(i) * n + swap(j)])
                {
                    return None;
                }
            }
        }
    }
    let mut next: BTreeMap<&str, usize> = BTreeMap::new();
    let mut atoms = Vec::with_capacity(n);
    for e in &graph.elements {
        let group = by_element.get(e.as_str())?;
        let k = next.entry(e.as_str()).or_default();
        atoms.push(*group.get(*k)?);
        *k += 1;
    }
    Some(atoms)
}

/// OpenMM's matcher: candidates by (element, number of bonds, number of external bonds), atoms
/// visited fewest-candidates first and then along bonds, depth-first search with backtracking.
fn graph_match(
    graph: &ResidueGraph,
    neighbours: &[Vec<usize>],
    template: &ResidueTemplate,
    p: &Prepared,
) -> Option<Vec<usize>> {
    let n = graph.names.len();
    if n != template.atoms.len() {
        return None;
    }
    let mut candidates: Vec<Vec<usize>> = Vec::with_capacity(n);
    let mut is_candidate = vec![false; n * n];
    for i in 0..n {
        let list: Vec<usize> = (0..n)
            .filter(|&t| {
                p.elements[t] == graph.elements[i]
                    && p.neighbours[t].len() == neighbours[i].len()
                    && template.external_bonds[t] == graph.external[i]
            })
            .collect();
        if list.is_empty() {
            return None;
        }
        for &t in &list {
            is_candidate[i * n + t] = true;
        }
        candidates.push(list);
    }

    // Search order: the atom with the fewest candidates, then atoms bonded to ordered ones
    // (fewest candidates first), as OpenMM does.
    let mut order = Vec::with_capacity(n);
    let mut ordered = vec![false; n];
    let mut frontier: std::collections::BinaryHeap<std::cmp::Reverse<(usize, usize)>> =
        std::collections::BinaryHeap::new();
    let mut in_frontier = vec![false; n];
    while order.len() < n {
        let next = loop {
            match frontier.pop() {
                Some(std::cmp::Reverse((_, i))) if !ordered[i] => break Some(i),
                Some(_) => continue,
                None => break None,
            }
        };
        let next = next.unwrap_or_else(|| {
            (0..n)
                .filter(|&i| !ordered[i])
                .min_by_key(|&i| candidates[i].len())
                .expect("an unordered atom")
        });
        ordered[next] = true;
        order.push(next);
        for &j in &neighbours[next] {
            if !ordered[j] && !in_frontier[j] {
                in_frontier[j] = true;
                frontier.push(std::cmp::Reverse((candidates[j].len(), j)));
            }
        }
    }
    let mut position = vec![0usize; n];
    for (k, &i) in order.iter().enumerate() {
        position[i] = k;
    }

    struct Search<'a> {
        n: usize,
        order: &'a [usize],
        position: &'a [usize],
        neighbours: &'a [Vec<usize>],
        candidates: &'a [Vec<usize>],
        is_candidate: &'a [bool],
        p: &'a Prepared,
        matches: Vec<usize>,
        used: Vec<bool>,
    }

    impl Search<'_> {
        fn run(&mut self, k: usize) -> bool {
            if k == self.n {
                return true;
            }
            let atom = self.order[k];
            // Bonded to an atom already placed: only that atom's template neighbours can match.
            let placed_neighbour = self.neighbours[atom]
                .iter()
                .copied()
                .find(|&b| self.position[b] < k);
            let options: Vec<usize> = match placed_neighbour {
                Some(b) => self.p.neighbours[self.matches[b]].clone(),
                None => self.candidates[atom].clone(),
            };
            for t in options {
                if self.used[t] || !self.is_candidate[atom * self.n + t] {
                    continue;
                }
                let consistent = self.neighbours[atom].iter().all(|&b| {
                    self.position[b] > k || self.p.adjacent[self.matches[b] * self.n + t]
                });
                if consistent {
                    self.matches[atom] = t;
                    self.used[t] = true;
                    if self.run(k + 1) {
                        return true;
                    }
                    self.used[t] = false;
                }
            }
            false
        }
    }

    let mut search = Search {
        n,
        order: &order,
        position: &position,
        neighbours,
        candidates: &candidates,
        is_candidate: &is_candidate,
        p,
        matches: vec![usize::MAX; n],
        used: vec![false; n],
    };
    search.run(0).then_some(search.matches)
}

/// Says why a residue matches no template: against the template it most resembles (same name,
/// or a name it is a truncation of, or the closest element counts).
fn explain_mismatch(
    ff: &ForceField,
    prepared: &[Prepared],
    residue: &Residue,
    graph: &ResidueGraph,
    residue_signature: &[(String, usize)],
) -> String {
    let composition = |s: &[(String, usize)]| {
        s.iter()
            .map(|(e, n)| format!("{e}{n}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let counts = |s: &[(String, usize)]| -> BTreeMap<String, i64> {
        s.iter().map(|(e, n)| (e.clone(), *n as i64)).collect()
    };
    let distance = |s: &[(String, usize)]| -> i64 {
        let (a, b) = (counts(residue_signature), counts(s));
        a.keys()
            .chain(b.keys())
            .map(|e| (a.get(e).unwrap_or(&0) - b.get(e).unwrap_or(&0)).abs())
            .sum::<i64>()
    };
    let named = |t: &ResidueTemplate| {
        t.name == residue.name
            || (residue.name.len() >= 3 && t.name.starts_with(&residue.name))
            || (is_water_name(&residue.name) && is_water_name(&t.name))
    };
    let mut text = format!(
        "{} atoms ({}), {} bonds inside the residue",
        graph.names.len(),
        composition(residue_signature),
        graph.bonds.len()
    );
    let closest = (0..ff.templates.len())
        .filter(|&t| named(&ff.templates[t]))
        .min_by_key(|&t| distance(&prepared[t].signature))
        .or_else(|| (0..ff.templates.len()).min_by_key(|&t| distance(&prepared[t].signature)));
    let Some(t) = closest else {
        text.push_str("; the force field has no residue templates");
        return text;
    };
    let template = &ff.templates[t];
    if !named(template) {
        text.push_str(&format!(
            "; no template is named {} (the closest by elements is {})",
            residue.name, template.name
        ));
    }
    let (have, want) = (counts(residue_signature), counts(&prepared[t].signature));
    let mut missing = Vec::new();
    let mut extra = Vec::new();
    for e in have
        .keys()
        .chain(want.keys())
        .collect::<std::collections::BTreeSet<_>>()
    {
        let d = want.get(e).unwrap_or(&0) - have.get(e).unwrap_or(&0);
        if d > 0 {
            missing.push(format!("{d} {e}"));
        } else if d < 0 {
            extra.push(format!("{} {e}", -d));
        }
    }
    if !missing.is_empty() || !extra.is_empty() {
        text.push_str(&format!(
            "; template {} has {} atoms ({})",
            template.name,
            template.atoms.len(),
            composition(&prepared[t].signature)
        ));
        if !missing.is_empty() {
            let names: Vec<&str> = template
                .atoms
                .iter()
                .map(|a| a.name.as_str())
                .filter(|&name| {
                    !graph.names.iter().any(|n| {
                        n == name
                            || (graph.water_named && water_atom_name(n) == water_atom_name(name))
                    })
                })
                .collect();
            text.push_str(&format!(
                ", so the residue is missing {}",
                missing.join(", ")
            ));
            if !names.is_empty() && names.len() <= 8 {
                text.push_str(&format!(
                    " (template atoms not found by name: {})",
                    names.join(", ")
                ));
            }
        }
        if !extra.is_empty() {
            text.push_str(&format!(", and has extra {}", extra.join(", ")));
        }
    } else if graph.names.len() > 1 && graph.bonds.is_empty() {
        text.push_str(&format!(
            "; it has the elements of template {} but no bonds in the PDB (no CONECT records), \
             and its atom names do not match the template's ({})",
            template.name,
            template
                .atoms
                .iter()
                .map(|a| a.name.as_str())
                .collect::<Vec<_>>()
                .join(" ")
        ));
    } else {
        let template_bonds = prepared[t].neighbours.iter().map(Vec::len).sum::<usize>() / 2;
        text.push_str(&format!(
            "; it has the elements of template {} but its bonds ({} inside, {} to other residues) \
             do not match the template's ({} inside, {} external)",
            template.name,
            graph.bonds.len(),
            graph.external.iter().sum::<u32>(),
            template_bonds,
            template.external_bonds.iter().sum::<u32>()
        ));
    }
    text
}
