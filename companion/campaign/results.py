"""A campaign's results: ``runs.csv``, ``summary.json``, figures, and the live progress bar.

``DIR/runs.csv``      one row per run: index, seed (the campaign's; a run is reproduced by seed and index),
                      status (ok | failed | refused | invalid | pending), outcome (ok | not met | refused |
                      failed) and verdict of the (closed-loop) flight, every dispersion value (column = its
                      name), the run's geometry (heading offset from the start->target bearing [deg], distance
                      [m], target height above the terrain [m]), miss_m, miss_t_s, tip_speed_mps,
                      min_clearance_{tip,joint,aircraft}_m, airspeed_min_mps, airspeed_max_mps, ground_strikes
                      (the sim's strikes: payload or cable on the terrain), max_tension_N,
                      replan_count, replans_attempted, solve_time_median_s, solve_time_p99_s, setpoint_rate_hz,
                      open_miss_m and closed_minus_open_m (with compare_open_loop), fly_wall_s (wall time of
                      the last attempt), attempts, reason (for a refused draw: its cause).
``DIR/summary.json``  companion/campaign/summary.py: counts, completed % of the feasible draws, verdicts, miss
                      statistics, closed vs open loop, least clearances, least airspeed, replans, refused
                      draws and their causes, the worst runs, wall times.
``DIR/figures/``      companion/campaign/figures.py.
"""
from __future__ import annotations

import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ..report import _clean  # one JSON clean-up (NaN -> null, numpy scalars) for every report
from .figures import make_figures
from .summary import is_completed, miss_statistics, num, summarize

__all__ = ["write_json", "miss_statistics", "summarize", "write_runs_csv", "write_outputs", "Progress",
           "load_results", "make_figures", "format_table"]

METRIC_COLUMNS = ["miss_m", "miss_t_s", "tip_speed_mps", "min_clearance_tip_m", "min_clearance_joint_m",
                  "min_clearance_aircraft_m", "airspeed_min_mps", "airspeed_max_mps", "ground_strikes",
                  "max_tension_N", "replan_count", "replans_attempted", "solve_time_median_s", "solve_time_p99_s", "setpoint_rate_hz"]
GEOMETRY_COLUMNS = ["heading_offset_deg", "distance_m", "target_agl_m"]


def write_json(path, obj):
    """Atomically (temporary file + rename): a reader never sees half a result."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(_clean(obj), fh, indent=1)
        fh.write("\n")
    tmp.replace(path)


def load_results(out_dir, n_runs) -> dict:
    """{index: result dict} of every run with a readable result.json."""
    res = {}
    for i in range(n_runs):
        p = Path(out_dir) / "runs" / f"{i:04d}" / "result.json"
        try:
            r = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(r, dict):
            res[i] = r
    return res


def _pair_columns(r):
    o = r.get("open")
    if not isinstance(o, dict):
        return ["", ""]
    om = num(o.get("miss_m")) if is_completed(o) else None
    d = r["miss_m"] - om if om is not None and is_completed(r) else None
    return ["" if om is None else om, "" if d is None else d]


def _metric(r, c):
    v = r.get(c)
    if c == "ground_strikes":
        v = v.get("count") if isinstance(v, dict) else None
    return "" if v is None else v


def write_runs_csv(path, results: dict, table: list, seed: int, names: list):
    cols = (["index", "seed", "status", "outcome", "verdict"] + list(names) + GEOMETRY_COLUMNS + METRIC_COLUMNS
            + ["open_miss_m", "closed_minus_open_m", "fly_wall_s", "attempts", "reason"])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i, vals in enumerate(table):
            r = results.get(i, {})
            rep = (r.get("attempts") or [{}])[-1]
            geo = r.get("geometry") or {}
            row = [i, seed, r.get("status", "pending"), r.get("outcome") or "", r.get("verdict") or ""]
            row += [vals[n] for n in names] + ["" if geo.get(c) is None else geo[c] for c in GEOMETRY_COLUMNS]
            row += [_metric(r, c) for c in METRIC_COLUMNS]
            row += _pair_columns(r)
            row += ["" if rep.get("wall_s") is None else f"{rep['wall_s']:.2f}", len(r.get("attempts") or []),
                    (r.get("reason") or "").replace("\n", " ")]
            w.writerow(row)


def write_outputs(spec, out_dir, table, wall_s=None, interrupted=False, workers=None, scheduler=None) -> dict:
    out = Path(out_dir)
    results = load_results(out, spec.runs)
    names = list(spec.dispersions)
    write_runs_csv(out / "runs.csv", results, table, spec.seed, names)
    summ = summarize(results, spec.runs, spec.miss_threshold_m, values=table)
    summ.update({"campaign": spec.name, "spec": str(spec.path), "seed": spec.seed, "campaign_wall_s": wall_s,
                 "interrupted": interrupted, "workers": workers, "scheduler": scheduler})
    try:
        summ["figures"] = make_figures(spec, out, results, table)
    except Exception as exc:          # figures must not lose the summary
        summ["figures_error"] = f"{type(exc).__name__}: {exc}"
    write_json(out / "summary.json", summ)
    return summ


# ------------------------------------------------------------------------------------------ progress
class Progress:
    """``[#####.....] 12/50 runs  3 failed  2 refused  ETA 4m10s  p95 miss 6.3 m  closed<=open 8/9`` on stderr
    (refused and closed<=open only when there are any).

    On a terminal the line is redrawn in place (carriage return); otherwise one line per update.
    The ETA is (runs still to fly) x (mean wall time between this session's finishes)."""

    def __init__(self, total, stream=None, enabled=True, threshold_m=None, width=30):
        self.total, self.width = total, width
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.done = self.failed = self.refused = self.resumed = 0
        self.pairs = self.closed_le_open = 0
        self.miss = []
        self.t0 = time.monotonic()
        self.fresh = 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = ""

    def add(self, res, resumed=False):
        self.done += 1
        if resumed:
            self.resumed += 1
        else:
            self.fresh += 1
        status = res.get("status")
        if status == "refused":
            self.refused += 1
        elif status != "ok":
            self.failed += 1
        if is_completed(res):
            self.miss.append(float(res["miss_m"]))
            if is_completed(res.get("open")):
                self.pairs += 1
                self.closed_le_open += int(res["miss_m"] <= res["open"]["miss_m"])

    def line(self) -> str:
        n = int(self.width * self.done / self.total) if self.total else self.width
        bar = "#" * n + "." * (self.width - n)
        el = time.monotonic() - self.t0
        left = self.total - self.done
        if left == 0:
            eta = "done"
        elif self.fresh:
            eta = "ETA " + _dur(el / self.fresh * left)
        else:
            eta = "ETA ?"
        p95 = f"p95 miss {np.percentile(self.miss, 95):.1f} m" if self.miss else "p95 miss -"
        extra = f"  ({self.resumed} resumed)" if self.resumed else ""
        refused = f"  {self.refused} refused" if self.refused else ""
        pairs = f"  closed<=open {self.closed_le_open}/{self.pairs}" if self.pairs else ""
        return (f"[{bar}] {self.done}/{self.total} runs  {self.failed} failed{refused}  {eta}  {p95}{pairs}  "
                f"elapsed {_dur(el)}{extra}")

    def show(self):
        if not self.enabled:
            return
        s = self.line()
        if self.tty:
            self.stream.write("\r" + s.ljust(len(self._last)))
        else:
            self.stream.write(s + "\n")
        self._last = s
        self.stream.flush()

    def finish(self):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _dur(s):
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


# ------------------------------------------------------------------------------------------ table
def _f(v, fmt="{:.2f}"):
    return "-" if num(v) is None else fmt.format(v)


def format_table(summ: dict) -> str:
    """The summary as a small text table (what `towcable campaign` prints at the end)."""
    c, m, p = summ["counts"], summ["miss_m"], summ["closed_vs_open"]
    cl, air, rp, v = summ["clearance"], summ["airspeed"], summ["replans"], summ["verdicts"]
    rows = [("draws", f"{summ['runs']}: {c['ok']} ok, {c['failed']} failed, {c['refused']} refused, "
                      f"{c['invalid']} invalid, {c['pending']} pending"),
            ("completed", f"{summ['completed']}/{summ['feasible']} feasible ({_f(summ['completed_pct'], '{:.0f}')} %)"),
            ("verdicts", f"{v['met']} met, {v['not_met']} not met of {v['with_verdict']} with a verdict"
             + "".join(f"; {g['count']}x {g['example']}" for g in v["groups"][:3] if g["cause"] != "met")),
            ("miss [m]", f"p50 {_f(m['median'])}  p95 {_f(m['p95'])}  max {_f(m['max'])}  (n {m['n']})")]
    if p["n_pairs"]:
        rows.append(("closed - open", f"closed <= open in {p['closed_le_open']}/{p['n_pairs']} "
                     f"({100 * p['fraction_closed_le_open']:.0f} %); worst excess {_f(p['worst_excess_m'])} m "
                     f"(run {p['worst_run']}); {p['n_worse_by_more_than_1m']} worse by > 1 m; open p50 "
                     f"{_f(p['open_miss_m']['median'])} p95 {_f(p['open_miss_m']['p95'])}"))
    for part in ("tip", "joint", "aircraft"):
        q = cl[part]
        rows.append((f"least {part} clearance", f"{_f(q['min_m'])} m (run {q['run']}); below limit "
                     f"{len(q['runs_below_limit'])}, below ground {len(q['runs_below_ground'])}"))
    gs = summ.get("ground_strikes") or {}
    if gs.get("flights_logged"):
        rows.append(("ground strikes", f"{len(gs['runs'])} of {gs['flights_logged']} flights (payload "
                     f"{len(gs['runs_payload'])}, cable {len(gs['runs_cable'])}, outside the exemption radius "
                     f"{len(gs['runs_outside_exemption'])}); fastest {_f(gs['fastest_mps'], '{:.1f}')} m/s "
                     f"(run {gs['fastest_run']})"))
    rows.append(("airspeed [m/s]", f"least {_f(air['min_mps'], '{:.1f}')} (run {air['min_run']}), greatest "
                 f"{_f(air['max_mps'], '{:.1f}')} (run {air['max_run']}); below min {len(air['runs_below_min'])}, "
                 f"above max {len(air['runs_above_max'])}"))
    rows.append(("replans", f"{rp['accepted']}/{rp['attempted']} accepted; none accepted in "
                 f"{len(rp['runs_none_accepted'])} flights"))
    for g in summ["refused"]["causes"]:
        rows.append((f"refused x{g['count']}", f"{g['example']} (runs {', '.join(map(str, g['runs'][:8]))}"
                     f"{', ...' if len(g['runs']) > 8 else ''})"))
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k.ljust(w)}  {val}" for k, val in rows)
