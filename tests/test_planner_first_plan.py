"""The in-flight first plan of a hard turn (issue 12, items 3-4): envelope draw 0 (params/campaigns/envelope.toml,
written by the campaign's own scenario writer) starts 85° right of its target line at 57 m/s, its target 930 m
away inside the 30°-bank turn circle on the left.  With only the 30° guesses the cold solve started from the one
CS path there is, a 270°+ right-hand loop, and its optimum ran link 1 past θ1 = 90° (the singular attitude of
eqs 2-3: cos θ = 0, the mass matrix loses rank) at 18 times the cost; in flight 0 of 234 replans converged.

* The turning guesses (companion/planner/guess.py ``direction_paths``): a direction whose gentle circle holds
  the target turns at the steeper bank instead; the left turn is then the shorter start.
* The elastic first plan from it (N = 20, the coarse mesh the cold starts run on) turns left, converges within
  tf_max with every link below the link-axis trigger (no bound needed), at a fraction of the loop's cost.
* The link-axis bound (planner.py ``away_from_link_axis``): from the old loop start alone the plan that passes
  the trigger is re-solved with |θ_j| ≤ THETA_BOUND_DEG, and a replan warm from it keeps the bound.
"""
import math

import numpy as np
import pytest

from companion.planner import guess
from companion.planner import planner as plmod
from companion.planner.planner import Planner
from towcable.params import load_scenario

ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def draw0(tmp_path_factory):
    from companion.campaign.dispersion import sample_table
    from companion.campaign.scenario_writer import render_run, write_files
    from companion.campaign.spec import load_spec
    spec = load_spec(ROOT / "params" / "campaigns" / "envelope.toml")
    values = sample_table(spec.seed, 1, spec.distributions)[0]
    s = load_scenario(write_files(tmp_path_factory.mktemp("draw0"), render_run(spec, 0, values)))
    assert s.initial.heading_deg == pytest.approx(88.04, abs=0.01)       # the draw this test is about
    assert s.planner.tf_max_s == 120.0
    return s, Planner(s, N=20)


def test_the_target_inside_the_gentle_circle_gets_the_steep_turn_towards_it(draw0):
    s, P = draw0
    target = np.asarray(s.target.position_m)
    gentle, steep = guess.guess_banks(P)
    assert guess.turn_path(P, P.eq.zeta, target, -1, gentle) is None            # inside the 30° circle
    paths = guess.direction_paths(P, P.eq.zeta, target)
    (length, d, path, bank), (other, *_rest) = paths
    assert d == -1 and bank == pytest.approx(steep) and math.degrees(path.turn_rad) < 180.0
    assert length < 0.6 * other                                                 # the right loop is the long way
    w, info = guess.candidates(P, P.eq.zeta, target, 10.0, 120.0)[0]
    assert info["guess"] == "turn left" and info["bank_deg"] == pytest.approx(math.degrees(steep))


def test_draw0_first_plan_turns_left_within_tf_max_away_from_the_link_axis(draw0):
    s, P = draw0
    plan = P.solve(target=s.target.position_m, tip_offset=[0.0, 0.0, 0.0], terminal_weight=s.companion.terminal_weight)
    ix = P.model.index
    peak = P.link_angle_peak_deg(plan)
    print(f"{plan.status} T {plan.T:.2f} s J {plan.cost:.4e} peak |theta| {peak:.1f} deg "
          f"stages {[(st['guess'], st['iterations']) for st in plan.stages]}")
    assert plan.success, plan.status
    assert plan.T <= s.planner.tf_max_s + 1e-6
    assert plan.X[8, ix["chi"]] < plan.X[0, ix["chi"]] - math.radians(20)     # turning left, towards it
    assert peak < plmod.THETA_TRIGGER_DEG and plan.theta_bound_rad is None
    assert plan.cost < 2e-3                                                    # the loop's optimum: 8.4e-3-1.0e-2
    tip = np.array(P.model.tip(plan.X[-1])).ravel()
    assert np.linalg.norm(tip - np.asarray(s.target.position_m)) < 1.0


def test_a_plan_past_the_trigger_is_resolved_within_the_link_axis_bound(draw0, monkeypatch):
    s, P = draw0
    monkeypatch.setattr(guess, "STEEP_BANK_FRACTION", 0.0)        # the 30° guesses alone: the right-hand loop
    plan = P.solve()
    names = [st["guess"] for st in plan.stages]
    print(f"{plan.status} T {plan.T:.2f} s J {plan.cost:.4e} peak {P.link_angle_peak_deg(plan):.1f} deg "
          f"stages {[(st['guess'], st['iterations'], round(st['cost'], 6)) for st in plan.stages]}")
    assert names[0] == "turn right" and names[-1] == "link-axis bound"
    assert plan.success, plan.status
    assert plan.theta_bound_rad == pytest.approx(math.radians(plmod.THETA_BOUND_DEG))
    assert P.link_angle_peak_deg(plan) <= plmod.THETA_BOUND_DEG + 1e-6
    z1 = plan.X[1]                                                 # a replan warm from it, one node on
    again = P.solve(z1, warm=plan, t_now=float(plan.t[1]))
    assert again.theta_bound_rad == plan.theta_bound_rad
    assert P.link_angle_peak_deg(again) <= plmod.THETA_BOUND_DEG + 1e-6
