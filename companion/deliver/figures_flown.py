"""Figures of a flown delivery, from the sim's truth (``towcable fly`` in deliver mode):

    deliver_orbit.png    aircraft and tip paths from above over GUIDED (the dwell drawn bold), the
                         target and the dwell radius; a close-up of the tip around the target
    deliver_tip.png      tip height above the ground, tip speed and tip distance from the target vs
                         sim time, the planned dwell shaded, the scenario's limits drawn
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..report import read_truth

__all__ = ["delivery_figures"]


def _save(fig, path):
    from ..planner.figures import save_figure      # matplotlib (Agg) loaded only when figures are drawn
    save_figure(fig, path)


def _window(T, comp):
    t = T["t_s"]
    g0 = comp.get("guided_t0_s") if comp else None
    g1 = comp.get("guided_t1_s") if comp else None
    sel = (t >= (g0 if g0 is not None else -np.inf)) & (t <= (g1 if g1 is not None else np.inf))
    dl = (comp or {}).get("delivery") or {}
    dw = (t >= dl.get("t_join_s", np.inf)) & (t <= dl.get("t_exit_s", -np.inf))
    return sel, dw & sel, dl


def _orbit(plt, T, sel, dw, tg, path):
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5.5))
    tx, ty = tg.position_m[0], tg.position_m[1]
    circle = np.linspace(0, 2 * np.pi, 200)
    for a in (ax, bx):
        a.plot(T["e_m"][sel], T["n_m"][sel], color="tab:blue", lw=0.8, label="aircraft")
        a.plot(T["tip_e_m"][sel], T["tip_n_m"][sel], color="tab:orange", lw=0.8, label="tip")
        a.plot(T["tip_e_m"][dw], T["tip_n_m"][dw], color="tab:red", lw=1.8, label="tip, planned dwell")
        a.plot(ty + tg.dwell_radius_m * np.sin(circle), tx + tg.dwell_radius_m * np.cos(circle), "k--", lw=0.8,
               label=f"dwell radius {tg.dwell_radius_m:g} m")
        a.plot([ty], [tx], "k+", ms=12)
        a.set_xlabel("East [m]")
        a.set_ylabel("North [m]")
        a.set_aspect("equal", adjustable="datalim")
    r = 4 * tg.dwell_radius_m + 40.0
    bx.set_xlim(ty - r, ty + r)
    bx.set_ylim(tx - r, tx + r)
    ax.set_title("from above, GUIDED")
    bx.set_title("tip around the target")
    ax.legend(fontsize=8, loc="best")
    _save(fig, path)


def _tip(plt, T, sel, dl, tg, path):
    t = T["t_s"][sel]
    v = np.linalg.norm(np.vstack([T["tip_vn_mps"], T["tip_ve_mps"], T["tip_vd_mps"]]).T, axis=1)[sel]
    d = np.hypot(T["tip_n_m"] - tg.position_m[0], T["tip_e_m"] - tg.position_m[1])[sel]
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for a, y, lim, lab in ((axs[0], T["tip_agl_m"][sel], tg.tip_height_m, "tip above ground [m]"),
                           (axs[1], v, tg.tip_speed_max_mps, "tip speed [m/s]"),
                           (axs[2], d, tg.dwell_radius_m, "tip from target [m]")):
        a.plot(t, y, lw=0.9)
        a.axhline(lim, color="k", ls="--", lw=0.8)
        if "t_join_s" in dl:
            a.axvspan(dl["t_join_s"], dl["t_exit_s"], color="tab:green", alpha=0.15)
        a.set_ylabel(lab)
    axs[0].set_ylim(-2, max(40.0, 4 * tg.tip_height_m))
    axs[2].set_ylim(0, max(150.0, 10 * tg.dwell_radius_m))
    axs[1].set_ylim(0, 60)
    axs[2].set_xlabel("sim time [s] (shaded: the planned dwell)")
    _save(fig, path)


def delivery_figures(flight_dir, scenario, made):
    """Write the figures of the module docstring into ``flight_dir``; append their paths to ``made``."""
    from ..planner.figures import plt
    d = Path(flight_dir)
    T = read_truth(d / "sim" / "truth.csv")
    if T is None:
        return made
    cj = d / "companion" / "companion.json"
    comp = json.loads(cj.read_text()) if cj.is_file() else {}
    sel, dw, dl = _window(T, comp)
    _orbit(plt, T, sel, dw, scenario.target, d / "deliver_orbit.png")
    _tip(plt, T, sel, dl, scenario.target, d / "deliver_tip.png")
    made += [str(d / "deliver_orbit.png"), str(d / "deliver_tip.png")]
    return made
