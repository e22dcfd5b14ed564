"""A campaign's results: ``runs.csv``, ``summary.json``, figures, and the live progress bar.

``DIR/runs.csv``      one row per run: index, seed (the campaign's; a run is reproduced by seed and index),
                      status (ok | failed | invalid | pending), every dispersion value (column = its name),
                      miss_m, miss_t_s, tip_speed_mps, min_clearance_{tip,joint,aircraft}_m,
                      max_tension_N, replan_count, solve_time_median_s, solve_time_p99_s, setpoint_rate_hz,
                      fly_wall_s (wall time of the flight), attempts, reason.
``DIR/summary.json``  miss distance statistics over the completed (ok) runs: n, mean, std, min, median, p95
                      (numpy linear-interpolation percentile), max [m]; success = completed with
                      miss_m <= miss_threshold_m, and success_rate = successes / all runs of the spec
                      (a failed, invalid or still pending run counts as a miss); counts per status; the
                      worst runs (largest miss first, then the failed ones with their reason); least
                      clearances and largest tension over the completed runs; wall times.
``DIR/figures/``      miss_hist_cdf.png (histogram and empirical CDF with median, p95 and the threshold),
                      miss_vs_<variable>.png for every dispersed variable but constants and seeds (one figure each, plus
                      miss_vs_all.png with all panels), tip_paths.png (every run's true tip path near the
                      target on the terrain contours, plan view x North up, y East right, and the height
                      of the tip above the target against horizontal distance).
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

__all__ = ["write_json", "miss_statistics", "summarize", "write_runs_csv", "write_outputs", "Progress",
           "load_results", "make_figures"]

METRIC_COLUMNS = ["miss_m", "miss_t_s", "tip_speed_mps", "min_clearance_tip_m", "min_clearance_joint_m",
                  "min_clearance_aircraft_m", "max_tension_N", "replan_count", "solve_time_median_s",
                  "solve_time_p99_s", "setpoint_rate_hz"]


def write_json(path, obj):
    """Atomically (temporary file + rename): a reader never sees half a result."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(_clean(obj), fh, indent=1)
        fh.write("\n")
    tmp.replace(path)


def _num(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def miss_statistics(misses) -> dict:
    x = np.asarray([m for m in misses if _num(m) is not None], float)
    if x.size == 0:
        return {"n": 0, "mean": None, "std": None, "min": None, "median": None, "p95": None, "max": None}
    return {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
            "min": float(x.min()), "median": float(np.median(x)), "p95": float(np.percentile(x, 95)),
            "max": float(x.max())}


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


def summarize(results: dict, n_runs: int, threshold_m: float, values=None, worst_n=5) -> dict:
    """summary.json's content from {index: result}."""
    ok = {i: r for i, r in results.items() if r.get("status") == "ok" and _num(r.get("miss_m")) is not None}
    counts = {s: sum(1 for r in results.values() if r.get("status") == s) for s in ("ok", "failed", "invalid")}
    counts["pending"] = n_runs - len(results)
    succ = [i for i, r in ok.items() if r["miss_m"] <= threshold_m]
    worst = sorted(ok, key=lambda i: -ok[i]["miss_m"])[:worst_n]
    failed = sorted(i for i, r in results.items() if r.get("status") in ("failed", "invalid"))

    def row(i):
        r = results[i]
        d = {"index": i, "status": r.get("status"), "miss_m": r.get("miss_m"), "reason": r.get("reason")}
        if values is not None:
            d["values"] = values[i]
        return d

    def extreme(key, fn):
        xs = [_num(r.get(key)) for r in ok.values()]
        xs = [x for x in xs if x is not None]
        return fn(xs) if xs else None

    walls = [_num(r.get("wall_s")) for r in results.values()]
    walls = [w for w in walls if w is not None and w > 0]
    return {
        "runs": n_runs, "counts": counts,
        "miss_threshold_m": threshold_m,
        "success_definition": "status ok (flight completed) and miss_m <= miss_threshold_m; "
                              "success_rate = successes / runs (failed, invalid and pending runs count as misses)",
        "success_count": len(succ), "success_rate": len(succ) / n_runs if n_runs else None,
        "miss_m": miss_statistics([r["miss_m"] for r in ok.values()]),
        "worst_runs": [row(i) for i in worst] + [row(i) for i in failed],
        "min_clearance_m": {p: extreme(f"min_clearance_{p}_m", min) for p in ("tip", "joint", "aircraft")},
        "max_tension_N": extreme("max_tension_N", max),
        "run_wall_s": {"mean": float(np.mean(walls)) if walls else None,
                       "max": float(np.max(walls)) if walls else None},
    }


def write_runs_csv(path, results: dict, table: list, seed: int, names: list):
    cols = ["index", "seed", "status"] + list(names) + METRIC_COLUMNS + ["fly_wall_s", "attempts", "reason"]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i, vals in enumerate(table):
            r = results.get(i, {})
            rep = (r.get("attempts") or [{}])[-1]
            row = [i, seed, r.get("status", "pending")] + [vals[n] for n in names]
            row += ["" if r.get(c) is None else r.get(c) for c in METRIC_COLUMNS]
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


# ------------------------------------------------------------------------------------------ figures
def make_figures(spec, out_dir, results, table) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir = Path(out_dir) / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    thr = spec.miss_threshold_m
    ok = sorted(i for i, r in results.items() if r.get("status") == "ok" and _num(r.get("miss_m")) is not None)
    miss = np.array([results[i]["miss_m"] for i in ok], float)
    files = []

    # histogram + CDF
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    if miss.size:
        a1.hist(miss, bins=max(5, min(30, int(np.sqrt(miss.size)) * 2)), color="tab:blue", edgecolor="k")
        xs = np.sort(miss)
        a2.step(np.r_[0.0, xs], np.r_[0.0, np.arange(1, xs.size + 1) / xs.size], where="post", color="tab:blue")
        for a in (a1, a2):
            a.axvline(thr, color="tab:red", ls="--", label=f"threshold {thr:g} m")
            a.axvline(np.median(miss), color="k", ls=":", label=f"median {np.median(miss):.1f} m")
            a.axvline(np.percentile(miss, 95), color="tab:orange", ls="-.", label=f"p95 {np.percentile(miss, 95):.1f} m")
        a2.legend(loc="lower right", fontsize=8)
    a1.set_xlabel("miss distance [m]"); a1.set_ylabel("runs")
    a2.set_xlabel("miss distance [m]"); a2.set_ylabel("fraction of completed runs")
    a2.set_ylim(0, 1.02)
    fig.suptitle(f"campaign {spec.name}: {miss.size} completed of {spec.runs} runs")
    fig.tight_layout()
    files.append(_save(fig, fig_dir / "miss_hist_cdf.png"))
    plt.close(fig)

    # miss vs each dispersed variable
    names = [n for n, d in spec.dispersions.items()          # (a random seed is no physical variable)
             if d.dist.kind != "constant" and not d.key.endswith("seed")]
    if names:
        ncol = min(3, len(names))
        nrow = math.ceil(len(names) / ncol)
        fig_all, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
        for k, n in enumerate(names):
            d = spec.dispersions[n]
            xs = [table[i][n] for i in ok]
            for ax in (axs[k // ncol][k % ncol],):
                _scatter(ax, xs, miss, n, d, thr)
            f1, a = plt.subplots(figsize=(5, 3.6))
            _scatter(a, xs, miss, n, d, thr)
            f1.tight_layout()
            files.append(_save(f1, fig_dir / f"miss_vs_{n}.png"))
            plt.close(f1)
        for k in range(len(names), nrow * ncol):
            axs[k // ncol][k % ncol].set_visible(False)
        fig_all.tight_layout()
        files.append(_save(fig_all, fig_dir / "miss_vs_all.png"))
        plt.close(fig_all)

    # tip paths near the target
    target = np.asarray(spec.base.target.position_m, float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 5))
    R = 150.0
    try:
        from towcable.terrain_io import read_asc
        g = read_asc(spec.base.terrain_path)
        sx = (g.x_m >= target[0] - R) & (g.x_m <= target[0] + R)
        sy = (g.y_m >= target[1] - R) & (g.y_m <= target[1] + R)
        if sx.sum() > 1 and sy.sum() > 1:
            cs = a1.contour(g.y_m[sy], g.x_m[sx], g.h_m[np.ix_(sx, sy)], levels=10, colors="0.6", linewidths=0.6)
            a1.clabel(cs, fontsize=6, fmt="%.0f")
    except Exception:
        pass
    cmap = plt.get_cmap("viridis")
    vmax = max(float(miss.max()) if miss.size else thr, thr)
    for i in ok:
        tp = results[i].get("tip_path")
        if not tp:
            continue
        a = np.asarray(tp, float)
        c = cmap(min(results[i]["miss_m"] / vmax, 1.0))
        a1.plot(a[:, 2], a[:, 1], color=c, lw=0.8)
        h = np.hypot(a[:, 1] - target[0], a[:, 2] - target[1])
        sgn = np.sign((a[:, 1] - target[0]) * 1.0 + 1e-12)
        a2.plot(sgn * h, a[:, 3] - target[2], color=c, lw=0.8)
    a1.plot(target[1], target[0], "r*", ms=12, label="target")
    a1.add_patch(plt.Circle((target[1], target[0]), thr, fill=False, color="tab:red", ls="--", label=f"{thr:g} m"))
    a1.set_xlim(target[1] - R, target[1] + R); a1.set_ylim(target[0] - R, target[0] + R)
    a1.set_aspect("equal"); a1.set_xlabel("y East [m]"); a1.set_ylabel("x North [m]")
    a1.legend(loc="upper right", fontsize=8); a1.set_title("true tip paths (plan view)")
    a2.axhline(0, color="tab:red", ls="--", lw=0.8); a2.plot(0, 0, "r*", ms=12)
    a2.set_xlim(-R, R)
    a2.set_ylim(-5.0, R)
    a2.set_xlabel("horizontal distance to target [m] (- before / + after in x)")
    a2.set_ylabel("tip height above target [m]"); a2.set_title("tip height near the target")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, vmax))
    fig.colorbar(sm, ax=[a1, a2], label="miss distance [m]", shrink=0.8)
    files.append(_save(fig, fig_dir / "tip_paths.png"))
    plt.close(fig)
    return files


def _scatter(ax, xs, miss, name, d, thr):
    if len(xs):
        ax.scatter(xs, miss, s=14, color="tab:blue")
    ax.axhline(thr, color="tab:red", ls="--", lw=0.8)
    ax.set_xlabel(f"{name} ({d.how} {d.param})", fontsize=8)
    ax.set_ylabel("miss [m]")


def _save(fig, path):
    fig.savefig(path, dpi=90)
    return str(path)


# ------------------------------------------------------------------------------------------ progress
class Progress:
    """``[#####.....] 12/50 runs  3 failed  ETA 4m10s  p95 miss 6.3 m`` on stderr.

    On a terminal the line is redrawn in place (carriage return); otherwise one line per update.
    The ETA is (runs still to fly) x (mean wall time between this session's finishes)."""

    def __init__(self, total, stream=None, enabled=True, threshold_m=None, width=30):
        self.total, self.width = total, width
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.done = self.failed = self.resumed = 0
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
        if res.get("status") != "ok":
            self.failed += 1
        elif _num(res.get("miss_m")) is not None:
            self.miss.append(float(res["miss_m"]))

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
        return (f"[{bar}] {self.done}/{self.total} runs  {self.failed} failed  {eta}  {p95}  "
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
