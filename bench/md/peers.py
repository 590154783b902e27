#!/usr/bin/env python3
"""MD throughput on the FS bilayer (37,001 atoms): cpdmd, OpenMM (CPU platform) and GROMACS,
side by side in one run on the same machine; with `--system sp14`, the supported bilayer
(md.assemble's SP14 shortcut on the vendored amorphous slab, 45,434 atoms, silica restrained)
in cpdmd and in GROMACS on md.export's deck of the same spec.

    bash bench/md/setup.sh            # OpenMM 8.6.1 in bench/md/.venv, Debian's gromacs
    bench/md/.venv/bin/python bench/md/peers.py --steps 200 --threads 2

Every engine runs the same model: CHARMM36 + TIP3P, PME (12 A real-space cutoff, 64 x 64 x 96
grid, erfc(alpha rc) = 1e-6), LJ potential-switched 10 -> 12 A, Langevin 303 K at 5/ps, from the
structure in ../shared/reference/md. Peers use their own decks from ../shared/reference/md/peers
(OpenMM: the folded-LJ System, H-bond constraints and rigid water; GROMACS: bench.mdp, sd 2 fs,
H-bond LINCS, PME order 4), and GROMACS also runs md.export's deck of cpdmd's own specs (the
same parameters as this engine, the thesis's 1 fs MTS scheme through GROMACS's `mts`, which
has two levels: PME with the short-range pairs every 2 fs). `--repeat N` alternates the engines
N times and prints every run. Prints a Markdown table of ns/day and of each run's peak resident
memory (the engine's own process; for OpenMM the benchmark's Python process, so far).
"""
import argparse
import gzip
import json
import os
import resource
import re
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
REFERENCE = os.path.abspath(os.path.join(ROOT, "..", "shared", "reference", "md"))


def run_measured(command, cwd):
    """Runs `command` in `cwd` (stdout and stderr to files there); returns the child's peak
    resident set size in MiB (os.wait4's rusage of that child alone). Fails on a non-zero exit."""
    with open(os.path.join(cwd, "stdout.txt"), "w") as out, open(os.path.join(cwd, "stderr.txt"), "w") as err:
        child = subprocess.Popen(command, cwd=cwd, stdout=out, stderr=err)
        _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode != 0:
        raise RuntimeError(f"{command[0]} failed ({child.returncode}): {open(os.path.join(cwd, 'stderr.txt')).read()[-2000:]}")
    return usage.ru_maxrss / 1024.0


def openmm_ns_per_day(steps, threads, dt_fs):
    import openmm
    import openmm.app as app
    import openmm.unit as u

    with gzip.open(os.path.join(REFERENCE, "peers", "openmm", "fs_system_fast.xml.gz"), "rt") as f:
        system = openmm.XmlSerializer.deserialize(f.read())
    pdb = app.PDBFile(os.path.join(REFERENCE, "fs_system.pdb"))
    integrator = openmm.LangevinMiddleIntegrator(303 * u.kelvin, 5 / u.picosecond, dt_fs * u.femtosecond)
    platform = openmm.Platform.getPlatformByName("CPU")
    context = openmm.Context(system, integrator, platform, {"Threads": str(threads)})
    context.setPositions(pdb.positions)
    context.setVelocitiesToTemperature(303 * u.kelvin, 1)
    integrator.step(10)
    context.getState(getEnergy=True)
    start = time.perf_counter()
    integrator.step(steps)
    context.getState(getEnergy=True)
    wall = time.perf_counter() - start
    # The benchmark's own process: Python and OpenMM together, the peak of this run so far.
    rss_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return steps * dt_fs * 1e-6 / wall * 86400.0, rss_mib


def gromacs_ns_per_day(steps, threads):
    gmx = shutil.which("gmx")
    if gmx is None:
        raise RuntimeError("gmx not found: run bench/md/setup.sh")
    work = tempfile.mkdtemp(prefix="cpdmd-gmx-")
    deck = os.path.join(REFERENCE, "peers", "gromacs")
    for name in ("fs.top", "fs.gro", "bench.mdp"):
        shutil.copy(os.path.join(deck, name), work)
    run = lambda *a: subprocess.run([gmx, *a], cwd=work, check=True, capture_output=True, text=True)
    run("grompp", "-f", "bench.mdp", "-c", "fs.gro", "-p", "fs.top", "-o", "bench.tpr", "-maxwarn", "2")
    rss_mib = run_measured([gmx, "mdrun", "-s", "bench.tpr", "-ntmpi", "1", "-ntomp", str(threads), "-nb", "cpu",
                            "-resethway", "-nsteps", str(steps), "-g", "md.log"], work)
    log = open(os.path.join(work, "md.log")).read()
    match = re.search(r"Performance:\s+([0-9.]+)", log)
    shutil.rmtree(work, ignore_errors=True)
    return float(match.group(1)), rss_mib


# The supported bilayer of `--system sp14`: SP14 built directly at z' = 13.9 A (md.assemble).
SP14 = {"slab": {"preset": "amorphous-short-anneal"}, "bilayer": {"preset": "fs-bilayer"},
        "separation_angstrom": 13.9}
SYSTEM = "fs"
# cpdmd's nonbonded.verlet_buffer_tolerance (kJ/mol/ps per atom), None: its exact list.
VERLET_BUFFER_TOLERANCE = None


def cpdmd_spec(steps, variant, kind="md.run"):
    dt_fs, constraints, short, long_, precision = variant
    spec = {
        "kind": kind,
        "structure": {"preset": "fs-bilayer"},
        "nonbonded": {"pme": {"grid": [64, 64, 96], "order": 4}},
        "constraints": {"rigid_water": True, "hydrogen_bonds": constraints == "h-bonds"},
        "integrator": {"time_step_fs": dt_fs, "short_range_every": short, "long_range_every": long_},
        "duration_ps": steps * dt_fs / 1000.0,
        "report_interval_ps": steps * dt_fs / 1000.0,
        "trajectory": {"interval_ps": 0},
    }
    if precision is not None:
        spec["nonbonded"]["precision"] = precision
    if VERLET_BUFFER_TOLERANCE is not None and kind == "md.run":
        spec["nonbonded"]["verlet_buffer_tolerance"] = VERLET_BUFFER_TOLERANCE
    if SYSTEM == "sp14":
        # The same grid spacing as the FS deck's (0.97 A) over the 122 A box.
        spec["structure"] = {"assemble": SP14}
        spec["parameters"] = {"force_field": "charmm36-wca-silica"}
        spec["nonbonded"]["pme"]["grid"] = [64, 64, 128]
        spec["restraints"] = [{"selection": "chain S", "k_kcal_mol_angstrom2": 20.0}]
    return spec


def cpdmd_binary():
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    return os.path.join(ROOT, "target", "release", "cpdmd")


def gromacs_export_ns_per_day(steps, threads, variant):
    """GROMACS on md.export's deck of the same spec cpdmd runs."""
    gmx = shutil.which("gmx")
    if gmx is None:
        raise RuntimeError("gmx not found: run bench/md/setup.sh")
    work = tempfile.mkdtemp(prefix="cpdmd-gmx-export-")
    path = os.path.join(work, "spec.json")
    json.dump(cpdmd_spec(steps, variant, kind="md.export"), open(path, "w"))
    out = os.path.join(work, "deck")
    subprocess.run([cpdmd_binary(), "run", path, "--out", out], cwd=work, check=True,
                   capture_output=True, text=True)
    run = lambda *a: subprocess.run([gmx, *a], cwd=out, check=True, capture_output=True, text=True)
    restrained = ["-r", "posre.gro"] if os.path.exists(os.path.join(out, "posre.gro")) else []
    run("grompp", "-f", "grompp.mdp", "-c", "conf.gro", "-p", "topol.top", "-n", "index.ndx",
        *restrained, "-o", "bench.tpr")
    rss_mib = run_measured([gmx, "mdrun", "-s", "bench.tpr", "-ntmpi", "1", "-ntomp", str(threads), "-nb", "cpu",
                            "-resethway", "-nsteps", str(steps), "-g", "md.log"], out)
    log = open(os.path.join(out, "md.log")).read()
    match = re.search(r"Performance:\s+([0-9.]+)", log)
    shutil.rmtree(work, ignore_errors=True)
    return float(match.group(1)), rss_mib


def cpdmd_ns_per_day(steps, threads, variant, binary=None):
    binary = binary or cpdmd_binary()
    spec = cpdmd_spec(steps, variant)
    work = tempfile.mkdtemp(prefix="cpdmd-md-")
    path = os.path.join(work, "spec.json")
    json.dump(spec, open(path, "w"))
    rss_mib = run_measured([binary, "run", path, "--out", os.path.join(work, "out"), "--threads", str(threads)], work)
    summary = json.loads(open(os.path.join(work, "stdout.txt")).read())
    shutil.rmtree(work, ignore_errors=True)
    # The second half of the steps, as GROMACS's -resethway and OpenMM's timing after its warm-up
    # steps; a binary from before 2026-12-25 reports only its whole run (marked with a *).
    rate = summary.get("ns_per_day_second_half")
    if rate is None:
        return f"{summary['ns_per_day']:.3f}*", rss_mib
    return rate, rss_mib


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--engines", default="cpdmd,openmm,gromacs")
    parser.add_argument("--precision", default=None, help="cpdmd pair-kernel precision (double or mixed)")
    parser.add_argument("--repeat", type=int, default=1, help="alternate the engines this many times")
    parser.add_argument("--baseline", default=None,
                        help="another cpdmd binary (e.g. an earlier commit's) to run beside this one")
    parser.add_argument("--system", default="fs", choices=["fs", "sp14"],
                        help="fs: the FS bilayer; sp14: the assembled SP14 (cpdmd and GROMACS's export only)")
    parser.add_argument("--verlet-buffer-tolerance", type=float, default=None,
                        help="cpdmd's scheduled, pruned pair list at this drift (kJ/mol/ps per atom; "
                             "GROMACS's default 0.005); absent: cpdmd's exact list")
    args = parser.parse_args()
    global SYSTEM, VERLET_BUFFER_TOLERANCE
    SYSTEM = args.system
    VERLET_BUFFER_TOLERANCE = args.verlet_buffer_tolerance
    engines = args.engines.split(",")
    if SYSTEM == "sp14":
        engines = [e for e in engines if e != "openmm"]
    variants = [
        ("2 fs, H-bond constraints, all forces every step", (2.0, "h-bonds", 1, 1, args.precision)),
        ("1 fs, rigid water, short range every 2 fs, PME every 4 fs (thesis)", (1.0, "water", 2, 4, args.precision)),
    ]
    rows = []
    load = os.getloadavg()[0]
    for _ in range(args.repeat):
        if "cpdmd" in engines:
            for label, variant in variants:
                rows.append(("cpdmd", label, cpdmd_ns_per_day(args.steps, args.threads, variant)))
                if args.baseline:
                    rows.append(("cpdmd, baseline binary", label,
                                 cpdmd_ns_per_day(args.steps, args.threads, variant, args.baseline)))
        if "openmm" in engines:
            rows.append(("OpenMM 8.6.1 CPU", "2 fs, H-bond constraints, LangevinMiddle", openmm_ns_per_day(args.steps, args.threads, 2.0)))
            rows.append(("OpenMM 8.6.1 CPU", "1 fs, same System", openmm_ns_per_day(args.steps, args.threads, 1.0)))
        if "gromacs" in engines and SYSTEM == "fs":
            rows.append(("GROMACS (Debian, mixed)", "2 fs, sd, H-bond LINCS (bench.mdp)", gromacs_ns_per_day(max(args.steps, 200), args.threads)))
        if "gromacs" in engines:
            for label, variant in variants:
                rows.append(("GROMACS (Debian, mixed), md.export deck", label + "; GROMACS MTS: PME with the pairs" if variant[3] > 1 else label,
                             gromacs_export_ns_per_day(max(args.steps, 200), args.threads, variant)))
    system = "FS bilayer, 37,001 atoms" if SYSTEM == "fs" else "SP14 (md.assemble shortcut), 45,434 atoms"
    print(f"{system}, {args.threads} threads, {args.steps} steps, {args.repeat} rounds; "
          f"load average at start {load:.2f}, at end {os.getloadavg()[0]:.2f}\n")
    print("| engine | scheme | ns/day | peak RSS MiB |\n|---|---|---|---|")
    for engine, label, (rate, rss_mib) in rows:
        rate = rate if isinstance(rate, str) else f"{rate:.3f}"
        print(f"| {engine} | {label} | {rate} | {rss_mib:.0f} |")
    print("\ncpdmd: the second half of its steps (the summary's ns_per_day_second_half); GROMACS: the "
          "second half too (-resethway); OpenMM: after 10 warm-up steps. * a whole run's rate.")


if __name__ == "__main__":
    sys.exit(main())
