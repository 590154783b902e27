//! Position restraints and constant forces: forces against central finite differences of the
//! energy, the virial against a finite-difference strain derivative with the reference positions
//! fixed (W_ab = −∂E/∂ε_ab under r → (1 + ε) r, references unchanged), minimum imaging of atoms
//! stored in another periodic image than their reference, per-axis flags and the thesis's
//! 20 kcal/mol/Å² in kJ/mol/nm².

use md::restraints::{ConstantForce, PositionRestraints, THESIS_RESTRAINT_K_KJ_PER_MOL_NM2};
use md::units::KJ_PER_KCAL;
use md::vector::{Tensor3, Vec3};

const BOX: Vec3 = [3.0, 3.5, 4.0];
const N_ATOMS: usize = 40;

/// A deterministic number in [0, 1) from an integer (SplitMix64).
fn unit(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) as f64 / 2f64.powi(64)
}

fn positions() -> Vec<Vec3> {
    (0..N_ATOMS as u64)
        .map(|i| std::array::from_fn(|a| unit(3 * i + a as u64) * BOX[a]))
        .collect()
}

/// Every third atom restrained to a point up to 0.08 nm from its position.
fn restraints(positions: &[Vec3], k: f64, axes: [bool; 3]) -> PositionRestraints {
    let atoms: Vec<usize> = (0..N_ATOMS).step_by(3).collect();
    let reference_nm = atoms
        .iter()
        .map(|&i| {
            std::array::from_fn(|a| {
                positions[i][a] + 0.16 * (unit(1000 + 3 * i as u64 + a as u64) - 0.5)
            })
        })
        .collect();
    PositionRestraints {
        atoms,
        reference_nm,
        k_kj_per_mol_nm2: k,
        axes,
    }
}

/// The same configuration with some restrained atoms stored one or two periodic images away
/// from their reference (as a wrapped trajectory or a diffusing atom would have them).
fn wrapped(positions: &[Vec3]) -> Vec<Vec3> {
    let mut out = positions.to_vec();
    for (n, i) in (0..N_ATOMS).step_by(3).enumerate() {
        let images = [
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 2.0],
            [-1.0, 1.0, -1.0],
            [0.0; 3],
        ][n % 4];
        for a in 0..3 {
            out[i][a] += images[a] * BOX[a];
        }
    }
    out
}

type Compute<'a> = Box<dyn Fn(&[Vec3], Vec3, &mut [Vec3], &mut Tensor3) -> f64 + 'a>;

fn evaluate(term: &Compute, positions: &[Vec3], box_nm: Vec3) -> (f64, Vec<Vec3>, Tensor3) {
    let mut forces = vec![[0.0; 3]; positions.len()];
    let mut virial = [[0.0; 3]; 3];
    let energy = term(positions, box_nm, &mut forces, &mut virial);
    (energy, forces, virial)
}

/// Forces equal −∂E/∂r_i,a by central differences (exact for a quadratic energy, up to
/// rounding), on every atom, restrained or not.
fn check_forces(name: &str, term: &Compute, positions: &[Vec3]) {
    let (_, forces, _) = evaluate(term, positions, BOX);
    let h = 1e-4;
    let mut worst: f64 = 0.0;
    for i in 0..positions.len() {
        for a in 0..3 {
            let displaced = |sign: f64| {
                let mut p = positions.to_vec();
                p[i][a] += sign * h;
                evaluate(term, &p, BOX).0
            };
            let numeric = -(displaced(1.0) - displaced(-1.0)) / (2.0 * h);
            worst = worst.max((numeric - forces[i][a]).abs() / (1.0 + forces[i][a].abs()));
        }
    }
    assert!(worst < 1e-7, "{name}: worst relative force error {worst:e}");
}

/// W_ab = −∂E/∂ε_ab with positions strained, references fixed. `full_tensor`: all nine
/// components with the box unchanged (the configuration must need no imaging, so that the
/// box does not enter); otherwise the diagonal, straining the box with the positions.
fn check_virial(name: &str, term: &Compute, positions: &[Vec3], full_tensor: bool) {
    let (_, _, virial) = evaluate(term, positions, BOX);
    let h = 1e-6;
    let scale = virial.iter().flatten().fold(1.0_f64, |m, v| m.max(v.abs()));
    for a in 0..3 {
        for b in 0..3 {
            if !full_tensor && a != b {
                continue;
            }
            let strained = |sign: f64| {
                let e = sign * h;
                let p: Vec<Vec3> = positions
                    .iter()
                    .map(|r| {
                        let mut s = *r;
                        s[a] += e * r[b];
                        s
                    })
                    .collect();
                let mut box_nm = BOX;
                if !full_tensor {
                    box_nm[a] *= 1.0 + e;
                }
                evaluate(term, &p, box_nm).0
            };
            let numeric = -(strained(1.0) - strained(-1.0)) / (2.0 * h);
            let error = (numeric - virial[a][b]).abs() / scale;
            assert!(
                error < 1e-6,
                "{name}: W[{a}][{b}] analytic {} numeric {numeric} (relative {error:e})",
                virial[a][b]
            );
        }
    }
}

fn restraint_term(restraints: &PositionRestraints) -> Compute<'_> {
    Box::new(move |p, b, f, w| restraints.compute(p, b, f, w))
}

#[test]
fn restraint_forces_and_virial_by_finite_differences() {
    let r = positions();
    for axes in [[true; 3], [false, false, true], [true, false, true]] {
        let restraints = restraints(&r, THESIS_RESTRAINT_K_KJ_PER_MOL_NM2, axes);
        let term = restraint_term(&restraints);
        let name = format!("restraints {axes:?}");
        check_forces(&name, &term, &r);
        check_virial(&name, &term, &r, true);
        let w = wrapped(&r);
        check_forces(&format!("{name}, wrapped"), &term, &w);
        check_virial(&format!("{name}, wrapped"), &term, &w, false);
    }
}

#[test]
fn restraints_minimum_image_the_displacement() {
    let r = positions();
    let restraints = restraints(&r, 1000.0, [true; 3]);
    let term = restraint_term(&restraints);
    let (e, f, w) = evaluate(&term, &r, BOX);
    let (e_wrapped, f_wrapped, w_wrapped) = evaluate(&term, &wrapped(&r), BOX);
    // No jump: the wrapped atoms are restrained through the boundary, energy, forces and the
    // virial (computed on the image nearest the reference) are the same.
    assert!(e > 0.0);
    assert!(
        (e - e_wrapped).abs() < 1e-12 * e.abs().max(1.0),
        "{e} vs {e_wrapped}"
    );
    for (a, b) in f.iter().zip(&f_wrapped) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-9, "{a:?} vs {b:?}");
        }
    }
    for (a, b) in w.iter().flatten().zip(w_wrapped.iter().flatten()) {
        assert!((a - b).abs() < 1e-9, "{w:?} vs {w_wrapped:?}");
    }
    // Without a box (non-periodic axes) the wrapped atoms are pulled back across the box.
    let (e_vacuum, _, _) = evaluate(&term, &wrapped(&r), [0.0; 3]);
    assert!(e_vacuum > 1e3 * e, "{e_vacuum} vs {e}");
    // Energy by hand.
    let mut expected = 0.0;
    for (&i, reference) in restraints.atoms.iter().zip(&restraints.reference_nm) {
        for a in 0..3 {
            expected += 0.5 * 1000.0 * (r[i][a] - reference[a]).powi(2);
        }
    }
    assert!((e - expected).abs() < 1e-12 * expected);
}

#[test]
fn z_only_restraints_leave_x_and_y_free() {
    let r = positions();
    let all = restraints(&r, 500.0, [true; 3]);
    let z_only = all.clone().with_axes([false, false, true]);
    let (e_all, _, _) = evaluate(&restraint_term(&all), &r, BOX);
    let (e_z, f_z, w_z) = evaluate(&restraint_term(&z_only), &r, BOX);
    let mut expected = 0.0;
    for (&i, reference) in all.atoms.iter().zip(&all.reference_nm) {
        expected += 0.5 * 500.0 * (r[i][2] - reference[2]).powi(2);
        assert_eq!(f_z[i][0], 0.0);
        assert_eq!(f_z[i][1], 0.0);
        assert!((f_z[i][2] + 500.0 * (r[i][2] - reference[2])).abs() < 1e-12);
    }
    assert!((e_z - expected).abs() < 1e-12 * expected);
    assert!(e_z < e_all);
    // Only forces along z: the x and y rows of the virial are zero.
    assert_eq!(w_z[0], [0.0; 3]);
    assert_eq!(w_z[1], [0.0; 3]);
    assert!(w_z[2].iter().any(|&v| v != 0.0));
    // Sliding every atom in x/y (even through the boundary) costs nothing.
    let slid: Vec<Vec3> = r.iter().map(|p| [p[0] + 2.2, p[1] - 5.0, p[2]]).collect();
    let (e_slid, _, _) = evaluate(&restraint_term(&z_only), &slid, BOX);
    assert!((e_slid - e_z).abs() < 1e-12 * e_z);
}

#[test]
fn thesis_force_constant_in_kj_per_mol_nm2() {
    // NAMD's 20 kcal/mol/Å² in E = k d² is k = 2 · 20 · 4.184 kJ/mol / (0.1 nm)² in ½ k d².
    assert!((THESIS_RESTRAINT_K_KJ_PER_MOL_NM2 - 16_736.0).abs() < 1e-9);
    assert!((THESIS_RESTRAINT_K_KJ_PER_MOL_NM2 - 2.0 * 20.0 * KJ_PER_KCAL * 100.0).abs() < 1e-9);
    // One atom 1 Å from its reference: NAMD's 20 kcal/mol/Å² · (1 Å)² = 20 kcal/mol, force
    // 2 · 20 kcal/mol/Å back towards it.
    let restraints = PositionRestraints {
        atoms: vec![0],
        reference_nm: vec![[1.0, 1.0, 1.0]],
        k_kj_per_mol_nm2: THESIS_RESTRAINT_K_KJ_PER_MOL_NM2,
        axes: [true; 3],
    };
    let mut forces = vec![[0.0; 3]];
    let mut virial = [[0.0; 3]; 3];
    let energy = restraints.compute(&[[1.0, 1.0, 1.1]], BOX, &mut forces, &mut virial);
    assert!(
        (energy / KJ_PER_KCAL - 20.0).abs() < 1e-9,
        "{energy} kJ/mol"
    );
    let force_kcal_per_mol_angstrom = forces[0][2] / KJ_PER_KCAL / 10.0;
    assert!((force_kcal_per_mol_angstrom + 40.0).abs() < 1e-9);
    assert_eq!(&forces[0][..2], &[0.0, 0.0]);
}

#[test]
fn restraints_from_current_positions_have_no_energy() {
    let r = positions();
    let restraints = PositionRestraints::at_current_positions(
        vec![1, 5, 7],
        &r,
        THESIS_RESTRAINT_K_KJ_PER_MOL_NM2,
    );
    assert_eq!(restraints.reference_nm, vec![r[1], r[5], r[7]]);
    assert_eq!(restraints.axes, [true; 3]);
    let (e, f, w) = evaluate(&restraint_term(&restraints), &r, BOX);
    assert_eq!(e, 0.0);
    assert!(f.iter().flatten().all(|&v| v == 0.0));
    assert!(w.iter().flatten().all(|&v| v == 0.0));
    restraints.validate(N_ATOMS).unwrap();
}

#[test]
fn restraint_validation() {
    let r = positions();
    let good = restraints(&r, 1.0, [true; 3]);
    good.validate(N_ATOMS).unwrap();
    let mut bad = good.clone();
    bad.atoms[2] = N_ATOMS;
    assert!(
        bad.validate(N_ATOMS)
            .unwrap_err()
            .0
            .contains("out of range")
    );
    let mut bad = good.clone();
    bad.atoms[2] = bad.atoms[1];
    assert!(bad.validate(N_ATOMS).unwrap_err().0.contains("twice"));
    let mut bad = good.clone();
    bad.reference_nm.pop();
    assert!(
        bad.validate(N_ATOMS)
            .unwrap_err()
            .0
            .contains("reference positions")
    );
    let mut bad = good.clone();
    bad.k_kj_per_mol_nm2 = -1.0;
    assert!(bad.validate(N_ATOMS).unwrap_err().0.contains("≥ 0"));
    let mut bad = good;
    bad.reference_nm[0][1] = f64::NAN;
    assert!(bad.validate(N_ATOMS).unwrap_err().0.contains("not finite"));
}

fn pull() -> ConstantForce {
    ConstantForce {
        atoms: (0..N_ATOMS).filter(|i| i % 4 != 1).collect(),
        force_kj_per_mol_nm: [3.0, -1.5, 25.0],
    }
}

#[test]
fn constant_force_by_finite_differences() {
    let pull = pull();
    let term: Compute = Box::new(|p, b, f, w| pull.compute(p, b, f, w));
    let r = positions();
    check_forces("constant force", &term, &r);
    check_virial("constant force", &term, &r, true);
    let (energy, forces, _) = evaluate(&term, &r, BOX);
    for (i, f) in forces.iter().enumerate() {
        let expected = if i % 4 != 1 {
            pull.force_kj_per_mol_nm
        } else {
            [0.0; 3]
        };
        assert_eq!(*f, expected);
    }
    let sum: Vec3 = std::array::from_fn(|a| pull.atoms.iter().map(|&i| r[i][a]).sum());
    let expected = -(0..3)
        .map(|a| pull.force_kj_per_mol_nm[a] * sum[a])
        .sum::<f64>();
    assert!((energy - expected).abs() < 1e-12 * expected.abs());
}

#[test]
fn constant_force_energy_is_minus_the_work_on_unwrapped_positions() {
    let pull = pull();
    let term: Compute = Box::new(|p, b, f, w| pull.compute(p, b, f, w));
    let r = positions();
    // Move every pushed atom by a different displacement: ΔE = −F · Σ Δr_i.
    let moved: Vec<Vec3> = r
        .iter()
        .enumerate()
        .map(|(i, p)| [p[0] + 0.01 * i as f64, p[1] - 0.2, p[2] + 1.5])
        .collect();
    let work: f64 = pull
        .atoms
        .iter()
        .map(|&i| {
            (0..3)
                .map(|a| pull.force_kj_per_mol_nm[a] * (moved[i][a] - r[i][a]))
                .sum::<f64>()
        })
        .sum();
    let delta = evaluate(&term, &moved, BOX).0 - evaluate(&term, &r, BOX).0;
    assert!(
        (delta + work).abs() < 1e-9 * work.abs(),
        "{delta} vs {work}"
    );
    // Wrapping one pushed atom through the z boundary changes the energy by F_z · L_z (why the
    // energy is only meaningful on unwrapped positions); the forces do not change.
    let mut rewrapped = r.clone();
    rewrapped[0][2] -= BOX[2];
    let (e0, f0, _) = evaluate(&term, &r, BOX);
    let (e1, f1, _) = evaluate(&term, &rewrapped, BOX);
    assert!((e1 - e0 - pull.force_kj_per_mol_nm[2] * BOX[2]).abs() < 1e-9);
    assert_eq!(f0, f1);
}

#[test]
fn constant_force_validation() {
    pull().validate(N_ATOMS).unwrap();
    let mut bad = pull();
    bad.atoms.push(N_ATOMS + 3);
    assert!(
        bad.validate(N_ATOMS)
            .unwrap_err()
            .0
            .contains("out of range")
    );
    let mut bad = pull();
    bad.atoms.push(0);
    assert!(bad.validate(N_ATOMS).unwrap_err().0.contains("twice"));
    let mut bad = pull();
    bad.force_kj_per_mol_nm[0] = f64::INFINITY;
    assert!(bad.validate(N_ATOMS).unwrap_err().0.contains("not finite"));
}
