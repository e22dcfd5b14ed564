"""A replan that starts outside the airspeed band (companion/planner/airspeed_funnel.py).

The flown aircraft at a replan's start can be slower than the planned band [speed_min + m, speed_max − m]
(it lags the plan; in a tailwind gust its airspeed drops).  The plan must start from that state, as it is,
and come back into the band at the stated recovery rate, not from a state moved into the band:

* the funnel's allowance a(t) against its closed form (0 inside; e₀ + slack at t = 0; 0 from
  (e₀ + slack)/r on);
* on the paper's model in a 9 m/s tailwind, a re-solve from the first plan's state 2 s on with the
  airspeed 3 m/s under the band: it converges; its first node is the given state (V not moved); its
  airspeed, recomputed here from the states (eqs 7-9, |v − w|), stays above the funnel at every
  collocation point, is back in the band from (e₀ + slack)/r on, and starts below the band (the plan does
  not pretend to jump); the replan judge (flight/acceptance.py), which flies the plan's controls on the
  model from that same state, finds no limit broken and a predicted miss under 1 m;
* the old rule, the state clipped into the band (``clip_to_envelope(airspeed=True)``), plans from a state
  3.5 m/s faster than the aircraft's: flown from the true state its controls miss by several metres more.
"""
import dataclasses
import math

import numpy as np
import pytest

from companion.flight.acceptance import ReplanJudge
from companion.planner.airspeed_funnel import FUNNEL_SLACK_MPS, allowance, start_airspeed
from companion.planner.backend import PlannerBackend
from companion.planner.result import collocation_points
from towcable.params import load_scenario

WIND = 9.0          # tailwind along the initial track [m/s]
BELOW = 3.0         # the start's airspeed under the band's lower bound [m/s]


def test_allowance_closed_form():
    r = 1.5
    assert allowance(-1.0, [0.0, 5.0], r).tolist() == [0.0, 0.0]          # inside: nothing
    e0 = 2.0
    t_end = (e0 + FUNNEL_SLACK_MPS) / r
    a = allowance(e0, [0.0, 0.5 * t_end, t_end, 2 * t_end], r)
    assert a == pytest.approx([e0 + FUNNEL_SLACK_MPS, 0.5 * (e0 + FUNNEL_SLACK_MPS), 0.0, 0.0])


def _airspeed(ix, Z, w):
    V, g, c = Z[:, ix["V"]], Z[:, ix["gamma"]], Z[:, ix["chi"]]
    v = np.column_stack([V * np.cos(g) * np.cos(c), V * np.cos(g) * np.sin(c), V * np.sin(g)])
    return np.linalg.norm(v - np.asarray(w), axis=1)


@pytest.fixture(scope="module")
def tail():
    s = load_scenario("params/scenarios/paper.toml")
    chi = math.radians(s.initial.heading_deg)
    w = [WIND * math.cos(chi), WIND * math.sin(chi), 0.0]
    s = dataclasses.replace(s, wind=dataclasses.replace(s.wind, velocity_mps=w))
    be = PlannerBackend(s, nodes=20, cold_wall_s=None, warm_wall_s=None, warm_max_iter=200)
    first = be.solve(be.eq.zeta, 0.0, None, None)
    assert first.success, first.status
    return s, be, first


def _slow_start(s, be, first, t0):
    """The first plan's state at t0 with V lowered along its path until the airspeed is BELOW under the band."""
    ix, w = be.model.index, np.asarray(s.wind.velocity_mps, float)
    z, _ = first.eval(t0)
    z = np.array(z, float)
    lo = s.aircraft.speed_min_mps + s.planner.airspeed_margin_mps
    e = np.array([math.cos(z[ix["gamma"]]) * math.cos(z[ix["chi"]]),
                  math.cos(z[ix["gamma"]]) * math.sin(z[ix["chi"]]), math.sin(z[ix["gamma"]])])
    ew = float(e @ w)
    z[ix["V"]] = ew + math.sqrt(ew * ew - float(w @ w) + (lo - BELOW) ** 2)
    assert start_airspeed(z, ix, w) == pytest.approx(lo - BELOW, abs=1e-9)
    return z, lo


def test_replan_from_below_the_band_starts_where_the_aircraft_is(tail):
    s, be, first = tail
    ix, w = be.model.index, np.asarray(s.wind.velocity_mps, float)
    t0 = 2.0
    z, lo = _slow_start(s, be, first, t0)
    assert be.relaxes_airspeed
    new = be.solve(z, t0, first, first.t_end)
    assert new.success, new.status
    raw = new.raw
    assert raw.X[0, ix["V"]] == pytest.approx(z[ix["V"]], abs=1e-9)          # not moved into the band
    t, X, _ = collocation_points(raw)
    va = _airspeed(ix, X[1:], w)
    r = s.planner.airspeed_recovery_mps2
    funnel = lo - allowance(BELOW, t[1:], r)
    assert np.all(va >= funnel - 1e-3)
    back = t[1:] >= (BELOW + FUNNEL_SLACK_MPS) / r
    assert back.any() and np.all(va[back] >= lo - 1e-3)
    assert va[0] < lo - 0.5                                   # the first point still below: no jump
    judge = ReplanJudge(be.model, s, be.pl.terrain.svd, wind=w)
    aim = np.asarray(s.target.position_m, float)
    v = judge.judge(z, t0, new, first, aim, np.zeros(3))
    assert v["limits"] == [] and v["miss_pred_new_m"] < 1.0, v


def test_the_old_clip_plans_from_a_state_the_aircraft_is_not_in(tail):
    s, be, first = tail
    ix, w = be.model.index, np.asarray(s.wind.velocity_mps, float)
    t0 = 2.0
    z, lo = _slow_start(s, be, first, t0)
    zc = be.clip_to_envelope(z, wind=w, airspeed=True)
    assert start_airspeed(zc, ix, w) == pytest.approx(lo + 0.5, abs=1e-6)      # 3.5 m/s faster
    clipped = be.pl.solve(zc, warm=first.raw, t_now=t0)
    assert clipped.success, clipped.status
    table = be.tabulate(clipped, t0)
    judge = ReplanJudge(be.model, s, be.pl.terrain.svd, wind=w)
    aim = np.asarray(s.target.position_m, float)
    honest = be.solve(z, t0, first, first.t_end)
    m_clip = judge.judge(z, t0, table, first, aim, np.zeros(3))["miss_pred_new_m"]
    m_true = judge.judge(z, t0, honest, first, aim, np.zeros(3))["miss_pred_new_m"]
    assert m_clip > m_true + 3.0, (m_clip, m_true)
