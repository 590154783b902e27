//! The OpenMM System XML of the FS bilayer is read completely.

use std::path::Path;

use md::system_xml::{parse_system_xml_bytes, read_system_xml};

#[test]
fn fs_system_xml_has_every_term() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/reference/md/fs_system_openmm.xml.gz");
    let system = read_system_xml(&path, 1 << 30).unwrap();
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

fn gzip(parts: &[&[u8]]) -> Vec<u8> {
    use std::io::Write;
    let mut encoder = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    for part in parts {
        encoder.write_all(part).unwrap();
    }
    encoder.finish().unwrap()
}

#[test]
fn gzip_bomb_stops_at_the_limit() {
    // 20 MiB of white space after "<System>", compressed to a few kB; the limit is 1 MiB.
    let spaces = vec![b' '; 1 << 20];
    let mut parts: Vec<&[u8]> = vec![b"<System>"];
    parts.extend(std::iter::repeat_n(&spaces[..], 20));
    let bomb = gzip(&parts);
    assert!(bomb.len() < 100_000, "{} bytes", bomb.len());
    let start = std::time::Instant::now();
    let error = parse_system_xml_bytes(&bomb, 1 << 20).unwrap_err();
    let elapsed = start.elapsed();
    assert_eq!(
        error.to_string(),
        "OpenMM System XML: the decompressed System XML exceeds the limit of 1048576 bytes"
    );
    assert!(elapsed.as_secs_f64() < 1.0, "{elapsed:?}");
    // A plain text over the limit is refused alike.
    let error = parse_system_xml_bytes(&spaces[..1025], 1024).unwrap_err();
    assert!(
        error.0.contains("exceeds the limit of 1024 bytes"),
        "{error}"
    );
    // At the limit exactly, the text is read (and found not to be UTF-8, rather than too long).
    let small = gzip(&[b"\xff", &spaces[..1000]]);
    let error = parse_system_xml_bytes(&small, 1001).unwrap_err();
    assert!(error.0.starts_with("not UTF-8"), "{error}");
    let error = parse_system_xml_bytes(&small, 1000).unwrap_err();
    assert!(
        error.0.contains("exceeds the limit of 1000 bytes"),
        "{error}"
    );
}

#[test]
fn fs_system_xml_limit_is_on_the_decompressed_size() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/reference/md/fs_system_openmm.xml.gz");
    // 1.5 MB compressed, 29,109,498 bytes of XML.
    let error = read_system_xml(&path, 29_109_497).unwrap_err();
    assert!(
        error.0.contains("exceeds the limit of 29109497 bytes"),
        "{error}"
    );
}
