//! How far beyond the cutoff a pair list must reach, and for how many steps it may serve, at a
//! tolerated energy error: the Verlet-buffer estimate of GROMACS (Páll & Hess, Comput. Phys.
//! Commun. 184, 2641 (2013); GROMACS reference manual, "Energy drift and pair-list buffering";
//! `src/gromacs/mdlib/calc_verletbuf.cpp` and `nbnxm/pairlist_tuning.cpp` of GROMACS 2024).
//!
//! **The model.** A pair that is farther apart than r_list when the list is built, but within the
//! cutoff r_c when the list is last used, L steps later, is missed: its energy is lost. Atoms are
//! taken to move ballistically and independently with their thermal velocities, so the relative
//! displacement of a pair along the line of centres is Gaussian with variance
//! σ² = k_B T (L Δt)² (1/m_i + 1/m_j). Friction and interactions are ignored, which overestimates
//! the displacement at long times. An atom constrained to a partner at least 0.4 times as heavy
//! (a hydrogen on its heavy atom, a water hydrogen) moves with the pair's centre of mass plus a
//! rotation on a circle, whose non-Gaussian distribution is replaced by a scaled and shifted
//! Gaussian matching its value and slope at the buffer. The pair potential is expanded to third
//! order about r_c; integrating it against the displacement distribution over a uniform shell of
//! partners gives the energy error of each pair of atom classes in closed form (the manual's
//! analytical drift formula). The errors of different classes are added in magnitude (no
//! cancellation), divided by the atom count and by the list's lifetime in ps: the drift, kJ/mol/ps
//! per atom, which the buffer must keep below the tolerance (GROMACS's default: 0.005).
//!
//! **Cluster lists.** A list of clusters of atoms also carries pairs beyond r_list (every pair of
//! two clusters that are within r_list somewhere), which act as extra buffer. GROMACS's
//! correction, the fraction of pairs just outside r_list that a cluster pair does *not* carry
//! anyway, is the product of a surface factor for the i and the j cluster sizes (4-atom formula
//! for 8 atoms, which errs on the safe side). This engine's list is row-granular (one i atom
//! against an 8-atom j-cluster, [`crate::pairlist`]): [`ROW_LIST`].
//!
//! **The schedule** ([`ListSchedule::choose`]) follows GROMACS's CPU choices: the outer list's
//! lifetime is the longest of 10, 20, 25, 40, 50, 80, 100 steps whose buffer keeps the list's
//! volume within 1.25 (at most 1.35) times that of a 10-step list; the inner (pruned) list's
//! interval is the first from 5 steps that needs a non-zero buffer, lowered to the smallest one
//! with the same number of prunings per outer list; pruning is used only where it shrinks the
//! list. Differences from GROMACS, all stated: the density is the count-weighted one of the
//! starting coordinates (GROMACS 2023+); GROMACS 2024's extra bound on the pressure error is not
//! applied; the cluster geometry is this engine's.

use crate::nonbonded::LennardJonesSwitch;
use crate::system::System;
use crate::units::{BOLTZMANN_KJ_PER_MOL_K, COULOMB_KJ_NM_PER_MOL_E2};
use crate::vector::Vec3;

/// Atoms per i- and j-cluster of a list: a pair is listed when any pair of the two clusters is
/// within r_list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClusterShape {
    pub i_atoms: usize,
    pub j_atoms: usize,
}

/// This engine's cluster pair list with row-granular masks: one i atom against the 8 atoms of a
/// j-cluster.
pub const ROW_LIST: ClusterShape = ClusterShape {
    i_atoms: 1,
    j_atoms: 8,
};

/// Resolution of the buffers, nm (GROMACS's).
const BUFFER_RESOLUTION_NM: f64 = 0.001;

/// What the estimate needs of the potential: the interactions at the cutoff.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutoffModel {
    pub cutoff_nm: f64,
    pub switch: LennardJonesSwitch,
    /// Ewald splitting parameter α of the real-space Coulomb term erfc(α r)/r; None without
    /// charges.
    pub ewald_alpha_per_nm: Option<f64>,
}

/// Value and first three derivatives of a function of r at one point (a Taylor jet).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Jet([f64; 4]);

impl Jet {
    /// r^−n at r.
    fn inverse_power(r: f64, n: i32) -> Self {
        let nf = n as f64;
        let v = r.powi(-n);
        Self([
            v,
            -nf * v / r,
            nf * (nf + 1.0) * v / (r * r),
            -nf * (nf + 1.0) * (nf + 2.0) * v / (r * r * r),
        ])
    }

    /// Leibniz's rule up to the third derivative.
    fn times(self, other: Self) -> Self {
        let ([f0, f1, f2, f3], [g0, g1, g2, g3]) = (self.0, other.0);
        Self([
            f0 * g0,
            f1 * g0 + f0 * g1,
            f2 * g0 + 2.0 * f1 * g1 + f0 * g2,
            f3 * g0 + 3.0 * f2 * g1 + 3.0 * f1 * g2 + f0 * g3,
        ])
    }

    fn scaled(self, c: f64) -> Self {
        Self(self.0.map(|x| c * x))
    }

    fn plus(self, other: Self) -> Self {
        Self(std::array::from_fn(|k| self.0[k] + other.0[k]))
    }
}

/// The Lennard-Jones switch S and its derivatives at the cutoff.
fn switch_jet(switch: LennardJonesSwitch, cutoff: f64) -> Jet {
    match switch {
        // S = 1 − 10x³ + 15x⁴ − 6x⁵, x = (r − r_s)/w: at x = 1 only d³S/dx³ = −60 is left.
        LennardJonesSwitch::Potential { switch_nm } => {
            let w = cutoff - switch_nm;
            Jet([0.0, 0.0, 0.0, -60.0 / (w * w * w)])
        }
        // S = (3Δu² − 2u³)/Δ³ with u = r_c² − r², Δ = r_c² − r_s²: at u = 0, S_uu = 6/Δ²,
        // S_uuu = −12/Δ³, u' = −2r, u'' = −2 (Faà di Bruno).
        LennardJonesSwitch::Namd { switch_nm } => {
            let delta = cutoff * cutoff - switch_nm * switch_nm;
            let (s_uu, s_uuu) = (6.0 / (delta * delta), -12.0 / (delta * delta * delta));
            let (u1, u2) = (-2.0 * cutoff, -2.0);
            Jet([
                0.0,
                0.0,
                s_uu * u1 * u1,
                s_uuu * u1 * u1 * u1 + 3.0 * s_uu * u1 * u2,
            ])
        }
        LennardJonesSwitch::None => Jet([1.0, 0.0, 0.0, 0.0]),
    }
}

/// erfc(α r)/r (per unit C q_i q_j) at r, to second order as GROMACS expands it (its
/// getElecDerivatives): the value (erfc(α r_c) = 1e-6 of the bare Coulomb term) and the third
/// derivative are left out. The Gaussian factor of erfc varies over 1/(2α²r_c) ≈ 0.05 nm, about
/// the displacements of a list's lifetime, so the expansion converges slowly there and a third
/// term is no more right than none; with it the water box's 1x1 buffer would be 0.025 nm, not
/// 0.003 nm. The benchmark measures the pairs actually missed instead.
fn ewald_jet(alpha: f64, r: f64) -> Jet {
    let a2 = alpha * alpha;
    let g = (2.0 * alpha / std::f64::consts::PI.sqrt()) * (-a2 * r * r).exp();
    let erfc = Jet([libm::erfc(alpha * r), -g, 2.0 * a2 * r * g, 0.0]);
    let Jet([_, v1, v2, _]) = erfc.times(Jet::inverse_power(r, 1));
    Jet([0.0, v1, v2, 0.0])
}

/// Atoms alike for the estimate: mass, charge, Lennard-Jones type, and the constraint that
/// makes the atom rotate about a heavier partner (partner mass, length), with their count.
#[derive(Clone, Copy, Debug, PartialEq)]
struct AtomClass {
    mass_amu: f64,
    charge_e: f64,
    lj_type: u16,
    constraint: Option<(f64, f64)>,
    count: usize,
}

/// The displacement variances of one atom class after a time whose k_B T t² is `kt_t2`, nm²:
/// (the rotational 2-dof part, the centre-of-mass 3-dof part).
fn displacement_variances(class: &AtomClass, kt_t2: f64) -> (f64, f64) {
    let m = class.mass_amu;
    match class.constraint {
        None => (0.0, kt_t2 / m),
        Some((partner, length)) => {
            // Rotation on a circle of radius `arm` about the pair's centre of mass; the rational
            // form overestimates its mean-square displacement and saturates (calc_verletbuf's
            // constrained_atom_sigma2).
            let mass_fraction = partner / (m + partner);
            let rotation = kt_t2 * mass_fraction / m;
            let arm = length * mass_fraction;
            let (a, b): (f64, f64) = (1.0 / 3.0, 2.0 / 45.0);
            let relative = (rotation / (arm * arm)).min(1.0 / b.sqrt());
            let two_dof = arm * arm * relative / (1.0 + a * relative + b * relative * relative);
            (two_dof, kt_t2 / (m + partner))
        }
    }
}

/// The shift and scale of the Gaussian that replaces a 2-dof displacement of variance `s2` at
/// `x` (value and slope matched).
fn two_dof_gaussian(s2: f64, x: f64) -> (f64, f64) {
    let e = (-x * x / (2.0 * s2)).exp();
    let er = libm::erfc(x / (2.0 * s2).sqrt());
    let shift = -x + (2.0 * s2 / std::f64::consts::PI).sqrt() * e / er;
    let scale = 0.5 * std::f64::consts::PI * (e * e / (std::f64::consts::PI * er * er)).exp() * er;
    (shift, scale)
}

/// Energy error of one atom pair whose potential has the jet `v` at the cutoff, for a buffer
/// `buffer` and displacement variances of the two atoms (the manual's analytical formula).
fn pair_error(v: Jet, buffer: f64, i: (f64, f64, bool), j: (f64, f64, bool)) -> f64 {
    let s2 = i.0 + i.1 + j.0 + j.1;
    if s2 <= 0.0 {
        return 0.0;
    }
    let (mut r, mut scale) = (buffer, 1.0);
    if buffer * buffer > 2.0 * s2 * 64.0 {
        return 0.0;
    }
    for (two_dof, _, constrained) in [i, j] {
        if constrained {
            let (shift, factor) = two_dof_gaussian(two_dof, buffer * two_dof / s2);
            r += shift;
            scale *= factor;
        }
    }
    let s = s2.sqrt();
    let gauss = (-r * r / (2.0 * s2)).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let tail = 0.5 * libm::erfc(r / (2.0 * s2).sqrt());
    let r2 = r * r;
    let [v0, v1, v2, v3] = v.0;
    scale
        * (v0 * (s * gauss - r * tail)
            + (-v1) / 2.0 * ((r2 + s2) * tail - r * s * gauss)
            + v2 / 6.0 * (s * (r2 + 2.0 * s2) * gauss - r * (r2 + 3.0 * s2) * tail)
            + (-v3) / 24.0
                * ((r2 * r2 + 6.0 * r2 * s2 + 3.0 * s2 * s2) * tail
                    - r * s * (r2 + 5.0 * s2) * gauss))
}

/// The fraction of atom pairs just beyond r_list that a cluster of `n` atoms does not list
/// anyway (calc_verletbuf's surface_frac; 8 atoms use the 4-atom formula).
fn surface_fraction(n: usize, spacing: f64, r_list: f64) -> f64 {
    if r_list < 0.5 * spacing {
        return 1.0;
    }
    let x = 0.5 * spacing / r_list;
    match n.min(4) {
        1 => 1.0,
        2 | 3 => (1.0 + x) / 2.0,
        _ => {
            let x2 = x * x;
            let area = 1.0
                + (6.0 * (1.0 / 3f64.sqrt()).acos() * x
                    + 3f64.sqrt()
                        * x2
                        * (1.0
                            + 5.0 / 18.0 * x2
                            + 7.0 / 45.0 * x2 * x2
                            + 83.0 / 756.0 * x2 * x2 * x2))
                    / std::f64::consts::PI;
            area / 4.0
        }
    }
}

/// The count-weighted atom density of positions in a box, atoms/nm³: Σ_c n_c² / (N V_c) over
/// cells about one cutoff wide (GROMACS's computeEffectiveAtomDensity). Above N/V where the
/// system is inhomogeneous (a bilayer's head groups, water and tails), so the buffer errs on
/// the safe side.
pub fn effective_density(positions: &[Vec3], box_nm: Vec3, cutoff_nm: f64) -> f64 {
    let cells: [usize; 3] =
        std::array::from_fn(|a| ((box_nm[a] / cutoff_nm).round() as usize).max(1));
    let mut count = vec![0u64; cells[0] * cells[1] * cells[2]];
    for p in positions {
        let index: [usize; 3] = std::array::from_fn(|a| {
            let fraction = (p[a] / box_nm[a]).rem_euclid(1.0);
            ((fraction * cells[a] as f64) as usize).min(cells[a] - 1)
        });
        count[(index[0] * cells[1] + index[1]) * cells[2] + index[2]] += 1;
    }
    let squares: u64 = count.iter().map(|n| n * n).sum();
    let cell_volume = box_nm
        .iter()
        .zip(cells)
        .map(|(l, n)| l / n as f64)
        .product::<f64>();
    squares as f64 / positions.len() as f64 / cell_volume
}

/// The energy-error model of one system at one temperature and time step.
#[derive(Clone, Debug)]
pub struct BufferModel {
    classes: Vec<AtomClass>,
    /// Lennard-Jones (A, B) of every pair of types, row-major.
    lj: Vec<(f64, f64)>,
    n_types: usize,
    n_atoms: usize,
    density_per_nm3: f64,
    temperature_k: f64,
    dt_ps: f64,
    model: CutoffModel,
}

impl BufferModel {
    /// The model of `system` at `temperature_k` with time step `dt_ps`; the density from
    /// `positions` ([`effective_density`]).
    pub fn new(
        system: &System,
        positions: &[Vec3],
        temperature_k: f64,
        dt_ps: f64,
        model: CutoffModel,
    ) -> Self {
        let density = effective_density(positions, system.box_nm, model.cutoff_nm);
        Self::with_density(system, density, temperature_k, dt_ps, model)
    }

    /// The model with a given atom density, atoms/nm³.
    pub fn with_density(
        system: &System,
        density_per_nm3: f64,
        temperature_k: f64,
        dt_ps: f64,
        model: CutoffModel,
    ) -> Self {
        let n = system.n_atoms();
        // The constraint to the heaviest partner, kept when that partner has more than 0.4 times
        // the atom's mass (calc_verletbuf.h's addConstraint and hasConstraint).
        let mut heaviest: Vec<Option<(f64, f64)>> = vec![None; n];
        for c in &system.constraints {
            for (atom, partner) in [(c.atoms[0], c.atoms[1]), (c.atoms[1], c.atoms[0])] {
                let m = system.masses_amu[partner];
                if heaviest[atom].is_none_or(|(mass, _)| m > mass) {
                    heaviest[atom] = Some((m, c.distance_nm));
                }
            }
        }
        let mut classes: Vec<AtomClass> = Vec::new();
        let atoms = system
            .masses_amu
            .iter()
            .zip(&system.charges_e)
            .zip(&system.lennard_jones.type_of_atom)
            .zip(&heaviest);
        for (((&mass, &charge), &lj_type), constraint) in atoms {
            let class = AtomClass {
                mass_amu: mass,
                charge_e: charge,
                lj_type,
                constraint: constraint.filter(|&(partner, _)| partner > 0.4 * mass),
                count: 1,
            };
            match classes
                .iter_mut()
                .find(|c| AtomClass { count: 1, ..**c } == class)
            {
                Some(c) => c.count += 1,
                None => classes.push(class),
            }
        }
        let lj = &system.lennard_jones;
        Self {
            classes,
            lj: lj
                .a_kj_nm12
                .iter()
                .copied()
                .zip(lj.b_kj_nm6.iter().copied())
                .collect(),
            n_types: lj.n_types,
            n_atoms: n,
            density_per_nm3,
            temperature_k,
            dt_ps,
            model,
        }
    }

    pub fn density_per_nm3(&self) -> f64 {
        self.density_per_nm3
    }

    /// k_B T t² for a list life of `lifetime_steps`, kJ/mol ps²: m times the variance of a free
    /// atom's displacement along one axis.
    fn kt_t2(&self, lifetime_steps: u64) -> f64 {
        let t = lifetime_steps as f64 * self.dt_ps;
        BOLTZMANN_KJ_PER_MOL_K * self.temperature_k * t * t
    }

    /// The energy drift, kJ/mol/ps per atom, of a list of radius `r_list_nm` and cluster
    /// `shape`, last used `lifetime_steps` after its build and rebuilt every `every_steps`.
    pub fn drift(
        &self,
        r_list_nm: f64,
        lifetime_steps: u64,
        every_steps: u64,
        shape: ClusterShape,
    ) -> f64 {
        let rc = self.model.cutoff_nm;
        let kt_t2 = self.kt_t2(lifetime_steps);
        let buffer = r_list_nm - rc;
        let lj_switch = switch_jet(self.model.switch, rc);
        let repulsion = Jet::inverse_power(rc, 12).times(lj_switch);
        let dispersion = Jet::inverse_power(rc, 6).times(lj_switch).scaled(-1.0);
        let coulomb = self
            .model
            .ewald_alpha_per_nm
            .map(|alpha| ewald_jet(alpha, rc).scaled(COULOMB_KJ_NM_PER_MOL_E2));
        let mut total = 0.0;
        for (k, ci) in self.classes.iter().enumerate() {
            let (i2, i3) = displacement_variances(ci, kt_t2);
            let i = (i2, i3, ci.constraint.is_some());
            for cj in &self.classes[k..] {
                let (j2, j3) = displacement_variances(cj, kt_t2);
                let j = (j2, j3, cj.constraint.is_some());
                let (a, b) = self.lj[ci.lj_type as usize * self.n_types + cj.lj_type as usize];
                let mut v = repulsion.scaled(a).plus(dispersion.scaled(b));
                if let Some(c) = coulomb {
                    v = v.plus(c.scaled(ci.charge_e * cj.charge_e));
                }
                let pairs = if std::ptr::eq(ci, cj) {
                    (ci.count * ci.count.saturating_sub(1)) as f64 / 2.0
                } else {
                    (ci.count * cj.count) as f64
                };
                let s = (i2 + i3 + j2 + j3).sqrt();
                let shell =
                    4.0 * std::f64::consts::PI * (r_list_nm + s).powi(2) * self.density_per_nm3
                        / self.n_atoms as f64;
                total += (pair_error(v, buffer, i, j) * pairs * shell).abs();
            }
        }
        let spacing = (std::f64::consts::SQRT_2 / self.density_per_nm3).cbrt();
        let clusters = surface_fraction(shape.i_atoms, spacing, r_list_nm)
            * surface_fraction(shape.j_atoms, spacing, r_list_nm);
        total * clusters / (every_steps as f64 * self.dt_ps * self.n_atoms as f64)
    }

    /// The smallest list radius on a 0.001 nm grid whose drift is within `tolerance` (kJ/mol/ps
    /// per atom), for a list last used `lifetime_steps` after its build and rebuilt every
    /// `every_steps`.
    pub fn list_radius(
        &self,
        tolerance: f64,
        lifetime_steps: u64,
        every_steps: u64,
        shape: ClusterShape,
    ) -> f64 {
        let rc = self.model.cutoff_nm;
        let kt_t2 = self.kt_t2(lifetime_steps);
        let lightest = self
            .classes
            .iter()
            .map(|c| c.mass_amu)
            .fold(f64::INFINITY, f64::min);
        let max_sigma = 2.0 * (kt_t2 / lightest).sqrt();
        // Bisection on the grid index: `low` fails (or is −1), `high` passes.
        let (mut low, mut high) = (-1i64, (5.0 * max_sigma / BUFFER_RESOLUTION_NM) as i64 + 1);
        while high - low > 1 {
            let mid = (low + high) / 2;
            let r = rc + mid as f64 * BUFFER_RESOLUTION_NM;
            if self.drift(r, lifetime_steps, every_steps, shape) > tolerance {
                low = mid;
            } else {
                high = mid;
            }
        }
        rc + high as f64 * BUFFER_RESOLUTION_NM
    }
}

/// The extra effective radius of a cluster list (GROMACS's nbnxn_get_rlist_effective_inc, for
/// this engine's cluster shape): its volume goes as (r_list + increment)³.
fn cluster_radius_increment(shape: ClusterShape, density: f64) -> f64 {
    0.6 * (((shape.i_atoms - 1) + (shape.j_atoms - 1)) as f64 / density).cbrt()
}

/// When the pair list is built and pruned, and to which radii.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ListSchedule {
    /// The outer list: built every this many steps, radius nm.
    pub outer_every_steps: u64,
    pub outer_radius_nm: f64,
    /// The inner list: pruned from the outer one every this many steps (equal to
    /// `outer_every_steps` when pruning would not shrink the list), radius nm.
    pub prune_every_steps: u64,
    pub inner_radius_nm: f64,
    /// The estimated drifts of the two lists, kJ/mol/ps per atom.
    pub outer_drift: f64,
    pub inner_drift: f64,
}

impl ListSchedule {
    /// GROMACS's CPU choice (module documentation) at `tolerance` kJ/mol/ps per atom, for
    /// short-range forces evaluated every `step_multiple` steps (impulse MTS; 1 otherwise):
    /// every interval is a multiple of it and a list serves `interval − step_multiple` steps.
    pub fn choose(
        model: &BufferModel,
        tolerance: f64,
        step_multiple: u64,
        shape: ClusterShape,
    ) -> Self {
        let k = step_multiple.max(1);
        let radius = |every: u64| model.list_radius(tolerance, every - k, every, shape);
        let increment = cluster_radius_increment(shape, model.density_per_nm3);
        let reference = radius(10 * k) + increment;
        let (ok, max) = (
            reference * 1.25f64.cbrt() - increment,
            reference * 1.35f64.cbrt() - increment,
        );
        let (mut every, mut outer) = (10 * k, radius(10 * k));
        for candidate in [20, 25, 40, 50, 80, 100] {
            let r = radius(candidate * k);
            if r > max {
                break;
            }
            (every, outer) = (candidate * k, r);
            if r >= ok {
                break;
            }
        }
        let rc = model.model.cutoff_nm;
        let prune_radius = |p: u64| model.list_radius(tolerance, p - k, p, shape);
        let mut prune = 5u64.div_ceil(k) * k;
        let mut inner = prune_radius(prune);
        while inner == rc && prune + k < every {
            prune += k;
            inner = prune_radius(prune);
        }
        // The smallest interval with as many prunings per outer list.
        let prunings = every.div_ceil(prune);
        let lowered = every.div_ceil(prunings).div_ceil(k) * k;
        if lowered < prune {
            prune = lowered;
            inner = prune_radius(prune);
        }
        let worthwhile = inner + increment < 0.99 * (outer + increment) && prune < every - k;
        let (prune, inner) = if worthwhile {
            (prune, inner)
        } else {
            (every, outer)
        };
        Self {
            outer_every_steps: every,
            outer_radius_nm: outer,
            prune_every_steps: prune,
            inner_radius_nm: inner,
            outer_drift: model.drift(outer, every - k, every, shape),
            inner_drift: model.drift(inner, prune - k, prune, shape),
        }
    }

    /// Whether the inner list is pruned between builds.
    pub fn prunes(&self) -> bool {
        self.prune_every_steps < self.outer_every_steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::{DistanceConstraint, LennardJonesTable};

    /// 2165 CHARMM TIP3P waters (rigid: O–H and H–H constraints) in a 4 nm box, the example on
    /// which a GROMACS 2022.5 binary was run (303 K, 2 fs, LJ potential switch 1.0–1.2 nm, PME
    /// with erfc(β r_c) = 1e-6, tolerance 0.005, ρ = N/V).
    fn water_box() -> (System, CutoffModel) {
        let n_waters = 2165;
        let (mut masses, mut charges, mut types) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..n_waters {
            masses.extend([15.9994, 1.008, 1.008]);
            charges.extend([-0.834, 0.417, 0.417]);
            types.extend([0u16, 1, 1]);
        }
        let mut system = System::point_charges([4.0; 3], masses, charges);
        for w in 0..n_waters {
            let o = 3 * w;
            for (a, b, d) in [
                (o, o + 1, 0.09572),
                (o, o + 2, 0.09572),
                (o + 1, o + 2, 0.15139),
            ] {
                system.constraints.push(DistanceConstraint {
                    atoms: [a, b],
                    distance_nm: d,
                });
            }
        }
        system.lennard_jones = LennardJonesTable::lorentz_berthelot(
            types,
            &[0.315057, 0.040001],
            &[0.636386, 0.192464],
        );
        let alpha = crate::pme::ewald_alpha_per_nm(1.2, 1e-6);
        let model = CutoffModel {
            cutoff_nm: 1.2,
            switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
            ewald_alpha_per_nm: Some(alpha),
        };
        (system, model)
    }

    #[test]
    fn water_box_buffers_are_those_gromacs_printed() {
        let (system, cutoff) = water_box();
        let density = 6495.0 / 64.0;
        let model = BufferModel::with_density(&system, density, 303.0, 0.002, cutoff);
        let shape = |i, j| ClusterShape {
            i_atoms: i,
            j_atoms: j,
        };
        let r =
            |every, life, s| (model.list_radius(0.005, life, every, s) * 1000.0).round() / 1000.0;
        // grompp: "Calculated rlist for 1x1 atom pair-list as 1.203 nm", "assuming 4x4 atom
        // pair-list, to 1.200 nm".
        assert_eq!(r(10, 9, shape(1, 1)), 1.203);
        assert_eq!(r(10, 9, shape(4, 4)), 1.200);
        // mdrun: "Changing nstlist from 10 to 100, rlist from 1.2 to 1.226"; the equivalent 1x1
        // list: outer buffer 0.186, inner (81 steps) 0.158.
        assert_eq!(r(100, 99, shape(4, 4)), 1.226);
        assert_eq!(r(100, 99, shape(1, 1)), 1.386);
        assert_eq!(r(81, 80, shape(1, 1)), 1.358);
    }

    #[test]
    fn the_drift_falls_with_the_buffer_and_grows_with_the_lifetime() {
        let (system, cutoff) = water_box();
        let model = BufferModel::with_density(&system, 101.5, 303.0, 0.002, cutoff);
        let d = |r, life| model.drift(r, life, life + 1, ROW_LIST);
        assert!(d(1.25, 20) < d(1.22, 20));
        assert!(d(1.25, 40) > d(1.25, 20) * (21.0 / 41.0));
        assert!(d(1.5, 20) < 1e-4 * d(1.25, 20));
    }

    #[test]
    fn switch_jets_match_finite_differences() {
        let (rc, rs) = (1.2, 1.0);
        for switch in [
            LennardJonesSwitch::Potential { switch_nm: rs },
            LennardJonesSwitch::Namd { switch_nm: rs },
        ] {
            let jet = switch_jet(switch, rc);
            let s = |r: f64| switch.value_and_slope(r, rc).0;
            // S(r_c − h) = S''h²/2 − S'''h³/6 + O(h⁴), S = S' = 0 at r_c.
            let h = 1e-4;
            let predicted = jet.0[2] * h * h / 2.0 - jet.0[3] * h * h * h / 6.0;
            assert!(
                (s(rc - h) - predicted).abs() < 1e-3 * predicted.abs(),
                "{switch:?}: S(r_c − h) = {} against {predicted}",
                s(rc - h)
            );
        }
    }

    #[test]
    fn the_water_schedule_prunes_a_long_lived_list() {
        let (system, cutoff) = water_box();
        let model = BufferModel::with_density(&system, 6495.0 / 64.0, 303.0, 0.002, cutoff);
        let schedule = ListSchedule::choose(&model, 0.005, 1, ROW_LIST);
        assert!(schedule.outer_every_steps >= 20, "{schedule:?}");
        assert!(schedule.prunes(), "{schedule:?}");
        assert!(schedule.inner_radius_nm < schedule.outer_radius_nm);
        assert!(schedule.outer_drift <= 0.005 && schedule.inner_drift <= 0.005);
        // Short-range forces every 2 steps (the thesis's MTS): every interval a multiple of 2.
        let mts = ListSchedule::choose(&model, 0.005, 2, ROW_LIST);
        assert!(
            mts.outer_every_steps.is_multiple_of(2) && mts.prune_every_steps.is_multiple_of(2),
            "{mts:?}"
        );
        assert!(mts.outer_drift <= 0.005 && mts.inner_drift <= 0.005);
    }
}
