"""LOITER targets over the wire: MAV_CMD_DO_REPOSITION (COMMAND_INT), MAV_CMD_DO_CHANGE_ALTITUDE
(COMMAND_LONG) and the LOITER_ALT parameter, from a plain pymavlink ground station to the sim process.
(The orbit these targets give is checked in-process: tests/test_sim_loiter.py.)"""
from __future__ import annotations


from sim_harness import mav
from towcable.frames import ned_to_geodetic

SIM_ARGS = ("params/scenarios/paper.toml", "--speed", "1")      # the conftest's sim and gcs


def _command_int(gcs, cmd, frame, p, x, y, z, tries=4):
    for _ in range(tries):
        gcs.c.mav.command_int_send(1, 1, frame, cmd, 0, 0, *p, x, y, z)
        try:
            return gcs.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout=2.5)
        except AssertionError:
            continue
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def test_reposition_enters_loiter_about_the_point(gcs, paper_scenario):
    s = paper_scenario
    lat, lon, _ = ned_to_geodetic(-1200.0, 300.0, 0.0, s.sim.home_lat_deg, s.sim.home_lon_deg,
                                  s.atmosphere.ground_altitude_m)
    texts = []
    on = (lambda m: texts.append(m.text) if m.get_type() == "STATUSTEXT" else None)
    ack = _command_int(gcs, mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                       [-1.0, mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 450.0, 1.0],
                       int(round(lat * 1e7)), int(round(lon * 1e7)), 520.0)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    gcs.wait("HEARTBEAT", lambda m: m.custom_mode == 12, on_msg=on)
    gcs.collect(0.5, {"ATTITUDE"}, on_msg=on)
    assert any("Loiter R 450 m ccw alt 520 m" in t for t in texts), texts


def test_change_altitude_and_refusals(gcs):
    ack = gcs.command(mav.MAV_CMD_DO_CHANGE_ALTITUDE, 540.0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    ack = gcs.command(mav.MAV_CMD_DO_CHANGE_ALTITUDE, 540.0, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT)
    assert ack.result == mav.MAV_RESULT_DENIED
    gcs.wait("STATUSTEXT", lambda m: "frame 10" in m.text)
    assert gcs.param("LOITER_ALT") == 0.0
    gcs.c.mav.param_set_send(1, 1, b"FS_TIMEOUT", 60.0, mav.MAV_PARAM_TYPE_REAL32)   # GUIDED stays GUIDED
    gcs.wait("PARAM_VALUE", lambda m: m.param_id == "FS_TIMEOUT" and m.param_value == 60.0)
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15).result == 0
    ack = gcs.command(mav.MAV_CMD_DO_CHANGE_ALTITUDE, 540.0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    ack = _command_int(gcs, mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                       [-1.0, 0.0, 300.0, 0.0], 0, 0, float("nan"))
    assert ack.result == mav.MAV_RESULT_FAILED          # not in LOITER and no CHANGE_MODE flag
