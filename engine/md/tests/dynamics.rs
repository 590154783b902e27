//! Integrators on the TIP3P water box (3,471 atoms, rigid water by SETTLE): energy conservation
//! of velocity Verlet and of the thesis's impulse MTS scheme, the Langevin temperature and its
//! fluctuation, bitwise reproducibility across thread counts and a checkpoint resume, and clear
//! failures for blow-ups. A 0.9 nm cutoff (switch from 0.75 nm) keeps the runs short.

use md::constraints::Constraints;
use md::evaluator::{Electrostatics, ForceEvaluator, ForceSettings};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::integrator::{Dynamics, DynamicsState, EnergyDrift, IntegratorSettings, Thermostat};
use md::nonbonded::LennardJonesSwitch;
use md::pdb::PdbStructure;
use md::system::System;
use md::vector::Vec3;
use md::velocities::maxwell_boltzmann;

fn water_box() -> (System, Vec<Vec3>) {
    let pdb = PdbStructure::parse(md::structures::WATER_BOX_PDB).unwrap();
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    (system, pdb.positions_nm())
}

fn force_settings() -> ForceSettings {
    ForceSettings {
        cutoff_nm: 0.9,
        switch: LennardJonesSwitch::Potential { switch_nm: 0.75 },
        pair_buffer_nm: 0.1,
        electrostatics: Electrostatics::Pme {
            grid: [32, 32, 32],
            order: 4,
            ewald_tolerance: 1e-5,
        },
        precision: md::evaluator::Precision::Double,
    }
}

fn dynamics(settings: IntegratorSettings, temperature_k: f64, seed: u64) -> Dynamics {
    let (system, positions) = water_box();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let velocities = maxwell_boltzmann(
        &system.masses_amu,
        &positions,
        &constraints,
        temperature_k,
        seed,
    )
    .unwrap();
    let state = DynamicsState {
        step: 0,
        positions_nm: positions,
        velocities_nm_per_ps: velocities,
    };
    from_state(settings, state)
}

fn from_state(settings: IntegratorSettings, state: DynamicsState) -> Dynamics {
    let (system, _) = water_box();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let evaluator = ForceEvaluator::new(system, force_settings()).unwrap();
    Dynamics::start(evaluator, constraints, settings, state).unwrap()
}

/// The water box after 0.6 ps of Langevin dynamics at 303 K from the minimised structure
/// (computed once per test binary).
fn equilibrated() -> DynamicsState {
    static STATE: std::sync::OnceLock<DynamicsState> = std::sync::OnceLock::new();
    STATE
        .get_or_init(|| {
            let mut d = dynamics(langevin(0.002, 1, 1, 21), 303.0, 4);
            for _ in 0..300 {
                d.step().unwrap();
            }
            DynamicsState {
                step: 0,
                ..d.state.clone()
            }
        })
        .clone()
}

fn langevin(
    dt_ps: f64,
    short_range_every: u64,
    long_range_every: u64,
    seed: u64,
) -> IntegratorSettings {
    IntegratorSettings {
        dt_ps,
        thermostat: Thermostat::Langevin {
            temperature_k: 303.0,
            friction_per_ps: 5.0,
        },
        short_range_every,
        long_range_every,
        remove_com_every: 100,
        seed,
    }
}

fn nve(dt_ps: f64, short_range_every: u64, long_range_every: u64) -> IntegratorSettings {
    IntegratorSettings {
        dt_ps,
        thermostat: Thermostat::None,
        short_range_every,
        long_range_every,
        remove_com_every: 0,
        seed: 7,
    }
}

fn energy_drift(settings: IntegratorSettings, steps: u64) -> (f64, f64, f64) {
    let mut d = from_state(settings, equilibrated());
    let mut samples = Vec::new();
    for _ in 0..steps {
        d.step().unwrap();
        if d.state.step.is_multiple_of(settings.long_range_every) {
            let o = d.thermodynamic_state();
            samples.push((o.time_ps, o.potential_kj + o.kinetic_kj));
        }
    }
    let drift = EnergyDrift::fit(&samples);
    (
        drift.per_ns_per_dof(d.degrees_of_freedom()),
        drift.rms_kj_per_mol,
        d.thermodynamic_state().temperature_k,
    )
}

#[test]
fn velocity_verlet_conserves_energy_at_1_and_2_fs() {
    for (dt, steps, limit) in [(0.001, 1000, 0.05), (0.002, 500, 0.1)] {
        let (per_ns_per_dof, rms, t) = energy_drift(nve(dt, 1, 1), steps);
        println!(
            "NVE dt = {:.0} fs: drift {per_ns_per_dof:+.4} kJ/mol/ns per degree of freedom, RMS fluctuation {rms:.3} kJ/mol, T = {t:.1} K",
            dt * 1000.0
        );
        assert!(per_ns_per_dof.abs() < limit, "drift {per_ns_per_dof}");
    }
}

#[test]
fn thesis_mts_scheme_conserves_energy() {
    let (per_ns_per_dof, rms, t) = energy_drift(nve(0.001, 2, 4), 1000);
    println!(
        "NVE 1 fs, short range every 2, PME every 4: drift {per_ns_per_dof:+.4} kJ/mol/ns per degree of freedom, RMS {rms:.3} kJ/mol, T = {t:.1} K"
    );
    assert!(per_ns_per_dof.abs() < 0.1, "drift {per_ns_per_dof}");
}

#[test]
fn langevin_holds_the_temperature() {
    let mut d = from_state(langevin(0.002, 1, 1, 11), equilibrated());
    let mut temperatures = Vec::new();
    let mut pressures = Vec::new();
    for _ in 0..500 {
        d.step().unwrap();
        let o = d.thermodynamic_state();
        temperatures.push(o.temperature_k);
        pressures.push((o.pressure_bar[0][0] + o.pressure_bar[1][1] + o.pressure_bar[2][2]) / 3.0);
    }
    let pressure = pressures.iter().sum::<f64>() / pressures.len() as f64;
    println!("Langevin 303 K: mean pressure {pressure:.0} bar");
    // TIP3P at 0.996 g/cm³ with a 0.9 nm cutoff and no dispersion correction sits within a few
    // hundred bar of zero; a missing constraint virial would give +2e4 bar.
    assert!(pressure.abs() < 1500.0, "pressure {pressure} bar");
    let n = temperatures.len() as f64;
    let mean = temperatures.iter().sum::<f64>() / n;
    let sd = (temperatures.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / n).sqrt();
    let expected_sd = 303.0 * (2.0 / d.degrees_of_freedom() as f64).sqrt();
    println!(
        "Langevin 303 K: mean {mean:.1} K, fluctuation {sd:.2} K (canonical {expected_sd:.2} K)"
    );
    assert!((mean - 303.0).abs() < 6.0, "mean temperature {mean}");
    assert!(
        sd > 0.5 * expected_sd && sd < 2.0 * expected_sd,
        "fluctuation {sd}"
    );
}

#[test]
fn langevin_is_bitwise_reproducible_across_threads_and_resume() {
    let settings = IntegratorSettings {
        remove_com_every: 10,
        ..langevin(0.001, 2, 4, 99)
    };
    let run = |threads: usize, steps: u64| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut d = dynamics(settings, 303.0, 1);
                for _ in 0..steps {
                    d.step().unwrap();
                }
                d.state
            })
    };
    let one = run(1, 30);
    let two = run(2, 30);
    assert!(one == two, "1 and 2 threads differ");
    // Resume: stop at step 13 (inside an MTS cycle), rebuild everything from the state, go on.
    let (system, _) = water_box();
    let half = run(2, 13);
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let evaluator = ForceEvaluator::new(system, force_settings()).unwrap();
    let mut resumed = Dynamics::resume(evaluator, constraints, settings, half).unwrap();
    for _ in 13..30 {
        resumed.step().unwrap();
    }
    assert!(resumed.state == one, "resume differs");
}

/// Summing the pair energies only at the multiples of an energy interval (md.run's report
/// steps) leaves the trajectory bitwise as it was, and the energies at those steps, under the
/// thesis's MTS scheme too, equal those of a run that sums them at every step.
#[test]
fn energies_every_few_steps_change_no_bit_of_the_trajectory() {
    let settings = langevin(0.001, 2, 4, 5);
    let run = |energy_every: u64| {
        let mut d = dynamics(settings, 303.0, 3);
        d.set_energy_interval(energy_every);
        let mut reports = Vec::new();
        for _ in 0..24 {
            d.step().unwrap();
            if d.state.step.is_multiple_of(6) {
                let o = d.thermodynamic_state();
                reports.push((o.potential_kj.to_bits(), o.pressure_bar));
            }
        }
        (d, reports)
    };
    let (every_step, reports_every_step) = run(1);
    let (mut every_six, reports_every_six) = run(6);
    assert!(
        every_step.state == every_six.state,
        "the trajectory depends on the interval"
    );
    assert_eq!(reports_every_step, reports_every_six);
    // Step 24 is an energy step of both; step 25 is not, and is complete after a refresh.
    let mut reference = every_step;
    reference.step().unwrap();
    every_six.step().unwrap();
    every_six.refresh_energies().unwrap();
    let (a, b) = (
        reference.thermodynamic_state(),
        every_six.thermodynamic_state(),
    );
    assert!(a.energies.lennard_jones != 0.0 && b.energies.lennard_jones != 0.0);
    // Step 25 is odd: the reference's slow groups are those of step 24, the refresh's of 25.
    assert!((a.potential_kj - b.potential_kj).abs() < 1e-3 * a.potential_kj.abs());
}

#[test]
fn overlapping_atoms_fail_with_step_atom_and_group() {
    let (system, mut positions) = water_box();
    // Put water 1's oxygen 0.02 nm from water 0's oxygen.
    positions[3] = [positions[0][0] + 0.02, positions[0][1], positions[0][2]];
    positions[4] = [positions[3][0] + 0.0957, positions[3][1], positions[3][2]];
    positions[5] = [
        positions[3][0] - 0.024,
        positions[3][1] + 0.0927,
        positions[3][2],
    ];
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let evaluator = ForceEvaluator::new(system, force_settings()).unwrap();
    let n = positions.len();
    let state = DynamicsState {
        step: 0,
        positions_nm: positions,
        velocities_nm_per_ps: vec![[0.0; 3]; n],
    };
    let error = match Dynamics::start(evaluator, constraints, nve(0.002, 1, 1), state) {
        Err(e) => e,
        Ok(mut d) => {
            let mut outcome = Ok(());
            for _ in 0..10 {
                outcome = d.step();
                if outcome.is_err() {
                    break;
                }
            }
            outcome.unwrap_err().to_string()
        }
    };
    println!("{error}");
    assert!(error.contains("step") && error.contains("atom"), "{error}");
    assert!(
        error.contains("lennard_jones"),
        "the term is named: {error}"
    );
}

#[test]
fn a_hot_start_with_a_large_step_fails_cleanly() {
    let mut d = dynamics(nve(0.008, 1, 1), 20_000.0, 2);
    let mut failure = None;
    for _ in 0..500 {
        if let Err(e) = d.step() {
            failure = Some(e);
            break;
        }
    }
    let failure = failure.expect("8 fs steps at 20,000 K must fail");
    println!("{failure}");
    assert!(failure.step > 0);
}

/// The run loop calls step reporters at the multiples of their interval, in the given order, and
/// a control's refusal stops it before the step; the state is the one plain stepping reaches.
#[test]
fn the_run_loop_reports_on_schedule_and_stops_when_told() {
    use md::run::{Reporter, RunControl, RunStop, Schedule};
    struct Log<'a> {
        every: u64,
        name: &'static str,
        calls: &'a std::cell::RefCell<Vec<(&'static str, u64)>>,
    }
    impl Reporter<String> for Log<'_> {
        fn schedule(&self) -> Schedule {
            Schedule::EverySteps(self.every)
        }
        fn report(&mut self, d: &Dynamics) -> Result<(), String> {
            self.calls.borrow_mut().push((self.name, d.state.step));
            Ok(())
        }
    }
    struct StopAt(u64);
    impl RunControl<String> for StopAt {
        fn poll_interval_steps(&self) -> u64 {
            4
        }
        fn poll(&mut self, d: &Dynamics) -> Result<(), String> {
            if d.state.step >= self.0 {
                Err(format!("stopped at {}", d.state.step))
            } else {
                Ok(())
            }
        }
    }
    let settings = langevin(0.001, 1, 1, 5);
    let calls = std::cell::RefCell::new(Vec::new());
    let mut series = Log {
        every: 3,
        name: "series",
        calls: &calls,
    };
    let mut frames = Log {
        every: 6,
        name: "frames",
        calls: &calls,
    };
    let mut looped = dynamics(settings, 303.0, 2);
    let ended = looped.run_until(10, &mut [&mut series, &mut frames], &mut StopAt(u64::MAX));
    assert!(ended.is_ok());
    assert_eq!(
        *calls.borrow(),
        [("series", 3), ("series", 6), ("frames", 6), ("series", 9)]
    );
    let mut stepped = dynamics(settings, 303.0, 2);
    for _ in 0..10 {
        stepped.step().unwrap();
    }
    assert!(
        looped.state == stepped.state,
        "the loop changes the dynamics"
    );
    match looped.run_until(100, &mut [], &mut StopAt(12)) {
        Err(RunStop::Stopped(why)) => assert_eq!(why, "stopped at 12"),
        other => panic!("expected a stop, got {other:?}"),
    }
    assert_eq!(looped.state.step, 12);
}

/// A pair list on GROMACS's Verlet-buffer schedule (built every tens of steps, pruned between):
/// the pairs it misses cost less energy than the tolerance allows over a list's life, and the
/// run is bitwise the same on 1 and 2 threads and after a resume from the build positions, the
/// prune positions and the steps of both.
#[test]
fn scheduled_pair_list_misses_little_and_resumes_bitwise() {
    use md::verlet_buffer::{ListSchedule, ROW_LIST};
    let settings = langevin(0.002, 1, 1, 5);
    let mixed = ForceSettings {
        precision: md::evaluator::Precision::Mixed,
        ..force_settings()
    };
    let (system, _) = water_box();
    let start = equilibrated();
    let schedule = {
        let evaluator = ForceEvaluator::new(system.clone(), mixed).unwrap();
        let model = evaluator.buffer_model(&start.positions_nm, 303.0, settings.dt_ps);
        ListSchedule::choose(&model, 0.005, 1, ROW_LIST)
    };
    println!("{schedule:?}");
    assert!(
        schedule.prunes() && schedule.outer_every_steps >= 20,
        "{schedule:?}"
    );
    let scheduled = || {
        let mut evaluator = ForceEvaluator::new(system.clone(), mixed).unwrap();
        evaluator.set_pair_list_schedule(schedule).unwrap();
        evaluator
    };
    let steps = schedule.outer_every_steps + schedule.prune_every_steps + 3;
    let run = |threads: usize, steps: u64, probe: bool| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let constraints = Constraints::new(&system, 1e-10).unwrap();
                let mut d =
                    Dynamics::start(scheduled(), constraints, settings, start.clone()).unwrap();
                let mut worst = 0.0f64;
                for _ in 0..steps {
                    d.step().unwrap();
                    if probe {
                        let (_, energy) = d
                            .evaluator
                            .missed_pairs(&d.state.positions_nm)
                            .unwrap()
                            .unwrap();
                        worst = worst.max(energy.abs());
                    }
                }
                let reference = d.evaluator.pair_list_reference().unwrap().to_vec();
                let pruning = d.evaluator.pair_list_schedule_state().unwrap();
                (d.state, reference, pruning, worst)
            })
    };
    let (one, _, _, worst) = run(1, steps, true);
    let per_atom = worst / system.n_atoms() as f64;
    let allowed = 0.005 * schedule.outer_every_steps as f64 * settings.dt_ps;
    println!(
        "largest missed energy {worst:.3e} kJ/mol, {per_atom:.2e} per atom (allowed {allowed:.1e})"
    );
    assert!(per_atom < allowed);
    let (two, _, _, _) = run(2, steps, false);
    assert!(one == two, "1 and 2 threads differ");
    // Resume between two prunes of the second outer list.
    let at = schedule.outer_every_steps + schedule.prune_every_steps / 2;
    let (half, reference, pruning, _) = run(2, at, false);
    assert!(pruning.pruned_from.is_some());
    let mut evaluator = scheduled();
    evaluator
        .restore_pair_list_schedule(&reference, &pruning)
        .unwrap();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let mut resumed = Dynamics::resume(evaluator, constraints, settings, half).unwrap();
    for _ in at..steps {
        resumed.step().unwrap();
    }
    assert!(resumed.state == one, "resume differs");
}
