"""Planner benchmark (issue 3): build time, solve time, iterations and J for N in {20, 40, 80, 160}.

    python benchmarks/plan.py [--nodes 20,40,80,160] [--repeat 3] [--fd-wall 30] [--json FILE]

Configurations (paper scenario, cold start from the equilibrium):
  best      IPOPT + MUMPS (single-threaded BLAS), guess 'auto' (companion/planner/cold.py: turn-then-straight
            starts solved on N = 20, the best interpolated onto N; their solve time is included),
            implicit dynamics (q̈ as NLP variables, M q̈ = B), exact derivatives assembled from
            one collocation point's Jacobian and Lagrangian Hessian (compiled C, mapped over the mesh)
  expand    IPOPT, same NLP and guess, CasADi's own exact derivatives of the whole expanded SX graph
  fd        IPOPT with finite-difference constraint Jacobian and objective gradient and a limited-memory
            (BFGS) Hessian, from the paper's guess (equilibrium flown straight) — the paper's DIRECT/SNOPT
            setting; capped at --fd-wall seconds
  fatrop    fatrop with the stage-wise Hermite–Simpson rewrite (explicit dynamics), CasADi SX derivatives
and, for 'best', a warm re-solve: from the plan's state at t = 1, 2, 5 s perturbed by (+5 m x, −3 m z,
+0.5 m/s V, +0.005 rad/s θ̇1), shrinking horizon, primal and dual warm start.

Build time of 'best' is reported twice: with an empty compile cache (gcc runs) and cached.  Times are
wall-clock medians over --repeat solves; the machine's load is printed with them (2 shared cores).

Measured 2026-12-14 18:10-18:30 UTC on the shared 2-core machine while other sessions kept the load
average at 4-9 (so wall times are 2-4x the CPU times; the CPU column is the solver process's own time):

| config | N | build [s] | solve wall [s] (median) | solve CPU [s] | iterations | J (eq 29 + reg.) | load | status |
|---|---:|---:|---:|---:|---:|---:|---:|---|
| best | 20 | 2.42 | 0.632 | 0.145 | 13 | 4.4063e-04 | 9.2 | Solve_Succeeded (build with empty compile cache 24.44 s) |
| warm re-solve | 20 | – | 0.210 | 0.048 | [5, 5, 8] | – | 9.2 | ok |
| expand | 20 | 9.22 | 1.628 | 0.279 | 13 | 4.4063e-04 | 8.9 | Solve_Succeeded  |
| fd | 20 | 5.07 | 30.032 | 5.643 | 22 | 5.3511e-03 | 9.1 | Maximum_WallTime_Exceeded  |
| fatrop | 20 | 4.64 | 1.317 | 0.563 | 27 | 4.4082e-04 | 8.9 | Solve_Succeeded  |
| best | 40 | 6.28 | 1.870 | 0.428 | 13 (+13 at N=20) | 4.4059e-04 | 8.2 | Solve_Succeeded (build with empty compile cache 14.65 s) |
| warm re-solve | 40 | – | 0.474 | 0.107 | [5, 5, 5] | – | 8.7 | ok |
| expand | 40 | 22.41 | 4.615 | 0.823 | 13 (+13 at N=20) | 4.4059e-04 | 8.1 | Solve_Succeeded  |
| fd | 40 | 10.90 | 31.584 | 11.780 | 10 | 7.0776e-03 | 8.2 | Maximum_WallTime_Exceeded  |
| fatrop | 40 | 11.00 | 3.127 | 1.230 | 28 | 4.4077e-04 | 8.3 | Solve_Succeeded  |
| best | 80 | 4.05 | 1.825 | 0.620 | 9 (+13 at N=20) | 4.4051e-04 | 7.7 | Solve_Succeeded (build with empty compile cache 13.02 s) |
| warm re-solve | 80 | – | 0.624 | 0.269 | [5, 7, 5] | – | 7.7 | ok |
| expand | 80 | 25.28 | 3.068 | 1.043 | 9 (+13 at N=20) | 4.4051e-04 | 7.6 | Solve_Succeeded  |
| fd | 80 | 10.86 | 34.828 | 12.366 | 1 | 2.3422e-01 | 7.5 | Maximum_WallTime_Exceeded  |
| fatrop | 80 | 19.99 | 9.148 | 4.002 | 43 | 4.4074e-04 | 6.1 | Solve_Succeeded  |
| best | 160 | 6.26 | 3.636 | 1.306 | 10 (+13 at N=20) | 4.4049e-04 | 6.0 | Solve_Succeeded (build with empty compile cache 13.53 s) |
| warm re-solve | 160 | – | 1.611 | 0.678 | [7, 6, 7] | – | 6.2 | ok |
| expand | 160 | 48.49 | 5.299 | 2.084 | 10 (+13 at N=20) | 4.4049e-04 | 6.4 | Solve_Succeeded  |
| fd | 160 | 13.81 | 32.616 | 29.566 | 0 | 0.0000e+00 | 4.5 | Maximum_WallTime_Exceeded  |
| fatrop | 160 | 17.21 | 5.517 | 5.489 | 31 | 4.4095e-04 | 3.9 | Solve_Succeeded  |

Second run, 18:32 UTC, load 4.5 (`--nodes 40,160 --configs best --repeat 5`):

| config | N | build [s] | solve wall [s] (median) | solve CPU [s] | iterations | J (eq 29 + reg.) | load | status |
|---|---:|---:|---:|---:|---:|---:|---:|---|
| best | 40 | 1.36 | 0.554 | 0.355 | 13 (+13 at N=20) | 4.4059e-04 | 4.5 | Solve_Succeeded (build with empty compile cache 10.24 s) |
| warm re-solve | 40 | – | 0.204 | 0.095 | [5, 5, 5] | – | 4.5 | ok |
| best | 160 | 2.82 | 2.088 | 0.957 | 10 (+13 at N=20) | 4.4049e-04 | 4.8 | Solve_Succeeded (build with empty compile cache 10.91 s) |
| warm re-solve | 160 | – | 1.098 | 0.501 | [7, 6, 7] | – | 4.8 | ok |
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from towcable.params import load_scenario  # noqa: E402
from companion.planner.planner import Planner  # noqa: E402
from companion.planner.result import interp_plan  # noqa: E402


def _cold(P, repeat):
    times, cpus, plan = [], [], None
    for _ in range(repeat):
        plan = P.solve()
        times.append(plan.solve_time_s)
        cpus.append(plan.solve_cpu_s)
    plan.cpu_median = statistics.median(cpus)
    return plan, statistics.median(times)


def _warm(P, plan, repeat):
    idx = P.model.index
    times, cpus, its, ok = [], [], [], True
    for tn in (1.0, 2.0, 5.0)[:max(1, repeat)]:
        X, _, _ = interp_plan(P, plan, [tn])
        z = X[0].copy()
        z[idx["x"]] += 5.0
        z[idx["z"]] -= 3.0
        z[idx["V"]] += 0.5
        z[idx["thetadot"][0]] += 0.005
        w = P.solve(z, warm=plan, t_now=tn)
        times.append(w.solve_time_s)
        cpus.append(w.solve_cpu_s)
        its.append(w.iterations)
        ok = ok and w.success
    return statistics.median(times), statistics.median(cpus), its, ok


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", default="20,40,80,160")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fd-wall", type=float, default=30.0)
    ap.add_argument("--configs", default="best,expand,fd,fatrop")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    s = load_scenario("params/scenarios/paper.toml")
    Ns = [int(n) for n in a.nodes.split(",")]
    configs = a.configs.split(",")
    rows = []

    def row(cfg, N, build, plan, solve, extra=""):
        its = plan.iterations if not plan.coarse_iterations else f"{plan.iterations} (+{plan.coarse_iterations} at N=20)"
        r = {"config": cfg, "N": N, "build_s": build, "solve_s": solve, "cpu_s": plan.cpu_median, "iterations": its,
             "J": plan.cost, "J29": plan.cost_without_regulariser, "success": plan.success, "status": plan.status,
             "note": extra, "load": os.getloadavg()[0]}
        rows.append(r)
        print(f"{cfg:8s} N={N:4d} build {build:6.2f} s  solve {solve:7.3f} s (cpu {plan.cpu_median:.3f})  it {its}  "
              f"J {plan.cost:.6e}  {plan.status} {extra} (load {r['load']:.1f})", flush=True)

    for N in Ns:
        if "best" in configs:
            with tempfile.TemporaryDirectory() as tmp:
                os.environ["TOWCABLE_CACHE"] = tmp
                t0 = time.perf_counter()
                P = Planner(s, N=N)
                build_fresh = P.build_time_s
                os.environ.pop("TOWCABLE_CACHE")
            t0 = time.perf_counter()
            P = Planner(s, N=N)                       # default cache: compiled objects reused
            plan, med = _cold(P, a.repeat)
            row("best", N, P.build_time_s, plan, med, f"(build with empty compile cache {build_fresh:.2f} s)")
            wmed, wcpu, wits, wok = _warm(P, plan, a.repeat)
            rows.append({"config": "warm", "N": N, "solve_s": wmed, "cpu_s": wcpu, "iterations": wits, "success": wok,
                         "load": os.getloadavg()[0]})
            print(f"warm     N={N:4d} re-solve median {wmed:7.3f} s (cpu {wcpu:.3f})  iterations {wits}  success {wok}",
                  flush=True)
        if "expand" in configs:
            P = Planner(s, N=N, derivatives="casadi")
            plan, med = _cold(P, a.repeat)
            row("expand", N, P.build_time_s, plan, med)
        if "fd" in configs:
            P = Planner(s, N=N, hessian="limited-memory", jacobian="finite-difference", guess="straight",
                        ipopt_options={"max_wall_time": a.fd_wall, "max_iter": 5000})
            plan, med = _cold(P, 1)
            row("fd", N, P.build_time_s, plan, med)
        if "fatrop" in configs:
            P = Planner(s, N=N, solver="fatrop")
            plan, med = _cold(P, a.repeat if N <= 80 else 1)
            row("fatrop", N, P.build_time_s, plan, med)

    # markdown table
    print("\n| config | N | build [s] | solve wall [s] (median) | solve CPU [s] | iterations | J (eq 29 + reg.) | load | status |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        if r["config"] == "warm":
            print(f"| warm re-solve | {r['N']} | – | {r['solve_s']:.3f} | {r['cpu_s']:.3f} | {r['iterations']} | – | "
                  f"{r['load']:.1f} | {'ok' if r['success'] else 'FAILED'} |")
        else:
            print(f"| {r['config']} | {r['N']} | {r['build_s']:.2f} | {r['solve_s']:.3f} | {r['cpu_s']:.3f} | "
                  f"{r['iterations']} | {r['J']:.4e} | {r['load']:.1f} | {r['status']} {r['note']} |")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
