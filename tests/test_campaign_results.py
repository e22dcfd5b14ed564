"""Campaign statistics on known synthetic results (companion/campaign/results.py) against numpy."""
from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from companion.campaign import results as R


def _synthetic(n=40, seed=5):
    rng = np.random.default_rng(seed)
    miss = rng.gamma(2.0, 3.0, n)
    res = {}
    for i in range(n):
        if i % 9 == 4:
            res[i] = {"index": i, "status": "failed", "reason": f"attempt 1: boom {i}", "miss_m": None}
        elif i == 7:
            res[i] = {"index": i, "status": "invalid", "reason": "dispersed scenario rejected: x"}
        elif i in (11, 12):
            continue                                            # pending (not flown yet)
        else:
            res[i] = {"index": i, "status": "ok", "miss_m": float(miss[i]), "min_clearance_tip_m": float(10 - i / 10),
                      "max_tension_N": 1000.0 + 3 * i, "wall_s": 20.0 + i}
    return res, miss


def test_summary_against_numpy():
    res, miss = _synthetic()
    ok = [i for i, r in res.items() if r["status"] == "ok"]
    x = miss[ok]
    thr = 6.0
    s = R.summarize(res, 40, thr)
    m = s["miss_m"]
    assert m["n"] == len(ok)
    assert m["mean"] == pytest.approx(np.mean(x), rel=1e-13)
    assert m["median"] == pytest.approx(np.median(x), rel=1e-13)
    assert m["p95"] == pytest.approx(np.percentile(x, 95), rel=1e-13)
    assert m["max"] == np.max(x) and m["min"] == np.min(x)
    assert m["std"] == pytest.approx(np.std(x, ddof=1), rel=1e-12)
    n_failed = sum(1 for i in range(40) if i % 9 == 4)
    assert s["counts"] == {"ok": len(ok), "failed": n_failed, "refused": 0, "invalid": 1, "pending": 2}
    # success: completed and within the threshold, over all runs of the spec
    assert s["success_count"] == int((x <= thr).sum())
    assert s["success_rate"] == pytest.approx((x <= thr).sum() / 40)
    worst = s["worst_runs"]
    top = sorted(ok, key=lambda i: -miss[i])[:5]
    assert [w["index"] for w in worst[:5]] == top
    assert [w["index"] for w in worst[5:]] == sorted([i for i in range(40) if i % 9 == 4] + [7])
    assert all(w["reason"] for w in worst[5:])
    assert s["min_clearance_m"]["tip"] == pytest.approx(min(10 - i / 10 for i in ok))
    assert s["max_tension_N"] == 1000.0 + 3 * max(ok)


def test_percentile_is_numpy_linear_on_small_samples():
    for xs in ([3.0], [1.0, 2.0], [5.0, 1.0, 9.0, 2.0], list(np.linspace(0, 1, 21))):
        st = R.miss_statistics(xs)
        assert st["p95"] == pytest.approx(np.percentile(xs, 95)) and st["median"] == pytest.approx(np.median(xs))
    assert R.miss_statistics([])["n"] == 0 and R.miss_statistics([None, float("nan")])["mean"] is None


def test_runs_csv_rows(tmp_path):
    res, miss = _synthetic(n=14)
    table = [{"a": float(i) / 3, "k": i} for i in range(14)]
    R.write_runs_csv(tmp_path / "runs.csv", res, table, 99, ["a", "k"])
    with open(tmp_path / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 14
    for i, r in enumerate(rows):
        assert int(r["index"]) == i and r["seed"] == "99" and float(r["a"]) == i / 3 and int(r["k"]) == i
        st = res.get(i, {}).get("status", "pending")
        assert r["status"] == st
        if st == "ok":
            assert float(r["miss_m"]) == miss[i]
        else:
            assert r["miss_m"] == ""
    assert rows[4]["reason"] == "attempt 1: boom 4" and rows[11]["status"] == "pending"


def test_progress_line():
    buf = io.StringIO()
    p = R.Progress(10, stream=buf, width=10)
    p.add({"status": "ok", "miss_m": 1.0}, resumed=True)
    for m in (2.0, 8.0, 4.0):
        p.add({"status": "ok", "miss_m": m})
    p.add({"status": "failed"})
    p.show()
    line = buf.getvalue().strip()
    assert line.startswith("[#####.....] 5/10 runs  1 failed  ETA ")
    assert f"p95 miss {np.percentile([1.0, 2.0, 8.0, 4.0], 95):.1f} m" in line and "(1 resumed)" in line
    assert "\r" not in buf.getvalue()           # not a terminal: one line per update


def _envelope_results(n=60, seed=9):
    """Synthetic results of a compared campaign: ok, not met, failed, refused, invalid and pending draws."""
    rng = np.random.default_rng(seed)
    lim = {"tip_m": 2.0, "joint_m": 2.0, "aircraft_m": 60.0, "airspeed_min_mps": 36.0, "airspeed_max_mps": 75.0}
    causes = ["target is {:.1f} m below the terrain at ({:.0f}, {:.0f})", "target {:.0f} m beyond reach in {:.0f} s"]
    res = {}
    for i in range(n):
        if i % 11 == 3:
            c = causes[i % 2].format(*rng.uniform(1, 900, 3))
            res[i] = {"index": i, "status": "refused", "refused_cause": c, "reason": c, "open": None}
            continue
        if i == 5:
            res[i] = {"index": i, "status": "invalid", "reason": "dispersed scenario rejected: x"}
            continue
        if i in (7, 8):
            continue
        r = {"index": i, "limits": lim, "miss_m": float(rng.gamma(2.0, 1.5)), "min_clearance_tip_m": float(rng.uniform(-6, 30)),
             "min_clearance_joint_m": float(rng.uniform(0, 80)), "min_clearance_aircraft_m": float(rng.uniform(40, 300)),
             "airspeed_min_mps": float(rng.uniform(30, 45)), "airspeed_max_mps": float(rng.uniform(55, 80)),
             "replan_count": int(rng.integers(0, 20)), "replans_attempted": 20,
             "ground_strikes": ({"count": 1 + i % 2, "payload": 1, "cable": i % 2, "outside_exemption": i % 3 == 0,
                                 "fastest_mps": float(i)} if i % 4 == 1 else {"count": 0, "fastest_mps": None})}
        if i % 13 == 6:              # aborted: flew (has clearances) but no completed flight
            r.update(status="failed", completed=False, outcome="failed", miss_m=None)
        elif i % 7 == 2:             # completed, verdict not met
            r.update(status="failed", completed=True, outcome="not met", verdict=f"missed by {r['miss_m']:.1f} m")
        else:
            r.update(status="ok", completed=True, outcome="ok", verdict="met")
        om = float(r["miss_m"] + rng.normal(0.5, 1.0)) if r["miss_m"] is not None else None
        r["open"] = ({"status": "ok", "completed": True, "miss_m": abs(om)} if om is not None and i % 5 else
                     {"status": "failed", "completed": False, "miss_m": None})
        res[i] = r
    return res


def test_envelope_summary_against_independent_counts():
    res = _envelope_results()
    n = 60
    s = R.summarize(res, n, 5.0)
    refused = [i for i, r in res.items() if r["status"] == "refused"]
    comp = {i: r for i, r in res.items() if r.get("completed")}
    flown = {i: r for i, r in res.items() if r["status"] in ("ok", "failed")}
    feasible = n - len(refused) - 1
    assert s["feasible"] == feasible and s["completed"] == len(comp)
    assert s["completed_pct"] == pytest.approx(100.0 * len(comp) / feasible)
    x = np.array([r["miss_m"] for r in comp.values()])
    assert (s["miss_m"]["median"], s["miss_m"]["p95"], s["miss_m"]["max"]) == pytest.approx(
        (np.median(x), np.percentile(x, 95), x.max()), rel=1e-13)
    # verdicts
    nm = [i for i, r in comp.items() if r["outcome"] == "not met"]
    assert s["verdicts"]["met"] == len(comp) - len(nm) and s["verdicts"]["not_met"] == len(nm)
    assert {g["cause"]: g["count"] for g in s["verdicts"]["groups"]}.get("missed by # m") == len(nm)
    # closed vs open, per draw
    pairs = {i: (r["miss_m"], r["open"]["miss_m"]) for i, r in comp.items() if r["open"]["completed"]}
    d = np.array([c - o for c, o in pairs.values()])
    p = s["closed_vs_open"]
    assert p["n_pairs"] == len(pairs) and p["closed_le_open"] == int((d <= 0).sum())
    assert p["fraction_closed_le_open"] == pytest.approx((d <= 0).mean())
    assert p["worst_excess_m"] == pytest.approx(d.max()) and p["n_worse_by_more_than_1m"] == int((d > 1).sum())
    assert p["worst_run"] == list(pairs)[int(np.argmax(d))]
    # least clearances over every flown flight, breaches against each run's limits
    for part, lim in (("tip", 2.0), ("joint", 2.0), ("aircraft", 60.0)):
        vals = {i: r[f"min_clearance_{part}_m"] for i, r in flown.items()}
        q = s["clearance"][part]
        assert q["min_m"] == min(vals.values()) and q["run"] == min(vals, key=vals.get)
        assert q["runs_below_limit"] == sorted(i for i, v in vals.items() if v < lim)
        assert q["runs_below_ground"] == sorted(i for i, v in vals.items() if v < 0)
    assert s["clearance"]["tip"]["runs_below_ground"]          # the synthetic set has a strike
    a = s["airspeed"]
    assert a["min_mps"] == min(r["airspeed_min_mps"] for r in flown.values())
    assert a["runs_below_min"] == sorted(i for i, r in flown.items() if r["airspeed_min_mps"] < 36.0)
    assert a["runs_above_max"] == sorted(i for i, r in flown.items() if r["airspeed_max_mps"] > 75.0)
    hit = sorted(i for i, r in flown.items() if i % 4 == 1)
    g = s["ground_strikes"]
    assert g["runs"] == hit and g["runs_payload"] == hit and g["runs_cable"] == [i for i in hit if i % 2]
    assert g["runs_outside_exemption"] == [i for i in hit if i % 3 == 0]
    assert (g["fastest_mps"], g["fastest_run"]) == (float(max(hit)), max(hit)) and g["flights_logged"] == len(flown)
    assert s["replans"]["accepted"] == sum(r["replan_count"] for r in comp.values())
    assert s["replans"]["attempted"] == 20 * len(comp)
    assert s["replans"]["runs_none_accepted"] == sorted(i for i, r in comp.items() if r["replan_count"] == 0)
    # refused: counted apart, causes grouped with the numbers masked
    assert s["counts"]["refused"] == len(refused) == s["refused"]["count"]
    groups = {g["cause"]: g["runs"] for g in s["refused"]["causes"]}
    assert groups == {"target is # m below the terrain at (#, #)": [i for i in refused if i % 2 == 0],
                      "target # m beyond reach in # s": [i for i in refused if i % 2 == 1]}
    assert s["success_count"] == sum(1 for r in comp.values() if r["status"] == "ok" and r["miss_m"] <= 5.0)
    text = R.format_table(s)
    assert f"{s['completed']}/{feasible} feasible" in text and "refused x" in text


def test_progress_line_counts_refusals_and_pairs():
    buf = io.StringIO()
    p = R.Progress(6, stream=buf, width=6)
    p.add({"status": "refused"})
    p.add({"status": "ok", "completed": True, "miss_m": 2.0, "open": {"completed": True, "miss_m": 3.0}})
    p.add({"status": "ok", "completed": True, "miss_m": 4.0, "open": {"completed": True, "miss_m": 3.0}})
    p.add({"status": "failed", "completed": True, "miss_m": 9.0, "open": {"completed": False, "miss_m": None}})
    p.show()
    line = buf.getvalue().strip()
    assert line.startswith("[####..] 4/6 runs  1 failed  1 refused  ETA ") and "closed<=open 1/2" in line
    assert f"p95 miss {np.percentile([2.0, 4.0, 9.0], 95):.1f} m" in line


def test_ground_strikes_from_the_sims_events_file(tmp_path):
    from companion.campaign.runner import ground_strikes
    from sim.ground_strike import EVENT_COLUMNS
    target = (-1000.0, 0.0, 1.5)
    rows = [(3.0, "ground_strike", "cable", 12.0, 30.0, -1300.0, 40.0, -2.0, 0.0, 12.5),
            (4.2, "ground_contact_end", "cable", 12.0, 30.0, -1290.0, 41.0, -2.0, 0.0, 0.0),
            (9.0, "ground_strike", "payload", 20.0, 0.0, -1020.0, 5.0, -1.0, 0.4, 36.0),
            (11.0, "ground_strike", "cable", 15.0, 80.0, -990.0, -10.0, -0.5, 0.0, 8.0)]
    with open(tmp_path / "events.csv", "w") as f:
        f.write(",".join(EVENT_COLUMNS) + "\n")
        for t, ev, what, node, arc, n, e, d, agl, v in rows:
            rec = dict(t_s=t, event=ev, what=what, node=node, arc_m=arc, n_m=n, e_m=e, d_m=d, agl_m=agl, speed_mps=v,
                       vn_mps=v, ve_mps=0.0, vd_mps=0.0, force_N=100.0, duration_s="")
            f.write(",".join(str(rec[c]) for c in EVENT_COLUMNS) + "\n")
    g = ground_strikes(tmp_path / "events.csv", target, exemption_radius_m=60.0)
    strikes = [r for r in rows if r[1] == "ground_strike"]
    dist = [np.hypot(r[5] - target[0], r[6] - target[1]) for r in strikes]
    assert g["count"] == 3 and g["payload"] == 1 and g["cable"] == 2
    assert g["outside_exemption"] == sum(d > 60.0 for d in dist) == 1 and g["fastest_mps"] == 36.0
    assert [x["t_s"] for x in g["first"]] == [3.0, 9.0, 11.0]
    assert g["first"][1]["target_distance_m"] == pytest.approx(dist[1])
    assert ground_strikes(tmp_path / "none.csv", target) is None
