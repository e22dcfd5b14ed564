"""The tip-guidance planner on the paper scenario (companion/planner): physics checks, not snapshots.

* paper scenario: the collocated tip lands on the target (eqs 34-36) within 1 cm, and integrating the
  model's own ζ̇ = f(ζ, u(t)) (RK4, companion/model/simulate.py) with the planned controls keeps the tip within 1 m of the
  collocated tip (an independent check of the transcription); l̇1(tf) = 0 (eq 37) and every bound holds;
* J splits into eq. (29) and the throttle regulariser, recomputed here from the controls by an
  independent quadrature;
* warm start from the optimum converges in a handful of iterations;
* ridge active (aircraft starting 100 m lower, so the tip must be lifted over the ridge): min tip
  clearance outside the exemption radius >= z_tol + planner.clearance_margin_m (what the planner keeps)
  within solver tolerance, and the constraint binds.
"""
import dataclasses

import numpy as np
import pytest

from towcable.params import load_scenario
from companion.planner.planner import Planner
from companion.planner.result import control_at, evaluate, min_clearance, collocation_points


@pytest.fixture(scope="module")
def paper():
    s = load_scenario("params/scenarios/paper.toml")
    P = Planner(s, N=40)
    plan = P.solve()
    return s, P, plan


def test_paper_scenario_tip_on_target_and_propagation(paper):
    s, P, plan = paper
    assert plan.success, plan.status
    m, prop = evaluate(P, plan)
    assert m["tip_miss_m"] < 0.01
    assert m["max_propagation_error_m"] < 1.0
    assert m["propagated_tip_miss_m"] < 1.0
    idx = P.model.index
    assert abs(plan.X[-1, idx["l1dot"]]) < 1e-6                              # eq 37
    assert s.planner.tf_min_s - 1e-6 <= plan.T <= s.planner.tf_max_s + 1e-6
    ac = s.aircraft
    _, X, U = collocation_points(plan)
    assert np.all(np.degrees(X[:, idx["alpha"]]) <= ac.alpha_max_deg + 1e-6)
    assert np.all(np.abs(np.degrees(X[:, idx["mu"]])) <= ac.mu_max_deg + 1e-6)
    assert np.all((U[:, 1] >= ac.eta_min - 1e-6) & (U[:, 1] <= ac.eta_max + 1e-6))
    assert np.all(X[:, idx["V"]] >= ac.speed_min_mps - 1e-6)
    # the payload's floor (radius + payload_clearance_m) everywhere, inside the exemption radius too, and
    # the approach from level: the tip's sink rate within approach_radius_m of the target
    from companion.planner.ocp import tip_floor_m
    from companion.terrain import SVDTerrain
    terr = SVDTerrain.from_asc(s.terrain_path)
    tips = np.array([np.asarray(P.model.tip(x)).ravel() for x in X])
    vz = np.array([float(np.asarray(P.model.node_velocities(x))[2, P.model.n]) for x in X])
    assert np.all(tips[:, 2] - terr.height(tips[:, 0], tips[:, 1]) >= tip_floor_m(s) - 1e-3)
    near = np.hypot(*(tips[:, :2] - np.asarray(s.target.position_m[:2])).T) <= s.planner.approach_radius_m
    assert near.sum() >= 2 and np.all(vz[near] >= -s.planner.tip_vz_final_max_mps - 1e-3)
    # cost parts recomputed independently (fine trapezoid of the interpolated controls)
    t = np.linspace(0, plan.T, 20001)
    u = control_at(plan, t)
    j29 = np.trapezoid(0.5 * (u[:, 0] ** 2 + u[:, 2] ** 2 + u[:, 3] ** 2), t)
    jthr = np.trapezoid(s.planner.throttle_weight * (u[:, 1] - P.eq.u[1]) ** 2, t)
    assert plan.cost_without_regulariser == pytest.approx(j29, rel=2e-2, abs=1e-7)
    assert plan.cost == pytest.approx(j29 + jthr, rel=2e-2, abs=1e-7)


def test_warm_start_from_optimum_converges_fast(paper):
    s, P, plan = paper
    again = P.solve(warm=plan)
    assert again.success
    assert again.iterations <= 5
    assert again.cost == pytest.approx(plan.cost, rel=1e-2)


def test_ridge_clearance_holds_and_binds():
    s = load_scenario("params/scenarios/paper.toml")
    s = dataclasses.replace(s, initial=dataclasses.replace(s.initial, position_m=[-2000.0, -200.0, 400.0]))
    P = Planner(s, N=40)
    plan = P.solve()
    assert plan.success, plan.status
    _, X, _ = collocation_points(plan)
    # the companion's numpy SVD terrain (same surface as the constraint's CasADi spline)
    from companion.terrain import SVDTerrain
    from towcable.terrain_io import read_asc
    terr = SVDTerrain(read_asc(s.terrain_path))
    mc = min_clearance(P.model, terr.height, s, X)
    z_tol = s.target.terrain_tolerance_m + s.planner.clearance_margin_m      # required + the tracking margin
    assert mc["tip"] >= z_tol - 1e-3
    assert mc["tip"] < z_tol + 0.5          # the ridge is what shapes this plan
    assert mc["aircraft"] >= s.aircraft.clearance_m - 1e-3


def test_tip_offset_moves_the_clearance_to_the_true_tip():
    """In flight the planner is told the measured tip bias (true tip - model tip, ``tip_offset``): the
    clearance of eq. (38) is then imposed on the true tip.  On the ridge case above, a true tip 3 m
    above the model's lets the model's tip pass 3 m lower over the ridge — the constraint still binds,
    now at z_tol + margin - 3 m for the model tip (z_tol + margin for the true one) — and the terminal condition is on
    the model tip at the target it is given."""
    s = load_scenario("params/scenarios/paper.toml")
    s = dataclasses.replace(s, initial=dataclasses.replace(s.initial, position_m=[-2000.0, -200.0, 400.0]))
    P = Planner(s, N=40)
    off = np.array([0.0, 0.0, 3.0])
    target = np.asarray(s.target.position_m) - off
    plan = P.solve(target=target, tip_offset=off)
    assert plan.success, plan.status
    _, X, _ = collocation_points(plan)
    from companion.terrain import SVDTerrain
    from towcable.terrain_io import read_asc
    terr = SVDTerrain(read_asc(s.terrain_path))
    mc = min_clearance(P.model, terr.height, s, X)
    z_tol = s.target.terrain_tolerance_m + s.planner.clearance_margin_m
    assert z_tol - 3.0 - 1e-3 <= mc["tip"] < z_tol - 3.0 + 0.5
    tip_f = np.array(P.model.tip(plan.X[-1])).ravel()
    assert np.linalg.norm(tip_f - target) < 0.01


def test_elastic_terminal_condition(paper):
    """In-flight re-solves may price the tip's miss (½ w |tip(tf) − target|², eqs 34-36 freed) instead of
    demanding it: where the hard problem is feasible the elastic optimum is the hard one (miss < 1 cm,
    the same cost); where it is not (a 15 s horizon for a rendezvous ~30 s away) the hard solve fails,
    the elastic one returns a plan that meets every other constraint, ends at the latest allowed time,
    and misses less the more the miss is priced."""
    s, P, hard = paper
    soft = P.solve(terminal_weight=0.1)
    assert soft.success, soft.status
    miss = np.linalg.norm(np.array(P.model.tip(soft.X[-1])).ravel() - s.target.position_m)
    assert miss < 0.01
    assert soft.cost == pytest.approx(hard.cost, rel=1e-3)
    assert soft.cost_parts["terminal_miss"] < 1e-6

    short = dataclasses.replace(s, planner=dataclasses.replace(s.planner, tf_max_s=15.0, max_iter=150))
    P2 = Planner(short, N=20)
    assert not P2.solve().success                       # the hard problem: unreachable
    misses = []
    for w in (0.01, 1.0):
        p = P2.solve(terminal_weight=w)
        assert p.success, (w, p.status)
        assert p.max_violation < 1e-6                   # dynamics, bounds, clearance, envelope all hold
        assert p.T == pytest.approx(15.0, abs=1e-3)     # as close as it may get: all the time there is
        misses.append(np.linalg.norm(np.array(P2.model.tip(p.X[-1])).ravel() - s.target.position_m))
    assert 100.0 < misses[1] <= misses[0] + 1e-6
