//! Bonded terms: harmonic bonds and Urey–Bradley springs, harmonic angles, periodic proper
//! dihedrals and CHARMM harmonic impropers. Formulas and units are on the term types in
//! [`crate::system`]. Angles, dihedrals and impropers use positions as given (no periodic
//! images), as OpenMM does for these forces: molecules must be whole, which the engine keeps by
//! never wrapping single atoms. Bonds take the nearest image of their displacement (OpenMM's
//! `HarmonicBondForce.setUsesPeriodicBoundaryConditions(true)`), so that a network without
//! ends, the Si–O bonds of a laterally periodic silica slab ([`crate::silica`]), can be bonded
//! across the box; for a whole molecule every bond is far shorter than half a box and nothing
//! changes.
//!
//! Every function adds its forces (kJ/mol/nm) into `forces`, its virial into `virial` and returns
//! its energy (kJ/mol). The virial convention of the whole engine is
//! W_ab = Σ_i F_i,a r_i,b = −∂E/∂ε_ab under the homogeneous strain r → (1 + ε) r; for a term it is
//! computed from positions relative to its first atom, which is the same because its forces sum
//! to zero.

use crate::nonbonded::nearest_image;
use crate::system::{HarmonicAngle, HarmonicBond, HarmonicImproper, PeriodicTorsion};
use crate::vector::{Vec3, add, cross, dot, norm, scale, sub};

/// One term's energy and, unless its geometry is degenerate, the forces on its atoms.
type Contribution<const N: usize> = (f64, Option<[Vec3; N]>);

/// Evaluates every term of `terms` in parallel (`contribution`: None for a term that adds
/// nothing), then adds the energies, forces and virial in the order of `terms`: the same bits
/// as a serial loop, on any number of threads (the trigonometry is the parallel part).
fn sum_in_order<T: Sync, const N: usize>(
    terms: &[T],
    atoms: impl Fn(&T) -> [usize; N],
    contribution: impl Fn(&T) -> Option<Contribution<N>> + Sync + Send,
    positions: &[Vec3],
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> f64 {
    let contributions = crate::ordered_map::map_in_order(terms, contribution);
    let mut energy = 0.0;
    for (term, c) in terms.iter().zip(contributions) {
        let Some((term_energy, term_forces)) = c else {
            continue;
        };
        energy += term_energy;
        if let Some(term_forces) = term_forces {
            apply(atoms(term), term_forces, positions, forces, virial);
        }
    }
    energy
}

/// Accumulates one term's forces on its atoms and its virial contribution.
fn apply<const N: usize>(
    atoms: [usize; N],
    term_forces: [Vec3; N],
    positions: &[Vec3],
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) {
    let origin = positions[atoms[0]];
    for (&atom, force) in atoms.iter().zip(term_forces) {
        forces[atom] = add(forces[atom], force);
        let r = sub(positions[atom], origin);
        for a in 0..3 {
            for b in 0..3 {
                virial[a][b] += force[a] * r[b];
            }
        }
    }
}

/// E = ½ k (r − r0)² summed over `bonds`, r the nearest-image distance in the box `box_nm`.
pub fn harmonic_bonds(
    bonds: &[HarmonicBond],
    positions: &[Vec3],
    box_nm: Vec3,
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> f64 {
    let inverse_box = box_nm.map(|l| 1.0 / l);
    let mut energy = 0.0;
    for bond in bonds {
        let [i, j] = bond.atoms;
        let d = nearest_image(sub(positions[i], positions[j]), box_nm, inverse_box);
        let r = norm(d);
        let stretch = r - bond.length_nm;
        energy += 0.5 * bond.k_kj_per_mol_nm2 * stretch * stretch;
        // F_i = −k (r − r0) d/r; a zero-length bond with r0 > 0 has no defined direction: no force.
        let f = if r > 0.0 {
            scale(d, -bond.k_kj_per_mol_nm2 * stretch / r)
        } else {
            [0.0; 3]
        };
        // W = F_i ⊗ r_i + F_j ⊗ r_j = F_i ⊗ d for the pair, d the nearest-image r_i − r_j.
        forces[i] = add(forces[i], f);
        forces[j] = sub(forces[j], f);
        for a in 0..3 {
            for b in 0..3 {
                virial[a][b] += f[a] * d[b];
            }
        }
    }
    energy
}

/// E = ½ k (θ − θ0)² summed over `angles`; θ from atan2(|u × v|, u·v), accurate near 0 and π.
pub fn harmonic_angles(
    angles: &[HarmonicAngle],
    positions: &[Vec3],
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> f64 {
    let contribution = |angle: &HarmonicAngle| {
        let [i, j, k] = angle.atoms;
        let u = sub(positions[i], positions[j]);
        let v = sub(positions[k], positions[j]);
        let normal = cross(u, v);
        let sin_norm = norm(normal);
        let theta = sin_norm.atan2(dot(u, v));
        let delta = theta - angle.angle_rad;
        let energy = 0.5 * angle.k_kj_per_mol_rad2 * delta * delta;
        let de_dtheta = angle.k_kj_per_mol_rad2 * delta;
        if sin_norm == 0.0 {
            // Collinear: the gradient direction is undefined (a measure-zero configuration).
            return Some((energy, None));
        }
        // ∂θ/∂r_i = −(n × u)/(|n| |u|²) points in the plane, perpendicular to u, away from v.
        let uu = dot(u, u);
        let vv = dot(v, v);
        let f_i = scale(cross(normal, u), de_dtheta / (sin_norm * uu));
        let f_k = scale(cross(v, normal), de_dtheta / (sin_norm * vv));
        let f_j = scale(add(f_i, f_k), -1.0);
        Some((energy, Some([f_i, f_j, f_k])))
    };
    sum_in_order(
        angles,
        |angle| angle.atoms,
        contribution,
        positions,
        forces,
        virial,
    )
}

/// The IUPAC dihedral angle φ of i–j–k–l (0 for cis, positive clockwise looking along j→k) and
/// the four forces for dE/dφ = `de_dphi`, by the formulas of Bekker (1996) as used in GROMACS.
/// Returns None for a degenerate (collinear) quadruple.
fn dihedral(positions: &[Vec3], atoms: [usize; 4]) -> Option<(f64, DihedralGeometry)> {
    let [i, j, k, l] = atoms;
    let r_ij = sub(positions[i], positions[j]);
    let r_kj = sub(positions[k], positions[j]);
    let r_kl = sub(positions[k], positions[l]);
    let m = cross(r_ij, r_kj);
    let n = cross(r_kj, r_kl);
    let mm = dot(m, m);
    let nn = dot(n, n);
    let kj = norm(r_kj);
    if mm == 0.0 || nn == 0.0 || kj == 0.0 {
        return None;
    }
    // φ = atan2(|r_kj| r_ij·n, m·n): the sign of r_ij·n is the IUPAC sign.
    let phi = (kj * dot(r_ij, n)).atan2(dot(m, n));
    Some((
        phi,
        DihedralGeometry {
            r_ij,
            r_kj,
            r_kl,
            m,
            n,
            mm,
            nn,
            kj,
        },
    ))
}

struct DihedralGeometry {
    r_ij: Vec3,
    r_kj: Vec3,
    r_kl: Vec3,
    m: Vec3,
    n: Vec3,
    mm: f64,
    nn: f64,
    kj: f64,
}

impl DihedralGeometry {
    fn forces(&self, de_dphi: f64) -> [Vec3; 4] {
        let f_i = scale(self.m, -de_dphi * self.kj / self.mm);
        let f_l = scale(self.n, de_dphi * self.kj / self.nn);
        let kj2 = self.kj * self.kj;
        let p = dot(self.r_ij, self.r_kj) / kj2;
        let q = dot(self.r_kl, self.r_kj) / kj2;
        let s = sub(scale(f_i, p), scale(f_l, q));
        let f_j = sub(f_i, s);
        let f_k = add(f_l, s);
        [f_i, scale(f_j, -1.0), scale(f_k, -1.0), f_l]
    }
}

/// E = k (1 + cos(n φ − φ0)) summed over `torsions`. Consecutive terms on the same four atoms
/// (a CHARMM dihedral's several multiplicities, which the force field lists together) share one
/// angle and one force evaluation: dE/dφ is summed over them first, as the forces are linear in
/// it.
pub fn periodic_torsions(
    torsions: &[PeriodicTorsion],
    positions: &[Vec3],
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> f64 {
    let mut groups: Vec<std::ops::Range<usize>> = Vec::new();
    for (k, torsion) in torsions.iter().enumerate() {
        match groups.last_mut() {
            Some(group) if torsions[group.start].atoms == torsion.atoms => group.end = k + 1,
            _ => groups.push(k..k + 1),
        }
    }
    let contribution = |group: &std::ops::Range<usize>| {
        let (phi, geometry) = dihedral(positions, torsions[group.start].atoms)?;
        let (mut energy, mut de_dphi) = (0.0, 0.0);
        for torsion in &torsions[group.clone()] {
            let n = torsion.periodicity as f64;
            let (sin, cos) = (n * phi - torsion.phase_rad).sin_cos();
            energy += torsion.k_kj_per_mol * (1.0 + cos);
            de_dphi -= torsion.k_kj_per_mol * n * sin;
        }
        Some((energy, Some(geometry.forces(de_dphi))))
    };
    sum_in_order(
        &groups,
        |group| torsions[group.start].atoms,
        contribution,
        positions,
        forces,
        virial,
    )
}

/// E = k (ψ − ψ0)² with ψ − ψ0 wrapped into (−π, π], summed over `impropers`.
pub fn harmonic_impropers(
    impropers: &[HarmonicImproper],
    positions: &[Vec3],
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> f64 {
    use std::f64::consts::{PI, TAU};
    let contribution = |improper: &HarmonicImproper| {
        let (psi, geometry) = dihedral(positions, improper.atoms)?;
        let mut delta = psi - improper.angle_rad;
        if delta > PI {
            delta -= TAU;
        } else if delta <= -PI {
            delta += TAU;
        }
        let energy = improper.k_kj_per_mol_rad2 * delta * delta;
        let de_dpsi = 2.0 * improper.k_kj_per_mol_rad2 * delta;
        Some((energy, Some(geometry.forces(de_dpsi))))
    };
    sum_in_order(
        impropers,
        |improper| improper.atoms,
        contribution,
        positions,
        forces,
        virial,
    )
}
