//! Named index groups, resolved once against the structure with the MD engine's selection
//! grammar (`md::selection`); observables take the resulting atom indices, never selection text.
//!
//! [`dmpc_tip3p_groups`] defines the groups of a CHARMM36 DMPC / TIP3P bilayer under the names
//! the observables and the service use. The residue and atom names cover both spellings found
//! in practice: the vendored FS bilayer (`md::structures::FS_BILAYER_PDB`, written by OpenMM)
//! has residues `DMP` and `HOH`, water atoms `O H1 H2`, and four-character names ending in a
//! digit rotated PDB-style (`0C21` for `C210`, `4C31` for `C314`); CHARMM-GUI files have `DMPC`,
//! `TIP3`, `OH2` and the names as written. See [`name_spellings`].

use md::pdb::PdbStructure;
use md::selection::Selection;

use crate::error::AnalysisError;

/// One resolved group.
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    pub name: String,
    /// The selection text it was resolved from.
    pub selection: String,
    /// Sorted atom indices.
    pub atoms: Vec<usize>,
}

/// Groups by name, in definition order.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Groups {
    groups: Vec<Group>,
}

impl Groups {
    /// Resolves `(name, selection)` definitions. Refused: a selection that does not parse, one
    /// with coordinate clauses (it would be resolved once, on the structure's positions, and
    /// silently go stale as atoms move: bin by z in the observable instead), a group that
    /// selects nothing (a misspelt residue name) and a name defined twice.
    pub fn resolve(
        structure: &PdbStructure,
        definitions: &[(String, String)],
    ) -> Result<Self, AnalysisError> {
        let mut groups: Vec<Group> = Vec::with_capacity(definitions.len());
        for (name, text) in definitions {
            if groups.iter().any(|g| &g.name == name) {
                return Err(AnalysisError::Selection(format!(
                    "group {name:?} is defined twice"
                )));
            }
            let selection = Selection::parse(text)
                .map_err(|e| AnalysisError::Selection(format!("group {name:?}: {e}")))?;
            if selection.uses_coordinates() {
                return Err(AnalysisError::Selection(format!(
                    "group {name:?}: coordinate clauses are not allowed in analysis groups \
                     (groups are resolved once, before the frames)"
                )));
            }
            let atoms = selection.atoms(structure, &[]);
            if atoms.is_empty() {
                return Err(AnalysisError::Selection(format!(
                    "group {name:?} ({text:?}) selects no atom of the structure"
                )));
            }
            groups.push(Group {
                name: name.clone(),
                selection: text.clone(),
                atoms,
            });
        }
        Ok(Self { groups })
    }

    /// The atoms of group `name`.
    pub fn get(&self, name: &str) -> Result<&[usize], AnalysisError> {
        self.groups
            .iter()
            .find(|g| g.name == name)
            .map(|g| g.atoms.as_slice())
            .ok_or_else(|| {
                AnalysisError::Selection(format!(
                    "no group named {name:?}; the groups are {:?}",
                    self.groups.iter().map(|g| &g.name).collect::<Vec<_>>()
                ))
            })
    }

    pub fn iter(&self) -> impl Iterator<Item = &Group> {
        self.groups.iter()
    }
}

/// The ways a PDB file spells atom name `name`: as written, and for a four-character name that
/// ends in a digit also with that digit moved to the front (`C210` → `0C21`), the PDB
/// convention some writers apply (the vendored FS bilayer has it for C210–C214, C310–C314).
pub fn name_spellings(name: &str) -> Vec<String> {
    let mut spellings = vec![name.to_string()];
    if name.len() == 4 && name.is_ascii() && name.ends_with(|c: char| c.is_ascii_digit()) {
        spellings.push(format!("{}{}", &name[3..], &name[..3]));
    }
    spellings
}

/// A `name …` clause listing every spelling of `names`.
fn name_clause<'a>(names: impl IntoIterator<Item = &'a str>) -> String {
    let spellings: Vec<String> = names.into_iter().flat_map(name_spellings).collect();
    format!("name {}", spellings.join(" "))
}

/// Residue names of DMPC in CHARMM36 files and in OpenMM-written PDBs (cut to three columns).
pub const DMPC_RESIDUE_SELECTION: &str = "resname DMP DMPC";

/// The phosphocholine headgroup of CHARMM36 DMPC: choline N, C11–C15 and their hydrogens, P and
/// O11–O14. The thesis does not say which atoms its "headgroup centre of mass" has (chapter3.md
/// O3, item 18); this is the convention of this crate.
pub const DMPC_HEADGROUP_ATOMS: [&str; 24] = [
    "N", "C11", "H11A", "H11B", "C12", "H12A", "H12B", "C13", "H13A", "H13B", "H13C", "C14",
    "H14A", "H14B", "H14C", "C15", "H15A", "H15B", "H15C", "P", "O11", "O12", "O13", "O14",
];

/// Atom names of one CHARMM36 acyl chain from carbon 2 to carbon `carbons` (the carbonyl
/// carbon 1 and its oxygen excluded): `chain` is the name's chain digit ('3' for sn-1, '2' for
/// sn-2) and `hydrogens` the letters of that chain's hydrogens (X Y Z for sn-1, R S T for sn-2;
/// the last letter only on the terminal methyl).
pub fn acyl_chain_atom_names(chain: char, hydrogens: [char; 3], carbons: u32) -> Vec<String> {
    let mut names = Vec::new();
    for n in 2..=carbons {
        names.push(format!("C{chain}{n}"));
        let on_carbon = if n == carbons { 3 } else { 2 };
        for letter in &hydrogens[..on_carbon] {
            names.push(format!("H{n}{letter}"));
        }
    }
    names
}

/// The amorphous silica of a supported bilayer: silicon, and oxygen that is neither water's
/// nor a lipid's. Not among [`dmpc_tip3p_groups`], which every bilayer resolves whole.
pub fn silica_group() -> (String, String) {
    (
        "silica".into(),
        format!("element Si or (element O and not water and not {DMPC_RESIDUE_SELECTION})"),
    )
}

/// The groups of a CHARMM36 DMPC / TIP3P system:
///
/// | name | atoms |
/// |---|---|
/// | `all` | every atom |
/// | `lipid` | `resname DMP DMPC` |
/// | `water` | residues `md::selection` calls water (HOH, TIP3, SOL, …) |
/// | `water_oxygen` | the water oxygens (O or OH2) |
/// | `P`, `N` | the phosphorus and choline nitrogen of each lipid |
/// | `headgroup` | the phosphocholine atoms [`DMPC_HEADGROUP_ATOMS`] |
/// | `tails` | both acyl chains, carbons 2–14 with their hydrogens |
/// | `terminal_sn1`, `terminal_sn2` | the terminal methyl carbons C314 and C214 ("CT") |
///
/// `headgroup` and `tails` are this crate's conventions: the thesis names neither's atoms.
pub fn dmpc_tip3p_groups() -> Vec<(String, String)> {
    let lipid = DMPC_RESIDUE_SELECTION;
    let mut tails = acyl_chain_atom_names('3', ['X', 'Y', 'Z'], 14);
    tails.extend(acyl_chain_atom_names('2', ['R', 'S', 'T'], 14));
    [
        ("all", "all".to_string()),
        ("lipid", lipid.to_string()),
        ("water", "water".to_string()),
        ("water_oxygen", "water and element O".to_string()),
        ("P", format!("{lipid} and name P")),
        ("N", format!("{lipid} and name N")),
        (
            "headgroup",
            format!("{lipid} and {}", name_clause(DMPC_HEADGROUP_ATOMS)),
        ),
        (
            "tails",
            format!(
                "{lipid} and {}",
                name_clause(tails.iter().map(String::as_str))
            ),
        ),
        (
            "terminal_sn1",
            format!("{lipid} and {}", name_clause(["C314"])),
        ),
        (
            "terminal_sn2",
            format!("{lipid} and {}", name_clause(["C214"])),
        ),
    ]
    .into_iter()
    .map(|(name, text)| (name.to_string(), text))
    .collect()
}
