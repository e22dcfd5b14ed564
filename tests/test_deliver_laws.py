"""The delivery's attitude law (companion/deliver/fly.py FollowDelivery) on its own: no link, no vehicle.

In SITL (1200 m line, calm) the aircraft flew 10-11 m below its planned spiral from the descent onto the
orbit on (it follows the planned alpha about the flown path, which nothing pulls back to the planned
height), so the tip came down ahead of the plan and the payload struck the ground at the join.  These
tests state what the law must do about it and that its bank feedback is still its own."""
import math

import numpy as np
import pytest

from companion.deliver.fly import ALPHA_GUARD_DEG, HEIGHT_GAIN, HEIGHT_GAMMA_MAX_DEG, K_CROSS, FollowDelivery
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
    return FollowDelivery(Airframe(SCN, IX), SCN.companion, s, _Winch(), SCN.aircraft.mu_max_deg, SCN.aircraft.alpha_stall_deg), s


def _on_plan(s, t, dz=0.0, dy=0.0):
    z, _ = s.active(t).eval(t)
    z = np.array(z, float)
    z[IX["z"]] += dz
    z[IX["y"]] += dy
    return _Est(z)


def test_aircraft_below_its_plan_is_pitched_up_in_proportion():
    """4 m low: the path angle asked rises by path_gain × atan(k_h 4 m / V) (FollowPlan blends the planned
    path angle with the flown one by path_gain); 4 m high: falls by as much (the law without the height
    feedback asks the same pitch either way)."""
    law, s = _law()
    t = 10.0
    on = law.update(t, _on_plan(s, t))[0].pitch
    low = law.update(t, _on_plan(s, t, dz=-4.0))[0].pitch
    high = law.update(t, _on_plan(s, t, dz=4.0))[0].pitch
    want = SCN.companion.path_gain * math.atan(HEIGHT_GAIN * 4.0 / 50.0)
    assert HEIGHT_GAIN > 0 and math.degrees(math.atan(HEIGHT_GAIN * 4.0 / 50.0)) < HEIGHT_GAMMA_MAX_DEG
    assert low - on == pytest.approx(want, rel=0.05)
    assert on - high == pytest.approx(want, rel=0.05)


def test_height_feedback_is_bounded_and_never_pulls_up_near_the_stall():
    """40 m low: at most HEIGHT_GAMMA_MAX_DEG of path angle (× path_gain); with α estimated within
    ALPHA_GUARD_DEG of the stall no pull-up at all — but still the push-over of an aircraft too high."""
    law, s = _law()
    t = 10.0
    pg = SCN.companion.path_gain
    on = law.update(t, _on_plan(s, t))[0].pitch
    assert law.update(t, _on_plan(s, t, dz=-40.0))[0].pitch - on == pytest.approx(
        pg * math.radians(HEIGHT_GAMMA_MAX_DEG), rel=0.05)
    near = math.radians(SCN.aircraft.alpha_stall_deg - ALPHA_GUARD_DEG + 0.5)
    e_on, e_low, e_high = _on_plan(s, t), _on_plan(s, t, dz=-10.0), _on_plan(s, t, dz=10.0)
    for e in (e_on, e_low, e_high):
        e.zeta[IX["alpha"]] = near
    p_on = law.update(t, e_on)[0].pitch
    assert law.update(t, e_low)[0].pitch == pytest.approx(p_on, abs=1e-9)
    assert law.update(t, e_high)[0].pitch < p_on - 0.01


def test_height_gain_of_the_settings_is_kept():
    import dataclasses
    cfg = dataclasses.replace(SCN.companion, height_gain=1.0)
    s = Schedule()
    s.install(0.0, _level_plan())
    law = FollowDelivery(Airframe(SCN, IX), cfg, s, _Winch(), SCN.aircraft.mu_max_deg, SCN.aircraft.alpha_stall_deg)
    t = 10.0
    d = law.update(t, _on_plan(s, t, dz=-2.0))[0].pitch - law.update(t, _on_plan(s, t))[0].pitch
    assert d == pytest.approx(cfg.path_gain * math.atan(1.0 * 2.0 / 50.0), rel=0.05)


def test_cross_track_feedback_banks_towards_the_planned_path():
    """5 m left of the planned path (planned path to the right): bank right by K_CROSS × 5 m."""
    law, s = _law()
    t = 10.0
    on = law.update(t, _on_plan(s, t))[0].roll
    left = law.update(t, _on_plan(s, t, dy=-5.0))[0].roll
    assert left - on == pytest.approx(K_CROSS * 5.0, rel=0.05)


class _Segment:
    """A DeliveryPlan stand-in: every time in one segment."""
    def __init__(self, name):
        self.name = name

    def segment_at(self, t):
        return self.name


def _segment_law(segment, V=50.0):
    s = Schedule()
    p = _level_plan(V=V)
    s.install(0.0, PlanTable(p.t, p.Z, p.U, raw=_Segment(segment)))
    return FollowDelivery(Airframe(SCN, IX), SCN.companion, s, _Winch(), SCN.aircraft.mu_max_deg,
                          SCN.aircraft.alpha_stall_deg), s


def test_exit_guard_full_throttle_no_pull_up_and_a_push_down_when_slow():
    """In the exit (the wind flight's pull-up went to 33.8 m/s): an aircraft 1 m/s under the airspeed band's
    bottom gets full throttle, no height-feedback pull-up however low it is, and its path angle pushed down
    by airspeed_guard_gain per m/s; in the dwell the same estimate leaves the plan's throttle alone."""
    from companion.deliver.fly import EXIT_GUARD_RAMP_MPS
    lo = Airframe(SCN, IX).airspeed_band_mps[0]
    slow = lo - 1.0
    ex, s = _segment_law("exit", V=slow)
    dw, s2 = _segment_law("dwell", V=slow)
    t = 10.0
    e_on = _on_plan(s, t)
    sp_dwell = dw.update(t, _on_plan(s2, t))[0]
    sp_exit = ex.update(t, e_on)[0]
    assert sp_dwell.thrust == pytest.approx(0.2, abs=1e-9)
    assert sp_exit.thrust == pytest.approx(SCN.aircraft.eta_max, abs=1e-9)
    push = math.radians(SCN.companion.airspeed_guard_gain_deg_per_mps) * 1.0      # after the path blend: all of it
    assert sp_dwell.pitch - sp_exit.pitch == pytest.approx(push, rel=0.05)
    # 20 m under its plan: the dwell law pulls up, the slow exit does not
    low_d, low_x = _on_plan(s2, t, dz=-20.0), _on_plan(s, t, dz=-20.0)
    assert dw.update(t, low_d)[0].pitch > sp_dwell.pitch + 0.01
    assert ex.update(t, low_x)[0].pitch == pytest.approx(sp_exit.pitch, abs=1e-9)
    # fast enough (above the ramp): the exit flies the plan's throttle and the height feedback again
    fast, s3 = _segment_law("exit", V=lo + EXIT_GUARD_RAMP_MPS + 1.0)
    assert fast.update(t, _on_plan(s3, t))[0].thrust == pytest.approx(0.2, abs=1e-9)
    assert fast.update(t, _on_plan(s3, t, dz=-20.0))[0].pitch > fast.update(t, _on_plan(s3, t))[0].pitch + 0.01


def test_no_steeper_bank_than_the_plan_while_low_or_near_the_stall():
    """A right turn planned at 50° of bank, the aircraft 5 m left of the planned path (the
    feedback would bank it steeper by K_CROSS × 5 m): on height it does; BANK_GUARD_LOW_M + 1 m under its
    planned height, or with α within ALPHA_GUARD_DEG of the stall, it banks no steeper than the plan (the
    wind flight sank 13 m at the join that way and the tip struck); a correction that banks shallower is
    still flown when low."""
    from companion.deliver.fly import BANK_GUARD_LOW_M
    s = Schedule()
    p = _level_plan()
    Z = p.Z.copy()
    Z[:, IX["mu"]] = math.radians(50.0)
    s.install(0.0, PlanTable(p.t, Z, p.U))
    law = FollowDelivery(Airframe(SCN, IX), SCN.companion, s, _Winch(), SCN.aircraft.mu_max_deg,
                         SCN.aircraft.alpha_stall_deg)
    t = 10.0
    on = law.update(t, _on_plan(s, t))[0].roll
    steeper = law.update(t, _on_plan(s, t, dy=-5.0))[0].roll
    assert steeper - on == pytest.approx(K_CROSS * 5.0, rel=0.05)
    low = law.update(t, _on_plan(s, t, dz=-(BANK_GUARD_LOW_M + 1.0), dy=-5.0))[0].roll
    low_on = law.update(t, _on_plan(s, t, dz=-(BANK_GUARD_LOW_M + 1.0)))[0].roll
    assert low == pytest.approx(low_on, abs=1e-6)
    stall = _on_plan(s, t, dy=-5.0)
    stall.zeta[IX["alpha"]] = math.radians(SCN.aircraft.alpha_stall_deg - ALPHA_GUARD_DEG + 0.5)
    stall_on = _on_plan(s, t)
    stall_on.zeta[IX["alpha"]] = stall.zeta[IX["alpha"]]
    assert law.update(t, stall)[0].roll == pytest.approx(law.update(t, stall_on)[0].roll, abs=1e-6)
    shallower = law.update(t, _on_plan(s, t, dz=-(BANK_GUARD_LOW_M + 1.0), dy=5.0))[0].roll
    assert low_on - shallower == pytest.approx(K_CROSS * 5.0, rel=0.05)
