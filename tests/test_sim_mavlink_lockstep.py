"""``--lockstep``: in GUIDED the sim never runs more than one setpoint period (LS_PERIOD, 50 ms of sim
time) past the newest SET_ATTITUDE_TARGET.time_boot_ms, so a companion slower than the host is not
out-run (no failsafe although it answers only every 0.25 s of wall time); a companion that goes
silent does not freeze the sim: after LS_GRACE (1 s wall) it runs on and the sim-time failsafe fires.
"""
from __future__ import annotations

import time

from sim_harness import Client, SimProc, mav, mavutil

PERIOD_MS = 50.0


def test_slow_companion_never_outrun_silent_one_does_not_freeze():
    sim = SimProc("--speed", "0", "--port", "0", "--lockstep")
    c = Client(sim.port)
    try:
        att = c.wait("ATTITUDE")
        thr = c.wait("VFR_HUD").throttle / 100.0
        # a long grace while this client drains what the sim sent before GUIDED (at --speed 0)
        c.c.mav.param_set_send(1, 1, b"LS_GRACE", 5.0, mav.MAV_PARAM_TYPE_REAL32)
        assert c.wait("PARAM_VALUE", lambda m: m.param_id == "LS_GRACE").param_value == 5.0
        assert c.command(mav.MAV_CMD_DO_SET_MODE, 1, 15).result == mav.MAV_RESULT_ACCEPTED
        c.wait("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "GUIDED")
        # drain what the sim sent before GUIDED; held at the gate, it then goes quiet
        quiet = time.monotonic() + 0.2
        latest = 0
        while time.monotonic() < quiet:
            m = c.recv(0.05)
            if m is not None:
                quiet = time.monotonic() + 0.2
                if m.get_srcSystem() == 1 and hasattr(m, "time_boot_ms"):
                    latest = max(latest, m.time_boot_ms)
        newest = None          # newest stamp sent [ms]
        ahead = []             # how far past the newest stamp the vehicle's clock got [ms]
        t_prev = None
        steps = []
        for _ in range(8):
            seen = latest
            end = time.monotonic() + 0.25        # a slow companion: one setpoint per 0.25 s wall
            while time.monotonic() < end:
                m = c.recv(0.05)
                if m is None or m.get_srcSystem() != 1:
                    continue
                if m.get_type() == "STATUSTEXT":
                    raise AssertionError(m.text)
                if hasattr(m, "time_boot_ms"):
                    seen = max(seen, m.time_boot_ms)
            if newest is not None:
                ahead.append(seen - newest)
            if t_prev is not None:
                steps.append(seen - t_prev)
            t_prev = seen
            c.setpoint(seen, 0.0, att.pitch, thr)
            newest = latest = seen
        print(f"\nlockstep: vehicle clock past the newest stamp: max {max(ahead):.1f} ms; "
              f"sim advance per 0.25 s wall: {min(steps):.0f}..{max(steps):.0f} ms")
        assert max(ahead) <= PERIOD_MS + 1.0, ahead
        assert min(ahead) >= PERIOD_MS - 10.0, "the sim runs up to the gate, not short of it"
        # no STATUSTEXT came during the slow phase (a failsafe would have announced LOITER)

        # silence: the sim waits LS_GRACE of wall time, then runs on; the failsafe fires in sim time
        c.c.mav.param_set_send(1, 1, b"LS_GRACE", 1.0, mav.MAV_PARAM_TYPE_REAL32)
        t_silent = time.monotonic()
        assert c.wait("PARAM_VALUE", lambda m: m.param_id == "LS_GRACE").param_value == 1.0
        txt = c.wait("STATUSTEXT", lambda m: m.text.startswith("Lockstep"), timeout=10.0)
        waited = time.monotonic() - t_silent
        fs = c.wait("STATUSTEXT", lambda m: m.text.startswith("Mode LOITER"), timeout=10.0)
        waited_fs = time.monotonic() - t_silent
        print(f"lockstep: silent companion -> '{txt.text}' after {waited:.2f} s wall, "
              f"'{fs.text}' after {waited_fs:.2f} s wall")
        assert 0.9 < waited < 2.0 and waited_fs < waited + 2.0
        t1 = c.sim_time_s()
        t2 = None
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            t2 = c.sim_time_s()
            if t2 > t1 + 2.0:
                break
        assert t2 > t1 + 2.0, "the sim runs on in LOITER"
        assert mavutil.mode_string_v10(c.wait("HEARTBEAT")) == "LOITER"
    finally:
        c.close()
        assert sim.stop() == 0
