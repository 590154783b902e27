//! The CPD kernels: forces against finite differences of the energy, bitwise determinism on 1
//! and 2 threads and across a resume, start-up from overlapping particles, blow-up reports.

use cpd::integrator::{IntegratorSettings, RunError, Simulation};
use cpd::params::ModelParameters;
use cpd::scene::{cylindrical_aggregate, fusion_pair, spherical_aggregate};
use cpd::system::ParticleState;

fn never() -> bool {
    false
}

fn small_pair() -> ParticleState {
    fusion_pair(
        &spherical_aggregate(20, 1),
        &spherical_aggregate(20, 2),
        1.0,
    )
}

fn relaxed(state: ParticleState, steps: u64) -> ParticleState {
    let mut sim = Simulation::new(
        state,
        ModelParameters::default(),
        IntegratorSettings::default(),
        5,
        0,
    );
    sim.run(steps, &never, 100).unwrap();
    sim.into_state()
}

fn total_energy(state: &ParticleState) -> f64 {
    let mut sim = Simulation::new(
        state.clone(),
        ModelParameters::default(),
        IntegratorSettings::default(),
        0,
        0,
    );
    let e = sim.energies();
    e.intercellular + e.intracellular
}

fn coordinate(s: &mut ParticleState, axis: usize) -> &mut Vec<f64> {
    match axis {
        0 => &mut s.x,
        1 => &mut s.y,
        _ => &mut s.z,
    }
}

#[test]
fn forces_are_minus_the_energy_gradient() {
    let state = relaxed(small_pair(), 3000);
    let mut sim = Simulation::new(
        state.clone(),
        ModelParameters::default(),
        IntegratorSettings::default(),
        0,
        0,
    );
    let (forces, _) = sim.forces();
    let h = 1e-6;
    for &i in &[0usize, 7, 133, 250, 399] {
        for (axis, component) in forces.iter().enumerate() {
            let mut plus = state.clone();
            let mut minus = state.clone();
            coordinate(&mut plus, axis)[i] += h;
            coordinate(&mut minus, axis)[i] -= h;
            let fd = -(total_energy(&plus) - total_energy(&minus)) / (2.0 * h);
            let f = component[i];
            assert!(
                (fd - f).abs() < 1e-4 * (1.0 + f.abs()),
                "particle {i} axis {axis}: {f} vs {fd}"
            );
        }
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
            ModelParameters::default(),
            IntegratorSettings::default(),
            42,
            0,
        );
        sim.run(steps, &never, 100).unwrap();
        sim.into_state()
    })
}

#[test]
fn bitwise_identical_on_one_two_and_three_threads() {
    let state = small_pair();
    let one = run_on(1, state.clone(), 600);
    let two = run_on(2, state.clone(), 600);
    assert_eq!(one, two);
    // Three threads add a third copy of the fixed-point sums, reduced in a pass of its own.
    let three = run_on(3, state, 600);
    assert_eq!(one, three);
}

#[test]
fn bitwise_identical_across_a_resume() {
    let state = small_pair();
    let mut straight = Simulation::new(
        state.clone(),
        ModelParameters::default(),
        IntegratorSettings::default(),
        9,
        0,
    );
    straight.run(500, &never, 100).unwrap();
    let mut first = Simulation::new(
        state,
        ModelParameters::default(),
        IntegratorSettings::default(),
        9,
        0,
    );
    first.run(230, &never, 100).unwrap();
    // A checkpoint is the state, the step and the seed; the neighbour list is rebuilt.
    let mut resumed = Simulation::new(
        first.state().clone(),
        ModelParameters::default(),
        IntegratorSettings::default(),
        9,
        first.step,
    );
    resumed.run(270, &never, 100).unwrap();
    assert_eq!(resumed.state(), straight.state());
}

/// Every pair within r_c is summed, in fixed point, whatever the list holds besides: the skin
/// (how many out-of-range pairs the list and its shells carry, how often it is rebuilt) changes
/// no bit of the trajectory.
#[test]
fn the_skin_changes_no_bit() {
    let run_with = |skin: f64| {
        let mut sim = Simulation::new(
            small_pair(),
            ModelParameters::default(),
            IntegratorSettings {
                skin,
                ..IntegratorSettings::default()
            },
            3,
            0,
        );
        sim.run(400, &never, 100).unwrap();
        let builds = sim.neighbour_builds();
        (sim.into_state(), builds)
    };
    let (thin, thin_builds) = run_with(0.3);
    let (thick, thick_builds) = run_with(1.0);
    assert!(
        thin_builds > thick_builds,
        "{thin_builds} vs {thick_builds}"
    );
    assert_eq!(thin, thick);
}

/// Between builds each particle visits only the shells its own displacement and the largest one
/// require: at every step of a list's life, the forces equal bit for bit those of a list built
/// afresh, on an open pair and on a periodic cylinder.
#[test]
fn a_list_between_builds_gives_the_forces_of_a_fresh_one() {
    let settings = IntegratorSettings {
        skin: 1.0,
        ..IntegratorSettings::default()
    };
    for scene in [
        relaxed(small_pair(), 500),
        cylindrical_aggregate(4.0, 12.0, 3),
    ] {
        let mut sim = Simulation::new(scene, ModelParameters::default(), settings, 9, 0);
        sim.run(2200, &never, 100).unwrap();
        let builds = sim.neighbour_builds();
        for _ in 0..12 {
            sim.run(5, &never, 100).unwrap();
            let (running, running_energy) = sim.forces();
            let mut fresh = Simulation::new(
                sim.state().clone(),
                ModelParameters::default(),
                settings,
                9,
                sim.step,
            );
            let (exact, exact_energy) = fresh.forces();
            assert_eq!(running, exact, "step {}", sim.step);
            assert_eq!(running_energy, exact_energy, "step {}", sim.step);
        }
        assert!(sim.neighbour_builds() - builds <= 2, "the list was kept");
    }
}

#[test]
fn periodic_cylinder_is_deterministic_and_stays_in_the_box() {
    let state = cylindrical_aggregate(4.0, 12.0, 3);
    let one = run_on(1, state.clone(), 300);
    let two = run_on(2, state, 300);
    assert_eq!(one, two);
    let l = one.bounds.lengths[2];
    assert!(one.z.iter().all(|&z| (0.0..l).contains(&z)));
}

#[test]
fn overlapping_particles_start_without_exploding() {
    let mut state = spherical_aggregate(30, 4);
    // Two CPs of one cell 1e-3 apart, and a CP of another cell on top of them.
    state.x[1] = state.x[0] + 1e-3;
    state.y[1] = state.y[0];
    state.z[1] = state.z[0];
    state.x[15] = state.x[0];
    state.y[15] = state.y[0];
    state.z[15] = state.z[0] + 1e-4;
    let mut sim = Simulation::new(
        state,
        ModelParameters::default(),
        IntegratorSettings::default(),
        1,
        0,
    );
    sim.run(5000, &never, 100).unwrap();
    assert!(
        sim.state()
            .x
            .iter()
            .chain(&sim.state().y)
            .chain(&sim.state().z)
            .all(|v| v.is_finite())
    );
    let d = ((sim.state().x[1] - sim.state().x[0]).powi(2)
        + (sim.state().y[1] - sim.state().y[0]).powi(2))
    .sqrt();
    assert!(d > 0.5, "overlap not resolved: {d}");
}

#[test]
fn a_blow_up_names_step_particle_and_cause() {
    let mut state = spherical_aggregate(10, 4);
    state.x[3] = state.x[2] + 0.05;
    state.y[3] = state.y[2];
    state.z[3] = state.z[2];
    let settings = IntegratorSettings {
        startup_steps: 0,
        ..IntegratorSettings::default()
    };
    let mut sim = Simulation::new(state, ModelParameters::default(), settings, 1, 0);
    match sim.run(10, &never, 1) {
        Err(RunError::BlowUp {
            step,
            particle,
            cause,
        }) => {
            assert_eq!(step, 0);
            assert!(particle == 2 || particle == 3, "particle {particle}");
            assert!(cause.contains("sigma"), "{cause}");
        }
        other => panic!("expected a blow-up, got {other:?}"),
    }
}

/// During start-up the displacement cap hides runaway forces, but not a non-finite one: a NaN
/// position fails the run at that step instead of spreading through the aggregate.
#[test]
fn a_non_finite_force_during_start_up_fails_at_once() {
    let mut state = spherical_aggregate(10, 4);
    state.x[37] = f64::NAN;
    let mut sim = Simulation::new(
        state,
        ModelParameters::default(),
        IntegratorSettings::default(),
        1,
        0,
    );
    assert!(sim.settings.startup_steps > 10);
    match sim.run(10, &never, 1) {
        Err(RunError::BlowUp {
            step,
            particle,
            cause,
        }) => {
            assert_eq!(step, 0);
            assert_eq!(particle / 10, 3, "particle {particle} is not in cell 3");
            assert!(cause.contains("non-finite"), "{cause}");
        }
        other => panic!("expected a blow-up, got {other:?}"),
    }
}

#[test]
fn cancellation_stops_the_run() {
    let mut sim = Simulation::new(
        spherical_aggregate(10, 1),
        ModelParameters::default(),
        IntegratorSettings::default(),
        1,
        0,
    );
    let yes = || true;
    assert!(matches!(
        sim.run(100, &yes, 10),
        Err(RunError::Cancelled { step: 0 })
    ));
}

/// The vector kernel (AVX-512 or AVX2 where the CPU has it, on all threads) and the portable
/// kernel give the same bits, in both precisions.
#[test]
fn vector_and_portable_kernels_agree_bitwise() {
    use cpd::forces::{ForceField, Precision};
    use cpd::neighbor::VerletList;
    use cpd::potential::Potentials;
    let state = relaxed(small_pair(), 2000);
    let params = ModelParameters::default();
    let pot = Potentials::new(&params);
    let mut list = VerletList::new(params.cutoff_inter, 0.4);
    list.build(&state);
    for precision in [Precision::Double, Precision::Single] {
        let (mut fast, mut portable) = (ForceField::default(), ForceField::default());
        let e_fast = fast.compute_with(&state, &list, &pot, precision);
        let e_portable = portable.compute_portable(&state, &list, &pot, precision);
        assert_eq!(e_fast, e_portable, "{precision:?}");
        assert_eq!(
            (fast.fx, fast.fy, fast.fz),
            (portable.fx, portable.fy, portable.fz),
            "{precision:?}"
        );
    }
}

/// The half list and its fixed-point sums give every pair once, on both sides: the forces and
/// energies equal a direct double-precision sum over all pairs (minimum image on periodic axes),
/// in an open pair of aggregates and in periodic cylinders (the short one has two bins along its
/// axis, where the stencil must not visit a bin twice).
#[test]
fn forces_equal_a_direct_sum_over_all_pairs() {
    use cpd::forces::{ForceField, Precision};
    use cpd::neighbor::VerletList;
    use cpd::potential::Potentials;
    let params = ModelParameters::default();
    let pot = Potentials::new(&params);
    let scenes = [
        relaxed(small_pair(), 1000),
        relaxed(cylindrical_aggregate(3.0, 8.0, 4), 1000),
        relaxed(cylindrical_aggregate(3.0, 4.0, 4), 1000),
    ];
    for state in &scenes {
        let n = state.len();
        let mut direct = vec![[0.0f64; 3]; n];
        let (mut e_inter, mut e_intra) = (0.0, 0.0);
        for i in 0..n {
            for j in i + 1..n {
                let d: [f64; 3] = std::array::from_fn(|a| {
                    state
                        .bounds
                        .wrap_delta(a, state.position(i)[a] - state.position(j)[a])
                });
                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                let term = if i / 10 == j / 10 {
                    let t = pot.intra(r2);
                    e_intra += t.energy;
                    t
                } else if r2 < pot.cutoff_inter_sq {
                    let t = pot.inter(r2);
                    e_inter += t.energy;
                    t
                } else {
                    continue;
                };
                for a in 0..3 {
                    direct[i][a] += term.force_over_r * d[a];
                    direct[j][a] -= term.force_over_r * d[a];
                }
            }
        }
        let largest = direct.iter().flatten().fold(0.0f64, |m, f| m.max(f.abs()));
        for (precision, tolerance) in [(Precision::Double, 1e-10), (Precision::Single, 1e-4)] {
            let mut list = VerletList::new(params.cutoff_inter, 0.4);
            list.build(state);
            let mut field = ForceField::default();
            let e = field.compute_with(state, &list, &pot, precision);
            for (i, f) in direct.iter().enumerate() {
                let ours = [field.fx[i], field.fy[i], field.fz[i]];
                for a in 0..3 {
                    assert!(
                        (ours[a] - f[a]).abs() <= tolerance * largest,
                        "{precision:?} particle {i} axis {a}: {} against {}",
                        ours[a],
                        f[a]
                    );
                }
            }
            assert!((e.intercellular - e_inter).abs() <= tolerance * e_inter.abs());
            assert!((e.intracellular - e_intra).abs() <= tolerance * e_intra.abs());
        }
    }
}
