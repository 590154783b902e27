//! Inertial Langevin dynamics (BAOAB, `Dynamics::Langevin`): the overdamped limit and
//! equipartition of free particles against their exact statistics, bitwise determinism on 1 and
//! 2 threads and across a resume through the state's JSON (as a checkpoint stores it), and
//! states without velocities.
//!
//! Free particles: every potential off (ε_inter = ε_intra = k = 0), so the exact laws hold:
//! from Maxwell–Boltzmann velocities, MSD(t) = 6Dt [1 − (τ_d/t)(1 − e^(−t/τ_d))] with
//! D = k_BT/γ, γ = m/τ_d (Ornstein–Uhlenbeck); BAOAB adds only O((h/τ_d)²) (its long-time D is
//! D (h/2τ_d) coth(h/2τ_d), 1 + 1e-5 at h/τ_d = 0.01); the Euler–Maruyama MSD is 6Dt exactly.
//! An O step is the exact Ornstein–Uhlenbeck flow, so ⟨m v²⟩ → k_BT at any h.

use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::params::{Dynamics, ModelParameters};
use cpd::scene::{fusion_pair, spherical_aggregate};
use cpd::system::{ParticleState, SimulationBox, Velocities};

fn never() -> bool {
    false
}

/// `cells` cells of free particles on a cubic lattice of spacing 2 σ.
fn free_particles(cells: usize) -> ParticleState {
    let n = cells * 10;
    let side = (n as f64).cbrt().ceil() as usize;
    let positions: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let (a, b, c) = (i % side, (i / side) % side, i / (side * side));
            [2.0 * a as f64, 2.0 * b as f64, 2.0 * c as f64]
        })
        .collect();
    ParticleState::new(&positions, vec![0; cells], SimulationBox::OPEN)
}

/// No forces at all, time step `h`, the given dynamics and kT.
fn free_model(h: f64, kt: f64, dynamics: Dynamics) -> ModelParameters {
    ModelParameters {
        epsilon_inter: 0.0,
        epsilon_intra: 0.0,
        spring: 0.0,
        time_step: h,
        kt,
        dynamics,
        ..ModelParameters::default()
    }
}

fn langevin(mass: f64, damping_time: f64) -> Dynamics {
    Dynamics::Langevin { mass, damping_time }
}

/// Per particle, the squared displacement over `steps` steps.
fn squared_displacements(start: &ParticleState, params: ModelParameters, steps: u64) -> Vec<f64> {
    let mut sim = Simulation::new(start.clone(), params, IntegratorSettings::default(), 7, 0);
    sim.run(steps, &never, 100).unwrap();
    let end = sim.state();
    (0..start.len())
        .map(|i| {
            let (a, b) = (start.position(i), end.position(i));
            (0..3).map(|k| (b[k] - a[k]).powi(2)).sum()
        })
        .collect()
}

/// Mean and standard error of the mean.
fn mean_and_error(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// The overdamped limit m/γ → 0 at γ = μ = 1: τ_d = m = 0.1, 0.03, 0.01 with h = τ_d/20, to
/// t = 1, 20,000 free particles. The same seed drives both runs with the same η, so the
/// per-particle difference of the squared displacements (Langevin − Euler–Maruyama) has a
/// small error of its own: its mean, relative to 6Dt, must be the exact −(τ_d/t)(1 − e^(−t/τ_d))
/// within 4 standard errors plus twice BAOAB's (h/τ_d)²/12 (2e-4 here); so the gap closes as
/// τ_d, to 1 % at τ_d = 0.01.
#[test]
fn small_mass_converges_to_the_overdamped_msd() {
    let start = free_particles(2000);
    let t: f64 = 1.0;
    let mut gaps = Vec::new();
    for tau in [0.1f64, 0.03, 0.01] {
        let h = tau / 20.0;
        let steps = (t / h).round() as u64;
        let overdamped =
            squared_displacements(&start, free_model(h, 1.0, Dynamics::Overdamped), steps);
        let inertial = squared_displacements(&start, free_model(h, 1.0, langevin(tau, tau)), steps);
        let six_dt = 6.0 * t;
        let (od, od_error) = mean_and_error(&overdamped);
        assert!(
            (od / six_dt - 1.0).abs() < 4.0 * od_error / six_dt,
            "Euler–Maruyama MSD {od}"
        );
        let difference: Vec<f64> = inertial
            .iter()
            .zip(&overdamped)
            .map(|(a, b)| (a - b) / six_dt)
            .collect();
        let (gap, error) = mean_and_error(&difference);
        let exact = -(tau / t) * (1.0 - (-t / tau).exp());
        println!(
            "tau_d = {tau}: (MSD_langevin - MSD_overdamped)/6Dt = {gap:.5} +- {error:.5}, exact {exact:.5}"
        );
        assert!(
            (gap - exact).abs() < 4.0 * error + (h / tau).powi(2) / 6.0,
            "tau_d = {tau}: gap {gap} +- {error}, exact {exact}"
        );
        gaps.push(gap.abs());
    }
    assert!(gaps.windows(2).all(|w| w[1] < w[0]), "{gaps:?}");
    assert!(gaps[2] < 0.012, "{gaps:?}");
}

/// Equipartition: free particles started at rest reach ⟨m v²⟩ = k_BT per component after 10 τ_d
/// (e^(−20) of the start left), for kT 1 and 0.75 and masses 1 and 2.5; 60,000 components, so
/// the mean is within 4 standard errors (4·√(2/60000) = 2.3 %) of k_BT.
#[test]
fn free_particles_reach_the_kinetic_temperature_kt() {
    for (kt, mass) in [(1.0, 1.0), (0.75, 2.5)] {
        let tau = 0.1;
        let mut start = free_particles(2000);
        let n = start.len();
        start.velocities = Some(Velocities {
            x: vec![0.0; n],
            y: vec![0.0; n],
            z: vec![0.0; n],
        });
        let params = free_model(1e-3, kt, langevin(mass, tau));
        let mut sim = Simulation::new(start, params, IntegratorSettings::default(), 3, 0);
        sim.run(1000, &never, 100).unwrap();
        let v = sim.state().velocities.as_ref().unwrap();
        let energies: Vec<f64> = [&v.x, &v.y, &v.z]
            .into_iter()
            .flatten()
            .map(|v| mass * v * v)
            .collect();
        let (t_kinetic, error) = mean_and_error(&energies);
        println!("kT = {kt}, m = {mass}: m<v^2> = {t_kinetic:.4} +- {error:.4}");
        assert!(
            (t_kinetic - kt).abs() < 4.0 * error,
            "kT {kt}, m {mass}: {t_kinetic} +- {error}"
        );
    }
}

fn small_pair() -> ParticleState {
    fusion_pair(
        &spherical_aggregate(20, 1),
        &spherical_aggregate(20, 2),
        1.0,
    )
}

/// Table 2.1 with m = 1, τ_d = 1 (the variant of issue 20).
fn inertial_table_2_1() -> ModelParameters {
    ModelParameters {
        dynamics: langevin(1.0, 1.0),
        ..ModelParameters::default()
    }
}

fn run_on(threads: usize, state: ParticleState, steps: u64) -> ParticleState {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = Simulation::new(
            state,
            inertial_table_2_1(),
            IntegratorSettings::default(),
            42,
            0,
        );
        sim.run(steps, &never, 100).unwrap();
        sim.into_state()
    })
}

/// 600 steps of a 2 × 20 pair (under the start-up cap, across list rebuilds) give the same
/// positions and velocities on 1, 2 and 3 threads.
#[test]
fn inertial_runs_are_bitwise_identical_on_one_two_and_three_threads() {
    let state = small_pair();
    let one = run_on(1, state.clone(), 600);
    assert!(one.velocities.is_some());
    assert_eq!(one, run_on(2, state.clone(), 600));
    assert_eq!(one, run_on(3, state, 600));
}

/// A run stopped at step 2300 (past the start-up cap's 2000 steps), its state written to JSON
/// and read back as a checkpoint is, and resumed with the same step and seed ends at step 2600
/// with the bits of a run that never stopped.
#[test]
fn an_inertial_run_resumes_bit_for_bit_from_its_json_state() {
    let new = |state, step| {
        Simulation::new(
            state,
            inertial_table_2_1(),
            IntegratorSettings::default(),
            9,
            step,
        )
    };
    let mut straight = new(small_pair(), 0);
    straight.run(2600, &never, 100).unwrap();
    let mut first = new(small_pair(), 0);
    first.run(2300, &never, 100).unwrap();
    let json = serde_json::to_string(first.state()).unwrap();
    let mut resumed = new(serde_json::from_str(&json).unwrap(), first.step);
    resumed.run(300, &never, 100).unwrap();
    assert_eq!(resumed.state(), straight.state());
}

/// Overdamped states carry no velocities and write none (their JSON is as before), a state
/// without them reads as one, an overdamped run drops the velocities of a state it is given, and
/// an inertial run of a state without them draws Maxwell–Boltzmann ones (variance kT/m).
#[test]
fn velocities_exist_only_for_inertial_dynamics() {
    let mut sim = Simulation::new(
        small_pair(),
        ModelParameters::default(),
        IntegratorSettings::default(),
        1,
        0,
    );
    sim.run(10, &never, 10).unwrap();
    let json = serde_json::to_value(sim.state()).unwrap();
    assert!(
        json.get("velocities").is_none(),
        "{:?}",
        json.as_object().unwrap().keys()
    );
    let read: ParticleState = serde_json::from_value(json).unwrap();
    assert_eq!(&read, sim.state());
    let inertial = Simulation::new(
        small_pair(),
        inertial_table_2_1(),
        IntegratorSettings::default(),
        1,
        0,
    );
    let v = inertial.state().velocities.clone().unwrap();
    let n = v.x.len() as f64;
    let mean_square = [&v.x, &v.y, &v.z]
        .into_iter()
        .flatten()
        .map(|v| v * v)
        .sum::<f64>()
        / (3.0 * n);
    assert!(
        (mean_square - 1.0).abs() < 4.0 * (2.0 / (3.0 * n)).sqrt(),
        "{mean_square}"
    );
    let dropped = Simulation::new(
        inertial.into_state(),
        ModelParameters::default(),
        IntegratorSettings::default(),
        1,
        0,
    );
    assert!(dropped.state().velocities.is_none());
}
