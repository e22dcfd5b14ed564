"""Figures of a flown rendezvous, planned vs flown (``towcable fly``).

Inputs in the flight folder: ``sim/truth.csv`` and ``sim/truth_nodes.csv`` (the sim's truth, NED),
``companion/plans.npz`` (accepted plans on sim time, eq-28 states) and ``companion/flown.npz``
(estimates and setpoints); the scenario's terrain grid.  Plots in the paper frame (x North,
y East, z up, metres):

  tip_path.png   map: terrain contours, true tip and aircraft paths, the first plan's and the last
                 plan's tip paths, the target and its exemption radius
  cable_xz.png   cable snapshots in x-z (true cable: every sim node; planned: the model's links of
                 the plan in force at that time), in the manner of the paper's Fig. 3
  cable_yz.png   the same in y-z (Fig. 4)
  controls.png   alpha, bank (mu planned / roll flown), throttle, reel rate: first plan, the
                 commands actually sent (every replan), and the truth (Fig. 5)
  deliver_orbit.png, deliver_tip.png   a delivery (target.mode "deliver"): companion/deliver/figures_flown.py
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .model import state_index
from .model.cable import node_positions_np
from .report import read_truth

__all__ = ["make_figures"]


def _plans(path):
    if not Path(path).is_file():
        return []
    P = np.load(path)
    ks = sorted({int(k.split("_")[1]) for k in P.files})
    return [(P[f"t_{k}"], P[f"Z_{k}"], P[f"U_{k}"]) for k in ks]


def _plan_nodes(Z, lower, ix):
    return [node_positions_np(z[[ix["x"], ix["y"], ix["z"]]], [z[ix["l1"]]] + list(lower), z[ix["theta"]], z[ix["phi"]])
            for z in Z]


def _truth_nodes(path):
    import csv
    if not Path(path).is_file():
        return {}
    out = {}
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        next(r, None)
        for row in r:
            if len(row) < 5:
                continue
            t = float(row[0])
            out.setdefault(t, []).append((float(row[2]), float(row[3]), -float(row[4])))
    return {t: np.array(v).T for t, v in out.items()}


class _Flight:
    """What the figures are drawn from: the flight folder's files and the scenario."""

    def __init__(self, flight_dir, scenario):
        d = self.dir = Path(flight_dir)
        self.scenario = scenario
        self.T = read_truth(d / "sim" / "truth.csv")
        self.plans = _plans(d / "companion" / "plans.npz")
        self.lower = scenario.initial.link_lengths_m[1:]
        self.ix = state_index(scenario.n_links)
        self.tgt = np.asarray(scenario.target.position_m, float)
        self.flown = np.load(d / "companion" / "flown.npz") if (d / "companion" / "flown.npz").is_file() else None
        T, plans = self.T, self.plans
        self.t_lo = plans[0][0][0] if plans else (T["t_s"][0] if T is not None else 0.0)
        self.t_hi = plans[-1][0][-1] + 8.0 if plans else (T["t_s"][-1] if T is not None else 1.0)


def _save(plt, fig, path, made):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    made.append(str(path))


def _tip_map(plt, F, made):
    """tip_path.png: the terrain map with the tip and aircraft paths, planned (first, last) and flown."""
    from towcable.terrain_io import read_asc
    T, plans, ix, tgt, sc = F.T, F.plans, F.ix, F.tgt, F.scenario
    g = read_asc(sc.terrain_path)
    fig, ax = plt.subplots(figsize=(8, 7))
    X, Y = np.meshgrid(np.asarray(g.y_m), np.asarray(g.x_m))
    cs = ax.contourf(X, Y, np.asarray(g.h_m), levels=20, cmap="terrain", alpha=0.7)
    fig.colorbar(cs, ax=ax, label="terrain height [m]")
    if T is not None:
        sel = (T["t_s"] >= F.t_lo - 5) & (T["t_s"] <= F.t_hi)
        ax.plot(T["tip_e_m"][sel], T["tip_n_m"][sel], "r-", lw=1.5, label="tip, flown (truth)")
        ax.plot(T["e_m"][sel], T["n_m"][sel], "k-", lw=1.0, label="aircraft, flown (truth)")
    for k, style, name in ((0, "r--", "tip, first plan"), (len(plans) - 1, "m:", "tip, last plan")):
        if plans and (k > 0 or len(plans) >= 1) and not (k > 0 and len(plans) == 1):
            nodes = _plan_nodes(plans[k][1], F.lower, ix)
            tip = np.array([nd[:, -1] for nd in nodes])
            ax.plot(tip[:, 1], tip[:, 0], style, lw=1.2, label=name)
            if k == 0:
                ax.plot(plans[0][1][:, ix["y"]], plans[0][1][:, ix["x"]], "k--", lw=0.8, label="aircraft, first plan")
    R = sc.target.exemption_radius_m
    th = np.linspace(0, 2 * math.pi, 100)
    ax.plot(tgt[1] + R * np.sin(th), tgt[0] + R * np.cos(th), "b-", lw=0.6, label=f"exemption radius {R:g} m")
    ax.plot(tgt[1], tgt[0], "b*", ms=12, label="target")
    ax.set_xlabel("y East [m]")
    ax.set_ylabel("x North [m]")
    ax.set_aspect("equal")
    ax.legend(loc="best", fontsize=7)
    ax.set_title("tip path: planned vs flown")
    _save(plt, fig, F.dir / "tip_path.png", made)


def _plan_in_force(plans, ts):
    active = None
    for (t, Z, U) in plans:
        if t[0] <= ts + 1e-9:
            active = (t, Z)
    return active


def _cable_snapshots(plt, F, snapshots_s, made):
    """cable_xz.png, cable_yz.png: the cable every ``snapshots_s``, flown (truth) and planned."""
    plans, tgt = F.plans, F.tgt
    TN = _truth_nodes(F.dir / "sim" / "truth_nodes.csv")
    tn_times = np.array(sorted(TN)) if TN else np.zeros(0)
    snaps = []
    if plans:
        snaps = list(np.arange(F.t_lo, min(F.t_hi, plans[-1][0][-1]) + 1e-6, snapshots_s)) + [plans[-1][0][-1]]
    for axes, (i, j, lab) in (("xz", (0, 2, "x North [m]")), ("yz", (1, 2, "y East [m]"))):
        fig, ax = plt.subplots(figsize=(9, 5))
        for s_k, ts in enumerate(snaps):
            if len(tn_times):
                nd = TN[tn_times[np.argmin(np.abs(tn_times - ts))]]
                ax.plot(nd[i], nd[j], "k-", lw=1.0, label="flown (truth)" if s_k == 0 else None)
                ax.plot(nd[i, -1], nd[j, -1], "ko", ms=3)
            active = _plan_in_force(plans, ts)
            if active is not None:
                t, Z = active
                nd = _plan_nodes([Z[int(np.argmin(np.abs(t - ts)))]], F.lower, F.ix)[0]
                ax.plot(nd[i], nd[j], "r--o", lw=1.0, ms=3, label="planned (model, plan in force)" if s_k == 0 else None)
        ax.plot(tgt[i], tgt[j], "b*", ms=12, label="target")
        ax.set_xlabel(lab)
        ax.set_ylabel("z up [m]")
        ax.legend(loc="best", fontsize=8)
        ax.set_title(f"cable snapshots every {snapshots_s:g} s ({axes})")
        _save(plt, fig, F.dir / f"cable_{axes}.png", made)


def _controls(plt, F, made):
    """controls.png: alpha, bank, throttle and reel rate, first plan vs sent vs flown."""
    T, plans, ix, flown = F.T, F.plans, F.ix, F.flown
    fig, axs = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    if plans:
        t, Z, U = plans[0]
        axs[0].plot(t, np.degrees(Z[:, ix["alpha"]]), "r--", label="first plan")
        axs[1].plot(t, np.degrees(Z[:, ix["mu"]]), "r--", label="first plan (mu)")
        axs[2].plot(t, U[:, 1], "r--", label="first plan")
        axs[3].plot(t, Z[:, ix["l1dot"]], "r--", label="first plan")
    if flown is not None and flown["setpoints"].size:
        S = flown["setpoints"]
        axs[1].plot(S[:, 0], np.degrees(S[:, 1]), "g-", lw=0.8, label="roll sent")
        axs[2].plot(S[:, 0], S[:, 4], "g-", lw=0.8, label="throttle sent")
        axs[3].plot(S[:, 0], S[:, 5], "g-", lw=0.8, label="reel rate sent")
    if T is not None:
        sel = (T["t_s"] >= F.t_lo - 2) & (T["t_s"] <= F.t_hi)
        axs[0].plot(T["t_s"][sel], np.degrees(T["alpha_rad"][sel]), "k-", lw=1, label="flown (truth)")
        axs[1].plot(T["t_s"][sel], np.degrees(T["roll_rad"][sel]), "k-", lw=1, label="roll flown")
        axs[2].plot(T["t_s"][sel], T["throttle"][sel], "k-", lw=1, label="flown")
        axs[3].plot(T["t_s"][sel], T["winch_rate_mps"][sel], "k-", lw=1, label="flown")
    for a, lab in zip(axs, ("alpha [deg]", "bank [deg]", "throttle eta [-]", "reel rate [m/s]")):
        a.set_ylabel(lab)
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=7)
    axs[-1].set_xlabel("sim time [s]")
    fig.suptitle("controls: planned vs sent vs flown")
    _save(plt, fig, F.dir / "controls.png", made)


def make_figures(flight_dir, scenario, snapshots_s=4.0):
    """The figures of a flight folder (module docstring); returns the files written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    F = _Flight(flight_dir, scenario)
    made = []
    _tip_map(plt, F, made)
    _cable_snapshots(plt, F, snapshots_s, made)
    _controls(plt, F, made)
    if scenario.target.mode == "deliver":
        from .deliver.figures_flown import delivery_figures
        delivery_figures(flight_dir, scenario, made)
    return made
