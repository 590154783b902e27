//! The silica annealing of thesis section 3.2.2, following the construction of J. R. Comer,
//! D. B. Wells and A. Aksimentiev ("Case Study: Modeling Nanopores for Sequencing DNA", thesis
//! ref. \[31\]): O and Si in a 2:1 ratio placed in a periodic box, a Langevin NVT melt and quench
//! with the stepwise schedule of [`crate::temperature_schedule`] (7000 → 5000 → 2000 → 300 K,
//! 1 fs steps, damping 5 ps⁻¹), BKS with the Vollmayr truncation as the force field and the
//! Eq. 3.1 grid keeping a pore along z open ([`crate::annealing_forces`]).
//!
//! # Placement (our choices; the thesis does not say how the atoms were placed, chapter3.md §1.3
//! item 1)
//! [`SilicaPlacement::place`]: the N_Si silicons first, then the 2 N_Si oxygens, each at a
//! uniformly random point of the box, redrawn until it keeps a minimum separation (minimum
//! image) from every atom already placed and, with a pore, the pore's exclusion radius from its
//! axis ("atoms were removed from the desired pore region"). The separations depend on the pair
//! ([`MinimumSeparations::DEFAULT`]: Si–Si 2.8 Å, Si–O 1.4 Å, O–O 2.0 Å, those of tests/bks.rs).
//! One value for every pair does not work: with 1.8 Å, Si pairs start with 4.4 × 10³ kJ/mol of
//! Coulomb repulsion each, and the melt they set off blew up at step 12 (an O–O pair driven to
//! 1.05 Å, 1.7 × 10⁶ kJ/mol/nm). The random numbers are SplitMix64 of (seed, draw): the same
//! seed gives the same structure on any machine.
//!
//! # Dynamics
//! The Langevin scheme of [`crate::integrator`] (OpenMM's `LangevinMiddleIntegrator`, BAOAB in
//! leapfrog form) without constraints: v += F dt/m → x += v dt/2 → v ← e^{−γ dt} v +
//! √((1 − e^{−2γ dt}) k_B T/m) ξ → x += v dt/2 → forces. ξ of atom i at step n is counter-based
//! (seed, i, n), so a run is bitwise the same on any thread count. The thermostat's target is the
//! current stage's temperature (stepwise, [`crate::temperature_schedule::stage_steps`]). The
//! initial velocities are Maxwell–Boltzmann at the first stage's temperature (our choice). This
//! driver has its own loop rather than [`crate::integrator::Dynamics`] because that type is tied to
//! the CHARMM evaluator; the step is the same splitting.
//!
//! # Checkpoints
//! [`Annealing::state`] is what a run continues from: positions, velocities, the step (counted
//! from the schedule's start) and the running sums of the stage averages. The noise needs no
//! state; the pair lists do (the order of a sum follows the list's build), so at every progress
//! step both lists are rebuilt from the positions, as a resumed run builds them
//! ([`Annealing::resume`], [`SilicaAnnealing::resume`]): a state saved by the progress callback
//! of [`Annealing::continue_schedule`] continues to the bits of the run that never stopped.
//!
//! # Blow-ups
//! Every step checks that every force is finite and below
//! [`crate::integrator::MAX_FORCE_KJ_PER_MOL_NM`] and that no atom moved more than
//! [`crate::integrator::MAX_STEP_DISPLACEMENT_NM`]; otherwise the run ends with a
//! [`BlowUp`] naming the step, the atom and the cause (with the term that dominates the force on
//! that atom), before any non-finite number reaches the output.
//!
//! Units: nm, ps, K, kJ/mol, amu.

use std::f64::consts::PI;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::annealing_forces::{
    AnnealingEnergies, AnnealingEvaluation, AnnealingForces, EwaldSettings,
};
use crate::buckingham::{BksSpecies, OXYGEN_MASS_AMU, SILICON_MASS_AMU};
use crate::integrator::{BlowUp, MAX_FORCE_KJ_PER_MOL_NM, MAX_STEP_DISPLACEMENT_NM};
use crate::pairlist::minimum_image;
use crate::pore_grid::{CylindricalPore, GridRepulsion, PoreGrid};
use crate::run::RunStop;
use crate::silica_checks::{G_PER_CM3_PER_AMU_PER_NM3, SilicaChecks, check_silica};
use crate::temperature_schedule::{THESIS_SILICA_ANNEALING, TemperatureStage, stage_steps};
use crate::units::BOLTZMANN_KJ_PER_MOL_K;
use crate::vector::{Vec3, norm, sub};

/// The thesis's annealing box, 62 × 62 × 60 Å (section 3.2.2).
pub const THESIS_ANNEALING_BOX_NM: Vec3 = [6.2, 6.2, 6.0];

/// The closest two placed atoms may be, by pair, nm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MinimumSeparations {
    pub silicon_silicon_nm: f64,
    pub silicon_oxygen_nm: f64,
    pub oxygen_oxygen_nm: f64,
}

impl MinimumSeparations {
    /// Our defaults (module documentation).
    pub const DEFAULT: Self = Self {
        silicon_silicon_nm: 0.28,
        silicon_oxygen_nm: 0.14,
        oxygen_oxygen_nm: 0.20,
    };

    pub fn of(&self, a: BksSpecies, b: BksSpecies) -> f64 {
        match (a, b) {
            (BksSpecies::Silicon, BksSpecies::Silicon) => self.silicon_silicon_nm,
            (BksSpecies::Oxygen, BksSpecies::Oxygen) => self.oxygen_oxygen_nm,
            _ => self.silicon_oxygen_nm,
        }
    }

    fn largest_nm(&self) -> f64 {
        self.silicon_silicon_nm
            .max(self.silicon_oxygen_nm)
            .max(self.oxygen_oxygen_nm)
    }
}

/// The experimental bulk density the thesis's silica reproduces, g/cm³ (section 3.2.2).
pub const THESIS_SILICA_DENSITY_G_PER_CM3: f64 = 2.2;

/// Our default spacing of the pore grid, nm: the thesis does not state it (chapter3.md §1.3
/// item 3). At 2 Å an atom at the grid's surface already sits in a wall of ≈ 10³ kJ/mol
/// (about 50 points within R + σ = 6 Å on its side, each with U up to F₀ (R + σ/2) = 151 kJ/mol),
/// far above k_B T = 58 kJ/mol at 7000 K; a finer grid is stiffer (∝ 1/h³) and slower.
pub const DEFAULT_PORE_GRID_SPACING_NM: f64 = 0.2;

/// How many draws one atom may take before the placement gives up.
const MAX_DRAWS_PER_ATOM: u64 = 100_000;

/// The noise-stream step reserved for the initial velocities (dynamics uses steps from 0 up).
const VELOCITY_STREAM: u64 = u64::MAX - 1;

/// A pore region kept free of atoms at placement: a cylinder along z through the whole box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExcludedCylinder {
    /// (x, y) of the axis, nm.
    pub axis_xy_nm: [f64; 2],
    pub radius_nm: f64,
}

/// Random placement of N_Si silicons and 2 N_Si oxygens (module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SilicaPlacement {
    pub n_silicon: usize,
    pub box_nm: Vec3,
    pub separations: MinimumSeparations,
    pub pore: Option<ExcludedCylinder>,
    pub seed: u64,
}

impl SilicaPlacement {
    /// The species (Si first, then O) and positions (nm, inside the box).
    pub fn place(&self) -> Result<(Vec<BksSpecies>, Vec<Vec3>), String> {
        let d = self.separations;
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let separations_ok = [
            d.silicon_silicon_nm,
            d.silicon_oxygen_nm,
            d.oxygen_oxygen_nm,
        ]
        .into_iter()
        .all(positive);
        if !separations_ok || self.box_nm.iter().any(|&l| !(l.is_finite() && l > 0.0)) {
            return Err(format!(
                "silica placement needs positive separations and box (got {d:?}, {:?} nm)",
                self.box_nm
            ));
        }
        let n_atoms = 3 * self.n_silicon;
        let mut species = vec![BksSpecies::Silicon; self.n_silicon];
        species.resize(n_atoms, BksSpecies::Oxygen);
        let mut bins = PlacementBins::new(self.box_nm, d.largest_nm());
        let mut positions: Vec<Vec3> = Vec::with_capacity(n_atoms);
        let mut draw = 0u64;
        for atom in 0..n_atoms {
            let mut placed = false;
            for _ in 0..MAX_DRAWS_PER_ATOM {
                let trial: Vec3 = std::array::from_fn(|a| {
                    draw += 1;
                    unit_interval(self.seed, draw) * self.box_nm[a]
                });
                let in_pore = self.pore.is_some_and(|pore| {
                    let lateral = minimum_image(
                        [
                            trial[0] - pore.axis_xy_nm[0],
                            trial[1] - pore.axis_xy_nm[1],
                            0.0,
                        ],
                        self.box_nm,
                    );
                    norm(lateral) < pore.radius_nm
                });
                if !in_pore && bins.is_free(trial, species[atom], &positions, &species, &d) {
                    bins.insert(trial, positions.len());
                    positions.push(trial);
                    placed = true;
                    break;
                }
            }
            if !placed {
                return Err(format!(
                    "silica placement: no room for atom {atom} of {n_atoms} after \
                     {MAX_DRAWS_PER_ATOM} draws (separations {d:?} in {:?} nm): use a larger \
                     box, fewer atoms or smaller separations",
                    self.box_nm
                ));
            }
        }
        Ok((species, positions))
    }
}

/// A number in [0, 1) from (seed, draw) (SplitMix64).
fn unit_interval(seed: u64, draw: u64) -> f64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(draw.wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) as f64 / 2f64.powi(64)
}

/// The placed atoms binned in cells at least the separation wide, to test a trial point against
/// its neighbours only.
struct PlacementBins {
    box_nm: Vec3,
    cells_per_axis: [usize; 3],
    members: Vec<Vec<usize>>,
}

impl PlacementBins {
    fn new(box_nm: Vec3, separation_nm: f64) -> Self {
        let cells_per_axis = box_nm.map(|l| ((l / separation_nm).floor() as usize).max(1));
        Self {
            box_nm,
            cells_per_axis,
            members: vec![Vec::new(); cells_per_axis.iter().product()],
        }
    }

    fn cell_index(&self, cell: [usize; 3]) -> usize {
        let n = self.cells_per_axis;
        (cell[0] * n[1] + cell[1]) * n[2] + cell[2]
    }

    fn cell_of(&self, r: Vec3) -> [usize; 3] {
        std::array::from_fn(|a| {
            let n = self.cells_per_axis[a];
            (((r[a] / self.box_nm[a]).rem_euclid(1.0) * n as f64) as usize).min(n - 1)
        })
    }

    fn insert(&mut self, r: Vec3, atom: usize) {
        let c = self.cell_index(self.cell_of(r));
        self.members[c].push(atom);
    }

    fn is_free(
        &self,
        r: Vec3,
        kind: BksSpecies,
        positions: &[Vec3],
        species: &[BksSpecies],
        separations: &MinimumSeparations,
    ) -> bool {
        let home = self.cell_of(r);
        let mut cells = Vec::with_capacity(27);
        for dx in [-1i64, 0, 1] {
            for dy in [-1i64, 0, 1] {
                for dz in [-1i64, 0, 1] {
                    let cell: [usize; 3] = std::array::from_fn(|a| {
                        let n = self.cells_per_axis[a] as i64;
                        (home[a] as i64 + [dx, dy, dz][a]).rem_euclid(n) as usize
                    });
                    cells.push(self.cell_index(cell));
                }
            }
        }
        cells.sort_unstable();
        cells.dedup();
        cells.iter().all(|&c| {
            self.members[c].iter().all(|&j| {
                norm(minimum_image(sub(r, positions[j]), self.box_nm))
                    >= separations.of(kind, species[j])
            })
        })
    }
}

/// Time step, friction and seed of the annealing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnealingSettings {
    pub dt_ps: f64,
    pub friction_per_ps: f64,
    pub seed: u64,
    /// Steps between calls of the progress callback (at least 1). The pair lists are rebuilt
    /// from the positions at each of these steps ([`Annealing::advance`]), so that the
    /// [`AnnealingState`] a callback saves resumes bitwise ([`Annealing::resume`]).
    pub progress_every_steps: u64,
}

impl AnnealingSettings {
    /// The thesis's 1 fs steps and 5 ps⁻¹ damping (section 3.2.2).
    pub fn thesis(seed: u64) -> Self {
        Self {
            dt_ps: 0.001,
            friction_per_ps: crate::temperature_schedule::THESIS_ANNEALING_FRICTION_PER_PS,
            seed,
            progress_every_steps: 100,
        }
    }
}

/// What the progress callback sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnealingProgress {
    pub step: u64,
    pub total_steps: u64,
    pub target_temperature_k: f64,
    pub kinetic_temperature_k: f64,
    pub potential_kj_mol: f64,
}

/// One stage of a finished schedule, averaged over its second half.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageSummary {
    pub stage: TemperatureStage,
    pub mean_kinetic_temperature_k: f64,
    pub mean_potential_kj_mol: f64,
    /// The energies at the stage's last step.
    pub final_energies: AnnealingEnergies,
}

/// The second-half sums of one stage of a schedule (what [`StageSummary`] averages), kept in
/// the run so that a resumed run ends with the same averages.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTally {
    pub kinetic_temperature_sum_k: f64,
    pub potential_sum_kj_mol: f64,
    pub samples: u64,
    /// The energies at the stage's last step, once it has run.
    pub final_energies: Option<AnnealingEnergies>,
}

/// Everything a resumed annealing needs beside its [`SilicaAnnealing`]: positions, velocities,
/// the step (counted from the start of the schedule) and the stage tallies. The noise is a
/// function of (seed, atom, step) and the pair lists are rebuilt at every progress step, so a
/// state taken at a progress step continues bitwise ([`Annealing::resume`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnnealingState {
    pub step: u64,
    /// Unwrapped, nm.
    pub positions_nm: Vec<Vec3>,
    pub velocities_nm_per_ps: Vec<Vec3>,
    pub stage_tallies: Vec<StageTally>,
}

/// The state of an annealing run and its force field.
pub struct Annealing {
    pub forces: AnnealingForces,
    pub settings: AnnealingSettings,
    pub step: u64,
    /// Unwrapped positions, nm ([`Annealing::wrapped_positions_nm`] puts them in the box).
    pub positions_nm: Vec<Vec3>,
    pub velocities_nm_per_ps: Vec<Vec3>,
    /// One per stage of the schedule run so far.
    pub stage_tallies: Vec<StageTally>,
    evaluation: AnnealingEvaluation,
    inverse_masses: Vec<f64>,
    reference: Vec<Vec3>,
}

impl Annealing {
    /// Starts from `positions_nm` with Maxwell–Boltzmann velocities at `temperature_k`, and
    /// evaluates the forces of step 0: an overlap is a [`BlowUp`] at step 0 naming the atom, and
    /// so (naming atom 0) is a wrong number of positions or a time step that is not positive.
    pub fn start(
        forces: AnnealingForces,
        positions_nm: Vec<Vec3>,
        temperature_k: f64,
        settings: AnnealingSettings,
    ) -> Result<Self, BlowUp> {
        let n = forces.n_atoms();
        let not_a_start = |cause: String| BlowUp {
            step: 0,
            atom: 0,
            cause,
        };
        if positions_nm.len() != n {
            return Err(not_a_start(format!(
                "{} positions for {n} atoms",
                positions_nm.len()
            )));
        }
        if !(settings.dt_ps.is_finite() && settings.dt_ps > 0.0 && settings.friction_per_ps >= 0.0)
        {
            return Err(not_a_start(format!(
                "time step {} ps must be positive and friction {} ps⁻¹ not negative",
                settings.dt_ps, settings.friction_per_ps
            )));
        }
        let kt = BOLTZMANN_KJ_PER_MOL_K * temperature_k;
        let velocities_nm_per_ps = (forces.masses_amu().iter().enumerate())
            .map(|(i, m)| {
                let xi = counter_noise::NoiseStream::new(settings.seed, i as u64, VELOCITY_STREAM)
                    .gaussian3();
                xi.map(|x| x * (kt / m).sqrt())
            })
            .collect();
        Self::resume(
            forces,
            AnnealingState {
                step: 0,
                positions_nm,
                velocities_nm_per_ps,
                stage_tallies: Vec::new(),
            },
            settings,
        )
    }

    /// Continues from `state` (of a run of the same force field and settings), evaluating the
    /// forces at its positions with pair lists built from them: a state taken at a progress step
    /// continues bitwise as the run it came from. A state of another size is a [`BlowUp`] at
    /// its step naming atom 0.
    pub fn resume(
        forces: AnnealingForces,
        state: AnnealingState,
        settings: AnnealingSettings,
    ) -> Result<Self, BlowUp> {
        let n = forces.n_atoms();
        if state.positions_nm.len() != n || state.velocities_nm_per_ps.len() != n {
            return Err(BlowUp {
                step: state.step,
                atom: 0,
                cause: format!(
                    "a state of {} positions and {} velocities for {n} atoms",
                    state.positions_nm.len(),
                    state.velocities_nm_per_ps.len()
                ),
            });
        }
        let inverse_masses = forces.masses_amu().iter().map(|m| 1.0 / m).collect();
        let mut annealing = Self {
            evaluation: AnnealingEvaluation::new(n),
            reference: state.positions_nm.clone(),
            forces,
            settings,
            step: state.step,
            positions_nm: state.positions_nm,
            velocities_nm_per_ps: state.velocities_nm_per_ps,
            stage_tallies: state.stage_tallies,
            inverse_masses,
        };
        annealing.evaluate_forces(false)?;
        Ok(annealing)
    }

    /// What [`Annealing::resume`] continues from.
    pub fn state(&self) -> AnnealingState {
        AnnealingState {
            step: self.step,
            positions_nm: self.positions_nm.clone(),
            velocities_nm_per_ps: self.velocities_nm_per_ps.clone(),
            stage_tallies: self.stage_tallies.clone(),
        }
    }

    /// The energies of the current step.
    pub fn energies(&self) -> AnnealingEnergies {
        self.evaluation.energies
    }

    /// 2 E_kin / (3 N k_B) from the half-step velocities, K.
    pub fn kinetic_temperature_k(&self) -> f64 {
        let twice_kinetic: f64 = (self.velocities_nm_per_ps.iter())
            .zip(&self.inverse_masses)
            .map(|(v, w)| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) / w)
            .sum();
        twice_kinetic / (3.0 * self.positions_nm.len() as f64 * BOLTZMANN_KJ_PER_MOL_K)
    }

    /// The positions wrapped into the box, nm.
    pub fn wrapped_positions_nm(&self) -> Vec<Vec3> {
        let box_nm = self.forces.box_nm();
        (self.positions_nm.iter())
            .map(|r| std::array::from_fn(|a| r[a].rem_euclid(box_nm[a])))
            .collect()
    }

    fn blow_up(&mut self, atom: usize, cause: String) -> BlowUp {
        let (term, force) = self.forces.dominant_term(&self.positions_nm, atom);
        BlowUp {
            step: self.step,
            atom,
            cause: format!("{cause}; the largest term on it: {term} ({force:.3e} kJ/mol/nm)"),
        }
    }

    /// Evaluates the forces at the current positions (with pair lists rebuilt from them first
    /// when `rebuild_pair_lists`) and checks them.
    fn evaluate_forces(&mut self, rebuild_pair_lists: bool) -> Result<(), BlowUp> {
        let evaluated = if rebuild_pair_lists {
            self.forces.rebuild_pair_lists(&self.positions_nm)
        } else {
            Ok(())
        }
        .and_then(|()| {
            self.forces
                .evaluate(&self.positions_nm, &mut self.evaluation)
        });
        if let Err(cause) = evaluated {
            let atom = (self.positions_nm.iter())
                .position(|r| r.iter().any(|x| !x.is_finite()))
                .unwrap_or(0);
            return Err(BlowUp {
                step: self.step,
                atom,
                cause,
            });
        }
        let worst = (self.evaluation.forces.iter().enumerate())
            .map(|(i, f)| {
                let magnitude = norm(*f);
                (
                    i,
                    if magnitude.is_nan() {
                        f64::INFINITY
                    } else {
                        magnitude
                    },
                )
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((atom, magnitude)) = worst
            && magnitude > MAX_FORCE_KJ_PER_MOL_NM
        {
            return Err(self.blow_up(
                atom,
                format!("force {magnitude:.3e} kJ/mol/nm (limit {MAX_FORCE_KJ_PER_MOL_NM:.0e})"),
            ));
        }
        Ok(())
    }

    /// One Langevin step at `temperature_k` (module documentation); at a multiple of
    /// `progress_every_steps` the forces of the new step are evaluated with pair lists rebuilt
    /// from its positions, as [`Annealing::resume`] evaluates them.
    pub fn advance(&mut self, temperature_k: f64) -> Result<(), BlowUp> {
        let dt = self.settings.dt_ps;
        let damping = (-self.settings.friction_per_ps * dt).exp();
        let spread = ((1.0 - damping * damping) * BOLTZMANN_KJ_PER_MOL_K * temperature_k).sqrt();
        let (seed, step) = (self.settings.seed, self.step);
        self.reference.clone_from(&self.positions_nm);
        let forces = &self.evaluation.forces;
        let inverse_masses = &self.inverse_masses;
        (self.positions_nm.par_iter_mut())
            .zip(&mut self.velocities_nm_per_ps)
            .enumerate()
            .for_each(|(i, (x, v))| {
                let w = inverse_masses[i];
                let xi = counter_noise::NoiseStream::new(seed, i as u64, step).gaussian3();
                for a in 0..3 {
                    v[a] += dt * w * forces[i][a];
                    x[a] += 0.5 * dt * v[a];
                    v[a] = damping * v[a] + spread * w.sqrt() * xi[a];
                    x[a] += 0.5 * dt * v[a];
                }
            });
        self.step += 1;
        let moved = (self.positions_nm.iter().zip(&self.reference).enumerate())
            .map(|(i, (x, x0))| {
                let d = norm(sub(*x, *x0));
                (i, if d.is_nan() { f64::INFINITY } else { d })
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((atom, moved)) = moved
            && moved > MAX_STEP_DISPLACEMENT_NM
        {
            return Err(self.blow_up(
                atom,
                format!("moved {moved:.3e} nm in one step (limit {MAX_STEP_DISPLACEMENT_NM} nm)"),
            ));
        }
        let every = self.settings.progress_every_steps.max(1);
        self.evaluate_forces(self.step.is_multiple_of(every))
    }

    /// Runs `stages` one after the other (stepwise targets) from the current step, counted from
    /// the schedule's start (0 for a fresh run, a saved state's step for a resumed one), to the
    /// schedule's end, calling `progress` every `progress_every_steps` steps; an `Err` from it
    /// stops the run. Returns each stage's averages over its second half.
    pub fn run_schedule(
        &mut self,
        stages: &[TemperatureStage],
        progress: &mut dyn FnMut(&AnnealingProgress) -> Result<(), String>,
    ) -> Result<Vec<StageSummary>, RunStop<String>> {
        self.continue_schedule(stages, &mut |p, _| progress(p))
    }

    /// [`Annealing::run_schedule`] with the run itself handed to the callback, to save its
    /// [`Annealing::state`] or read its energies.
    pub fn continue_schedule(
        &mut self,
        stages: &[TemperatureStage],
        progress: &mut dyn FnMut(&AnnealingProgress, &Annealing) -> Result<(), String>,
    ) -> Result<Vec<StageSummary>, RunStop<String>> {
        let steps = stage_steps(stages, self.settings.dt_ps).map_err(RunStop::Stopped)?;
        let total_steps = steps.iter().sum::<u64>();
        let every = self.settings.progress_every_steps.max(1);
        self.stage_tallies
            .resize(stages.len(), StageTally::default());
        let mut stage_start = 0;
        for (index, (stage, &n_steps)) in stages.iter().zip(&steps).enumerate() {
            let stage_end = stage_start + n_steps;
            while self.step < stage_end {
                let k = self.step - stage_start;
                self.advance(stage.temperature_k).map_err(RunStop::BlowUp)?;
                let kinetic_temperature_k = self.kinetic_temperature_k();
                let potential_kj_mol = self.evaluation.energies.total_kj_mol();
                let tally = &mut self.stage_tallies[index];
                if 2 * k >= n_steps {
                    tally.kinetic_temperature_sum_k += kinetic_temperature_k;
                    tally.potential_sum_kj_mol += potential_kj_mol;
                    tally.samples += 1;
                }
                if self.step == stage_end {
                    tally.final_energies = Some(self.evaluation.energies);
                }
                if self.step.is_multiple_of(every) {
                    let report = AnnealingProgress {
                        step: self.step,
                        total_steps,
                        target_temperature_k: stage.temperature_k,
                        kinetic_temperature_k,
                        potential_kj_mol,
                    };
                    progress(&report, self).map_err(RunStop::Stopped)?;
                }
            }
            stage_start = stage_end;
        }
        Ok((stages.iter().zip(&self.stage_tallies))
            .map(|(stage, tally)| {
                let samples = tally.samples.max(1) as f64;
                StageSummary {
                    stage: *stage,
                    mean_kinetic_temperature_k: tally.kinetic_temperature_sum_k / samples,
                    mean_potential_kj_mol: tally.potential_sum_kj_mol / samples,
                    final_energies: tally.final_energies.unwrap_or_default(),
                }
            })
            .collect())
    }
}

/// The number of SiO₂ units that fill `box_nm` at `density_g_per_cm3`, outside a pore cylinder
/// of `pore_radius_nm` through the box along z (0 for none), rounded to the nearest unit.
pub fn silicon_count_for_density(
    box_nm: Vec3,
    density_g_per_cm3: f64,
    pore_radius_nm: f64,
) -> usize {
    let volume_nm3 = box_nm.iter().product::<f64>() - PI * pore_radius_nm.powi(2) * box_nm[2];
    let unit_mass_amu = SILICON_MASS_AMU + 2.0 * OXYGEN_MASS_AMU;
    (density_g_per_cm3 * volume_nm3 / (unit_mass_amu * G_PER_CM3_PER_AMU_PER_NM3)).round() as usize
}

/// The pore of a silica annealing: grid points filling a cylinder about the box's central z
/// axis, through the whole box, acting on every atom with the thesis's Eq. 3.1 profile.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnealingPore {
    /// The radius of the cylinder the grid points fill, nm.
    pub grid_radius_nm: f64,
    pub grid_spacing_nm: f64,
}

impl AnnealingPore {
    /// The axis, at the centre of the box's xy face.
    pub fn axis_xy_nm(&self, box_nm: Vec3) -> [f64; 2] {
        [0.5 * box_nm[0], 0.5 * box_nm[1]]
    }

    /// The grid: layers from z = 0 every spacing up to one spacing short of L_z (the periodic
    /// image of the first layer completes the column when L_z is a whole number of spacings).
    pub fn grid(&self, box_nm: Vec3, n_atoms: usize) -> Result<PoreGrid, String> {
        let pore = CylindricalPore {
            axis_xy_nm: self.axis_xy_nm(box_nm),
            radius_nm: self.grid_radius_nm,
            z_min_nm: 0.0,
            z_max_nm: box_nm[2] - self.grid_spacing_nm,
            spacing_nm: self.grid_spacing_nm,
        };
        PoreGrid::new(
            &pore,
            GridRepulsion::thesis(),
            (0..n_atoms).collect(),
            box_nm,
        )
    }

    /// Where no atom is placed (our choice): within the grid radius plus Eq. 3.1's plateau R of
    /// the axis, where the grid pushes with at least F₀ per point on its side.
    pub fn excluded_cylinder(&self, box_nm: Vec3) -> ExcludedCylinder {
        ExcludedCylinder {
            axis_xy_nm: self.axis_xy_nm(box_nm),
            radius_nm: self.grid_radius_nm + GridRepulsion::thesis().plateau_nm,
        }
    }
}

/// A whole silica annealing: placement, force field, schedule.
#[derive(Clone, Debug, PartialEq)]
pub struct SilicaAnnealing {
    pub box_nm: Vec3,
    pub n_silicon: usize,
    pub separations: MinimumSeparations,
    pub pore: Option<AnnealingPore>,
    pub stages: Vec<TemperatureStage>,
    pub settings: AnnealingSettings,
    pub ewald: EwaldSettings,
}

impl SilicaAnnealing {
    /// The thesis's annealing (section 3.2.2) with a pore whose grid fills `pore_grid_radius_nm`:
    /// 62 × 62 × 60 Å, as many SiO₂ as give 2.2 g/cm³ outside the excluded cylinder (our
    /// reading of "O and Si atoms in a 2:1 ratio" with the stated density), the four stages,
    /// 1 fs, 5 ps⁻¹, our placement, grid and Ewald defaults.
    pub fn thesis(seed: u64, pore_grid_radius_nm: f64) -> Self {
        let pore = AnnealingPore {
            grid_radius_nm: pore_grid_radius_nm,
            grid_spacing_nm: DEFAULT_PORE_GRID_SPACING_NM,
        };
        let box_nm = THESIS_ANNEALING_BOX_NM;
        Self {
            box_nm,
            n_silicon: silicon_count_for_density(
                box_nm,
                THESIS_SILICA_DENSITY_G_PER_CM3,
                pore.excluded_cylinder(box_nm).radius_nm,
            ),
            separations: MinimumSeparations::DEFAULT,
            pore: Some(pore),
            stages: THESIS_SILICA_ANNEALING.to_vec(),
            settings: AnnealingSettings::thesis(seed),
            ewald: EwaldSettings::annealing(),
        }
    }

    /// Places the atoms and builds the force field: the run at step 0.
    pub fn start(&self) -> Result<Annealing, String> {
        let placement = SilicaPlacement {
            n_silicon: self.n_silicon,
            box_nm: self.box_nm,
            separations: self.separations,
            pore: self.pore.map(|p| p.excluded_cylinder(self.box_nm)),
            seed: self.settings.seed,
        };
        let (species, positions) = placement.place()?;
        let first_temperature_k = self.stages.first().map_or(0.0, |s| s.temperature_k);
        Annealing::start(
            self.force_field(species)?,
            positions,
            first_temperature_k,
            self.settings,
        )
        .map_err(|blow_up| blow_up.to_string())
    }

    /// The run continued from `state`, a state of a run of this annealing
    /// ([`Annealing::state`]; bitwise when taken at a progress step).
    pub fn resume(&self, state: AnnealingState) -> Result<Annealing, String> {
        let mut species = vec![BksSpecies::Silicon; self.n_silicon];
        species.resize(3 * self.n_silicon, BksSpecies::Oxygen);
        Annealing::resume(self.force_field(species)?, state, self.settings)
            .map_err(|blow_up| blow_up.to_string())
    }

    /// BKS and the pore grid (if any) for `species` in the box.
    fn force_field(&self, species: Vec<BksSpecies>) -> Result<AnnealingForces, String> {
        let grid = (self.pore.as_ref())
            .map(|p| p.grid(self.box_nm, species.len()))
            .transpose()?;
        AnnealingForces::new(species, self.box_nm, self.ewald, grid)
    }

    /// Places, anneals and checks.
    pub fn run(
        &self,
        progress: &mut dyn FnMut(&AnnealingProgress) -> Result<(), String>,
    ) -> Result<AnnealedSilica, RunStop<String>> {
        let mut annealing = self.start().map_err(RunStop::Stopped)?;
        let stages = annealing.run_schedule(&self.stages, progress)?;
        self.conclude(&annealing, stages).map_err(RunStop::Stopped)
    }

    /// The annealed silica of a run that has finished the schedule, with its checks.
    pub fn conclude(
        &self,
        annealing: &Annealing,
        stages: Vec<StageSummary>,
    ) -> Result<AnnealedSilica, String> {
        let positions_nm = annealing.wrapped_positions_nm();
        let species = annealing.forces.species().to_vec();
        let axis = self.pore.map(|p| p.axis_xy_nm(self.box_nm));
        let checks = check_silica(&species, &positions_nm, self.box_nm, axis)?;
        Ok(AnnealedSilica {
            species,
            positions_nm,
            box_nm: self.box_nm,
            steps: annealing.step,
            stages,
            checks,
        })
    }
}

/// The result of [`SilicaAnnealing::run`].
#[derive(Clone, Debug, PartialEq)]
pub struct AnnealedSilica {
    pub species: Vec<BksSpecies>,
    /// Wrapped into the box, nm.
    pub positions_nm: Vec<Vec3>,
    pub box_nm: Vec3,
    pub steps: u64,
    pub stages: Vec<StageSummary>,
    pub checks: SilicaChecks,
}
