//! Structures vendored with the engine (provenance in `data/PROVENANCE.md`).

/// The free-standing DMPC bilayer of thesis section 3.3.1 ("FS"): 128 DMPC + 7,299 TIP3P waters,
/// 37,001 atoms in a 62 × 62 × 91 Å box, minimised with CHARMM36.
pub const FS_BILAYER_PDB: &str = include_str!("../data/structures/fs_bilayer.pdb");

/// 1,157 TIP3P waters in a 32.637 Å cube at 0.996 g/cm³, minimised.
pub const WATER_BOX_PDB: &str = include_str!("../data/structures/water_box.pdb");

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
}
