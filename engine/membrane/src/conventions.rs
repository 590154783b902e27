//! Frame conventions (chapter3.md O1, O3, items 16 and 20): periodic images, whole molecules and
//! the centres of the bilayer and of a substrate. The thesis states none of them; these are the
//! field's (MDAnalysis's `unwrap`/`center` transformations, LiPyphilic's leaflet assignment by
//! headgroup z).
//!
//! Boxes are orthorhombic, edges in nm, and may change from frame to frame.

use std::f64::consts::TAU;
use std::ops::Range;

/// `x` wrapped into [−l/2, l/2).
#[inline]
pub fn wrap_centred(x: f64, l: f64) -> f64 {
    x - l * (x / l + 0.5).floor()
}

/// `x` wrapped into [0, l).
#[inline]
pub fn wrap_positive(x: f64, l: f64) -> f64 {
    x - l * (x / l).floor()
}

/// The minimum-image of a separation vector in an orthorhombic box.
#[inline]
pub fn minimum_image(d: [f64; 3], box_nm: [f64; 3]) -> [f64; 3] {
    [
        wrap_centred(d[0], box_nm[0]),
        wrap_centred(d[1], box_nm[1]),
        wrap_centred(d[2], box_nm[2]),
    ]
}

/// Makes every molecule whole: each atom is moved by box vectors to its minimum image relative
/// to the molecule's first atom. Correct for molecules whose atoms all lie within half a box
/// edge of their first atom (a DMPC molecule spans at most about 3 nm, against 3.1 nm for half
/// the FS box's 6.2 nm lateral edge and 4.5 nm for half its height); longer molecules need
/// bond-walking instead.
pub fn make_molecules_whole(
    positions_nm: &mut [[f64; 3]],
    molecules: &[Range<usize>],
    box_nm: [f64; 3],
) {
    for molecule in molecules {
        let Some(&first) = positions_nm.get(molecule.start) else {
            continue;
        };
        for p in &mut positions_nm[molecule.start + 1..molecule.end] {
            let d = minimum_image([p[0] - first[0], p[1] - first[1], p[2] - first[2]], box_nm);
            *p = [first[0] + d[0], first[1] + d[1], first[2] + d[2]];
        }
    }
}

/// The centre of mass along z of `atoms` (the lipid atoms for the bilayer centre, the silica's
/// for a supported bilayer's frame), computed so that a slab split across the periodic z
/// boundary gives the same answer as a whole one. First the circular mean (Bai & Breen, J.
/// Graph. GPU Game Tools 13, 53 (2008)): each z is an angle 2πz/L_z on a circle, and the angle
/// of the mass-weighted mean of the points on the circle gives a first estimate z₀. Then every
/// z is wrapped into [z₀ − L_z/2, z₀ + L_z/2) and the plain mass-weighted mean is taken; for a
/// slab with water on both sides, none of its atoms lies near z₀ ± L_z/2, so this is the
/// centre of mass of the slab made whole. The result lies in [0, L_z).
pub fn periodic_centre_of_mass_z(
    positions_nm: &[[f64; 3]],
    atoms: &[usize],
    masses_amu: &[f64],
    lz_nm: f64,
) -> f64 {
    let (mut sum_cos, mut sum_sin, mut sum_mass) = (0.0, 0.0, 0.0);
    for &a in atoms {
        let angle = TAU * positions_nm[a][2] / lz_nm;
        let m = masses_amu[a];
        sum_cos += m * angle.cos();
        sum_sin += m * angle.sin();
        sum_mass += m;
    }
    let first_estimate = lz_nm * sum_sin.atan2(sum_cos) / TAU;
    let mut sum_z = 0.0;
    for &a in atoms {
        let dz = wrap_centred(positions_nm[a][2] - first_estimate, lz_nm);
        sum_z += masses_amu[a] * dz;
    }
    wrap_positive(first_estimate + sum_z / sum_mass, lz_nm)
}
