"""What a ground station sees of the sim (issue 14), with plain pymavlink clients against the sim
started through its CLI (``python -m sim --speed 0 --port 0 --out udp:… --out tcp:127.0.0.1:0``):
the payload tracker is not an autopilot, the standard modes, honest status messages, the companion's
messages routed to the ground stations, the mission the companion uploads served to them, a TCP
ground-station link and one tlog per link.

The tests share one sim process and run in file order.
"""
from __future__ import annotations

import re
import time

import pytest
from pymavlink import mavutil

from sim_harness import SimProc, mav, mavlink_all, mission_items, upload_mission

def _wait(c, mtype, cond=lambda m: True, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = c.recv_match(blocking=True, timeout=0.1)
        if m is not None and m.get_type() == mtype and cond(m):
            return m
    raise AssertionError(f"no {mtype} within {timeout} s")


@pytest.fixture(scope="module")
def sim(logdir, listening_gcs):
    s = SimProc("params/scenarios/paper.toml", "--speed", "0", "--port", "0", "--log", str(logdir),
                "--out", f"udp:127.0.0.1:{listening_gcs.port}", "--out", "tcp:127.0.0.1:0")
    yield s
    s.stop()


def _peer(sim, sysid, compid, mav_type):
    """An ``all``-dialect connection to ``sim`` that has sent one heartbeat as ``mav_type``."""
    c = mavlink_all(f"udpout:127.0.0.1:{sim.port}", sysid, compid)
    c.mav.heartbeat_send(mav_type, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return c


@pytest.fixture(scope="module")
def gcs(sim):
    c = _peer(sim, 255, 190, mav.MAV_TYPE_GCS)
    yield c
    c.close()


@pytest.fixture(scope="module")
def companion(sim):
    c = _peer(sim, 1, 191, mav.MAV_TYPE_ONBOARD_CONTROLLER)
    yield c
    c.close()


def _command(c, cmd, *p, target=1, timeout=8.0):
    p = list(p) + [0.0] * (7 - len(p))
    for k in range(4):
        c.mav.command_long_send(target, 1, cmd, k, *p)
        try:
            return _wait(c, "COMMAND_ACK", lambda m: m.command == cmd, timeout=timeout / 4)
        except AssertionError:
            continue
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def test_payload_tracker_is_not_an_autopilot_and_sends_attitude(gcs):
    hb = _wait(gcs, "HEARTBEAT", lambda m: m.get_srcSystem() == 2)
    assert hb.get_srcComponent() != 1 and hb.autopilot == mav.MAV_AUTOPILOT_INVALID
    assert hb.type == mav.MAV_TYPE_GPS
    _wait(gcs, "ATTITUDE", lambda m: m.get_srcSystem() == 2)


def test_status_messages_are_honest(gcs):
    st = _wait(gcs, "SYS_STATUS", lambda m: m.get_srcSystem() == 1)
    fence, prearm = mav.MAV_SYS_STATUS_GEOFENCE, mav.MAV_SYS_STATUS_PREARM_CHECK
    assert not st.onboard_control_sensors_present & fence and st.onboard_control_sensors_health & fence
    assert st.onboard_control_sensors_enabled & prearm and st.onboard_control_sensors_health & prearm
    assert st.voltage_battery == 65535
    es = _wait(gcs, "EXTENDED_SYS_STATE", lambda m: m.get_srcSystem() == 1)
    assert es.landed_state == mav.MAV_LANDED_STATE_IN_AIR
    b1 = _wait(gcs, "BATTERY_STATUS", lambda m: m.get_srcSystem() == 1)
    b2 = _wait(gcs, "BATTERY_STATUS", lambda m: m.get_srcSystem() == 1 and m.energy_consumed > b1.energy_consumed,
               timeout=15.0)
    assert b2.energy_consumed > b1.energy_consumed >= 0      # the propulsive work grows in flight
    ack = _command(gcs, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    av = _wait(gcs, "AUTOPILOT_VERSION")
    assert av.flight_sw_version >> 8 != 0 and av.vendor_id and av.product_id


def test_standard_modes(gcs):
    ack = _command(gcs, mav.MAV_CMD_REQUEST_MESSAGE, 435, 0)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    seen = {}
    end = time.monotonic() + 5.0
    while len(seen) < 3 and time.monotonic() < end:
        m = gcs.recv_match(type="AVAILABLE_MODES", blocking=True, timeout=0.2)
        if m is not None:
            seen[m.custom_mode] = m
    assert set(seen) == {7, 12, 15} and all(m.number_modes == 3 for m in seen.values())
    assert seen[12].standard_mode == mav.MAV_STANDARD_MODE_ORBIT and seen[7].standard_mode == mav.MAV_STANDARD_MODE_CRUISE
    assert seen[15].properties & 2          # MAV_MODE_PROPERTY_NOT_USER_SELECTABLE
    ack = _command(gcs, mav.MAV_CMD_DO_SET_STANDARD_MODE, mav.MAV_STANDARD_MODE_ORBIT)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    cm = _wait(gcs, "CURRENT_MODE", lambda m: m.custom_mode == 12)
    assert cm.standard_mode == mav.MAV_STANDARD_MODE_ORBIT and cm.intended_custom_mode == 12
    assert _command(gcs, mav.MAV_CMD_DO_SET_STANDARD_MODE, mav.MAV_STANDARD_MODE_TAKEOFF).result == mav.MAV_RESULT_FAILED
    assert _command(gcs, mav.MAV_CMD_DO_SET_STANDARD_MODE, mav.MAV_STANDARD_MODE_CRUISE).result == mav.MAV_RESULT_ACCEPTED
    _wait(gcs, "HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode == 7)


def test_companion_messages_reach_the_ground_stations(companion, listening_gcs):
    companion.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    got = []

    def match(m):
        return m.get_srcComponent() == 191 and m.get_type() in ("STATUSTEXT", "NAMED_VALUE_FLOAT")
    end = time.monotonic() + 10.0
    while len({m.get_type() for m in got}) < 2 and time.monotonic() < end:
        companion.mav.statustext_send(6, b"towcable: hello ground")
        companion.mav.named_value_float_send(0, b"miss_m", 1.5)
        m = listening_gcs.recv(0.2)
        while m is not None:
            if match(m):
                got.append(m)
            m = listening_gcs.recv(0.01)
    kinds = {m.get_type(): m for m in got}
    assert set(kinds) == {"STATUSTEXT", "NAMED_VALUE_FLOAT"}, got
    assert kinds["STATUSTEXT"].text == "towcable: hello ground" and kinds["NAMED_VALUE_FLOAT"].value == 1.5


def _download(c, target=1):
    n = None
    for _ in range(4):                       # resent as ground stations do (a busy host drops datagrams)
        c.mav.mission_request_list_send(target, 1, 0)
        try:
            n = _wait(c, "MISSION_COUNT", lambda m: m.get_srcSystem() == target, timeout=2.5).count
            break
        except AssertionError:
            continue
    assert n is not None, "no MISSION_COUNT after 4 requests"
    got = []
    for seq in range(n):
        for _ in range(5):
            c.mav.mission_request_int_send(target, 1, seq, 0)
            try:
                it = _wait(c, "MISSION_ITEM_INT", lambda m: m.seq == seq, timeout=2.0)
                break
            except AssertionError:
                continue
        got.append((it.seq, it.command, it.x, it.y, it.z))
    c.mav.mission_ack_send(target, 1, 0, 0)
    return got


def test_mission_uploaded_by_the_companion_is_served(companion, gcs):
    items = mission_items(5)
    assert upload_mission(companion, items) == mav.MAV_MISSION_ACCEPTED
    got = _download(gcs)
    assert [(s, c, x, y) for s, c, x, y, _ in got] == [(s, c, x, y) for s, c, x, y, _ in items]
    assert [z for *_, z in got] == pytest.approx([z for *_, z in items])
    bad = [(0, 9999, 0, 0, 100.0)]
    assert upload_mission(companion, bad) == mav.MAV_MISSION_UNSUPPORTED
    assert len(_download(gcs)) == 5                      # a refused upload leaves the old mission
    mc = _wait(gcs, "MISSION_CURRENT", lambda m: m.get_srcSystem() == 1)
    assert mc.total == 5


def test_tcp_ground_station(sim):
    port = int(re.search(r"gcs tcp:127\.0\.0\.1:(\d+)", sim.ready_line).group(1))
    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=250, source_component=190,
                                   dialect="ardupilotmega")
    try:
        c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = _wait(c, "HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1)
        assert hb.type == mav.MAV_TYPE_FIXED_WING
        c.mav.param_request_read_send(1, 1, b"LIM_PITCH_MAX", -1)
        pv = _wait(c, "PARAM_VALUE", lambda m: m.param_id == "LIM_PITCH_MAX")
        assert pv.param_value > 0
    finally:
        c.close()


def test_one_tlog_per_link(sim, logdir):
    time.sleep(1.0)
    assert sim.stop() == 0
    names = {p.name for p in logdir.glob("*.tlog")}
    assert {"sim.tlog", "companion.tlog", "gcs.tlog"} <= names, names
    seen = {}
    for name in ("companion.tlog", "gcs.tlog"):
        f = mavutil.mavlink_connection(str(logdir / name), dialect="ardupilotmega")
        types = set()
        while True:
            m = f.recv_match()
            if m is None:
                break
            types.add((m.get_srcSystem(), m.get_srcComponent(), m.get_type()))
        seen[name] = types
    # the GCS link's tlog has the companion's routed messages, not the companion link's traffic to us
    assert (1, 191, "STATUSTEXT") in seen["gcs.tlog"]
    assert (1, 1, "HEARTBEAT") in seen["gcs.tlog"] and (1, 1, "COMMAND_ACK") not in seen["gcs.tlog"]
    assert (1, 1, "COMMAND_ACK") in seen["companion.tlog"] and (1, 1, "MISSION_ACK") in seen["companion.tlog"]
