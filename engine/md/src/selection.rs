//! Atom selections: one text grammar for restraints, constant forces and trajectory output.
//!
//! The language follows VMD (and MDAnalysis where they agree): clauses that test an atom's
//! names, numbers or coordinates, combined with `and`, `or`, `not` and parentheses.
//!
//! # Grammar
//!
//! ```text
//! selection := or
//! or        := and ("or" and)*
//! and       := unary ("and" unary)*
//! unary     := "not" unary | "same" "residue" "as" unary | "byres" unary | primary
//! primary   := "(" or ")" | "all" | "none" | "water"
//!            | ("name" | "resname" | "element" | "chain") PATTERN+
//!            | ("index" | "resindex" | "resid") RANGE+
//!            | ("x" | "y" | "z") ("<" | "<=" | ">" | ">=") NUMBER
//!            | ("x" | "y" | "z") NUMBER "to" NUMBER
//!            | "cylinder" NUMBER NUMBER NUMBER
//! ```
//!
//! Precedence is `not` (and the other prefix operators) > `and` > `or`, so
//! `not water and name P or name N` reads `((not water) and name P) or name N`. Keywords and
//! the operators `and`, `or`, `not`, `to` are case-insensitive. Juxtaposed clauses without an
//! operator are an error (VMD would read them so, MDAnalysis would not: say which one you mean).
//!
//! | clause | matches an atom whose … |
//! |---|---|
//! | `all`, `none` | — every atom / no atom |
//! | `name P N C21` | atom name (PDB columns 13–16, trimmed) is one of the patterns |
//! | `resname DMP POPC` | residue name (PDB columns 18–21, trimmed) is one of the patterns |
//! | `element O H` | element (columns 77–78, or guessed from the name) is one of them; case-insensitive |
//! | `chain A` | chain identifier (column 22) is one of them |
//! | `index 0-99 200 300:310` | 0-based atom index (the order of the PDB's atoms) is in a range |
//! | `resindex 0-127` | 0-based residue index (the order of [`PdbStructure::residues`]) is in a range |
//! | `resid 1-128` | PDB residue number (columns 23–26) is in a range |
//! | `water` | residue name is one of [`WATER_RESIDUE_NAMES`] |
//! | `z < 2.5`, `z >= -1`, `x 1.0 to 3.5` | coordinate in Å (as VMD and NAMD users write them) |
//! | `cylinder 30 30 8` | distance in x and y from the axis along z through (X, Y) = (30 Å, 30 Å) is < R = 8 Å (a pore) |
//! | `same residue as S`, `byres S` | residue contains an atom that S matches |
//!
//! Patterns are literal names or globs: `*` matches any run of characters, `?` exactly one
//! (`name H*` selects every atom whose name starts with H). Names, residue names and chains are
//! case-sensitive, as in VMD and in the PDB file; elements are compared case-insensitively.
//! Ranges are inclusive: `a-b`, `a:b` or `a to b`; a lone number is a range of one. A value
//! list ends at `and`, `or`, `not`, `)` or another clause keyword, so `name P resname DMP` is
//! an error (a missing `and`), not a name list containing "resname".
//!
//! Residue names are the PDB file's, as written: OpenMM truncates "DMPC" to "DMP" in the
//! vendored FS bilayer, so `resname DMPC` matches nothing there (`resname DMP*` matches both).
//! PDB residue numbers restart per chain and repeat in large systems; `resindex` is unique.
//!
//! Coordinate clauses compare the positions handed to [`Selection::atoms`] (nm, converted to Å
//! for the comparison) as they are, not wrapped into the box: an atom that has diffused through
//! a periodic boundary keeps its unwrapped coordinate. [`Selection::atoms_in_box`] instead wraps
//! each atom's position into [0, L) per axis of a periodic box first: the engine keeps unwrapped
//! positions, and a selection it re-evaluates during a run (a constant force's dynamic selection,
//! [`crate::restraints::Reselection`]) tests where each atom is in the box. The `cylinder`
//! distance is the minimum image in x and y: in the box given to [`Selection::atoms_in_box`],
//! in the structure's CRYST1 box for [`Selection::atoms`] (none without one); a radius of at
//! least half a lateral edge therefore reaches every atom along that edge.
//! `same residue as` takes whole residues, so
//! `same residue as (water and name O and z > 40)` selects complete water molecules by the
//! height of their oxygen — what a force on rigid (SETTLE) waters needs. The prefix operators
//! bind as tightly as `not`: write the parentheses.
//!
//! A selection is at most [`MAX_SELECTION_CHARS`] characters long and nests parentheses and
//! prefix operators at most [`MAX_SELECTION_NESTING`] deep. Evaluation costs O(atoms) per clause
//! and operator: value lists are matched once per distinct name of the structure, ranges by
//! binary search, and `same residue as` by one pass over the atoms.
//!
//! # Examples
//!
//! ```
//! use md::pdb::PdbStructure;
//! use md::selection::Selection;
//!
//! let pdb = PdbStructure::parse(md::structures::FS_BILAYER_PDB).unwrap();
//! let positions = pdb.positions_nm();
//! let phosphates = Selection::parse("resname DMP and name P").unwrap();
//! assert_eq!(phosphates.atoms(&pdb, &positions).len(), 128);
//! let upper = Selection::parse("resname DMP and name P and z > 45.5").unwrap();
//! assert!(upper.uses_coordinates());
//! assert_eq!(upper.atoms(&pdb, &positions).len(), 64);
//! let oxygens = Selection::parse("water and element O").unwrap();
//! assert_eq!(oxygens.atoms(&pdb, &positions).len(), 7_299);
//! let error = Selection::parse("name P and (z < 40").unwrap_err();
//! assert_eq!(error.position, 11); // the unclosed (
//! ```

use std::cell::{OnceCell, RefCell};
use std::collections::HashMap;
use std::fmt;

use crate::pdb::PdbStructure;
use crate::units::NM_PER_ANGSTROM;
use crate::vector::Vec3;

/// Residue names `water` matches: VMD's list (HOH from PDB/OpenMM, WAT from Amber, TIP3 from
/// CHARMM, SOL from GROMACS, and the rarer ones).
pub const WATER_RESIDUE_NAMES: [&str; 11] = [
    "H2O", "HHO", "OHH", "HOH", "OH2", "SOL", "WAT", "TIP", "TIP2", "TIP3", "TIP4",
];

/// The longest selection text accepted, in characters.
pub const MAX_SELECTION_CHARS: usize = 4096;

/// The deepest nesting accepted: parentheses and the prefix operators `not`, `same residue as`
/// and `byres` inside one another.
pub const MAX_SELECTION_NESTING: usize = 64;

/// A parsed selection; evaluate it on a structure with [`Selection::atoms`].
#[derive(Clone, Debug, PartialEq)]
pub struct Selection {
    text: String,
    root: Node,
}

/// Why a text is not a selection: the 0-based character position of the offending token (the
/// text's length when the text ended too early) and what the parser expected there.
#[derive(Clone, Debug, PartialEq)]
pub struct SelectionError {
    pub position: usize,
    pub message: String,
}

impl fmt::Display for SelectionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "selection, character {}: {}",
            self.position + 1,
            self.message
        )
    }
}

impl std::error::Error for SelectionError {}

#[derive(Clone, Copy, Debug, PartialEq)]
enum TextField {
    Name,
    ResidueName,
    Element,
    Chain,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum NumberField {
    Index,
    ResidueIndex,
    ResidueNumber,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Comparison {
    Less,
    LessOrEqual,
    Greater,
    GreaterOrEqual,
}

/// A `name`/`resname`/`element`/`chain` value list, compiled: literal values (no `*` or `?`)
/// sorted and deduplicated for lookup, glob patterns as characters. For elements both are ASCII
/// lower-cased, and so are the atoms' values they are compared with.
#[derive(Clone, Debug, PartialEq)]
struct TextMatch {
    field: TextField,
    literals: Vec<String>,
    globs: Vec<Vec<char>>,
}

impl TextMatch {
    fn new<'s>(field: TextField, patterns: impl IntoIterator<Item = &'s str>) -> Self {
        let mut literals = Vec::new();
        let mut globs = Vec::new();
        for pattern in patterns {
            let pattern = if field == TextField::Element {
                pattern.to_ascii_lowercase()
            } else {
                pattern.to_string()
            };
            if pattern.contains(['*', '?']) {
                globs.push(pattern.chars().collect::<Vec<char>>());
            } else {
                literals.push(pattern);
            }
        }
        literals.sort_unstable();
        literals.dedup();
        globs.sort_unstable();
        globs.dedup();
        TextMatch {
            field,
            literals,
            globs,
        }
    }

    /// Whether `value` (lower-cased for elements) is one of the values.
    fn matches(&self, value: &str) -> bool {
        self.literals
            .binary_search_by(|l| l.as_str().cmp(value))
            .is_ok()
            || self.globs.iter().any(|g| glob_match_chars(g, value))
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Node {
    All,
    None,
    /// Also `water`: residue names [`WATER_RESIDUE_NAMES`].
    Text(TextMatch),
    /// Inclusive ranges, sorted and merged (disjoint, not adjacent).
    Number(NumberField, Vec<[i64; 2]>),
    /// Axis 0..3, value in Å.
    Compare(usize, Comparison, f64),
    /// Axis, inclusive [low, high] in Å.
    Between(usize, f64, f64),
    /// Axis along z through (x, y), radius; Å.
    Cylinder {
        x: f64,
        y: f64,
        radius: f64,
    },
    Not(Box<Node>),
    SameResidue(Box<Node>),
    /// Two or more operands; a chain `a and b and c` is one node, so that long selections do
    /// not nest (and recurse) deeply.
    And(Vec<Node>),
    Or(Vec<Node>),
}

impl Node {
    fn uses_coordinates(&self) -> bool {
        match self {
            Node::Compare(..) | Node::Between(..) | Node::Cylinder { .. } => true,
            Node::Not(a) | Node::SameResidue(a) => a.uses_coordinates(),
            Node::And(operands) | Node::Or(operands) => operands.iter().any(Node::uses_coordinates),
            _ => false,
        }
    }
}

/// `a and b` (or `a or b`) as one flat node: operands that are themselves the same operator
/// are spliced in.
fn join(operands: Vec<Node>, and: bool) -> Node {
    let mut flat = Vec::with_capacity(operands.len());
    for operand in operands {
        match (operand, and) {
            (Node::And(inner), true) | (Node::Or(inner), false) => flat.extend(inner),
            (operand, _) => flat.push(operand),
        }
    }
    if flat.len() == 1 {
        return flat.pop().unwrap();
    }
    if and { Node::And(flat) } else { Node::Or(flat) }
}

/// Sorts and merges inclusive ranges into disjoint, non-adjacent ones.
fn merge_ranges(mut ranges: Vec<[i64; 2]>) -> Vec<[i64; 2]> {
    ranges.sort_unstable();
    let mut merged: Vec<[i64; 2]> = Vec::with_capacity(ranges.len());
    for [low, high] in ranges {
        match merged.last_mut() {
            Some(last) if low <= last[1].saturating_add(1) => last[1] = last[1].max(high),
            _ => merged.push([low, high]),
        }
    }
    merged
}

/// Whether `value` lies in one of the sorted, disjoint `ranges`.
fn in_ranges(ranges: &[[i64; 2]], value: i64) -> bool {
    let k = ranges.partition_point(|r| r[1] < value);
    k < ranges.len() && ranges[k][0] <= value
}

impl Selection {
    /// Parses `text` by the grammar in the module documentation.
    ///
    /// Texts longer than [`MAX_SELECTION_CHARS`] characters, or nested deeper than
    /// [`MAX_SELECTION_NESTING`], are refused.
    pub fn parse(text: &str) -> Result<Self, SelectionError> {
        let length = text.chars().count();
        if length > MAX_SELECTION_CHARS {
            return Err(SelectionError {
                position: MAX_SELECTION_CHARS,
                message: format!(
                    "selection is {length} characters long; at most {MAX_SELECTION_CHARS} are \
                     allowed"
                ),
            });
        }
        let tokens = tokenize(text)?;
        let mut parser = Parser {
            tokens: &tokens,
            next: 0,
            end: length,
            depth: 0,
        };
        if tokens.is_empty() {
            return Err(SelectionError {
                position: 0,
                message: "empty selection: expected a clause such as 'all' or 'name P'".into(),
            });
        }
        let root = parser.or()?;
        if let Some(token) = parser.peek() {
            let message = if token.kind == TokenKind::RightParen {
                "unmatched ')'".to_string()
            } else {
                format!(
                    "expected 'and', 'or' or the end of the selection, found {}",
                    token.describe()
                )
            };
            return Err(SelectionError {
                position: token.position,
                message,
            });
        }
        Ok(Selection {
            text: text.to_string(),
            root,
        })
    }

    /// The text this selection was parsed from.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Whether the selection has x/y/z clauses, so that it must be re-evaluated when atoms move.
    pub fn uses_coordinates(&self) -> bool {
        self.root.uses_coordinates()
    }

    /// The matching atoms' indices, sorted. Coordinate clauses test `positions_nm` (one per atom
    /// of `structure`, nm); without coordinate clauses `positions_nm` is not read and may be
    /// empty.
    ///
    /// # Panics
    /// If the selection uses coordinates and `positions_nm` does not have one position per atom.
    pub fn atoms(&self, structure: &PdbStructure, positions_nm: &[Vec3]) -> Vec<usize> {
        self.check_positions(structure, positions_nm);
        let lateral_box_nm = structure.box_nm.map_or([0.0; 2], |b| [b[0], b[1]]);
        self.select(structure, positions_nm, lateral_box_nm)
    }

    /// The matching atoms' indices, sorted, with each position wrapped into the periodic box
    /// `box_nm` first (x − L ⌊x/L⌋ per axis, in [0, L); an edge ≤ 0 or not finite leaves its
    /// axis as it is) and `cylinder` distances minimum-imaged in its x and y edges: the test of
    /// a selection against a running system's unwrapped positions.
    ///
    /// # Panics
    /// As [`Selection::atoms`].
    pub fn atoms_in_box(
        &self,
        structure: &PdbStructure,
        positions_nm: &[Vec3],
        box_nm: Vec3,
    ) -> Vec<usize> {
        self.check_positions(structure, positions_nm);
        if !self.uses_coordinates() {
            return self.select(structure, &[], [0.0; 2]);
        }
        let wrapped: Vec<Vec3> = positions_nm
            .iter()
            .map(|r| std::array::from_fn(|a| wrap_into_box(r[a], box_nm[a])))
            .collect();
        self.select(structure, &wrapped, [box_nm[0], box_nm[1]])
    }

    fn check_positions(&self, structure: &PdbStructure, positions_nm: &[Vec3]) {
        if self.uses_coordinates() {
            assert_eq!(
                positions_nm.len(),
                structure.atoms.len(),
                "selection {:?} tests coordinates: one position per atom is needed",
                self.text
            );
        }
    }

    /// The mask of the root over the structure's atoms, as indices.
    fn select(
        &self,
        structure: &PdbStructure,
        positions_nm: &[Vec3],
        lateral_box_nm: [f64; 2],
    ) -> Vec<usize> {
        let context = Context::new(structure, positions_nm, lateral_box_nm);
        let mut mask = vec![false; structure.atoms.len()];
        context.evaluate(&self.root, &mut mask, Combine::Set);
        mask.iter()
            .enumerate()
            .filter_map(|(i, &selected)| selected.then_some(i))
            .collect()
    }
}

/// `x` wrapped into [0, edge) (unchanged on a non-periodic axis: an edge ≤ 0 or not finite).
fn wrap_into_box(x: f64, edge: f64) -> f64 {
    if !(edge > 0.0 && edge.is_finite()) {
        return x;
    }
    let wrapped = x - edge * (x / edge).floor();
    // Rounding can land a tiny negative x on the edge itself.
    if wrapped >= edge { 0.0 } else { wrapped }
}

/// `d` minimum-imaged along an axis of edge `edge` (unchanged where it is not periodic).
fn minimum_image(d: f64, edge: f64) -> f64 {
    if edge > 0.0 && edge.is_finite() {
        d - edge * (d / edge).round()
    } else {
        d
    }
}

impl fmt::Display for Selection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

// ---------------------------------------------------------------------------------------------
// Evaluation: one boolean mask over the atoms (structure order), which each node sets, or
// intersects or unites with its own. Each node costs O(atoms) (text clauses add a lookup per
// distinct value, ranges a binary search per atom), so a selection costs O(atoms × nodes);
// scratch masks are reused, one per nesting level.

/// How a node's mask goes into the output mask.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Combine {
    Set,
    And,
    Or,
}

fn combine(out: &mut [bool], how: Combine, test: impl Fn(usize) -> bool) {
    match how {
        Combine::Set => {
            for (i, o) in out.iter_mut().enumerate() {
                *o = test(i);
            }
        }
        Combine::And => {
            for (i, o) in out.iter_mut().enumerate() {
                if *o {
                    *o = test(i);
                }
            }
        }
        Combine::Or => {
            for (i, o) in out.iter_mut().enumerate() {
                if !*o {
                    *o = test(i);
                }
            }
        }
    }
}

/// One text field's distinct values (ASCII lower-cased for elements) and each atom's.
struct Interned {
    ids: Vec<u32>,
    values: Vec<String>,
    index: HashMap<String, u32>,
}

impl Interned {
    fn new<'s>(values_per_atom: impl Iterator<Item = &'s str>, lower_case: bool) -> Self {
        let mut ids = Vec::with_capacity(values_per_atom.size_hint().0);
        let mut values = Vec::new();
        let mut index: HashMap<String, u32> = HashMap::new();
        let mut key = String::new();
        let mut last: Option<(&str, u32)> = None;
        for value in values_per_atom {
            let id = match last {
                Some((previous, id)) if previous == value => id,
                _ => {
                    key.clear();
                    if lower_case {
                        key.extend(value.chars().map(|c| c.to_ascii_lowercase()));
                    } else {
                        key.push_str(value);
                    }
                    match index.get(&key) {
                        Some(&id) => id,
                        None => {
                            let id = u32::try_from(values.len()).expect("under 2^32 atoms");
                            values.push(key.clone());
                            index.insert(key.clone(), id);
                            id
                        }
                    }
                }
            };
            last = Some((value, id));
            ids.push(id);
        }
        Interned { ids, values, index }
    }

    /// Per distinct value, whether `text` matches it: a lookup per literal when there are
    /// fewer literals than values and no globs, else a test per value.
    fn matching(&self, text: &TextMatch) -> Vec<bool> {
        if text.globs.is_empty() && text.literals.len() < self.values.len() {
            let mut matched = vec![false; self.values.len()];
            for literal in &text.literals {
                if let Some(&id) = self.index.get(literal) {
                    matched[id as usize] = true;
                }
            }
            matched
        } else {
            self.values.iter().map(|v| text.matches(v)).collect()
        }
    }
}

struct Context<'a> {
    structure: &'a PdbStructure,
    positions_nm: &'a [Vec3],
    /// The x and y edges `cylinder` images in, nm (≤ 0: not periodic).
    lateral_box_nm: [f64; 2],
    residue_of_atom: OnceCell<Vec<usize>>,
    /// By [`TextField`] as usize, built when a clause first needs it.
    text_fields: [OnceCell<Interned>; 4],
    /// Reused masks for the operands that cannot write into their parent's mask directly.
    scratch: RefCell<Vec<Vec<bool>>>,
}

impl<'a> Context<'a> {
    fn new(
        structure: &'a PdbStructure,
        positions_nm: &'a [Vec3],
        lateral_box_nm: [f64; 2],
    ) -> Self {
        Context {
            structure,
            positions_nm,
            lateral_box_nm,
            residue_of_atom: OnceCell::new(),
            text_fields: Default::default(),
            scratch: RefCell::new(Vec::new()),
        }
    }

    fn residue_of_atom(&self) -> &[usize] {
        self.residue_of_atom.get_or_init(|| {
            let mut residue_of_atom = vec![0; self.structure.atoms.len()];
            for (r, residue) in self.structure.residues.iter().enumerate() {
                for atom in residue.atoms.clone() {
                    residue_of_atom[atom] = r;
                }
            }
            residue_of_atom
        })
    }

    fn text_field(&self, field: TextField) -> &Interned {
        self.text_fields[field as usize].get_or_init(|| {
            let atoms = self.structure.atoms.iter();
            match field {
                TextField::Name => Interned::new(atoms.map(|a| a.name.as_str()), false),
                TextField::ResidueName => {
                    Interned::new(atoms.map(|a| a.residue_name.as_str()), false)
                }
                TextField::Element => Interned::new(atoms.map(|a| a.element.as_str()), true),
                TextField::Chain => Interned::new(atoms.map(|a| a.chain.as_str()), false),
            }
        })
    }

    /// The node's mask, evaluated into a scratch mask and passed to `f`.
    fn with_scratch<T>(&self, node: &Node, f: impl FnOnce(&[bool]) -> T) -> T {
        let n = self.structure.atoms.len();
        let mut mask = self
            .scratch
            .borrow_mut()
            .pop()
            .unwrap_or_else(|| vec![false; n]);
        self.evaluate(node, &mut mask, Combine::Set);
        let result = f(&mask);
        self.scratch.borrow_mut().push(mask);
        result
    }

    fn evaluate(&self, node: &Node, out: &mut [bool], how: Combine) {
        let atoms = &self.structure.atoms;
        match node {
            Node::All => {
                if how != Combine::And {
                    out.fill(true);
                }
            }
            Node::None => {
                if how != Combine::Or {
                    out.fill(false);
                }
            }
            Node::Text(text) => {
                let field = self.text_field(text.field);
                let matched = field.matching(text);
                combine(out, how, |i| matched[field.ids[i] as usize]);
            }
            Node::Number(field, ranges) => match field {
                NumberField::Index => combine(out, how, |i| in_ranges(ranges, i as i64)),
                NumberField::ResidueIndex => {
                    let residue_of_atom = self.residue_of_atom();
                    combine(out, how, |i| in_ranges(ranges, residue_of_atom[i] as i64))
                }
                NumberField::ResidueNumber => {
                    combine(out, how, |i| in_ranges(ranges, atoms[i].residue_number))
                }
            },
            Node::Compare(axis, comparison, angstrom) => {
                let threshold_nm = angstrom * NM_PER_ANGSTROM;
                let positions = self.positions_nm;
                match comparison {
                    Comparison::Less => combine(out, how, |i| positions[i][*axis] < threshold_nm),
                    Comparison::LessOrEqual => {
                        combine(out, how, |i| positions[i][*axis] <= threshold_nm)
                    }
                    Comparison::Greater => {
                        combine(out, how, |i| positions[i][*axis] > threshold_nm)
                    }
                    Comparison::GreaterOrEqual => {
                        combine(out, how, |i| positions[i][*axis] >= threshold_nm)
                    }
                }
            }
            Node::Between(axis, low, high) => {
                let (low_nm, high_nm) = (low * NM_PER_ANGSTROM, high * NM_PER_ANGSTROM);
                let positions = self.positions_nm;
                combine(out, how, |i| {
                    let x = positions[i][*axis];
                    low_nm <= x && x <= high_nm
                })
            }
            Node::Cylinder { x, y, radius } => {
                let axis_nm = [x * NM_PER_ANGSTROM, y * NM_PER_ANGSTROM];
                let radius_nm = radius * NM_PER_ANGSTROM;
                let [lx, ly] = self.lateral_box_nm;
                let positions = self.positions_nm;
                combine(out, how, |i| {
                    let dx = minimum_image(positions[i][0] - axis_nm[0], lx);
                    let dy = minimum_image(positions[i][1] - axis_nm[1], ly);
                    dx * dx + dy * dy < radius_nm * radius_nm
                })
            }
            Node::Not(a) => {
                if how == Combine::Set {
                    self.evaluate(a, out, Combine::Set);
                    for o in out.iter_mut() {
                        *o = !*o;
                    }
                } else {
                    self.with_scratch(a, |inner| combine(out, how, |i| !inner[i]));
                }
            }
            Node::SameResidue(a) => {
                let residue_of_atom = self.residue_of_atom();
                let residue_selected = self.with_scratch(a, |inner| {
                    let mut residue_selected = vec![false; self.structure.residues.len()];
                    for (i, &s) in inner.iter().enumerate() {
                        if s {
                            residue_selected[residue_of_atom[i]] = true;
                        }
                    }
                    residue_selected
                });
                combine(out, how, |i| residue_selected[residue_of_atom[i]]);
            }
            Node::And(operands) | Node::Or(operands) => {
                let own = if matches!(node, Node::And(_)) {
                    Combine::And
                } else {
                    Combine::Or
                };
                if how == Combine::Set || how == own {
                    for (k, operand) in operands.iter().enumerate() {
                        let how = if k == 0 { how } else { own };
                        self.evaluate(operand, out, how);
                    }
                } else {
                    self.with_scratch(node, |inner| combine(out, how, |i| inner[i]));
                }
            }
        }
    }
}

/// Glob match with `*` (any run, possibly empty) and `?` (one character), by the classic
/// backtracking to the last star: linear for one star, fine for atom names.
#[cfg(test)]
fn glob_match(pattern: &str, value: &str, ignore_case: bool) -> bool {
    let (pattern, value) = if ignore_case {
        (pattern.to_ascii_lowercase(), value.to_ascii_lowercase())
    } else {
        (pattern.to_string(), value.to_string())
    };
    glob_match_chars(&pattern.chars().collect::<Vec<char>>(), &value)
}

/// [`glob_match`] for a pattern split into characters, case-sensitive; allocates only for a
/// non-ASCII value.
fn glob_match_chars(pattern: &[char], value: &str) -> bool {
    if value.is_ascii() {
        glob(pattern, value.as_bytes())
    } else {
        glob(pattern, &value.chars().collect::<Vec<char>>())
    }
}

fn glob<C: Copy + Into<char>>(p: &[char], v: &[C]) -> bool {
    let (mut pi, mut vi) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while vi < v.len() {
        if pi < p.len() && (p[pi] == '?' || (p[pi] != '*' && p[pi] == v[vi].into())) {
            pi += 1;
            vi += 1;
        } else if pi < p.len() && p[pi] == '*' {
            star = Some((pi, vi));
            pi += 1;
        } else if let Some((star_p, star_v)) = star {
            pi = star_p + 1;
            vi = star_v + 1;
            star = Some((star_p, star_v + 1));
        } else {
            return false;
        }
    }
    p[pi..].iter().all(|&c| c == '*')
}

// ---------------------------------------------------------------------------------------------
// Tokens: words (anything but white space, parentheses and comparison signs), parentheses and
// comparison operators, each with its 0-based character position.

#[derive(Clone, Debug, PartialEq)]
enum TokenKind {
    Word(String),
    LeftParen,
    RightParen,
    Compare(Comparison),
}

#[derive(Clone, Debug)]
struct Token {
    kind: TokenKind,
    position: usize,
}

impl Token {
    fn describe(&self) -> String {
        match &self.kind {
            TokenKind::Word(w) => format!("'{w}'"),
            TokenKind::LeftParen => "'('".into(),
            TokenKind::RightParen => "')'".into(),
            TokenKind::Compare(c) => format!("'{}'", comparison_text(*c)),
        }
    }

    fn word(&self) -> Option<&str> {
        match &self.kind {
            TokenKind::Word(w) => Some(w),
            _ => None,
        }
    }

    /// A word that is one of the operators `and`, `or`, `not`.
    fn is_operator(&self) -> bool {
        self.word().is_some_and(|w| {
            ["and", "or", "not"]
                .iter()
                .any(|op| w.eq_ignore_ascii_case(op))
        })
    }

    /// A word that ends a value list: an operator or a clause keyword other than x, y, z
    /// (which are also chain identifiers).
    fn ends_values(&self) -> bool {
        self.is_operator()
            || self.word().is_some_and(|w| {
                VALUE_LIST_TERMINATORS
                    .iter()
                    .any(|k| w.eq_ignore_ascii_case(k))
            })
    }
}

const VALUE_LIST_TERMINATORS: [&str; 13] = [
    "all", "none", "water", "name", "resname", "element", "chain", "index", "resindex", "resid",
    "same", "byres", "cylinder",
];

fn comparison_text(c: Comparison) -> &'static str {
    match c {
        Comparison::Less => "<",
        Comparison::LessOrEqual => "<=",
        Comparison::Greater => ">",
        Comparison::GreaterOrEqual => ">=",
    }
}

fn tokenize(text: &str) -> Result<Vec<Token>, SelectionError> {
    let chars: Vec<char> = text.chars().collect();
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let position = i;
        let kind = match c {
            c if c.is_whitespace() => {
                i += 1;
                continue;
            }
            '(' => {
                i += 1;
                TokenKind::LeftParen
            }
            ')' => {
                i += 1;
                TokenKind::RightParen
            }
            '<' | '>' => {
                let or_equal = chars.get(i + 1) == Some(&'=');
                i += if or_equal { 2 } else { 1 };
                TokenKind::Compare(match (c, or_equal) {
                    ('<', false) => Comparison::Less,
                    ('<', true) => Comparison::LessOrEqual,
                    ('>', false) => Comparison::Greater,
                    _ => Comparison::GreaterOrEqual,
                })
            }
            '=' | '!' => {
                return Err(SelectionError {
                    position,
                    message: format!(
                        "'{c}' is not an operator here: compare coordinates with <, <=, > or >=, \
                         or give a range 'z 1.0 to 3.5'; negate with 'not'"
                    ),
                });
            }
            _ => {
                let start = i;
                while i < chars.len()
                    && !chars[i].is_whitespace()
                    && !matches!(chars[i], '(' | ')' | '<' | '>' | '=' | '!')
                {
                    i += 1;
                }
                TokenKind::Word(chars[start..i].iter().collect())
            }
        };
        tokens.push(Token { kind, position });
    }
    Ok(tokens)
}

// ---------------------------------------------------------------------------------------------
// Recursive descent.

struct Parser<'a> {
    tokens: &'a [Token],
    next: usize,
    /// Character count of the text: the position reported when it ends too early.
    end: usize,
    /// Parentheses and prefix operators open around the current token.
    depth: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Token> {
        self.tokens.get(self.next)
    }

    fn peek_keyword(&self, keyword: &str) -> bool {
        self.peek()
            .and_then(Token::word)
            .is_some_and(|w| w.eq_ignore_ascii_case(keyword))
    }

    fn error_here(&self, expected: &str) -> SelectionError {
        match self.peek() {
            Some(token) => SelectionError {
                position: token.position,
                message: format!("expected {expected}, found {}", token.describe()),
            },
            None => SelectionError {
                position: self.end,
                message: format!("expected {expected}, found the end of the selection"),
            },
        }
    }

    fn or(&mut self) -> Result<Node, SelectionError> {
        let mut operands = vec![self.and()?];
        while self.peek_keyword("or") {
            self.next += 1;
            operands.push(self.and()?);
        }
        Ok(join(operands, false))
    }

    fn and(&mut self) -> Result<Node, SelectionError> {
        let mut operands = vec![self.unary()?];
        while self.peek_keyword("and") {
            self.next += 1;
            operands.push(self.unary()?);
        }
        Ok(join(operands, true))
    }

    /// Enters one more level of nesting at the next token, or refuses it past the limit.
    fn nest(&mut self) -> Result<(), SelectionError> {
        if self.depth >= MAX_SELECTION_NESTING {
            return Err(SelectionError {
                position: self.peek().map_or(self.end, |t| t.position),
                message: format!(
                    "the selection is nested more than {MAX_SELECTION_NESTING} deep \
                     (parentheses and not, same residue as, byres inside one another)"
                ),
            });
        }
        self.depth += 1;
        Ok(())
    }

    fn unary(&mut self) -> Result<Node, SelectionError> {
        if self.peek_keyword("not") {
            self.nest()?;
            self.next += 1;
            let node = Node::Not(Box::new(self.unary()?));
            self.depth -= 1;
            return Ok(node);
        }
        if self.peek_keyword("byres") {
            self.nest()?;
            self.next += 1;
            let node = Node::SameResidue(Box::new(self.unary()?));
            self.depth -= 1;
            return Ok(node);
        }
        if self.peek_keyword("same") {
            self.nest()?;
            self.next += 1;
            for word in ["residue", "as"] {
                if !self.peek_keyword(word) {
                    return Err(self.error_here(&format!(
                        "'{word}' in 'same residue as' (the only 'same' form supported)"
                    )));
                }
                self.next += 1;
            }
            let node = Node::SameResidue(Box::new(self.unary()?));
            self.depth -= 1;
            return Ok(node);
        }
        self.primary()
    }

    fn primary(&mut self) -> Result<Node, SelectionError> {
        const CLAUSE: &str = "a clause (all, none, water, name, resname, element, chain, \
                              index, resindex, resid, x, y, z, cylinder, not, same residue as, \
                              byres) \
                              or '('";
        let Some(token) = self.peek() else {
            return Err(self.error_here(CLAUSE));
        };
        let position = token.position;
        let keyword = match &token.kind {
            TokenKind::LeftParen => {
                self.nest()?;
                self.next += 1;
                let inner = self.or()?;
                match self.peek() {
                    Some(t) if t.kind == TokenKind::RightParen => {
                        self.next += 1;
                        self.depth -= 1;
                        return Ok(inner);
                    }
                    Some(_) => return Err(self.error_here("'and', 'or' or ')'")),
                    None => {
                        return Err(SelectionError {
                            position,
                            message: "'(' is never closed: expected ')'".into(),
                        });
                    }
                }
            }
            TokenKind::Word(w) => w.to_ascii_lowercase(),
            _ => return Err(self.error_here(CLAUSE)),
        };
        let text_field = match keyword.as_str() {
            "name" => Some(TextField::Name),
            "resname" => Some(TextField::ResidueName),
            "element" => Some(TextField::Element),
            "chain" => Some(TextField::Chain),
            _ => None,
        };
        let number_field = match keyword.as_str() {
            "index" => Some(NumberField::Index),
            "resindex" => Some(NumberField::ResidueIndex),
            "resid" => Some(NumberField::ResidueNumber),
            _ => None,
        };
        let axis = match keyword.as_str() {
            "x" => Some(0),
            "y" => Some(1),
            "z" => Some(2),
            _ => None,
        };
        self.next += 1;
        match keyword.as_str() {
            "all" => return Ok(Node::All),
            "none" => return Ok(Node::None),
            "water" => {
                return Ok(Node::Text(TextMatch::new(
                    TextField::ResidueName,
                    WATER_RESIDUE_NAMES,
                )));
            }
            _ => {}
        }
        if let Some(field) = text_field {
            let patterns = self.values(&keyword, "a name or pattern")?;
            return Ok(Node::Text(TextMatch::new(
                field,
                patterns.iter().map(|(w, _)| w.as_str()),
            )));
        }
        if let Some(field) = number_field {
            return self.ranges(field, &keyword);
        }
        if let Some(axis) = axis {
            return self.coordinate(axis, &keyword);
        }
        if keyword == "cylinder" {
            return self.cylinder();
        }
        self.next -= 1;
        Err(self.error_here(CLAUSE))
    }

    /// Words up to the next operator, ')' or the end; at least one.
    fn values(
        &mut self,
        keyword: &str,
        what: &str,
    ) -> Result<Vec<(String, usize)>, SelectionError> {
        let mut values = Vec::new();
        while let Some(token) = self.peek() {
            if token.ends_values() {
                break;
            }
            match token.word() {
                Some(w) => values.push((w.to_string(), token.position)),
                None => break,
            }
            self.next += 1;
        }
        if values.is_empty() {
            return Err(self.error_here(&format!("{what} after '{keyword}'")));
        }
        // `name P z > 40`: the axis was read as a value; say what is missing.
        if let (
            Some(Token {
                kind: TokenKind::Compare(_),
                ..
            }),
            Some((last, position)),
        ) = (self.peek(), values.last())
            && ["x", "y", "z"].iter().any(|a| last.eq_ignore_ascii_case(a))
        {
            return Err(SelectionError {
                position: *position,
                message: format!("expected 'and' or 'or' before the coordinate clause '{last} …'"),
            });
        }
        Ok(values)
    }

    fn ranges(&mut self, field: NumberField, keyword: &str) -> Result<Node, SelectionError> {
        let non_negative = field != NumberField::ResidueNumber;
        let what = if non_negative {
            "a 0-based index or range such as 0-99"
        } else {
            "a residue number or range such as 1-128"
        };
        let words = self.values(keyword, what)?;
        let mut ranges = Vec::new();
        let mut k = 0;
        while k < words.len() {
            let (word, position) = (&words[k].0, words[k].1);
            let range = if k + 2 < words.len() && words[k + 1].0.eq_ignore_ascii_case("to") {
                let low = parse_integer(word, position, non_negative, what)?;
                let high = parse_integer(&words[k + 2].0, words[k + 2].1, non_negative, what)?;
                k += 3;
                [low, high]
            } else {
                k += 1;
                parse_range(word, position, non_negative, what)?
            };
            if range[0] > range[1] {
                return Err(SelectionError {
                    position,
                    message: format!(
                        "range {}-{} is empty: give the lower end first",
                        range[0], range[1]
                    ),
                });
            }
            ranges.push(range);
        }
        Ok(Node::Number(field, merge_ranges(ranges)))
    }

    fn coordinate(&mut self, axis: usize, keyword: &str) -> Result<Node, SelectionError> {
        let expected = format!("'<', '<=', '>', '>=' or a range 'a to b' (Å) after '{keyword}'");
        match self.peek().map(|t| t.kind.clone()) {
            Some(TokenKind::Compare(comparison)) => {
                self.next += 1;
                let value = self.number(&format!(
                    "a coordinate in Å after '{keyword} {}'",
                    comparison_text(comparison)
                ))?;
                Ok(Node::Compare(axis, comparison, value))
            }
            Some(TokenKind::Word(w)) if !self.peek().unwrap().is_operator() => {
                if w.parse::<f64>().is_err() {
                    return Err(self.error_here(&expected));
                }
                let low = self.number(&expected)?;
                if !self.peek_keyword("to") {
                    return Err(self.error_here(&format!("'to' in '{keyword} {w} to …'")));
                }
                self.next += 1;
                let position = self.peek().map_or(self.end, |t| t.position);
                let high = self.number(&format!("the upper end in Å of '{keyword} {w} to …'"))?;
                if low > high {
                    return Err(SelectionError {
                        position,
                        message: format!(
                            "range {keyword} {low} to {high} is empty: give the lower end first"
                        ),
                    });
                }
                Ok(Node::Between(axis, low, high))
            }
            _ => Err(self.error_here(&expected)),
        }
    }

    /// `cylinder X Y R` after the keyword: the axis's x and y and a radius > 0, Å.
    fn cylinder(&mut self) -> Result<Node, SelectionError> {
        let x = self.number("the axis's x in Å after 'cylinder' (cylinder X Y R)")?;
        let y = self.number("the axis's y in Å in 'cylinder X Y R'")?;
        let position = self.peek().map_or(self.end, |t| t.position);
        let radius = self.number("the radius in Å in 'cylinder X Y R'")?;
        if radius <= 0.0 {
            return Err(SelectionError {
                position,
                message: format!("the cylinder's radius {radius} Å must be positive"),
            });
        }
        Ok(Node::Cylinder { x, y, radius })
    }

    fn number(&mut self, expected: &str) -> Result<f64, SelectionError> {
        let value = self
            .peek()
            .and_then(Token::word)
            .and_then(|w| w.parse::<f64>().ok())
            .filter(|v| v.is_finite());
        match value {
            Some(v) => {
                self.next += 1;
                Ok(v)
            }
            None => Err(self.error_here(expected)),
        }
    }
}

fn parse_integer(
    text: &str,
    position: usize,
    non_negative: bool,
    what: &str,
) -> Result<i64, SelectionError> {
    match text.parse::<i64>() {
        Ok(v) if !(non_negative && v < 0) => Ok(v),
        _ => Err(SelectionError {
            position,
            message: format!("expected {what}, found '{text}'"),
        }),
    }
}

/// `n`, `a-b` or `a:b`; a leading minus belongs to the first number (`-5-3` is −5 to 3).
fn parse_range(
    text: &str,
    position: usize,
    non_negative: bool,
    what: &str,
) -> Result<[i64; 2], SelectionError> {
    let separator = text
        .char_indices()
        .skip(1)
        .find(|&(_, c)| c == '-' || c == ':')
        .map(|(i, _)| i);
    match separator {
        None => {
            let v = parse_integer(text, position, non_negative, what)?;
            Ok([v, v])
        }
        Some(s) => {
            let bad = || SelectionError {
                position,
                message: format!("expected {what}, found '{text}'"),
            };
            let low = parse_integer(&text[..s], position, non_negative, what).map_err(|_| bad())?;
            let high =
                parse_integer(&text[s + 1..], position, non_negative, what).map_err(|_| bad())?;
            Ok([low, high])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::glob_match;

    #[test]
    fn globs() {
        assert!(glob_match("H*", "H13A", false));
        assert!(glob_match("H*", "H", false));
        assert!(!glob_match("H*", "OH2", false));
        assert!(glob_match("*2*", "OH2", false));
        assert!(glob_match("C2?", "C21", false));
        assert!(!glob_match("C2?", "C2", false));
        assert!(glob_match("c*", "CL", true));
        assert!(!glob_match("c*", "CL", false));
        assert!(glob_match("*A*B", "xxAyyAzzB", false));
        assert!(glob_match("**", "", false));
    }
}
