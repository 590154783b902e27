//! Plain Ewald summation, the reference against which [`crate::pme`] is checked.
//!
//! The periodic Coulomb energy of a neutral box is split as `E = E_real + E_recip + E_self`:
//!
//! ```text
//! E_real  = ½ C Σ_i Σ_j Σ'_n q_i q_j erfc(α |r_ij + n|)/|r_ij + n|    (n lattice vectors, ' : no i = j, n = 0)
//! E_recip = C/(2πV) Σ_{m≠0} exp(−π² m²/α²)/m² |S(m)|²,   S(m) = Σ_j q_j exp(2πi m·r_j)
//! E_self  = −C α/√π Σ_i q_i²
//! ```
//!
//! with `C` = [`COULOMB_KJ_NM_PER_MOL_E2`], `m = n_1 b_1 + n_2 b_2 + n_3 b_3` over the reciprocal
//! vectors `b_i` of the box (`a_i · b_j = δ_ij`) and `V` the box volume. The sum does not depend
//! on α once both the real and the reciprocal parts have converged. Units: nm, e, kJ/mol,
//! kJ/mol/nm. These are direct O(N² n_images) and O(N K³) sums, meant for tests and small systems.

use std::f64::consts::PI;

use crate::units::COULOMB_KJ_NM_PER_MOL_E2;

/// Per box vector, the largest `|n_i|` needed so that every left-out wave vector has
/// `exp(−π² m²/α²) < tolerance`. `box_vectors_nm` are the rows `a_1, a_2, a_3`; since
/// `n_i = m · a_i`, `|n_i| ≤ |m| |a_i|`.
pub fn reciprocal_kmax(
    box_vectors_nm: [[f64; 3]; 3],
    alpha_per_nm: f64,
    tolerance: f64,
) -> [usize; 3] {
    let m_max = alpha_per_nm * (-tolerance.ln()).sqrt() / PI;
    box_vectors_nm.map(|a| (m_max * norm(a)).ceil() as usize)
}

/// The reciprocal Ewald sum for a general (triclinic) box whose rows are the box vectors (nm),
/// over `|n_i| ≤ kmax[i]`. Adds `F_j = −∂E_recip/∂r_j` to `forces` and returns `E_recip`.
pub fn reciprocal_sum(
    box_vectors_nm: [[f64; 3]; 3],
    positions_nm: &[[f64; 3]],
    charges_e: &[f64],
    alpha_per_nm: f64,
    kmax: [usize; 3],
    forces: &mut [[f64; 3]],
) -> f64 {
    let n_atoms = positions_nm.len();
    assert_eq!(charges_e.len(), n_atoms);
    assert_eq!(forces.len(), n_atoms);
    let (recip, volume) = reciprocal_vectors(box_vectors_nm);
    // Phase tables exp(2πi n s_d) for each axis, n = −kmax..=kmax, s_d = b_d · r.
    let tables: Vec<Vec<(f64, f64)>> = (0..3)
        .map(|d| {
            let k = kmax[d] as i64;
            let mut table = Vec::with_capacity((2 * kmax[d] + 1) * n_atoms);
            for n in -k..=k {
                for r in positions_nm {
                    let phase = 2.0 * PI * n as f64 * dot(recip[d], *r);
                    table.push((phase.cos(), phase.sin()));
                }
            }
            table
        })
        .collect();
    let factor = PI * PI / (alpha_per_nm * alpha_per_nm);
    let mut phase_xy = vec![(0.0, 0.0); n_atoms];
    let mut phase = vec![(0.0, 0.0); n_atoms];
    let mut energy = 0.0;
    let [kx, ky, kz] = kmax.map(|k| k as i64);
    for n0 in -kx..=kx {
        let t0 = &tables[0][(n0 + kx) as usize * n_atoms..][..n_atoms];
        for n1 in -ky..=ky {
            let t1 = &tables[1][(n1 + ky) as usize * n_atoms..][..n_atoms];
            for ((p, a), b) in phase_xy.iter_mut().zip(t0).zip(t1) {
                *p = complex_mul(*a, *b);
            }
            for n2 in -kz..=kz {
                if n0 == 0 && n1 == 0 && n2 == 0 {
                    continue;
                }
                let t2 = &tables[2][(n2 + kz) as usize * n_atoms..][..n_atoms];
                let m: [f64; 3] = std::array::from_fn(|c| {
                    n0 as f64 * recip[0][c] + n1 as f64 * recip[1][c] + n2 as f64 * recip[2][c]
                });
                let m2 = dot(m, m);
                let weight = (-factor * m2).exp() / m2;
                if weight == 0.0 {
                    continue;
                }
                let (mut s_re, mut s_im) = (0.0, 0.0);
                for (((p, a), b), q) in phase.iter_mut().zip(&phase_xy).zip(t2).zip(charges_e) {
                    *p = complex_mul(*a, *b);
                    s_re += q * p.0;
                    s_im += q * p.1;
                }
                energy += weight * (s_re * s_re + s_im * s_im);
                // F_j = (2C/V) q_j f(m) m Im(conj(S) e^{iθ_j}).
                let force_factor = 2.0 * COULOMB_KJ_NM_PER_MOL_E2 / volume * weight;
                for ((force, p), q) in forces.iter_mut().zip(&phase).zip(charges_e) {
                    let im = s_re * p.1 - s_im * p.0;
                    for c in 0..3 {
                        force[c] += force_factor * q * im * m[c];
                    }
                }
            }
        }
    }
    COULOMB_KJ_NM_PER_MOL_E2 / (2.0 * PI * volume) * energy
}

/// The real-space Ewald sum for an orthorhombic box (edges in nm): every pair and periodic image
/// (the self-images of an atom included) closer than `cutoff_nm`, which may exceed half the box.
/// Adds the forces and returns `E_real`.
pub fn real_space_sum(
    box_nm: [f64; 3],
    positions_nm: &[[f64; 3]],
    charges_e: &[f64],
    alpha_per_nm: f64,
    cutoff_nm: f64,
    forces: &mut [[f64; 3]],
) -> f64 {
    let n_atoms = positions_nm.len();
    assert_eq!(charges_e.len(), n_atoms);
    assert_eq!(forces.len(), n_atoms);
    let wrapped: Vec<[f64; 3]> = positions_nm
        .iter()
        .map(|r| std::array::from_fn(|d| r[d] - (r[d] / box_nm[d]).floor() * box_nm[d]))
        .collect();
    // Wrapped displacements lie in (−L, L): images up to ⌈r_c/L⌉ + 1 boxes away can be in range.
    let reach = box_nm.map(|l| (cutoff_nm / l).ceil() as i64 + 1);
    let cutoff2 = cutoff_nm * cutoff_nm;
    let two_over_sqrt_pi = 2.0 / PI.sqrt();
    let mut energy = 0.0;
    for i in 0..n_atoms {
        for j in 0..n_atoms {
            let qq = COULOMB_KJ_NM_PER_MOL_E2 * charges_e[i] * charges_e[j];
            for sx in -reach[0]..=reach[0] {
                for sy in -reach[1]..=reach[1] {
                    for sz in -reach[2]..=reach[2] {
                        if i == j && sx == 0 && sy == 0 && sz == 0 {
                            continue;
                        }
                        let shift = [
                            sx as f64 * box_nm[0],
                            sy as f64 * box_nm[1],
                            sz as f64 * box_nm[2],
                        ];
                        let d: [f64; 3] =
                            std::array::from_fn(|c| wrapped[i][c] - wrapped[j][c] + shift[c]);
                        let r2 = dot(d, d);
                        if r2 >= cutoff2 {
                            continue;
                        }
                        let r = r2.sqrt();
                        let alpha_r = alpha_per_nm * r;
                        let erfc = libm::erfc(alpha_r);
                        energy += 0.5 * qq * erfc / r;
                        // −dE/dr / r for the ordered pair (i, j): the (j, i) term adds the mirror.
                        let f_over_r = qq
                            * (erfc / r
                                + two_over_sqrt_pi * alpha_per_nm * (-alpha_r * alpha_r).exp())
                            / r2;
                        for c in 0..3 {
                            forces[i][c] += f_over_r * d[c];
                        }
                    }
                }
            }
        }
    }
    energy
}

/// Reciprocal vectors `b_i` (rows, 1/nm) with `a_i · b_j = δ_ij`, and the box volume (nm³).
pub fn reciprocal_vectors(box_vectors_nm: [[f64; 3]; 3]) -> ([[f64; 3]; 3], f64) {
    let [a0, a1, a2] = box_vectors_nm;
    let volume = dot(a0, cross(a1, a2));
    let recip = [cross(a1, a2), cross(a2, a0), cross(a0, a1)].map(|v| v.map(|c| c / volume));
    (recip, volume.abs())
}

fn complex_mul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
