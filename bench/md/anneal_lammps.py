#!/usr/bin/env python3
"""Silica annealing speed: this engine against LAMMPS on the same 6,600-atom BKS melt, side by side.

    cargo build --release -p md --example silica_anneal
    bash bench/lammps/setup.sh        # only if neither target/peers-venv nor bench/lammps/.venv has LAMMPS
    python3 bench/md/anneal_lammps.py --steps 300 --repeat 2 --no-wall
      # output of 2026-12-25: bench/md/results/anneal_lammps_2026-12-25.txt (BENCHMARKS.md)

One configuration: 2,200 SiO2 (6,600 atoms) placed at random at 2.2 g/cm3 by this engine's own
placement (md::annealing::SilicaPlacement, seed 1, Si-Si 2.8 / Si-O 1.4 / O-O 2.0 A minimum
separations) in 62 x 62 x 25.96 A, no pore. The cargo example `silica_anneal lammps-bench`
writes it, with the Maxwell-Boltzmann velocities of step 0 at 7000 K, as a LAMMPS data file,
and then times the engine's melt on it. The same file is LAMMPS's start.

The model on both sides:
  * BKS Buckingham part A exp(-r/rho) - C/r^6 (Si-O, O-O; Si-Si none), truncated and shifted to
    zero at 5.5 A. LAMMPS: pair_style buck/coul/long 5.5 with pair_modify shift yes (the
    shift applies to the Buckingham part only).
  * the engine's short-distance repair (an r^-12 wall joined C1 below 1.2 A Si-O, 1.6 A O-O):
    in LAMMPS a pair_style lepton term overlaid (hybrid/overlay) with a per-pair cutoff at the
    joining distance, whose expression is wall - Buckingham, so the sum is the engine's pair
    potential exactly (engine/md/tests/bks.rs checks the same Lepton algebra to 1e-14).
    `--no-wall` also times plain buck/coul/long, to show what the overlay costs.
  * Coulomb, Si +2.4 e, O -1.2 e: real space erfc(alpha r)/r cut at 5.5 A, reciprocal space on a
    mesh. Engine: smooth PME, alpha from erfc(alpha 5.5 A) = 1e-5, a 90 x 90 x 40 grid (<= 0.7 A),
    B-splines of order 5. LAMMPS: kspace_style pppm (ik differentiation) with the engine's alpha
    (kspace_modify gewald), the same mesh and order 5; LAMMPS's own estimate of its relative force
    accuracy is printed. --accuracies (1e-4 1e-5) adds LAMMPS rows at those pppm accuracies with
    its own alpha and mesh. A reference run 0 (Coulomb real space to 12 A, pppm 1e-9, order 7,
    pair_modify table 0) gives the converged Coulomb energy of step 0 for every row to be measured
    against, and the engine also prints its step-0 Coulomb energy on finer grids at its alpha.
    The timed LAMMPS runs keep LAMMPS's default coul/long table (pair_modify table 12).
  * dynamics: 1 fs, Langevin NVT at 7000 K, friction 5/ps. Engine: its BAOAB (OpenMM's
    LangevinMiddle) step, counter-based noise, pair lists rebuilt every 10 steps (as silica.anneal
    does) and otherwise when an atom moved half the 0.8 A buffer. LAMMPS: fix nve + fix langevin
    7000 7000 0.2 (damp 0.2 ps), neighbor 0.8 bin, every 1 delay 0 check yes; thermo every 10
    steps. The noise differs, so trajectories part after the first step; the step-0 energies are
    the like-for-like check, the 10-step means over the run a loose one.

Threads: the engine on a rayon pool of --threads (2); LAMMPS on --threads MPI ranks (MPICH wheel,
mpirun -np 2) and, as a second row, one rank with --threads OpenMP threads (-sf omp -pk omp 2).
On a machine whose cores are shared with other work these timings are noisy: the script prints
the load average before and after, and --repeat alternates the engines and keeps every run.
"""
import argparse
import math
import os
import re
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
VENVS = [os.path.join(ROOT, "target", "peers-venv"), os.path.join(ROOT, "bench", "lammps", ".venv")]

# BKS (van Beest, Kramer & van Santen 1990), eV and A, and the engine's repair (md::buckingham).
SI_O = (18003.7572, 4.87318, 133.5381)
O_O = (1388.7730, 2.76000, 175.0000)
CUTOFF = 5.5
WALL_SI_O, WALL_O_O = 1.2, 1.6
KJ_PER_MOL_PER_EV = 1.602176634e-19 * 6.02214076e23 / 1000.0


def find_venv(requested):
    """The venv whose site-packages has LAMMPS's lmp: --venv, else target/peers-venv, else
    bench/lammps/.venv (bench/lammps/setup.sh makes the latter). LMP=/path/to/lmp overrides."""
    for venv in [requested] if requested else VENVS:
        for root, _dirs, files in os.walk(os.path.join(venv, "lib")):
            if "lmp" in files and root.endswith(os.path.join("site-packages", "lammps")):
                return venv, os.path.join(root, "lmp")
    if os.environ.get("LMP"):
        return os.path.dirname(os.path.dirname(os.environ["LMP"])), os.environ["LMP"]
    sys.exit("no LAMMPS: run `bash bench/lammps/setup.sh` (or pass --venv, or set LMP=/path/to/lmp)")


def lmp_env(venv, threads):
    env = dict(os.environ)
    lib = os.path.join(venv, "lib")
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env["OMP_NUM_THREADS"] = str(threads)
    env["OMP_WAIT_POLICY"] = "passive"
    return env


def load():
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


# ----------------------------------------------------------------------------- the engine
def run_engine(example, data, steps, threads):
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    p = subprocess.run([example, "lammps-bench", data, str(steps)], env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{example} lammps-bench failed:\n{p.stdout}\n{p.stderr[-3000:]}")
    out = {}
    for line in p.stdout.splitlines():
        if line.startswith("BENCH "):
            words = line.split()[1:]
            key = words[0]
            fields = {}
            i = 1
            while i < len(words):
                name = words[i]
                values = []
                i += 1
                while i < len(words) and re.fullmatch(r"[-+0-9.eE]+", words[i]):
                    values.append(float(words[i]))
                    i += 1
                fields[name] = values[0] if len(values) == 1 else values
            if key == "finer_pme":
                out.setdefault("finer_pme_all", []).append(fields)
            out[key] = fields
    return out


# ----------------------------------------------------------------------------- LAMMPS
def lepton_wall(a, b, c, rw):
    """wall(r) - [A exp(-b r) - C/r^6] for r < rw (eV, A): with the overlaid buck (shifted), the
    engine's V(r) = V(rw) + D[(rw/r)^12 - 1], D = -rw phi'(rw)/12; zero at rw."""
    return (f"pw + d*(({rw}/r)^12-1) - ({a}*exp(-{b}*r) - {c}/r^6); "
            f"pw = {a}*exp(-{b}*{rw}) - {c}/{rw}^6; "
            f"d = -{rw}*(-{b}*{a}*exp(-{b}*{rw}) + 6*{c}/{rw}^7)/12")


def deck(steps, seed, alpha, mesh, order, wall=True, run0_reference=False, accuracy=None):
    """The LAMMPS input: with `accuracy`, pppm at that relative accuracy with LAMMPS's own alpha
    and mesh (order 5); otherwise pppm at the engine's alpha, mesh and order."""
    buck = "buck/coul/long"
    pair_cut = f"{CUTOFF} 12.0" if run0_reference else f"{CUTOFF}"
    lines = [
        "units metal", "atom_style charge", "boundary p p p", "read_data silica.data",
        "neighbor 0.8 bin", "neigh_modify every 1 delay 0 check yes",
    ]
    if wall:
        lines += [f"pair_style hybrid/overlay {buck} {pair_cut} lepton {WALL_O_O}",
                  f"pair_coeff 1 1 {buck} 0.0 1.0 0.0",
                  f"pair_coeff 1 2 {buck} {SI_O[0]} {1.0 / SI_O[1]!r} {SI_O[2]}",
                  f"pair_coeff 2 2 {buck} {O_O[0]} {1.0 / O_O[1]!r} {O_O[2]}",
                  f"pair_coeff 1 2 lepton \"{lepton_wall(*SI_O, WALL_SI_O)}\" {WALL_SI_O}",
                  f"pair_coeff 2 2 lepton \"{lepton_wall(*O_O, WALL_O_O)}\" {WALL_O_O}",
                  f"pair_modify pair {buck} shift yes"]
    else:
        lines += [f"pair_style {buck} {pair_cut}",
                  "pair_coeff 1 1 0.0 1.0 0.0",
                  f"pair_coeff 1 2 {SI_O[0]} {1.0 / SI_O[1]!r} {SI_O[2]}",
                  f"pair_coeff 2 2 {O_O[0]} {1.0 / O_O[1]!r} {O_O[2]}",
                  "pair_modify shift yes"]
    if run0_reference:
        lines += ["kspace_style pppm 1e-9", "kspace_modify order 7", "pair_modify table 0"]
    elif accuracy is not None:
        lines += [f"kspace_style pppm {accuracy}", "kspace_modify order 5"]
    else:
        lines += ["kspace_style pppm 1e-5",
                  f"kspace_modify gewald {alpha!r} mesh {mesh[0]} {mesh[1]} {mesh[2]} order {order}"]
    lines += [
        "timestep 0.001",
        "thermo_style custom step temp pe evdwl ecoul elong",
        "thermo_modify format float %.10g norm no",
        "thermo 10",
    ]
    if run0_reference:
        lines += ["run 0"]
    else:
        lines += ["fix nve all nve", f"fix heat all langevin 7000.0 7000.0 0.2 {seed}", f"run {steps}"]
    return "\n".join(lines) + "\n"


def run_lammps(venv, lmp, work, name, text, ranks=1, threads=1, omp=False):
    path = os.path.join(work, name + ".in")
    with open(path, "w") as f:
        f.write(text)
    cmd = [lmp, "-in", name + ".in", "-log", name + ".log", "-screen", "none", "-nocite"]
    if omp:
        cmd += ["-sf", "omp", "-pk", "omp", str(threads)]
    if ranks > 1:
        cmd = [os.path.join(venv, "bin", "mpirun"), "-np", str(ranks)] + cmd
    p = subprocess.run(cmd, cwd=work, env=lmp_env(venv, threads), capture_output=True, text=True)
    log = open(os.path.join(work, name + ".log")).read() if os.path.exists(os.path.join(work, name + ".log")) else ""
    if p.returncode != 0:
        errors = [l for l in (log + p.stdout + p.stderr).splitlines() if "ERROR" in l]
        return {"error": f"LAMMPS {name} failed ({p.returncode}): {'; '.join(sorted(set(errors))) or p.stderr[-500:]}"}
    return parse_log(log)


def parse_log(log):
    out = {"rows": []}
    header = None
    for line in log.splitlines():
        words = line.split()
        if words[:2] == ["Step", "Temp"]:
            header = words
            continue
        if header and len(words) == len(header) and re.fullmatch(r"\d+", words[0]):
            out["rows"].append(dict(zip(header, map(float, words))))
            continue
        header = None if line.startswith("Loop time") else header
        m = re.match(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps", line)
        if m:
            out["loop_s"], out["procs"], out["steps"] = float(m.group(1)), int(m.group(2)), int(m.group(3))
        m = re.search(r"estimated relative force accuracy = ([0-9.eE+-]+)", line)
        if m:
            out["relative_accuracy"] = float(m.group(1))
        m = re.search(r"G vector \(1/distance\) = ([0-9.eE+-]+)", line)
        if m:
            out["gewald"] = float(m.group(1))
        m = re.search(r"grid = (\d+) (\d+) (\d+)", line)
        if m:
            out["mesh"] = tuple(int(g) for g in m.groups())
        m = re.match(r"(Pair|Kspace|Neigh|Comm|Modify|Output|Other)\s*\|.*\|\s*([0-9.]+)\s*$", line)
        if m:
            out["pct_" + m.group(1).lower()] = float(m.group(2))
    return out


# ----------------------------------------------------------------------------- the report
def ns_per_day(steps, seconds):
    return 86400.0 * steps * 1e-6 / seconds


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1, help="alternate the engines this many times")
    ap.add_argument("--seed", type=int, default=12345, help="fix langevin's seed")
    ap.add_argument("--no-wall", action="store_true", help="also time LAMMPS's plain buck/coul/long (no repair)")
    ap.add_argument("--no-omp", action="store_true", help="skip the one-rank OpenMP LAMMPS row")
    ap.add_argument("--accuracies", type=float, nargs="*", default=[1e-4, 1e-5],
                    help="also LAMMPS pppm at these relative accuracies, its own alpha and mesh (MPI ranks)")
    ap.add_argument("--example", default=os.path.join(ROOT, "target", "release", "examples", "silica_anneal"))
    ap.add_argument("--venv", default=None, help="a venv with the lammps (and mpich) wheels")
    ap.add_argument("--work", default=os.path.join(ROOT, "target", "anneal_lammps"))
    args = ap.parse_args()
    if not os.path.exists(args.example):
        sys.exit(f"{args.example} is missing: cargo build --release -p md --example silica_anneal")
    venv, lmp = find_venv(args.venv)
    shutil.rmtree(args.work, ignore_errors=True)
    os.makedirs(args.work)
    data = os.path.join(args.work, "silica.data")
    helptext = subprocess.run([lmp, "-h"], env=lmp_env(venv, 1), capture_output=True, text=True).stdout
    version = next((l.split("Simulator - ", 1)[1].strip() for l in helptext.splitlines() if "Simulator - " in l), "?")
    fft = next((l.split("=", 1)[1].strip() for l in helptext.splitlines() if l.startswith("FFT library")), "?")
    print(f"# silica annealing, this engine against LAMMPS ({time.strftime('%Y-%m-%d %H:%M %Z')})")
    print(f"# LAMMPS {version} (FFT library: {fft}), {lmp}")
    print(f"# {os.cpu_count()} CPUs visible; load average before: {load()}")
    print("# NOTE: the cores are shared with other work; timings are noisy (every run is listed).")
    print(f"# {args.steps} steps of 1 fs at 7000 K, {args.threads} threads / ranks each; repeat {args.repeat}")

    engine_runs, lammps_runs = [], {}
    # (label, how, wall, pppm accuracy or None for the engine's alpha/mesh/order, run options)
    same = "pppm at the engine's alpha, mesh, order"
    configs = [(f"LAMMPS, wall (hybrid/overlay buck/coul/long + lepton), {same}", f"mpi{args.threads}", True, None,
                dict(ranks=args.threads))]
    if not args.no_omp:
        configs.append((f"LAMMPS, wall, {same}", f"omp{args.threads}", True, None, dict(threads=args.threads, omp=True)))
    for acc in args.accuracies:
        configs.append((f"LAMMPS, wall, pppm {acc:g} (its own alpha and mesh, order 5)", f"mpi{args.threads}", True, acc,
                        dict(ranks=args.threads)))
    if args.no_wall:
        configs.append((f"LAMMPS, no wall (plain buck/coul/long), {same}", f"mpi{args.threads}", False, None,
                        dict(ranks=args.threads)))
    first = None
    for rep in range(args.repeat):
        e = run_engine(args.example, data if rep == 0 else os.path.join(args.work, "scratch.data"),
                       args.steps, args.threads)
        engine_runs.append(e)
        first = first or e
        alpha = e["ewald"]["alpha_per_angstrom"]
        mesh = [int(g) for g in e["ewald"]["grid"]]
        order = int(e["ewald"]["order"])
        print(f"engine run {rep + 1}: {e['run']['ms_per_step']:.2f} ms/step (load {load()})")
        for label, how, wall, acc, kw in configs:
            name = f"{'wall' if wall else 'nowall'}_{how}_{'same' if acc is None else f'{acc:g}'}_{rep + 1}"
            r = run_lammps(venv, lmp, args.work, name,
                           deck(args.steps, args.seed, alpha, mesh, order, wall, accuracy=acc), **kw)
            lammps_runs.setdefault((label, how), []).append(r)
            if "error" in r:
                print(f"{label} {how} run {rep + 1}: FAILED: {r['error']}")
            else:
                print(f"{label} {how} run {rep + 1}: {1e3 * r['loop_s'] / r['steps']:.2f} ms/step "
                      f"(pair {r.get('pct_pair', 0):.0f} %, kspace {r.get('pct_kspace', 0):.0f} %, "
                      f"neigh {r.get('pct_neigh', 0):.0f} %, comm {r.get('pct_comm', 0):.0f} %; load {load()})")
    ref = run_lammps(venv, lmp, args.work, "reference_run0",
                     deck(0, args.seed, alpha, mesh, order, wall=True, run0_reference=True), ranks=args.threads)
    print(f"# load average after: {load()}")

    # ---------------------------------------------------------------- speed
    print()
    print(f"| {args.steps} steps, 6,600 atoms | threads | ms/step (best) | ns/day (best) | every run, ms/step |")
    print("|---|---|---|---|---|")
    best = min(engine_runs, key=lambda e: e["run"]["ms_per_step"])["run"]
    allruns = ", ".join(f"{e['run']['ms_per_step']:.1f}" for e in engine_runs)
    print(f"| this engine (PME at its annealing settings, BAOAB Langevin) | {args.threads} rayon threads | {best['ms_per_step']:.1f} | "
          f"{ns_per_day(args.steps, best['seconds']):.3f} | {allruns} |")
    for (label, how), runs in lammps_runs.items():
        ok = [r for r in runs if "error" not in r]
        if not ok:
            print(f"| {label} | {how} | failed | | |")
            continue
        b = min(ok, key=lambda r: r["loop_s"])
        allruns = ", ".join(f"{1e3 * r['loop_s'] / r['steps']:.1f}" for r in ok)
        kind = f"{args.threads} MPI ranks" if how.startswith("mpi") else f"1 rank x {args.threads} OpenMP"
        print(f"| {label} | {kind} | {1e3 * b['loop_s'] / b['steps']:.1f} | {ns_per_day(b['steps'], b['loop_s']):.3f} | {allruns} |")

    # ---------------------------------------------------------------- energies of step 0
    lw = next(r for r in lammps_runs[(configs[0][0], configs[0][1])] if "error" not in r)
    row0 = lw["rows"][0]
    eb, ec = first["step0"]["buckingham_ev"], first["step0"]["coulomb_ev"]
    lb, lc = row0["E_vdwl"], row0["E_coul"] + row0["E_long"]
    terms = first["term_ms"]
    print()
    print(f"This engine's terms on the configuration of step 0 (best of 3, ms): "
          + ", ".join(f"{k} {v:.1f}" for k, v in terms.items()))
    print()
    print(f"Step 0 (the same positions), eV. Engine PME: alpha = {alpha:.6f} /A (erfc(alpha 5.5 A) = "
          f"{first['ewald']['tolerance']:g}), grid {' x '.join(map(str, mesh))}, order {order}. LAMMPS pppm at "
          f"the same alpha, mesh and order: LAMMPS's estimated relative force accuracy "
          f"{lw.get('relative_accuracy', float('nan')):.2e}.")
    print()
    print("| term | this engine | LAMMPS | difference | relative |")
    print("|---|---|---|---|---|")
    print(f"| Buckingham (shifted, with the wall) | {eb:.6f} | {lb:.6f} | {eb - lb:.3e} | {abs(eb - lb) / abs(lb):.1e} |")
    print(f"| Coulomb (PME / pppm, the same alpha, mesh, order) | {ec:.6f} | {lc:.6f} | {ec - lc:.3e} | {abs(ec - lc) / abs(lc):.1e} |")
    print(f"| total potential | {eb + ec:.6f} | {row0['PotEng']:.6f} | {eb + ec - row0['PotEng']:.3e} | "
          f"{abs(eb + ec - row0['PotEng']) / abs(row0['PotEng']):.1e} |")
    if "error" in ref:
        print(f"reference run failed: {ref['error']}")
        return
    rc = ref["rows"][0]["E_coul"] + ref["rows"][0]["E_long"]
    print()
    print(f"Coulomb of step 0 against a reference: LAMMPS run 0 with the real space to 12 A, pppm 1e-9, "
          f"order 7, pair_modify table 0 (its estimate {ref.get('relative_accuracy', float('nan')):.1e}, "
          f"alpha {ref.get('gewald', float('nan')):.4f} /A, mesh {' x '.join(map(str, ref.get('mesh', ())))}): "
          f"{rc:.6f} eV.")
    print()
    print("| Coulomb at step 0 | alpha (1/A) | mesh | order | energy (eV) | - reference (eV) | relative |")
    print("|---|---|---|---|---|---|---|")

    def line(label, a, m, o, e):
        print(f"| {label} | {a:.4f} | {' x '.join(map(str, m))} | {o} | {e:.6f} | {e - rc:+.4f} | {abs(e - rc) / abs(rc):.1e} |")

    line("this engine, its annealing settings", alpha, mesh, order, ec)
    for g in first.get("finer_pme_all", []):
        line("this engine, a finer grid (same alpha; not what it runs)", alpha, [int(x) for x in g["grid"][:3]],
             int(g["grid"][3]) if len(g["grid"]) > 3 else int(g.get("order", 0)), g["coulomb_ev"])
    line("LAMMPS pppm, the engine's alpha, mesh, order", alpha, mesh, order, lc)
    for (label, how, wall, acc, kw) in configs:
        if acc is None or not wall:
            continue
        r = next((x for x in lammps_runs[(label, how)] if "error" not in x), None)
        if r:
            e = r["rows"][0]["E_coul"] + r["rows"][0]["E_long"]
            line(f"LAMMPS pppm {acc:g} (est. relative force accuracy {r.get('relative_accuracy', float('nan')):.1e})",
                 r.get("gewald", float("nan")), r.get("mesh", ()), 5, e)

    # ---------------------------------------------------------------- a loose check of the dynamics
    print()
    print(f"Over the run (every 10th step, steps 10-{args.steps}; the noise differs, so only roughly alike):")
    print()
    print("| | mean T (K) | mean potential (eV) | T at the last step (K) |")
    print("|---|---|---|---|")
    em = first["mean_every_10"]
    print(f"| this engine, run 1 | {em['kinetic_k']:.0f} | {em['potential_ev']:.1f} | {first['last']['kinetic_k']:.0f} |")
    for (label, how), runs in lammps_runs.items():
        r = runs[0]
        if "rows" in r and len(r["rows"]) < 2:
            continue
        if "error" in r:
            continue
        rows = [x for x in r["rows"] if x["Step"] > 0]
        mt = sum(x["Temp"] for x in rows) / len(rows)
        mu = sum(x["PotEng"] for x in rows) / len(rows)
        print(f"| {label} {how}, run 1 | {mt:.0f} | {mu:.1f} | {rows[-1]['Temp']:.0f} |")


if __name__ == "__main__":
    main()
