//! The annealed silica cleaved into the slab of the supported bilayers (thesis section 3.2.2:
//! "cleaved to a z thickness of ~25 Å"; the SP systems hold 6,600 silica atoms, 2,200 Si and
//! 4,400 O, section 3.3.3), as a WCA silica structure with the thesis's Si–O bonds.
//!
//! # The cut (our choice; the thesis does not say which atoms were removed, chapter3.md §1.3
//! item 5)
//! [`cleave_slab`] keeps the N_Si silicons and the 2 N_Si oxygens nearest in z (minimum image) to
//! the plane through the middle of the periodic annealing box, so the slab is exactly SiO₂:
//! neutral with the WCA charges (Si +1.0 e, O −0.5 e) and with the thesis's atom count for
//! N_Si = 2,200. Its thickness follows from N_Si and the density (about 25 Å for 2,200 SiO₂ in
//! 62 × 62 Å at 2.2 g/cm³ less the pore). The slab is then put in a box of its own thickness
//! plus `vacuum_nm`, centred in z; x and y keep the annealing box's periodicity. Bonds are the
//! thesis's rule, every Si–O pair within 2 Å ([`crate::silica::si_o_bonds_within`]), and each
//! atom's residue is the WCA template of its bond count ([`crate::silica::silica_structure`]).
//!
//! # Surfaces (our definition)
//! [`slab_surfaces`] bins the slab laterally into squares of about [`SURFACE_BIN_NM`]
//! (5 Å, the size of an SiO₄ tetrahedron with its neighbours); the top (bottom) surface height of
//! a bin is the largest (smallest) z of its atoms. The thickness is the mean top height less the
//! mean bottom height, the roughness of a face the root-mean-square deviation of its heights
//! from their mean. Bins without atoms (the pore) are left out.
//!
//! Units: nm, g/cm³.

use crate::annealing::AnnealedSilica;
use crate::buckingham::BksSpecies;
use crate::pdb::PdbStructure;
use crate::silica::{SI_O_BOND_CUTOFF_NM, si_o_bonds_within, silica_structure};
use crate::vector::Vec3;

/// The lateral size of the surface bins, nm (module documentation).
pub const SURFACE_BIN_NM: f64 = 0.5;

/// A slab cut from an annealed silica.
#[derive(Clone, Debug, PartialEq)]
pub struct CleavedSlab {
    /// Si first, then O.
    pub species: Vec<BksSpecies>,
    pub positions_nm: Vec<Vec3>,
    /// x and y of the annealing box, z the slab's thickness plus the vacuum.
    pub box_nm: Vec3,
    /// The WCA silica structure with the Si–O bonds within 2 Å.
    pub structure: PdbStructure,
}

/// Cuts `n_silicon` SiO₂ out of `annealed` (module documentation).
pub fn cleave_slab(
    annealed: &AnnealedSilica,
    n_silicon: usize,
    vacuum_nm: f64,
) -> Result<CleavedSlab, String> {
    if !(vacuum_nm.is_finite() && vacuum_nm >= 0.0) {
        return Err(format!("slab vacuum {vacuum_nm} nm is not a length"));
    }
    let height = annealed.box_nm[2];
    // z relative to the middle plane, minimum image.
    let offset = |r: &Vec3| {
        let dz = r[2] - 0.5 * height;
        dz - height * (dz / height).round()
    };
    let nearest = |kind: BksSpecies, count: usize| -> Result<Vec<usize>, String> {
        let mut atoms: Vec<usize> = (0..annealed.species.len())
            .filter(|&i| annealed.species[i] == kind)
            .collect();
        if atoms.len() < count {
            return Err(format!(
                "the annealed silica has {} {kind:?} atoms, the slab needs {count}",
                atoms.len()
            ));
        }
        atoms.sort_by(|&a, &b| {
            let (za, zb) = (
                offset(&annealed.positions_nm[a]),
                offset(&annealed.positions_nm[b]),
            );
            za.abs().total_cmp(&zb.abs()).then(a.cmp(&b))
        });
        atoms.truncate(count);
        atoms.sort_unstable();
        Ok(atoms)
    };
    let kept: Vec<usize> = nearest(BksSpecies::Silicon, n_silicon)?
        .into_iter()
        .chain(nearest(BksSpecies::Oxygen, 2 * n_silicon)?)
        .collect();
    let z: Vec<f64> = kept
        .iter()
        .map(|&i| offset(&annealed.positions_nm[i]))
        .collect();
    let z_min = z.iter().copied().fold(f64::INFINITY, f64::min);
    let z_max = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let box_nm = [
        annealed.box_nm[0],
        annealed.box_nm[1],
        z_max - z_min + vacuum_nm,
    ];
    let positions_nm: Vec<Vec3> = (kept.iter().zip(&z))
        .map(|(&i, &dz)| {
            let r = annealed.positions_nm[i];
            [r[0], r[1], dz - z_min + 0.5 * vacuum_nm]
        })
        .collect();
    let species: Vec<BksSpecies> = kept.iter().map(|&i| annealed.species[i]).collect();
    let elements: Vec<&str> = (species.iter())
        .map(|s| match s {
            BksSpecies::Silicon => "SI",
            BksSpecies::Oxygen => "O",
        })
        .collect();
    let bonds = si_o_bonds_within(&positions_nm, &elements, box_nm, SI_O_BOND_CUTOFF_NM);
    let structure = silica_structure(&positions_nm, &elements, box_nm, bonds);
    Ok(CleavedSlab {
        species,
        positions_nm,
        box_nm,
        structure,
    })
}

/// Thickness and roughness of a slab's two faces (module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlabSurfaces {
    /// Mean top height less mean bottom height, nm.
    pub thickness_nm: f64,
    /// RMS deviation of the top heights from their mean, nm.
    pub top_roughness_nm: f64,
    pub bottom_roughness_nm: f64,
    /// Lateral bins with atoms.
    pub bins: usize,
}

/// The surfaces of a slab lying across z, not wrapped through the z boundary.
pub fn slab_surfaces(positions: &[Vec3], box_nm: Vec3) -> SlabSurfaces {
    let bins_per_axis = [0, 1].map(|a| ((box_nm[a] / SURFACE_BIN_NM).round() as usize).max(1));
    let n_bins = bins_per_axis[0] * bins_per_axis[1];
    let mut top = vec![f64::NEG_INFINITY; n_bins];
    let mut bottom = vec![f64::INFINITY; n_bins];
    for r in positions {
        let index = [0, 1].map(|a| {
            let fraction = (r[a] / box_nm[a]).rem_euclid(1.0);
            ((fraction * bins_per_axis[a] as f64) as usize).min(bins_per_axis[a] - 1)
        });
        let bin = index[0] * bins_per_axis[1] + index[1];
        top[bin] = top[bin].max(r[2]);
        bottom[bin] = bottom[bin].min(r[2]);
    }
    let filled = |heights: &[f64]| -> Vec<f64> {
        heights.iter().copied().filter(|h| h.is_finite()).collect()
    };
    let (top, bottom) = (filled(&top), filled(&bottom));
    let mean = |h: &[f64]| h.iter().sum::<f64>() / h.len().max(1) as f64;
    let rms = |h: &[f64]| {
        let m = mean(h);
        (h.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / h.len().max(1) as f64).sqrt()
    };
    SlabSurfaces {
        thickness_nm: mean(&top) - mean(&bottom),
        top_roughness_nm: rms(&top),
        bottom_roughness_nm: rms(&bottom),
        bins: top.len(),
    }
}

/// `structure` as PDB text that [`PdbStructure::parse`] reads back (coordinates to 10⁻³ Å):
/// CRYST1 from its box, one HETATM per atom, CONECT records of its bonds (at most four partners
/// a record). Residue numbers are written modulo 10,000 (four columns): consecutive atoms of
/// different residues stay different residues. Atom serials need at most 99,999 atoms.
pub fn pdb_text(structure: &PdbStructure) -> String {
    let mut text = String::new();
    if let Some(edges) = structure.box_nm {
        let [a, b, c] = edges.map(|x| x / crate::units::NM_PER_ANGSTROM);
        text.push_str(&format!(
            "CRYST1{a:>9.3}{b:>9.3}{c:>9.3}{:>7.2}{:>7.2}{:>7.2} P 1           1\n",
            90.0, 90.0, 90.0
        ));
    }
    for (i, atom) in structure.atoms.iter().enumerate() {
        let [x, y, z] = atom.position_nm.map(|v| v / crate::units::NM_PER_ANGSTROM);
        text.push_str(&format!(
            "HETATM{:>5} {:<4} {:<4}{:1}{:>4}    {x:>8.3}{y:>8.3}{z:>8.3}  1.00  0.00          {:>2}\n",
            i + 1,
            atom.name,
            atom.residue_name,
            atom.chain,
            atom.residue_number.rem_euclid(10_000),
            atom.element,
        ));
    }
    let mut partners = vec![Vec::new(); structure.atoms.len()];
    for &[i, j] in &structure.bonds {
        partners[i].push(j);
    }
    for (i, bonded) in partners.iter().enumerate() {
        for group in bonded.chunks(4) {
            text.push_str(&format!("CONECT{:>5}", i + 1));
            for &j in group {
                text.push_str(&format!("{:>5}", j + 1));
            }
            text.push('\n');
        }
    }
    text.push_str("END\n");
    text
}
