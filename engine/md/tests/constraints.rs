//! SETTLE for rigid TIP3P water and SHAKE/RATTLE for bonds to hydrogen: geometry, velocity
//! constraints, momentum, virial, failures, degrees of freedom, thread-count independence and the
//! FS bilayer's 7,299 waters.

mod common;

use std::path::Path;
use std::time::Instant;

use md::constraints::{ConstraintError, Constraints, Stage};
use md::system::{DistanceConstraint, LennardJonesTable, System};
use md::vector::{Tensor3, Vec3, add, cross, dot, norm, scale, sub};

const OH_NM: f64 = 0.09572;
const HH_NM: f64 = 0.15139;
const M_O: f64 = 15.9994;
const M_H: f64 = 1.008;
const M_C: f64 = 12.011;
const M_N: f64 = 14.007;
const CH_NM: f64 = 0.1111;
/// kT at 300 K in kJ/mol; kT/m is then in (nm/ps)².
const KT: f64 = 0.008_314_462_618 * 300.0;
const DT: f64 = 0.002;

/// SplitMix64: a small, seedable generator so the tests need no extra dependency.
struct Random(u64);

impl Random {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gaussian(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    fn gaussian3(&mut self, sigma: f64) -> Vec3 {
        [
            sigma * self.gaussian(),
            sigma * self.gaussian(),
            sigma * self.gaussian(),
        ]
    }
    fn unit(&mut self) -> Vec3 {
        let v = self.gaussian3(1.0);
        scale(v, 1.0 / norm(v))
    }
    /// A random orthonormal pair.
    fn frame(&mut self) -> (Vec3, Vec3) {
        let u = self.unit();
        let w = cross(u, self.unit());
        (u, scale(w, 1.0 / norm(w)))
    }
}

/// Atoms, constraints and a constraint-satisfying configuration with thermal velocities.
#[derive(Default)]
struct Molecules {
    masses: Vec<f64>,
    constraints: Vec<DistanceConstraint>,
    positions: Vec<Vec3>,
    velocities: Vec<Vec3>,
}

impl Molecules {
    fn atom(&mut self, mass: f64, position: Vec3, random: &mut Random) -> usize {
        self.masses.push(mass);
        self.positions.push(position);
        self.velocities.push(random.gaussian3((KT / mass).sqrt()));
        self.masses.len() - 1
    }

    fn constrain(&mut self, i: usize, j: usize, distance_nm: f64) {
        self.constraints.push(DistanceConstraint {
            atoms: [i, j],
            distance_nm,
        });
    }

    /// A TIP3P water at `center`, randomly oriented; constraints listed as OpenMM does
    /// (O–H1, O–H2, H1–H2).
    fn water(&mut self, center: Vec3, random: &mut Random) -> [usize; 3] {
        let (u, w) = random.frame();
        let half_sin = HH_NM / (2.0 * OH_NM);
        let half_cos = (1.0 - half_sin * half_sin).sqrt();
        let o = self.atom(M_O, center, random);
        let h1 = self.atom(
            M_H,
            add(
                center,
                scale(add(scale(u, half_cos), scale(w, half_sin)), OH_NM),
            ),
            random,
        );
        let h2 = self.atom(
            M_H,
            add(
                center,
                scale(sub(scale(u, half_cos), scale(w, half_sin)), OH_NM),
            ),
            random,
        );
        self.constrain(o, h1, OH_NM);
        self.constrain(o, h2, OH_NM);
        self.constrain(h1, h2, HH_NM);
        [o, h1, h2]
    }

    /// A methyl group C(H3) bonded to an unconstrained heavy atom X; only the three C–H bonds are
    /// constrained (one cluster of three constraints sharing C). Returns [X, C, H, H, H].
    fn methyl(&mut self, center: Vec3, random: &mut Random) -> [usize; 5] {
        let (axis, p) = random.frame();
        let q = cross(axis, p);
        let x = self.atom(M_C, add(center, scale(axis, 0.153)), random);
        let c = self.atom(M_C, center, random);
        let tilt = (109.47_f64).to_radians();
        let mut atoms = [x, c, 0, 0, 0];
        for k in 0..3 {
            let phi = k as f64 * std::f64::consts::TAU / 3.0 + 0.1 * random.gaussian();
            let direction = add(
                scale(axis, tilt.cos()),
                scale(add(scale(p, phi.cos()), scale(q, phi.sin())), tilt.sin()),
            );
            let h = self.atom(M_H, add(center, scale(direction, CH_NM)), random);
            self.constrain(c, h, CH_NM);
            atoms[2 + k] = h;
        }
        atoms
    }

    /// A single bond X–H of length `d`.
    fn bond_to_hydrogen(
        &mut self,
        heavy_mass: f64,
        d: f64,
        center: Vec3,
        random: &mut Random,
    ) -> [usize; 2] {
        let x = self.atom(heavy_mass, center, random);
        let h = self.atom(M_H, add(center, scale(random.unit(), d)), random);
        self.constrain(h, x, d);
        [x, h]
    }

    fn system(&self) -> System {
        system_of(self.masses.clone(), self.constraints.clone())
    }
}

fn system_of(masses: Vec<f64>, constraints: Vec<DistanceConstraint>) -> System {
    let n = masses.len();
    System {
        box_nm: [10.0; 3],
        charges_e: vec![0.0; n],
        lennard_jones: LennardJonesTable::lorentz_berthelot(vec![0; n], &[0.3], &[0.0]),
        masses_amu: masses,
        bonds: Vec::new(),
        urey_bradley: Vec::new(),
        angles: Vec::new(),
        torsions: Vec::new(),
        impropers: Vec::new(),
        pairs14: Vec::new(),
        exclusions: Vec::new(),
        constraints,
    }
}

/// `n_waters` waters, `n_methyls` methyls and `n_bonds` X–H bonds on a loose lattice.
fn mixture(n_waters: usize, n_methyls: usize, n_bonds: usize, seed: u64) -> Molecules {
    let mut random = Random(seed);
    let mut molecules = Molecules::default();
    let mut site = 0usize;
    let mut next_center = || {
        site += 1;
        [
            0.5 * (site % 20) as f64,
            0.5 * (site / 20 % 20) as f64,
            0.5 * (site / 400) as f64,
        ]
    };
    for _ in 0..n_waters {
        molecules.water(next_center(), &mut random);
    }
    for _ in 0..n_methyls {
        molecules.methyl(next_center(), &mut random);
    }
    for k in 0..n_bonds {
        let (mass, d) = if k % 2 == 0 {
            (M_O, 0.096)
        } else {
            (M_N, 0.101)
        };
        molecules.bond_to_hydrogen(mass, d, next_center(), &mut random);
    }
    molecules
}

/// Random forces of a typical size (kJ/mol/nm) for a velocity-Verlet-like step.
fn random_forces(n: usize, seed: u64) -> Vec<Vec3> {
    let mut random = Random(seed);
    (0..n).map(|_| random.gaussian3(500.0)).collect()
}

/// The first half of a velocity Verlet step: v ← v + F/(2m) dt, r' ← r + v dt.
fn half_kick_and_drift(molecules: &Molecules, forces: &[Vec3], dt: f64) -> (Vec<Vec3>, Vec<Vec3>) {
    let velocities: Vec<Vec3> = molecules
        .velocities
        .iter()
        .zip(forces)
        .zip(&molecules.masses)
        .map(|((&v, &f), &m)| add(v, scale(f, 0.5 * dt / m)))
        .collect();
    let positions = molecules
        .positions
        .iter()
        .zip(&velocities)
        .map(|(&r, &v)| add(r, scale(v, dt)))
        .collect();
    (positions, velocities)
}

/// Largest |r − d| / d over the constraints.
fn worst_length_error(constraints: &[DistanceConstraint], positions: &[Vec3]) -> f64 {
    constraints
        .iter()
        .map(|c| {
            let r = norm(sub(positions[c.atoms[0]], positions[c.atoms[1]]));
            (r - c.distance_nm).abs() / c.distance_nm
        })
        .fold(0.0, f64::max)
}

/// Largest |(v_i − v_j)·r̂_ij| (nm/ps) over the constraints.
fn worst_bond_velocity(
    constraints: &[DistanceConstraint],
    positions: &[Vec3],
    velocities: &[Vec3],
) -> f64 {
    constraints
        .iter()
        .map(|c| {
            let [i, j] = c.atoms;
            let bond = sub(positions[i], positions[j]);
            dot(sub(velocities[i], velocities[j]), bond).abs() / norm(bond)
        })
        .fold(0.0, f64::max)
}

fn max_abs(tensor: &Tensor3) -> f64 {
    tensor
        .iter()
        .flatten()
        .fold(0.0, |m: f64, x| m.max(x.abs()))
}

/// Σ_i F_i ⊗ r_i with absolute positions (valid because the constraint forces sum to zero).
fn virial_of(forces: &[Vec3], at: &[Vec3]) -> Tensor3 {
    let mut w = [[0.0; 3]; 3];
    for (f, r) in forces.iter().zip(at) {
        for a in 0..3 {
            for b in 0..3 {
                w[a][b] += f[a] * r[b];
            }
        }
    }
    w
}

#[test]
fn settle_holds_tip3p_geometry_and_bond_velocities() {
    let molecules = mixture(24, 0, 0, 1);
    let system = molecules.system();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    assert_eq!((constraints.n_waters(), constraints.n_clusters()), (24, 0));

    let forces = random_forces(system.n_atoms(), 2);
    let (mut positions, mut velocities) = half_kick_and_drift(&molecules, &forces, DT);
    let before = worst_length_error(&system.constraints, &positions);
    constraints
        .apply_positions(
            &molecules.positions,
            &mut positions,
            Some(&mut velocities),
            DT,
            None,
        )
        .unwrap();
    let after = worst_length_error(&system.constraints, &positions);
    eprintln!("SETTLE: relative length error {before:.2e} before, {after:.2e} after");
    assert!(before > 1e-3, "the step must break the geometry ({before})");
    assert!(after < 1e-10, "SETTLE geometry error {after}");

    // The corrected velocities are the displacement over the step.
    for ((r0, r1), v) in molecules.positions.iter().zip(&positions).zip(&velocities) {
        let implied = scale(sub(*r1, *r0), 1.0 / DT);
        assert!(norm(sub(implied, *v)) < 1e-10 * norm(*v).max(1.0));
    }

    // Second half-kick, then the velocity part.
    for ((v, f), m) in velocities.iter_mut().zip(&forces).zip(&system.masses_amu) {
        *v = add(*v, scale(*f, 0.5 * DT / m));
    }
    let momentum = |v: &[Vec3]| {
        v.iter()
            .zip(&system.masses_amu)
            .fold([0.0; 3], |p, (v, m)| add(p, scale(*v, *m)))
    };
    let p_before = momentum(&velocities);
    let bond_velocity_before = worst_bond_velocity(&system.constraints, &positions, &velocities);
    constraints
        .apply_velocities(&positions, &mut velocities, 0.5 * DT, None)
        .unwrap();
    let bond_velocity = worst_bond_velocity(&system.constraints, &positions, &velocities);
    eprintln!(
        "SETTLE velocities: largest bond velocity {bond_velocity_before:.2e} nm/ps before, {bond_velocity:.2e} after"
    );
    assert!(bond_velocity_before > 0.1);
    assert!(bond_velocity < 1e-10, "bond velocity {bond_velocity} nm/ps");
    assert!(norm(sub(momentum(&velocities), p_before)) < 1e-12 * norm(p_before).max(1.0));
}

#[test]
fn settle_agrees_with_converged_shake_and_rattle() {
    let molecules = mixture(10, 0, 0, 3);
    let system = molecules.system();
    let settle = Constraints::new(&system, 1e-10).unwrap();
    let shake = Constraints::without_settle(&system, 1e-13).unwrap();
    assert_eq!((shake.n_waters(), shake.n_clusters()), (0, 10));

    let forces = random_forces(system.n_atoms(), 4);
    let (updated, _) = half_kick_and_drift(&molecules, &forces, DT);
    let mut by_settle = updated.clone();
    let mut by_shake = updated;
    settle
        .apply_positions(&molecules.positions, &mut by_settle, None, DT, None)
        .unwrap();
    shake
        .apply_positions(&molecules.positions, &mut by_shake, None, DT, None)
        .unwrap();
    let difference = by_settle
        .iter()
        .zip(&by_shake)
        .map(|(a, b)| norm(sub(*a, *b)))
        .fold(0.0, f64::max);
    eprintln!("SETTLE vs SHAKE to 1e-13: positions differ by {difference:.2e} nm");
    assert!(difference < 1e-12, "{difference}");

    let mut v_settle = molecules.velocities.clone();
    let mut v_rattle = molecules.velocities.clone();
    settle
        .apply_velocities(&by_settle, &mut v_settle, 0.5 * DT, None)
        .unwrap();
    shake
        .apply_velocities(&by_settle, &mut v_rattle, 0.5 * DT, None)
        .unwrap();
    let difference = v_settle
        .iter()
        .zip(&v_rattle)
        .map(|(a, b)| norm(sub(*a, *b)))
        .fold(0.0, f64::max);
    eprintln!("SETTLE vs RATTLE to 1e-13: velocities differ by {difference:.2e} nm/ps");
    assert!(difference < 1e-11, "{difference}");
}

#[test]
fn shake_and_rattle_converge_on_methyls_and_single_bonds() {
    let molecules = mixture(0, 12, 12, 5);
    let system = molecules.system();
    let tolerance = 1e-10;
    let constraints = Constraints::new(&system, tolerance).unwrap();
    assert_eq!(constraints.n_waters(), 0);
    assert_eq!(constraints.n_clusters(), 24);
    assert_eq!(constraints.largest_cluster(), 3);
    assert_eq!(constraints.n_cluster_constraints(), 12 * 3 + 12);

    let forces = random_forces(system.n_atoms(), 6);
    let (mut positions, mut velocities) = half_kick_and_drift(&molecules, &forces, DT);
    let updated = positions.clone();
    let before = worst_length_error(&system.constraints, &positions);
    constraints
        .apply_positions(
            &molecules.positions,
            &mut positions,
            Some(&mut velocities),
            DT,
            None,
        )
        .unwrap();
    let after = worst_length_error(&system.constraints, &positions);
    eprintln!("SHAKE: relative length error {before:.2e} before, {after:.2e} after");
    assert!(before > 1e-3);
    assert!(after <= tolerance, "SHAKE length error {after}");

    // The heavy atom X of each methyl carries no constraint: untouched, bit for bit.
    let constrained: std::collections::HashSet<usize> =
        system.constraints.iter().flat_map(|c| c.atoms).collect();
    for atom in (0..system.n_atoms()).filter(|a| !constrained.contains(a)) {
        assert_eq!(positions[atom], updated[atom]);
    }

    let bond_velocity_before = worst_bond_velocity(&system.constraints, &positions, &velocities);
    constraints
        .apply_velocities(&positions, &mut velocities, 0.5 * DT, None)
        .unwrap();
    // RATTLE's tolerance is on |v_ij · r_ij| / |r_ij|² per ps; in nm/ps that is ≤ tol · d.
    let bond_velocity = worst_bond_velocity(&system.constraints, &positions, &velocities);
    eprintln!(
        "RATTLE: largest bond velocity {bond_velocity_before:.2e} nm/ps before, {bond_velocity:.2e} after"
    );
    assert!(bond_velocity_before > 0.1);
    assert!(bond_velocity <= tolerance * 0.11, "{bond_velocity}");
}

#[test]
fn constraint_forces_conserve_momentum_and_give_the_virial() {
    let molecules = mixture(20, 10, 10, 7);
    let system = molecules.system();
    let masses = &system.masses_amu;
    let constraints = Constraints::new(&system, 1e-12).unwrap();
    let forces = random_forces(system.n_atoms(), 8);
    let (updated, half_velocities) = half_kick_and_drift(&molecules, &forces, DT);

    // Position stage: F_i = m_i Δ_i / dt², acting from the reference positions.
    let mut positions = updated.clone();
    let mut virial = [[0.0; 3]; 3];
    constraints
        .apply_positions(
            &molecules.positions,
            &mut positions,
            None,
            DT,
            Some(&mut virial),
        )
        .unwrap();
    let constraint_forces: Vec<Vec3> = positions
        .iter()
        .zip(&updated)
        .zip(masses)
        .map(|((r, u), m)| scale(sub(*r, *u), m / (DT * DT)))
        .collect();
    check_forces_and_virial(
        "positions",
        &constraint_forces,
        &molecules.positions,
        &virial,
    );

    // Velocity stage: F_i = m_i Δv_i / τ, acting from the constrained positions.
    let tau = 0.5 * DT;
    let mut velocities = half_velocities;
    let old = velocities.clone();
    let mut virial = [[0.0; 3]; 3];
    constraints
        .apply_velocities(&positions, &mut velocities, tau, Some(&mut virial))
        .unwrap();
    let constraint_forces: Vec<Vec3> = velocities
        .iter()
        .zip(&old)
        .zip(masses)
        .map(|((v, u), m)| scale(sub(*v, *u), m / tau))
        .collect();
    check_forces_and_virial("velocities", &constraint_forces, &positions, &virial);
}

fn check_forces_and_virial(stage: &str, forces: &[Vec3], at: &[Vec3], virial: &Tensor3) {
    let total = forces.iter().fold([0.0; 3], |s, f| add(s, *f));
    let size: f64 = forces.iter().map(|f| norm(*f)).sum();
    assert!(size > 1e3, "{stage}: the constraints must act ({size})");
    assert!(
        norm(total) < 1e-12 * size,
        "{stage}: net constraint force {total:?} of {size}"
    );
    // Forces along bonds exert no torque.
    let torque = forces
        .iter()
        .zip(at)
        .fold([0.0; 3], |s, (f, r)| add(s, cross(*r, *f)));
    let independent = virial_of(forces, at);
    let scale_w = max_abs(&independent);
    let mut difference: f64 = 0.0;
    let mut asymmetry: f64 = 0.0;
    for a in 0..3 {
        for b in 0..3 {
            difference = difference.max((virial[a][b] - independent[a][b]).abs());
            asymmetry = asymmetry.max((virial[a][b] - virial[b][a]).abs());
        }
    }
    eprintln!(
        "{stage}: |ΣF| {:.1e} of Σ|F| {size:.1e} kJ/mol/nm, torque {:.1e}, virial {scale_w:.3e} kJ/mol, differs by {difference:.1e}, asymmetry {asymmetry:.1e}",
        norm(total),
        norm(torque)
    );
    assert!(norm(torque) < 1e-10 * size, "{stage}: torque {torque:?}");
    assert!(
        difference < 1e-9 * scale_w,
        "{stage}: virial {virial:?} vs {independent:?}"
    );
    assert!(
        asymmetry < 1e-9 * scale_w,
        "{stage}: asymmetric virial {virial:?}"
    );
}

#[test]
fn unsolvable_configurations_fail_naming_the_atoms() {
    let molecules = mixture(3, 1, 1, 9);
    let system = molecules.system();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let reference = &molecules.positions;
    let try_positions = |constraints: &Constraints, updated: &[Vec3]| {
        let mut positions = updated.to_vec();
        let mut velocities = molecules.velocities.clone();
        let mut virial = [[0.0; 3]; 3];
        let result = constraints.apply_positions(
            reference,
            &mut positions,
            Some(&mut velocities),
            DT,
            Some(&mut virial),
        );
        // Nothing is written on failure: no NaN, no partial update.
        if result.is_err() {
            let bits = |v: &[Vec3]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&positions), bits(updated));
            assert_eq!(velocities, molecules.velocities);
            assert_eq!(virial, [[0.0; 3]; 3]);
        }
        result
    };

    // Water 1 (atoms 3, 4, 5): its first hydrogen moved 1 nm along the water's normal, or 1 nm in
    // its plane across the O–H1 bond. (A 1 nm stretch along the bond itself is solvable: the
    // constraint force pulls it straight back.)
    let [o, h1, h2] = [3, 4, 5];
    let normal = cross(
        sub(reference[h1], reference[o]),
        sub(reference[h2], reference[o]),
    );
    let normal = scale(normal, 1.0 / norm(normal));
    let along = sub(reference[h1], reference[o]);
    let along = scale(along, 1.0 / norm(along));
    let across = cross(normal, along);
    let oblique = scale(add(add(normal, across), along), 1.0 / 3f64.sqrt());
    for direction in [
        normal,
        scale(normal, -1.0),
        across,
        scale(across, -1.0),
        oblique,
    ] {
        let mut updated = reference.clone();
        updated[h1] = add(updated[h1], direction);
        let error = try_positions(&constraints, &updated).unwrap_err();
        let message = error.to_string();
        eprintln!("{message}");
        assert!(
            matches!(
                error,
                ConstraintError::Settle {
                    stage: Stage::Positions,
                    water: 1,
                    atoms: [3, 4, 5],
                    constraints: [3, 4, 5],
                    ..
                }
            ),
            "{error:?}"
        );
        assert!(
            message.contains("water 1 (atoms O 3, H 4, H 5"),
            "{message}"
        );
    }

    // A non-finite coordinate is refused, not propagated.
    let mut updated = reference.clone();
    updated[h2][1] = f64::NAN;
    let error = try_positions(&constraints, &updated).unwrap_err();
    eprintln!("{error}");
    assert!(matches!(error, ConstraintError::Settle { water: 1, .. }));

    // The methyl: atoms 9 (X), 10 (C), 11-13 (H); constraints 9-11. SHAKE allowed two sweeps
    // cannot converge from a thermal step.
    let forces = random_forces(system.n_atoms(), 10);
    let (updated, _) = half_kick_and_drift(&molecules, &forces, DT);
    let hurried = Constraints::new(&system, 1e-10)
        .unwrap()
        .with_max_iterations(2);
    let error = try_positions(&hurried, &updated).unwrap_err();
    let message = error.to_string();
    eprintln!("{message}");
    assert!(
        matches!(
            error,
            ConstraintError::NotConverged {
                stage: Stage::Positions,
                iterations: 2,
                constraint: 9..=11,
                atoms: [10, 11..=13],
                ..
            }
        ),
        "{error:?}"
    );
    assert!(message.contains("SHAKE did not converge in 2 iterations"));

    // The single X–H bond (atoms 14, 15; constraint 12, listed as H, X) turned by 90° in one step.
    let mut updated = reference.clone();
    let bond = sub(updated[15], updated[14]);
    let perpendicular = cross(bond, [1.0, 0.0, 0.0]);
    let perpendicular = scale(perpendicular, norm(bond) / norm(perpendicular));
    updated[15] = add(updated[14], perpendicular);
    let error = try_positions(&constraints, &updated).unwrap_err();
    eprintln!("{error}");
    assert!(
        matches!(
            error,
            ConstraintError::Shake {
                stage: Stage::Positions,
                constraint: 12,
                atoms: [15, 14],
                ..
            }
        ),
        "{error:?}"
    );

    // Turned by 70° at its own length, the bond satisfies its constraint, but no time step turns a
    // bond that far: refused too.
    let mut updated = reference.clone();
    let unit_perpendicular = scale(perpendicular, 1.0 / norm(perpendicular));
    let angle = 70f64.to_radians();
    updated[15] = add(
        updated[14],
        add(
            scale(bond, angle.cos()),
            scale(unit_perpendicular, norm(bond) * angle.sin()),
        ),
    );
    let error = try_positions(&constraints, &updated).unwrap_err();
    eprintln!("{error}");
    assert!(error.to_string().contains("more than 60°"), "{error}");

    // Constraints that cannot all hold (a triangle with unequal hydrogen masses is not a SETTLE
    // water; its sides 0.1, 0.1, 0.3 nm violate the triangle inequality) never converge.
    let impossible = system_of(
        vec![M_O, M_H, 2.0 * M_H],
        vec![
            DistanceConstraint {
                atoms: [0, 1],
                distance_nm: 0.1,
            },
            DistanceConstraint {
                atoms: [0, 2],
                distance_nm: 0.1,
            },
            DistanceConstraint {
                atoms: [1, 2],
                distance_nm: 0.3,
            },
        ],
    );
    let triangle = Constraints::new(&impossible, 1e-10).unwrap();
    assert_eq!((triangle.n_waters(), triangle.n_clusters()), (0, 1));
    let start = vec![[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]];
    let mut positions = start.clone();
    let error = triangle
        .apply_positions(&start, &mut positions, None, DT, None)
        .unwrap_err();
    eprintln!("{error}");
    assert!(positions.iter().flatten().all(|x| x.is_finite()));
    assert!(matches!(
        error,
        ConstraintError::NotConverged { .. } | ConstraintError::Shake { .. }
    ));

    // The velocity part of a collinear water has no solution.
    let mut collinear = reference.clone();
    collinear[h1] = add(reference[o], scale(along, OH_NM));
    collinear[h2] = sub(reference[o], scale(along, OH_NM));
    let mut velocities = molecules.velocities.clone();
    let error = constraints
        .apply_velocities(&collinear, &mut velocities, 0.5 * DT, None)
        .unwrap_err();
    eprintln!("{error}");
    assert!(matches!(
        error,
        ConstraintError::Settle {
            stage: Stage::Velocities,
            water: 1,
            ..
        }
    ));
    assert_eq!(velocities, molecules.velocities);

    // Wrong lengths and time steps.
    let mut short = vec![[0.0; 3]; 3];
    assert!(matches!(
        constraints.apply_positions(reference, &mut short, None, DT, None),
        Err(ConstraintError::WrongLength {
            what: "positions",
            got: 3,
            ..
        })
    ));
    let mut positions = reference.clone();
    let mut velocities = molecules.velocities.clone();
    assert!(matches!(
        constraints.apply_positions(reference, &mut positions, Some(&mut velocities), 0.0, None),
        Err(ConstraintError::InvalidTimeStep { .. })
    ));
}

#[test]
fn malformed_constraints_are_refused_when_built() {
    let constraint = |i, j, d| DistanceConstraint {
        atoms: [i, j],
        distance_nm: d,
    };
    let masses = vec![M_O, M_H, M_H];
    let cases = [
        (masses.clone(), vec![constraint(0, 3, 0.1)], "atoms 0 and 3"),
        (masses.clone(), vec![constraint(1, 1, 0.1)], "atoms 1 and 1"),
        (masses.clone(), vec![constraint(0, 1, -0.1)], "length -0.1"),
        (
            masses.clone(),
            vec![constraint(0, 1, 0.1), constraint(1, 0, 0.1)],
            "repeats the pair of atoms 1 and 0",
        ),
        (
            vec![M_O, 0.0, M_H],
            vec![constraint(0, 1, 0.1)],
            "atom 1 of mass 0",
        ),
        (
            masses,
            vec![
                constraint(0, 1, 0.1),
                constraint(0, 2, 0.1),
                constraint(1, 2, 0.2),
            ],
            "cannot close a triangle",
        ),
    ];
    for (masses, list, expected) in cases {
        let error = Constraints::new(&system_of(masses, list), 1e-10).unwrap_err();
        assert!(error.contains(expected), "{error}");
    }
    let water = mixture(1, 0, 0, 11).system();
    for tolerance in [0.0, -1e-8, f64::NAN, 1.0] {
        assert!(Constraints::new(&water, tolerance).is_err());
    }
}

#[test]
fn degrees_of_freedom_of_a_rigid_water_box() {
    let molecules = mixture(1157, 0, 0, 12);
    let system = molecules.system();
    assert_eq!(system.n_atoms(), 3471);
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    assert_eq!(constraints.n_waters(), 1157);
    assert_eq!(constraints.n_constraints(), 3 * 1157);
    assert_eq!(
        constraints.degrees_of_freedom(3471, true),
        3 * 3471 - 3 * 1157 - 3
    );
    assert_eq!(
        constraints.degrees_of_freedom(3471, false),
        3 * 3471 - 3 * 1157
    );
}

#[test]
fn results_are_bitwise_identical_on_one_and_two_threads() {
    // 700 waters (6 chunks) and 250 clusters (4 chunks).
    let molecules = mixture(700, 150, 100, 13);
    let system = molecules.system();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let forces = random_forces(system.n_atoms(), 14);
    let (updated, half_velocities) = half_kick_and_drift(&molecules, &forces, DT);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut positions = updated.clone();
            let mut velocities = half_velocities.clone();
            let mut virial = [[0.0; 3]; 3];
            constraints
                .apply_positions(
                    &molecules.positions,
                    &mut positions,
                    Some(&mut velocities),
                    DT,
                    Some(&mut virial),
                )
                .unwrap();
            constraints
                .apply_velocities(&positions, &mut velocities, 0.5 * DT, Some(&mut virial))
                .unwrap();
            let bits =
                |v: &[Vec3]| -> Vec<u64> { v.iter().flatten().map(|x| x.to_bits()).collect() };
            (
                bits(&positions),
                bits(&velocities),
                virial
                    .iter()
                    .flatten()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>(),
            )
        })
    };
    let one = run(1);
    let two = run(2);
    assert!(one == two, "results differ between 1 and 2 threads");
}

#[test]
fn fs_bilayer_waters_are_all_settled() {
    let directory = common::reference_dir();
    let system = md::system_xml::read_system_xml(
        &Path::new(&directory).join("fs_system_openmm.xml.gz"),
        1 << 30,
    )
    .unwrap();
    let reference = common::read_npy("fs_positions.npy");
    assert_eq!(reference.len(), system.n_atoms());
    assert_eq!(system.constraints.len(), 21_897);
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    eprintln!(
        "FS: {} constraints: {} SETTLE waters, {} other clusters ({} constraints)",
        constraints.n_constraints(),
        constraints.n_waters(),
        constraints.n_clusters(),
        constraints.n_cluster_constraints()
    );
    assert_eq!(constraints.n_waters(), 7_299);
    assert_eq!(constraints.n_clusters(), 0);
    assert_eq!(
        constraints.degrees_of_freedom(system.n_atoms(), true),
        3 * 37_001 - 21_897 - 3
    );
    for [o, h1, h2] in constraints.water_atoms() {
        assert!(system.masses_amu[o] > 15.0 && system.masses_amu[h1] < 1.1);
        assert!(system.masses_amu[h2] < 1.1);
    }

    // The reference positions against the constraints, and what constraining them moves.
    let deviation = worst_length_error(&system.constraints, &reference);
    let mut positions = reference.clone();
    constraints
        .apply_positions(&reference, &mut positions, None, DT, None)
        .unwrap();
    let moved = positions
        .iter()
        .zip(&reference)
        .map(|(a, b)| norm(sub(*a, *b)))
        .fold(0.0, f64::max);
    let after = worst_length_error(&system.constraints, &positions);
    eprintln!(
        "FS reference positions: relative length error {deviation:.2e}; SETTLE moves atoms by at most {moved:.2e} nm, leaving {after:.2e}"
    );
    assert!(after < 1e-10, "{after}");
    // fs_positions.npy comes from a PDB written to 0.001 Å, so the water geometry is off by up to
    // ~1e-4 nm; SETTLE moves atoms by about that much and no more.
    assert!(moved < 2e-4, "{moved}");

    // A thermal 2 fs drift from the constrained positions, timed.
    let mut random = Random(15);
    let velocities: Vec<Vec3> = system
        .masses_amu
        .iter()
        .map(|m| random.gaussian3((KT / m).sqrt()))
        .collect();
    let drifted: Vec<Vec3> = positions
        .iter()
        .zip(&velocities)
        .map(|(r, v)| add(*r, scale(*v, DT)))
        .collect();
    let repeats = 20;
    let mut trial = drifted.clone();
    let mut trial_velocities = velocities.clone();
    let mut virial = [[0.0; 3]; 3];
    let start = Instant::now();
    for _ in 0..repeats {
        trial.copy_from_slice(&drifted);
        trial_velocities.copy_from_slice(&velocities);
        constraints
            .apply_positions(
                &positions,
                &mut trial,
                Some(&mut trial_velocities),
                DT,
                Some(&mut virial),
            )
            .unwrap();
    }
    let per_position_call = start.elapsed().as_secs_f64() / repeats as f64;
    let after = worst_length_error(&system.constraints, &trial);
    let start = Instant::now();
    let mut constrained_velocities = trial_velocities.clone();
    for _ in 0..repeats {
        constrained_velocities.copy_from_slice(&trial_velocities);
        constraints
            .apply_velocities(
                &trial,
                &mut constrained_velocities,
                0.5 * DT,
                Some(&mut virial),
            )
            .unwrap();
    }
    let per_velocity_call = start.elapsed().as_secs_f64() / repeats as f64;
    let bond_velocity = worst_bond_velocity(&system.constraints, &trial, &constrained_velocities);
    eprintln!(
        "FS thermal step: length error {after:.2e}, bond velocity {bond_velocity:.2e} nm/ps; apply_positions {:.3} ms, apply_velocities {:.3} ms on {} rayon threads",
        1e3 * per_position_call,
        1e3 * per_velocity_call,
        rayon::current_num_threads()
    );
    assert!(after < 1e-10, "{after}");
    assert!(bond_velocity < 1e-10, "{bond_velocity}");
}
