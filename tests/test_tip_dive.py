"""The final dive's tip-height feedback of the plan's winch law (companion/flight/laws.py PlanWinch), on its
own: a plan whose tip dives at 5 m/s and flares to level 2 s before the rendezvous, and estimates of a flown
tip that sags under it (issues 12, 13: in the wind flights the flown tip lagged the plan's flare and passed
1-2 m under it inside the approach radius, the payload struck the ground in 3 of 10 wind draws).

The plan's cable hangs straight down (link angles 0: the tip is 600 m under the aircraft, d(tip z)/d(l1)
= 1), the aircraft flies at 45 m/s along x to the target; no tip bias."""
import dataclasses

import numpy as np
import pytest

from companion.estimator import state_index
from companion.flight import PlanTable
from companion.flight.laws import Airframe, PlanWinch
from companion.flight.schedule import Schedule
from towcable.params import load_scenario

SCN = load_scenario("params/scenarios/paper.toml")
IX = state_index(2)
T_RDV = 30.0
SPEED = 45.0        # [m/s] along x
SINK = 5.0          # the plan's tip sink rate until its flare [m/s]
T_FLARE = 28.0      # ... level from here [s]
Z_LEVEL = 3.0       # the plan's tip height once level [m] (flat terrain at 0)
CABLE = 600.0


class _Flat:
    def height(self, x, y):
        return 0.0


def _tip_plan(t):
    """The plan's tip (x, z) [m] at sim time t [s]."""
    x = SCN.target.position_m[0] - SPEED * (T_RDV - t)
    return x, Z_LEVEL + SINK * np.maximum(0.0, T_FLARE - t)


def _plan():
    t = np.linspace(T_RDV - 10.0, T_RDV, 401)
    Z = np.zeros((t.size, 18))
    x, z = _tip_plan(t)
    Z[:, IX["x"]], Z[:, IX["z"]] = x, z + CABLE
    Z[:, IX["l1"]] = CABLE - 300.0
    Z[:, IX["V"]] = SPEED
    return PlanTable(t, Z, np.zeros((t.size, 4)))


class _Est:
    """A flown tip at the plan's place along x, ``dz`` [m] off its height, sinking at ``vz`` [m/s]."""

    def __init__(self, t, dz, vz, source="payload"):
        x, z = _tip_plan(t)
        self.t = t
        self.tip = np.array([x, 0.0, z + dz])
        self.zeta = np.zeros(18)
        self.zeta[IX["l1"]] = CABLE - 300.0
        self.zeta_model = None
        self.tip_bias = np.zeros(3)
        self.extra = {"tip_vel_mps": np.array([SPEED, 0.0, vz]), "tip_source": source}


def _winch(**settings):
    s = Schedule()
    s.install(T_RDV - 10.0, _plan())
    cfg = dataclasses.replace(SCN.companion, **settings)
    return PlanWinch(Airframe(SCN, IX), cfg, s, SCN.target.position_m, [300.0], _Flat(), SCN), s.active(T_RDV - 5.0)


def test_a_tip_sinking_faster_than_the_plan_is_reeled_in_before_it_falls_under_it():
    """At the plan's height but sinking 3 m/s faster than its tip (1 s before its flare): with the rate
    term the winch reels in by gain x lead x 3 m/s (x the window's weight); with the height term alone
    (the law before) it does nothing until the tip is already low."""
    t = T_FLARE - 1.0
    est = _Est(t, dz=0.0, vz=-SINK - 3.0)
    cfg = SCN.companion
    w_weight = (t - (T_RDV - cfg.tip_winch_window_s)) / cfg.tip_winch_window_s
    pd, plan = _winch(tip_winch_rate_s=1.0)
    p_only, _ = _winch(tip_winch_rate_s=0.0)
    assert p_only.rate(t, plan, est) == pytest.approx(0.0, abs=1e-6)
    assert pd.rate(t, plan, est) == pytest.approx(-w_weight * cfg.tip_winch_gain * 1.0 * 3.0, rel=1e-3)


def test_the_rate_term_follows_the_plans_flare_and_ignores_a_propagated_tip():
    """Once the plan is level, a tip that sinks at the plan's old rate is 5 m/s off; a tip whose speed is
    the model's (payload fix lost) gets no rate term."""
    pd, plan = _winch(tip_winch_rate_s=0.5)
    t = T_FLARE + 0.5
    assert pd.rate(t, plan, _Est(t, 0.0, -SINK)) < -1.0
    assert pd.rate(t, plan, _Est(t, 0.0, -SINK, source="model")) == pytest.approx(0.0, abs=1e-6)


def test_the_clearance_guard_reels_in_a_tip_about_to_pass_under_z_tol_outside_the_exemption_radius():
    """Wherever the plan is, a tip 70 m short of the target, 2.8 m up and sinking at 2 m/s (1.8 m up in
    0.5 s, under z_tol = 2 m) is reeled in by the guard, by tip_guard_gain per metre short of z_tol +
    tip_guard_margin_m; inside the exemption radius, or not sinking, it is left to the plan."""
    zt = SCN.target.terrain_tolerance_m
    t = T_RDV - 9.0                                   # before the tip-height feedback's window
    guard, plan = _winch(tip_guard_gain=1.0, tip_guard_margin_m=0.5, tip_guard_lead_s=0.5)
    off, _ = _winch(tip_guard_gain=0.0)
    est = _Est(t, 0.0, -2.0)
    est.tip = np.array([SCN.target.position_m[0] - 70.0, 0.0, zt + 0.8])
    short = zt + 0.5 - (zt + 0.8 - 2.0 * 0.5)
    assert off.rate(t, plan, est) == pytest.approx(0.0, abs=1e-6)
    assert guard.rate(t, plan, est) == pytest.approx(-1.0 * short, rel=1e-6)
    est.extra["tip_vel_mps"] = np.array([SPEED, 0.0, 0.0])            # level: 0.3 m above z_tol + margin
    assert guard.rate(t, plan, est) == pytest.approx(0.0, abs=1e-6)
    est.extra["tip_vel_mps"] = np.array([SPEED, 0.0, -2.0])
    est.tip[0] = SCN.target.position_m[0] - 0.9 * SCN.target.exemption_radius_m
    assert guard.rate(t, plan, est) == pytest.approx(0.0, abs=1e-6)


def _fly_sagging_tip(winch, plan, t0, t1, dz=-1.0, dt=0.02):
    """The winch law at every tick from t0 to t1 [s] with the flown tip held dz [m] under the plan's, the
    line following the commanded rate exactly; returns (last rate [m/s], length reeled [m])."""
    l1 = CABLE - 300.0
    rate = 0.0
    for t in np.arange(t0, t1, dt):
        est = _Est(t, dz, vz=(-SINK if t < T_FLARE else 0.0))
        est.zeta[IX["l1"]] = l1
        rate = winch.rate(t, plan, est)
        l1 += rate * dt
    return rate, (CABLE - 300.0) - l1


def test_the_length_feedback_keeps_what_the_tip_feedback_reeled_in():
    """A tip held 1 m under the plan for 3 s (high enough for the clearance guard to stay out): with tip_winch_keep_length the winch goes on reeling in at the
    tip feedback's rate; without it the length feedback (winch_gain) pays it back out, and the reel-in
    stalls at tip_winch_gain x w / winch_gain metres (the law before)."""
    cfg = SCN.companion
    keep, plan = _winch(tip_winch_keep_length=True)
    drop, _ = _winch(tip_winch_keep_length=False)
    t0, t1 = T_RDV - 6.5, T_RDV - 3.5
    w_end = (t1 - (T_RDV - cfg.tip_winch_window_s)) / cfg.tip_winch_window_s
    rate_keep, reeled_keep = _fly_sagging_tip(keep, plan, t0, t1)
    rate_drop, reeled_drop = _fly_sagging_tip(drop, plan, t0, t1)
    assert rate_keep < -0.8 * cfg.tip_winch_gain * w_end
    assert reeled_keep > 0.55          # ~ the integral of tip_winch_gain x w over the 3 s: 0.68 m
    assert reeled_drop < 0.65 * reeled_keep
    assert reeled_drop < cfg.tip_winch_gain * w_end / cfg.winch_gain
    assert rate_drop > 0.5 * rate_keep
