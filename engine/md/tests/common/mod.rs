//! The FS reference of ../shared/reference/md: OpenMM Reference-platform energies and forces.
#![allow(dead_code)]

use std::path::PathBuf;

use md::vector::Vec3;

pub fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/md")
}

fn rows(data: Vec<f64>) -> Vec<Vec3> {
    data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// An N × 3 f64 array from a .npy file.
pub fn read_npy(name: &str) -> Vec<Vec3> {
    let bytes = std::fs::read(reference_dir().join(name)).unwrap();
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    rows(npy.into_vec::<f64>().unwrap())
}

/// One member (e.g. "lj.npy") of fs_forces_by_group.npz.
pub fn read_group_forces(member: &str) -> Vec<Vec3> {
    let file = std::fs::File::open(reference_dir().join("fs_forces_by_group.npz")).unwrap();
    let mut archive = npyz::npz::NpzArchive::new(std::io::BufReader::new(file)).unwrap();
    let npy = archive.by_name(member).unwrap().unwrap();
    rows(npy.into_vec::<f64>().unwrap())
}

/// The reference energy of a term in kJ/mol (keys of fs_reference.json "energies").
pub fn reference_energy(term: &str) -> f64 {
    let text = std::fs::read_to_string(reference_dir().join("fs_reference.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    json["energies"][term]["kJ_mol"].as_f64().unwrap()
}

pub fn rms(forces: &[Vec3]) -> f64 {
    (forces
        .iter()
        .map(|f| f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
        .sum::<f64>()
        / forces.len() as f64)
        .sqrt()
}

/// Largest per-atom |F − F_ref|.
pub fn max_error(forces: &[Vec3], reference: &[Vec3]) -> f64 {
    forces
        .iter()
        .zip(reference)
        .map(|(f, g)| {
            ((f[0] - g[0]).powi(2) + (f[1] - g[1]).powi(2) + (f[2] - g[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}
