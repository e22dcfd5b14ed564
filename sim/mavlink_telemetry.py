"""The messages the vehicle sends, built from its state: the aircraft's (system 1) and the payload
tracker's (system 2).  Positions, velocities, attitude and tension are the sensors' readings
(sim/sensors.py: truth + noise, none while the payload GPS is lost); everything else is read off the
vehicle.  Stamps are sim time (``time_boot_ms`` = sim ms since start; SYSTEM_TIME.time_unix_usec =
wall clock at start + sim time).  Contents per message: docs/protocol.md "Vehicle -> everyone".

SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE and AUTOPILOT_VERSION are sim/mavlink_status.py's,
CURRENT_MODE sim/mavlink_modes.py's, MISSION_CURRENT sim/mavlink_mission_store.py's; the payload
tracker (system 2) sends HEARTBEAT (MAV_TYPE_GPS, MAV_AUTOPILOT_INVALID: not an autopilot),
GLOBAL_POSITION_INT, LOCAL_POSITION_NED and ATTITUDE (roll and pitch 0, yaw = the course of its velocity;
rates 0: a point payload's attitude is not measured), as ArduPilot's SITL slung payload does.
"""
from __future__ import annotations

import math
import struct

from pymavlink.quaternion import Quaternion

from towcable.constants import G0
from towcable.modes import GUIDED, LOITER

from . import mavlink_status
from .mavlink_dialect import (MSG_ATTITUDE, MSG_ATTITUDE_TARGET, MSG_AUTOPILOT_VERSION, MSG_BATTERY_STATUS,
                              MSG_CURRENT_MODE, MSG_EXTENDED_SYS_STATE, MSG_GLOBAL_POSITION_INT, MSG_GPS_RAW_INT,
                              MSG_HEARTBEAT, MSG_HOME_POSITION, MSG_LOCAL_POSITION_NED, MSG_MISSION_CURRENT,
                              MSG_PROTOCOL_VERSION, MSG_SYS_STATUS, MSG_SYSTEM_TIME, MSG_VFR_HUD, MSG_WIND, MSG_WIND_COV,
                              MSG_WINCH_STATUS, VEHICLE_SYSID, MAVLink_protocol_version_message, mav)
from .mavlink_modes import current_mode


def _i32(x):
    return int(max(-2**31, min(2**31 - 1, round(x)))) if math.isfinite(x) else 0


def _i16(x):
    return int(max(-2**15, min(2**15 - 1, round(x)))) if math.isfinite(x) else 0


class Telemetry:
    """Builds the messages of one :class:`sim.vehicle.Vehicle`.  ``counters``: the endpoint's
    counters (SYS_STATUS reports them); ``wall_epoch_s``: wall clock at the start [s]."""

    def __init__(self, vehicle, counters, wall_epoch_s, status=None, mission=None):
        self.v = vehicle
        self.status = status if status is not None else mavlink_status.VehicleStatus(vehicle.mode)
        self.mission = mission
        self.counters = counters
        self.wall_epoch_s = wall_epoch_s
        self.last_error = ""
        self._cache = {}
        self._cache_key = None
        self._vehicle = {MSG_HEARTBEAT: self._heartbeat, MSG_SYS_STATUS: self._sys_status,
                         MSG_SYSTEM_TIME: self._system_time, MSG_ATTITUDE: self._attitude,
                         MSG_LOCAL_POSITION_NED: self._local_position, MSG_GLOBAL_POSITION_INT: self._global_position,
                         MSG_GPS_RAW_INT: self._gps_raw, MSG_VFR_HUD: self._vfr_hud, MSG_HOME_POSITION: self._home,
                         MSG_WINCH_STATUS: self._winch_status, MSG_ATTITUDE_TARGET: self._attitude_target,
                         MSG_AUTOPILOT_VERSION: self.status.autopilot_version,
                         MSG_PROTOCOL_VERSION: self._protocol_version,
                         MSG_BATTERY_STATUS: lambda: mavlink_status.battery_status(self.v),
                         MSG_EXTENDED_SYS_STATE: lambda: mavlink_status.extended_sys_state(self.v),
                         MSG_CURRENT_MODE: lambda: current_mode(self.v, self.status),
                         MSG_MISSION_CURRENT: self._mission_current,
                         MSG_WIND_COV: self._wind_cov, MSG_WIND: self._wind}
        self._payload = {MSG_HEARTBEAT: self._payload_heartbeat, MSG_LOCAL_POSITION_NED: self._payload_local,
                         MSG_GLOBAL_POSITION_INT: self._payload_global, MSG_ATTITUDE: self._payload_attitude}

    def build(self, msgid, sysid):
        """The message ``msgid`` of system ``sysid`` for the current state (one object per frame), or
        None (not a message of that system, no payload fix, or a non-finite state)."""
        key = (self.v.frame, self.v.sensors.frame)
        if self._cache_key != key:
            self._cache.clear()
            self._cache_key = key
        m = self._cache.get((sysid, msgid))
        if m is None:
            f = (self._vehicle if sysid == VEHICLE_SYSID else self._payload).get(msgid)
            try:
                m = f() if f is not None else None
            except (ValueError, OverflowError, TypeError, struct.error) as exc:
                # a non-finite state (a diverged model) must not stop the telemetry
                self.counters["handler_errors"] += 1
                self.last_error = f"build {msgid}: {type(exc).__name__}: {exc}"
                m = None
            if m is not None:
                self._cache[(sysid, msgid)] = m
        return m

    def clear(self) -> None:
        """Forget the messages built for the present frame (the vehicle was rebooted)."""
        self._cache.clear()
        self._cache_key = None

    def _ms(self):
        return int(round(self.v.t_s * 1000.0)) & 0xFFFFFFFF

    def _usec(self):
        return int(self.v.t_s * 1e6)

    # ------------------------------------------------------------------ the aircraft (system 1)
    def _heartbeat(self):
        v = self.v
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if v.mode == GUIDED:
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if v.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        status = mav.MAV_STATE_CRITICAL if (v.mode == LOITER and v.failsafes) else mav.MAV_STATE_ACTIVE
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_GENERIC, base, v.mode, status, 3)

    def _sys_status(self):
        return self.status.sys_status(self.v, self.counters)

    def _mission_current(self):
        return None if self.mission is None else self.mission.progress.mission_current(self.v.mode)

    def _system_time(self):
        return mav.MAVLink_system_time_message(int((self.wall_epoch_s + self.v.t_s) * 1e6), self._ms())

    def _attitude(self):
        r, p, y = self.v.sensors.attitude()
        pr, qr, rr = (float(x) for x in self.v.aircraft.body_rates)
        return mav.MAVLink_attitude_message(self._ms(), r, p, y, pr, qr, rr)

    def _local_position(self):
        return self._local(*self.v.sensors.aircraft_pos_vel())

    def _global_position(self):
        pos, vel = self.v.sensors.aircraft_pos_vel()
        return self._global(pos, vel, math.degrees(float(self.v.aircraft.euler_rad[2])))

    def _gps_raw(self):
        pos, vel = self.v.sensors.aircraft_pos_vel()
        lat, lon, alt = self.v.geodetic(pos)
        vn, ve, _ = (float(x) for x in vel)
        gs, cog = math.hypot(vn, ve), math.degrees(math.atan2(ve, vn)) % 360.0
        return mav.MAVLink_gps_raw_int_message(self._usec(), mav.GPS_FIX_TYPE_3D_FIX, _i32(lat * 1e7), _i32(lon * 1e7),
                                               _i32(alt * 1000), 80, 120, min(_i32(gs * 100), 65534),
                                               min(_i32(cog * 100), 35999), 14)

    def _vfr_hud(self):
        ac = self.v.aircraft
        vn, ve, vd = (float(x) for x in ac.vel_ned)
        _, _, alt = self.v.geodetic(ac.pos_ned)
        hdg = int(round(math.degrees(float(ac.euler_rad[2])))) % 360
        thr = int(round(100 * min(max(float(ac.throttle), 0.0), 1.0)))
        return mav.MAVLink_vfr_hud_message(self.v.sensors.airspeed_mps(), math.hypot(vn, ve), hdg, thr, alt, -vd)

    def _wind_cov(self):
        ws = self.v.wind_sensor
        if ws is None or ws.wind_ned is None:
            return None
        w, spread, acc = ws.wind_ned, ws.spread, ws.accuracy
        _, _, alt = self.v.geodetic(self.v.aircraft.pos_ned)
        return mav.MAVLink_wind_cov_message(self._usec(), *(float(x) for x in w), float(spread[0]), float(spread[1]),
                                            float(alt), float(acc[0]), float(acc[1]))

    def _wind(self):
        """ArduPilot's WIND: the direction the wind blows from [deg], its horizontal speed, its vertical
        speed (positive up, ArduPilot's sign) [m/s]."""
        ws = self.v.wind_sensor
        if ws is None or ws.wind_ned is None:
            return None
        wn, we, wd = (float(x) for x in ws.wind_ned)
        return mav.MAVLink_wind_message(math.degrees(math.atan2(-we, -wn)) % 360.0, math.hypot(wn, we), -wd)

    def _home(self):
        v = self.v
        return mav.MAVLink_home_position_message(_i32(v.home_lat_deg * 1e7), _i32(v.home_lon_deg * 1e7),
                                                 _i32(v.home_alt_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                                 0.0, 0.0, 0.0, self._usec())

    def _winch_status(self):
        w = self.v.winch
        return mav.MAVLink_winch_status_message(self._usec(), float(w.length_m), float(w.rate_mps),
                                                self.v.sensors.tension_N() / G0, float("nan"), float("nan"),
                                                32767, int(w.status_flags))

    def _attitude_target(self):
        ap = self.v.autopilot
        q = Quaternion([float(ap.target_roll), float(ap.target_pitch), float(ap.target_yaw)]).q
        rates = [float(x) for x in getattr(ap, "target_rates", (0.0, 0.0, 0.0))]
        return mav.MAVLink_attitude_target_message(self._ms(), int(ap.target_type_mask) & 0xFF,
                                                   [float(x) for x in q], *rates, float(ap.target_thrust))

    def _protocol_version(self):
        return MAVLink_protocol_version_message(200, 100, 200, bytes(8), bytes(8))

    # ------------------------------------------------------------------ the payload tracker (system 2)
    def _payload_heartbeat(self):
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GPS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                             mav.MAV_STATE_ACTIVE, 3)

    def _payload_attitude(self):
        r = self.v.sensors.payload()
        if r is None:
            return None
        vel = r[1]
        return mav.MAVLink_attitude_message(self._ms(), 0.0, 0.0, math.atan2(float(vel[1]), float(vel[0])),
                                            0.0, 0.0, 0.0)

    def _payload_local(self):
        r = self.v.sensors.payload()
        return None if r is None else self._local(*r)

    def _payload_global(self):
        r = self.v.sensors.payload()
        if r is None:
            return None
        pos, vel = r
        return self._global(pos, vel, math.degrees(math.atan2(float(vel[1]), float(vel[0]))))

    # ------------------------------------------------------------------ shared
    def _local(self, p, vel):
        return mav.MAVLink_local_position_ned_message(self._ms(), *(float(x) for x in p), *(float(x) for x in vel))

    def _global(self, p, vel, hdg_deg):
        lat, lon, alt = self.v.geodetic(p)
        vn, ve, vd = (float(x) for x in vel)
        return mav.MAVLink_global_position_int_message(
            self._ms(), _i32(lat * 1e7), _i32(lon * 1e7), _i32(alt * 1000), _i32(-float(p[2]) * 1000),
            _i16(vn * 100), _i16(ve * 100), _i16(vd * 100), _i32(hdg_deg * 100) % 36000)
