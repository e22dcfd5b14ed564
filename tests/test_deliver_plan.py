"""The delivery plan (companion/deliver) on the 600 m scenario, checked by physics on the model.

* The lap (the periodic OCP) propagated once by scipy DOP853 of ζ̇ = f(ζ, u(t)) with its own controls comes
  back to its start within 0.1 m (tip and aircraft; issue 16 asks ≤ 1 m).  Without the periodic rows this
  test fails (checked once with subject_to_periodic disabled: the tip ends 11.7 m from its start).
* In calm air the lap is the steady orbit: at the lap's mean aircraft radius, speed, height and line, the
  independent root finder (steady.py) gives the same tip radius and speed within 1 %; the pendulum
  estimate of notes.md (massless line, no drag) is 10-30 % low (15-25 % for the hand-flown orbits; 25 % at 60° bank).
* The lap's tip circles the target (centre offset < 0.5 m) at the commanded height (±0.1 m) and is slower
  than the scenario's limit; every collocation point of entry, dwell and exit is within bank, α, airspeed,
  load factor, throttle and winch limits, and so is the propagated entry and exit (small tolerances for the
  interpolation between points).
* The entry, propagated, ends within 1 m of the lap's state at the join; the plan's state is continuous
  at the join and at the start of the exit; the exit ends wings level, not descending, winch at rest, the
  tip clear by the aircraft's clearance.
* The exit keeps its airspeed margin: at every collocation point after its (fixed) start and when
  propagated, |v − w| ≥ min(speed_min + exit.AIRSPEED_MARGIN_MPS, the start's − 0.5 m/s) (the wind flight's
  exit, planned on the band's bottom, was flown under the 36 m/s minimum).
* plan.json's dwell tip speed agrees with the finite-difference speed of the tip positions written to
  trajectory.csv (the two files tell the same story).
"""
import csv
import json

import numpy as np
import pytest

from companion.deliver.envelope import load_factor_max, series
from companion.deliver.plan import DeliveryPlanner
from companion.deliver.report import lap_closure, metrics, write_plan_json, write_trajectory_csv
from companion.deliver.steady import SteadyOrbitSolver, pendulum_estimate
from towcable.params import load_scenario


@pytest.fixture(scope="module")
def delivery():
    sc = load_scenario("params/scenarios/deliver_600m.toml")
    dp = DeliveryPlanner(sc, lap_nodes=24, entry_nodes=70, exit_nodes=24)
    plan = dp.plan()
    return sc, dp, plan


def _tip(m, Z):
    return np.array([np.asarray(m.tip(z)).ravel() for z in Z])


def test_lap_repeats_itself_when_propagated(delivery):
    _, dp, plan = delivery
    assert plan.lap.success, plan.lap.status
    tip_err, ac_err = lap_closure(dp.model, plan.lap)
    assert tip_err < 0.1 and ac_err < 0.1


def test_calm_lap_is_the_steady_orbit_and_near_the_pendulum_estimate(delivery):
    sc, dp, plan = delivery
    m, ix = dp.model, dp.model.index
    _, X, U = plan.lap.collocation()
    X, U = X[:-1], U[:-1]
    cx, cy = X[:, ix["x"]].mean(), X[:, ix["y"]].mean()
    R = np.mean(np.hypot(X[:, ix["x"]] - cx, X[:, ix["y"]] - cy))
    V, z, l1 = (X[:, ix[k]].mean() for k in ("V", "z", "l1"))
    tip = _tip(m, X)
    r_lap = np.mean(np.hypot(tip[:, 0] - cx, tip[:, 1] - cy))
    v_lap = series(m, sc, X, U)["tip_speed"].mean()
    o = SteadyOrbitSolver(m).solve(V, R, z, l1, 1, (cx, cy))
    assert r_lap == pytest.approx(o.tip_radius_m, rel=0.01)
    assert v_lap == pytest.approx(o.tip_speed_mps, rel=0.01)
    pr, pv = pendulum_estimate(R, V, l1 + sum(m.lower_lengths))
    # the massless-line pendulum is low: 15-25 % for the hand-flown 45-56 deg orbits (docs/deliver.md), 25 %
    # for the 57-60 deg lap of deliver_600m's aircraft (table1_orbit)
    assert 0.70 <= pr / r_lap <= 0.90 and 0.70 <= pv / v_lap <= 0.90
    assert np.hypot(tip[:, 0].mean() - sc.target.position_m[0], tip[:, 1].mean() - sc.target.position_m[1]) < 0.5
    assert np.all(np.abs(tip[:, 2] - dp.z_cmd) < 0.1)
    assert series(m, sc, X, U)["tip_speed"].max() < sc.target.tip_speed_max_mps


def _within_limits(sc, s, X, ix, tol):
    ac, wi = sc.aircraft, sc.winch
    assert np.all(np.abs(s["bank_deg"]) <= ac.mu_max_deg + tol["deg"])
    assert np.all(s["alpha_deg"] <= ac.alpha_max_deg + tol["deg"])
    assert np.all(s["airspeed"] >= ac.speed_min_mps - tol["mps"])
    assert np.all(s["airspeed"] <= ac.speed_max_mps + tol["mps"])
    assert np.all(s["load_factor"] <= load_factor_max(sc) + tol["n"])
    assert np.all((s["eta"] >= ac.eta_min - 1e-6) & (s["eta"] <= ac.eta_max + 1e-6))
    assert np.all((X[:, ix["l1"]] >= wi.length_min_m - 1e-3) & (X[:, ix["l1"]] <= wi.length_max_m + 1e-3))
    assert np.all(np.abs(X[:, ix["l1dot"]]) <= wi.rate_max_mps + 1e-3)


def test_limits_at_every_collocation_point_and_when_propagated(delivery):
    sc, dp, plan = delivery
    m = dp.model
    _, X, U, seg = plan.collocation()
    assert set(seg) == {"entry", "dwell", "exit"}
    _within_limits(sc, series(m, sc, X, U), X, m.index, {"deg": 1e-4, "mps": 1e-4, "n": 1e-4})
    for leg in (plan.entry, plan.exit):
        ts, zs, _, _ = leg.propagate(m)
        _within_limits(sc, series(m, sc, zs, leg.controls(ts)), zs, m.index, {"deg": 0.5, "mps": 0.2, "n": 0.02})


def test_entry_joins_the_lap_and_the_plan_is_continuous(delivery):
    _, dp, plan = delivery
    m, ix = dp.model, dp.model.index
    assert plan.entry.success, plan.entry.status
    zn = plan.entry.propagate(m)[2]
    zj = plan.state_at([plan.t_join + 1e-9])[0]                        # the lap at the join phase
    assert np.linalg.norm(_tip(m, [zn[-1]])[0] - _tip(m, [zj])[0]) < 1.0
    assert np.linalg.norm(zn[-1][[ix["x"], ix["y"], ix["z"]]] - zj[[ix["x"], ix["y"], ix["z"]]]) < 1.0
    for t in (plan.t_join, plan.t_exit):
        a, b = plan.state_at([t - 1e-7, t + 1e-7])
        assert np.max(np.abs(a - b)) < 0.05
    assert plan.laps * plan.lap.T >= dp.scenario.target.dwell_s


def test_exit_ends_level_with_the_tip_clear(delivery):
    sc, dp, plan = delivery
    m, ix = dp.model, dp.model.index
    assert plan.exit.success, plan.exit.status
    zf = plan.exit.X[-1]
    assert abs(zf[ix["mu"]]) < 1e-6 and zf[ix["gamma"]] > -1e-6 and abs(zf[ix["l1dot"]]) < 1e-6
    tip = _tip(m, [zf])[0]
    assert tip[2] - dp.terrain.height(np.array(tip[0]), np.array(tip[1])) >= sc.aircraft.clearance_m - 1e-3


def test_plan_json_agrees_with_trajectory_csv(delivery, tmp_path):
    sc, dp, plan = delivery
    doc, _ = metrics(plan, dp.terrain, propagate=False)
    write_plan_json(tmp_path / "plan.json", plan, doc)
    write_trajectory_csv(tmp_path / "trajectory.csv", plan)
    d = json.loads((tmp_path / "plan.json").read_text())
    with open(tmp_path / "trajectory.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["segment"] == "dwell"]
    t = np.array([float(r["time_s"]) for r in rows])
    P = np.array([[float(r[f"tip_{a}_m"]) for a in "xyz"] for r in rows])
    v_fd = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.diff(t)        # chord speed: a little below the arc's
    assert d["dwell"]["tip_speed_max_mps"] == pytest.approx(v_fd.max(), rel=0.02)
    assert d["time_to_establish_s"] <= t[0] < d["time_to_establish_s"] + plan.lap.T / (2 * plan.lap.N)
    assert d["dwell"]["duration_s"] >= sc.target.dwell_s


def test_exit_keeps_its_airspeed_margin(delivery):
    from companion.deliver.exit import AIRSPEED_MARGIN_MPS
    sc, dp, plan = delivery
    m = dp.model
    floor = dp._exit.airspeed_floor(plan.exit.X[0])
    va0 = series(m, sc, plan.exit.X[:1], plan.exit.U[:1])["airspeed"][0]
    assert floor == pytest.approx(min(sc.aircraft.speed_min_mps + AIRSPEED_MARGIN_MPS, va0 - 0.5))
    assert floor > sc.aircraft.speed_min_mps + 3.0            # a margin, not the limit itself
    _, X, U = plan.exit.collocation()
    assert series(m, sc, X[1:], U[1:])["airspeed"].min() >= floor - 1e-4
    ts, zs, _, _ = plan.exit.propagate(m)
    assert series(m, sc, zs, plan.exit.controls(ts))["airspeed"].min() >= floor - 0.2
