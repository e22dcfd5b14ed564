"""A flown delivery judged from the sim's truth (report.json ``delivery``; companion/verdict.py uses it).

Inputs: truth.csv's columns (companion/report.py ``read_truth``; NED, converted here to the paper
frame x N, y E, z up [m]), the scenario, and the companion's ``delivery`` record (the plan's timeline
on sim time: t_join_s, t_exit_s; companion/deliver/fly.py).  Figures, all from the truth:

    dwell            over the planned dwell [t_join_s, t_exit_s]: tip speed max / mean, horizontal
                     distance of the tip from the target max / mean / rms, the scatter (the tip's
                     horizontal positions about their own mean: rms radius; the mean's offset from
                     the target), tip height above the ground min / max / mean [m]
    over_target_s    the longest continuous time the tip is within ``dwell_radius_m`` of the target,
                     no faster than ``tip_speed_max_mps`` and above the ground — the dwell achieved;
                     ``within_radius_s`` the total time within the radius (any speed)
    t_established_s  sim time the tip first is within ``exemption_radius_m`` of the target, no faster
                     than tip_speed_max_mps and no higher than 2·tip_height_m + 5 m above the ground;
                     ``time_to_establish_s`` that less the start of GUIDED
    margins          (limit − worst) of bank [deg], load factor, α [deg] (against alpha_stall −
                     stall_margin) and airspeed [m/s] (worst − speed_min) over GUIDED; the load factor
                     is the lift over the weight, L = ½ρV²S·CL_α·α (the truth logs α and airspeed, not
                     n), ρ of the ISA at the aircraft's altitude
    peak_tension_N   over GUIDED
"""
from __future__ import annotations

import math

import numpy as np

from towcable.isa import density

__all__ = ["delivery_metrics", "runs"]

G = 9.80665


def runs(mask, t):
    """(longest, total) duration [s] of the True runs of ``mask`` over sample times t."""
    if len(t) < 2 or not np.any(mask):
        return 0.0, 0.0
    dt = np.diff(t, append=t[-1])
    best = cur = 0.0
    for m, d in zip(mask, dt):
        cur = cur + d if m else 0.0
        best = max(best, cur)
    return float(best), float(np.sum(dt[mask]))


def _tip(T):
    p = np.vstack([T["tip_n_m"], T["tip_e_m"], -T["tip_d_m"]]).T
    v = np.linalg.norm(np.vstack([T["tip_vn_mps"], T["tip_ve_mps"], T["tip_vd_mps"]]).T, axis=1)
    return p, v


def _dwell(T, sel, tgt, p, v):
    if not sel.any():
        return None
    d = np.hypot(p[sel, 0] - tgt[0], p[sel, 1] - tgt[1])
    xy = p[sel, :2]
    mean = xy.mean(axis=0)
    agl = T["tip_agl_m"][sel]
    return {"t0_s": float(T["t_s"][sel][0]), "t1_s": float(T["t_s"][sel][-1]),
            "tip_speed_max_mps": float(v[sel].max()), "tip_speed_mean_mps": float(v[sel].mean()),
            "tip_distance_max_m": float(d.max()), "tip_distance_mean_m": float(d.mean()),
            "tip_distance_rms_m": float(np.sqrt(np.mean(d ** 2))),
            "scatter_rms_m": float(np.sqrt(np.mean(np.sum((xy - mean) ** 2, axis=1)))),
            "scatter_centre_offset_m": float(math.hypot(mean[0] - tgt[0], mean[1] - tgt[1])),
            "tip_agl_min_m": float(agl.min()), "tip_agl_max_m": float(agl.max()), "tip_agl_mean_m": float(agl.mean())}


def _margins(T, scenario, gsel):
    ac = scenario.aircraft
    if not gsel.any():
        return None
    V, a = T["airspeed_mps"][gsel], T["alpha_rad"][gsel]
    rho = np.array([density(max(0.0, -h)) for h in T["d_m"][gsel]])
    n = 0.5 * rho * V ** 2 * ac.wing_area_m2 * ac.cl_alpha_per_rad * a / (ac.mass_kg * G)
    bank = float(np.degrees(np.max(np.abs(T["roll_rad"][gsel]))))
    amax = float(np.degrees(np.max(a)))
    out = {"bank_max_deg": bank, "bank_margin_deg": ac.mu_max_deg - bank,
           "load_factor_max": float(np.max(n)), "alpha_max_deg": amax,
           "alpha_margin_deg": ac.alpha_stall_deg - ac.stall_margin_deg - amax,
           "airspeed_min_mps": float(np.min(V)), "airspeed_margin_mps": float(np.min(V)) - ac.speed_min_mps}
    if getattr(ac, "load_factor_max", None):
        out["load_factor_margin"] = ac.load_factor_max - out["load_factor_max"]
    return out


def delivery_metrics(T, scenario, delivery, guided=(None, None)):
    """The figures of the module docstring (a dict); ``guided`` (t0, t1) of GUIDED [s] (None: all)."""
    tg = scenario.target
    tgt = np.asarray(tg.position_m, float)
    t = T["t_s"]
    p, v = _tip(T)
    g0 = -math.inf if guided[0] is None else guided[0]
    g1 = math.inf if guided[1] is None else guided[1]
    gsel = (t >= g0) & (t <= g1)
    d = np.hypot(p[:, 0] - tgt[0], p[:, 1] - tgt[1])
    agl = T["tip_agl_m"]
    out = {"tip_speed_max_mps_limit": tg.tip_speed_max_mps, "dwell_radius_m": tg.dwell_radius_m,
           "dwell_s_required": tg.dwell_s, "tip_height_m": tg.tip_height_m}
    dw = None
    if delivery and delivery.get("t_join_s") is not None:
        dsel = gsel & (t >= delivery["t_join_s"]) & (t <= delivery["t_exit_s"])
        dw = _dwell(T, dsel, tgt, p, v)
    out["dwell"] = dw
    good = gsel & (d <= tg.dwell_radius_m) & (v <= tg.tip_speed_max_mps) & (agl > 0.0)
    out["over_target_s"], _ = runs(good, t)
    _, out["within_radius_s"] = runs(gsel & (d <= tg.dwell_radius_m), t)
    est = gsel & (d <= tg.exemption_radius_m) & (v <= tg.tip_speed_max_mps) & (agl <= 2 * tg.tip_height_m + 5.0)
    out["t_established_s"] = float(t[est][0]) if est.any() else None
    out["time_to_establish_s"] = (out["t_established_s"] - guided[0]
                                  if out["t_established_s"] is not None and guided[0] is not None else None)
    out["margins"] = _margins(T, scenario, gsel)
    out["peak_tension_N"] = float(np.nanmax(T["tension_N"][gsel])) if gsel.any() else None
    return out
