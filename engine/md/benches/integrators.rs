//! Time step and MTS scheme: speed against energy conservation on the TIP3P water box (3,471
//! atoms, 1,157 rigid waters by SETTLE):
//! `cargo bench -p md --bench integrators [-- --ps 3]`.
//!
//! Forces at md.run's defaults ([`ForceSettings::thesis`]: 12 Å cutoff, LJ switched from 10 Å,
//! 1 Å pair buffer, PME order 4 on a ≤ 1 Å grid at erfc(α r_c) = 1e-6), in double or mixed
//! precision. From one state (the minimised box, Maxwell–Boltzmann velocities at 303 K, 1 ps of
//! Langevin at 2 fs) every scheme runs `--ps` picoseconds (default 3) of NVE and prints:
//! - ns/day: simulated time over the wall time of the steps alone (energy samples excluded);
//! - the energy drift, the slope of the least-squares line through the total energy sampled
//!   every 4 fs ([`EnergyDrift`]), in kJ/mol/ns per degree of freedom;
//! - the RMS fluctuation of the total energy about that line, kJ/mol;
//! - the mean temperature.
//!
//! Velocity Verlet at 0.5 fs is the near-exact reference. Every scheme runs in mixed precision
//! (md.run's default); the thesis scheme runs in double precision too, the only double run,
//! as the double pair sum costs over ten times the mixed one (BENCHMARKS.md). The water box has no bonds to
//! hydrogen outside the rigid waters, so "2 fs with H-bond constraints" is 2 fs with SETTLE here.

use std::time::{Duration, Instant};

use md::constraints::Constraints;
use md::evaluator::Precision::{self, Double, Mixed};
use md::evaluator::{Electrostatics, ForceEvaluator, ForceSettings};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::integrator::{Dynamics, DynamicsState, EnergyDrift, IntegratorSettings, Thermostat};
use md::pdb::PdbStructure;
use md::system::System;
use md::velocities::maxwell_boltzmann;

/// Interval of the energy samples, ps (a multiple of every scheme's longest force interval).
const SAMPLE_PS: f64 = 0.004;

struct Scheme {
    name: &'static str,
    dt_fs: f64,
    short_range_every: u64,
    long_range_every: u64,
    precision: Precision,
}

fn dynamics(
    system: &System,
    settings: ForceSettings,
    integrator: IntegratorSettings,
    state: DynamicsState,
) -> Dynamics {
    let constraints = Constraints::new(system, 1e-10).unwrap();
    let evaluator = ForceEvaluator::new(system.clone(), settings).unwrap();
    Dynamics::start(evaluator, constraints, integrator, state).unwrap()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let ps: f64 = args
        .iter()
        .position(|a| a == "--ps")
        .and_then(|i| args.get(i + 1))
        .map_or(3.0, |v| v.parse().expect("--ps takes picoseconds"));
    let pdb = PdbStructure::parse(md::structures::WATER_BOX_PDB).unwrap();
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    let thesis = ForceSettings::thesis(system.box_nm);
    let with = |precision| ForceSettings {
        precision,
        ..thesis
    };

    let positions = pdb.positions_nm();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let velocities =
        maxwell_boltzmann(&system.masses_amu, &positions, &constraints, 303.0, 4).unwrap();
    let langevin = IntegratorSettings {
        dt_ps: 0.002,
        thermostat: Thermostat::Langevin {
            temperature_k: 303.0,
            friction_per_ps: 5.0,
        },
        short_range_every: 1,
        long_range_every: 1,
        remove_com_every: 100,
        seed: 21,
    };
    let start = DynamicsState {
        step: 0,
        positions_nm: positions,
        velocities_nm_per_ps: velocities,
    };
    let began = Instant::now();
    let mut equilibration = dynamics(&system, with(Mixed), langevin, start);
    for _ in 0..500 {
        equilibration.step().unwrap();
    }
    let equilibrated = DynamicsState {
        step: 0,
        ..equilibration.state.clone()
    };
    println!(
        "water box, {} atoms, {} degrees of freedom, PME grid {:?}; {} threads; {ps} ps of NVE per scheme from 1 ps of Langevin at 303 K ({:.1} K at its end)",
        system.n_atoms(),
        equilibration.degrees_of_freedom(),
        match thesis.electrostatics {
            Electrostatics::Pme { grid, .. } => grid,
            Electrostatics::None => [0; 3],
        },
        rayon::current_num_threads(),
        equilibration.thermodynamic_state().temperature_k,
    );
    drop(equilibration);

    let verlet = |name, dt_fs, precision| Scheme {
        name,
        dt_fs,
        short_range_every: 1,
        long_range_every: 1,
        precision,
    };
    let mts = |precision| Scheme {
        name: "1 fs, LJ + real space every 2 fs, PME every 4 fs (thesis)",
        dt_fs: 1.0,
        short_range_every: 2,
        long_range_every: 4,
        precision,
    };
    let schemes = [
        verlet("velocity Verlet 0.5 fs (reference)", 0.5, Mixed),
        verlet("velocity Verlet 1 fs", 1.0, Mixed),
        verlet("velocity Verlet 2 fs", 2.0, Mixed),
        mts(Mixed),
        mts(Double),
    ];
    println!(
        "| scheme | precision | ns/day | drift kJ/mol/ns per DOF | RMS fluctuation kJ/mol | mean T K |"
    );
    println!("|---|---|---|---|---|---|");
    for scheme in &schemes {
        let dt_ps = scheme.dt_fs * 1e-3;
        let integrator = IntegratorSettings {
            dt_ps,
            thermostat: Thermostat::None,
            short_range_every: scheme.short_range_every,
            long_range_every: scheme.long_range_every,
            remove_com_every: 0,
            seed: 7,
        };
        let mut d = dynamics(
            &system,
            with(scheme.precision),
            integrator,
            equilibrated.clone(),
        );
        let steps = (ps / dt_ps).round() as u64;
        let sample_every = (SAMPLE_PS / dt_ps).round() as u64;
        let mut samples = Vec::new();
        let mut temperature = 0.0;
        let mut stepping = Duration::ZERO;
        for _ in 0..steps {
            let t0 = Instant::now();
            d.step().unwrap();
            stepping += t0.elapsed();
            if d.state.step.is_multiple_of(sample_every) {
                let o = d.thermodynamic_state();
                samples.push((o.time_ps, o.potential_kj + o.kinetic_kj));
                temperature += o.temperature_k;
            }
        }
        let drift = EnergyDrift::fit(&samples);
        let ns_per_day = steps as f64 * dt_ps * 1e-3 / stepping.as_secs_f64() * 86_400.0;
        println!(
            "| {} | {} | {ns_per_day:.2} | {:+.4} | {:.3} | {:.1} |",
            scheme.name,
            format!("{:?}", scheme.precision).to_lowercase(),
            drift.per_ns_per_dof(d.degrees_of_freedom()),
            drift.rms_kj_per_mol,
            temperature / samples.len() as f64,
        );
    }
    println!(
        "whole bench: {:.0} s of wall time",
        began.elapsed().as_secs_f64()
    );
}
