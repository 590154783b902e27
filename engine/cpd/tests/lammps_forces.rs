//! Forces and energies of our engine against LAMMPS on a fixed ~400-particle scene.
//!
//! `tests/data/lammps_small_pair.txt` holds a LAMMPS 22 Jul 2025 `run 0` (made by
//! `bench/lammps/cpd_lammps.py forces --reference`): two 20-cell blobs cut from an equilibrated
//! aggregate, side by side 1 σ apart, with `cell x y z fx fy fz` per particle and the total pair
//! (intercellular, `pair_style lj/expand` δ = −4.5, cutoff 6 − 4.5 = 1.5) and bond
//! (intracellular, `bond_style table linear`) energies in the header. Neither LAMMPS nor Python
//! is needed here.
//!
//! Three force sets are compared per particle:
//! - ours (`Simulation::forces`);
//! - a brute-force O(N²) sum of the thesis formulas (Eq. 2.1) written out in this file, with no
//!   code shared with the engine;
//! - LAMMPS's.
//!
//! Ours must equal the brute force to round-off. LAMMPS's intercellular term is analytic, but its
//! intracellular term is a linear interpolation of a table with spacing h = 2.5e-4 (r = 2 on a
//! knot), so LAMMPS may differ from the formula by at most, per bond at fraction t of its table
//! interval, t(1−t)h²/2 · max|F''| (force) and t(1−t)h²/2 · max|E''| (energy). The tolerance on
//! each particle is the sum of that bound over its nine bonds, plus round-off of the 13
//! significant digits printed (1e-10 of the sum of |pair forces| on it).

use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::ModelParameters;
use cpd::system::{ParticleState, SimulationBox};

const DATA: &str = include_str!("data/lammps_small_pair.txt");

// Table 2.1, written out again (deliberately not read from ModelParameters).
const EPS_INTER: f64 = 40.0;
const SIGMA_INTER: f64 = 5.0;
const DELTA: f64 = 4.5;
const CUT: f64 = 1.5;
const EPS_INTRA: f64 = 1.48;
const SPRING: f64 = 10.0;
const XI: f64 = 2.0;

/// −dV/dr and V of the intercellular pair (Eq. 2.1a, 2.1c), unshifted, zero from r_c on.
fn inter(r: f64) -> (f64, f64) {
    if r >= CUT {
        return (0.0, 0.0);
    }
    let s6 = (SIGMA_INTER / (r + DELTA)).powi(6);
    (
        4.0 * EPS_INTER * (12.0 * s6 * s6 - 6.0 * s6) / (r + DELTA),
        4.0 * EPS_INTER * (s6 * s6 - s6),
    )
}

/// −dV/dr and V of the intracellular pair (Eq. 2.1b).
fn intra(r: f64) -> (f64, f64) {
    let s6 = r.powi(-6);
    let mut f = 4.0 * EPS_INTRA * (12.0 * s6 * s6 - 6.0 * s6) / r;
    let mut e = 4.0 * EPS_INTRA * (s6 * s6 - s6);
    if r > XI {
        f -= SPRING * (r - XI);
        e += 0.5 * SPRING * (r - XI).powi(2);
    }
    (f, e)
}

struct Reference {
    cells: Vec<usize>,
    pos: Vec<[f64; 3]>,
    force: Vec<[f64; 3]>,
    e_inter: f64,
    e_intra: f64,
    cells_per_aggregate: Vec<usize>,
    table: (usize, f64, f64),
    version: String,
}

fn header_value<'a>(header: &'a str, key: &str) -> &'a str {
    let start = header
        .find(&format!("{key}="))
        .unwrap_or_else(|| panic!("header lacks {key}"))
        + key.len()
        + 1;
    let rest = &header[start..];
    if let Some(quoted) = rest.strip_prefix('"') {
        &quoted[..quoted.find('"').unwrap()]
    } else {
        rest.split_whitespace().next().unwrap()
    }
}

fn load() -> Reference {
    let mut lines = DATA.lines();
    let header = lines.next().unwrap();
    let num = |k: &str| header_value(header, k).parse::<f64>().unwrap();
    let table: Vec<&str> = header_value(header, "bond_table").split(',').collect();
    assert_eq!(table[0], "linear");
    let mut r = Reference {
        cells: vec![],
        pos: vec![],
        force: vec![],
        e_inter: num("e_inter"),
        e_intra: num("e_intra"),
        cells_per_aggregate: header_value(header, "cells_per_aggregate")
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect(),
        table: (
            table[1].parse().unwrap(),
            table[2].parse().unwrap(),
            table[3].parse().unwrap(),
        ),
        version: header_value(header, "lammps_version").to_string(),
    };
    for line in lines.filter(|l| !l.starts_with('#') && !l.trim().is_empty()) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        assert_eq!(v.len(), 7, "cell x y z fx fy fz: {line}");
        r.cells.push(v[0] as usize);
        r.pos.push([v[1], v[2], v[3]]);
        r.force.push([v[4], v[5], v[6]]);
    }
    r
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Brute force of Eq. 2.1 over all pairs; also the table-error bounds (force per particle,
/// energy in total) and the sum of |pair force| per particle.
struct Brute {
    force: Vec<[f64; 3]>,
    e_inter: f64,
    e_intra: f64,
    table_force_bound: Vec<f64>,
    table_energy_bound: f64,
    abs_sum: Vec<f64>,
}

fn brute_force(r: &Reference) -> Brute {
    let n = r.pos.len();
    let (tn, lo, hi) = r.table;
    let h = (hi - lo) / (tn - 1) as f64;
    let mut b = Brute {
        force: vec![[0.0; 3]; n],
        e_inter: 0.0,
        e_intra: 0.0,
        table_force_bound: vec![0.0; n],
        table_energy_bound: 0.0,
        abs_sum: vec![0.0; n],
    };
    for i in 0..n {
        for j in i + 1..n {
            let d = dist(r.pos[i], r.pos[j]);
            let same = r.cells[i] == r.cells[j];
            let (f, e) = if same { intra(d) } else { inter(d) };
            if same {
                b.e_intra += e;
                assert!(d > lo && d < hi, "bond length {d} outside the table");
                // Linear interpolation between knots rk, rk + h at fraction t.
                let k = ((d - lo) / h).floor();
                let rk = lo + k * h;
                let t = (d - rk) / h;
                let w = t * (1.0 - t) * h * h / 2.0;
                // |F''| ≤ 4ε(2184 r⁻¹⁵ + 336 r⁻⁹), |E''| = |F'| ≤ 4ε(156 r⁻¹⁴ + 42 r⁻⁸) + k on
                // the interval, both largest at its lower end rk.
                let f2 = 4.0 * EPS_INTRA * (2184.0 * rk.powi(-15) + 336.0 * rk.powi(-9));
                let e2 = 4.0 * EPS_INTRA * (156.0 * rk.powi(-14) + 42.0 * rk.powi(-8)) + SPRING;
                // The spring's kink, if it fell inside an interval rather than on a knot.
                let kink = if rk + 1e-9 < XI && XI < rk + h - 1e-9 {
                    SPRING * h / 4.0
                } else {
                    0.0
                };
                b.table_force_bound[i] += w * f2 + kink;
                b.table_force_bound[j] += w * f2 + kink;
                b.table_energy_bound += w * e2;
            } else {
                b.e_inter += e;
            }
            for a in 0..3 {
                let fa = f * (r.pos[i][a] - r.pos[j][a]) / d;
                b.force[i][a] += fa;
                b.force[j][a] -= fa;
            }
            b.abs_sum[i] += f.abs();
            b.abs_sum[j] += f.abs();
        }
    }
    b
}

fn ours(r: &Reference) -> ([Vec<f64>; 3], cpd::forces::Energies) {
    let n_cells = r.pos.len() / 10;
    let mut labels = Vec::with_capacity(n_cells);
    for (a, &count) in r.cells_per_aggregate.iter().enumerate() {
        labels.extend(std::iter::repeat_n(a as u8, count));
    }
    assert_eq!(labels.len(), n_cells);
    let state = ParticleState::new(&r.pos, labels, SimulationBox::OPEN);
    let mut sim = Simulation::new(
        state,
        ModelParameters::default(),
        IntegratorSettings::default(),
        0,
        0,
    );
    sim.forces()
}

#[test]
fn the_reference_is_ten_consecutive_particles_per_cell_and_covers_every_regime() {
    let r = load();
    assert!(r.version.starts_with("22 Jul 2025"), "{}", r.version);
    assert_eq!(r.pos.len() % 10, 0);
    for (i, &c) in r.cells.iter().enumerate() {
        assert_eq!(c, i / 10, "particle {i}");
    }
    let (mut soft, mut near_min, mut near_cut, mut beyond_xi) = (0, 0, 0, 0);
    for i in 0..r.pos.len() {
        for j in i + 1..r.pos.len() {
            let d = dist(r.pos[i], r.pos[j]);
            if r.cells[i] == r.cells[j] {
                beyond_xi += (d > XI) as usize;
            } else {
                soft += (d < 0.5) as usize;
                near_min += (1.0..1.2).contains(&d) as usize;
                near_cut += (1.4..1.5).contains(&d) as usize;
            }
        }
    }
    eprintln!(
        "{} particles; intercellular pairs r<0.5: {soft}, 1.0..1.2: {near_min}, 1.4..1.5: {near_cut}; intracellular r>2: {beyond_xi}",
        r.pos.len()
    );
    assert!(soft >= 1 && near_min >= 10 && near_cut >= 10 && beyond_xi >= 10);
}

#[test]
fn the_formulas_of_this_test_match_hand_values() {
    // σ/(r + δ) = 1 at r = 0.5: V = 0; the minimum −ε at r = 2^{1/6}σ − δ.
    assert_eq!(inter(0.5).1, 0.0);
    let rmin = 2f64.powf(1.0 / 6.0) * 5.0 - 4.5;
    assert!((inter(rmin).1 + 40.0).abs() < 1e-12 && inter(rmin).0.abs() < 1e-11);
    // Just inside the cut: V = 160[(5/6)¹² − (5/6)⁶] = −35.7, nothing at or beyond it.
    let at_cut = 160.0 * ((5.0f64 / 6.0).powi(12) - (5.0f64 / 6.0).powi(6));
    assert!((inter(1.5 - 1e-12).1 - at_cut).abs() < 1e-9);
    assert_eq!(inter(1.5), (0.0, 0.0));
    // Intracellular at r = 1: V = 0, F = 4·1.48·6 = 35.52; at r = 3 the spring adds 5 and −10.
    let (f1, e1) = intra(1.0);
    assert!((f1 - 35.52).abs() < 1e-12 && e1 == 0.0, "{f1} {e1}");
    let (f3, e3) = intra(3.0);
    let lj = (
        5.92 * (12.0 * 3f64.powi(-12) - 6.0 * 3f64.powi(-6)) / 3.0,
        5.92 * (3f64.powi(-12) - 3f64.powi(-6)),
    );
    assert!((f3 - (lj.0 - 10.0)).abs() < 1e-12 && (e3 - (lj.1 + 5.0)).abs() < 1e-12);
}

#[test]
fn our_forces_equal_the_brute_force_formulas_to_round_off() {
    let r = load();
    let b = brute_force(&r);
    let (f, e) = ours(&r);
    let mut worst = 0.0f64;
    for (i, reference) in b.force.iter().enumerate() {
        for (a, component) in f.iter().enumerate() {
            let d = (component[i] - reference[a]).abs();
            worst = worst.max(d / (1.0 + b.abs_sum[i]));
            assert!(
                d <= 1e-12 * (1.0 + b.abs_sum[i]),
                "particle {i} axis {a}: {} vs {}",
                component[i],
                reference[a]
            );
        }
    }
    eprintln!("ours vs brute force: worst |ΔF|/(1 + Σ|f_ij|) = {worst:.2e}");
    assert!((e.intercellular - b.e_inter).abs() <= 1e-11 * (1.0 + b.e_inter.abs()));
    assert!((e.intracellular - b.e_intra).abs() <= 1e-11 * (1.0 + b.e_intra.abs()));
}

fn compare(label: &str, r: &Reference, b: &Brute, got: &[[f64; 3]], e_inter: f64, e_intra: f64) {
    let n = r.pos.len();
    let (mut max_d, mut sum_d2, mut sum_f2, mut max_ratio, mut worst) =
        (0.0f64, 0.0, 0.0, 0.0f64, 0);
    for (i, (&mine, &theirs)) in got.iter().zip(&r.force).enumerate() {
        let d = dist(mine, theirs);
        let tol = b.table_force_bound[i] + 1e-10 * (1.0 + b.abs_sum[i]);
        sum_d2 += d * d;
        sum_f2 += r.force[i].iter().map(|v| v * v).sum::<f64>();
        max_d = max_d.max(d);
        if d / tol > max_ratio {
            max_ratio = d / tol;
            worst = i;
        }
    }
    let (rms_d, rms_f) = ((sum_d2 / n as f64).sqrt(), (sum_f2 / n as f64).sqrt());
    let tol_e_intra = b.table_energy_bound + 1e-10 * (1.0 + b.e_intra.abs());
    let tol_e_inter = 1e-10 * (1.0 + b.e_inter.abs());
    eprintln!(
        "{label} vs LAMMPS: max |ΔF| = {max_d:.3e}, RMS ΔF = {rms_d:.3e}, force RMS = {rms_f:.4}, RMS ratio = {:.2e}; \
         worst |ΔF|/bound = {max_ratio:.3} (particle {worst}); \
         ΔE_inter = {:.3e} (tol {tol_e_inter:.1e}), ΔE_intra = {:.3e} (table bound {tol_e_intra:.2e})",
        rms_d / rms_f,
        e_inter - r.e_inter,
        e_intra - r.e_intra
    );
    assert!(
        max_ratio <= 1.0,
        "{label}: particle {worst} differs from LAMMPS beyond the table bound"
    );
    assert!(
        (e_inter - r.e_inter).abs() <= tol_e_inter,
        "{label}: intercellular energy {e_inter} vs LAMMPS {}",
        r.e_inter
    );
    assert!(
        (e_intra - r.e_intra).abs() <= tol_e_intra,
        "{label}: intracellular energy {e_intra} vs LAMMPS {}",
        r.e_intra
    );
}

#[test]
fn lammps_equals_the_formulas_within_its_table_error() {
    let r = load();
    let b = brute_force(&r);
    compare("formulas", &r, &b, &b.force, b.e_inter, b.e_intra);
}

#[test]
fn our_forces_and_energies_equal_lammps_within_its_table_error() {
    let r = load();
    let b = brute_force(&r);
    let (f, e) = ours(&r);
    let got: Vec<[f64; 3]> = (0..r.pos.len())
        .map(|i| [f[0][i], f[1][i], f[2][i]])
        .collect();
    compare("engine", &r, &b, &got, e.intercellular, e.intracellular);
}
