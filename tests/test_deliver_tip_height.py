"""The dwell's tip-height loop (companion/deliver/tip_height.py): stable against the payload's bounce on
the elastic line, on its linearisation and on a simulation of the law itself with the winch's rate and
acceleration limits."""
import dataclasses
import math

import numpy as np
import pytest

from companion.deliver.tip_height import TipHeightGains, TipHeightLoop, closed_loop_matrix, max_real_eig

BOUNCE = (1.0, 1.5, 2.0)          # rad/s: around the SITL's ~1.5 rad/s
DELAYS = (0.1, 0.2, 0.3)          # s: telemetry + the 5 Hz winch command's hold


def worst(gains, zeta_b=0.0):
    return max(max_real_eig(closed_loop_matrix(gains, omega_b=w, zeta_b=zeta_b, delay_s=d))
               for w in BOUNCE for d in DELAYS)


def test_linearised_loop_is_stable_with_margin_on_an_undamped_bounce():
    # every pole left of -0.1 /s: disturbances decay with a time constant under 10 s
    assert worst(TipHeightGains()) < -0.1
    assert worst(TipHeightGains(), zeta_b=0.05) < -0.1


def test_without_the_tension_feedback_the_undamped_bounce_is_not_damped():
    # the same loop without k_a: no margin (poles on or right of the axis) — the feedback is what damps it
    assert worst(dataclasses.replace(TipHeightGains(), k_a=0.0)) > -0.01


def test_too_much_tension_feedback_is_unstable_with_delay():
    assert worst(dataclasses.replace(TipHeightGains(), k_a=1.5)) > 0.0


def test_linearisation_matches_its_physics_without_control():
    # no control: the bounce alone (spring-mass) has the eigenvalues ±i ω_b (undamped)
    g = TipHeightGains(k_i=0.0, k_a=0.0, k_l=0.0)
    ev = np.linalg.eigvals(closed_loop_matrix(g, omega_b=1.5, zeta_b=0.0))
    assert np.min(np.abs(ev - 1.5j)) < 1e-9


def simulate(gains, z0=-4.0, w0=0.0, omega=1.5, T=120.0, rate_max=10.0, accel_max=2.0, hz=5.0, delay=0.1):
    """The law (TipHeightLoop) on a payload on a spring whose anchor moves down with the paid-out length,
    a winch with rate and acceleration limits, commands every 1/hz s from measurements ``delay`` old.
    Starts at rest z0 from the reference (the line's length off by z0), moving at w0.
    Returns t, z (tip height about the reference) [m]."""
    m = 150.0
    k = m * omega ** 2
    dt = 1e-3
    loop = TipHeightLoop(gains, rate_max, accel_max, (50.0, 320.0), m)
    l_plan = 300.0
    z_hang = z0                  # at rest z = z_hang - (l - l_plan): the tip hangs z0 from its reference
    z, w, l, r = z0, w0, l_plan, 0.0
    cmd = 0.0
    hist = []
    ts, zs = [], []
    every, lag = int(round(1.0 / hz / dt)), int(round(delay / dt))
    for k_step in range(int(T / dt)):
        t = k_step * dt
        stretch = (z_hang - (l - l_plan)) - z          # > 0: the spring pulls up
        tension = m * 9.80665 + k * stretch
        hist.append((z, tension, l))
        if k_step % every == 0 and len(hist) > lag:
            zm, tm, lm = hist[-1 - lag]
            cmd = loop.rate(t, zm, 0.0, tm, lm, l_plan, 0.0)
        r += max(-accel_max * dt, min(accel_max * dt, cmd - r))
        a = k * stretch / m - 9.80665 + 9.80665          # gravity balanced by the static stretch
        w += a * dt
        z += w * dt
        l += r * dt
        ts.append(t)
        zs.append(z)
    return np.array(ts), np.array(zs)


def test_law_brings_a_low_tip_to_its_height_within_the_winch_limits():
    t, z = simulate(TipHeightGains())
    late = t > 80.0
    assert np.max(np.abs(z[late])) < 0.2          # reached and held (started 4 m low)
    assert np.max(z) < 1.5                         # no large overshoot


@pytest.mark.parametrize("w0", [2.0, 10.0])
def test_law_damps_a_bounce_and_without_tension_feedback_it_rings(w0):
    # w0 = 10 m/s: a 6.7 m bounce, more than the winch's acceleration can follow (the clipped damping)
    _, z = simulate(TipHeightGains(), z0=0.0, w0=w0, T=60.0)
    _, z0 = simulate(dataclasses.replace(TipHeightGains(), k_a=0.0), z0=0.0, w0=w0, T=60.0)
    n = len(z)
    tail = slice(int(0.75 * n), n)
    assert np.ptp(z[tail]) < 0.1 * np.ptp(z[: n // 8])        # the bounce has died out
    assert np.ptp(z0[tail]) > 0.5 * np.ptp(z0[: n // 8])      # undamped without the feedback


@pytest.mark.parametrize("omega", BOUNCE)
def test_law_stable_across_bounce_frequencies(omega):
    t, z = simulate(TipHeightGains(), omega=omega, delay=0.2)
    assert math.isfinite(z[-1]) and np.max(np.abs(z[t > 90.0])) < 0.3


# ---- near the ground: the delivery winch (companion/deliver/fly.py DeliveryWinch) with its sink guard ----
# In SITL (600 m line) the tip swung up to 20 m after the lowering; the loop's integrator answered by
# paying out (+2.6 m/s) while the swing brought the tip down at 4.9 m/s, and the payload struck the
# ground at the join.  The stubs below are what DeliveryWinch.rate reads of a plan, an estimate and the
# backend: a level hang with the plan's tip at the commanded 5 m, the plan's reel rate 0.

class _Plan:
    def __init__(self, sc, ix, nx):
        self.t0, self.ix = 0.0, ix
        self.t = np.linspace(-10.0, 100.0, 111)
        self.z = np.zeros(nx)
        self.z[ix["l1"]] = 285.0
        self.raw = type("DP", (), {"t_join": 0.0, "t_exit": 90.0, "lap": type("L", (), {"T": 16.0})()})()
        self.Z = np.tile(self.z, (self.t.size, 1))

    def eval(self, t):
        return self.z, np.zeros(4)

    def tips(self, ix, lower):
        return np.vstack([np.zeros_like(self.t), np.zeros_like(self.t), np.full_like(self.t, 5.0)])


class _TipEst:
    def __init__(self, zeta, z_tip):
        self.zeta, self.tip, self.tension_N = zeta, np.array([0.0, 0.0, z_tip]), 1800.0


def _winch():
    from companion.deliver.fly import DeliveryWinch
    from companion.estimator import state_index
    from companion.flight.laws import Airframe
    from towcable.params import load_scenario
    sc = load_scenario("params/scenarios/deliver_1200m.toml")
    ix = state_index(4)
    be = type("BE", (), {"z_cmd": 5.0, "model": type("M", (), {"lower_lengths": [300.0] * 3})()})()
    w = DeliveryWinch(Airframe(sc, ix), sc.companion, None, be, sc)
    return w, _Plan(sc, ix, 26)


def test_a_tip_falling_fast_towards_the_ground_is_reeled_in_not_paid_out():
    w, plan = _winch()
    zeta = plan.z.copy()
    rates = []
    for k in range(11):                       # 13 m and falling at 4.8 m/s, for 2 s (5 Hz commands)
        t = 0.2 * k
        rates.append(w.rate(t, plan, _TipEst(zeta, 13.0 - 4.8 * t)))
    assert rates[0] >= 0.0                    # high and (as far as it knows) steady: the loop may pay out
    assert max(rates[5:]) < 0.0               # falling towards the ground: reeling in, a second before
    assert w.loop.offset < 0.3 * 8.0 * 1.0    # its integrator stopped adding pay-out (8 m high: 2.4 m a second)


def test_a_tip_hanging_steady_at_its_height_is_not_touched_by_the_guard():
    w, plan = _winch()
    zeta = plan.z.copy()
    for k in range(20):
        t = 0.2 * k
        r = w.rate(t, plan, _TipEst(zeta, 5.3))
    assert r > 0.0                            # slightly high, not sinking: the loop pays out (no guard)
    assert w.guard.vz == pytest.approx(0.0, abs=1e-9)


def test_pay_out_wound_up_by_a_high_swing_is_unwound_once_the_tip_comes_down():
    """20 m high for 4 s (the loop winds up pay-out), down at 4.8 m/s to 3.5 m and held there: the
    pay-out the guard refuses comes off Δl, so within 4 s the loop no longer holds the tip under its
    commanded height (in SITL, 600 m, the tip sat at 3-4 m for 30 s of the dwell without it)."""
    w, plan = _winch()
    zeta = plan.z.copy()
    t, z = 0.0, 20.0
    while z > 3.5:
        w.rate(t, plan, _TipEst(zeta, z))
        t += 0.2
        if t > 4.0:
            z = max(3.5, z - 4.8 * 0.2)
    wound = w.loop.offset
    for _ in range(20):
        r = w.rate(t, plan, _TipEst(zeta, 3.5))
        t += 0.2
    assert wound > 0.0 and w.loop.offset < 0.0 and r < 0.0


def test_in_the_dwell_the_aircraft_planned_climb_over_a_level_tip_is_paid_out():
    """A lap whose aircraft climbs 2 m/s over a level model tip (the 5 m/s wind lap swings ±16 m): the
    winch pays out 2 m/s more than over a level aircraft (the truth tip hangs from the aircraft); a level
    lap (calm) gets nothing added."""
    rates = {}
    for climb in (0.0, 2.0):
        w, plan = _winch()
        plan.Z[:, w.af.ix["z"]] = 1167.0 + climb * plan.t
        zeta = plan.z.copy()
        for k in range(15):                   # the winch does what it is told: l1 follows the rate
            r = w.rate(10.0 + 0.2 * k, plan, _TipEst(zeta.copy(), 5.0))
            zeta[w.af.ix["l1"]] += 0.2 * r
        rates[climb] = r
    assert rates[2.0] - rates[0.0] == pytest.approx(2.0, abs=0.1)
    assert abs(rates[0.0]) < 1e-6
