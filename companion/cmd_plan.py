"""``towcable plan [SCENARIO] [--out DIR] [--nodes N] [--solver ipopt|fatrop] [--mode pass|deliver] [--quiet]``

Solve the tip-guidance optimal control problem of the paper (§3, eqs 27-38; companion/planner) from
the scenario's equilibrium and write, in DIR (default ``plan_out``):

    plan.json        success, status, cost (with and without the throttle regulariser), tf_s, nodes,
                     solver, iterations, build/solve times, tip miss (collocated and propagated), the tip's
                     speed at the rendezvous against target.tip_speed_max_mps,
                     largest propagation error, min clearances {tip, joint, aircraft}, the equilibrium
    trajectory.csv   time, the 4n+10 states, 4 controls, node positions, tensions at every collocation point
    cable_xz.png, cable_yz.png, controls.png (paper Figs 3-5 style), terrain.png

``--mode deliver`` (or the scenario's ``[target] mode = "deliver"``) plans a soft delivery instead — an
orbit holding the tip slow over the target, entered and left by planned legs (companion/deliver/cli.py,
which lists its files; ``--nodes`` is then the lap's intervals).

Exit 0 on success, 1 when the solver fails (plan.json has success false, the status and the worst
constraint violations by name), 2 on bad input (one line).
"""
from __future__ import annotations

import sys
from pathlib import Path

from towcable.errors import UserError

HELP = "optimal tip-guidance plan (paper §3-4): Hermite-Simpson + IPOPT/fatrop, writes plan.json, CSV, figures"


def add_arguments(ap) -> None:
    ap.add_argument("scenario", nargs="?", default=None,
                    help="scenario file or shipped scenario name (default: the paper's)")
    ap.add_argument("--out", default="plan_out", help="output directory (default: plan_out)")
    ap.add_argument("--nodes", default=None, help="collocation intervals N (default: planner.nodes)")
    ap.add_argument("--solver", default=None, help="ipopt or fatrop (default: planner.solver)")
    ap.add_argument("--mode", default=None, help="pass (the rendezvous) or deliver (an orbit over the target); "
                                                 "default: the scenario's target.mode")
    ap.add_argument("--quiet", action="store_true", help="no progress line")


def run(args) -> int:
    from towcable.params import load_scenario, resolve_scenario

    nodes = None
    if args.nodes is not None:
        try:
            nodes = int(args.nodes)
        except ValueError:
            raise UserError(f"--nodes must be an integer (got {args.nodes!r})") from None
        if not 2 <= nodes <= 2000:
            raise UserError(f"--nodes must be in [2, 2000] (got {nodes})")
    if args.solver is not None and args.solver not in ("ipopt", "fatrop"):
        raise UserError(f"--solver must be 'ipopt' or 'fatrop' (got {args.solver!r})")
    if args.mode not in (None, "pass", "deliver"):
        raise UserError(f"--mode must be 'pass' or 'deliver' (got {args.mode!r})")
    scenario = load_scenario(resolve_scenario(args.scenario))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create directory: {exc.strerror}") from None
    if (args.mode or scenario.target.mode) == "deliver":
        from companion.deliver.cli import run as run_deliver
        return run_deliver(args, scenario, out, nodes)

    from companion.planner import figures
    from companion.planner.planner import Planner
    from companion.planner.result import evaluate, write_plan_json, write_trajectory_csv

    stream = None if args.quiet else sys.stderr
    planner = Planner(scenario, N=nodes, solver=args.solver, progress=stream)
    plan = planner.solve()
    metrics, prop = {}, None
    try:
        metrics, prop = evaluate(planner, plan, propagate_check=True)
    except Exception as exc:  # a failed plan may not even integrate: still report the solver's answer
        metrics = {"propagation_error": str(exc)}
        if plan.success:
            raise
    from companion.deliver.report import rendezvous_tip_speed
    metrics.update(rendezvous_tip_speed(planner.model, scenario, plan.X[-1]))
    doc = write_plan_json(out / "plan.json", planner, plan, metrics)
    write_trajectory_csv(out / "trajectory.csv", planner, plan)
    try:
        figures.write_all(out, planner, plan, prop)
    except Exception as exc:
        if plan.success:
            raise
        print(f"towcable plan: figures not written: {exc}", file=sys.stderr)
    if not args.quiet:
        if plan.success:
            print(f"towcable plan: {plan.status}: J = {plan.cost:.6g} (eq 29: {plan.cost_without_regulariser:.6g}), "
                  f"tf = {plan.T:.2f} s, {plan.iterations} iterations, solve {plan.solve_time_s:.2f} s, "
                  f"tip miss {doc.get('tip_miss_m', float('nan')):.2g} m, propagated error "
                  f"{doc.get('max_propagation_error_m', float('nan')):.3g} m -> {out}/")
        else:
            worst = ", ".join(f"{v['constraint']} ({v['violation_scaled']:.3g})" for v in plan.violations[:3])
            print(f"towcable plan: FAILED: {plan.status}; worst violations: {worst or 'none'} -> {out}/plan.json")
    elif not plan.success:
        print(f"towcable plan: FAILED: {plan.status}", file=sys.stderr)
    return 0 if plan.success else 1
