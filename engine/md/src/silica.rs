//! A crystalline silica slab to start the substrate of thesis section 3.2.2 from: β-cristobalite
//! cut into an orthorhombic slab, periodic in x and y with Si–O bonds across the lateral
//! boundaries, free surfaces in z, as a [`PdbStructure`] whose residues the WCA silica templates of
//! [`crate::forcefield::ForceField::charmm36_dmpc_tip3p_wca_silica`] match.
//!
//! **The crystal.** Ideal β-cristobalite (Strukturbericht C9, Fd3̄m, Wyckoff, Z. Kristallogr. 62,
//! 189 (1925); the AFLOW prototype A2B_cF24_227_c_a of Mehl et al., Comput. Mater. Sci. 136, S1
//! (2017)): Si on a diamond lattice (8a), O at the midpoints of the Si–Si bonds (16c), cubic edge
//! a = 7.16 Å, the value usually quoted for Wyckoff's structure. Eight SiO₂ per cubic cell give
//! ρ = 8 M(SiO₂) / (N_A a³) = 2.1745 g/cm³ with this crate's masses, within 1.2 % of the 2.2 g/cm³
//! the thesis reports for its annealed amorphous silica. Si–O = a√3/8 = 1.550 Å, Si–O–Si = 180°
//! (the averaged structure; the real crystal's oxygens are disordered off the bond axis).
//!
//! **The slab cell.** x = [110], y = [1̄10], z = [001] of the cube: a tetragonal cell
//! a/√2 × a/√2 × a with one Si per (001) layer, layers a/4 apart at the in-plane positions
//! (0, 0), (½, 0), (½, ½), (0, ½) of the cell. Each Si bonds through an O to two Si of the layer
//! above and two of the layer below.
//!
//! **Fitting the box** (our choice; the thesis starts from random placement, section 1.3 item 1 of
//! chapter3.md): the number of cells per side is the nearest integer to L / (a/√2); the lateral
//! positions are then stretched to fill exactly L (strain L / (n a/√2) − 1) and z is compressed by
//! the square of that factor, so the crystal's density is kept. For L = 62 Å: 12 cells of
//! 5.063 Å (60.76 Å), +2.05 % laterally, −3.98 % in z; each Si–O bond changes length by only
//! +0.08 % (1.550 → 1.551 Å) because it leans 35° out of the plane.
//!
//! **The surfaces** (our choice). A cut crystal cannot be at once stoichiometric, neutral with
//! Si +1.0 e and O −0.5 e, and made of fourfold Si only: four bonds per Si need
//! 4 N_Si = 2 N_O(bridging) + N_O(dangling), so every dangling O adds half an O beyond SiO₂. The
//! slab is therefore m whole Si layers with every O between them, and of the two outward O of a
//! surface Si only the one displaced along +x or +y (one per Si, the same choice on both faces):
//! surface Si have three O, the kept outward O one Si, and the slab is exactly Si_N O_2N, neutral.
//!
//! Units: nm (as [`PdbStructure`]); the Si–O bonds are found by the thesis's rule, every Si–O pair
//! within 2 Å at the nearest lateral image ([`si_o_bonds_within`]).

use crate::pdb::{PdbAtom, PdbStructure};
use crate::vector::Vec3;

/// The cubic edge of ideal β-cristobalite, nm (Wyckoff 1925).
pub const BETA_CRISTOBALITE_EDGE_NM: f64 = 0.716;

/// The thesis's bonding rule (section 3.2.2): a Si and an O closer than this are bonded.
pub const SI_O_BOND_CUTOFF_NM: f64 = 0.2;

/// In-plane position (fractions of the slab cell's edge) of the Si of each of the four (001)
/// layers of a cubic cell.
const LAYER_SITES: [[f64; 2]; 4] = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.0, 0.5]];

/// What slab to cut.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlabRequest {
    /// Edge of the square lateral box, nm (6.2 for the thesis's bilayer box).
    pub lateral_nm: f64,
    /// Wanted thickness, nm: the number of Si layers is the nearest integer to
    /// thickness / layer spacing (the thesis cleaves to ~2.5 nm).
    pub thickness_nm: f64,
    /// Empty space added to the slab's thickness to give the box's z edge, nm.
    pub vacuum_nm: f64,
}

/// The slab and how it was fitted.
#[derive(Clone, Debug, PartialEq)]
pub struct SilicaSlab {
    /// Atoms (Si then O; each its own residue, named by its number of Si–O bonds, `SI4`, `SI3`,
    /// `O2`, `O1`), the box, and the Si–O bonds (CONECT) including those across x and y.
    pub structure: PdbStructure,
    /// Slab cells (a/√2 each) along x and along y.
    pub cells_per_side: usize,
    pub si_layers: usize,
    /// Lateral strain of the crystal, L / (n a/√2) − 1.
    pub lateral_strain: f64,
    /// Strain along z, 1 / (1 + lateral strain)² − 1.
    pub normal_strain: f64,
    /// Si layers times their (strained) spacing, nm: the thickness each layer's SiO₂ fills.
    pub thickness_nm: f64,
    /// Height of one strained cubic cell along z (four Si layers), nm.
    pub cell_height_nm: f64,
}

/// Cuts the β-cristobalite slab of `request`, centred in z in its box.
pub fn beta_cristobalite_slab(request: &SlabRequest) -> Result<SilicaSlab, String> {
    let SlabRequest {
        lateral_nm,
        thickness_nm,
        vacuum_nm,
    } = *request;
    let cell_nm = BETA_CRISTOBALITE_EDGE_NM / 2f64.sqrt();
    let cells_per_side = (lateral_nm / cell_nm).round() as usize;
    if !(lateral_nm.is_finite() && cells_per_side >= 2) {
        return Err(format!(
            "lateral edge {lateral_nm} nm holds fewer than two cells of {cell_nm:.4} nm"
        ));
    }
    let lateral_scale = lateral_nm / (cells_per_side as f64 * cell_nm);
    let cell_height_nm = BETA_CRISTOBALITE_EDGE_NM / (lateral_scale * lateral_scale);
    let layer_nm = cell_height_nm / 4.0;
    let si_layers = (thickness_nm / layer_nm).round() as usize;
    if !(thickness_nm.is_finite() && si_layers >= 2) {
        return Err(format!(
            "thickness {thickness_nm} nm holds fewer than two Si layers of {layer_nm:.4} nm"
        ));
    }
    if !(vacuum_nm.is_finite() && vacuum_nm >= 0.0) {
        return Err(format!("vacuum {vacuum_nm} nm is not a length"));
    }
    let slab_thickness_nm = si_layers as f64 * layer_nm;
    let box_nm = [lateral_nm, lateral_nm, slab_thickness_nm + vacuum_nm];
    // Si layer k sits at z_k; layers −1 and m are the missing neighbours of the surfaces.
    let z_of_layer =
        |k: i64| 0.5 * box_nm[2] - 0.5 * slab_thickness_nm + (k as f64 + 0.5) * layer_nm;
    let edge_nm = lateral_nm / cells_per_side as f64;
    let si_site = |k: i64, ix: usize, iy: usize| -> Vec3 {
        let [fx, fy] = LAYER_SITES[k.rem_euclid(4) as usize];
        [
            (ix as f64 + fx) * edge_nm,
            (iy as f64 + fy) * edge_nm,
            z_of_layer(k),
        ]
    };

    let mut si = Vec::with_capacity(si_layers * cells_per_side * cells_per_side);
    for k in 0..si_layers as i64 {
        for ix in 0..cells_per_side {
            for iy in 0..cells_per_side {
                si.push(si_site(k, ix, iy));
            }
        }
    }
    // Every O bridges a Si of layer k and one of layer k + 1, half an in-plane cell edge apart.
    let mut oxygen = Vec::with_capacity(2 * si.len());
    let last = si_layers as i64 - 1;
    for k in -1..=last {
        for ix in 0..cells_per_side {
            for iy in 0..cells_per_side {
                let lower = si_site(k, ix, iy);
                let lower_x = LAYER_SITES[k.rem_euclid(4) as usize][0];
                let upper_x = LAYER_SITES[(k + 1).rem_euclid(4) as usize][0];
                // The two upper neighbours: ± half an edge along the one axis where the two
                // layers' sites differ (x between layers 0–1 and 2–3, y between 1–2 and 3–0).
                let axis = if lower_x != upper_x { 0 } else { 1 };
                for sign in [1.0, -1.0] {
                    let mut offset = [0.0; 3];
                    offset[axis] = 0.5 * sign * edge_nm;
                    offset[2] = layer_nm;
                    let keep = if k == -1 {
                        // Bottom face: the outward O of the upper (real) Si toward −offset.
                        -sign > 0.0
                    } else if k == last {
                        // Top face: the outward O of the lower (real) Si toward +offset.
                        sign > 0.0
                    } else {
                        true
                    };
                    if keep {
                        // The bond's midpoint, put back into the box laterally.
                        oxygen.push(std::array::from_fn(|a| {
                            let o = lower[a] + 0.5 * offset[a];
                            if a < 2 { o.rem_euclid(lateral_nm) } else { o }
                        }));
                    }
                }
            }
        }
    }

    let positions: Vec<Vec3> = si.iter().chain(&oxygen).copied().collect();
    let elements: Vec<&str> = std::iter::repeat_n("SI", si.len())
        .chain(std::iter::repeat_n("O", oxygen.len()))
        .collect();
    let bonds = si_o_bonds_within(&positions, &elements, box_nm, SI_O_BOND_CUTOFF_NM);
    let structure = silica_structure(&positions, &elements, box_nm, bonds);
    Ok(SilicaSlab {
        structure,
        cells_per_side,
        si_layers,
        lateral_strain: lateral_scale - 1.0,
        normal_strain: 1.0 / (lateral_scale * lateral_scale) - 1.0,
        thickness_nm: slab_thickness_nm,
        cell_height_nm,
    })
}

/// Every Si–O pair (Si first) closer than `cutoff_nm` at the nearest image in x and y (z is not
/// periodic for a slab: a box with vacuum), the thesis's rule for the bonds of the annealed
/// substrate. `elements` are "SI" or "O" (upper case, as in a PDB). Brute force over Si × O.
pub fn si_o_bonds_within(
    positions: &[Vec3],
    elements: &[&str],
    box_nm: Vec3,
    cutoff_nm: f64,
) -> Vec<[usize; 2]> {
    let silicon: Vec<usize> = (0..positions.len())
        .filter(|&i| elements[i] == "SI")
        .collect();
    let oxygen: Vec<usize> = (0..positions.len())
        .filter(|&i| elements[i] == "O")
        .collect();
    let mut bonds = Vec::new();
    for &i in &silicon {
        for &j in &oxygen {
            let mut r2 = 0.0;
            for a in 0..3 {
                let mut d = positions[i][a] - positions[j][a];
                if a < 2 {
                    d -= box_nm[a] * (d / box_nm[a]).round();
                }
                r2 += d * d;
            }
            if r2 < cutoff_nm * cutoff_nm {
                bonds.push([i.min(j), i.max(j)]);
            }
        }
    }
    bonds.sort_unstable();
    bonds
}

/// The structure of silica atoms: each atom its own residue, named by element and its number of
/// bonds (the WCA templates `SI0`…`SI6`, `O0`…`O4`); `elements` are `"SI"` and `"O"`.
pub fn silica_structure(
    positions: &[Vec3],
    elements: &[&str],
    box_nm: Vec3,
    bonds: Vec<[usize; 2]>,
) -> PdbStructure {
    let mut coordination = vec![0usize; positions.len()];
    for &[i, j] in &bonds {
        coordination[i] += 1;
        coordination[j] += 1;
    }
    let atoms = positions
        .iter()
        .zip(elements)
        .enumerate()
        .map(|(i, (&position_nm, &element))| PdbAtom {
            serial: i as i64 + 1,
            name: element.to_string(),
            residue_name: format!("{element}{}", coordination[i]),
            chain: "S".to_string(),
            residue_number: i as i64 + 1,
            element: element.to_string(),
            position_nm,
        })
        .collect();
    PdbStructure::from_atoms(atoms, Some(box_nm), bonds)
}
