"""MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: the running sim starts a new flight at the scenario's initial
state, as a new sim process would (benchmarks/soak.py flies its consecutive flights this way).

The sim runs ``--lockstep``: outside GUIDED it flies in real time, so a client sees each boot's first
seconds."""
from __future__ import annotations

import math

import numpy as np

from sim_harness import mav

SIM_ARGS = ("--speed", "0", "--lockstep")       # the conftest's sim and gcs
REBOOT = mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
WINDOW_MS = (1000, 2500)                        # the part of each boot compared [ms of sim time]
CRUISE, GUIDED, LOITER = 7, 15, 12


def _boot_track(gcs, texts=None):
    """The vehicle's LOCAL_POSITION_NED over WINDOW_MS of the present boot: {time_boot_ms: (x, y, z, vx,
    vy, vz)} (read until a stamp past the window); STATUSTEXTs seen meanwhile appended to ``texts``."""
    track = {}

    def keep(m):
        if m.get_type() == "STATUSTEXT" and texts is not None:
            texts.append(m.text)
        if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() == 1 \
                and WINDOW_MS[0] <= m.time_boot_ms <= WINDOW_MS[1]:
            track[m.time_boot_ms] = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
    gcs.wait("LOCAL_POSITION_NED", lambda m: m.time_boot_ms > WINDOW_MS[1], timeout=30.0, on_msg=keep)
    return track


def _set_mode(gcs, mode):
    ack = gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.custom_mode == mode)


def test_reboot_restarts_the_flight_as_a_new_process_would(sim, gcs):
    fresh = _boot_track(gcs)                    # the process's own first boot
    gcs.c.mav.param_set_send(1, 1, b"FS_TIMEOUT", 2.5, mav.MAV_PARAM_TYPE_REAL32)
    assert math.isclose(gcs.wait("PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT").param_value, 2.5)
    _set_mode(gcs, LOITER)
    t_before = gcs.sim_time_s()
    texts = []
    ack = gcs.command(REBOOT, 1)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    def text(m):
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
    first = gcs.wait("ATTITUDE", lambda m: m.time_boot_ms < t_before * 1000.0, on_msg=text)
    assert first.time_boot_ms < 1000, first.time_boot_ms          # sim time starts again
    assert gcs.wait("HEARTBEAT", on_msg=text).custom_mode == CRUISE
    gcs.collect(0.2, ("ATTITUDE",), on_msg=text)
    assert math.isclose(gcs.param("FS_TIMEOUT"), 1.0)            # the scenario's value again
    rebooted = _boot_track(gcs, texts)
    assert any("Rebooted" in t for t in texts), texts
    common = sorted(set(fresh) & set(rebooted))
    assert len(common) >= 10, (len(fresh), len(rebooted))
    a = np.array([fresh[k] for k in common])
    b = np.array([rebooted[k] for k in common])
    assert np.abs(a - b).max() < 1e-3, np.abs(a - b).max(axis=0)   # the same flight, frame for frame
    assert np.abs(a[:, 3:]).max() > 10.0                            # and a moving one


def test_reboot_is_refused_in_guided_and_the_flight_goes_on(sim, gcs):
    _set_mode(gcs, GUIDED)
    t_before = gcs.sim_time_s()
    ack = gcs.command(REBOOT, 1)
    assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.sim_time_s() >= t_before                             # no new boot
    _set_mode(gcs, LOITER)


def test_other_reboot_shutdown_requests_are_unsupported(sim, gcs):
    for p1, p2 in ((0.0, 0.0), (2.0, 0.0), (1.0, 1.0)):            # nothing, shutdown, + the computer
        t_before = gcs.sim_time_s()
        assert gcs.command(REBOOT, p1, p2).result == mav.MAV_RESULT_UNSUPPORTED
        assert gcs.sim_time_s() >= t_before
