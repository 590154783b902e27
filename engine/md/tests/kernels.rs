//! The cluster pair list and the pair kernels: the list against brute force, mixed precision
//! against double on the FS bilayer, bitwise identity across thread counts, AVX2 against the
//! portable code, forces without energies against forces with them, and boxes barely larger
//! than twice the list radius.

mod common;

use common::*;
use md::nonbonded::{CutoffPairs, CutoffSettings, LennardJonesSwitch, MixedKernel, Precision};
use md::pair_kernels::{erfc_f32, ewald_force_h, exp_f32};
use md::pairlist::{ExclusionTable, PairList, minimum_image};
use md::system::{LennardJonesTable, System};
use md::system_xml::read_system_xml;
use md::units::COULOMB_KJ_NM_PER_MOL_E2;
use md::vector::{Tensor3, Vec3, dot, norm, sub};
use rayon::prelude::*;

const FS_ALPHA: f64 = 2.882425614399584;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// `n` charged Lennard-Jones particles (three types) in a box, no two closer than 0.2 nm; every
/// 7th consecutive pair excluded.
fn random_box(box_nm: Vec3, n: usize, seed: u64) -> (System, Vec<Vec3>) {
    let mut state = seed;
    let mut uniform = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut positions: Vec<Vec3> = Vec::new();
    while positions.len() < n {
        // Some atoms outside the box: the list wraps them.
        let p = [
            (1.4 * uniform() - 0.2) * box_nm[0],
            (1.4 * uniform() - 0.2) * box_nm[1],
            uniform() * box_nm[2],
        ];
        let clear = positions.iter().all(|q| {
            let d = minimum_image(sub(p, *q), box_nm);
            dot(d, d) > 0.2 * 0.2
        });
        if clear {
            positions.push(p);
        }
    }
    let system = System {
        box_nm,
        masses_amu: vec![16.0; n],
        charges_e: (0..n).map(|i| [0.4, -0.8, 0.4, 0.0][i % 4]).collect(),
        lennard_jones: LennardJonesTable::lorentz_berthelot(
            (0..n).map(|i| (i % 3) as u16).collect(),
            &[0.315, 0.25, 0.0],
            &[0.64, 0.2, 0.0],
        ),
        bonds: vec![],
        urey_bradley: vec![],
        angles: vec![],
        torsions: vec![],
        impropers: vec![],
        pairs14: vec![],
        exclusions: (0..n - 1).step_by(7).map(|i| [i, i + 1]).collect(),
        constraints: vec![],
    };
    (system, positions)
}

/// Every non-excluded pair (i < j) within r of each other (minimum image), O(N²).
fn brute_force_pairs(
    positions: &[Vec3],
    box_nm: Vec3,
    r: f64,
    exclusions: &ExclusionTable,
) -> Vec<[usize; 2]> {
    let mut out = Vec::new();
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            let d = minimum_image(sub(positions[i], positions[j]), box_nm);
            if dot(d, d) < r * r && !exclusions.excludes(i, j) {
                out.push([i, j]);
            }
        }
    }
    out
}

/// The list's pairs as sorted (i < j), asserting that none appears twice.
fn sorted_list_pairs(list: &PairList) -> Vec<[usize; 2]> {
    let mut pairs: Vec<[usize; 2]> = list
        .atom_pairs()
        .into_iter()
        .map(|[i, j]| [i.min(j), i.max(j)])
        .collect();
    pairs.sort_unstable();
    let n = pairs.len();
    pairs.dedup();
    assert_eq!(pairs.len(), n, "a pair appears twice in the list");
    pairs
}

/// The cutoff pair energy (LJ, Coulomb) by brute force over minimum images, in f64.
fn brute_force_energy(
    system: &System,
    positions: &[Vec3],
    settings: CutoffSettings,
    exclusions: &ExclusionTable,
) -> (f64, f64) {
    let (mut lj, mut coulomb) = (0.0, 0.0);
    let rc = settings.cutoff_nm;
    let alpha = settings.ewald_alpha_per_nm;
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            let d = minimum_image(sub(positions[i], positions[j]), system.box_nm);
            let r = norm(d);
            if r >= rc || exclusions.excludes(i, j) {
                continue;
            }
            let (a, b) = system.lennard_jones.pair(i, j);
            let s = match settings.switch {
                LennardJonesSwitch::Potential { switch_nm } if r > switch_nm => {
                    let x = (r - switch_nm) / (rc - switch_nm);
                    1.0 - 10.0 * x.powi(3) + 15.0 * x.powi(4) - 6.0 * x.powi(5)
                }
                LennardJonesSwitch::Namd { switch_nm } if r > switch_nm => {
                    let (rc2, rs2, r2) = (rc * rc, switch_nm * switch_nm, r * r);
                    (rc2 - r2).powi(2) * (rc2 + 2.0 * r2 - 3.0 * rs2) / (rc2 - rs2).powi(3)
                }
                _ => 1.0,
            };
            lj += s * (a / r.powi(12) - b / r.powi(6));
            coulomb += COULOMB_KJ_NM_PER_MOL_E2
                * system.charges_e[i]
                * system.charges_e[j]
                * libm::erfc(alpha * r)
                / r;
        }
    }
    (lj, coulomb)
}

struct PairSum {
    lennard_jones: f64,
    coulomb: f64,
    forces: Vec<Vec3>,
    virial: Tensor3,
}

fn pair_sum(
    list: &PairList,
    system: &System,
    positions: &[Vec3],
    settings: CutoffSettings,
    precision: Precision,
    kernel: MixedKernel,
) -> PairSum {
    let n = positions.len();
    let mut pairs = CutoffPairs::with_precision(settings, n, precision);
    pairs.set_mixed_kernel(kernel).unwrap();
    let mut forces = vec![[0.0; 3]; n];
    let mut virial = [[0.0; 3]; 3];
    let e = pairs.compute(list, system, positions, &mut forces, &mut virial);
    PairSum {
        lennard_jones: e.lennard_jones,
        coulomb: e.coulomb_real_space,
        forces,
        virial,
    }
}

/// (max, RMS) of |F − F_ref| over atoms.
fn force_errors(forces: &[Vec3], reference: &[Vec3]) -> (f64, f64) {
    let errors: Vec<f64> = forces
        .iter()
        .zip(reference)
        .map(|(f, g)| norm(sub(*f, *g)))
        .collect();
    let max = errors.iter().copied().fold(0.0, f64::max);
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    (max, rms)
}

fn same_bits(a: &PairSum, b: &PairSum) -> bool {
    let bits = |x: &PairSum| {
        let mut v = vec![x.lennard_jones.to_bits(), x.coulomb.to_bits()];
        v.extend(x.forces.iter().flatten().map(|f| f.to_bits()));
        v.extend(x.virial.iter().flatten().map(|w| w.to_bits()));
        v
    };
    bits(a) == bits(b)
}

fn kernels() -> Vec<MixedKernel> {
    let mut kernels = vec![MixedKernel::Portable];
    if MixedKernel::detect() == MixedKernel::Avx2Fma {
        kernels.push(MixedKernel::Avx2Fma);
    }
    kernels
}

/// The f32 erfc against libm's on the same (f32) argument. exp(−x²) from an f32 x cannot be better
/// than x² ε relative (the rounding of x² itself), so the bound grows with x² (at the FS cutoff,
/// x = 3.46, erfc is 1e-6 and its error 1e-12 in absolute terms).
#[test]
fn erfc_and_exp_approximations_are_single_precision_accurate() {
    let (mut worst_erfc, mut worst_scaled, mut bias) = (0.0f64, 0.0f64, 0.0f64);
    let mut worst_exp = 0.0f64;
    let samples = 20_000;
    for k in 0..=samples {
        let x32 = (4.5 * k as f64 / samples as f64) as f32;
        let x = x32 as f64;
        let relative = erfc_f32(x32) as f64 / libm::erfc(x) - 1.0;
        worst_erfc = worst_erfc.max(relative.abs());
        // In units of the unavoidable error: ε (1 + x²), ε = 2⁻²⁴.
        worst_scaled =
            worst_scaled.max(relative.abs() / (f32::EPSILON as f64 / 2.0 * (1.0 + x * x)));
        bias += relative;
        let y32 = (-20.0 * k as f64 / samples as f64) as f32;
        worst_exp = worst_exp.max((exp_f32(y32) as f64 / (y32 as f64).exp() - 1.0).abs());
    }
    println!(
        "erfc_f32 on [0, 4.5]: max relative error {worst_erfc:.2e} = {worst_scaled:.1} ε(1 + x²), mean {:+.2e}; \
         exp_f32 on [−20, 0]: max relative error {worst_exp:.2e}",
        bias / (samples + 1) as f64
    );
    assert!(worst_scaled < 8.0, "{worst_scaled}");
    assert!(worst_exp < 3e-7, "{worst_exp}");
}

/// h(z) = (erf z − (2/√π) z e^(−z²))/z³ of the real-space force, against libm on z ∈ [0, 5.5]
/// (w = z² in f32), and the force over r it gives, 1/r³ − α³ h(αr), against erfc's.
#[test]
fn ewald_force_rational_fit_is_single_precision_accurate() {
    let exact_h = |z: f64| {
        if z < 0.05 {
            // Series: (2/√π)(2/3 − 2z²/5 + z⁴/7).
            2.0 / std::f64::consts::PI.sqrt() * (2.0 / 3.0 - 0.4 * z * z + z.powi(4) / 7.0)
        } else {
            (libm::erf(z) - 2.0 / std::f64::consts::PI.sqrt() * z * (-z * z).exp()) / z.powi(3)
        }
    };
    let (mut worst_h, mut worst_force, mut worst_erfc_force) = (0.0f64, 0.0f64, 0.0f64);
    let samples = 20_000;
    for k in 0..=samples {
        let w32 = (5.5f64.powi(2) * k as f64 / samples as f64) as f32;
        let z = (w32 as f64).sqrt();
        worst_h = worst_h.max((ewald_force_h(w32) as f64 / exact_h(z) - 1.0).abs());
        // The FS settings: α = 2.88/nm, r from 0.1 nm to the cutoff 1.2 nm, the error of the
        // force over r relative to the bare Coulomb's 1/r³.
        let r = 0.1 + 1.1 * k as f64 / samples as f64;
        let alpha = FS_ALPHA;
        let exact = (libm::erfc(alpha * r) / r
            + 2.0 * alpha / std::f64::consts::PI.sqrt() * (-alpha * alpha * r * r).exp())
            / (r * r);
        let (r2, a) = ((r * r) as f32, alpha as f32);
        let rinv = 1.0 / r2.sqrt();
        let approximate = rinv * rinv * rinv - a * a * a * ewald_force_h(a * a * r2);
        worst_force = worst_force.max((approximate as f64 - exact).abs() * r.powi(3));
        // The same force from erfc and exp in f32 (the energy's formula), for comparison.
        let expm = exp_f32(-a * a * r2);
        let erfc_r = erfc_f32(a * r2.sqrt()) * rinv;
        let from_erfc = (erfc_r + 2.0 * a / std::f32::consts::PI.sqrt() * expm) * rinv * rinv;
        worst_erfc_force = worst_erfc_force.max((from_erfc as f64 - exact).abs() * r.powi(3));
    }
    println!(
        "h(z) on [0, 5.5]: max relative error {worst_h:.2e}; force over r on [0.1, 1.2] nm \
         (FS α): max error {worst_force:.2e} of 1/r³ ({worst_erfc_force:.2e} from erfc and exp)"
    );
    // A few f32 roundings: ε = 6e-8.
    assert!(worst_h < 6e-7, "{worst_h}");
    assert!(worst_force < 8e-7, "{worst_force}");
}

/// The double-precision h(z) of the excluded-pair correction: its power series against the
/// closed form where that form has no cancellation (z ≥ 0.3), against the series' first three
/// terms near zero, and continuous where it hands over to the closed form (z² = 2).
#[test]
fn ewald_h_series_is_double_precision_accurate() {
    let closed = |w: f64| {
        let z = w.sqrt();
        (libm::erf(z) - std::f64::consts::FRAC_2_SQRT_PI * z * (-w).exp()) / (w * z)
    };
    let mut worst = 0.0f64;
    for k in 0..=10_000 {
        let w = 0.09 + (2.0 - 0.09) * k as f64 / 10_000.0;
        worst = worst.max((md::nonbonded::ewald_h(w) / closed(w) - 1.0).abs());
    }
    println!("ewald_h: series against the closed form on z in [0.3, 1.414]: {worst:.2e}");
    // The closed form's own cancellation at z = 0.3 is about 1e-16 / z² = 1e-15.
    assert!(worst < 5e-15, "{worst}");
    for w in [1e-12, 1e-8, 1e-5] {
        let three_terms = std::f64::consts::FRAC_2_SQRT_PI * (2.0 / 3.0 - 0.4 * w + w * w / 7.0);
        let h = md::nonbonded::ewald_h(w);
        assert!(
            (h / three_terms - 1.0).abs() < 1e-15,
            "w {w}: {h} vs {three_terms}"
        );
    }
    // The next double above 2 (h changes by 2e-17 over that step).
    let (below, above) = (
        md::nonbonded::ewald_h(2.0),
        md::nonbonded::ewald_h(2.0 + 4.5e-16),
    );
    assert!((below / above - 1.0).abs() < 1e-14, "{below} vs {above}");
}

/// An Ewald tolerance that puts α r_c beyond the fit's range is refused in mixed precision
/// (1e-14, the service's smallest, lies inside it) and accepted in double.
#[test]
fn mixed_precision_refuses_a_tolerance_beyond_the_ewald_fit() {
    use md::evaluator::{Electrostatics, ForceEvaluator, ForceSettings};
    let system = fs().system;
    let box_nm = system.box_nm;
    let settings = |ewald_tolerance: f64, precision: Precision| ForceSettings {
        electrostatics: Electrostatics::Pme {
            grid: [32, 32, 48],
            order: 4,
            ewald_tolerance,
        },
        precision,
        ..ForceSettings::thesis(box_nm)
    };
    assert!(ForceEvaluator::new(system.clone(), settings(1e-14, Precision::Mixed)).is_ok());
    let refused = ForceEvaluator::new(system.clone(), settings(1e-16, Precision::Mixed))
        .err()
        .unwrap();
    assert!(refused.contains("beyond 5.5"), "{refused}");
    assert!(ForceEvaluator::new(system, settings(1e-16, Precision::Double)).is_ok());
}

/// The forces-only sum (the steps between energy reports) gives the same bits of forces and
/// virial as the sum with energies, in both precisions and on both code paths.
#[test]
fn forces_without_energies_are_the_same_bits() {
    let fs = fs();
    let list = PairList::build(&fs.positions, fs.system.box_nm, 1.2, 0.1, &fs.exclusions).unwrap();
    let n = fs.positions.len();
    let mut paths = vec![(Precision::Double, MixedKernel::Portable)];
    paths.extend(kernels().into_iter().map(|k| (Precision::Mixed, k)));
    for (precision, kernel) in paths {
        let mut pairs = CutoffPairs::with_precision(fs_settings(), n, precision);
        pairs.set_mixed_kernel(kernel).unwrap();
        let (mut with, mut without) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
        let (mut w_with, mut w_without) = ([[0.0; 3]; 3], [[0.0; 3]; 3]);
        let e = pairs.compute(&list, &fs.system, &fs.positions, &mut with, &mut w_with);
        assert!(e.coulomb_real_space < 0.0 && e.lennard_jones > 0.0);
        pairs.compute_forces(
            &list,
            &fs.system,
            &fs.positions,
            &mut without,
            &mut w_without,
        );
        let bits = |f: &[Vec3], w: &Tensor3| {
            let mut v: Vec<u64> = f.iter().flatten().map(|x| x.to_bits()).collect();
            v.extend(w.iter().flatten().map(|x| x.to_bits()));
            v
        };
        assert!(
            bits(&with, &w_with) == bits(&without, &w_without),
            "{precision:?} {kernel:?}: forces depend on whether energies are summed"
        );
    }
}

#[test]
fn list_holds_exactly_the_pairs_within_the_list_radius() {
    for (box_nm, n, buffer) in [
        ([3.1, 3.2, 3.3], 900, 0.3),
        ([4.0, 3.5, 5.2], 1500, 0.1),
        ([3.1, 3.2, 3.3], 900, 0.0),
    ] {
        let (system, positions) = random_box(box_nm, n, 7 + n as u64);
        let exclusions = ExclusionTable::new(n, &system.exclusions);
        let list = PairList::build(&positions, box_nm, 1.2, buffer, &exclusions).unwrap();
        let expected = brute_force_pairs(&positions, box_nm, 1.2 + buffer, &exclusions);
        let got = sorted_list_pairs(&list);
        println!(
            "box {box_nm:?}, {n} atoms, r_list {}: {} pairs in {} cluster pairs",
            1.2 + buffer,
            got.len(),
            list.n_cluster_pairs()
        );
        assert_eq!(list.n_pairs(), got.len());
        assert_eq!(got, expected);
        // The per-atom lists: the same pairs, each at its owner, partners ascending.
        let mut from_atoms = Vec::new();
        for i in 0..n {
            let partners = &list.partners[list.start[i]..list.start[i + 1]];
            assert!(partners.windows(2).all(|w| w[0] < w[1]));
            for &j in partners {
                let j = j as usize;
                assert_eq!(
                    (i < j),
                    (i + j).is_multiple_of(2),
                    "pair {i}-{j} at the wrong atom"
                );
                from_atoms.push([i.min(j), i.max(j)]);
            }
        }
        from_atoms.sort_unstable();
        assert_eq!(from_atoms, expected);
    }
}

#[test]
fn box_barely_larger_than_twice_the_list_radius_works() {
    let r_list = 1.2 + 0.1;
    for box_nm in [
        [
            2.0 * r_list + 1e-9,
            2.0 * r_list + 0.01,
            2.0 * r_list + 0.03,
        ],
        [2.0 * r_list + 1e-6, 4.1, 2.0 * r_list + 1e-6],
    ] {
        let volume = box_nm[0] * box_nm[1] * box_nm[2];
        let n = (12.0 * volume) as usize;
        let (system, positions) = random_box(box_nm, n, 99);
        let exclusions = ExclusionTable::new(n, &system.exclusions);
        let list = PairList::build(&positions, box_nm, 1.2, 0.1, &exclusions).unwrap();
        assert_eq!(
            sorted_list_pairs(&list),
            brute_force_pairs(&positions, box_nm, r_list, &exclusions)
        );
        let settings = CutoffSettings {
            cutoff_nm: 1.2,
            switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
            ewald_alpha_per_nm: 3.0,
        };
        let (lj, coulomb) = brute_force_energy(&system, &positions, settings, &exclusions);
        let double = pair_sum(
            &list,
            &system,
            &positions,
            settings,
            Precision::Double,
            MixedKernel::Portable,
        );
        println!(
            "box {box_nm:?}, {n} atoms: LJ {lj:.6} vs {:.6}, Coulomb {coulomb:.6} vs {:.6}",
            double.lennard_jones, double.coulomb
        );
        assert!((double.lennard_jones - lj).abs() < 1e-9 * (1.0 + lj.abs()));
        assert!((double.coulomb - coulomb).abs() < 1e-9 * (1.0 + coulomb.abs()));
        for kernel in kernels() {
            let mixed = pair_sum(
                &list,
                &system,
                &positions,
                settings,
                Precision::Mixed,
                kernel,
            );
            assert!((mixed.lennard_jones - lj).abs() < 1e-5 * (1.0 + lj.abs()));
            assert!((mixed.coulomb - coulomb).abs() < 1e-5 * (1.0 + coulomb.abs()));
        }
    }
    // Narrower than twice the list radius: refused.
    let (system, positions) = random_box([2.59, 3.0, 3.0], 200, 5);
    let exclusions = ExclusionTable::new(200, &system.exclusions);
    assert!(PairList::build(&positions, [2.59, 3.0, 3.0], 1.2, 0.1, &exclusions).is_err());
}

#[test]
fn every_switch_in_both_precisions_matches_brute_force() {
    let box_nm = [3.4, 3.1, 3.6];
    let (system, positions) = random_box(box_nm, 1200, 3);
    let exclusions = ExclusionTable::new(positions.len(), &system.exclusions);
    let list = PairList::build(&positions, box_nm, 1.2, 0.15, &exclusions).unwrap();
    for switch in [
        LennardJonesSwitch::Potential { switch_nm: 1.0 },
        LennardJonesSwitch::Namd { switch_nm: 1.0 },
        LennardJonesSwitch::None,
    ] {
        let settings = CutoffSettings {
            cutoff_nm: 1.2,
            switch,
            ewald_alpha_per_nm: 2.9,
        };
        let (lj, coulomb) = brute_force_energy(&system, &positions, settings, &exclusions);
        let double = pair_sum(
            &list,
            &system,
            &positions,
            settings,
            Precision::Double,
            MixedKernel::Portable,
        );
        assert!(
            (double.lennard_jones - lj).abs() < 1e-9 * lj.abs().max(1.0),
            "{switch:?}"
        );
        assert!((double.coulomb - coulomb).abs() < 1e-9 * coulomb.abs().max(1.0));
        let force_rms = rms(&double.forces);
        for kernel in kernels() {
            let mixed = pair_sum(
                &list,
                &system,
                &positions,
                settings,
                Precision::Mixed,
                kernel,
            );
            let (max, rms_error) = force_errors(&mixed.forces, &double.forces);
            println!(
                "{switch:?}, {kernel:?}: ΔLJ {:+.2e}, ΔCoulomb {:+.2e} kJ/mol, force error max {:.1e} RMS {:.1e} × RMS",
                mixed.lennard_jones - lj,
                mixed.coulomb - coulomb,
                max / force_rms,
                rms_error / force_rms
            );
            assert!((mixed.lennard_jones - lj).abs() < 1e-5 * lj.abs().max(1.0));
            assert!((mixed.coulomb - coulomb).abs() < 1e-5 * coulomb.abs().max(1.0));
            assert!(max < 5e-5 * force_rms);
        }
    }
}

#[test]
fn rebuilding_in_place_equals_a_fresh_build() {
    let box_nm = [3.3, 3.4, 3.2];
    let (system, positions) = random_box(box_nm, 1000, 11);
    let exclusions = ExclusionTable::new(1000, &system.exclusions);
    let mut list = PairList::build(&positions, box_nm, 1.2, 0.1, &exclusions).unwrap();
    // Another configuration, then back: the reused buffers leave no trace.
    let (_, other) = random_box(box_nm, 1000, 12);
    list.rebuild(&other, box_nm, 1.2, 0.1, &exclusions).unwrap();
    assert_eq!(
        list.atom_pairs(),
        PairList::build(&other, box_nm, 1.2, 0.1, &exclusions)
            .unwrap()
            .atom_pairs()
    );
    list.rebuild(&positions, box_nm, 1.2, 0.1, &exclusions)
        .unwrap();
    let fresh = PairList::build(&positions, box_nm, 1.2, 0.1, &exclusions).unwrap();
    assert_eq!(list.atom_pairs(), fresh.atom_pairs());
    assert!(!list.needs_rebuild(&positions));
    let mut moved = positions.clone();
    moved[17][0] += 0.051;
    assert!(list.needs_rebuild(&moved));
}

/// Row masks and pruning: the built list holds every pair within r_list in whole rows; pruned
/// at moved positions it keeps every listed pair now within the inner radius, only rows with
/// such a pair, and gives the same bits as the full list while it misses no pair within r_c.
#[test]
fn pruned_row_lists_keep_every_pair_within_the_inner_radius() {
    // A whole row may list a pair at two images of its j-cluster; the box (over 2 r_list)
    // leaves at most one of them within r_c.
    let pairs_of = PairList::distinct_atom_pairs;
    let box_nm = [3.3, 3.4, 3.2];
    let n = 1000;
    let (system, positions) = random_box(box_nm, n, 21);
    let exclusions = ExclusionTable::new(n, &system.exclusions);
    let (cutoff, outer, inner) = (1.0, 1.25, 1.05);
    let mut list = PairList::new(false);
    list.set_row_masks(true).unwrap();
    list.rebuild(&positions, box_nm, cutoff, outer - cutoff, &exclusions)
        .unwrap();
    let built = pairs_of(&list);
    let within_outer = brute_force_pairs(&positions, box_nm, outer, &exclusions);
    assert!(within_outer.iter().all(|p| built.binary_search(p).is_ok()));
    assert!(
        built.len() > within_outer.len(),
        "rows add pairs beyond r_list"
    );
    // Every atom moves by at most 0.06 nm per axis: pairs within r_c now were within
    // 1.0 + 2·0.06·√3 < 1.25 at the build.
    let mut state = 5u64;
    let moved: Vec<Vec3> = positions
        .iter()
        .map(|p| {
            std::array::from_fn(|a| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                p[a] + 0.12 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
            })
        })
        .collect();
    let settings = CutoffSettings {
        cutoff_nm: cutoff,
        switch: LennardJonesSwitch::Potential { switch_nm: 0.9 },
        ewald_alpha_per_nm: 3.0,
    };
    let sum = |list: &PairList| {
        pair_sum(
            list,
            &system,
            &moved,
            settings,
            Precision::Mixed,
            MixedKernel::detect(),
        )
    };
    let full = sum(&list);
    list.prune(&moved, box_nm, inner);
    assert_eq!(list.pruned_from(), Some(&moved[..]));
    let pruned = pairs_of(&list);
    assert!(pruned.len() < built.len());
    assert!(pruned.iter().all(|p| built.binary_search(p).is_ok()));
    let within_inner = brute_force_pairs(&moved, box_nm, inner, &exclusions);
    for p in &within_inner {
        assert!(
            built.binary_search(p).is_err() || pruned.binary_search(p).is_ok(),
            "pair {p:?} within the inner radius was pruned"
        );
    }
    let after = sum(&list);
    assert!(same_bits(&full, &after), "pruning changed the forces");
    // A rebuild drops the inner list.
    list.rebuild(&moved, box_nm, cutoff, outer - cutoff, &exclusions)
        .unwrap();
    assert_eq!(list.pruned_from(), None);
}

struct Fs {
    system: System,
    positions: Vec<Vec3>,
    exclusions: ExclusionTable,
}

fn fs() -> Fs {
    let system =
        read_system_xml(&reference_dir().join("fs_system_openmm.xml.gz"), 1 << 30).unwrap();
    let positions = read_npy("fs_positions.npy");
    let exclusions = ExclusionTable::new(positions.len(), &system.exclusions);
    Fs {
        system,
        positions,
        exclusions,
    }
}

fn fs_settings() -> CutoffSettings {
    CutoffSettings {
        cutoff_nm: 1.2,
        switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
        ewald_alpha_per_nm: FS_ALPHA,
    }
}

/// Non-excluded pairs of the FS bilayer within r (minimum image), by brute force over all
/// N²/2 pairs (wrapped coordinates, so one conditional image shift per axis; in parallel).
fn fs_brute_force_count(fs: &Fs, r: f64) -> usize {
    let box_nm = fs.system.box_nm;
    let wrapped: Vec<[f64; 3]> = fs
        .positions
        .iter()
        .map(|p| std::array::from_fn(|a| p[a] - box_nm[a] * (p[a] / box_nm[a]).floor()))
        .collect();
    let axis = |a: usize| wrapped.iter().map(|p| p[a]).collect::<Vec<f64>>();
    let (x, y, z) = (axis(0), axis(1), axis(2));
    // Branch-free, so that the loop vectorises.
    let image = |d: f64, edge: f64| {
        let d = if d > 0.5 * edge { d - edge } else { d };
        if d < -0.5 * edge { d + edge } else { d }
    };
    let n = x.len();
    let within: usize = (0..n)
        .into_par_iter()
        .map(|i| {
            let (xi, yi, zi) = (x[i], y[i], z[i]);
            x[i + 1..]
                .iter()
                .zip(&y[i + 1..])
                .zip(&z[i + 1..])
                .map(|((xj, yj), zj)| {
                    let dx = image(xi - xj, box_nm[0]);
                    let dy = image(yi - yj, box_nm[1]);
                    let dz = image(zi - zj, box_nm[2]);
                    (dx * dx + dy * dy + dz * dz < r * r) as usize
                })
                .sum::<usize>()
        })
        .sum();
    let excluded_within = (0..n)
        .flat_map(|i| fs.exclusions.partners(i).iter().map(move |&j| (i, j)))
        .filter(|&(i, j)| {
            j > i && norm(minimum_image(sub(fs.positions[i], fs.positions[j]), box_nm)) < r
        })
        .count();
    within - excluded_within
}

#[test]
fn fs_list_counts_every_pair_and_is_the_same_on_any_thread_count() {
    let fs = fs();
    let (list_1, pairs_1) = pool(1).install(|| {
        let list =
            PairList::build(&fs.positions, fs.system.box_nm, 1.2, 0.1, &fs.exclusions).unwrap();
        let pairs = list.atom_pairs();
        (list, pairs)
    });
    let pairs_2 = pool(2).install(|| {
        PairList::build(&fs.positions, fs.system.box_nm, 1.2, 0.1, &fs.exclusions)
            .unwrap()
            .atom_pairs()
    });
    assert!(pairs_1 == pairs_2, "the list depends on the thread count");
    let expected = fs_brute_force_count(&fs, 1.3);
    println!(
        "FS: {} pairs within 1.3 nm (brute force {expected}) in {} cluster pairs, {} tile rows",
        list_1.n_pairs(),
        list_1.n_cluster_pairs(),
        list_1.n_tile_rows()
    );
    assert_eq!(list_1.n_pairs(), expected);
    assert_eq!(pairs_1.len(), expected);
    // No pair twice (so the count cannot hide a duplicate standing in for a missing pair).
    let n = fs.positions.len() as u64;
    let mut keys: Vec<u64> = pairs_1
        .iter()
        .map(|&[i, j]| i.min(j) as u64 * n + i.max(j) as u64)
        .collect();
    keys.par_sort_unstable();
    assert!(
        keys.windows(2).all(|w| w[0] != w[1]),
        "a pair appears twice"
    );
}

#[test]
fn fs_mixed_precision_against_double_and_thread_counts() {
    let fs = fs();
    let list = PairList::build(&fs.positions, fs.system.box_nm, 1.2, 0.1, &fs.exclusions).unwrap();
    let run = |threads: usize, precision: Precision, kernel: MixedKernel| {
        pool(threads).install(|| {
            pair_sum(
                &list,
                &fs.system,
                &fs.positions,
                fs_settings(),
                precision,
                kernel,
            )
        })
    };
    let double = run(2, Precision::Double, MixedKernel::Portable);
    assert!(
        same_bits(&double, &run(1, Precision::Double, MixedKernel::Portable)),
        "double precision depends on the thread count"
    );
    let force_rms = rms(&double.forces);
    let trace = |w: &Tensor3| w[0][0] + w[1][1] + w[2][2];
    let mut mixed_runs = Vec::new();
    for kernel in kernels() {
        let mixed = run(2, Precision::Mixed, kernel);
        assert!(
            same_bits(&mixed, &run(1, Precision::Mixed, kernel)),
            "{kernel:?} depends on the thread count"
        );
        let (max, rms_error) = force_errors(&mixed.forces, &double.forces);
        let (d_lj, d_coulomb) = (
            mixed.lennard_jones - double.lennard_jones,
            mixed.coulomb - double.coulomb,
        );
        let d_virial = (0..3)
            .flat_map(|a| (0..3).map(move |b| (a, b)))
            .map(|(a, b)| (mixed.virial[a][b] - double.virial[a][b]).abs())
            .fold(0.0, f64::max);
        println!(
            "FS mixed ({kernel:?}) − double: LJ {d_lj:+.4} of {:.2} kJ/mol, real-space Coulomb {d_coulomb:+.4} of {:.2} kJ/mol, \
             force error max {:.2e} RMS {:.2e} × force RMS {force_rms:.1} kJ/mol/nm, virial max |ΔW| {d_virial:.3} (trace {:.1}) kJ/mol",
            double.lennard_jones,
            double.coulomb,
            max / force_rms,
            rms_error / force_rms,
            trace(&double.virial),
        );
        assert!(d_lj.abs() < 0.1, "LJ {d_lj}");
        assert!(d_coulomb.abs() < 0.5, "Coulomb {d_coulomb}");
        assert!(max < 2e-5 * force_rms, "max force error {max}");
        assert!(rms_error < 3e-6 * force_rms, "RMS force error {rms_error}");
        assert!(d_virial < 1e-5 * trace(&double.virial).abs());
        mixed_runs.push((kernel, mixed));
    }
    // AVX2 and portable code: the same within f32 rounding.
    if let [(_, portable), (_, avx2)] = &mixed_runs[..] {
        let (max, _) = force_errors(&avx2.forces, &portable.forces);
        println!(
            "AVX2 − portable: LJ {:+.2e}, Coulomb {:+.2e} kJ/mol, max force difference {:.2e} × RMS",
            avx2.lennard_jones - portable.lennard_jones,
            avx2.coulomb - portable.coulomb,
            max / force_rms
        );
        assert!((avx2.lennard_jones - portable.lennard_jones).abs() < 0.1);
        assert!((avx2.coulomb - portable.coulomb).abs() < 0.5);
        assert!(max < 1e-5 * force_rms);
    }
}

/// A resumed run rebuilds its list from other positions than the run it continues. Double
/// precision does not notice (canonical per-atom order); mixed precision continues bitwise when
/// the evaluator rebuilds from the positions of the original build.
#[test]
fn double_ignores_the_build_positions_and_mixed_resumes_from_them() {
    use md::evaluator::{Electrostatics, Evaluation, ForceEvaluator, ForceGroup, ForceSettings};
    let box_nm = [3.3, 3.4, 3.2];
    let (system, start) = random_box(box_nm, 1000, 21);
    // Every atom moved by less than a quarter of the buffer (0.1 nm): both lists stay valid.
    let mut state = 5u64;
    let later: Vec<Vec3> = start
        .iter()
        .map(|p| {
            std::array::from_fn(|a| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                p[a] + 0.028 * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
            })
        })
        .collect();
    let exclusions = ExclusionTable::new(1000, &system.exclusions);
    let settings = CutoffSettings {
        cutoff_nm: 1.2,
        switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
        ewald_alpha_per_nm: 2.9,
    };
    let from_start = PairList::build(&start, box_nm, 1.2, 0.1, &exclusions).unwrap();
    let from_later = PairList::build(&later, box_nm, 1.2, 0.1, &exclusions).unwrap();
    assert!(!from_start.needs_rebuild(&later));
    let double = |list: &PairList| {
        pair_sum(
            list,
            &system,
            &later,
            settings,
            Precision::Double,
            MixedKernel::Portable,
        )
    };
    assert!(same_bits(&double(&from_start), &double(&from_later)));
    for kernel in kernels() {
        let mixed =
            |list: &PairList| pair_sum(list, &system, &later, settings, Precision::Mixed, kernel);
        let (a, b) = (mixed(&from_start), mixed(&from_later));
        // Not bitwise (other clusters, other order), but the same within f32 rounding.
        assert!((a.coulomb - b.coulomb).abs() < 1e-6 * a.coulomb.abs().max(1.0));
    }
    // Through the evaluator: a run, and a "resume" that restores the list of the run.
    let force_settings = ForceSettings {
        cutoff_nm: 1.2,
        switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
        pair_buffer_nm: 0.1,
        electrostatics: Electrostatics::Pme {
            grid: [32, 32, 32],
            order: 4,
            ewald_tolerance: 1e-5,
        },
        precision: Precision::Mixed,
    };
    let mut run = ForceEvaluator::new(system.clone(), force_settings).unwrap();
    let mut out = Evaluation::new(1000);
    run.evaluate(&start, &[ForceGroup::ShortRange], &mut out)
        .unwrap();
    let reference = run.pair_list_reference().unwrap().to_vec();
    run.evaluate(&later, &[ForceGroup::ShortRange], &mut out)
        .unwrap();
    assert_eq!(run.pair_list_builds(), 1);
    let mut resumed = ForceEvaluator::new(system, force_settings).unwrap();
    resumed.restore_pair_list(&reference).unwrap();
    let mut out_resumed = Evaluation::new(1000);
    resumed
        .evaluate(&later, &[ForceGroup::ShortRange], &mut out_resumed)
        .unwrap();
    assert_eq!(resumed.pair_list_builds(), 1);
    let bits = |e: &Evaluation| {
        let mut v: Vec<u64> = e.forces.iter().flatten().map(|f| f.to_bits()).collect();
        v.extend(e.virial.iter().flatten().map(|w| w.to_bits()));
        v.push(e.energies.total().to_bits());
        v
    };
    assert!(
        bits(&out) == bits(&out_resumed),
        "the restored list gives other forces"
    );
}

/// More than 16 Lennard-Jones types: the AVX2 kernel gathers from the table instead of
/// permuting a 16-wide row.
#[test]
fn many_lennard_jones_types() {
    let box_nm = [3.2, 3.3, 3.1];
    let (mut system, positions) = random_box(box_nm, 900, 31);
    let n_types = 23;
    let sigma: Vec<f64> = (0..n_types).map(|t| 0.2 + 0.01 * t as f64).collect();
    let epsilon: Vec<f64> = (0..n_types).map(|t| 0.1 + 0.03 * t as f64).collect();
    system.lennard_jones = LennardJonesTable::lorentz_berthelot(
        (0..900).map(|i| ((i * 7) % n_types) as u16).collect(),
        &sigma,
        &epsilon,
    );
    let exclusions = ExclusionTable::new(900, &system.exclusions);
    let list = PairList::build(&positions, box_nm, 1.2, 0.1, &exclusions).unwrap();
    let settings = CutoffSettings {
        cutoff_nm: 1.2,
        switch: LennardJonesSwitch::Potential { switch_nm: 1.0 },
        ewald_alpha_per_nm: 2.9,
    };
    let (lj, coulomb) = brute_force_energy(&system, &positions, settings, &exclusions);
    let double = pair_sum(
        &list,
        &system,
        &positions,
        settings,
        Precision::Double,
        MixedKernel::Portable,
    );
    assert!((double.lennard_jones - lj).abs() < 1e-9 * lj.abs().max(1.0));
    let force_rms = rms(&double.forces);
    for kernel in kernels() {
        let mixed = pair_sum(
            &list,
            &system,
            &positions,
            settings,
            Precision::Mixed,
            kernel,
        );
        let (max, _) = force_errors(&mixed.forces, &double.forces);
        println!(
            "{n_types} types, {kernel:?}: ΔLJ {:+.2e} of {lj:.3}, ΔCoulomb {:+.2e} kJ/mol, max force error {:.1e} × RMS",
            mixed.lennard_jones - lj,
            mixed.coulomb - coulomb,
            max / force_rms
        );
        assert!((mixed.lennard_jones - lj).abs() < 1e-5 * lj.abs().max(1.0));
        assert!((mixed.coulomb - coulomb).abs() < 1e-5 * coulomb.abs().max(1.0));
        assert!(max < 5e-5 * force_rms);
    }
}
