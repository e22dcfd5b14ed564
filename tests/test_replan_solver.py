"""The in-flight re-solve kept by benchmarks/replan_solvers.md (warm IPOPT on a coarser mesh,
companion/planner/backend.py ``replan_nodes``) against the full solve (warm IPOPT on the planner's own
mesh, converged) from a state recorded in a lockstep paper flight (the companion's estimate at a replan
launch, flown.npz, predicted to the replan's t_eff with the model as the replanner does).

Tolerances (what the coarse mesh may change; benchmarks/replan_solvers.md): the rendezvous time within
TOL_T_S, the model tip at the rendezvous within TOL_TIP_M of the full solve's, the planned aircraft
position within TOL_PATH_M of its at every sim time of the common horizon (0.4 % of the ~1600 m path:
the coarse mesh's own optimum, not another plan; an unconverged re-solve is tens of metres off)."""
import numpy as np
import pytest

from companion.flight.replanner import straight_prediction
from companion.planner.backend import PlannerBackend
from towcable.params import load_scenario

TOL_T_S = 0.25
TOL_TIP_M = 0.5
TOL_PATH_M = 6.0

S = load_scenario("paper")
TG = np.array(S.target.position_m, float)
# recorded (towcable fly paper --speed 0 --lockstep, 2026-12-16): the estimate at the first plan's launch
# (t = 2.042 s; the plan takes effect at 5.0 s) and the one at a replan's launch (t = 6.783 s, t_eff 7.65 s),
# with the aims (target moved by the low-passed tip bias) the companion planned towards
Z_FIRST = [0.974473, 0.269666, 0.825242, 0.186538, -1899.469971, -182.27858, 500.000031, 300.0, -7.9e-05, -6.7e-05,
           8.8e-05, 2.4e-05, 50.01546, -9e-06, 0.174366, 0.0, 0.082384, -2e-06]
Z_REPLAN = [0.993364, 0.274867, 0.809315, 0.185109, -1666.562744, -141.270279, 498.193542, 300.000549, 0.016179,
            0.004881, -0.012604, -0.0008, 49.440868, -0.059803, 0.174917, 0.000689, 0.060654, 0.008319]
AIM_FIRST = [-991.7514282472902, 1.4842291762135889, -6.586168032000522]
AIM_REPLAN = [-991.760064184458, 1.464136743112179, -6.694319698652517]


@pytest.fixture(scope="module")
def solved():
    # both solves converged (the scenario's max_iter): this compares the meshes' optima; the flight's
    # 30-iteration cap is a setting (benchmarks/replan_solvers.md counts the replans it cuts)
    be = PlannerBackend(S, warm_wall_s=600.0, warm_max_iter=None, cold_wall_s=None,
                        replan_nodes=S.companion.replan_nodes)
    w = S.companion.terminal_weight
    z1 = straight_prediction(np.array(Z_FIRST), 5.0 - 2.042, be.model.index)
    first = be.solve(z1, 5.0, None, None, target=AIM_FIRST, tip_offset=TG - AIM_FIRST, terminal_weight=w)
    z = be.predict(np.array(Z_REPLAN), 6.783, 7.65, first)
    zc, _ = first.eval(7.65)
    for k in ("alpha", "mu"):
        z[be.model.index[k]] = zc[be.model.index[k]]
    kw = dict(target=AIM_REPLAN, tip_offset=list(TG - AIM_REPLAN), terminal_weight=w)
    kept = be.solve(z, 7.65, first, first.t_end, **kw)
    full = be.tabulate(be.pl.solve(be.clip_to_envelope(z), warm=first.raw, t_now=7.65 - 5.0, **kw), 7.65)
    return be, first, kept, full, z1


def test_the_in_flight_mesh_is_the_coarse_one(solved):
    be, first, kept, full, _ = solved
    assert S.companion.replan_solver == "ipopt-coarse"
    assert first.raw.nodes == S.planner.nodes and first.coarse is not None and first.coarse.nodes == be.coarse.N
    assert kept.raw.nodes == S.companion.replan_nodes < S.planner.nodes
    assert kept.success and full.success and full.raw.nodes == S.planner.nodes


def test_kept_solver_matches_the_full_solve(solved):
    be, _, kept, full, _ = solved
    assert abs(kept.t_end - full.t_end) < TOL_T_S
    tip = lambda p: np.array(be.model.tip(p.raw.X[-1])).ravel()      # noqa: E731
    assert np.linalg.norm(tip(kept) - tip(full)) < TOL_TIP_M
    ix = [be.model.index[k] for k in ("x", "y", "z")]
    tt = np.linspace(7.65, min(kept.t_end, full.t_end), 200)
    dev = max(np.linalg.norm(kept.eval(t)[0][ix] - full.eval(t)[0][ix]) for t in tt)
    print(f"dT {kept.t_end - full.t_end:.3f} s, tip {np.linalg.norm(tip(kept) - tip(full)):.3f} m, path {dev:.3f} m")
    assert dev < TOL_PATH_M


def test_real_time_first_plan_starts_warm_from_the_prepared_plan(solved):
    """The first plan (real time and, since the first plan is prepared in both modes, lockstep) is a
    warm re-solve from the plan prepared before the flight.  The rendezvous problem has more than one
    local optimum (with the approach bound's C² ramp the warm and the cold solve arrive 0.6 s apart):
    the warm start must reach the same aim and must not settle on a worse optimum than the cold solve
    from the same state (no wall limit)."""
    be, first, _, _, z1 = solved
    be.prepared = None
    prepared = be.prepare(S.companion)
    assert prepared is not None and prepared.success
    assert prepared.t0 == pytest.approx(S.companion.start_s + S.companion.first_latency_s)
    try:
        rt = be.solve(z1, 5.0, None, None, target=AIM_FIRST, tip_offset=TG - AIM_FIRST,
                      terminal_weight=S.companion.terminal_weight)
    finally:
        be.prepared = None
    assert rt.success and rt.coarse is not None
    print(f"\nwarm t_end {rt.t_end:.3f} cost {rt.cost:.6g}; cold t_end {first.t_end:.3f} cost {first.cost:.6g}")
    assert rt.cost <= first.cost * (1.0 + 1e-3)
    tip = lambda p: np.array(be.model.tip(p.raw.X[-1])).ravel()      # noqa: E731
    assert np.linalg.norm(tip(rt) - tip(first)) < TOL_TIP_M


def test_a_replan_from_a_plan_without_its_coarse_copy_starts_from_its_primal(solved):
    """A first plan whose coarse re-solve failed (``coarse`` None): the replan on the coarse mesh starts
    from the N-interval plan's primal alone (its duals belong to the other mesh) and still converges."""
    import dataclasses
    be, first, kept, _, _ = solved
    bare = dataclasses.replace(first, coarse=None)
    z = kept.raw.X[0]
    again = be.solve(z, 7.65, bare, bare.t_end, target=AIM_REPLAN, tip_offset=list(TG - AIM_REPLAN),
                     terminal_weight=S.companion.terminal_weight)
    assert again.success and again.raw.nodes == S.companion.replan_nodes
    assert abs(again.t_end - kept.t_end) < TOL_T_S
