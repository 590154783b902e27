//! Smooth PME reciprocal sum: against a converged direct Ewald sum, its own finite differences
//! (forces and virial), thread-count reproducibility, and OpenMM's Reference platform on the FS
//! system.

use std::path::PathBuf;
use std::time::Instant;

use md::ewald;
use md::pme::{PmeSettings, ReciprocalPme, ewald_alpha_per_nm, grid_for_spacing, self_energy_kj};

type Vec3 = [f64; 3];

/// SplitMix64: a small deterministic generator for test configurations.
struct SplitMix(u64);

impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

const SMALL_BOX: Vec3 = [2.0, 2.3, 2.6];

/// `n` charges in [−1, 1] made neutral, at random positions; a few lie outside the box (up to
/// half a box away) to exercise the wrapping.
fn random_neutral_system(n: usize, box_nm: Vec3, seed: u64) -> (Vec<Vec3>, Vec<f64>) {
    let mut rng = SplitMix(seed);
    let positions: Vec<Vec3> = (0..n)
        .map(|i| {
            let outside = if i % 7 == 0 { 1.0 } else { 0.0 };
            std::array::from_fn(|d| (rng.next_f64() * (1.0 + outside) - 0.5 * outside) * box_nm[d])
        })
        .collect();
    let mut charges: Vec<f64> = (0..n).map(|_| 2.0 * rng.next_f64() - 1.0).collect();
    let mean = charges.iter().sum::<f64>() / n as f64;
    charges.iter_mut().for_each(|q| *q -= mean);
    (positions, charges)
}

fn diagonal_box(box_nm: Vec3) -> [Vec3; 3] {
    [
        [box_nm[0], 0.0, 0.0],
        [0.0, box_nm[1], 0.0],
        [0.0, 0.0, box_nm[2]],
    ]
}

fn pme_energy_forces(
    box_nm: Vec3,
    settings: PmeSettings,
    positions: &[Vec3],
    charges: &[f64],
) -> (f64, Vec<Vec3>, [Vec3; 3]) {
    let mut pme = ReciprocalPme::new(box_nm, settings).unwrap();
    let mut forces = vec![[0.0; 3]; positions.len()];
    let mut virial = [[0.0; 3]; 3];
    let energy = pme.compute(positions, charges, &mut forces, &mut virial);
    (energy, forces, virial)
}

/// The converged reciprocal Ewald sum (all wave vectors with exp(−π²m²/α²) > 1e-22).
fn ewald_reciprocal(
    box_vectors: [Vec3; 3],
    alpha: f64,
    positions: &[Vec3],
    charges: &[f64],
) -> (f64, Vec<Vec3>) {
    let kmax = ewald::reciprocal_kmax(box_vectors, alpha, 1e-22);
    let mut forces = vec![[0.0; 3]; positions.len()];
    let energy = ewald::reciprocal_sum(box_vectors, positions, charges, alpha, kmax, &mut forces);
    (energy, forces)
}

fn norm(v: Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn rms(forces: &[Vec3]) -> f64 {
    (forces.iter().map(|f| norm(*f).powi(2)).sum::<f64>() / forces.len() as f64).sqrt()
}

fn max_difference(a: &[Vec3], b: &[Vec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(f, g)| norm([f[0] - g[0], f[1] - g[1], f[2] - g[2]]))
        .fold(0.0, f64::max)
}

#[test]
fn alpha_solves_namd_tolerance() {
    let alpha = ewald_alpha_per_nm(1.2, 1e-6);
    assert!(
        (alpha / 2.882425614399584 - 1.0).abs() < 1e-10,
        "alpha = {alpha:.15}"
    );
    assert!((libm::erfc(alpha * 1.2) / 1e-6 - 1.0).abs() < 1e-12);
}

#[test]
fn grid_sizes_have_small_factors() {
    // 6.2/0.1 = 62 = 2·31 → 63 = 3²·7; 9.1/0.1 = 91 = 7·13 → 96 = 2⁵·3; 2.0/0.1 is exactly 20.
    assert_eq!(grid_for_spacing([6.2, 2.0, 9.1], 0.1), [63, 20, 96]);
    assert_eq!(grid_for_spacing([6.2, 6.2, 9.1], 0.096875), [64, 64, 96]);
}

#[test]
fn settings_are_checked() {
    let settings = |grid, order| PmeSettings {
        grid,
        order,
        alpha_per_nm: 3.0,
    };
    let too_small = ReciprocalPme::new(SMALL_BOX, settings([9, 16, 16], 5));
    assert!(too_small.err().unwrap().contains("at least 2 × order = 10"));
    assert!(ReciprocalPme::new(SMALL_BOX, settings([16, 16, 16], 9)).is_err());
    assert!(ReciprocalPme::new([2.0, 0.0, 2.0], settings([16, 16, 16], 4)).is_err());
    assert!(ReciprocalPme::new(SMALL_BOX, settings([10, 11, 13], 5)).is_ok());
}

/// The direct Ewald sum used as reference is itself converged: real + reciprocal + self does not
/// depend on α.
#[test]
fn direct_ewald_total_is_independent_of_alpha() {
    let (positions, charges) = random_neutral_system(80, SMALL_BOX, 1);
    let cutoff = 2.0;
    let total = |alpha: f64| {
        let mut forces = vec![[0.0; 3]; positions.len()];
        let real =
            ewald::real_space_sum(SMALL_BOX, &positions, &charges, alpha, cutoff, &mut forces);
        let kmax = ewald::reciprocal_kmax(diagonal_box(SMALL_BOX), alpha, 1e-22);
        let recip = ewald::reciprocal_sum(
            diagonal_box(SMALL_BOX),
            &positions,
            &charges,
            alpha,
            kmax,
            &mut forces,
        );
        (real + recip + self_energy_kj(&charges, alpha), forces)
    };
    // erfc(α r_c) < 1e-17 for both.
    let (e1, f1) = total(3.0);
    let (e2, f2) = total(3.6);
    println!("direct Ewald total: {e1:.10} (alpha 3.0) vs {e2:.10} (alpha 3.6) kJ/mol");
    assert!((e1 - e2).abs() < 1e-9 * e1.abs(), "{e1} vs {e2}");
    assert!(max_difference(&f1, &f2) < 1e-8 * rms(&f1));
}

/// PME converges to the direct reciprocal sum as the grid is refined and as the order rises.
#[test]
fn pme_converges_to_direct_ewald() {
    let (positions, charges) = random_neutral_system(150, SMALL_BOX, 2);
    let alpha = 3.0;
    let (reference, reference_forces) =
        ewald_reciprocal(diagonal_box(SMALL_BOX), alpha, &positions, &charges);
    let force_scale = rms(&reference_forces);
    println!("direct Ewald reciprocal energy {reference:.10} kJ/mol, rms force {force_scale:.4}");
    let mut errors = Vec::new();
    for order in [4, 5] {
        for spacing in [0.2, 0.1, 0.05] {
            let grid = grid_for_spacing(SMALL_BOX, spacing).map(|n| n.max(2 * order));
            let settings = PmeSettings {
                grid,
                order,
                alpha_per_nm: alpha,
            };
            let (energy, forces, _) = pme_energy_forces(SMALL_BOX, settings, &positions, &charges);
            let energy_error = ((energy - reference) / reference).abs();
            let force_error = max_difference(&forces, &reference_forces) / force_scale;
            println!(
                "order {order} spacing {spacing} grid {grid:?}: relative energy error {energy_error:.2e}, \
                 max force error / rms force {force_error:.2e}"
            );
            errors.push((order, energy_error, force_error));
        }
    }
    for order in [4, 5] {
        let of_order: Vec<_> = errors.iter().filter(|e| e.0 == order).collect();
        for pair in of_order.windows(2) {
            assert!(pair[1].1 < pair[0].1 && pair[1].2 < pair[0].2, "{errors:?}");
        }
    }
    for i in 0..3 {
        assert!(
            errors[i + 3].1 < errors[i].1 && errors[i + 3].2 < errors[i].2,
            "{errors:?}"
        );
    }
    let finest = errors[5];
    assert!(finest.1 < 1e-6 && finest.2 < 1e-4, "{finest:?}");
}

/// Forces are −∂E/∂r of the mesh energy itself: central differences.
#[test]
fn pme_forces_are_energy_gradient() {
    let (positions, charges) = random_neutral_system(60, SMALL_BOX, 3);
    let settings = PmeSettings {
        grid: [20, 24, 27],
        order: 5,
        alpha_per_nm: 3.0,
    };
    let mut pme = ReciprocalPme::new(SMALL_BOX, settings).unwrap();
    let mut forces = vec![[0.0; 3]; positions.len()];
    let mut virial = [[0.0; 3]; 3];
    pme.compute(&positions, &charges, &mut forces, &mut virial);
    let mut energy_at = |positions: &[Vec3]| {
        let mut scratch = vec![[0.0; 3]; positions.len()];
        pme.compute(positions, &charges, &mut scratch, &mut [[0.0; 3]; 3])
    };
    let step = 1e-5;
    let mut worst: f64 = 0.0;
    for atom in [0, 7, 13, 42] {
        for d in 0..3 {
            let mut displaced = positions.clone();
            displaced[atom][d] += step;
            let plus = energy_at(&displaced);
            displaced[atom][d] -= 2.0 * step;
            let minus = energy_at(&displaced);
            let numeric = -(plus - minus) / (2.0 * step);
            worst = worst.max((numeric - forces[atom][d]).abs());
        }
    }
    let scale = rms(&forces);
    println!("max |F − F_fd| = {worst:.3e} kJ/mol/nm (rms force {scale:.3})");
    assert!(worst < 1e-6 * scale.max(1.0), "{worst} vs rms {scale}");
}

/// virial_ab = −∂E/∂ε_ab under r → (I+ε) r, box → (I+ε) box. The diagonal is checked against
/// central differences of the PME energy itself; the off-diagonal (a shear makes the box
/// triclinic, which PME here does not take) against differences of the direct Ewald energy.
#[test]
fn pme_virial_is_strain_derivative() {
    let (positions, charges) = random_neutral_system(100, SMALL_BOX, 4);
    let alpha = 3.0;
    let settings = PmeSettings {
        grid: [40, 48, 54],
        order: 5,
        alpha_per_nm: alpha,
    };
    let (_, _, virial) = pme_energy_forces(SMALL_BOX, settings, &positions, &charges);
    let step = 1e-5;
    let strained = |strain: [Vec3; 3], sign: f64| {
        let apply = |r: Vec3| -> Vec3 {
            std::array::from_fn(|a| r[a] + sign * (0..3).map(|b| strain[a][b] * r[b]).sum::<f64>())
        };
        let positions: Vec<Vec3> = positions.iter().map(|r| apply(*r)).collect();
        (positions, diagonal_box(SMALL_BOX).map(apply))
    };
    let scale = (0..3).map(|a| virial[a][a].abs()).fold(0.0, f64::max);
    let mut worst_diagonal: f64 = 0.0;
    for a in 0..3 {
        let mut strain = [[0.0; 3]; 3];
        strain[a][a] = step;
        let energy = |sign: f64| {
            let (positions, box_vectors) = strained(strain, sign);
            let box_nm = [box_vectors[0][0], box_vectors[1][1], box_vectors[2][2]];
            pme_energy_forces(box_nm, settings, &positions, &charges).0
        };
        let numeric = -(energy(1.0) - energy(-1.0)) / (2.0 * step);
        worst_diagonal = worst_diagonal.max((numeric - virial[a][a]).abs());
    }
    let mut worst_off_diagonal: f64 = 0.0;
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        let mut strain = [[0.0; 3]; 3];
        strain[a][b] = step;
        let energy = |sign: f64| {
            let (positions, box_vectors) = strained(strain, sign);
            ewald_reciprocal(box_vectors, alpha, &positions, &charges).0
        };
        let numeric = -(energy(1.0) - energy(-1.0)) / (2.0 * step);
        worst_off_diagonal = worst_off_diagonal
            .max((numeric - virial[a][b]).abs())
            .max((virial[a][b] - virial[b][a]).abs());
    }
    println!(
        "virial {virial:?}\nmax diagonal error {worst_diagonal:.3e}, max off-diagonal error \
         {worst_off_diagonal:.3e} kJ/mol (scale {scale:.3})"
    );
    assert!(worst_diagonal < 1e-6 * scale, "{worst_diagonal}");
    assert!(worst_off_diagonal < 1e-5 * scale, "{worst_off_diagonal}");
}

/// Bitwise the same energy, forces and virial on 1, 2 and 3 threads.
#[test]
fn pme_is_bitwise_reproducible_across_thread_counts() {
    let box_nm = [4.0, 4.4, 5.0];
    let (positions, charges) = random_neutral_system(3000, box_nm, 5);
    let settings = PmeSettings {
        grid: [40, 45, 48],
        order: 5,
        alpha_per_nm: 3.2,
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| pme_energy_forces(box_nm, settings, &positions, &charges))
    };
    let (e1, f1, v1) = run(1);
    for threads in [2, 3] {
        let (e, f, v) = run(threads);
        assert_eq!(e.to_bits(), e1.to_bits(), "{threads} threads: {e} vs {e1}");
        assert!(
            f.iter()
                .flatten()
                .zip(f1.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        assert!(
            v.iter()
                .flatten()
                .zip(v1.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }
}

fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/md")
}

fn rows(values: Vec<f64>) -> Vec<Vec3> {
    values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn read_npy(name: &str) -> Vec<Vec3> {
    let bytes = std::fs::read(reference_dir().join(name)).unwrap();
    rows(npyz::NpyFile::new(&bytes[..]).unwrap().into_vec().unwrap())
}

fn read_npz_member(archive: &str, member: &str) -> Vec<Vec3> {
    let file = std::fs::File::open(reference_dir().join(archive)).unwrap();
    let mut archive = npyz::npz::NpzArchive::new(std::io::BufReader::new(file)).unwrap();
    rows(
        archive
            .by_name(member)
            .unwrap()
            .unwrap()
            .into_vec()
            .unwrap(),
    )
}

/// OpenMM 8.6.1 Reference platform, FS bilayer (37001 atoms, 6.2 × 6.2 × 9.1 nm box, 64×64×96
/// grid, order 5): force group 7 is the reciprocal sum plus the self energy.
#[test]
fn pme_matches_openmm_reference_on_fs() {
    const OPENMM_RECIPROCAL_PLUS_SELF: f64 = -2006321.7150325452;
    let system =
        md::system_xml::read_system_xml(&reference_dir().join("fs_system_openmm.xml.gz"), 1 << 30)
            .expect("FS system XML");
    let charges = system.charges_e;
    let positions = read_npy("fs_positions.npy");
    let reference_forces = read_npz_member("fs_forces_by_group.npz", "coulomb_reciprocal");
    let total_forces = read_npy("fs_forces.npy");
    assert_eq!(positions.len(), charges.len());
    let box_nm = [6.2, 6.2, 9.1];
    assert_eq!(system.box_nm, box_nm);
    let alpha = ewald_alpha_per_nm(1.2, 1e-6);
    let settings = PmeSettings {
        grid: [64, 64, 96],
        order: 5,
        alpha_per_nm: alpha,
    };
    let mut pme = ReciprocalPme::new(box_nm, settings).unwrap();
    let mut forces = vec![[0.0; 3]; positions.len()];
    let mut virial = [[0.0; 3]; 3];
    let reciprocal = pme.compute(&positions, &charges, &mut forces, &mut virial);
    let self_energy = self_energy_kj(&charges, alpha);
    let difference = reciprocal + self_energy - OPENMM_RECIPROCAL_PLUS_SELF;
    let force_error = max_difference(&forces, &reference_forces);
    let force_scale = rms(&total_forces);
    println!(
        "FS: E_recip {reciprocal:.10} + E_self {self_energy:.10} = {:.10} kJ/mol; OpenMM \
         {OPENMM_RECIPROCAL_PLUS_SELF:.10}; difference {difference:.3e} kJ/mol",
        reciprocal + self_energy
    );
    println!(
        "FS: max per-atom reciprocal force error {force_error:.3e} kJ/mol/nm = {:.3e} × rms total \
         force {force_scale:.3}; rms reciprocal error {:.3e}",
        force_error / force_scale,
        rms(&forces
            .iter()
            .zip(&reference_forces)
            .map(|(f, g)| [f[0] - g[0], f[1] - g[1], f[2] - g[2]])
            .collect::<Vec<_>>())
    );
    println!("FS: reciprocal virial {virial:?} kJ/mol");
    assert!(difference.abs() < 0.02, "difference {difference} kJ/mol");
    assert!(
        force_error < 1e-4 * force_scale,
        "max force error {force_error}"
    );

    // Time per call (the machine is shared: indicative only).
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let calls = 5;
        let seconds = pool.install(|| {
            pme.compute(&positions, &charges, &mut forces, &mut virial);
            let start = Instant::now();
            for _ in 0..calls {
                pme.compute(&positions, &charges, &mut forces, &mut virial);
            }
            start.elapsed().as_secs_f64() / calls as f64
        });
        println!(
            "FS: compute on {threads} thread(s): {:.1} ms per call",
            1e3 * seconds
        );
    }
}
