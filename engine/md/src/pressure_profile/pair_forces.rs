//! The forces of the profile's cutoff pairs, one atom's partners at a time in structure of
//! arrays: the Lennard-Jones part with the engine's switch, the real-space Coulomb part from
//! the [`EwaldForceTable`], both as −(dE/dr)/r (F_i = that · d) and zero beyond the cutoff.
//! The formulas are those of the engine's f64 pair sum (`nonbonded::cutoff_pair`), in f64; the
//! AVX2 + FMA path evaluates four pairs per vector instruction, with fused multiply–adds, the
//! switch's 1/(r_c − r_s) as a product and 1/r and 1/d_z from one division (so its last bits
//! may differ from the portable path's).

use super::ewald_table::EwaldForceTable;
use super::slabs::SHORT_NM;
use crate::nonbonded::{CutoffSettings, LennardJonesSwitch, nearest_image, switched_lennard_jones};
use crate::system::System;
use crate::vector::{Vec3, dot, sub};

/// Partners of one atom per batch.
pub const PARTNERS: usize = 64;

/// What the pair forces read, per atom in structure of arrays (copied once per profile).
pub struct PairInputs {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    charges_e: Vec<f64>,
    types: Vec<i32>,
    n_types: usize,
    lj_a: Vec<f64>,
    lj_b: Vec<f64>,
    box_nm: Vec3,
    inverse_box: Vec3,
}

impl PairInputs {
    pub fn new(system: &System, positions: &[Vec3]) -> Self {
        let table = &system.lennard_jones;
        // The vectorised loads index these by atom without bounds checks.
        assert!(
            system.charges_e.len() == positions.len()
                && table.type_of_atom.len() == positions.len()
                && table.a_kj_nm12.len() == table.n_types * table.n_types
                && table.b_kj_nm6.len() == table.n_types * table.n_types,
            "per-atom arrays of different lengths"
        );
        Self {
            x: positions.iter().map(|p| p[0]).collect(),
            y: positions.iter().map(|p| p[1]).collect(),
            z: positions.iter().map(|p| p[2]).collect(),
            charges_e: system.charges_e.clone(),
            types: table.type_of_atom.iter().map(|&t| i32::from(t)).collect(),
            n_types: table.n_types,
            lj_a: table.a_kj_nm12.clone(),
            lj_b: table.b_kj_nm6.clone(),
            box_nm: system.box_nm,
            inverse_box: system.box_nm.map(|l| 1.0 / l),
        }
    }
}

impl PairInputs {
    /// The z of atom i, nm.
    pub fn z_nm(&self, i: usize) -> f64 {
        self.z[i]
    }
}

/// One atom's partners, structure of arrays: their minimum-image separations d = r_i − r_j
/// and forces over r, zero beyond the cutoff.
pub struct Partners {
    pub len: usize,
    pub d: [[f64; PARTNERS]; 3],
    pub lj_force_over_r: [f64; PARTNERS],
    pub coulomb_force_over_r: [f64; PARTNERS],
    /// The same over d_z (over 1 where |d_z| < [`SHORT_NM`]): the pair tensor per unit length
    /// of its segment is these times d_x², d_y², d_z².
    pub lj_per_dz: [f64; PARTNERS],
    pub coulomb_per_dz: [f64; PARTNERS],
}

impl Partners {
    pub fn new() -> Box<Self> {
        Box::new(Self {
            len: 0,
            d: [[0.0; PARTNERS]; 3],
            lj_force_over_r: [0.0; PARTNERS],
            coulomb_force_over_r: [0.0; PARTNERS],
            lj_per_dz: [0.0; PARTNERS],
            coulomb_per_dz: [0.0; PARTNERS],
        })
    }

    /// Loads the partners `js` (at most [`PARTNERS`]) of atom `i` and computes their forces.
    pub fn load(
        &mut self,
        i: usize,
        js: &[u32],
        inputs: &PairInputs,
        cutoff: &CutoffSettings,
        ewald: &EwaldForceTable,
    ) {
        assert!(js.len() <= PARTNERS && i < inputs.x.len());
        self.len = js.len();
        #[cfg(target_arch = "x86_64")]
        if crate::pair_kernels::avx2_available() {
            assert!(js.iter().all(|&j| (j as usize) < inputs.x.len()));
            // SAFETY: AVX2 and FMA were detected; every atom index is inside the arrays.
            unsafe {
                match cutoff.switch {
                    LennardJonesSwitch::Potential { .. } => {
                        avx2::load::<POTENTIAL>(self, i, js, inputs, cutoff, ewald)
                    }
                    LennardJonesSwitch::Namd { .. } => {
                        avx2::load::<NAMD>(self, i, js, inputs, cutoff, ewald)
                    }
                    LennardJonesSwitch::None => {
                        avx2::load::<NONE>(self, i, js, inputs, cutoff, ewald)
                    }
                }
            }
            return;
        }
        self.load_portable(i, js, inputs, cutoff, ewald);
    }

    fn load_portable(
        &mut self,
        i: usize,
        js: &[u32],
        inputs: &PairInputs,
        cutoff: &CutoffSettings,
        ewald: &EwaldForceTable,
    ) {
        let rc2 = cutoff.cutoff_nm * cutoff.cutoff_nm;
        let position = |a: usize| [inputs.x[a], inputs.y[a], inputs.z[a]];
        for (k, &j) in js.iter().enumerate() {
            let j = j as usize;
            let d = nearest_image(
                sub(position(i), position(j)),
                inputs.box_nm,
                inputs.inverse_box,
            );
            for (column, x) in self.d.iter_mut().zip(d) {
                column[k] = x;
            }
            let type_pair = inputs.types[i] as usize * inputs.n_types + inputs.types[j] as usize;
            let (a, b) = (inputs.lj_a[type_pair], inputs.lj_b[type_pair]);
            let r2 = dot(d, d);
            // Pairs of the list's buffer beyond the cutoff are computed at r_c and dropped.
            let inside = r2 < rc2;
            let inv_r = 1.0 / r2.min(rc2).sqrt();
            let r = r2.min(rc2) * inv_r;
            let lj = switched_lennard_jones((a, b), r, inv_r, cutoff).1;
            let qq = inputs.charges_e[i] * inputs.charges_e[j];
            let coulomb = ewald.force_over_r(qq, r, inv_r);
            let (lj, coulomb) = if inside { (lj, coulomb) } else { (0.0, 0.0) };
            let inverse_dz = 1.0 / if d[2].abs() < SHORT_NM { 1.0 } else { d[2] };
            self.lj_force_over_r[k] = lj;
            self.coulomb_force_over_r[k] = coulomb;
            self.lj_per_dz[k] = lj * inverse_dz;
            self.coulomb_per_dz[k] = coulomb * inverse_dz;
        }
    }
}

const NONE: u8 = 0;
const POTENTIAL: u8 = 1;
const NAMD: u8 = 2;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{NAMD, NONE, POTENTIAL, PairInputs, Partners, SHORT_NM};
    use crate::nonbonded::{CutoffSettings, LennardJonesSwitch};
    use crate::pressure_profile::ewald_table::EwaldForceTable;
    use crate::units::COULOMB_KJ_NM_PER_MOL_E2;

    /// [`Partners::load_portable`], four pairs at a time.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn load<const SWITCH: u8>(
        p: &mut Partners,
        i: usize,
        js: &[u32],
        inputs: &PairInputs,
        cutoff: &CutoffSettings,
        ewald: &EwaldForceTable,
    ) {
        let rc = cutoff.cutoff_nm;
        let switch_nm = match cutoff.switch {
            LennardJonesSwitch::Potential { switch_nm }
            | LennardJonesSwitch::Namd { switch_nm } => switch_nm,
            LennardJonesSwitch::None => rc,
        };
        let v = _mm256_set1_pd;
        let (rc2, rs, inv_width) = (v(rc * rc), v(switch_nm), v(1.0 / (rc - switch_nm)));
        let (rs2, namd_inv_den) = (
            v(switch_nm * switch_nm),
            v(1.0 / (rc * rc - switch_nm * switch_nm).powi(3)),
        );
        let (zero, one) = (_mm256_setzero_pd(), v(1.0));
        let (inv_spacing, coefficients) = ewald.raw();
        let coulomb_constant = v(COULOMB_KJ_NM_PER_MOL_E2);
        let (xi, yi, zi) = (v(inputs.x[i]), v(inputs.y[i]), v(inputs.z[i]));
        let (lx, ly, lz) = (
            v(inputs.box_nm[0]),
            v(inputs.box_nm[1]),
            v(inputs.box_nm[2]),
        );
        let (ix, iy, iz) = (
            v(inputs.inverse_box[0]),
            v(inputs.inverse_box[1]),
            v(inputs.inverse_box[2]),
        );
        let qi = v(inputs.charges_e[i]);
        let type_row = _mm_set1_epi32(inputs.types[i] * inputs.n_types as i32);
        let lanes = _mm256_setr_epi64x(0, 1, 2, 3);
        // The minimum image of r_i − r_j (nonbonded::nearest_image: the same rounding, half to
        // even).
        let image = |d: __m256d, l: __m256d, inverse: __m256d| {
            _mm256_fnmadd_pd(
                l,
                _mm256_round_pd::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
                    _mm256_mul_pd(d, inverse),
                ),
                d,
            )
        };
        unsafe {
            for k in (0..js.len()).step_by(4) {
                // Lanes past the end repeat atom i and are masked out.
                let valid = _mm256_castsi256_pd(_mm256_cmpgt_epi64(
                    _mm256_set1_epi64x((js.len() - k) as i64),
                    lanes,
                ));
                let j = |lane: usize| js.get(k + lane).map_or(i as i32, |&j| j as i32);
                let index = _mm_setr_epi32(j(0), j(1), j(2), j(3));
                let dx = image(
                    _mm256_sub_pd(xi, _mm256_i32gather_pd::<8>(inputs.x.as_ptr(), index)),
                    lx,
                    ix,
                );
                let dy = image(
                    _mm256_sub_pd(yi, _mm256_i32gather_pd::<8>(inputs.y.as_ptr(), index)),
                    ly,
                    iy,
                );
                let dz = image(
                    _mm256_sub_pd(zi, _mm256_i32gather_pd::<8>(inputs.z.as_ptr(), index)),
                    lz,
                    iz,
                );
                _mm256_storeu_pd(p.d[0].as_mut_ptr().add(k), dx);
                _mm256_storeu_pd(p.d[1].as_mut_ptr().add(k), dy);
                _mm256_storeu_pd(p.d[2].as_mut_ptr().add(k), dz);
                let type_pair = _mm_add_epi32(
                    type_row,
                    _mm_i32gather_epi32::<4>(inputs.types.as_ptr(), index),
                );
                let a = _mm256_i32gather_pd::<8>(inputs.lj_a.as_ptr(), type_pair);
                let b = _mm256_i32gather_pd::<8>(inputs.lj_b.as_ptr(), type_pair);
                let qq = _mm256_mul_pd(
                    qi,
                    _mm256_i32gather_pd::<8>(inputs.charges_e.as_ptr(), index),
                );
                let r2 = _mm256_fmadd_pd(dx, dx, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dz, dz)));
                let inside = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, rc2), valid);
                let r = _mm256_sqrt_pd(_mm256_min_pd(r2, rc2));
                // One division for 1/r and 1/d_z: 1/(r d_z).
                let short = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(v(-0.0), dz), v(SHORT_NM));
                let dz_safe = _mm256_blendv_pd(dz, one, short);
                let inverse = _mm256_div_pd(one, _mm256_mul_pd(r, dz_safe));
                let inv_r = _mm256_mul_pd(inverse, dz_safe);
                let inverse_dz = _mm256_mul_pd(inverse, r);
                // Lennard-Jones (nonbonded::switched_lennard_jones).
                let inv_r2 = _mm256_mul_pd(inv_r, inv_r);
                let inv_r6 = _mm256_mul_pd(_mm256_mul_pd(inv_r2, inv_r2), inv_r2);
                let e = _mm256_mul_pd(_mm256_fmsub_pd(a, inv_r6, b), inv_r6);
                let de = _mm256_mul_pd(
                    _mm256_mul_pd(
                        _mm256_fmsub_pd(
                            _mm256_mul_pd(v(12.0), a),
                            inv_r6,
                            _mm256_mul_pd(v(6.0), b),
                        ),
                        inv_r6,
                    ),
                    inv_r,
                );
                // de above is +(12 a/r¹² − 6 b/r⁶)/r = −dE/dr.
                let (s, ds) = match SWITCH {
                    POTENTIAL => {
                        let x = _mm256_mul_pd(_mm256_max_pd(_mm256_sub_pd(r, rs), zero), inv_width);
                        let x2 = _mm256_mul_pd(x, x);
                        let poly =
                            _mm256_fmadd_pd(x, _mm256_fnmadd_pd(v(6.0), x, v(15.0)), v(-10.0));
                        let s = _mm256_fmadd_pd(_mm256_mul_pd(x2, x), poly, one);
                        let slope =
                            _mm256_fmadd_pd(x, _mm256_fnmadd_pd(v(30.0), x, v(60.0)), v(-30.0));
                        (s, _mm256_mul_pd(_mm256_mul_pd(x2, slope), inv_width))
                    }
                    NAMD => {
                        let r2s = _mm256_mul_pd(r, r);
                        let gap = _mm256_sub_pd(rc2, r2s);
                        let s = _mm256_mul_pd(
                            _mm256_mul_pd(
                                _mm256_mul_pd(gap, gap),
                                _mm256_fmadd_pd(v(2.0), r2s, _mm256_fnmadd_pd(v(3.0), rs2, rc2)),
                            ),
                            namd_inv_den,
                        );
                        let ds = _mm256_mul_pd(
                            _mm256_mul_pd(
                                _mm256_mul_pd(v(12.0), r),
                                _mm256_mul_pd(gap, _mm256_sub_pd(rs2, r2s)),
                            ),
                            namd_inv_den,
                        );
                        let switched = _mm256_cmp_pd::<_CMP_GT_OQ>(r, rs);
                        (
                            _mm256_blendv_pd(one, s, switched),
                            _mm256_blendv_pd(zero, ds, switched),
                        )
                    }
                    _ => {
                        debug_assert_eq!(SWITCH, NONE);
                        (one, zero)
                    }
                };
                // −(dE/dr · S + E · dS/dr)/r with −dE/dr = de.
                let lj = _mm256_mul_pd(_mm256_fmsub_pd(de, s, _mm256_mul_pd(e, ds)), inv_r);
                // Coulomb (EwaldForceTable::force_over_r).
                let x = _mm256_mul_pd(r, v(inv_spacing));
                let interval = _mm256_cvttpd_epi32(x);
                let t = _mm256_sub_pd(x, _mm256_cvtepi32_pd(interval));
                let index = _mm_slli_epi32::<2>(interval);
                let base = coefficients.as_ptr() as *const f64;
                let a0 = _mm256_i32gather_pd::<8>(base, index);
                let a1 = _mm256_i32gather_pd::<8>(base.add(1), index);
                let a2 = _mm256_i32gather_pd::<8>(base.add(2), index);
                let a3 = _mm256_i32gather_pd::<8>(base.add(3), index);
                let h = _mm256_fmadd_pd(_mm256_fmadd_pd(_mm256_fmadd_pd(a3, t, a2), t, a1), t, a0);
                let inv_r3 = _mm256_mul_pd(inv_r2, inv_r);
                let coulomb = _mm256_mul_pd(
                    _mm256_mul_pd(_mm256_mul_pd(coulomb_constant, qq), h),
                    inv_r3,
                );
                let (lj, coulomb) = (_mm256_and_pd(lj, inside), _mm256_and_pd(coulomb, inside));
                _mm256_storeu_pd(p.lj_force_over_r.as_mut_ptr().add(k), lj);
                _mm256_storeu_pd(p.coulomb_force_over_r.as_mut_ptr().add(k), coulomb);
                _mm256_storeu_pd(
                    p.lj_per_dz.as_mut_ptr().add(k),
                    _mm256_mul_pd(lj, inverse_dz),
                );
                _mm256_storeu_pd(
                    p.coulomb_per_dz.as_mut_ptr().add(k),
                    _mm256_mul_pd(coulomb, inverse_dz),
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 path gives the portable path's separations exactly and its forces to 1e-13
    /// relative, for every switch, at pairs inside, at and beyond the cutoff, across the box
    /// edge, in a batch that is not a multiple of four.
    #[test]
    fn the_vector_forces_match_the_portable_ones() {
        if !crate::pair_kernels::avx2_available() {
            return;
        }
        let n: usize = 38;
        let box_nm = [3.1, 3.3, 3.5];
        let mut inputs = PairInputs {
            x: vec![0.05],
            y: vec![3.2],
            z: vec![1.0],
            charges_e: vec![-0.834],
            types: vec![1],
            n_types: 3,
            lj_a: (0..9).map(|t| 1e-6 * (1.0 + t as f64)).collect(),
            lj_b: (0..9).map(|t| 2e-3 * (1.0 + 0.1 * t as f64)).collect(),
            box_nm,
            inverse_box: box_nm.map(|l| 1.0 / l),
        };
        for k in 1..n {
            let r = 0.09 + 1.25 * (k - 1) as f64 / (n - 2) as f64;
            let (c, s) = (k as f64).sin_cos();
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            inputs.x.push(0.05 - r * c * 0.6);
            inputs.y.push(3.2 - r * s * 0.6 - 3.3 * (k % 3) as f64);
            inputs.z.push(1.0 - sign * r * 0.8);
            inputs.charges_e.push(0.4 - 0.02 * k as f64);
            inputs.types.push((k % 3) as i32);
        }
        let js: Vec<u32> = (1..n as u32).collect();
        for switch in [
            LennardJonesSwitch::Potential { switch_nm: 1.0 },
            LennardJonesSwitch::Namd { switch_nm: 1.0 },
            LennardJonesSwitch::None,
        ] {
            let cutoff = CutoffSettings {
                cutoff_nm: 1.2,
                switch,
                ewald_alpha_per_nm: 3.12,
            };
            let ewald = EwaldForceTable::new(3.12, 1.2);
            let mut vector = Partners::new();
            vector.load(0, &js, &inputs, &cutoff, &ewald);
            let mut portable = Partners::new();
            portable.len = js.len();
            portable.load_portable(0, &js, &inputs, &cutoff, &ewald);
            for k in 0..js.len() {
                for a in 0..3 {
                    assert_eq!(vector.d[a][k], portable.d[a][k], "pair {k}");
                }
                for (v, p) in [
                    (vector.lj_force_over_r[k], portable.lj_force_over_r[k]),
                    (
                        vector.coulomb_force_over_r[k],
                        portable.coulomb_force_over_r[k],
                    ),
                    (vector.lj_per_dz[k], portable.lj_per_dz[k]),
                    (vector.coulomb_per_dz[k], portable.coulomb_per_dz[k]),
                ] {
                    assert!(
                        (v - p).abs() <= 1e-13 * p.abs().max(1e-300),
                        "{switch:?} pair {k}: {v} against {p}"
                    );
                }
            }
            assert_eq!(
                vector.lj_force_over_r[js.len() - 1],
                0.0,
                "beyond the cutoff"
            );
            assert!(vector.coulomb_force_over_r[0] != 0.0);
        }
    }
}
