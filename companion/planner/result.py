"""What a solved plan means physically: interpolation as Hermite–Simpson implies, the propagated check
of §4 (integrate ζ̇ = f(ζ, u(t)) with the planned controls), terrain clearances, and the files
``plan.json`` and ``trajectory.csv``.

Interpolation on interval k (τ = (t − t_k)/h ∈ [0, 1]):
    state    the cubic Hermite polynomial through ζ_k, ζ_{k+1} with the collocation's slopes ζ̇_k, ζ̇_{k+1}
             (``node_slopes``: f(ζ, u), or g(ζ, u, q̈) of the implicit transcription where M is singular)
    control  the quadratic through u_k, u_m,k, u_{k+1} at τ = 0, ½, 1
Frames and units: paper frame (x North, y East, z up) [m]; times [s] from the plan's start.
"""
from __future__ import annotations

import csv
import json
import math

import numpy as np

from towcable.constants import G0


def _interval(plan, t):
    t = np.atleast_1d(np.asarray(t, float))
    N = plan.X.shape[0] - 1
    h = plan.T / N
    k = np.clip(np.floor(t / h).astype(int), 0, N - 1)
    tau = np.clip((t - k * h) / h, 0.0, 1.0)
    return k, tau, h


def control_at(plan, t):
    """u(t) (len(t) × nu): piecewise quadratic through node and midpoint controls."""
    k, tau, _ = _interval(plan, t)
    tau = tau[:, None]
    return (plan.U[k] * (2 * tau - 1) * (tau - 1) + plan.Um[k] * 4 * tau * (1 - tau)
            + plan.U[k + 1] * tau * (2 * tau - 1))


SLOPE_AGREE_TOL = 1e-6     # |f − g(ζ, u, q̈)| / (1 + |f|) below which a node's q̈ reproduces the explicit f


def node_slopes(model, plan):
    """ζ̇ at the nodes: the explicit f in the plan's wind (``plan.wind``, when the plan records one and the
    model has f_w), except at the nodes where a plan of the implicit transcription (its q̈ at the nodes,
    ``plan.Z``) does not reproduce it: there g(ζ, u, q̈) of the model (``qdd_to_zdot``), the slope the
    collocation itself used.  They differ where M of eq. (25) is singular (a link through θ_j = ±90°, its
    φ_j undefined): f = g(ζ, u, M⁻¹B) is unbounded there, g(ζ, u, q̈) is not."""
    w = getattr(plan, "wind", None)
    if w is not None and getattr(model, "f_w", None) is not None:
        wd = np.asarray(w, float)
        F = np.array([np.array(model.f_w(x, u, wd)).ravel() for x, u in zip(plan.X, plan.U)])
    else:
        F = np.array([np.array(model.f(x, u)).ravel() for x, u in zip(plan.X, plan.U)])
    Zq = getattr(plan, "Z", None)
    g = getattr(model, "qdd_to_zdot", None)
    if g is None or Zq is None or np.ndim(Zq) != 2 or Zq.shape[1] != g.size1_in(2):
        return F
    G = np.array([np.array(g(x, u, q)).ravel() for x, u, q in zip(plan.X, plan.U, Zq)])
    off = ~(np.abs(F - G) <= SLOPE_AGREE_TOL * (1.0 + np.abs(F))).all(axis=1)     # NaN/inf: off too
    F[off] = G[off]
    return F


def state_at(model, plan, t, F=None):
    """ζ(t): cubic Hermite through the nodes with the dynamics' slopes."""
    F = node_slopes(model, plan) if F is None else F
    k, tau, h = _interval(plan, t)
    tau = tau[:, None]
    h00 = 2 * tau ** 3 - 3 * tau ** 2 + 1
    h10 = tau ** 3 - 2 * tau ** 2 + tau
    h01 = -2 * tau ** 3 + 3 * tau ** 2
    h11 = tau ** 3 - tau ** 2
    return h00 * plan.X[k] + h10 * h * F[k] + h01 * plan.X[k + 1] + h11 * h * F[k + 1]


def interp_plan(planner, plan, t):
    """(ζ, u, z) at times t of ``plan``'s own clock — for shifting a warm start."""
    t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, plan.T)
    X = state_at(planner.model, plan, t)
    U = control_at(plan, t)
    k, tau, _ = _interval(plan, t)
    tau = tau[:, None]
    Z = (plan.Z[k] * (2 * tau - 1) * (tau - 1) + plan.Zm[k] * 4 * tau * (1 - tau)
         + plan.Z[k + 1] * tau * (2 * tau - 1)) if plan.Z.shape[1] else np.zeros((t.size, 0))
    return X, U, Z


def propagate(model, plan, zeta0=None, samples_per_interval=8, steps_per_sample=4):
    """Integrate ζ̇ = f(ζ, u(t)) over the plan with the planned (quadratic) controls: fixed-step RK4,
    ``steps_per_sample`` steps between samples (companion/model/simulate.py; h = T/N/32 by default,
    O(h⁴), far below the collocation error).  Returns times (0 and ``samples_per_interval`` points per
    interval, an even number so that the midpoints are among them), states, and the states at the
    collocation points (nodes, midpoints)."""
    N = plan.X.shape[0] - 1
    spi = 2 * max(1, (int(samples_per_interval) + 1) // 2)
    m = spi * int(steps_per_sample)              # steps per interval
    dt = plan.T / N / m
    t = dt * np.arange(N * m)
    Ua, Um, Ub = (control_at(plan, np.minimum(t + c * dt, plan.T)) for c in (0.0, 0.5, 1.0))
    z0 = np.array(plan.X[0] if zeta0 is None else zeta0, float)
    Z = model.simulator().integrate(z0, Ua, Um, Ub, dt)
    ts = dt * np.arange(N * m + 1)
    sample = slice(0, None, int(steps_per_sample))
    return ts[sample], Z[sample], Z[::m], Z[m // 2::m]


def nodes_of(model, Z):
    """Node positions (len × 3 × (n+1)) of states Z."""
    return np.array([np.array(model.nodes(z)) for z in Z])


def clearances(model, terrain_height, scenario, Z, target=None):
    """Per sample: clearance z − h(x, y) [m] of aircraft, joints and tip, and whether the sample counts
    (outside the exemption radius of the target, horizontally) for the joints and tip."""
    tgt = np.asarray(target if target is not None else scenario.target.position_m, float)
    P = nodes_of(model, Z)                          # len × 3 × (n+1)
    hgt = terrain_height(P[:, 0, :], P[:, 1, :])
    clr = P[:, 2, :] - hgt
    d = np.hypot(P[:, 0, :] - tgt[0], P[:, 1, :] - tgt[1])
    outside = d > scenario.target.exemption_radius_m
    return clr, outside


def min_clearance(model, terrain_height, scenario, Z, target=None):
    clr, outside = clearances(model, terrain_height, scenario, Z, target)
    n = clr.shape[1] - 1
    out = {"aircraft": float(clr[:, 0].min())}
    joint = [clr[outside[:, j], j] for j in range(1, n)]
    joint = np.concatenate(joint) if joint else np.array([])
    out["joint"] = float(joint.min()) if joint.size else None
    tip = clr[outside[:, n], n]
    out["tip"] = float(tip.min()) if tip.size else None
    return out


def collocation_points(plan):
    """Times, states and controls at the nodes and midpoints, in time order."""
    N = plan.X.shape[0] - 1
    t = np.empty(2 * N + 1)
    t[0::2], t[1::2] = plan.t, plan.tm
    X = np.empty((2 * N + 1, plan.X.shape[1]))
    X[0::2], X[1::2] = plan.X, plan.Xm
    U = np.empty((2 * N + 1, plan.U.shape[1]))
    U[0::2], U[1::2] = plan.U, plan.Um
    return t, X, U


def envelope(planner, plan):
    """The attitude envelope and terminal recovery of ocp.py: body pitch range [deg] over the collocation
    points after the fixed initial one (companion/setpoints.py's Euler decomposition), γ(t_f) [deg], and
    the aircraft's height above terrain at t_f minus the height its pull-out needs [m] (≥ 0 required)."""
    from companion.setpoints import euler_from_path
    ix, sc = planner.model.index, planner.scenario
    _, Xc, _ = collocation_points(plan)
    pitch = [math.degrees(euler_from_path(x[ix["gamma"]], x[ix["chi"]], x[ix["alpha"]], x[ix["mu"]])[1])
             for x in Xc[1:]]
    xf = plan.X[-1]
    V, gam = float(xf[ix["V"]]), float(xf[ix["gamma"]])
    agl = float(xf[ix["z"]]) - float(planner.terrain.height(xf[ix["x"]], xf[ix["y"]]))
    need = sc.aircraft.clearance_m + V ** 2 / (G0 * (sc.planner.pullup_load_factor - 1)) * (1 - math.cos(gam))
    return {"pitch_range_deg": [float(min(pitch)), float(max(pitch))], "gamma_final_deg": math.degrees(gam),
            "speed_final_mps": V, "height_above_terrain_final_m": agl, "recovery_margin_m": agl - need}


def evaluate(planner, plan, propagate_check=True):
    """The numbers of plan.json (besides timing and solver status) and the propagated trajectory."""
    model, sc = planner.model, planner.scenario
    target = np.asarray(sc.target.position_m, float)
    tip_f = np.array(model.tip(plan.X[-1])).ravel()
    out = {"tip_miss_m": float(np.linalg.norm(tip_f - target))}
    tc, Xc, _ = collocation_points(plan)
    out["min_clearance_m"] = min_clearance(model, planner.terrain.height, sc, Xc)
    out.update(envelope(planner, plan))
    prop = None
    if propagate_check:
        ts, zs, zn, zm = propagate(model, plan)
        Zp = np.empty_like(Xc)
        Zp[0::2], Zp[1::2] = zn, zm
        tip_c = np.array([np.array(model.tip(z)).ravel() for z in Xc])
        tip_p = np.array([np.array(model.tip(z)).ravel() for z in Zp])
        out["propagated_tip_miss_m"] = float(np.linalg.norm(tip_p[-1] - target))
        out["max_propagation_error_m"] = float(np.max(np.linalg.norm(tip_p - tip_c, axis=1)))
        out["min_clearance_propagated_m"] = min_clearance(model, planner.terrain.height, sc, zs)
        prop = {"t": ts, "zeta": zs}
    return out, prop


def _clean(v):
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_clean(x) for x in np.asarray(v, dtype=object).tolist()] if not isinstance(v, (list, tuple)) \
            else [_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


def equilibrium_dict(eq):
    keys = ("speed_mps", "altitude_m", "heading_deg", "alpha_deg", "eta", "mu_deg", "theta_deg", "phi_deg",
            "tension_N", "tip", "zeta", "u", "residual")
    return {k: _clean(getattr(eq, k)) for k in keys if hasattr(eq, k)}


def write_plan_json(path, planner, plan, metrics):
    doc = {
        "success": bool(plan.success),
        "status": plan.status,
        "scenario": planner.scenario.name,
        "cost": plan.cost,
        "cost_without_regulariser": plan.cost_without_regulariser,
        "throttle_regulariser": {"weight": planner.scenario.planner.throttle_weight,
                                 "value": plan.cost_parts.get("throttle"),
                                 "form": "w * integral (eta - eta_trim)^2 dt"},
        "tf_s": plan.T,
        "nodes": plan.nodes,
        "solver": plan.solver,
        "iterations": plan.iterations,
        "coarse_iterations": plan.coarse_iterations,
        "initial_guess": ("equilibrium flown straight, descending to the target height, solved on "
                          "20 intervals and interpolated" if plan.coarse_iterations else planner.guess),
        "build_time_s": planner.build_time_s,
        "solve_time_s": plan.solve_time_s,
        "solve_cpu_s": plan.solve_cpu_s,
        "model": planner.model_source,
        "terrain": planner.terrain.source,
        "target_m": list(planner.scenario.target.position_m),
        "exemption_radius_m": planner.scenario.target.exemption_radius_m,
        "max_constraint_violation_scaled": plan.max_violation,
        "worst_violations": plan.violations,
        "equilibrium": equilibrium_dict(planner.eq),
    }
    doc.update(metrics)
    with open(path, "w") as fh:
        json.dump(_clean(doc), fh, indent=2)
    return doc


def write_trajectory_csv(path, planner, plan):
    """Rows at the collocation points (nodes and midpoints) in time order."""
    model = planner.model
    t, X, U = collocation_points(plan)
    snames, cnames = list(model.state_names), list(model.control_names)
    n = model.n
    nnames = []
    for j in range(n + 1):
        lab = "aircraft" if j == 0 else ("tip" if j == n else f"joint{j}")
        nnames += [f"{lab}_x_m", f"{lab}_y_m", f"{lab}_z_m"]
    tnames = [f"tension{j + 1}_N" for j in range(n)]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s"] + snames + cnames + nnames + tnames)
        for ti, x, u in zip(t, X, U):
            P = np.array(model.nodes(x)).T.ravel()
            T = np.array(model.tensions(x, u)).ravel()
            w.writerow([f"{ti:.6f}"] + [f"{v:.9g}" for v in np.concatenate([x, u, P, T])])
