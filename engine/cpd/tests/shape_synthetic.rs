//! Synthetic two-cap particle clouds for `cpd::shape`: points sampled uniformly (number density 1.1)
//! inside the exact two-cap solid along the volume-conserving fusion trajectory of thesis Eqs
//! 2.6–2.9 (R_i = R_i0 ρ0s(θ_i), neck condition R1 sin θ1 = R2 sin θ2, b = R10/R20), randomly
//! oriented and placed, labelled by cap. Run with `--nocapture` to see the accuracy tables.

use cpd::shape::{
    ShapeGeometry, TwoCapShape, fit_two_caps, mixing_index, single_aggregate_radius,
    two_cap_volume, uniform_ball_radius,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;

const DENSITY: f64 = 1.1;
const DEG: f64 = PI / 180.0;

/// Eq. 2.8: R/R0 at constant volume for spheres.
fn rho0s(t: f64) -> f64 {
    let c = t.cos();
    2f64.powf(2.0 / 3.0) * (1.0 + c).powf(-2.0 / 3.0) * (2.0 - c).powf(-1.0 / 3.0)
}

/// R/R0 at constant cross-section area for cylinders (circle segment of angle θ).
fn rho_cyl(t: f64) -> f64 {
    (PI / (PI - t + t.sin() * t.cos())).sqrt()
}

fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa = f(a);
    assert!(fa * f(b) <= 0.0, "no bracket");
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if (f(m) > 0.0) == (fa > 0.0) {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// θ2 from the neck condition R10 ρ(θ1) sin θ1 = R20 ρ(θ2) sin θ2 (ρ sin θ increases on (0, π)).
fn theta2_of(t1: f64, r10: f64, r20: f64, rho: fn(f64) -> f64) -> f64 {
    let target = r10 * rho(t1) * t1.sin();
    bisect(|t| r20 * rho(t) * t.sin() - target, 1e-12, PI - 1e-3)
}

/// θmax(b): the caps lie on one sphere, θ2 = π − θ1 and R1 = R2.
fn theta_max(r10: f64, r20: f64, rho: fn(f64) -> f64) -> f64 {
    if (r10 - r20).abs() < 1e-12 {
        return PI / 2.0;
    }
    bisect(|t| r10 * rho(t) - r20 * rho(PI - t), 1e-6, PI / 2.0)
}

#[derive(Clone, Copy, Debug)]
struct Truth {
    r1: f64,
    r2: f64,
    t1: f64,
    t2: f64,
}

struct Cloud {
    pos: Vec<[f64; 3]>,
    lab: Vec<u8>,
}

fn unit(rng: &mut StdRng) -> [f64; 3] {
    loop {
        let v: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(rng));
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if n > 1e-6 {
            return [v[0] / n, v[1] / n, v[2] / n];
        }
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Local geometry: contact plane x = 0, c1 = −R1 cos θ1, c2 = R2 cos θ2. `gap` > 0 instead
/// places two whole balls with that surface separation (θ = 0).
fn inside(x: f64, rr2: f64, t: &Truth, gap: f64) -> Option<u8> {
    if gap > 0.0 {
        let c1 = -t.r1 - 0.5 * gap;
        let c2 = t.r2 + 0.5 * gap;
        if (x - c1).powi(2) + rr2 <= t.r1 * t.r1 {
            return Some(0);
        }
        if (x - c2).powi(2) + rr2 <= t.r2 * t.r2 {
            return Some(1);
        }
        return None;
    }
    let c1 = -t.r1 * t.t1.cos();
    let c2 = t.r2 * t.t2.cos();
    if x <= 0.0 {
        ((x - c1).powi(2) + rr2 <= t.r1 * t.r1).then_some(0)
    } else {
        ((x - c2).powi(2) + rr2 <= t.r2 * t.r2).then_some(1)
    }
}

fn x_range(t: &Truth, gap: f64) -> (f64, f64) {
    if gap > 0.0 {
        (-2.0 * t.r1 - 0.5 * gap, 2.0 * t.r2 + 0.5 * gap)
    } else {
        let c1 = -t.r1 * t.t1.cos();
        let c2 = t.r2 * t.t2.cos();
        ((c1 - t.r1).min(0.0), (c2 + t.r2).max(0.0))
    }
}

/// Uniform Poisson-like cloud (fixed count = density × volume) in the two-cap solid, 3-D.
fn sphere_cloud(t: &Truth, gap: f64, seed: u64) -> Cloud {
    let mut rng = StdRng::seed_from_u64(seed);
    let (x0, x1) = x_range(t, gap);
    let rm = t.r1.max(t.r2);
    // volume by the cap formula (or two balls)
    let vol = if gap > 0.0 {
        4.0 / 3.0 * PI * (t.r1.powi(3) + t.r2.powi(3))
    } else {
        cap_vol(t.r1, t.r1 * t.t1.cos()) + cap_vol(t.r2, t.r2 * t.t2.cos())
    };
    let n = (DENSITY * vol).round() as usize;
    let u = unit(&mut rng);
    let e1 = {
        let v = cross(u, unit(&mut rng));
        let m = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / m, v[1] / m, v[2] / m]
    };
    let e2 = cross(u, e1);
    let o: [f64; 3] = std::array::from_fn(|_| rng.random_range(-50.0..50.0));
    let mut pos = Vec::with_capacity(n);
    let mut lab = Vec::with_capacity(n);
    while pos.len() < n {
        let x = rng.random_range(x0..x1);
        let y = rng.random_range(-rm..rm);
        let z = rng.random_range(-rm..rm);
        if let Some(l) = inside(x, y * y + z * z, t, gap) {
            pos.push(std::array::from_fn(|k| {
                o[k] + x * u[k] + y * e1[k] + z * e2[k]
            }));
            lab.push(l);
        }
    }
    Cloud { pos, lab }
}

fn cap_vol(r: f64, a: f64) -> f64 {
    let h = r - a.clamp(-r, r);
    4.0 / 3.0 * PI * r.powi(3) - PI * h * h * (3.0 * r - h) / 3.0
}

fn seg_area(r: f64, a: f64) -> f64 {
    let a = a.clamp(-r, r);
    PI * r * r - (r * r * (a / r).acos() - a * (r * r - a * a).sqrt())
}

/// Periodic slab of two fusing cylinders along coordinate `k` (length `len`).
fn cylinder_cloud(t: &Truth, k: usize, len: f64, seed: u64) -> Cloud {
    let mut rng = StdRng::seed_from_u64(seed);
    let (x0, x1) = x_range(t, 0.0);
    let rm = t.r1.max(t.r2);
    let area = seg_area(t.r1, t.r1 * t.t1.cos()) + seg_area(t.r2, t.r2 * t.t2.cos());
    let n = (DENSITY * area * len).round() as usize;
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    let beta: f64 = rng.random_range(0.0..2.0 * PI);
    let (u, w) = ([beta.cos(), beta.sin()], [-beta.sin(), beta.cos()]);
    let o: [f64; 2] = [rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0)];
    let mut pos = Vec::with_capacity(n);
    let mut lab = Vec::with_capacity(n);
    while pos.len() < n {
        let x = rng.random_range(x0..x1);
        let y = rng.random_range(-rm..rm);
        if let Some(l) = inside(x, y * y, t, 0.0) {
            let mut p = [0.0; 3];
            p[i] = o[0] + x * u[0] + y * w[0];
            p[j] = o[1] + x * u[1] + y * w[1];
            p[k] = rng.random_range(0.0..len);
            pos.push(p);
            lab.push(l);
        }
    }
    Cloud { pos, lab }
}

fn trajectory(r10: f64, r20: f64, t1: f64, rho: fn(f64) -> f64) -> Truth {
    let t2 = theta2_of(t1, r10, r20, rho);
    Truth {
        r1: r10 * rho(t1),
        r2: r20 * rho(t2),
        t1,
        t2,
    }
}

struct Err4 {
    dt1: f64,
    dt2: f64,
    dr1: f64,
    dr2: f64,
}

fn errors(s: &TwoCapShape, t: &Truth) -> Err4 {
    Err4 {
        dt1: (s.theta1 - t.t1) / DEG,
        dt2: (s.theta2 - t.t2) / DEG,
        dr1: 100.0 * (s.radius1 / t.r1 - 1.0),
        dr2: 100.0 * (s.radius2 / t.r2 - 1.0),
    }
}

/// Fit `seeds` clouds per case; print the worst, mean and RMS errors; return per case
/// (θ1 in deg, worst |Δθ1|, |Δθ2| in deg, worst |ΔR1|, |ΔR2| in %).
fn sweep(name: &str, cases: &[(f64, f64, f64)], seeds: u64, cyl: bool) -> Vec<(f64, [f64; 4])> {
    println!("\n{name}: worst over {seeds} seeds (θ in deg, R in %)");
    println!("  b      θ1     θ2     | max|Δθ1| max|Δθ2| max|ΔR1|% max|ΔR2|%  N     rms   gap");
    let mut out = Vec::new();
    for &(r10, r20, t1d) in cases {
        let rho = if cyl { rho_cyl } else { rho0s };
        let t = trajectory(r10, r20, t1d * DEG, rho);
        let mut w = [0.0f64; 4];
        let mut m = [0.0f64; 4];
        let mut q = [0.0f64; 4];
        let mut last = None;
        for seed in 0..seeds {
            let sd = 1000 * seed + (t1d * 10.0) as u64 + (r10 * 100.0) as u64;
            let (cl, geom) = if cyl {
                let k = (seed % 3) as usize;
                (
                    cylinder_cloud(&t, k, 40.0, sd),
                    ShapeGeometry::Cylinders { axis: k },
                )
            } else {
                (sphere_cloud(&t, 0.0, sd), ShapeGeometry::Spheres)
            };
            let s = fit_two_caps(&cl.pos, &cl.lab, geom).expect("fit");
            let e = errors(&s, &t);
            w[0] = w[0].max(e.dt1.abs());
            w[1] = w[1].max(e.dt2.abs());
            w[2] = w[2].max(e.dr1.abs());
            w[3] = w[3].max(e.dr2.abs());
            for ((mk, qk), v) in m
                .iter_mut()
                .zip(q.iter_mut())
                .zip([e.dt1, e.dt2, e.dr1, e.dr2])
            {
                *mk += v / seeds as f64;
                *qk += v * v / seeds as f64;
            }
            last = Some((s, cl.pos.len()));
        }
        let (s, n) = last.unwrap();
        println!(
            "  {:<5.2} {:>6.2} {:>6.2} | {:>7.3} {:>8.3} {:>8.3} {:>8.3}  {:>5} {:.3} {:.3} | mean {:+.3} {:+.3} {:+.3} {:+.3} | rms {:.3} {:.3} {:.3} {:.3} | surf {:?}",
            r10 / r20,
            t.t1 / DEG,
            t.t2 / DEG,
            w[0],
            w[1],
            w[2],
            w[3],
            n,
            s.rms_residual,
            s.surface_gap,
            m[0],
            m[1],
            m[2],
            m[3],
            q[0].sqrt(),
            q[1].sqrt(),
            q[2].sqrt(),
            q[3].sqrt(),
            s.n_surface
        );
        out.push((t1d, w));
    }
    out
}

/// Tolerances: [θ1 (deg), θ2 (deg), R1 (%), R2 (%)].
fn check(name: &str, res: &[(f64, [f64; 4])], tol: [f64; 4]) {
    let what = ["θ1 (deg)", "θ2 (deg)", "R1 (%)", "R2 (%)"];
    for (t1d, w) in res {
        for k in 0..4 {
            assert!(
                w[k] < tol[k],
                "{name}: θ1 = {t1d}°: {} error {:.3} ≥ {}",
                what[k],
                w[k],
                tol[k]
            );
        }
    }
}

fn seeds() -> u64 {
    std::env::var("SHAPE_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3)
}

#[test]
fn spheres_even_b1() {
    let cases: Vec<_> = [10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 75.0, 85.0, 89.0, 90.0]
        .iter()
        .map(|&t| (10.2, 10.2, t))
        .collect();
    let res = sweep("spheres b = 1 (R0 = 10.2)", &cases, seeds(), false);
    check("b=1", &res, [1.0, 1.0, 1.0, 1.0]);
}

#[test]
fn spheres_uneven_b17() {
    let tm = theta_max(15.9, 9.4, rho0s) / DEG;
    let cases: Vec<_> = [10.0, 20.0, 30.0, 45.0, 55.0, tm - 1.0, tm]
        .iter()
        .map(|&t| (15.9, 9.4, t))
        .collect();
    println!("b = 15.9/9.4: θmax = {tm:.3}°");
    let res = sweep(
        "spheres b = 1.69 (R10 = 15.9, R20 = 9.4)",
        &cases,
        seeds(),
        false,
    );
    check("b=1.7", &res, [1.0, 1.0, 1.0, 1.0]);
}

/// b = 3 with the smaller aggregate of S2's size (R20 = 9.4, R10 = 28.2): the 1° and 1 %.
#[test]
fn spheres_uneven_b3() {
    let tm = theta_max(28.2, 9.4, rho0s) / DEG;
    println!("b = 3: θmax = {tm:.3}°");
    let cases: Vec<_> = [10.0, 15.0, 20.0, 25.0, 30.0, 35.0, tm]
        .iter()
        .map(|&t| (28.2, 9.4, t))
        .collect();
    let res = sweep(
        "spheres b = 3 (R10 = 28.2, R20 = 9.4)",
        &cases,
        seeds(),
        false,
    );
    check("b=3", &res, [1.0, 1.0, 1.0, 1.0]);
}

/// b = 3 with a small second aggregate (R20 = 5), at the statistical limit of a surface fit.
#[test]
fn spheres_uneven_b3_small_second_aggregate() {
    let tm = theta_max(15.0, 5.0, rho0s) / DEG;
    println!("b = 3: θmax = {tm:.3}°");
    let cases: Vec<_> = [10.0, 15.0, 20.0, 25.0, 30.0, 35.0, tm]
        .iter()
        .map(|&t| (15.0, 5.0, t))
        .collect();
    let res = sweep("spheres b = 3 (R10 = 15, R20 = 5)", &cases, seeds(), false);
    // The smaller aggregate (R20 = 5: ~580 particles, ~24 surface bins) is at the statistical limit
    // of a surface fit: over 10 seeds the RMS errors of θ2 are 0.3–0.9° (worst 1.6°) and of R2
    // 0.3–0.9 % (worst 1.8 %, on the shallow caps near merging). Near touching θ2 inherits 3× the
    // θ1 error (sin θ2 ≈ b sin θ1). θ1 and R1 meet 1° / 1 %; θ2 and R2 are checked at 2.5.
    check("b=3", &res, [1.0, 2.5, 1.0, 2.5]);
}

#[test]
fn cylinders_even_b1() {
    let cases: Vec<_> = [10.0, 20.0, 30.0, 45.0, 60.0, 75.0, 85.0]
        .iter()
        .map(|&t| (10.2, 10.2, t))
        .collect();
    let res = sweep(
        "cylinders b = 1 (R0 = 10.2, slab 40)",
        &cases,
        seeds(),
        true,
    );
    check("cyl b=1", &res, [1.0, 1.0, 1.0, 1.0]);
}

#[test]
fn separated_spheres_are_not_touching() {
    let t = Truth {
        r1: 10.2,
        r2: 10.2,
        t1: 0.0,
        t2: 0.0,
    };
    let cl = sphere_cloud(&t, 1.0, 7);
    let s = fit_two_caps(&cl.pos, &cl.lab, ShapeGeometry::Spheres).unwrap();
    println!("separated by 1: {s:?}");
    assert!(!s.touching);
    assert_eq!((s.theta1, s.theta2, s.neck_radius), (0.0, 0.0, 0.0));
    assert!((s.radius1 / 10.2 - 1.0).abs() < 0.01);
    assert!((s.radius2 / 10.2 - 1.0).abs() < 0.01);
    // centre distance = 2 R + gap
    assert!(((s.centre2_x - s.centre1_x) - 21.4).abs() < 0.2);
}

#[test]
fn labels_swapped_larger_is_aggregate_1() {
    let t = trajectory(15.9, 9.4, 30.0 * DEG, rho0s);
    let cl = sphere_cloud(&t, 0.0, 11);
    let lab: Vec<u8> = cl.lab.iter().map(|l| 1 - l).collect();
    let s = fit_two_caps(&cl.pos, &lab, ShapeGeometry::Spheres).unwrap();
    assert_eq!(s.larger_id, 1);
    assert!((s.theta1 - t.t1).abs() < DEG);
    assert!((s.theta2 - t.t2).abs() < DEG);
    assert!(s.n_particles[0] > s.n_particles[1]);
}

#[test]
fn volume_and_contour_are_consistent() {
    let t = trajectory(15.9, 9.4, 40.0 * DEG, rho0s);
    let cl = sphere_cloud(&t, 0.0, 5);
    let s = fit_two_caps(&cl.pos, &cl.lab, ShapeGeometry::Spheres).unwrap();
    let v_true = cap_vol(t.r1, t.r1 * t.t1.cos()) + cap_vol(t.r2, t.r2 * t.t2.cos());
    let v = two_cap_volume(&s);
    assert!((v / v_true - 1.0).abs() < 0.02, "{v} vs {v_true}");
    assert!((s.number_density / DENSITY - 1.0).abs() < 0.02);
    // neck condition and contour continuity at the neck
    assert!((s.radius1 * s.theta1.sin() - s.neck_radius).abs() < 1e-9);
    assert!((s.radius2 * s.theta2.sin() - s.neck_radius).abs() < 1e-9);
    let c = s.contour(50);
    let (a, b) = (c[49], c[50]);
    assert!((a[0] - s.contact_x).abs() < 1e-9 && (b[0] - s.contact_x).abs() < 1e-9);
    assert!((a[1] - s.neck_radius).abs() < 1e-9 && (b[1] - s.neck_radius).abs() < 1e-9);
    // the far poles map onto the cloud's extreme particles along the axis
    let w = s.to_world(s.centre1_x - s.radius1, 0.0);
    let dmin = cl
        .pos
        .iter()
        .map(|p| ((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2) + (p[2] - w[2]).powi(2)).sqrt())
        .fold(f64::INFINITY, f64::min);
    assert!(dmin < 1.5, "{dmin}");
}

#[test]
fn single_sphere_radius() {
    println!("\nsingle ball R = 10.2: seed, fitted R (err %), Rg, sqrt(5/3) Rg (err %)");
    for seed in 0..3 {
        let t = Truth {
            r1: 10.2,
            r2: 10.2,
            t1: 0.0,
            t2: 0.0,
        };
        // one ball: take aggregate 0 of two separated balls
        let cl = sphere_cloud(&t, 1.0, 100 + seed);
        let pos: Vec<[f64; 3]> = cl
            .pos
            .iter()
            .zip(&cl.lab)
            .filter(|(_, l)| **l == 0)
            .map(|(p, _)| *p)
            .collect();
        let (r, rg) = single_aggregate_radius(&pos);
        let rb = uniform_ball_radius(rg);
        println!(
            "  {seed} {r:.4} ({:+.3}%)  {rg:.4}  {rb:.4} ({:+.3}%)  N = {}",
            100.0 * (r / 10.2 - 1.0),
            100.0 * (rb / 10.2 - 1.0),
            pos.len()
        );
        assert!((r / 10.2 - 1.0).abs() < 0.01);
        assert!((rb / 10.2 - 1.0).abs() < 0.01);
    }
}

#[test]
fn mixing_index_grows_with_swaps() {
    for &(r10, r20, t1d) in &[(10.2, 10.2, 40.0), (15.0, 5.0, 25.0)] {
        let t = trajectory(r10, r20, t1d * DEG, rho0s);
        let cl = sphere_cloud(&t, 0.0, 21);
        let s = fit_two_caps(&cl.pos, &cl.lab, ShapeGeometry::Spheres).unwrap();
        let m0 = mixing_index(&cl.pos, &cl.lab, &s);
        let mut rng = StdRng::seed_from_u64(3);
        let mut lab = cl.lab.clone();
        for l in lab.iter_mut() {
            if rng.random::<f64>() < 0.2 {
                *l = 1 - *l;
            }
        }
        let m20 = mixing_index(&cl.pos, &lab, &s);
        // the shape fitted to the mixed labels still separates the sides
        let s20 = fit_two_caps(&cl.pos, &lab, ShapeGeometry::Spheres);
        let m20b = s20
            .as_ref()
            .map(|s| mixing_index(&cl.pos, &lab, s))
            .unwrap_or(f64::NAN);
        println!(
            "mixing b = {:.1}: unmixed {m0:.4}, 20 % swapped {m20:.4} (refit {m20b:.4})",
            r10 / r20
        );
        // not exactly 0: the axis through the centres of mass is tilted by a few 0.1° from the
        // true one (CM noise of the small aggregate), so a few particles at the rim of the neck
        // fall on the other side of the plane ⟂ axis: a floor of a few / N_small
        assert!(m0 < 0.02, "{m0}");
        assert!(m20 > 0.1, "{m20}");
        assert!(m20b > 0.1, "{m20b}");
    }
}

#[test]
fn timing_10k_particles() {
    let t = trajectory(10.2, 10.2, 30.0 * DEG, rho0s);
    let cl = sphere_cloud(&t, 0.0, 99);
    let n = cl.pos.len();
    let _ = fit_two_caps(&cl.pos, &cl.lab, ShapeGeometry::Spheres).unwrap();
    let reps = 20;
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        std::hint::black_box(fit_two_caps(&cl.pos, &cl.lab, ShapeGeometry::Spheres).unwrap());
    }
    let dt = t0.elapsed().as_secs_f64() / reps as f64;
    println!("fit_two_caps on {n} particles: {:.3} ms", dt * 1e3);
    // generous bound: the test machine is shared
    assert!(dt < 0.05, "{dt} s");
}

#[test]
fn no_nan_on_tiny_or_degenerate_clouds() {
    // two coincident points
    let r = fit_two_caps(&[[1.0; 3], [1.0; 3]], &[0, 1], ShapeGeometry::Spheres);
    assert!(r.is_err());
    // small clusters in a line: an error or finite numbers
    let mut pos = Vec::new();
    let mut lab = Vec::new();
    for k in 0..80 {
        pos.push([k as f64 * 0.1, 0.0, 0.0]);
        lab.push((k >= 40) as u8);
    }
    for g in [ShapeGeometry::Spheres, ShapeGeometry::Cylinders { axis: 2 }] {
        if let Ok(s) = fit_two_caps(&pos, &lab, g) {
            assert!(s.theta1.is_finite() && s.theta2.is_finite() && s.radius1.is_finite());
            assert!(mixing_index(&pos, &lab, &s).is_finite());
            assert!(two_cap_volume(&s).is_finite());
        }
    }
    let (r, rg) = single_aggregate_radius(&pos);
    assert!(r.is_finite() && rg.is_finite());
}
