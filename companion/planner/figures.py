"""Figures of a plan in the manner of the paper's Figs 3-5 (collocated points vs propagated solution)
and a terrain map.  matplotlib, Agg backend.  Paper frame: x North, y East, z up [m]."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .result import collocation_points, control_at, nodes_of  # noqa: E402


def _snapshots(n_times, T, k=9):
    return np.linspace(0.0, T, k)


def _cable_plane(ax, planner, plan, prop, i, j, xlabel, ylabel, title):
    model = planner.model
    tc, Xc, _ = collocation_points(plan)
    Pc = nodes_of(model, Xc)
    ax.plot(Pc[:, i, 0], Pc[:, j, 0], "b.", ms=3, label="aircraft (collocated)")
    ax.plot(Pc[:, i, -1], Pc[:, j, -1], "r.", ms=3, label="tip (collocated)")
    if prop is not None:
        Pp = nodes_of(model, prop["zeta"])
        ax.plot(Pp[:, i, 0], Pp[:, j, 0], "b-", lw=0.8, label="aircraft (propagated)")
        ax.plot(Pp[:, i, -1], Pp[:, j, -1], "r-", lw=0.8, label="tip (propagated)")
        for ts in _snapshots(len(prop["t"]), plan.T):
            m = int(np.argmin(np.abs(prop["t"] - ts)))
            ax.plot(Pp[m, i, :], Pp[m, j, :], "k-", lw=0.7, alpha=0.6)
    for ts in _snapshots(len(tc), plan.T):
        m = int(np.argmin(np.abs(tc - ts)))
        ax.plot(Pc[m, i, :], Pc[m, j, :], "ko:", ms=2.5, lw=0.8, alpha=0.8)
    tg = planner.scenario.target.position_m
    ax.plot(tg[i], tg[j], "g*", ms=12, label="target")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def cable_xz(path, planner, plan, prop):
    fig, ax = plt.subplots(figsize=(9, 4.5))
    _cable_plane(ax, planner, plan, prop, 0, 2, "x (North) [m]", "z (up) [m]",
                 "Cable configuration in the x-z plane (cf. paper Fig. 3): dotted collocated, solid propagated")
    # terrain profile under the tip path
    tc, Xc, _ = collocation_points(plan)
    Pc = nodes_of(planner.model, Xc)
    h = planner.terrain.height(Pc[:, 0, -1], Pc[:, 1, -1])
    ax.plot(Pc[:, 0, -1], h, color="saddlebrown", lw=1.2, label="terrain under the tip")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def cable_yz(path, planner, plan, prop):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    _cable_plane(ax, planner, plan, prop, 1, 2, "y (East) [m]", "z (up) [m]",
                 "Cable configuration in the y-z plane (cf. paper Fig. 4)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def controls(path, planner, plan, prop):
    idx = planner.model.index
    tc, Xc, Uc = collocation_points(plan)
    tf = np.linspace(0, plan.T, 400)
    Uf = control_at(plan, tf)
    deg = 180 / np.pi
    fig, axs = plt.subplots(4, 2, figsize=(10, 9), sharex=True)
    cdefs = [("l1ddot [m/s²]", 0, 1), ("throttle η [-]", 1, 1), ("α̇ [deg/s]", 2, deg), ("μ̇ [deg/s]", 3, deg)]
    for a, (lab, c, s) in zip(axs[:, 0], cdefs):
        a.plot(tc, Uc[:, c] * s, "k.", ms=4, label="collocated")
        a.plot(tf, Uf[:, c] * s, "b-", lw=0.9, label="as propagated (quadratic)")
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    sdefs = [("α [deg]", "alpha", deg), ("μ [deg]", "mu", deg), ("V [m/s]", "V", 1), ("l1 [m]", "l1", 1)]
    for a, (lab, key, s) in zip(axs[:, 1], sdefs):
        a.plot(tc, Xc[:, idx[key]] * s, "k.", ms=4, label="collocated")
        if prop is not None:
            a.plot(prop["t"], prop["zeta"][:, idx[key]] * s, "b-", lw=0.9, label="propagated")
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    axs[0, 0].legend(fontsize=7)
    axs[0, 1].legend(fontsize=7)
    axs[-1, 0].set_xlabel("t [s]")
    axs[-1, 1].set_xlabel("t [s]")
    fig.suptitle("Aircraft and reel control (cf. paper Fig. 5): dots collocated, lines propagated")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def terrain_map(path, planner, plan, prop):
    g = planner.terrain.grid
    sc = planner.scenario
    fig, ax = plt.subplots(figsize=(7, 8))
    Y, X = np.meshgrid(g.y_m, g.x_m)
    cs = ax.contourf(Y, X, g.h_m, levels=20, cmap="terrain")
    fig.colorbar(cs, ax=ax, label="terrain height [m]")
    tc, Xc, _ = collocation_points(plan)
    Pc = nodes_of(planner.model, Xc)
    ax.plot(Pc[:, 1, 0], Pc[:, 0, 0], "b.-", ms=3, lw=0.8, label="aircraft")
    ax.plot(Pc[:, 1, -1], Pc[:, 0, -1], "r.-", ms=3, lw=0.8, label="cable tip")
    for j in range(1, planner.model.n):
        ax.plot(Pc[:, 1, j], Pc[:, 0, j], "m:", lw=0.8, label="cable joint" if j == 1 else None)
    tg = sc.target.position_m
    ax.plot(tg[1], tg[0], "g*", ms=14, label="target")
    th = np.linspace(0, 2 * np.pi, 100)
    R = sc.target.exemption_radius_m
    ax.plot(tg[1] + R * np.sin(th), tg[0] + R * np.cos(th), "g--", lw=0.8, label="exemption radius")
    ax.set_xlabel("y (East) [m]")
    ax.set_ylabel("x (North) [m]")
    ax.set_aspect("equal")
    ax.set_title("Terrain with tip and aircraft paths")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_all(outdir, planner, plan, prop):
    cable_xz(outdir / "cable_xz.png", planner, plan, prop)
    cable_yz(outdir / "cable_yz.png", planner, plan, prop)
    controls(outdir / "controls.png", planner, plan, prop)
    terrain_map(outdir / "terrain.png", planner, plan, prop)
