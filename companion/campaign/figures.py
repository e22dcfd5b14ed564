"""A campaign's figures, ``DIR/figures/`` (matplotlib, Agg), over the completed (closed-loop) flights:

  miss_hist_cdf.png         histogram and empirical CDF of the miss with median, p95 and the threshold
  miss_vs_<variable>.png    miss against every dispersed variable but constants and seeds (one figure each,
                            plus miss_vs_all.png with all panels)
  tip_paths.png             every run's true tip path near its target: plan view (x North up, y East right;
                            on the terrain contours when all runs share one target, else relative to each
                            run's own target) and the tip's height above the target against horizontal distance
  miss_vs_heading_offset.png  closed- and open-loop miss (log scale) against the run's start heading offset
                            from the bearing start -> target (its geometry, whatever was dispersed), refused
                            draws marked on the bottom edge
  closed_vs_open.png        closed- against open-loop miss of every draw that completed both (with
                            compare_open_loop), the line closed = open and closed = open + 1 m
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .summary import is_completed

__all__ = ["make_figures"]

TIP_MAP_HALF_WIDTH_M = 150.0


def make_figures(spec, out_dir, results, table) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir = Path(out_dir) / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    ok = sorted(i for i, r in results.items() if is_completed(r))
    miss = np.array([results[i]["miss_m"] for i in ok], float)
    files = [_hist_cdf(plt, spec, fig_dir, miss)]
    files += _miss_vs_variables(plt, spec, fig_dir, ok, miss, table)
    files.append(_tip_paths(plt, spec, fig_dir, results, ok, miss))
    files.append(_miss_vs_heading(plt, spec, fig_dir, results))
    if spec.fly.compare_open_loop:
        files.append(_closed_vs_open(plt, spec, fig_dir, results))
    return files


def _hist_cdf(plt, spec, fig_dir, miss):
    thr = spec.miss_threshold_m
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
    return _save(plt, fig, fig_dir / "miss_hist_cdf.png")


def _miss_vs_variables(plt, spec, fig_dir, ok, miss, table):
    thr = spec.miss_threshold_m
    names = [n for n, d in spec.dispersions.items()          # (a random seed is no physical variable)
             if d.dist.kind != "constant" and not d.key.endswith("seed")]
    if not names:
        return []
    files = []
    ncol = min(3, len(names))
    nrow = math.ceil(len(names) / ncol)
    fig_all, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
    for k, n in enumerate(names):
        d = spec.dispersions[n]
        xs = [table[i][n] for i in ok]
        _scatter(axs[k // ncol][k % ncol], xs, miss, n, d, thr)
        f1, a = plt.subplots(figsize=(5, 3.6))
        _scatter(a, xs, miss, n, d, thr)
        f1.tight_layout()
        files.append(_save(plt, f1, fig_dir / f"miss_vs_{n}.png"))
    for k in range(len(names), nrow * ncol):
        axs[k // ncol][k % ncol].set_visible(False)
    fig_all.tight_layout()
    files.append(_save(plt, fig_all, fig_dir / "miss_vs_all.png"))
    return files


def _run_target(spec, r):
    t = r.get("target")
    return np.asarray(t if t else spec.base.target.position_m, float)


def _tip_paths(plt, spec, fig_dir, results, ok, miss):
    thr, R = spec.miss_threshold_m, TIP_MAP_HALF_WIDTH_M
    targets = {tuple(_run_target(spec, results[i])) for i in ok} or {tuple(spec.base.target.position_m)}
    shared = len(targets) == 1
    center = np.asarray(next(iter(targets)), float) if shared else np.zeros(3)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 5))
    if shared:
        _terrain_contours(a1, spec, center, R)
    cmap = plt.get_cmap("viridis")
    vmax = max(float(miss.max()) if miss.size else thr, thr)
    for i in ok:
        tp = results[i].get("tip_path")
        if not tp:
            continue
        a = np.asarray(tp, float)
        tgt = _run_target(spec, results[i])
        off = tgt if not shared else np.zeros(3)
        c = cmap(min(results[i]["miss_m"] / vmax, 1.0))
        a1.plot(a[:, 2] - off[1], a[:, 1] - off[0], color=c, lw=0.8)
        h = np.hypot(a[:, 1] - tgt[0], a[:, 2] - tgt[1])
        a2.plot(np.sign(a[:, 1] - tgt[0] + 1e-12) * h, a[:, 3] - tgt[2], color=c, lw=0.8)
    a1.plot(center[1], center[0], "r*", ms=12, label="target")
    a1.add_patch(plt.Circle((center[1], center[0]), thr, fill=False, color="tab:red", ls="--", label=f"{thr:g} m"))
    a1.set_xlim(center[1] - R, center[1] + R); a1.set_ylim(center[0] - R, center[0] + R)
    a1.set_aspect("equal")
    rel = "" if shared else " from the run's target"
    a1.set_xlabel(f"y East{rel} [m]"); a1.set_ylabel(f"x North{rel} [m]")
    a1.legend(loc="upper right", fontsize=8); a1.set_title("true tip paths (plan view)")
    a2.axhline(0, color="tab:red", ls="--", lw=0.8); a2.plot(0, 0, "r*", ms=12)
    a2.set_xlim(-R, R)
    a2.set_ylim(-5.0, R)
    a2.set_xlabel("horizontal distance to target [m] (- before / + after in x)")
    a2.set_ylabel("tip height above target [m]"); a2.set_title("tip height near the target")
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, vmax))
    fig.colorbar(sm, ax=[a1, a2], label="miss distance [m]", shrink=0.8)
    return _save(plt, fig, fig_dir / "tip_paths.png")


def _terrain_contours(ax, spec, target, R):
    try:
        from towcable.terrain_io import read_asc
        g = read_asc(spec.base.terrain_path)
        sx = (g.x_m >= target[0] - R) & (g.x_m <= target[0] + R)
        sy = (g.y_m >= target[1] - R) & (g.y_m <= target[1] + R)
        if sx.sum() > 1 and sy.sum() > 1:
            cs = ax.contour(g.y_m[sy], g.x_m[sx], g.h_m[np.ix_(sx, sy)], levels=10, colors="0.6", linewidths=0.6)
            ax.clabel(cs, fontsize=6, fmt="%.0f")
    except Exception:
        pass


def _heading(r):
    g = r.get("geometry")
    v = g.get("heading_offset_deg") if isinstance(g, dict) else None
    return float(v) if isinstance(v, (int, float)) else None


def _miss_vs_heading(plt, spec, fig_dir, results):
    fig, ax = plt.subplots(figsize=(6.5, 4))
    closed = [(_heading(r), r["miss_m"]) for r in results.values() if is_completed(r) and _heading(r) is not None]
    opened = [(_heading(r), r["open"]["miss_m"]) for r in results.values()
              if is_completed(r.get("open")) and _heading(r) is not None]
    refused = [_heading(r) for r in results.values() if r.get("status") == "refused" and _heading(r) is not None]
    if closed:
        ax.scatter(*zip(*closed), s=16, color="tab:blue", label="closed loop")
    if opened:
        ax.scatter(*zip(*opened), s=16, facecolors="none", edgecolors="tab:orange", label="open loop")
    if refused:          # on the bottom edge: a refused draw has no miss
        ax.scatter(refused, [0.03] * len(refused), marker="x", color="tab:red", label="refused",
                   transform=ax.get_xaxis_transform(), clip_on=False)
    ax.axhline(spec.miss_threshold_m, color="tab:red", ls="--", lw=0.8)
    if closed or opened:
        ax.set_yscale("log")           # misses from decimetres (a rendezvous) to kilometres (no plan)
    ax.set_xlabel("start heading offset from the bearing start -> target [deg]")
    ax.set_ylabel("miss [m]")
    if closed or opened or refused:
        ax.legend(fontsize=8)
    ax.set_title(f"campaign {spec.name}: miss vs heading offset")
    fig.tight_layout()
    return _save(plt, fig, fig_dir / "miss_vs_heading_offset.png")


def _closed_vs_open(plt, spec, fig_dir, results):
    pairs = np.array([(r["open"]["miss_m"], r["miss_m"]) for r in results.values()
                      if is_completed(r) and is_completed(r.get("open"))], float).reshape(-1, 2)
    fig, ax = plt.subplots(figsize=(5, 5))
    top = max(float(pairs.max()) * 1.05 if pairs.size else 1.0, 1.0)
    ax.plot([0, top], [0, top], "k-", lw=0.8, label="closed = open")
    ax.plot([0, top], [1, top + 1], "k:", lw=0.8, label="closed = open + 1 m")
    if pairs.size:
        worse = pairs[:, 1] > pairs[:, 0]
        ax.scatter(pairs[~worse, 0], pairs[~worse, 1], s=16, color="tab:green", label="closed <= open")
        ax.scatter(pairs[worse, 0], pairs[worse, 1], s=16, color="tab:red", label="closed > open")
    ax.set_xlim(0, top); ax.set_ylim(0, top); ax.set_aspect("equal")
    ax.set_xlabel("open-loop miss [m]"); ax.set_ylabel("closed-loop miss [m]")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"{len(pairs)} draws flown both ways")
    fig.tight_layout()
    return _save(plt, fig, fig_dir / "closed_vs_open.png")


def _scatter(ax, xs, miss, name, d, thr):
    if len(xs):
        ax.scatter(xs, miss, s=14, color="tab:blue")
    ax.axhline(thr, color="tab:red", ls="--", lw=0.8)
    ax.set_xlabel(f"{name} ({d.how} {d.param})", fontsize=8)
    ax.set_ylabel("miss [m]")


def _save(plt, fig, path):
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return str(path)
