"""A plain pymavlink client flies the sim started through its CLI (``python -m sim --speed 0
--port 0 --log DIR``): identity and modes, the payload system, params, message intervals, the
winch, GUIDED attitude setpoints, hostile input, logs and a clean SIGTERM exit.

The tests of this module share one sim process and run in file order (each leaves the vehicle
in CRUISE unless it says otherwise).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim_harness import SimProc, csv_rows, mav, mavutil

CABLE_M = 600.0   # paper scenario: sum(initial.link_lengths_m)


@pytest.fixture(scope="module")
def sim(logdir, listening_gcs):
    s = SimProc("params/scenarios/paper.toml", "--speed", "0", "--port", "0", "--log", str(logdir),
                "--out", f"udp:127.0.0.1:{listening_gcs.port}")
    yield s
    s.stop()


def test_identity_and_mode_name(sim, gcs):
    hb = gcs.wait("HEARTBEAT")
    assert hb.get_srcComponent() == 1
    assert hb.type == mav.MAV_TYPE_FIXED_WING and hb.autopilot == mav.MAV_AUTOPILOT_GENERIC
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert mavutil.mode_string_v10(hb) == "CRUISE"
    assert "ready: companion udp:127.0.0.1:" in sim.ready_line


def test_payload_system_below_behind_at_5hz(gcs):
    gcs.wait("HEARTBEAT", sysid=2)
    msgs = gcs.collect(4.0, {"LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"}, sysid=2)
    loc = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    glo = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    for ms in (loc, glo):
        span = (ms[-1].time_boot_ms - ms[0].time_boot_ms) / 1000.0
        assert (len(ms) - 1) / span >= 5.0
    ac = gcs.wait("LOCAL_POSITION_NED", sysid=1)
    tip = gcs.wait("LOCAL_POSITION_NED", sysid=2)
    rel = np.array([tip.x - ac.x, tip.y - ac.y, tip.z - ac.z])
    vel = np.array([ac.vx, ac.vy])
    dist = np.linalg.norm(rel)
    # a taut, slightly stretched, slightly curved line: the chord is a little shorter than the cable
    assert 0.9 * CABLE_M < dist < 1.01 * CABLE_M, dist
    assert rel[2] > 100.0, "payload below the aircraft"
    assert rel[:2] @ vel < 0, "payload behind the aircraft"


def test_ground_station_handshake(gcs):
    ack = gcs.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    av = gcs.wait("AUTOPILOT_VERSION")
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert gcs.command(mav.MAV_CMD_REQUEST_PROTOCOL_VERSION).result == mav.MAV_RESULT_ACCEPTED
    for mtype in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY):
        gcs.c.mav.mission_request_list_send(1, 1, mtype)
        mc = gcs.wait("MISSION_COUNT", lambda m: m.mission_type == mtype)
        assert mc.count == 0 and mc.target_system == 255 and mc.target_component == 190
    assert gcs.command(mav.MAV_CMD_GET_HOME_POSITION).result == mav.MAV_RESULT_ACCEPTED
    gcs.wait("HOME_POSITION")
    assert gcs.command(12345).result == mav.MAV_RESULT_UNSUPPORTED


def test_params_list_set_read(gcs):
    gcs.c.mav.param_request_list_send(1, 1)
    first = gcs.wait("PARAM_VALUE")
    n = first.param_count
    seen = {first.param_index: first}
    while len(seen) < n:
        m = gcs.wait("PARAM_VALUE")
        seen[m.param_index] = m
    names = {m.param_id for m in seen.values()}
    assert {"FS_TIMEOUT", "WINCH_RATE_MAX", "WIND_N", "RLL2SRV_P"} <= names
    assert math.isclose(next(m.param_value for m in seen.values() if m.param_id == "FS_TIMEOUT"), 1.0)

    gcs.c.mav.param_set_send(1, 1, b"FS_TIMEOUT", 2.5, mav.MAV_PARAM_TYPE_REAL32)
    assert math.isclose(gcs.wait("PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT").param_value, 2.5)
    assert math.isclose(gcs.param("FS_TIMEOUT"), 2.5)
    # out of range and NaN: refused, the old value comes back
    for bad in (-3.0, float("nan")):
        gcs.c.mav.param_set_send(1, 1, b"FS_TIMEOUT", bad, mav.MAV_PARAM_TYPE_REAL32)
        assert math.isclose(gcs.wait("PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT").param_value, 2.5)
    gcs.c.mav.param_set_send(1, 1, b"FS_TIMEOUT", 1.0, mav.MAV_PARAM_TYPE_REAL32)
    assert math.isclose(gcs.wait("PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT").param_value, 1.0)


def _rate_hz(msgs):
    span = (msgs[-1].time_boot_ms - msgs[0].time_boot_ms) / 1000.0
    return (len(msgs) - 1) / span


def test_message_interval(gcs):
    ack = gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 40000)   # 25 Hz
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    gcs.collect(0.3, {"ATTITUDE"})   # let the new interval take over
    r = _rate_hz(gcs.collect(4.0, {"ATTITUDE"}))
    assert abs(r - 25.0) < 0.5, r
    assert gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_VFR_HUD, -1).result == 0
    other = gcs.collect(3.0, {"ATTITUDE", "VFR_HUD"})
    assert not any(m.get_type() == "VFR_HUD" for m in other[5:])
    assert gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_VFR_HUD, 0).result == 0
    gcs.wait("VFR_HUD")
    # one-off
    assert gcs.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_SYSTEM_TIME).result == 0
    # an id the vehicle does not stream
    assert gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 11111, 1000).result == mav.MAV_RESULT_UNSUPPORTED


def test_data_streams_per_link_and_commands_on_out_link(gcs, listening_gcs):
    """REQUEST_DATA_STREAM (MAVProxy's way) on the --out link sets that link's rates only."""
    listening_gcs.wait("HEARTBEAT")               # a listening socket answers only peers it has heard
    listening_gcs.c.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 2, 1)
    listening_gcs.collect(2.0, {"ATTITUDE"})     # drain what queued up while nobody read this link
    assert listening_gcs.command(mav.MAV_CMD_GET_HOME_POSITION).result == mav.MAV_RESULT_ACCEPTED
    r2 = _rate_hz(listening_gcs.collect(5.0, {"ATTITUDE"}))
    r1 = _rate_hz(gcs.collect(2.0, {"ATTITUDE"}))
    assert abs(r2 - 2.0) < 0.1 and abs(r1 - 25.0) < 0.5, (r2, r1)
    listening_gcs.c.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 0, 0)
    listening_gcs.collect(1.0, {"GLOBAL_POSITION_INT"})
    late = listening_gcs.collect(3.0, {"GLOBAL_POSITION_INT", "ATTITUDE"})
    assert not any(m.get_type() == "ATTITUDE" for m in late)


def _winch_rate(gcs, seconds):
    ws = gcs.collect(seconds, {"WINCH_STATUS"})
    t = np.array([m.time_usec * 1e-6 for m in ws])
    L = np.array([m.line_length for m in ws])
    return np.polyfit(t, L, 1)[0], ws


def test_winch_rate_and_rate_limit_param(gcs):
    ack = gcs.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 2.0)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    gcs.collect(1.5, {"WINCH_STATUS"})          # 2 m/s at 2 m/s^2: 1 s to get there
    slope, ws = _winch_rate(gcs, 3.0)
    assert abs(slope - 2.0) < 0.02, slope
    assert all(abs(m.speed - 2.0) < 1e-3 for m in ws)
    assert ws[-1].status & 1 and ws[-1].tension > 50.0, "healthy and carrying the cable (kg)"
    # the rate limit is a param: 1 m/s caps the same command
    gcs.c.mav.param_set_send(1, 1, b"WINCH_RATE_MAX", 1.0, mav.MAV_PARAM_TYPE_REAL32)
    gcs.wait("PARAM_VALUE", lambda m: m.param_id == "WINCH_RATE_MAX")
    assert gcs.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 2.0).result == mav.MAV_RESULT_ACCEPTED
    gcs.collect(1.0, {"WINCH_STATUS"})
    slope, _ = _winch_rate(gcs, 2.0)
    assert abs(slope - 1.0) < 0.02, slope
    gcs.c.mav.param_set_send(1, 1, b"WINCH_RATE_MAX", 10.0, mav.MAV_PARAM_TYPE_REAL32)
    gcs.wait("PARAM_VALUE", lambda m: m.param_id == "WINCH_RATE_MAX")
    # reel back in by a relative length, then stop
    assert gcs.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 0.0).result == mav.MAV_RESULT_ACCEPTED
    gcs.collect(1.0, {"WINCH_STATUS"})
    L0 = gcs.wait("WINCH_STATUS").line_length
    assert gcs.command(mav.MAV_CMD_DO_WINCH, 1, 1, -5.0, 0).result == mav.MAV_RESULT_ACCEPTED
    ws = gcs.collect(6.0, {"WINCH_STATUS"})
    assert abs(ws[-1].line_length - (L0 - 5.0)) < 0.05 and abs(ws[-1].speed) < 1e-3
    assert gcs.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, float("nan")).result == mav.MAV_RESULT_DENIED


def test_guided_roll_setpoint_followed(gcs):
    att0 = gcs.wait("ATTITUDE")
    thr0 = gcs.wait("VFR_HUD").throttle / 100.0
    ack = gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    roll_c, pitch_c = math.radians(20.0), att0.pitch + 0.02
    rolls = []

    def companion(m):
        # answer every ATTITUDE with a setpoint stamped with its time (as a companion would)
        if m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1:
            gcs.setpoint(m.time_boot_ms, roll_c, pitch_c, thr0 + 0.1)
            rolls.append((m.time_boot_ms / 1000.0, m.roll))
    gcs.wait("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "GUIDED", on_msg=companion)
    gcs.collect(5.0, {"ATTITUDE"}, on_msg=companion)
    t = np.array([x[0] for x in rolls])
    r = np.array([x[1] for x in rolls])
    late = r[t > t[-1] - 1.5]
    assert abs(np.degrees(late.mean()) - 20.0) < 1.5, np.degrees(late.mean())
    assert np.degrees(np.abs(late - roll_c)).max() < 3.0
    # still GUIDED: the setpoints kept the failsafe away
    hb = gcs.wait("HEARTBEAT", on_msg=companion)
    assert mavutil.mode_string_v10(hb) == "GUIDED"
    # back to CRUISE with SET_MODE (the message, not the command)
    gcs.c.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 7)
    gcs.wait("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "CRUISE")


def test_hostile_input_ignored_and_counted(gcs):
    sys0 = gcs.wait("SYS_STATUS")
    sock = gcs.c.port
    rng = np.random.default_rng(1)
    for _ in range(50):
        sock.sendto(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes(), gcs.c.destination_addr)
    # a well-formed frame with a broken checksum
    m = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    buf = bytearray(m.pack(gcs.c.mav))
    buf[-1] ^= 0xFF
    for _ in range(5):
        sock.sendto(bytes(buf), gcs.c.destination_addr)
    # NaN quaternion, thrust out of range, zero quaternion, a command with NaN fields
    gcs.c.mav.set_attitude_target_send(0, 1, 1, 0, [float("nan"), 0, 0, 0], 0, 0, 0, 0.5)
    gcs.c.mav.set_attitude_target_send(0, 1, 1, 0, [1, 0, 0, 0], 0, 0, 0, 7.0)
    gcs.c.mav.set_attitude_target_send(0, 1, 1, 0, [0, 0, 0, 0], 0, 0, 0, 0.5)
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, float("nan"), float("nan")).result == mav.MAV_RESULT_DENIED
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, 3).result != mav.MAV_RESULT_ACCEPTED   # no such mode
    gcs.wait("SYS_STATUS", lambda m: m.errors_comm >= sys0.errors_comm + 5 and
             m.errors_count1 >= sys0.errors_count1 + 3)
    hb = gcs.wait("HEARTBEAT")
    assert mavutil.mode_string_v10(hb) == "CRUISE"


def test_protocol_version_on_the_wire(sim):
    """PROTOCOL_VERSION (300) is missing from pymavlink's dialects; check its frame against the
    MAVLink spec independently: CRC extra 217, payload <HHH8s8s (22 bytes, zero-truncated)."""
    import socket
    import struct
    import time
    from pymavlink.generator.mavcrc import x25crc
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(0.2)
    enc = mav.MAVLink(None, srcSystem=250, srcComponent=190)
    cmd = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, 300, 0, 0, 0, 0, 0, 0)
    frame = None
    try:
        for _ in range(5):
            s.sendto(cmd.pack(enc), ("127.0.0.1", sim.port))
            end = time.monotonic() + 2.0
            while frame is None and time.monotonic() < end:
                try:
                    buf = s.recv(2048)
                except socket.timeout:
                    continue
                if buf[0] == 0xFD and int.from_bytes(buf[7:10], "little") == 300:
                    frame = buf
            if frame is not None:
                break
    finally:
        s.close()
    assert frame is not None
    n = frame[1]
    crc = x25crc(frame[1:10 + n])
    crc.accumulate(bytes([217]))
    assert int.from_bytes(frame[10 + n:12 + n], "little") == crc.crc
    version, vmin, vmax = struct.unpack("<HHH", (frame[10:10 + n] + bytes(22))[:6])
    assert (version, vmin, vmax) == (200, 100, 200)


def test_sigterm_exits_cleanly_with_logs(sim, gcs, logdir):
    gcs.collect(1.0, {"ATTITUDE"})
    assert sim.stop() == 0, sim.stderr()[-2000:]
    rows = csv_rows(logdir / "truth.csv")
    assert rows and rows[0]["mode"] == "CRUISE"
    t = np.array([float(r["t_s"]) for r in rows])
    assert np.allclose(np.diff(t), 0.05, atol=1e-6), "20 Hz of sim time"
    assert {"GUIDED", "CRUISE"} <= {r["mode"] for r in rows}
    # the joint is 300 m of cable above the tip; the tip ~600 m from the aircraft
    r = rows[-1]
    tip = np.array([float(r[k]) for k in ("tip_n_m", "tip_e_m", "tip_d_m")])
    joint = np.array([float(r[k]) for k in ("joint_n_m", "joint_e_m", "joint_d_m")])
    acp = np.array([float(r[k]) for k in ("n_m", "e_m", "d_m")])
    assert 280.0 < np.linalg.norm(joint - tip) <= 300.0 * 1.01
    assert 0.9 * CABLE_M < np.linalg.norm(tip - acp) < 1.01 * CABLE_M
    nodes = csv_rows(logdir / "truth_nodes.csv")
    last_t = nodes[-1]["t_s"]
    last = [n for n in nodes if n["t_s"] == last_t]
    assert len(last) >= 21 and last[-1]["tension_N"] == ""
    # the tlog: readable by pymavlink, both systems in it, sim-time stamps increasing
    log = mavutil.mavlink_connection(str(logdir / "sim.tlog"), dialect="ardupilotmega")
    seen, stamps = set(), []
    while True:
        m = log.recv_match()
        if m is None:
            break
        seen.add((m.get_srcSystem(), m.get_type()))
        stamps.append(m._timestamp)
    assert {(1, "HEARTBEAT"), (2, "HEARTBEAT"), (1, "WINCH_STATUS"), (255, "COMMAND_LONG")} <= seen
    assert all(b >= a for a, b in zip(stamps, stamps[1:]))

