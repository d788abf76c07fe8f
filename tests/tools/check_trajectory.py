#!/usr/bin/env python3
"""Checks what `optrack optimise` serves the way a user would (docs/method.md §2.7): for each
problem and method, the trajectory CSV downloaded at a sample period is read back and every
sample is held against the problem's limits -- |q̇| and |q̈| from the served columns, τ from the
served columns and, for the constant models (R1, R2, R2 + friction), recomputed here as
τ = M q̈ + D q̇ from the served q̇, q̈. The served q̇ and q̈ must be the rates of the served q and
q̇ (trapezoidal increments), the last sample must be at the traverse time at rest, and the
summary must carry its own check (max_limit_excess) within the same bounds.

Problems: reference/R1.json, R2.json, R2 with a viscous matrix, the built-in IRB140 with its own
limits on R1's path (gravity, Coulomb and viscous friction), and the 3-joint arm of
tests/data/arm3_gravity.json (a user-described robot with gravity).

usage: check_trajectory.py OPTRACK_CLI REPO_ROOT [--dt SECONDS ...] [--method M ...]
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile

SAMPLE_TOL = 1e-3  # every sample, relative to the limit
NODE_TOL = 1e-9    # the profile's nodes, relative to the limit

ap = argparse.ArgumentParser()
ap.add_argument("cli")
ap.add_argument("root")
ap.add_argument("--dt", type=float, action="append")
ap.add_argument("--method", action="append")
args = ap.parse_args()
periods = args.dt or [0.0005, 0.004]
methods = args.method or ["reachability", "collocation"]
root = os.path.abspath(args.root)


def load(name):
    with open(os.path.join(root, name), encoding="utf-8") as f:
        return json.load(f)


def problems():
    r1, r2 = load("reference/R1.json"), load("reference/R2.json")
    r2f = json.loads(json.dumps(r2))
    r2f["name"] = "R2 + friction"
    d = [2.0, 2.0, 1.0, 0.3, 0.2, 0.1]
    r2f["model"]["viscous"] = [[d[i] if i == j else 0.0 for j in range(6)] for i in range(6)]
    irb = {"name": "IRB140 on R1's path", "s": r1["s"], "q": r1["q"], "model": {"robot": "irb140"}}
    arm = load("tests/data/arm3_gravity.json")
    n = 41
    q = [[0.0 + 1.2 * (i / (n - 1)) + 0.1 * math.sin(3 * i / (n - 1)),
          -0.3 + 0.9 * (i / (n - 1)) ** 2,
          0.8 - 1.2 * (i / (n - 1)) + 0.2 * math.sin(5 * i / (n - 1))] for i in range(n)]
    user = {"name": "user arm with gravity", "q": q, "model": {"robot": arm}}
    return [r1, r2, r2f, irb, user]


def columns(header, name):
    return [i for i, h in enumerate(header) if h.rstrip("0123456789") == name]


def limits_of(summary_problem):
    lim = summary_problem["limits"]
    vs, as_ = lim.get("velocity_scale", 1.0), lim.get("acceleration_scale", 1.0)
    v = [x * vs for x in lim["velocity"]] if lim.get("velocity") else None
    a = [x * as_ for x in lim["acceleration"]] if lim.get("acceleration") else None
    return v, a, lim.get("torque_min"), lim.get("torque_max")


def excess(value, limit):
    return (value - limit) / abs(limit)


def check_run(problem, method, dt, work):
    name = f"{problem['name']} / {method} / dt {dt}"
    pfile = os.path.join(work, "problem.json")
    with open(pfile, "w", encoding="utf-8") as f:
        json.dump(problem, f)
    out_json, out_csv = os.path.join(work, "result.json"), os.path.join(work, "trajectory.csv")
    run = subprocess.run([args.cli, "optimise", "--problem", pfile, "--method", method,
                          "--dt", str(dt), "--out", out_json, "--trajectory-csv", out_csv],
                         capture_output=True, text=True, timeout=600)
    fails = []
    if run.returncode != 0:
        return [f"{name}: exit {run.returncode}: {run.stdout} {run.stderr}"]
    summary = json.loads(run.stdout)
    solved = json.load(open(out_json, encoding="utf-8"))["problem"]
    v, a, tmin, tmax = limits_of(solved)
    model = solved.get("model") or {}
    const_m = model.get("inertia")
    const_d = model.get("viscous")
    check = summary.get("max_limit_excess")
    if summary["status"] != "optimal":
        fails.append(f"{name}: status {summary['status']}")
    if not check:
        fails.append(f"{name}: no max_limit_excess in the summary")
    else:
        if check["relative"] > SAMPLE_TOL:
            fails.append(f"{name}: own check {check}")
        if check["at_nodes"] > NODE_TOL:
            fails.append(f"{name}: own check at the nodes {check['at_nodes']}")
    with open(out_csv, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, data = rows[0], [[float(x) for x in r] for r in rows[1:]]
    qi, qdi, qddi, taui = (columns(header, c) for c in ("q", "qd", "qdd", "tau"))
    n = len(qi)
    worst, where = -math.inf, ""

    def take(e, what):
        nonlocal worst, where
        if e > worst:
            worst, where = e, what

    for r in data:
        t = r[0]
        qd = [r[i] for i in qdi]
        qdd = [r[i] for i in qddi]
        for j in range(n):
            if v:
                take(excess(abs(qd[j]), v[j]), f"velocity joint {j} t {t}")
            if a:
                take(excess(abs(qdd[j]), a[j]), f"acceleration joint {j} t {t}")
        taus = [[r[i] for i in taui]] if taui else []
        if const_m is not None and taui:
            # The constant model (the paper's eq. 3), recomputed here from the served rates.
            tau = [sum(const_m[j][k] * qdd[k] for k in range(n)) +
                   (sum(const_d[j][k] * qd[k] for k in range(n)) if const_d else 0.0)
                   for j in range(n)]
            scale = max(abs(x) for x in (tmax or [1.0]))
            for j in range(n):
                if abs(tau[j] - taus[0][j]) > 1e-8 * scale:
                    fails.append(f"{name}: served tau{j + 1} {taus[0][j]} != M qdd + D qd = {tau[j]} at t {t}")
                    break
            taus.append(tau)
        for tau in taus:
            for j in range(n):
                if tmax:
                    take(excess(tau[j], tmax[j]), f"torque_max joint {j} t {t}")
                if tmin:
                    take(excess(-tau[j], -tmin[j]), f"torque_min joint {j} t {t}")
    if worst > SAMPLE_TOL:
        fails.append(f"{name}: samples exceed a limit by {worst:.3e} ({where})")
    # The served rates are those of the served positions and velocities. The trapezoidal rule
    # errs by at most M h^2 / 4 for an integrand with Lipschitz constant M (q̇ with |q̈| <= M),
    # and by at most h R / 2 for one whose values span R (q̈ within +-M: R <= 2 M).
    amax = 1.01 * max(max(abs(r[i]) for i in qddi) for r in data)
    for k in range(len(data) - 1):
        h = data[k + 1][0] - data[k][0]
        for j in range(n):
            dq = data[k + 1][qi[j]] - data[k][qi[j]]
            if abs(dq - 0.5 * h * (data[k][qdi[j]] + data[k + 1][qdi[j]])) > 0.25 * amax * h * h + 1e-10:
                fails.append(f"{name}: q{j + 1} and qd{j + 1} disagree at t {data[k][0]}")
                break
            dqd = data[k + 1][qdi[j]] - data[k][qdi[j]]
            if abs(dqd - 0.5 * h * (data[k][qddi[j]] + data[k + 1][qddi[j]])) > amax * h + 1e-10:
                fails.append(f"{name}: qd{j + 1} and qdd{j + 1} disagree at t {data[k][0]}")
                break
    last = data[-1]
    if abs(last[0] - summary["traverse_time_s"]) > 1e-12 * summary["traverse_time_s"] + 1e-14:
        fails.append(f"{name}: last sample at {last[0]}, traverse time {summary['traverse_time_s']}")
    if any(abs(last[i]) > 1e-9 for i in qdi):
        fails.append(f"{name}: not at rest at the end")
    print(f"{name:60s} T {summary['traverse_time_s']:.9f}  samples {worst:+.2e}  "
          f"own check {check['relative'] if check else float('nan'):+.2e} "
          f"(nodes {check['at_nodes'] if check else float('nan'):+.1e})")
    return fails


fails = []
with tempfile.TemporaryDirectory() as work:
    for problem in problems():
        for method in methods:
            for dt in periods:
                fails += check_run(problem, method, dt, work)
for f in fails:
    print("FAIL:", f)
print(f"{len(fails)} failures")
sys.exit(1 if fails else 0)
