//! The pore grid of thesis Eq. 3.1 ([`md::pore_grid`]): the profile and its energy, the grid's
//! points, forces against central finite differences of the energy, the virial against a
//! finite-difference strain derivative with the points fixed, the symmetry of an atom on the
//! axis, nothing beyond the range, atoms pushed out of the pore, and the grids refused.

use md::pore_grid::{CylindricalPore, GridRepulsion, PoreGrid};
use md::units::KJ_PER_KCAL;
use md::vector::{Tensor3, Vec3};

const BOX: Vec3 = [4.0, 4.0, 3.0];

/// A pore of radius 0.5 nm through the middle of the box, from z = 0.9 to 2.1 nm, 0.1 nm grid.
fn pore() -> CylindricalPore {
    CylindricalPore {
        axis_xy_nm: [2.0, 2.0],
        radius_nm: 0.5,
        z_min_nm: 0.9,
        z_max_nm: 2.1,
        spacing_nm: 0.1,
    }
}

/// A deterministic number in [0, 1) from an integer (SplitMix64).
fn unit(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) as f64 / 2f64.powi(64)
}

/// Atoms in and around the pore (within 1.3 nm of the axis, z from 0.4 to 2.6 nm), none of them
/// within reach of a periodic boundary.
fn atoms_near_the_pore(n: usize) -> Vec<Vec3> {
    (0..n as u64)
        .map(|i| {
            let radius = 1.3 * unit(3 * i).sqrt();
            let angle = std::f64::consts::TAU * unit(3 * i + 1);
            [
                2.0 + radius * angle.cos(),
                2.0 + radius * angle.sin(),
                0.4 + 2.2 * unit(3 * i + 2),
            ]
        })
        .collect()
}

fn grid(n_atoms: usize) -> PoreGrid {
    PoreGrid::new(
        &pore(),
        GridRepulsion::thesis(),
        (0..n_atoms).collect(),
        BOX,
    )
    .unwrap()
}

fn evaluate(grid: &PoreGrid, positions: &[Vec3]) -> (f64, Vec<Vec3>, Tensor3) {
    let mut forces = vec![[0.0; 3]; positions.len()];
    let mut virial = [[0.0; 3]; 3];
    let energy = grid.compute(positions, BOX, &mut forces, &mut virial);
    (energy, forces, virial)
}

#[test]
fn the_profile_is_eq_3_1_and_its_energy_integrates_it() {
    let profile = GridRepulsion::thesis();
    // R = σ = 3 Å, F₀ = 8 kcal/mol/Å.
    assert!((profile.plateau_nm - 0.3).abs() < 1e-15);
    assert!((profile.ramp_nm - 0.3).abs() < 1e-15);
    assert!((profile.force_kj_per_mol_nm - 8.0 * KJ_PER_KCAL * 10.0).abs() < 1e-12);
    let f0 = profile.force_kj_per_mol_nm;
    assert_eq!(profile.energy_and_force(0.1).1, f0);
    assert_eq!(profile.energy_and_force(0.3).1, f0);
    assert!((profile.energy_and_force(0.45).1 - 0.5 * f0).abs() < 1e-9);
    assert_eq!(profile.energy_and_force(0.6), (0.0, 0.0));
    assert!((profile.energy_and_force(0.0).0 - f0 * 0.45).abs() < 1e-12);
    // F = −dU/dr everywhere, and U continuous at R and R + σ.
    let h = 1e-7;
    for k in 1..120 {
        let r = 0.005 * k as f64;
        let numeric =
            -(profile.energy_and_force(r + h).0 - profile.energy_and_force(r - h).0) / (2.0 * h);
        let exact = profile.energy_and_force(r).1;
        assert!(
            (numeric - exact).abs() < 1e-5 * f0,
            "r = {r}: {numeric} vs {exact}"
        );
    }
    for r in [0.3, 0.6] {
        let (below, above) = (
            profile.energy_and_force(r - 1e-12).0,
            profile.energy_and_force(r + 1e-12).0,
        );
        assert!((below - above).abs() < 1e-8, "U jumps at {r} nm");
    }
}

#[test]
fn the_grid_fills_the_cylinder() {
    let points = pore().grid_points().unwrap();
    // 81 columns within 0.5 nm of the axis on a 0.1 nm lattice (Gauss's circle problem, n = 5)
    // times 13 layers from 0.9 to 2.1 nm.
    assert_eq!(points.len(), 81 * 13);
    for p in &points {
        let radial = ((p[0] - 2.0).powi(2) + (p[1] - 2.0).powi(2)).sqrt();
        assert!(radial <= 0.5 + 1e-12 && p[2] >= 0.9 && p[2] <= 2.1 + 1e-12);
    }
    assert!(points.contains(&[2.0, 2.0, 0.9]));
}

#[test]
fn forces_are_minus_the_energy_gradient() {
    let positions = atoms_near_the_pore(60);
    let grid = grid(positions.len());
    let (_, forces, _) = evaluate(&grid, &positions);
    let scale = forces
        .iter()
        .map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt())
        .fold(0.0, f64::max);
    assert!(scale > 0.0);
    let h = 1e-7;
    for i in 0..positions.len() {
        for a in 0..3 {
            let mut plus = positions.clone();
            let mut minus = positions.clone();
            plus[i][a] += h;
            minus[i][a] -= h;
            let numeric = -(evaluate(&grid, &plus).0 - evaluate(&grid, &minus).0) / (2.0 * h);
            assert!(
                (numeric - forces[i][a]).abs() < 1e-6 * scale,
                "atom {i} axis {a}: {numeric} vs {}",
                forces[i][a]
            );
        }
    }
}

/// The points are fixed: W_ab = −∂E/∂ε_ab under r_a → r_a + ε r_b of the atoms only.
#[test]
fn the_virial_is_minus_the_strain_derivative_with_the_points_fixed() {
    let positions = atoms_near_the_pore(60);
    let grid = grid(positions.len());
    let (_, _, virial) = evaluate(&grid, &positions);
    let scale = virial.iter().flatten().fold(0.0f64, |m, w| m.max(w.abs()));
    let h = 1e-7;
    for a in 0..3 {
        for b in 0..3 {
            let strained = |eps: f64| {
                let p: Vec<Vec3> = (positions.iter())
                    .map(|&r| {
                        let mut s = r;
                        s[a] += eps * r[b];
                        s
                    })
                    .collect();
                evaluate(&grid, &p).0
            };
            let numeric = -(strained(h) - strained(-h)) / (2.0 * h);
            assert!(
                (numeric - virial[a][b]).abs() < 1e-6 * scale,
                "W_{a}{b} = {} vs {numeric}",
                virial[a][b]
            );
        }
    }
}

/// The per-atom sums are added in atom order: one thread and three give the same bits.
#[test]
fn the_sum_does_not_depend_on_the_number_of_threads() {
    let positions = atoms_near_the_pore(60);
    let grid = grid(positions.len());
    let with_threads = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| evaluate(&grid, &positions))
    };
    let (one, three) = (with_threads(1), with_threads(3));
    assert_eq!(one.0.to_bits(), three.0.to_bits());
    assert_eq!(one.1, three.1);
    assert_eq!(one.2, three.2);
}

#[test]
fn an_atom_on_the_axis_feels_no_lateral_force() {
    let grid = grid(1);
    let f0 = GridRepulsion::thesis().force_kj_per_mol_nm;
    // On a layer, between layers, and near the pore's end (where the axial force is not zero).
    for z in [1.5, 1.45, 2.05] {
        let (energy, forces, _) = evaluate(&grid, &[[2.0, 2.0, z]]);
        assert!(energy > 0.0);
        let [fx, fy, fz] = forces[0];
        assert!(
            fx.abs() < 1e-9 * f0 && fy.abs() < 1e-9 * f0,
            "z = {z}: {fx}, {fy}"
        );
        if z == 2.05 {
            assert!(fz > 1.0 * f0, "pushed out of the end: {fz}");
        }
    }
}

#[test]
fn atoms_inside_are_pushed_out_of_the_pore() {
    let grid = grid(1);
    for (x, y) in [(2.3, 2.0), (2.0, 1.6), (1.75, 2.25)] {
        let (_, forces, _) = evaluate(&grid, &[[x, y, 1.5]]);
        let radial = [x - 2.0, y - 2.0];
        let outward = forces[0][0] * radial[0] + forces[0][1] * radial[1];
        assert!(outward > 0.0, "({x}, {y}): force {:?}", forces[0]);
    }
}

#[test]
fn nothing_beyond_the_range() {
    let grid = grid(3);
    // 0.5 + 0.6 nm from the axis; 0.6 nm below the lowest layer; across the box boundary.
    let far = [
        [3.1 + 1e-9, 2.0, 1.5],
        [2.0, 2.0, 0.3 - 1e-9],
        [0.05, 3.9, 0.1],
    ];
    let (energy, forces, virial) = evaluate(&grid, &far);
    assert_eq!(energy, 0.0);
    assert!(forces.iter().flatten().all(|&f| f == 0.0));
    assert!(virial.iter().flatten().all(|&w| w == 0.0));
}

#[test]
fn an_atom_on_a_grid_point_is_finite() {
    let grid = grid(1);
    let (energy, forces, virial) = evaluate(&grid, &[[2.0, 2.0, 1.5]]);
    assert!(energy.is_finite() && forces[0].iter().all(|f| f.is_finite()));
    assert!(virial.iter().flatten().all(|w| w.is_finite()));
}

#[test]
fn a_grid_that_excludes_everything_is_refused() {
    let mut wide = pore();
    wide.radius_nm = 1.5;
    let error = PoreGrid::new(&wide, GridRepulsion::thesis(), vec![0], BOX).unwrap_err();
    assert!(error.contains("excludes every atom"), "{error}");
    let mut tall = pore();
    (tall.z_min_nm, tall.z_max_nm) = (0.0, 3.0);
    let error = PoreGrid::new(&tall, GridRepulsion::thesis(), vec![0], BOX).unwrap_err();
    assert!(error.contains("z range"), "{error}");
    let mut flat = pore();
    flat.spacing_nm = 0.0;
    assert!(PoreGrid::new(&flat, GridRepulsion::thesis(), vec![0], BOX).is_err());
    let error = PoreGrid::new(&pore(), GridRepulsion::thesis(), vec![1, 1], BOX).unwrap_err();
    assert!(error.contains("twice"), "{error}");
    let error = grid(5).validate(4).unwrap_err();
    assert!(error.contains("out of range"), "{error}");
}

#[test]
fn a_box_too_small_for_the_range_is_refused() {
    let mut thin = pore();
    thin.radius_nm = 0.0;
    (thin.z_min_nm, thin.z_max_nm) = (0.5, 0.5);
    let error =
        PoreGrid::new(&thin, GridRepulsion::thesis(), vec![0], [4.0, 4.0, 1.0]).unwrap_err();
    assert!(error.contains("twice the range"), "{error}");
}
