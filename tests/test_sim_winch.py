"""The sim's winch (sim/winch.py): rate, acceleration and length limits hold under any command sequence;
length commands end exactly on target; hold brakes at the acceleration limit; relax free-spools under
tension; a stalled drum freezes; status flags follow the MAVLink meanings."""
import numpy as np
import pytest

from towcable.errors import UserError
from towcable.params import Winch as WinchParams
from sim.winch import CLUTCH_ENGAGED, FULLY_RETRACTED, HEALTHY, LOCKED, MOVING, Winch

P = WinchParams(length_min_m=50.0, length_max_m=700.0, rate_max_mps=10.0, accel_max_mps2=2.0)
LOWER = 300.0
DT = 1.0 / 120.0


def check_limits(w, prev_rate):
    assert abs(w.rate_mps) <= P.rate_max_mps + 1e-12
    assert abs(w.rate_mps - prev_rate) <= P.accel_max_mps2 * DT * (1 + 1e-9) + 1e-12
    assert P.length_min_m + LOWER - 1e-9 <= w.length_m <= P.length_max_m + LOWER + 1e-9


def test_random_commands_respect_all_limits():
    rng = np.random.default_rng(1)
    w = Winch(P, 600.0, lower_links_m=LOWER)
    hit_lo = hit_hi = False
    for _ in range(200):                       # 200 commands, each held 0.1 .. 15 s
        kind = rng.integers(0, 4)
        if kind == 0:
            w.command_rate(rng.uniform(-15.0, 15.0))
        elif kind == 1:
            w.command_length(rng.uniform(-800.0, 800.0))   # often beyond a limit
        elif kind == 2:
            w.hold()
        else:
            w.relax()
            w.tension_N = rng.uniform(0.0, 8000.0)
        for _ in range(int(rng.uniform(0.1, 15.0) / DT)):
            prev = w.rate_mps
            prev_len = w.length_m
            w.update(DT)
            check_limits(w, prev)
            assert abs(w.length_m - (prev_len + w.rate_mps * DT)) < 1e-9 or w.rate_mps == 0.0
            hit_lo |= w.length_m <= P.length_min_m + LOWER + 1e-6
            hit_hi |= w.length_m >= P.length_max_m + LOWER - 1e-6
    for cmd in (-15.0, +15.0, -15.0):          # and end with full reel-in / pay-out / reel-in runs
        w.command_rate(cmd)
        for _ in range(int(80.0 / DT)):
            prev = w.rate_mps
            w.update(DT)
            check_limits(w, prev)
            hit_lo |= w.length_m <= P.length_min_m + LOWER + 1e-6
            hit_hi |= w.length_m >= P.length_max_m + LOWER - 1e-6
    assert hit_lo and hit_hi                   # the limits were really exercised
    assert w.length_m == P.length_min_m + LOWER


def test_rate_command_reaches_rate_at_accel_limit_and_stops_at_drum_limit():
    w = Winch(P, 900.0, lower_links_m=LOWER)
    w.command_rate(50.0)                       # clipped to 10 m/s
    rates = []
    for _ in range(int(20.0 / DT)):
        w.update(DT)
        rates.append(w.rate_mps)
    rates = np.array(rates)
    # ramp 0 -> 10 m/s takes 5 s at 2 m/s^2
    t_full = np.argmax(rates >= 10.0 - 1e-9) * DT
    assert abs(t_full - 5.0) < 2 * DT
    assert w.length_m == pytest.approx(P.length_max_m + LOWER, abs=1e-6)
    assert w.rate_mps == 0.0
    assert w.status_flags & MOVING == 0


def test_length_command_lands_on_target():
    w = Winch(P, 600.0, lower_links_m=LOWER)
    w.command_length(-123.4)
    for _ in range(int(30.0 / DT)):
        w.update(DT)
    assert w.length_m == pytest.approx(600.0 - 123.4, abs=1e-6)
    assert w.rate_mps == 0.0
    assert w.status_flags & LOCKED and not w.status_flags & MOVING
    # a target beyond the limits is clipped to them
    w.command_length(-1e4)
    for _ in range(int(60.0 / DT)):
        w.update(DT)
    assert w.length_m == pytest.approx(P.length_min_m + LOWER, abs=1e-6)
    assert w.status_flags & FULLY_RETRACTED


def test_hold_brakes_at_acceleration_limit_and_locks():
    w = Winch(P, 600.0, lower_links_m=LOWER)
    w.command_rate(10.0)
    for _ in range(int(6.0 / DT)):
        w.update(DT)
    assert w.rate_mps == pytest.approx(10.0)
    L0 = w.length_m
    w.hold()
    n = 0
    while w.rate_mps > 0.0:
        prev = w.rate_mps
        w.update(DT)
        assert prev - w.rate_mps <= P.accel_max_mps2 * DT * (1 + 1e-9)
        n += 1
    assert n * DT == pytest.approx(5.0, abs=2 * DT)
    assert w.length_m - L0 == pytest.approx(10.0 ** 2 / (2 * 2.0), abs=0.1)   # v^2 / 2a = 25 m
    w.update(DT)
    assert w.status_flags & LOCKED and w.status_flags & HEALTHY


def test_relax_free_spools_under_tension():
    w = Winch(P, 600.0, lower_links_m=LOWER, free_spool_drag_Nspm=500.0)
    w.relax()
    w.tension_N = 2000.0
    for _ in range(int(10.0 / DT)):
        w.update(DT)
    assert w.rate_mps == pytest.approx(2000.0 / 500.0, rel=1e-9)       # terminal pay-out speed
    assert not w.status_flags & CLUTCH_ENGAGED
    w.tension_N = 0.0
    for _ in range(int(10.0 / DT)):
        w.update(DT)
    assert w.rate_mps == 0.0                                           # never reels in by itself


def test_stall_freezes_the_drum():
    w = Winch(P, 600.0, lower_links_m=LOWER)
    w.command_rate(5.0)
    for _ in range(120):
        w.update(DT)
    w.stalled = True
    L = w.length_m
    for _ in range(120):
        w.update(DT)
    assert w.length_m == L and w.rate_mps == 0.0
    assert not w.status_flags & HEALTHY


def test_initial_length_outside_limits_is_a_user_error():
    with pytest.raises(UserError):
        Winch(P, 200.0, lower_links_m=LOWER)
