"""Figures of a plan in the manner of the paper's Figs 3-5 (collocated points vs propagated solution)
and a terrain map.  matplotlib, Agg backend.  Paper frame: x North, y East, z up [m]."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .result import collocation_points, control_at, nodes_of  # noqa: E402


def save_figure(fig, path, dpi=110):
    """Lay ``fig`` out, write it to ``path`` (PNG at ``dpi``) and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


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
    save_figure(fig, path)


def cable_yz(path, planner, plan, prop):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    _cable_plane(ax, planner, plan, prop, 1, 2, "y (East) [m]", "z (up) [m]",
                 "Cable configuration in the y-z plane (cf. paper Fig. 4)")
    save_figure(fig, path)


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
    save_figure(fig, path)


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
    save_figure(fig, path)


def write_all(outdir, planner, plan, prop):
    cable_xz(outdir / "cable_xz.png", planner, plan, prop)
    cable_yz(outdir / "cable_yz.png", planner, plan, prop)
    controls(outdir / "controls.png", planner, plan, prop)
    terrain_map(outdir / "terrain.png", planner, plan, prop)


# ---- delivery plans (companion/deliver): a DeliveryPlan, its terrain and the propagated entry/exit ----
_SEG_STYLE = {"entry": ("tab:blue", "entry"), "dwell": ("tab:green", "dwell"), "exit": ("tab:purple", "exit")}


def _delivery_samples(dplan, dt=0.5):
    t = np.arange(0.0, dplan.t_end, dt)
    X = dplan.state_at(t)
    P = nodes_of(dplan.model, X)
    seg = np.array([dplan.segment_at(x) for x in t])
    return t, X, P, seg


def delivery_paths(path, dplan, terrain, prop=None):
    """Aircraft and tip paths from above (terrain contours), whole plan and a close-up of the dwell."""
    sc = dplan.scenario
    t, X, P, seg = _delivery_samples(dplan)
    tg = sc.target.position_m
    fig, axs = plt.subplots(1, 2, figsize=(13, 6.2))
    g = terrain.grid
    Y, Xg = np.meshgrid(g.y_m, g.x_m)
    axs[0].contourf(Y, Xg, g.h_m, levels=15, cmap="terrain", alpha=0.6)
    th = np.linspace(0, 2 * np.pi, 200)
    for ax, zoom in zip(axs, (False, True)):
        for s, (c, lab) in _SEG_STYLE.items():
            m = seg == s
            ax.plot(P[m, 1, 0], P[m, 0, 0], "-", color=c, lw=1.0, label=f"aircraft, {lab}")
            ax.plot(P[m, 1, -1], P[m, 0, -1], "--", color=c, lw=1.0, label=f"tip, {lab}")
        if prop is not None:
            for name, (_, Zp, _) in prop.items():
                Pp = nodes_of(dplan.model, Zp[::4])
                ax.plot(Pp[:, 1, -1], Pp[:, 0, -1], "k:", lw=0.6, label=f"tip, {name} propagated")
        ax.plot(tg[1], tg[0], "r*", ms=12, label="target")
        R = sc.target.dwell_radius_m
        ax.plot(tg[1] + R * np.sin(th), tg[0] + R * np.cos(th), "r-", lw=0.8, label=f"dwell radius {R:g} m")
        ax.set_xlabel("y (East) [m]")
        ax.set_ylabel("x (North) [m]")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
    d = seg == "dwell"
    span = max(60.0, 1.1 * np.max(np.abs(P[d, :2, 0] - np.array(tg[:2]))))
    axs[1].set_xlim(tg[1] - span, tg[1] + span)
    axs[1].set_ylim(tg[0] - span, tg[0] + span)
    axs[0].set_title("Delivery from above: aircraft (solid) and tip (dashed)")
    axs[1].set_title("The dwell orbit, close up")
    axs[0].legend(fontsize=6, loc="best")
    save_figure(fig, path)


def delivery_tip(path, dplan, terrain):
    """Tip height above the ground under it and tip speed vs time, the dwell shaded, commanded values."""
    sc = dplan.scenario
    t, X, P, seg = _delivery_samples(dplan, dt=0.25)
    h = P[:, 2, -1] - terrain.height(P[:, 0, -1], P[:, 1, -1])
    vt = np.array([np.linalg.norm(np.asarray(dplan.model.node_velocities(x))[:, -1]) for x in X])
    d = np.hypot(P[:, 0, -1] - sc.target.position_m[0], P[:, 1, -1] - sc.target.position_m[1])
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for a, y, lab in zip(axs, (h, vt, d), ("tip height above ground [m]", "tip speed [m/s]",
                                             "tip distance from target [m]")):
        a.axvspan(dplan.t_join, dplan.t_exit, color="tab:green", alpha=0.12, label="dwell")
        a.plot(t, y, "k-", lw=0.9)
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    axs[0].axhline(sc.target.tip_height_m, color="r", ls="--", lw=0.8, label="commanded height")
    axs[0].set_yscale("symlog", linthresh=10.0)
    axs[1].axhline(sc.target.tip_speed_max_mps, color="r", ls="--", lw=0.8, label="tip speed limit")
    axs[2].axhline(sc.target.dwell_radius_m, color="r", ls="--", lw=0.8, label="dwell radius")
    axs[2].set_yscale("symlog", linthresh=20.0)
    for a, y in zip(axs, (h, vt, d)):
        a.set_ylim(bottom=min(0.0, float(y.min())))
        a.legend(fontsize=7, loc="upper right")
    axs[-1].set_xlabel("t [s]")
    fig.suptitle("Tip over the delivery: entry, dwell (shaded), exit")
    save_figure(fig, path)


def delivery_envelope(path, dplan, series_fn, load_factor_max):
    """Airspeed, bank, α, load factor and top-link tension vs time against the aircraft's limits;
    ``series_fn(model, scenario, X, U)`` is companion.deliver.envelope.series."""
    sc, ac = dplan.scenario, dplan.scenario.aircraft
    t, X, _, _ = _delivery_samples(dplan, dt=0.25)
    s = series_fn(dplan.model, sc, X, dplan.control_at(t))
    rows = [("airspeed [m/s]", s["airspeed"], (ac.speed_min_mps, ac.speed_max_mps)),
            ("bank μ [deg]", s["bank_deg"], (-ac.mu_max_deg, ac.mu_max_deg)),
            ("α [deg]", s["alpha_deg"], (ac.alpha_max_deg, ac.alpha_stall_deg)),
            ("load factor [-]", s["load_factor"], (None, load_factor_max)),
            ("tension, top link [N]", s["tension_N"], (None, None))]
    fig, axs = plt.subplots(len(rows), 1, figsize=(9, 10), sharex=True)
    for a, (lab, y, lims) in zip(axs, rows):
        a.axvspan(dplan.t_join, dplan.t_exit, color="tab:green", alpha=0.12)
        a.plot(t, y, "k-", lw=0.9)
        for v in lims:
            if v is not None:
                a.axhline(v, color="r", ls="--", lw=0.8)
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle("Aircraft envelope over the delivery (limits dashed; α: limit and stall)")
    save_figure(fig, path)
