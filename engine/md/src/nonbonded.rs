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
//! The pair sum runs over the cluster pair list of [`crate::pairlist`] with the kernels of
//! [`crate::pair_kernels`], in f64 or in mixed precision ([`Precision`]). Forces are accumulated
//! per fixed chunk of the list into that chunk's own buffer and the buffers are summed in chunk
//! order, so the result does not depend on the number of threads.

use rayon::prelude::*;

use crate::pair_kernels::{self, ChunkForces, PairParams, SlotArrays};
use crate::pairlist::{CLUSTER_SIZE, ListChunk, NO_ATOM, PAGE_SLOTS, PairList, shift_vectors};
use crate::system::{Pair14, System};
use crate::units::COULOMB_KJ_NM_PER_MOL_E2;
use crate::vector::{Tensor3, Vec3, add, add_tensor, dot, sub};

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
    pub(crate) fn value_and_slope(self, r: f64, cutoff: f64) -> (f64, f64) {
        match self {
            // For r ≤ r_s, x = 0 gives exactly S = 1 and dS/dr = 0: no branch on r.
            Self::Potential { switch_nm } => {
                let width = cutoff - switch_nm;
                let x = (r - switch_nm).max(0.0) / width;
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

/// Arithmetic of the cutoff pair sum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// Everything in f64 with libm's erfc: matches OpenMM's Reference platform (1e-8 kJ/mol on
    /// the FS bilayer). The default.
    #[default]
    Double,
    /// Pair arithmetic in f32 (positions relative to cluster origins, a rational fit of the
    /// Ewald force, a polynomial erfc for the energy) in 8-lane SIMD, with energies, forces and virial accumulated in f64: OpenMM's CPU-platform
    /// trade, ~10× faster. On the FS bilayer it differs from `Double` by ~0.05 kJ/mol in the
    /// real-space Coulomb energy (of 4e5) and by < 1e-5 × the force RMS in any force.
    Mixed,
}

/// The code path of the mixed-precision kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MixedKernel {
    /// AVX2 + FMA intrinsics, 8 lanes (x86-64, detected at run time).
    Avx2Fma,
    /// Plain Rust, any target; the same arithmetic up to rounding.
    Portable,
}

impl MixedKernel {
    /// The fastest path this CPU runs.
    pub fn detect() -> Self {
        if pair_kernels::avx2_available() {
            Self::Avx2Fma
        } else {
            Self::Portable
        }
    }
}

/// Number of fixed force blocks of the double-precision sum: the parallel grain, independent of
/// the thread count.
const FORCE_BLOCKS: usize = 16;

/// One block's private force buffer and partial sums.
#[derive(Clone)]
struct BlockScratch {
    forces: Vec<Vec3>,
    energies: PairEnergies,
    virial: [[f64; 3]; 3],
}

/// The minimum-image displacement d − L round(d/L) of [`crate::pairlist::minimum_image`], with
/// the same result for every pair closer than half a box edge and no call to `round` (a libm
/// call on baseline x86-64): round(x) as (x + 1.5·2⁵²) − 1.5·2⁵², exact for |x| < 2⁵¹; d/L as
/// d · (1/L), which can move the rounding only where d/L is within an ulp of k + ½, far beyond
/// the cutoff.
#[inline(always)]
pub(crate) fn nearest_image(d: Vec3, box_nm: Vec3, inverse_box: Vec3) -> Vec3 {
    const ROUND: f64 = 6_755_399_441_055_744.0;
    std::array::from_fn(|a| d[a] - box_nm[a] * ((d[a] * inverse_box[a] + ROUND) - ROUND))
}

/// Energies of the cutoff pair sum, kJ/mol.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairEnergies {
    pub lennard_jones: f64,
    pub coulomb_real_space: f64,
}

/// The Lennard-Jones and real-space Coulomb sum over a cluster pair list, with its scratch
/// buffers (allocated on the first evaluation and on growth only).
///
/// Every evaluation copies positions (wrapped by the list's build images, and in f32 relative to
/// the cluster origins), scaled charges and types into slot order, runs the kernel on every chunk
/// of the list in parallel into the chunk's own f64 force buffer, and adds the buffers page by
/// page in chunk order: the result is bitwise the same on any thread count.
///
/// The virial W_ab = Σ_pairs F_a d_b (d = r_i − r_j − S, S the pair's image shift) is computed as
/// Σ_atoms F_a p_b − Σ_S F^S_a S_b, with p the wrapped positions and F^S the force on the i atoms
/// of the tiles at shift S: the kernels need no per-pair tensor.
pub struct CutoffPairs {
    pub settings: CutoffSettings,
    precision: Precision,
    kernel: MixedKernel,
    /// Double precision: one force buffer per fixed block of atoms.
    blocks: Vec<BlockScratch>,
    slots: SlotArrays,
    chunks: Vec<ChunkForces>,
    /// Total force by slot, and the virial of each force page.
    total: Vec<Vec3>,
    page_virial: Vec<Tensor3>,
    a32: Vec<f32>,
    b32: Vec<f32>,
}

impl CutoffPairs {
    /// The double-precision sum (the reference arithmetic).
    pub fn new(settings: CutoffSettings, n_atoms: usize) -> Self {
        Self::with_precision(settings, n_atoms, Precision::Double)
    }

    pub fn with_precision(settings: CutoffSettings, n_atoms: usize, precision: Precision) -> Self {
        let _ = n_atoms;
        Self {
            settings,
            precision,
            kernel: MixedKernel::detect(),
            blocks: Vec::new(),
            slots: SlotArrays::default(),
            chunks: Vec::new(),
            total: Vec::new(),
            page_virial: Vec::new(),
            a32: Vec::new(),
            b32: Vec::new(),
        }
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    pub fn set_precision(&mut self, precision: Precision) {
        self.precision = precision;
    }

    /// The code path of the mixed kernel.
    pub fn mixed_kernel(&self) -> MixedKernel {
        self.kernel
    }

    /// Chooses the mixed kernel's code path; fails for AVX2 on a CPU without it.
    pub fn set_mixed_kernel(&mut self, kernel: MixedKernel) -> Result<(), String> {
        if kernel == MixedKernel::Avx2Fma && !pair_kernels::avx2_available() {
            return Err("this CPU lacks AVX2 and FMA".into());
        }
        self.kernel = kernel;
        Ok(())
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
        self.compute_with(list, system, positions, forces, virial, true)
    }

    /// Adds forces and virial, the same bits as [`CutoffPairs::compute`], without summing the
    /// energies: the mixed kernel then skips erfc and exp (the steps between energy reports).
    pub fn compute_forces(
        &mut self,
        list: &PairList,
        system: &System,
        positions: &[Vec3],
        forces: &mut [Vec3],
        virial: &mut [[f64; 3]; 3],
    ) {
        self.compute_with(list, system, positions, forces, virial, false);
    }

    fn compute_with(
        &mut self,
        list: &PairList,
        system: &System,
        positions: &[Vec3],
        forces: &mut [Vec3],
        virial: &mut [[f64; 3]; 3],
        energies: bool,
    ) -> PairEnergies {
        if self.precision == Precision::Double {
            return self.compute_double(list, system, positions, forces, virial);
        }
        let box_nm = system.box_nm;
        let n_slots = list.n_slots();
        let list_chunks = list.chunks();
        self.refresh_slots(list, system, positions);
        self.chunks
            .resize_with(list_chunks.len(), ChunkForces::default);
        for chunk in &mut self.chunks {
            for v in [&mut chunk.fx, &mut chunk.fy, &mut chunk.fz] {
                if v.len() < n_slots {
                    v.resize(n_slots, 0.0);
                }
            }
        }
        let lj = &system.lennard_jones;
        // f32 tables with rows of 16 when the types fit (the AVX2 kernel then selects with two
        // in-register permutes instead of gathers).
        let stride32 = if lj.n_types <= 16 { 16 } else { lj.n_types };
        for (table32, table) in [
            (&mut self.a32, &lj.a_kj_nm12),
            (&mut self.b32, &lj.b_kj_nm6),
        ] {
            table32.clear();
            table32.resize(lj.n_types * stride32, 0.0);
            for (row32, row) in table32.chunks_mut(stride32).zip(table.chunks(lj.n_types)) {
                for (x32, x) in row32.iter_mut().zip(row) {
                    *x32 = *x as f32;
                }
            }
        }
        let params = PairParams {
            cutoff_nm: self.settings.cutoff_nm,
            switch: self.settings.switch,
            alpha_per_nm: self.settings.ewald_alpha_per_nm,
            shifts: shift_vectors(box_nm),
            origin: list.cluster_origin(),
            a32: &self.a32,
            b32: &self.b32,
            stride32,
            energies,
        };
        type Kernel = fn(&ListChunk, &SlotArrays, &PairParams, &mut ChunkForces);
        let kernel: Kernel = match self.kernel {
            #[cfg(target_arch = "x86_64")]
            MixedKernel::Avx2Fma => pair_kernels::mixed_chunk_avx2,
            _ => pair_kernels::mixed_chunk_portable,
        };
        let slots = &self.slots;
        self.chunks
            .par_iter_mut()
            .zip(list_chunks)
            .for_each(|(out, chunk)| kernel(chunk, slots, &params, out));
        // Sum the chunk buffers page by page, in chunk order; the virial Σ F ⊗ p per page.
        self.total.resize(n_slots, [0.0; 3]);
        let n_pages = n_slots.div_ceil(PAGE_SLOTS);
        self.page_virial.resize(n_pages, [[0.0; 3]; 3]);
        let chunks = &self.chunks;
        self.total
            .par_chunks_mut(PAGE_SLOTS)
            .zip(self.page_virial.par_iter_mut())
            .enumerate()
            .for_each(|(page, (total, w))| {
                let first = page * PAGE_SLOTS;
                total.iter_mut().for_each(|f| *f = [0.0; 3]);
                for (out, chunk) in chunks.iter().zip(list_chunks) {
                    if chunk.touches_page(page) {
                        for (s, f) in total.iter_mut().enumerate() {
                            f[0] += out.fx[first + s];
                            f[1] += out.fy[first + s];
                            f[2] += out.fz[first + s];
                        }
                    }
                }
                *w = [[0.0; 3]; 3];
                for (s, f) in total.iter().enumerate() {
                    let p = [slots.x[first + s], slots.y[first + s], slots.z[first + s]];
                    for a in 0..3 {
                        for b in 0..3 {
                            w[a][b] += f[a] * p[b];
                        }
                    }
                }
            });
        let mut w = [[0.0; 3]; 3];
        for page in &self.page_virial {
            add_tensor(&mut w, page);
        }
        let mut total = PairEnergies::default();
        for out in &self.chunks {
            total.lennard_jones += out.lennard_jones;
            total.coulomb_real_space += out.coulomb;
            for (s, f) in params.shifts.iter().zip(&out.shift_force) {
                for a in 0..3 {
                    for b in 0..3 {
                        w[a][b] -= f[a] * s[b];
                    }
                }
            }
        }
        add_tensor(virial, &w);
        for (&atom, f) in list.slot_atom().iter().zip(&self.total) {
            if atom != NO_ATOM {
                let out = &mut forces[atom as usize];
                *out = add(*out, *f);
            }
        }
        total
    }

    /// The double-precision sum over the per-atom lists, one pair at a time in their canonical
    /// order (atom blocks, partners ascending): the arithmetic of OpenMM's Reference platform,
    /// and a result that does not depend on when the list was built.
    fn compute_double(
        &mut self,
        list: &PairList,
        system: &System,
        positions: &[Vec3],
        forces: &mut [Vec3],
        virial: &mut [[f64; 3]; 3],
    ) -> PairEnergies {
        assert!(
            list.has_atom_lists(),
            "double precision needs the pair list's per-atom lists (PairList::new(true))"
        );
        let (lennard_jones, charges_e, box_nm) =
            (&system.lennard_jones, &system.charges_e[..], system.box_nm);
        let n = positions.len();
        let n_blocks = FORCE_BLOCKS.min(n.max(1));
        if self.blocks.len() != n_blocks || self.blocks[0].forces.len() != n {
            let scratch = BlockScratch {
                forces: vec![[0.0; 3]; n],
                energies: PairEnergies::default(),
                virial: [[0.0; 3]; 3],
            };
            self.blocks = vec![scratch; n_blocks];
        }
        let block = n.div_ceil(n_blocks).max(1);
        let settings = self.settings;
        let rc2 = settings.cutoff_nm * settings.cutoff_nm;
        let two_alpha_over_sqrt_pi =
            2.0 * settings.ewald_alpha_per_nm / std::f64::consts::PI.sqrt();
        let inverse_box = box_nm.map(|edge| 1.0 / edge);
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
                        let d = nearest_image(sub(pi, positions[j]), box_nm, inverse_box);
                        let r2 = dot(d, d);
                        if r2 >= rc2 {
                            continue;
                        }
                        let pair = cutoff_pair(
                            lennard_jones.pair(i, j),
                            qi * charges_e[j],
                            r2,
                            &settings,
                            two_alpha_over_sqrt_pi,
                        );
                        energies.lennard_jones += pair.lennard_jones_energy;
                        energies.coulomb_real_space += pair.coulomb_energy;
                        // −(dE/dr)/r summed over the terms, so that F_i = (that) · d.
                        let f_over_r = pair.lennard_jones_force_over_r + pair.coulomb_force_over_r;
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

    /// Positions, scaled charges and types in slot order.
    fn refresh_slots(&mut self, list: &PairList, system: &System, positions: &[Vec3]) {
        let n_slots = list.n_slots();
        let s = &mut self.slots;
        for v in [&mut s.x, &mut s.y, &mut s.z] {
            v.resize(n_slots, 0.0);
        }
        for v in [&mut s.x32, &mut s.y32, &mut s.z32, &mut s.q32] {
            v.resize(n_slots, 0.0);
        }
        s.types.resize(n_slots, 0);
        let box_nm = system.box_nm;
        let (slot_atom, image, origin) =
            (list.slot_atom(), list.atom_image(), list.cluster_origin());
        let (charges, types) = (&system.charges_e, &system.lennard_jones.type_of_atom);
        (
            (
                s.x.par_chunks_mut(CLUSTER_SIZE),
                s.y.par_chunks_mut(CLUSTER_SIZE),
                s.z.par_chunks_mut(CLUSTER_SIZE),
            ),
            (
                s.x32.par_chunks_mut(CLUSTER_SIZE),
                s.y32.par_chunks_mut(CLUSTER_SIZE),
                s.z32.par_chunks_mut(CLUSTER_SIZE),
                s.q32.par_chunks_mut(CLUSTER_SIZE),
            ),
            s.types.par_chunks_mut(CLUSTER_SIZE),
            slot_atom.par_chunks(CLUSTER_SIZE),
            origin.par_iter(),
        )
            .into_par_iter()
            .for_each(|((x, y, z), (x32, y32, z32, q32), t, atoms, o)| {
                for b in 0..CLUSTER_SIZE {
                    let (p, charge, kind) = match atoms[b] {
                        NO_ATOM => (*o, 0.0, 0),
                        atom => {
                            let atom = atom as usize;
                            let (r, k) = (positions[atom], image[atom]);
                            let p: Vec3 = std::array::from_fn(|a| r[a] - k[a] as f64 * box_nm[a]);
                            (p, charges[atom], types[atom] as i32)
                        }
                    };
                    (x[b], y[b], z[b]) = (p[0], p[1], p[2]);
                    x32[b] = (p[0] - o[0]) as f32;
                    y32[b] = (p[1] - o[1]) as f32;
                    z32[b] = (p[2] - o[2]) as f32;
                    q32[b] = (charge * COULOMB_KJ_NM_PER_MOL_E2.sqrt()) as f32;
                    t[b] = kind;
                }
            });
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

/// One pair within the cutoff in double precision: the switched Lennard-Jones energy
/// S(r)(A/r¹² − B/r⁶) and the real-space Ewald Coulomb energy q_i q_j erfc(αr)/r, each with
/// its −(dE/dr)/r (so that F_i = that · d). The pair sum and the local pressure both use it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CutoffPair {
    pub lennard_jones_energy: f64,
    pub lennard_jones_force_over_r: f64,
    pub coulomb_energy: f64,
    pub coulomb_force_over_r: f64,
}

/// The [`CutoffPair`] of Lennard-Jones coefficients `(a, b)` and `charge_product` (q_i q_j
/// times the Coulomb constant) at squared distance `r2` < r_c².
#[inline]
pub(crate) fn cutoff_pair(
    (a, b): (f64, f64),
    charge_product: f64,
    r2: f64,
    settings: &CutoffSettings,
    two_alpha_over_sqrt_pi: f64,
) -> CutoffPair {
    let r = r2.sqrt();
    let inv_r = 1.0 / r;
    let inv_r2 = inv_r * inv_r;
    let mut pair = CutoffPair {
        lennard_jones_energy: 0.0,
        lennard_jones_force_over_r: 0.0,
        coulomb_energy: 0.0,
        coulomb_force_over_r: 0.0,
    };
    if a != 0.0 || b != 0.0 {
        (pair.lennard_jones_energy, pair.lennard_jones_force_over_r) =
            switched_lennard_jones((a, b), r, inv_r, settings);
    }
    if charge_product != 0.0 {
        let alpha = settings.ewald_alpha_per_nm;
        let erfc = libm::erfc(alpha * r);
        pair.coulomb_energy = charge_product * erfc * inv_r;
        pair.coulomb_force_over_r = charge_product
            * (erfc * inv_r + two_alpha_over_sqrt_pi * (-alpha * alpha * r2).exp())
            * inv_r2;
    }
    pair
}

/// The switched Lennard-Jones energy (a/r¹² − b/r⁶) S(r) and −(dE/dr)/r of a pair at distance
/// r < r_c with 1/r.
#[inline]
pub(crate) fn switched_lennard_jones(
    (a, b): (f64, f64),
    r: f64,
    inv_r: f64,
    settings: &CutoffSettings,
) -> (f64, f64) {
    let inv_r2 = inv_r * inv_r;
    let inv_r6 = inv_r2 * inv_r2 * inv_r2;
    let e_lj = (a * inv_r6 - b) * inv_r6;
    let de_lj = -(12.0 * a * inv_r6 - 6.0 * b) * inv_r6 * inv_r;
    let (s, ds) = settings.switch.value_and_slope(r, settings.cutoff_nm);
    (s * e_lj, 0.0 - (de_lj * s + e_lj * ds) * inv_r)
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
    exclusion_correction_with(
        exclusions,
        alpha_per_nm,
        charges_e,
        positions,
        box_nm,
        true,
        forces,
        virial,
    )
}

/// [`exclusion_correction`], its energy summed only when `energy` (0 otherwise); the forces
/// and the virial are the same bits either way.
#[allow(clippy::too_many_arguments)]
pub fn exclusion_correction_with(
    exclusions: &[[usize; 2]],
    alpha_per_nm: f64,
    charges_e: &[f64],
    positions: &[Vec3],
    box_nm: Vec3,
    energy: bool,
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> f64 {
    let alpha2 = alpha_per_nm * alpha_per_nm;
    let alpha3 = alpha2 * alpha_per_nm;
    let inverse_box = box_nm.map(|edge| 1.0 / edge);
    // The force per pair in parallel; the sums in the order of `exclusions` (the same bits on
    // any number of threads).
    let pairs = crate::ordered_map::map_in_order(exclusions, |&[i, j]| {
        let qq = COULOMB_KJ_NM_PER_MOL_E2 * charges_e[i] * charges_e[j];
        if qq == 0.0 {
            return None;
        }
        // Excluded pairs are bonded neighbours, far closer than half a box edge: the same bits
        // as `minimum_image`.
        let d = nearest_image(sub(positions[i], positions[j]), box_nm, inverse_box);
        let r2 = dot(d, d);
        // E = −qq erf(αr)/r, so −(dE/dr)/r = −qq α³ h(αr) (see `ewald_h`).
        let f_over_r = -qq * alpha3 * ewald_h(alpha2 * r2);
        let pair_energy = if energy {
            let r = r2.sqrt();
            qq * libm::erf(alpha_per_nm * r) / r
        } else {
            0.0
        };
        Some((pair_energy, d, f_over_r))
    });
    let mut total = 0.0;
    for (&[i, j], pair) in exclusions.iter().zip(pairs) {
        if let Some((pair_energy, d, f_over_r)) = pair {
            total -= pair_energy;
            add_pair(i, j, d, f_over_r, forces, virial);
        }
    }
    total
}

/// Largest z² of [`ewald_h`]'s power series (z ≈ 1.41; at α = 2.9 /nm, r ≈ 0.49 nm, beyond
/// every bonded exclusion).
const EWALD_H_SERIES_MAX_W: f64 = 2.0;
/// Terms of [`ewald_h`]'s power series: the first omitted one is below 2e-17 of h on
/// w ≤ [`EWALD_H_SERIES_MAX_W`].
const EWALD_H_SERIES_TERMS: usize = 24;

/// h(z) = (erf z − (2/√π) z e^(−z²))/z³ at w = z², in double precision: with z = αr,
/// d/dr[erf(αr)/r] = −α³ r h(αr). For w ≤ [`EWALD_H_SERIES_MAX_W`] (every bonded pair) its
/// power series h = (2/√π) Σ_{n≥1} (−w)^(n−1) 2n/(n! (2n+1)) (from the series of erf and of
/// z e^(−z²)), which needs no square root, erf or exp; beyond, the closed form.
pub fn ewald_h(w: f64) -> f64 {
    const COEFFICIENTS: [f64; EWALD_H_SERIES_TERMS] = {
        let mut c = [0.0; EWALD_H_SERIES_TERMS];
        let mut factorial = 1.0;
        let mut n = 1;
        while n <= EWALD_H_SERIES_TERMS {
            factorial *= n as f64;
            let sign = if n % 2 == 1 { 1.0 } else { -1.0 };
            c[n - 1] = sign * (2 * n) as f64 / (factorial * (2 * n + 1) as f64);
            n += 1;
        }
        c
    };
    if w <= EWALD_H_SERIES_MAX_W {
        let sum = COEFFICIENTS.iter().rev().fold(0.0, |acc, &c| acc * w + c);
        sum * std::f64::consts::FRAC_2_SQRT_PI
    } else {
        let z = w.sqrt();
        (libm::erf(z) - std::f64::consts::FRAC_2_SQRT_PI * z * (-w).exp()) / (w * z)
    }
}

/// Energies of the 1-4 pairs, kJ/mol.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pair14Energies {
    pub coulomb: f64,
    pub lennard_jones: f64,
}

/// The 1-4 pairs in full (no cutoff, no switch), each at the nearest image of its displacement
/// in the box `box_nm`, as the bonds it spans ([`crate::bonded::harmonic_bonds`]); for a whole
/// molecule that is the displacement itself.
pub fn pairs14(
    pairs: &[Pair14],
    positions: &[Vec3],
    box_nm: Vec3,
    forces: &mut [Vec3],
    virial: &mut [[f64; 3]; 3],
) -> Pair14Energies {
    let inverse_box = box_nm.map(|l| 1.0 / l);
    let mut energies = Pair14Energies::default();
    for pair in pairs {
        let [i, j] = pair.atoms;
        let d = nearest_image(sub(positions[i], positions[j]), box_nm, inverse_box);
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
