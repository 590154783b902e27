//! NPT of the TIP3P water box (1,157 waters) at the thesis's nonbonded settings (12 Å cutoff,
//! switch from 10 Å, PME at 1 Å, order 4) under the isotropic Monte Carlo barostat at 1 bar and
//! 303 K, 2 fs steps with rigid water: the density and the isothermal compressibility
//! κ_T = ⟨δV²⟩ / (k_B T ⟨V⟩) from the volume's fluctuation, over the second half of the run
//! (BENCHMARKS.md).
//!
//! `cargo run --release -p md --example npt_water_box -- 200` (the simulated ps).

use md::barostat::{BarostatSettings, PressureCoupling};
use md::constraints::Constraints;
use md::evaluator::{ForceEvaluator, ForceSettings};
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::integrator::{BAR_PER_KJ_MOL_NM3, Dynamics, DynamicsState, IntegratorSettings, Thermostat};
use md::pdb::PdbStructure;
use md::units::BOLTZMANN_KJ_PER_MOL_K;
use md::velocities::maxwell_boltzmann;

/// g/cm³ per amu/nm³.
const G_CM3_PER_AMU_NM3: f64 = 1.660_539_066_60e-3;

fn main() {
    let duration_ps: f64 = std::env::args()
        .nth(1)
        .map_or(100.0, |a| a.parse().expect("the simulated ps"));
    let temperature_k = 303.0;
    let pdb = PdbStructure::parse(md::structures::WATER_BOX_PDB).unwrap();
    let system = build_system(
        &pdb,
        &ForceField::charmm36_dmpc_tip3p(),
        &BuildOptions::default(),
    )
    .unwrap();
    let positions = pdb.positions_nm();
    let mass_amu: f64 = system.masses_amu.iter().sum();
    let constraints = Constraints::new(&system, 1e-10).unwrap();
    let velocities = maxwell_boltzmann(
        &system.masses_amu,
        &positions,
        &constraints,
        temperature_k,
        1,
    )
    .unwrap();
    let settings = IntegratorSettings {
        dt_ps: 0.002,
        thermostat: Thermostat::Langevin {
            temperature_k,
            friction_per_ps: 5.0,
        },
        short_range_every: 1,
        long_range_every: 1,
        remove_com_every: 100,
        seed: 1,
    };
    let evaluator =
        ForceEvaluator::new(system.clone(), ForceSettings::thesis(system.box_nm)).unwrap();
    let state = DynamicsState {
        step: 0,
        positions_nm: positions,
        velocities_nm_per_ps: velocities,
    };
    let barostat = BarostatSettings {
        pressure_bar: 1.0,
        coupling: PressureCoupling::Isotropic,
        interval_steps: 25,
        surface_tension_bar_nm: 0.0,
    };
    let mut d = Dynamics::start(evaluator, constraints, settings, state)
        .unwrap()
        .with_barostat(barostat, None)
        .unwrap();
    let steps = (duration_ps / settings.dt_ps).round() as u64;
    let started = std::time::Instant::now();
    let mut volumes = Vec::new();
    while d.state.step < steps {
        d.step().unwrap();
        if d.state.step.is_multiple_of(25) {
            let [x, y, z] = d.box_nm();
            volumes.push(x * y * z);
        }
        if d.state.step.is_multiple_of(5000) {
            let v = volumes.last().unwrap();
            eprintln!(
                "{:.0} ps: V {v:.4} nm³, density {:.4} g/cm³, T {:.1} K",
                d.state.step as f64 * settings.dt_ps,
                mass_amu / v * G_CM3_PER_AMU_NM3,
                d.thermodynamic_state().temperature_k
            );
        }
    }
    let tail = &volumes[volumes.len() / 2..];
    let n = tail.len() as f64;
    let mean = tail.iter().sum::<f64>() / n;
    let variance = tail.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    // Block averages of the density over 5 blocks of the second half.
    let blocks: Vec<f64> = tail
        .chunks(tail.len() / 5)
        .take(5)
        .map(|b| mass_amu / (b.iter().sum::<f64>() / b.len() as f64) * G_CM3_PER_AMU_NM3)
        .collect();
    let block_mean = blocks.iter().sum::<f64>() / 5.0;
    let block_error = (blocks.iter().map(|b| (b - block_mean).powi(2)).sum::<f64>() / 20.0).sqrt();
    let kt_bar_nm3 = BOLTZMANN_KJ_PER_MOL_K * temperature_k * BAR_PER_KJ_MOL_NM3;
    let state = &d.barostat().unwrap().state;
    println!(
        "{duration_ps} ps NPT (1 bar, {temperature_k} K) in {:.0} s: second half {} volumes, \
         density {:.4} ± {block_error:.4} g/cm³ (5 blocks), κ_T {:.2e} /bar, \
         acceptance {:.2}, ΔV_max {:.3} nm³",
        started.elapsed().as_secs_f64(),
        tail.len(),
        mass_amu / mean * G_CM3_PER_AMU_NM3,
        variance / (kt_bar_nm3 * mean),
        state.accepted[0] as f64 / state.attempted[0] as f64,
        state.volume_step_nm3[0]
    );
}
