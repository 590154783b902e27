//! The P→N angle, the water layers and the water self-diffusion on synthetic frames whose
//! answer is known.

mod common;

use common::*;
use membrane::analysis::{Conclude, Pass, analyze};
use membrane::pn_angle::PnOrientation;
use membrane::water_diffusion::{WaterSelfDiffusion, YehHummer};
use membrane::water_layers::{ExclusionRegion, LayerDefinition, WaterLayerDynamics, WaterLayers};
use membrane::{AnalysisError, BilayerSystem, FrameInput, Leaflet};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

/// P–N distance of a phosphocholine, nm.
const PN_NM: f64 = 0.45;

/// Lipids "LIP" of P, N and a tail carbon: P at z = 4 ± (1.8 + u), u uniform in ±0.3 nm, the
/// P→N vector at `upper_angle_deg` / `lower_angle_deg` from +z / −z with a random azimuth.
fn pn_frame(
    rng: &mut StdRng,
    per_leaflet: usize,
    upper_angle_deg: f64,
    lower_angle_deg: f64,
) -> Vec<(&'static str, &'static str, [f64; 3])> {
    let mut atoms = Vec::new();
    for (outward, angle_deg) in [(1.0, upper_angle_deg), (-1.0, lower_angle_deg)] {
        let alpha = f64::to_radians(angle_deg);
        for _ in 0..per_leaflet {
            let p = [
                rng.random_range(0.0..4.0),
                rng.random_range(0.0..4.0),
                4.0 + outward * (1.8 + rng.random_range(-0.3..0.3)),
            ];
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let n = [
                p[0] + PN_NM * alpha.sin() * phi.cos(),
                p[1] + PN_NM * alpha.sin() * phi.sin(),
                p[2] + outward * PN_NM * alpha.cos(),
            ];
            let c = [p[0], p[1], p[2] - outward * 1.0];
            atoms.extend([("P", "P", p), ("N", "N", n), ("C22", "C", c)]);
        }
    }
    atoms
}

fn pn_system_and_frames(upper_deg: f64, lower_deg: f64) -> (BilayerSystem, Frames) {
    let box_nm = [4.0, 4.0, 8.0];
    let per_leaflet = 32;
    let mut rng = StdRng::seed_from_u64(21);
    let positions_of =
        |atoms: &[(&str, &str, [f64; 3])]| -> Vec<[f64; 3]> { atoms.iter().map(|a| a.2).collect() };
    let first = pn_frame(&mut rng, per_leaflet, upper_deg, lower_deg);
    let mut builder = Builder::default();
    for lipid in first.chunks(3) {
        builder.residue("LIP", lipid);
    }
    let system = lipid_system(builder.build(box_nm));
    let mut frames: Frames = vec![(0.0, positions_of(&first), box_nm)];
    for f in 1..4 {
        let atoms = pn_frame(&mut rng, per_leaflet, upper_deg, lower_deg);
        let positions = wrapped_atom_by_atom(&positions_of(&atoms), box_nm);
        frames.push((f as f64, positions, box_nm));
    }
    (system, frames)
}

#[test]
fn a_pn_vector_at_a_set_angle_gives_that_angle_in_both_leaflets() {
    let alpha = 71.0;
    let (system, frames) = pn_system_and_frames(alpha, alpha);
    let result = run(&system, &frames, PnOrientation::new(0.025).unwrap());
    assert_eq!((result.lipids, result.frames), (64, 4));
    for (leaflet, expected) in result.leaflets.iter().zip([Leaflet::Upper, Leaflet::Lower]) {
        assert_eq!((leaflet.leaflet, leaflet.samples), (expected, 32 * 4));
        assert!((leaflet.mean_angle_deg - alpha).abs() < 1e-9, "{leaflet:?}");
        assert!(leaflet.sd_angle_deg < 1e-6, "{leaflet:?}");
        assert!((leaflet.mean_cos_theta - alpha.to_radians().cos()).abs() < 1e-12);
    }
    assert_eq!(result.samples.iter().sum::<u64>(), 64 * 4);
    assert!(result.samples.iter().all(|&s| s > 0), "only filled bins");
    assert!(result.z_nm.iter().any(|&z| z > 1.4) && result.z_nm.iter().any(|&z| z < -1.4));
    assert!(result.z_nm.iter().all(|z| (1.4..2.2).contains(&z.abs())));
    assert!(result.z_nm.windows(2).all(|w| w[1] > w[0]));
    for (angle, sd) in result.mean_angle_deg.iter().zip(&result.sd_angle_deg) {
        assert!((angle - alpha).abs() < 1e-9 && *sd < 1e-6, "{angle} ± {sd}");
    }
    assert!(
        result
            .conventions
            .iter()
            .any(|c| c.contains("outward normal"))
    );

    // Angles are to the outward normal: a lower-leaflet N pointing to the bilayer centre reads
    // 180° − α, a headgroup lying in the plane 90°.
    let (system, frames) = pn_system_and_frames(90.0, 180.0 - alpha);
    let result = run(&system, &frames, PnOrientation::new(0.025).unwrap());
    let [upper, lower] = &result.leaflets;
    assert!((upper.mean_angle_deg - 90.0).abs() < 1e-9 && upper.mean_cos_theta.abs() < 1e-12);
    assert!(
        (lower.mean_angle_deg - (180.0 - alpha)).abs() < 1e-9,
        "{lower:?}"
    );
}

#[test]
fn a_lipid_without_its_nitrogen_is_refused() {
    let box_nm = [4.0, 4.0, 8.0];
    let system = lipid_system(grid_bilayer(2, box_nm, 4.0, 1.8, [1.0, 0.0, 0.0]).build(box_nm));
    let mut pn = PnOrientation::new(0.025).unwrap();
    let error = Pass::new(&system, vec![&mut pn]).err().unwrap();
    assert!(
        error.to_string().contains("no atoms named \"N\""),
        "{error}"
    );
    assert!(PnOrientation::new(0.0).is_err());
    assert!(matches!(
        PnOrientation::new(0.025).unwrap().conclude(),
        Err(AnalysisError::NotEnoughFrames { needed: 1, got: 0 })
    ));
}

/// Eight static minimal lipids (bilayer centre at half the box height) and `waters` waters;
/// the system and the waters' oxygens.
fn bilayer_with_waters(box_nm: [f64; 3], waters: usize) -> (BilayerSystem, Vec<usize>) {
    let mut builder = grid_bilayer(2, box_nm, 0.5 * box_nm[2], 1.5, [1.0, 0.0, 0.0]);
    for _ in 0..waters {
        builder.residue("HOH", &water([0.0; 3], [0.0, 0.0, 1.0]));
    }
    let structure = builder.build(box_nm);
    let oxygens = structure
        .atoms
        .iter()
        .enumerate()
        .filter(|(_, a)| a.residue_name == "HOH" && a.name == "O")
        .map(|(i, _)| i)
        .collect();
    (lipid_system(structure), oxygens)
}

/// The structure's positions moved by `shift`, each water rebuilt around its oxygen at
/// `oxygens_at` (then moved by `shift` too), wrapped atom by atom.
fn frame_positions(
    system: &BilayerSystem,
    oxygens: &[usize],
    oxygens_at: &[[f64; 3]],
    shift: [f64; 3],
    box_nm: [f64; 3],
) -> Vec<[f64; 3]> {
    let mut positions = system.structure().positions_nm();
    for (&o, &at) in oxygens.iter().zip(oxygens_at) {
        for (k, atom) in water(at, [0.0, 0.0, 1.0]).iter().enumerate() {
            positions[o + k] = atom.2;
        }
    }
    wrapped_atom_by_atom(&shifted(&positions, shift), box_nm)
}

fn layers(definitions: &[(&str, f64, f64)]) -> Vec<LayerDefinition> {
    definitions
        .iter()
        .map(|&(name, from, to)| LayerDefinition::new(name, from, to))
        .collect()
}

/// Asserts that no number of the result is missing or NaN (serde_json writes NaN as null)
/// outside the fields that may legitimately be absent.
fn assert_no_nan(result: &WaterLayers) {
    fn walk(value: &serde_json::Value, key: &str) {
        match value {
            serde_json::Value::Null => assert!(
                [
                    "fit",
                    "residence_time_integral_ps",
                    "residence_time_1_over_e_ps"
                ]
                .contains(&key),
                "{key} is null"
            ),
            serde_json::Value::Array(items) => items.iter().for_each(|v| walk(v, key)),
            serde_json::Value::Object(fields) => fields.iter().for_each(|(k, v)| walk(v, k)),
            _ => {}
        }
    }
    walk(&serde_json::to_value(result).unwrap(), "");
}

#[test]
fn waters_that_stay_read_one_those_that_leave_at_a_known_frame_give_the_step_and_empty_layers_are_empty()
 {
    let box_nm = [4.0, 4.0, 8.0];
    let waters = 40;
    let (system, oxygens) = bilayer_with_waters(box_nm, waters);
    let mut rng = StdRng::seed_from_u64(12);
    let lateral: Vec<[f64; 2]> = (0..waters)
        .map(|_| [rng.random_range(0.0..4.0), rng.random_range(0.0..4.0)])
        .collect();
    // Waters 0–19 stay at z = +1 nm; 20–39 sit at +2 nm for frames 0–9 and at −1 nm after.
    let dt = 2.0;
    let frames: Frames = (0..20)
        .map(|f| {
            let at: Vec<[f64; 3]> = (0..waters)
                .map(|w| {
                    let z = match (w < 20, f < 10) {
                        (true, _) => 1.0,
                        (false, true) => 2.0,
                        (false, false) => -1.0,
                    };
                    [lateral[w][0], lateral[w][1], 4.0 + z]
                })
                .collect();
            let positions = frame_positions(&system, &oxygens, &at, [0.0; 3], box_nm);
            (dt * f as f64, positions, box_nm)
        })
        .collect();
    let definitions = layers(&[
        ("stay", 0.5, 1.5),
        ("leave", 1.5, 2.5),
        ("enter", -1.5, -0.5),
        ("empty", 3.0, 3.5),
    ]);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    let inv_e = std::f64::consts::E.recip();
    for stride in [100, 1] {
        let observable = WaterLayerDynamics::new(
            "water_oxygen",
            oxygens.clone(),
            definitions.clone(),
            15,
            stride,
            vec![(0.0, 10.0)],
        )
        .unwrap();
        let result = run(&system, &frames, observable);
        assert_no_nan(&result);
        assert_eq!((result.waters, result.frames), (40, 20));
        assert_eq!(result.lag_ps.len(), 16);
        assert_eq!(result.lag_ps[1], dt);
        let [stay, leave, enter, empty] = &result.layers[..] else {
            panic!("four layers")
        };
        assert_eq!(stay.residency.len(), 16);
        assert!(stay.residency.iter().all(|&r| r == 1.0), "{stay:?}");
        assert!(stay.msd_nm2.iter().all(|&m| m.abs() < 1e-20));
        assert!(close(stay.mean_initial_waters, 20.0));
        assert!(close(stay.residence_time_integral_ps.unwrap(), 15.0 * dt));
        assert_eq!(stay.residence_time_1_over_e_ps, None);
        let fit = stay.fits[0].fit.unwrap();
        assert!(fit.d_1e7_cm2_s.abs() < 1e-9 && fit.lags == 6, "{fit:?}");

        for layer in [empty].into_iter().chain((stride == 100).then_some(enter)) {
            assert_eq!(layer.origins, 0);
            assert_eq!(layer.mean_initial_waters, 0.0);
            assert!(
                layer.residency.is_empty() && layer.msd_nm2.is_empty(),
                "{layer:?}"
            );
            assert!(layer.msd_pairs.is_empty() && layer.fits[0].fit.is_none());
            assert_eq!(layer.residence_time_integral_ps, None);
            assert_eq!(layer.residence_time_1_over_e_ps, None);
        }

        if stride == 100 {
            // One origin, t₀ = 0: all 20 waters stay for lags 0–9 and are gone from lag 10.
            assert_eq!(leave.origins, 1);
            let step: Vec<f64> = (0..16).map(|k| if k < 10 { 1.0 } else { 0.0 }).collect();
            assert_eq!(leave.residency, step);
            assert_eq!(leave.msd_pairs, vec![20; 10]);
            assert!(close(leave.residence_time_integral_ps.unwrap(), 9.5 * dt));
            let t = leave.residence_time_1_over_e_ps.unwrap();
            assert!(close(t, dt * (9.0 + 1.0 - inv_e)), "{t}");
        } else {
            // Origins 0–9 hold the leavers: N/N₀ = (10 − τ)/10, then 0.
            assert_eq!(leave.origins, 10);
            for (k, &r) in leave.residency.iter().enumerate() {
                let expected = (10.0 - k as f64).max(0.0) / 10.0;
                assert!(close(r, expected), "lag {k}: {r} vs {expected}");
            }
            let pairs: Vec<u64> = (0..10).map(|k| 20 * (10 - k)).collect();
            assert_eq!(leave.msd_pairs, pairs);
            let t = leave.residence_time_1_over_e_ps.unwrap();
            assert!(close(t, dt * (6.0 + (0.4 - inv_e) / 0.1)), "{t}");
            // The waters entering at frame 10 stay: N/N₀ = 1 while origins 10–19 reach the lag.
            assert_eq!((enter.origins, enter.mean_initial_waters), (10, 20.0));
            assert_eq!(enter.residency.len(), 10);
            assert!(enter.residency.iter().all(|&r| close(r, 1.0)));
            assert_eq!(enter.msd_pairs, pairs);
        }
    }
}

#[test]
fn a_random_walk_confined_to_a_layer_gives_four_d_t() {
    let box_nm = [4.0, 4.0, 8.0];
    let (waters, frames_n, dt, d_nm2_ps): (usize, usize, f64, f64) = (1000, 600, 1.0, 0.01);
    let (system, oxygens) = bilayer_with_waters(box_nm, waters);
    let mut rng = StdRng::seed_from_u64(13);
    let step = Normal::new(0.0, (2.0 * d_nm2_ps * dt).sqrt()).unwrap();
    let mut walkers: Vec<[f64; 3]> = (0..waters)
        .map(|_| [rng.random_range(0.0..4.0), rng.random_range(0.0..4.0), 0.0])
        .collect();
    let frames: Frames = (0..frames_n)
        .map(|f| {
            if f > 0 {
                for w in &mut walkers {
                    w[0] += step.sample(&mut rng);
                    w[1] += step.sample(&mut rng);
                }
            }
            // z moves about inside the layer [0.5, 1.5) nm from the centre.
            let at: Vec<[f64; 3]> = walkers
                .iter()
                .map(|w| [w[0], w[1], 4.0 + rng.random_range(0.6..1.4)])
                .collect();
            let positions = frame_positions(&system, &oxygens, &at, [0.0; 3], box_nm);
            (dt * f as f64, positions, box_nm)
        })
        .collect();
    let observable = WaterLayerDynamics::new(
        "water_oxygen",
        oxygens,
        layers(&[("layer", 0.5, 1.5)]),
        40,
        1,
        vec![(2.0, 40.0)],
    )
    .unwrap();
    let result = run(&system, &frames, observable);
    let layer = &result.layers[0];
    assert!(layer.residency.iter().all(|&r| r == 1.0));
    assert_eq!(layer.msd_nm2.len(), 41);
    // Subtracting the centre of mass of all atoms leaves each walker a walk of
    // D (1 − (2f − f²)/N), f the walkers' share of the mass.
    let masses = system.masses_amu();
    let total: f64 = masses.iter().sum();
    let f = masses[system.lipid_atoms().len()..].iter().sum::<f64>() / total;
    let expected_nm2_ps = d_nm2_ps * (1.0 - (2.0 * f - f * f) / waters as f64);
    let fit = layer.fits[0].fit.unwrap();
    assert_eq!(fit.lags, 39);
    let d = fit.d_1e7_cm2_s / 1e5;
    assert!(
        (d / expected_nm2_ps - 1.0).abs() < 0.03,
        "D = {d} nm²/ps, expected {expected_nm2_ps}"
    );
    assert!((fit.d_1e5_cm2_s - fit.d_1e7_cm2_s / 100.0).abs() < 1e-12);
    assert!(fit.intercept_nm2.abs() < 0.01, "{fit:?}");
    let end = layer.msd_nm2[40];
    assert!(
        (end / (4.0 * expected_nm2_ps * 40.0) - 1.0).abs() < 0.04,
        "{end}"
    );
}

#[test]
fn a_water_crossing_the_periodic_boundary_in_x_is_unwrapped() {
    let box_nm = [4.0, 4.0, 8.0];
    let (system, oxygens) = bilayer_with_waters(box_nm, 2);
    // Two waters at ±0.35 nm per frame in x: together 10.15 nm over 30 frames, two and a half
    // box edges each way; their centre of mass, and so the system's, stays put.
    let speed = 0.35;
    let frames: Frames = (0..30)
        .map(|f| {
            let x = speed * f as f64;
            let at = [[3.0 + x, 2.0, 5.0], [1.0 - x, 1.0, 5.0]];
            let positions = frame_positions(&system, &oxygens, &at, [0.0; 3], box_nm);
            (f as f64, positions, box_nm)
        })
        .collect();
    assert!(frames[3].1[oxygens[0]][0] < 1.0, "wrapped into the box");
    let observable = WaterLayerDynamics::new(
        "water_oxygen",
        oxygens.clone(),
        layers(&[("layer", 0.5, 1.5)]),
        20,
        1,
        vec![],
    )
    .unwrap();
    let result = run(&system, &frames, observable);
    let layer = &result.layers[0];
    assert_eq!(layer.msd_nm2.len(), 21);
    for (k, &msd) in layer.msd_nm2.iter().enumerate() {
        let expected = (speed * k as f64).powi(2);
        assert!(
            (msd - expected).abs() < 1e-9,
            "lag {k}: {msd} vs {expected}"
        );
    }
    // The same unwrapping in 3-D, with the finite-size term flagged for a box that is not
    // cubic.
    let diffusion = WaterSelfDiffusion::new(
        "water_oxygen",
        oxygens,
        vec![(1.0, 10.0)],
        Some(YehHummer::tip3p(300.0).unwrap()),
    )
    .unwrap();
    let result = run(&system, &frames, diffusion);
    // Lags up to the end of the fit window, 10 ps: 0 … 10 frames.
    assert_eq!((result.msd_nm2.len(), result.max_lag_ps), (11, 10.0));
    for (k, &msd) in result.msd_nm2.iter().enumerate() {
        let expected = (speed * k as f64).powi(2);
        assert!(
            (msd - expected).abs() < 1e-4 * (1.0 + expected),
            "lag {k}: {msd}"
        );
    }
    let correction = result.finite_size.unwrap();
    assert!(!correction.cubic_box);
    assert!((correction.box_edge_nm - 128f64.cbrt()).abs() < 1e-12);
    assert!(result.conventions.iter().any(|c| c.contains("approximate")));
}

#[test]
fn a_three_dimensional_random_walk_gives_d_within_its_error() {
    let box_nm = [5.0, 5.0, 5.0];
    let (waters, frames_n, dt, d_nm2_ps): (usize, usize, f64, f64) = (500, 500, 1.0, 0.005);
    let (system, oxygens) = bilayer_with_waters(box_nm, waters);
    let mut rng = StdRng::seed_from_u64(14);
    let step = Normal::new(0.0, (2.0 * d_nm2_ps * dt).sqrt()).unwrap();
    let mut walkers: Vec<[f64; 3]> = (0..waters)
        .map(|_| std::array::from_fn(|d| rng.random_range(0.0..box_nm[d])))
        .collect();
    // Every atom drifts together; the drift must not enter D.
    let drift = [0.002, -0.001, 0.0015];
    let frames: Frames = (0..frames_n)
        .map(|f| {
            if f > 0 {
                for w in &mut walkers {
                    for x in w.iter_mut() {
                        *x += step.sample(&mut rng);
                    }
                }
            }
            let shift = drift.map(|v| v * dt * f as f64);
            let positions = frame_positions(&system, &oxygens, &walkers, shift, box_nm);
            (dt * f as f64, positions, box_nm)
        })
        .collect();
    let yeh_hummer = YehHummer::new(300.0, 0.321).unwrap();
    let diffusion =
        WaterSelfDiffusion::new("water_oxygen", oxygens, vec![(5.0, 50.0)], Some(yeh_hummer))
            .unwrap();
    let result = run(&system, &frames, diffusion);
    assert_eq!((result.waters, result.frames), (500, 500));
    let masses = system.masses_amu();
    let lipid_atoms = system.lipid_atoms().len();
    let f = masses[lipid_atoms..].iter().sum::<f64>() / masses.iter().sum::<f64>();
    let expected = d_nm2_ps * (1.0 - (2.0 * f - f * f) / waters as f64) * 1e3;
    let fit = result.fits[0].fit.unwrap();
    assert_eq!(fit.lags, 46);
    let error = fit.standard_error_1e5_cm2_s.unwrap();
    assert!(error < 0.05 * expected, "{fit:?}");
    assert!(
        (fit.d_pbc_1e5_cm2_s - expected).abs() < 3.0 * error,
        "D = {} ± {error}, expected {expected}",
        fit.d_pbc_1e5_cm2_s
    );
    let correction = result.finite_size.unwrap();
    assert!(correction.cubic_box && (correction.box_edge_nm - 5.0).abs() < 1e-12);
    assert!((correction.correction_1e5_cm2_s - yeh_hummer.correction_1e5_cm2_s(5.0)).abs() < 1e-15);
    let d_infinite = fit.d_infinite_1e5_cm2_s.unwrap();
    assert!((d_infinite - fit.d_pbc_1e5_cm2_s - correction.correction_1e5_cm2_s).abs() < 1e-12);
}

#[test]
fn the_yeh_hummer_term_has_its_hand_computed_value() {
    // ξ k_B T / (6π η L) at 300 K, η = 0.321 mPa·s, L = 3 nm:
    // 2.837297 × 1.380649e-23 J/K × 300 K = 1.175193e-20 J;
    // 6π × 3.21e-4 Pa·s × 3e-9 m = 1.815213e-11 Pa·s·m;
    // ratio 6.474138e-10 m²/s = 6.474138e-6 cm²/s = 0.6474138 × 10⁻⁵ cm²/s.
    let term = YehHummer::tip3p(300.0).unwrap().correction_1e5_cm2_s(3.0);
    assert!((term - 0.647_413_8).abs() < 1e-6, "{term}");
    // It scales as T / (η L).
    let other = YehHummer::new(303.0, 0.321)
        .unwrap()
        .correction_1e5_cm2_s(4.0);
    assert!((other - term * 303.0 / 300.0 * 3.0 / 4.0).abs() < 1e-12);
    assert!(YehHummer::new(300.0, 0.0).is_err() && YehHummer::new(f64::NAN, 0.3).is_err());
}

#[test]
fn water_observables_refuse_bad_groups_parameters_and_frames() {
    let box_nm = [4.0, 4.0, 8.0];
    let (system, oxygens) = bilayer_with_waters(box_nm, 3);
    let whole_waters = atoms_of(system.structure(), "HOH");
    let one_layer = || layers(&[("layer", 0.5, 1.5)]);
    let mut by_atoms =
        WaterLayerDynamics::new("water", whole_waters.clone(), one_layer(), 5, 1, vec![]).unwrap();
    let error = Pass::new(&system, vec![&mut by_atoms]).err().unwrap();
    assert!(error.to_string().contains("several atoms"), "{error}");
    let mut diffusion = WaterSelfDiffusion::new("water", whole_waters, vec![], None).unwrap();
    assert!(Pass::new(&system, vec![&mut diffusion]).is_err());
    for (definitions, max_lag, stride, windows) in [
        (vec![], 5, 1, vec![]),
        (layers(&[("a", 1.0, 1.0)]), 5, 1, vec![]),
        (layers(&[("a", 0.0, 1.0), ("a", 1.0, 2.0)]), 5, 1, vec![]),
        (one_layer(), 0, 1, vec![]),
        (one_layer(), 5, 0, vec![]),
        (one_layer(), 5, 1, vec![(2.0, 1.0)]),
    ] {
        assert!(
            WaterLayerDynamics::new("w", oxygens.clone(), definitions, max_lag, stride, windows)
                .is_err()
        );
    }
    assert!(WaterSelfDiffusion::new("w", oxygens.clone(), vec![(-1.0, 1.0)], None).is_err());

    let at = [[1.0, 1.0, 5.0], [2.0, 2.0, 5.0], [3.0, 3.0, 5.0]];
    let positions = frame_positions(&system, &oxygens, &at, [0.0; 3], box_nm);
    let inputs: Vec<FrameInput> = [0.0, 1.0, 2.5]
        .iter()
        .map(|&t| FrameInput::new(t, &positions, box_nm))
        .collect();
    let mut layers_observable =
        WaterLayerDynamics::new("w", oxygens.clone(), one_layer(), 5, 1, vec![]).unwrap();
    let error = analyze(&system, inputs.clone(), vec![&mut layers_observable]).unwrap_err();
    assert!(
        matches!(error, AnalysisError::Frame { index: 2, .. }),
        "{error}"
    );
    let mut diffusion = WaterSelfDiffusion::new("w", oxygens.clone(), vec![], None).unwrap();
    let error = analyze(&system, inputs, vec![&mut diffusion]).unwrap_err();
    assert!(
        matches!(error, AnalysisError::Frame { index: 2, .. }),
        "{error}"
    );
    let mut single = WaterLayerDynamics::new("w", oxygens, one_layer(), 5, 1, vec![]).unwrap();
    analyze(
        &system,
        [FrameInput::new(0.0, &positions, box_nm)],
        vec![&mut single],
    )
    .unwrap();
    assert!(matches!(
        single.conclude(),
        Err(AnalysisError::NotEnoughFrames { needed: 2, got: 1 })
    ));
}

/// Waters inside an exclusion region are in no layer: a pore (a cylinder across the lateral
/// boundary) leaves its waters out of the layer it crosses, and a water that moves into it
/// leaves the layer; a whole-slab region empties the layer it covers.
#[test]
fn waters_in_an_exclusion_region_are_in_no_layer() {
    let box_nm = [4.0, 4.0, 8.0];
    let waters = 40;
    let (system, oxygens) = bilayer_with_waters(box_nm, waters);
    // Waters 0–9 at x = 3.9 (0.2 nm from the pore axis at x = 0.1 across the boundary),
    // 10–19 far from it, 20–29 far for frames 0–4 and inside after; 30–39 at z = −2.
    let dt = 1.0;
    let frames: Frames = (0..10)
        .map(|f| {
            let at: Vec<[f64; 3]> = (0..waters)
                .map(|w| {
                    let (x, z) = match w {
                        0..10 => (3.9, 1.0),
                        10..20 => (2.0, 1.0),
                        20..30 if f < 5 => (2.0, 1.0),
                        20..30 => (0.3, 1.0),
                        _ => (2.0, -2.0),
                    };
                    [x, 0.05, 4.0 + z]
                })
                .collect();
            let positions = frame_positions(&system, &oxygens, &at, [0.0; 3], box_nm);
            (dt * f as f64, positions, box_nm)
        })
        .collect();
    let pore = ExclusionRegion {
        slab: LayerDefinition::new("pore", 0.5, 1.5),
        pore: Some(([0.1, 0.05], 0.5)),
    };
    let below = ExclusionRegion {
        slab: LayerDefinition::new("below", -2.5, -1.5),
        pore: None,
    };
    let observable = WaterLayerDynamics::new(
        "water_oxygen",
        oxygens,
        layers(&[("layer", 0.5, 1.5), ("low", -2.5, -1.5)]),
        4,
        1,
        vec![(0.0, 4.0)],
    )
    .unwrap()
    .excluding(vec![pore, below])
    .unwrap();
    let result = run(&system, &frames, observable);
    let [layer, low] = &result.layers[..] else {
        panic!("two layers")
    };
    // Origins 0–4 hold waters 10–29 (20), origins 5–9 waters 10–19 (10): mean N₀ 15.
    assert!(
        (layer.mean_initial_waters - 15.0).abs() < 1e-12,
        "{layer:?}"
    );
    // From origin 4, waters 20–29 leave at lag 1: N/N₀ = 10/20 there.
    assert!(
        layer.residency[1] < 1.0 && layer.residency[0] == 1.0,
        "{layer:?}"
    );
    assert_eq!((low.origins, low.mean_initial_waters), (0, 0.0), "{low:?}");
    assert!(
        result
            .conventions
            .iter()
            .any(|c| c.contains("exclusion region"))
    );
    assert!(
        WaterLayerDynamics::new("o", vec![], layers(&[("l", 0.0, 1.0)]), 1, 1, vec![])
            .unwrap()
            .excluding(vec![ExclusionRegion {
                slab: LayerDefinition::new("bad", 0.0, 1.0),
                pore: Some(([0.0, 0.0], -1.0)),
            }])
            .is_err()
    );
}
