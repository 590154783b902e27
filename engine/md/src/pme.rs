//! Smooth particle-mesh Ewald (Essmann, Perera, Berkowitz, Darden, Lee & Pedersen,
//! J. Chem. Phys. 103, 8577 (1995)): the reciprocal-space part of the Ewald sum, written to be the
//! same algorithm as OpenMM's Reference platform (`ReferencePME.cpp`) so that both give the same
//! energy to ~1e-9 relative.
//!
//! # The sum
//! The Ewald sum splits the periodic Coulomb energy into a short-range real-space part
//! (`C q_i q_j erfc(α r)/r`, computed with the pair terms), a self term ([`self_energy_kj`]) and the
//! smooth reciprocal part
//!
//! ```text
//! E_recip = C/(2πV) Σ_{m≠0} exp(−π² m²/α²)/m² |S(m)|²,     S(m) = Σ_j q_j exp(2πi m·r_j),
//! ```
//!
//! with `C` = [`COULOMB_KJ_NM_PER_MOL_E2`], `V` the box volume (nm³), `α` the Ewald splitting
//! parameter (1/nm) and `m = (k_x/L_x, k_y/L_y, k_z/L_z)` the reciprocal vectors of the
//! orthorhombic box (1/nm). The `m = 0` term is left out, which for a charged system is the
//! same as adding a uniform neutralising background; the background's own energy
//! `−C π Q²/(2Vα²)` is not part of this term.
//!
//! # The mesh
//! Smooth PME replaces `exp(2πi m·r)` by its cardinal B-spline interpolation of order `p` on a
//! `K_x × K_y × K_z` grid: the charges are spread onto the grid,
//! `Q(g) = Σ_j q_j M_p(u_jx − g_x) M_p(u_jy − g_y) M_p(u_jz − g_z)` with `u_jd = K_d r_jd / L_d`
//! (fractional coordinates wrapped into `[0, 1)` first, so positions may lie anywhere), and then
//!
//! ```text
//! E_recip = ½ Σ_{k≠0} C exp(−π² m²/α²) / (π V m² B_x(k_x) B_y(k_y) B_z(k_z)) |FFT(Q)(k)|²,
//! ```
//!
//! `B_d(k) = |Σ_{j=0}^{K_d−1} M_p(j+1) exp(2πi k j/K_d)|²` being the squared B-spline moduli.
//! Following OpenMM, an atom whose grid cell is `⌊u⌋` is spread forward onto the `p` points
//! `⌊u⌋ … ⌊u⌋+p−1` (a constant translation of the grid, which changes no energy or force), and a
//! modulus below 1e-7 — `B(K/2)` for odd `p` and even `K` — is replaced by the mean of its two
//! neighbours. The forces `F_j = −∂E/∂r_j` come from the derivatives of the same B-splines
//! interpolating the convolved grid `FFT⁻¹(θ · FFT(Q))`, so they are the exact derivatives of the
//! mesh energy (not of the exact Ewald energy).
//!
//! Order `p` is 4 (cubic) or 5 (quartic; OpenMM's fixed choice); 3 to 8 are accepted. The error
//! falls roughly as `(α h)^p` for grid spacing `h`. A grid is at least `2p` points along each
//! axis; [`grid_for_spacing`] gives the smallest size not coarser than a spacing whose only prime
//! factors are 2, 3, 5 and 7 (sizes the FFT handles well).
//!
//! # Virial
//! Every term of the engine reports `virial[a][b] = −∂E/∂ε_ab` under the homogeneous deformation
//! `r → (I+ε) r`, box `→ (I+ε)` box; for pair forces it is `Σ_pairs r_ij[a] F_ij[b]` (`F_ij` the
//! force on `i` from `j`, `r_ij = r_i − r_j`), and the pressure tensor is
//! `P = (Σ m v⊗v + virial)/V`. The fractional coordinates, hence `S(m)`, do not change under the
//! deformation, only `m` and `V` do, which gives the reciprocal virial
//!
//! ```text
//! virial_ab = Σ_{k≠0} E_k (δ_ab − 2 (1 + π² m²/α²) m_a m_b / m²),
//! ```
//!
//! `E_k` being the energy of one wave vector in the mesh sum above (a symmetric tensor).
//!
//! # Implementation
//! The 3-D transform is a real-to-complex FFT along z (`realfft`) followed by complex FFTs along
//! y and x (`rustfft`), so only the half spectrum `k_z ≤ K_z/2` is stored and summed (with weight
//! 2 for the `k_z` that stand for `±k_z`). Every stage runs over independent grid planes or atoms
//! with rayon: charges are spread plane by plane (each x-plane gathers from the atoms bucketed by
//! grid cell, in a fixed order), the k-space sums are taken per `k_z` plane and added in a fixed
//! order, and force interpolation is per atom. The results are therefore bitwise the same on any
//! number of threads. All grids, plans and scratch are made once; per-atom scratch grows only when
//! the number of atoms changes.

use std::f64::consts::PI;
use std::sync::Arc;

use rayon::prelude::*;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use crate::units::COULOMB_KJ_NM_PER_MOL_E2;

type Complex64 = Complex<f64>;

/// Lowest accepted B-spline order.
pub const MIN_ORDER: usize = 3;
/// Highest accepted B-spline order.
pub const MAX_ORDER: usize = 8;

/// The Ewald splitting parameter α (1/nm) for which the real-space term has decayed to
/// `tolerance` at the cutoff: the root of `erfc(α r_c) = tolerance` (NAMD's `PMETolerance`
/// convention; OpenMM's `ewaldErrorTolerance` differs). Solved by bisection to full precision.
/// For `r_c = 1.2` nm and `tolerance = 1e-6`, α = 2.882425614399584 /nm.
///
/// # Panics
/// If `cutoff_nm` is not positive and finite or `tolerance` is not in (0, 1).
pub fn ewald_alpha_per_nm(cutoff_nm: f64, tolerance: f64) -> f64 {
    assert!(
        cutoff_nm.is_finite() && cutoff_nm > 0.0,
        "Ewald cutoff must be positive, got {cutoff_nm} nm"
    );
    assert!(
        tolerance > 0.0 && tolerance < 1.0,
        "Ewald tolerance must lie in (0, 1), got {tolerance}"
    );
    // erfc decreases monotonically from 1 at x = 0: bracket the root, then halve the bracket.
    let (mut low, mut high) = (0.0_f64, 1.0_f64);
    while libm::erfc(high) > tolerance {
        low = high;
        high *= 2.0;
    }
    loop {
        let middle = 0.5 * (low + high);
        if middle <= low || middle >= high {
            break;
        }
        if libm::erfc(middle) > tolerance {
            low = middle;
        } else {
            high = middle;
        }
    }
    0.5 * (low + high) / cutoff_nm
}

/// The PME grid for a box and a target spacing: along each axis, the smallest `n` with
/// `n ≥ L/spacing` (so the spacing is at most `spacing_nm`; a ratio within 1e-12 of an integer
/// counts as that integer) whose only prime factors are 2, 3, 5 and 7.
///
/// # Panics
/// If the box or the spacing is not positive and finite.
pub fn grid_for_spacing(box_nm: [f64; 3], spacing_nm: f64) -> [usize; 3] {
    assert!(
        spacing_nm.is_finite() && spacing_nm > 0.0,
        "PME grid spacing must be positive, got {spacing_nm} nm"
    );
    box_nm.map(|length| {
        assert!(
            length.is_finite() && length > 0.0,
            "box edges must be positive, got {length} nm"
        );
        let minimum = ((length / spacing_nm) * (1.0 - 1e-12)).ceil().max(1.0) as usize;
        (minimum..)
            .find(|&n| has_only_small_factors(n))
            .expect("some integer has only the factors 2, 3, 5, 7")
    })
}

fn has_only_small_factors(mut n: usize) -> bool {
    for factor in [2, 3, 5, 7] {
        while n.is_multiple_of(factor) {
            n /= factor;
        }
    }
    n == 1
}

/// The Ewald self energy `−C α/√π Σ q_i²` (kJ/mol), to be added once to the real-space and
/// reciprocal sums. It has no force and no virial (it depends on neither positions nor box).
pub fn self_energy_kj(charges_e: &[f64], alpha_per_nm: f64) -> f64 {
    let sum_q2: f64 = charges_e.iter().map(|q| q * q).sum();
    -COULOMB_KJ_NM_PER_MOL_E2 * alpha_per_nm / PI.sqrt() * sum_q2
}

/// Parameters of the reciprocal sum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PmeSettings {
    /// Grid points along x, y, z; each at least `2 * order`.
    pub grid: [usize; 3],
    /// B-spline interpolation order `p` (4 cubic, 5 quartic; 3..=8 accepted).
    pub order: usize,
    /// Ewald splitting parameter α, 1/nm (see [`ewald_alpha_per_nm`]).
    pub alpha_per_nm: f64,
}

/// The reciprocal part of smooth PME for an orthorhombic box: B-spline moduli, influence
/// function, FFT plans and every scratch grid, made once (see the module documentation).
pub struct ReciprocalPme {
    settings: PmeSettings,
    box_nm: [f64; 3],
    /// Reciprocal box lengths `1/L_d` (1/nm), computed as OpenMM's `invertBoxVectors` does.
    recip_per_nm: [f64; 3],
    /// Squared B-spline moduli `B_d(k)` per axis.
    moduli: [Vec<f64>; 3],
    /// Signed wave-vector components `m_d(k)` (1/nm) per axis.
    wave: [Vec<f64>; 3],
    /// `C exp(−π²m²/α²)/(π V m² B_x B_y B_z)` on the half spectrum, layout `[k_z][k_y][k_x]`;
    /// zero at `k = 0`.
    influence: Vec<f64>,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    fft_y_forward: Arc<dyn Fft<f64>>,
    fft_y_inverse: Arc<dyn Fft<f64>>,
    fft_x_forward: Arc<dyn Fft<f64>>,
    fft_x_inverse: Arc<dyn Fft<f64>>,
    /// The real charge grid, then the convolved potential grid, layout `[x][y][z]`.
    charge_grid: Vec<f64>,
    /// Half spectrum after the z and y transforms, layout `[x][k_z][k_y]`.
    planes: Vec<Complex64>,
    /// Half spectrum after the x transform, layout `[k_z][k_y][k_x]`.
    columns: Vec<Complex64>,
    /// Per x-plane scratch: a `[y][k_z]` plane and FFT scratch.
    plane_scratch: Vec<Complex64>,
    plane_scratch_len: usize,
    /// Per `k_z` FFT scratch.
    column_scratch: Vec<Complex64>,
    column_scratch_len: usize,
    /// Per `k_z` plane: energy and the virial components xx, yy, zz, xy, xz, yz (before the ½).
    kz_sums: Vec<[f64; 7]>,
    atoms: AtomSplines,
}

/// The atoms in "slot" order: sorted by x grid cell (ascending atom index within a cell), so that
/// spreading and interpolation read the splines sequentially and touch few grid planes at once.
#[derive(Default)]
struct AtomSplines {
    /// x grid cell of each atom (in atom order).
    cell_x: Vec<usize>,
    /// The atom in each slot, and the slot of each atom.
    atom_of_slot: Vec<usize>,
    slot_of_atom: Vec<usize>,
    /// Slots of x cell `c` are `bucket_start[c]..bucket_start[c + 1]`.
    bucket_start: Vec<usize>,
    bucket_cursor: Vec<usize>,
    /// Per slot: grid cell, charge, and `theta[(3 s + d) p + j]`, the weight on grid point
    /// `cell[s][d] + j` along axis `d`, with `dtheta` its derivative with respect to the
    /// fractional grid coordinate.
    cell: Vec<[usize; 3]>,
    charge: Vec<f64>,
    theta: Vec<f64>,
    dtheta: Vec<f64>,
    /// Per slot: the reciprocal force on the slot's atom.
    force: Vec<[f64; 3]>,
}

/// Calls `$function::<P>(...)` with the B-spline order as a constant, so the kernels' loops over
/// the `P` spline points unroll.
macro_rules! with_order {
    ($order:expr, $function:ident($($argument:expr),* $(,)?)) => {
        match $order {
            3 => $function::<3>($($argument),*),
            4 => $function::<4>($($argument),*),
            5 => $function::<5>($($argument),*),
            6 => $function::<6>($($argument),*),
            7 => $function::<7>($($argument),*),
            8 => $function::<8>($($argument),*),
            other => unreachable!("B-spline order {other} is checked in ReciprocalPme::new"),
        }
    };
}

impl ReciprocalPme {
    /// Sets up the reciprocal sum for an orthorhombic box (edge lengths in nm).
    ///
    /// Fails with a message if the box is not positive and finite, the order is outside
    /// 3..=8, a grid dimension is below `2 * order`, or α is not positive and finite.
    pub fn new(box_nm: [f64; 3], settings: PmeSettings) -> Result<Self, String> {
        let PmeSettings {
            grid,
            order,
            alpha_per_nm,
        } = settings;
        if !(MIN_ORDER..=MAX_ORDER).contains(&order) {
            return Err(format!(
                "PME B-spline order must be between {MIN_ORDER} and {MAX_ORDER}, got {order}"
            ));
        }
        if let Some(n) = grid.iter().find(|&&n| n < 2 * order) {
            return Err(format!(
                "PME grid {grid:?} is too small for order {order}: every dimension must be at \
                 least 2 × order = {} (got {n})",
                2 * order
            ));
        }
        if !(alpha_per_nm.is_finite() && alpha_per_nm > 0.0) {
            return Err(format!(
                "Ewald alpha must be positive and finite, got {alpha_per_nm} /nm"
            ));
        }
        check_box(box_nm)?;

        let [nx, ny, nz] = grid;
        let nzc = nz / 2 + 1;
        let mut real_planner = RealFftPlanner::<f64>::new();
        let r2c = real_planner.plan_fft_forward(nz);
        let c2r = real_planner.plan_fft_inverse(nz);
        let mut planner = FftPlanner::<f64>::new();
        let fft_y_forward = planner.plan_fft_forward(ny);
        let fft_y_inverse = planner.plan_fft_inverse(ny);
        let fft_x_forward = planner.plan_fft_forward(nx);
        let fft_x_inverse = planner.plan_fft_inverse(nx);

        let plane_fft_scratch = r2c
            .get_scratch_len()
            .max(c2r.get_scratch_len())
            .max(fft_y_forward.get_inplace_scratch_len())
            .max(fft_y_inverse.get_inplace_scratch_len());
        let plane_scratch_len = ny * nzc + plane_fft_scratch.max(1);
        let column_scratch_len = fft_x_forward
            .get_inplace_scratch_len()
            .max(fft_x_inverse.get_inplace_scratch_len())
            .max(1);

        let zero = Complex64::new(0.0, 0.0);
        let mut pme = Self {
            settings,
            box_nm,
            recip_per_nm: [0.0; 3],
            moduli: grid.map(|n| bspline_moduli(n, order)),
            wave: grid.map(|n| vec![0.0; n]),
            influence: vec![0.0; nzc * ny * nx],
            r2c,
            c2r,
            fft_y_forward,
            fft_y_inverse,
            fft_x_forward,
            fft_x_inverse,
            charge_grid: vec![0.0; nx * ny * nz],
            planes: vec![zero; nx * nzc * ny],
            columns: vec![zero; nzc * ny * nx],
            plane_scratch: vec![zero; nx * plane_scratch_len],
            plane_scratch_len,
            column_scratch: vec![zero; nzc * column_scratch_len],
            column_scratch_len,
            kz_sums: vec![[0.0; 7]; nzc],
            atoms: AtomSplines {
                bucket_start: vec![0; nx + 1],
                bucket_cursor: vec![0; nx],
                ..AtomSplines::default()
            },
        };
        pme.set_box(box_nm)?;
        Ok(pme)
    }

    /// The settings this sum was made with.
    pub fn settings(&self) -> PmeSettings {
        self.settings
    }

    /// The box edge lengths (nm).
    pub fn box_nm(&self) -> [f64; 3] {
        self.box_nm
    }

    /// Changes the box (a barostat step) keeping the grid, order and α; recomputes the influence
    /// function (no allocation).
    pub fn set_box(&mut self, box_nm: [f64; 3]) -> Result<(), String> {
        check_box(box_nm)?;
        self.box_nm = box_nm;
        let [lx, ly, lz] = box_nm;
        // OpenMM's ReferenceForce::invertBoxVectors for a rectangular box.
        let scale = 1.0 / (lx * ly * lz);
        self.recip_per_nm = [ly * lz * scale, lx * lz * scale, lx * ly * scale];
        let [nx, ny, _] = self.settings.grid;
        for d in 0..3 {
            let n = self.settings.grid[d];
            // Indices below (n + 1)/2 are the non-negative frequencies (OpenMM's maxk).
            let max_k = n.div_ceil(2);
            for (k, m) in self.wave[d].iter_mut().enumerate() {
                let signed = if k < max_k {
                    k as f64
                } else {
                    k as f64 - n as f64
                };
                *m = signed * self.recip_per_nm[d];
            }
        }
        let alpha = self.settings.alpha_per_nm;
        let factor = PI * PI / (alpha * alpha);
        let box_factor = PI * lx * ly * lz;
        let (wave, moduli) = (&self.wave, &self.moduli);
        self.influence
            .par_chunks_mut(ny * nx)
            .enumerate()
            .for_each(|(kz, plane)| {
                let mz = wave[2][kz];
                let bz = moduli[2][kz];
                for ky in 0..ny {
                    let my = wave[1][ky];
                    let by = moduli[1][ky];
                    for kx in 0..nx {
                        let mx = wave[0][kx];
                        let bx = box_factor * moduli[0][kx];
                        let m2 = mx * mx + my * my + mz * mz;
                        plane[ky * nx + kx] = if kx == 0 && ky == 0 && kz == 0 {
                            0.0
                        } else {
                            let denominator = m2 * bx * by * bz;
                            COULOMB_KJ_NM_PER_MOL_E2 * (-factor * m2).exp() / denominator
                        };
                    }
                }
            });
        Ok(())
    }

    /// Adds the reciprocal forces (kJ/mol/nm) into `forces` and the reciprocal virial
    /// (kJ/mol, convention of the module documentation) into `virial`, and returns the
    /// reciprocal energy (kJ/mol) without the self term ([`self_energy_kj`]).
    ///
    /// Positions (nm) may lie outside the box; they are wrapped.
    ///
    /// # Panics
    /// If `positions_nm`, `charges_e` and `forces` differ in length.
    pub fn compute(
        &mut self,
        positions_nm: &[[f64; 3]],
        charges_e: &[f64],
        forces: &mut [[f64; 3]],
        virial: &mut [[f64; 3]; 3],
    ) -> f64 {
        assert_eq!(
            positions_nm.len(),
            charges_e.len(),
            "one charge per position"
        );
        assert_eq!(positions_nm.len(), forces.len(), "one force per position");
        self.update_splines(positions_nm, charges_e);
        self.spread_charges();
        self.forward_z_y();
        let (energy_sum, virial_sum) = self.convolve_x();
        self.inverse_y_z();
        self.interpolate_forces(forces);

        let [xx, yy, zz, xy, xz, yz] = virial_sum.map(|v| 0.5 * v);
        virial[0][0] += xx;
        virial[1][1] += yy;
        virial[2][2] += zz;
        virial[0][1] += xy;
        virial[1][0] += xy;
        virial[0][2] += xz;
        virial[2][0] += xz;
        virial[1][2] += yz;
        virial[2][1] += yz;
        0.5 * energy_sum
    }

    /// Sorts the atoms by x grid cell and fills each slot's cell, charge and B-spline weights
    /// (OpenMM's `update_grid_index_and_fraction` and `update_bsplines`).
    fn update_splines(&mut self, positions_nm: &[[f64; 3]], charges_e: &[f64]) {
        let order = self.settings.order;
        let grid = self.settings.grid;
        let recip = self.recip_per_nm;
        let atoms = &mut self.atoms;
        let n_atoms = positions_nm.len();
        if atoms.cell_x.len() != n_atoms {
            atoms.cell_x.resize(n_atoms, 0);
            atoms.atom_of_slot.resize(n_atoms, 0);
            atoms.slot_of_atom.resize(n_atoms, 0);
            atoms.cell.resize(n_atoms, [0; 3]);
            atoms.charge.resize(n_atoms, 0.0);
            atoms.theta.resize(3 * order * n_atoms, 0.0);
            atoms.dtheta.resize(3 * order * n_atoms, 0.0);
            atoms.force.resize(n_atoms, [0.0; 3]);
        }
        atoms
            .cell_x
            .par_iter_mut()
            .zip(positions_nm.par_iter())
            .with_min_len(1024)
            .for_each(|(cell, position)| *cell = grid_point(position[0], recip[0], grid[0]).0);

        // Counting sort by x cell; atoms stay in ascending order within a cell.
        let nx = grid[0];
        atoms.bucket_start.fill(0);
        for &cell in &atoms.cell_x {
            atoms.bucket_start[cell + 1] += 1;
        }
        for c in 0..nx {
            atoms.bucket_start[c + 1] += atoms.bucket_start[c];
        }
        atoms
            .bucket_cursor
            .copy_from_slice(&atoms.bucket_start[..nx]);
        for (i, &cell) in atoms.cell_x.iter().enumerate() {
            let slot = &mut atoms.bucket_cursor[cell];
            atoms.atom_of_slot[*slot] = i;
            atoms.slot_of_atom[i] = *slot;
            *slot += 1;
        }
        with_order!(
            order,
            fill_slots(atoms, positions_nm, charges_e, recip, grid)
        );
    }

    /// `Q(g) = Σ_j q_j θ_x θ_y θ_z`, one x-plane per task: the plane gathers, for each spline
    /// offset `ix` in turn, the atoms of x cell `x − ix`, in slot order.
    fn spread_charges(&mut self) {
        let [_, ny, nz] = self.settings.grid;
        let order = self.settings.order;
        let atoms = &self.atoms;
        let grid = self.settings.grid;
        self.charge_grid
            .par_chunks_mut(ny * nz)
            .enumerate()
            .for_each(|(x, plane)| with_order!(order, spread_plane(atoms, grid, x, plane)));
    }

    /// Real-to-complex FFT along z and complex FFT along y, one x-plane per task; leaves
    /// `planes` in layout `[x][k_z][k_y]`.
    fn forward_z_y(&mut self) {
        let [_, ny, nz] = self.settings.grid;
        let nzc = nz / 2 + 1;
        let (r2c, fft_y) = (&self.r2c, &self.fft_y_forward);
        self.charge_grid
            .par_chunks_mut(ny * nz)
            .zip(self.planes.par_chunks_mut(nzc * ny))
            .zip(self.plane_scratch.par_chunks_mut(self.plane_scratch_len))
            .for_each(|((real_plane, plane), scratch)| {
                let (rows, fft_scratch) = scratch.split_at_mut(ny * nzc);
                for (real_row, row) in real_plane.chunks_mut(nz).zip(rows.chunks_mut(nzc)) {
                    r2c.process_with_scratch(real_row, row, fft_scratch)
                        .expect("r2c buffers have the planned lengths");
                }
                for kz in 0..nzc {
                    for y in 0..ny {
                        plane[kz * ny + y] = rows[y * nzc + kz];
                    }
                }
                fft_y.process_with_scratch(plane, fft_scratch);
            });
    }

    /// One `k_z` plane per task: gathers `[k_y][x]`, FFT along x, multiplies by the influence
    /// function while summing energy and virial, inverse FFT along x. Returns the sums over the
    /// full spectrum (before the ½).
    fn convolve_x(&mut self) -> (f64, [f64; 6]) {
        let [nx, ny, nz] = self.settings.grid;
        let nzc = nz / 2 + 1;
        let alpha = self.settings.alpha_per_nm;
        let factor = PI * PI / (alpha * alpha);
        let (planes, influence, wave) = (&self.planes, &self.influence, &self.wave);
        let (fft_x, ifft_x) = (&self.fft_x_forward, &self.fft_x_inverse);
        self.columns
            .par_chunks_mut(ny * nx)
            .zip(self.column_scratch.par_chunks_mut(self.column_scratch_len))
            .zip(self.kz_sums.par_iter_mut())
            .enumerate()
            .for_each(|(kz, ((column, scratch), sums))| {
                for x in 0..nx {
                    let line = &planes[(x * nzc + kz) * ny..(x * nzc + kz + 1) * ny];
                    for (ky, &value) in line.iter().enumerate() {
                        column[ky * nx + x] = value;
                    }
                }
                fft_x.process_with_scratch(column, scratch);
                // k_z stands for ±k_z except k_z = 0 and the Nyquist plane of an even grid.
                let weight = if kz == 0 || 2 * kz == nz { 1.0 } else { 2.0 };
                let mz = wave[2][kz];
                let mut acc = [0.0; 7];
                for ky in 0..ny {
                    let my = wave[1][ky];
                    let row = &mut column[ky * nx..(ky + 1) * nx];
                    let eterms = &influence[(kz * ny + ky) * nx..(kz * ny + ky + 1) * nx];
                    for ((value, &eterm), &mx) in row.iter_mut().zip(eterms).zip(&wave[0]) {
                        let energy = weight * eterm * value.norm_sqr();
                        *value *= eterm;
                        if energy == 0.0 {
                            continue;
                        }
                        let m2 = mx * mx + my * my + mz * mz;
                        let b = 2.0 * (1.0 + factor * m2) / m2;
                        acc[0] += energy;
                        acc[1] += energy * (1.0 - b * mx * mx);
                        acc[2] += energy * (1.0 - b * my * my);
                        acc[3] += energy * (1.0 - b * mz * mz);
                        acc[4] -= energy * b * mx * my;
                        acc[5] -= energy * b * mx * mz;
                        acc[6] -= energy * b * my * mz;
                    }
                }
                *sums = acc;
                ifft_x.process_with_scratch(column, scratch);
            });
        let mut total = [0.0; 7];
        for sums in &self.kz_sums {
            for (t, s) in total.iter_mut().zip(sums) {
                *t += s;
            }
        }
        let [energy, virial @ ..] = total;
        (energy, virial)
    }

    /// Inverse FFT along y and complex-to-real FFT along z, one x-plane per task; leaves the
    /// convolved real grid in `charge_grid`.
    fn inverse_y_z(&mut self) {
        let [nx, ny, nz] = self.settings.grid;
        let nzc = nz / 2 + 1;
        let (c2r, ifft_y, columns) = (&self.c2r, &self.fft_y_inverse, &self.columns);
        self.charge_grid
            .par_chunks_mut(ny * nz)
            .zip(self.planes.par_chunks_mut(nzc * ny))
            .zip(self.plane_scratch.par_chunks_mut(self.plane_scratch_len))
            .enumerate()
            .for_each(|(x, ((real_plane, plane), scratch))| {
                for (i, value) in plane.iter_mut().enumerate() {
                    *value = columns[i * nx + x];
                }
                let (rows, fft_scratch) = scratch.split_at_mut(ny * nzc);
                ifft_y.process_with_scratch(plane, fft_scratch);
                for kz in 0..nzc {
                    for y in 0..ny {
                        rows[y * nzc + kz] = plane[kz * ny + y];
                    }
                }
                for (row, real_row) in rows.chunks_mut(nzc).zip(real_plane.chunks_mut(nz)) {
                    // The k_z = 0 and Nyquist values of a real signal's spectrum are real; drop
                    // the rounding-level imaginary parts left by the y and x transforms.
                    row[0].im = 0.0;
                    if nz.is_multiple_of(2) {
                        row[nzc - 1].im = 0.0;
                    }
                    c2r.process_with_scratch(row, real_row, fft_scratch)
                        .expect("c2r buffers have the planned lengths");
                }
            });
    }

    /// `F_j = −q_j Σ_g ∇(θ_x θ_y θ_z) φ(g)` (OpenMM's `grid_interpolate_force`), one slot per
    /// task, then added to `forces` in atom order.
    fn interpolate_forces(&mut self, forces: &mut [[f64; 3]]) {
        let order = self.settings.order;
        let grid = self.settings.grid;
        let recip = self.recip_per_nm;
        let potential = &self.charge_grid;
        let AtomSplines {
            cell,
            charge,
            theta,
            dtheta,
            force,
            slot_of_atom,
            ..
        } = &mut self.atoms;
        with_order!(
            order,
            interpolate_slots(cell, charge, theta, dtheta, potential, grid, recip, force)
        );
        let slot_forces = &*force;
        forces
            .par_iter_mut()
            .zip(slot_of_atom.par_iter())
            .with_min_len(1024)
            .for_each(|(total, &slot)| {
                for d in 0..3 {
                    total[d] += slot_forces[slot][d];
                }
            });
    }
}

/// Grid cell and fraction of a coordinate along one axis: `t = (u − ⌊u⌋) n` with `u = x/L`,
/// cell `⌊t⌋ mod n` (the `mod` catches `u − ⌊u⌋` rounding to 1), fraction `t − ⌊t⌋`.
#[inline(always)]
fn grid_point(x: f64, recip: f64, n: usize) -> (usize, f64) {
    let t = x * recip;
    let t = (t - t.floor()) * n as f64;
    let whole = t as usize;
    (whole % n, t - whole as f64)
}

fn fill_slots<const P: usize>(
    atoms: &mut AtomSplines,
    positions_nm: &[[f64; 3]],
    charges_e: &[f64],
    recip: [f64; 3],
    grid: [usize; 3],
) {
    let AtomSplines {
        atom_of_slot,
        cell,
        charge,
        theta,
        dtheta,
        ..
    } = atoms;
    cell.par_iter_mut()
        .zip(charge.par_iter_mut())
        .zip(theta.par_chunks_mut(3 * P))
        .zip(dtheta.par_chunks_mut(3 * P))
        .zip(atom_of_slot.par_iter())
        .with_min_len(256)
        .for_each(|((((cell, charge), theta), dtheta), &atom)| {
            *charge = charges_e[atom];
            for d in 0..3 {
                let (index, fraction) = grid_point(positions_nm[atom][d], recip[d], grid[d]);
                cell[d] = index;
                bspline_weights::<P>(
                    fraction,
                    (&mut theta[d * P..(d + 1) * P]).try_into().unwrap(),
                    (&mut dtheta[d * P..(d + 1) * P]).try_into().unwrap(),
                );
            }
        });
}

/// The three `P`-point weight vectors of slot `s` in a per-slot array.
#[inline(always)]
fn axes<const P: usize>(values: &[f64], s: usize) -> [&[f64; P]; 3] {
    std::array::from_fn(|d| {
        values[(3 * s + d) * P..(3 * s + d + 1) * P]
            .try_into()
            .unwrap()
    })
}

fn spread_plane<const P: usize>(
    atoms: &AtomSplines,
    grid: [usize; 3],
    x: usize,
    plane: &mut [f64],
) {
    let [nx, ny, nz] = grid;
    plane.fill(0.0);
    for ix in 0..P {
        let cell_x = (x + nx - ix) % nx;
        for s in atoms.bucket_start[cell_x]..atoms.bucket_start[cell_x + 1] {
            let [_, y0, z0] = atoms.cell[s];
            let [theta_x, theta_y, theta_z] = axes::<P>(&atoms.theta, s);
            let weight_x = atoms.charge[s] * theta_x[ix];
            for (iy, &ty) in theta_y.iter().enumerate() {
                let y = wrap(y0 + iy, ny);
                let row = &mut plane[y * nz..(y + 1) * nz];
                let weight_xy = weight_x * ty;
                if z0 + P <= nz {
                    let points: &mut [f64; P] = (&mut row[z0..z0 + P]).try_into().unwrap();
                    for (point, &tz) in points.iter_mut().zip(theta_z) {
                        *point += weight_xy * tz;
                    }
                } else {
                    for (iz, &tz) in theta_z.iter().enumerate() {
                        row[wrap(z0 + iz, nz)] += weight_xy * tz;
                    }
                }
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn interpolate_slots<const P: usize>(
    cell: &[[usize; 3]],
    charge: &[f64],
    theta: &[f64],
    dtheta: &[f64],
    potential: &[f64],
    grid: [usize; 3],
    recip: [f64; 3],
    force: &mut [[f64; 3]],
) {
    let [nx, ny, nz] = grid;
    force
        .par_iter_mut()
        .enumerate()
        .with_min_len(256)
        .for_each(|(s, force)| {
            let [x0, y0, z0] = cell[s];
            let [tx, ty, tz] = axes::<P>(theta, s);
            let [dtx, dty, dtz] = axes::<P>(dtheta, s);
            let (mut fx, mut fy, mut fz) = (0.0, 0.0, 0.0);
            for ix in 0..P {
                let x = wrap(x0 + ix, nx);
                for iy in 0..P {
                    let y = wrap(y0 + iy, ny);
                    let row = &potential[(x * ny + y) * nz..(x * ny + y + 1) * nz];
                    let (mut sum, mut dsum) = (0.0, 0.0);
                    if z0 + P <= nz {
                        let points: &[f64; P] = row[z0..z0 + P].try_into().unwrap();
                        for iz in 0..P {
                            sum += tz[iz] * points[iz];
                            dsum += dtz[iz] * points[iz];
                        }
                    } else {
                        for iz in 0..P {
                            let value = row[wrap(z0 + iz, nz)];
                            sum += tz[iz] * value;
                            dsum += dtz[iz] * value;
                        }
                    }
                    fx += dtx[ix] * ty[iy] * sum;
                    fy += tx[ix] * dty[iy] * sum;
                    fz += tx[ix] * ty[iy] * dsum;
                }
            }
            let q = charge[s];
            *force = [
                -(q * (fx * nx as f64 * recip[0])),
                -(q * (fy * ny as f64 * recip[1])),
                -(q * (fz * nz as f64 * recip[2])),
            ];
        });
}

fn check_box(box_nm: [f64; 3]) -> Result<(), String> {
    if box_nm.iter().all(|l| l.is_finite() && *l > 0.0) {
        Ok(())
    } else {
        Err(format!(
            "PME needs an orthorhombic box with positive edges, got {box_nm:?} nm"
        ))
    }
}

/// `index mod n` for `index < 2n`.
#[inline(always)]
fn wrap(index: usize, n: usize) -> usize {
    if index >= n { index - n } else { index }
}

/// Cardinal B-spline weights `θ_j = M_p(dr + p − 1 − j)` on the `p` points `⌊u⌋ + j` of an atom
/// at fraction `dr ∈ [0, 1)` of its cell, and their derivatives `dθ_j/du`; Darden's recursion as
/// written in OpenMM's `update_bsplines` (same operations, same rounding).
#[inline(always)]
fn bspline_weights<const P: usize>(dr: f64, theta: &mut [f64; P], dtheta: &mut [f64; P]) {
    let order = P;
    theta[order - 1] = 0.0;
    theta[1] = dr;
    theta[0] = 1.0 - dr;
    for k in 3..order {
        let div = 1.0 / (k as f64 - 1.0);
        theta[k - 1] = div * dr * theta[k - 2];
        for l in 1..k - 1 {
            theta[k - l - 1] = div
                * ((dr + l as f64) * theta[k - l - 2] + ((k - l) as f64 - dr) * theta[k - l - 1]);
        }
        theta[0] *= div * (1.0 - dr);
    }
    dtheta[0] = -theta[0];
    for k in 1..order {
        dtheta[k] = theta[k - 1] - theta[k];
    }
    let div = 1.0 / (order as f64 - 1.0);
    theta[order - 1] = div * dr * theta[order - 2];
    for l in 1..order - 1 {
        theta[order - l - 1] = div
            * ((dr + l as f64) * theta[order - l - 2]
                + ((order - l) as f64 - dr) * theta[order - l - 1]);
    }
    theta[0] *= div * (1.0 - dr);
}

/// Squared B-spline moduli `B(k) = |Σ_j M_p(j+1) exp(2πi k j/n)|²` for `k = 0..n`, by the direct
/// sum of OpenMM's `calculate_bsplines_moduli`, including its fix: a modulus below 1e-7 (zero at
/// the Nyquist frequency for odd `p`) becomes the mean of its neighbours.
fn bspline_moduli(n: usize, order: usize) -> Vec<f64> {
    // M_p at the integers 1..=p (zero fraction), by the same recursion as the weights.
    let mut data = vec![0.0; order];
    data[order - 1] = 0.0;
    data[1] = 0.0;
    data[0] = 1.0;
    for k in 3..order {
        let div = 1.0 / (k as f64 - 1.0);
        data[k - 1] = 0.0;
        for l in 1..k - 1 {
            data[k - l - 1] = div * (l as f64 * data[k - l - 2] + (k - l) as f64 * data[k - l - 1]);
        }
        data[0] *= div;
    }
    let div = 1.0 / (order as f64 - 1.0);
    data[order - 1] = 0.0;
    for l in 1..order - 1 {
        data[order - l - 1] =
            div * (l as f64 * data[order - l - 2] + (order - l) as f64 * data[order - l - 1]);
    }
    data[0] *= div;

    let mut spline = vec![0.0; n];
    spline[1..=order].copy_from_slice(&data);
    let mut moduli: Vec<f64> = (0..n)
        .map(|i| {
            let (mut sc, mut ss) = (0.0_f64, 0.0_f64);
            for (j, &value) in spline.iter().enumerate() {
                let arg = (2.0 * PI * i as f64 * j as f64) / n as f64;
                sc += value * arg.cos();
                ss += value * arg.sin();
            }
            sc * sc + ss * ss
        })
        .collect();
    for i in 0..n {
        if moduli[i] < 1.0e-7 {
            moduli[i] = (moduli[(i + n - 1) % n] + moduli[(i + 1) % n]) / 2.0;
        }
    }
    moduli
}
