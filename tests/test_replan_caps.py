"""The in-flight warm re-solve converges within the flight's iteration cap from a recorded replan state.

State (towcable fly paper --speed 0 --lockstep, main 40fcaf8, 2026-12-16): the companion's estimate at the
first plan's launch (t = 2.917 s, plan effective at 6.0 s) and at a replan's launch (t = 7.433 s, t_eff
8.0 s), with the aims the companion planned towards.  The replan is warm from the first plan's copy on the
in-flight mesh (N = replan_nodes), as the flight does, with the flight's limits (warm_max_iter = 30).
With the approach sink-rate bound relaxed by a C¹ ramp over 1.5 R_a (3s² − 2s³, its Hessian jumping
where the tip's collocation points cross R_a) this re-solve was cut at 30 iterations, and so was every
replan of that flight from t_eff 6.5 to 12.0 s; with the C² ramp (ocp.approach_sink_allowed)
it converges.  The converged plan keeps what the constraint guarantees: the sink rate
≤ tip_vz_final_max_mps wherever the tip is within R_a."""
import numpy as np
import pytest

from companion.flight.replanner import straight_prediction
from companion.planner.backend import PlannerBackend
from companion.planner.ocp import APPROACH_RAMP_END, APPROACH_SINK_FAR_MPS, approach_sink_allowed, smootherstep
from towcable.params import load_scenario

S = load_scenario("paper")
TG = np.array(S.target.position_m, float)
Z_FIRST = [0.97476, 0.269695, 0.824916, 0.186492, -1856.388062, -174.689087, 500.000061, 300.0, 0.00099,
           0.000193, -0.001116, -0.000156, 50.012491, -6e-06, 0.174302, 0.0, 0.082387, 3.5e-05]
T_FIRST_EST, T_FIRST = 2.917, 6.0
Z_REPLAN = [0.989011, 0.273284, 0.811265, 0.18486, -1634.668701, -135.675888, 499.125305, 300.000366, 0.013695,
            0.00382, -0.013139, -0.001488, 48.926443, -0.034742, 0.174499, 0.000427, 0.069285, 0.006472]
T_REPLAN_EST, T_REPLAN = 7.433, 8.0
AIM_REPLAN = [-991.7817427342477, 1.4989292742451348, -6.659796389247083]


@pytest.fixture(scope="module")
def replan():
    c = S.companion
    be = PlannerBackend(S, warm_wall_s=600.0, warm_max_iter=c.warm_max_iter, cold_wall_s=None,
                        replan_nodes=c.replan_nodes)
    z1 = straight_prediction(np.array(Z_FIRST), T_FIRST - T_FIRST_EST, be.model.index)
    first = be.solve(z1, T_FIRST, None, None, target=list(TG), tip_offset=[0.0] * 3, terminal_weight=c.terminal_weight)
    assert first.success and first.coarse is not None
    z = be.predict(np.array(Z_REPLAN), T_REPLAN_EST, T_REPLAN, first)
    zc, _ = first.eval(T_REPLAN)
    for k in ("alpha", "mu"):
        z[be.model.index[k]] = zc[be.model.index[k]]
    kept = be.solve(z, T_REPLAN, first, first.t_end, target=AIM_REPLAN, tip_offset=list(TG - AIM_REPLAN),
                    terminal_weight=c.terminal_weight)
    return be, kept, first, z


def test_the_warm_replan_converges_within_the_flights_iteration_cap(replan):
    be, kept, *_ = replan
    print(f"{kept.iterations} iterations, {kept.status}")
    assert kept.raw.nodes == S.companion.replan_nodes
    assert kept.success, f"{kept.status} after {kept.iterations} iterations (cap {S.companion.warm_max_iter})"
    assert kept.iterations <= S.companion.warm_max_iter


def _with_cap(be, cap, *args, **kw):
    """be.solve with the in-flight solver's iteration limit set to ``cap`` for this call."""
    pl = be.coarse
    old = pl.extra_opts["max_iter"]
    pl.extra_opts["max_iter"] = cap
    pl._solvers.pop("warm", None)
    try:
        return be.solve(*args, **kw)
    finally:
        pl.extra_opts["max_iter"] = old
        pl._solvers.pop("warm", None)


def test_a_replan_cut_at_its_cap_hands_its_progress_to_the_next(replan):
    """[companion] replan_warm = 'newest' (flight/replanner.py ``_warm_start``): a re-solve cut at its
    iteration limit is the next re-solve's warm start.  From the cut iterate the same problem converges to
    the same optimum, and the next launch's problem (the state 0.5 s on) converges in fewer iterations
    from it than from the plan being flown (16 against 21 measured): the iterations add up."""
    be, kept, first, z = replan
    c = S.companion
    kw = dict(target=AIM_REPLAN, tip_offset=list(TG - AIM_REPLAN), terminal_weight=c.terminal_weight)
    cut = _with_cap(be, 5, z, T_REPLAN, first, first.t_end, **kw)
    assert not cut.success and cut.iterations == 5 and np.all(np.isfinite(cut.raw.w))
    resumed = be.solve(z, T_REPLAN, cut, first.t_end, **kw)
    assert resumed.success and resumed.cost == pytest.approx(kept.cost, rel=1e-6)
    z2 = be.predict(z, T_REPLAN, T_REPLAN + 0.5, first)
    from_flown = be.solve(z2, T_REPLAN + 0.5, first, first.t_end, **kw)
    from_cut = be.solve(z2, T_REPLAN + 0.5, cut, first.t_end, **kw)
    print(f"0.5 s on: {from_flown.iterations} iterations from the flown plan, {from_cut.iterations} from the cut one")
    assert from_flown.success and from_cut.success
    assert from_cut.cost == pytest.approx(from_flown.cost, rel=1e-6)
    assert from_cut.iterations < from_flown.iterations


def test_the_converged_replan_keeps_the_approach_sink_bound(replan):
    be, kept, *_ = replan
    plan, m = kept.raw, be.model
    Ra, vz_max = S.planner.approach_radius_m, S.planner.tip_vz_final_max_mps
    aim = np.array(AIM_REPLAN)
    inside = 0
    for x in np.vstack([plan.X[1:], plan.Xm]):
        tip = np.array(m.tip(x)).ravel()
        if np.hypot(*(tip[:2] - aim[:2])) <= Ra:
            inside += 1
            vz = float(np.array(m.node_velocities(x))[2, m.n])
            assert vz >= -vz_max - 1e-4
    assert inside >= 2          # the bound is exercised: collocation points of the approach are inside R_a


def test_smootherstep_is_a_c2_ramp():
    s = np.linspace(0.0, 1.0, 2001)
    S2 = smootherstep(s)
    assert S2[0] == 0.0 and S2[-1] == pytest.approx(1.0) and np.all(np.diff(S2) >= 0)
    h = 1e-4
    for e in (0.0, 1.0):        # first and second derivatives vanish at both ends (central differences)
        d1 = (smootherstep(e + h) - smootherstep(e - h)) / (2 * h)
        d2 = (smootherstep(e + h) - 2 * smootherstep(e) + smootherstep(e - h)) / h ** 2
        assert abs(d1) < 1e-6 and abs(d2) < 1e-3


def test_the_approach_bound_is_exact_inside_the_radius_and_c2():
    Ra, vz = S.planner.approach_radius_m, S.planner.tip_vz_final_max_mps
    d = np.linspace(0.0, 3.0 * Ra, 6001)
    a = np.array([float(approach_sink_allowed(x * x, Ra, vz)) for x in d])
    assert np.all(a[d <= Ra] == vz) and np.all(np.diff(a) >= -1e-12)
    assert np.all(a[d >= APPROACH_RAMP_END * Ra] == pytest.approx(APPROACH_SINK_FAR_MPS))
    # C²: the second difference in d has no jump at either end of the ramp (the C¹ ramp 3s² − 2s³: a jump
    # of 0.45 and 1.0 of the largest second difference)
    h = d[1] - d[0]
    a2 = np.diff(a, 2) / h ** 2
    for edge in (Ra, APPROACH_RAMP_END * Ra):
        k = int(round(edge / h)) - 1
        assert abs(a2[k + 2] - a2[k - 2]) < 0.05 * np.abs(a2).max()
