//! The OpenMM System XML of the FS bilayer is read completely.

use std::path::Path;

use md::system_xml::read_system_xml;

#[test]
fn fs_system_xml_has_every_term() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/reference/md/fs_system_openmm.xml.gz");
    let system = read_system_xml(&path).unwrap();
    assert_eq!(system.n_atoms(), 37_001);
    assert_eq!(system.box_nm, [6.2, 6.2, 9.1]);
    assert_eq!(system.constraints.len(), 21_897);
    let net: f64 = system.charges_e.iter().sum();
    assert!(net.abs() < 1e-9, "net charge {net}");
    assert_eq!(system.lennard_jones.n_types, 16);
    println!(
        "bonds {} UB {} angles {} torsions {} impropers {} pairs14 {} exclusions {}",
        system.bonds.len(),
        system.urey_bradley.len(),
        system.angles.len(),
        system.torsions.len(),
        system.impropers.len(),
        system.pairs14.len(),
        system.exclusions.len()
    );
    assert_eq!(system.exclusions.len(), 105_865);
    assert_eq!(system.torsions.len(), 108_193 - 58_913);
    assert_eq!(system.impropers.len(), 108_459 - 108_203);
}
