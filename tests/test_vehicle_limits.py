"""The planner planned inside the vehicle's pitch limits (companion/vehicle_limits.py ``narrow_pitch``):
with the paper scenario's planner envelope (-30..+25 deg, which its optimum presses against) narrowed
to a vehicle's LIM_PITCH -20..+20 deg, the solved plan's body pitch — recomputed by
``companion.setpoints.euler_from_path``, not by the OCP's expression — stays inside -20..+20 deg and
reaches the new bound (the constraint shapes the plan)."""
import numpy as np

from companion.planner.planner import Planner
from companion.planner.result import collocation_points
from companion.setpoints import euler_from_path
from companion.vehicle_limits import narrow_pitch
from towcable.params import load_scenario


class _Backend:
    def __init__(self, planner):
        self.pl = planner


def test_planner_narrowed_to_the_vehicle_pitch_limits():
    s = load_scenario("params/scenarios/paper.toml")
    P = Planner(s, N=40)
    assert narrow_pitch(_Backend(P), -20.0, 20.0)
    plan = P.solve()
    assert plan.success, plan.status
    _, X, _ = collocation_points(plan)
    i = P.model.index
    pitch = np.degrees([euler_from_path(x[i["gamma"]], x[i["chi"]], x[i["alpha"]], x[i["mu"]])[1] for x in X])
    print(f"\npitch {pitch.min():.2f} .. {pitch.max():.2f} deg")
    assert pitch.min() >= -20.0 - 0.05 and pitch.max() <= 20.0 + 0.05
    assert pitch.min() < -19.5 or pitch.max() > 19.5          # the narrowed bound binds
