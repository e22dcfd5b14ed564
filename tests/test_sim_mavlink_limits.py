"""Issue 15's vehicle-side defects, end to end through the CLI-started sim (``python -m sim``):

* peer-table lock-out: 16 source ports with one unsigned HEARTBEAT each, then a spoofed-port flood;
  a correctly signed client still gets telemetry within 1 s;
* commands an autopilot range-checks: PARAM_SET LIM_ROLL_DEG = -45 is refused (PARAM_ERROR, the
  unchanged PARAM_VALUE, a STATUSTEXT) and the aircraft does not bank; DO_WINCH with 1e30 m or m/s is
  DENIED (not clamped) and the drum does not move; SET_MESSAGE_INTERVAL(HEARTBEAT, -1) silences the
  requesting peer's heartbeat only;
* the heartbeat is a liveness signal: it keeps >= ~1 Hz of wall time while a lockstep gate holds the
  clock, and on a host too slow for real time.

Networking: 127.0.0.1 only; every process started is stopped by its PID; every wait is bounded.
"""
from __future__ import annotations

import os
import socket
import threading
import time

import numpy as np

import hostile_traffic as H
from sim_harness import Client, SimProc, mav

HB_GAP_MAX_S = 1.2


def test_signed_client_gets_telemetry_despite_squatters_and_a_spoofed_port_flood(tmp_path):
    key = os.urandom(32)
    kf = tmp_path / "key.hex"
    kf.write_text(key.hex() + "\n")
    kf.chmod(0o600)
    sim = SimProc("--speed", "1", "--port", "0", "--signing-key", str(kf))
    squatters = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(16)]
    stop, sent = threading.Event(), [0]

    def flood():                      # a valid unsigned HEARTBEAT from a new source port each time
        frame = H.heartbeat(250, 190)
        while not stop.is_set() and sent[0] < 20000:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.sendto(frame, ("127.0.0.1", sim.port))
            s.close()
            sent[0] += 1
            time.sleep(0.0005)
    th = threading.Thread(target=flood, daemon=True)
    try:
        for s in squatters:           # the table the old vehicle had (16 places) is now full
            s.sendto(H.heartbeat(249, 190), ("127.0.0.1", sim.port))
        time.sleep(0.3)
        after_squatters = H.first_telemetry_s(sim.port, key, 240)
        th.start()
        time.sleep(1.0)
        during_flood = [H.first_telemetry_s(sim.port, key, 241 + i) for i in range(3)]
        print(f"\nsigned client's first telemetry: {after_squatters:.2f} s after 16 squatters; "
              f"{', '.join(f'{x:.2f}' for x in during_flood)} s during a flood of {sent[0]} spoofed ports")
        assert after_squatters <= 1.0 and max(during_flood) <= 1.0
    finally:
        stop.set()
        th.join(5)
        for s in squatters:
            s.close()
        assert sim.stop() == 0, sim.stderr()[-2000:]


def test_negative_roll_limit_refused_with_param_error_and_no_bank(sim, gcs):
    texts = []

    def keep(m):
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
    gcs.c.mav.param_set_send(1, 1, b"LIM_ROLL_DEG", -45.0, mav.MAV_PARAM_TYPE_REAL32)
    err = gcs.wait("PARAM_ERROR", on_msg=keep)
    assert err.param_id == "LIM_ROLL_DEG" and err.error == mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    assert err.target_system == 255 and err.target_component == 190
    pv = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "LIM_ROLL_DEG", on_msg=keep)
    assert pv.param_value == 45.0, "the unchanged value comes back"
    gcs.wait("STATUSTEXT", lambda m: "LIM_ROLL_DEG" in m.text, timeout=5.0, on_msg=keep) \
        if not any("LIM_ROLL_DEG" in t for t in texts) else None
    # the aircraft keeps flying level in CRUISE (with the limit taken, it held a 46 deg bank)
    rolls = [abs(m.roll) for m in gcs.collect(8.0, {"ATTITUDE"})]
    print(f"\nLIM_ROLL_DEG = -45 refused; |roll| over the next 8 s of sim time <= {np.degrees(max(rolls)):.2f} deg")
    assert np.degrees(max(rolls)) < 5.0


def test_winch_command_beyond_its_physical_range_is_denied_not_clamped(sim, gcs):
    L0 = gcs.wait("WINCH_STATUS").line_length
    for p3, p4, what in ((1e30, 0.0, "length"), (0.0, 1e30, "rate")):
        action = 1 if what == "length" else 2
        ack = gcs.command(mav.MAV_CMD_DO_WINCH, 1, action, p3, p4)
        assert ack.result == mav.MAV_RESULT_DENIED, (what, ack.result)
        gcs.wait("STATUSTEXT", lambda m, w=what: m.text.startswith(f"DO_WINCH {w}"), timeout=5.0)
    ws = gcs.collect(2.0, {"WINCH_STATUS"})
    assert max(abs(m.speed) for m in ws) < 1e-3 and max(abs(m.line_length - L0) for m in ws) < 1e-3


def test_message_interval_changes_the_requesting_peers_stream_only(sim, gcs):
    quiet = Client(sim.port, sysid=250)
    try:
        quiet.wait("HEARTBEAT")
        ack = quiet.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HEARTBEAT, -1)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        t_end = time.monotonic() + 3.0           # ~60 s of sim time at --speed 0
        hb_quiet = hb_other = 0
        while time.monotonic() < t_end:
            m = quiet.recv(0.02)
            hb_quiet += m is not None and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
            while True:
                m = gcs.c.recv_msg()
                if m is None:
                    break
                hb_other += m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
        print(f"\nafter SET_MESSAGE_INTERVAL(HEARTBEAT, -1) from one peer: it got {hb_quiet} heartbeats, "
              f"the other peer {hb_other}")
        assert hb_quiet <= 1 and hb_other >= 10
        assert quiet.wait("HEARTBEAT", sysid=2), "its payload heartbeat is another stream"
    finally:
        quiet.close()


def _heartbeat_gaps(client, seconds, stamps=None):
    """Wall-time gaps between the vehicle's heartbeats over ``seconds``; the time_boot_ms of the
    ATTITUDEs seen meanwhile are appended to ``stamps``."""
    t, out = time.monotonic(), []
    while time.monotonic() - t < seconds:
        m = client.recv(0.05)
        if m is None or m.get_srcSystem() != 1:
            continue
        if m.get_type() == "HEARTBEAT":
            out.append(time.monotonic())
        elif m.get_type() == "ATTITUDE" and stamps is not None:
            stamps.append(m.time_boot_ms)
    return np.diff([t] + out + [time.monotonic()])


def test_heartbeat_goes_on_while_the_lockstep_gate_holds_the_clock():
    sim = SimProc("--speed", "1", "--port", "0", "--lockstep")
    c = Client(sim.port)
    try:
        c.wait("HEARTBEAT")
        c.c.mav.param_set_send(1, 1, b"LS_GRACE", 10.0, mav.MAV_PARAM_TYPE_REAL32)
        c.wait("PARAM_VALUE", lambda m: m.param_id == "LS_GRACE" and m.param_value == 10.0)
        assert c.command(mav.MAV_CMD_DO_SET_MODE, 1, 15).result == mav.MAV_RESULT_ACCEPTED
        c.wait("HEARTBEAT", lambda m: m.custom_mode == 15)
        t_held = c.wait("ATTITUDE").time_boot_ms           # no setpoint: the gate holds the clock
        stamps = [t_held]
        gaps = _heartbeat_gaps(c, 4.0, stamps)
        t_after = max(stamps)
        print(f"\nlockstep hold: sim clock {t_held} -> {t_after:.0f} ms over 4 s of wall time; "
              f"longest heartbeat gap {gaps.max():.2f} s")
        assert t_after - t_held < 200, "the gate held the clock"
        assert gaps.max() <= HB_GAP_MAX_S
    finally:
        c.close()
        assert sim.stop() == 0, sim.stderr()[-2000:]


def test_heartbeat_keeps_wall_time_on_a_host_too_slow_for_real_time():
    """In-process: each frame takes an extra 20 ms of wall time (a host at ~1/3 of real time, as under
    load); the heartbeat still comes at least every ~1.1 s of wall time."""
    from sim.cli import SimRunner
    from towcable.params import load_scenario
    listener = Client.listening()
    r = SimRunner(load_scenario(None), speed=1.0, port=0, outs=[f"udpout:127.0.0.1:{listener.port}"], duration_s=2.0)
    step = r.vehicle.step

    def slow_step():
        step()
        time.sleep(0.02)
    r.vehicle.step = slow_step
    th = threading.Thread(target=r.run, daemon=True)
    try:
        th.start()
        gaps = _heartbeat_gaps(listener, 4.0)
        rtf = r.vehicle.t_s / 4.0
        print(f"\nslow host ({rtf:.2f}x real time): longest heartbeat gap {gaps.max():.2f} s of wall time")
        assert rtf < 0.6 and gaps.max() <= HB_GAP_MAX_S
    finally:
        r.stop()
        th.join(10)
        listener.close()
