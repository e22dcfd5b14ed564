"""What a delivery plan achieves on the model: the figures of merit of plan.json, the propagated checks,
and the files plan.json and trajectory.csv.  Paper frame (x North, y East, z up) [m]; times [s] from the
plan's start.

Figures of merit (``metrics``):
  dwell       tip speed (max, mean) [m/s], horizontal distance from the target (max, rms) [m], tip height
              above the ground under the target (min, max) [m], time within target.dwell_radius_m [s]
              (the longest unbroken stretch), all over the whole dwell from dense samples of the lap;
  establish   time to establish = the entry's duration, from the plan's start to the join [s];
  limits      least airspeed against aircraft.speed_min_mps and the 1 g stall speed at the orbit's height,
              the least ratio airspeed / stall speed at the lift flown (√(CL_max/CL)), greatest |bank|,
              load factor, α (and its margin to the stall), peak tension, throttle and winch ranges — over
              the collocation points of every segment and over the propagated entry and exit;
  checks      the lap propagated once (scipy DOP853 of ζ̇ = f(ζ, u(t)) with the lap's controls) against its
              own start (tip and aircraft, [m]); the entry propagated to the join against the lap's state
              there; the exit propagated against its collocation; the open-loop drift over the whole dwell;
              in calm air the lap's tip radius and speed against the steady orbit at the lap's mean speed,
              radius, height and line (steady.py, an independent formulation) and against the pendulum
              estimate.
"""
from __future__ import annotations

import csv
import json
import math

import numpy as np

from ..planner.result import _clean, min_clearance
from .envelope import load_factor_max, series
from .steady import SteadyOrbitSolver, pendulum_estimate

__all__ = ["metrics", "write_plan_json", "write_trajectory_csv", "lap_closure", "dwell_metrics",
           "rendezvous_tip_speed"]


def rendezvous_tip_speed(model, scenario, zeta_f):
    """Mode 'pass': the tip's speed [m/s] at the rendezvous state ``zeta_f`` against the scenario's
    target.tip_speed_max_mps (reported only; the rendezvous OCP does not constrain it)."""
    v = float(np.linalg.norm(np.asarray(model.node_velocities(zeta_f))[:, -1]))
    lim = scenario.target.tip_speed_max_mps
    return {"tip_speed_at_rendezvous_mps": v, "tip_speed_limit_mps": lim, "within_tip_speed_limit": v <= lim}


def _tip(model, Z):
    return np.array([np.asarray(model.tip(z)).ravel() for z in Z])


def _xyz(model, z):
    ix = model.index
    return np.array([z[ix["x"]], z[ix["y"]], z[ix["z"]]])


def lap_closure(model, lap, laps=1):
    """(tip, aircraft) distance [m] between the lap's start and its state propagated ``laps`` laps."""
    z = lap.X[0].copy()
    for _ in range(laps):
        z = lap.propagate(model, zeta0=z, samples_per_interval=2)[2][-1]
    return (float(np.linalg.norm(_tip(model, [z])[0] - _tip(model, [lap.X[0]])[0])),
            float(np.linalg.norm(_xyz(model, z) - _xyz(model, lap.X[0]))))


def dwell_metrics(plan, z_ground, samples_per_lap=400):
    """Tip over the whole dwell (module docstring)."""
    model, tg = plan.model, plan.scenario.target
    t = plan.t_join + np.linspace(0.0, plan.laps * plan.lap.T, plan.laps * samples_per_lap + 1)
    Z = plan.state_at(t)
    tip = _tip(model, Z)
    vt = np.array([np.linalg.norm(np.asarray(model.node_velocities(z))[:, -1]) for z in Z])
    d = np.hypot(tip[:, 0] - tg.position_m[0], tip[:, 1] - tg.position_m[1])
    h = tip[:, 2] - z_ground
    inside = d <= tg.dwell_radius_m
    dt = t[1] - t[0]
    run = best = 0
    for k in inside:
        run = run + 1 if k else 0
        best = max(best, run)
    return {"laps": plan.laps, "period_s": plan.lap.T, "duration_s": plan.laps * plan.lap.T,
            "tip_speed_max_mps": float(vt.max()), "tip_speed_mean_mps": float(vt.mean()),
            "tip_speed_limit_mps": tg.tip_speed_max_mps, "within_tip_speed_limit": bool(vt.max() <= tg.tip_speed_max_mps),
            "tip_distance_max_m": float(d.max()), "tip_distance_rms_m": float(np.sqrt(np.mean(d ** 2))),
            "tip_centre_offset_m": float(np.hypot(tip[:, 0].mean() - tg.position_m[0], tip[:, 1].mean() - tg.position_m[1])),
            "tip_height_min_m": float(h.min()), "tip_height_max_m": float(h.max()),
            "tip_height_command_m": tg.tip_height_m, "dwell_radius_m": tg.dwell_radius_m,
            "time_within_dwell_radius_s": float(inside.sum() * dt),
            "longest_time_within_dwell_radius_s": float(max(best - 1, 0) * dt)}


def _limits(model, sc, X, U):
    s = series(model, sc, X, U)
    ac = sc.aircraft
    return {"airspeed_min_mps": float(s["airspeed"].min()), "airspeed_max_mps": float(s["airspeed"].max()),
            "stall_ratio_min": float(s["stall_ratio"].min()), "bank_max_deg": float(np.abs(s["bank_deg"]).max()),
            "load_factor_max": float(s["load_factor"].max()), "load_factor_min": float(s["load_factor"].min()),
            "alpha_max_deg": float(s["alpha_deg"].max()), "alpha_margin_to_stall_deg": float(ac.alpha_stall_deg - s["alpha_deg"].max()),
            "tension_max_N": float(s["tension_N"].max()), "tension_min_N": float(s["tension_N"].min()),
            "eta_min": float(s["eta"].min()), "eta_max": float(s["eta"].max()),
            "tip_speed_max_mps": float(s["tip_speed"].max())}


def _limit_values(sc, z_orbit):
    from towcable.isa import density_fn
    ac = sc.aircraft
    rho = float(density_fn(sc.atmosphere)(z_orbit))
    cl_max = ac.cl_alpha_per_rad * math.radians(ac.alpha_stall_deg)
    return {"speed_min_mps": ac.speed_min_mps, "speed_max_mps": ac.speed_max_mps,
            "stall_speed_1g_at_orbit_height_mps": math.sqrt(2 * ac.mass_kg * 9.80665 / (rho * ac.wing_area_m2 * cl_max)),
            "bank_max_deg": ac.mu_max_deg, "load_factor_max": load_factor_max(sc), "alpha_max_deg": ac.alpha_max_deg,
            "alpha_stall_deg": ac.alpha_stall_deg, "winch_rate_max_mps": sc.winch.rate_max_mps,
            "winch_accel_max_mps2": sc.winch.accel_max_mps2}


def _winch(model, X, U):
    ix = model.index
    return {"l1_min_m": float(X[:, ix["l1"]].min()), "l1_max_m": float(X[:, ix["l1"]].max()),
            "l1dot_max_abs_mps": float(np.abs(X[:, ix["l1dot"]]).max()),
            "l1ddot_max_abs_mps2": float(np.abs(U[:, 0]).max())}


def _leg_doc(leg):
    return {"success": leg.success, "status": leg.status, "iterations": leg.iterations, "duration_s": leg.T,
            "nodes": leg.N, "solve_time_s": leg.solve_time_s, "solve_cpu_s": leg.solve_cpu_s, "cost": leg.cost,
            "cost_parts": leg.cost_parts, "max_constraint_violation_scaled": leg.max_violation,
            "worst_violations": leg.violations}


def _propagated(plan):
    """Entry and exit propagated with their controls: (metrics, {segment: (t, Z, U)})."""
    model = plan.model
    out, traj = {}, {}
    for leg, t0 in ((plan.entry, 0.0), (plan.exit, plan.t_exit)):
        ts, zs, zn, _ = leg.propagate(model)
        traj[leg.name] = (t0 + ts, zs, leg.controls(ts))
        col = leg.X[-1]
        out[f"{leg.name}_end_error_tip_m"] = float(np.linalg.norm(_tip(model, [zn[-1]])[0] - _tip(model, [col])[0]))
        out[f"{leg.name}_end_error_aircraft_m"] = float(np.linalg.norm(_xyz(model, zn[-1]) - _xyz(model, col)))
    return out, traj


def _steady_check(plan):
    """Calm air: the lap against the steady orbit at its mean V, R, z, l1 and the pendulum estimate."""
    model, lap = plan.model, plan.lap
    if any(plan.scenario.wind.velocity_mps):
        return None
    ix = model.index
    _, X, _ = lap.collocation()
    cx, cy = X[:-1, ix["x"]].mean(), X[:-1, ix["y"]].mean()
    R = float(np.mean(np.hypot(X[:-1, ix["x"]] - cx, X[:-1, ix["y"]] - cy)))
    V, z, l1 = (float(X[:-1, ix[k]].mean()) for k in ("V", "z", "l1"))
    o = SteadyOrbitSolver(model).solve(V, R, z, l1, plan.direction, (cx, cy))
    tip = _tip(model, X[:-1])
    L = l1 + sum(model.lower_lengths)
    pr, pv = pendulum_estimate(R, V, L)
    vt = series(model, plan.scenario, X[:-1], lap.collocation()[2][:-1])["tip_speed"]
    return {"aircraft_radius_m": R, "speed_mps": V, "line_m": L,
            "lap_tip_radius_m": float(np.mean(np.hypot(tip[:, 0] - cx, tip[:, 1] - cy))),
            "lap_tip_speed_mps": float(vt.mean()),
            "steady_tip_radius_m": o.tip_radius_m, "steady_tip_speed_mps": o.tip_speed_mps,
            "pendulum_tip_radius_m": pr, "pendulum_tip_speed_mps": pv}


def metrics(plan, terrain, propagate=True):
    """The numbers of plan.json (module docstring) and the propagated entry/exit trajectories."""
    model, sc = plan.model, plan.scenario
    tgt = sc.target.position_m
    z_ground = float(terrain.height(np.array(tgt[0]), np.array(tgt[1])))
    t, X, U, seg = plan.collocation()
    doc = {"mode": "deliver", "success": plan.success, "model_links": model.n, "direction": plan.direction,
           "t_join_s": plan.t_join, "t_exit_s": plan.t_exit, "t_end_s": plan.t_end,
           "time_to_establish_s": plan.t_join, "join_phase_laps": plan.join_phase,
           "legs": {leg.name: _leg_doc(leg) for leg in (plan.entry, plan.lap, plan.exit)},
           "dwell": dwell_metrics(plan, z_ground),
           "limits": {"allowed": _limit_values(sc, float(np.mean(plan.lap.X[:, model.index["z"]])))},
           "winch": _winch(model, X, U)}
    for g in ("entry", "dwell", "exit"):
        doc["limits"][g] = _limits(model, sc, X[seg == g], U[seg == g])
    doc["limits"]["all"] = _limits(model, sc, X, U)
    doc["min_clearance_m"] = {g: min_clearance(model, terrain.height, sc, X[seg == g],
                                               target=tgt if g == "dwell" else [1e7, 1e7, 0.0])
                              for g in ("entry", "dwell", "exit")}
    traj = None
    if propagate:
        checks, traj = _propagated(plan)
        tip_c, ac_c = lap_closure(model, plan.lap)
        checks.update(lap_closure_tip_m=tip_c, lap_closure_aircraft_m=ac_c)
        drift = lap_closure(model, plan.lap, plan.laps)
        checks.update(dwell_open_loop_drift_tip_m=drift[0], dwell_open_loop_drift_aircraft_m=drift[1])
        for g, (_, Zp, Up) in traj.items():
            doc["limits"][f"{g}_propagated"] = _limits(model, sc, Zp, Up)
        doc["checks"] = checks
    doc["steady_orbit_check"] = _steady_check(plan)
    return doc, traj


def write_plan_json(path, plan, doc, extra=None):
    out = {"scenario": plan.scenario.name, "target_m": list(plan.scenario.target.position_m)}
    out.update(extra or {})
    out.update(doc)
    with open(path, "w") as fh:
        json.dump(_clean(out), fh, indent=2)
    return out


def write_trajectory_csv(path, plan):
    """Rows at every collocation point of the plan (entry, each lap of the dwell, exit) in time order."""
    model, sc = plan.model, plan.scenario
    t, X, U, seg = plan.collocation()
    s = series(model, sc, X, U)
    n = model.n
    nn = []
    for j in range(n + 1):
        lab = "aircraft" if j == 0 else ("tip" if j == n else f"joint{j}")
        nn += [f"{lab}_x_m", f"{lab}_y_m", f"{lab}_z_m"]
    head = (["time_s", "segment"] + list(model.state_names) + list(model.control_names) + nn
            + [f"tension{j + 1}_N" for j in range(n)] + ["airspeed_mps", "load_factor", "tip_speed_mps"])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for k in range(len(t)):
            P = np.asarray(model.nodes(X[k])).T.ravel()
            T = np.asarray(model.tensions(X[k], U[k])).ravel()
            vals = np.concatenate([X[k], U[k], P, T, [s["airspeed"][k], s["load_factor"][k], s["tip_speed"][k]]])
            w.writerow([f"{t[k]:.6f}", seg[k]] + [f"{v:.9g}" for v in vals])
