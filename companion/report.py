"""Flight records and the flight report.

Companion side (``write_record``, in the companion's ``--out`` folder):
  companion.json   exit reason/code, replans (launch/effect times, solve times, accepted/late),
                   setpoint statistics, failsafes, STATUSTEXTs, the companion's own closest approach,
                   the link latency measured by TIMESYNC (``latency``: requests, answers, estimate_s,
                   min_s, median_s, max_s; companion/latency.py)
  plans.npz        every accepted plan tabulated on sim time: t_k [s], Z_k (eq-28 states), U_k
  flown.npz        the estimates at 10 Hz (t, zeta, tip, joint, tip_bias) and every setpoint sent
                   (t, roll, pitch, yaw [rad], thrust, winch rate [m/s])

Flight report (``build_report``; ``flight_report`` for a ``towcable fly`` folder): ``report.json``
from the sim's truth.csv and events.csv (columns: sim/truth_log.py; NED) and companion.json:
  schema_version, towcable_version   this layout's version (SCHEMA_VERSION) and the package's
  scenario_files          {truth, belief}: each {path, sha256 (over the scenario and every file it names),
                          files}; belief = truth when the companion flew the truth's own scenario
  belief_wind             how `towcable fly` made the companion's scenario (companion/belief.py: calm,
                          forecast, truth; "file" for --belief)
  seeds                   {turbulence: wind.seed, telemetry_noise: sim.noise_seed or the sim's --seed}
  verdict                 {met, outcome ("flown" | "aborted"), summary (one line), tolerance_m,
                          violations: [{kind, t_s, value, limit, where, text, ...}]} (companion/verdict.py)
  miss_m, miss_t_s        closest approach of the TRUE tip to the target [m] and its sim time [s], while
                          the companion flew (GUIDED); null for an aborted flight
  closest_approach        {distance_m, t_s, tip_speed_mps, tip_at_miss, flown}: the same, also for an
                          aborted flight (``flown`` false: not a miss distance)
  tip_speed_mps           true tip speed there [m/s]
  min_clearance_m         {tip, joint, aircraft}: least height above the sim's terrain (truth.csv's *_agl_m;
                          a log without them: the bicubic spline of the grid, as the sim) outside the
                          target's exemption radius (horizontal distance; tip and joint) [m]
  min_clearance_to_rendezvous_m   the same up to the closest approach (the planned part)
  ground_strikes          events.csv's ground_strike rows
  max_tension_N, replan_count, replans_attempted, solve_time_median_s, solve_time_p99_s (every solve,
  the first plan's included), replan_solve_p50_s, replan_solve_p99_s (the in-flight replans' solves
  only [s wall]), first_plan_solve_s (the accepted or last first-plan attempt's solve [s wall]),
  setpoint_rate_hz        (sim-time rate of distinct setpoint stamps while in GUIDED),
  failsafes, exit_reason;
  replan_reasons          the in-flight launches counted by outcome: accepted, late, failed, worse_miss,
                          limit_<airspeed|load_factor|terrain_tip|terrain_joint|terrain_aircraft>
                          (companion/flight/acceptance.py)
  plan_air                least airspeed, greatest airspeed and load factor of the accepted plans
                          (propagated from where each took effect, in the planner's wind)
  observer                the cable observer's kind and (the cable filter, companion/cable_ekf.py) its
                          innovation statistics: count, nis_mean, nis_dim, nis_above_95, innovation_mean/rms
  monitor                 what the companion saw in flight (flight/faults.py EnvelopeMonitor): extremes
                          of airspeed, load factor, tip above its floor, tip/joint/aircraft heights, and
                          the seconds beyond each limit.
Everything that is missing (a crashed sim, a companion that never started) becomes null and the
report is still written.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["write_record", "read_truth", "build_report", "write_json", "flight_report", "provenance",
           "SCHEMA_VERSION", "MANIFEST"]

SCHEMA_VERSION = 2        # report.json's layout (1: before the verdict and the provenance)
MANIFEST = "fly.json"     # what `towcable fly` started, written before its children (flight_report reads it)


def _clean(v):
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    return v


def write_json(path, obj):
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as fh:
        json.dump(_clean(obj), fh, indent=2)
        fh.write("\n")
    tmp.replace(path)


def _percentile(xs, q):
    return float(np.percentile(xs, q)) if len(xs) else None


def _setpoint_rate(rec):
    """Distinct setpoint stamps per second of sim time while in GUIDED (None with fewer than two)."""
    stamps = [s[0] for s in rec.setpoints]
    if rec.guided_t0 is None or len(stamps) < 2:
        return None
    t1 = rec.guided_t1 if rec.guided_t1 is not None else stamps[-1]
    span = max(t1 - rec.guided_t0, stamps[-1] - stamps[0], 1e-9)
    return len(set(round(s, 4) for s in stamps)) / span


def _count(keys):
    out = {}
    for k in keys:
        out[k] = out.get(k, 0) + 1
    return out


def _replan_rates(launched, accepted):
    """Launches and accepted replans per sim second, over the replanning window (the first launch to the
    last: replanning runs from the first plan's start to min_horizon before the rendezvous)."""
    dur = (launched[-1]["t_launch"] - launched[0]["t_launch"]) if len(launched) > 1 else None
    return {"replan_rate_hz": ((len(launched) - 1) / dur) if dur else None,
            "replan_accepted_rate_hz": ((len(accepted) - 1) / dur) if dur and accepted else None}


def _solve_times(replans, launched):
    """Solve-time percentiles [s wall]: all solves, the in-flight replans' own, the first (cold) plan."""
    solves = [r["solve_wall_s"] for r in replans if r.get("solve_wall_s") is not None]
    in_flight = [r["solve_wall_s"] for r in launched if r.get("solve_wall_s") is not None]
    first = [r for r in replans if r.get("first") and r.get("solve_wall_s") is not None]
    return {"solve_time_median_s": _percentile(solves, 50), "solve_time_p99_s": _percentile(solves, 99),
            "replan_solve_p50_s": _percentile(in_flight, 50), "replan_solve_p99_s": _percentile(in_flight, 99),
            "first_plan_solve_s": first[-1]["solve_wall_s"] if first else None}


def _replan_stats(replans):
    """Counts and rates of the in-flight replans (the first plan excluded) and solve-time percentiles."""
    launched = [r for r in replans if not r.get("first")]
    accepted = [r for r in launched if r.get("accepted")]
    return {
        "replan_count": len(accepted), "replans_attempted": len(launched),
        "replans_late": sum(1 for r in launched if r.get("late")),
        "replans_failed": sum(1 for r in launched if not r.get("success")),
        # every launch's outcome counted by its reason (flight/replanner.py, flight/acceptance.py)
        "replan_reasons": _count(r.get("reason", "accepted" if r.get("accepted") else "rejected") for r in launched),
        **_replan_rates(launched, accepted),
        "plan_air": _plan_air(replans),
        **_solve_times(replans, launched),
    }


def _plan_air(replans):
    """Least airspeed / greatest load factor of the accepted plans (each from where it took effect, in
    the planner's wind: flight/acceptance.py ``air``); None when no plan carries them."""
    airs = [r["plan_air"] for r in replans if r.get("accepted") and r.get("plan_air")]
    if not airs:
        return None
    return {"airspeed_min_mps": min(a["airspeed_min_mps"] for a in airs),
            "airspeed_max_mps": max(a["airspeed_max_mps"] for a in airs),
            "load_factor_max": max(a["load_factor_max"] for a in airs)}


def record_summary(rec, config=None):
    """companion.json: the record's numbers (module docstring)."""
    return {
        "exit_reason": rec.exit_reason, "exit_code": rec.exit_code,
        "open_loop": rec.open_loop, "lockstep": rec.lockstep,
        "target": rec.target,
        "guided_t0_s": rec.guided_t0, "guided_t1_s": rec.guided_t1,
        "t_rendezvous_planned_s": rec.t_rendezvous_planned,
        **_replan_stats(rec.replans),
        "setpoint_count": rec.setpoint_count, "setpoint_rate_hz": _setpoint_rate(rec),
        "failsafes": list(rec.failsafes), "statustexts": [list(s) for s in rec.statustexts],
        "closest_estimated": rec.closest_est, "phases": [list(p) for p in rec.phase_log],
        "vehicle_params": rec.vehicle_params, "plan_pitch_range_deg": rec.plan_pitch_range_deg,
        **rec.facts(),
        "vehicle_params_before": rec.vehicle_params_before, "vehicle_params_restored": rec.vehicle_params_restored,
        "gcs_abort": rec.gcs_abort,
        "replans": rec.replans, "config": config, "latency": rec.latency,
        "delivery": rec.delivery,
        # the companion's own limit excursions ({kind, t_s, value, limit, where, text}), judged by
        # companion/verdict.py as kind "companion"; a record without the list has none
        "excursions": list(getattr(rec, "excursions", None) or []),
        # what the companion saw of the limits in flight (flight/faults.py EnvelopeMonitor)
        "monitor": rec.monitor,
    }


def write_record(rec, out_dir, config=None):
    """The companion's files (module docstring); returns the summary dict."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summ = record_summary(rec, config)
    write_json(out / "companion.json", summ)
    if rec.plans:
        arrays = {}
        for k, p in enumerate(rec.plans):
            arrays[f"t_{k}"], arrays[f"Z_{k}"], arrays[f"U_{k}"] = p.t, p.Z, p.U
        np.savez_compressed(out / "plans.npz", **arrays)
    est = rec.estimates
    np.savez_compressed(
        out / "flown.npz",
        t=np.array([e[0] for e in est]), zeta=np.array([e[1] for e in est]),
        tip=np.array([e[2] for e in est]), joint=np.array([e[3] for e in est]),
        tip_bias=np.array([e[4] for e in est]),
        setpoints=np.array(rec.setpoints) if rec.setpoints else np.zeros((0, 6)))
    return summ


# ------------------------------------------------------------------------------------ truth
def read_truth(path):
    """truth.csv -> dict column -> numpy array (``mode`` stays a list of str).  None if absent/empty."""
    path = Path(path)
    if not path.is_file():
        return None
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if len(rows) < 2:
        return None
    head = rows[0]
    body = [r for r in rows[1:] if len(r) == len(head)]
    out = {}
    for j, name in enumerate(head):
        col = [r[j] for r in body]
        if name == "mode":
            out[name] = col
        else:
            out[name] = np.array([float(x) if x != "" else np.nan for x in col])
    return out


def _closest(T, target, window=None):
    """Closest approach of the tip (paper frame target), refined between samples."""
    tip = np.vstack([T["tip_n_m"], T["tip_e_m"], -T["tip_d_m"]]).T
    t = T["t_s"]
    sel = np.ones(len(t), bool) if window is None else (t >= window[0]) & (t <= window[1])
    if not sel.any():
        return None
    d = np.linalg.norm(tip - np.asarray(target), axis=1)
    d_sel = np.where(sel, d, np.inf)
    i = int(np.argmin(d_sel))
    best = (float(d[i]), float(t[i]), i)
    # refine on the segments either side (linear motion between samples)
    for a, b in ((i - 1, i), (i, i + 1)):
        if a < 0 or b >= len(t):
            continue
        p, q = tip[a], tip[b]
        dq = q - p
        s = float(np.clip(np.dot(np.asarray(target) - p, dq) / max(np.dot(dq, dq), 1e-12), 0, 1))
        dd = float(np.linalg.norm(p + s * dq - target))
        if dd < best[0]:
            best = (dd, float(t[a] + s * (t[b] - t[a])), i)
    vel = np.array([T["tip_vn_mps"][i], T["tip_ve_mps"][i], T["tip_vd_mps"][i]])
    return {"miss_m": best[0], "miss_t_s": best[1], "tip_speed_mps": float(np.linalg.norm(vel)),
            "tip_at_miss": [float(x) for x in tip[i]]}


_AGL = {"tip": ("tip_agl_m", "tip_n_m", "tip_e_m"), "joint": ("joint_agl_m", "joint_n_m", "joint_e_m"),
        "aircraft": ("aircraft_agl_m", "n_m", "e_m")}


def clearances(T, scenario, terrain_height=None, t_max=None):
    """Least height above terrain of tip, joint and aircraft outside the exemption radius [m] (the
    aircraft: everywhere) (rows with t <= t_max only, if given): truth.csv's AGL columns, or, for a log
    without them, ``terrain_height(x, y)`` under the positions."""
    xt, yt, _ = scenario.target.position_m
    R = scenario.target.exemption_radius_m
    out = {}
    for name, (agl, n, e) in _AGL.items():
        if n not in T:
            out[name] = None
            continue
        if agl in T:
            clear = T[agl]
        elif terrain_height is not None:
            clear = -T[n.replace("_n_", "_d_") if name != "aircraft" else "d_m"] - terrain_height(T[n], T[e])
        else:
            out[name] = None
            continue
        sel = np.isfinite(clear)
        if name != "aircraft":
            sel &= np.hypot(T[n] - xt, T[e] - yt) > R
        if t_max is not None:
            sel &= T["t_s"] <= t_max
        out[name] = float(np.min(clear[sel])) if sel.any() else None
    return out


def _load_json(path):
    if path is None or not Path(path).is_file():
        return None
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


_COMPANION_KEYS = ("replan_count", "replans_attempted", "replans_late", "replans_failed", "replans_rejected",
                   "replan_reasons", "plan_air", "monitor",
                   "replan_rate_hz", "solve_time_median_s", "solve_time_p99_s", "setpoint_rate_hz", "exit_reason",
                   "replan_accepted_rate_hz", "open_loop", "lockstep", "guided_t0_s", "guided_t1_s",
                   "t_rendezvous_planned_s", "closest_estimated", "vehicle_params", "plan_pitch_range_deg",
                   "vehicle_params_before", "vehicle_params_restored", "gcs_abort", "excursions",
                   "replan_solve_p50_s", "replan_solve_p99_s", "first_plan_solve_s", "delivery", "observer")


def _abort_reason(abort, comp):
    """Why the flight did not fly to its end (None: it did): the caller's reason and the companion's."""
    said = None if comp is None else comp.get("exit_reason")
    if said is not None and said.startswith("aborted: "):
        said = said[len("aborted: "):]
    if abort is None:
        if comp is None:
            return "companion wrote no record"
        return None if said == "completed" else (said or "companion gave no exit reason")
    # the companion's "interrupted (SIGINT)" is fly stopping it for the reason given
    quiet = (None, "completed", "not started", "interrupted (SIGINT)")
    return abort if said in quiet or said in abort else f"{abort}; companion: {said}"


def _truth_part(rep, T, scenario, comp, flown):
    """The truth's numbers into ``rep``; returns the closest approach (or None)."""
    target = np.asarray(scenario.target.position_m, float)
    window = None
    if comp is not None and comp.get("guided_t0_s") is not None:
        window = (comp["guided_t0_s"], comp.get("guided_t1_s") or float("inf"))
    c = _closest(T, target, window) or _closest(T, target)
    rep["closest_approach"] = {"distance_m": c["miss_m"], "t_s": c["miss_t_s"], "tip_speed_mps": c["tip_speed_mps"],
                               "tip_at_miss": c["tip_at_miss"], "flown": flown}
    if flown:
        rep.update(c)
    hfun = None if "tip_agl_m" in T else _grid_height(scenario)
    rep["min_clearance_m"] = clearances(T, scenario, hfun)
    rep["min_clearance_to_rendezvous_m"] = clearances(T, scenario, hfun, t_max=c["miss_t_s"])
    rep["max_tension_N"] = float(np.nanmax(T["tension_N"])) if "tension_N" in T else None
    if "airspeed_mps" in T:
        rep["airspeed_range_mps"] = [float(np.nanmin(T["airspeed_mps"])), float(np.nanmax(T["airspeed_mps"]))]
    modes = T.get("mode", [])
    rep["mode_changes"] = [f"t={t:.2f} {a}->{b}" for a, b, t in zip(modes[:-1], modes[1:], T["t_s"][1:]) if a != b]
    rep["sim_duration_s"] = float(T["t_s"][-1])
    return {"distance_m": c["miss_m"], "t_s": c["miss_t_s"], "tip_at_miss": c["tip_at_miss"]}


def _empty_report(scenario) -> dict:
    """report.json's keys before anything is known (each stays None when its source is missing)."""
    return {"schema_version": SCHEMA_VERSION, "towcable_version": package_version(), "scenario": str(scenario.path),
            "verdict": None, "miss_m": None, "miss_t_s": None, "tip_speed_mps": None, "closest_approach": None,
            "min_clearance_m": {"tip": None, "joint": None, "aircraft": None}, "max_tension_N": None,
            "replan_count": None, "replans_attempted": None, "solve_time_median_s": None,
            "solve_time_p99_s": None, "replan_solve_p50_s": None, "replan_solve_p99_s": None,
            "first_plan_solve_s": None, "setpoint_rate_hz": None, "failsafes": [], "exit_reason": None}


def _companion_part(rep, comp):
    """companion.json's numbers into ``rep``."""
    if comp is None:
        return
    for k in _COMPANION_KEYS:
        if k in comp:
            rep[k] = comp.get(k)
    rep["failsafes"] = list(comp.get("failsafes") or [])


def _truth_and_events(truth_csv, events_csv):
    """(truth columns or None when missing or empty, events or None); the events default to events.csv
    beside truth.csv."""
    from .verdict import read_events
    T = read_truth(truth_csv) if truth_csv is not None else None
    if T is not None and len(T.get("t_s", [])) == 0:
        T = None
    if events_csv is None and truth_csv is not None:
        events_csv = Path(truth_csv).parent / "events.csv"
    return T, (read_events(events_csv) if events_csv is not None else None)


def _delivery_part(rep, scenario, T, comp):
    """A delivery's flown figures (companion/deliver/flown.py) into ``rep``; None for a pass."""
    if scenario.target.mode != "deliver" or T is None:
        return None
    from .deliver.flown import delivery_metrics
    guided = (None, None) if comp is None else (comp.get("guided_t0_s"), comp.get("guided_t1_s"))
    rep["delivery"] = delivery_metrics(T, scenario, (comp or {}).get("delivery"), guided)
    return rep["delivery"]


def build_report(out_dir, scenario, companion_json=None, truth_csv=None, extra=None, abort=None, events_csv=None):
    """report.json in ``out_dir`` (module docstring).  Always writes; returns the dict.  ``abort``: why
    the flight was ended before its end by someone other than the companion (fly: interrupted, a
    child lost, the timeout), or None; ``events_csv``: the sim's events (default: beside truth_csv)."""
    from .verdict import judge
    rep = _empty_report(scenario)
    comp = _load_json(companion_json)
    _companion_part(rep, comp)
    why = _abort_reason(abort, comp)
    T, events = _truth_and_events(truth_csv, events_csv)
    closest = _truth_part(rep, T, scenario, comp, flown=why is None) if T is not None else None
    rep["ground_strikes"] = None if events is None else [e for e in events if e.get("event") == "ground_strike"]
    if comp is None and rep["exit_reason"] is None:
        rep["exit_reason"] = "companion wrote no record"
    if abort is not None:
        rep["exit_reason"] = why
    open_loop = bool(comp.get("open_loop")) if comp is not None else False
    delivery = _delivery_part(rep, scenario, T, comp)
    rep["verdict"] = judge(scenario, T, events, comp, closest, abort=why, open_loop=open_loop, delivery=delivery)
    if extra:
        rep.update(extra)
    write_json(Path(out_dir) / "report.json", rep)
    return rep


# ------------------------------------------------------------------------------------ provenance
def package_version():
    try:
        from importlib.metadata import PackageNotFoundError, version
        return version("towcable")
    except (ImportError, PackageNotFoundError):
        return None


def scenario_record(scenario) -> dict:
    """{"path", "sha256", "files"}: a loaded scenario's file and one SHA-256 over it and every file it
    names (scenario, aircraft, cable, payload, terrain, in that order: name, NUL, bytes, NUL)."""
    import hashlib
    h = hashlib.sha256()
    names = {}
    for k in ("scenario", "aircraft", "cable", "payload", "terrain"):
        p = Path(scenario.files[k])
        names[k] = str(p)
        h.update(k.encode() + b"\0" + p.read_bytes() + b"\0")
    return {"path": str(scenario.path), "sha256": h.hexdigest(), "files": names}


def _sim_seed(sim_args):
    args = list(sim_args or [])
    for i, a in enumerate(args):
        v = a.split("=", 1)[1] if a.startswith("--seed=") else (args[i + 1] if a == "--seed" and i + 1 < len(args)
                                                                 else None)
        if v is not None:
            try:
                return int(v)
            except ValueError:
                return v
    return None


def provenance(scenario, belief=None, sim_args=()) -> dict:
    """report.json's schema/package version, scenario hashes and seeds (module docstring); ``belief``:
    the companion's scenario (None: the truth's own)."""
    seed = _sim_seed(sim_args)
    return {"schema_version": SCHEMA_VERSION, "towcable_version": package_version(),
            "scenario_files": {"truth": scenario_record(scenario),
                               "belief": scenario_record(scenario if belief is None else belief)},
            "seeds": {"turbulence": scenario.wind.seed,
                      "telemetry_noise": scenario.sim.noise_seed if seed is None else seed}}


def with_mode(scenario, mode):
    """The scenario with ``target.mode`` = mode ("pass" | "deliver"; None: as it is)."""
    if mode is None or mode == scenario.target.mode:
        return scenario
    return dataclasses.replace(scenario, target=dataclasses.replace(scenario.target, mode=mode))


def flight_report(fly_dir, abort=None, extra=None):
    """report.json of a ``towcable fly`` folder from what exists in it: its manifest (MANIFEST, written
    by fly before its children start), companion/companion.json, sim/truth.csv and sim/events.csv.
    Used by fly, and by a companion whose fly was killed."""
    from towcable.params import load_scenario
    out = Path(fly_dir)
    man = _load_json(out / MANIFEST) or {}
    scenario = with_mode(load_scenario(man.get("scenario")), man.get("mode"))
    keep = {k: man[k] for k in ("scenario_files", "belief_wind", "seeds", "speed", "lockstep", "open_loop", "files",
                                "sim_args", "mode")
            if k in man}
    return build_report(out, scenario, out / "companion" / "companion.json", out / "sim" / "truth.csv",
                        extra=dict(keep, **(extra or {})), abort=abort, events_csv=out / "sim" / "events.csv")


def _grid_height(scenario):
    """Terrain height as the sim's truth has it, for the report's *true* clearances: the bicubic
    interpolating spline of the ESRI grid (the same construction as sim/ground.py; positions clamped
    to the grid).  The flight itself uses the companion's SVD terrain (companion/flight/supervisor.py)."""
    from scipy.interpolate import RectBivariateSpline

    from towcable.terrain_io import read_asc
    g = read_asc(scenario.terrain_path)
    x, y = np.asarray(g.x_m, float), np.asarray(g.y_m, float)
    S = RectBivariateSpline(x, y, np.asarray(g.h_m, float), kx=3, ky=3, s=0)
    return lambda xx, yy: S.ev(np.clip(xx, x[0], x[-1]), np.clip(yy, y[0], y[-1]))
