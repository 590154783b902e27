//! Overdamped Langevin dynamics (Eq. 2.2) by the Euler–Maruyama scheme:
//!
//! r(t + Δt) = r(t) + (Δt/μ) F(r(t)) + √(2 kT D Δt) η,  η ~ N(0, 1) per component,
//!
//! which is what LAMMPS `fix brownian` integrates (with `rng gaussian`); kT = 1 (units of μD)
//! is the thesis's noise. The noise of particle i at step n is
//! `NoiseStream::new(seed, i, n).gaussian3()`, drawn a chunk at a time by
//! `counter_noise::fill_gaussian3`. Inertial Langevin dynamics ([`Dynamics::Langevin`]) take
//! the same noise in their BAOAB step ([`crate::baoab`]).
//!
//! ## Start-up and blow-ups
//! Scenes can start with overlapping particles (two CPs of one cell 1e-3 apart push with ~1e40).
//! For the first `startup_steps` steps every deterministic displacement is capped at
//! `startup_max_displacement` (0.02 σ by default; the cap only rescales |Δt F/μ|, the noise is
//! untouched), in the manner of LAMMPS `fix nve/limit`; afterwards the dynamics are exact. A
//! non-finite force (from any step, start-up included) or, after start-up, a deterministic
//! displacement above `blowup_displacement` (0.5 σ in one step, far beyond the ~0.01 of a healthy
//! step) ends the run with the step, the particle and the cause. Inertial dynamics cap the same
//! force (|Δt F/μ| at most the cap) and check the whole step's displacement instead.

use crate::baoab::{BaoabStep, InertialChunk, initial_velocities};
use crate::forces::{Energies, ForceField, Precision, SlotPositions, gather3};
use crate::neighbor::{CHUNK, VerletList, larger_or_nan};
use crate::params::{Dynamics, ModelParameters};
use crate::potential::Potentials;
use crate::simd::{Isa, for_each_isa};
use crate::system::{ParticleState, SimulationBox};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Why a run stopped early.
#[derive(Debug, Clone, PartialEq)]
pub enum RunError {
    BlowUp {
        step: u64,
        particle: usize,
        cause: String,
    },
    Cancelled {
        step: u64,
    },
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::BlowUp {
                step,
                particle,
                cause,
            } => {
                write!(
                    f,
                    "blow-up at step {step}, particle {particle} (cell {}): {cause}",
                    particle / 10
                )
            }
            RunError::Cancelled { step } => write!(f, "cancelled at step {step}"),
        }
    }
}

impl std::error::Error for RunError {}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IntegratorSettings {
    /// Verlet skin (σ): 0.8, with 0.6–1.0 the fastest in the throughput bench on 2 threads (the
    /// Brownian steps trigger a rebuild every ~55 steps at 0.8, ~27 at 0.6; between builds the
    /// force kernel visits only the skin shells each particle's displacement and the largest
    /// one require).
    pub skin: f64,
    pub startup_steps: u64,
    pub startup_max_displacement: f64,
    pub blowup_displacement: f64,
    /// Arithmetic of the pair kernels (double by default; single is the faster mode whose error
    /// the speed-against-error benchmark reports).
    pub precision: Precision,
}

impl Default for IntegratorSettings {
    fn default() -> Self {
        IntegratorSettings {
            skin: 0.8,
            startup_steps: 2000,
            startup_max_displacement: 0.02,
            blowup_displacement: 0.5,
            precision: Precision::Double,
        }
    }
}

/// A running simulation: state, step counter, seed, forces and neighbour list.
///
/// While it runs, the positions live in the neighbour list's memory slots (whole cells in space
/// order, see [`VerletList`]): each step is two parallel passes over them, the force kernels,
/// then one pass that totals each slot's force, moves the particle and measures its displacement
/// since the list's build. The state in particle order is brought up to date at each list build
/// and when the run returns.
pub struct Simulation {
    state: ParticleState,
    pub step: u64,
    pub seed: u64,
    pub params: ModelParameters,
    pub settings: IntegratorSettings,
    potentials: Potentials,
    list: VerletList,
    forces: ForceField,
    /// Inertial dynamics: the velocities in the list's slot order while a run goes.
    slot_velocity: [Vec<f64>; 3],
    /// Per chunk of slots, what its step measured.
    chunk_steps: Vec<ChunkStep>,
}

/// What one step measured on one chunk of slots.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ChunkStep {
    /// The largest deterministic displacement² (overdamped; the whole step's for inertial
    /// dynamics; ∞ for a non-finite force) and its particle.
    pub(crate) worst: (f64, usize),
    /// The largest displacement since the list's build.
    pub(crate) displacement: f64,
}

/// The constants of one Euler–Maruyama step.
struct EulerStep {
    mobility_dt: f64,
    noise_amplitude: f64,
    /// The start-up cap on the deterministic displacement, while it applies.
    cap: Option<f64>,
    seed: u64,
    step: u64,
    bounds: SimulationBox,
    precision: Precision,
}

/// One chunk of slots as a step moves it.
pub(crate) struct ChunkSlots<'a> {
    /// The particle in each slot.
    pub(crate) particles: &'a [u32],
    /// The total force on each.
    pub(crate) force: [&'a [f64]; 3],
    pub(crate) positions: SlotPositions<'a>,
    /// The positions at the list's build.
    pub(crate) reference: [&'a [f64]; 3],
    /// The displacement since the build, written by the step.
    pub(crate) moved: &'a mut [f64],
}

impl<'a> ChunkSlots<'a> {
    /// Chunk `c` of the slots: its particles and reference positions out of the list's.
    fn of_chunk(
        c: usize,
        (particle_at, reference): (&'a [u32], [&'a [f64]; 3]),
        force: [&'a [f64]; 3],
        positions: SlotPositions<'a>,
        moved: &'a mut [f64],
    ) -> Self {
        let slots = c * CHUNK..c * CHUNK + force[0].len();
        ChunkSlots {
            particles: &particle_at[slots.clone()],
            force,
            positions,
            reference: reference.map(|r| &r[slots.clone()]),
            moved,
        }
    }
}

/// The step's Gaussian noise of a chunk's particles, by axis (counter-based, so the same
/// whatever the chunking); both the overdamped and the BAOAB step draw it.
#[inline(always)]
pub(crate) fn chunk_noise(seed: u64, particles: &[u32], step: u64) -> [[f64; CHUNK]; 3] {
    let n = particles.len();
    let mut eta = [[0.0; CHUNK]; 3];
    let [ex, ey, ez] = &mut eta;
    counter_noise::fill_gaussian3(
        seed,
        particles,
        step,
        [&mut ex[..n], &mut ey[..n], &mut ez[..n]],
    );
    eta
}

for_each_isa! {
    /// Moves one chunk of slots by the step's forces and noise, and writes each slot's
    /// displacement from the reference; returns the largest deterministic displacement and the
    /// largest displacement from the reference. Each stage is one loop over the chunk that the
    /// compiler vectorises.
    fn move_chunk(euler: &EulerStep, chunk: ChunkSlots<'_>) -> ChunkStep = EulerStep::move_chunk_body;
}

impl EulerStep {
    #[inline(always)]
    fn move_chunk_body(&self, chunk: ChunkSlots<'_>) -> ChunkStep {
        let ChunkSlots {
            particles,
            force,
            positions,
            reference,
            moved,
        } = chunk;
        let n = particles.len();
        let eta = chunk_noise(self.seed, particles, self.step);
        let mut measured = ChunkStep::default();
        // A non-finite force is the worst (∞); a finite one whose step overflows d² counts as
        // the largest finite step.
        let mut d2 = [0.0; CHUNK];
        for k in 0..n {
            let f = [force[0][k], force[1][k], force[2][k]];
            let d = f.map(|v| self.mobility_dt * v);
            let size = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).min(f64::MAX);
            d2[k] = if f[0].is_finite() && f[1].is_finite() && f[2].is_finite() {
                size
            } else {
                f64::INFINITY
            };
        }
        for (&size, &particle) in d2[..n].iter().zip(particles) {
            if worse((size, particle as usize), measured.worst) {
                measured.worst = (size, particle as usize);
            }
        }
        // The start-up cap rescales |Δt F/μ| to at most `cap` (×1 is exact: no bit changes
        // below the cap).
        let mut scale = [1.0; CHUNK];
        if let Some(cap) = self.cap {
            for k in 0..n {
                if d2[k] > cap * cap {
                    scale[k] = cap / d2[k].sqrt();
                }
            }
        }
        let SlotPositions { double, single } = positions;
        let mut moved_sq = [0.0; CHUNK];
        for axis in 0..3 {
            let (x, f, eta, origin) =
                (&mut *double[axis], force[axis], &eta[axis], reference[axis]);
            let x = &mut x[..n];
            let b = &self.bounds;
            if b.periodic[axis] {
                move_axis(self, x, f, eta, &scale, |v| b.fold(axis, v));
                displace(x, origin, &mut moved_sq, |d| b.wrap_delta(axis, d));
            } else {
                move_axis(self, x, f, eta, &scale, |v| v);
                displace(x, origin, &mut moved_sq, |d| d);
            }
            if self.precision == Precision::Single {
                for (s, &v) in single[axis].iter_mut().zip(&*x) {
                    *s = v as f32;
                }
            }
        }
        for (d, &d2) in moved.iter_mut().zip(&moved_sq) {
            *d = d2.sqrt();
        }
        measured.displacement = moved.iter().copied().fold(0.0, larger_or_nan);
        measured
    }
}

/// x += Δt F/μ · scale + √(2DΔt) η along one axis, then `fold`.
#[inline(always)]
fn move_axis(
    euler: &EulerStep,
    x: &mut [f64],
    force: &[f64],
    eta: &[f64; CHUNK],
    scale: &[f64; CHUNK],
    fold: impl Fn(f64) -> f64,
) {
    for (k, x) in x.iter_mut().enumerate() {
        let d = euler.mobility_dt * force[k] * scale[k];
        *x = fold(*x + d + euler.noise_amplitude * eta[k]);
    }
}

/// moved² += (image of x − origin)² along one axis.
#[inline(always)]
pub(crate) fn displace(
    x: &[f64],
    origin: &[f64],
    moved_sq: &mut [f64; CHUNK],
    image: impl Fn(f64) -> f64,
) {
    for (k, &x) in x.iter().enumerate() {
        let d = image(x - origin[k]);
        moved_sq[k] += d * d;
    }
}

/// Whether `b` is a worse (displacement², particle) than `a`: larger, or as large and of a lower
/// particle (so the particle named does not depend on the memory order).
pub(crate) fn worse(b: (f64, usize), a: (f64, usize)) -> bool {
    b.0 > a.0 || (b.0 == a.0 && b.1 < a.1)
}

impl Simulation {
    /// A simulation of `state` from `step`. Overdamped dynamics drop any velocities the state
    /// has; inertial dynamics continue the state's, or, when it has none (a new scene, an
    /// aggregate equilibrated overdamped), start from Maxwell–Boltzmann velocities
    /// ([`initial_velocities`]).
    pub fn new(
        mut state: ParticleState,
        params: ModelParameters,
        settings: IntegratorSettings,
        seed: u64,
        step: u64,
    ) -> Self {
        let potentials = Potentials::new(&params);
        let list = VerletList::new(params.cutoff_inter, settings.skin);
        state.velocities = match params.dynamics {
            Dynamics::Overdamped => None,
            Dynamics::Langevin { mass, .. } => match state.velocities.take() {
                Some(v) if v.x.len() == state.len() => Some(v),
                _ => Some(initial_velocities(
                    seed,
                    state.len(),
                    params.thermal_energy() / mass,
                )),
            },
        };
        Simulation {
            state,
            step,
            seed,
            params,
            settings,
            potentials,
            list,
            forces: ForceField::default(),
            slot_velocity: Default::default(),
            chunk_steps: Vec::new(),
        }
    }

    /// Copies positions (and velocities) into the list's slot order.
    fn load_slots(&mut self) {
        self.forces
            .load(&self.state, &self.list, self.settings.precision);
        if let Some(v) = &self.state.velocities {
            gather3(
                self.slot_velocity.each_mut(),
                [&v.x, &v.y, &v.z],
                &self.list.particle_at,
                |v| v,
            );
        }
    }

    /// Writes the slot positions (and velocities) back into particle order.
    fn store_slots(&mut self) {
        self.forces.store(&self.list, &mut self.state);
        if let Some(v) = &mut self.state.velocities {
            let [x, y, z] = &self.slot_velocity;
            gather3(
                [&mut v.x, &mut v.y, &mut v.z],
                [x, y, z],
                &self.list.slot_of,
                |v| v,
            );
        }
    }

    /// The positions (particle order) at the current step.
    pub fn state(&self) -> &ParticleState {
        &self.state
    }

    pub fn into_state(self) -> ParticleState {
        self.state
    }

    pub fn time(&self) -> f64 {
        self.step as f64 * self.params.time_step
    }

    pub fn neighbour_builds(&self) -> usize {
        self.list.builds
    }

    /// Forces and energies at the current positions.
    pub fn energies(&mut self) -> Energies {
        self.list.refresh(&self.state);
        self.forces.compute_with(
            &self.state,
            &self.list,
            &self.potentials,
            self.settings.precision,
        )
    }

    /// Forces on every particle at the current positions (SoA copies), with the energies.
    pub fn forces(&mut self) -> ([Vec<f64>; 3], Energies) {
        let energies = self.energies();
        (
            [
                self.forces.fx.clone(),
                self.forces.fy.clone(),
                self.forces.fz.clone(),
            ],
            energies,
        )
    }

    /// Advances `steps` steps; `cancelled` is polled every `poll_every` steps.
    pub fn run(
        &mut self,
        steps: u64,
        cancelled: &(dyn Fn() -> bool + Sync),
        poll_every: u64,
    ) -> Result<(), RunError> {
        self.list.refresh(&self.state);
        self.load_slots();
        let mut result = Ok(());
        for k in 0..steps {
            if k % poll_every.max(1) == 0 && cancelled() {
                result = Err(RunError::Cancelled { step: self.step });
                break;
            }
            if let Err(e) = self.advance() {
                result = Err(e);
                break;
            }
        }
        self.store_slots();
        result
    }

    /// One step (Euler–Maruyama or BAOAB) on the loaded slot positions; rebuilds the list when
    /// the step moved some particle too far for it.
    fn advance(&mut self) -> Result<(), RunError> {
        let precision = self.settings.precision;
        let fixed = self.forces.evaluate_loaded(
            &self.state.bounds,
            &self.list,
            &self.potentials,
            precision,
        );
        let p = &self.params;
        let dt = p.time_step;
        let cap = (self.step < self.settings.startup_steps)
            .then_some(self.settings.startup_max_displacement);
        let (reference, particle_at, moved) = self.list.moving();
        let isa = Isa::best();
        let list = (particle_at, reference);
        match p.dynamics {
            Dynamics::Overdamped => {
                let euler = EulerStep {
                    mobility_dt: dt / p.friction,
                    noise_amplitude: (2.0 * p.diffusion * dt * p.kt).sqrt(),
                    cap,
                    seed: self.seed,
                    step: self.step,
                    bounds: self.state.bounds,
                    precision,
                };
                self.forces.update_slots(
                    fixed,
                    moved.par_chunks_mut(CHUNK),
                    |c, force, positions, moved| {
                        move_chunk(
                            isa,
                            &euler,
                            ChunkSlots::of_chunk(c, list, force, positions, moved),
                        )
                    },
                    &mut self.chunk_steps,
                );
            }
            Dynamics::Langevin { mass, damping_time } => {
                let baoab = BaoabStep::new(
                    p,
                    (mass, damping_time),
                    cap,
                    (self.seed, self.step),
                    (self.state.bounds, precision),
                );
                let [vx, vy, vz] = &mut self.slot_velocity;
                let items = moved
                    .par_chunks_mut(CHUNK)
                    .zip(vx.par_chunks_mut(CHUNK))
                    .zip(vy.par_chunks_mut(CHUNK))
                    .zip(vz.par_chunks_mut(CHUNK));
                self.forces.update_slots(
                    fixed,
                    items,
                    |c, force, positions, (((moved, vx), vy), vz)| {
                        let chunk = InertialChunk {
                            slots: ChunkSlots::of_chunk(c, list, force, positions, moved),
                            velocity: [vx, vy, vz],
                        };
                        crate::baoab::move_chunk(isa, &baoab, chunk)
                    },
                    &mut self.chunk_steps,
                );
            }
        }
        let measured = self
            .chunk_steps
            .iter()
            .fold(ChunkStep::default(), |a, b| ChunkStep {
                worst: if worse(b.worst, a.worst) {
                    b.worst
                } else {
                    a.worst
                },
                displacement: larger_or_nan(a.displacement, b.displacement),
            });
        let (worst_d2, particle) = measured.worst;
        // A non-finite force ends the run at once, also during start-up (the cap cannot rescale
        // it); a runaway finite displacement only after start-up, where steps are uncapped.
        let limit = self.settings.blowup_displacement.powi(2);
        if !worst_d2.is_finite() || (cap.is_none() && worst_d2 > limit) {
            let what = match self.params.dynamics {
                Dynamics::Overdamped => "force step",
                Dynamics::Langevin { .. } => "step",
            };
            let cause = if worst_d2.is_finite() {
                format!(
                    "{what} {:.3} sigma exceeds {} sigma",
                    worst_d2.sqrt(),
                    self.settings.blowup_displacement
                )
            } else {
                "non-finite force".to_string()
            };
            return Err(RunError::BlowUp {
                step: self.step,
                particle,
                cause,
            });
        }
        self.step += 1;
        if !self.list.accept(measured.displacement) {
            self.store_slots();
            self.list.build(&self.state);
            self.load_slots();
        }
        Ok(())
    }
}
