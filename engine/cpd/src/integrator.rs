//! Overdamped Langevin dynamics (Eq. 2.2) by the Euler–Maruyama scheme:
//!
//! r(t + Δt) = r(t) + (Δt/μ) F(r(t)) + √(2DΔt) η,  η ~ N(0, 1) per component,
//!
//! which is what LAMMPS `fix brownian` integrates (with `rng gaussian`). The noise of particle i
//! at step n is `NoiseStream::new(seed, i, n).gaussian3()`, drawn a chunk at a time by
//! `counter_noise::fill_gaussian3`.
//!
//! ## Start-up and blow-ups
//! Scenes can start with overlapping particles (two CPs of one cell 1e-3 apart push with ~1e40).
//! For the first `startup_steps` steps every deterministic displacement is capped at
//! `startup_max_displacement` (0.02 σ by default; the cap only rescales |Δt F/μ|, the noise is
//! untouched), in the manner of LAMMPS `fix nve/limit`; afterwards the dynamics are exact. A
//! non-finite force (from any step, start-up included) or, after start-up, a deterministic
//! displacement above `blowup_displacement` (0.5 σ in one step, far beyond the ~0.01 of a healthy
//! step) ends the run with the step, the particle and the cause.

use crate::forces::{Energies, ForceField, Precision};
use crate::neighbor::{CHUNK, VerletList};
use crate::params::ModelParameters;
use crate::potential::Potentials;
use crate::system::ParticleState;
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
    /// force kernel visits only the skin shells the largest displacement requires).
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
pub struct Simulation {
    pub state: ParticleState,
    pub step: u64,
    pub seed: u64,
    pub params: ModelParameters,
    pub settings: IntegratorSettings,
    potentials: Potentials,
    list: VerletList,
    forces: ForceField,
    pub last_energies: Energies,
    /// Per-chunk (largest deterministic displacement², particle) of the last step.
    chunk_worst: Vec<(f64, usize)>,
}

impl Simulation {
    pub fn new(
        state: ParticleState,
        params: ModelParameters,
        settings: IntegratorSettings,
        seed: u64,
        step: u64,
    ) -> Self {
        let potentials = Potentials::new(&params);
        let list = VerletList::new(params.cutoff_inter, settings.skin);
        Simulation {
            state,
            step,
            seed,
            params,
            settings,
            potentials,
            list,
            forces: ForceField::default(),
            last_energies: Energies::default(),
            chunk_worst: Vec::new(),
        }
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

    /// Forces on every particle at the current positions (SoA copies).
    pub fn forces(&mut self) -> [Vec<f64>; 3] {
        self.last_energies = self.energies();
        [
            self.forces.fx.clone(),
            self.forces.fy.clone(),
            self.forces.fz.clone(),
        ]
    }

    /// Advances `steps` steps; `cancelled` is polled every `poll_every` steps.
    pub fn run(
        &mut self,
        steps: u64,
        cancelled: &(dyn Fn() -> bool + Sync),
        poll_every: u64,
    ) -> Result<(), RunError> {
        for k in 0..steps {
            if k % poll_every.max(1) == 0 && cancelled() {
                return Err(RunError::Cancelled { step: self.step });
            }
            self.advance()?;
        }
        Ok(())
    }

    /// One Euler–Maruyama step.
    pub fn advance(&mut self) -> Result<(), RunError> {
        self.last_energies = self.energies();
        let dt = self.params.time_step;
        let mobility_dt = dt / self.params.friction;
        let noise_amplitude = (2.0 * self.params.diffusion * dt).sqrt();
        let cap = (self.step < self.settings.startup_steps)
            .then_some(self.settings.startup_max_displacement);
        let (seed, step) = (self.seed, self.step);
        let n = self.state.len();
        self.chunk_worst.resize(n.div_ceil(CHUNK), (0.0, 0));
        let (fx, fy, fz) = (&self.forces.fx, &self.forces.fy, &self.forces.fz);
        let bounds = self.state.bounds;
        self.state
            .x
            .par_chunks_mut(CHUNK)
            .zip(self.state.y.par_chunks_mut(CHUNK))
            .zip(self.state.z.par_chunks_mut(CHUNK))
            .zip(self.chunk_worst.par_iter_mut())
            .enumerate()
            .for_each(|(c, (((x, y), z), worst))| {
                *worst = (0.0, c * CHUNK);
                let mut eta = [[0.0; CHUNK]; 3];
                let [ex, ey, ez] = &mut eta;
                let n = x.len();
                counter_noise::fill_gaussian3(
                    seed,
                    (c * CHUNK) as u64,
                    step,
                    [&mut ex[..n], &mut ey[..n], &mut ez[..n]],
                );
                for k in 0..n {
                    let i = c * CHUNK + k;
                    let mut d = [
                        mobility_dt * fx[i],
                        mobility_dt * fy[i],
                        mobility_dt * fz[i],
                    ];
                    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    // A non-finite force is the worst (∞, the first such particle); a finite one
                    // whose step overflows d² counts as the largest finite step.
                    if !(fx[i].is_finite() && fy[i].is_finite() && fz[i].is_finite()) {
                        if worst.0.is_finite() {
                            *worst = (f64::INFINITY, i);
                        }
                    } else {
                        let finite_d2 = d2.min(f64::MAX);
                        if finite_d2 > worst.0 {
                            *worst = (finite_d2, i);
                        }
                    }
                    if let Some(cap) = cap.filter(|cap| d2 > cap * cap) {
                        let scale = cap / d2.sqrt();
                        d = d.map(|v| v * scale);
                    }
                    x[k] = bounds.fold(0, x[k] + d[0] + noise_amplitude * eta[0][k]);
                    y[k] = bounds.fold(1, y[k] + d[1] + noise_amplitude * eta[1][k]);
                    z[k] = bounds.fold(2, z[k] + d[2] + noise_amplitude * eta[2][k]);
                }
            });
        let (worst_d2, particle) = self
            .chunk_worst
            .iter()
            .copied()
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        // A non-finite force ends the run at once, also during start-up (the cap cannot rescale
        // it); a runaway finite displacement only after start-up, where steps are uncapped.
        let limit = self.settings.blowup_displacement.powi(2);
        if !worst_d2.is_finite() || (cap.is_none() && worst_d2 > limit) {
            let cause = if worst_d2.is_finite() {
                format!(
                    "force step {:.3} sigma exceeds {} sigma",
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
        Ok(())
    }
}
