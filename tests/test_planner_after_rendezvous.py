"""The tip after the rendezvous (companion/planner/ocp.py "After the rendezvous"): a tip that arrives sinking
keeps its floor for planner.tip_lookahead_s more at its sink rate of t_f.

On the paper scenario (N = 20), the in-flight re-solve 5 s before the rendezvous (elastic terminal weight,
as the companion flies it) arrives sinking; with the row, its terminal state satisfies
clear − floor + τ ż_tip ≥ 0 with the row active; with the row freed (its lower bound −∞ at solve time), the
same re-solve sinks faster and breaks it — so the row is what shapes the arrival.  Flown on the model past
t_f with the plan's last controls (the replan judge's propagation, flight/acceptance.py), the constrained
tip stays above its floor (payload radius + payload_clearance_m) for the judge's 0.5 s.  The tip's height
and vertical velocity are recomputed here from the model's node positions and velocities (eqs 2-3).
"""
import numpy as np
import pytest

from companion.flight.acceptance import TAIL_S, ReplanJudge
from companion.planner.backend import PlannerBackend
from companion.planner.ocp import tip_floor_m
from towcable.params import load_scenario


@pytest.fixture(scope="module")
def paper20():
    s = load_scenario("params/scenarios/paper.toml")
    be = PlannerBackend(s, nodes=20, cold_wall_s=None, warm_wall_s=None, warm_max_iter=200)
    first = be.solve(be.eq.zeta, 0.0, None, None)
    assert first.success, first.status
    return s, be, first


def _arrival(be, plan):
    m = be.model
    tip = np.array(m.tip(plan.raw.X[-1])).ravel()
    vz = float(np.array(m.node_velocities(plan.raw.X[-1]))[2, m.n])
    agl = tip[2] - float(be.pl.terrain.svd.height(tip[0], tip[1]))
    return agl, vz


def test_a_sinking_arrival_keeps_the_floor_for_the_look_ahead(paper20):
    s, be, first = paper20
    floor = tip_floor_m(s)
    t0 = first.t_end - 5.0
    z, _ = first.eval(t0)
    tw = s.companion.terminal_weight
    held = be.solve(np.array(z), t0, first, first.t_end, terminal_weight=tw)
    assert held.success, held.status
    agl, vz = _arrival(be, held)
    tau = s.planner.tip_lookahead_s
    assert tau > 0
    look = agl - floor + tau * vz
    assert vz < -0.3 and -1e-4 <= look < 1e-3, (agl, vz, look)      # arrives sinking, the row active
    judge = ReplanJudge(be.model, s, be.pl.terrain.svd)
    t, Z, _ = judge.fly(np.array(z), t0, held)
    tips = np.asarray(be.model.tip.map(len(Z))(np.asarray(Z).T)).T
    after = t >= held.t_end - 1e-9
    h = be.pl.terrain.svd.height(tips[after, 0], tips[after, 1])
    assert t[after][-1] - held.t_end == pytest.approx(TAIL_S, abs=0.06)
    assert np.min(tips[after, 2] - h) >= floor

    rows = [i for i, n in enumerate(be.pl.tr.g_names) if n.startswith("tip_clear_after(tf)")]
    assert len(rows) == 1
    keep = be.pl.tr.lbg[rows].copy()
    try:
        be.pl.tr.lbg[rows] = -np.inf
        free = be.solve(np.array(z), t0, first, first.t_end, terminal_weight=tw)
    finally:
        be.pl.tr.lbg[rows] = keep
    assert free.success, free.status
    agl_f, vz_f = _arrival(be, free)
    assert vz_f < vz and agl_f - floor + tau * vz_f < -0.05, (agl_f, vz_f)
