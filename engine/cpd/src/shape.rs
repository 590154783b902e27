//! Shape analysis of two fusing aggregates: the two-cap contour of thesis Fig. 2.3 (Eqs 2.6–2.9)
//! fitted to one frame of cellular-particle (CP) positions.
//!
//! # Geometry
//!
//! Two fusing aggregates (spheres, or the transaxial cross sections of parallel cylinders) are
//! modelled as two spherical caps (circle segments): cap *i* is the part of the ball (disk) of
//! radius `R_i` centred at `c_i` on the symmetry axis that lies on its own side of the contact
//! plane `x = x_p`. The caps share the neck (contact) circle of radius
//! `r = R1 sin θ1 = R2 sin θ2` (Eq. 2.7), where θ_i is the angle at aggregate *i*'s centre between
//! the axis pointing towards the contact plane and the rim of the neck. With the axis `x` pointing
//! from aggregate 1 (the larger) to aggregate 2 (the smaller):
//!
//! ```text
//! c1 = x_p − R1 cos θ1,   c2 = x_p + R2 cos θ2,   R_i² = r² + (x_p − c_i)²
//! ```
//!
//! so θ2 > π/2 (centre of the smaller aggregate beyond the plane) is represented without special
//! cases, from touching (θ = 0, r = 0) to the fully merged sphere (c1 = c2, R1 = R2,
//! θ1 = θmax, θ2 = π − θmax). The solid is the union of the two balls (as long as c1 < c2), so
//! each cap's free surface is exactly its own circle.
//!
//! **Numbering.** "1" (`theta1`, `radius1`, …) is always the *larger* aggregate, i.e. the one with
//! more particles; [`TwoCapShape::larger_id`] says which particle label (0 or 1) that is (ties go to
//! label 0). Use [`ShapeGeometry::Spheres`] for spheres (axial symmetry about the line through the
//! two centres of mass, analysed in the (x, ρ = distance from the axis) half-plane) and
//! [`ShapeGeometry::Cylinders`] for cylinders parallel to a coordinate axis (that coordinate is
//! projected out; periodic along it; the analysis is the 2-D cross section).
//!
//! # Method ([`fit_two_caps`])
//!
//! 1. **Axis** through the two aggregates' centres of mass (3-D, or 2-D after projection); x is
//!    measured along it from the larger aggregate's centre of mass, ρ from it.
//! 2. **Label plane** `x_L`: the plane ⟂ axis that misclassifies the fewest particles (aggregate
//!    labels). Its uncertainty σ_L is the width of the optimal gap (/√12) plus the misclassified
//!    count divided by the linear particle density at the plane.
//! 3. **Start**: each circle through its aggregate's far pole (extreme x) and the rim (x_L, r₀),
//!    r₀ = the largest ρ within half a CP diameter of x_L (0 if the aggregates do not touch).
//! 4. **Surface particles.** For each aggregate, its particles are binned by *direction* about its
//!    current centre `c_i` on the axis (equal-area bins: slices in cos ψ × azimuth in 3-D, equal
//!    arcs in 2-D), ψ measured from the axis pointing towards the contact plane. Only directions
//!    whose point on the cap's sphere lies at least [`PLANE_MARGIN`] (one CP diameter) from the
//!    contact plane are binned, i.e. ψ ≥ ψ_min with R cos ψ_min = R cos θ − margin: rays with
//!    ψ < θ end on the plane, not on the sphere, and the concave neck, where the two populations
//!    meet, is left out. The outermost particle of each bin is a surface point. Bins hold
//!    [`BIN_POINTS_PER_DEPTH`] particles per unit depth (bin area 16/n ≈ 14.5 at n = 1.1), but
//!    a cap gets at least [`MIN_SURFACE_BINS`] bins (small aggregates). Large bins are deliberate:
//!    for a uniform cloud the depth of the outermost centre scatters by 1/(n A), so the fit
//!    precision ∝ 1/(n √(A S)) improves with the bin area A at fixed cap area S.
//! 5. **Joint fit.** One Levenberg–Marquardt fit of the four parameters (x_p, s = r², c1, c2) to the
//!    surface points of both aggregates (each to its own circle, R_i = √(s + (x_p − c_i)²)), plus
//!    the prior (x_p − x_L)/σ_L while the caps touch (s > 0). Parameterising with s = r² makes the
//!    fit regular at touching (s ≤ 0 means the balls do not overlap: θ = 0, neck 0, the fitted
//!    x_p is then the radical plane) and at full merging (c1 = c2, where the contour alone cannot
//!    locate the plane and the labels do). Surface points beyond 4 residual scales are trimmed, and
//!    binning and fit are repeated until the parameters settle (typically 3 rounds, at most 8).
//! 6. θ1 = atan2(r, x_p − c1), θ2 = atan2(r, c2 − x_p).
//!
//! # Radius convention
//!
//! The reported radii are those of the boundary of the region uniformly filled by the particle
//! **centres** (for the synthetic test clouds: the true boundary of the sampled solid). The outermost
//! centre of a bin lies inside that boundary: for a uniform cloud with λ = n A particles per unit
//! depth in the bin column its depth is exponential with mean 1/λ, and so are the spacings between
//! the next outermost centres. The fit therefore places the outermost centres at `R_i − t_i`, with
//! the depth t_i measured on the same frame: the mean half-spacing ⟨(d₁ − d₃)/2⟩ of the surface
//! bins (d_k: k-th largest distance from the centre in the bin), pooled over both caps as an
//! estimate of 1/n (spacing × bin area) and corrected to first order for the curvature of the
//! bin column (t = g − 1.5 κ g², κ = (D − 1)/R). The offset is thus self-calibrating: no constant
//! tuned to one density, and the same code serves any density or bin size. For a packed CPD
//! aggregate the outermost centres form a layer, the spacings are small and the reported radius is
//! close to the outer layer of centres; the visual outline of particles of diameter 1 is ≈ 0.5
//! further out. Dilating the union of balls by δ gives the union of balls with radii R_i + δ, so a
//! caller who prefers the visual outline can add δ = 0.5 to both radii and recompute θ from
//! cos θ_i = (R_i cos θ_i)/(R_i + δ) (the centres and the plane stay); note that this changes θ near
//! touching (two support spheres one CP diameter apart touch after dilation by 0.5).
//!
//! [`single_aggregate_radius`] uses the same convention for one aggregate (free 3-D centre) and also
//! returns the radius of gyration Rg; [`uniform_ball_radius`] gives √(5/3)·Rg, the radius of a
//! uniform ball with that Rg, an independent estimate of the same boundary radius.
//!
//! # Mixing
//!
//! [`mixing_index`] is the **cross-plane mixing index**
//! `M = n₁'/N₁ + n₂'/N₂`, where n_i' is the number of aggregate-i particles lying on the other
//! aggregate's side of the fitted contact plane. It is 0 for unmixed aggregates separated by the
//! plane, grows as cells cross, and is 1 for completely random labels (whatever b: the fractions are
//! then V₂/V and V₁/V).
//!
//! # Errors and cost
//!
//! Bad input returns a [`ShapeError`]; nothing panics and no NaN is returned. A frame of 10⁴
//! particles takes ≈ 1.5 ms on one core (O(N) per round, plus one sort).
//!
//! # Accuracy (synthetic clouds, density 1.1, `tests/shape_synthetic.rs`)
//!
//! Along the volume-conserving trajectory (Eqs 2.8–2.9), RMS over 10 random clouds: spheres b = 1
//! (R0 = 10.2, ~9800 particles): θ 0.30° at θ = 10°, ≤ 0.24° from 15° to 90°, R ≤ 0.12 %; b = 1.7
//! (R10 = 15.9, R20 = 9.4): θ1 ≤ 0.16°, θ2 ≤ 0.27°, R ≤ 0.17 %; cylinders b = 1 (slab 40):
//! θ ≤ 0.28°, R ≤ 0.07 %. For b = 3 (R20 = 5, ~580 particles) the small cap is at the statistical
//! limit of a surface fit: θ1 ≤ 0.27°, R1 ≤ 0.07 %, but θ2 0.3–0.9° and R2 0.3–0.9 % RMS
//! (worst single cloud 1.6° / 1.8 %).

// `!(a > b)` is used on purpose: it is true for NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::fmt;

/// Minimum number of particles per aggregate for [`fit_two_caps`].
pub const MIN_PARTICLES_PER_AGGREGATE: usize = 30;
/// Surface bins are sized so that a bin column holds this many particles per unit depth.
pub const BIN_POINTS_PER_DEPTH: f64 = 16.0;
/// Bins are made smaller than [`BIN_POINTS_PER_DEPTH`] asks where a cap would get fewer than this
/// many (small aggregates).
pub const MIN_SURFACE_BINS: f64 = 24.0;
/// Surface points closer than this to the contact plane (the neck) are not used (CP diameters).
pub const PLANE_MARGIN: f64 = 1.0;

/// Which kind of aggregates fuse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ShapeGeometry {
    /// Two spheres; axial symmetry about the line through their centres of mass.
    Spheres,
    /// Two parallel cylinders along coordinate `axis` (0, 1, 2), periodic along it; the 2-D
    /// transaxial cross section is analysed.
    Cylinders { axis: usize },
}

/// The fitted two-cap shape. Index 1 = the larger aggregate (more particles), 2 = the smaller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwoCapShape {
    pub geometry: ShapeGeometry,
    /// Particle label (0 or 1) of the larger aggregate ("1" below).
    pub larger_id: u8,
    /// Particle counts [larger, smaller].
    pub n_particles: [usize; 2],
    /// Contact angle of the larger aggregate (rad), 0 when not touching.
    pub theta1: f64,
    /// Contact angle of the smaller aggregate (rad), may exceed π/2.
    pub theta2: f64,
    /// Radius of the larger aggregate's cap (boundary of the centres' region, see module docs).
    pub radius1: f64,
    pub radius2: f64,
    /// Neck radius r = R1 sin θ1 = R2 sin θ2 (0 when not touching).
    pub neck_radius: f64,
    /// Whether the two balls overlap (r² > 0).
    pub touching: bool,
    /// Centres and contact plane as coordinates along `axis` measured from `origin`.
    pub centre1_x: f64,
    pub centre2_x: f64,
    pub contact_x: f64,
    /// Plane that best separates the labels (diagnostic).
    pub label_contact_x: f64,
    /// Unit vector of the axis, from the larger to the smaller aggregate (for cylinders it lies in
    /// the cross-section plane: its component along the cylinder axis is 0).
    pub axis: [f64; 3],
    /// A unit vector ⟂ `axis` (in the cross-section plane for cylinders), for drawing the contour.
    pub perp: [f64; 3],
    /// Origin of the axis coordinate: the larger aggregate's centre of mass (for cylinders its
    /// component along the cylinder axis is set to 0).
    pub origin: [f64; 3],
    /// Surface points used in the final fit [larger, smaller].
    pub n_surface: [usize; 2],
    /// RMS residual of the surface points about the fitted envelope (length units).
    pub rms_residual: f64,
    /// Measured mean spacing g of the outermost centres in the larger aggregate's surface bins
    /// (their mean depth below the reported boundary, before the curvature correction).
    pub surface_gap: f64,
    /// Number density (per volume, or per cross-section area for cylinders) of the fitted shape.
    pub number_density: f64,
}

impl TwoCapShape {
    /// World position of the axis point with coordinate `x` and distance `rho` along `perp`.
    pub fn to_world(&self, x: f64, rho: f64) -> [f64; 3] {
        std::array::from_fn(|k| self.origin[k] + x * self.axis[k] + rho * self.perp[k])
    }

    /// Upper half of the fitted contour as (x, ρ) pairs, from the far pole of the larger cap through
    /// the neck to the far pole of the smaller one; `n` points per cap (≥ 2).
    pub fn contour(&self, n: usize) -> Vec<[f64; 2]> {
        let n = n.max(2);
        let mut out = Vec::with_capacity(2 * n);
        for k in 0..n {
            // larger cap: angle from π (far pole) down to θ1
            let a = PI - (PI - self.theta1) * k as f64 / (n - 1) as f64;
            out.push([
                self.centre1_x + self.radius1 * a.cos(),
                self.radius1 * a.sin(),
            ]);
        }
        for k in 0..n {
            let a = self.theta2 + (PI - self.theta2) * k as f64 / (n - 1) as f64;
            out.push([
                self.centre2_x - self.radius2 * a.cos(),
                self.radius2 * a.sin(),
            ]);
        }
        out
    }

    /// sin²θ1 = (r/R1)², the quantity plotted in the thesis.
    pub fn sin2_theta1(&self) -> f64 {
        self.theta1.sin().powi(2)
    }
}

/// Why a shape could not be fitted.
#[derive(Debug, Clone, PartialEq)]
pub enum ShapeError {
    /// `positions` and `aggregate` differ in length.
    LengthMismatch { positions: usize, labels: usize },
    /// A label other than 0 or 1.
    InvalidLabel { index: usize, label: u8 },
    /// A coordinate is NaN or infinite.
    NonFinite { index: usize },
    /// Cylinder axis not 0, 1 or 2.
    InvalidAxis(usize),
    /// No particle carries this label.
    EmptyAggregate(u8),
    /// Too few particles (in total, or with this label).
    TooFewParticles {
        aggregate: Option<u8>,
        count: usize,
        needed: usize,
    },
    /// The geometry cannot be fitted (coincident centres of mass, no usable surface, …).
    Degenerate(&'static str),
}

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShapeError::LengthMismatch { positions, labels } => {
                write!(f, "{positions} positions but {labels} aggregate labels")
            }
            ShapeError::InvalidLabel { index, label } => {
                write!(
                    f,
                    "particle {index} has aggregate label {label} (expected 0 or 1)"
                )
            }
            ShapeError::NonFinite { index } => {
                write!(f, "particle {index} has a non-finite coordinate")
            }
            ShapeError::InvalidAxis(a) => write!(f, "cylinder axis {a} is not 0, 1 or 2"),
            ShapeError::EmptyAggregate(a) => write!(f, "aggregate {a} has no particles"),
            ShapeError::TooFewParticles {
                aggregate,
                count,
                needed,
            } => match aggregate {
                Some(a) => write!(f, "aggregate {a} has {count} particles, need {needed}"),
                None => write!(f, "{count} particles, need {needed}"),
            },
            ShapeError::Degenerate(why) => write!(f, "degenerate geometry: {why}"),
        }
    }
}

impl std::error::Error for ShapeError {}

// ---------------------------------------------------------------------------------------------
// small vector helpers

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// A unit vector perpendicular to the unit vector `u`.
fn any_perp(u: [f64; 3]) -> [f64; 3] {
    let k = if u[0].abs() <= u[1].abs() && u[0].abs() <= u[2].abs() {
        0
    } else if u[1].abs() <= u[2].abs() {
        1
    } else {
        2
    };
    let mut e = [0.0; 3];
    e[k] = 1.0;
    let p = cross(u, e);
    scale(p, 1.0 / norm(p))
}
fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

// ---------------------------------------------------------------------------------------------
// cap geometry

/// Volume (3-D) or area (2-D) of the part of a ball/disk of radius `r` on the near side of a plane at
/// signed distance `a` from its centre (towards the plane); `a ≥ r` is the whole ball.
fn cap_measure(r: f64, a: f64, dim3: bool) -> f64 {
    if r <= 0.0 || !r.is_finite() {
        return 0.0;
    }
    let a = a.clamp(-r, r);
    if dim3 {
        let h = r - a; // height of the removed cap
        4.0 / 3.0 * PI * r.powi(3) - PI * h * h * (3.0 * r - h) / 3.0
    } else {
        PI * r * r - (r * r * (a / r).clamp(-1.0, 1.0).acos() - a * (r * r - a * a).max(0.0).sqrt())
    }
}

/// Volume of the two caps (for cylinders: the cross-section area).
pub fn two_cap_volume(shape: &TwoCapShape) -> f64 {
    let dim3 = matches!(shape.geometry, ShapeGeometry::Spheres);
    let v = cap_measure(shape.radius1, shape.radius1 * shape.theta1.cos(), dim3)
        + cap_measure(shape.radius2, shape.radius2 * shape.theta2.cos(), dim3);
    finite(v)
}

/// Radius of the uniform ball with radius of gyration `rg`: √(5/3)·Rg.
pub fn uniform_ball_radius(rg: f64) -> f64 {
    (5.0f64 / 3.0).sqrt() * rg
}

// ---------------------------------------------------------------------------------------------
// surface points

/// Outermost particles per direction bin.
struct Outer {
    /// indices (into the slices given to [`outer_points`]) of the outermost particle of each kept bin
    idx: Vec<usize>,
    /// per kept bin: (d₁ − d₃)/2
    gaps: Vec<f64>,
    /// area (3-D) or arc length (2-D) of one bin on the sphere of the given radius
    bin_size: f64,
}

/// Bin points by direction about the axis point `c` and keep the outermost of each bin.
///
/// `xs` are axial coordinates, `ts` the distance from the axis (3-D) or the signed transverse
/// coordinate (2-D), `azs` the azimuths (3-D only). `sigma` = +1 if the contact plane is towards +x.
/// Directions with angle ψ < `theta_min` from the axis towards the plane are skipped. `bin_size` is
/// the area (3-D) or arc length (2-D) of a bin on the sphere of radius `radius`. With `plane`
/// = Some((x_p, margin)), bins whose outermost point lies within `margin` of the plane (or beyond
/// it) are dropped.
#[allow(clippy::too_many_arguments)]
fn outer_points(
    xs: &[f64],
    ts: &[f64],
    azs: &[f64],
    c: f64,
    sigma: f64,
    radius: f64,
    theta_min: f64,
    dim3: bool,
    bin_size: f64,
    plane: Option<(f64, f64)>,
) -> Outer {
    let theta_min = theta_min.clamp(0.0, PI - 1e-3);
    let radius = radius.max(1e-6);
    let bin_size = bin_size.max(1e-6);
    // bin layout
    let (nbins, ku, ka, u_max, range, actual) = if dim3 {
        let u_max = theta_min.cos();
        let lu = (u_max + 1.0).max(1e-9);
        let area = 2.0 * PI * radius * radius * lu;
        let m = (area / bin_size)
            .max(MIN_SURFACE_BINS)
            .clamp(1.0, 200_000.0);
        let ku = ((m * lu / (2.0 * PI)).sqrt().round() as usize).max(1);
        let ka = ((m / ku as f64).round() as usize).max(3);
        (ku * ka, ku, ka, u_max, lu, area / (ku * ka) as f64)
    } else {
        let lphi = PI - theta_min;
        let arc = 2.0 * lphi * radius;
        let m = ((arc / bin_size).max(MIN_SURFACE_BINS).round() as usize).clamp(2, 200_000);
        (m, 0, 0, 0.0, 2.0 * lphi, arc / m as f64)
    };
    let mut best = vec![[f64::NEG_INFINITY; 3]; nbins];
    let mut best_i = vec![usize::MAX; nbins];
    let mut count = vec![0u32; nbins];
    for j in 0..xs.len() {
        let dx = xs[j] - c;
        let t = ts[j];
        let d = (dx * dx + t * t).sqrt();
        if !(d > 1e-12) {
            continue;
        }
        let b = if dim3 {
            let u = sigma * dx / d;
            if u > u_max {
                continue;
            }
            let iu = (((u_max - u) / range * ku as f64) as usize).min(ku - 1);
            let ia = (((azs[j] + PI) / (2.0 * PI) * ka as f64) as usize).min(ka - 1);
            iu * ka + ia
        } else {
            let phi = t.atan2(sigma * dx);
            let a = phi.abs();
            if a < theta_min {
                continue;
            }
            let w = if phi >= 0.0 {
                a - theta_min
            } else {
                (PI - theta_min) + (a - theta_min)
            };
            ((w / range * nbins as f64) as usize).min(nbins - 1)
        };
        count[b] += 1;
        let bb = &mut best[b];
        if d > bb[0] {
            bb[2] = bb[1];
            bb[1] = bb[0];
            bb[0] = d;
            best_i[b] = j;
        } else if d > bb[1] {
            bb[2] = bb[1];
            bb[1] = d;
        } else if d > bb[2] {
            bb[2] = d;
        }
    }
    let mut out = Outer {
        idx: Vec::new(),
        gaps: Vec::new(),
        bin_size: actual,
    };
    for b in 0..nbins {
        if count[b] < 3 {
            continue;
        }
        let j = best_i[b];
        if let Some((xp, margin)) = plane
            && sigma * (xp - xs[j]) < margin
        {
            continue;
        }
        out.idx.push(j);
        out.gaps.push(0.5 * (best[b][0] - best[b][2]));
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Levenberg–Marquardt for a handful of parameters

/// Gaussian elimination with partial pivoting for a small dense system.
fn solve_small<const P: usize>(
    mut a: SMatrix<f64, P, P>,
    mut b: SVector<f64, P>,
) -> Option<SVector<f64, P>> {
    let amax = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(amax > 0.0) || !amax.is_finite() {
        return None;
    }
    for col in 0..P {
        let piv = (col..P).max_by(|&i, &j| a[(i, col)].abs().total_cmp(&a[(j, col)].abs()))?;
        if !(a[(piv, col)].abs() > 1e-300) {
            return None;
        }
        if piv != col {
            a.swap_rows(piv, col);
            b.swap_rows(piv, col);
        }
        for row in col + 1..P {
            let f = a[(row, col)] / a[(col, col)];
            for k in col..P {
                a[(row, k)] -= f * a[(col, k)];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = SVector::<f64, P>::zeros();
    for row in (0..P).rev() {
        let mut v = b[row];
        for k in row + 1..P {
            v -= a[(row, k)] * x[k];
        }
        x[row] = v / a[(row, row)];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Minimise Σ e² where `eval(p, sink)` calls `sink(e, ∇e)` for every residual. Steps leading to
/// parameters for which `valid` is false are rejected.
fn levenberg_marquardt<const P: usize>(
    p0: SVector<f64, P>,
    valid: impl Fn(&SVector<f64, P>) -> bool,
    eval: impl Fn(&SVector<f64, P>, &mut dyn FnMut(f64, &SVector<f64, P>)),
) -> SVector<f64, P> {
    let cost_of = |p: &SVector<f64, P>| {
        let mut c = 0.0;
        eval(p, &mut |e, _| c += e * e);
        c
    };
    let mut p = p0;
    let mut cost = cost_of(&p);
    if !cost.is_finite() {
        return p;
    }
    let mut lambda = 1e-3;
    for _ in 0..100 {
        let mut jtj = SMatrix::<f64, P, P>::zeros();
        let mut jte = SVector::<f64, P>::zeros();
        eval(&p, &mut |e, g| {
            jtj += g * g.transpose();
            jte += g * e;
        });
        let mut improved = false;
        while lambda < 1e12 {
            let mut a = jtj;
            for k in 0..P {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(delta) = solve_small(a, -jte) else {
                lambda *= 10.0;
                continue;
            };
            let q = p + delta;
            if delta.iter().all(|v| v.is_finite()) && valid(&q) {
                let cq = cost_of(&q);
                if cq.is_finite() && cq <= cost {
                    let rel = (cost - cq) / cost.max(1e-300);
                    let step = delta.norm() / (1.0 + p.norm());
                    p = q;
                    cost = cq;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = true;
                    if rel < 1e-12 || step < 1e-11 {
                        return p;
                    }
                    break;
                }
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    p
}

// ---------------------------------------------------------------------------------------------
// the two-cap fit

/// Per-aggregate local coordinates.
struct Local {
    x: Vec<f64>,
    t: Vec<f64>,
    az: Vec<f64>,
}

/// Parameters (x_p, s = r², c1, c2).
type Params = SVector<f64, 4>;

fn radii(p: &Params) -> Option<(f64, f64)> {
    let r1 = p[1] + (p[0] - p[2]).powi(2);
    let r2 = p[1] + (p[0] - p[3]).powi(2);
    if r1 > 0.0 && r2 > 0.0 && r1.is_finite() && r2.is_finite() {
        Some((r1.sqrt(), r2.sqrt()))
    } else {
        None
    }
}

fn thetas(p: &Params) -> (f64, f64) {
    if p[1] <= 0.0 {
        return (0.0, 0.0);
    }
    let r = p[1].sqrt();
    (r.atan2(p[0] - p[2]), r.atan2(p[3] - p[0]))
}

/// Label plane: the cut ⟂ axis misclassifying the fewest particles. Returns (x_L, σ_L).
fn label_plane(x_big: &[f64], x_small: &[f64]) -> (f64, f64) {
    let mut all: Vec<(f64, bool)> = x_big
        .iter()
        .map(|&x| (x, false))
        .chain(x_small.iter().map(|&x| (x, true)))
        .collect();
    all.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let n = all.len();
    // W(k): misclassified if the cut is after the first k entries
    let mut w = x_big.len() as i64;
    let (mut wmin, mut kfirst, mut klast) = (w, 0usize, 0usize);
    for (k, e) in all.iter().enumerate() {
        if e.1 {
            w += 1;
        } else {
            w -= 1;
        }
        if w < wmin {
            wmin = w;
            kfirst = k + 1;
            klast = k + 1;
        } else if w == wmin {
            klast = k + 1;
        }
    }
    let cut = |k: usize| -> (f64, f64) {
        // position and width of the gap before entry k
        if k == 0 {
            (all[0].0, 0.0)
        } else if k >= n {
            (all[n - 1].0, 0.0)
        } else {
            (0.5 * (all[k - 1].0 + all[k].0), all[k].0 - all[k - 1].0)
        }
    };
    let (a, ga) = cut(kfirst);
    let (b, _) = cut(klast);
    let xl = 0.5 * (a + b);
    let near = all.iter().filter(|e| (e.0 - xl).abs() < 1.0).count().max(1) as f64;
    let lin = near / 2.0;
    let var = ga * ga / 12.0 + (b - a) * (b - a) / 12.0 + (wmin as f64 / lin).powi(2);
    (xl, var.sqrt().max(1e-3))
}

/// Fit the two-cap contour (thesis Fig. 2.3) to one frame. See the module docs for the method and
/// the radius convention. `aggregate[j]` ∈ {0, 1} is the aggregate particle j started in.
pub fn fit_two_caps(
    positions: &[[f64; 3]],
    aggregate: &[u8],
    geometry: ShapeGeometry,
) -> Result<TwoCapShape, ShapeError> {
    if positions.len() != aggregate.len() {
        return Err(ShapeError::LengthMismatch {
            positions: positions.len(),
            labels: aggregate.len(),
        });
    }
    let (dim3, cyl_axis) = match geometry {
        ShapeGeometry::Spheres => (true, None),
        ShapeGeometry::Cylinders { axis } if axis < 3 => (false, Some(axis)),
        ShapeGeometry::Cylinders { axis } => return Err(ShapeError::InvalidAxis(axis)),
    };
    let mut counts = [0usize; 2];
    let mut sums = [[0.0f64; 3]; 2];
    for (j, (p, &l)) in positions.iter().zip(aggregate).enumerate() {
        if l > 1 {
            return Err(ShapeError::InvalidLabel { index: j, label: l });
        }
        if !p.iter().all(|v| v.is_finite()) {
            return Err(ShapeError::NonFinite { index: j });
        }
        let mut q = *p;
        if let Some(k) = cyl_axis {
            q[k] = 0.0;
        }
        counts[l as usize] += 1;
        for k in 0..3 {
            sums[l as usize][k] += q[k];
        }
    }
    let needed = 2 * MIN_PARTICLES_PER_AGGREGATE;
    if positions.is_empty() {
        return Err(ShapeError::TooFewParticles {
            aggregate: None,
            count: 0,
            needed,
        });
    }
    for l in 0..2u8 {
        if counts[l as usize] == 0 {
            return Err(ShapeError::EmptyAggregate(l));
        }
    }
    for l in 0..2u8 {
        if counts[l as usize] < MIN_PARTICLES_PER_AGGREGATE {
            return Err(ShapeError::TooFewParticles {
                aggregate: Some(l),
                count: counts[l as usize],
                needed: MIN_PARTICLES_PER_AGGREGATE,
            });
        }
    }
    let big: u8 = if counts[1] > counts[0] { 1 } else { 0 };
    let small = 1 - big;
    let cm = |l: u8| scale(sums[l as usize], 1.0 / counts[l as usize] as f64);
    let (cm_big, cm_small) = (cm(big), cm(small));
    let sep = sub(cm_small, cm_big);
    let dist = norm(sep);
    // size scale for the degeneracy test
    let mut extent2 = 0.0;
    for p in positions {
        let mut q = *p;
        if let Some(k) = cyl_axis {
            q[k] = 0.0;
        }
        extent2 += dot(sub(q, cm_big), sub(q, cm_big));
    }
    let extent = (extent2 / positions.len() as f64).sqrt();
    if !(dist > 1e-6 * extent.max(1e-12)) || !(dist > 1e-9) {
        return Err(ShapeError::Degenerate(
            "the two aggregates' centres of mass coincide",
        ));
    }
    let axis = scale(sep, 1.0 / dist);
    let (perp, perp2) = match cyl_axis {
        None => {
            let e1 = any_perp(axis);
            (e1, cross(axis, e1))
        }
        Some(k) => {
            let mut ek = [0.0; 3];
            ek[k] = 1.0;
            let e1 = cross(ek, axis);
            let e1 = scale(e1, 1.0 / norm(e1));
            (e1, ek)
        }
    };
    let origin = cm_big;

    // local coordinates per aggregate (internal index 0 = larger)
    let mut loc = [
        Local {
            x: Vec::with_capacity(counts[big as usize]),
            t: Vec::with_capacity(counts[big as usize]),
            az: Vec::new(),
        },
        Local {
            x: Vec::with_capacity(counts[small as usize]),
            t: Vec::with_capacity(counts[small as usize]),
            az: Vec::new(),
        },
    ];
    for (p, &l) in positions.iter().zip(aggregate) {
        let mut q = *p;
        if let Some(k) = cyl_axis {
            q[k] = 0.0;
        }
        let r = sub(q, origin);
        let i = if l == big { 0 } else { 1 };
        let x = dot(r, axis);
        let y = dot(r, perp);
        loc[i].x.push(x);
        if dim3 {
            let z = dot(r, perp2);
            loc[i].t.push((y * y + z * z).sqrt());
            loc[i].az.push(z.atan2(y));
        } else {
            loc[i].t.push(y);
        }
    }
    let n_total = positions.len() as f64;
    let sigma = [1.0, -1.0];
    let (xl, sl) = label_plane(&loc[0].x, &loc[1].x);

    // start: each circle through its far pole and the rim (x_L, r0) of the label plane, r0 being the
    // largest distance from the axis among the particles within half a CP diameter of x_L
    let mut r0: f64 = 0.0;
    for li in &loc {
        for (x, t) in li.x.iter().zip(&li.t) {
            if (x - xl).abs() < 0.5 {
                r0 = r0.max(t.abs());
            }
        }
    }
    let far = [
        loc[0].x.iter().copied().fold(f64::INFINITY, f64::min),
        loc[1].x.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ];
    let mut c_start = [0.0; 2];
    for i in 0..2 {
        let den = 2.0 * (far[i] - xl);
        if !(den.abs() > 1e-9) {
            return Err(ShapeError::Degenerate(
                "an aggregate has no extent along the axis",
            ));
        }
        c_start[i] = (far[i] * far[i] - xl * xl - r0 * r0) / den;
    }
    let mut p = Params::new(xl, r0 * r0, c_start[0], c_start[1]);
    if radii(&p).is_none() {
        return Err(ShapeError::Degenerate("start circles"));
    }

    let mut surf: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    let mut g = 0.0;
    let mut rms = 0.0;
    for _round in 0..8 {
        let Some((r1, r2)) = radii(&p) else {
            return Err(ShapeError::Degenerate("fit left the valid region"));
        };
        let (t1, t2) = thetas(&p);
        let touching = p[1] > 0.0;
        let vol = cap_measure(r1, r1 * t1.cos(), dim3) + cap_measure(r2, r2 * t2.cos(), dim3);
        if !(vol > 0.0) {
            return Err(ShapeError::Degenerate("zero volume"));
        }
        let dens = n_total / vol;
        let rr = [r1, r2];
        // pooled 1/n from the spacings: the mean spacing in a bin is 1/(n A), A = bin size
        let (mut q_sum, mut q_n) = (0.0, 0usize);
        let mut bin_size = [1.0; 2];
        for i in 0..2 {
            let mut o = outer_points(
                &loc[i].x,
                &loc[i].t,
                &loc[i].az,
                p[2 + i],
                sigma[i],
                rr[i],
                psi_min(sigma[i] * (p[0] - p[2 + i]), rr[i]),
                dim3,
                BIN_POINTS_PER_DEPTH / dens,
                Some((p[0], PLANE_MARGIN)),
            );
            if o.idx.len() < 8 {
                // a poor intermediate centre: fall back to all directions, neck points dropped
                o = outer_points(
                    &loc[i].x,
                    &loc[i].t,
                    &loc[i].az,
                    p[2 + i],
                    sigma[i],
                    rr[i],
                    0.0,
                    dim3,
                    BIN_POINTS_PER_DEPTH / dens,
                    Some((p[0], PLANE_MARGIN)),
                );
            }
            if o.idx.len() < 3 {
                return Err(ShapeError::Degenerate("too few surface points"));
            }
            surf[i] = o.idx;
            q_sum += o.gaps.iter().sum::<f64>() * o.bin_size;
            q_n += o.gaps.len();
            bin_size[i] = o.bin_size;
        }
        let q = q_sum / q_n as f64;
        let gi = [q / bin_size[0], q / bin_size[1]];
        g = gi[0];
        let w = gi[0].max(gi[1]).max(0.02);
        let depth = [outer_depth(gi[0], r1, dim3), outer_depth(gi[1], r2, dim3)];
        let prior = if touching { Some((xl, sl)) } else { None };
        let p_old = p;
        for pass in 0..2 {
            p = fit_params(p, &loc, &surf, depth, w, prior);
            // residual statistics and trimming
            let mut ss = 0.0;
            let mut n = 0usize;
            for i in 0..2 {
                let Some((r1, r2)) = radii(&p) else { break };
                let r = [r1, r2][i];
                for &j in &surf[i] {
                    let d = ((loc[i].x[j] - p[2 + i]).powi(2) + loc[i].t[j].powi(2)).sqrt();
                    ss += (d - (r - depth[i])).powi(2);
                    n += 1;
                }
            }
            rms = (ss / n.max(1) as f64).sqrt();
            if pass == 1 {
                break;
            }
            let cut = 4.0 * rms.max(w);
            let Some((r1, r2)) = radii(&p) else { break };
            for i in 0..2 {
                let r = [r1, r2][i];
                let c = p[2 + i];
                let lx = &loc[i];
                let kept: Vec<usize> = surf[i]
                    .iter()
                    .copied()
                    .filter(|&j| {
                        let d = ((lx.x[j] - c).powi(2) + lx.t[j].powi(2)).sqrt();
                        (d - (r - depth[i])).abs() <= cut
                    })
                    .collect();
                if kept.len() >= 3 {
                    surf[i] = kept;
                }
            }
        }
        // rebinning moves the surface set discretely: stop once the geometry has settled
        let change = (p - p_old).abs();
        let tol = 1e-4 * (1.0 + r1);
        if change[0] < tol && change[2] < tol && change[3] < tol && change[1] < tol * (1.0 + r1) {
            break;
        }
    }
    let Some((r1, r2)) = radii(&p) else {
        return Err(ShapeError::Degenerate("fit left the valid region"));
    };
    let (t1, t2) = thetas(&p);
    let touching = p[1] > 0.0;
    let mut shape = TwoCapShape {
        geometry,
        larger_id: big,
        n_particles: [counts[big as usize], counts[small as usize]],
        theta1: t1,
        theta2: t2,
        radius1: r1,
        radius2: r2,
        neck_radius: if touching { p[1].sqrt() } else { 0.0 },
        touching,
        centre1_x: p[2],
        centre2_x: p[3],
        contact_x: p[0],
        label_contact_x: xl,
        axis,
        perp,
        origin,
        n_surface: [surf[0].len(), surf[1].len()],
        rms_residual: finite(rms),
        surface_gap: finite(g),
        number_density: 0.0,
    };
    let v = two_cap_volume(&shape);
    shape.number_density = if v > 0.0 { finite(n_total / v) } else { 0.0 };
    let ok = [
        shape.theta1,
        shape.theta2,
        shape.radius1,
        shape.radius2,
        shape.centre1_x,
        shape.centre2_x,
        shape.contact_x,
    ]
    .iter()
    .all(|v| v.is_finite());
    if !ok {
        return Err(ShapeError::Degenerate("non-finite fit"));
    }
    Ok(shape)
}

/// Smallest direction angle ψ (from the axis towards the plane, about the centre) whose point on the
/// sphere of radius `r` lies at least [`PLANE_MARGIN`] from the contact plane, the plane being at
/// signed distance `a` (= R cos θ when touching) from the centre.
fn psi_min(a: f64, r: f64) -> f64 {
    ((a - PLANE_MARGIN) / r.max(1e-9)).clamp(-1.0, 1.0).acos()
}

/// Expected depth of the outermost centre of a bin below the boundary of radius `r`, from the
/// measured mean half-spacing `g` = ⟨(d₁ − d₃)/2⟩. For a uniform cloud the rate per unit depth in a
/// bin column falls inwards as λ₀(1 − κt), κ = (D − 1)/r; to first order in κ,
/// E[t₁] = 1/λ₀ + κ/λ₀² and E[(t₃ − t₁)/2] = 1/λ₀ + 2.5κ/λ₀², hence E[t₁] ≈ g − 1.5κg².
fn outer_depth(g: f64, r: f64, dim3: bool) -> f64 {
    let kappa = if dim3 { 2.0 } else { 1.0 } / r.max(1e-9);
    (g - 1.5 * kappa * g * g).max(0.5 * g)
}

/// LM fit of (x_p, s, c1, c2) to the surface points (outermost centres at R_i − depth_i, residual
/// scale `w`), with the optional label-plane prior (x_L, σ_L).
fn fit_params(
    p0: Params,
    loc: &[Local; 2],
    surf: &[Vec<usize>; 2],
    depth: [f64; 2],
    w: f64,
    prior: Option<(f64, f64)>,
) -> Params {
    levenberg_marquardt(
        p0,
        |p| radii(p).is_some(),
        |p, sink| {
            let Some((r1, r2)) = radii(p) else { return };
            let rr = [r1, r2];
            for i in 0..2 {
                let c = p[2 + i];
                let r = rr[i];
                let g = depth[i];
                let dr_dc = -(p[0] - c) / r;
                let dr_dxp = (p[0] - c) / r;
                let dr_ds = 0.5 / r;
                for &j in &surf[i] {
                    let dx = loc[i].x[j] - c;
                    let d = (dx * dx + loc[i].t[j].powi(2)).sqrt().max(1e-12);
                    let e = (d - (r - g)) / w;
                    let mut grad = Params::zeros();
                    grad[0] = -dr_dxp / w;
                    grad[1] = -dr_ds / w;
                    grad[2 + i] = (-dx / d - dr_dc) / w;
                    sink(e, &grad);
                }
            }
            if let Some((xl, sl)) = prior {
                let mut grad = Params::zeros();
                grad[0] = 1.0 / sl;
                sink((p[0] - xl) / sl, &grad);
            }
        },
    )
}

// ---------------------------------------------------------------------------------------------
// single aggregate

/// Radius of one (roughly spherical) aggregate: returns (fitted sphere radius with the convention of
/// the module docs, radius of gyration Rg about the centre of mass). Compare the first with
/// [`uniform_ball_radius`]`(Rg)` = √(5/3)·Rg. Non-finite positions are ignored; with fewer than
/// [`MIN_PARTICLES_PER_AGGREGATE`] particles the fitted radius falls back to √(5/3)·Rg; no
/// particles give (0, 0).
pub fn single_aggregate_radius(positions: &[[f64; 3]]) -> (f64, f64) {
    let pts: Vec<[f64; 3]> = positions
        .iter()
        .copied()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .collect();
    if pts.is_empty() {
        return (0.0, 0.0);
    }
    let n = pts.len() as f64;
    let mut cm = [0.0; 3];
    for p in &pts {
        for k in 0..3 {
            cm[k] += p[k] / n;
        }
    }
    let rg = finite(
        (pts.iter()
            .map(|p| dot(sub(*p, cm), sub(*p, cm)))
            .sum::<f64>()
            / n)
            .sqrt(),
    );
    let fallback = (uniform_ball_radius(rg), rg);
    if pts.len() < MIN_PARTICLES_PER_AGGREGATE || !(rg > 1e-9) {
        return fallback;
    }
    let mut p = SVector::<f64, 4>::new(cm[0], cm[1], cm[2], uniform_ball_radius(rg));
    let mut xs = vec![0.0; pts.len()];
    let mut ts = vec![0.0; pts.len()];
    let mut azs = vec![0.0; pts.len()];
    for _round in 0..6 {
        let c = [p[0], p[1], p[2]];
        let r = p[3];
        for (j, q) in pts.iter().enumerate() {
            let d = sub(*q, c);
            xs[j] = d[2];
            ts[j] = d[0].hypot(d[1]);
            azs[j] = d[1].atan2(d[0]);
        }
        let dens = n / (4.0 / 3.0 * PI * r.powi(3));
        let o = outer_points(
            &xs,
            &ts,
            &azs,
            0.0,
            1.0,
            r,
            0.0,
            true,
            BIN_POINTS_PER_DEPTH / dens,
            None,
        );
        if o.idx.len() < 4 {
            return fallback;
        }
        let gap = o.gaps.iter().sum::<f64>() / o.gaps.len() as f64;
        let w = gap.max(0.02);
        let g = outer_depth(gap, r, true);
        let mut idx = o.idx;
        let p_old = p;
        for pass in 0..2 {
            p = levenberg_marquardt(
                p,
                |q| q[3] > 0.0,
                |q, sink| {
                    for &j in &idx {
                        let d = sub(pts[j], [q[0], q[1], q[2]]);
                        let dn = norm(d).max(1e-12);
                        let e = (dn - (q[3] - g)) / w;
                        let grad = SVector::<f64, 4>::new(
                            -d[0] / dn / w,
                            -d[1] / dn / w,
                            -d[2] / dn / w,
                            -1.0 / w,
                        );
                        sink(e, &grad);
                    }
                },
            );
            if pass == 1 {
                break;
            }
            let res: Vec<f64> = idx
                .iter()
                .map(|&j| norm(sub(pts[j], [p[0], p[1], p[2]])) - (p[3] - g))
                .collect();
            let rms = (res.iter().map(|e| e * e).sum::<f64>() / res.len() as f64).sqrt();
            let cut = 4.0 * rms.max(g);
            let kept: Vec<usize> = idx
                .iter()
                .zip(&res)
                .filter(|(_, e)| e.abs() <= cut)
                .map(|(&j, _)| j)
                .collect();
            if kept.len() >= 4 {
                idx = kept;
            }
        }
        if (p - p_old).abs().max() < 1e-8 * (1.0 + p[3]) {
            break;
        }
    }
    if p.iter().all(|v| v.is_finite()) && p[3] > 0.0 {
        (p[3], rg)
    } else {
        fallback
    }
}

// ---------------------------------------------------------------------------------------------
// mixing

/// Cross-plane mixing index M = n₁'/N₁ + n₂'/N₂ (module docs): the fraction of each aggregate's
/// particles lying on the other aggregate's side of the fitted contact plane, summed. 0 when
/// unmixed, 1 for random labels. Particles with labels other than 0/1 or non-finite coordinates are
/// ignored; returns 0 when nothing is left.
pub fn mixing_index(positions: &[[f64; 3]], aggregate: &[u8], shape: &TwoCapShape) -> f64 {
    let mut n = [0usize; 2];
    let mut wrong = [0usize; 2];
    for (p, &l) in positions.iter().zip(aggregate) {
        if l > 1 || !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        let mut q = *p;
        if let ShapeGeometry::Cylinders { axis } = shape.geometry
            && axis < 3
        {
            q[axis] = 0.0;
        }
        let x = dot(sub(q, shape.origin), shape.axis);
        let i = if l == shape.larger_id { 0 } else { 1 };
        n[i] += 1;
        let on_other_side = if i == 0 {
            x > shape.label_contact_x
        } else {
            x < shape.label_contact_x
        };
        if on_other_side {
            wrong[i] += 1;
        }
    }
    let mut m = 0.0;
    for i in 0..2 {
        if n[i] > 0 {
            m += wrong[i] as f64 / n[i] as f64;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cap_measure_limits() {
        let r = 2.0;
        assert!((cap_measure(r, r, true) - 4.0 / 3.0 * PI * 8.0).abs() < 1e-12);
        assert!(cap_measure(r, -r, true).abs() < 1e-12);
        assert!((cap_measure(r, 0.0, true) - 2.0 / 3.0 * PI * 8.0).abs() < 1e-12);
        assert!((cap_measure(r, r, false) - PI * 4.0).abs() < 1e-12);
        assert!((cap_measure(r, 0.0, false) - PI * 2.0).abs() < 1e-12);
        assert!(cap_measure(r, -r, false).abs() < 1e-12);
    }

    #[test]
    fn thetas_from_params() {
        // x_p = 0, r = 1, c1 = −1 → θ1 = 45°; c2 = −0.5 (beyond the plane) → θ2 > 90°
        let p = Params::new(0.0, 1.0, -1.0, -0.5);
        let (t1, t2) = thetas(&p);
        assert!((t1 - PI / 4.0).abs() < 1e-12);
        assert!(t2 > PI / 2.0 && (t2 - (1.0f64).atan2(-0.5)).abs() < 1e-12);
        let (r1, r2) = radii(&p).unwrap();
        assert!((r1 * t1.sin() - r2 * t2.sin()).abs() < 1e-12);
        // not touching
        assert_eq!(thetas(&Params::new(0.0, -1.0, -3.0, 3.0)), (0.0, 0.0));
    }

    #[test]
    fn label_plane_perfect_split() {
        let a: Vec<f64> = (0..50).map(|k| -(k as f64) * 0.1 - 0.3).collect();
        let b: Vec<f64> = (0..50).map(|k| k as f64 * 0.1 + 0.5).collect();
        let (x, s) = label_plane(&a, &b);
        assert!((x - 0.1).abs() < 1e-12, "{x}");
        assert!(s > 0.0 && s < 0.5);
    }

    #[test]
    fn lm_fits_a_line() {
        // fit y = a + b x to exact data
        let data: Vec<(f64, f64)> = (0..10).map(|k| (k as f64, 2.0 + 0.5 * k as f64)).collect();
        let p = levenberg_marquardt(
            SVector::<f64, 2>::new(0.0, 0.0),
            |_| true,
            |p, sink| {
                for &(x, y) in &data {
                    sink(p[0] + p[1] * x - y, &SVector::<f64, 2>::new(1.0, x));
                }
            },
        );
        assert!((p[0] - 2.0).abs() < 1e-9 && (p[1] - 0.5).abs() < 1e-9);
    }

    #[test]
    fn errors_not_panics() {
        let g = ShapeGeometry::Spheres;
        assert!(matches!(
            fit_two_caps(&[], &[], g),
            Err(ShapeError::TooFewParticles { .. })
        ));
        assert!(matches!(
            fit_two_caps(&[[0.0; 3]], &[], g),
            Err(ShapeError::LengthMismatch { .. })
        ));
        assert!(matches!(
            fit_two_caps(&[[0.0; 3]; 40], &[0; 40], g),
            Err(ShapeError::EmptyAggregate(1))
        ));
        assert!(matches!(
            fit_two_caps(&[[0.0; 3], [1.0; 3]], &[0, 2], g),
            Err(ShapeError::InvalidLabel { index: 1, label: 2 })
        ));
        assert!(matches!(
            fit_two_caps(
                &[[0.0; 3]; 2],
                &[0, 1],
                ShapeGeometry::Cylinders { axis: 3 }
            ),
            Err(ShapeError::InvalidAxis(3))
        ));
        assert!(matches!(
            fit_two_caps(&[[f64::NAN, 0.0, 0.0], [1.0; 3]], &[0, 1], g),
            Err(ShapeError::NonFinite { index: 0 })
        ));
        // coincident points: both aggregates at the same place
        let pos = vec![[1.0, 2.0, 3.0]; 100];
        let lab: Vec<u8> = (0..100).map(|k| (k % 2) as u8).collect();
        assert!(matches!(
            fit_two_caps(&pos, &lab, g),
            Err(ShapeError::Degenerate(_))
        ));
        // two coincident clusters at different places: no surface to fit, but no panic/NaN
        let mut pos = vec![[0.0; 3]; 50];
        pos.extend(vec![[5.0, 0.0, 0.0]; 50]);
        let lab: Vec<u8> = (0..100).map(|k| (k >= 50) as u8).collect();
        match fit_two_caps(&pos, &lab, g) {
            Ok(s) => assert!(s.theta1.is_finite() && s.radius1.is_finite()),
            Err(e) => assert!(matches!(e, ShapeError::Degenerate(_)), "{e}"),
        }
        assert_eq!(single_aggregate_radius(&[]), (0.0, 0.0));
        let (r, rg) = single_aggregate_radius(&[[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]);
        assert_eq!((r, rg), (0.0, 0.0));
        let (r, rg) = single_aggregate_radius(&vec![[3.0, 1.0, 1.0]; 100]);
        assert!(r.is_finite() && rg.is_finite());
    }
}
