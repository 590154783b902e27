#!/usr/bin/env python3
"""engine/membrane against MDAnalysis 2.x and LiPyphilic on one trajectory (issue 15, item 7).

Usage:
    python3 bench/membrane/compare_mdanalysis.py --pdb TOPOLOGY.pdb --dcd TRAJECTORY.dcd \
        --rust RUST.json [--out bench/membrane/results/compare_<date>.txt]

RUST.json is what `cargo bench -p membrane --bench peer_frames` wrote for the same files. Every
observable of that pass gets a peer here: MDAnalysis's own analysis classes where they exist
(LinearDensity, InterRDF, EinsteinMSD, LeafletFinder, lib.correlations.autocorrelation, the
engine of SurvivalProbability), LiPyphilic's (AssignLeaflets, MembThickness, SCC, ZPositions,
ZAngles) when it is installed, and NumPy with the crate's stated convention where neither has
one (water dipole, distinct coordination, resident-water lateral MSD). Each peer is timed as a
user runs it (one pass over the trajectory per class); the sum is the set's frames/s.

Each result is compared per frame or per bin with the Rust one. Where the difference is larger
than 1e-6 relative, the row names the convention that explains it, and an untimed NumPy pass that
follows the crate's conventions exactly (f32 positions read as the Rust DCD reader reads them,
molecules whole, bilayer centre by the circular mean, the same bins and drift removal) shows the
difference that remains when the convention is matched ("verified").
"""

import argparse
import datetime
import json
import math
import os
import platform
import sys
import time
import warnings

import numpy as np

warnings.filterwarnings("ignore")

import MDAnalysis as mda  # noqa: E402
import scipy  # noqa: E402
import scipy.optimize  # noqa: E402
from MDAnalysis.analysis.leaflet import LeafletFinder  # noqa: E402
from MDAnalysis.analysis.lineardensity import LinearDensity  # noqa: E402
from MDAnalysis.analysis.msd import EinsteinMSD  # noqa: E402
from MDAnalysis.analysis.rdf import InterRDF  # noqa: E402
from MDAnalysis.lib.correlations import autocorrelation  # noqa: E402
from MDAnalysis.lib.distances import capped_distance  # noqa: E402
from MDAnalysis.transformations import NoJump  # noqa: E402

try:
    import lipyphilic
    from lipyphilic.analysis.memb_thickness import MembThickness
    from lipyphilic.analysis.order_parameter import SCC
    from lipyphilic.analysis.z_angles import ZAngles
    from lipyphilic.analysis.z_positions import ZPositions
    from lipyphilic.leaflets.assign_leaflets import AssignLeaflets
except ImportError:  # the rows that need it are skipped and say so
    lipyphilic = None

NM = 0.1  # nm per Å
F32_NM = ("f32 nm: the Rust DCD reader keeps positions as f32 nm (the file's f32 Å × 0.1, "
          "rounded again: ~3e-8 relative)")
G_CM3_PER_AMU_NM3 = 1.66053906660e-3
AVOGADRO_1E24 = mda.units.constants["N_Avogadro"] * 1e-24  # LinearDensity's unit factor
LIPID = "resname DMP DMPC"
WATER = "resname HOH TIP3 SOL"
HEADGROUP = ("N C11 H11A H11B C12 H12A H12B C13 H13A H13B H13C C14 H14A H14B H14C C15 H15A "
             "H15B H15C P O11 O12 O13 O14").split()


def spellings(name):
    """engine/membrane's name_spellings: C210 is also written 0C21."""
    out = [name]
    if len(name) == 4 and name[-1].isdigit():
        out.append(name[3] + name[:3])
    return out


def names_clause(names):
    return "name " + " ".join(s for n in names for s in spellings(n))


def chain_names(digit, letters, carbons=14):
    names = []
    for n in range(2, carbons + 1):
        names.append(f"C{digit}{n}")
        for letter in letters[: 3 if n == carbons else 2]:
            names.append(f"H{n}{letter}")
    return names


SELECTIONS = {
    "all": "all",
    "lipid": LIPID,
    "water": WATER,
    "water_oxygen": f"{WATER} and element O",
    "P": f"{LIPID} and name P",
    "N": f"{LIPID} and name N",
    "headgroup": f"{LIPID} and {names_clause(HEADGROUP)}",
    "tails": f"{LIPID} and {names_clause(chain_names('3', 'XYZ') + chain_names('2', 'RST'))}",
    "terminal_sn1": f"{LIPID} and {names_clause(['C314'])}",
    "terminal_sn2": f"{LIPID} and {names_clause(['C214'])}",
}


# ---------------------------------------------------------------------------------------------
# Small helpers


def wrap_centred(x, l):
    return x - l * np.floor(x / l + 0.5)


def wrap_positive(x, l):
    return x - l * np.floor(x / l)


def max_rel(a, b, floor=0.0):
    """max |a − b| / |b| over the entries with |b| > floor (floor: a fraction of max |b|)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    mask = np.abs(b) > floor * np.max(np.abs(b)) if b.size else b.astype(bool)
    mask &= b != 0
    return float(np.max(np.abs(a[mask] - b[mask]) / np.abs(b[mask]))) if mask.any() else 0.0


def max_abs(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def direct_msd(series):
    """series (frames, particles, dims): the window-averaged MSD at every lag, over particles."""
    n = series.shape[0]
    out = np.zeros(n)
    for m in range(1, n):
        d = series[m:] - series[:-m]
        out[m] = np.mean(np.sum(d * d, axis=2))
    return out


def fft_msd(series):
    """The same by FFT (Calandrini et al.), per particle and axis, as EinsteinMSD's fft=True."""
    n = series.shape[0]
    x = series - series.mean(axis=0)
    f = np.fft.rfft(x, n=2 * n, axis=0)
    s2 = np.fft.irfft(f * np.conj(f), axis=0)[:n] / (n - np.arange(n))[:, None, None]
    sq = x * x
    s1 = np.zeros_like(s2)
    q = 2 * sq.sum(axis=0)
    for m in range(n):
        if m > 0:
            q = q - sq[m - 1] - sq[n - m]
        s1[m] = q / (n - m)
    return np.mean(np.sum(s1 - 2 * s2, axis=2), axis=1)


def slope_in(lag, msd, window):
    lag = lag[:len(msd)]  # the crate's MSD stops at its maximum lag
    sel = (lag >= window[0]) & (lag <= window[1])
    return np.polyfit(lag[sel], msd[sel], 1)[0]


def gaussian_fwhm(z, p, tight=False):
    total = p.sum()
    mean = (z * p).sum() / total
    sd = math.sqrt((p * (z - mean) ** 2).sum() / total)
    popt, _ = scipy.optimize.curve_fit(
        lambda x, a, mu, s: a * np.exp(-0.5 * ((x - mu) / s) ** 2), z, p, p0=[p.max(), mean, sd],
        **(dict(xtol=1e-15, ftol=1e-15, gtol=1e-15) if tight else {}))
    return 2 * math.sqrt(2 * math.log(2)) * abs(popt[2])


class Timer:
    """Runs each peer `repeat` times and keeps the median wall time (and the last result)."""

    def __init__(self, repeat=1):
        self.rows = []
        self.cpu = []
        self.repeat = repeat

    def run(self, observable, peer, fn, in_set=True):
        times, cpu = [], []
        for _ in range(self.repeat):
            started, cpu_started = time.perf_counter(), time.process_time()
            out = fn()
            times.append(time.perf_counter() - started)
            cpu.append(time.process_time() - cpu_started)
        self.rows.append((observable, peer, float(np.median(times)), in_set))
        self.cpu.append((observable, float(np.median(cpu)), in_set))
        return out


class CentreShift:
    """A transformation: z moved so that the lipids' centre of mass (MDAnalysis's own
    center_of_mass, mass-weighted, no circular mean) lands at `target` Å."""

    def __init__(self, lipid_indices, masses, target):
        self.ix, self.m, self.target = lipid_indices, masses[lipid_indices], target
        self.total = self.m.sum()

    def __call__(self, ts):
        c = float(np.dot(self.m, ts.positions[self.ix, 2]) / self.total)
        ts.positions[:, 2] += self.target - c
        return ts


# ---------------------------------------------------------------------------------------------
# The crate's conventions in NumPy, for the verification (untimed)


class Ours:
    """Frames as engine/membrane's BilayerFrame has them, from an MDAnalysis universe."""

    def __init__(self, u, masses, lipid_atoms):
        self.u, self.m = u, masses
        self.lipid_atoms = lipid_atoms
        first = np.empty(u.atoms.n_atoms, dtype=np.int64)
        for r in u.residues:
            first[r.atoms.ix] = r.atoms.ix[0]
        self.first = first

    def frame(self, ts):
        # The Rust DCD reader: f32 Å → f64 → × 0.1 → f32 nm; the pass works in f64.
        p = (ts.positions.astype(np.float64) * NM).astype(np.float32).astype(np.float64)
        box = ts.dimensions[:3].astype(np.float64) * NM
        d = wrap_centred(p - p[self.first], box)
        p = p[self.first] + d
        z = p[self.lipid_atoms, 2]
        m = self.m[self.lipid_atoms]
        ang = 2 * np.pi * z / box[2]
        z0 = box[2] * math.atan2(np.dot(m, np.sin(ang)), np.dot(m, np.cos(ang))) / (2 * np.pi)
        dz = wrap_centred(z - z0, box[2])
        centre = wrap_positive(z0 + np.dot(m, dz) / m.sum(), box[2])
        f = p[self.first]
        shift = np.stack([wrap_positive(f[:, 0], box[0]) - f[:, 0],
                          wrap_positive(f[:, 1], box[1]) - f[:, 1],
                          wrap_centred(f[:, 2] - centre, box[2]) - f[:, 2]], axis=1)
        return p + shift, centre, box


class Unwrap:
    def __init__(self):
        self.prev = self.now = None

    def step(self, x, box):
        if self.prev is None:
            self.prev, self.now = x.copy(), x.copy()
        else:
            self.now = self.now + wrap_centred(x - self.prev, box)
            self.prev = x.copy()
        return self.now


# ---------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pdb", required=True)
    ap.add_argument("--dcd", required=True)
    ap.add_argument("--rust", required=True)
    ap.add_argument("--out")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run each timed peer this many times, keep the median")
    ap.add_argument("--notes", help="a text file whose lines go into the report (memory)")
    args = ap.parse_args()
    load_start = os.getloadavg()
    R = json.load(open(args.rust))
    res = R["results"]
    n = R["timing"]["frames"]
    masses = np.array(R["masses_amu"])
    charges = np.array(R["charges_e"])
    electrons = np.array(R["atomic_numbers"], float) - charges
    par = R["parameters"]
    groups = {k: np.array(v, dtype=np.int64) for k, v in R["groups"].items()}
    ours_leaf = np.array(res["frames"]["leaflets"]).T  # (lipids, frames), +1 upper
    ours_centre = np.array(res["frames"]["centre_z_nm"])
    rows = []  # (observable, quantity, peer, max difference, explanation, verified)
    notes = []
    timer = Timer(args.repeat)

    def row(obs, quantity, peer, diff, explanation="", verified=""):
        rows.append((obs, quantity, peer, diff, explanation, verified))

    def universe(charge_values=charges, transformations=()):
        u = mda.Universe(args.pdb, args.dcd)
        u.atoms.masses = masses
        u.add_TopologyAttr("charges", charge_values)
        if transformations:
            u.trajectory.add_transformations(*transformations)
        return u

    u = universe()
    assert len(u.trajectory) >= n, "the DCD has fewer frames than the Rust pass"
    box_a = u.trajectory[0].dimensions[:3].astype(float)
    dt = u.trajectory.dt
    lipids = u.select_atoms(LIPID)
    P = u.select_atoms(SELECTIONS["P"])
    O = u.select_atoms(SELECTIONS["water_oxygen"])
    mismatch = [k for k, sel in SELECTIONS.items()
                if not np.array_equal(u.select_atoms(sel).ix, groups[k])]
    notes.append("index groups: MDAnalysis selections give the crate's atoms exactly"
                 if not mismatch else f"index groups that differ: {mismatch}")

    # Reading alone, for scale.
    started = time.perf_counter()
    for _ in u.trajectory[:n]:
        pass
    read_s = time.perf_counter() - started

    # --- leaflets ------------------------------------------------------------------------------
    if lipyphilic:
        al = timer.run("leaflets", "LiPyphilic AssignLeaflets", lambda: AssignLeaflets(
            u, SELECTIONS["P"]).run(stop=n))
        leaf = al.leaflets.astype(int)
        peer_leaf = "LiPyphilic AssignLeaflets"
    else:
        def numpy_leaflets():
            out = np.zeros((P.n_atoms, n), int)
            for k, _ in enumerate(u.trajectory[:n]):
                z = P.positions[:, 2]
                out[:, k] = np.where(z > z.mean(), 1, -1)
            return out
        leaf = timer.run("leaflets", "NumPy (P z against mean P z)", numpy_leaflets)
        peer_leaf = "NumPy (no LiPyphilic)"
    agree = float(np.mean(leaf == ours_leaf))
    row("leaflets", "lipid-frames assigned alike", peer_leaf, f"{agree:.4f} agree (of "
        f"{leaf.size})", "midpoint: mean P z (AssignLeaflets) vs lipid centre of mass; no lipid "
        "is near the midplane" if agree == 1 else "see notes")

    def leafletfinder():
        out = np.zeros((P.n_atoms, n), int)
        for k, _ in enumerate(u.trajectory[:n]):
            lf = LeafletFinder(u, SELECTIONS["P"], cutoff=15.0, pbc=True)
            comps = sorted(lf.groups()[:2], key=lambda g: -g.positions[:, 2].mean())
            for sign, g in zip((1, -1), comps):
                out[np.isin(P.ix, g.ix), k] = sign
        return out
    lf_leaf = timer.run("leaflets", "MDAnalysis LeafletFinder (15 Å, pbc)", leafletfinder,
                        in_set=False)
    row("leaflets", "lipid-frames assigned alike", "MDAnalysis LeafletFinder",
        f"{np.mean(lf_leaf == ours_leaf):.4f} agree", "graph of P within 15 Å vs sign of z from "
        "the centre; a flat bilayer gives the same sets")
    constant = bool(np.all(leaf == leaf[:, :1]))
    upper0 = P[leaf[:, 0] == 1]
    lower0 = P[leaf[:, 0] == -1]

    # --- bilayer centre ------------------------------------------------------------------------
    mda_centre = np.array([lipids.center_of_mass()[2] * NM for _ in u.trajectory[:n]])
    row("frame", "bilayer centre z per frame (nm)", "AtomGroup.center_of_mass",
        f"{max_abs(mda_centre, ours_centre):.2e} abs",
        "circular-mean COM vs plain COM: equal for a bilayer that is whole in z; f32 positions")

    # --- density -------------------------------------------------------------------------------
    w_a = par["profile_bin_nm"] / NM
    nb = int(round(box_a[2] / w_a))
    shift_a = w_a * math.ceil(box_a[2] / (2 * w_a))  # bilayer centre here: an MDA bin edge
    u_c = universe(electrons, [CentreShift(lipids.ix, masses, shift_a)])
    dens = res["density"]
    vol = np.array(dens["mean_slab_volume_nm3"])
    k_first = int(round(dens["z_nm"][0] / par["profile_bin_nm"] - 0.5))
    ks = k_first + np.arange(len(vol))
    j_of_k = (ks + int(round(shift_a / w_a))) % nb  # the MDA bin each of our slabs falls in

    def fold(values):
        """Our slabs folded onto LinearDensity's bins (two half slabs at ±L_z/2 make one)."""
        num = np.bincount(j_of_k, weights=np.asarray(values) * vol, minlength=nb)
        den = np.bincount(j_of_k, weights=vol, minlength=nb)
        return num / den

    ld_results = {}
    for g in dens["groups"]:
        name = g["group"]
        ag = u_c.select_atoms(SELECTIONS[name])
        ld = timer.run("density", "MDAnalysis LinearDensity",
                       lambda ag=ag: LinearDensity(ag, grouping="atoms", binsize=w_a).run(stop=n))
        assert ld.nbins == nb
        mass = ld.results.z.mass_density
        elec = ld.results.z.charge_density * AVOGADRO_1E24 * 1e3  # back to e/nm³
        ld_results[name] = (mass, elec)
    # Verification: the same slabs filled from the crate's z (f64, circular-mean centre).
    ours_fr = Ours(universe(), masses, groups["lipid"])
    ver_mass = {g["group"]: np.zeros(len(vol)) for g in dens["groups"]}
    ver_elec = {g["group"]: np.zeros(len(vol)) for g in dens["groups"]}
    flipped = {g["group"]: 0 for g in dens["groups"]}
    peer_bins_flipped = 0
    atom_frames = 0
    from MDAnalysis.lib.distances import apply_PBC
    for ts in ours_fr.u.trajectory[:n]:
        p, c, box = ours_fr.frame(ts)
        z = wrap_centred(p[:, 2], box[2])
        k = np.floor(z / par["profile_bin_nm"]).astype(int) - k_first
        for g in dens["groups"]:
            ix = groups[g["group"]]
            ver_mass[g["group"]] += np.bincount(k[ix], weights=masses[ix], minlength=len(vol))
            ver_elec[g["group"]] += np.bincount(k[ix], weights=electrons[ix], minlength=len(vol))
        # LinearDensity's own arithmetic: f32 z moved by (shift − COM), wrapped, binned.
        zf = ts.positions.copy()
        cm = float(np.dot(masses[groups["lipid"]], zf[groups["lipid"], 2]) /
                   masses[groups["lipid"]].sum())
        zf[:, 2] += shift_a - cm
        zf = apply_PBC(zf, ts.dimensions)
        j_peer = np.minimum((zf[:, 2] / w_a).astype(int), nb - 1)
        moved = j_peer != j_of_k[k]
        peer_bins_flipped += int(np.sum(moved))
        for g in dens["groups"]:
            flipped[g["group"]] += int(np.sum(moved[groups[g["group"]]]))
        atom_frames += len(k)
    for g in dens["groups"]:
        name = g["group"]
        mass, elec = ld_results[name]
        ours_mass = fold(g["mass_density_g_cm3"])
        d_peer = max_rel(mass, ours_mass, 0.01)
        ver = ver_mass[name] * G_CM3_PER_AMU_NM3 / (vol * n)
        d_ver = max_rel(ver, np.array(g["mass_density_g_cm3"]), 0.01)
        row("density", f"mass density {name} (g/cm³, per bin > 1% of peak)",
            "LinearDensity", f"{d_peer:.2e} rel",
            "f32: LinearDensity shifts and bins f32 Å (z moved by 46 Å − COM, since its bins "
            "start at z = 0 of the box), ours bins f64 z from f32 nm; an atom within ~1e-5 Å of "
            "an edge changes bin" if d_peer > 1e-6 else
            ("Avogadro: MDAnalysis's 6.02214129e23 (CODATA 2010) vs the exact 6.02214076e23"
             if d_peer > 1e-8 else ""),
            f"ours-convention NumPy: {d_ver:.1e}; LinearDensity's f32 arithmetic puts "
            f"{flipped[name]} atom-frames in another bin" if d_peer > 1e-6 else
            ("LinearDensity × 6.02214129/6.02214076: " + f"{max_rel(mass * 6.02214129 / 6.02214076, ours_mass, 0.01):.1e}"
             if d_peer > 1e-8 else ""))
        if g.get("electron_density_e_nm3") is not None:
            d_e = max_rel(elec, fold(g["electron_density_e_nm3"]), 0.01)
            row("density", f"electron density {name} (e/nm³)",
                "LinearDensity charge_density, charges = Z − q", f"{d_e:.2e} rel",
                "f32 bin changes (as the mass density)" if d_e > 1e-6 else "",
                "ours-convention NumPy: " + f"{max_rel(ver_elec[name] / (vol * n), np.array(g['electron_density_e_nm3']), 0.01):.1e}"
                if d_e > 1e-6 else "")
    notes.append(f"density: {peer_bins_flipped} of {atom_frames} atom-frames fall in another "
                 "1 Å bin under LinearDensity's f32 shift than under the crate's f64 z "
                 "(the whole density difference)")
    # The two conventions that LinearDensity would bring by default (untimed, for the record).
    u_guess = mda.Universe(args.pdb, args.dcd, transformations=[
        CentreShift(lipids.ix, masses, shift_a)])
    u_guess.add_TopologyAttr("charges", electrons)
    ldg = LinearDensity(u_guess.atoms, binsize=w_a).run(stop=n)
    all_mass = fold(next(g for g in dens["groups"] if g["group"] == "all")["mass_density_g_cm3"])
    row("density", "mass density all, MDAnalysis's guessed masses", "LinearDensity",
        f"{max_rel(ldg.results.z.mass_density, all_mass, 0.01):.2e} rel",
        "masses: MDAnalysis's element table (O 15.999) vs CHARMM36's (O 15.9994)",
        "the same LinearDensity run with CHARMM36 masses differs from it by "
        f"{max_rel(ldg.results.z.mass_density, ld_results['all'][0], 0.01):.1e}, and from ours "
        f"by {max_rel(ld_results['all'][0], all_mass, 0.01):.1e} (the f32 bin changes)")
    u_lab = universe(electrons)
    ldl = LinearDensity(u_lab.atoms, binsize=w_a).run(stop=n)
    row("density", "mass density all, lab frame (no recentring)", "LinearDensity",
        f"{max_rel(ldl.results.z.mass_density, all_mass, 0.01):.2e} rel",
        f"bin edges: the lab frame's edges sit {(mda_centre[0] / NM) % w_a:.2f} Å off the "
        "bilayer centre", "recentred run above")

    # --- thickness -----------------------------------------------------------------------------
    th = res["thickness"]
    ours_th = np.array([s["thickness_nm"] for s in th["samples"]])
    if lipyphilic:
        mt = timer.run("thickness", "LiPyphilic MembThickness", lambda: MembThickness(
            u, lipid_sel=SELECTIONS["P"], leaflets=leaf, n_bins=1).run(stop=n))
        peer_th = mt.memb_thickness * NM
        row("thickness", "Δz P–P per frame (nm)", "MembThickness (n_bins=1)",
            f"{max_rel(peer_th, ours_th):.2e} rel", "")
    upper_z = np.array([s["upper_z_nm"] for s in th["samples"]])

    def numpy_thickness():
        out = np.zeros((n, 3))
        for k, _ in enumerate(u.trajectory[:n]):
            c = lipids.center_of_mass()[2]
            z = wrap_centred(P.positions[:, 2].astype(float) - c, box_a[2]) * NM
            out[k] = [z[leaf[:, k] == 1].mean() - z[leaf[:, k] == -1].mean(),
                      z[leaf[:, k] == 1].mean(), z[leaf[:, k] == -1].mean()]
        return out
    npth = timer.run("thickness", "NumPy (our convention)", numpy_thickness,
                     in_set=not lipyphilic)
    row("thickness", "Δz P–P per frame (nm)", "NumPy", f"{max_rel(npth[:, 0], ours_th):.2e} rel")
    row("thickness", "upper-leaflet mean P z from the centre (nm)", "NumPy",
        f"{max_rel(npth[:, 1], upper_z):.2e} rel")

    # --- order parameter -----------------------------------------------------------------------
    order = res["order"]
    bonds = []  # (chain index, carbon index, carbon name, hydrogen name)
    for ci, (digit, letters) in enumerate((("3", "XYZ"), ("2", "RST"))):
        for k, cn in enumerate(range(2, 15)):
            for letter in letters[: 3 if cn == 14 else 2]:
                bonds.append((ci, k, f"C{digit}{cn}", f"H{cn}{letter}"))
    ours_scd = np.array([[c["s_cd"] for c in ch["carbons"]] for ch in order["chains"]])
    ours_upper = np.array([[c["upper_s_cd"] for c in ch["carbons"]] for ch in order["chains"]])
    if lipyphilic:
        def scc_all():
            s = np.zeros((2, 13))
            su = np.zeros((2, 13))
            cnt = np.zeros((2, 13))
            for ci, k, c, h in bonds:
                scc = SCC(u, f"{LIPID} and {names_clause([c, h])}").run(stop=n).SCC
                s[ci, k] += np.mean(scc)
                su[ci, k] += np.mean(scc[leaf == 1])
                cnt[ci, k] += 1
            return s / cnt, su / cnt
        scc_s, scc_u = timer.run("order", f"LiPyphilic SCC, one run per C–H bond ({len(bonds)})",
                                 scc_all)
        d = max_abs(scc_s, ours_scd)
        row("order", "S_CD per carbon, sn-1 and sn-2 (26)", "LiPyphilic SCC on C–H pairs",
            f"{d:.2e} abs ({max_rel(scc_s, ours_scd):.1e} rel)",
            F32_NM
            if max_rel(scc_s, ours_scd) > 1e-6 else "")
        row("order", "S_CD upper leaflet per carbon", "LiPyphilic SCC",
            f"{max_rel(scc_u, ours_upper):.2e} rel")
    c_ix = np.array([[u.select_atoms(f"{LIPID} and {names_clause([c])}").ix,
                      u.select_atoms(f"{LIPID} and {names_clause([h])}").ix]
                     for _, _, c, h in bonds])  # (bonds, 2, lipids)
    bond_carbon = np.array([ci * 13 + k for ci, k, _, _ in bonds])

    def numpy_order():
        s = np.zeros(26)
        for _ in u.trajectory[:n]:
            x = u.atoms.positions.astype(float)
            v = wrap_centred(x[c_ix[:, 1]] - x[c_ix[:, 0]], box_a)
            cos2 = v[..., 2] ** 2 / np.sum(v * v, axis=-1)
            s += np.bincount(bond_carbon, weights=(1.5 * cos2 - 0.5).mean(axis=1), minlength=26)
        counts = np.bincount(bond_carbon, minlength=26)
        return (s / (counts * n)).reshape(2, 13)
    np_scd = timer.run("order", "NumPy, one pass (f64 bond vectors)", numpy_order, in_set=False)
    row("order", "S_CD per carbon", "NumPy one pass", f"{max_rel(np_scd, ours_scd):.2e} rel",
        F32_NM
        if max_rel(np_scd, ours_scd) > 1e-6 else "")

    # --- fluctuations --------------------------------------------------------------------------
    fl = res["fluctuations"]
    hb = par["height_bin_nm"]
    ours_mean = np.array([x["mean_z_nm"] for x in fl["lipids"]])
    ours_sd = np.array([x["sd_z_nm"] for x in fl["lipids"]])

    def histograms(z):  # z (lipids, frames) nm, per-frame leaflets
        out = []
        for sign, dist in zip((1, -1), fl["distributions"]):
            zc = np.array(dist["z_nm"])
            k0 = int(round(zc[0] / hb - 0.5))
            k = np.floor(z[leaf == sign] / hb).astype(int) - k0
            h = np.bincount(k[(k >= 0) & (k < len(zc))], minlength=len(zc)).astype(float)
            out.append((zc, h / (h.sum() * hb)))
        return out
    if lipyphilic:
        def zpos():
            zp = ZPositions(u, lipid_sel=LIPID, height_sel=SELECTIONS["P"], n_bins=1).run(stop=n)
            z = zp.z_positions * NM
            return z, histograms(z), [gaussian_fwhm(zc, p) for zc, p in histograms(z)]
        z_peer, h_peer, fwhm_peer = timer.run(
            "fluctuations", "LiPyphilic ZPositions + NumPy histogram, scipy curve_fit", zpos)
        peer_fl = "ZPositions"
    else:
        def zpos_np():
            z = np.zeros((P.n_atoms, n))
            for k, _ in enumerate(u.trajectory[:n]):
                z[:, k] = (P.positions[:, 2] - lipids.positions[:, 2].mean()) * NM
            return z, histograms(z), [gaussian_fwhm(zc, p) for zc, p in histograms(z)]
        z_peer, h_peer, fwhm_peer = timer.run("fluctuations", "NumPy (unweighted midpoint)",
                                              zpos_np)
        peer_fl = "NumPy"
    # Verification: the same with the crate's centre (mass-weighted, circular mean).
    z_ver = np.zeros((P.n_atoms, n))
    for k, ts in enumerate(ours_fr.u.trajectory[:n]):
        p, c, box = ours_fr.frame(ts)
        z_ver[:, k] = wrap_centred(p[P.ix, 2], box[2])
    d_mean = max_abs(z_peer.mean(axis=1), ours_mean)
    row("fluctuations", "per-lipid mean P z (nm)", peer_fl, f"{d_mean:.2e} abs",
        "centre: unweighted mean z of the lipid atoms (ZPositions) vs their centre of mass",
        f"ours-convention NumPy: {max_abs(z_ver.mean(axis=1), ours_mean):.1e}")
    row("fluctuations", "per-lipid SD of P z (nm)", peer_fl,
        f"{max_rel(z_peer.std(axis=1), ours_sd):.2e} rel",
        "centre (as above): the two centres move differently frame to frame",
        f"ours-convention NumPy: {max_rel(z_ver.std(axis=1), ours_sd):.1e}")
    h_ver = histograms(z_ver)
    for i, side in enumerate(("upper", "lower")):
        ours_p = np.array(fl["distributions"][i]["probability_density_per_nm"])
        row("fluctuations", f"p(z) {side} per bin (1/nm)", f"{peer_fl} + NumPy",
            f"{max_abs(h_peer[i][1], ours_p):.2e} abs",
            "centre (as above): a P near a 0.05 nm edge changes bin",
            f"ours-convention NumPy: {max_abs(h_ver[i][1], ours_p):.1e}")
        ours_fwhm = fl["distributions"][i]["gaussian"]["fwhm"]
        row("fluctuations", f"Gaussian FWHM {side} (nm)", "scipy curve_fit",
            f"{abs(fwhm_peer[i] - ours_fwhm) / ours_fwhm:.2e} rel",
            "the histogram's difference (above); curve_fit's default tolerances (1.5e-8) "
            "stop it ~7e-6 short of the minimum",
            "curve_fit on our p(z), default: "
            f"{abs(gaussian_fwhm(h_ver[i][0], h_ver[i][1]) - ours_fwhm) / ours_fwhm:.1e}, "
            "tolerances 1e-15: "
            f"{abs(gaussian_fwhm(h_ver[i][0], h_ver[i][1], True) - ours_fwhm) / ours_fwhm:.1e}")

    # --- RDF -----------------------------------------------------------------------------------
    rdf = res["rdf"]
    nbins_r = int(round(par["rdf_max_nm"] / par["rdf_bin_nm"]))
    rmax_a = par["rdf_max_nm"] / NM

    def interrdf(ref):
        return InterRDF(ref, O, nbins=nbins_r, range=(0.0, rmax_a)).run(stop=n)
    peer_rdf = [timer.run("rdf", "MDAnalysis InterRDF (all, upper, lower P)",
                          lambda g=g: interrdf(g)) for g in (P, upper0, lower0)]

    def distinct():
        counts = np.zeros(nbins_r)
        for _ in u.trajectory[:n]:
            pairs, d = capped_distance(P.positions, O.positions, rmax_a, box=u.dimensions)
            nearest = np.full(O.n_atoms, np.inf)
            np.minimum.at(nearest, pairs[:, 1], d)
            k = np.floor(nearest[np.isfinite(nearest)] / (rmax_a / nbins_r)).astype(int)
            counts += np.bincount(np.minimum(k, nbins_r - 1), minlength=nbins_r)
        return np.cumsum(counts) / (P.n_atoms * n)
    distinct_peer = timer.run("rdf", "NumPy + capped_distance (distinct coordination)", distinct)
    curve = rdf["curves"][0]
    g_ours = np.array(curve["g"])
    d_g = max_abs(peer_rdf[0].results.rdf, g_ours)
    # Verification: pair counts from the crate's f64 nm positions.
    ver_counts = np.zeros(nbins_r)
    ver_nearest = np.zeros(nbins_r)
    angstrom_counts = np.zeros(nbins_r)  # f64 distances from the file's f32 Å, unrounded
    for ts in ours_fr.u.trajectory[:n]:
        x = ts.positions.astype(np.float64)
        d = wrap_centred(x[O.ix][None, :, :] - x[P.ix][:, None, :], box_a)
        r = np.sqrt(np.sum(d * d, axis=2)).ravel()
        r = r[r < rmax_a]
        angstrom_counts += np.bincount(np.minimum((r / (rmax_a / nbins_r)).astype(int),
                                                  nbins_r - 1), minlength=nbins_r)
        p, c, box = ours_fr.frame(ts)
        d = wrap_centred(p[O.ix][None, :, :] - p[P.ix][:, None, :], box)
        r2 = np.sum(d * d, axis=2)
        r = np.sqrt(r2[r2 < par["rdf_max_nm"] ** 2])
        ver_counts += np.bincount(np.minimum((r / par["rdf_bin_nm"]).astype(int), nbins_r - 1),
                                  minlength=nbins_r)
        near = r2.min(axis=0)
        near = np.sqrt(near[near < par["rdf_max_nm"] ** 2])
        ver_nearest += np.bincount(np.minimum((near / par["rdf_bin_nm"]).astype(int),
                                              nbins_r - 1), minlength=nbins_r)
    peer_counts = peer_rdf[0].results.count
    ours_counts = np.diff(np.concatenate([[0.0], np.array(curve["coordination"])])) * P.n_atoms * n
    row("rdf", "g(r) P–water O, all P (120 shells)", "InterRDF", f"{d_g:.2e} abs "
        f"({max_rel(peer_rdf[0].results.rdf, g_ours, 0.01):.1e} rel)",
        F32_NM + f"; {int(np.abs(peer_counts - ours_counts).sum())} of "
        f"{int(ours_counts.sum())} pairs in another shell" if d_g > 1e-6 else "",
        "f64 distances from f32 nm (ours-convention NumPy) vs ours: "
        f"{int(np.abs(ver_counts - ours_counts).sum())} pairs off; from the file's f32 Å vs "
        f"InterRDF: {int(np.abs(angstrom_counts - peer_counts).sum())} off" if d_g > 1e-6 else "")
    for i, side in ((1, "upper"), (2, "lower")):
        row("rdf", f"g(r) {side}-leaflet P", "InterRDF on the frame-0 leaflet",
            f"{max_abs(peer_rdf[i].results.rdf, rdf['curves'][i]['g']):.2e} abs",
            "f32 shell changes (as all P)" + ("" if constant else
                                               "; leaflets change during the run"))
    coord_peer = np.cumsum(peer_counts) / (P.n_atoms * n)
    ver_coord = np.cumsum(ver_counts) / (P.n_atoms * n)
    row("rdf", "running coordination n(r) (r > 0.1 nm)", "InterRDF counts, cumulative",
        f"{max_rel(coord_peer, curve['coordination'], 0.001):.2e} rel", "f32 (as g(r))",
        f"ours-convention NumPy: {max_rel(ver_coord, curve['coordination'], 0.001):.1e}")
    ver_distinct = np.cumsum(ver_nearest) / (P.n_atoms * n)
    row("rdf", "distinct coordination (each water once)", "NumPy + capped_distance",
        f"{max_rel(distinct_peer, curve['distinct_coordination'], 0.001):.2e} rel",
        "f32 (as g(r))", "ours-convention NumPy: "
        f"{max_rel(ver_distinct, curve['distinct_coordination'], 0.001):.1e}")

    # --- lateral MSD ---------------------------------------------------------------------------
    u_nj = universe(transformations=[NoJump()])
    window = par["msd_window_ps"]
    lag = np.arange(n) * dt
    msd_peer = {}
    for mg, ours_m in zip(par["msd_groups"], res["msd"]):
        atoms = u.atoms[groups[mg]]
        for li, sign in ((0, 1), (1, -1)):
            member = atoms[np.isin(atoms.resindices, P.resindices[leaf[:, 0] == sign])]
            sel = "index " + " ".join(map(str, member.ix))
            em = timer.run("msd", "MDAnalysis EinsteinMSD xy, fft (NoJump), per group & leaflet",
                           lambda sel=sel: EinsteinMSD(u_nj, select=sel, msd_type="xy",
                                                       fft=True).run(stop=n))
            msd_peer[(mg, li)] = (em.results.timeseries * NM * NM, member.ix)
    # Verification: the crate's drift removal (each leaflet's lipid centre of mass, unwrapped).
    lip_res = [r.atoms.ix for r in lipids.residues]
    lip_mass = np.array([masses[ix].sum() for ix in lip_res])
    track = {mg: groups[mg] for mg in par["msd_groups"]}
    series = {mg: [] for mg in track}
    series_raw = {mg: [] for mg in track}
    unwrap_atoms = {mg: Unwrap() for mg in track}
    unwrap_lipids = Unwrap()
    lip_leaf0 = ours_leaf[:, 0]
    for ts in ours_fr.u.trajectory[:n]:
        p, c, box = ours_fr.frame(ts)
        com = np.array([masses[ix] @ p[ix, :2] for ix in lip_res]) / lip_mass[:, None]
        lu = unwrap_lipids.step(com, box[:2])
        centres = {s: (lip_mass[lip_leaf0 == s] @ lu[lip_leaf0 == s]) /
                   lip_mass[lip_leaf0 == s].sum() for s in (1, -1)}
        for mg, ix in track.items():
            xy = unwrap_atoms[mg].step(p[ix, :2], box[:2])
            lipid_of = np.searchsorted(P.resindices, u.atoms[ix].resindices)
            side = lip_leaf0[lipid_of]
            series[mg].append(xy - np.where(side[:, None] == 1, centres[1], centres[-1]))
            series_raw[mg].append(xy.copy())
    for mg, ours_m in zip(par["msd_groups"], res["msd"]):
        s = np.array(series[mg])
        sr = np.array(series_raw[mg])
        lipid_of = np.searchsorted(P.resindices, u.atoms[groups[mg]].resindices)
        for li, sign in ((0, 1), (1, -1)):
            ours_curve = np.array(ours_m["leaflets"][li]["msd_nm2"])
            peer_curve, _ = msd_peer[(mg, li)]
            peer_curve = peer_curve[:len(ours_curve)]  # ours stops at its maximum lag
            members = lip_leaf0[lipid_of] == sign
            ver = direct_msd(s[:, members])[:len(ours_curve)]
            raw = direct_msd(sr[:, members])[:len(ours_curve)]
            side = ("upper", "lower")[li]
            d = max_rel(peer_curve[1:], ours_curve[1:])
            row("msd", f"lateral MSD {mg} {side}, every lag to {lag[len(ours_curve) - 1]:.2f} ps",
                "EinsteinMSD xy fft",
                f"{d:.2e} rel", "drift: ours removes each leaflet's lateral centre-of-mass "
                "drift, EinsteinMSD none", f"ours-convention NumPy: "
                f"{max_rel(ver[1:], ours_curve[1:]):.1e}; without drift removal vs EinsteinMSD: "
                f"{max_rel(raw[1:], peer_curve[1:]):.1e} (f32: NoJump unwraps in f32)")
            fit = ours_m["leaflets"][li]["fits"][0]["fit"]
            if fit and mg == "P":
                d_peer = 0.25 * slope_in(lag, peer_curve, window) * 1e5
                row("msd", f"D {mg} {side} ({window[0]}–{window[1]} ps, 1e-7 cm²/s)",
                    "EinsteinMSD + numpy.polyfit",
                    f"{abs(d_peer - fit['d_1e7_cm2_s']) / abs(fit['d_1e7_cm2_s']):.2e} rel",
                    "drift (as above)", f"ours-convention NumPy: "
                    f"{abs(0.25 * slope_in(lag, ver, window) * 1e5 - fit['d_1e7_cm2_s']) / abs(fit['d_1e7_cm2_s']):.1e}")

    # --- water dipole --------------------------------------------------------------------------
    dip = res["dipole"]
    water = u.select_atoms(WATER)
    o_ix = water.select_atoms("element O").ix
    h_ix = water.select_atoms("element H").ix.reshape(-1, 2)
    assert np.all(u.atoms.resindices[h_ix] == u.atoms.resindices[o_ix][:, None])
    w_mass = masses[o_ix] + masses[h_ix].sum(axis=1)
    zc = np.array(dip["z_nm"])
    kd0 = int(round(zc[0] / par["profile_bin_nm"] - 0.5))

    def numpy_dipole(frames):
        cos_sum = np.zeros(len(zc))
        count = np.zeros(len(zc))
        mass = np.zeros(len(zc))
        for x, centre, box in frames:
            o = x[o_ix]
            d = 0.5 * (wrap_centred(x[h_ix[:, 0]] - o, box) + wrap_centred(x[h_ix[:, 1]] - o, box))
            cos = d[:, 2] / np.linalg.norm(d, axis=1)
            z = wrap_centred(o[:, 2] - centre, box[2])
            k = np.floor(z / par["profile_bin_nm"]).astype(int) - kd0
            cos_sum += np.bincount(k, weights=cos, minlength=len(zc))
            count += np.bincount(k, minlength=len(zc))
            mass += np.bincount(k, weights=w_mass, minlength=len(zc))
        return np.divide(cos_sum, count, out=np.zeros_like(cos_sum), where=count > 0), mass

    def peer_frames():
        for _ in u.trajectory[:n]:
            yield (u.atoms.positions.astype(float) * NM, lipids.center_of_mass()[2] * NM,
                   box_a * NM)
    dip_peer, _ = timer.run("dipole", "NumPy (our convention)", lambda: numpy_dipole(peer_frames()))

    def ours_frames():  # z already from the centre
        for ts in ours_fr.u.trajectory[:n]:
            p, _, box = ours_fr.frame(ts)
            yield p, 0.0, box
    dip_ver, _ = numpy_dipole(ours_frames())
    d_dip = max_abs(dip_peer, dip["mean_cos_theta"])
    row("dipole", "⟨cos θ⟩ per 0.1 nm slab", "NumPy", f"{d_dip:.2e} abs",
        F32_NM + ", so a 0.06 nm O→H vector from coordinates of ~5 nm keeps ~6 digits; "
        "the bilayer-core slabs average few waters"
        if d_dip > 1e-6 else "",
        f"ours-convention NumPy: {max_abs(dip_ver, dip['mean_cos_theta']):.1e}" if d_dip > 1e-6
        else "")

    # --- P–N angle -----------------------------------------------------------------------------
    pn = res["pn_angle"]
    N_ = u.select_atoms(SELECTIONS["N"])
    if lipyphilic:
        za = timer.run("pn_angle", "LiPyphilic ZAngles (P→N) + NumPy bins", lambda: ZAngles(
            u, atom_A_sel=SELECTIONS["N"], atom_B_sel=SELECTIONS["P"]).run(stop=n).z_angles)
    else:
        def za_np():
            out = np.zeros((P.n_atoms, n))
            for k, _ in enumerate(u.trajectory[:n]):
                v = wrap_centred(N_.positions - P.positions, box_a)
                out[:, k] = np.degrees(np.arccos(v[:, 2] / np.linalg.norm(v, axis=1)))
            return out
        za = timer.run("pn_angle", "NumPy", za_np)
    theta = np.where(leaf == 1, za, 180.0 - za)
    for i, sign in ((0, 1), (1, -1)):
        ours_l = pn["leaflets"][i]
        t = theta[leaf == sign]
        row("pn_angle", f"mean θ {('upper', 'lower')[i]} (deg)", "ZAngles" if lipyphilic else
            "NumPy", f"{abs(t.mean() - ours_l['mean_angle_deg']) / ours_l['mean_angle_deg']:.2e}"
            f" rel (SD {abs(t.std() - ours_l['sd_angle_deg']) / ours_l['sd_angle_deg']:.1e})",
            "")
    zp_c = np.zeros((P.n_atoms, n))
    for k, _ in enumerate(u.trajectory[:n]):
        zp_c[:, k] = wrap_centred(P.positions[:, 2] - lipids.center_of_mass()[2], box_a[2]) * NM
    kb = np.floor(zp_c / par["pn_bin_nm"]).astype(int)
    centres = (np.unique(kb) + 0.5) * par["pn_bin_nm"]
    means = np.array([theta[kb == k].mean() for k in np.unique(kb)])
    same = len(centres) == len(pn["z_nm"]) and np.allclose(centres, pn["z_nm"])
    row("pn_angle", "mean θ per 0.025 nm bin of P z", "ZAngles + NumPy bins",
        f"{max_abs(means, pn['mean_angle_deg']):.2e} abs "
        f"({max_rel(means, pn['mean_angle_deg']):.1e} rel)" if same else
        f"bins differ: {len(centres)} vs {len(pn['z_nm'])} filled",
        "" if same else "centre / f32: a P at a bin edge")

    # --- water layers --------------------------------------------------------------------------
    wl = res["water_layers"]
    tau_max = min(par["layer_max_lag_frames"], n - 1)
    layer_defs = [(x["name"], x["from_nm"], x["to_nm"]) for x in wl["layers"]]
    all_ix = np.arange(u.atoms.n_atoms)

    def layers_peer():
        member = {name: [] for name, _, _ in layer_defs}
        cur = []
        for _ in u_nj.trajectory[:n]:
            x = u_nj.atoms.positions.astype(float) * NM
            centre = (masses[lipids.ix] @ x[lipids.ix, 2]) / masses[lipids.ix].sum()
            com = masses @ x[all_ix, :2] / masses.sum()
            z = wrap_centred(x[O.ix, 2] - centre, box_a[2] * NM)
            cur.append(x[O.ix, :2] - com)
            for name, lo, hi in layer_defs:
                member[name].append((z >= lo) & (z < hi) if lo < hi else (z >= lo) | (z < hi))
        cur = np.array(cur)
        out = {}
        for name, _, _ in layer_defs:
            m = np.array(member[name])
            sets = [set(np.flatnonzero(row_)) for row_ in m]
            _, residency, _ = autocorrelation(sets, tau_max, window_step=par[
                "layer_origin_stride_frames"])
            run = np.zeros_like(m, dtype=int)  # consecutive frames in the layer up to t
            for t in range(n):
                run[t] = np.where(m[t], (run[t - 1] + 1) if t else 1, 0)
            pairs = np.zeros(tau_max + 1)
            sq = np.zeros(tau_max + 1)
            for t in range(n):
                for tau in range(0, min(tau_max, t) + 1):
                    ok = run[t] > tau
                    d = cur[t, ok] - cur[t - tau, ok]
                    pairs[tau] += ok.sum()
                    sq[tau] += np.sum(d * d)
            out[name] = (np.array(residency), sq / np.maximum(pairs, 1))
        return out
    lay = timer.run("water_layers", "MDAnalysis lib.correlations.autocorrelation (the engine of "
                    "SurvivalProbability) + NumPy resident MSD (NoJump)", layers_peer)
    for x in wl["layers"]:
        res_p, msd_p = lay[x["name"]]
        m = len(x["residency"])
        row("water_layers", f"layer {x['name']}: N(τ)/N₀ at {m} lags",
            "autocorrelation (continuous)", f"{max_abs(res_p[:m], x['residency']):.2e} abs", "")
        k = len(x["msd_nm2"])
        if k > 1:
            row("water_layers", f"layer {x['name']}: resident lateral MSD", "NumPy (NoJump)",
                f"{max_rel(msd_p[1:k], x['msd_nm2'][1:]):.2e} rel",
                "unwrapping: NoJump (reduced coordinates, f32) vs minimum-image steps; f32"
                if max_rel(msd_p[1:k], x['msd_nm2'][1:]) > 1e-6 else "")

    # --- water self-diffusion ------------------------------------------------------------------
    wd = res["water_diffusion"]
    em_w = timer.run("water_diffusion", "MDAnalysis EinsteinMSD xyz, fft (NoJump)", lambda:
                     EinsteinMSD(u_nj, select=SELECTIONS["water_oxygen"], msd_type="xyz",
                                 fft=True).run(stop=n))
    ours_w = np.array(wd["msd_nm2"])
    msd_w = em_w.results.timeseries[:len(ours_w)] * NM * NM  # ours stops at its maximum lag
    unw_all = Unwrap()
    ser, ser_raw = [], []
    for ts in ours_fr.u.trajectory[:n]:
        p, c, box = ours_fr.frame(ts)
        allu = unw_all.step(p, box)
        com = masses @ allu / masses.sum()
        ser.append(allu[O.ix] - com)
        lab = allu[O.ix].copy()
        lab[:, 2] += c  # back to the lab frame: the per-frame recentring undone
        ser_raw.append(lab)
    ser, ser_raw = np.array(ser), np.array(ser_raw)
    ver_w = fft_msd(ser.astype(np.float32).astype(float))[:len(ours_w)]  # f32, as the crate
    ver_w64 = fft_msd(ser)[:len(ours_w)]
    raw_w = direct_msd(ser_raw)[:len(ours_w)]
    d_w = max_rel(msd_w[1:], ours_w[1:])
    row("water_diffusion", f"3-D MSD of water O, every lag to {lag[len(ours_w) - 1]:.2f} ps",
        "EinsteinMSD xyz fft",
        f"{d_w:.2e} rel", "drift: ours subtracts the system's unwrapped centre of mass "
        "(its drift, and along z the per-frame recentring), EinsteinMSD works in the lab frame; "
        "ours stores the series as f32",
        f"ours-convention NumPy: {max_rel(ver_w[1:], ours_w[1:]):.1e} (f64 series: "
        f"{max_rel(ver_w64[1:], ours_w[1:]):.1e}); without drift removal, lab frame, vs "
        f"EinsteinMSD: {max_rel(raw_w[1:], msd_w[1:]):.1e}")
    fit = wd["fits"][0]["fit"]
    if fit:
        d_peer = slope_in(lag, msd_w, window) / 6 * 1e3
        row("water_diffusion", f"D_PBC ({window[0]}–{window[1]} ps, 1e-5 cm²/s)",
            "EinsteinMSD + numpy.polyfit",
            f"{abs(d_peer - fit['d_pbc_1e5_cm2_s']) / fit['d_pbc_1e5_cm2_s']:.2e} rel",
            "drift (as above)", "ours-convention NumPy: "
            f"{abs(slope_in(lag, ver_w, window) / 6e-3 - fit['d_pbc_1e5_cm2_s']) / fit['d_pbc_1e5_cm2_s']:.1e}")

    # --- report --------------------------------------------------------------------------------
    load_end = os.getloadavg()
    t_rust = R["timing"]
    per_obs = R.get("per_observable", {})
    peer_by_obs = {}
    for obs, _, secs, in_set in timer.rows:
        if in_set:
            peer_by_obs[obs] = peer_by_obs.get(obs, 0.0) + secs
    peer_total = sum(peer_by_obs.values())
    peer_fps = n / peer_total
    lines = []
    out = lines.append
    out(f"# engine/membrane against MDAnalysis {mda.__version__}"
        f"{' and LiPyphilic ' + lipyphilic.__version__ if lipyphilic else ' (LiPyphilic not installed)'}"
        f", {datetime.date.today().isoformat()}")
    out("")
    out(f"trajectory: {args.dcd} ({n} frames, {u.atoms.n_atoms} atoms, dt {dt:.4f} ps); "
        f"topology {args.pdb}")
    out(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"load average {load_start[0]:.2f} at the start, {load_end[0]:.2f} at the end; "
        f"Python {platform.python_version()}, NumPy {np.__version__}, SciPy {scipy.__version__}")
    out(f"Rust pass: {t_rust['frames']} frames on {R['threads']} threads; times are the median "
        f"of {len(R.get('timing_runs', [0]))} Rust passes and of {args.repeat} runs of each peer")
    out("")
    out("## Agreement")
    out("")
    out("| observable | quantity | peer | max difference | convention that explains it | "
        "verified (difference with our convention) |")
    out("|---|---|---|---|---|---|")
    for r in rows:
        out("| " + " | ".join(str(x) for x in r) + " |")
    out("")
    for note in notes:
        out(f"- {note}")
    out(f"- leaflets constant over the run (AssignLeaflets): {constant}")
    out("")
    out("## Speed")
    out("")
    out("| observable | peer (each its own pass, as a user runs it) | peer s | peer frames/s | "
        "engine/membrane alone s | engine/membrane alone frames/s |")
    out("|---|---|---|---|---|---|")
    grouped = {}
    for obs, peer, secs, in_set in timer.rows:
        key = (obs, peer, in_set)
        runs, total = grouped.get(key, (0, 0.0))
        grouped[key] = (runs + 1, total + secs)
    for (obs, peer, in_set), (runs, secs) in grouped.items():
        alone = per_obs.get(obs) if in_set else None
        a_s = f"{alone['accumulate_s'] + alone['conclude_s']:.3f}" if alone else ""
        a_f = f"{n / (alone['accumulate_s'] + alone['conclude_s']):.1f}" if alone else ""
        tag = ("" if runs == 1 else f", {runs} runs") + ("" if in_set else "; not in the set")
        out(f"| {obs} | {peer}{tag} | {secs:.3f} | {n / secs:.1f} | {a_s} | {a_f} |")
    out("")
    out(f"MDAnalysis reading the {n} frames alone: {read_s:.3f} s ({n / read_s:.0f} frames/s); "
        f"the Rust reader: {t_rust['read_s']:.3f} s")
    out(f"Full set, peers: {peer_total:.2f} s, {peer_fps:.2f} frames/s")
    out(f"Full set, engine/membrane (one pass, reading included): {t_rust['total_s']:.3f} s, "
        f"{t_rust['frames_per_s']:.2f} frames/s (read {t_rust['read_s']:.3f} s, accumulate "
        f"{t_rust['accumulate_s']:.3f} s, conclude {t_rust['conclude_s']:.3f} s)")
    peer_cpu = sum(c for _, c, in_set in timer.cpu if in_set)
    if t_rust.get("cpu_s"):
        out(f"CPU time of the set (all threads): peers {peer_cpu:.2f} s, engine/membrane "
            f"{t_rust['cpu_s']:.2f} s: ratio {peer_cpu / t_rust['cpu_s']:.1f}x (less sensitive "
            "to the machine's load than the wall-clock ratio)")
    ratio = t_rust["frames_per_s"] / peer_fps
    out(f"Ratio: {ratio:.1f}x (target: at least 20x) -> "
        f"{'met' if ratio >= 20 else 'NOT met'}")
    scc = sum(secs for obs, peer, secs, in_set in timer.rows if obs == "order" and in_set)
    np_order = sum(secs for obs, peer, secs, in_set in timer.rows
                   if obs == "order" and not in_set)
    if scc and np_order:
        cheap = peer_total - scc + np_order
        out(f"Full set, peers with the one-pass NumPy S_CD in place of the {len(bonds)} SCC "
            f"runs: {cheap:.2f} s, {n / cheap:.2f} frames/s; ratio "
            f"{t_rust['frames_per_s'] / (n / cheap):.1f}x")
    no_rdf = peer_total - peer_by_obs.get("rdf", 0.0)
    rust_rdf = per_obs.get("rdf")
    if rust_rdf:
        out(f"The RDF alone: peers {peer_by_obs.get('rdf', 0.0):.3f} s, engine/membrane "
            f"{rust_rdf['accumulate_s'] + rust_rdf['conclude_s']:.3f} s "
            f"({(rust_rdf['accumulate_s'] + rust_rdf['conclude_s']) / t_rust['total_s']:.0%} "
            f"of the pass); the peers without it: {no_rdf:.2f} s, {n / no_rdf:.2f} frames/s")
    t_no = R.get("timing_without_rdf")
    if t_no:
        out(f"Every observable but the RDF: engine/membrane {t_no['total_s']:.3f} s, "
            f"{t_no['frames_per_s']:.2f} frames/s; ratio to the peers without it "
            f"{t_no['frames_per_s'] / (n / no_rdf):.1f}x")
    if args.notes and os.path.exists(args.notes):
        out("")
        out("## Memory and load (run.sh)")
        out("")
        for line in open(args.notes):
            out(f"- {line.rstrip()}")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text)
        print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
