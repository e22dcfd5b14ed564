"""LOITER with the truth cable (150 kg payload on 600 m of line, no MAVLink): changes in flight and
the cable's pull in the feed-forward.

A vehicle of the paper scenario started at 900 m (the tip of a tight orbit hangs far below the
aircraft) enters LOITER at R = 400 m; WP_LOITER_RAD goes to 250 m in flight, then
MAV_CMD_DO_CHANGE_ALTITUDE asks for 50 m more.  The same flight is flown with the load-cell
feed-forward (LOIT_TOW_FF = 1) and without it (0).  The radius is measured from the aircraft's track
about the autopilot's centre; the commands' bookkeeping (modes, frames, refusals) is checked on a
vehicle that is not flown.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim.hold_commands import CMD_DO_CHANGE_ALTITUDE, CMD_DO_REPOSITION
from sim.params_table import build_table
from sim.vehicle import CRUISE, GUIDED, LOITER, Vehicle
from towcable.frames import ned_to_geodetic
from towcable.params import load_scenario

ALT0 = 900.0
NAN = math.nan
# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, FAILED = 0, 1, 2, 4


def _vehicle(segments=10):
    s = load_scenario("params/scenarios/paper.toml")
    s = dataclasses.replace(s, initial=dataclasses.replace(s.initial, position_m=[-2000.0, -200.0, ALT0]))
    return Vehicle(s, segments=segments)


def _fly(ff):
    """LOITER 400 m at 50 m/s; t = 30 s: WP_LOITER_RAD 250; t = 90 s: DO_CHANGE_ALTITUDE +50 m (above
    home); until 135 s.  Rows (t, distance from the centre, height, alpha [deg]) at 10 Hz."""
    v = _vehicle()
    v.autopilot.gains["LOIT_TOW_FF"] = ff
    v.autopilot.gains["WP_LOITER_RAD"] = 400.0
    assert v.set_mode(LOITER)
    rows = []
    for i in range(int(round(135.0 / v.dt_s))):
        if i == int(round(30.0 / v.dt_s)):
            v.autopilot.gains["WP_LOITER_RAD"] = 250.0
        if i == int(round(90.0 / v.dt_s)):
            assert v.hold_command(CMD_DO_CHANGE_ALTITUDE, [ALT0 + 50.0, 6, 0, 0, NAN, NAN, NAN, 0]) == (ACCEPTED, "")
        v.step()
        if i % 12 == 0:
            cn, ce = v.autopilot.loiter_center_ne
            p = v.aircraft.pos_ned
            rows.append((v.t_s, math.hypot(p[0] - cn, p[1] - ce), -p[2], math.degrees(v.aircraft.alpha_rad)))
    return np.array(rows), v


@pytest.fixture(scope="module")
def flights():
    return {ff: _fly(ff) for ff in (1.0, 0.0)}


def test_loiter_radius_change_in_flight_is_held(flights):
    """40 s after WP_LOITER_RAD went from 400 to 250 m the orbit is 250 m within 2 m at the entry
    height within 0.5 m; before the change (20-30 s after entry) 400 m within 3 m."""
    d, v = flights[1.0]
    t, r, h, _ = d.T
    before, after = (t > 20.0) & (t < 30.0), (t > 72.0) & (t < 90.0)
    assert np.abs(r[before] - 400.0).max() < 3.0
    assert np.abs(r[after] - 250.0).max() < 2.0
    assert np.abs(h[after] - ALT0).max() < 0.5
    assert v.autopilot.loiter_radius_m == 250.0 and v.winch.length_m == pytest.approx(600.0, abs=0.5)


def test_loiter_altitude_change_followed(flights):
    """DO_CHANGE_ALTITUDE +50 m in the 250 m orbit: 90 % within 20 s (the climb-rate limit of 5 m/s
    and its slew take ~14 s), no overshoot over 1 m, held within 0.3 m 30 s after, the orbit within
    10 m of 250 m meanwhile and alpha below the stall-protection limit (12 deg) + 1 deg."""
    d, _ = flights[1.0]
    t, r, h, alpha = d.T
    k = t >= 90.0
    tt, dh = t[k] - 90.0, h[k] - ALT0
    assert tt[np.argmax(dh >= 45.0)] < 20.0 and dh.max() >= 45.0
    assert dh.max() < 51.0
    assert np.abs(dh[tt > 30.0] - 50.0).max() < 0.3
    assert np.abs(r[k] - 250.0).max() < 10.0
    assert alpha.max() < 13.0


def test_the_cable_feed_forward_reduces_the_radius_error(flights):
    """Same loops, the load cell's force left out of the feed-forward: the aircraft flies inside the
    circle (the cable's inward and downward pull does part of the turning) by ~4 % of R."""
    err = {}
    for ff, (d, _) in flights.items():
        t, r, _, _ = d.T
        err[ff] = np.mean(r[(t > 72.0) & (t < 90.0)] - 250.0)
    assert abs(err[1.0]) < 2.0
    assert err[0.0] < -5.0 and abs(err[0.0]) > 3.0 * abs(err[1.0]), err


@pytest.fixture(scope="module")
def idle():
    """A vehicle that is only commanded, not flown."""
    return _vehicle()


def test_hold_commands_modes_frames_and_refusals(idle):
    v = idle
    ap = v.autopilot
    v.set_mode(GUIDED)
    assert v.hold_command(CMD_DO_CHANGE_ALTITUDE, [800.0, 3, 0, 0, NAN, NAN, NAN, 0])[0] == TEMPORARILY_REJECTED
    assert v.hold_command(CMD_DO_REPOSITION, [-1, 0, 300.0, 0, NAN, NAN, NAN, 6])[0] == FAILED   # not in LOITER
    v.set_mode(CRUISE)
    # altitude frames: above home (3/6) as given, above MSL (0/5) less the home altitude; others refused
    assert v.hold_command(CMD_DO_CHANGE_ALTITUDE, [820.0, 6, 0, 0, NAN, NAN, NAN, 0])[0] == ACCEPTED
    assert ap.hold_alt == 820.0
    assert v.hold_command(CMD_DO_CHANGE_ALTITUDE, [v.home_alt_m + 830.0, 0, 0, 0, NAN, NAN, NAN, 0])[0] == ACCEPTED
    assert ap.hold_alt == pytest.approx(830.0)
    for bad in ([NAN, 3], [800.0, 10], [800.0, 1], [2e4, 3]):      # NaN, terrain frame, local frame, absurd
        res, why = v.hold_command(CMD_DO_CHANGE_ALTITUDE, bad + [0, 0, NAN, NAN, NAN, 0])
        assert res == DENIED and why
    assert ap.hold_alt == pytest.approx(830.0)
    # reposition with CHANGE_MODE: LOITER about the given point, radius, direction and altitude
    centre = (-1500.0, 400.0)
    lat, lon, _ = ned_to_geodetic(*centre, 0.0, v.home_lat_deg, v.home_lon_deg, v.home_alt_m)
    res, why = v.hold_command(CMD_DO_REPOSITION, [-1, 1, 320.0, 1, lat, lon, 870.0, 6])
    assert (res, why) == (ACCEPTED, "") and v.mode == LOITER
    assert ap.loiter_center_ne == pytest.approx(centre, abs=0.05)
    assert (ap.loiter_radius_m, ap.loiter_dir, ap.hold_alt) == (320.0, -1.0, 870.0)
    # in LOITER: zero radius, NaN direction / position / altitude keep what there is
    assert v.hold_command(CMD_DO_REPOSITION, [-1, 0, 0.0, NAN, NAN, NAN, NAN, 6])[0] == ACCEPTED
    assert ap.loiter_center_ne == pytest.approx(centre, abs=0.05)
    assert (ap.loiter_radius_m, ap.loiter_dir, ap.hold_alt) == (320.0, -1.0, 870.0)
    assert v.hold_command(CMD_DO_REPOSITION, [-1, 0, 0.5, 0, NAN, NAN, NAN, 6])[0] == DENIED
    assert v.hold_command(CMD_DO_REPOSITION, [-1, 0, 200.0, 0, 95.0, 0.0, NAN, 6])[0] == DENIED
    assert ap.loiter_radius_m == 320.0
    assert any("Loiter R 320 m ccw alt 870 m" in text for _, text in v.events)


def test_loiter_altitude_param(idle):
    """LOITER_ALT: 0 keeps the altitude at entry; a value replaces it at entry and, in LOITER, at once;
    negative values are refused by the params table."""
    v = idle
    ap = v.autopilot
    table = build_table(v)
    v.set_mode(CRUISE)
    assert table.set("LOITER_ALT", 0.0) == (True, "")
    h = -v.aircraft.pos_ned[2]
    v.set_mode(LOITER)
    assert ap.hold_alt == pytest.approx(h)
    v.set_mode(CRUISE)
    assert table.set("LOITER_ALT", 750.0) == (True, "")
    v.set_mode(LOITER)
    assert ap.hold_alt == 750.0
    assert table.set("LOITER_ALT", 700.0) == (True, "")
    v.step()
    assert ap.hold_alt == 700.0 and table.value("LOITER_ALT") == 700.0
    assert table.set("LOITER_ALT", -5.0)[0] is False
    assert table.set("LOITER_ALT", 0.0) == (True, "")
    v.step()
    assert ap.hold_alt == 700.0                   # 0 = "at entry": the present target stays
