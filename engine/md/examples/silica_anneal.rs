//! A silica annealing with the structural checks, and the time of one force evaluation of the
//! SP slab's 6,600 atoms (2,200 Si, 4,400 O at 2.2 g/cm³) at the 5.5 Å cutoff.
//!
//! ```sh
//! cargo run -p md --example silica_anneal -- [lateral_nm] [height_nm] [pore_grid_radius_nm] [time_scale]
//! ```
//!
//! Defaults: 2.2 × 2.2 × 2.2 nm, a pore grid of radius 0.2 nm, the thesis schedule scaled by 0.1
//! (2 + 2 + 5 + 5 ps); `time_scale` 1 is the thesis's 140 ps. The annealed box is then cleaved
//! to a slab of half its SiO₂ ([`md::silica_slab`]). `timing` as the only argument
//! times the 6,600-atom evaluation instead (`timing N_Si`: N_Si SiO₂ in 2.2 nm laterally).
//! `lammps-bench DATA STEPS` places 2,200 SiO₂ at 2.2 g/cm³ in 6.2 × 6.2 nm laterally (no pore),
//! writes the configuration and its initial velocities to DATA as a LAMMPS data file (metal
//! units, atom_style charge), prints its step-0 energies, the time of each term and the Coulomb
//! energy on finer PME grids, and times STEPS steps of the 7000 K Langevin melt on it
//! (`bench/md/anneal_lammps.py` drives it beside LAMMPS).

use std::time::Instant;

use md::annealing::{
    AnnealingPore, AnnealingSettings, DEFAULT_PORE_GRID_SPACING_NM, MinimumSeparations,
    SilicaAnnealing, SilicaPlacement, THESIS_SILICA_DENSITY_G_PER_CM3, silicon_count_for_density,
};
use md::annealing_forces::{AnnealingEvaluation, AnnealingForces, AnnealingTerm, EwaldSettings};
use md::buckingham::{BksSpecies, KJ_PER_MOL_PER_EV, OXYGEN_MASS_AMU, SILICON_MASS_AMU};
use md::nonbonded::Precision;
use md::pme::grid_for_spacing;
use md::silica_checks::G_PER_CM3_PER_AMU_PER_NM3;
use md::silica_slab::{cleave_slab, slab_surfaces};
use md::temperature_schedule::{THESIS_SILICA_ANNEALING, TemperatureStage};

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("timing") {
        let n_silicon = args
            .get(1)
            .map_or(Ok(2200), |a| a.parse().map_err(|e| format!("{e}")))?;
        return time_one_evaluation(n_silicon);
    }
    if args.first().map(String::as_str) == Some("lammps-bench") {
        let data = args
            .get(1)
            .ok_or("lammps-bench DATA STEPS: the data file to write")?;
        let steps = args
            .get(2)
            .map_or(Ok(300), |a| a.parse().map_err(|e| format!("{e}")))?;
        return lammps_bench(std::path::Path::new(data), steps);
    }
    let number = |i: usize, default: f64| -> Result<f64, String> {
        args.get(i).map_or(Ok(default), |a| {
            a.parse().map_err(|e| format!("argument {a}: {e}"))
        })
    };
    let lateral = number(0, 2.2)?;
    let height = number(1, 2.2)?;
    let grid_radius = number(2, 0.2)?;
    let time_scale = number(3, 0.1)?;
    let mut annealing = SilicaAnnealing::thesis(1, grid_radius);
    annealing.box_nm = [lateral, lateral, height];
    let pore = annealing.pore.expect("the thesis scene has a pore");
    annealing.n_silicon = silicon_count_for_density(
        annealing.box_nm,
        THESIS_SILICA_DENSITY_G_PER_CM3,
        pore.excluded_cylinder(annealing.box_nm).radius_nm,
    );
    annealing.stages = THESIS_SILICA_ANNEALING
        .iter()
        .map(|s| TemperatureStage {
            temperature_k: s.temperature_k,
            duration_ps: s.duration_ps * time_scale,
        })
        .collect();
    println!(
        "{} Si + {} O in {:?} nm, pore grid radius {grid_radius} nm, {:.1} ps",
        annealing.n_silicon,
        2 * annealing.n_silicon,
        annealing.box_nm,
        annealing.stages.iter().map(|s| s.duration_ps).sum::<f64>()
    );
    let started = Instant::now();
    let result = annealing
        .run(&mut |p| {
            if p.step.is_multiple_of(1000) {
                eprintln!(
                    "step {}/{}: T = {:.0} K (target {:.0}), U = {:.1} kJ/mol",
                    p.step,
                    p.total_steps,
                    p.kinetic_temperature_k,
                    p.target_temperature_k,
                    p.potential_kj_mol
                );
            }
            Ok(())
        })
        .map_err(|stop| format!("{stop:?}"))?;
    let seconds = started.elapsed().as_secs_f64();
    println!(
        "{} steps in {seconds:.1} s ({:.2} ms/step)",
        result.steps,
        1e3 * seconds / result.steps as f64
    );
    for stage in &result.stages {
        println!(
            "stage {:.0} K: mean T {:.0} K, mean U {:.1} kJ/mol",
            stage.stage.temperature_k,
            stage.mean_kinetic_temperature_k,
            stage.mean_potential_kj_mol
        );
    }
    let c = &result.checks;
    println!("density over the box: {:.3} g/cm³", c.box_density_g_per_cm3);
    println!(
        "density outside the pore: {:.3} g/cm³",
        c.density_outside_pore_g_per_cm3
    );
    println!(
        "Si–O first peak: {:.3} Å",
        10.0 * c.silicon_oxygen_first_peak_nm
    );
    println!(
        "g_SiO at 2.35 Å: {:.3}, at 2.0 Å: {:.3}",
        c.silicon_oxygen_rdf.at(0.235),
        c.silicon_oxygen_rdf.at(0.2)
    );
    println!(
        "fourfold Si: {:.3}, mean coordination {:.3}",
        c.fraction_fourfold_silicon, c.mean_silicon_coordination
    );
    println!(
        "O–Si–O: mean {:.1}°, most probable {:.1}° ({} angles)",
        c.o_si_o.mean_deg, c.o_si_o.most_probable_deg, c.o_si_o.count
    );
    println!(
        "Si–O–Si: mean {:.1}°, most probable {:.1}° ({} angles)",
        c.si_o_si.mean_deg, c.si_o_si.most_probable_deg, c.si_o_si.count
    );
    if let Some(r) = c.pore_free_radius_nm {
        println!("pore free radius: {:.2} Å", 10.0 * r);
    }
    let n_slab = annealing.n_silicon / 2;
    let slab = cleave_slab(&result, n_slab, 3.0)?;
    let surfaces = slab_surfaces(&slab.positions_nm, slab.box_nm);
    let fourfold = (0..n_slab)
        .filter(|&i| slab.structure.atoms[i].residue_name == "SI4")
        .count();
    println!(
        "slab of {n_slab} SiO₂: {} Si–O bonds within 2 Å, {fourfold} Si with four; thickness \
         {:.2} Å, roughness {:.2} Å (top) {:.2} Å (bottom)",
        slab.structure.bonds.len(),
        10.0 * surfaces.thickness_nm,
        10.0 * surfaces.top_roughness_nm,
        10.0 * surfaces.bottom_roughness_nm,
    );
    Ok(())
}

/// 2,200 Si + 4,400 O placed at 2.2 g/cm³ in 62 × 62 Å laterally, with the default pore: the
/// time of each term and of the whole evaluation, the best of five.
fn time_one_evaluation(n_silicon: usize) -> Result<(), String> {
    let lateral = if n_silicon >= 2200 { 6.2 } else { 2.2 };
    let pore = AnnealingPore {
        grid_radius_nm: if n_silicon >= 2200 { 0.6 } else { 0.2 },
        grid_spacing_nm: DEFAULT_PORE_GRID_SPACING_NM,
    };
    let excluded = pore.excluded_cylinder([lateral, lateral, 1.0]).radius_nm;
    // The height that holds 2,200 SiO₂ at 2.2 g/cm³ outside the excluded cylinder.
    let per_nm = silicon_count_for_density([lateral, lateral, 1.0], 2.2, excluded) as f64;
    let height = (n_silicon as f64 / per_nm / DEFAULT_PORE_GRID_SPACING_NM).round()
        * DEFAULT_PORE_GRID_SPACING_NM;
    let box_nm = [lateral, lateral, height];
    let (species, positions) = SilicaPlacement {
        n_silicon,
        box_nm,
        separations: MinimumSeparations::DEFAULT,
        pore: Some(pore.excluded_cylinder(box_nm)),
        seed: 1,
    }
    .place()?;
    let grid = pore.grid(box_nm, species.len())?;
    let mut forces = AnnealingForces::new(
        species.clone(),
        box_nm,
        EwaldSettings::annealing(),
        Some(grid),
    )?;
    println!(
        "{} atoms in {:.2} × {:.2} × {:.2} nm, {} threads",
        positions.len(),
        box_nm[0],
        box_nm[1],
        box_nm[2],
        rayon::current_num_threads()
    );
    let mut out = AnnealingEvaluation::new(positions.len());
    let best_of_five = |run: &mut dyn FnMut()| {
        (0..5)
            .map(|_| {
                let t = Instant::now();
                run();
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    for term in AnnealingTerm::ALL {
        let mut term_forces = vec![[0.0; 3]; positions.len()];
        let seconds = best_of_five(&mut || {
            forces
                .compute_term(term, &positions, &mut term_forces, &mut [[0.0; 3]; 3])
                .expect("finite positions");
        });
        println!("{}: {:.1} ms", term.name(), 1e3 * seconds);
    }
    let seconds = best_of_five(&mut || forces.evaluate(&positions, &mut out).expect("finite"));
    println!("whole evaluation: {:.1} ms", 1e3 * seconds);
    let mixed = EwaldSettings {
        precision: Precision::Mixed,
        ..EwaldSettings::annealing()
    };
    let mut mixed_forces = AnnealingForces::new(species.clone(), box_nm, mixed, None)?;
    let mut coulomb_forces = vec![[0.0; 3]; positions.len()];
    let seconds = best_of_five(&mut || {
        mixed_forces
            .compute_term(
                AnnealingTerm::Coulomb,
                &positions,
                &mut coulomb_forces,
                &mut [[0.0; 3]; 3],
            )
            .expect("finite positions");
    });
    println!(
        "bks_coulomb, real space in mixed precision: {:.1} ms",
        1e3 * seconds
    );
    Ok(())
}

/// `lammps-bench`: 2,200 SiO₂ at 2.2 g/cm³ in 6.2 × 6.2 nm laterally without a pore (the pore
/// grid has no LAMMPS counterpart here), the configuration and the Maxwell–Boltzmann velocities
/// of step 0 written to `data` (Å, Å/ps, e), then `steps` steps of Langevin NVT at 7000 K (1 fs,
/// 5 ps⁻¹, the pair lists rebuilt every 10 steps as `silica.anneal` does) timed on the current
/// rayon pool. Prints `BENCH` lines for bench/md/anneal_lammps.py.
fn lammps_bench(data: &std::path::Path, steps: u64) -> Result<(), String> {
    let n_silicon = 2200;
    let lateral = 6.2;
    let unit_mass = SILICON_MASS_AMU + 2.0 * OXYGEN_MASS_AMU;
    let volume_nm3 =
        n_silicon as f64 * unit_mass * G_PER_CM3_PER_AMU_PER_NM3 / THESIS_SILICA_DENSITY_G_PER_CM3;
    let box_nm = [lateral, lateral, volume_nm3 / (lateral * lateral)];
    let temperature_k = 7000.0;
    let annealing = SilicaAnnealing {
        box_nm,
        n_silicon,
        separations: MinimumSeparations::DEFAULT,
        pore: None,
        stages: vec![TemperatureStage {
            temperature_k,
            duration_ps: steps as f64 * 0.001,
        }],
        settings: AnnealingSettings {
            progress_every_steps: 10,
            ..AnnealingSettings::thesis(1)
        },
        ewald: EwaldSettings::annealing(),
    };
    let mut run = annealing.start()?;
    let n = run.positions_nm.len();
    let ewald = annealing.ewald;
    let grid = grid_for_spacing(box_nm, ewald.grid_spacing_nm);
    println!(
        "BENCH system atoms {n} silicon {n_silicon} box_angstrom {:.10} {:.10} {:.10} threads {}",
        10.0 * box_nm[0],
        10.0 * box_nm[1],
        10.0 * box_nm[2],
        rayon::current_num_threads()
    );
    println!(
        "BENCH ewald alpha_per_angstrom {:.10} grid {} {} {} order {} tolerance {:e} \
         buffer_angstrom {}",
        run.forces.ewald_alpha_per_nm() / 10.0,
        grid[0],
        grid[1],
        grid[2],
        ewald.order,
        ewald.ewald_tolerance,
        10.0 * ewald.pair_buffer_nm
    );
    let e0 = run.energies();
    println!(
        "BENCH step0 buckingham_ev {:.10} coulomb_ev {:.10} pore_ev {:.10} kinetic_k {:.3}",
        e0.buckingham_kj_mol / KJ_PER_MOL_PER_EV,
        e0.coulomb_kj_mol / KJ_PER_MOL_PER_EV,
        e0.pore_grid_kj_mol / KJ_PER_MOL_PER_EV,
        run.kinetic_temperature_k()
    );
    let mut text = format!(
        "SiO2 at 2.2 g/cm3, cargo run -p md --example silica_anneal -- lammps-bench\n\n\
         {n} atoms\n2 atom types\n\n0 {:.17e} xlo xhi\n0 {:.17e} ylo yhi\n0 {:.17e} zlo zhi\n\n\
         Masses\n\n1 {SILICON_MASS_AMU}\n2 {OXYGEN_MASS_AMU}\n\nAtoms # charge\n\n",
        10.0 * box_nm[0],
        10.0 * box_nm[1],
        10.0 * box_nm[2]
    );
    let positions = run.wrapped_positions_nm();
    for (i, (r, s)) in positions.iter().zip(run.forces.species()).enumerate() {
        let t = match s {
            BksSpecies::Silicon => 1,
            BksSpecies::Oxygen => 2,
        };
        text += &format!(
            "{} {t} {} {:.17e} {:.17e} {:.17e}\n",
            i + 1,
            s.charge_e(),
            10.0 * r[0],
            10.0 * r[1],
            10.0 * r[2]
        );
    }
    text += "\nVelocities\n\n";
    for (i, v) in run.velocities_nm_per_ps.iter().enumerate() {
        text += &format!(
            "{} {:.17e} {:.17e} {:.17e}\n",
            i + 1,
            10.0 * v[0],
            10.0 * v[1],
            10.0 * v[2]
        );
    }
    std::fs::write(data, text).map_err(|e| format!("{}: {e}", data.display()))?;
    // The cost of each term on the configuration of step 0 (best of three), and the Coulomb
    // energy of step 0 on finer PME grids at the same α (what the grid contributes to its error).
    let mut times = Vec::new();
    for term in AnnealingTerm::ALL {
        let mut term_forces = vec![[0.0; 3]; n];
        let seconds = (0..3)
            .map(|_| {
                let t = Instant::now();
                run.forces
                    .compute_term(
                        term,
                        &run.positions_nm,
                        &mut term_forces,
                        &mut [[0.0; 3]; 3],
                    )
                    .expect("finite positions");
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min);
        times.push(format!("{} {:.3}", term.name(), 1e3 * seconds));
    }
    println!("BENCH term_ms {}", times.join(" "));
    for (spacing_nm, order) in [(0.035, 5), (0.035, 6)] {
        let finer = EwaldSettings {
            grid_spacing_nm: spacing_nm,
            order,
            ..ewald
        };
        let mut forces = AnnealingForces::new(run.forces.species().to_vec(), box_nm, finer, None)?;
        let coulomb = forces.compute_term(
            AnnealingTerm::Coulomb,
            &run.positions_nm,
            &mut vec![[0.0; 3]; n],
            &mut [[0.0; 3]; 3],
        )?;
        let g = grid_for_spacing(box_nm, spacing_nm);
        println!(
            "BENCH finer_pme grid {} {} {} order {order} coulomb_ev {:.10}",
            g[0],
            g[1],
            g[2],
            coulomb / KJ_PER_MOL_PER_EV
        );
    }
    let (mut samples, mut sum_t, mut sum_u) = (0u64, 0.0, 0.0);
    let started = Instant::now();
    run.run_schedule(&annealing.stages, &mut |p| {
        samples += 1;
        sum_t += p.kinetic_temperature_k;
        sum_u += p.potential_kj_mol;
        Ok(())
    })
    .map_err(|stop| format!("{stop:?}"))?;
    let seconds = started.elapsed().as_secs_f64();
    let ms_per_step = 1e3 * seconds / steps as f64;
    println!(
        "BENCH run steps {steps} seconds {seconds:.4} ms_per_step {ms_per_step:.4} ns_per_day \
         {:.5}",
        86_400.0 * 1e-6 * steps as f64 / seconds
    );
    let e = run.energies();
    println!(
        "BENCH mean_every_10 kinetic_k {:.2} potential_ev {:.4}\nBENCH last buckingham_ev {:.4} \
         coulomb_ev {:.4} kinetic_k {:.2}",
        sum_t / samples.max(1) as f64,
        sum_u / samples.max(1) as f64 / KJ_PER_MOL_PER_EV,
        e.buckingham_kj_mol / KJ_PER_MOL_PER_EV,
        e.coulomb_kj_mol / KJ_PER_MOL_PER_EV,
        run.kinetic_temperature_k()
    );
    Ok(())
}
