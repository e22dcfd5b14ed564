"""The in-flight first plan of campaign draws, offline (issue 12, items 3-4): for each draw, the offline hard plan
(``towcable plan``: the cold solve from the equilibrium) and the flight's first plan (``PlannerBackend.prepare``:
the cold elastic solve from the steady flight at ``start_s + first_latency_s``), then a few replans of it on the
in-flight mesh from its own states (no disturbance: they must converge).

    python benchmarks/plan_draws.py [--campaign params/campaigns/envelope.toml] [--draws 0-9] [--out DIR]
                                    [--replans 3] [--json FILE]

Per draw and plan: success, t_f [s], J, the collocated tip miss [m], the largest |θ_j| of the plan [deg] (the
link angles of eqs 2-3 are singular at 90°), iterations, wall time [s] (a shared machine: the load is
printed); per draw the replans converged (of those tried) and their iterations.  The draws' scenario folders
are written by the campaign's own writer (companion/campaign/scenario_writer.py) into DIR/runs/NNNN.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402


def _draws(text):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def write_draws(campaign, draws, out_dir):
    """{draw: scenario path or the writer's one-line reason} of ``draws`` of the campaign file."""
    from companion.campaign.dispersion import sample_table
    from companion.campaign.scenario_writer import render_run, write_files
    from companion.campaign.spec import load_spec
    from towcable.params import ParamsError
    spec = load_spec(campaign)
    table = sample_table(spec.seed, spec.runs, spec.distributions)
    out = {}
    for i in draws:
        try:
            out[i] = write_files(Path(out_dir) / "runs" / f"{i:04d}", render_run(spec, i, table[i]))
        except ParamsError as exc:
            out[i] = str(exc)
    return out


def max_theta_deg(model, plan):
    th = np.abs(np.vstack([plan.X, plan.Xm])[:, model.index["theta"]])
    return float(np.degrees(th.max()))


def _row(P, plan, target, wall):
    tip = np.array(P.model.tip(plan.X[-1])).ravel()
    return {"success": bool(plan.success), "status": plan.status, "tf_s": float(plan.T), "J": float(plan.cost),
            "miss_m": float(np.linalg.norm(tip - target)), "theta_max_deg": max_theta_deg(P.model, plan),
            "iterations": int(plan.iterations), "coarse_iterations": int(plan.coarse_iterations),
            "wall_s": wall, "stages": [s["guess"] for s in plan.stages]}


def replans(be, table, settings, target, n):
    """n replans of the first plan ``table`` on the in-flight mesh, each from the active plan's own state at its
    t_eff (launch every replan_period_s, latency_s ahead): (converged, iterations list)."""
    ok, its, active = 0, [], table
    t_rdv = table.t[-1]
    for k in range(n):
        t_eff = table.t0 + k * settings.replan_period_s + settings.latency_s
        if t_rdv - t_eff < settings.min_horizon_s:
            break
        z, _ = active.eval(t_eff)
        new = be.solve(z, t_eff, active, t_rdv, target=target, tip_offset=[0.0, 0.0, 0.0],
                       terminal_weight=settings.terminal_weight)
        its.append(int(new.iterations))
        if new.success:
            ok += 1
            active = new
    return ok, its


def run_draw(path, n_replans):
    from companion.flight.replanner import straight_prediction
    from companion.planner.backend import PlannerBackend
    from towcable.params import load_scenario
    s = load_scenario(path)
    cs = s.companion
    be = PlannerBackend(s, cold_wall_s=None, warm_wall_s=max(1.0, cs.lockstep_grace_s - 1.0),
                        warm_max_iter=cs.warm_max_iter, replan_nodes=cs.replan_nodes)
    P = be.pl
    target = np.asarray(s.target.position_m, float)
    w0 = time.perf_counter()
    off = P.solve()
    rows = {"offline": _row(P, off, target, time.perf_counter() - w0)}
    t_eff = cs.start_s + cs.first_latency_s
    z = np.asarray(be.clip_to_envelope(straight_prediction(P.eq.zeta, t_eff, P.model.index)), float)
    w0 = time.perf_counter()
    first = P.solve(z, target=target, tip_offset=[0.0, 0.0, 0.0], terminal_weight=cs.terminal_weight)
    rows["first"] = _row(P, first, target, time.perf_counter() - w0)
    if first.success and n_replans:
        table = be.tabulate(first, t_eff)
        table.coarse = be._on_coarse_mesh(first, z)
        ok, its = replans(be, table, cs, target, n_replans)
        rows["replans"] = {"converged": ok, "tried": len(its), "iterations": its}
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default="params/campaigns/envelope.toml")
    ap.add_argument("--draws", default="0-9")
    ap.add_argument("--out", default="/tmp/plan_draws")
    ap.add_argument("--replans", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    paths = write_draws(a.campaign, _draws(a.draws), a.out)
    print(f"{a.campaign}, draws {a.draws}, load {os.getloadavg()[0]:.1f}")
    print("| draw | plan | ok | tf [s] | J | miss [m] | max θ [deg] | iterations (+coarse) | wall [s] | "
          "replans converged |")
    print("|---:|---|---|---:|---:|---:|---:|---:|---:|---|")
    rows = {}
    for i, path in paths.items():
        if isinstance(path, str):
            print(f"| {i} | — | refused: {path} |")
            continue
        r = rows[i] = run_draw(path, a.replans)
        rp = r.get("replans")
        for kind in ("offline", "first"):
            x = r[kind]
            rep = f"{rp['converged']}/{rp['tried']} {rp['iterations']}" if kind == "first" and rp else ""
            print(f"| {i} | {kind} | {'yes' if x['success'] else x['status']} | {x['tf_s']:.2f} | {x['J']:.4e} | "
                  f"{x['miss_m']:.2f} | {x['theta_max_deg']:.1f} | {x['iterations']} (+{x['coarse_iterations']}) | "
                  f"{x['wall_s']:.1f} | {rep} |", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
