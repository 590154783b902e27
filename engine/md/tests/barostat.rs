//! The Monte Carlo barostat on the TIP3P water box (1,157 rigid waters): the density at 1 bar
//! and 303 K, a rejected trial that leaves the run exactly as without one, an accepted trial
//! whose forces are those of a fresh evaluation in the new box, the semi-isotropic and
//! constant-area couplings, and bitwise reproducibility across thread counts and a resume. A
//! 0.9 nm cutoff (switch from 0.75 nm) keeps the runs short.

use md::barostat::{BarostatSettings, BoxMove, MonteCarloBarostat, PressureCoupling};
use md::constraints::Constraints;
use md::evaluator::{
    Electrostatics, Evaluation, ForceEvaluator, ForceGroup, ForceSettings, Precision,
};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::integrator::{Dynamics, DynamicsState, IntegratorSettings, Thermostat};
use md::nonbonded::LennardJonesSwitch;
use md::pdb::PdbStructure;
use md::system::System;
use md::vector::{Vec3, norm, sub};
use md::velocities::maxwell_boltzmann;

/// g/cm³ per amu/nm³.
const G_CM3_PER_AMU_NM3: f64 = 1.660_539_066_60e-3;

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

fn force_settings(precision: Precision) -> ForceSettings {
    ForceSettings {
        cutoff_nm: 0.9,
        switch: LennardJonesSwitch::Potential { switch_nm: 0.75 },
        pair_buffer_nm: 0.1,
        electrostatics: Electrostatics::Pme {
            grid: [32, 32, 32],
            order: 4,
            ewald_tolerance: 1e-5,
        },
        precision,
    }
}

fn langevin(dt_ps: f64, short_range_every: u64, long_range_every: u64) -> IntegratorSettings {
    IntegratorSettings {
        dt_ps,
        thermostat: Thermostat::Langevin {
            temperature_k: 303.0,
            friction_per_ps: 5.0,
        },
        short_range_every,
        long_range_every,
        remove_com_every: 100,
        seed: 11,
    }
}

fn barostat(
    coupling: PressureCoupling,
    pressure_bar: f64,
    interval_steps: u64,
) -> BarostatSettings {
    BarostatSettings {
        pressure_bar,
        coupling,
        interval_steps,
        surface_tension_bar_nm: 0.0,
    }
}

/// The water box at 303 K, velocities from seed 1, the state at `step`.
fn start_state(step: u64) -> DynamicsState {
    let (system, positions) = water_box();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let velocities =
        maxwell_boltzmann(&system.masses_amu, &positions, &constraints, 303.0, 1).unwrap();
    DynamicsState {
        step,
        positions_nm: positions,
        velocities_nm_per_ps: velocities,
    }
}

/// Dynamics from `state` in the structure's box, with a barostat when given.
fn dynamics(
    settings: IntegratorSettings,
    precision: Precision,
    state: DynamicsState,
    pressure: Option<BarostatSettings>,
) -> Dynamics {
    let (system, _) = water_box();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let evaluator = ForceEvaluator::new(system, force_settings(precision)).unwrap();
    let d = Dynamics::start(evaluator, constraints, settings, state).unwrap();
    match pressure {
        Some(b) => d.with_barostat(b, None).unwrap(),
        None => d,
    }
}

fn density_g_cm3(d: &Dynamics) -> f64 {
    let mass: f64 = d.evaluator.system.masses_amu.iter().sum();
    let [x, y, z] = d.box_nm();
    mass / (x * y * z) * G_CM3_PER_AMU_NM3
}

/// The first step, a multiple of `every`, whose trial from the water box's box is a move of
/// the sign `compress` asks for.
fn step_of_trial(b: &BarostatSettings, every: u64, compress: bool) -> u64 {
    let (system, _) = water_box();
    let barostat = MonteCarloBarostat::new(*b, &system, None).unwrap();
    (1..)
        .map(|k| k * every)
        .find(|&step| {
            let trial = barostat.propose(system.box_nm, 11, step);
            (trial.new_box_nm[0] < system.box_nm[0]) == compress
        })
        .unwrap()
}

#[test]
fn isotropic_npt_brings_the_water_box_to_tip3p_density() {
    // 2 fs with rigid water, plain stepping, mixed precision: 6 ps, 120 trials (the long run is
    // in BENCHMARKS.md).
    let settings = langevin(0.002, 1, 1);
    let b = barostat(PressureCoupling::Isotropic, 1.0, 25);
    let mut d = dynamics(settings, Precision::Mixed, start_state(0), Some(b));
    let initial = density_g_cm3(&d);
    let mut densities = Vec::new();
    for _ in 0..3_000 {
        d.step().unwrap();
        if d.state.step.is_multiple_of(25) {
            densities.push(density_g_cm3(&d));
        }
    }
    let tail = &densities[densities.len() / 2..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    let state = &d.barostat().unwrap().state;
    let acceptance = state.accepted[0] as f64 / state.attempted[0] as f64;
    println!(
        "NPT 1 bar 303 K, 6 ps: density {initial:.4} -> mean of the last 3 ps {mean:.4} g/cm³, \
         acceptance {acceptance:.2}, ΔV_max {:.4} nm³, T {:.1} K",
        state.volume_step_nm3[0],
        d.thermodynamic_state().temperature_k
    );
    assert_eq!(state.attempted[0], 120);
    assert!((0.1..0.9).contains(&acceptance), "acceptance {acceptance}");
    // TIP3P with PME and this short cutoff, no dispersion correction: about 0.98–1.0.
    assert!((0.95..1.03).contains(&mean), "density {mean}");
    let ratio = d.box_nm()[0] / d.box_nm()[2];
    assert_eq!(ratio, 1.0, "an isotropic move keeps the cube");
}

#[test]
fn a_rejected_trial_leaves_the_run_exactly_as_without_a_barostat() {
    // Mixed precision and multiple time stepping (2, 4): the trial follows a step where every
    // group was evaluated, so the run without a barostat has the same forces at that step.
    let settings = langevin(0.001, 2, 4);
    // A large negative pressure: a compression costs far more than any energy it gains.
    let b = barostat(PressureCoupling::Isotropic, -1e6, 1);
    let trial_step = step_of_trial(&b, 4, true);
    let b = BarostatSettings {
        interval_steps: trial_step,
        ..b
    };
    let mut with = dynamics(settings, Precision::Mixed, start_state(0), Some(b));
    let mut without = dynamics(settings, Precision::Mixed, start_state(0), None);
    for _ in 0..trial_step {
        with.step().unwrap();
        without.step().unwrap();
    }
    let state = &with.barostat().unwrap().state;
    assert_eq!((state.attempted[0], state.accepted[0]), (1, 0));
    assert_eq!(with.box_nm(), without.box_nm());
    assert!(
        with.state == without.state,
        "positions or velocities differ"
    );
    let (a, b) = (with.thermodynamic_state(), without.thermodynamic_state());
    assert_eq!(a.energies, b.energies);
    assert_eq!(a.pressure_bar, b.pressure_bar);
    assert_eq!(with.latest_forces(), without.latest_forces());
    for _ in 0..20 {
        with.step().unwrap();
        without.step().unwrap();
    }
    assert!(
        with.state == without.state,
        "the run after the trial differs"
    );
}

#[test]
fn an_accepted_trial_scales_molecule_centres_and_leaves_fresh_forces() {
    let settings = langevin(0.001, 1, 1);
    // A large pressure: a compression is always taken.
    let b = barostat(PressureCoupling::Isotropic, 1e6, 1);
    let trial_step = step_of_trial(&b, 1, true);
    let b = BarostatSettings {
        interval_steps: trial_step,
        ..b
    };
    let mut d = dynamics(settings, Precision::Double, start_state(0), Some(b));
    for _ in 0..trial_step - 1 {
        d.step().unwrap();
    }
    let before = d.state.positions_nm.clone();
    let box_before = d.box_nm();
    d.step().unwrap();
    let state = &d.barostat().unwrap().state;
    assert_eq!((state.attempted[0], state.accepted[0]), (1, 1));
    let box_after = d.box_nm();
    let s = box_after[0] / box_before[0];
    assert!(s < 1.0 && box_after.iter().all(|&l| l == box_after[0]));
    // Each water moved rigidly: its O–H and H–H distances are those of the step before the
    // trial's drift (the drift and SETTLE keep them to 1e-10; the translation to rounding).
    for w in 0..d.evaluator.system.n_atoms() / 3 {
        let [o, h1, h2] = [3 * w, 3 * w + 1, 3 * w + 2];
        let p = &d.state.positions_nm;
        for (i, j) in [(o, h1), (o, h2), (h1, h2)] {
            let (now, then) = (norm(sub(p[i], p[j])), norm(sub(before[i], before[j])));
            assert!((now - then).abs() < 1e-8, "water {w}: {now} against {then}");
        }
    }
    // The forces the next step uses are a fresh evaluator's in the new box, bit for bit.
    let (mut system, _) = water_box();
    system.box_nm = box_after;
    let mut fresh = ForceEvaluator::new(system, force_settings(Precision::Double)).unwrap();
    let mut forces = vec![[0.0; 3]; d.state.positions_nm.len()];
    for group in ForceGroup::ALL {
        let mut out = Evaluation::new(forces.len());
        fresh
            .evaluate(&d.state.positions_nm, &[group], &mut out)
            .unwrap();
        for (f, g) in forces.iter_mut().zip(&out.forces) {
            for a in 0..3 {
                f[a] += g[a];
            }
        }
    }
    assert_eq!(d.latest_forces(), forces);
}

#[test]
fn semi_isotropic_keeps_x_equal_to_y_and_constant_area_keeps_both() {
    let settings = langevin(0.002, 1, 1);
    for coupling in [
        PressureCoupling::SemiIsotropic,
        PressureCoupling::ConstantArea,
    ] {
        // A high pressure so that the box visibly shrinks in 100 trials.
        let b = barostat(coupling, 5000.0, 4);
        let mut d = dynamics(settings, Precision::Mixed, start_state(0), Some(b));
        let start = d.box_nm();
        for _ in 0..400 {
            d.step().unwrap();
        }
        let [x, y, z] = d.box_nm();
        let state = &d.barostat().unwrap().state;
        println!(
            "{coupling:?}: box {start:?} -> [{x:.4}, {y:.4}, {z:.4}] nm, trials (iso, xy, z) {:?}, accepted {:?}",
            state.attempted, state.accepted
        );
        assert_eq!(x, y, "{coupling:?}");
        assert_eq!(state.attempted.iter().sum::<u64>(), 100);
        assert_eq!(state.attempted[BoxMove::Isotropic.index()], 0);
        assert!(state.accepted[BoxMove::Normal.index()] > 0);
        assert!(
            z < start[2],
            "{coupling:?}: z {z} did not shrink from {}",
            start[2]
        );
        match coupling {
            PressureCoupling::ConstantArea => {
                assert_eq!([x, y], [start[0], start[1]]);
                assert_eq!(state.attempted[BoxMove::Lateral.index()], 0);
            }
            _ => {
                assert!(state.accepted[BoxMove::Lateral.index()] > 0);
                assert!(x < start[0]);
                assert_ne!(x / z, start[0] / start[2], "z moves on its own");
            }
        }
    }
}

#[test]
fn npt_is_bitwise_reproducible_across_threads_and_resume() {
    let settings = IntegratorSettings {
        remove_com_every: 10,
        ..langevin(0.001, 2, 4)
    };
    let b = barostat(PressureCoupling::SemiIsotropic, 1.0, 5);
    let run = |threads: usize, to: u64| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let state = start_state(0);
                let mut d = dynamics(settings, Precision::Mixed, state, Some(b));
                while d.state.step < to {
                    d.step().unwrap();
                }
                let reference = d.evaluator.pair_list_reference().map(<[_]>::to_vec);
                let barostat = d.barostat().unwrap().state.clone();
                (d.state.clone(), d.box_nm(), barostat, reference)
            })
    };
    let one = run(1, 60);
    let two = run(2, 60);
    assert!(one == two, "1 and 2 threads differ");
    assert!(
        one.2.accepted.iter().sum::<u64>() > 0,
        "some trial was taken"
    );
    assert_ne!(one.1, water_box().0.box_nm, "the box changed");
    // Resume at step 23 (inside an MTS cycle, between trials) from the state, the box, the
    // barostat's state and the pair list's reference, as a checkpoint stores them.
    let (state, box_nm, barostat_state, reference) = run(2, 23);
    let resumed = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| {
            let (mut system, _) = water_box();
            system.box_nm = box_nm;
            let constraints = Constraints::new(&system, 1e-10).unwrap();
            let mut evaluator =
                ForceEvaluator::new(system, force_settings(Precision::Mixed)).unwrap();
            evaluator.restore_pair_list(&reference.unwrap()).unwrap();
            let mut d = Dynamics::resume(evaluator, constraints, settings, state)
                .unwrap()
                .with_barostat(b, Some(barostat_state))
                .unwrap();
            while d.state.step < 60 {
                d.step().unwrap();
            }
            (
                d.state.clone(),
                d.box_nm(),
                d.barostat().unwrap().state.clone(),
            )
        });
    assert!(resumed.0 == one.0, "resume differs");
    assert_eq!((resumed.1, resumed.2), (one.1, one.2));
}
