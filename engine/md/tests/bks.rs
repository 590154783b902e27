//! BKS silica with the Vollmayr truncation and our short-distance wall ([`md::buckingham`]):
//! forces against central finite differences of the energy, the virial against a
//! finite-difference strain derivative, the shift (E = 0 at 5.5 Å), the wall's value and slope at
//! its joining distance, and LAMMPS on the same configuration (the Buckingham part exactly as
//! Lepton expressions, the Coulomb part with LAMMPS's Ewald against the engine's plain Ewald sum).
//!
//! LAMMPS: `CPDMD_LMP` if set (the test fails if it does not run), else
//! `bench/lammps/.venv/bin/lmp` (`bash bench/lammps/setup.sh` installs it); without either the
//! comparison prints "skipped: ..." and passes.
//!
//! The Coulomb part of BKS needs nothing new: the system carries the BKS charges and the
//! evaluator's PME computes it; a test checks that path on the same configuration.

use std::path::PathBuf;
use std::process::Command;

use md::buckingham::{
    BKS_CUTOFF_NM, BKS_O_O_WALL_NM, BKS_SI_O_WALL_NM, BksShortRange, BksSpecies, Buckingham,
    KJ_PER_MOL_PER_EV, RepairedBuckingham,
};
use md::evaluator::{Electrostatics, Evaluation, ForceEvaluator, ForceGroup, ForceSettings};
use md::ewald;
use md::nonbonded::{LennardJonesSwitch, Precision};
use md::pme::grid_for_spacing;
use md::pme::self_energy_kj;
use md::system::System;
use md::units::COULOMB_KJ_NM_PER_MOL_E2;
use md::vector::{Tensor3, Vec3};

/// 60 SiO₂ at 2.2 g/cm³: a cube of 1.3963 nm.
const N_SILICON: usize = 60;
const BOX_EDGE_NM: f64 = 1.3963;

/// A deterministic number in [0, 1) from an integer (SplitMix64).
fn unit(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) as f64 / 2f64.powi(64)
}

fn species() -> Vec<BksSpecies> {
    let mut s = vec![BksSpecies::Silicon; N_SILICON];
    s.extend(vec![BksSpecies::Oxygen; 2 * N_SILICON]);
    s
}

fn distance(a: Vec3, b: Vec3, box_nm: Vec3) -> f64 {
    let d = md::pairlist::minimum_image([a[0] - b[0], a[1] - b[1], a[2] - b[2]], box_nm);
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Random sequential placement with minimum separations (Si–Si 0.28, Si–O 0.14, O–O 0.20 nm,
/// all outside the walls); then, for `close`, one O moved to 0.11 nm of a Si and another to
/// 0.145 nm of an O, inside the walls.
fn configuration(close: bool) -> Vec<Vec3> {
    let box_nm = [BOX_EDGE_NM; 3];
    let species = species();
    let mut positions: Vec<Vec3> = Vec::new();
    let mut seed = 0;
    for &s in &species {
        loop {
            let trial: Vec3 = std::array::from_fn(|a| {
                seed += 1;
                unit(seed) * box_nm[a]
            });
            let fits = positions.iter().zip(&species).all(|(&p, &t)| {
                let minimum = match (s, t) {
                    (BksSpecies::Silicon, BksSpecies::Silicon) => 0.28,
                    (BksSpecies::Oxygen, BksSpecies::Oxygen) => 0.20,
                    _ => 0.14,
                };
                distance(p, trial, box_nm) >= minimum
            });
            if fits {
                positions.push(trial);
                break;
            }
        }
    }
    if close {
        let si = positions[0];
        positions[N_SILICON] = [si[0] + 0.11, si[1], si[2]];
        let o = positions[N_SILICON + 2];
        positions[N_SILICON + 1] = [o[0], o[1] + 0.145, o[2]];
    }
    positions
}

fn evaluate(term: &BksShortRange, positions: &[Vec3], box_nm: Vec3) -> (f64, Vec<Vec3>, Tensor3) {
    let mut forces = vec![[0.0; 3]; positions.len()];
    let mut virial = [[0.0; 3]; 3];
    let energy = term.compute(positions, box_nm, &mut forces, &mut virial);
    (energy, forces, virial)
}

fn max_norm(forces: &[Vec3]) -> f64 {
    forces
        .iter()
        .map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt())
        .fold(0.0, f64::max)
}

#[test]
fn the_parameters_are_bks_in_engine_units() {
    let si_o = Buckingham::bks_si_o();
    assert!((si_o.a_kj_per_mol / (18003.7572 * 96.4853321) - 1.0).abs() < 1e-9);
    assert!((si_o.b_per_nm - 48.7318).abs() < 1e-12);
    assert!((si_o.c_kj_per_mol_nm6 / (133.5381e-6 * 96.4853321) - 1.0).abs() < 1e-9);
    // φ_SiO(1.6 Å) in eV from the paper's units directly.
    let r = 1.6;
    let ev = 18003.7572 * (-4.87318f64 * r).exp() - 133.5381 / r.powi(6);
    let ours = si_o.energy_kj_per_mol(0.16) / KJ_PER_MOL_PER_EV;
    assert!((ours - ev).abs() < 1e-12 * ev.abs(), "{ours} vs {ev}");
    assert_eq!(
        BksSpecies::Silicon.charge_e() + 2.0 * BksSpecies::Oxygen.charge_e(),
        0.0
    );
}

#[test]
fn the_shift_makes_the_energy_vanish_at_the_cutoff() {
    let term = BksShortRange::vollmayr(Vec::new());
    for pair in [term.silicon_oxygen, term.oxygen_oxygen] {
        assert_eq!(pair.energy_and_force(BKS_CUTOFF_NM), (0.0, 0.0));
        let (inside, _) = pair.energy_and_force(BKS_CUTOFF_NM * (1.0 - 1e-12));
        assert!(inside.abs() < 1e-9, "E just inside 5.5 Å = {inside} kJ/mol");
        // Without the shift the energy there would be φ(r_c), tens of J/mol.
        assert!(pair.buckingham.energy_kj_per_mol(BKS_CUTOFF_NM).abs() > 0.1);
    }
}

#[test]
fn the_wall_joins_with_the_same_value_and_slope() {
    let term = BksShortRange::vollmayr(Vec::new());
    for (pair, wall) in [
        (term.silicon_oxygen, BKS_SI_O_WALL_NM),
        (term.oxygen_oxygen, BKS_O_O_WALL_NM),
    ] {
        assert_eq!(pair.wall_nm(), wall);
        let below = pair.energy_and_force(wall * (1.0 - 1e-12));
        let at = pair.energy_and_force(wall);
        assert!(
            (below.0 - at.0).abs() < 1e-9 * at.0.abs(),
            "{below:?} {at:?}"
        );
        assert!(
            (below.1 - at.1).abs() < 1e-9 * at.1.abs(),
            "{below:?} {at:?}"
        );
        assert!(at.1 > 0.0, "repulsive at the join");
        // The energy below the wall is C¹ too: a central difference across the join.
        // (V″ jumps at the join, so the step must be small: error ≈ h ΔV″ / 4.)
        let h = 1e-9;
        let slope =
            -(pair.energy_and_force(wall + h).0 - pair.energy_and_force(wall - h).0) / (2.0 * h);
        assert!((slope - at.1).abs() < 1e-6 * at.1, "{slope} vs {}", at.1);
    }
    // Coefficients quoted in the module documentation.
    let d_si_o = term.silicon_oxygen.wall_coefficient_kj_per_mol() / KJ_PER_MOL_PER_EV;
    let d_o_o = term.oxygen_oxygen.wall_coefficient_kj_per_mol() / KJ_PER_MOL_PER_EV;
    assert!((d_si_o - 2.961).abs() < 1e-3 && (d_o_o - 0.960).abs() < 1e-3);
}

#[test]
fn the_wall_must_join_where_buckingham_is_repulsive() {
    let error = RepairedBuckingham::new(Buckingham::bks_o_o(), BKS_CUTOFF_NM, 0.14).unwrap_err();
    assert!(error.contains("not repulsive"), "{error}");
}

/// With its Coulomb attraction the Si–O pair is repulsive at every distance below the wall: no
/// collapse at 7000 K. (Without the wall BKS falls to −∞ below 1.19 Å.)
#[test]
fn a_silicon_oxygen_pair_cannot_collapse() {
    let term = BksShortRange::vollmayr(Vec::new());
    let qq = COULOMB_KJ_NM_PER_MOL_E2 * 2.4 * -1.2;
    for k in 1..=100 {
        let r = 0.02 + 0.1 * k as f64 / 100.0;
        let force = term.silicon_oxygen.energy_and_force(r).1 + qq / (r * r);
        assert!(force > 0.0, "net Si–O force {force} kJ/mol/nm at {r} nm");
    }
    let bare = Buckingham::bks_si_o();
    let r = 0.11;
    assert!(-bare.derivative_kj_per_mol_nm(r) + qq / (r * r) < 0.0);
}

#[test]
fn forces_are_minus_the_energy_gradient() {
    let box_nm = [BOX_EDGE_NM; 3];
    let term = BksShortRange::vollmayr(species());
    term.validate(3 * N_SILICON, box_nm).unwrap();
    let positions = configuration(true);
    let (_, forces, _) = evaluate(&term, &positions, box_nm);
    let scale = max_norm(&forces);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for i in (0..positions.len())
        .step_by(7)
        .chain([0, N_SILICON, N_SILICON + 1])
    {
        for a in 0..3 {
            let mut plus = positions.clone();
            let mut minus = positions.clone();
            plus[i][a] += h;
            minus[i][a] -= h;
            let numeric =
                -(evaluate(&term, &plus, box_nm).0 - evaluate(&term, &minus, box_nm).0) / (2.0 * h);
            worst = worst.max((numeric - forces[i][a]).abs() / scale);
        }
    }
    assert!(
        worst < 1e-6,
        "largest force error {worst} of the largest force"
    );
}

#[test]
fn the_virial_is_minus_the_strain_derivative() {
    let term = BksShortRange::vollmayr(species());
    let h = 1e-6;
    // Diagonal: scale one axis of the periodic box with the positions.
    let box_nm = [BOX_EDGE_NM; 3];
    let positions = configuration(true);
    let (_, _, virial) = evaluate(&term, &positions, box_nm);
    let strained = |a: usize, eps: f64| {
        let mut b = box_nm;
        b[a] *= 1.0 + eps;
        let p: Vec<Vec3> = (positions.iter())
            .map(|&r| {
                let mut r = r;
                r[a] *= 1.0 + eps;
                r
            })
            .collect();
        evaluate(&term, &p, b).0
    };
    let scale = virial.iter().flatten().fold(0.0f64, |m, w| m.max(w.abs()));
    for (a, row) in virial.iter().enumerate() {
        let numeric = -(strained(a, h) - strained(a, -h)) / (2.0 * h);
        assert!(
            (numeric - row[a]).abs() < 1e-6 * scale,
            "W_{a}{a} = {} vs {numeric}",
            row[a]
        );
    }
    // Every component: the same atoms as an isolated cluster in a large box (no pair crosses a
    // boundary, so r_a → r_a + ε r_b needs no box shear).
    let big = [4.0; 3];
    let cluster: Vec<Vec3> = positions.iter().map(|r| r.map(|x| x + 1.3)).collect();
    let (_, _, virial) = evaluate(&term, &cluster, big);
    for a in 0..3 {
        for b in 0..3 {
            let sheared = |eps: f64| {
                let p: Vec<Vec3> = (cluster.iter())
                    .map(|&r| {
                        let mut s = r;
                        s[a] += eps * r[b];
                        s
                    })
                    .collect();
                evaluate(&term, &p, big).0
            };
            let numeric = -(sheared(h) - sheared(-h)) / (2.0 * h);
            let scale = virial.iter().flatten().fold(0.0f64, |m, w| m.max(w.abs()));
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
    let box_nm = [BOX_EDGE_NM; 3];
    let term = BksShortRange::vollmayr(species());
    let positions = configuration(true);
    let with_threads = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| evaluate(&term, &positions, box_nm))
    };
    let (one, three) = (with_threads(1), with_threads(3));
    assert_eq!(one.0.to_bits(), three.0.to_bits());
    assert_eq!(one.1, three.1);
    assert_eq!(one.2, three.2);
}

#[test]
fn a_box_too_small_for_the_cutoff_is_refused() {
    let term = BksShortRange::vollmayr(species());
    let error = term.validate(3 * N_SILICON, [1.0; 3]).unwrap_err();
    assert!(error.contains("twice the range"), "{error}");
    let error = term.validate(5, [BOX_EDGE_NM; 3]).unwrap_err();
    assert!(error.contains("species"), "{error}");
}

// ---------------------------------------------------------------------------------------------
// LAMMPS

/// The `lmp` to compare with: Err(reason) when there is none to try.
fn lammps() -> Result<PathBuf, String> {
    if let Some(path) = std::env::var_os("CPDMD_LMP") {
        return Ok(PathBuf::from(path));
    }
    let venv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../bench/lammps/.venv/bin/lmp");
    if venv.exists() {
        Ok(venv)
    } else {
        Err(format!(
            "no LAMMPS: CPDMD_LMP is unset and {} is absent (bash bench/lammps/setup.sh)",
            venv.display()
        ))
    }
}

/// A Lepton expression (eV, Å) of the repaired pair written from the paper's parameters, not
/// from [`RepairedBuckingham`]: the shift, the wall's value and its slope are Lepton's own
/// arithmetic on A exp(−b r) − C/r⁶.
fn lepton(a: f64, b: f64, c: f64, wall_angstrom: f64) -> String {
    let phi = |x: &str| format!("({a}*exp(-{b}*{x}) - {c}/{x}^6)");
    let slope = |x: &str| format!("(-{b}*{a}*exp(-{b}*{x}) + 6*{c}/{x}^7)");
    let (rw, rc) = (wall_angstrom, BKS_CUTOFF_NM * 10.0);
    format!(
        "select(step(r-{rw}), {} - s, {} - s + d*(({rw}/r)^12-1)); s = {}; d = -{rw}*{}/12",
        phi("r"),
        phi(&rw.to_string()),
        phi(&rc.to_string()),
        slope(&rw.to_string())
    )
}

struct LammpsResult {
    buckingham_ev: f64,
    buckingham_forces: Vec<Vec3>,
    plain_buckingham_ev: f64,
    coulomb_ev: f64,
    coulomb_forces: Vec<Vec3>,
}

fn read_forces(path: &std::path::Path, n: usize) -> Vec<Vec3> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut forces = vec![[0.0; 3]; n];
    for line in text.lines().skip(9) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        forces[v[0] as usize - 1] = [v[1], v[2], v[3]];
    }
    forces
}

/// LAMMPS (metal units) on `positions`: the repaired Buckingham part as Lepton expressions, the
/// plain `buck` style shifted at 5.5 Å, and Coulomb with `coul/long` + `kspace_style ewald`.
fn run_lammps(lmp: &PathBuf, term: &BksShortRange, positions: &[Vec3]) -> LammpsResult {
    let dir = std::env::temp_dir().join(format!("cpdmd_bks_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let edge = BOX_EDGE_NM * 10.0;
    let mut data = format!(
        "BKS silica\n\n{} atoms\n2 atom types\n\n0 {edge:.17e} xlo xhi\n0 {edge:.17e} ylo yhi\n\
         0 {edge:.17e} zlo zhi\n\nMasses\n\n1 28.0855\n2 15.9994\n\nAtoms # charge\n\n",
        positions.len()
    );
    for (i, (r, s)) in positions.iter().zip(&term.species).enumerate() {
        let (t, q) = match s {
            BksSpecies::Silicon => (1, 2.4),
            BksSpecies::Oxygen => (2, -1.2),
        };
        data += &format!(
            "{} {t} {q} {:.17e} {:.17e} {:.17e}\n",
            i + 1,
            r[0] * 10.0,
            r[1] * 10.0,
            r[2] * 10.0
        );
    }
    std::fs::write(dir.join("bks.data"), data).unwrap();
    let input = format!(
        "units metal\natom_style charge\nboundary p p p\nread_data bks.data\n\
         neighbor 1.0 bin\n\
         pair_style lepton 5.5\npair_coeff 1 1 \"0*r\"\npair_coeff 1 2 \"{}\"\n\
         pair_coeff 2 2 \"{}\"\nrun 0\nprint \"BUCKINGHAM $(pe:%.17g)\"\n\
         write_dump all custom buckingham.txt id fx fy fz modify format float %.17g\n\
         pair_style buck 5.5\npair_coeff 1 1 0 1 0\npair_coeff 1 2 18003.7572 {} 133.5381\n\
         pair_coeff 2 2 1388.7730 {} 175.0\npair_modify shift yes\nrun 0\n\
         print \"PLAIN $(pe:%.17g)\"\n\
         pair_style coul/long 12.0\npair_coeff * *\nkspace_style ewald 1e-12\n\
         kspace_modify gewald 0.4\nrun 0\nprint \"COULOMB $(pe:%.17g)\"\n\
         write_dump all custom coulomb.txt id fx fy fz modify format float %.17g\n",
        lepton(18003.7572, 4.87318, 133.5381, BKS_SI_O_WALL_NM * 10.0),
        lepton(1388.7730, 2.76, 175.0, BKS_O_O_WALL_NM * 10.0),
        1.0 / 4.87318,
        1.0 / 2.76,
    );
    std::fs::write(dir.join("in.bks"), &input).unwrap();
    let output = Command::new(lmp)
        .args(["-in", "in.bks", "-log", "none", "-screen", "lammps.out"])
        .current_dir(&dir)
        .output()
        .unwrap_or_else(|e| panic!("{} does not run: {e}", lmp.display()));
    let screen = std::fs::read_to_string(dir.join("lammps.out")).unwrap_or_default();
    assert!(
        output.status.success(),
        "{} failed: {}\n{screen}",
        lmp.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    let value = |key: &str| -> f64 {
        screen
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap_or_else(|| panic!("no {key} in the LAMMPS output:\n{screen}"))
            .trim()
            .parse()
            .unwrap()
    };
    let n = positions.len();
    let result = LammpsResult {
        buckingham_ev: value("BUCKINGHAM "),
        buckingham_forces: read_forces(&dir.join("buckingham.txt"), n),
        plain_buckingham_ev: value("PLAIN "),
        coulomb_ev: value("COULOMB "),
        coulomb_forces: read_forces(&dir.join("coulomb.txt"), n),
    };
    std::fs::remove_dir_all(&dir).ok();
    result
}

/// The engine's plain Ewald sum of the BKS charges, converged to round-off (α = 4 nm⁻¹, real
/// space to 1.2 nm, reciprocal space to exp(−π²m²/α²) < 1e-18): energy (kJ/mol) and forces.
fn converged_coulomb(positions: &[Vec3], charges: &[f64]) -> (f64, Vec<Vec3>) {
    let box_nm = [BOX_EDGE_NM; 3];
    let vectors = [
        [box_nm[0], 0.0, 0.0],
        [0.0, box_nm[1], 0.0],
        [0.0, 0.0, box_nm[2]],
    ];
    let alpha = 4.0;
    let mut forces = vec![[0.0; 3]; positions.len()];
    let kmax = ewald::reciprocal_kmax(vectors, alpha, 1e-18);
    let energy = ewald::real_space_sum(box_nm, positions, charges, alpha, 1.2, &mut forces)
        + ewald::reciprocal_sum(vectors, positions, charges, alpha, kmax, &mut forces)
        + self_energy_kj(charges, alpha);
    (energy, forces)
}

/// The BKS charges as a system with no other term, for the evaluator's PME.
fn charged_system(charges_e: Vec<f64>) -> System {
    let masses = (0..charges_e.len())
        .map(|i| if i < N_SILICON { 28.0855 } else { 15.9994 })
        .collect();
    System::point_charges([BOX_EDGE_NM; 3], masses, charges_e)
}

/// The evaluator's PME on the BKS charges (real space cut at `cutoff_nm`): energy and forces.
fn engine_pme(
    positions: &[Vec3],
    charges: &[f64],
    ewald_tolerance: f64,
    spacing_nm: f64,
    order: usize,
) -> (f64, Vec<Vec3>) {
    let box_nm = [BOX_EDGE_NM; 3];
    let settings = ForceSettings {
        cutoff_nm: BKS_CUTOFF_NM,
        switch: LennardJonesSwitch::None,
        pair_buffer_nm: 0.05,
        electrostatics: Electrostatics::Pme {
            grid: grid_for_spacing(box_nm, spacing_nm),
            order,
            ewald_tolerance,
        },
        precision: Precision::Double,
    };
    let mut evaluator = ForceEvaluator::new(charged_system(charges.to_vec()), settings).unwrap();
    let mut out = Evaluation::new(positions.len());
    evaluator
        .evaluate(positions, &ForceGroup::ALL, &mut out)
        .unwrap();
    (out.energies.total(), out.forces)
}

/// BKS's Coulomb part through the engine's evaluator, real space at the thesis's 5.5 Å cutoff,
/// against the converged Ewald sum. With erfc(α r_c) = 1e-6, a 0.05 nm grid and order 5 the
/// error is PME's usual (measured 2.3e-5 of the energy, 1.1e-4 of the largest force); tightening
/// the tolerance to 1e-10 with a 0.025 nm grid and order 6 brings it down 40-fold (5.2e-7,
/// 4.3e-6), which is what shows the path converges to the right sum rather than merely close.
#[test]
fn the_coulomb_part_goes_through_the_engine_pme() {
    let positions = configuration(true);
    let charges = BksShortRange::vollmayr(species()).charges_e();
    let (reference, reference_forces) = converged_coulomb(&positions, &charges);
    let scale = max_norm(&reference_forces);
    for (tolerance, spacing, order, energy_bound, force_bound) in
        [(1e-6, 0.05, 5, 5e-5, 3e-4), (1e-10, 0.025, 6, 2e-6, 2e-5)]
    {
        let (energy, forces) = engine_pme(&positions, &charges, tolerance, spacing, order);
        let relative = (energy - reference).abs() / reference.abs();
        let worst = (forces.iter().zip(&reference_forces))
            .map(|(a, b)| {
                let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .fold(0.0, f64::max)
            / scale;
        println!(
            "engine PME (tolerance {tolerance:e}, grid {spacing} nm, order {order}): energy \
             {relative:.1e} relative, largest force error {worst:.1e}"
        );
        assert!(relative < energy_bound && worst < force_bound);
    }
}

fn compare_forces(what: &str, ours_kj: &[Vec3], lammps_ev: &[Vec3]) -> f64 {
    let ours: Vec<Vec3> = (ours_kj.iter())
        .map(|f| f.map(|x| x / (KJ_PER_MOL_PER_EV * 10.0)))
        .collect();
    let scale = max_norm(&ours);
    let worst = ours
        .iter()
        .zip(lammps_ev)
        .map(|(a, b)| {
            let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / scale
        })
        .fold(0.0, f64::max);
    println!("{what}: largest force difference {worst:.2e} of the largest force {scale:.6} eV/Å");
    worst
}

/// Energies and forces agree with LAMMPS to 1e-6 relative (the largest per-atom force difference
/// over the largest force). The Buckingham part is the same closed form on both sides (Lepton
/// differentiates it symbolically), so it agrees to round-off. For Coulomb both sides are
/// converged Ewald sums; LAMMPS's metal-unit Coulomb constant, 14.399645 eV Å, is 3.3e-8 below
/// the engine's CODATA value, well inside the tolerance.
#[test]
fn lammps_agrees_term_by_term() {
    let lmp = match lammps() {
        Ok(path) => path,
        Err(reason) => {
            println!("skipped: {reason}");
            return;
        }
    };
    let box_nm = [BOX_EDGE_NM; 3];
    for close in [false, true] {
        let positions = configuration(close);
        let term = BksShortRange::vollmayr(species());
        let (energy, forces, _) = evaluate(&term, &positions, box_nm);
        let lammps = run_lammps(&lmp, &term, &positions);
        let ours_ev = energy / KJ_PER_MOL_PER_EV;
        let relative = (ours_ev - lammps.buckingham_ev).abs() / lammps.buckingham_ev.abs();
        println!(
            "{} wall pairs: Buckingham {ours_ev:.12} eV, LAMMPS lepton {:.12} eV ({relative:.1e})",
            if close { "with" } else { "without" },
            lammps.buckingham_ev
        );
        assert!(relative < 1e-6);
        assert!(compare_forces("Buckingham", &forces, &lammps.buckingham_forces) < 1e-6);
        if !close {
            // No pair inside a wall: LAMMPS's own `buck` with `pair_modify shift yes` is ours.
            let relative =
                (ours_ev - lammps.plain_buckingham_ev).abs() / lammps.plain_buckingham_ev.abs();
            println!(
                "LAMMPS buck (shift yes) {:.12} eV ({relative:.1e})",
                lammps.plain_buckingham_ev
            );
            assert!(relative < 1e-6);
        }
        let (coulomb, coulomb_forces) = converged_coulomb(&positions, &term.charges_e());
        let coulomb_ev = coulomb / KJ_PER_MOL_PER_EV;
        let relative = (coulomb_ev - lammps.coulomb_ev).abs() / lammps.coulomb_ev.abs();
        println!(
            "Coulomb: engine Ewald {coulomb_ev:.9} eV, LAMMPS ewald {:.9} eV ({relative:.1e})",
            lammps.coulomb_ev
        );
        assert!(relative < 1e-6);
        assert!(compare_forces("Coulomb", &coulomb_forces, &lammps.coulomb_forces) < 1e-6);
    }
}
