//! The LAMMPS deck of `cpd::lammps_export` against this engine: LAMMPS `run 0` on the exported
//! scene must give every particle our force (`Simulation::forces`) and our energies to the
//! error of the bond table, and start from our positions bit for bit.
//!
//! LAMMPS is `$CPDMD_LMP`, else `bench/lammps/.venv/bin/lmp` (`bash bench/lammps/setup.sh`),
//! else `lmp` on PATH; when none exists the comparisons print "skipped: LAMMPS not found (...)"
//! and pass. A `CPDMD_LMP` that names no executable is an error, not a skip.
//!
//! Tolerance. LAMMPS's intercellular term (`lj/expand`) is analytic like ours; its
//! intracellular term (Eq. 2.1b) is the linear interpolation of the table between knots
//! r_k, r_k + h, which errs at fraction t by at most t(1−t)h²/2 · max|F''| in the force and
//! t(1−t)h²/2 · max|E''| in the energy (the spring is linear in F, and its kink at ξ sits on a
//! knot). With F = 4ε(12σ¹²r⁻¹³ − 6σ⁶r⁻⁷): |F''| ≤ 4ε(2184σ¹²r_k⁻¹⁵ + 336σ⁶r_k⁻⁹) and
//! |E''| ≤ 4ε(156σ¹²r_k⁻¹⁴ + 42σ⁶r_k⁻⁸) + k on the interval. A particle's tolerance is that bound
//! summed over its nine bonds, plus 1e-10 of the sum of |pair forces| on it for the different
//! summation orders (LAMMPS prints 17 digits, so its output adds nothing); an energy's, the
//! bound summed over all bonds (intracellular) or 1e-10 relative (intercellular).

use cpd::integrator::{IntegratorSettings, Simulation};
use cpd::lammps_export::{
    BOND_TABLE_FILE, DATA_FILE, INPUT_FILE, LammpsDeck, LammpsRun, LammpsScene, RESTART_FILES,
    TRAJECTORY_FILE, continuation_input, export,
};
use cpd::params::{Dynamics, ModelParameters, PARTICLES_PER_CELL};
use cpd::potential::Potentials;
use cpd::scene::{cylindrical_aggregate, equilibrate, fusion_pair, spherical_aggregate};
use cpd::system::ParticleState;
use std::path::{Path, PathBuf};
use std::process::Command;

fn never() -> bool {
    false
}

/// Two aggregates equilibrated apart for 0.3 T (seeds 1 and 2), their closest particle centres
/// 1 σ apart, as `cpd.fusion` places them.
fn pair_of(first: ParticleState, second: ParticleState) -> ParticleState {
    let relax = |state, seed| {
        equilibrate(
            state,
            ModelParameters::default(),
            IntegratorSettings::default(),
            seed,
            0.3,
            &never,
        )
        .unwrap()
    };
    fusion_pair(&relax(first, 1), &relax(second, 2), 1.0)
}

fn spheres() -> ParticleState {
    pair_of(spherical_aggregate(12, 1), spherical_aggregate(10, 2))
}

/// Two cylinders of radius 2.5 (5 cells a layer), periodic along z with L = 3 lattice layers
/// (6.2 σ).
fn cylinders() -> ParticleState {
    pair_of(
        cylindrical_aggregate(2.5, 6.0, 1),
        cylindrical_aggregate(2.5, 6.0, 2),
    )
}

/// Minimum-image separation of particles i and j.
fn separation(state: &ParticleState, i: usize, j: usize) -> [f64; 3] {
    let (a, b) = (state.position(i), state.position(j));
    std::array::from_fn(|axis| state.bounds.wrap_delta(axis, a[axis] - b[axis]))
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Pair regimes of a scene: intracellular pairs beyond ξ, intercellular pairs within r_c (all,
/// and between the two aggregates), pairs whose minimum image crosses a periodic boundary.
#[derive(Debug, Default)]
struct Regimes {
    stretched_bonds: usize,
    inter_within_cut: usize,
    between_aggregates_within_cut: usize,
    across_periodic_boundary: usize,
}

fn regimes(state: &ParticleState, p: &ModelParameters) -> Regimes {
    let mut r = Regimes::default();
    for i in 0..state.len() {
        for j in i + 1..state.len() {
            let d = separation(state, i, j);
            let dist = norm(d);
            let crosses = (0..3).any(|axis| {
                let raw = state.position(i)[axis] - state.position(j)[axis];
                raw != d[axis]
            });
            let same_cell = ParticleState::cell_of(i) == ParticleState::cell_of(j);
            if same_cell {
                r.stretched_bonds += usize::from(dist > p.cell_diameter);
            } else if dist < p.cutoff_inter {
                r.inter_within_cut += 1;
                r.between_aggregates_within_cut +=
                    usize::from(state.aggregate_of_particle(i) != state.aggregate_of_particle(j));
            }
            if crosses && (same_cell || dist < p.cutoff_inter) {
                r.across_periodic_boundary += 1;
            }
        }
    }
    r
}

/// Per particle, the table's force bound over its bonds and Σ|f_ij| over all its pairs; and
/// the table's bound on the intracellular energy.
struct Bounds {
    force: Vec<f64>,
    abs_force_sum: Vec<f64>,
    intra_energy: f64,
}

fn bounds(state: &ParticleState, p: &ModelParameters, deck: &LammpsDeck) -> Bounds {
    let potentials = Potentials::new(p);
    let n = state.len();
    let (lo, h) = (deck.table.first_knot, deck.table.spacing);
    let four_eps = 4.0 * p.epsilon_intra;
    let (s6, s12) = (p.sigma_intra.powi(6), p.sigma_intra.powi(12));
    let mut b = Bounds {
        force: vec![0.0; n],
        abs_force_sum: vec![0.0; n],
        intra_energy: 0.0,
    };
    for i in 0..n {
        for j in i + 1..n {
            let r = norm(separation(state, i, j));
            let f = if ParticleState::cell_of(i) == ParticleState::cell_of(j) {
                assert!(
                    r > lo && r < deck.table.last_knot(),
                    "bond {r} off the table"
                );
                let k = ((r - lo) / h).floor();
                let rk = lo + k * h;
                let t = (r - rk) / h;
                let w = t * (1.0 - t) * h * h / 2.0;
                let f2 = four_eps * (2184.0 * s12 * rk.powi(-15) + 336.0 * s6 * rk.powi(-9));
                let e2 =
                    four_eps * (156.0 * s12 * rk.powi(-14) + 42.0 * s6 * rk.powi(-8)) + p.spring;
                b.force[i] += w * f2;
                b.force[j] += w * f2;
                b.intra_energy += w * e2;
                potentials.intra(r * r).force_over_r * r
            } else if r < p.cutoff_inter {
                potentials.inter(r * r).force_over_r * r
            } else {
                0.0
            };
            b.abs_force_sum[i] += f.abs();
            b.abs_force_sum[j] += f.abs();
        }
    }
    b
}

/// Where LAMMPS is, or why there is none.
fn find_lammps() -> Result<PathBuf, String> {
    if let Some(path) = std::env::var_os("CPDMD_LMP") {
        let path = PathBuf::from(path);
        assert!(
            path.is_file(),
            "CPDMD_LMP = {} is not a file",
            path.display()
        );
        return Ok(path);
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/lammps/.venv/bin/lmp");
    if venv.is_file() {
        return Ok(venv);
    }
    std::env::var_os("PATH")
        .iter()
        .flat_map(std::env::split_paths)
        .map(|dir| dir.join("lmp"))
        .find(|candidate| candidate.is_file())
        .ok_or_else(|| {
            "CPDMD_LMP unset, no bench/lammps/.venv/bin/lmp (bash bench/lammps/setup.sh), no lmp \
             on PATH"
                .into()
        })
}

/// What `run 0` of the exported deck gave.
struct LammpsRun0 {
    version: String,
    position: Vec<[f64; 3]>,
    molecule: Vec<usize>,
    force: Vec<[f64; 3]>,
    potential_energy: f64,
    intercellular_energy: f64,
    intracellular_energy: f64,
}

/// Runs the deck (with `run 0`) plus one `write_dump` of the forces, in `dir`.
fn run_zero(lmp: &Path, deck: &LammpsDeck, dir: &Path) -> LammpsRun0 {
    std::fs::create_dir_all(dir).unwrap();
    deck.write_into(dir).unwrap();
    let mut input = deck.input.clone();
    input.push_str(
        "write_dump all custom forces.dump id mol x y z fx fy fz modify sort id format float %.17g\n",
    );
    std::fs::write(dir.join(INPUT_FILE), input).unwrap();
    let out = Command::new(lmp)
        .args([
            "-in",
            INPUT_FILE,
            "-log",
            "log.lammps",
            "-screen",
            "none",
            "-nocite",
        ])
        .current_dir(dir)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", lmp.display()));
    let log = std::fs::read_to_string(dir.join("log.lammps")).unwrap_or_default();
    assert!(
        out.status.success(),
        "LAMMPS failed in {}:\n{}\n{}",
        dir.display(),
        log.lines().rev().take(30).collect::<Vec<_>>().join("\n"),
        String::from_utf8_lossy(&out.stderr)
    );
    let version = log
        .lines()
        .find_map(|l| l.strip_prefix("LAMMPS ("))
        .map(|v| v.trim_end_matches(')').to_string())
        .unwrap_or_default();
    let lines: Vec<&str> = log.lines().collect();
    let header = lines
        .iter()
        .position(|l| l.split_whitespace().next() == Some("Step"))
        .expect("thermo header");
    let columns: Vec<&str> = lines[header].split_whitespace().collect();
    let values: Vec<f64> = lines[header + 1]
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let thermo = |name: &str| values[columns.iter().position(|c| *c == name).unwrap()];
    let dump = std::fs::read_to_string(dir.join("forces.dump")).unwrap();
    let atoms = dump.lines().skip_while(|l| !l.starts_with("ITEM: ATOMS"));
    let mut run = LammpsRun0 {
        version,
        position: vec![],
        molecule: vec![],
        force: vec![],
        potential_energy: thermo("PotEng"),
        intercellular_energy: thermo("E_vdwl"),
        intracellular_energy: thermo("E_bond"),
    };
    for (k, line) in atoms.skip(1).enumerate() {
        let v: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(v[0].parse::<usize>().unwrap(), k + 1, "dump sorted by id");
        run.molecule.push(v[1].parse().unwrap());
        let num = |c: usize| v[c].parse::<f64>().unwrap();
        run.position.push([num(2), num(3), num(4)]);
        run.force.push([num(5), num(6), num(7)]);
    }
    run
}

/// Exports `state`, runs LAMMPS `run 0` on it and checks every force and energy against ours.
fn compare_with_lammps(label: &str, state: ParticleState) {
    let lmp = match find_lammps() {
        Ok(lmp) => lmp,
        Err(why) => {
            println!("skipped: LAMMPS not found ({why})");
            return;
        }
    };
    let (params, settings) = (ModelParameters::default(), IntegratorSettings::default());
    let seen = regimes(&state, &params);
    eprintln!("{label}: {} particles, {seen:?}", state.len());
    assert!(seen.stretched_bonds >= 10 && seen.inter_within_cut >= 10);
    assert!(seen.between_aggregates_within_cut >= 1);
    if state.bounds.periodic.contains(&true) {
        assert!(seen.across_periodic_boundary >= 10, "{seen:?}");
    }
    let scene = LammpsScene {
        state: &state,
        params: &params,
        settings: &settings,
        seed: 3,
    };
    let run = LammpsRun {
        steps: 0,
        thermo_every_steps: 1,
        dump_every_steps: 1,
        restart_every_steps: 0,
    };
    let deck = export(&scene, &run).unwrap();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("lammps_export_{label}"));
    let lammps = run_zero(&lmp, &deck, &dir);
    assert!(
        lammps.version.starts_with("22 Jul 2025"),
        "{}",
        lammps.version
    );
    assert_eq!(lammps.position.len(), state.len());
    for (i, p) in lammps.position.iter().enumerate() {
        let ours = state.position(i);
        assert_eq!(*p, ours, "particle {i}: LAMMPS starts from our bits");
        assert_eq!(lammps.molecule[i], i / PARTICLES_PER_CELL + 1);
    }
    let (f, energies) = Simulation::new(state.clone(), params, settings, 3, 0).forces();
    let b = bounds(&state, &params, &deck);
    let (mut max_d, mut sum_d2, mut sum_f2, mut worst_ratio, mut worst) =
        (0.0f64, 0.0, 0.0, 0.0f64, 0);
    for (i, theirs) in lammps.force.iter().enumerate() {
        let ours = [f[0][i], f[1][i], f[2][i]];
        let d = norm(std::array::from_fn(|a| ours[a] - theirs[a]));
        let tolerance = b.force[i] + 1e-10 * (1.0 + b.abs_force_sum[i]);
        max_d = max_d.max(d);
        sum_d2 += d * d;
        sum_f2 += norm(ours).powi(2);
        if d / tolerance > worst_ratio {
            (worst_ratio, worst) = (d / tolerance, i);
        }
    }
    let n = state.len() as f64;
    let (rms_d, rms_f) = ((sum_d2 / n).sqrt(), (sum_f2 / n).sqrt());
    let d_inter = energies.intercellular - lammps.intercellular_energy;
    let d_intra = energies.intracellular - lammps.intracellular_energy;
    let d_total = energies.intercellular + energies.intracellular - lammps.potential_energy;
    let tol_inter = 1e-10 * (1.0 + energies.intercellular.abs());
    let tol_intra = b.intra_energy + 1e-10 * (1.0 + energies.intracellular.abs());
    eprintln!(
        "{label} vs LAMMPS {}: max |ΔF| = {max_d:.3e}, RMS ΔF = {rms_d:.3e} ({:.2e} of the force \
         RMS {rms_f:.3}), worst |ΔF|/tolerance = {worst_ratio:.3} (particle {worst}); \
         E_inter = {:.10} ΔE_inter = {d_inter:.3e} (tol {tol_inter:.1e}), E_intra = {:.10} \
         ΔE_intra = {d_intra:.3e} (table bound {tol_intra:.2e}), ΔE_total = {d_total:.3e}",
        lammps.version,
        rms_d / rms_f,
        energies.intercellular,
        energies.intracellular,
    );
    assert!(
        worst_ratio <= 1.0,
        "{label}: particle {worst} differs from LAMMPS beyond the table error"
    );
    assert!(d_inter.abs() <= tol_inter, "{label}: intercellular energy");
    assert!(d_intra.abs() <= tol_intra, "{label}: intracellular energy");
    assert!(
        d_total.abs() <= tol_inter + tol_intra,
        "{label}: total energy"
    );
}

#[test]
fn lammps_run_zero_gives_our_forces_on_two_spheres() {
    compare_with_lammps("spheres", spheres());
}

#[test]
fn lammps_run_zero_gives_our_forces_on_two_periodic_cylinders() {
    compare_with_lammps("cylinders", cylinders());
}

/// Without LAMMPS: the files say what the scene and the model are.
#[test]
fn the_deck_carries_the_scene_and_the_model() {
    let state = cylinders();
    let params = ModelParameters::default();
    let settings = IntegratorSettings::default();
    let scene = LammpsScene {
        state: &state,
        params: &params,
        settings: &settings,
        seed: 7,
    };
    let run = LammpsRun {
        steps: 5000,
        thermo_every_steps: 100,
        dump_every_steps: 1000,
        restart_every_steps: 0,
    };
    let deck = export(&scene, &run).unwrap();
    let cells = state.cells();
    assert!(deck.data.contains(&format!(
        "\n{} atoms\n2 atom types\n{} bonds\n",
        10 * cells,
        45 * cells
    )));
    assert!(
        deck.data
            .contains(&format!("0 {} zlo zhi", state.bounds.lengths[2]))
    );
    for line in [
        "boundary m m p",
        "pair_style lj/expand 6\n",
        "pair_coeff * * 40 5 -4.5\n",
        "neighbor 0.8 bin",
        "fix cpd all brownian 1 7 gamma_t 1 rng gaussian",
        "timestep 0.0001\n",
        "thermo 100\n",
        "dump trajectory all custom 1000 lammps_trajectory.dump id mol type x y z",
        "run 5000",
        &format!("read_data {DATA_FILE}"),
        &format!("bond_coeff 1 {BOND_TABLE_FILE} CPD_INTRA"),
        &format!("bond_style table linear {}\n", deck.table.knots),
    ] {
        assert!(
            deck.input.contains(line),
            "input lacks {line:?}:\n{}",
            deck.input
        );
    }
    // ξ = 2 is a knot, and the table reaches the ghost cutoff: the longest bond provided for.
    let xi_knot = ((2.0 - deck.table.first_knot) / deck.table.spacing).round() as usize;
    assert!((deck.table.knot(xi_knot) - 2.0).abs() < 1e-12);
    assert!(deck.table.last_knot() >= deck.ghost_cutoff - 1e-12 && deck.ghost_cutoff > 4.5);
    assert_eq!(
        deck.bond_table
            .lines()
            .filter(|l| l.starts_with(char::is_numeric))
            .count(),
        deck.table.knots
    );
    assert!(deck.differences.iter().any(|d| d.contains("streams")));
    // Seeds LAMMPS cannot take, and a model without the spring, are refused.
    for seed in [0, 900_000_001] {
        let err = export(&LammpsScene { seed, ..scene }, &run).unwrap_err();
        assert!(err.contains("seed"), "{err}");
    }
    let loose = ModelParameters {
        spring: 0.0,
        ..params
    };
    let err = export(
        &LammpsScene {
            params: &loose,
            ..scene
        },
        &run,
    )
    .unwrap_err();
    assert!(err.contains("spring"), "{err}");
}

/// Inertial dynamics: `fix nve` + `fix langevin kT kT damp seed` in place of `fix brownian`,
/// the mass in Masses, kT = kt·Dμ, and the velocities our run of the scene starts from (the
/// Maxwell–Boltzmann draw `Simulation::new` makes for the seed) in Velocities, to the bit.
#[test]
fn an_inertial_deck_carries_the_mass_damping_time_and_starting_velocities() {
    let state = spheres();
    let params = ModelParameters {
        kt: 0.75,
        dynamics: Dynamics::Langevin {
            mass: 2.5,
            damping_time: 0.5,
        },
        ..ModelParameters::default()
    };
    let settings = IntegratorSettings::default();
    let scene = LammpsScene {
        state: &state,
        params: &params,
        settings: &settings,
        seed: 7,
    };
    let run = LammpsRun {
        steps: 100,
        thermo_every_steps: 10,
        dump_every_steps: 50,
        restart_every_steps: 0,
    };
    let deck = export(&scene, &run).unwrap();
    assert!(!deck.input.contains("brownian"), "{}", deck.input);
    for line in [
        "fix cpd all nve\n",
        "fix thermostat all langevin 0.75 0.75 0.5 7\n",
    ] {
        assert!(
            deck.input.contains(line),
            "input lacks {line:?}:\n{}",
            deck.input
        );
    }
    assert!(
        deck.data.contains("\nMasses\n\n1 2.5\n2 2.5\n"),
        "{}",
        &deck.data[..400]
    );
    let ours = Simulation::new(state.clone(), params, settings, 7, 0);
    let v = ours.state().velocities.as_ref().unwrap();
    let section = deck.data.split("\nVelocities\n\n").nth(1).unwrap();
    let rows: Vec<Vec<f64>> = section
        .lines()
        .take_while(|l| !l.is_empty())
        .map(|l| l.split(' ').map(|w| w.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), state.len());
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(
            row[..],
            [(i + 1) as f64, v.x[i], v.y[i], v.z[i]],
            "particle {i}"
        );
    }
    assert!(deck.differences.iter().any(|d| d.contains("BAOAB")));
}

/// The steps of every frame of a LAMMPS text dump.
fn dump_steps(dump: &str) -> Vec<u64> {
    let lines: Vec<&str> = dump.lines().collect();
    lines
        .windows(2)
        .filter(|w| w[0].starts_with("ITEM: TIMESTEP"))
        .map(|w| w[1].trim().parse().unwrap())
        .collect()
}

#[test]
fn a_run_continued_from_its_restart_file_ends_at_the_same_step() {
    let lmp = match find_lammps() {
        Ok(lmp) => lmp,
        Err(why) => {
            println!("skipped: LAMMPS not found ({why})");
            return;
        }
    };
    let state = spheres();
    let (params, settings) = (ModelParameters::default(), IntegratorSettings::default());
    let scene = LammpsScene {
        state: &state,
        params: &params,
        settings: &settings,
        seed: 3,
    };
    let deck_of = |steps| {
        let run = LammpsRun {
            steps,
            thermo_every_steps: 50,
            dump_every_steps: 50,
            restart_every_steps: 50,
        };
        export(&scene, &run).unwrap()
    };
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("lammps_export_continued");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let lammps = |input: &str| {
        std::fs::write(dir.join(INPUT_FILE), input).unwrap();
        let out = Command::new(&lmp)
            .args([
                "-in",
                INPUT_FILE,
                "-log",
                "log.lammps",
                "-screen",
                "none",
                "-nocite",
            ])
            .current_dir(&dir)
            .output()
            .unwrap();
        let log = std::fs::read_to_string(dir.join("log.lammps")).unwrap_or_default();
        assert!(out.status.success(), "LAMMPS failed:\n{log}");
    };
    // A run of 100 steps stands for one interrupted at step 100: its last restart is there.
    let first = deck_of(100);
    first.write_into(&dir).unwrap();
    lammps(&first.input);
    let newest = RESTART_FILES
        .iter()
        .max_by_key(|f| std::fs::metadata(dir.join(f)).unwrap().modified().unwrap())
        .unwrap();
    lammps(&continuation_input(&deck_of(200).input, newest));
    let dump = std::fs::read_to_string(dir.join(TRAJECTORY_FILE)).unwrap();
    // The continued run writes its starting step again.
    assert_eq!(dump_steps(&dump), vec![0, 50, 100, 100, 150, 200]);
}
