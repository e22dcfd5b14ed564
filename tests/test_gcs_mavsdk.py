"""MAVSDK-Python 4.x (a native binding; ``pip install mavsdk``) as a ground station of the sim (issue
14 acceptance): it connects on the sim's ``--out`` link, finds exactly one autopilot (the payload
tracker is not one), reads position, attitude, battery, in-air state and health (armable), downloads
the mission a companion uploaded and the parameters.  Skipped when the binding or its native library
cannot load.  The sim is started through its CLI on ports picked at run time and stopped by PID.
"""
from __future__ import annotations

import asyncio
import math
import time

import pytest

from sim_harness import SimProc, mav, mavlink_all, mission_items, upload_mission

try:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    _ = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    HAVE_MAVSDK = True
except Exception as exc:  # noqa: BLE001 — no wheel, or its native library does not load here
    HAVE_MAVSDK, WHY = False, f"mavsdk unavailable: {exc!r}"

pytestmark = pytest.mark.skipif(not HAVE_MAVSDK, reason=WHY if not HAVE_MAVSDK else "")

from companion.cmd_fly import free_udp_port  # noqa: E402


async def _first(agen, timeout=10.0):
    async def one():
        async for x in agen:
            return x
    return await asyncio.wait_for(one(), timeout)


async def _ground_station(port, n_items):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    m = Mavsdk(cfg)
    try:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        ap = await m.first_autopilot(timeout_s=20.0)
        assert ap is not None, "no autopilot"
        await asyncio.sleep(2.0)                     # every system that heartbeats has been seen
        autopilots = [s for s in await m.get_systems() if await s.has_autopilot()]
        tel = TelemetryAsync(ap)
        pos = await _first(tel.subscribe_position())
        att = await _first(tel.subscribe_attitude_euler())
        bat = await _first(tel.subscribe_battery())
        in_air = await _first(tel.subscribe_in_air())
        health = await _first(tel.subscribe_health(), timeout=15.0)
        mission = await asyncio.wait_for(MissionRawAsync(ap).download_mission(), 30.0)
        params = await asyncio.wait_for(ParamAsync(ap).get_all_params(), 60.0)
        return dict(n_autopilots=len(autopilots), sysid=await ap.get_system_id(), pos=pos, att=att, bat=bat,
                    in_air=in_air, health=health, mission=mission, params=params)
    finally:
        destroy = getattr(m, "destroy", None)
        if destroy is not None:
            r = destroy()
            if asyncio.iscoroutine(r):
                await r


def test_mavsdk_sees_one_autopilot_and_the_operation():
    q = free_udp_port()
    sim = SimProc("params/scenarios/paper.toml", "--speed", "1", "--port", "0", "--out", f"udp:127.0.0.1:{q}")
    comp = mavlink_all(f"udpout:127.0.0.1:{sim.port}", 1, 191)
    try:
        comp.mav.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        items = mission_items(6)
        assert upload_mission(comp, items) == mav.MAV_MISSION_ACCEPTED
        t0 = time.monotonic()
        got = asyncio.run(asyncio.wait_for(_ground_station(q, len(items)), 150.0))
        print(f"\nMAVSDK: connected and read everything in {time.monotonic() - t0:.1f} s")
    finally:
        comp.close()
        sim.stop()
    assert got["n_autopilots"] == 1 and got["sysid"] == 1
    assert abs(got["pos"].relative_altitude_m) > 100.0 and math.isfinite(got["pos"].latitude_deg)
    assert math.isfinite(got["att"].roll_deg) and math.isfinite(got["att"].yaw_deg)
    assert got["bat"] is not None
    assert got["in_air"] is True
    assert got["health"].is_armable is True
    mi = got["mission"]
    assert [it.command for it in mi] == [c for _, c, *_ in items]
    assert [it.x for it in mi] == [x for _, _, x, _, _ in items]
    names = {p.name for p in got["params"].float_params}
    assert {"LIM_PITCH_MIN", "LIM_PITCH_MAX", "ARMING_CHECK", "FS_TIMEOUT"} <= names
