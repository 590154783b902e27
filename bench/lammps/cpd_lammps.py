#!/usr/bin/env python3
"""Runs the CPD model (thesis Eq. 2.1, Table 2.1) in LAMMPS, for force checks and throughput.

Standard library only. LAMMPS comes from bench/lammps/setup.sh (the `lammps` and `mpich` wheels).

Mapping of the model onto LAMMPS (units lj, sigma_intra = D = mu = 1):
  * intercellular: pair_style lj/expand with delta = -4.5, so LAMMPS's r - delta is our r + 4.5.
    lj/expand's cutoff does NOT include delta: the force cutoff is cut + delta. The pair
    cutoff is therefore 1.5 + 4.5 = 6.0, which ends the interaction at r = 1.5 (checked by
    `pair-check`). No energy shift (pair_modify shift no, LAMMPS's default).
  * intracellular: all 45 pairs of each cell are bonds with bond_style table (linear), whose
    table is written here analytically on a grid that has r = xi = 2 on a knot; each cell is a
    molecule and `neigh_modify exclude molecule/intra all` removes same-cell pairs from the pair
    style (special_bonds lj 1 1 1 so that nothing else is excluded).
  * dynamics: fix brownian 1.0 SEED gamma_t 1.0 rng gaussian (kT = mu D = 1), dt = 1e-4,
    open boundaries (boundary m m m: shrink-wrapped, never below the data file's box).

Subcommands:
  pair-check                      two-particle run 0 checks of both potentials against the formulas
  forces --csv A [--csv B] ...    run 0 on a scene; dump per-atom forces; print energies;
                                  --reference FILE writes the committed test reference
  throughput --csv A --csv B ...  fix brownian for --steps steps on 1/2 MPI ranks and 1/2 OpenMP
                                  threads with skins 0.8 and 0.4; prints particle-steps/s
  fusion --scene PAIR.csv ...     the same fusion pair in LAMMPS and in this engine for a few seeds
                                  each; theta(t) of both through the engine's two-cap fit, and the
                                  tau, t0 fits (cargo example `fusion_check` of the cpd crate)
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
VENV = os.path.join(HERE, ".venv")

# Table 2.1
EPS_INTER, SIGMA_INTER, DELTA, CUT_INTER = 40.0, 5.0, 4.5, 1.5
EPS_INTRA, SIGMA_INTRA, SPRING, XI = 1.48, 1.0, 10.0, 2.0
DT = 1e-4
PPC = 10  # particles per cell

# Bond table grid: lo + k*(hi-lo)/(N-1); (XI-lo)/(hi-lo)*(N-1) = 1.7/5.7*22800 = 6800 is integral,
# so the kink of the harmonic term at r = 2 lies on a knot.
TABLE_LO, TABLE_HI, TABLE_N = 0.3, 6.0, 22801


# ----------------------------------------------------------------------------- formulas
def inter_ef(r):
    """Intercellular energy and -dV/dr (zero beyond the cut, no shift)."""
    if r >= CUT_INTER:
        return 0.0, 0.0
    s6 = (SIGMA_INTER / (r + DELTA)) ** 6
    return 4 * EPS_INTER * (s6 * s6 - s6), 4 * EPS_INTER * (12 * s6 * s6 - 6 * s6) / (r + DELTA)


def intra_ef(r):
    """Intracellular energy and -dV/dr (LJ everywhere, spring beyond xi)."""
    s6 = (SIGMA_INTRA / r) ** 6
    e = 4 * EPS_INTRA * (s6 * s6 - s6)
    f = 4 * EPS_INTRA * (12 * s6 * s6 - 6 * s6) / r
    if r > XI:
        e += 0.5 * SPRING * (r - XI) ** 2
        f -= SPRING * (r - XI)
    return e, f


# ----------------------------------------------------------------------------- LAMMPS plumbing
def lmp_path():
    if os.environ.get("LMP"):
        return os.environ["LMP"]
    for root, _dirs, files in os.walk(os.path.join(VENV, "lib")):
        if "lmp" in files and root.endswith(os.path.join("site-packages", "lammps")):
            return os.path.join(root, "lmp")
    sys.exit("lmp not found: run bench/lammps/setup.sh first (or set LMP=/path/to/lmp)")


OMP_WAIT_POLICY = "passive"


def lmp_env(threads=1):
    env = dict(os.environ)
    if OMP_WAIT_POLICY != "default":
        env["OMP_WAIT_POLICY"] = OMP_WAIT_POLICY
    lib = os.path.join(VENV, "lib")
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    env["OMP_NUM_THREADS"] = str(threads)
    return env


def run_lmp(workdir, deck, ranks=1, threads=1, omp=False, log="log.lammps"):
    cmd = [lmp_path(), "-in", deck, "-log", log, "-screen", "none", "-nocite"]
    if omp:
        cmd += ["-sf", "omp", "-pk", "omp", str(threads)]
    if ranks > 1:
        mpirun = os.path.join(VENV, "bin", "mpirun")
        cmd = [mpirun, "-np", str(ranks)] + cmd
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=workdir, env=lmp_env(threads), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    logtext = open(os.path.join(workdir, log)).read() if os.path.exists(os.path.join(workdir, log)) else ""
    if p.returncode != 0:
        tail = "\n".join((logtext or p.stdout + p.stderr).splitlines()[-25:])
        raise RuntimeError(f"LAMMPS failed ({' '.join(cmd)}):\n{tail}\n{p.stderr[-2000:]}")
    return logtext, wall


def lammps_version(logtext):
    m = re.search(r"^LAMMPS \((.*)\)", logtext, re.M)
    return m.group(1) if m else "unknown"


def write_table(path):
    with open(path, "w") as f:
        f.write("# CPD intracellular potential (thesis Eq. 2.1b), energy and force -dE/dr, analytic\n")
        f.write("CPD_INTRA\n")
        f.write(f"N {TABLE_N}\n\n")
        for k in range(TABLE_N):
            r = TABLE_LO + k * (TABLE_HI - TABLE_LO) / (TABLE_N - 1)
            e, fr = intra_ef(r)
            f.write(f"{k + 1} {r!r} {e!r} {fr!r}\n")


def write_data(path, pos, cells, with_bonds=True, pad=2.0):
    """pos: list of (x, y, z); cells: cell index per atom (molecule id = cell + 1)."""
    bonds = []
    if with_bonds:
        members = {}
        for i, c in enumerate(cells):
            members.setdefault(c, []).append(i)
        for c in sorted(members):
            m = members[c]
            for a in range(len(m)):
                for b in range(a + 1, len(m)):
                    bonds.append((m[a], m[b]))
    lo = [min(p[a] for p in pos) - pad for a in range(3)]
    hi = [max(p[a] for p in pos) + pad for a in range(3)]
    with open(path, "w") as f:
        f.write("CPD scene written by bench/lammps/cpd_lammps.py\n\n")
        f.write(f"{len(pos)} atoms\n1 atom types\n{len(bonds)} bonds\n1 bond types\n\n")
        for a, n in enumerate("xyz"):
            f.write(f"{lo[a]!r} {hi[a]!r} {n}lo {n}hi\n")
        f.write("\nMasses\n\n1 1.0\n\nAtoms # bond\n\n")
        for i, (p, c) in enumerate(zip(pos, cells)):
            f.write(f"{i + 1} {c + 1} 1 {p[0]!r} {p[1]!r} {p[2]!r}\n")
        if bonds:
            f.write("\nBonds\n\n")
            for k, (a, b) in enumerate(bonds):
                f.write(f"{k + 1} 1 {a + 1} {b + 1}\n")
    return len(bonds)


def deck_header(skin=0.4, comm_cutoff=4.5):
    return f"""units lj
atom_style bond
boundary m m m
atom_modify map array sort 0 0.0
read_data scene.data
pair_style lj/expand {CUT_INTER + DELTA}
pair_coeff * * {EPS_INTER} {SIGMA_INTER} {-DELTA}
pair_modify shift no
bond_style table linear {TABLE_N}
bond_coeff * intra.table CPD_INTRA
special_bonds lj 1.0 1.0 1.0
neighbor {skin} bin
neigh_modify every 1 delay 0 check yes exclude molecule/intra all
comm_modify cutoff {comm_cutoff}
timestep {DT}
"""


def deck_run0():
    return deck_header() + """thermo_style custom step pe evdwl ebond
thermo_modify norm no format float %.15g
dump f all custom 1 forces.dump id mol x y z fx fy fz
dump_modify f sort id format float %.17g
run 0
"""


def parse_thermo(logtext, cols=("Step", "PotEng", "E_vdwl", "E_bond")):
    lines = logtext.splitlines()
    for i, l in enumerate(lines):
        if l.split()[: len(cols)] == list(cols):
            vals = lines[i + 1].split()
            return dict(zip(cols, map(float, vals)))
    raise RuntimeError("thermo line not found")


def parse_dump(path):
    rows = []
    with open(path) as f:
        lines = f.read().splitlines()
    k = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    for l in lines[k + 1:]:
        v = l.split()
        rows.append((int(v[0]), int(v[1]), *map(float, v[2:8])))
    rows.sort()
    return rows


def run0(workdir, pos, cells):
    os.makedirs(workdir, exist_ok=True)
    write_table(os.path.join(workdir, "intra.table"))
    write_data(os.path.join(workdir, "scene.data"), pos, cells)
    with open(os.path.join(workdir, "run0.in"), "w") as f:
        f.write(deck_run0())
    logtext, _ = run_lmp(workdir, "run0.in")
    return lammps_version(logtext), parse_thermo(logtext), parse_dump(os.path.join(workdir, "forces.dump"))


# ----------------------------------------------------------------------------- scenes
def read_csv(path):
    """Positions CSV of our service (x,y,z,cell) -> list of cells, each ten (x, y, z)."""
    with open(path) as f:
        header = f.readline().strip().split(",")
        ix = [header.index(c) for c in ("x", "y", "z", "cell")]
        cells = {}
        for line in f:
            if not line.strip():
                continue
            v = line.strip().split(",")
            c = int(round(float(v[ix[3]])))
            cells.setdefault(c, []).append(tuple(float(v[ix[a]]) for a in range(3)))
    out = [cells[c] for c in sorted(cells)]
    assert all(len(c) == PPC for c in out), "ten particles per cell"
    return out


def centroid(pts):
    n = len(pts)
    return tuple(sum(p[a] for p in pts) / n for a in range(3))


def subset(cells, n, around=None):
    """The n cells whose centres are nearest `around` (default: the aggregate's centre)."""
    if n is None or n >= len(cells):
        return cells
    c0 = around or centroid([p for c in cells for p in c])
    key = lambda c: sum((a - b) ** 2 for a, b in zip(centroid(c), c0))
    return sorted(cells, key=key)[:n]


def fusion_pair(a, b, gap=1.0):
    """Places aggregate b on +x of a, the closest particle centres along x `gap` apart."""
    ax = max(p[0] for c in a for p in c)
    bx = min(p[0] for c in b for p in c)
    ca, cb = centroid([p for c in a for p in c]), centroid([p for c in b for p in c])
    shift = (ax + gap - bx, ca[1] - cb[1], ca[2] - cb[2])
    return a + [[(p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]) for p in c] for c in b]


def flatten(cells):
    pos = [p for c in cells for p in c]
    ids = [k for k, c in enumerate(cells) for _ in c]
    return pos, ids


def pair_stats(pos, ids):
    """Minimum-distance diagnostics by regime (brute force; fine for small scenes)."""
    n = len(pos)
    inter = {"r<0.5": 0, "1.0-1.2": 0, "1.4-1.5": 0, "all<1.5": 0}
    intra_beyond = 0
    rmin_inter, rmax_intra, rmin_intra = 9e9, 0.0, 9e9
    for i in range(n):
        for j in range(i + 1, n):
            r = math.dist(pos[i], pos[j])
            if ids[i] == ids[j]:
                intra_beyond += r > XI
                rmax_intra = max(rmax_intra, r)
                rmin_intra = min(rmin_intra, r)
            elif r < CUT_INTER:
                inter["all<1.5"] += 1
                rmin_inter = min(rmin_inter, r)
                if r < 0.5:
                    inter["r<0.5"] += 1
                if 1.0 <= r < 1.2:
                    inter["1.0-1.2"] += 1
                if 1.4 <= r < 1.5:
                    inter["1.4-1.5"] += 1
    return inter, intra_beyond, rmin_inter, rmin_intra, rmax_intra


# ----------------------------------------------------------------------------- subcommands
def cmd_pair_check(args):
    wd = os.path.join(args.workdir, "pair_check")
    print("two-particle run 0, LAMMPS vs thesis Eq. 2.1 (analytic):")
    print(f"{'kind':6} {'r':>9} {'E_lammps':>22} {'E_formula':>22} {'F_lammps':>22} {'F_formula':>22}")
    worst = 0.0
    for kind, rs in (("inter", (0.3, 0.8, 1.112, 1.4, 1.499, 1.501, 1.6)), ("intra", (0.8, 0.8001234, 1.12, 1.9, 2.0, 2.0001111, 2.5, 3.3))):
        for r in rs:
            pos = [(0.0, 0.0, 0.0), (r, 0.0, 0.0)]
            cells = [0, 1] if kind == "inter" else [0, 0]
            ver, th, rows = run0(wd, pos, cells)
            e = th["E_vdwl"] if kind == "inter" else th["E_bond"]
            other = th["E_bond"] if kind == "inter" else th["E_vdwl"]
            assert other == 0.0, f"{kind} r={r}: other energy {other} (exclusion broken?)"
            f_lmp = rows[1][5]  # fx on atom 2 = +(-dV/dr)
            e_ref, f_ref = inter_ef(r) if kind == "inter" else intra_ef(r)
            worst = max(worst, abs(f_lmp - f_ref) / (1 + abs(f_ref)), abs(e - e_ref) / (1 + abs(e_ref)))
            print(f"{kind:6} {r:9.7f} {e:22.15g} {e_ref:22.15g} {f_lmp:22.15g} {f_ref:22.15g}")
    print(f"LAMMPS {ver}; worst relative difference {worst:.2e}")


def build_scene(args):
    aggs = [read_csv(p) for p in args.csv]
    if args.cells:
        picks = []
        for k, a in enumerate(aggs):
            if len(aggs) == 1 and args.pair:
                picks = [subset(a, args.cells), subset(a, args.cells, around=args.second_centre(a))]
                break
            picks.append(subset(a, args.cells))
        aggs = picks
    elif len(aggs) == 1 and args.pair:
        aggs = [aggs[0], aggs[0]]
    sizes = [len(a) for a in aggs]
    cells = aggs[0]
    for b in aggs[1:]:
        cells = fusion_pair(cells, b, gap=args.gap)
    return cells, sizes


def second_centre_default(a):
    c = centroid([p for cell in a for p in cell])
    return (c[0], c[1] + 4.0, c[2])


def cmd_forces(args):
    cells, sizes = build_scene(args)
    pos, ids = flatten(cells)
    if args.round is not None:
        pos = [tuple(round(v, args.round) for v in p) for p in pos]
    if args.squeeze:
        # Pull one particle towards an intercellular partner to put a pair in the soft-core regime.
        best = None
        for i in range(len(pos)):
            for j in range(len(pos)):
                if ids[i] != ids[j]:
                    r = math.dist(pos[i], pos[j])
                    if best is None or r < best[0]:
                        best = (r, i, j)
        r, i, j = best
        for target, (i, j) in zip(args.squeeze, [(i, j)]):
            d = [pos[j][a] - pos[i][a] for a in range(3)]
            s = target / r
            new = tuple(round(pos[i][a] + d[a] * s, args.round or 12) for a in range(3))
            pos[j] = new
            print(f"squeezed pair ({i},{j}) from r={r:.4f} to r={math.dist(pos[i], pos[j]):.4f}")
    inter, beyond, rmin_inter, rmin_intra, rmax_intra = pair_stats(pos, ids)
    print(f"scene: {len(cells)} cells ({'+'.join(map(str, sizes))}), {len(pos)} particles")
    print(f"intercellular pairs within 1.5: {inter}; min r {rmin_inter:.4f}")
    print(f"intracellular pairs beyond xi=2: {beyond}; r range {rmin_intra:.4f}..{rmax_intra:.4f}")
    ver, th, rows = run0(os.path.join(args.workdir, "forces"), pos, ids)
    moved = max(abs(r[2 + a] - p[a]) for r, p in zip(rows, pos) for a in range(3))
    assert moved == 0.0, f"dumped positions differ from the data file by {moved}"
    print(f"LAMMPS {ver}")
    print(f"E_inter (pair) = {th['E_vdwl']!r}")
    print(f"E_intra (bond) = {th['E_bond']!r}")
    frms = math.sqrt(sum(r[5] ** 2 + r[6] ** 2 + r[7] ** 2 for r in rows) / len(rows))
    print(f"per-atom force RMS = {frms:.6g}; dump at {os.path.join(args.workdir, 'forces', 'forces.dump')}")
    if args.reference:
        with open(args.reference, "w") as f:
            f.write(
                f"# lammps_version=\"{ver}\" e_inter={th['E_vdwl']!r} e_intra={th['E_bond']!r} "
                f"cells_per_aggregate={','.join(map(str, sizes))} bond_table=linear,{TABLE_N},{TABLE_LO},{TABLE_HI} "
                f"pair=lj/expand,{EPS_INTER},{SIGMA_INTER},{-DELTA},cut{CUT_INTER + DELTA}\n"
            )
            f.write("# cell x y z fx fy fz (LAMMPS run 0; written by bench/lammps/cpd_lammps.py forces --reference)\n")
            for (aid, mol, *_), p in zip(rows, pos):
                fx, fy, fz = rows[aid - 1][5:8]
                f.write(f"{mol - 1} {p[0]!r} {p[1]!r} {p[2]!r} {fx:.12e} {fy:.12e} {fz:.12e}\n")
        print(f"reference written to {args.reference} ({os.path.getsize(args.reference)} bytes)")


def cmd_throughput(args):
    cells, sizes = build_scene(args)
    pos, ids = flatten(cells)
    n = len(pos)
    wd = os.path.join(args.workdir, "throughput")
    os.makedirs(wd, exist_ok=True)
    write_table(os.path.join(wd, "intra.table"))
    write_data(os.path.join(wd, "scene.data"), pos, ids)
    has_omp = "OPENMP" in subprocess.run([lmp_path(), "-h"], env=lmp_env(), capture_output=True, text=True).stdout
    configs = []
    for skin in args.skins:
        for ranks in args.ranks:
            configs.append((skin, ranks, 1, False))
        if has_omp:
            for threads in args.threads:
                configs.append((skin, 1, threads, True))
    print(f"scene: {len(cells)} cells ({'+'.join(map(str, sizes))}), {n} particles; {args.steps} steps of fix brownian, dt {DT}; "
          f"{os.cpu_count()} CPUs; OMP_WAIT_POLICY={OMP_WAIT_POLICY}; best of {args.repeat}")
    print(f"{'skin':>5} {'ranks':>5} {'omp':>4} {'loop_s':>9} {'particle-steps/s':>17} {'neigh builds':>12} {'pair%':>6} {'bond%':>6} {'neigh%':>6} {'comm%':>6} {'load1':>5}")
    results = []
    for skin, ranks, threads, omp in configs:
        deck = deck_header(skin, args.comm_cutoff) + f"""thermo_style custom step pe evdwl ebond
thermo_modify norm no
thermo {max(args.steps // 4, 1)}
fix bd all brownian 1.0 {args.seed} gamma_t 1.0 rng gaussian
run {args.steps}
"""
        name = f"bd_skin{skin}_np{ranks}_omp{threads if omp else 0}"
        with open(os.path.join(wd, name + ".in"), "w") as f:
            f.write(deck)
        loop, load = float("inf"), os.getloadavg()[0]
        for _ in range(args.repeat):  # best of --repeat (the machine may be shared)
            text, _wall = run_lmp(wd, name + ".in", ranks=ranks, threads=threads, omp=omp, log=name + ".log")
            m = re.search(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
            if float(m.group(1)) < loop:
                loop, logtext = float(m.group(1)), text
        builds = re.search(r"Neighbor list builds = (\d+)", logtext)
        share = {}
        for sec in ("Pair", "Bond", "Neigh", "Comm"):
            mm = re.search(rf"^{sec}\s*\|.*\|\s*([\d.]+)\s*$", logtext, re.M)
            share[sec] = float(mm.group(1)) if mm else float("nan")
        rate = n * args.steps / loop
        results.append((skin, ranks, threads if omp else 0, loop, rate))
        print(f"{skin:5.2f} {ranks:5d} {threads if omp else '-':>4} {loop:9.3f} {rate:17.4g} {builds.group(1) if builds else '?':>12} "
              f"{share['Pair']:6.1f} {share['Bond']:6.1f} {share['Neigh']:6.1f} {share['Comm']:6.1f} {load:5.2f}", flush=True)
    print(f"LAMMPS {lammps_version(logtext)}; logs in {wd}; load1 = 1-minute load average before each configuration")
    return results


def cmd_compare(args):
    """This engine and LAMMPS on the same relaxed 10,000-CP pair, one after the other."""
    root = os.path.abspath(os.path.join(HERE, "..", ".."))
    scene = os.path.join(args.workdir, "bench_pair.csv")
    cmd = ["cargo", "bench", "-p", "cpd", "--bench", "throughput", "--",
           "--scene-out", scene, "--skins", ",".join(str(s) for s in args.engine_skins)]
    print(f"$ {' '.join(cmd)}   (load1 {os.getloadavg()[0]:.2f})", flush=True)
    out = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=True).stdout
    print(out, end="", flush=True)
    ours = {}
    for m in re.finditer(r"skin ([\d.]+) (\w+) threads (\d+): ([\d.]+) M", out):
        key = (m.group(2), int(m.group(3)))
        ours[key] = max(ours.get(key, 0.0), float(m.group(4)) * 1e6)
    args.csv, args.pair, args.cells = [scene], False, None
    print(f"\n$ LAMMPS on {scene}   (load1 {os.getloadavg()[0]:.2f})", flush=True)
    lammps = cmd_throughput(args)
    best = {cores: max(r[4] for r in lammps if max(r[1], r[2]) == cores) for cores in (1, 2)}
    print("\n| cores | LAMMPS best | cpdmd f64 | ratio | cpdmd f32 | ratio |")
    print("|---|---|---|---|---|---|")
    for cores in (1, 2):
        d, f = ours.get(("Double", cores), float("nan")), ours.get(("Single", cores), float("nan"))
        print(f"| {cores} | {best[cores] / 1e6:.2f} M | {d / 1e6:.2f} M | {d / best[cores]:.2f}x | "
              f"{f / 1e6:.2f} M | {f / best[cores]:.2f}x |")


# ----------------------------------------------------------------------------- fusion
def read_scene(path):
    """pair.csv of `fusion_check prepare` (x,y,z,cell,aggregate), rows in atom-id order."""
    pos, cells = [], []
    with open(path) as f:
        header = f.readline().strip().split(",")
        ix = [header.index(c) for c in ("x", "y", "z", "cell")]
        for line in f:
            if line.strip():
                v = line.strip().split(",")
                pos.append(tuple(float(v[ix[a]]) for a in range(3)))
                cells.append(int(v[ix[3]]))
    return pos, cells


def run_pool(jobs, parallel, pause_file=None):
    """Runs (name, cmd, cwd, env, stdout_path) jobs, `parallel` at a time. While `pause_file`
    exists every running child is stopped (SIGSTOP) and resumed (SIGCONT) once it is gone, so a
    long comparison can yield the CPUs to someone timing a benchmark without changing results."""
    import signal
    pending, running, paused = list(jobs), [], False
    while pending or running:
        if pause_file:
            want = os.path.exists(pause_file)
            if want != paused:
                for _name, p, _f, _t in running:
                    os.killpg(p.pid, signal.SIGSTOP if want else signal.SIGCONT)
                paused = want
                print(f"  [{time.strftime('%H:%M:%S')}] {'paused: ' + pause_file + ' exists' if want else 'resumed'}", flush=True)
        while pending and len(running) < parallel and not paused:
            name, cmd, cwd, env, out = pending.pop(0)
            f = open(out, "w")
            p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
            print(f"  [{time.strftime('%H:%M:%S')}] start {name}: {' '.join(cmd)}", flush=True)
            running.append((name, p, f, time.perf_counter()))
        for item in list(running):
            name, p, f, t0 = item
            if p.poll() is not None:
                f.close()
                running.remove(item)
                print(f"  [{time.strftime('%H:%M:%S')}] done {name} (rc {p.returncode}, {time.perf_counter() - t0:.0f} s)", flush=True)
                if p.returncode != 0:
                    for _n, q, g, _t in running:
                        os.killpg(q.pid, signal.SIGCONT)
                        os.killpg(q.pid, signal.SIGTERM)
                        g.close()
                    tail = "\n".join(open(f.name).read().splitlines()[-20:])
                    raise RuntimeError(f"{name} failed (rc {p.returncode}); {f.name}:\n{tail}")
        time.sleep(1.0)


def cmd_fusion(args):
    """The same fusion pair in LAMMPS (fix brownian) and this engine; theta(t) through one analysis."""
    root = os.path.abspath(os.path.join(HERE, "..", ".."))
    scene = os.path.abspath(args.scene)
    out = os.path.abspath(args.out or os.path.dirname(scene))
    os.makedirs(out, exist_ok=True)
    every = int(round(args.every / DT))
    steps = int(round(args.time / DT))
    if steps % every:
        sys.exit(f"--time {args.time} is not a multiple of --every {args.every}")
    example = os.path.join(root, "target", "release", "examples", "fusion_check")
    if not args.no_build:
        cmd = ["cargo", "build", "--release", "-p", "cpd", "--example", "fusion_check"]
        print(f"$ {' '.join(cmd)}", flush=True)
        subprocess.run(cmd, cwd=root, check=True)
    pos, cells = read_scene(scene)
    n = len(pos)
    print(f"scene {scene}: {n} particles, {len(set(cells))} cells; {steps} steps (t = {args.time} T), "
          f"a frame every {every} steps ({args.every} T); seeds {args.seeds}; {args.parallel} run(s) at a time", flush=True)
    jobs = []
    for seed in args.seeds:
        wd = os.path.join(args.workdir, f"fusion_seed{seed}")
        dump = os.path.join(wd, "traj.dump")
        csv = os.path.join(out, f"lammps_seed{seed}.csv")
        os.makedirs(wd, exist_ok=True)
        if not (args.reuse and os.path.exists(os.path.join(wd, "done"))):
            write_table(os.path.join(wd, "intra.table"))
            write_data(os.path.join(wd, "scene.data"), pos, cells)
            deck = deck_header(args.skin, args.comm_cutoff) + f"""thermo_style custom step pe evdwl ebond
thermo_modify norm no format float %.15g
thermo {every}
dump d all custom {every} traj.dump id mol x y z
dump_modify d sort id format float %.17g
fix bd all brownian 1.0 {seed} gamma_t 1.0 rng gaussian
run {steps}
shell touch done
"""
            with open(os.path.join(wd, "fusion.in"), "w") as f:
                f.write(deck)
            for stale in ("done", "traj.dump"):
                if os.path.exists(os.path.join(wd, stale)):
                    os.remove(os.path.join(wd, stale))
            cmd = [lmp_path(), "-in", "fusion.in", "-log", "log.lammps", "-screen", "none", "-nocite"]
            jobs.append((f"LAMMPS seed {seed}", cmd, wd, lmp_env(1), os.path.join(wd, "stdout.txt")))
        ours = os.path.join(out, f"cpdmd_seed{seed}.csv")
        if not (args.reuse and os.path.exists(ours + ".done")):
            env = dict(os.environ, RAYON_NUM_THREADS=str(args.engine_threads))
            cmd = [example, "engine", "--scene", scene, "--seed", str(seed), "--time", repr(args.time),
                   "--every", repr(args.every), "--out", ours]
            jobs.append((f"cpdmd seed {seed}", ["sh", "-c", '"$@" && touch "$0.done"', ours] + cmd, root, env,
                         os.path.join(out, f"cpdmd_seed{seed}.log")))
    print(f"{len(jobs)} run(s) to do (load1 {os.getloadavg()[0]:.2f})", flush=True)
    started = time.perf_counter()
    run_pool(jobs, args.parallel, args.pause_while)
    print(f"all runs finished in {time.perf_counter() - started:.0f} s", flush=True)
    version = "unknown"
    for seed in args.seeds:
        wd = os.path.join(args.workdir, f"fusion_seed{seed}")
        logtext = open(os.path.join(wd, "log.lammps")).read()
        version = lammps_version(logtext)
        m = re.search(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", logtext)
        b = re.search(r"Neighbor list builds = (\d+)", logtext)
        if m:
            print(f"LAMMPS seed {seed}: {m.group(3)} steps, {m.group(4)} atoms, loop {float(m.group(1)):.0f} s "
                  f"({int(m.group(4)) * int(m.group(3)) / float(m.group(1)) / 1e6:.2f} M particle-steps/s), "
                  f"{b.group(1) if b else '?'} neighbour builds")
        csv = os.path.join(out, f"lammps_seed{seed}.csv")
        subprocess.run([example, "analyse", "--scene", scene, "--dump", os.path.join(wd, "traj.dump"),
                        "--out", csv], check=True)
        # LAMMPS's own E_vdwl, E_bond at each frame against this engine's energies of the dumped frame.
        thermo = {}
        in_run = False
        for l in logtext.splitlines():
            v = l.split()
            if v[:4] == ["Step", "PotEng", "E_vdwl", "E_bond"]:
                in_run = True
            elif l.startswith("Loop time"):
                in_run = False
            elif in_run and len(v) == 4:
                thermo[int(v[0])] = (float(v[2]), float(v[3]))
        worst = [0.0, 0.0]
        with open(csv) as f:
            next(f)
            for line in f:
                v = [float(x) for x in line.split(",")]
                lm = thermo.get(int(round(v[0] / DT)))
                if lm:
                    for k in (0, 1):
                        worst[k] = max(worst[k], abs(v[6 + k] - lm[k]) / max(abs(lm[k]), 1e-9))
        print(f"  energies of the dumped frames (this engine) against LAMMPS's thermo at the same steps "
              f"({len(thermo)} lines): max relative difference E_inter {worst[0]:.1e}, E_intra {worst[1]:.1e}")
    for seed in args.seeds:
        log = os.path.join(out, f"cpdmd_seed{seed}.log")
        line = [l for l in open(log).read().splitlines() if l.startswith("engine seed")]
        print(line[-1] if line else f"cpdmd seed {seed}: no summary line in {log}")
    cmd = [example, "summary", "--scene", scene, "--label", "LAMMPS"] + \
          [os.path.join(out, f"lammps_seed{s}.csv") for s in args.seeds] + ["--label", "cpdmd"] + \
          [os.path.join(out, f"cpdmd_seed{s}.csv") for s in args.seeds]
    text = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    print(f"\nLAMMPS {version} (fix brownian, rng gaussian, skin {args.skin}, 1 rank) and cpdmd "
          f"(Euler-Maruyama, counter-based noise, default settings) from the same scene:")
    print(text, end="")
    with open(os.path.join(out, "fusion_summary.md"), "w") as f:
        f.write(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workdir", default=os.path.join(HERE, "work"))
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("pair-check")
    p = sub.add_parser("fusion", help="the same fusion pair in LAMMPS and in this engine, several seeds each")
    p.add_argument("--scene", required=True, help="pair.csv of `fusion_check prepare` (x,y,z,cell,aggregate)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--time", type=float, required=True, help="fusion time (CPD units T)")
    p.add_argument("--every", type=float, required=True, help="time between analysed frames (T)")
    p.add_argument("--out", help="folder of the per-seed CSVs and the summary (default: the scene's)")
    p.add_argument("--skin", type=float, default=0.8, help="LAMMPS neighbour skin (speed only: check yes)")
    p.add_argument("--comm-cutoff", type=float, default=4.5)
    p.add_argument("--parallel", type=int, default=2, help="runs at a time (each LAMMPS run is 1 rank)")
    p.add_argument("--engine-threads", type=int, default=1, help="RAYON_NUM_THREADS of each engine run")
    p.add_argument("--pause-while", help="stop (SIGSTOP) the runs while this file exists, resume after")
    p.add_argument("--reuse", action="store_true", help="skip runs that finished before (LAMMPS `done`, engine .done)")
    p.add_argument("--no-build", action="store_true", help="do not run cargo build for the example")
    for name in ("forces", "throughput", "compare"):
        p = sub.add_parser(name)
        if name == "compare":
            p.add_argument("--engine-skins", type=float, nargs="*", default=[0.6, 0.8, 1.0],
                           help="skins of this engine's runs (the best is compared)")
        p.add_argument("--csv", action="append", required=name != "compare",
                       help="positions.csv of a cpd.aggregate run (repeat for a pair)")
        p.add_argument("--pair", action="store_true", help="with one --csv: use it twice, side by side")
        p.add_argument("--cells", type=int, help="keep only this many cells per aggregate (nearest its centre)")
        p.add_argument("--gap", type=float, default=1.0, help="x gap between the closest particle centres")
        if name == "forces":
            p.add_argument("--round", type=int, default=6, help="decimals kept in positions (the reference stores them)")
            p.add_argument("--squeeze", type=float, nargs="*", help="move the closest intercellular pair to this r")
            p.add_argument("--reference", help="write the test reference file here")
        if name != "forces":
            p.add_argument("--steps", type=int, default=2000)
            p.add_argument("--seed", type=int, default=12345)
            p.add_argument("--comm-cutoff", type=float, default=4.5,
                           help="ghost cutoff: must exceed the longest bond (intracellular pair), else LAMMPS stops with 'Bond atoms missing'")
            p.add_argument("--omp-wait-policy", default="passive", choices=["passive", "active", "default"],
                           help="OMP_WAIT_POLICY for the OpenMP runs; spinning threads (active, libgomp's default) "
                                "collapse when another process shares the cores")
            p.add_argument("--repeat", type=int, default=1, help="runs per configuration; the fastest is reported")
            p.add_argument("--ranks", type=int, nargs="*", default=[1, 2])
            p.add_argument("--threads", type=int, nargs="*", default=[1, 2])
            p.add_argument("--skins", type=float, nargs="*", default=[0.8, 0.4])
    args = ap.parse_args()
    args.second_centre = second_centre_default
    global OMP_WAIT_POLICY
    OMP_WAIT_POLICY = getattr(args, "omp_wait_policy", OMP_WAIT_POLICY)
    os.makedirs(args.workdir, exist_ok=True)
    {"pair-check": cmd_pair_check, "forces": cmd_forces, "throughput": cmd_throughput,
     "compare": cmd_compare, "fusion": cmd_fusion}[args.cmd](args)


if __name__ == "__main__":
    main()
