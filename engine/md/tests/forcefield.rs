//! The ForceField XML route (CHARMM36 templates applied to a PDB) against the OpenMM System that
//! OpenMM 8.6.1 built from the same force field and structure (../shared/reference/md).

use std::path::PathBuf;
use std::sync::OnceLock;

use md::forcefield::{BuildOptions, ForceField, ForceFieldError, build_system};
use md::pdb::PdbStructure;
use md::system::System;
use md::system_xml::read_system_xml;

fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/md")
}

fn read_pdb(name: &str) -> PdbStructure {
    let text = std::fs::read_to_string(reference_dir().join(name)).unwrap();
    PdbStructure::parse(&text).unwrap()
}

fn charmm() -> &'static ForceField {
    static FF: OnceLock<ForceField> = OnceLock::new();
    FF.get_or_init(ForceField::charmm36_dmpc_tip3p)
}

fn fs_pdb() -> &'static PdbStructure {
    static PDB: OnceLock<PdbStructure> = OnceLock::new();
    PDB.get_or_init(|| read_pdb("fs_system.pdb"))
}

fn fs_built() -> &'static System {
    static SYSTEM: OnceLock<System> = OnceLock::new();
    SYSTEM.get_or_init(|| build_system(fs_pdb(), charmm(), &BuildOptions::default()).unwrap())
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

fn sorted_by_key<T: Clone, K: Ord>(items: &[T], key: impl Fn(&T) -> K) -> Vec<T> {
    let mut items = items.to_vec();
    items.sort_by_key(key);
    items
}

fn pair(atoms: [usize; 2]) -> [usize; 2] {
    [atoms[0].min(atoms[1]), atoms[0].max(atoms[1])]
}

/// Torsion atoms in a canonical direction (OpenMM may write either).
fn direction(atoms: [usize; 4]) -> [usize; 4] {
    if atoms[0] > atoms[3] {
        [atoms[3], atoms[2], atoms[1], atoms[0]]
    } else {
        atoms
    }
}

/// Compares two lists term by term after sorting both by `key`; `same` compares the parameters.
fn compare_terms<T: Clone + std::fmt::Debug, K: Ord + Copy + std::fmt::Debug>(
    what: &str,
    built: &[T],
    reference: &[T],
    key: impl Fn(&T) -> K,
    same: impl Fn(&T, &T) -> bool,
) {
    assert_eq!(built.len(), reference.len(), "{what}: number of terms");
    let built = sorted_by_key(built, &key);
    let reference = sorted_by_key(reference, &key);
    for (b, r) in built.iter().zip(&reference) {
        assert_eq!(
            key(b),
            key(r),
            "{what}: atoms differ: built {b:?}, OpenMM {r:?}"
        );
        assert!(
            same(b, r),
            "{what}: parameters differ: built {b:?}, OpenMM {r:?}"
        );
    }
}

#[test]
fn fs_system_equals_openmm_term_by_term() {
    let built = fs_built();
    let reference =
        read_system_xml(&reference_dir().join("fs_system_openmm.xml.gz"), 1 << 30).unwrap();
    let n = reference.n_atoms();
    assert_eq!(built.n_atoms(), n);
    assert_eq!(n, 37_001);
    for i in 0..3 {
        assert!(close(built.box_nm[i], reference.box_nm[i]));
    }
    for a in 0..n {
        assert!(
            (built.masses_amu[a] - reference.masses_amu[a]).abs() < 1e-12,
            "mass of {a}"
        );
        assert!(
            (built.charges_e[a] - reference.charges_e[a]).abs() < 1e-12,
            "charge of {a}"
        );
    }

    // Lennard-Jones: the type numbering may differ, so map each built type to OpenMM's through
    // the atoms, require the map to be consistent, and compare the whole tables through it.
    let (lj, lj_ref) = (&built.lennard_jones, &reference.lennard_jones);
    let mut reference_type = vec![None; lj.n_types];
    for a in 0..n {
        let (t, r) = (lj.type_of_atom[a] as usize, lj_ref.type_of_atom[a] as usize);
        match reference_type[t] {
            None => reference_type[t] = Some(r),
            Some(r0) => assert_eq!(
                (
                    lj_ref.a_kj_nm12[r0 * lj_ref.n_types + r0],
                    lj_ref.b_kj_nm6[r0 * lj_ref.n_types + r0]
                ),
                (
                    lj_ref.a_kj_nm12[r * lj_ref.n_types + r],
                    lj_ref.b_kj_nm6[r * lj_ref.n_types + r]
                ),
                "atom {a}: one built type, two OpenMM types with different parameters"
            ),
        }
    }
    let reference_type: Vec<usize> = reference_type.into_iter().map(Option::unwrap).collect();
    for x in 0..lj.n_types {
        for y in 0..lj.n_types {
            let (rx, ry) = (reference_type[x], reference_type[y]);
            let (a, b) = (
                lj.a_kj_nm12[x * lj.n_types + y],
                lj.b_kj_nm6[x * lj.n_types + y],
            );
            let index = rx * lj_ref.n_types + ry;
            let (ar, br) = (lj_ref.a_kj_nm12[index], lj_ref.b_kj_nm6[index]);
            assert!(
                (a - ar).abs() <= 1e-12 * ar.abs(),
                "A of types {x},{y}: {a} vs {ar}"
            );
            assert!(
                (b - br).abs() <= 1e-12 * br.abs(),
                "B of types {x},{y}: {b} vs {br}"
            );
        }
    }
    // And per atom, a few pairs directly.
    for (i, j) in [
        (0, 0),
        (0, 19),
        (19, 30),
        (15_104, 15_105),
        (30, 15_104),
        (36_999, 2),
    ] {
        let (a, b) = lj.pair(i, j);
        let (ar, br) = lj_ref.pair(i, j);
        assert!((a - ar).abs() <= 1e-12 * ar.abs() && (b - br).abs() <= 1e-12 * br.abs());
    }

    let bond = |b: &md::system::HarmonicBond| pair(b.atoms);
    let same_bond = |b: &md::system::HarmonicBond, r: &md::system::HarmonicBond| {
        close(b.length_nm, r.length_nm) && close(b.k_kj_per_mol_nm2, r.k_kj_per_mol_nm2)
    };
    compare_terms("bonds", &built.bonds, &reference.bonds, bond, same_bond);
    compare_terms(
        "Urey-Bradley",
        &built.urey_bradley,
        &reference.urey_bradley,
        bond,
        same_bond,
    );
    compare_terms(
        "angles",
        &built.angles,
        &reference.angles,
        |a| {
            let [i, j, k] = a.atoms;
            [i.min(k), j, i.max(k)]
        },
        |a, r| close(a.angle_rad, r.angle_rad) && close(a.k_kj_per_mol_rad2, r.k_kj_per_mol_rad2),
    );
    // Several terms share four atoms: the key includes the periodicity, and the phase and k as
    // bits (they are copied from the same file, so equal terms have equal bits).
    compare_terms(
        "torsions",
        &built.torsions,
        &reference.torsions,
        |t| {
            (
                direction(t.atoms),
                t.periodicity,
                t.phase_rad.to_bits(),
                t.k_kj_per_mol.to_bits(),
            )
        },
        |t, r| close(t.phase_rad, r.phase_rad) && close(t.k_kj_per_mol, r.k_kj_per_mol),
    );
    // Impropers: the atom order is OpenMM's exactly (the central atom first).
    compare_terms(
        "impropers",
        &built.impropers,
        &reference.impropers,
        |t| t.atoms,
        |t, r| close(t.angle_rad, r.angle_rad) && close(t.k_kj_per_mol_rad2, r.k_kj_per_mol_rad2),
    );
    compare_terms(
        "1-4 pairs",
        &built.pairs14,
        &reference.pairs14,
        |p| pair(p.atoms),
        |p, r| {
            (p.charge_product_e2 - r.charge_product_e2).abs() < 1e-12
                && close(p.sigma_nm, r.sigma_nm)
                && close(p.epsilon_kj_per_mol, r.epsilon_kj_per_mol)
        },
    );
    assert_eq!(built.exclusions, reference.exclusions, "exclusions");
    compare_terms(
        "constraints",
        &built.constraints,
        &reference.constraints,
        |c| pair(c.atoms),
        |c, r| (c.distance_nm - r.distance_nm).abs() < 1e-12,
    );
}

/// Counts read from fs_system_openmm.xml.gz with grep, and a few entries checked by hand, so that
/// the route is pinned independently of the System XML reader.
#[test]
fn fs_system_counts_and_hand_checked_terms() {
    let s = fs_built();
    assert_eq!(s.bonds.len(), 14_976); // HarmonicBondForce "Bonds": 128 × 117 (water is rigid)
    assert_eq!(s.urey_bradley.len(), 26_240); // "UreyBradley": 128 × 205
    assert_eq!(s.angles.len(), 28_928); // 128 × 226
    assert_eq!(s.torsions.len(), 49_280); // PeriodicTorsionForce terms
    assert_eq!(s.impropers.len(), 256); // CustomTorsionForce: the two ester carbonyls per lipid
    assert_eq!(s.pairs14.len(), 40_064); // LennardJones14 bonds = exceptions with q != 0
    assert_eq!(s.exclusions.len(), 105_865); // NonbondedForce exceptions
    assert_eq!(s.constraints.len(), 3 * 7_299);

    // N–C12 of lipid 1: CHARMM NTL–CTL2, b0 = 1.51 Å, K_b = 215 kcal/mol/Å².
    let b = s.bonds.iter().find(|b| pair(b.atoms) == [0, 13]).unwrap();
    assert_eq!(
        (b.length_nm, b.k_kj_per_mol_nm2),
        (0.15100000000000002, 179911.99999999997)
    );
    // Urey-Bradley N···H13A across C13: d = 2.13 Å, 2 × 11296.8.
    let ub = s
        .urey_bradley
        .iter()
        .find(|b| pair(b.atoms) == [0, 2])
        .unwrap();
    assert_eq!(
        (ub.length_nm, ub.k_kj_per_mol_nm2),
        (0.213, 22593.600000000002)
    );
    // The ester improper of lipid 1: C21 (30) first, then O21, C22, O22.
    let im = &s.impropers[0];
    assert_eq!(im.atoms, [30, 29, 32, 31]);
    assert_eq!((im.k_kj_per_mol_rad2, im.angle_rad), (401.664, 0.0));
    // The two-term NTL–CTL2–CTL2–OSLP torsion N–C12–C11–O12.
    let terms: Vec<_> = s
        .torsions
        .iter()
        .filter(|t| t.atoms == [0, 13, 16, 23])
        .collect();
    assert_eq!(terms.len(), 2);
    assert_eq!((terms[0].periodicity, terms[0].k_kj_per_mol), (1, 13.8072));
    assert_eq!(
        (terms[1].periodicity, terms[1].k_kj_per_mol),
        (3, -1.6736000000000002)
    );
    // Rigid water: O–H at 0.9572 Å, H–H from the law of cosines with θ = 104.52°.
    let water: Vec<_> = s
        .constraints
        .iter()
        .filter(|c| pair(c.atoms)[0] >= 15_104 && pair(c.atoms)[1] <= 15_106)
        .collect();
    assert_eq!(water.len(), 3);
    assert!(
        water
            .iter()
            .filter(|c| c.distance_nm == 0.09572000000000001)
            .count()
            == 2
    );
    assert!(
        water
            .iter()
            .any(|c| (c.distance_nm - 0.15139006545273226).abs() < 1e-15)
    );
    // The 1-4 pair N···O12 (NTL, OSLP; neither has special 1-4 parameters): OpenMM's exception
    // q = 0.34199999999999997 and LennardJones14 bond σ = 0.31181455134911873,
    // ε = 0.591706954496903.
    let p = s.pairs14.iter().find(|p| p.atoms == [0, 23]).unwrap();
    assert_eq!(p.charge_product_e2, 0.34199999999999997);
    assert_eq!(p.sigma_nm, 0.31181455134911873);
    assert!((p.epsilon_kj_per_mol - 0.591706954496903).abs() < 1e-15);
}

#[test]
fn water_box_is_rigid_water() {
    let pdb = read_pdb("water_box.pdb");
    assert!(pdb.bonds.is_empty(), "the water box has no CONECT records");
    let s = build_system(&pdb, charmm(), &BuildOptions::default()).unwrap();
    let waters = 1_157;
    assert_eq!(s.n_atoms(), 3 * waters);
    assert_eq!(s.constraints.len(), 3 * waters);
    assert!(s.bonds.is_empty() && s.angles.is_empty() && s.urey_bradley.is_empty());
    assert!(s.torsions.is_empty() && s.pairs14.is_empty());
    assert_eq!(s.exclusions.len(), 3 * waters);
    assert_eq!(s.lennard_jones.n_types, 2);
    let total: f64 = s.charges_e.iter().sum();
    assert!(total.abs() < 1e-9);

    let flexible = BuildOptions {
        rigid_water: false,
        ..BuildOptions::default()
    };
    let s = build_system(&pdb, charmm(), &flexible).unwrap();
    assert!(s.constraints.is_empty());
    assert_eq!((s.bonds.len(), s.angles.len()), (2 * waters, waters));
    assert_eq!(s.angles[0].k_kj_per_mol_rad2, 460.24);
}

#[test]
fn bonds_to_hydrogen_become_constraints() {
    let options = BuildOptions {
        constrain_bonds_to_hydrogen: true,
        ..BuildOptions::default()
    };
    let s = build_system(fs_pdb(), charmm(), &options).unwrap();
    let free = fs_built();
    let hydrogens_per_lipid = 72; // C36H72NO8P
    assert_eq!(
        s.constraints.len(),
        free.constraints.len() + 128 * hydrogens_per_lipid
    );
    assert_eq!(s.bonds.len(), free.bonds.len() - 128 * hydrogens_per_lipid);
    assert_eq!(s.urey_bradley.len(), free.urey_bradley.len());
    assert_eq!(s.angles.len(), free.angles.len());

    // OpenMM's own H-bond-constrained System of the same structure (the peers' fast variant, whose
    // HarmonicBondForce holds the bonds and the Urey-Bradley springs together).
    let fast = read_system_xml(
        &reference_dir().join("peers/openmm/fs_system_fast.xml.gz"),
        1 << 30,
    )
    .unwrap();
    compare_terms(
        "constraints with HBonds",
        &s.constraints,
        &fast.constraints,
        |c| pair(c.atoms),
        |c, r| (c.distance_nm - r.distance_nm).abs() < 1e-12,
    );
    let mut springs = s.bonds.clone();
    springs.extend(s.urey_bradley.iter().copied());
    let mut fast_springs = fast.bonds.clone();
    fast_springs.extend(fast.urey_bradley.iter().copied());
    compare_terms(
        "bonds + Urey-Bradley with HBonds",
        &springs,
        &fast_springs,
        |b| pair(b.atoms),
        |b, r| close(b.length_nm, r.length_nm) && close(b.k_kj_per_mol_nm2, r.k_kj_per_mol_nm2),
    );
}

const WATER_PDB: &str = "\
CRYST1   20.000   20.000   20.000  90.00  90.00  90.00 P 1           1
HETATM    1  H1  HOH A   1       0.957   0.000   0.000  1.00  0.00           H
HETATM    2  O   HOH A   1       0.000   0.000   0.000  1.00  0.00           O
HETATM    3  H2  HOH A   1      -0.240   0.927   0.000  1.00  0.00           H
";

#[test]
fn water_matches_by_names_in_any_order() {
    let pdb = PdbStructure::parse(WATER_PDB).unwrap();
    let s = build_system(&pdb, charmm(), &BuildOptions::default()).unwrap();
    assert_eq!(s.charges_e, vec![0.417, -0.834, 0.417]);
    assert_eq!(s.masses_amu, vec![1.008, 15.9994, 1.008]);
    assert_eq!(s.constraints.len(), 3);
}

#[test]
fn missing_atom_is_named() {
    // Water without its second hydrogen.
    let text: String = WATER_PDB
        .lines()
        .take(3)
        .map(|l| format!("{l}\n"))
        .collect();
    let err = build_system(
        &PdbStructure::parse(&text).unwrap(),
        charmm(),
        &BuildOptions::default(),
    )
    .unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(&err, ForceFieldError::NoTemplate { residue, number: 1, chain, .. }
            if residue == "HOH" && chain == "A"),
        "{message}"
    );
    assert!(
        message.contains("HOH 1") && message.contains("missing 1 H"),
        "{message}"
    );

    // The first lipid of the FS system without H13A (atom serial 3), CONECT records adjusted.
    let full = std::fs::read_to_string(reference_dir().join("fs_system.pdb")).unwrap();
    let mut text = String::new();
    for line in full.lines() {
        if line.starts_with("HETATM") || line.starts_with("ATOM") {
            let serial: i64 = line[6..11].trim().parse().unwrap();
            if serial <= 118 && serial != 3 {
                text.push_str(line);
                text.push('\n');
            }
        } else if line.starts_with("CRYST1") {
            text.push_str(line);
            text.push('\n');
        } else if let Some(rest) = line.strip_prefix("CONECT") {
            let serials: Vec<i64> = rest
                .as_bytes()
                .chunks(5)
                .map(|c| std::str::from_utf8(c).unwrap().trim().parse().unwrap())
                .collect();
            if serials[0] > 118 || serials[0] == 3 {
                continue;
            }
            text.push_str("CONECT");
            for s in serials.iter().filter(|&&s| s != 3) {
                text.push_str(&format!("{s:5}"));
            }
            text.push('\n');
        }
    }
    let pdb = PdbStructure::parse(&text).unwrap();
    assert_eq!(pdb.atoms.len(), 117);
    let err = build_system(&pdb, charmm(), &BuildOptions::default()).unwrap_err();
    let message = err.to_string();
    assert!(matches!(&err, ForceFieldError::NoTemplate { residue, .. } if residue == "DMP"));
    assert!(
        message.contains("DMP 1") && message.contains("DMPC") && message.contains("missing 1 H"),
        "{message}"
    );
}

#[test]
fn unknown_residue_is_named() {
    let text = "\
CRYST1   20.000   20.000   20.000  90.00  90.00  90.00 P 1           1
HETATM    1  C   MET B   7       0.000   0.000   0.000  1.00  0.00           C
HETATM    2  H1  MET B   7       1.090   0.000   0.000  1.00  0.00           H
HETATM    3  H2  MET B   7      -0.360   1.030   0.000  1.00  0.00           H
HETATM    4  H3  MET B   7      -0.360  -0.510   0.890  1.00  0.00           H
HETATM    5  H4  MET B   7      -0.360  -0.510  -0.890  1.00  0.00           H
CONECT    1    2    3    4    5
";
    let err = build_system(
        &PdbStructure::parse(text).unwrap(),
        charmm(),
        &BuildOptions::default(),
    )
    .unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(&err, ForceFieldError::NoTemplate { residue, number: 7, chain, .. }
            if residue == "MET" && chain == "B"),
        "{message}"
    );
    assert!(message.contains("no template is named MET"), "{message}");
}

/// A two-type force field for the refusal tests: a diatomic "XY" molecule.
fn diatomic_force_field(extra: &str) -> String {
    format!(
        r#"<ForceField>
  <AtomTypes>
    <Type class="X" element="C" mass="12.0" name="X"/>
    <Type class="Y" element="O" mass="16.0" name="Y"/>
  </AtomTypes>
  <Residues>
    <Residue name="XY">
      <Atom charge="0.5" name="C" type="X"/>
      <Atom charge="-0.5" name="O" type="Y"/>
      <Bond atomName1="C" atomName2="O"/>
    </Residue>
  </Residues>
  <HarmonicBondForce>
    <Bond k="1000.0" length="0.12" type1="X" type2="Y"/>
  </HarmonicBondForce>
  <NonbondedForce coulomb14scale="1.0" lj14scale="1.0">
    <UseAttributeFromResidue name="charge"/>
    <Atom epsilon="0.0" sigma="1.0" type="X"/>
    <Atom epsilon="0.0" sigma="1.0" type="Y"/>
  </NonbondedForce>
  <LennardJonesForce lj14scale="1.0">
    <Atom epsilon="0.3" sigma="0.35" type="X"/>
    <Atom epsilon="0.6" sigma="0.30" type="Y"/>
    {extra}
  </LennardJonesForce>
</ForceField>"#
    )
}

const DIATOMIC_PDB: &str = "\
CRYST1   20.000   20.000   20.000  90.00  90.00  90.00 P 1           1
HETATM    1  C   XY  A   1       0.000   0.000   0.000  1.00  0.00           C
HETATM    2  O   XY  A   1       1.200   0.000   0.000  1.00  0.00           O
CONECT    1    2
";

#[test]
fn nbfix_that_applies_is_refused() {
    let pdb = PdbStructure::parse(DIATOMIC_PDB).unwrap();
    let plain = ForceField::from_xml(&[&diatomic_force_field("")]).unwrap();
    let s = build_system(&pdb, &plain, &BuildOptions::default()).unwrap();
    assert_eq!(s.bonds.len(), 1);
    assert_eq!(s.exclusions, vec![[0, 1]]);

    let nbfix = r#"<NBFixPair epsilon="0.5" sigma="0.33" type1="X" type2="Y"/>"#;
    let ff = ForceField::from_xml(&[&diatomic_force_field(nbfix)]).unwrap();
    let err = build_system(&pdb, &ff, &BuildOptions::default()).unwrap_err();
    assert!(err.to_string().contains("NBFixPair X-Y"), "{err}");

    // An NBFixPair with a type the system does not use is harmless.
    let unused = r#"<NBFixPair epsilon="0.5" sigma="0.33" type1="X" type2="X"/>"#;
    let ff = ForceField::from_xml(&[&diatomic_force_field(unused)]).unwrap();
    let pdb_y = PdbStructure::parse(
        "CRYST1   20.000   20.000   20.000  90.00  90.00  90.00 P 1           1\n",
    )
    .unwrap();
    assert!(build_system(&pdb_y, &ff, &BuildOptions::default()).is_ok());
}

#[test]
fn cmap_that_applies_is_refused() {
    // A five-atom chain X-Y-X-Y-X as one residue, and a CMAP entry for it.
    let ff_text = diatomic_force_field("").replace(
        "<Residues>",
        r#"<Residues>
    <Residue name="CHN">
      <Atom charge="0.0" name="A1" type="X"/>
      <Atom charge="0.0" name="A2" type="Y"/>
      <Atom charge="0.0" name="A3" type="X"/>
      <Atom charge="0.0" name="A4" type="Y"/>
      <Atom charge="0.0" name="A5" type="X"/>
      <Bond atomName1="A1" atomName2="A2"/>
      <Bond atomName1="A2" atomName2="A3"/>
      <Bond atomName1="A3" atomName2="A4"/>
      <Bond atomName1="A4" atomName2="A5"/>
    </Residue>"#,
    );
    let with_cmap = ff_text.replace(
        "<NonbondedForce",
        r#"<CMAPTorsionForce>
    <Map> 0 0 0 0 </Map>
    <Torsion map="0" type1="X" type2="Y" type3="X" type4="Y" type5="X"/>
  </CMAPTorsionForce>
  <NonbondedForce"#,
    );
    let mut text =
        String::from("CRYST1   20.000   20.000   20.000  90.00  90.00  90.00 P 1           1\n");
    for (i, (name, element)) in [
        ("A1", "C"),
        ("A2", "O"),
        ("A3", "C"),
        ("A4", "O"),
        ("A5", "C"),
    ]
    .iter()
    .enumerate()
    {
        text.push_str(&format!(
            "HETATM{:5}  {name:<3} CHN A   1    {:8.3}   0.000   0.000  1.00  0.00           {element}\n",
            i + 1,
            1.2 * i as f64
        ));
    }
    text.push_str("CONECT    1    2\nCONECT    2    3\nCONECT    3    4\nCONECT    4    5\n");
    let pdb = PdbStructure::parse(&text).unwrap();
    let plain = ForceField::from_xml(&[&ff_text]).unwrap();
    let s = build_system(&pdb, &plain, &BuildOptions::default()).unwrap();
    assert_eq!(s.exclusions.len(), 4 + 3 + 2);
    assert_eq!(s.pairs14.len(), 2);
    let ff = ForceField::from_xml(&[&with_cmap]).unwrap();
    let err = build_system(&pdb, &ff, &BuildOptions::default()).unwrap_err();
    assert!(err.to_string().contains("CMAP"), "{err}");
}

#[test]
fn vendored_force_field_has_the_two_templates() {
    let ff = charmm();
    let dmpc = ff.template("DMPC").unwrap();
    assert_eq!(dmpc.atoms.len(), 118);
    assert_eq!(dmpc.bonds.len(), 117);
    let total: f64 = dmpc.atoms.iter().map(|a| a.charge_e.unwrap()).sum();
    assert!(
        total.abs() < 1e-9,
        "DMPC is zwitterionic: net charge {total}"
    );
    assert_eq!(ff.template("TIP3").unwrap().atoms.len(), 3);
    assert_eq!(ff.atom_types().len(), 17);
    assert_eq!(ff.atom_type("OT").unwrap().mass_amu, 15.9994);
}

/// With the unreduced files of the OpenMM wheel (set OPENMM_DATA to its `openmm/app/data`), the
/// system is the same as with the vendored reduction: nothing the two residues need was left out.
#[test]
fn full_charmm36_gives_the_same_system() {
    let Some(dir) = std::env::var_os("OPENMM_DATA").map(PathBuf::from) else {
        eprintln!("OPENMM_DATA not set: skipped");
        return;
    };
    let charmm36 = std::fs::read_to_string(dir.join("charmm36.xml")).unwrap();
    let water = std::fs::read_to_string(dir.join("charmm36/water.xml")).unwrap();
    let ff = ForceField::from_xml(&[&charmm36, &water]).unwrap();
    let s = build_system(fs_pdb(), &ff, &BuildOptions::default()).unwrap();
    let reduced = fs_built();
    eprintln!(
        "full: {} atom types, {} templates; LJ types {} (reduced {})",
        ff.atom_types().len(),
        ff.templates().len(),
        s.lennard_jones.n_types,
        reduced.lennard_jones.n_types
    );
    assert_eq!(s.bonds, reduced.bonds);
    assert_eq!(s.urey_bradley, reduced.urey_bradley);
    assert_eq!(s.angles, reduced.angles);
    assert_eq!(s.torsions, reduced.torsions);
    assert_eq!(s.impropers, reduced.impropers);
    assert_eq!(s.pairs14, reduced.pairs14);
    assert_eq!(s.exclusions, reduced.exclusions);
    assert_eq!(s.constraints, reduced.constraints);
    assert_eq!(s.charges_e, reduced.charges_e);
    assert_eq!(s.masses_amu, reduced.masses_amu);
    for (i, j) in [(0, 0), (0, 19), (19, 30), (15_104, 15_105), (30, 15_104)] {
        assert_eq!(s.lennard_jones.pair(i, j), reduced.lennard_jones.pair(i, j));
    }
}
