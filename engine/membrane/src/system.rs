//! The analysed system: the structure's atoms with their masses, atomic numbers and (optionally)
//! partial charges, its molecules, and its lipids with the headgroup atom that assigns each one
//! to a leaflet. Built once, before the pass; every observable resolves its index groups
//! against it in `prepare`.

use std::ops::Range;

use md::pdb::PdbStructure;

use crate::error::AnalysisError;

/// Standard atomic masses (IUPAC 2021 abridged conventional values, amu) and atomic numbers of
/// the elements a lipid, water, ion or silica system contains, as MDAnalysis guesses masses from
/// elements when a topology has none.
pub(crate) const ELEMENTS: [(&str, f64, u32); 13] = [
    ("H", 1.008, 1),
    ("C", 12.011, 6),
    ("N", 14.007, 7),
    ("O", 15.999, 8),
    ("F", 18.998, 9),
    ("NA", 22.990, 11),
    ("MG", 24.305, 12),
    ("SI", 28.085, 14),
    ("P", 30.974, 15),
    ("S", 32.06, 16),
    ("CL", 35.45, 17),
    ("K", 39.098, 19),
    ("CA", 40.078, 20),
];

/// Mass (amu) and atomic number of an element symbol, case-insensitive.
pub fn element_mass_and_number(element: &str) -> Option<(f64, u32)> {
    let symbol = element.trim().to_ascii_uppercase();
    ELEMENTS
        .iter()
        .find(|(s, _, _)| *s == symbol)
        .map(|&(_, mass, z)| (mass, z))
}

/// Which side of the bilayer centre a lipid's headgroup atom is on (the thesis's "upper" is
/// +z, away from a support below the bilayer).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Leaflet {
    Upper,
    Lower,
}

/// One lipid molecule.
#[derive(Clone, Debug, PartialEq)]
pub struct Lipid {
    /// Index into the structure's residues.
    pub residue: usize,
    /// Its atoms (contiguous, as the structure's residues are).
    pub atoms: Range<usize>,
    /// The atom whose z assigns the lipid to a leaflet (P for phospholipids).
    pub headgroup_atom: usize,
}

/// The structure with the per-atom properties the observables weight by.
#[derive(Clone, Debug)]
pub struct BilayerSystem {
    structure: PdbStructure,
    masses_amu: Vec<f64>,
    atomic_numbers: Vec<u32>,
    charges_e: Option<Vec<f64>>,
    molecules: Vec<Range<usize>>,
    lipids: Vec<Lipid>,
    lipid_of_atom: Vec<Option<u32>>,
    lipid_atoms: Vec<usize>,
    /// A supported bilayer's substrate (its silica atoms), when the profiles are measured from
    /// its centre of mass (the SP frame, [`crate::frame::BilayerFrame::profile_offset_nm`]).
    substrate_atoms: Option<Vec<usize>>,
}

impl BilayerSystem {
    /// The lipids are the residues that contain an atom of `lipid_atoms` (an index group, e.g.
    /// `resname DMP DMPC`); each must contain exactly one atom named `headgroup_name` (`P`).
    /// Masses and atomic numbers come from the elements (an element outside the table is an
    /// error naming the atom; [`BilayerSystem::with_masses`] replaces them, e.g. with the
    /// force field's).
    pub fn new(
        structure: PdbStructure,
        lipid_atoms: &[usize],
        headgroup_name: &str,
    ) -> Result<Self, AnalysisError> {
        let n = structure.atoms.len();
        let mut masses_amu = Vec::with_capacity(n);
        let mut atomic_numbers = Vec::with_capacity(n);
        for (i, atom) in structure.atoms.iter().enumerate() {
            let (mass, z) = element_mass_and_number(&atom.element).ok_or_else(|| {
                AnalysisError::Topology(format!(
                    "atom {i} ({} {} {}) has element {:?}, which has no tabulated mass",
                    atom.residue_name, atom.residue_number, atom.name, atom.element
                ))
            })?;
            masses_amu.push(mass);
            atomic_numbers.push(z);
        }
        let mut is_lipid_atom = vec![false; n];
        for &a in lipid_atoms {
            *is_lipid_atom.get_mut(a).ok_or_else(|| {
                AnalysisError::Topology(format!("lipid atom {a} is beyond the {n} atoms"))
            })? = true;
        }
        let mut lipids = Vec::new();
        let mut lipid_of_atom = vec![None; n];
        for (r, residue) in structure.residues.iter().enumerate() {
            if !residue.atoms.clone().any(|a| is_lipid_atom[a]) {
                continue;
            }
            let mut headgroup = residue
                .atoms
                .clone()
                .filter(|&a| structure.atoms[a].name == headgroup_name);
            let headgroup_atom = match (headgroup.next(), headgroup.next()) {
                (Some(a), None) => a,
                (found, _) => {
                    return Err(AnalysisError::Topology(format!(
                        "lipid residue {} {} (chain {:?}) has {} atoms named {headgroup_name:?}; \
                         exactly one is needed to assign its leaflet",
                        residue.name,
                        residue.number,
                        residue.chain,
                        if found.is_some() { "several" } else { "no" }
                    )));
                }
            };
            for a in residue.atoms.clone() {
                lipid_of_atom[a] = Some(lipids.len() as u32);
            }
            lipids.push(Lipid {
                residue: r,
                atoms: residue.atoms.clone(),
                headgroup_atom,
            });
        }
        if lipids.is_empty() {
            return Err(AnalysisError::Topology(
                "the lipid group selects no atoms, so there is no bilayer".into(),
            ));
        }
        let lipid_atoms = lipids.iter().flat_map(|l| l.atoms.clone()).collect();
        let molecules = structure.residues.iter().map(|r| r.atoms.clone()).collect();
        Ok(Self {
            molecules,
            structure,
            masses_amu,
            atomic_numbers,
            charges_e: None,
            lipids,
            lipid_of_atom,
            lipid_atoms,
            substrate_atoms: None,
        })
    }

    /// Measures the profiles of every frame from the centre of mass of the `substrate` atoms
    /// (a supported bilayer's silica: the SP frame) instead of the bilayer centre (the FS
    /// frame). An empty group, or one that overlaps the lipids, is refused.
    pub fn with_substrate_origin(mut self, substrate: Vec<usize>) -> Result<Self, AnalysisError> {
        self.check_group("substrate", &substrate)?;
        if substrate.is_empty() {
            return Err(AnalysisError::Topology(
                "the SP frame needs the substrate's atoms, and the substrate group is empty".into(),
            ));
        }
        if let Some(&a) = substrate.iter().find(|&&a| self.lipid_of_atom(a).is_some()) {
            return Err(AnalysisError::Topology(format!(
                "substrate atom {a} belongs to a lipid"
            )));
        }
        self.substrate_atoms = Some(substrate);
        Ok(self)
    }

    /// The same system with the profiles measured from the bilayer centre (the FS frame).
    pub fn without_substrate_origin(mut self) -> Self {
        self.substrate_atoms = None;
        self
    }

    /// The substrate whose centre of mass is the profiles' origin (SP frame), if any.
    pub fn substrate_atoms(&self) -> Option<&[usize]> {
        self.substrate_atoms.as_deref()
    }

    /// Replaces the element masses, e.g. by a force field's (`md::system::System::masses_amu`).
    pub fn with_masses(mut self, masses_amu: Vec<f64>) -> Result<Self, AnalysisError> {
        self.check_per_atom("masses", masses_amu.len())?;
        self.masses_amu = masses_amu;
        Ok(self)
    }

    /// Adds partial charges (e), e.g. `md::system::System::charges_e`: electron density
    /// profiles then count Z − q electrons per atom.
    pub fn with_charges(mut self, charges_e: Vec<f64>) -> Result<Self, AnalysisError> {
        self.check_per_atom("charges", charges_e.len())?;
        self.charges_e = Some(charges_e);
        Ok(self)
    }

    fn check_per_atom(&self, what: &str, len: usize) -> Result<(), AnalysisError> {
        if len == self.n_atoms() {
            Ok(())
        } else {
            Err(AnalysisError::Topology(format!(
                "{len} {what} for {} atoms",
                self.n_atoms()
            )))
        }
    }

    pub fn structure(&self) -> &PdbStructure {
        &self.structure
    }

    pub fn n_atoms(&self) -> usize {
        self.structure.atoms.len()
    }

    pub fn masses_amu(&self) -> &[f64] {
        &self.masses_amu
    }

    pub fn atomic_numbers(&self) -> &[u32] {
        &self.atomic_numbers
    }

    pub fn charges_e(&self) -> Option<&[f64]> {
        self.charges_e.as_deref()
    }

    /// The atoms of each molecule: the structure's residues, which [`crate::frame`] makes whole.
    pub fn molecules(&self) -> &[Range<usize>] {
        &self.molecules
    }

    pub fn lipids(&self) -> &[Lipid] {
        &self.lipids
    }

    /// All atoms of all lipids, in order: the atoms whose centre of mass is the bilayer centre.
    pub fn lipid_atoms(&self) -> &[usize] {
        &self.lipid_atoms
    }

    /// The index (into [`BilayerSystem::lipids`]) of the lipid an atom belongs to.
    pub fn lipid_of_atom(&self, atom: usize) -> Option<usize> {
        self.lipid_of_atom
            .get(atom)
            .copied()
            .flatten()
            .map(|l| l as usize)
    }

    /// Refuses a group that is empty, names atoms outside the system or has two atoms in one
    /// molecule: observables that track one atom per molecule (a water's oxygen) would count a
    /// molecule several times (the whole `water` group given instead of `water_oxygen`).
    pub fn check_one_atom_per_molecule(
        &self,
        what: &str,
        atoms: &[usize],
    ) -> Result<(), AnalysisError> {
        self.check_group(what, atoms)?;
        if atoms.is_empty() {
            return Err(AnalysisError::Topology(format!("{what} is empty")));
        }
        let mut molecule_of = vec![usize::MAX; self.n_atoms()];
        for (m, molecule) in self.molecules.iter().enumerate() {
            for a in molecule.clone() {
                molecule_of[a] = m;
            }
        }
        let mut seen = vec![false; self.molecules.len()];
        for &a in atoms {
            let m = molecule_of[a];
            if m != usize::MAX && std::mem::replace(&mut seen[m], true) {
                let residue = &self.structure.residues[m];
                return Err(AnalysisError::Topology(format!(
                    "{what}: residue {} {} has several atoms in the group; give one atom per \
                     molecule (for water its oxygen, group `water_oxygen`)",
                    residue.name, residue.number
                )));
            }
        }
        Ok(())
    }

    /// Atom indices checked against the system: each below the atom count.
    pub fn check_group(&self, what: &str, atoms: &[usize]) -> Result<(), AnalysisError> {
        match atoms.iter().find(|&&a| a >= self.n_atoms()) {
            Some(a) => Err(AnalysisError::Topology(format!(
                "{what}: atom {a} is beyond the {} atoms of the structure",
                self.n_atoms()
            ))),
            None => Ok(()),
        }
    }
}
