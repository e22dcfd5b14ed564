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
