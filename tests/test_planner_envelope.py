"""The planner's attitude envelope and terminal recovery (companion/planner/ocp.py "Attitude and recovery").

* paper scenario with the default bounds: the body pitch attitude — recomputed here by
  ``companion.setpoints.euler_from_path`` (the Euler decomposition the flight code commands), not by the
  OCP's expression — lies in [pitch_min, pitch_max] at every collocation point; γ(t_f) ≥ gamma_final_min;
  the aircraft's height above the terrain at t_f (companion's numpy terrain) covers the pull-out height;
* the same scenario with the bounds opened (pitch ±89°, γ(t_f) ≥ −60°, a 10 g pull-out) violates the
  default pitch and γ(t_f) bounds: the constraints are what shape the plan (the test could fail);
* a demanding pull-out (n = 1.1) makes the recovery height bind at t_f, and it holds.
"""
import dataclasses
import math

import numpy as np
import pytest

from towcable.params import load_scenario
from companion.planner.planner import Planner
from companion.planner.result import collocation_points, evaluate
from companion.setpoints import euler_from_path

G0 = 9.80665


def _scenario(**planner):
    s = load_scenario("params/scenarios/paper.toml")
    return dataclasses.replace(s, planner=dataclasses.replace(s.planner, **planner)) if planner else s


def _pitch_deg(P, X):
    i = P.model.index
    return np.degrees([euler_from_path(x[i["gamma"]], x[i["chi"]], x[i["alpha"]], x[i["mu"]])[1] for x in X])


def _recovery(P, s, plan, n_pullup):
    """(height above terrain at t_f, height the pull-out needs) [m], from the companion's numpy terrain."""
    from companion.terrain import SVDTerrain
    from towcable.terrain_io import read_asc
    i = P.model.index
    xf = plan.X[-1]
    agl = xf[i["z"]] - float(SVDTerrain(read_asc(s.terrain_path)).height(xf[i["x"]], xf[i["y"]]))
    V, gam = xf[i["V"]], xf[i["gamma"]]
    need = s.aircraft.clearance_m + V ** 2 / (G0 * (n_pullup - 1)) * (1 - math.cos(gam))
    return agl, need


@pytest.fixture(scope="module")
def default_bounds():
    s = _scenario()
    P = Planner(s, N=40)
    return s, P, P.solve()


def test_plan_respects_pitch_envelope_and_terminal_recovery(default_bounds):
    s, P, plan = default_bounds
    pl = s.planner
    assert plan.success, plan.status
    m, _ = evaluate(P, plan)
    assert m["tip_miss_m"] < 0.01 and m["max_propagation_error_m"] < 1.0
    _, X, _ = collocation_points(plan)
    pitch = _pitch_deg(P, X[1:])                         # node 0 is the fixed initial state
    assert pitch.min() >= pl.pitch_min_deg - 0.05
    assert pitch.max() <= pl.pitch_max_deg + 0.05
    gam_f = math.degrees(plan.X[-1, P.model.index["gamma"]])
    assert gam_f >= pl.gamma_final_min_deg - 0.05
    agl, need = _recovery(P, s, plan, pl.pullup_load_factor)
    assert agl >= need - 0.5


def test_open_bounds_violate_the_default_envelope():
    d = _scenario().planner
    # approach_radius_m = 0, airspeed_margin_mps = 0, tip_lookahead_s = 0: the approach bound (tip sink <= 2 m/s
    # near the target), the airspeed margin and the tip's look-ahead past t_f themselves shorten the dive these
    # bounds are there to stop; without them, open bounds show what the envelope holds back
    s = _scenario(pitch_min_deg=-89.0, pitch_max_deg=89.0, gamma_final_min_deg=-60.0, pullup_load_factor=10.0,
                  approach_radius_m=0.0, airspeed_margin_mps=0.0, tip_lookahead_s=0.0)
    P = Planner(s, N=40)
    plan = P.solve()
    assert plan.success, plan.status
    _, X, _ = collocation_points(plan)
    pitch = _pitch_deg(P, X[1:])
    assert pitch.min() < d.pitch_min_deg - 0.5 and pitch.max() > d.pitch_max_deg + 2.0
    assert math.degrees(plan.X[-1, P.model.index["gamma"]]) < d.gamma_final_min_deg - 5.0


def test_demanding_pullout_makes_recovery_height_bind():
    n = 1.1
    s = _scenario(pullup_load_factor=n)
    P = Planner(s, N=40)
    plan = P.solve()
    assert plan.success, plan.status
    agl, need = _recovery(P, s, plan, n)
    assert agl >= need - 0.5
    assert agl < need + 1.0                              # active: it is what sets the terminal state
