//! The selection grammar on the vendored FS bilayer (128 DMPC, written "DMP" by OpenMM, and
//! 7,299 TIP3P waters "HOH"; 37,001 atoms): every keyword against a direct count over the
//! parsed PDB, precedence, coordinate clauses and parse errors with their positions.

use std::sync::OnceLock;

use md::pdb::PdbStructure;
use md::selection::Selection;
use md::structures::FS_BILAYER_PDB;
use md::vector::Vec3;

fn fs() -> &'static (PdbStructure, Vec<Vec3>) {
    static FS: OnceLock<(PdbStructure, Vec<Vec3>)> = OnceLock::new();
    FS.get_or_init(|| {
        let pdb = PdbStructure::parse(FS_BILAYER_PDB).unwrap();
        let positions = pdb.positions_nm();
        (pdb, positions)
    })
}

fn select(text: &str) -> Vec<usize> {
    let (pdb, positions) = fs();
    Selection::parse(text)
        .unwrap_or_else(|e| panic!("{text:?}: {e}"))
        .atoms(pdb, positions)
}

fn count(text: &str) -> usize {
    select(text).len()
}

/// Atom indices for which `keep` holds, by a direct loop over the structure.
fn direct(keep: impl Fn(usize, &md::pdb::PdbAtom) -> bool) -> Vec<usize> {
    let (pdb, _) = fs();
    pdb.atoms
        .iter()
        .enumerate()
        .filter(|(i, a)| keep(*i, a))
        .map(|(i, _)| i)
        .collect()
}

const N_ATOMS: usize = 37_001;
const N_LIPIDS: usize = 128;
const N_WATERS: usize = 7_299;
const ATOMS_PER_DMPC: usize = 118;

#[test]
fn all_none_and_residue_names() {
    assert_eq!(count("all"), N_ATOMS);
    assert_eq!(count("none"), 0);
    assert_eq!(count("resname DMP"), N_LIPIDS * ATOMS_PER_DMPC);
    assert_eq!(count("resname HOH"), 3 * N_WATERS);
    assert_eq!(count("resname DMP HOH"), N_ATOMS);
    // The PDB's name, as written: OpenMM truncated DMPC to DMP.
    assert_eq!(count("resname DMPC"), 0);
    assert_eq!(count("resname DMP DMPC"), N_LIPIDS * ATOMS_PER_DMPC);
    assert_eq!(count("resname DM*"), N_LIPIDS * ATOMS_PER_DMPC);
    // Residue names are case-sensitive (as in VMD), keywords are not.
    assert_eq!(count("resname dmp"), 0);
    assert_eq!(count("RESNAME DMP"), N_LIPIDS * ATOMS_PER_DMPC);
}

#[test]
fn atom_names_and_wildcards() {
    assert_eq!(count("name P"), N_LIPIDS);
    assert_eq!(count("name P N"), 2 * N_LIPIDS);
    assert_eq!(count("name P N C21"), 3 * N_LIPIDS);
    assert_eq!(select("name H*"), direct(|_, a| a.name.starts_with('H')));
    assert_eq!(
        select("name C2?"),
        direct(|_, a| a.name.len() == 3 && a.name.starts_with("C2"))
    );
    assert_eq!(select("name *A"), direct(|_, a| a.name.ends_with('A')));
    assert_eq!(count("name OH2"), 0, "OpenMM writes water oxygens as O");
    assert_eq!(count("water and name O"), N_WATERS);
}

#[test]
fn elements_water_and_chains() {
    assert_eq!(count("water and element O"), N_WATERS);
    assert_eq!(
        count("water and element o"),
        N_WATERS,
        "elements ignore case"
    );
    assert_eq!(count("water"), 3 * N_WATERS);
    assert_eq!(select("water"), select("resname HOH"));
    assert_eq!(count("element P"), N_LIPIDS);
    assert_eq!(count("element N P"), 2 * N_LIPIDS);
    assert_eq!(select("element H"), direct(|_, a| a.element == "H"));
    assert_eq!(
        count("element C H N O P"),
        N_ATOMS,
        "every atom is C, H, N, O or P"
    );
    assert_eq!(select("chain B"), direct(|_, a| a.chain == "B"));
    assert_eq!(
        select("chain A B"),
        direct(|_, a| a.chain == "A" || a.chain == "B")
    );
    assert!(count("chain B") > 3 * 3000);
}

#[test]
fn index_ranges() {
    let expected: Vec<usize> = (0..=99).chain([200]).chain(300..=310).collect();
    assert_eq!(select("index 0-99 200 300-310"), expected);
    assert_eq!(select("index 0:99 200 300:310"), expected);
    assert_eq!(select("index 0 to 99 200 300 to 310"), expected);
    assert_eq!(
        select("index 300-310 0-99 200 50-60"),
        expected,
        "overlaps and order"
    );
    assert_eq!(select("index 37000"), vec![37_000]);
    assert_eq!(
        count("index 36990-40000"),
        11,
        "ranges past the end are clipped"
    );
    assert_eq!(select("not index 1-37000"), vec![0]);
}

#[test]
fn residue_numbers_and_residue_indices() {
    let (pdb, _) = fs();
    // PDB residue numbers repeat: OpenMM gave the first 26 lipids chains A..Z, residue 1 each.
    assert_eq!(select("resid 1"), direct(|_, a| a.residue_number == 1));
    assert_eq!(
        select("resid 1-128"),
        direct(|_, a| (1..=128).contains(&a.residue_number))
    );
    assert_eq!(
        select("resid 5 10-12"),
        direct(|_, a| [5, 10, 11, 12].contains(&a.residue_number))
    );
    // Residue indices are unique: the lipids are the first 128 residues.
    assert_eq!(pdb.residues.len(), N_LIPIDS + N_WATERS);
    assert_eq!(select("resindex 0-127"), select("resname DMP"));
    assert_eq!(count("resindex 0"), ATOMS_PER_DMPC);
    assert_eq!(
        select("resindex 128"),
        vec![
            128 * ATOMS_PER_DMPC,
            128 * ATOMS_PER_DMPC + 1,
            128 * ATOMS_PER_DMPC + 2
        ]
    );
}

#[test]
fn coordinates_in_angstrom() {
    let (pdb, positions) = fs();
    // The bilayer midplane: the mean z of the 128 phosphorus atoms.
    let p = select("name P");
    let mid_angstrom = p.iter().map(|&i| positions[i][2]).sum::<f64>() / p.len() as f64 * 10.0;
    assert!(
        (mid_angstrom - 45.5).abs() < 0.1,
        "midplane at {mid_angstrom} Å"
    );
    // One leaflet each side (P at 22.8–33.3 Å and 58.3–68.4 Å), a wide gap between them.
    for cut in [40.0, 45.5, 50.0] {
        assert_eq!(
            count(&format!("resname DMP and name P and z > {cut}")),
            64,
            "z > {cut}"
        );
        assert_eq!(
            count(&format!("resname DMP and name P and z < {cut}")),
            64,
            "z < {cut}"
        );
    }
    assert_eq!(count("name P and z 20 to 35"), 64);
    assert_eq!(count("name P and z 20 to 70"), 128);
    let upper = direct(|i, a| a.name == "P" && positions[i][2] * 10.0 > 45.5);
    assert_eq!(select("name P and z > 45.5"), upper);
    assert_eq!(
        select("name P and z>45.5"),
        upper,
        "no spaces needed around operators"
    );
    assert_eq!(select("name P and not z <= 45.5"), upper);
    assert_eq!(
        select("x < 10 and y >= 20.5 and z 0 to 30"),
        direct(|i, _| {
            let r = positions[i].map(|v| v * 10.0);
            r[0] < 10.0 && r[1] >= 20.5 && (0.0..=30.0).contains(&r[2])
        })
    );
    assert_eq!(
        count("z > -1"),
        direct(|i, _| positions[i][2] > -0.1).len(),
        "negative numbers"
    );
    assert!(
        count("z > -1") < N_ATOMS,
        "a few atoms stick out below z = 0"
    );
    // Evaluated on the positions given, not the PDB's.
    let shifted: Vec<Vec3> = positions.iter().map(|r| [r[0], r[1], r[2] + 3.0]).collect();
    let selection = Selection::parse("name P and z > 75.5").unwrap();
    assert_eq!(selection.atoms(pdb, &shifted), upper);
    assert_eq!(selection.atoms(pdb, positions).len(), 0);
}

#[test]
fn uses_coordinates() {
    let (pdb, _) = fs();
    for (text, uses) in [
        ("all", false),
        ("name P and resname DMP", false),
        ("z < 3", true),
        ("not (name P or x 1 to 2)", true),
        ("same residue as (water and z > 60)", true),
    ] {
        assert_eq!(
            Selection::parse(text).unwrap().uses_coordinates(),
            uses,
            "{text}"
        );
    }
    // Without coordinate clauses the positions are not needed.
    let names = Selection::parse("name P").unwrap();
    assert_eq!(names.atoms(pdb, &[]).len(), N_LIPIDS);
}

#[test]
#[should_panic(expected = "tests coordinates")]
fn coordinates_need_positions() {
    let (pdb, _) = fs();
    Selection::parse("z < 3").unwrap().atoms(pdb, &[]);
}

#[test]
fn precedence_not_and_or() {
    // not > and > or.
    assert_eq!(count("not water and name P or name N"), 2 * N_LIPIDS);
    assert_eq!(count("name P or name N and water"), N_LIPIDS);
    assert_eq!(count("(name P or name N) and water"), 0);
    assert_eq!(count("name P or (name N and water)"), N_LIPIDS);
    assert_eq!(
        count("not water and name O"),
        0,
        "lipid oxygens are O11..O32"
    );
    assert_eq!(count("not (water and name O)"), N_ATOMS - N_WATERS);
    assert_eq!(count("not not all"), N_ATOMS);
    assert_eq!(count("not name P and not name N"), N_ATOMS - 2 * N_LIPIDS);
    assert_eq!(count("name P and name N"), 0);
    assert_eq!(
        count("water and element O or resname DMP and name P"),
        N_WATERS + N_LIPIDS
    );
    assert_eq!(count("((((name P))))"), N_LIPIDS);
    assert_eq!(
        count("NAME P AND NOT WATER"),
        N_LIPIDS,
        "keywords ignore case"
    );
}

#[test]
fn same_residue_as() {
    let (pdb, positions) = fs();
    let high_oxygens =
        direct(|i, a| a.residue_name == "HOH" && a.name == "O" && positions[i][2] > 6.0);
    assert!(high_oxygens.len() > 500);
    let molecules = select("same residue as (water and name O and z > 60)");
    assert_eq!(molecules.len(), 3 * high_oxygens.len());
    for &o in &high_oxygens {
        for k in 0..3 {
            assert!(molecules.binary_search(&(o + k)).is_ok());
        }
    }
    assert_eq!(molecules, select("byres (water and name O and z > 60)"));
    // Whole lipids from their phosphorus.
    assert_eq!(
        count("same residue as (name P and z > 45.5)"),
        64 * ATOMS_PER_DMPC
    );
    assert_eq!(count("same residue as name P"), N_LIPIDS * ATOMS_PER_DMPC);
    // Binds like not: byres applies to the first clause only.
    assert_eq!(count("byres name P and name N"), N_LIPIDS);
    let _ = pdb;
}

#[test]
fn display_keeps_the_text() {
    let selection = Selection::parse("water and z > 60").unwrap();
    assert_eq!(selection.to_string(), "water and z > 60");
    assert_eq!(selection.text(), "water and z > 60");
}

#[test]
fn parse_errors_name_the_position() {
    // (text, 0-based character position, a fragment of the message)
    let cases: &[(&str, usize, &str)] = &[
        ("", 0, "empty selection"),
        ("   ", 0, "empty selection"),
        ("name", 4, "a name or pattern after 'name'"),
        ("name P and", 10, "expected a clause"),
        ("name P or or name N", 10, "expected a clause"),
        ("(name P", 0, "never closed"),
        ("name P)", 6, "unmatched ')'"),
        ("name P (name N)", 7, "expected 'and', 'or'"),
        ("name P resname DMP", 7, "expected 'and', 'or'"),
        ("name P z > 40", 7, "before the coordinate clause"),
        ("resname", 7, "after 'resname'"),
        ("index", 5, "index or range"),
        ("index 5-3", 6, "is empty"),
        ("index 1 to", 8, "found 'to'"),
        ("index -1", 6, "0-based index"),
        ("index 1.5", 6, "0-based index"),
        ("index a-b", 6, "0-based index"),
        ("resid x", 6, "residue number"),
        ("z", 1, "'<', '<=', '>', '>='"),
        ("z = 3", 2, "not an operator"),
        ("z != 3", 2, "not an operator"),
        ("z < abc", 4, "coordinate in Å after 'z <'"),
        ("z <", 3, "found the end"),
        ("z 1", 3, "'to'"),
        ("z 3 to 1", 7, "is empty"),
        ("z 1 to", 6, "upper end"),
        ("protein", 0, "expected a clause"),
        ("name P and foo", 11, "expected a clause"),
        ("not", 3, "expected a clause"),
        ("same residue name P", 13, "'as'"),
        ("same atom as name P", 5, "'residue'"),
        (")", 0, "expected a clause"),
        ("< 3", 0, "expected a clause"),
        ("name P and (z > 40 or", 21, "expected a clause"),
        ("cylinder", 8, "the axis's x"),
        ("cylinder 1 2", 12, "the radius"),
        ("cylinder 1 2 0", 13, "must be positive"),
        ("cylinder 1 2 -3", 13, "must be positive"),
        ("cylinder 1 y 3", 11, "the axis's y"),
        ("name OH2 cylinder 1 2 3", 9, "expected 'and', 'or'"),
    ];
    for &(text, position, fragment) in cases {
        let error = Selection::parse(text).expect_err(text);
        assert_eq!(error.position, position, "{text:?}: {error}");
        assert!(error.message.contains(fragment), "{text:?}: {error}");
    }
    // Positions count characters, not bytes.
    let error = Selection::parse("name Å and").unwrap_err();
    assert_eq!(error.position, 10);
    assert_eq!(
        Selection::parse("name P and").unwrap_err().to_string(),
        "selection, character 11: expected a clause (all, none, water, name, resname, element, \
         chain, index, resindex, resid, x, y, z, cylinder, not, same residue as, byres) or '(', \
         found the end of the selection"
    );
}

/// `clause` repeated, joined with " or ", to exactly `chars` characters (padded with spaces).
fn repeated(clause: &str, chars: usize) -> String {
    let mut text = clause.to_string();
    while text.len() + 4 + clause.len() <= chars {
        text.push_str(" or ");
        text.push_str(clause);
    }
    while text.len() < chars {
        text.push(' ');
    }
    text
}

#[test]
fn longest_selection_evaluates_quickly() {
    use md::selection::MAX_SELECTION_CHARS;
    assert_eq!(MAX_SELECTION_CHARS, 4096);
    let (pdb, positions) = fs();
    for (clause, expected) in [
        ("name P N", select("name P N")),
        (
            "resname DMP and name C2*",
            select("resname DMP and name C2*"),
        ),
        (
            "same residue as (water and name O and z > 60) or name P N C21 C3?",
            select("same residue as (water and name O and z > 60) or name P N C21 C3?"),
        ),
    ] {
        let text = repeated(clause, MAX_SELECTION_CHARS);
        assert_eq!(text.chars().count(), MAX_SELECTION_CHARS);
        let start = std::time::Instant::now();
        let selection = Selection::parse(&text).unwrap();
        let atoms = selection.atoms(pdb, positions);
        let elapsed = start.elapsed();
        println!(
            "{clause:?} × {}: {elapsed:?}",
            text.matches(" or ").count() + 1
        );
        assert_eq!(atoms, expected, "{clause}");
        assert!(elapsed.as_secs_f64() < 2.0, "{clause}: {elapsed:?}");
    }
    // One clause with every value: a long literal list and a long glob list.
    let mut names = String::from("name");
    while names.len() + 4 <= MAX_SELECTION_CHARS {
        names.push_str(" P N");
    }
    let start = std::time::Instant::now();
    assert_eq!(select(&names), select("name P N"));
    let mut globs = String::from("name");
    while globs.len() + 7 <= MAX_SELECTION_CHARS {
        globs.push_str(" C2* H?");
    }
    assert_eq!(select(&globs), select("name C2* H?"));
    let elapsed = start.elapsed();
    println!("one long value list: {elapsed:?}");
    assert!(elapsed.as_secs_f64() < 2.0, "{elapsed:?}");
}

#[test]
fn overlong_selection_is_refused() {
    let text = repeated("name P N", 4097);
    let error = Selection::parse(&text).unwrap_err();
    assert_eq!(
        error.message,
        "selection is 4097 characters long; at most 4096 are allowed"
    );
    // Characters, not bytes: 4096 two-byte characters are accepted by the length check.
    let wide = format!("name {}", "Å".repeat(4091));
    assert_eq!(wide.chars().count(), 4096);
    assert_eq!(count(&wide), 0);
}

#[test]
fn deep_nesting_is_refused() {
    // Within the limit.
    assert_eq!(
        count(&format!("{}name P{}", "(".repeat(64), ")".repeat(64))),
        N_LIPIDS
    );
    assert_eq!(count(&format!("{}all", "not ".repeat(64))), N_ATOMS);
    for text in [
        format!("{}name P{}", "(".repeat(65), ")".repeat(65)),
        format!("{}all", "not ".repeat(65)),
        format!("{}name P", "byres ".repeat(65)),
        format!("{}name P", "not (".repeat(40)),
        "(".repeat(4000),
        "not ".repeat(1024),
    ] {
        let error = Selection::parse(&text).expect_err(&text);
        assert!(
            error.message.contains("nested more than 64 deep"),
            "{error}"
        );
    }
    // Long flat chains are not nesting.
    let flat = repeated("all", 4096);
    assert_eq!(count(&flat), N_ATOMS);
}

/// Three oxygens and a box of 30 × 40 × 50 Å: one at the centre, one 2 Å inside the x = 0 face,
/// one 2 Å inside the x = 30 Å face.
fn three_waters() -> PdbStructure {
    // PDB columns: serial 7-11, name 13-16, residue 18-21, chain 22, number 23-26, x 31-38.
    let atom = |serial: usize, x: f64| {
        format!(
            "HETATM{serial:>5} OH2  TIP3W{serial:>4}    {x:>8.3}{:>8.3}{:>8.3}  1.00  0.00           O",
            20.0, 25.0
        )
    };
    let text = format!(
        "CRYST1   30.000   40.000   50.000  90.00  90.00  90.00 P 1           1\n{}\n{}\n{}\nEND\n",
        atom(1, 15.0),
        atom(2, 2.0),
        atom(3, 28.0)
    );
    PdbStructure::parse(&text).unwrap()
}

#[test]
fn cylinders_take_the_minimum_image_across_the_lateral_box() {
    let pdb = three_waters();
    let positions = pdb.positions_nm();
    let atoms = |text: &str| Selection::parse(text).unwrap().atoms(&pdb, &positions);
    assert_eq!(atoms("cylinder 15 20 1"), [0]);
    assert_eq!(
        atoms("cylinder 15 21 1"),
        Vec::<usize>::new(),
        "strictly inside"
    );
    assert_eq!(atoms("cylinder 15 20.5 1"), [0]);
    // An axis on the x = 0 face holds both waters 2 Å from it, one through the boundary.
    assert_eq!(atoms("cylinder 0 20 2.5"), [1, 2]);
    assert_eq!(atoms("cylinder 30 20 2.5"), [1, 2]);
    assert_eq!(atoms("cylinder 0 60 2.5"), [1, 2], "y images in 40 Å");
    assert_eq!(atoms("name OH2 and not cylinder 0 20 2.5"), [0]);
    assert!(
        Selection::parse("cylinder 0 20 2.5")
            .unwrap()
            .uses_coordinates()
    );
    // Unwrapped positions: a water one box length away is wrapped back in by atoms_in_box.
    let mut moved = positions.clone();
    moved[1][0] += 3.0;
    moved[2][2] -= 5.0;
    let box_nm = [3.0, 4.0, 5.0];
    let cylinder = Selection::parse("cylinder 0 20 2.5").unwrap();
    assert_eq!(cylinder.atoms_in_box(&pdb, &moved, box_nm), [1, 2]);
    let slab = Selection::parse("z < 10").unwrap();
    assert_eq!(
        slab.atoms(&pdb, &moved),
        [2],
        "as given: atom 2 lies at z = -25 Å"
    );
    assert_eq!(
        slab.atoms_in_box(&pdb, &moved, box_nm),
        Vec::<usize>::new(),
        "wrapped: every atom at z = 25 Å"
    );
    let high = Selection::parse("x > 25").unwrap();
    assert_eq!(high.atoms(&pdb, &moved), [1, 2]);
    assert_eq!(high.atoms_in_box(&pdb, &moved, box_nm), [2]);
    // Without coordinate clauses positions are not read.
    let names = Selection::parse("name OH2").unwrap();
    assert_eq!(names.atoms_in_box(&pdb, &[], box_nm), [0, 1, 2]);
}
