//! The scene assembly of the supported bilayers (thesis 3.3.2–3.3.3): the slab in water and the
//! FS bilayer above it, on the crystalline slab of `md::silica` (the amorphous one takes a
//! long anneal).

use md::assembly::{
    AssemblyRequest, DEFAULT_SOLUTE_CLEARANCE_NM, DEFAULT_WATER_CLEARANCE_NM, assemble,
};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::pdb::PdbStructure;
use md::silica::{SlabRequest, beta_cristobalite_slab};
use md::structures::{FS_BILAYER_PDB, WATER_BOX_PDB};

fn slab(lateral_nm: f64) -> PdbStructure {
    beta_cristobalite_slab(&SlabRequest {
        lateral_nm,
        thickness_nm: 2.5,
        vacuum_nm: 3.0,
    })
    .unwrap()
    .structure
}

fn request<'a>(
    slab: &'a PdbStructure,
    bilayer: Option<(&'a PdbStructure, f64)>,
    water: &'a PdbStructure,
    box_z_nm: f64,
) -> AssemblyRequest<'a> {
    AssemblyRequest {
        slab,
        bilayer,
        water,
        box_z_nm,
        solute_clearance_nm: DEFAULT_SOLUTE_CLEARANCE_NM,
        water_clearance_nm: DEFAULT_WATER_CLEARANCE_NM,
    }
}

fn min_image_distance(a: [f64; 3], b: [f64; 3], box_nm: [f64; 3]) -> f64 {
    let d = md::pairlist::minimum_image(md::vector::sub(a, b), box_nm);
    md::vector::norm(d)
}

/// Water mass density (g/cm³) of the oxygens with z in [lo, hi).
fn water_density(s: &PdbStructure, lo: f64, hi: f64) -> f64 {
    let box_nm = s.box_nm.unwrap();
    let n = (s.atoms.iter())
        .filter(|a| a.residue_name == "HOH" && a.element == "O")
        .filter(|a| a.position_nm[2] >= lo && a.position_nm[2] < hi)
        .count();
    let volume_cm3 = box_nm[0] * box_nm[1] * (hi - lo) * 1e-21;
    n as f64 * 18.015 / 6.02214076e23 / volume_cm3
}

#[test]
fn hydrated_silica_fills_the_box_with_water_at_bulk_density_and_clear_of_the_slab() {
    let slab = slab(3.0);
    let water = PdbStructure::parse(WATER_BOX_PDB).unwrap();
    let built = assemble(&request(&slab, None, &water, 7.0)).unwrap();
    let c = &built.composition;
    let s = &built.structure;
    assert_eq!(c.silicon + c.silica_oxygen, slab.atoms.len());
    assert_eq!(s.atoms.len(), slab.atoms.len() + 3 * c.waters);
    assert_eq!((c.lipids, c.waters_from_bilayer), (0, 0));
    // Centred in the box between its surfaces, faces about 1.25 nm out.
    assert!((c.slab_centre_z_nm - 3.5).abs() < 1e-9, "{c:?}");
    let mid = 0.5 * (c.silica_surface_upper_nm + c.silica_surface_lower_nm);
    assert!((mid - c.slab_centre_z_nm).abs() < 1e-9);
    assert!(
        (c.silica_surface_upper_nm - mid - 1.25).abs() < 0.15,
        "{c:?}"
    );
    // Away from the slab the water is at the water box's density (0.996 g/cm³) within the
    // loss at tile seams.
    let bulk = water_density(s, 5.7, 6.8);
    assert!((bulk - 0.996).abs() < 0.06, "bulk water {bulk} g/cm³");
    let box_nm = s.box_nm.unwrap();
    let silica: Vec<_> = s.atoms.iter().filter(|a| a.chain == "S").collect();
    let oxygens: Vec<_> = (s.atoms.iter())
        .filter(|a| a.chain == "W" && a.element == "O")
        .collect();
    for w in s.atoms.iter().filter(|a| a.chain == "W") {
        for si in &silica {
            let d = min_image_distance(w.position_nm, si.position_nm, box_nm);
            assert!(
                d >= DEFAULT_SOLUTE_CLEARANCE_NM,
                "water {w:?} {d} nm from {si:?}"
            );
        }
    }
    for (i, a) in oxygens.iter().enumerate() {
        for b in &oxygens[i + 1..] {
            let d = min_image_distance(a.position_nm, b.position_nm, box_nm);
            assert!(d >= DEFAULT_WATER_CLEARANCE_NM, "{a:?} {b:?} {d} nm");
        }
    }
    // Every molecule starts inside the box and the structure parameterises.
    for a in s.atoms.iter().filter(|a| a.name == "O" || a.chain == "S") {
        assert!((0.0..box_nm[2]).contains(&a.position_nm[2]), "{a:?}");
    }
    let text = md::silica_slab::pdb_text(s);
    let reread = PdbStructure::parse(&text).unwrap();
    let ff = ForceField::charmm36_dmpc_tip3p_wca_silica();
    let system = build_system(&reread, &ff, &BuildOptions::default()).unwrap();
    assert_eq!(system.n_atoms(), s.atoms.len());
    assert!(system.charges_e.iter().sum::<f64>().abs() < 1e-9);
}

#[test]
fn the_bilayer_sits_at_the_asked_separation_with_the_gap_filled() {
    let bilayer = PdbStructure::parse(FS_BILAYER_PDB).unwrap();
    let slab = slab(6.2);
    let water = PdbStructure::parse(WATER_BOX_PDB).unwrap();
    let built = assemble(&request(&slab, Some((&bilayer, 1.39)), &water, 12.2)).unwrap();
    let c = &built.composition;
    assert_eq!((c.lipids, c.lipid_atoms), (128, 15_104));
    assert!((c.separation_nm.unwrap() - 1.39).abs() < 1e-9, "{c:?}");
    assert_eq!(c.slab_lateral_stretch, [1.0, 1.0]);
    // The gap between silica and leaflet holds roughly a bulk density of water: 62 × 62 ×
    // 13.9 Å at 0.996 g/cm³ is 1,780 waters; the headgroups take some of it.
    let between = c.waters_between.unwrap();
    assert!((1000..1900).contains(&between), "{between} waters between");
    assert!(
        c.waters_from_bilayer > 5000 && c.waters_added > 300,
        "{c:?}"
    );
    // The free volume (box less slab less 128 DMPC of about 1.1 nm³) at one water per
    // 0.0300 nm³ (0.996 g/cm³) is about 7,680 waters.
    assert!((7300..8000).contains(&c.waters), "{} waters", c.waters);
    assert_eq!(c.waters_from_bilayer + c.bilayer_waters_dropped, 7_299);
    let ff = ForceField::charmm36_dmpc_tip3p_wca_silica();
    let reread = PdbStructure::parse(&md::silica_slab::pdb_text(&built.structure)).unwrap();
    let system = build_system(&reread, &ff, &BuildOptions::default()).unwrap();
    assert_eq!(system.n_atoms(), 15_104 + 3 * c.waters + slab.atoms.len());
}

#[test]
fn a_separation_too_small_or_a_slab_of_another_width_is_refused() {
    let bilayer = PdbStructure::parse(FS_BILAYER_PDB).unwrap();
    let water = PdbStructure::parse(WATER_BOX_PDB).unwrap();
    let slab62 = slab(6.2);
    let err = assemble(&request(&slab62, Some((&bilayer, 0.2)), &water, 12.2)).unwrap_err();
    assert!(err.contains("z′ is too small"), "{err}");
    let slab50 = slab(5.0);
    let err = assemble(&request(&slab50, Some((&bilayer, 1.6)), &water, 12.2)).unwrap_err();
    assert!(err.contains("differs from the bilayer's"), "{err}");
    let err = assemble(&request(&slab62, None, &water, 2.0)).unwrap_err();
    assert!(err.contains("does not hold the slab"), "{err}");
}
