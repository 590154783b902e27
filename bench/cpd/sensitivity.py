#!/usr/bin/env python3
"""How the CPD fusion time tau depends on the model's readings (issue 20 item 8).

Standard library only. Starts `cpdmd serve` on a data directory (kept, so a rerun reuses every
finished job), builds one equilibrated aggregate per size with `cpd.aggregate` (overdamped,
Table 2.1, `--equilibration` T), and fuses two copies of it with `cpd.fusion` for every variant
and seed: all variants start from the same aggregates and differ only in the fusion run's model.
Prints, per size and variant, tau and t0 (the job's fit of Eq. 2.18's law, thesis section 2.4.3)
as mean +- standard error over the seeds, the ratio to the overdamped Table 2.1 baseline with its
error, the final contact angle and the wall time per run.

  python3 bench/cpd/sensitivity.py --cpdmd target/release/cpdmd --data /tmp/cpd_sensitivity \
      --cells 40 --time 60 --seeds 1 2 3 4 5 6 7 8 --variants all \
      | tee bench/cpd/results/sensitivity_....txt
"""

import argparse
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

# The fusion run's parameters per variant (ParametersSpec fields; the rest are Table 2.1's).
VARIANTS = {
    "overdamped": {},
    "langevin m=1 tau_d=1": {"dynamics": "langevin", "mass": 1.0, "damping_time": 1.0},
    "langevin m=0.1 tau_d=0.1": {"dynamics": "langevin", "mass": 0.1, "damping_time": 0.1},
    "kT=0.75": {"kt": 0.75},
    "spring x2 (k=20)": {"spring": 20.0},
    "r_c=2.5": {"cutoff_inter": 2.5},
}


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, cpdmd, data, threads):
        self.port = free_port()
        self.log = open(os.path.join(data, "server.log"), "a")
        self.process = subprocess.Popen(
            [cpdmd, "serve", "--addr", f"127.0.0.1:{self.port}", "--data", data,
             "--workers", "1", "--threads", str(threads), "--max-job-size", "1e13"],
            stdout=self.log, stderr=self.log)
        for _ in range(100):
            try:
                self.get("/api/jobs")
                return
            except OSError:
                time.sleep(0.2)
        raise RuntimeError("the server did not start")

    def request(self, method, path, body=None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}{path}", data=data,
                                     method=method, headers={"content-type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return json.loads(r.read())
        except urllib.error.HTTPError as e:
            raise RuntimeError(f"{method} {path}: {e.code} {e.read().decode()}") from None

    def get(self, path):
        """GET, retried while the server does not answer (e.g. paused for a timing run beside
        it) for up to an hour; a POST is not retried (it could submit a job twice)."""
        for attempt in range(60):
            try:
                return self.request("GET", path)
            except TimeoutError:
                print(f"# GET {path}: no answer in 60 s, retrying ({attempt + 1})", file=sys.stderr)
        return self.request("GET", path)

    def run(self, spec, registry, registry_path):
        """The summary and wall seconds of the job of `spec`, submitting it unless `registry`
        (spec text -> job id, saved at `registry_path` as soon as a job is submitted) has it."""
        key = json.dumps(spec, sort_keys=True)
        job = registry.get(key)
        if job is None:
            job = self.request("POST", "/api/jobs", spec)["id"]
            registry[key] = job
            json.dump(registry, open(registry_path, "w"), indent=1)
        while True:
            j = self.get(f"/api/jobs/{job}")
            if j["status"] in ("succeeded", "failed", "cancelled"):
                break
            time.sleep(1)
        if j["status"] != "succeeded":
            raise RuntimeError(f"job {job} {j['status']}: {j.get('error')}")
        return job, j["summary"], j.get("wall_seconds") or j["summary"].get("compute_s")

    def stop(self):
        self.process.terminate()
        self.process.wait()


def mean_and_error(values):
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, float("nan")
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1) / n)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cpdmd", required=True)
    p.add_argument("--data", required=True, help="data directory (kept between runs)")
    p.add_argument("--cells", type=int, nargs="+", default=[40])
    p.add_argument("--time", type=float, nargs="+", default=[60.0], help="fusion time per size")
    p.add_argument("--equilibration", type=float, default=5.0)
    p.add_argument("--frame", type=float, default=1.0)
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(1, 9)))
    p.add_argument("--variants", nargs="+", default=["all"])
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    variants = list(VARIANTS) if a.variants == ["all"] else a.variants
    os.makedirs(a.data, exist_ok=True)
    registry_path = os.path.join(a.data, "sensitivity_jobs.json")
    registry = json.load(open(registry_path)) if os.path.exists(registry_path) else {}
    server = Server(a.cpdmd, a.data, a.threads)
    # A terminated study stops its server too (rerun, it resumes the job in progress).
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    print(f"# {' '.join(sys.argv)}")
    print(f"# machine: {open('/proc/cpuinfo').read().split('model name')[1].split(chr(10))[0].split(':', 1)[1].strip()}, "
          f"load {open('/proc/loadavg').read().split()[:3]}")
    try:
        for cells, fusion_time in zip(a.cells, a.time * len(a.cells) if len(a.time) == 1 else a.time):
            aggregate, summary, _ = server.run(
                {"kind": "cpd.aggregate", "cells": cells, "seed": 1,
                 "equilibration_time": a.equilibration}, registry, registry_path)
            print(f"\n## 2 x {cells} cells: aggregate {aggregate} ({a.equilibration} T, overdamped, "
                  f"Table 2.1), fusion {fusion_time} T, frames every {a.frame} T, seeds {a.seeds}")
            print("| variant | tau (T) | t0 (T) | tau / overdamped | final theta1 (deg) | seeds | s per run |")
            print("|---|---|---|---|---|---|---|")
            baseline = None
            for variant in variants:
                taus, t0s, thetas, walls = [], [], [], []
                for seed in a.seeds:
                    spec = {"kind": "cpd.fusion", "geometry": "spheres",
                            "seed": seed, "aggregates": [{"job": aggregate}], "time": fusion_time,
                            "frame_interval": a.frame, "trajectory_every": 0,
                            "parameters": VARIANTS[variant]}
                    try:
                        _, s, wall = server.run(spec, registry, registry_path)
                    except RuntimeError as failure:
                        # A blow-up ends the job with its step, particle and cause: reported.
                        print(f"#   {variant} seed {seed}: {failure}", flush=True)
                        continue
                    if s.get("tau") is None:
                        print(f"#   {variant} seed {seed}: no fit ({s.get('fit_failure')})", flush=True)
                        continue
                    taus.append(s["tau"])
                    t0s.append(s["t0"])
                    thetas.append(s["final_theta1_deg"])
                    walls.append(wall or float("nan"))
                if not taus:
                    print(f"| {variant} | no fit | | | | 0 | |", flush=True)
                    continue
                tau, tau_se = mean_and_error(taus)
                t0, t0_se = mean_and_error(t0s)
                theta, theta_se = mean_and_error(thetas)
                if baseline is None:
                    baseline = (tau, tau_se)
                ratio = tau / baseline[0]
                ratio_se = ratio * math.hypot(tau_se / tau, baseline[1] / baseline[0]) if variant != variants[0] else 0.0
                print(f"| {variant} | {tau:.1f} ± {tau_se:.1f} | {t0:.1f} ± {t0_se:.1f} | "
                      f"{ratio:.2f} ± {ratio_se:.2f} | {theta:.1f} ± {theta_se:.1f} | {len(taus)} | "
                      f"{sum(walls) / len(walls):.0f} |", flush=True)
                print(f"#   {variant}: tau per seed {[round(t, 2) for t in taus]}", flush=True)
    finally:
        server.stop()


if __name__ == "__main__":
    main()
