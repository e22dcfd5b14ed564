"""The replan judge (companion/flight/acceptance.py) flies a replan in the wind the replan was planned in
(the companion's estimate, PlanTable.raw.wind), not its scenario's: a companion told no wind plans in its
estimate, and a judge flying those plans in still air predicted the wind flight's replans ~50 m off their aim
and rejected them for the terrain (main 1f07687: 1 of 44 installed)."""
import numpy as np
import pytest

from towcable.params import load_scenario

WIND = np.array([-0.6, 5.1, 0.0])          # the wind flight's estimate [m/s, x N, y E, z up]


@pytest.fixture(scope="module")
def setup():
    from companion.flight.plan_table import PlanTable
    from companion.model import build
    from companion.model.equilibrium import trim
    from companion.model.simulate import Simulator
    paper = load_scenario("paper")                      # the companion's belief: no wind
    model = build(paper)
    eq = trim(model, paper.initial.speed_mps, paper.initial.position_m[2], paper.initial.heading_deg,
              position_xy=paper.initial.position_m[:2])
    t = np.arange(0.0, 8.0 + 1e-9, 0.05)
    plan = PlanTable(t, np.tile(eq.zeta, (len(t), 1)), np.tile(np.asarray(eq.u, float), (len(t), 1)),
                     raw=type("Raw", (), {"wind": WIND.copy()})())
    # the tow flown in the estimated wind: an RK4 of the model independent of the judge (companion/model)
    Z = Simulator(model.f_w).simulate(eq.zeta, np.asarray(eq.u, float), 0.05, len(t) - 1, 0.0, WIND)
    return paper, model, eq, plan, Z


def test_the_judge_flies_a_replan_in_the_replans_wind(setup):
    from companion.flight.acceptance import ReplanJudge
    from companion.terrain import SVDTerrain
    paper, model, eq, plan, Z = setup
    judge = ReplanJudge(model, paper, SVDTerrain.from_asc(paper.terrain_path))
    aim = np.asarray(model.tip(Z[-1])).ravel()          # where the tip is after 8 s in that wind
    calm = np.asarray(model.tip(judge.fly(eq.zeta, 0.0, plan)[1][-1])).ravel()
    v = judge.judge(eq.zeta, 0.0, plan, plan, aim, np.zeros(3))
    print(f"predicted miss {v['miss_pred_new_m']:.3f} m; calm-air tip {np.linalg.norm(calm - aim):.1f} m off")
    assert np.allclose(judge.wind, WIND)
    assert v["miss_pred_new_m"] < 0.05
    assert np.linalg.norm(calm - aim) > 1.0             # flown in still air the same plan ends metres away
