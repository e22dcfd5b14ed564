"""``towcable plan SCENARIO --mode deliver``: the delivery plan (companion/deliver) and its files.

Writes in the output directory:

    plan.json        mode, success, per-leg solver status / iterations / times, time to establish, the dwell
                     (tip speed, distance from the target, height, time within the dwell radius), the
                     limits' margins per segment (collocated and propagated), winch use, clearances, the
                     propagated checks (lap closure, join error, open-loop drift over the dwell), the calm-air
                     comparison with the steady orbit and the pendulum estimate
    trajectory.csv   time, segment, the 4n+10 states, 4 controls, node positions, tensions, airspeed, load
                     factor and tip speed at every collocation point of entry, dwell and exit
    deliver_paths.png, deliver_tip.png, deliver_envelope.png

Exit 0 when every leg solved, 1 otherwise (plan.json says which and why), 2 on bad input.
"""
from __future__ import annotations

import sys

from towcable.errors import UserError

from . import envelope
from .plan import DeliveryPlanner
from .report import metrics, write_plan_json, write_trajectory_csv


def run(args, scenario, out, nodes):
    """Plan, evaluate and write; returns the exit code."""
    from companion.planner import figures
    if args.solver not in (None, "ipopt"):
        raise UserError("--mode deliver plans with ipopt only (got --solver fatrop)")
    stream = None if args.quiet else sys.stderr
    dp = DeliveryPlanner(scenario, lap_nodes=nodes or 40, progress=stream)
    plan = dp.plan()
    doc, prop = metrics(plan, dp.terrain, propagate=True)
    write_plan_json(out / "plan.json", plan, doc, extra={"terrain": dp.terrain.source,
                                                         "equilibrium": _eq_doc(dp.eq)})
    write_trajectory_csv(out / "trajectory.csv", plan)
    figures.delivery_paths(out / "deliver_paths.png", plan, dp.terrain, prop)
    figures.delivery_tip(out / "deliver_tip.png", plan, dp.terrain)
    figures.delivery_envelope(out / "deliver_envelope.png", plan, envelope.series,
                              envelope.load_factor_max(scenario))
    _summary(plan, doc, out, args.quiet)
    return 0 if plan.success else 1


def _eq_doc(eq):
    from companion.planner.result import equilibrium_dict
    return equilibrium_dict(eq)


def _summary(plan, doc, out, quiet):
    d, lim = doc["dwell"], doc["limits"]["all"]
    if not plan.success:
        bad = [f"{k}: {v['status']}" for k, v in doc["legs"].items() if not v["success"]]
        print(f"towcable plan --mode deliver: FAILED: {'; '.join(bad)} -> {out}/plan.json", file=sys.stderr)
        return
    if quiet:
        return
    print(f"towcable plan --mode deliver: established in {plan.t_join:.0f} s; dwell {d['duration_s']:.0f} s "
          f"({d['laps']} laps of {d['period_s']:.1f} s): tip speed <= {d['tip_speed_max_mps']:.2f} m/s, "
          f"within {d['tip_distance_max_m']:.1f} m of the target, {d['tip_height_min_m']:.1f}-"
          f"{d['tip_height_max_m']:.1f} m above it; least airspeed {lim['airspeed_min_mps']:.1f} m/s, "
          f"bank <= {lim['bank_max_deg']:.0f} deg, load factor <= {lim['load_factor_max']:.2f}, "
          f"peak tension {lim['tension_max_N'] / 1000:.2f} kN -> {out}/")
