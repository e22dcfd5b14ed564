"""The verdict of a flight, from the sim's truth (truth.csv, events.csv) and the companion's record.

A flight **meets** its target when it flew to its end (not aborted), the true tip's closest approach
is within ``target.tolerance_m`` and no limit below was broken.  A delivery (``target.mode =
"deliver"``) is judged by its dwell instead of the closest approach (kinds tip_speed and dwell).  Every broken limit is a violation
``{kind, t_s, value, limit, where, text}`` (``where`` = [x N, y E] [m] or None; ``t_s`` the sim time of
the worst sample).  The kinds and their thresholds, all here:

| kind                 | broken when (over the whole truth log unless said)                         | source |
|----------------------|-----------------------------------------------------------------------------|--------|
| miss                 | closest approach of the true tip > ``target.tolerance_m`` (flown flights)   | truth tip_n/e/d_m |
| ground_strike        | any ground strike of the payload or a cable node, anywhere, at any speed   | events.csv ground_strike (else tip/cable_contact_N > 0) |
| clearance_tip        | tip_agl_m < ``target.terrain_tolerance_m`` with the tip farther than ``target.exemption_radius_m`` (horizontally) from the target | truth tip_agl_m |
| clearance_joint      | joint_agl_m < ``target.terrain_tolerance_m``, the joint outside that radius | truth joint_agl_m |
| clearance_aircraft   | aircraft_agl_m < ``aircraft.clearance_m`` (no exemption)                   | truth aircraft_agl_m |
| airspeed_low / _high | airspeed_mps < ``aircraft.speed_min_mps`` / > ``aircraft.speed_max_mps``    | truth airspeed_mps |
| bank                 | \\|roll_rad\\| > ``aircraft.mu_max_deg`` while the companion flies (GUIDED rows): the vehicle's own LOITER banks by its own limits | truth roll_rad, mode |
| load_factor          | load_factor > ``aircraft.load_factor_max`` (only if truth.csv has a ``load_factor`` column and the aircraft a limit) | truth load_factor |
| tip_speed            | deliver: the true tip faster than ``target.tip_speed_max_mps`` over the planned dwell | report ``delivery`` (companion/deliver/flown.py) |
| dwell                | deliver: the tip within ``target.dwell_radius_m``, no faster than the limit and above the ground for less than ``target.dwell_s`` in one stretch (``over_target_s``), or no planned dwell | report ``delivery`` |
| load_factor (deliver) | the lift over the weight from the truth's α and airspeed above ``aircraft.load_factor_max`` | report ``delivery`` margins |
| replans              | closed loop flown to its end, replans attempted and none accepted           | companion.json |
| companion            | each excursion the companion recorded itself (companion.json ``excursions``) | companion.json |
| aborted              | the flight did not fly to its end (its reason)                              | fly / companion |

Consecutive samples over a limit count once per kind: the worst sample, with ``first_t_s`` and
``duration_s`` (time over the limit, summed).  The one-line ``summary`` starts with ``met:`` only
when met; otherwise it lists the violations, worst first (aborted, ground strike, aircraft
clearance, airspeed, load factor, tip/joint clearance, bank, miss, replans, companion), at most
``SUMMARY_MAX`` of them and "+N more".
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

__all__ = ["judge", "read_events", "KINDS", "SUMMARY_MAX"]

# severity order of the kinds (the summary lists the worst first)
KINDS = ("aborted", "ground_strike", "clearance_aircraft", "airspeed_low", "airspeed_high", "load_factor",
         "clearance_tip", "clearance_joint", "bank", "tip_speed", "dwell", "miss", "replans", "companion")
SUMMARY_MAX = 3


def read_events(path):
    """events.csv -> list of dicts (numbers as float), [] for a header only, None when absent."""
    path = Path(path)
    if not path.is_file():
        return None
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v) if v not in ("", None) else None
                except (TypeError, ValueError):
                    row[k] = v
            out.append(row)
    return out


def _v(kind, t, value, limit, where, text, **more):
    return {"kind": kind, "t_s": t, "value": value, "limit": limit,
            "where": None if where is None else [float(where[0]), float(where[1])], "text": text, **more}


def _over(T, bad, values, kind, limit, fmt, where_cols=("n_m", "e_m"), low=False):
    """One violation for the rows ``bad`` (boolean): the worst one (least ``values`` if ``low``, else
    greatest), its text ``fmt`` formatted with value, limit, x, y, t."""
    if not bad.any():
        return []
    t = T["t_s"]
    score = np.where(bad, -values if low else values, -np.inf)
    i = int(np.argmax(score))
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if len(t) > 1 else 0.0))
    x, y, value = float(T[where_cols[0]][i]), float(T[where_cols[1]][i]), float(values[i])
    return [_v(kind, float(t[i]), value, limit, (x, y), fmt.format(value=value, limit=limit, x=x, y=y, t=t[i]),
               first_t_s=float(t[np.argmax(bad)]), duration_s=float(dt[bad].sum()))]


def _strikes(events, T):
    if events is not None:
        out = []
        for e in events:
            if e.get("event") != "ground_strike":
                continue
            what = "payload" if e.get("what") == "payload" else f"cable node {int(e.get('node') or 0)}"
            x, y, sp = e.get("n_m"), e.get("e_m"), e.get("speed_mps")
            out.append(_v("ground_strike", e.get("t_s"), sp, None, (x, y), f"{what} struck the ground at "
                          f"({x:.1f}, {y:.1f}) m, {sp:.1f} m/s", what=e.get("what"), force_N=e.get("force_N")))
        return out
    out = []
    for col, what in (("tip_contact_N", "payload"), ("cable_contact_N", "cable")):
        if col in T:
            bad = np.nan_to_num(T[col]) > 0
            cols = ("tip_n_m", "tip_e_m") if what == "payload" else ("n_m", "e_m")
            out += _over(T, bad, np.nan_to_num(T[col]), "ground_strike", None,
                         what + " touched the ground at ({x:.1f}, {y:.1f}) m, {value:.0f} N", cols)
    return out


def _clearances(T, scenario):
    tg, ac = scenario.target, scenario.aircraft
    xt, yt = tg.position_m[0], tg.position_m[1]
    out = []
    for part, col, cols, need, exempt in (
            ("tip", "tip_agl_m", ("tip_n_m", "tip_e_m"), tg.terrain_tolerance_m, True),
            ("joint", "joint_agl_m", ("joint_n_m", "joint_e_m"), tg.terrain_tolerance_m, True),
            ("aircraft", "aircraft_agl_m", ("n_m", "e_m"), ac.clearance_m, False)):
        if col not in T or cols[0] not in T:
            continue
        h = T[col]
        bad = np.nan_to_num(h, nan=np.inf) < need
        if exempt:
            bad &= np.hypot(T[cols[0]] - xt, T[cols[1]] - yt) > tg.exemption_radius_m
        where = f" outside {tg.exemption_radius_m:g} m of the target" if exempt else ""
        out += _over(T, bad, h, f"clearance_{part}", need,
                     part + " {value:.1f} m above the terrain at ({x:.1f}, {y:.1f}) m, t={t:.1f} s" + where
                     + " (needs {limit:g} m)", cols, low=True)
    return out


def _air(T, scenario):
    ac = scenario.aircraft
    out = []
    if "airspeed_mps" in T:
        a = T["airspeed_mps"]
        out += _over(T, np.nan_to_num(a, nan=np.inf) < ac.speed_min_mps, a, "airspeed_low", ac.speed_min_mps,
                     "airspeed {value:.1f} m/s below the minimum {limit:g} m/s at t={t:.1f} s", low=True)
        out += _over(T, np.nan_to_num(a, nan=-np.inf) > ac.speed_max_mps, a, "airspeed_high", ac.speed_max_mps,
                     "airspeed {value:.1f} m/s above the maximum {limit:g} m/s at t={t:.1f} s")
    n_max = getattr(ac, "load_factor_max", None)
    if "load_factor" in T and n_max is not None:
        n = T["load_factor"]
        out += _over(T, np.nan_to_num(n, nan=-np.inf) > n_max, n, "load_factor", n_max,
                     "load factor {value:.2f} above the limit {limit:g} at t={t:.1f} s")
    if "roll_rad" in T and "mode" in T:
        guided = np.array([m == "GUIDED" for m in T["mode"]])
        bank = np.degrees(np.abs(T["roll_rad"]))
        out += _over(T, guided & (bank > ac.mu_max_deg), bank, "bank", ac.mu_max_deg,
                     "bank {value:.1f} deg beyond the limit {limit:g} deg at t={t:.1f} s")
    return out


def _companion(comp, skip_replans):
    """The replans rule (not for open loop or an aborted flight) and the companion's own excursions."""
    out = []
    if comp is None:
        return out
    acc, att = comp.get("replan_count"), comp.get("replans_attempted")
    if not skip_replans and att and not acc:
        out.append(_v("replans", None, 0, None, None, f"0 of {att} replans accepted",
                      rejected=comp.get("replans_rejected")))
    for e in comp.get("excursions") or []:
        if isinstance(e, dict):
            text = e.get("text") or f"{e.get('kind', 'excursion')} {e.get('value')} (limit {e.get('limit')})"
            out.append(_v("companion", e.get("t_s"), e.get("value"), e.get("limit"), e.get("where"),
                          f"companion: {text}", companion_kind=e.get("kind")))
        else:
            out.append(_v("companion", None, None, None, None, f"companion: {e}"))
    return out


def _deliver(dl, scenario):
    """The delivery's own rules (module docstring) from companion/deliver/flown.py's figures."""
    tg, out = scenario.target, []
    dw = dl.get("dwell")
    if dw is None:
        return [_v("dwell", None, 0.0, tg.dwell_s, None, "no dwell flown (no planned dwell in the record)")]
    if dw["tip_speed_max_mps"] > tg.tip_speed_max_mps:
        out.append(_v("tip_speed", None, dw["tip_speed_max_mps"], tg.tip_speed_max_mps, None,
                      f"tip speed up to {dw['tip_speed_max_mps']:.1f} m/s over the dwell "
                      f"(limit {tg.tip_speed_max_mps:g} m/s)"))
    if dl["over_target_s"] < tg.dwell_s:
        out.append(_v("dwell", None, dl["over_target_s"], tg.dwell_s, None,
                      f"tip over the target (within {tg.dwell_radius_m:g} m, <= {tg.tip_speed_max_mps:g} m/s) "
                      f"for {dl['over_target_s']:.1f} s (asked {tg.dwell_s:g} s); {dw['tip_distance_mean_m']:.1f} m "
                      "from it on average"))
    m, n_max = dl.get("margins") or {}, getattr(scenario.aircraft, "load_factor_max", None)
    if n_max is not None and m.get("load_factor_max", 0.0) > n_max:
        out.append(_v("load_factor", None, m["load_factor_max"], n_max, None,
                      f"load factor {m['load_factor_max']:.2f} (from alpha and airspeed) above the limit {n_max:g}"))
    return out


def _met_summary(scenario, closest, delivery):
    if delivery is None:
        tol = scenario.target.tolerance_m
        return f"met: missed by {closest['distance_m']:.2f} m (tolerance {tol:g} m), no limit broken"
    dw = delivery["dwell"]
    return (f"met: tip <= {dw['tip_speed_max_mps']:.1f} m/s over the dwell, {delivery['over_target_s']:.1f} s "
            f"within {scenario.target.dwell_radius_m:g} m of the target, no limit broken")


def _aim(scenario, closest, delivery) -> list:
    """The flight's aim unmet: a delivery's dwell, or the pass's miss beyond tolerance."""
    tol = scenario.target.tolerance_m
    if scenario.target.mode == "deliver":
        return (_deliver(delivery, scenario) if delivery is not None else
                [_v("dwell", None, None, scenario.target.dwell_s, None, "no dwell: no truth of the tip")])
    if closest is None:
        return [_v("miss", None, None, tol, None, "no closest approach: no truth of the tip")]
    if closest["distance_m"] > tol:
        tip = closest.get("tip_at_miss") or [None, None]
        return [_v("miss", closest["t_s"], closest["distance_m"], tol, tip[:2],
                   f"missed by {closest['distance_m']:.2f} m (tolerance {tol:g} m)")]
    return []


def _summary(vs, scenario, closest, abort, delivery) -> str:
    """One line: the met sentence, or the first violations (and a pass's miss within tolerance)."""
    tol = scenario.target.tolerance_m
    if not vs:
        return _met_summary(scenario, closest, delivery if scenario.target.mode == "deliver" else None)
    texts = [v["text"] for v in vs[:SUMMARY_MAX]]
    if len(vs) > SUMMARY_MAX:
        texts.append(f"+{len(vs) - SUMMARY_MAX} more")
    if abort is None and closest is not None and closest["distance_m"] <= tol and delivery is None:
        texts.append(f"missed by {closest['distance_m']:.2f} m (within {tol:g} m)")
    return "; ".join(texts)


def judge(scenario, truth, events, comp, closest, abort=None, open_loop=False, delivery=None):
    """The verdict dict (module docstring).

    ``truth``: read_truth()'s columns or None; ``events``: read_events() or None; ``comp``:
    companion.json or None; ``closest``: {"distance_m", "t_s", "tip_at_miss"} or None; ``abort``: why the
    flight did not fly to its end, or None; ``delivery``: companion/deliver/flown.py's figures of a
    delivery (judged by its dwell, not by the closest approach), or None."""
    vs = []
    if abort is not None:
        vs.append(_v("aborted", None, None, None, None, f"aborted: {abort}"))
    T = truth if truth is not None and len(truth.get("t_s", [])) > 0 else None
    if T is not None or events is not None:
        vs += _strikes(events, T or {})
    if T is not None:
        vs += _clearances(T, scenario) + _air(T, scenario)
    if abort is None:
        vs += _aim(scenario, closest, delivery)
    vs += _companion(comp, open_loop or abort is not None)
    vs.sort(key=lambda v: KINDS.index(v["kind"]))
    return {"met": not vs, "outcome": "aborted" if abort is not None else "flown",
            "summary": _summary(vs, scenario, closest, abort, delivery),
            "tolerance_m": scenario.target.tolerance_m, "violations": vs}
