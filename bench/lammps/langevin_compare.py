#!/usr/bin/env python3
"""Inertial Langevin CPD fusion in this engine and in LAMMPS, side by side (issue 20 item 7).

Standard library only. For each seed, one `cpd.fusion` job run by `cpdmd run` on this engine
(BAOAB) and one with "engine": "lammps" (cpd.export's deck: fix nve + fix langevin, the same
scene, mass and starting velocities; `--lammps LMP`), and optionally overdamped runs for
contrast. Prints theta(t) = (theta1 + theta2)/2 and the intercellular energy per frame time as
mean +- standard error over the seeds, for each variant, and the largest |difference| / combined
standard error of the two engines' theta(t) over the frames. The noise streams differ, so the
engines agree only within seed scatter.

  python3 bench/lammps/langevin_compare.py --cpdmd target/debug/cpdmd \
      --lammps target/peers-venv/bin/lmp --cells 20 20 --time 16 --frame 1 --seeds 1 2 3 4 5 6 \
      --mass 1 --damping-time 1 --overdamped --parallel 2 | tee bench/lammps/results/langevin_....txt
"""

import argparse
import concurrent.futures
import json
import math
import os
import subprocess
import sys
import tempfile
import time


def run_job(cpdmd, lammps, spec, out):
    """`cpdmd run` of one spec into `out` (a finished run there of the same spec is reused);
    returns the frames as {t: (theta, energy)} and the run's wall seconds (None when reused)."""
    path = out + ".json"
    seconds = None
    finished = os.path.exists(os.path.join(out, "results.json"))
    if not (finished and os.path.exists(path) and json.load(open(path)) == spec):
        with open(path, "w") as f:
            json.dump(spec, f)
        command = [cpdmd, "run", path, "--out", out, "--threads", "1"]
        if spec.get("engine") == "lammps":
            command += ["--lammps", lammps]
        start = time.time()
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
        seconds = time.time() - start
    frames = {}
    with open(os.path.join(out, "frames.csv")) as f:
        header = f.readline().strip().split(",")
        t, a, b, e = (header.index(c) for c in ("t", "theta1_deg", "theta2_deg", "energy_intercellular"))
        for line in f:
            v = [float(x) for x in line.split(",")]
            frames[round(v[t], 9)] = (0.5 * (v[a] + v[b]), v[e])
    return frames, seconds


def mean_and_error(values):
    n = len(values)
    mean = sum(values) / n
    var = sum((v - mean) ** 2 for v in values) / (n - 1) if n > 1 else float("nan")
    return mean, math.sqrt(var / n)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cpdmd", default="target/debug/cpdmd")
    p.add_argument("--lammps", default="target/peers-venv/bin/lmp")
    p.add_argument("--cells", type=int, nargs=2, default=[20, 20])
    p.add_argument("--equilibration-time", type=float, default=1.0)
    p.add_argument("--time", type=float, default=16.0)
    p.add_argument("--frame", type=float, default=1.0)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    p.add_argument("--mass", type=float, default=1.0)
    p.add_argument("--damping-time", type=float, default=1.0)
    p.add_argument("--kt", type=float, default=1.0)
    p.add_argument("--overdamped", action="store_true", help="also run overdamped, for contrast")
    p.add_argument("--parallel", type=int, default=2, help="jobs at a time (each on one thread)")
    p.add_argument("--work", default=None, help="directory for the runs (default: a temporary one)")
    a = p.parse_args()
    # The LAMMPS job runs in its own directory: both commands by absolute path.
    a.cpdmd, a.lammps = os.path.abspath(a.cpdmd), os.path.abspath(a.lammps)
    work = a.work or tempfile.mkdtemp(prefix="langevin_compare_")
    os.makedirs(work, exist_ok=True)
    langevin = {"dynamics": "langevin", "mass": a.mass, "damping_time": a.damping_time, "kt": a.kt}
    variants = [("cpdmd", "langevin", langevin), ("lammps", "langevin", langevin)]
    if a.overdamped:
        variants.append(("cpdmd", "overdamped", {"kt": a.kt}))
    print(f"# {' '.join(sys.argv)}")
    print(f"# pair {a.cells[0]} + {a.cells[1]} cells, equilibration {a.equilibration_time} T, "
          f"fusion {a.time} T, frames every {a.frame} T, seeds {a.seeds}, langevin {langevin}; "
          f"each run on one thread, {a.parallel} at a time; runs in {work}")
    jobs = {}
    with concurrent.futures.ThreadPoolExecutor(a.parallel) as pool:
        for engine, dynamics, parameters in variants:
            for seed in a.seeds:
                spec = {"kind": "cpd.fusion", "engine": engine, "geometry": "spheres",
                        "cells": a.cells, "seed": seed, "equilibration_time": a.equilibration_time,
                        "time": a.time, "frame_interval": a.frame, "parameters": parameters}
                out = os.path.join(work, f"{engine}_{dynamics}_seed{seed}")
                jobs[(engine, dynamics, seed)] = pool.submit(run_job, a.cpdmd, a.lammps, spec, out)
    results = {k: f.result() for k, f in jobs.items()}
    for engine, dynamics, _ in variants:
        seconds = [results[(engine, dynamics, s)][1] for s in a.seeds]
        timed = [x for x in seconds if x is not None]
        if timed:
            print(f"# {engine} {dynamics}: {sum(timed) / len(timed):.1f} s per run on one thread "
                  f"(wall, equilibration included; {len(timed)} runs timed here)")
    times = sorted(results[(variants[0][0], variants[0][1], a.seeds[0])][0])
    names = [f"{e} {d}" for e, d, _ in variants]
    print("t | " + " | ".join(f"theta {n}" for n in names) + " | " + " | ".join(f"E_inter {n}" for n in names))
    worst = 0.0
    for t in times:
        cols, energies, stats = [], [], []
        for engine, dynamics, _ in variants:
            runs = [results[(engine, dynamics, s)][0][t] for s in a.seeds]
            theta = mean_and_error([r[0] for r in runs])
            energy = mean_and_error([r[1] for r in runs])
            stats.append(theta)
            cols.append(f"{theta[0]:.2f} +- {theta[1]:.2f}")
            energies.append(f"{energy[0]:.0f} +- {energy[1]:.0f}")
        (m0, e0), (m1, e1) = stats[0], stats[1]
        if math.hypot(e0, e1) > 0:
            worst = max(worst, abs(m0 - m1) / math.hypot(e0, e1))
        print(f"{t:g} | " + " | ".join(cols) + " | " + " | ".join(energies))
    print(f"# largest |theta_cpdmd - theta_lammps| / combined SE over the frames: {worst:.2f}")


if __name__ == "__main__":
    main()
