#!/usr/bin/env python3
"""Runs a model exported by cpdmd's md.export on OpenMM (8.1 or later).

Reads system.xml (the force field as cpdmd uses it), structure.pdb (the topology), conf.gro
(positions to 1e-9 nm, and velocities of a continued run) and openmm_run.json (integrator,
intervals, seed, restraints, constant forces). Writes openmm_series.csv (energies and
temperature), trajectory.dcd (the exported trajectory selection), checkpoint.chk and, at the
end, openmm_finished; run again in the same directory, it continues from checkpoint.chk.
SIGTERM (or SIGINT) saves a checkpoint at the next report and stops.

    python3 run_openmm.py                      # the run, on the fastest platform
    python3 run_openmm.py --platform CUDA      # a chosen platform
    python3 run_openmm.py --energies           # single point: each term's energy as JSON
"""
import argparse
import json
import os
import signal
import sys

import openmm as mm
import openmm.app as app
import openmm.unit as unit


def add_external_terms(system, run):
    """Position restraints (minimum-image displacement on the restrained axes) and constant
    forces, as cpdmd defines them, in their own force group."""
    group = run["force_groups"]["external"]
    axis_names = ["x", "y", "z"]
    for r in run["restraints"]:
        # periodicdistance over the restrained axes only: the other coordinates are set equal.
        point = [a if on else "0" for a, on in zip(axis_names, r["axes"])]
        reference = [a + "0" if on else "0" for a, on in zip(axis_names, r["axes"])]
        energy = "0.5*k*periodicdistance({}, {})^2".format(", ".join(point), ", ".join(reference))
        force = mm.CustomExternalForce(energy)
        force.addGlobalParameter("k", r["k_kj_per_mol_nm2"])
        for name in ("x0", "y0", "z0"):
            force.addPerParticleParameter(name)
        for atom, r0 in zip(r["atoms"], r["reference_nm"]):
            force.addParticle(atom, r0)
        force.setForceGroup(group)
        system.addForce(force)
    for f in run["constant_forces"]:
        force = mm.CustomExternalForce("-(fx*x+fy*y+fz*z)")
        for name, value in zip(("fx", "fy", "fz"), f["force_kj_per_mol_nm"]):
            force.addGlobalParameter(name, value)
        for atom in f["atoms"]:
            force.addParticle(atom, [])
        force.setForceGroup(group)
        system.addForce(force)


def integrator_for(run):
    """BAOAB Langevin (LangevinMiddleIntegrator, cpdmd's scheme) or velocity Verlet, with
    multiple time stepping at cpdmd's three levels where the run uses them."""
    dt = run["time_step_ps"]
    short, long = run["short_range_every"], run["long_range_every"]
    g = run["force_groups"]
    langevin = run["integrator"] == "langevin"
    if short == 1 and long == 1:
        if langevin:
            integrator = mm.LangevinMiddleIntegrator(
                run["temperature_k"], run["friction_per_ps"], dt)
        else:
            integrator = mm.VerletIntegrator(dt)
    else:
        # The outer step is the PME interval; each group is evaluated this many times in it.
        levels = [(k, 1) for k in g["long_range"]]
        levels += [(k, long // short) for k in g["short_range"]]
        levels += [(k, long) for k in g["bonded"]]
        outer = dt * long
        if langevin:
            integrator = mm.MTSLangevinIntegrator(
                run["temperature_k"], run["friction_per_ps"], outer, levels)
        else:
            integrator = mm.MTSIntegrator(outer, levels)
    if langevin:
        integrator.setRandomNumberSeed(run["seed"] % 2**31)
    return integrator


def write_final_state(simulation, outer):
    """The end of the run for cpdmd (final_state.json's positions, velocities, step and box):
    a cpdmd md.run can continue from it."""
    state = simulation.context.getState(getPositions=True, getVelocities=True)
    nm, per_ps = unit.nanometer, unit.nanometer / unit.picosecond
    box = state.getPeriodicBoxVectors(asNumpy=False)
    final = {
        "step": simulation.currentStep * outer,
        "time_ps": state.getTime().value_in_unit(unit.picosecond),
        "box_nm": [box[a][a].value_in_unit(nm) for a in range(3)],
        "positions_nm": [list(p.value_in_unit(nm)) for p in state.getPositions()],
        "velocities_nm_per_ps": [list(v.value_in_unit(per_ps)) for v in state.getVelocities()],
    }
    with open("openmm_final_state.json", "w") as f:
        json.dump(final, f)


def energies(simulation, run):
    groups = sorted({k for level in ("bonded", "short_range", "long_range")
                     for k in run["force_groups"][level]})
    result = {}
    for k in groups:
        state = simulation.context.getState(getEnergy=True, groups={k})
        result[str(k)] = state.getPotentialEnergy().value_in_unit(unit.kilojoule_per_mole)
    state = simulation.context.getState(getEnergy=True)
    result["total"] = state.getPotentialEnergy().value_in_unit(unit.kilojoule_per_mole)
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--platform", help="OpenMM platform (default: the fastest)")
    parser.add_argument("--energies", action="store_true",
                        help="print each force group's energy (kJ/mol) as JSON and stop")
    args = parser.parse_args()

    run = json.load(open("openmm_run.json"))
    with open("system.xml") as f:
        system = mm.XmlSerializer.deserialize(f.read())
    add_external_terms(system, run)
    if run["remove_com_every"] > 0 and not args.energies:
        # Its frequency counts integrator (outer, PME-interval) steps.
        system.addForce(mm.CMMotionRemover(
            max(1, run["remove_com_every"] // run["long_range_every"])))
    pdb = app.PDBFile("structure.pdb")
    gro = app.GromacsGroFile("conf.gro")
    integrator = integrator_for(run)
    platform = mm.Platform.getPlatformByName(args.platform) if args.platform else None
    simulation = app.Simulation(pdb.topology, system, integrator, platform)
    simulation.context.setPositions(gro.positions)
    if args.energies:
        json.dump(energies(simulation, run), sys.stdout, indent=1)
        print()
        return

    every = run["report_every_steps"]
    resumed = os.path.exists("checkpoint.chk")
    if resumed:
        simulation.loadCheckpoint("checkpoint.chk")
    elif run["velocities_in_conf_gro"]:
        simulation.context.setVelocities(gro.getVelocities())
    else:
        simulation.context.setVelocitiesToTemperature(run["temperature_k"], run["seed"] % 2**31)
    # One integrator step is the PME interval (the outer step of multiple time stepping):
    # reporter intervals and the step count are in those.
    outer = run["long_range_every"]
    remaining = run["steps"] // outer - simulation.currentStep
    simulation.reporters.append(app.StateDataReporter(
        "openmm_series.csv", max(1, every // outer), step=True, time=True,
        potentialEnergy=True, kineticEnergy=True, totalEnergy=True, temperature=True,
        speed=True, append=resumed))
    if run["frame_every_steps"] > 0:
        simulation.reporters.append(app.DCDReporter(
            "trajectory.dcd", max(1, run["frame_every_steps"] // outer), append=resumed,
            atomSubset=run["frame_atoms"]))
    simulation.reporters.append(app.CheckpointReporter(
        "checkpoint.chk", max(1, 10 * every // outer)))
    # Progress on stdout at every report, line by line (cpdmd follows it).
    sys.stdout.reconfigure(line_buffering=True)
    simulation.reporters.append(app.StateDataReporter(
        sys.stdout, max(1, every // outer), step=True, progress=True, remainingTime=True,
        speed=True, totalSteps=run["steps"] // outer))
    # Steps in chunks of one report, so that a SIGTERM stops at a saved checkpoint.
    stop = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.append(True))
    chunk = max(1, every // outer)
    while remaining > 0 and not stop:
        n = min(chunk, remaining)
        simulation.step(n)
        remaining -= n
    simulation.saveCheckpoint("checkpoint.chk")
    if remaining == 0:
        write_final_state(simulation, outer)
        open("openmm_finished", "w").close()


if __name__ == "__main__":
    main()
