//! The LAMMPS deck of a CPD scene: a data file, the intracellular bond table and an input script
//! that run the same model (Eq. 2.1 with the parameters of [`ModelParameters`], Table 2.1 by
//! default) by the same dynamics (the overdamped Langevin equation, Eq. 2.2) from the same
//! particles, in LAMMPS 22 Jul 2025 (PyPI `lammps==2025.7.22.4.0`: packages BROWNIAN,
//! EXTRA-PAIR, MOLECULE). The mapping is the one `bench/lammps/README.md` measured:
//!
//! - **Intercellular** (Eq. 2.1a, 2.1c): `pair_style lj/expand` evaluates the LJ at r − Δ, so
//!   Δ = −δ; its cutoff does not include Δ (the force ends at cut + Δ), so cut = r_c + δ.
//!   Unshifted (`pair_modify shift no`), as ours.
//! - **Intracellular** (Eq. 2.1b): the 45 pairs of every cell are bonds of `bond_style table
//!   linear`, tabulated from this engine's own [`Potentials::intra`] with the spring's kink at
//!   r = ξ on a knot; each cell is a molecule, `neigh_modify exclude molecule/intra all` keeps
//!   same-cell pairs out of the pair style, `special_bonds lj 1 1 1` keeps the bonds from
//!   excluding anything else.
//! - **Dynamics** (Eq. 2.2): `fix brownian` is Euler–Maruyama, x += Δt F/γ_t + √(2 kT Δt/γ_t) η
//!   with η ~ N(0, 1) (`rng gaussian`), which is our step with γ_t = μ and kT = kt·Dμ
//!   (Einstein). Inertial Langevin dynamics ([`Dynamics::Langevin`]) are `fix nve` +
//!   `fix langevin kT kT damp seed` with damp = τ_d (LAMMPS's damp is m/γ, a time, as ours),
//!   the CP mass in the data file's Masses and the velocities our run starts from in its
//!   Velocities.
//!
//! The one approximation is the table's linear interpolation; everything else carries over
//! exactly or is listed in [`LammpsDeck::differences`] (and in the script's comments).

use crate::baoab::initial_velocities;
use crate::forces::Precision;
use crate::integrator::IntegratorSettings;
use crate::params::{Dynamics, ModelParameters, PARTICLES_PER_CELL};
use crate::potential::Potentials;
use crate::system::{ParticleState, Velocities};
use std::fmt::Write as _;
use std::path::Path;

/// The data file's name, as the input script reads it.
pub const DATA_FILE: &str = "lammps_data.cpd";
/// The bond table's name, as the input script reads it.
pub const BOND_TABLE_FILE: &str = "lammps_bond_table.txt";
/// The input script's name (`lmp -in lammps_in.cpd` in the directory of the three files).
pub const INPUT_FILE: &str = "lammps_in.cpd";
/// The dump the script writes: `id mol type x y z` (type: the aggregate) every dump interval,
/// sorted by id.
pub const TRAJECTORY_FILE: &str = "lammps_trajectory.dump";
/// The section keyword of the bond table.
const TABLE_KEYWORD: &str = "CPD_INTRA";

/// The largest seed of LAMMPS's Marsaglia generator (`RanMars` takes 0 < seed ≤ 900,000,000;
/// `fix brownian` seeds rank r with seed + r).
pub const LAMMPS_SEED_MAX: u64 = 900_000_000;

/// Knot spacing of the bond table, σ_intra: with Table 2.1 the linear interpolation is off by
/// 2.5e-6 of the force at r = 0.8 (bench/lammps/README.md, `pair-check`).
const TABLE_SPACING_SIGMA: f64 = 2.5e-4;
/// The shortest tabulated bond, σ_intra: the intracellular core there is 4ε_intra·0.3⁻¹² ≈ 1.1e7 kT
/// with Table 2.1, never reached.
const TABLE_SHORTEST_SIGMA: f64 = 0.3;
/// The spring energy (kT) at the longest bond the deck provides for (table end and ghost
/// cutoff): a bond this long has Boltzmann weight e⁻⁴⁰.
const LONGEST_BOND_SPRING_KT: f64 = 40.0;
/// Margin of the data file's box beyond the particles on open axes, σ_intra (LAMMPS's
/// shrink-wrapped `m` boundaries then follow the particles).
const OPEN_BOX_MARGIN_SIGMA: f64 = 2.0;

/// A CPD system as the engine runs it: particles (cell c is particles 10c..10c+9), box,
/// model, integrator settings and the seed of the run's noise.
#[derive(Debug, Clone, Copy)]
pub struct LammpsScene<'a> {
    pub state: &'a ParticleState,
    pub params: &'a ModelParameters,
    pub settings: &'a IntegratorSettings,
    /// The seed our run of this scene uses; LAMMPS's seed is the same number.
    pub seed: u64,
}

/// Length and output of the LAMMPS run, in steps of `params.time_step`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LammpsRun {
    pub steps: u64,
    /// Thermo output (step, time, pe, evdwl = intercellular, ebond = intracellular energy).
    pub thermo_every_steps: u64,
    /// Frames of [`TRAJECTORY_FILE`].
    pub dump_every_steps: u64,
    /// Restart files every this many steps, alternating between [`RESTART_FILES`] (0: none):
    /// what [`continuation_input`] continues from.
    pub restart_every_steps: u64,
}

/// The two restart files a run alternates between (the newer is the one to continue from).
pub const RESTART_FILES: [&str; 2] = ["lammps_restart.a", "lammps_restart.b"];

/// The input that continues a run of `input` from restart file `restart`: the box, the
/// particles, their bonds and the step come from the restart file (`read_restart` instead of
/// `read_data`, with the settings it restores left out); the styles, the fix and the outputs are
/// set again, the dump appends, and `run N upto` ends at the same step. `fix brownian` starts
/// a new random stream (LAMMPS keeps no RNG state in restart files).
pub fn continuation_input(input: &str, restart: &str) -> String {
    let mut out = String::new();
    for line in input.lines() {
        let word = line.split_whitespace().next().unwrap_or("");
        match word {
            "units" | "atom_style" | "boundary" => continue,
            "read_data" => out.push_str(&format!("read_restart {restart}")),
            "run" => out.push_str(&format!("{line} upto")),
            "dump" => {
                out.push_str(line);
                out.push('\n');
                let id = line.split_whitespace().nth(1).unwrap_or("");
                out.push_str(&format!("dump_modify {id} append yes"));
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    out
}

/// The tabulated intracellular potential: knots r_k = first_knot + k·spacing, k < knots, with
/// r = ξ on a knot (the spring's kink is not smeared). `bond_style table linear knots` asks
/// LAMMPS for as many points as the file holds, so its resampling returns the file's values at
/// the knots; between knots it interpolates linearly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondTable {
    pub first_knot: f64,
    pub spacing: f64,
    pub knots: usize,
}

impl BondTable {
    /// Knots from 0.3 σ_intra (or ξ, if smaller) to at least `longest_bond`.
    fn for_model(params: &ModelParameters, longest_bond: f64) -> BondTable {
        let h = TABLE_SPACING_SIGMA * params.sigma_intra;
        let shortest = TABLE_SHORTEST_SIGMA * params.sigma_intra;
        // The 1e-9 keeps a ratio a rounding above an integer from adding a knot.
        let below = ((params.cell_diameter - shortest) / h - 1e-9)
            .ceil()
            .max(0.0) as usize;
        let above = ((longest_bond - params.cell_diameter) / h).ceil().max(1.0) as usize;
        BondTable {
            first_knot: params.cell_diameter - below as f64 * h,
            spacing: h,
            knots: below + above + 1,
        }
    }

    pub fn knot(&self, k: usize) -> f64 {
        self.first_knot + k as f64 * self.spacing
    }

    pub fn last_knot(&self) -> f64 {
        self.knot(self.knots - 1)
    }
}

/// The three files of the deck, and what the mapping keeps and changes.
#[derive(Debug, Clone, PartialEq)]
pub struct LammpsDeck {
    /// [`DATA_FILE`]: atoms (`id mol type x y z ix iy iz`, mol = cell + 1, type = aggregate +
    /// 1, image flags that keep each cell whole) and the 45 bonds of every cell.
    pub data: String,
    /// [`BOND_TABLE_FILE`].
    pub bond_table: String,
    /// [`INPUT_FILE`].
    pub input: String,
    pub table: BondTable,
    /// The seed of the fix that draws the noise (`fix brownian` or `fix langevin`).
    pub lammps_seed: u64,
    /// That fix, as the README names it: "`fix brownian`" or "`fix langevin`".
    pub noise_fix: &'static str,
    /// The equation of motion in words.
    pub dynamics: String,
    /// The ghost cutoff (`comm_modify cutoff`), σ: covers the longest bond provided for.
    pub ghost_cutoff: f64,
    /// What carries over exactly, one sentence each.
    pub exact: Vec<String>,
    /// What differs and how, one sentence each.
    pub differences: Vec<String>,
}

impl LammpsDeck {
    /// Writes the three files into `dir` under their names.
    pub fn write_into(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::write(dir.join(DATA_FILE), &self.data)?;
        std::fs::write(dir.join(BOND_TABLE_FILE), &self.bond_table)?;
        std::fs::write(dir.join(INPUT_FILE), &self.input)
    }
}

/// The engine's seed as LAMMPS's: the same number, which `fix brownian` accepts only in
/// 1..=[`LAMMPS_SEED_MAX`]. The streams differ anyway (ours is counter-based, keyed by seed,
/// particle and step; LAMMPS's is Marsaglia's, per rank), so equal numbers only make the set-up
/// reproducible, not the noise equal.
pub fn lammps_seed(seed: u64) -> Result<u64, String> {
    if (1..=LAMMPS_SEED_MAX).contains(&seed) {
        Ok(seed)
    } else {
        Err(format!(
            "seed {seed} has no LAMMPS equivalent: fix brownian takes 1..={LAMMPS_SEED_MAX}"
        ))
    }
}

/// The longest intracellular pair of the scene (minimum image on periodic axes).
fn longest_bond(state: &ParticleState) -> f64 {
    let mut longest = 0.0f64;
    for cell in 0..state.cells() {
        let first = cell * PARTICLES_PER_CELL;
        for a in first..first + PARTICLES_PER_CELL {
            for b in a + 1..first + PARTICLES_PER_CELL {
                let (pa, pb) = (state.position(a), state.position(b));
                let r2: f64 = (0..3)
                    .map(|axis| state.bounds.wrap_delta(axis, pa[axis] - pb[axis]).powi(2))
                    .sum();
                longest = longest.max(r2.sqrt());
            }
        }
    }
    longest
}

/// The longest bond the deck provides for: where the spring (Eq. 2.1b) holds
/// [`LONGEST_BOND_SPRING_KT`] kT, and at least one σ_intra beyond the scene's longest bond.
fn bond_reach(scene: &LammpsScene) -> Result<f64, String> {
    let p = scene.params;
    if p.spring <= 0.0 {
        return Err(
            "spring = 0 leaves the bonds of a cell unbounded: LAMMPS needs a table end and a \
             ghost cutoff beyond the longest bond"
                .into(),
        );
    }
    let kt = p.thermal_energy();
    let spring_reach = p.cell_diameter + (2.0 * LONGEST_BOND_SPRING_KT * kt / p.spring).sqrt();
    Ok(spring_reach.max(longest_bond(scene.state) + p.sigma_intra))
}

/// The deck for `scene`, run as `run` says. Refuses a scene LAMMPS cannot run the same: a seed
/// outside LAMMPS's range, a model without the confining spring, an empty scene, zero output
/// intervals.
pub fn export(scene: &LammpsScene, run: &LammpsRun) -> Result<LammpsDeck, String> {
    scene.params.validate()?;
    if scene.state.is_empty() {
        return Err("the scene has no particles".into());
    }
    if run.thermo_every_steps == 0 || run.dump_every_steps == 0 {
        return Err("thermo and dump intervals must be at least one step".into());
    }
    let seed = lammps_seed(scene.seed)?;
    let reach = bond_reach(scene)?;
    let table = BondTable::for_model(scene.params, reach);
    let ghost_cutoff = reach.max(scene.params.cutoff_inter + scene.settings.skin);
    let (exact, differences) = carry_over(scene, &table, seed, reach);
    let p = scene.params;
    let (noise_fix, start) = match p.dynamics {
        Dynamics::Overdamped => ("`fix brownian`", None),
        Dynamics::Langevin { mass, .. } => (
            "`fix langevin`",
            Some(InertialStart {
                mass,
                velocities: scene.state.velocities.clone().unwrap_or_else(|| {
                    initial_velocities(scene.seed, scene.state.len(), p.thermal_energy() / mass)
                }),
            }),
        ),
    };
    let input = input_script(
        scene,
        run,
        &table,
        seed,
        ghost_cutoff,
        (&exact, &differences),
    );
    Ok(LammpsDeck {
        data: data_file(scene.state, start.as_ref()),
        bond_table: bond_table_file(scene.params, &table),
        input,
        table,
        lammps_seed: seed,
        noise_fix,
        dynamics: dynamics_in_words(p),
        ghost_cutoff,
        exact,
        differences,
    })
}

/// k_BT in symbols: D mu (the thesis's, kt = 1), else kt D mu.
fn thermal_energy_words(p: &ModelParameters) -> &'static str {
    if p.kt == 1.0 { "D mu" } else { "kt D mu" }
}

/// The equation of motion of `p` in words.
fn dynamics_in_words(p: &ModelParameters) -> String {
    match p.dynamics {
        Dynamics::Overdamped => "overdamped Langevin dynamics Eq. 2.2".into(),
        Dynamics::Langevin { mass, damping_time } => format!(
            "inertial Langevin dynamics (m = {mass}, damping time {damping_time}, kT = {})",
            p.thermal_energy()
        ),
    }
}

/// The mass and the velocities an inertial run starts from (the state's, or the
/// Maxwell–Boltzmann draw [`crate::integrator::Simulation::new`] makes for the scene's seed).
struct InertialStart {
    mass: f64,
    velocities: Velocities,
}

/// `atom_style bond` data: positions with the shortest decimals that read back to the same
/// f64 (LAMMPS starts from our bits), folded into [0, L) on periodic axes; for inertial
/// dynamics the CP mass and the starting velocities, also to the bit.
fn data_file(state: &ParticleState, inertial: Option<&InertialStart>) -> String {
    let n = state.len();
    let cells = state.cells();
    let types = state
        .cell_aggregate
        .iter()
        .copied()
        .max()
        .map_or(1, |a| usize::from(a) + 1);
    let pairs_per_cell = PARTICLES_PER_CELL * (PARTICLES_PER_CELL - 1) / 2;
    let mut out = String::with_capacity(n * 64 + cells * pairs_per_cell * 24);
    let _ = writeln!(
        out,
        "CPD scene (thesis section 2.2): {cells} cells of {PARTICLES_PER_CELL} particles, \
         {types} aggregates (atom type = aggregate + 1, molecule = cell + 1)\n"
    );
    let _ = writeln!(
        out,
        "{n} atoms\n{types} atom types\n{} bonds\n1 bond types\n",
        cells * pairs_per_cell
    );
    let columns = [&state.x, &state.y, &state.z];
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let (lo, hi) = if state.bounds.periodic[axis] {
            (0.0, state.bounds.lengths[axis])
        } else {
            let values = columns[axis].iter().copied();
            let lo = values.clone().fold(f64::INFINITY, f64::min);
            let hi = values.fold(f64::NEG_INFINITY, f64::max);
            (lo - OPEN_BOX_MARGIN_SIGMA, hi + OPEN_BOX_MARGIN_SIGMA)
        };
        let _ = writeln!(out, "{lo} {hi} {name}lo {name}hi");
    }
    out.push_str("\nMasses\n\n");
    for t in 1..=types {
        // fix brownian is overdamped: the mass enters nothing.
        let _ = writeln!(out, "{t} {}", inertial.map_or(1.0, |s| s.mass));
    }
    out.push_str("\nAtoms # bond\n\n");
    for i in 0..n {
        let p = state.position(i);
        let [x, y, z] = std::array::from_fn(|axis| state.bounds.fold(axis, p[axis]));
        let cell = ParticleState::cell_of(i);
        let kind = state.aggregate_of_particle(i) + 1;
        let [ix, iy, iz] = image_flags(state, i);
        let _ = writeln!(
            out,
            "{} {} {kind} {x} {y} {z} {ix} {iy} {iz}",
            i + 1,
            cell + 1
        );
    }
    if let Some(InertialStart { velocities: v, .. }) = inertial {
        out.push_str("\nVelocities\n\n");
        for i in 0..n {
            let _ = writeln!(out, "{} {} {} {}", i + 1, v.x[i], v.y[i], v.z[i]);
        }
    }
    out.push_str("\nBonds\n\n");
    let mut bond = 0;
    for cell in 0..cells {
        let first = cell * PARTICLES_PER_CELL + 1;
        for a in first..first + PARTICLES_PER_CELL {
            for b in a + 1..first + PARTICLES_PER_CELL {
                bond += 1;
                let _ = writeln!(out, "{bond} 1 {a} {b}");
            }
        }
    }
    out
}

/// The periodic image of particle i that keeps its cell whole (each particle the minimum image
/// of the cell's first one), so that LAMMPS's unwrapped coordinates do not tear cells apart.
fn image_flags(state: &ParticleState, i: usize) -> [i64; 3] {
    let first = ParticleState::cell_of(i) * PARTICLES_PER_CELL;
    let (p, anchor) = (state.position(i), state.position(first));
    std::array::from_fn(|axis| {
        let b = &state.bounds;
        if b.periodic[axis] {
            let folded = b.fold(axis, p[axis]);
            let whole = b.fold(axis, anchor[axis]) + b.wrap_delta(axis, p[axis] - anchor[axis]);
            ((whole - folded) / b.lengths[axis]).round() as i64
        } else {
            0
        }
    })
}

/// The intracellular energy and force −dE/dr of Eq. 2.1b at every knot, from
/// [`Potentials::intra`] itself.
fn bond_table_file(params: &ModelParameters, table: &BondTable) -> String {
    let potentials = Potentials::new(params);
    let mut out = String::with_capacity(table.knots * 72);
    let _ = writeln!(
        out,
        "# CPD intracellular potential (thesis Eq. 2.1b): LJ(epsilon_intra = {}, sigma_intra = {}) \
         + spring/2 (r - xi)^2 beyond xi = {} (spring = {}); r, energy, force = -dE/dr, analytic \
         at each knot (xi is knot {})",
        params.epsilon_intra,
        params.sigma_intra,
        params.cell_diameter,
        params.spring,
        ((params.cell_diameter - table.first_knot) / table.spacing).round() as usize + 1
    );
    let _ = writeln!(out, "{TABLE_KEYWORD}\nN {}\n", table.knots);
    for k in 0..table.knots {
        let r = table.knot(k);
        let term = potentials.intra(r * r);
        let _ = writeln!(
            out,
            "{} {r:e} {:e} {:e}",
            k + 1,
            term.energy,
            term.force_over_r * r
        );
    }
    out
}

/// What carries over exactly and what differs, for the script's comments and the README.
fn carry_over(
    scene: &LammpsScene,
    table: &BondTable,
    seed: u64,
    reach: f64,
) -> (Vec<String>, Vec<String>) {
    let (p, s) = (scene.params, scene.settings);
    let kt = p.thermal_energy();
    let dynamics = match p.dynamics {
        Dynamics::Overdamped => format!(
            "dynamics (Eq. 2.2): fix brownian is Euler-Maruyama as ours, x += dt F/gamma_t + \
             sqrt(2 kT dt/gamma_t) eta, with gamma_t = mu = {} and kT = {} = {kt}; time step {}",
            p.friction,
            thermal_energy_words(p),
            p.time_step
        ),
        Dynamics::Langevin { mass, damping_time } => format!(
            "dynamics (inertial Langevin, m a = F - (m/damp) v + noise): fix nve + fix langevin \
             {kt} {kt} {damping_time} with mass {mass} (damp is m/gamma, a time, as our \
             damping_time), kT = kt D mu = {kt}; time step {}; the data file's Velocities are the \
             ones our run starts from",
            p.time_step
        ),
    };
    let exact = vec![
        "positions: every coordinate in the shortest decimal that reads back to the same \
         double, so LAMMPS starts from our bits (periodic axes folded into [0, L))"
            .to_string(),
        "cells: molecule id = cell + 1 (atom id = particle + 1), atom type = aggregate + 1; the \
         45 pairs of each cell are bonds, intracellular pairs nowhere else"
            .to_string(),
        format!(
            "intercellular potential (Eq. 2.1a, 2.1c): lj/expand with epsilon = {}, sigma = {}, \
             shift -delta = {}, cut r_c + delta = {} (ends at r_c = {}), unshifted: analytic in \
             both engines",
            p.epsilon_inter,
            p.sigma_inter,
            -p.delta,
            p.cutoff_inter + p.delta,
            p.cutoff_inter
        ),
        dynamics,
        format!(
            "box: {}",
            boundary_words(scene.state.bounds.periodic, scene.state.bounds.lengths)
        ),
    ];
    // The fix that draws LAMMPS's noise, its distribution, and what our start-up cap and
    // blow-up check measure.
    let (fix, distribution, capped, checked) = match p.dynamics {
        Dynamics::Overdamped => (
            "fix brownian",
            "Same Gaussian distribution",
            "the deterministic displacement dt|F|/mu",
            "a force step",
        ),
        Dynamics::Langevin { .. } => (
            "fix langevin",
            "Same variance (LAMMPS's random force is uniform, ours Gaussian)",
            "the force (as dt|F|/mu)",
            "a step",
        ),
    };
    let mut differences = Vec::new();
    if let Dynamics::Langevin { .. } = p.dynamics {
        differences.push(
            "integrator: ours BAOAB (half kicks, half drifts around the exact Ornstein-Uhlenbeck \
             velocity update with Gaussian noise); LAMMPS velocity Verlet with the friction and a \
             uniform random force of the same variance added to the force each step: the same \
             equation, with discretisation errors of different terms (both small while dt is \
             far below damp)"
                .into(),
        );
    }
    differences.extend([
        format!(
            "intracellular potential (Eq. 2.1b): bond_style table linear, {} knots {:e} apart \
             from r = {} to {}, xi on a knot; linear interpolation errs by at most \
             t(1-t) h^2/2 max|F''| per bond (2.5e-6 of the force at r = 0.8 with Table 2.1)",
            table.knots,
            table.spacing,
            table.first_knot,
            table.last_knot()
        ),
        format!(
            "noise: {fix} seed {seed} (our seed) drives LAMMPS's Marsaglia generator \
             (rank r: seed + r); ours is counter-based, keyed by (seed, particle, step). \
             {distribution}, different streams: runs agree statistically, never bit for \
             bit (nor does LAMMPS on another rank count agree with itself)"
        ),
        format!(
            "start-up: our runs from step 0 cap {capped} at {} \
             sigma for the first {} steps (the noise untouched); {fix} has no cap, LAMMPS \
             starts uncapped",
            s.startup_max_displacement, s.startup_steps
        ),
        format!(
            "blow-up check: ours stops at a non-finite force or {checked} above {} sigma; \
             LAMMPS has none and stops only on lost atoms, missing bond atoms or a bond beyond \
             the table ({reach:.3} sigma, where the spring holds >= {LONGEST_BOND_SPRING_KT} kT)",
            s.blowup_displacement
        ),
        format!(
            "neighbour lists: the same skin {} in both (ours Verlet, LAMMPS neighbor bin with \
             check yes); both rebuild before any pair can cross r_c, so the skin changes only \
             speed, but the summation order differs (ours: fixed-point intercellular sums, \
             independent of order and threads; LAMMPS: doubles in list order), a last-bit \
             difference that the dynamics amplify like any other",
            s.skin
        ),
    ]);
    let bounds = scene.state.bounds;
    if let Some(axis) = (0..3).find(|&a| bounds.periodic[a] && bounds.lengths[a] < 2.0 * reach) {
        differences.push(format!(
            "a periodic length {} below twice the longest bond provided for ({:.3}): LAMMPS warns \
             \"Bond/angle/dihedral extent > half of periodic box length\" (and, for a cell wider \
             than L/2, \"Inconsistent image flags\"); both engines take every pair's minimum \
             image, so the forces are the same",
            bounds.lengths[axis], reach
        ));
    }
    if s.precision == Precision::Single {
        differences.push(
            "precision: our runs of this scene use single-precision pair arithmetic; LAMMPS \
             runs in double"
                .into(),
        );
    }
    (exact, differences)
}

/// The periodicity of the box in words.
fn boundary_words(periodic: [bool; 3], lengths: [f64; 3]) -> String {
    let axes: Vec<String> = ["x", "y", "z"]
        .iter()
        .zip(periodic.iter().zip(lengths))
        .map(|(name, (&p, l))| {
            if p {
                format!("{name} periodic, L = {l}")
            } else {
                format!("{name} open (shrink-wrapped)")
            }
        })
        .collect();
    axes.join(", ")
}

fn input_script(
    scene: &LammpsScene,
    run: &LammpsRun,
    table: &BondTable,
    seed: u64,
    ghost_cutoff: f64,
    (exact, differences): (&[String], &[String]),
) -> String {
    let (p, s, state) = (scene.params, scene.settings, scene.state);
    let kt = p.thermal_energy();
    let dynamics = match p.dynamics {
        Dynamics::Overdamped => format!(
            "# Eq. 2.2 by Euler-Maruyama: gamma_t = mu, kT = {}.
timestep {}
fix cpd all brownian {kt} {seed} gamma_t {} rng gaussian",
            thermal_energy_words(p),
            p.time_step,
            p.friction
        ),
        Dynamics::Langevin { damping_time, .. } => format!(
            "# Inertial Langevin: velocity Verlet (nve) with friction m/damp and the random force
# (langevin); damp = our damping_time, the mass is the data file's, kT = kt D mu.
timestep {}
fix cpd all nve
fix thermostat all langevin {kt} {kt} {damping_time} {seed}",
            p.time_step
        ),
    };
    let boundary: Vec<&str> = state
        .bounds
        .periodic
        .iter()
        .map(|&periodic| if periodic { "p" } else { "m" })
        .collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# CPD (thesis section 2.2): {} cells of {PARTICLES_PER_CELL} particles, Eq. 2.1 with the \
         model's parameters, {}. Written by cpd::lammps_export \
         for LAMMPS 22 Jul 2025 (packages BROWNIAN, EXTRA-PAIR, MOLECULE).\n# Run: lmp -in \
         {INPUT_FILE} in the directory of {DATA_FILE} and {BOND_TABLE_FILE}.\n#\n# Carries over \
         exactly:",
        state.cells(),
        dynamics_in_words(p)
    );
    for line in exact {
        let _ = writeln!(out, "#  - {line}");
    }
    out.push_str("# Differs:\n");
    for line in differences {
        let _ = writeln!(out, "#  - {line}");
    }
    let _ = writeln!(
        out,
        "
units lj
atom_style bond
boundary {}
atom_modify map array sort 0 0.0
read_data {DATA_FILE}

# Intercellular (Eq. 2.1a, 2.1c): LJ at r + delta, lj/expand's shift is -delta, its cutoff
# excludes the shift, so r_c + delta ends the force at r_c. No energy shift.
pair_style lj/expand {}
pair_coeff * * {} {} {}
pair_modify shift no

# Intracellular (Eq. 2.1b): every pair of a cell is a bond of the analytic table; cells are
# molecules, so same-cell pairs are excluded from the pair style and nothing else is.
bond_style table linear {}
bond_coeff 1 {BOND_TABLE_FILE} {TABLE_KEYWORD}
special_bonds lj 1.0 1.0 1.0
neighbor {} bin
neigh_modify every 1 delay 0 check yes exclude molecule/intra all
# Ghost atoms must cover every bond across a rank boundary: the longest bond provided for.
comm_modify cutoff {ghost_cutoff}

{dynamics}

# step, time, total, intercellular (evdwl) and intracellular (ebond) energy, not per atom.
thermo_style custom step time pe evdwl ebond
thermo_modify norm no format float %.17g
thermo {}
dump trajectory all custom {} {TRAJECTORY_FILE} id mol type x y z
dump_modify trajectory sort id format float %.17g
{}run {}",
        boundary.join(" "),
        p.cutoff_inter + p.delta,
        p.epsilon_inter,
        p.sigma_inter,
        -p.delta,
        table.knots,
        s.skin,
        run.thermo_every_steps,
        run.dump_every_steps,
        match run.restart_every_steps {
            0 => String::new(),
            n => format!("restart {n} {} {}\n", RESTART_FILES[0], RESTART_FILES[1]),
        },
        run.steps
    );
    out
}
