"""The shipped 4-run CI campaign end to end: real `towcable fly` flights (sim + companion processes) on a
Dask LocalCluster of 2 worker processes (params/campaigns/ci.toml: open loop at --speed 0 --lockstep,
~10 s wall per flight on a 2-core host; ~60 s for the campaign here).

Checks: every run completed and wrote its report; runs.csv and summary.json agree with the per-run
reports (not with themselves); the dispersed values reached the sim (the truth log's first sample
starts at the dispersed initial position; the air-relative speed |v_ground - wind| equals the sim's
airspeed with the dispersed wind, which a wind-free sim would violate); tip paths and figures exist.
"""
from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from companion.campaign import dispersion as D
from companion.campaign.executor import run_campaign
from companion.campaign.spec import load_spec
from towcable.params import load_scenario

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.timeout(400)
def test_ci_campaign_on_local_cluster(tmp_path):
    import io
    spec = load_spec(REPO / "params" / "campaigns" / "ci.toml")
    assert spec.runs == 4
    out = tmp_path / "ci"
    t0 = time.monotonic()
    err = io.StringIO()
    summ = run_campaign(spec, out, workers=2, stream=err)
    wall = time.monotonic() - t0
    res = {i: json.loads((out / "runs" / f"{i:04d}" / "result.json").read_text()) for i in range(4)}
    print(f"\ncampaign wall {wall:.1f} s with 2 workers; flights "
          + ", ".join(f"{r['wall_s']:.1f} s ({len(r['attempts'])} attempt(s))" for r in res.values()))
    # every run flew to its end with a verdict (met or not: companion/verdict.py judges each flight)
    assert summ["completed"] == 4, [r.get("reason") for r in res.values()]
    table = D.sample_table(spec.seed, spec.runs, spec.distributions)
    with open(out / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    misses = []
    no_wind_violation = 0.0
    for i in range(4):
        rep = json.loads(Path(res[i]["report_path"]).read_text())
        assert rep["exit_reason"] and math.isfinite(rep["miss_m"])
        assert float(rows[i]["miss_m"]) == rep["miss_m"]
        assert float(rows[i]["min_clearance_tip_m"]) == rep["min_clearance_m"]["tip"]
        assert float(rows[i]["max_tension_N"]) == rep["max_tension_N"]
        misses.append(rep["miss_m"])
        # the dispersed scenario reached the sim
        s = load_scenario(out / "runs" / f"{i:04d}" / "scenario.toml")
        assert s.initial.position_m[0] == pytest.approx(spec.base.initial.position_m[0] + table[i]["initial_north"])
        with open(Path(res[i]["report_path"]).parent / "sim" / "truth.csv", newline="") as fh:
            first = next(csv.DictReader(fh))
        t = float(first["t_s"])
        assert float(first["n_m"]) == pytest.approx(s.initial.position_m[0] + float(first["vn_mps"]) * t, abs=0.5)
        assert float(first["e_m"]) == pytest.approx(s.initial.position_m[1] + float(first["ve_mps"]) * t, abs=0.5)
        vg = np.array([float(first["vn_mps"]), float(first["ve_mps"]), float(first["vd_mps"])])
        w_ned = np.array([s.wind.velocity_mps[0], s.wind.velocity_mps[1], -s.wind.velocity_mps[2]])
        air = float(first["airspeed_mps"])
        assert np.linalg.norm(vg - w_ned) == pytest.approx(air, abs=0.05)
        no_wind_violation = max(no_wind_violation, abs(np.linalg.norm(vg) - air))
        # the scenario's speed and heading are the inertial V and track chi (eq. 28): the sim starts
        # crabbed into the dispersed wind so that its ground velocity is V (cos chi, sin chi)
        assert np.linalg.norm(vg[:2]) == pytest.approx(s.initial.speed_mps, abs=0.5)
        assert math.degrees(math.atan2(vg[1], vg[0])) == pytest.approx(s.initial.heading_deg, abs=1.0)
        assert res[i]["tip_path"] and len(res[i]["tip_path"]) > 10
    assert no_wind_violation > 0.3          # the wind of at least one run is visible in the truth
    m = np.array(misses)
    assert summ["miss_m"]["mean"] == pytest.approx(m.mean())
    assert summ["miss_m"]["p95"] == pytest.approx(np.percentile(m, 95))
    assert summ["success_count"] == sum(1 for i in range(4) if res[i]["status"] == "ok"    # verdict met too
                                        and misses[i] <= spec.miss_threshold_m)
    for f in ("miss_hist_cdf.png", "tip_paths.png", "miss_vs_all.png"):
        assert (out / "figures" / f).is_file()
    assert "4/4 runs" in err.getvalue()
