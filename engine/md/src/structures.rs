//! Structures vendored with the engine (provenance in `data/PROVENANCE.md`).

/// The free-standing DMPC bilayer of thesis section 3.3.1 ("FS"): 128 DMPC + 7,299 TIP3P waters,
/// 37,001 atoms in a 62 × 62 × 91 Å box, minimised with CHARMM36.
pub const FS_BILAYER_PDB: &str = include_str!("../data/structures/fs_bilayer.pdb");

/// 1,157 TIP3P waters in a 32.637 Å cube at 0.996 g/cm³, minimised.
pub const WATER_BOX_PDB: &str = include_str!("../data/structures/water_box.pdb");

/// A 25 Å amorphous SiO₂ slab (1,978 Si, 3,956 O) of 62 × 62 Å from this engine's
/// `silica.anneal` at 10 % of the thesis's stage lengths in a 62 × 62 × 30 Å box (provenance
/// in `data/PROVENANCE.md`): a stand-in for the thesis's 140 ps anneal.
pub const SILICA_SLAB_SHORT_ANNEAL_PDB: &str =
    include_str!("../data/structures/silica_slab_short_anneal.pdb");

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forcefield::{BuildOptions, ForceField, build_system};
    use crate::pdb::PdbStructure;

    #[test]
    fn vendored_structures_parameterise() {
        let ff = ForceField::charmm36_dmpc_tip3p();
        for (text, atoms) in [(FS_BILAYER_PDB, 37_001), (WATER_BOX_PDB, 3_471)] {
            let pdb = PdbStructure::parse(text).unwrap();
            assert_eq!(pdb.atoms.len(), atoms);
            let system = build_system(&pdb, &ff, &BuildOptions::default()).unwrap();
            assert_eq!(system.n_atoms(), atoms);
        }
    }

    #[test]
    fn the_vendored_slab_parameterises_with_the_wca_silica() {
        let ff = ForceField::charmm36_dmpc_tip3p_wca_silica();
        let pdb = PdbStructure::parse(SILICA_SLAB_SHORT_ANNEAL_PDB).unwrap();
        assert_eq!(pdb.atoms.len(), 5_934);
        let system = build_system(&pdb, &ff, &BuildOptions::default()).unwrap();
        assert!(system.charges_e.iter().sum::<f64>().abs() < 1e-9);
    }
}
