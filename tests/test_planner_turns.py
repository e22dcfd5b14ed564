"""Turns: the cold solve starts from guesses that already turn the right way (companion/planner/guess.py,
cold.py, dubins.py).

* Geometry: the turn-then-straight path ends on the point it aims at, with the exit heading; the length
  lower bound of the pre-flight check is ≤ both such paths and ≥ the straight distance.
* The turning guess starts exactly on the initial state (position, cable angles) and, the cable trailing
  along the path, brings the tip within 10 m of the target at its T.
* The turn-around (start heading 120° off the target line, turning right is the short way): the in-flight
  first plan — a cold solve with the elastic terminal condition — and the offline hard plan of the same
  state agree (tf within 1.5 s, cost within 2 %, tip on the target within 1 m), both within an iteration
  budget of 100 per solver call, and the plan turns right; the paper's straight guess, given the same budget,
  does not get there.
* A cold solve whose first solver call is cut by its time limit makes no further calls.
"""
import dataclasses
import math

import numpy as np
import pytest

from towcable.params import load_scenario
from companion.planner import guess
from companion.planner.dubins import length_lower_bound, turn_then_straight
from companion.planner.planner import Planner


def test_turn_then_straight_geometry():
    rng = np.random.default_rng(3)
    n_paths = 0
    for _ in range(300):
        p0, chi0 = rng.normal(0, 300, 2), rng.uniform(-4, 4)
        pt, R = rng.normal(0, 800, 2), rng.uniform(50, 400)
        lb = length_lower_bound(p0, chi0, pt[None, :], R)[0]
        assert lb >= np.hypot(*(pt - p0)) - 1e-9
        for d in (+1, -1):
            path = turn_then_straight(p0, chi0, pt, R, d)
            if path is None:
                continue
            n_paths += 1
            x, y, chi = path.at(np.array([0.0, path.radius_m * path.turn_rad, path.length_m]))
            assert np.allclose([x[0], y[0]], p0) and chi[0] == pytest.approx(chi0)
            assert np.hypot(x[2] - pt[0], y[2] - pt[1]) < 1e-6                      # it gets there ...
            assert chi[1] == pytest.approx(chi[2])                                   # ... straight from the exit
            assert math.atan2(pt[1] - y[1], pt[0] - x[1]) == pytest.approx(
                math.atan2(math.sin(chi[1]), math.cos(chi[1])), abs=1e-6)
            assert lb <= path.length_m + 1e-9
    assert n_paths > 400


def _turned(offset_deg, **planner):
    s = load_scenario("params/scenarios/paper.toml")
    (x0, y0, _), (xt, yt, _) = s.initial.position_m, s.target.position_m
    line = math.degrees(math.atan2(yt - y0, xt - x0))
    s = dataclasses.replace(s, initial=dataclasses.replace(s.initial, heading_deg=line + offset_deg))
    return dataclasses.replace(s, planner=dataclasses.replace(s.planner, **planner)) if planner else s


@pytest.fixture(scope="module")
def turn_around():
    s = _turned(-120.0, max_iter=100)
    return s, Planner(s, N=40)


def test_turning_guess_starts_on_the_state_and_trails_the_tip_to_the_target(turn_around):
    s, P = turn_around
    P20 = P.coarse
    target = np.asarray(s.target.position_m)
    ix = P.model.index
    for d in (+1, -1):
        w, T = guess.turning(P20, P.eq.zeta, target, d, math.radians(30.0))
        u = P20.tr.unpack(w)
        keep = [ix["x"], ix["y"], ix["z"], ix["chi"], *ix["theta"], *ix["phi"]]
        assert np.allclose(u["X"][0, keep], P.eq.zeta[keep], atol=1e-9)
        tip = np.array(P.model.tip(u["X"][-1])).ravel()
        assert np.hypot(*(tip[:2] - target[:2])) < 10.0
        assert np.sign(u["X"][5, ix["chi"]] - u["X"][0, ix["chi"]]) == d          # it turns as asked


def _miss(P, plan, target):
    return float(np.linalg.norm(np.array(P.model.tip(plan.X[-1])).ravel() - target))


def test_turn_around_cold_elastic_plan_equals_offline_plan(turn_around):
    s, P = turn_around
    target = np.asarray(s.target.position_m)
    hard = P.solve()
    soft = P.solve(target=target, tip_offset=[0.0, 0.0, 0.0], terminal_weight=0.1)
    assert hard.success, hard.status
    assert soft.success, soft.status
    assert abs(soft.T - hard.T) < 1.5
    assert soft.cost == pytest.approx(hard.cost, rel=2e-2)
    assert _miss(P, hard, target) < 1.0 and _miss(P, soft, target) < 1.0
    chi = P.model.index["chi"]
    assert soft.X[8, chi] > soft.X[0, chi] + math.radians(20)                      # turning right, the short way
    assert all(st["iterations"] <= 100 for st in soft.stages)

    straight = Planner(s, N=40, guess="straight", model=P.model, terrain=P.terrain, eq=P.eq)
    paper = straight.solve(target=target, tip_offset=[0.0, 0.0, 0.0], terminal_weight=0.1)
    as_good = (paper.success and abs(paper.T - hard.T) < 1.5 and _miss(straight, paper, target) < 1.0
               and paper.cost == pytest.approx(hard.cost, rel=2e-2))
    assert not as_good, (paper.status, paper.T, paper.cost)


def test_a_time_limited_cold_solve_stops_at_the_limit():
    """The flight caps each solver call (IPOPT max_wall_time); a cold solve whose first call hits the cap
    makes no further calls (cold.py), so the first plan's wall time stays within the cap, and says so."""
    s = _turned(-40.0)
    P = Planner(s, N=10, ipopt_options={"max_wall_time": 1e-3})
    plan = P.solve(target=s.target.position_m, tip_offset=[0.0, 0.0, 0.0], terminal_weight=0.1)
    assert not plan.success and plan.status == "Maximum_WallTime_Exceeded"
    assert len(plan.stages) == 1
