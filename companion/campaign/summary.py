"""A campaign's statistics (``summary.json``) from its per-run results (``runs/NNNN/result.json``).

Every figure is over the draws whose result says so; a draw is one dispersed scenario, flown closed loop
(its ``status``) and, with ``compare_open_loop``, open loop as well (its ``open`` entry):

  counts          per status: ok, failed, refused (the scenario cannot fly: refused before flight with a
                  cause), invalid (the params loader rejected the dispersed scenario), pending (no result)
  completed       flights that flew to the end with a miss distance (ok, and those whose verdict is not
                  "met"); completed_pct = completed / feasible draws (feasible = runs - refused - invalid;
                  a pending draw counts as feasible and not completed)
  verdicts        report.json's ``verdict`` of the completed flights, grouped (numbers masked), and how many
                  are "met"; a flight whose verdict is not "met" is a failure even though it completed
  miss_m          n, mean, std, min, median (p50), p95 (numpy linear-interpolation percentile), max [m] over
                  the completed flights
  closed_vs_open  over the draws whose closed- and open-loop flights both completed: d = closed - open
                  miss [m]; fraction with d <= 0, worst (largest) d and its run, how many d > 1 m, median d
  clearance       least height above the terrain outside the exemption radius of tip, joint and aircraft
                  over every flown flight (completed or not), its run, and the flights below the run's limit
                  (tip/joint: the target's terrain_tolerance_m; aircraft: aircraft.clearance_m) and below 0
  ground_strikes  flights whose sim logged a ground strike (events.csv: payload or a cable node touching the
                  terrain, at any speed), of the payload, of the cable, outside the exemption radius, and
                  the fastest strike with its run
  airspeed        least and greatest true airspeed (truth.csv) over the flown flights, their runs, and the
                  flights outside the aircraft's [speed_min_mps, speed_max_mps]
  replans         in-flight replans accepted / attempted over the completed closed-loop flights, and the
                  runs that attempted some and had none accepted
  refused         how many, their causes grouped (numbers masked), with the runs of each cause
  success         completed with miss_m <= miss_threshold_m and status ok; success_rate over all runs
"""
from __future__ import annotations

import math
import re

import numpy as np

from .runner import verdict_met

__all__ = ["miss_statistics", "summarize", "group_causes", "closed_vs_open", "is_completed", "num"]

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def num(v):
    """v as a finite float, else None."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def is_completed(r) -> bool:
    """The flight flew to the end with a miss distance (results before verdicts: status ok)."""
    if not isinstance(r, dict) or num(r.get("miss_m")) is None:
        return False
    return bool(r.get("completed", r.get("status") == "ok"))


def miss_statistics(misses) -> dict:
    x = np.asarray([m for m in misses if num(m) is not None], float)
    if x.size == 0:
        return {"n": 0, "mean": None, "std": None, "min": None, "median": None, "p95": None, "max": None}
    return {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
            "min": float(x.min()), "median": float(np.median(x)), "p95": float(np.percentile(x, 95)),
            "max": float(x.max())}


def group_causes(items) -> list[dict]:
    """[(run index, cause text)] -> [{"cause": text with numbers as '#', "count", "runs", "example"}],
    most frequent first."""
    groups: dict = {}
    for i, text in items:
        text = " ".join(str(text or "no cause given").split())
        key = _NUMBER.sub("#", text)
        g = groups.setdefault(key, {"cause": key, "count": 0, "runs": [], "example": text})
        g["count"] += 1
        g["runs"].append(i)
    return sorted(groups.values(), key=lambda g: (-g["count"], g["cause"]))


def closed_vs_open(results: dict) -> dict:
    """The per-draw comparison of closed- and open-loop misses (module docstring)."""
    pairs = {i: (float(r["miss_m"]), float(r["open"]["miss_m"])) for i, r in results.items()
             if is_completed(r) and is_completed(r.get("open"))}
    if not pairs:
        return {"n_pairs": 0, "closed_le_open": 0, "fraction_closed_le_open": None, "worst_excess_m": None,
                "worst_run": None, "n_worse_by_more_than_1m": 0, "median_difference_m": None,
                "open_miss_m": miss_statistics([])}
    d = {i: c - o for i, (c, o) in pairs.items()}
    worst = max(d, key=lambda i: d[i])
    le = sum(1 for x in d.values() if x <= 0.0)
    return {"n_pairs": len(pairs), "closed_le_open": le, "fraction_closed_le_open": le / len(pairs),
            "worst_excess_m": d[worst], "worst_run": worst,
            "n_worse_by_more_than_1m": sum(1 for x in d.values() if x > 1.0),
            "median_difference_m": float(np.median(list(d.values()))),
            "open_miss_m": miss_statistics([o for _, o in pairs.values()])}


def _extreme(flown: dict, key: str, fn):
    """(value, run) of the least (fn = min) or greatest (max) ``key`` over ``flown``; (None, None) if none."""
    vals = {i: num(r.get(key)) for i, r in flown.items()}
    vals = {i: v for i, v in vals.items() if v is not None}
    if not vals:
        return None, None
    i = fn(vals, key=lambda k: vals[k])
    return vals[i], i


def _limit(r, key):
    lim = r.get("limits")
    return num(lim.get(key)) if isinstance(lim, dict) else None


def _clearance(flown: dict) -> dict:
    out = {}
    for part in ("tip", "joint", "aircraft"):
        key = f"min_clearance_{part}_m"
        low, run = _extreme(flown, key, min)
        below = [i for i, r in flown.items() if num(r.get(key)) is not None and _limit(r, f"{part}_m") is not None
                 and r[key] < _limit(r, f"{part}_m")]
        out[part] = {"min_m": low, "run": run, "runs_below_limit": sorted(below),
                     "runs_below_ground": sorted(i for i, r in flown.items()
                                                 if num(r.get(key)) is not None and r[key] < 0.0)}
    return out


def _airspeed(flown: dict) -> dict:
    lo, lo_run = _extreme(flown, "airspeed_min_mps", min)
    hi, hi_run = _extreme(flown, "airspeed_max_mps", max)
    below = [i for i, r in flown.items() if num(r.get("airspeed_min_mps")) is not None
             and _limit(r, "airspeed_min_mps") is not None and r["airspeed_min_mps"] < _limit(r, "airspeed_min_mps")]
    above = [i for i, r in flown.items() if num(r.get("airspeed_max_mps")) is not None
             and _limit(r, "airspeed_max_mps") is not None and r["airspeed_max_mps"] > _limit(r, "airspeed_max_mps")]
    return {"min_mps": lo, "min_run": lo_run, "max_mps": hi, "max_run": hi_run,
            "runs_below_min": sorted(below), "runs_above_max": sorted(above)}


def _strikes(flown: dict) -> dict:
    gs = {i: r["ground_strikes"] for i, r in flown.items() if isinstance(r.get("ground_strikes"), dict)}
    hit = {i: g for i, g in gs.items() if g.get("count")}
    fast, fast_run = _extreme({i: {"v": g.get("fastest_mps")} for i, g in hit.items()}, "v", max)
    return {"flights_logged": len(gs), "runs": sorted(hit),
            "runs_payload": sorted(i for i, g in hit.items() if g.get("payload")),
            "runs_cable": sorted(i for i, g in hit.items() if g.get("cable")),
            "runs_outside_exemption": sorted(i for i, g in hit.items() if g.get("outside_exemption")),
            "fastest_mps": fast, "fastest_run": fast_run}


def _replans(completed: dict) -> dict:
    acc = [int(r["replan_count"]) for r in completed.values() if num(r.get("replan_count")) is not None]
    att = [int(r["replans_attempted"]) for r in completed.values() if num(r.get("replans_attempted")) is not None]
    none = [i for i, r in completed.items() if (num(r.get("replans_attempted")) or 0) > 0
            and (num(r.get("replan_count")) or 0) == 0]
    return {"accepted": sum(acc), "attempted": sum(att),
            "fraction_accepted": (sum(acc) / sum(att)) if sum(att) else None, "runs_none_accepted": sorted(none)}


def _verdicts(completed: dict) -> dict:
    items = [(i, r.get("verdict")) for i, r in completed.items() if r.get("verdict") is not None]
    met = sum(1 for _, v in items if verdict_met(str(v)))
    return {"with_verdict": len(items), "met": met, "not_met": len(items) - met,
            "groups": group_causes(items)}


SUCCESS_DEFINITION = ("status ok (flight completed, verdict met if given) and miss_m <= miss_threshold_m; "
                      "success_rate = successes / runs (failed, refused, invalid and pending runs count "
                      "as misses)")


def _counts(results: dict, n_runs: int) -> dict:
    counts = {s: sum(1 for r in results.values() if r.get("status") == s)
              for s in ("ok", "failed", "refused", "invalid")}
    counts["pending"] = n_runs - len(results)
    return counts


def _worst_rows(results: dict, completed: dict, values, worst_n: int) -> list:
    """The ``worst_n`` largest misses, then every other failed or invalid run."""
    worst = sorted(completed, key=lambda i: -completed[i]["miss_m"])[:worst_n]
    failed = sorted(i for i, r in results.items() if r.get("status") in ("failed", "invalid") and i not in worst)

    def row(i):
        r = results[i]
        d = {"index": i, "status": r.get("status"), "miss_m": r.get("miss_m"), "reason": r.get("reason")}
        if values is not None:
            d["values"] = values[i]
        return d
    return [row(i) for i in worst + failed]


def _refused(results: dict, count: int) -> dict:
    return {"count": count,
            "causes": group_causes((i, r.get("refused_cause") or r.get("reason"))
                                   for i, r in sorted(results.items()) if r.get("status") == "refused")}


def _walls(results: dict) -> dict:
    walls = [w for w in (num(r.get("wall_s")) for r in results.values()) if w is not None and w > 0]
    return {"mean": float(np.mean(walls)) if walls else None, "max": float(np.max(walls)) if walls else None}


def summarize(results: dict, n_runs: int, threshold_m: float, values=None, worst_n=5) -> dict:
    """summary.json's content from {index: result} (module docstring)."""
    counts = _counts(results, n_runs)
    completed = {i: r for i, r in results.items() if is_completed(r)}
    flown = {i: r for i, r in results.items() if r.get("status") in ("ok", "failed")}
    feasible = n_runs - counts["refused"] - counts["invalid"]
    succ = [i for i, r in completed.items() if r.get("status") == "ok" and r["miss_m"] <= threshold_m]
    clear = _clearance(flown)
    return {
        "runs": n_runs, "counts": counts, "feasible": feasible, "completed": len(completed),
        "completed_pct": 100.0 * len(completed) / feasible if feasible else None,
        "verdicts": _verdicts(completed),
        "miss_threshold_m": threshold_m,
        "success_definition": SUCCESS_DEFINITION,
        "success_count": len(succ), "success_rate": len(succ) / n_runs if n_runs else None,
        "miss_m": miss_statistics([r["miss_m"] for r in completed.values()]),
        "closed_vs_open": closed_vs_open(results),
        "clearance": clear,
        "min_clearance_m": {p: clear[p]["min_m"] for p in ("tip", "joint", "aircraft")},
        "ground_strikes": _strikes(flown),
        "airspeed": _airspeed(flown),
        "replans": _replans(completed),
        "refused": _refused(results, counts["refused"]),
        "worst_runs": _worst_rows(results, completed, values, worst_n),
        "max_tension_N": _extreme(completed, "max_tension_N", max)[0],
        "run_wall_s": _walls(results),
    }
