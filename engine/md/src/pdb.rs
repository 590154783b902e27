//! PDB input: atoms, residues, the CRYST1 box and CONECT bonds.
//!
//! Fixed columns as the PDB format defines them; positions are converted from Å to nm here.
//! Serial numbers may skip (TER records take one) and may run past 99,999 (hexadecimal or
//! concatenated fields written by some tools are not supported and give an error naming the line).

use std::collections::HashMap;
use std::fmt;

use crate::units::NM_PER_ANGSTROM;

#[derive(Clone, Debug, PartialEq)]
pub struct PdbAtom {
    pub serial: i64,
    pub name: String,
    pub residue_name: String,
    pub chain: String,
    pub residue_number: i64,
    pub element: String,
    pub position_nm: [f64; 3],
}

/// A residue: consecutive atoms sharing chain, residue number and name.
#[derive(Clone, Debug, PartialEq)]
pub struct Residue {
    pub name: String,
    pub chain: String,
    pub number: i64,
    /// Atom indices, contiguous.
    pub atoms: std::ops::Range<usize>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PdbStructure {
    pub atoms: Vec<PdbAtom>,
    pub residues: Vec<Residue>,
    /// Orthorhombic box edges from CRYST1, nm.
    pub box_nm: Option<[f64; 3]>,
    /// CONECT bonds as atom index pairs (i < j), deduplicated and sorted.
    pub bonds: Vec<[usize; 2]>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PdbError {
    pub line: usize,
    pub reason: String,
}

impl fmt::Display for PdbError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "PDB line {}: {}", self.line, self.reason)
    }
}

impl std::error::Error for PdbError {}

fn field(line: &str, range: std::ops::Range<usize>) -> &str {
    let end = range.end.min(line.len());
    if range.start >= end {
        return "";
    }
    line.get(range.start..end).unwrap_or("").trim()
}

fn number<T: std::str::FromStr>(
    line: &str,
    range: std::ops::Range<usize>,
    what: &str,
    line_number: usize,
) -> Result<T, PdbError> {
    let text = field(line, range);
    text.parse().map_err(|_| PdbError {
        line: line_number,
        reason: format!("{what} {text:?} is not a number"),
    })
}

impl PdbStructure {
    pub fn parse(text: &str) -> Result<Self, PdbError> {
        let mut atoms = Vec::new();
        let mut box_nm = None;
        let mut conect: Vec<(usize, Vec<i64>)> = Vec::new();
        for (index, line) in text.lines().enumerate() {
            let line_number = index + 1;
            if !line.is_ascii() {
                return Err(PdbError {
                    line: line_number,
                    reason: "non-ASCII characters".into(),
                });
            }
            let record = field(line, 0..6);
            match record {
                "ATOM" | "HETATM" => {
                    let x: f64 = number(line, 30..38, "x", line_number)?;
                    let y: f64 = number(line, 38..46, "y", line_number)?;
                    let z: f64 = number(line, 46..54, "z", line_number)?;
                    let name = field(line, 12..16).to_string();
                    let element = match field(line, 76..78) {
                        "" => name
                            .trim_start_matches(|c: char| c.is_ascii_digit())
                            .chars()
                            .take(1)
                            .collect(),
                        e => e.to_string(),
                    };
                    atoms.push(PdbAtom {
                        serial: number(line, 6..11, "atom serial", line_number)?,
                        name,
                        residue_name: field(line, 17..21).to_string(),
                        chain: field(line, 21..22).to_string(),
                        residue_number: number(line, 22..26, "residue number", line_number)?,
                        element,
                        position_nm: [x, y, z].map(|v| v * NM_PER_ANGSTROM),
                    });
                }
                "CRYST1" => {
                    let a: f64 = number(line, 6..15, "box a", line_number)?;
                    let b: f64 = number(line, 15..24, "box b", line_number)?;
                    let c: f64 = number(line, 24..33, "box c", line_number)?;
                    for (range, what) in [(33..40, "alpha"), (40..47, "beta"), (47..54, "gamma")] {
                        let angle: f64 = number(line, range, what, line_number)?;
                        if (angle - 90.0).abs() > 1e-3 {
                            return Err(PdbError {
                                line: line_number,
                                reason: format!(
                                    "CRYST1 {what} = {angle}°: only orthorhombic boxes are supported"
                                ),
                            });
                        }
                    }
                    box_nm = Some([a, b, c].map(|v| v * NM_PER_ANGSTROM));
                }
                "CONECT" => {
                    let from: i64 = number(line, 6..11, "CONECT serial", line_number)?;
                    let mut to = Vec::new();
                    for start in [11, 16, 21, 26] {
                        if !field(line, start..start + 5).is_empty() {
                            to.push(number(
                                line,
                                start..start + 5,
                                "CONECT partner",
                                line_number,
                            )?);
                        }
                    }
                    conect.push((line_number, std::iter::once(from).chain(to).collect()));
                }
                _ => {}
            }
        }
        let by_serial: HashMap<i64, usize> = atoms
            .iter()
            .enumerate()
            .map(|(i, a)| (a.serial, i))
            .collect();
        let mut bonds = Vec::new();
        for (line_number, serials) in conect {
            let index = |serial: &i64| {
                by_serial.get(serial).copied().ok_or_else(|| PdbError {
                    line: line_number,
                    reason: format!("CONECT names atom serial {serial}, which no ATOM record has"),
                })
            };
            let from = index(&serials[0])?;
            for serial in &serials[1..] {
                let to = index(serial)?;
                bonds.push([from.min(to), from.max(to)]);
            }
        }
        bonds.sort_unstable();
        bonds.dedup();
        let residues = group_residues(&atoms);
        Ok(Self {
            atoms,
            residues,
            box_nm,
            bonds,
        })
    }

    pub fn positions_nm(&self) -> Vec<[f64; 3]> {
        self.atoms.iter().map(|a| a.position_nm).collect()
    }
}

fn group_residues(atoms: &[PdbAtom]) -> Vec<Residue> {
    let mut residues: Vec<Residue> = Vec::new();
    for (i, atom) in atoms.iter().enumerate() {
        match residues.last_mut() {
            Some(r)
                if r.number == atom.residue_number
                    && r.chain == atom.chain
                    && r.name == atom.residue_name =>
            {
                r.atoms.end = i + 1
            }
            _ => residues.push(Residue {
                name: atom.residue_name.clone(),
                chain: atom.chain.clone(),
                number: atom.residue_number,
                atoms: i..i + 1,
            }),
        }
    }
    residues
}

#[cfg(test)]
mod tests {
    use super::*;

    const WATER: &str = "\
CRYST1   32.637   32.637   32.637  90.00  90.00  90.00 P 1           1
HETATM    1  O   HOH A   1     -12.300  -2.946  -2.895  1.00  0.00           O
HETATM    2  H1  HOH A   1     -11.600  -2.946  -2.895  1.00  0.00           H
HETATM    3  H2  HOH A   1     -12.500  -2.046  -2.895  1.00  0.00           H
TER       4      HOH A   1
HETATM    5  O   HOH A   2       1.000   2.000   3.000  1.00  0.00           O
CONECT    1    2    3
";

    #[test]
    fn reads_atoms_box_residues_and_bonds() {
        let pdb = PdbStructure::parse(WATER).unwrap();
        assert_eq!(pdb.atoms.len(), 4);
        assert_eq!(pdb.residues.len(), 2);
        assert_eq!(pdb.residues[0].atoms, 0..3);
        assert_eq!(pdb.atoms[3].serial, 5);
        assert!((pdb.box_nm.unwrap()[0] - 3.2637).abs() < 1e-12);
        assert!((pdb.atoms[0].position_nm[0] + 1.23).abs() < 1e-12);
        assert_eq!(pdb.bonds, vec![[0, 1], [0, 2]]);
        assert_eq!(pdb.atoms[1].element, "H");
    }

    #[test]
    fn bad_coordinate_names_the_line() {
        let text = WATER.replace("-12.300", "  x.300");
        let err = PdbStructure::parse(&text).unwrap_err();
        assert_eq!(err.line, 2);
        assert!(err.reason.contains('x'), "{err}");
    }
}
