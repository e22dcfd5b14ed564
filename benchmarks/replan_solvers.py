"""In-flight replan solvers compared on recorded flights (issue 13 item 5): solve time, iterations and the
plan's predicted miss against a fully converged solve, in one run.

    python benchmarks/replan_solvers.py [--record DIR ...] [--options LIST] [--load-flight] [--json FILE]

Inputs: the companion records of lockstep flights (``towcable fly SCENARIO --speed 0 --lockstep --out DIR``;
``--record DIR`` names DIR, whose ``companion/`` folder holds companion.json and flown.npz).  Without
``--record`` the paper and wind flights are flown first (lockstep, into a temporary folder).

For every in-flight replan of a record (companion.json ``replans``: t_launch, t_eff, the target aimed at)
the state is the record's estimate at the launch (flown.npz, 10 Hz: the newest at or before t_launch),
predicted to t_eff with the model and the previous plan's controls, alpha and mu from that plan (as
companion/flight/replanner.py does).  Every option solves the same states in turn, each warm from its own
previous solution (a chain, as in flight; the first from the record's first plan re-solved to optimality on
the option's mesh, not timed).  The predictions use the reference chain's plans, so all options see the
same states.

Options (``--options``; the reference is always run):
  full           IPOPT, N of the scenario, warm start (primal + duals), converged (max_iter of the scenario,
                 no wall limit): the reference
  ipopt          today's in-flight default: IPOPT warm, adaptive barrier from mu = 1e-3, 30 iterations
  ipopt-N20      the same on a coarser in-flight mesh of 20 intervals (its own chain on N = 20)
  fatrop         fatrop (stage-wise Hermite–Simpson, explicit dynamics), primal warm start, 30 iterations
  rti-QP         a real-time iteration: one SQP step (CasADi sqpmethod) from the shifted previous solution,
                 QP solver QP (osqp, qrqp, qpoases, hpipm): companion/planner/rti.py
Reported per option: p50/p99 of the solve's wall time, its CPU time, iterations, the share that succeeded,
the predicted miss (|model tip(t_f) − aim|) minus the reference's, |ΔT| of the rendezvous against the
reference, and the ratios of p50/p99 wall to the current default's.  ``--load-flight`` keeps a second
lockstep paper flight running on the host while timing (the condition of issue 13's acceptance).
The machine's load average is printed with the table (2 shared cores: wall times vary with it).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from towcable.params import load_scenario  # noqa: E402
from companion.flight.replanner import straight_prediction  # noqa: E402
from companion.planner.backend import PlannerBackend  # noqa: E402
from companion.planner.planner import Planner  # noqa: E402
from companion.planner.warm import shifted  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OPTIONS = "ipopt,ipopt-N20,fatrop,rti-osqp"
RTI_VIOLATION_MAX = 1e-3   # largest scaled constraint violation of an RTI step counted as usable
WARM_OPTS = {"mu_init": 1e-3, "mu_strategy": "adaptive"}     # the backend's in-flight IPOPT options


@dataclasses.dataclass
class Replan:
    """One recorded replan: the state to plan from at t_eff (filled by the reference chain) and its aim."""
    t_launch: float
    t_eff: float
    target: np.ndarray
    zeta_est: np.ndarray
    t_est: float
    zeta: np.ndarray = None


def fly(scenario, out, extra=()):
    """A lockstep flight of ``scenario`` into ``out`` (towcable fly); returns the process."""
    cmd = [sys.executable, "-m", "companion", "fly", scenario, "--speed", "0", "--lockstep", "--out", str(out),
           "--no-figures", *extra]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def load_record(folder):
    """(scenario path, first-plan replan entry, [Replan]) of a ``towcable fly`` folder."""
    folder = Path(folder)
    comp = json.loads((folder / "companion" / "companion.json").read_text())
    scen = json.loads((folder / "report.json").read_text())["scenario"]
    est = np.load(folder / "companion" / "flown.npz")
    t, Z = est["t"], est["zeta"]
    first, out = None, []
    for r in comp["replans"]:
        if r.get("first"):
            if r.get("accepted"):
                first = r
            continue
        if first is None or "target" not in r:
            continue
        i = max(0, int(np.searchsorted(t, r["t_launch"], side="right")) - 1)
        out.append(Replan(r["t_launch"], r["t_eff"], np.asarray(r["target"], float), Z[i].copy(), float(t[i])))
    if first is None:
        raise SystemExit(f"{folder}: no accepted first plan in the record")
    i = max(0, int(np.searchsorted(t, first["t_launch"], side="right")) - 1)
    # the first plan's aim (target less the tip bias) is not recorded: the first replan's, not the target's
    # (which lies ~12 m away in the wind flight, so that the first re-solve would start that far off its aim)
    aim = first.get("target") or (out[0].target if out else comp["target"])
    first = Replan(first["t_launch"], first["t_eff"], np.asarray(aim, float), Z[i].copy(), float(t[i]))
    return scen, first, out


class Chain:
    """One option's sequence of warm re-solves (module docstring)."""

    def __init__(self, name, planner, backend):
        self.name, self.pl, self.be = name, planner, backend
        self.plan = self.t0 = None
        self.rows = []

    def start(self, ref_plan, t0, zeta, p_kw):
        """The option's first plan: the reference's first plan, re-solved from it on another mesh or
        solver (its cold solver, not timed)."""
        pl = self.pl
        if pl.N == ref_plan.nodes and pl.solver_name == ref_plan.solver:
            self.plan = ref_plan
        else:
            T_b = (max(pl.scenario.planner.tf_min_s, 0.5), pl.scenario.planner.tf_max_s)
            self.plan = pl.run(zeta, pl.with_params(**p_kw), T_b, shifted(pl, ref_plan, 0.0))
        self.t0 = t0

    def step(self, rp, p_kw):
        t_now = rp.t_eff - self.t0
        w0 = time.perf_counter()
        new = self.pl.solve(rp.zeta, warm=self.plan, t_now=t_now, **p_kw)
        wall = time.perf_counter() - w0
        self.rows.append({"wall_s": wall, "cpu_s": new.solve_cpu_s, "iterations": new.iterations,
                          "success": bool(new.success), "status": new.status, "T": new.T + rp.t_eff,
                          "miss_m": predicted_miss(self.pl, new, rp.target)})
        self.rows[-1]["usable"] = usable(new, self.name)
        if self.rows[-1]["usable"]:
            self.plan, self.t0 = new, rp.t_eff
        return new


def usable(plan, option):
    """A result the flight would install: converged, or for an RTI step (which always ends at its
    iteration limit) a step whose constraint violation is small (scaled rows, RTI_VIOLATION_MAX)."""
    if option.startswith("rti-"):
        return plan.max_violation < RTI_VIOLATION_MAX
    return plan.success


def predicted_miss(pl, plan, target):
    tip = np.array(pl.model.tip(plan.X[-1])).ravel()
    return float(np.linalg.norm(tip - np.asarray(target, float)))


def make_planners(scenario, names, ref):
    """{option: Planner}, sharing the reference planner's model, terrain and equilibrium."""
    out = {}
    for name in names:
        kw = dict(model=ref.model, terrain=ref.terrain, eq=ref.eq, progress=None)
        if name == "ipopt":
            pl = Planner(scenario, ipopt_options={**WARM_OPTS, "max_iter": 30}, **kw)
        elif name.startswith("ipopt-N"):
            pl = Planner(scenario, N=int(name[len("ipopt-N"):]), ipopt_options={**WARM_OPTS, "max_iter": 30}, **kw)
        elif name == "fatrop":
            s30 = dataclasses.replace(scenario, planner=dataclasses.replace(scenario.planner, max_iter=30))
            pl = Planner(s30, solver="fatrop", **kw)
        elif name.startswith("rti-"):
            from companion.planner.rti import use_rti
            pl = use_rti(Planner(scenario, **kw), name[len("rti-"):])
        else:
            raise SystemExit(f"unknown option {name!r}")
        out[name] = pl
    return out


def run_record(folder, names):
    """Rows {option: [per-replan dict]} of one record (module docstring)."""
    scen_path, first, replans = load_record(folder)
    s = load_scenario(scen_path)
    be = PlannerBackend(s, warm_wall_s=1e6)
    be.pl.extra_opts.pop("max_iter", None)
    be.pl._solvers.pop("warm", None)
    ref = be.pl
    ref.extra_opts.update(WARM_OPTS)
    planners = make_planners(s, names, ref)
    aim = first.target
    off = np.asarray(s.target.position_m, float) - aim
    p_kw = dict(target=aim, tip_offset=off, terminal_weight=s.companion.terminal_weight)
    # the first plan starts from the launch estimate predicted straight to its t_eff, as the companion's
    z0 = be.clip_to_envelope(straight_prediction(first.zeta_est, first.t_eff - first.t_est, be.model.index))
    ref_first = ref.solve(z0, **p_kw)
    chains = {"full": Chain("full", ref, be)}
    chains["full"].start(ref_first, first.t_eff, z0, p_kw)
    for n, pl in planners.items():
        chains[n] = Chain(n, pl, be)
        chains[n].start(ref_first, first.t_eff, z0, p_kw)
    for rp in replans:
        ref_chain = chains["full"]
        table = be.tabulate(ref_chain.plan, ref_chain.t0)
        z = be.predict(rp.zeta_est, rp.t_est, rp.t_eff, table)
        zc, _ = table.eval(rp.t_eff)
        for k in ("alpha", "mu"):
            z[be.model.index[k]] = zc[be.model.index[k]]
        rp.zeta = be.clip_to_envelope(z)
        kw = dict(target=rp.target, tip_offset=np.asarray(s.target.position_m, float) - rp.target,
                  terminal_weight=s.companion.terminal_weight)
        for ch in chains.values():
            ch.step(rp, kw)
    return {n: ch.rows for n, ch in chains.items()}, Path(scen_path).stem


def summarise(rows, ref_rows):
    wall = np.array([r["wall_s"] for r in rows])
    ok = np.array([r["usable"] for r in rows])
    dmiss = np.array([r["miss_m"] - q["miss_m"] for r, q in zip(rows, ref_rows)])
    dT = np.array([abs(r["T"] - q["T"]) for r, q in zip(rows, ref_rows)])
    return {"n": len(rows), "p50_s": float(np.percentile(wall, 50)), "p99_s": float(np.percentile(wall, 99)),
            "cpu_p50_s": float(np.percentile([r["cpu_s"] for r in rows], 50)),
            "iter_p50": float(np.percentile([r["iterations"] for r in rows], 50)),
            "iter_max": int(max(r["iterations"] for r in rows)), "ok_share": float(ok.mean()),
            "dmiss_p50_m": float(np.percentile(np.abs(dmiss), 50)), "dmiss_max_m": float(np.abs(dmiss).max()),
            "dT_max_s": float(dT.max())}


def table(stats, base="ipopt"):
    lines = ["| record | option | n | wall p50 [s] | wall p99 [s] | p50 / ipopt | p99 / ipopt | CPU p50 [s] | "
             "iterations p50 (max) | succeeded | |Δ miss| p50 / max [m] | max |ΔT| [s] |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for rec, opts in stats.items():
        b = opts.get(base)
        for name, st in opts.items():
            r50 = st["p50_s"] / b["p50_s"] if b else float("nan")
            r99 = st["p99_s"] / b["p99_s"] if b else float("nan")
            lines.append(f"| {rec} | {name} | {st['n']} | {st['p50_s']:.3f} | {st['p99_s']:.3f} | {r50:.2f} | "
                         f"{r99:.2f} | "
                         f"{st['cpu_p50_s']:.3f} | {st['iter_p50']:.0f} ({st['iter_max']}) | {st['ok_share']:.0%} | "
                         f"{st['dmiss_p50_m']:.3f} / {st['dmiss_max_m']:.3f} | {st['dT_max_s']:.3f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", action="append", default=None, help="a towcable fly --out folder (repeatable)")
    ap.add_argument("--options", default=DEFAULT_OPTIONS)
    ap.add_argument("--load-flight", action="store_true", help="a second lockstep paper flight runs meanwhile")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    names = [n for n in a.options.split(",") if n]
    records = a.record
    tmp = None
    if not records:
        tmp = tempfile.mkdtemp(prefix="replan-solvers-")
        records = []
        for scen in ("paper", "wind"):
            out = Path(tmp) / scen
            fly(scen, out).wait()
            records.append(str(out))
    loader = None
    stats, load = {}, []
    try:
        for rec in records:
            if a.load_flight:
                loader = fly("paper", Path(tempfile.mkdtemp(prefix="replan-load-")) / "f")
            load.append(os.getloadavg()[0])
            rows, name = run_record(rec, names)
            load.append(os.getloadavg()[0])
            stats[name] = {n: summarise(r, rows["full"]) for n, r in rows.items()}
            if loader is not None:
                loader.terminate()
                loader.wait()
                loader = None
    finally:
        if loader is not None:
            loader.terminate()
            loader.wait()
    print(table(stats))
    print(f"\nload average during the run: {min(load):.1f}..{max(load):.1f} (2 cores); "
          f"second flight running: {'yes' if a.load_flight else 'no'}")
    if a.json:
        Path(a.json).write_text(json.dumps(stats, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
