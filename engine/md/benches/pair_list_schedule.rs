//! The Verlet-buffer pair-list schedule: speed against the error of the pairs it misses, on the
//! TIP3P water box (3,471 atoms) or, with `--fs`, the FS bilayer (37,001 atoms):
//! `cargo bench -p md --bench pair_list_schedule [-- --fs] [--ps 2] [--probe-every 5]`.
//!
//! Forces at md.run's defaults ([`ForceSettings::thesis`], mixed precision). From one state (the
//! structure, Maxwell–Boltzmann velocities at 303 K, 0.4 ps of Langevin at 2 fs with the exact
//! list) every list runs `--ps` ps (default 2) of NVE at 2 fs with rigid water and H-bond
//! constraints: the exact list (rebuilt once an atom has moved half of the 0.1 nm buffer) and
//! GROMACS's schedule ([`ListSchedule::choose`]) at tolerances 0.05, 0.005 (GROMACS's default)
//! and 0.0005 kJ/mol/ps per atom. It prints per list:
//! - the schedule (outer list every N steps to radius r, pruned every P steps to r_inner) and the
//!   estimate's drift (outer + inner, as the two lists' errors add);
//! - ns/day over the steps alone;
//! - the pairs within the cutoff that the list lacked at every `--probe-every`-th step (default
//!   5): their mean count, and their energy per atom (mean and largest |E|): what the estimate
//!   bounds, E at the end of a list's life over the life in ps;
//! - the NVE energy drift (slope of the total energy, sampled every 20 fs) per atom, beside the
//!   exact list's, which has the integrator's and the mixed precision's drift alone.

use std::time::{Duration, Instant};

use md::constraints::Constraints;
use md::evaluator::{ForceEvaluator, ForceSettings};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::integrator::{Dynamics, DynamicsState, EnergyDrift, IntegratorSettings, Thermostat};
use md::pdb::PdbStructure;
use md::velocities::maxwell_boltzmann;
use md::verlet_buffer::{ListSchedule, ROW_LIST};

const DT_PS: f64 = 0.002;
const SAMPLE_STEPS: u64 = 10;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str, default: f64| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .map_or(default, |v| v.parse().expect("a number"))
    };
    let ps = value("--ps", 2.0);
    let probe_every = value("--probe-every", 5.0) as u64;
    let fs = args.iter().any(|a| a == "--fs");
    let (name, text) = if fs {
        ("FS bilayer", md::structures::FS_BILAYER_PDB)
    } else {
        ("water box", md::structures::WATER_BOX_PDB)
    };
    let pdb = PdbStructure::parse(text).unwrap();
    let options = BuildOptions {
        constrain_bonds_to_hydrogen: true,
        ..BuildOptions::default()
    };
    let system = build_system(&pdb, &ForceField::charmm36_dmpc_tip3p(), &options).unwrap();
    let settings = ForceSettings::thesis(system.box_nm);
    let positions = pdb.positions_nm();
    let constraints = || Constraints::new(&system, 1e-10).unwrap();
    let velocities =
        maxwell_boltzmann(&system.masses_amu, &positions, &constraints(), 303.0, 4).unwrap();
    let langevin = IntegratorSettings {
        dt_ps: DT_PS,
        thermostat: Thermostat::Langevin {
            temperature_k: 303.0,
            friction_per_ps: 5.0,
        },
        short_range_every: 1,
        long_range_every: 1,
        remove_com_every: 100,
        seed: 21,
    };
    let mut warm = Dynamics::start(
        ForceEvaluator::new(system.clone(), settings).unwrap(),
        constraints(),
        langevin,
        DynamicsState {
            step: 0,
            positions_nm: positions,
            velocities_nm_per_ps: velocities,
        },
    )
    .unwrap();
    for _ in 0..200 {
        warm.step().unwrap();
    }
    let start = DynamicsState {
        step: 0,
        ..warm.state.clone()
    };
    drop(warm);
    let n = system.n_atoms() as f64;
    let steps = (ps / DT_PS).round() as u64;
    println!(
        "{name}, {} atoms; {} threads; {ps} ps of NVE at 2 fs per list from 0.4 ps of Langevin at 303 K; missed pairs probed every {probe_every} steps",
        system.n_atoms(),
        rayon::current_num_threads()
    );
    println!(
        "| list | schedule | estimated drift kJ/mol/ps/atom | ns/day | missed pairs per probe | missed |E| per atom, mean / max kJ/mol | NVE drift kJ/mol/ps/atom |"
    );
    println!("|---|---|---|---|---|---|---|");
    let nve = IntegratorSettings {
        thermostat: Thermostat::None,
        remove_com_every: 0,
        ..langevin
    };
    for tolerance in [None, Some(0.05), Some(0.005), Some(0.0005)] {
        let mut evaluator = ForceEvaluator::new(system.clone(), settings).unwrap();
        let schedule = tolerance.map(|tolerance| {
            let model = evaluator.buffer_model(&start.positions_nm, 303.0, DT_PS);
            ListSchedule::choose(&model, tolerance, 1, ROW_LIST)
        });
        if let Some(schedule) = schedule {
            evaluator.set_pair_list_schedule(schedule).unwrap();
        }
        let mut d = Dynamics::start(evaluator, constraints(), nve, start.clone()).unwrap();
        let (mut stepping, mut samples) = (Duration::ZERO, Vec::new());
        let (mut probes, mut missed_pairs, mut missed_sum, mut missed_max) = (0, 0, 0.0, 0.0f64);
        for _ in 0..steps {
            let t0 = Instant::now();
            d.step().unwrap();
            stepping += t0.elapsed();
            let step = d.state.step;
            if step.is_multiple_of(SAMPLE_STEPS) {
                let o = d.thermodynamic_state();
                samples.push((o.time_ps, o.potential_kj + o.kinetic_kj));
            }
            if step.is_multiple_of(probe_every) {
                let (count, energy) = d
                    .evaluator
                    .missed_pairs(&d.state.positions_nm)
                    .unwrap()
                    .unwrap();
                probes += 1;
                missed_pairs += count;
                missed_sum += energy.abs() / n;
                missed_max = missed_max.max(energy.abs() / n);
            }
        }
        let drift = EnergyDrift::fit(&samples);
        let ns_per_day = steps as f64 * DT_PS * 1e-3 / stepping.as_secs_f64() * 86_400.0;
        let (label, described, estimate) = match (tolerance, schedule) {
            (Some(t), Some(s)) => (
                format!("tolerance {t}"),
                format!(
                    "every {} steps to {:.3} nm, pruned every {} to {:.3} nm",
                    s.outer_every_steps, s.outer_radius_nm, s.prune_every_steps, s.inner_radius_nm
                ),
                format!(
                    "{:.2e}",
                    s.outer_drift + if s.prunes() { s.inner_drift } else { 0.0 }
                ),
            ),
            _ => (
                "exact".to_string(),
                format!(
                    "rebuilt at half the 0.1 nm buffer ({} builds)",
                    d.evaluator.pair_list_builds()
                ),
                "0".to_string(),
            ),
        };
        println!(
            "| {label} | {described} | {estimate} | {ns_per_day:.2} | {:.2} | {:.2e} / {missed_max:.2e} | {:+.2e} |",
            missed_pairs as f64 / probes as f64,
            missed_sum / probes as f64,
            drift.slope_kj_per_mol_ps / n,
        );
    }
}
