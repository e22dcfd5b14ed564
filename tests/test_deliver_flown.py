"""A flown delivery's report figures and verdict (companion/deliver/flown.py, companion/verdict.py) on a
synthetic truth whose answers are known in closed form: the tip on a circle of radius r at angular
rate w about a point, so its speed is w r and its distance from the target is known at every sample."""
import dataclasses
import math

import numpy as np
import pytest

from companion.deliver.flown import delivery_metrics, runs
from companion.verdict import judge
from towcable.params import load_scenario

# the 600 m delivery with a 10 m dwell radius (the shipped file asks 35 m, what that line can hold): the
# synthetic circles below are sized against 10 m
_S = load_scenario("params/scenarios/deliver_600m.toml")
SCN = dataclasses.replace(_S, target=dataclasses.replace(_S.target, dwell_radius_m=10.0))
TX, TY = SCN.target.position_m[:2]


def truth(r=5.0, w=0.6, centre=(0.0, 0.0), t_in=40.0, agl=5.0, alpha_deg=8.0, V=45.0, roll_deg=50.0):
    """Truth columns (NED as truth.csv): far from the target until t_in, then the circle."""
    t = np.arange(0.0, 100.0, 0.05)
    cx, cy = TX + centre[0], TY + centre[1]
    th = w * t
    n = np.where(t < t_in, TX - 300.0, cx + r * np.cos(th))
    e = np.where(t < t_in, TY, cy + r * np.sin(th))
    vn = np.where(t < t_in, 40.0, -r * w * np.sin(th))
    ve = np.where(t < t_in, 0.0, r * w * np.cos(th))
    k = len(t)
    return {"t_s": t, "mode": ["GUIDED"] * k, "n_m": n, "e_m": e, "d_m": np.full(k, -600.0),
            "tip_n_m": n, "tip_e_m": e, "tip_d_m": np.full(k, -agl), "tip_vn_mps": vn, "tip_ve_mps": ve,
            "tip_vd_mps": np.zeros(k), "tip_agl_m": np.full(k, agl), "airspeed_mps": np.full(k, V),
            "alpha_rad": np.full(k, math.radians(alpha_deg)), "roll_rad": np.full(k, math.radians(roll_deg)),
            "tension_N": np.full(k, 1800.0), "joint_agl_m": np.full(k, 300.0), "aircraft_agl_m": np.full(k, 600.0)}


DELIVERY = {"t_join_s": 45.0, "t_exit_s": 85.0}


def test_runs_longest_and_total():
    t = np.arange(0.0, 10.0, 1.0)
    m = np.array([1, 1, 0, 1, 1, 1, 0, 0, 1, 0], bool)
    assert runs(m, t) == (3.0, 6.0)
    assert runs(np.zeros(10, bool), t) == (0.0, 0.0)


def test_dwell_figures_match_the_circle():
    r, w = 6.0, 2 * math.pi / 10.0          # whole laps over the 40 s dwell
    m = delivery_metrics(truth(r=r, w=w), SCN, DELIVERY, (2.0, None))
    dw = m["dwell"]
    assert dw["tip_speed_max_mps"] == pytest.approx(r * w, rel=1e-9)
    assert dw["tip_distance_max_m"] == pytest.approx(r, rel=1e-6)
    assert dw["scatter_rms_m"] == pytest.approx(r, rel=2e-3)           # about its own (near-zero) centre
    assert dw["scatter_centre_offset_m"] < 0.1
    assert dw["t0_s"] == pytest.approx(45.0) and dw["t1_s"] == pytest.approx(85.0, abs=0.06)
    # within 10 m and 4.2 m/s <= 12 m/s from t_in = 40 s to the end (100 s)
    assert m["over_target_s"] == pytest.approx(60.0, abs=0.1)
    assert m["t_established_s"] == pytest.approx(40.0, abs=0.06)
    assert m["time_to_establish_s"] == pytest.approx(38.0, abs=0.06)


def test_offset_circle_scatter_and_distance():
    m = delivery_metrics(truth(r=4.0, w=2 * math.pi / 10.0, centre=(15.0, 5.0)), SCN, DELIVERY, (0.0, None))
    dw = m["dwell"]
    assert dw["scatter_centre_offset_m"] == pytest.approx(math.hypot(15.0, 5.0), abs=0.05)
    assert dw["tip_distance_max_m"] == pytest.approx(math.hypot(15.0, 5.0) + 4.0, abs=0.01)
    assert dw["tip_distance_mean_m"] > 12.0
    assert m["over_target_s"] == 0.0 and m["within_radius_s"] == 0.0


def test_margins_from_alpha_and_airspeed():
    ac = SCN.aircraft
    m = delivery_metrics(truth(alpha_deg=10.0, V=45.0, roll_deg=55.0), SCN, DELIVERY, (0.0, None))["margins"]
    from towcable.isa import density
    n = 0.5 * density(600.0) * 45.0 ** 2 * ac.wing_area_m2 * ac.cl_alpha_per_rad * math.radians(10.0) / (ac.mass_kg * 9.80665)
    assert m["load_factor_max"] == pytest.approx(n, rel=1e-9)
    assert m["bank_margin_deg"] == pytest.approx(ac.mu_max_deg - 55.0)
    assert m["alpha_margin_deg"] == pytest.approx(ac.alpha_stall_deg - ac.stall_margin_deg - 10.0)
    assert m["airspeed_margin_mps"] == pytest.approx(45.0 - ac.speed_min_mps)


def verdict(T):
    dl = delivery_metrics(T, SCN, DELIVERY, (0.0, None))
    return judge(SCN, T, [], {"exit_reason": "completed", "open_loop": True}, None, open_loop=True, delivery=dl)


def test_verdict_met_on_a_slow_small_circle():
    v = verdict(truth(r=5.0, w=0.6))
    assert v["met"], v["summary"]
    assert v["summary"].startswith("met: tip <= 3.0 m/s")


def test_verdict_dwell_and_tip_speed_violations():
    wide = verdict(truth(r=30.0, w=0.2))                     # 6 m/s but 30 m out
    assert [x["kind"] for x in wide["violations"]] == ["dwell"]
    fast = verdict(truth(r=8.0, w=2.0))                      # 16 m/s within 10 m
    kinds = [x["kind"] for x in fast["violations"]]
    assert "tip_speed" in kinds and "dwell" in kinds          # too fast never counts as over the target
    assert not fast["met"]


def test_pass_mode_still_judged_by_its_closest_approach():
    import dataclasses
    sc = dataclasses.replace(SCN, target=dataclasses.replace(SCN.target, mode="pass"))
    v = judge(sc, truth(), [], {"exit_reason": "completed", "open_loop": True}, {"distance_m": 50.0, "t_s": 1.0,
              "tip_at_miss": [0, 0, 0]}, open_loop=True)
    assert [x["kind"] for x in v["violations"]] == ["miss"]
