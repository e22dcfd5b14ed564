"""Turns and geometry (issue 12, item 3): the offline hard plan and the in-flight first plan (a cold solve with
the elastic terminal condition) of the same state, over start headings off the target line and sideways
targets, on the paper scenario.

    python benchmarks/plan_turns.py [--offsets 0,40,-40,90,-90,120,-120,180] [--sideways 500,-500]
                                    [--nodes 40] [--guess auto] [--json FILE]

For every case: t_f [s], J (eq 29 + regulariser), the collocated tip miss [m], the largest |θ_j| [deg] (eqs 2-3
are singular at 90°), the start that won (its first stage), iterations (on N; + on the
coarse mesh), wall and CPU time of the whole cold solve [s], and the first turn direction.  ``--guess
straight`` gives the paper's straight guess for comparison.  The sideways cases move the target ±500 m
East of (-1000, 0), at the paper target's height above the ground, with the start heading the paper's 10°.  Times are wall-clock on a shared machine
(the CPU column is the process's own); the load average is printed.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from towcable.params import load_scenario  # noqa: E402
from companion.planner.planner import Planner  # noqa: E402


def _case(s, heading_deg=None, target=None):
    if heading_deg is not None:
        s = dataclasses.replace(s, initial=dataclasses.replace(s.initial, heading_deg=heading_deg))
    if target is not None:
        s = dataclasses.replace(s, target=dataclasses.replace(s.target, position_m=target))
    return s


def _row(P, plan, target):
    miss = float(np.linalg.norm(np.array(P.model.tip(plan.X[-1])).ravel() - target))
    chi = P.model.index["chi"]
    turn = np.degrees(plan.X[min(8, len(plan.X) - 1), chi] - plan.X[0, chi])
    return {"success": plan.success, "status": plan.status, "tf_s": plan.T, "J": plan.cost, "miss_m": miss,
            "theta_max_deg": P.link_angle_peak_deg(plan), "start": plan.stages[0]["guess"] if plan.stages else "",
            "iterations": plan.iterations, "coarse_iterations": plan.coarse_iterations,
            "wall_s": plan.solve_time_s, "cpu_s": plan.solve_cpu_s, "first_turn_deg": float(turn)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--offsets", default="0,40,-40,90,-90,120,-120,180")
    ap.add_argument("--sideways", default="500,-500")
    ap.add_argument("--nodes", type=int, default=40)
    ap.add_argument("--guess", default="auto")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    s0 = load_scenario("params/scenarios/paper.toml")
    (x0, y0, _), (xt, yt, zt) = s0.initial.position_m, s0.target.position_m
    line = math.degrees(math.atan2(yt - y0, xt - x0))
    cases = [(f"heading {float(o):+.0f} deg", _case(s0, heading_deg=line + float(o)))
             for o in a.offsets.split(",") if o]
    from companion.planner.terrain_adapter import load_terrain
    terrain = load_terrain(s0)
    above = zt - float(terrain.height(xt, yt))              # the paper target's height above the ground
    cases += [(f"target {float(d):+.0f} m East", _case(s0, target=[xt, yt + float(d),
                                                                   float(terrain.height(xt, yt + float(d))) + above]))
              for d in a.sideways.split(",") if d]
    rows = []
    print(f"guess {a.guess}, N = {a.nodes}, load {os.getloadavg()[0]:.1f}")
    print("| case | plan | tf [s] | J | miss [m] | max θ [deg] | start | iterations (+coarse) | wall [s] | CPU [s] | "
          "first turn [deg] | status |")
    print("|---|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---|")
    for name, s in cases:
        P = Planner(s, N=a.nodes, guess=a.guess)
        target = np.asarray(s.target.position_m, float)
        for kind, kw in (("offline hard", {}),
                         ("cold elastic", {"target": target, "tip_offset": [0.0, 0.0, 0.0], "terminal_weight": 0.1})):
            r = dict(_row(P, P.solve(**kw), target), case=name, plan=kind)
            rows.append(r)
            print(f"| {name} | {kind} | {r['tf_s']:.2f} | {r['J']:.4e} | {r['miss_m']:.3f} | {r['theta_max_deg']:.1f} | "
                  f"{r['start']} | {r['iterations']} "
                  f"(+{r['coarse_iterations']}) | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['first_turn_deg']:+.0f} | "
                  f"{r['status']} |", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
