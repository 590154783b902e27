//! Every observable on synthetic frames whose answer is known.

mod common;

use common::*;
use membrane::analysis::{Conclude, analyze, analyze_mcap};
use membrane::density::{DensityProfile, G_CM3_PER_AMU_NM3};
use membrane::dipole::WaterDipoleProfile;
use membrane::fluctuations::OutOfPlaneFluctuations;
use membrane::msd::LateralMsd;
use membrane::order::{AcylChain, OrderParameter};
use membrane::rdf::RadialDistribution;
use membrane::substrate::SilicaSeparation;
use membrane::thickness::BilayerThickness;
use membrane::{AnalysisError, BilayerSystem, FrameInput, Leaflet};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

/// The single C2 carbon of the minimal lipid, hydrogens H2R and H2S.
fn test_chain() -> AcylChain {
    AcylChain {
        name: "test".into(),
        chain_digit: '2',
        hydrogen_letters: vec!['R', 'S'],
        first_carbon: 2,
        last_carbon: 2,
    }
}

fn uniform(rng: &mut StdRng, low: [f64; 3], high: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|d| rng.random_range(low[d]..high[d]))
}

#[test]
fn the_system_refuses_lipids_without_their_headgroup_atom_and_mismatched_properties() {
    let box_nm = [4.0, 4.0, 8.0];
    let mut builder = grid_bilayer(2, box_nm, 4.0, 1.8, [1.0, 0.0, 0.0]);
    builder.residue("LIP", &[("C22", "C", [1.0, 1.0, 4.0])]);
    let structure = builder.build(box_nm);
    let lipids = atoms_of(&structure, "LIP");
    let error = BilayerSystem::new(structure.clone(), &lipids, "P").unwrap_err();
    assert!(
        error.to_string().contains("no atoms named \"P\""),
        "{error}"
    );
    let system = lipid_system(grid_bilayer(2, box_nm, 4.0, 1.8, [1.0, 0.0, 0.0]).build(box_nm));
    let n = system.n_atoms();
    assert!(system.clone().with_charges(vec![0.0; n - 1]).is_err());
    let heavy = system.with_masses(vec![2.0; n]).unwrap();
    assert_eq!(heavy.masses_amu()[0], 2.0);
    assert_eq!(heavy.lipid_of_atom(5), Some(1));
    assert_eq!(heavy.lipids()[1].headgroup_atom, 4);
}

#[test]
fn a_uniform_slab_integrates_to_its_atom_count_and_empty_bins_are_zero() {
    let box_nm = [4.0, 4.0, 8.0];
    let mut builder = grid_bilayer(4, box_nm, 4.0, 1.8, [1.0, 0.0, 0.0]);
    let mut rng = StdRng::seed_from_u64(1);
    for _ in 0..1000 {
        builder.residue(
            "GAS",
            &[(
                "O",
                "O",
                uniform(&mut rng, [0.0, 0.0, 3.0], [4.0, 4.0, 5.0]),
            )],
        );
    }
    let structure = builder.build(box_nm);
    let gas = atoms_of(&structure, "GAS");
    let lipid = atoms_of(&structure, "LIP");
    let system = lipid_system(structure);
    let frames = vec![(0.0, system.structure().positions_nm(), box_nm)];
    let width = 0.1;
    let profile =
        DensityProfile::new(vec![("gas".into(), gas), ("lipid".into(), lipid)], width).unwrap();
    let result = run(&system, &frames, profile);
    assert_eq!(result.z_nm.len(), 80);
    let area = box_nm[0] * box_nm[1];
    let integral = |v: &[f64]| v.iter().sum::<f64>() * width * area;
    assert!(
        result
            .mean_slab_volume_nm3
            .iter()
            .all(|v| (v - width * area).abs() < 1e-12)
    );
    let gas = &result.groups[0];
    assert!((integral(&gas.number_density_nm3) - 1000.0).abs() < 1e-9);
    let mass = integral(&gas.mass_density_g_cm3) / G_CM3_PER_AMU_NM3;
    assert!((mass - 1000.0 * 15.999).abs() < 1e-6, "{mass}");
    assert!((integral(&result.groups[1].number_density_nm3) - 128.0).abs() < 1e-9);
    assert!(
        gas.electron_density_e_nm3.is_none(),
        "no charges, no electron density"
    );
    for (z, rho) in result.z_nm.iter().zip(&gas.number_density_nm3) {
        assert!(rho.is_finite());
        if z.abs() > 1.0 {
            assert_eq!(*rho, 0.0, "z = {z}");
        } else {
            assert!(*rho > 0.0, "z = {z}");
        }
    }
}

#[test]
fn a_box_that_changes_per_frame_weights_each_slab_by_the_frames_that_reach_it() {
    let mut rng = StdRng::seed_from_u64(2);
    let n = 20_000;
    let boxes = [[4.0, 4.0, 6.0], [4.0, 4.0, 8.0]];
    let mut builder = grid_bilayer(4, boxes[0], 3.0, 1.8, [1.0, 0.0, 0.0]);
    for _ in 0..n {
        builder.residue("GAS", &[("O", "O", [0.0; 3])]);
    }
    let structure = builder.build(boxes[0]);
    let gas = atoms_of(&structure, "GAS");
    let system = lipid_system(structure);
    let frames: Frames = boxes
        .iter()
        .enumerate()
        .map(|(f, &b)| {
            let mut positions = system.structure().positions_nm();
            for &a in &gas {
                positions[a] = uniform(&mut rng, [0.0; 3], b);
            }
            (f as f64, positions, b)
        })
        .collect();
    let result = run(
        &system,
        &frames,
        DensityProfile::new(vec![("gas".into(), gas)], 0.1).unwrap(),
    );
    let rho = &result.groups[0].number_density_nm3;
    // Σ ρ V over the mean slab volumes is the mean number in the box.
    let number: f64 = rho
        .iter()
        .zip(&result.mean_slab_volume_nm3)
        .map(|(r, v)| r * v)
        .sum();
    assert!((number - n as f64).abs() < 1e-6, "{number}");
    let mean_where = |keep: &dyn Fn(f64) -> bool| {
        let v: Vec<f64> = result
            .z_nm
            .iter()
            .zip(rho)
            .filter(|(z, _)| keep(**z))
            .map(|(_, r)| *r)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    // Only the taller box reaches 3 < |z| < 4: its density, not half of it.
    let outer = mean_where(&|z: f64| z.abs() > 3.0);
    let expected_outer = n as f64 / (4.0 * 4.0 * 8.0);
    assert!(
        (outer / expected_outer - 1.0).abs() < 0.05,
        "{outer} vs {expected_outer}"
    );
    // Inside both: the counts of both frames over the volume of both.
    let inner = mean_where(&|z: f64| z.abs() < 3.0);
    let expected_inner = n as f64 * (1.0 / 6.0 + 1.0 / 8.0) / (2.0 * 16.0);
    assert!(
        (inner / expected_inner - 1.0).abs() < 0.03,
        "{inner} vs {expected_inner}"
    );
}

#[test]
fn bonds_perpendicular_to_z_give_minus_half_and_parallel_give_one() {
    let box_nm = [4.0, 4.0, 8.0];
    let magic = (1.0f64 / 3.0).sqrt().acos();
    for (bond, expected) in [
        ([1.0, 0.0, 0.0], -0.5),
        ([0.0, 1.0, 0.0], -0.5),
        ([0.0, 0.0, 1.0], 1.0),
        ([magic.sin(), 0.0, magic.cos()], 0.0),
    ] {
        let system = lipid_system(grid_bilayer(4, box_nm, 4.0, 1.8, bond).build(box_nm));
        let frames = vec![(0.0, system.structure().positions_nm(), box_nm)];
        let result = run(&system, &frames, OrderParameter::new(vec![test_chain()]));
        let carbon = &result.chains[0].carbons[0];
        assert_eq!(carbon.carbon_name, "C22");
        assert_eq!(carbon.hydrogens_per_lipid, 2);
        assert!(
            (carbon.s_cd - expected).abs() < 1e-12,
            "{bond:?}: {carbon:?}"
        );
        assert!((carbon.minus_s_cd + expected).abs() < 1e-12);
        assert!((carbon.upper_s_cd.unwrap() - expected).abs() < 1e-12);
        assert!((carbon.lower_s_cd.unwrap() - expected).abs() < 1e-12);
    }
}

#[test]
fn a_bilayer_split_across_the_periodic_boundaries_gives_the_answers_of_a_whole_one() {
    let box_nm = [4.0, 4.0, 8.0];
    let norm = (0.6f64 * 0.6 + 0.8 * 0.8).sqrt();
    let bond = [0.6 / norm, 0.0, 0.8 / norm];
    let system = lipid_system(grid_bilayer(4, box_nm, 4.0, 1.8, bond).build(box_nm));
    let whole = system.structure().positions_nm();
    // The first column of lipids straddles x = 0, and the bilayer centre sits on the z
    // boundary: every lipid of one leaflet is split from the other, some molecules are split.
    let split = wrapped_atom_by_atom(&shifted(&whole, [-0.5, 0.0, 4.0]), box_nm);
    assert!(
        split.iter().any(|p| p[0] > 3.9),
        "a lipid is split across x"
    );
    let frames = |positions: &Vec<[f64; 3]>| -> Frames { vec![(0.0, positions.clone(), box_nm)] };
    let order = |p| run(&system, &frames(p), OrderParameter::new(vec![test_chain()]));
    let thickness = |p| run(&system, &frames(p), BilayerThickness::phosphorus());
    let expected_s = 1.5 * 0.64 - 0.5;
    for positions in [&whole, &split] {
        let s = order(positions).chains[0].carbons[0].s_cd;
        assert!((s - expected_s).abs() < 1e-9, "{s}");
        let t = thickness(positions);
        assert!(
            (t.thickness_nm.mean - 3.6).abs() < 1e-9,
            "{:?}",
            t.thickness_nm
        );
        assert_eq!(
            (t.samples[0].upper_lipids, t.samples[0].lower_lipids),
            (16, 16)
        );
        assert!((t.upper_z_nm.mean - 1.8).abs() < 1e-9);
    }
    // The headgroup-centre-of-mass thickness (P and C22 here) follows the same frame.
    let group: Vec<usize> = system
        .structure()
        .atoms
        .iter()
        .enumerate()
        .filter(|(_, a)| a.name == "P" || a.name == "C22")
        .map(|(i, _)| i)
        .collect();
    for positions in [&whole, &split] {
        let t = run(
            &system,
            &frames(positions),
            BilayerThickness::centre_of_mass("hg", group.clone()),
        );
        let com_offset = 0.5 * 12.011 / (30.974 + 12.011);
        assert!((t.thickness_nm.mean - 2.0 * (1.8 - com_offset)).abs() < 1e-9);
        assert_eq!(t.reference, "hg");
    }
}

#[test]
fn thickness_and_area_per_lipid_follow_a_box_that_changes_per_frame() {
    let base = [4.0, 4.0, 8.0];
    let system = lipid_system(grid_bilayer(4, base, 4.0, 1.8, [1.0, 0.0, 0.0]).build(base));
    let reference = system.structure().positions_nm();
    let scales = [1.0, 1.25, 0.9, 1.1];
    let frames: Frames = scales
        .iter()
        .enumerate()
        .map(|(f, &s)| {
            let b = [base[0] * s, base[1] * s, base[2]];
            let positions = reference
                .iter()
                .map(|p| [p[0] * s, p[1] * s, p[2]])
                .collect();
            (f as f64 * 5.0, positions, b)
        })
        .collect();
    let t = run(&system, &frames, BilayerThickness::phosphorus());
    for (sample, s) in t.samples.iter().zip(scales) {
        assert!((sample.area_per_lipid_nm2 - 16.0 * s * s / 16.0).abs() < 1e-12);
        assert!((sample.thickness_nm - 3.6).abs() < 1e-9);
    }
    assert_eq!(t.thickness_nm.frames, 4);
    assert!(t.thickness_nm.sd < 1e-9);
    assert_eq!(t.thickness_nm.standard_error.map(|e| e < 1e-9), Some(true));
}

#[test]
fn an_ideal_gas_has_g_of_r_one() {
    let box_nm = [5.0, 5.0, 5.0];
    let mut rng = StdRng::seed_from_u64(3);
    let mut builder = grid_bilayer(2, box_nm, 2.5, 1.5, [1.0, 0.0, 0.0]);
    for _ in 0..200 {
        builder.residue("REF", &[("O", "O", [0.0; 3])]);
    }
    for _ in 0..2000 {
        builder.residue("GAS", &[("O", "O", [0.0; 3])]);
    }
    let structure = builder.build(box_nm);
    let (reference, gas) = (atoms_of(&structure, "REF"), atoms_of(&structure, "GAS"));
    let system = lipid_system(structure);
    let frames: Frames = (0..10)
        .map(|f| {
            let mut p = system.structure().positions_nm();
            for &a in reference.iter().chain(&gas) {
                p[a] = uniform(&mut rng, [0.0; 3], box_nm);
            }
            (f as f64, p, box_nm)
        })
        .collect();
    let rdf = RadialDistribution::new(("ref", reference.clone()), ("gas", gas.clone()), 0.05, 2.0)
        .unwrap();
    let result = run(&system, &frames, rdf);
    assert_eq!(
        result.curves.len(),
        1,
        "references outside lipids: no leaflet curves"
    );
    let curve = &result.curves[0];
    let far: Vec<f64> = curve
        .r_nm
        .iter()
        .zip(&curve.g)
        .filter(|(r, _)| **r > 0.5)
        .map(|(_, g)| *g)
        .collect();
    let mean = far.iter().sum::<f64>() / far.len() as f64;
    assert!((mean - 1.0).abs() < 0.02, "{mean}");
    assert!(far.iter().all(|g| (g - 1.0).abs() < 0.15), "{far:?}");
    let density = 2000.0 / 125.0;
    let expected = density * 4.0 / 3.0 * std::f64::consts::PI * 1.5f64.powi(3);
    assert!((curve.coordination_at(1.5) / expected - 1.0).abs() < 0.03);
    // Counted once: a gas atom is within r of some reference atom with the Poisson probability
    // 1 − exp(−ρ_ref 4πr³/3).
    let sphere = 4.0 / 3.0 * std::f64::consts::PI * 0.5f64.powi(3);
    let distinct = 2000.0 / 200.0 * (1.0 - (-200.0 / 125.0 * sphere).exp());
    assert!((curve.distinct_coordination_at(0.5) / distinct - 1.0).abs() < 0.03);
    assert!(
        curve
            .distinct_coordination
            .iter()
            .zip(&curve.coordination)
            .all(|(d, n)| d <= n)
    );
    assert!(curve.shells.is_empty() || curve.shells.iter().all(|s| s.r_nm > 0.0));

    // Around the selection's own atoms: self pairs are left out and normalised away.
    let few = &gas[..50];
    let frames: Frames = (0..400)
        .map(|f| {
            let mut p = system.structure().positions_nm();
            for &a in few {
                p[a] = uniform(&mut rng, [0.0; 3], box_nm);
            }
            (f as f64, p, box_nm)
        })
        .collect();
    let rdf =
        RadialDistribution::new(("few", few.to_vec()), ("few", few.to_vec()), 0.05, 2.0).unwrap();
    let curve = &run(&system, &frames, rdf).curves[0];
    let far: Vec<f64> = curve
        .r_nm
        .iter()
        .zip(&curve.g)
        .filter(|(r, _)| **r > 0.5)
        .map(|(_, g)| *g)
        .collect();
    let mean = far.iter().sum::<f64>() / far.len() as f64;
    assert!((mean - 1.0).abs() < 0.006, "{mean}");

    // A box that changes per frame: each frame is normalised with its own density.
    let boxes = [[5.0; 3], [6.0; 3]];
    let frames: Frames = (0..40)
        .map(|f| {
            let b = boxes[f % 2];
            let mut p = system.structure().positions_nm();
            for &a in reference.iter().chain(&gas) {
                p[a] = uniform(&mut rng, [0.0; 3], b);
            }
            (f as f64, p, b)
        })
        .collect();
    let rdf = RadialDistribution::new(("ref", reference.clone()), ("gas", gas.clone()), 0.05, 2.0)
        .unwrap();
    let curve = &run(&system, &frames, rdf).curves[0];
    let far: Vec<f64> = curve
        .r_nm
        .iter()
        .zip(&curve.g)
        .filter(|(r, _)| **r > 0.5)
        .map(|(_, g)| *g)
        .collect();
    let mean = far.iter().sum::<f64>() / far.len() as f64;
    // Normalising by the mean volume instead would give ⟨1/V⟩⟨V⟩ = 1.076.
    assert!((mean - 1.0).abs() < 0.01, "{mean}");

    // A cutoff beyond half the box is refused, naming the frame.
    let mut rdf = RadialDistribution::new(("ref", reference), ("gas", gas), 0.05, 2.6).unwrap();
    let input = FrameInput::new(0.0, &frames[0].1, box_nm);
    let error = analyze(&system, [input], vec![&mut rdf]).unwrap_err();
    assert!(
        matches!(error, AnalysisError::Frame { index: 0, .. }),
        "{error}"
    );
}

/// Lipids that are random walkers in x, y (P only), plus a drift common to all.
fn random_walk_frames(
    per_leaflet: usize,
    frames: usize,
    d_nm2_ps: f64,
    dt_ps: f64,
    box_nm: [f64; 3],
    seed: u64,
) -> (BilayerSystem, Frames) {
    let mut builder = common::Builder::default();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut start = Vec::new();
    for leaflet in 0..2 {
        for _ in 0..per_leaflet {
            let z = if leaflet == 0 { 5.8 } else { 2.2 };
            let p = [
                rng.random_range(0.0..box_nm[0]),
                rng.random_range(0.0..box_nm[1]),
                z,
            ];
            builder.residue("LIP", &[("P", "P", p)]);
            start.push(p);
        }
    }
    let system = lipid_system(builder.build(box_nm));
    let step = Normal::new(0.0, (2.0 * d_nm2_ps * dt_ps).sqrt()).unwrap();
    let drift_nm_per_ps = [0.003, -0.002];
    let mut walkers = start.clone();
    let mut out = Vec::with_capacity(frames);
    for f in 0..frames {
        if f > 0 {
            for w in &mut walkers {
                w[0] += step.sample(&mut rng) + drift_nm_per_ps[0] * dt_ps;
                w[1] += step.sample(&mut rng) + drift_nm_per_ps[1] * dt_ps;
            }
        }
        out.push((
            f as f64 * dt_ps,
            wrapped_atom_by_atom(&walkers, box_nm),
            box_nm,
        ));
    }
    (system, out)
}

#[test]
fn a_two_dimensional_random_walk_gives_its_diffusion_coefficient() {
    let (per_leaflet, d_nm2_ps, dt_ps) = (100, 0.005, 1.0);
    let (system, frames) =
        random_walk_frames(per_leaflet, 3000, d_nm2_ps, dt_ps, [5.0, 5.0, 8.0], 4);
    let atoms: Vec<usize> = (0..2 * per_leaflet).collect();
    let msd = LateralMsd::new("P", atoms, vec![(10.0, 300.0), (1e6, 2e6)]);
    let result = run(&system, &frames, msd);
    assert_eq!(result.frames, 3000);
    assert_eq!(result.lag_ps[1], 1.0);
    assert_eq!(result.leaflets.len(), 2);
    // Removing the centre of mass of N walkers leaves a walk of D (1 − 1/N); the drift goes.
    let expected = d_nm2_ps * (1.0 - 1.0 / per_leaflet as f64) * 1e5;
    for leaflet in &result.leaflets {
        assert_eq!(leaflet.atoms, per_leaflet);
        assert!(leaflet.msd_nm2[0].abs() < 1e-12);
        let fit = leaflet.fits[0].fit.unwrap();
        let error = fit.standard_error_1e7_cm2_s.unwrap();
        assert!(error < 0.1 * expected, "{fit:?}");
        assert!(
            (fit.d_1e7_cm2_s - expected).abs() < 4.0 * error,
            "{:?}: D = {} ± {error}, expected {expected}",
            leaflet.leaflet,
            fit.d_1e7_cm2_s
        );
        assert_eq!(fit.lags, 291);
        assert!(
            leaflet.fits[1].fit.is_none(),
            "a window beyond the run has no fit"
        );
    }
    assert_eq!(result.leaflets[0].leaflet, Leaflet::Upper);
}

#[test]
fn msd_refuses_unequally_spaced_frames() {
    let (system, mut frames) = random_walk_frames(4, 5, 0.005, 1.0, [5.0, 5.0, 8.0], 5);
    frames[3].0 = 3.5;
    let mut msd = LateralMsd::new("P", (0..8).collect(), vec![]);
    let inputs: Vec<FrameInput> = frames
        .iter()
        .map(|(t, p, b)| FrameInput::new(*t, p, *b))
        .collect();
    let error = analyze(&system, inputs, vec![&mut msd]).unwrap_err();
    assert!(
        matches!(error, AnalysisError::Frame { index: 3, .. }),
        "{error}"
    );
    assert!(matches!(
        LateralMsd::new("P", vec![0], vec![]).conclude(),
        Err(AnalysisError::NotEnoughFrames { needed: 2, got: 0 })
    ));
}

#[test]
fn gaussian_height_fluctuations_give_their_width() {
    let box_nm = [6.0, 6.0, 8.0];
    let sigma = 0.2;
    let mut builder = common::Builder::default();
    let mut rng = StdRng::seed_from_u64(6);
    for leaflet in 0..2 {
        for _ in 0..64 {
            let z = if leaflet == 0 { 5.8 } else { 2.2 };
            let p = [rng.random_range(0.0..6.0), rng.random_range(0.0..6.0), z];
            builder.residue("LIP", &[("P", "P", p)]);
        }
    }
    let system = lipid_system(builder.build(box_nm));
    let reference = system.structure().positions_nm();
    let noise = Normal::new(0.0, sigma).unwrap();
    let frames: Frames = (0..500)
        .map(|f| {
            let p = reference
                .iter()
                .map(|p| [p[0], p[1], p[2] + noise.sample(&mut rng)])
                .collect();
            (f as f64, p, box_nm)
        })
        .collect();
    let result = run(&system, &frames, OutOfPlaneFluctuations::new(0.02).unwrap());
    for (distribution, centre) in result.distributions.iter().zip([1.8, -1.8]) {
        let fit = distribution.gaussian.unwrap();
        assert!((fit.mean - centre).abs() < 0.01, "{fit:?}");
        assert!((fit.sigma / sigma - 1.0).abs() < 0.03, "{fit:?}");
        assert!((fit.fwhm - 2.0 * (2.0 * 2f64.ln()).sqrt() * fit.sigma).abs() < 1e-12);
        let integral: f64 = distribution.probability_density_per_nm.iter().sum::<f64>() * 0.02;
        assert!((integral - 1.0).abs() < 1e-12);
        assert_eq!(distribution.samples, 64 * 500);
    }
    for (heights, centre) in result.leaflets.iter().zip([1.8, -1.8]) {
        assert_eq!(heights.lipids, 64);
        assert!((heights.mean_z_nm - centre).abs() < 0.01, "{heights:?}");
        assert!(
            (heights.mean_sd_z_nm / sigma - 1.0).abs() < 0.03,
            "{heights:?}"
        );
    }
    assert_eq!(result.lipids.len(), 128);
}

#[test]
fn water_dipoles_and_electron_density() {
    let box_nm = [4.0, 4.0, 8.0];
    let mut builder = grid_bilayer(4, box_nm, 4.0, 1.8, [1.0, 0.0, 0.0]);
    let mut rng = StdRng::seed_from_u64(7);
    let waters = 400;
    for w in 0..waters {
        // Above the centre pointing up, below pointing down.
        let up = w % 2 == 0;
        let z = if up {
            rng.random_range(6.0..7.5)
        } else {
            rng.random_range(0.5..2.0)
        };
        let o = [rng.random_range(0.0..4.0), rng.random_range(0.0..4.0), z];
        builder.residue("HOH", &water(o, [0.0, 0.0, if up { 1.0 } else { -1.0 }]));
    }
    let structure = builder.build(box_nm);
    let water_atoms = atoms_of(&structure, "HOH");
    let charges: Vec<f64> = structure
        .atoms
        .iter()
        .map(|a| match (a.residue_name.as_str(), a.name.as_str()) {
            ("HOH", "O") => -0.834,
            ("HOH", _) => 0.417,
            _ => 0.0,
        })
        .collect();
    let system = lipid_system(structure).with_charges(charges).unwrap();
    let frames = vec![(0.0, system.structure().positions_nm(), box_nm)];
    let width = 0.1;
    let profile = run(
        &system,
        &frames,
        WaterDipoleProfile::new("water", water_atoms.clone(), width).unwrap(),
    );
    assert_eq!(profile.waters, waters);
    for ((z, cos), (rho, weighted)) in profile.z_nm.iter().zip(&profile.mean_cos_theta).zip(
        profile
            .water_mass_density_g_cm3
            .iter()
            .zip(&profile.weighted_cos_theta_g_cm3),
    ) {
        if *rho == 0.0 {
            assert_eq!(*cos, 0.0, "an empty slab reads 0");
        } else {
            let expected = if *z > 0.0 { 1.0 } else { -1.0 };
            assert!((cos - expected).abs() < 1e-12, "z = {z}: {cos}");
        }
        assert!((weighted - cos * rho).abs() < 1e-15);
    }
    let area = 16.0;
    let water_mass: f64 =
        profile.water_mass_density_g_cm3.iter().sum::<f64>() * width * area / G_CM3_PER_AMU_NM3;
    assert!((water_mass - waters as f64 * (15.999 + 2.0 * 1.008)).abs() < 1e-6);
    // Z − q over a neutral TIP3P water is its 10 electrons.
    let density = run(
        &system,
        &frames,
        DensityProfile::new(vec![("water".into(), water_atoms)], width).unwrap(),
    );
    let electrons = density.groups[0].electron_density_e_nm3.as_ref().unwrap();
    let total = electrons.iter().sum::<f64>() * width * area;
    assert!((total - 10.0 * waters as f64).abs() < 1e-9, "{total}");
}

#[test]
fn mcap_trajectories_stream_into_the_same_answers() {
    let box_nm = [4.0, 4.0, 8.0];
    let system = lipid_system(grid_bilayer(4, box_nm, 4.0, 1.8, [0.0, 0.0, 1.0]).build(box_nm));
    let n = system.n_atoms();
    let frames: Vec<traj::Frame> = (0..3)
        .map(|k| traj::Frame {
            time: k as f64 * 5.0,
            step: k * 2500,
            positions: system
                .structure()
                .positions_nm()
                .iter()
                .flat_map(|p| p.map(|x| (x + 0.01 * k as f64) as f32))
                .collect(),
        })
        .collect();
    let topology = traj::Topology {
        description: "test".into(),
        particle: (0..n as u32).collect(),
        labels: Default::default(),
    };
    let bytes = traj::write_trajectory(&topology, &frames, &Default::default()).unwrap();
    let mut streamed = BilayerThickness::phosphorus();
    assert_eq!(
        analyze_mcap(&system, &bytes[..], box_nm, vec![&mut streamed]).unwrap(),
        3
    );
    let mut direct = BilayerThickness::phosphorus();
    let inputs = frames.iter().map(|f| FrameInput::from_traj(f, box_nm));
    analyze(&system, inputs, vec![&mut direct]).unwrap();
    assert_eq!(streamed.conclude().unwrap(), direct.conclude().unwrap());
    // A trajectory of fewer atoms than the structure stops at its first frame.
    let short: Vec<traj::Frame> = frames
        .iter()
        .map(|f| traj::Frame {
            positions: f.positions[3..].to_vec(),
            ..f.clone()
        })
        .collect();
    let topology = traj::Topology {
        particle: (1..n as u32).collect(),
        ..topology
    };
    let bytes = traj::write_trajectory(&topology, &short, &Default::default()).unwrap();
    let mut thickness = BilayerThickness::phosphorus();
    let error = analyze_mcap(&system, &bytes[..], box_nm, vec![&mut thickness]).unwrap_err();
    assert!(
        matches!(error, AnalysisError::Frame { index: 0, .. }),
        "{error}"
    );
}

/// A silica slab of uniform density across the periodic boundary below the lower leaflet:
/// its 50 % surface is its edge, z′ the lower P z minus it, the waters between are counted in
/// both readings, and the HLT runs from the surface to the tails' half-maximum edge; the same
/// with every atom wrapped into the box.
#[test]
fn a_silica_slab_across_the_boundary_gives_its_separation_waters_and_hlt() {
    let box_nm = [4.0, 4.0, 10.0];
    // P at 5 ∓ 1.75 (C22 at 5 ∓ 1.25): the lower leaflet's P at −1.75 from the centre.
    let mut builder = grid_bilayer(4, box_nm, 5.0, 1.75, [1.0, 0.0, 0.0]);
    let mut rng = StdRng::seed_from_u64(7);
    // Silica in z ∈ [−0.5, 1.0): −5.5 … −4.0 from the centre, across the boundary at −5.
    for i in 0..3000 {
        let (name, element) = if i % 3 == 0 {
            ("SI0", "Si")
        } else {
            ("O0", "O")
        };
        let p = uniform(&mut rng, [0.0, 0.0, -0.5], [4.0, 4.0, 1.0]);
        builder.residue(name, &[(element, element, p)]);
    }
    let mut oxygens_z = Vec::new();
    for _ in 0..400 {
        let o = uniform(&mut rng, [0.0, 0.0, 1.0], [4.0, 4.0, 9.5]);
        oxygens_z.push(o[2]);
        builder.residue("TIP3", &water(o, [0.0, 0.0, 1.0]));
    }
    let structure = builder.build(box_nm);
    let silica: Vec<usize> = [atoms_of(&structure, "SI0"), atoms_of(&structure, "O0")].concat();
    let oxygens: Vec<usize> = atoms_of(&structure, "TIP3")
        .into_iter()
        .filter(|&a| structure.atoms[a].name == "O")
        .collect();
    assert_eq!(oxygens.len(), 400);
    let tails: Vec<usize> = (0..structure.atoms.len())
        .filter(|&a| structure.atoms[a].name == "C22")
        .collect();
    let system = lipid_system(structure);
    let positions = system.structure().positions_nm();
    let expected_to_leaflet = oxygens_z.iter().filter(|&&z| z > 1.0 && z < 3.25).count();
    let expected_to_centre = oxygens_z.iter().filter(|&&z| z > 1.0 && z < 5.0).count();
    for frame in [positions.clone(), wrapped_atom_by_atom(&positions, box_nm)] {
        let frames = vec![(0.0, frame, box_nm)];
        let separation =
            SilicaSeparation::new(silica.clone(), oxygens.clone(), tails.clone(), 0.1).unwrap();
        let result = run(&system, &frames, separation);
        assert_eq!(result.facing_leaflet, Leaflet::Lower);
        let sample = result.samples[0];
        assert!(
            (sample.silica_surface_z_nm - -4.0).abs() < 0.01,
            "{sample:?}"
        );
        assert!(
            (sample.facing_phosphorus_z_nm - -1.75).abs() < 1e-9,
            "{sample:?}"
        );
        assert!((sample.z_prime_nm - 2.25).abs() < 0.01, "{sample:?}");
        assert_eq!(sample.waters_to_leaflet, expected_to_leaflet);
        assert_eq!(sample.waters_to_centre, expected_to_centre);
        // The tails' edge: all of the lower C22 in the slab [−1.3, −1.2), half of it at −1.3.
        let hlt = result.hydrophilic_layer_thickness_nm.unwrap();
        assert!(
            (result.tail_edge_z_nm.unwrap() - -1.3).abs() < 1e-9,
            "{result:?}"
        );
        assert!((hlt - 2.7).abs() < 0.01, "{hlt}");
    }
}
