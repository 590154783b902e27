//! Cutoff nonbonded terms: Lennard-Jones with a switch, real-space Ewald Coulomb, the excluded-pair
//! correction and the 1-4 pairs.
//!
//! For a pair in the list with r < r_c:
//! - Lennard-Jones E = S(r) (A/r¹² − B/r⁶), with S the switch of [`LennardJonesSwitch`];
//! - Coulomb E = C q_i q_j erfc(α r)/r (C = 138.935456 kJ·nm/mol/e²), truncated at r_c, no shift.
//!
//! For every excluded pair, whatever its distance: E = −C q_i q_j erf(α r)/r, which removes the
//! pair's share of the reciprocal sum. For every 1-4 pair: E = C q_i q_j / r + 4ε((σ/r)¹² − (σ/r)⁶),
//! in full. This is OpenMM's bookkeeping (../shared/reference/README.md): its `coulomb_direct` is the
//! real-space sum + the exclusion correction + the 1-4 Coulomb.
//!
//! Forces are accumulated per fixed block of atoms into that block's own buffer and the buffers are
//! summed in block order, so the result does not depend on the number of threads.

use rayon::prelude::*;

use crate::pairlist::{PairList, minimum_image};
use crate::system::{Pair14, System};
use crate::units::COULOMB_KJ_NM_PER_MOL_E2;
use crate::vector::{Vec3, add, add_tensor, dot, sub};

/// How the Lennard-Jones energy goes to zero between the switch distance r_s and the cutoff r_c.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LennardJonesSwitch {
    /// OpenMM's potential switch: S = 1 − 10x³ + 15x⁴ − 6x⁵, x = (r − r_s)/(r_c − r_s).
    Potential { switch_nm: f64 },
    /// NAMD/CHARMM's switch in r²: S = (r_c² − r²)² (r_c² + 2r² − 3r_s²)/(r_c² − r_s²)³.
    Namd { switch_nm: f64 },
    /// Plain truncation at r_c.
    None,
}

impl LennardJonesSwitch {
    /// (S, dS/dr) at r.
    #[inline]
    fn value_and_slope(self, r: f64, cutoff: f64) -> (f64, f64) {
        match self {
            Self::Potential { switch_nm } if r > switch_nm => {
                let width = cutoff - switch_nm;
                let x = (r - switch_nm) / width;
                let x2 = x * x;
                let s = 1.0 + x2 * x * (-10.0 + x * (15.0 - 6.0 * x));
                let ds = x2 * (-30.0 + x * (60.0 - 30.0 * x)) / width;
                (s, ds)
            }
            Self::Namd { switch_nm } if r > switch_nm => {
                let rc2 = cutoff * cutoff;
                let rs2 = switch_nm * switch_nm;
                let r2 = r * r;
                let denominator = (rc2 - rs2).powi(3);
                let s = (rc2 - r2).powi(2) * (rc2 + 2.0 * r2 - 3.0 * rs2) / denominator;
                let ds = 12.0 * r * (rc2 - r2) * (rs2 - r2) / denominator;
                (s, ds)
            }
            _ => (1.0, 0.0),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutoffSettings {
    pub cutoff_nm: f64,
    pub switch: LennardJonesSwitch,
    /// Ewald splitting parameter α, 1/nm.
    pub ewald_alpha_per_nm: f64,
}

/// Energies of the cutoff pair sum, kJ/mol.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairEnergies {
    pub lennard_jones: f64,
    pub coulomb_real_space: f64,
}

/// Number of fixed force blocks: the parallel grain, independent of the thread count.
const FORCE_BLOCKS: usize = 16;

/// One block's private force buffer and partial sums.
#[derive(Clone)]
struct BlockScratch {
    forces: Vec<Vec3>,
    energies: PairEnergies,
    virial: [[f64; 3]; 3],
}

/// The Lennard-Jones and real-space Coulomb sum over a pair list, with its scratch buffers
/// (allocated once: nothing is allocated per evaluation).
pub struct CutoffPairs {
    pub settings: CutoffSettings,
    blocks: Vec<BlockScratch>,
}

impl CutoffPairs {
    pub fn new(settings: CutoffSettings, n_atoms: usize) -> Self {
        let scratch = BlockScratch {
            forces: vec![[0.0; 3]; n_atoms],
            energies: PairEnergies::default(),
            virial: [[0.0; 3]; 3],
        };
        Self {
            settings,
            blocks: vec![scratch; FORCE_BLOCKS.min(n_atoms.max(1))],
        }
    }

    /// Adds forces and virial, returns the energies.
    pub fn compute(
        &mut self,
        list: &PairList,
        system: &System,
        positions: &[Vec3],
        forces: &mut [Vec3],
        virial: &mut [[f64; 3]; 3],
    ) -> PairEnergies {
        let (lennard_jones, charges_e, box_nm) =
            (&system.lennard_jones, &system.charges_e[..], system.box_nm);
        let n = positions.len();
        let block = n.div_ceil(self.blocks.len()).max(1);
        let settings = self.settings;
        let rc2 = settings.cutoff_nm * settings.cutoff_nm;
        let alpha = settings.ewald_alpha_per_nm;
        let two_alpha_over_sqrt_pi = 2.0 * alpha / std::f64::consts::PI.sqrt();
        self.blocks
            .par_iter_mut()
            .enumerate()
            .for_each(|(b, scratch)| {
                scratch.forces.iter_mut().for_each(|f| *f = [0.0; 3]);
                let f = &mut scratch.forces;
                let mut energies = PairEnergies::default();
                let mut w = [[0.0; 3]; 3];
                for i in (b * block).min(n)..((b + 1) * block).min(n) {
                    let qi = charges_e[i] * COULOMB_KJ_NM_PER_MOL_E2;
                    let pi = positions[i];
                    let mut fi = [0.0; 3];
                    for &j in &list.partners[list.start[i]..list.start[i + 1]] {
                        let j = j as usize;
                        let d = minimum_image(sub(pi, positions[j]), box_nm);
                        let r2 = dot(d, d);
                        if r2 >= rc2 {
                            continue;
                        }
                        let r = r2.sqrt();
                        let inv_r = 1.0 / r;
                        let inv_r2 = inv_r * inv_r;
                        // −(dE/dr)/r summed over the terms, so that F_i = (that) · d.
                        let mut f_over_r = 0.0;
                        let (a, bcoef) = lennard_jones.pair(i, j);
                        if a != 0.0 || bcoef != 0.0 {
                            let inv_r6 = inv_r2 * inv_r2 * inv_r2;
                            let e_lj = (a * inv_r6 - bcoef) * inv_r6;
                            let de_lj = -(12.0 * a * inv_r6 - 6.0 * bcoef) * inv_r6 * inv_r;
                            let (s, ds) = settings.switch.value_and_slope(r, settings.cutoff_nm);
                            energies.lennard_jones += s * e_lj;
                            f_over_r -= (de_lj * s + e_lj * ds) * inv_r;
                        }
                        let qq = qi * charges_e[j];
                        if qq != 0.0 {
                            let erfc = libm::erfc(alpha * r);
                            energies.coulomb_real_space += qq * erfc * inv_r;
                            f_over_r += qq
                                * (erfc * inv_r
                                    + two_alpha_over_sqrt_pi * (-alpha * alpha * r2).exp())
                                * inv_r2;
                        }
                        for a in 0..3 {
                            let fa = f_over_r * d[a];
                            fi[a] += fa;
                            f[j][a] -= fa;
                            for c in 0..3 {
                                w[a][c] += fa * d[c];
                            }
                        }
                    }
                    for a in 0..3 {
                        f[i][a] += fi[a];
                    }
                }
                scratch.energies = energies;
                scratch.virial = w;
            });
        let mut total = PairEnergies::default();
        for scratch in &self.blocks {
            total.lennard_jones += scratch.energies.lennard_jones;
            total.coulomb_real_space += scratch.energies.coulomb_real_space;
            add_tensor(virial, &scratch.virial);
        }
        let blocks = &self.blocks;
        forces.par_iter_mut().enumerate().for_each(|(i, out)| {
            for scratch in blocks {
                *out = add(*out, scratch.forces[i]);
            }
        });
        total
    }
}

/// Adds a pair force F_i = `f_over_r` · d (d = r_i − r_j) and its virial.
#[inline]
fn add_pair(
    i: usize,
    j: usize,
    d: Vec3,
    f_over_r: f64,
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) {
    for a in 0..3 {
        let fa = f_over_r * d[a];
        forces[i][a] += fa;
        forces[j][a] -= fa;
        for c in 0..3 {
            virial[a][c] += fa * d[c];
        }
    }
}

/// The excluded-pair correction −C q_i q_j erf(α r)/r over every exclusion (minimum image).
pub fn exclusion_correction(
    exclusions: &[[usize; 2]],
    alpha_per_nm: f64,
    charges_e: &[f64],
    positions: &[Vec3],
    box_nm: Vec3,
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> f64 {
    let two_alpha_over_sqrt_pi = 2.0 * alpha_per_nm / std::f64::consts::PI.sqrt();
    let mut energy = 0.0;
    for &[i, j] in exclusions {
        let qq = COULOMB_KJ_NM_PER_MOL_E2 * charges_e[i] * charges_e[j];
        if qq == 0.0 {
            continue;
        }
        let d = minimum_image(sub(positions[i], positions[j]), box_nm);
        let r2 = dot(d, d);
        let r = r2.sqrt();
        let erf = libm::erf(alpha_per_nm * r);
        energy -= qq * erf / r;
        // d/dr[erf(αr)/r] = (2α/√π e^{−α²r²} r − erf(αr))/r².
        let de_dr = -qq
            * (two_alpha_over_sqrt_pi * (-alpha_per_nm * alpha_per_nm * r2).exp() * r - erf)
            / r2;
        add_pair(i, j, d, -de_dr / r, forces, virial);
    }
    energy
}

/// Energies of the 1-4 pairs, kJ/mol.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pair14Energies {
    pub coulomb: f64,
    pub lennard_jones: f64,
}

/// The 1-4 pairs in full (no cutoff, no switch, no periodic image).
pub fn pairs14(
    pairs: &[Pair14],
    positions: &[Vec3],
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> Pair14Energies {
    let mut energies = Pair14Energies::default();
    for pair in pairs {
        let [i, j] = pair.atoms;
        let d = sub(positions[i], positions[j]);
        let r2 = dot(d, d);
        let inv_r2 = 1.0 / r2;
        let inv_r = inv_r2.sqrt();
        let qq = COULOMB_KJ_NM_PER_MOL_E2 * pair.charge_product_e2;
        let e_coulomb = qq * inv_r;
        let s6 = (pair.sigma_nm * pair.sigma_nm * inv_r2).powi(3);
        let e_lj = 4.0 * pair.epsilon_kj_per_mol * (s6 * s6 - s6);
        energies.coulomb += e_coulomb;
        energies.lennard_jones += e_lj;
        // −dE/dr · (1/r) = (E_C + 4ε(12 s¹² − 6 s⁶)) / r².
        let f_over_r =
            (e_coulomb + 4.0 * pair.epsilon_kj_per_mol * (12.0 * s6 * s6 - 6.0 * s6)) * inv_r2;
        add_pair(i, j, d, f_over_r, forces, virial);
    }
    energies
}
