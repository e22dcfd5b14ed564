"""A delivery flown end to end in SITL (``towcable fly deliver_600m --speed 0 --lockstep``): the sim's
JSBSim aircraft and truth cable, the companion's delivery plan flown over MAVLink (companion/deliver/fly.py).

The verdict is the truth's: the dwell's tip speed is recomputed here from truth.csv over the planned dwell
the companion recorded, and must be what report.json says and what the verdict judged.  Issue 16's
acceptance for the 600 m line: tip speed <= 12 m/s over the target, no stall, bank within the aircraft's
limit (60 deg for the delivery, docs/deliver.md) throughout, entry included; and no ground strike."""
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from companion.report import read_truth
from towcable.params import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCN = ROOT / "params" / "scenarios" / "deliver_600m.toml"
ENV = dict(os.environ, PYTHONUNBUFFERED="1", MAVLINK20="1",
           PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


@pytest.fixture(scope="module")
def flown():
    # a folder of its own, not pytest's rotating basetemp: concurrent pytest sessions on a shared host
    # removed it during a 16-minute flight
    out = Path(tempfile.mkdtemp(prefix="towcable-deliver-"))
    r = subprocess.run([sys.executable, "-m", "companion", "fly", str(SCN), "--out", str(out), "--speed", "0",
                        "--lockstep", "--quiet"], capture_output=True, text=True, timeout=1100, env=ENV, cwd=ROOT)
    yield out, r
    shutil.rmtree(out, ignore_errors=True)


@pytest.mark.timeout(1200)
def test_delivery_flown_to_its_end_and_judged_by_its_dwell(flown):
    out, r = flown
    rep = json.loads((out / "report.json").read_text())
    comp = json.loads((out / "companion" / "companion.json").read_text())
    print("verdict:", rep["verdict"]["summary"])
    assert rep["exit_reason"] == "completed", r.stdout[-2000:] + r.stderr[-2000:]
    assert r.returncode == (0 if rep["verdict"]["met"] else 1)
    kinds = {v["kind"] for v in rep["verdict"]["violations"]}
    assert "miss" not in kinds and "aborted" not in kinds        # a delivery is judged by its dwell
    dl = comp["delivery"]
    assert dl["plan_success"] and dl["laps"] >= 1 and dl["t_start_s"] < dl["t_join_s"] < dl["t_exit_s"]
    assert comp["vehicle_params"]["LIM_ROLL_DEG"] == [45.0, 60.0]     # set for the flight (and restored)

    # the dwell's tip speed from the truth, independently of companion/deliver/flown.py
    T = read_truth(out / "sim" / "truth.csv")
    t = T["t_s"]
    sel = (t >= dl["t_join_s"]) & (t <= dl["t_exit_s"])
    v = np.linalg.norm(np.vstack([T["tip_vn_mps"], T["tip_ve_mps"], T["tip_vd_mps"]]).T[sel], axis=1)
    dw = rep["delivery"]["dwell"]
    assert dw["tip_speed_max_mps"] == pytest.approx(float(v.max()), rel=1e-9)
    sc = load_scenario(SCN)
    assert ("tip_speed" in kinds) == (v.max() > sc.target.tip_speed_max_mps)
    assert ("dwell" in kinds) == (rep["delivery"]["over_target_s"] < sc.target.dwell_s)

    # issue 16's acceptance for the 600 m line
    assert v.max() <= 12.0
    assert "bank" not in kinds and "airspeed_low" not in kinds and "load_factor" not in kinds
    guided = np.array([m == "GUIDED" for m in T["mode"]])
    assert np.degrees(T["alpha_rad"][guided]).max() < sc.aircraft.alpha_stall_deg          # no stall
    assert rep["delivery"]["margins"]["bank_margin_deg"] >= 0.0
    # no ground touch, the join included (main 1f07687: the payload struck at the join at 9.1 m/s, the
    # aircraft below its planned descent and the winch paying out into the tip's downswing)
    assert not rep["ground_strikes"], rep["ground_strikes"]
    assert rep["delivery"]["dwell"]["tip_agl_min_m"] > sc.payload.radius_m
    for f in ("deliver_orbit.png", "deliver_tip.png"):
        assert (out / f).stat().st_size > 5000, f
