"""pymavlink as the vehicle uses it: MAVLink 2, dialect ``ardupilotmega`` (``mav``), the ids of the
vehicle's two systems, the message ids it sends, PROTOCOL_VERSION, which pymavlink 2.4.50's generated
dialects lack, and the standard-modes messages AVAILABLE_MODES / CURRENT_MODE (435 / 436), which its
``ardupilotmega`` lacks: their classes are taken from its ``all`` dialect (same generator, same packing).
Every other sim/mavlink_* module imports pymavlink through this one.

Components: the aircraft is MAV_COMP_ID_AUTOPILOT1 of system 1; the payload tracker is a
non-autopilot component of system 2, MAV_COMP_ID_USER11 (35), the id ArduPilot's SITL slung payload
uses, heartbeating as MAV_TYPE_GPS / MAV_AUTOPILOT_INVALID: ground stations that create a vehicle per
autopilot (QGroundControl, MAVSDK) do not take it for a second aircraft."""
from __future__ import annotations

import math
import os
import struct

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mav = mavutil.mavlink

VEHICLE_SYSID, VEHICLE_COMPID = 1, 1          # the aircraft (MAV_COMP_ID_AUTOPILOT1)
PAYLOAD_SYSID, PAYLOAD_COMPID = 2, 35         # the payload tracker: a system of its own, MAV_COMP_ID_USER11
OUR_SYSIDS = (VEHICLE_SYSID, PAYLOAD_SYSID)

MSG_HEARTBEAT, MSG_SYS_STATUS, MSG_SYSTEM_TIME = 0, 1, 2
MSG_GPS_RAW_INT, MSG_ATTITUDE, MSG_LOCAL_POSITION_NED, MSG_GLOBAL_POSITION_INT = 24, 30, 32, 33
MSG_VFR_HUD, MSG_HOME_POSITION, MSG_WINCH_STATUS = 74, 242, 9005
MSG_ATTITUDE_TARGET = 83
MSG_WIND, MSG_WIND_COV = 168, 231              # ArduPilot's WIND; common's WIND_COV (sim/wind_sensor.py)
MSG_AUTOPILOT_VERSION, MSG_PROTOCOL_VERSION = 148, 300
MSG_MISSION_CURRENT, MSG_BATTERY_STATUS, MSG_EXTENDED_SYS_STATE = 42, 147, 245
MSG_AVAILABLE_MODES, MSG_CURRENT_MODE = 435, 436

_all = __import__("pymavlink.dialects.v20.all", fromlist=["all"])
MAVLink_available_modes_message = _all.MAVLink_available_modes_message
MAVLink_current_mode_message = _all.MAVLink_current_mode_message
MAV_MODE_PROPERTY_NOT_USER_SELECTABLE = _all.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE


def finite(*xs) -> bool:
    """True if every ``x`` is a finite int or float (a MAVLink field fit to act on)."""
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


def text_field(value) -> str:
    """A char[] field (param_id, ...) as text: bytes decoded leniently, trailing NULs stripped."""
    s = value if isinstance(value, str) else bytes(value).decode(errors="replace")
    return s.rstrip("\x00")


class MAVLink_protocol_version_message(mav.MAVLink_message):
    """PROTOCOL_VERSION (300), defined the way the generator defines every message, so pymavlink
    packs it (CRC extra 217 from common.xml)."""
    id = MSG_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8s8s")
    instance_field = None
    instance_offset = -1

    def __init__(self, version, min_version, max_version, spec_version_hash, library_version_hash):
        mav.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash = bytes(spec_version_hash)
        self.library_version_hash = bytes(library_version_hash)

    def pack(self, mavobj, force_mavlink1=False):
        return self._pack(mavobj, self.crc_extra,
                          self.unpacker.pack(self.version, self.min_version, self.max_version,
                                             self.spec_version_hash, self.library_version_hash),
                          force_mavlink1=force_mavlink1)
