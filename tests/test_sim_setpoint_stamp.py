"""Lockstep setpoints take effect at their stamp (sim/vehicle.py ``setpoints_at_stamp``): under
lockstep a setpoint stamped s reaches the sim anywhere in [s - LS_PERIOD, s] of its clock; applied on
arrival, the flight would depend on that moment (thread timing, host load).  Held to its stamp, two
vehicles that receive the same setpoints at different moments fly the same frames."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim.vehicle import GUIDED, Vehicle
from towcable.params import load_scenario

SCN = Path(__file__).resolve().parent.parent / "params" / "scenarios" / "paper.toml"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCN)


def _guided(scenario, at_stamp):
    v = Vehicle(scenario)
    v.set_mode(GUIDED)
    v.setpoints_at_stamp = at_stamp
    return v


def _state(v):
    return np.concatenate([v.aircraft.pos_ned, v.aircraft.vel_ned, v.aircraft.euler_rad])


def _fly(v, arrivals, t_end):
    """Step to t_end, handing each (arrival time, stamp, pitch) to the vehicle at its arrival frame."""
    todo = sorted(arrivals)
    while v.t_s < t_end - 1e-9:
        while todo and todo[0][0] <= v.t_s + 1e-9:
            _, stamp, pitch = todo.pop(0)
            assert v.setpoint(0.0, pitch, 0.0, 0.4, 0, stamp)
        v.step()
    return _state(v)


def test_setpoint_held_to_its_stamp(scenario):
    v = _guided(scenario, True)
    pitch0 = v.autopilot.target_pitch
    stamp = v.t_s + 0.1
    assert v.setpoint(0.0, math.radians(7.0), 0.0, 0.4, 0, stamp)
    while v.t_s < stamp - 1e-9:
        assert v.autopilot.target_pitch == pitch0            # not before its stamp
        v.step()
    v.step()                                                  # the first frame at/after the stamp
    assert v.autopilot.target_pitch == pytest.approx(math.radians(7.0))
    # a stamp in the past (or now) is applied at once, as without lockstep
    assert v.setpoint(0.0, math.radians(-3.0), 0.0, 0.4, 0, v.t_s - 0.5)
    assert v.autopilot.target_pitch == pytest.approx(math.radians(-3.0))


def test_same_flight_whenever_the_setpoints_arrive(scenario):
    """The same three setpoints, arriving one period (20 ms) or one frame before their stamps: the
    same aircraft state, to the bit, with stamps honoured; different when applied on arrival."""
    P, dt = 0.02, 1.0 / scenario.sim.frame_rate_hz
    stamps = [0.2, 0.22, 0.24]
    pitches = [math.radians(a) for a in (6.0, -4.0, 2.0)]
    early = [(s - P, s, p) for s, p in zip(stamps, pitches)]
    late = [(s - dt, s, p) for s, p in zip(stamps, pitches)]
    a = _fly(_guided(scenario, True), early, 0.6)
    b = _fly(_guided(scenario, True), late, 0.6)
    assert np.array_equal(a, b), np.abs(a - b).max()
    c = _fly(_guided(scenario, False), early, 0.6)
    d = _fly(_guided(scenario, False), late, 0.6)
    assert np.abs(c - d).max() > 1e-9                         # on arrival: the moment shows


def test_winch_rate_takes_effect_with_the_next_setpoint(scenario):
    """Under lockstep a DO_WINCH rate command in GUIDED waits for the attitude setpoint sent after it
    and takes effect at that setpoint's stamp (a COMMAND_LONG has no stamp of its own)."""
    v = _guided(scenario, True)
    ok, why = v.winch_command(2, 0.0, -4.0)
    assert ok, why
    for _ in range(3):
        v.step()
    assert v.winch.rate_cmd_mps != -4.0                      # no setpoint yet: not in effect
    stamp = v.t_s + 0.05
    assert v.setpoint(0.0, v.autopilot.target_pitch, 0.0, 0.4, 0, stamp)
    while v.t_s < stamp - 1e-9:
        assert v.winch.rate_cmd_mps != -4.0                  # held with the setpoint to its stamp
        v.step()
    v.step()
    assert v.winch.rate_cmd_mps == -4.0


def test_guided_entered_at_the_next_setpoints_stamp(scenario):
    """Under lockstep GUIDED is entered with the setpoint that follows the mode command, at its stamp
    (the sim runs in real time before GUIDED: entered on arrival, the flight would depend on when)."""
    v = Vehicle(scenario)
    v.setpoints_at_stamp = True
    assert v.set_mode(GUIDED)
    for _ in range(5):
        v.step()
    assert v.mode != GUIDED                                  # asked for, no setpoint yet
    stamp = v.t_s + 0.1
    assert v.setpoint(0.0, math.radians(4.0), 0.0, 0.4, 0, stamp)
    while v.t_s < stamp - 1e-9:
        assert v.mode != GUIDED
        v.step()
    v.step()
    assert v.mode == GUIDED and v.autopilot.target_pitch == pytest.approx(math.radians(4.0))
    # asked for again while GUIDED is pending, then CRUISE asked: the pending entry is off
    w = Vehicle(scenario)
    w.setpoints_at_stamp = True
    w.set_mode(GUIDED)
    assert w.setpoint(0.0, 0.0, 0.0, 0.4, 0, w.t_s + 0.05)
    w.set_mode(7)
    for _ in range(20):
        w.step()
    assert w.mode == 7
