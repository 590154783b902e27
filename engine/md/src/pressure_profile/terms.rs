//! Each term's share of each slab: the diagonal of its virial (or of the kinetic tensor), kJ/mol,
//! by the contour the module documentation gives for it. The forces are the engine's own: every
//! bonded, 1-4, exclusion and external term is evaluated by the engine's function on just the
//! term's atoms, so a term's slab sum is its share of the engine's virial to rounding.

use rayon::prelude::*;

use super::ewald_table::EwaldForceTable;
use super::pair_forces::{PARTNERS, PairInputs, Partners};
use super::slabs::{
    SHORT_NM, SegmentSums, SlabDiagonals, Slabs, add_along_segment, add_arm, add_at_point,
};
use crate::bonded;
use crate::nonbonded::{self, CutoffSettings, nearest_image};
use crate::pairlist::PairList;
use crate::restraints::{ConstantForce, PositionRestraints};
use crate::system::{
    DistanceConstraint, HarmonicAngle, HarmonicBond, HarmonicImproper, Pair14, PeriodicTorsion,
    System,
};
use crate::vector::{Tensor3, Vec3, add, dot, sub};

fn diagonal(w: &Tensor3) -> Vec3 {
    [w[0][0], w[1][1], w[2][2]]
}

/// Σ m v_a v_a per slab, each atom at its own slab.
pub fn kinetic(
    slabs: &Slabs,
    out: &mut [Vec3],
    masses: &[f64],
    positions: &[Vec3],
    velocities: &[Vec3],
) {
    for ((r, v), m) in positions.iter().zip(velocities).zip(masses) {
        add_at_point(slabs, out, r[2], v.map(|x| m * x * x));
    }
}

/// The two atoms of a pair term, the second at its nearest image to the first (the segment the
/// engine's bond and 1-4 terms act along).
fn nearest_pair(positions: &[Vec3], i: usize, j: usize, box_nm: Vec3) -> [Vec3; 2] {
    let d = nearest_image(
        sub(positions[i], positions[j]),
        box_nm,
        box_nm.map(|l| 1.0 / l),
    );
    [positions[i], sub(positions[i], d)]
}

/// Bonds (and Urey–Bradley springs): the pair tensor along the bond.
pub fn bonds(
    slabs: &Slabs,
    out: &mut [Vec3],
    bonds: &[HarmonicBond],
    positions: &[Vec3],
    box_nm: Vec3,
) {
    for bond in bonds {
        let [i, j] = bond.atoms;
        let local = nearest_pair(positions, i, j, box_nm);
        let mut f = [[0.0; 3]; 2];
        let term = HarmonicBond {
            atoms: [0, 1],
            ..*bond
        };
        bonded::harmonic_bonds(&[term], &local, box_nm, &mut f, &mut [[0.0; 3]; 3]);
        add_arm(slabs, out, local[0], local[1], f[1]);
    }
}

/// Angles i–j–k on the bond chain: F_i across i–j, F_k across j–k.
pub fn angles(slabs: &Slabs, out: &mut [Vec3], angles: &[HarmonicAngle], positions: &[Vec3]) {
    for angle in angles {
        let [i, j, k] = angle.atoms;
        let local = [positions[i], positions[j], positions[k]];
        let mut f = [[0.0; 3]; 3];
        let term = HarmonicAngle {
            atoms: [0, 1, 2],
            ..*angle
        };
        bonded::harmonic_angles(&[term], &local, &mut f, &mut [[0.0; 3]; 3]);
        add_arm(slabs, out, local[1], local[0], f[0]);
        add_arm(slabs, out, local[1], local[2], f[2]);
    }
}

/// Proper dihedrals i–j–k–l on the bond chain: the chain forces F_i, F_i + F_j and −F_l across
/// i–j, j–k and k–l.
pub fn dihedrals(
    slabs: &Slabs,
    out: &mut [Vec3],
    torsions: &[PeriodicTorsion],
    positions: &[Vec3],
) {
    for torsion in torsions {
        let local = torsion.atoms.map(|a| positions[a]);
        let mut f = [[0.0; 3]; 4];
        let term = PeriodicTorsion {
            atoms: [0, 1, 2, 3],
            ..*torsion
        };
        bonded::periodic_torsions(&[term], &local, &mut f, &mut [[0.0; 3]; 3]);
        add_arm(slabs, out, local[1], local[0], f[0]);
        add_arm(slabs, out, local[2], local[1], add(f[0], f[1]));
        add_arm(slabs, out, local[3], local[2], f[3].map(|x| -x));
    }
}

/// Impropers with central atom i (CHARMM's first): a star of arms from i, F_a across i–a.
pub fn impropers(
    slabs: &Slabs,
    out: &mut [Vec3],
    impropers: &[HarmonicImproper],
    positions: &[Vec3],
) {
    for improper in impropers {
        let local = improper.atoms.map(|a| positions[a]);
        let mut f = [[0.0; 3]; 4];
        let term = HarmonicImproper {
            atoms: [0, 1, 2, 3],
            ..*improper
        };
        bonded::harmonic_impropers(&[term], &local, &mut f, &mut [[0.0; 3]; 3]);
        for a in 1..4 {
            add_arm(slabs, out, local[0], local[a], f[a]);
        }
    }
}

/// Position restraints: each restrained atom's F_a r_a (the engine's virial, reference fixed, r
/// the image nearest the reference) at the atom's slab.
pub fn position_restraints(
    slabs: &Slabs,
    out: &mut [Vec3],
    restraints: &[PositionRestraints],
    positions: &[Vec3],
    box_nm: Vec3,
) {
    for restraint in restraints {
        let mut single = PositionRestraints {
            atoms: vec![0],
            reference_nm: vec![[0.0; 3]],
            ..restraint.clone()
        };
        for (&atom, reference) in restraint.atoms.iter().zip(&restraint.reference_nm) {
            single.reference_nm[0] = *reference;
            let mut w = [[0.0; 3]; 3];
            single.compute(&[positions[atom]], box_nm, &mut [[0.0; 3]], &mut w);
            add_at_point(slabs, out, positions[atom][2], diagonal(&w));
        }
    }
}

/// Constant forces: each pushed atom's F_a r_a (positions as stored) at the atom's slab.
pub fn constant_forces(
    slabs: &Slabs,
    out: &mut [Vec3],
    forces: &[ConstantForce],
    positions: &[Vec3],
    box_nm: Vec3,
) {
    for force in forces {
        let single = ConstantForce {
            atoms: vec![0],
            ..force.clone()
        };
        for &atom in &force.atoms {
            let mut w = [[0.0; 3]; 3];
            single.compute(&[positions[atom]], box_nm, &mut [[0.0; 3]], &mut w);
            add_at_point(slabs, out, positions[atom][2], diagonal(&w));
        }
    }
}

/// 1-4 pairs in full (at the nearest image, as the engine computes them), along the pair.
pub fn pairs14(
    slabs: &Slabs,
    out: &mut [Vec3],
    pairs: &[Pair14],
    positions: &[Vec3],
    box_nm: Vec3,
) {
    for pair in pairs {
        let [i, j] = pair.atoms;
        let local = nearest_pair(positions, i, j, box_nm);
        let mut f = [[0.0; 3]; 2];
        let term = Pair14 {
            atoms: [0, 1],
            ..*pair
        };
        nonbonded::pairs14(&[term], &local, box_nm, &mut f, &mut [[0.0; 3]; 3]);
        add_arm(slabs, out, local[0], local[1], f[1]);
    }
}

/// PME's excluded-pair correction, along the minimum-image segment of each pair.
pub fn exclusion_correction(
    slabs: &Slabs,
    out: &mut [Vec3],
    exclusions: &[[usize; 2]],
    alpha_per_nm: f64,
    charges_e: &[f64],
    positions: &[Vec3],
    box_nm: Vec3,
) {
    for &[i, j] in exclusions {
        if charges_e[i] * charges_e[j] == 0.0 {
            continue;
        }
        let local = [positions[i], positions[j]];
        let mut f = [[0.0; 3]; 2];
        nonbonded::exclusion_correction(
            &[[0, 1]],
            alpha_per_nm,
            &[charges_e[i], charges_e[j]],
            &local,
            box_nm,
            &mut f,
            &mut [[0.0; 3]; 3],
        );
        let d = nearest_image(sub(local[0], local[1]), box_nm, box_nm.map(|l| 1.0 / l));
        add_along_segment(
            slabs,
            out,
            local[1][2],
            d[2],
            std::array::from_fn(|a| f[0][a] * d[a]),
        );
    }
}

/// Fixed blocks of atoms of the cutoff pair sum (the parallel grain; the sum is in block order).
const PAIR_BLOCKS: usize = 64;

/// The pairs of atoms `atoms` into `sums`, each atom's partners in batches ([`Partners`]):
/// every segment of atom i's pairs ends at i, the short ones (|d_z| < [`SHORT_NM`]) split slab
/// by slab.
fn pair_block(
    atoms: std::ops::Range<usize>,
    list: &PairList,
    inputs: &PairInputs,
    cutoff: &CutoffSettings,
    ewald: &EwaldForceTable,
    sums: &mut SegmentSums<6>,
) {
    let mut partners = Partners::new();
    for i in atoms {
        let mut end = sums.shared_end(inputs.z_nm(i));
        for batch in list.partners[list.start[i]..list.start[i + 1]].chunks(PARTNERS) {
            partners.load(i, batch, inputs, cutoff, ewald);
            for k in 0..partners.len {
                let d = [0, 1, 2].map(|a| partners.d[a][k]);
                let dd = d.map(|x| x * x);
                let short = d[2].abs() < SHORT_NM;
                let (lj, coulomb) = if short {
                    (
                        partners.lj_force_over_r[k],
                        partners.coulomb_force_over_r[k],
                    )
                } else {
                    (partners.lj_per_dz[k], partners.coulomb_per_dz[k])
                };
                let values = [
                    lj * dd[0],
                    lj * dd[1],
                    lj * dd[2],
                    coulomb * dd[0],
                    coulomb * dd[1],
                    coulomb * dd[2],
                ];
                if short {
                    sums.add_ending_at(&mut end, d[2], values);
                } else {
                    sums.add_per_length(&mut end, d[2], values, k);
                }
            }
        }
        sums.close(end);
    }
}

/// Cutoff pairs (LJ with the engine's switch, real-space Coulomb from the [`EwaldForceTable`],
/// [`Partners`]): each pair's tensor along its minimum-image segment, LJ and Coulomb apart,
/// O(1) per pair ([`SegmentSums`]); the list's pairs beyond the cutoff add nothing.
pub fn cutoff_pairs(
    slabs: &Slabs,
    list: &PairList,
    system: &System,
    settings: &CutoffSettings,
    ewald: &EwaldForceTable,
    positions: &[Vec3],
) -> (SlabDiagonals, SlabDiagonals) {
    // The table's lookups (vectorised, unchecked) stay inside it only up to its r_max.
    assert!(
        settings.cutoff_nm <= ewald.r_max_nm(),
        "the Ewald table ends at {} nm, before the cutoff {} nm",
        ewald.r_max_nm(),
        settings.cutoff_nm
    );
    let n = positions.len();
    let n_blocks = PAIR_BLOCKS.min(n.max(1));
    let block = n.div_ceil(n_blocks).max(1);
    let inputs = PairInputs::new(system, positions);
    let partial: Vec<SegmentSums<6>> = (0..n_blocks)
        .into_par_iter()
        .map(|b| {
            let mut sums = SegmentSums::<6>::new(*slabs, settings.cutoff_nm);
            let atoms = (b * block).min(n)..((b + 1) * block).min(n);
            pair_block(atoms, list, &inputs, settings, ewald, &mut sums);
            sums
        })
        .collect();
    let mut lj = vec![[0.0; 3]; slabs.n];
    let mut coulomb = vec![[0.0; 3]; slabs.n];
    for sums in &partial {
        sums.add_into(&mut [&mut lj, &mut coulomb]);
    }
    (lj, coulomb)
}

/// The reciprocal-space stress of each atom (see `reciprocal`) at the atom's slab.
pub fn reciprocal(slabs: &Slabs, out: &mut [Vec3], per_atom: &[Vec3], positions: &[Vec3]) {
    for (w, r) in per_atom.iter().zip(positions) {
        add_at_point(slabs, out, r[2], *w);
    }
}

/// Constraint forces as pair forces: within each coupled group the atom forces F_a are written
/// F_a = Σ_k λ_k s_ak d_k (d_k = r_i − r_j of constraint k = (i, j), s = +1 at i, −1 at j), λ
/// by least squares (exact when the forces lie along the bonds, as SETTLE's and SHAKE/RATTLE's
/// do), and λ_k d_k ⊗ d_k goes along the constraint. Positions as given (molecules whole).
pub fn constraints(
    slabs: &Slabs,
    out: &mut [Vec3],
    groups: &[Vec<usize>],
    constraints: &[DistanceConstraint],
    positions: &[Vec3],
    forces: &[Vec3],
) -> Result<(), String> {
    for group in groups {
        let m = group.len();
        let pairs: Vec<([usize; 2], Vec3)> = group
            .iter()
            .map(|&k| {
                let [i, j] = constraints[k].atoms;
                ([i, j], sub(positions[i], positions[j]))
            })
            .collect();
        let mut normal = vec![0.0; m * m];
        let mut rhs = vec![0.0; m];
        for (l, &([i, j], d)) in pairs.iter().enumerate() {
            rhs[l] = dot(sub(forces[i], forces[j]), d);
            for (k, &([p, q], e)) in pairs.iter().enumerate() {
                let shared = (i == p) as i32 - (i == q) as i32 - (j == p) as i32 + (j == q) as i32;
                normal[l * m + k] = shared as f64 * dot(d, e);
            }
        }
        let lambda = solve(m, &mut normal, &mut rhs).ok_or_else(|| {
            format!(
                "the constraint forces of the group of constraints {group:?} are not determined \
                 (redundant constraints)"
            )
        })?;
        for (&([_, j], d), l) in pairs.iter().zip(lambda) {
            add_along_segment(slabs, out, positions[j][2], d[2], d.map(|x| l * x * x));
        }
    }
    Ok(())
}

/// Solves the m × m system `a x = b` (row-major, both overwritten) by Gaussian elimination with
/// partial pivoting; None if it is singular to rounding.
fn solve(m: usize, a: &mut [f64], b: &mut [f64]) -> Option<Vec<f64>> {
    let scale = a.iter().fold(0.0_f64, |s, x| s.max(x.abs()));
    for column in 0..m {
        let pivot = (column..m)
            .max_by(|&r, &s| a[r * m + column].abs().total_cmp(&a[s * m + column].abs()))?;
        let size = a[pivot * m + column].abs();
        if size.is_nan() || size <= 1e-12 * scale {
            return None;
        }
        if pivot != column {
            for c in 0..m {
                a.swap(pivot * m + c, column * m + c);
            }
            b.swap(pivot, column);
        }
        for row in column + 1..m {
            let factor = a[row * m + column] / a[column * m + column];
            for c in column..m {
                a[row * m + c] -= factor * a[column * m + c];
            }
            b[row] -= factor * b[column];
        }
    }
    let mut x = vec![0.0; m];
    for row in (0..m).rev() {
        let tail: f64 = (row + 1..m).map(|c| a[row * m + c] * x[c]).sum();
        x[row] = (b[row] - tail) / a[row * m + row];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::solve;

    #[test]
    fn elimination_solves_and_refuses_a_singular_system() {
        let mut a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 2.0, 0.0, 3.0];
        let mut b = vec![7.0, 3.0, 11.0];
        let x = solve(3, &mut a, &mut b).unwrap();
        for (got, want) in x.iter().zip([1.0, 2.0, 3.0]) {
            assert!((got - want).abs() < 1e-12, "{x:?}");
        }
        let mut singular = vec![1.0, 2.0, 2.0, 4.0];
        assert!(solve(2, &mut singular, &mut [1.0, 2.0]).is_none());
    }
}
