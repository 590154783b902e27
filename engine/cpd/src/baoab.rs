//! Inertial Langevin dynamics, m r̈ = F − γ ṙ + f with γ = m/τ_d and ⟨f_i(t) f_j(0)⟩ =
//! 2γ k_BT δ(t) δ_ij, by the BAOAB splitting (Leimkuhler & Matthews, Appl. Math. Res. Express
//! 2013, 34): with h = Δt,
//!
//! - B: v += (h/2m) F(r)
//! - A: r += (h/2) v
//! - O: v = c₁ v + √((1 − c₁²) k_BT/m) η,  c₁ = e^(−h/τ_d), η ~ N(0, 1) per component
//! - A: r += (h/2) v
//! - B: v += (h/2m) F(r)
//!
//! The O step is the exact Ornstein–Uhlenbeck flow, so the scheme is stable at any friction and
//! its configurations sample the Boltzmann distribution to O(h²). The closing B of a step and the
//! opening B of the next use the same forces, the one evaluation per step, so a step here is the
//! two half kicks (added one after the other: no bit depends on where a run was cut) then A O A;
//! the velocities carried between steps are those before the closing kick
//! ([`crate::system::Velocities`]). η of particle i at step n is the overdamped step's
//! (`NoiseStream::new(seed, i, n)`), so the trajectory is bitwise the same on any thread count
//! and after a resume. k_BT = kT·μD (E_T units, [`ModelParameters::kt`]).
//!
//! LAMMPS `fix nve` + `fix langevin T T damp seed` integrates the same equation with damp = τ_d
//! (a time), by velocity Verlet with a per-step random force instead of the exact O step.

use crate::forces::Precision;
use crate::integrator::{ChunkSlots, ChunkStep, chunk_noise, displace, worse};
use crate::neighbor::{CHUNK, larger_or_nan};
use crate::params::ModelParameters;
use crate::simd::for_each_isa;
use crate::system::{SimulationBox, Velocities};
use counter_noise::NoiseStream;

/// The noise step that draws the initial velocities: one no run reaches.
const INITIAL_VELOCITY_STEP: u64 = u64::MAX;

/// Maxwell–Boltzmann velocities of variance `kt_over_mass` (k_BT/m) per component:
/// v_i = √(k_BT/m) η with η the noise of particle i at step 2⁶⁴ − 1.
pub fn initial_velocities(seed: u64, particles: usize, kt_over_mass: f64) -> Velocities {
    let spread = kt_over_mass.sqrt();
    let mut v = Velocities {
        x: Vec::with_capacity(particles),
        y: Vec::with_capacity(particles),
        z: Vec::with_capacity(particles),
    };
    for i in 0..particles {
        let eta = NoiseStream::new(seed, i as u64, INITIAL_VELOCITY_STEP).gaussian3();
        v.x.push(spread * eta[0]);
        v.y.push(spread * eta[1]);
        v.z.push(spread * eta[2]);
    }
    v
}

/// The constants of one BAOAB step.
pub(crate) struct BaoabStep {
    /// h/(2m).
    half_kick: f64,
    /// h/2.
    half_drift: f64,
    /// c₁ = e^(−h/τ_d).
    velocity_memory: f64,
    /// √((1 − c₁²) k_BT/m).
    thermal_kick: f64,
    /// h/μ: the start-up cap limits |h F/μ| as the overdamped step does.
    mobility_dt: f64,
    cap: Option<f64>,
    seed: u64,
    step: u64,
    bounds: SimulationBox,
    precision: Precision,
}

impl BaoabStep {
    pub(crate) fn new(
        p: &ModelParameters,
        (mass, damping_time): (f64, f64),
        cap: Option<f64>,
        (seed, step): (u64, u64),
        (bounds, precision): (SimulationBox, Precision),
    ) -> Self {
        let h = p.time_step;
        let kt = p.thermal_energy();
        // 1 − c₁² = −expm1(−2h/τ_d), exact to the last bits for h ≪ τ_d.
        let one_minus_c1_sq = -(-2.0 * h / damping_time).exp_m1();
        BaoabStep {
            half_kick: h / (2.0 * mass),
            half_drift: 0.5 * h,
            velocity_memory: (-h / damping_time).exp(),
            thermal_kick: (one_minus_c1_sq * kt / mass).sqrt(),
            mobility_dt: h / p.friction,
            cap,
            seed,
            step,
            bounds,
            precision,
        }
    }
}

/// One chunk of slots and its velocities.
pub(crate) struct InertialChunk<'a> {
    pub(crate) slots: ChunkSlots<'a>,
    pub(crate) velocity: [&'a mut [f64]; 3],
}

for_each_isa! {
    /// Moves one chunk of slots by one BAOAB step; returns the largest step² and the largest
    /// displacement from the reference.
    pub(crate) fn move_chunk(baoab: &BaoabStep, chunk: InertialChunk<'_>) -> ChunkStep =
        BaoabStep::move_chunk_body;
}

impl BaoabStep {
    #[inline(always)]
    fn move_chunk_body(&self, chunk: InertialChunk<'_>) -> ChunkStep {
        let InertialChunk {
            slots:
                ChunkSlots {
                    particles,
                    force,
                    positions,
                    reference,
                    moved,
                },
            velocity,
        } = chunk;
        let n = particles.len();
        let eta = chunk_noise(self.seed, particles, self.step);
        let mut finite = [true; CHUNK];
        let mut scale = [1.0; CHUNK];
        for k in 0..n {
            let f = [force[0][k], force[1][k], force[2][k]];
            finite[k] = f.iter().all(|v| v.is_finite());
            if let Some(cap) = self.cap {
                let d = f.map(|v| self.mobility_dt * v);
                let size = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).min(f64::MAX);
                if size > cap * cap {
                    scale[k] = cap / size.sqrt();
                }
            }
        }
        let crate::forces::SlotPositions { double, single } = positions;
        let mut step_sq = [0.0; CHUNK];
        let mut moved_sq = [0.0; CHUNK];
        for (axis, v) in velocity.into_iter().enumerate() {
            let x = &mut double[axis][..n];
            let axis_force = AxisForce {
                force: force[axis],
                scale: &scale,
                eta: &eta[axis],
            };
            let b = &self.bounds;
            if b.periodic[axis] {
                self.kick_drift(x, v, axis_force, &mut step_sq, |r| b.fold(axis, r));
                displace(x, reference[axis], &mut moved_sq, |d| b.wrap_delta(axis, d));
            } else {
                self.kick_drift(x, v, axis_force, &mut step_sq, |r| r);
                displace(x, reference[axis], &mut moved_sq, |d| d);
            }
            if self.precision == Precision::Single {
                for (s, &r) in single[axis].iter_mut().zip(&*x) {
                    *s = r as f32;
                }
            }
        }
        let mut measured = ChunkStep::default();
        for k in 0..n {
            let size = if finite[k] {
                step_sq[k].min(f64::MAX)
            } else {
                f64::INFINITY
            };
            if worse((size, particles[k] as usize), measured.worst) {
                measured.worst = (size, particles[k] as usize);
            }
        }
        for (d, &d2) in moved.iter_mut().zip(&moved_sq) {
            *d = d2.sqrt();
        }
        measured.displacement = moved.iter().copied().fold(0.0, larger_or_nan);
        measured
    }

    /// B B A O A along one axis (the closing half kick of the last step, then this step's),
    /// then `fold`; step² += the step's displacement².
    #[inline(always)]
    fn kick_drift(
        &self,
        x: &mut [f64],
        v: &mut [f64],
        axis: AxisForce<'_>,
        step_sq: &mut [f64; CHUNK],
        fold: impl Fn(f64) -> f64,
    ) {
        for (k, (x, v)) in x.iter_mut().zip(v.iter_mut()).enumerate() {
            let kick = self.half_kick * axis.force[k] * axis.scale[k];
            let kicked = *v + kick + kick;
            let first = self.half_drift * kicked;
            *v = self.velocity_memory * kicked + self.thermal_kick * axis.eta[k];
            let second = self.half_drift * *v;
            *x = fold(*x + first + second);
            step_sq[k] += (first + second) * (first + second);
        }
    }
}

/// One axis of a chunk's forces, start-up scale and noise.
struct AxisForce<'a> {
    force: &'a [f64],
    scale: &'a [f64; CHUNK],
    eta: &'a [f64; CHUNK],
}
