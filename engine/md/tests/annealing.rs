//! The silica annealing ([`md::annealing`], [`md::annealing_forces`], [`md::silica_checks`]):
//! the evaluator's terms against the standalone BKS and pore-grid terms and a converged Ewald sum,
//! forces against central differences of the energy, the seeded placement, blow-ups named by
//! step, atom and cause, bitwise reproducibility, and a small anneal (a few hundred atoms, the
//! thesis schedule scaled down) checked for tetrahedral silica.

use md::annealing::{
    Annealing, AnnealingPore, AnnealingSettings, ExcludedCylinder, MinimumSeparations,
    SilicaAnnealing, SilicaPlacement, silicon_count_for_density,
};
use md::annealing_forces::{AnnealingEvaluation, AnnealingForces, AnnealingTerm, EwaldSettings};
use md::buckingham::{BksShortRange, BksSpecies};
use md::ewald;
use md::forcefield::{BuildOptions, ForceField, build_system};
use md::neighbour_list::NeighbourList;
use md::pairlist::minimum_image;
use md::pme::self_energy_kj;
use md::pore_grid::PoreGrid;
use md::run::RunStop;
use md::silica_checks::{SI_O_NEIGHBOUR_CUTOFF_NM, mass_density_g_per_cm3};
use md::silica_slab::{cleave_slab, slab_surfaces};
use md::temperature_schedule::{THESIS_SILICA_ANNEALING, TemperatureStage};
use md::vector::{Vec3, norm, sub};

/// A 1.6 nm cube with a one-column pore grid (radius 0.1 nm at 0.2 nm spacing) on its axis.
const BOX_NM: Vec3 = [1.6, 1.6, 1.6];
const PORE: AnnealingPore = AnnealingPore {
    grid_radius_nm: 0.1,
    grid_spacing_nm: 0.2,
};

/// The atoms placed at 2.2 g/cm³ outside the pore (73 SiO₂), seed 7.
fn placed() -> (Vec<BksSpecies>, Vec<Vec3>) {
    SilicaPlacement {
        n_silicon: silicon_count_for_density(BOX_NM, 2.2, PORE.excluded_cylinder(BOX_NM).radius_nm),
        box_nm: BOX_NM,
        separations: MinimumSeparations::DEFAULT,
        pore: Some(PORE.excluded_cylinder(BOX_NM)),
        seed: 7,
    }
    .place()
    .unwrap()
}

fn grid(n_atoms: usize) -> PoreGrid {
    PORE.grid(BOX_NM, n_atoms).unwrap()
}

fn forces_of(species: Vec<BksSpecies>) -> AnnealingForces {
    let n = species.len();
    AnnealingForces::new(species, BOX_NM, EwaldSettings::annealing(), Some(grid(n))).unwrap()
}

/// Forces and energies after `steps` Langevin steps at 7000 K from the placed atoms: a melt
/// with atoms against the pore grid.
fn melt(steps: u64) -> (AnnealingForces, Vec<Vec3>) {
    let (species, positions) = placed();
    let mut annealing = Annealing::start(
        forces_of(species),
        positions,
        7000.0,
        AnnealingSettings::thesis(3),
    )
    .unwrap();
    for _ in 0..steps {
        annealing.advance(7000.0).unwrap();
    }
    let positions = annealing.positions_nm.clone();
    (annealing.forces, positions)
}

fn max_norm(forces: &[Vec3]) -> f64 {
    forces.iter().map(|&f| norm(f)).fold(0.0, f64::max)
}

#[test]
fn placement_is_seeded_separated_and_keeps_out_of_the_pore() {
    let (species, positions) = placed();
    assert_eq!(species.len(), 3 * 73);
    let n_silicon = species
        .iter()
        .filter(|&&s| s == BksSpecies::Silicon)
        .count();
    assert_eq!(2 * n_silicon, species.len() - n_silicon, "N_O = 2 N_Si");
    assert_eq!(placed().1, positions, "the same seed, the same structure");
    let mut other = SilicaPlacement {
        n_silicon,
        box_nm: BOX_NM,
        separations: MinimumSeparations::DEFAULT,
        pore: Some(PORE.excluded_cylinder(BOX_NM)),
        seed: 8,
    };
    assert_ne!(other.place().unwrap().1, positions);
    let mut tightest = f64::INFINITY;
    for (i, &a) in positions.iter().enumerate() {
        assert!((0..3).all(|k| (0.0..BOX_NM[k]).contains(&a[k])));
        let lateral = norm([a[0] - 0.8, a[1] - 0.8, 0.0]);
        assert!(lateral >= 0.4, "atom {i} at {lateral} nm of the pore axis");
        for (j, &b) in positions[..i].iter().enumerate() {
            let allowed = MinimumSeparations::DEFAULT.of(species[i], species[j]);
            tightest = tightest.min(norm(minimum_image(sub(a, b), BOX_NM)) / allowed);
        }
    }
    assert!(
        tightest >= 1.0,
        "a pair at {tightest} of its minimum separation"
    );
    println!("tightest pair after placement: {tightest:.4} of its minimum separation");
    // Three times the atoms do not fit: a clear error, not a hang.
    other.n_silicon = 3 * n_silicon;
    other.pore = Some(ExcludedCylinder {
        axis_xy_nm: [0.8, 0.8],
        radius_nm: 0.4,
    });
    let error = other.place().unwrap_err();
    assert!(error.contains("no room for atom"), "{error}");
}

/// The evaluator is exactly the standalone Buckingham and pore-grid terms plus PME, and its PME
/// agrees with a converged plain Ewald sum of the BKS charges.
#[test]
fn the_total_is_the_standalone_terms_and_converged_ewald() {
    let (mut forces, positions) = melt(100);
    let species = forces.species().to_vec();
    let n = positions.len();
    let mut total = AnnealingEvaluation::new(n);
    forces.evaluate(&positions, &mut total).unwrap();

    let mut buckingham_forces = vec![[0.0; 3]; n];
    let buckingham = BksShortRange::vollmayr(species.clone()).compute(
        &positions,
        BOX_NM,
        &mut buckingham_forces,
        &mut [[0.0; 3]; 3],
    );
    // The evaluator sums the same pairs from its neighbour list, in the order of the cells at
    // the list's last build: equal up to the order of the additions.
    assert!((total.energies.buckingham_kj_mol - buckingham).abs() <= 1e-12 * buckingham.abs());
    let mut grid_forces = vec![[0.0; 3]; n];
    let pore = grid(n).compute(&positions, BOX_NM, &mut grid_forces, &mut [[0.0; 3]; 3]);
    assert_eq!(total.energies.pore_grid_kj_mol, pore);
    assert!(pore > 0.0, "atoms touch the pore grid");

    // The converged Ewald sum (α = 4 nm⁻¹, real space to 1.2 nm with every image, reciprocal
    // space to exp(−π²m²/α²) < 1e-18), as tests/bks.rs.
    let charges = BksShortRange::vollmayr(species).charges_e();
    let vectors = [
        [BOX_NM[0], 0.0, 0.0],
        [0.0, BOX_NM[1], 0.0],
        [0.0, 0.0, BOX_NM[2]],
    ];
    let alpha = 4.0;
    let mut ewald_forces = vec![[0.0; 3]; n];
    let kmax = ewald::reciprocal_kmax(vectors, alpha, 1e-18);
    let ewald_energy =
        ewald::real_space_sum(BOX_NM, &positions, &charges, alpha, 1.2, &mut ewald_forces)
            + ewald::reciprocal_sum(
                vectors,
                &positions,
                &charges,
                alpha,
                kmax,
                &mut ewald_forces,
            )
            + self_energy_kj(&charges, alpha);
    let coulomb_relative =
        (total.energies.coulomb_kj_mol - ewald_energy).abs() / ewald_energy.abs();
    let mut coulomb_forces = vec![[0.0; 3]; n];
    forces
        .compute_term(
            AnnealingTerm::Coulomb,
            &positions,
            &mut coulomb_forces,
            &mut [[0.0; 3]; 3],
        )
        .unwrap();
    let worst_coulomb = (coulomb_forces.iter().zip(&ewald_forces))
        .map(|(a, b)| norm(sub(*a, *b)))
        .fold(0.0, f64::max)
        / max_norm(&ewald_forces);
    println!(
        "Coulomb (α = {:.3} nm⁻¹) against converged Ewald: energy {coulomb_relative:.1e} \
         relative, largest force error {worst_coulomb:.1e} of the largest force",
        forces.ewald_alpha_per_nm()
    );
    assert!(coulomb_relative < 1e-4 && worst_coulomb < 1e-3);

    let scale = max_norm(&total.forces);
    for i in 0..n {
        let sum: Vec3 = std::array::from_fn(|a| {
            buckingham_forces[i][a] + grid_forces[i][a] + coulomb_forces[i][a]
        });
        assert!(norm(sub(sum, total.forces[i])) <= 1e-12 * scale, "atom {i}");
    }
}

/// F = −∇E for the whole evaluator, by central differences on the atoms the pore grid pushes
/// hardest and on a few others.
#[test]
fn forces_are_minus_the_energy_gradient() {
    let (mut forces, positions) = melt(100);
    let n = positions.len();
    let mut out = AnnealingEvaluation::new(n);
    forces.evaluate(&positions, &mut out).unwrap();
    let mut grid_forces = vec![[0.0; 3]; n];
    grid(n).compute(&positions, BOX_NM, &mut grid_forces, &mut [[0.0; 3]; 3]);
    let mut by_grid_force: Vec<usize> = (0..n).collect();
    by_grid_force.sort_by(|&a, &b| norm(grid_forces[b]).total_cmp(&norm(grid_forces[a])));
    let atoms: Vec<usize> = by_grid_force[..4]
        .iter()
        .copied()
        .chain([0, 1, 100, 200])
        .collect();
    let analytic = out.forces.clone();
    let h = 1e-5;
    let mut worst: f64 = 0.0;
    for &i in &atoms {
        for a in 0..3 {
            let mut energy_at = |shift: f64| {
                let mut moved = positions.clone();
                moved[i][a] += shift;
                forces.evaluate(&moved, &mut out).unwrap();
                out.energies.total_kj_mol()
            };
            let numeric = -(energy_at(h) - energy_at(-h)) / (2.0 * h);
            let error = (numeric - analytic[i][a]).abs();
            worst = worst.max(error / (1.0 + analytic[i][a].abs()));
            assert!(
                error < 1e-3 * (1.0 + analytic[i][a].abs()),
                "atom {i} axis {a}: analytic {} numeric {numeric} kJ/mol/nm",
                analytic[i][a]
            );
        }
    }
    println!("largest force error against central differences: {worst:.1e} relative");
}

/// Two O 0.03 nm apart: the start refuses, naming one of them and the Buckingham wall.
#[test]
fn an_overlap_is_named_at_the_start() {
    let (species, mut positions) = placed();
    let (i, j) = (100, 101);
    assert_eq!(
        (species[i], species[j]),
        (BksSpecies::Oxygen, BksSpecies::Oxygen)
    );
    positions[j] = [positions[i][0] + 0.03, positions[i][1], positions[i][2]];
    let Err(blow_up) = Annealing::start(
        forces_of(species),
        positions,
        7000.0,
        AnnealingSettings::thesis(1),
    ) else {
        panic!("an overlap of 0.03 nm must be refused");
    };
    println!("{blow_up}");
    assert_eq!(blow_up.step, 0);
    assert!([i, j].contains(&blow_up.atom), "{blow_up}");
    assert!(blow_up.cause.contains("bks_buckingham"), "{blow_up}");
}

/// A 20 fs step at 7000 K: the run stops at a named step and atom before anything is NaN.
#[test]
fn a_blow_up_in_the_run_names_step_atom_and_cause() {
    let (species, positions) = placed();
    let settings = AnnealingSettings {
        dt_ps: 0.02,
        ..AnnealingSettings::thesis(1)
    };
    let mut annealing = Annealing::start(forces_of(species), positions, 7000.0, settings).unwrap();
    let stages = [TemperatureStage {
        temperature_k: 7000.0,
        duration_ps: 2.0,
    }];
    let Err(RunStop::BlowUp(blow_up)) = annealing.run_schedule(&stages, &mut |_| Ok(())) else {
        panic!("20 fs steps at 7000 K must blow up");
    };
    println!("{blow_up}");
    assert!(blow_up.step >= 1 && blow_up.step < 100, "{blow_up}");
    assert!(blow_up.atom < annealing.positions_nm.len());
    assert!(
        blow_up.cause.contains("moved") || blow_up.cause.contains("force"),
        "{blow_up}"
    );
    assert!(
        blow_up.cause.contains("the largest term on it"),
        "{blow_up}"
    );
}

/// The thesis scene (section 3.2.2): 62 × 62 × 60 Å, the four stages, 1 fs, 5 ps⁻¹, and as many
/// SiO₂ as make 2.2 g/cm³ outside the cylinder kept free at placement.
#[test]
fn the_thesis_scene_is_the_stated_protocol() {
    let scene = SilicaAnnealing::thesis(1, 0.6);
    assert_eq!(scene.box_nm, [6.2, 6.2, 6.0]);
    assert_eq!(scene.stages, THESIS_SILICA_ANNEALING.to_vec());
    assert_eq!(
        (scene.settings.dt_ps, scene.settings.friction_per_ps),
        (0.001, 5.0)
    );
    let pore = scene.pore.unwrap();
    let excluded = pore.excluded_cylinder(scene.box_nm).radius_nm;
    assert!((excluded - 0.9).abs() < 1e-12);
    let volume = 6.2 * 6.2 * 6.0 - std::f64::consts::PI * excluded * excluded * 6.0;
    let species: Vec<BksSpecies> = (0..3 * scene.n_silicon)
        .map(|i| {
            if i < scene.n_silicon {
                BksSpecies::Silicon
            } else {
                BksSpecies::Oxygen
            }
        })
        .collect();
    let density = mass_density_g_per_cm3(&species, volume);
    println!(
        "thesis scene: {} Si + {} O, {density:.4} g/cm³",
        scene.n_silicon,
        2 * scene.n_silicon
    );
    assert!((density - 2.2).abs() < 1e-3);
}

/// A progress callback that answers an error stops the run at that step, with that error.
#[test]
fn the_progress_callback_can_stop_the_run() {
    let (species, positions) = placed();
    let settings = AnnealingSettings {
        progress_every_steps: 5,
        ..AnnealingSettings::thesis(1)
    };
    let mut annealing = Annealing::start(forces_of(species), positions, 7000.0, settings).unwrap();
    let stages = [TemperatureStage {
        temperature_k: 7000.0,
        duration_ps: 1.0,
    }];
    let mut seen = Vec::new();
    let stop = annealing.run_schedule(&stages, &mut |progress| {
        seen.push(progress.step);
        assert_eq!(progress.total_steps, 1000);
        if progress.step == 10 {
            Err("cancelled".to_string())
        } else {
            Ok(())
        }
    });
    assert!(matches!(stop, Err(RunStop::Stopped(reason)) if reason == "cancelled"));
    assert_eq!(seen, [5, 10]);
    assert_eq!(annealing.step, 10);
}

/// The same seed gives the same trajectory bitwise, on one thread and on two.
#[test]
fn a_run_is_bitwise_the_same_on_any_thread_count() {
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| melt(30).1)
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert!(one.iter().flatten().all(|x| x.is_finite()));
}

/// A 327-atom anneal (109 SiO₂ in a 1.8 nm cube at 2.2 g/cm³ outside the pore, a one-column
/// pore grid), the thesis's stages at 2 % of their length (0.4 + 0.4 + 1 + 1 ps): no atom lost,
/// nothing NaN, the last stage at its temperature, tetrahedral silica with an open pore.
#[test]
fn a_small_anneal_makes_tetrahedral_silica_with_an_open_pore() {
    let box_nm = [1.8, 1.8, 1.8];
    let mut annealing = SilicaAnnealing::thesis(11, PORE.grid_radius_nm);
    annealing.pore = Some(PORE);
    annealing.box_nm = box_nm;
    annealing.n_silicon =
        silicon_count_for_density(box_nm, 2.2, PORE.excluded_cylinder(box_nm).radius_nm);
    annealing.stages = (THESIS_SILICA_ANNEALING.iter())
        .map(|s| TemperatureStage {
            temperature_k: s.temperature_k,
            duration_ps: 0.02 * s.duration_ps,
        })
        .collect();
    let mut polls = 0;
    let started = std::time::Instant::now();
    let result = annealing
        .run(&mut |progress| {
            polls += 1;
            assert!(progress.potential_kj_mol.is_finite());
            Ok(())
        })
        .unwrap();
    println!(
        "{} atoms, {} steps in {:.1} s",
        result.species.len(),
        result.steps,
        started.elapsed().as_secs_f64()
    );
    assert_eq!(result.steps, 2800);
    assert_eq!(polls, 28);
    assert_eq!(annealing.n_silicon, 109);
    assert_eq!(result.positions_nm.len(), 3 * annealing.n_silicon);
    assert!(
        (result
            .positions_nm
            .iter()
            .flatten()
            .zip([0, 1, 2].iter().cycle()))
        .all(|(&x, &a)| x.is_finite() && (0.0..box_nm[a]).contains(&x))
    );
    for stage in &result.stages {
        println!(
            "{:.0} K stage: mean kinetic temperature {:.0} K, mean potential {:.0} kJ/mol",
            stage.stage.temperature_k,
            stage.mean_kinetic_temperature_k,
            stage.mean_potential_kj_mol
        );
    }
    // A 1 ps quench still relaxes (the potential falls through the stage) and the thermostat
    // removes the heat at 2γ times the excess kinetic energy: the stage runs some 20 % warm.
    let last = result.stages.last().unwrap();
    assert!((last.mean_kinetic_temperature_k - 300.0).abs() < 100.0);
    let c = &result.checks;
    println!(
        "density {:.3} g/cm³ over the box, {:.3} outside the pore; Si–O peak {:.3} Å, g_SiO \
         at the {:.2} Å cutoff {:.3}; fourfold Si {:.3} (mean coordination {:.3}); O–Si–O mean \
         {:.1}°; Si–O–Si mean {:.1}°, most probable {:.0}°; pore free radius {:.2} Å",
        c.box_density_g_per_cm3,
        c.density_outside_pore_g_per_cm3,
        10.0 * c.silicon_oxygen_first_peak_nm,
        10.0 * SI_O_NEIGHBOUR_CUTOFF_NM,
        c.silicon_oxygen_rdf.at(SI_O_NEIGHBOUR_CUTOFF_NM),
        c.fraction_fourfold_silicon,
        c.mean_silicon_coordination,
        c.o_si_o.mean_deg,
        c.si_o_si.mean_deg,
        c.si_o_si.most_probable_deg,
        10.0 * c.pore_free_radius_nm.unwrap()
    );
    let volume: f64 = box_nm.iter().product();
    assert_eq!(
        c.box_density_g_per_cm3,
        mass_density_g_per_cm3(&result.species, volume)
    );
    assert!((0.155..0.168).contains(&c.silicon_oxygen_first_peak_nm));
    assert!(c.fraction_fourfold_silicon > 0.8);
    assert!((105.0..113.0).contains(&c.o_si_o.mean_deg));
    assert!((125.0..165.0).contains(&c.si_o_si.most_probable_deg));
    assert!(
        c.pore_free_radius_nm.unwrap() > 0.25,
        "the pore stayed open"
    );
    assert!((2.0..2.6).contains(&c.density_outside_pore_g_per_cm3));

    // Cleaved to 60 SiO₂ with 1.5 nm of vacuum: exactly SiO₂, neutral with the WCA charges,
    // every atom matched to a WCA template by its bond count, a slab about 1 nm thick.
    let slab = cleave_slab(&result, 60, 1.5).unwrap();
    assert_eq!(slab.positions_nm.len(), 180);
    let system = build_system(
        &slab.structure,
        &ForceField::charmm36_dmpc_tip3p_wca_silica(),
        &BuildOptions::default(),
    )
    .unwrap();
    assert!(system.charges_e.iter().sum::<f64>().abs() < 1e-9);
    let surfaces = slab_surfaces(&slab.positions_nm, slab.box_nm);
    let fourfold = (0..60)
        .filter(|&i| slab.structure.atoms[i].residue_name == "SI4")
        .count();
    println!(
        "slab: {} Si–O bonds, {fourfold} of 60 Si with four, thickness {:.2} Å, roughness {:.2} \
         Å (top) and {:.2} Å (bottom) over {} bins, box {:?} nm",
        system.bonds.len(),
        10.0 * surfaces.thickness_nm,
        10.0 * surfaces.top_roughness_nm,
        10.0 * surfaces.bottom_roughness_nm,
        surfaces.bins,
        slab.box_nm
    );
    assert!(fourfold >= 45);
    assert!((0.6..1.6).contains(&surfaces.thickness_nm));
    assert!(surfaces.top_roughness_nm < 0.3 && surfaces.bottom_roughness_nm < 0.3);
    assert!((slab.positions_nm.iter()).all(|r| (0.0..slab.box_nm[2]).contains(&r[2])));
}

/// Every pair within the cutoff is in the list after moves of less than half the buffer, and
/// again after a larger move makes it rebuild.
#[test]
fn the_neighbour_list_holds_every_pair_within_the_cutoff() {
    let (_, positions) = placed();
    let (cutoff, buffer) = (0.55, 0.08);
    let mut list = NeighbourList::new(cutoff, buffer, BOX_NM).unwrap();
    let holds_every_pair = |list: &NeighbourList, positions: &[Vec3]| {
        for (i, &a) in positions.iter().enumerate() {
            for (j, &b) in positions.iter().enumerate() {
                if i != j && norm(minimum_image(sub(a, b), BOX_NM)) < cutoff {
                    assert!(list.neighbours(i).contains(&(j as u32)), "pair {i}, {j}");
                }
            }
        }
    };
    list.update(&positions).unwrap();
    let mut moved: Vec<Vec3> = (positions.iter().enumerate())
        .map(|(i, r)| {
            let angle = i as f64;
            [r[0] + 0.039 * angle.cos(), r[1] + 0.039 * angle.sin(), r[2]]
        })
        .collect();
    list.update(&moved).unwrap();
    holds_every_pair(&list, &moved);
    moved[5][2] += 0.2;
    list.update(&moved).unwrap();
    holds_every_pair(&list, &moved);
    moved[7][0] = f64::NAN;
    assert!(list.update(&moved).is_err());
}
