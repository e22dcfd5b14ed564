"""Setpoint-loss failsafe, through the CLI-started sim (``--speed 0``): in GUIDED, setpoints older
than FS_TIMEOUT (sim time) -> LOITER within the timeout + 0.5 s of sim time, the winch brakes and
locks, a STATUSTEXT says why, and the timeout follows the param."""
from __future__ import annotations

import math

import pytest

from sim_harness import mav, mavutil

LOCKED = 16


@pytest.fixture(scope="module")
def link(sim, gcs):
    return sim, gcs


def _fly_then_go_silent(c, sim_seconds):
    """Answer ATTITUDE with setpoints for ``sim_seconds``; returns the sim time [s] of the ATTITUDE
    answered last (a lower bound of the vehicle's receive time of the last setpoint)."""
    att = c.wait("ATTITUDE")
    thr = c.wait("VFR_HUD").throttle / 100.0
    state = {"t0": None, "last": None}

    def companion(m):
        if m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1:
            t = m.time_boot_ms / 1000.0
            state["t0"] = t if state["t0"] is None else state["t0"]
            if t - state["t0"] <= sim_seconds:
                c.setpoint(m.time_boot_ms, 0.0, att.pitch, thr)
                state["last"] = t
    assert c.command(mav.MAV_CMD_DO_SET_MODE, 1, 15).result == mav.MAV_RESULT_ACCEPTED
    c.wait("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "GUIDED", on_msg=companion)
    c.collect(sim_seconds + 0.1, {"ATTITUDE"}, on_msg=companion)
    return state["last"]


def _failsafe_time(c):
    """(sim time of the ATTITUDE right after the failsafe STATUSTEXT, its text)."""
    txt = c.wait("STATUSTEXT", lambda m: "no setpoint" in m.text, timeout=20.0)
    return c.wait("ATTITUDE").time_boot_ms / 1000.0, txt.text


def test_setpoint_loss_loiter_and_winch_hold(link):
    sim, c = link
    assert c.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 1.0).result == mav.MAV_RESULT_ACCEPTED
    t_last = _fly_then_go_silent(c, 3.0)
    # the winch is still paying out while the setpoints flow
    assert c.wait("WINCH_STATUS").speed > 0.9
    t_fs, text = _failsafe_time(c)
    reaction = t_fs - t_last
    print(f"\nfailsafe: FS_TIMEOUT 1.0 s, LOITER {reaction:.3f} s of sim time after the last setpoint; {text!r}")
    assert 1.0 < reaction <= 1.5, reaction
    hb = c.wait("HEARTBEAT")
    assert mavutil.mode_string_v10(hb) == "LOITER" and hb.system_status == mav.MAV_STATE_CRITICAL
    # winch: brakes (1 m/s at 2 m/s^2: 0.5 s) and locks; the length then stays put
    ws = c.collect(3.0, {"WINCH_STATUS"})
    settled = [m for m in ws if m.time_usec * 1e-6 > t_fs + 0.6]
    assert settled and all(abs(m.speed) < 1e-3 and m.status & LOCKED for m in settled)
    assert max(m.line_length for m in settled) - min(m.line_length for m in settled) < 1e-6
    r = c.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 1.0)
    assert r.result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    # LOITER circles: the bank settles away from wings-level
    att = c.collect(3.0, {"ATTITUDE"})
    assert abs(math.degrees(att[-1].roll)) > 3.0


def test_timeout_follows_param(link):
    sim, c = link
    c.c.mav.param_set_send(1, 1, b"FS_TIMEOUT", 2.0, mav.MAV_PARAM_TYPE_REAL32)
    assert c.wait("PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT").param_value == 2.0
    t_last = _fly_then_go_silent(c, 1.0)
    t_fs, _ = _failsafe_time(c)
    print(f"\nfailsafe: FS_TIMEOUT 2.0 s, LOITER {t_fs - t_last:.3f} s of sim time after the last setpoint")
    assert 2.0 < t_fs - t_last <= 2.5
