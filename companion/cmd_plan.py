"""``towcable plan [SCENARIO] [--out DIR] [--nodes N] [--solver ipopt|fatrop] [--mode pass|deliver] [--quiet]``

Solve the tip-guidance optimal control problem of the paper (§3, eqs 27-38; companion/planner) from
the scenario's equilibrium and write, in DIR (default ``plan_out``):

    plan.json        success, status, cost (with and without the throttle regulariser), tf_s, nodes,
                     solver, iterations, build/solve times, tip miss (collocated and propagated), the tip's
                     speed at the rendezvous against target.tip_speed_max_mps,
                     largest propagation error, min clearances {tip, joint, aircraft}, the equilibrium,
                     the air-relative envelope (least/greatest airspeed, greatest load factor and bank,
                     least margins to stall; collocated and propagated: planner/air_envelope.py), the
                     binding constraints of a failure (planner/diagnose.py), the cold solve's stages
    trajectory.csv   time, the 4n+10 states, 4 controls, node positions, tensions at every collocation point
    cable_xz.png, cable_yz.png, controls.png (paper Figs 3-5 style), terrain.png

``--mode deliver`` (or the scenario's ``[target] mode = "deliver"``) plans a soft delivery instead — an
orbit holding the tip slow over the target, entered and left by planned legs (companion/deliver/cli.py,
which lists its files; ``--nodes`` is then the lap's intervals).

Before the planner is built, the scenario's feasibility is checked (companion/feasibility.py): a start,
cable or target that cannot work is one line with its cause and number, exit 2.  Exit 0 on success, 1 when
the solver fails (one line: the status and the constraints that bind, e.g. ``clearance_tip (eq 38)
violated by 3.2 m at t = 12.4 s``; plan.json has success false and the same by name), 2 on bad input.
"""
from __future__ import annotations

import sys
from pathlib import Path

from towcable.errors import UserError

from . import cli_types as ct

HELP = "optimal tip-guidance plan (paper §3-4): Hermite-Simpson + IPOPT/fatrop, writes plan.json, CSV, figures"


def add_arguments(ap) -> None:
    ap.add_argument("scenario", nargs="?", default=None, type=ct.text("scenario"),
                    help="scenario file or shipped scenario name (default: the paper's)")
    ap.add_argument("--out", default="plan_out", type=ct.text("DIR"), help="output directory (default: plan_out)")
    ap.add_argument("--nodes", default=None, type=ct.integer(2, 2000), metavar="N",
                    help="collocation intervals N (default: planner.nodes)")
    ap.add_argument("--solver", default=None, choices=("ipopt", "fatrop"),
                    help="ipopt or fatrop (default: planner.solver)")
    ap.add_argument("--mode", default=None, choices=("pass", "deliver"),
                    help="pass (the rendezvous) or deliver (an orbit over the target); default: the scenario's target.mode")
    ap.add_argument("--quiet", action="store_true", help="no progress line")


def run(args) -> int:
    from towcable.params import load_scenario, resolve_scenario

    nodes = _checked_nodes(args)
    scenario = load_scenario(resolve_scenario(args.scenario))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot create directory: {exc.strerror}") from None
    if (args.mode or scenario.target.mode) == "deliver":
        from companion.deliver.cli import run as run_deliver
        return run_deliver(args, scenario, out, nodes)

    from companion.feasibility import require_feasible
    from companion.planner import figures
    from companion.planner.planner import Planner
    from companion.planner.result import evaluate, write_plan_json, write_trajectory_csv

    ctx = require_feasible(scenario)              # one line and exit 2 when it cannot be flown at all
    stream = None if args.quiet else sys.stderr
    planner = Planner(scenario, N=nodes, solver=args.solver, progress=stream, model=ctx.model, terrain=ctx.terrain,
                      eq=ctx.eq)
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
    metrics.update(_plan_metrics(planner, plan, prop))
    doc = write_plan_json(out / "plan.json", planner, plan, metrics)
    write_trajectory_csv(out / "trajectory.csv", planner, plan)
    try:
        figures.write_all(out, planner, plan, prop)
    except Exception as exc:
        if plan.success:
            raise
        print(f"towcable plan: figures not written: {exc}", file=sys.stderr)
    _print_outcome(args, plan, doc, out)
    return 0 if plan.success else 1


def _checked_nodes(args):
    """--nodes as an int (None: the scenario's), after the one-line checks of --nodes, --solver, --mode."""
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
    return nodes


def _print_outcome(args, plan, doc, out):
    """The command's last line: the plan's cost, time and checks, or why it failed (stderr with --quiet)."""
    if not args.quiet:
        if plan.success:
            print(f"towcable plan: {plan.status}: J = {plan.cost:.6g} (eq 29: {plan.cost_without_regulariser:.6g}), "
                  f"tf = {plan.T:.2f} s, {plan.iterations} iterations, solve {plan.solve_time_s:.2f} s, "
                  f"tip miss {doc.get('tip_miss_m', float('nan')):.2g} m, propagated error "
                  f"{doc.get('max_propagation_error_m', float('nan')):.3g} m -> {out}/")
        else:
            print(f"towcable plan: FAILED: {_failure(plan)} -> {out}/plan.json")
    elif not plan.success:
        print(f"towcable plan: FAILED: {_failure(plan)}", file=sys.stderr)


def _failure(plan):
    """The one-line cause of a failed plan: the solver's status and the constraints that bind (diagnose.py)."""
    from companion.planner.diagnose import describe
    binds = "; ".join(describe(b) for b in plan.binding)
    return f"{plan.status}: {binds or 'no constraint violated at the last iterate'}"


def _plan_metrics(planner, plan, prop):
    """plan.json entries of this command: air-relative envelope, binding constraints, the cold solve's stages."""
    from companion.planner.air_envelope import plan_envelope
    from companion.planner.diagnose import describe
    out = {"wind_mps": [float(c) for c in plan.wind],
           "binding_constraints": [dict(b, message=describe(b)) for b in plan.binding],
           "solve_stages": plan.stages,
           "initial_guess": ("several turn-then-straight starts (cable trailing along the path) solved on "
                             f"{planner.coarse.N} intervals, the best interpolated" if planner.coarse is not None
                             else planner.guess)}
    try:
        out["air_envelope"] = plan_envelope(planner, plan, propagated=prop if prop is not None else False)
    except Exception as exc:  # a failed plan: still write what the solver gave
        if plan.success:
            raise
        out["air_envelope_error"] = str(exc)
    return out
