"""The 5 m/s wind lap (deliver_1200m_wind, planned in its forecast wind as the flight plans it) on the model.

In SITL the wind delivery struck the ground: its planned lap swung the aircraft ±16 m in height each lap
(an energy exchange with the wind, airspeed 42-51 m/s), which the 4-link model's tip rides out level by its
line's geometry but the truth line does not — its tip followed the aircraft's height, and the dwell's
feed-forward paying out 6 m/s against it did not keep up.  The lap now prices the aircraft's height about
its own lap mean (orbit.py ``AIRCRAFT_Z_REF_M``): the lap is flown level and the tip's height is held by the
reel (±9 m per lap) instead.  These tests state that, and that the lap still meets issue 16's wind figures
on the model, closes on itself when propagated, and that the height swing comes back without the term.
"""
import dataclasses

import numpy as np
import pytest

import companion.deliver.orbit as orbit
from companion.deliver.fly import lap_scenario, planning_scenario
from companion.deliver.orbit import lap_metrics
from companion.deliver.plan import DeliveryPlanner
from companion.deliver.report import lap_closure
from towcable.params import load_scenario


def _planner():
    sc = load_scenario("params/scenarios/deliver_1200m_wind.toml")
    sc = dataclasses.replace(sc, wind=dataclasses.replace(sc.wind, velocity_mps=list(sc.wind.forecast_mps)))
    ps = planning_scenario(sc)
    return sc, DeliveryPlanner(ps, lap_nodes=40, lap_scenario=lap_scenario(ps))


def _aircraft_z(dp, lap):
    Z = lap.states(dp.model, np.linspace(0.0, lap.T, 400, endpoint=False))
    return Z[:, dp.model.index["z"]]


@pytest.fixture(scope="module")
def level_lap():
    sc, dp = _planner()
    return sc, dp, dp.solve_lap()


def test_wind_lap_is_flown_level_and_meets_the_wind_figures(level_lap):
    sc, dp, lap = level_lap
    assert lap.success, lap.status
    z = _aircraft_z(dp, lap)
    assert z.max() - z.min() < 2.0
    zg = dp.z_cmd - sc.target.tip_height_m
    m = lap_metrics(dp.model, dp.lap_scenario, lap, sc.target.position_m[:2], zg)
    assert 4.5 < m["tip_height_min_m"] and m["tip_height_max_m"] < 5.5
    assert m["tip_speed_max_mps"] <= sc.target.tip_speed_max_mps
    assert m["tip_distance_max_m"] <= sc.target.dwell_radius_m
    tip_err, ac_err = lap_closure(dp.model, lap)
    assert tip_err < 1.0 and ac_err < 1.0


def test_without_the_height_price_the_wind_lap_swings_the_aircraft(monkeypatch):
    monkeypatch.setattr(orbit, "AIRCRAFT_Z_REF_M", 0.0)
    _, dp = _planner()
    lap = dp.solve_lap()
    assert lap.success, lap.status
    z = _aircraft_z(dp, lap)
    assert z.max() - z.min() > 10.0


def test_a_tip_distance_bound_holds_between_the_nodes_too(level_lap):
    """OrbitProblem(tip_distance_max_m=12): the tip within 12 m of the target at 600 dense samples of the
    lap (Hermite, between the collocation points too), where the priced lap reaches beyond 13 m; the
    bounded lap still closes and keeps the commanded height and the tip-speed limit.  (Flown three times
    and not adopted by the shipped scenario: docs/deliver.md.)"""
    sc, dp, lap = level_lap
    zg = dp.z_cmd - sc.target.tip_height_m
    free = lap_metrics(dp.model, dp.lap_scenario, lap, sc.target.position_m[:2], zg)
    assert free["tip_distance_max_m"] > 13.0
    o = dp.steady_guess()
    P = orbit.OrbitProblem(dp.model, dp.lap_scenario, dp.terrain, dp.eq, N=dp.lap_nodes, direction=dp.direction,
                           period_bounds=(0.5 * o.period_s, 2.0 * o.period_s), tip_distance_max_m=12.0)
    w0 = P.guess(o.zeta, lambda t: np.tile(o.u, (np.size(t), 1)), o.period_s)
    bounded = P.solve(w0, float(o.zeta(0.0)[0, dp.model.index["chi"]]))
    assert bounded.success, bounded.status
    m = lap_metrics(dp.model, dp.lap_scenario, bounded, sc.target.position_m[:2], zg)
    assert m["tip_distance_max_m"] <= 12.0 + 0.05
    assert m["tip_speed_max_mps"] <= sc.target.tip_speed_max_mps
    assert 4.5 < m["tip_height_min_m"] and m["tip_height_max_m"] < 5.5
    tip_err, ac_err = lap_closure(dp.model, bounded)
    assert tip_err < 1.0 and ac_err < 1.0


def test_exit_from_the_wind_lap_keeps_its_airspeed_margin(level_lap, monkeypatch):
    """The exit from half way round the wind lap (43.8 m/s there): every collocation point after the start
    and the propagated exit at least speed_min + exit.AIRSPEED_MARGIN_MPS; without the margin the same exit
    is planned down to ~37 m/s (what the flight then flew under the 36 m/s minimum)."""
    import companion.deliver.exit as exit_mod
    from companion.deliver.envelope import series
    sc, dp, lap = level_lap
    m = dp.model
    z0 = lap.states(m, np.array([0.5 * lap.T]))[0]

    def least(leg):
        _, X, U = leg.collocation()
        ts, zs, _, _ = leg.propagate(m)
        return (series(m, dp.scenario, X[1:], U[1:])["airspeed"].min(),
                series(m, dp.scenario, zs, leg.controls(ts))["airspeed"].min())

    dp._exit = None
    leg = dp.solve_exit(z0)
    assert leg.success, leg.status
    floor = sc.aircraft.speed_min_mps + exit_mod.AIRSPEED_MARGIN_MPS
    assert dp._exit.airspeed_floor(z0) == pytest.approx(floor)
    colloc, prop = least(leg)
    assert colloc >= floor - 1e-3 and prop >= floor - 0.2
    monkeypatch.setattr(exit_mod, "AIRSPEED_MARGIN_MPS", 0.0)
    dp._exit = None
    leg0 = dp.solve_exit(z0)
    assert leg0.success, leg0.status
    assert least(leg0)[0] < floor - 3.0
    dp._exit = None
