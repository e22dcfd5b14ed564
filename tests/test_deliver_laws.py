"""The delivery's attitude law (companion/deliver/fly.py FollowDelivery) on its own: no link, no vehicle.

In SITL (1200 m line, calm) the aircraft flew 10-11 m below its planned spiral from the descent onto the
orbit on (it follows the planned alpha about the flown path, which nothing pulls back to the planned
height), so the tip came down ahead of the plan and the payload struck the ground at the join.  These
tests state what the law must do about it and that its bank feedback is still its own."""
import math

import numpy as np
import pytest

from companion.deliver.fly import HEIGHT_GAIN, K_CROSS, FollowDelivery
from companion.estimator import state_index
from companion.flight import PlanTable
from companion.flight.laws import Airframe
from companion.flight.schedule import Schedule
from towcable.params import load_scenario

SCN = load_scenario("params/scenarios/deliver_1200m.toml")
IX = state_index(4)
NX = 4 * 4 + 10


def _level_plan(z=1200.0, V=50.0, alpha=0.1):
    """Straight and level northwards at height z [m] for 40 s."""
    t = np.linspace(0.0, 40.0, 801)
    Z = np.zeros((t.size, NX))
    Z[:, IX["x"]] = V * t
    Z[:, IX["z"]] = z
    Z[:, IX["V"]] = V
    Z[:, IX["alpha"]] = alpha
    Z[:, IX["l1"]] = 285.0
    U = np.zeros((t.size, 4))
    U[:, 1] = 0.2
    return PlanTable(t, Z, U)


class _Winch:
    def rate(self, t, plan, est):
        return 0.0


class _Est:
    def __init__(self, zeta):
        self.zeta = zeta
        self.wind = None


def _law():
    s = Schedule()
    s.install(0.0, _level_plan())
    return FollowDelivery(Airframe(SCN, IX), SCN.companion, s, _Winch(), SCN.aircraft.mu_max_deg), s


def _on_plan(s, t, dz=0.0, dy=0.0):
    z, _ = s.active(t).eval(t)
    z = np.array(z, float)
    z[IX["z"]] += dz
    z[IX["y"]] += dy
    return _Est(z)


def test_aircraft_below_its_plan_is_pitched_up_in_proportion():
    """10 m low: the path angle asked rises by path_gain × atan(k_h 10 m / V) (FollowPlan blends the planned
    path angle with the flown one by path_gain); 10 m high: falls by as much (the law without the height
    feedback asks the same pitch either way)."""
    law, s = _law()
    t = 10.0
    on = law.update(t, _on_plan(s, t))[0].pitch
    low = law.update(t, _on_plan(s, t, dz=-10.0))[0].pitch
    high = law.update(t, _on_plan(s, t, dz=10.0))[0].pitch
    want = SCN.companion.path_gain * math.atan(HEIGHT_GAIN * 10.0 / 50.0)
    assert HEIGHT_GAIN > 0
    assert low - on == pytest.approx(want, rel=0.05)
    assert on - high == pytest.approx(want, rel=0.05)


def test_height_gain_of_the_settings_is_kept():
    import dataclasses
    cfg = dataclasses.replace(SCN.companion, height_gain=1.0)
    s = Schedule()
    s.install(0.0, _level_plan())
    law = FollowDelivery(Airframe(SCN, IX), cfg, s, _Winch(), SCN.aircraft.mu_max_deg)
    t = 10.0
    d = law.update(t, _on_plan(s, t, dz=-10.0))[0].pitch - law.update(t, _on_plan(s, t))[0].pitch
    assert d == pytest.approx(cfg.path_gain * math.atan(1.0 * 10.0 / 50.0), rel=0.05)


def test_cross_track_feedback_banks_towards_the_planned_path():
    """5 m left of the planned path (planned path to the right): bank right by K_CROSS × 5 m."""
    law, s = _law()
    t = 10.0
    on = law.update(t, _on_plan(s, t))[0].roll
    left = law.update(t, _on_plan(s, t, dy=-5.0))[0].roll
    assert left - on == pytest.approx(K_CROSS * 5.0, rel=0.05)
