"""What the vehicle says about its own state and identity: SYS_STATUS (sensor bits, the pre-arm
check, the error counters), BATTERY_STATUS, EXTENDED_SYS_STATE and AUTOPILOT_VERSION.

SYS_STATUS sensor bits (present / enabled / health; MAV_SYS_STATUS_SENSOR_*, common.xml), what the sim
has and does:
    3D gyro, 3D accel, absolute and differential pressure, GPS, angular-rate control and attitude
    stabilisation: present, enabled and healthy always;
    Z/altitude and XY/position control: present, enabled in CRUISE and LOITER (the vehicle holds its
    altitude and track there; in GUIDED the companion does);
    motor outputs: present, enabled while armed, healthy;
    pre-arm check (MAV_SYS_STATUS_PREARM_CHECK): present and enabled while ARMING_CHECK = 1, healthy
    while :func:`prearm_failure` finds nothing (MAVSDK's ``is_armable``);
    geofence: not present, not enabled, healthy (no breach, as ArduPilot reports a vehicle without a
    fence: MAVProxy announces "fence breach" when that bit is clear);
    no battery monitor (voltage UINT16_MAX = unknown, current -1, remaining -1).
The error counters are the endpoint's (docs/protocol.md "Vehicle -> everyone").

Pre-arm check (:func:`prearm_failure`): the aircraft's position, velocity, attitude and airspeed are
finite (the flight model runs).  With ARMING_CHECK = 1 an ARM command is refused while it fails.

BATTERY_STATUS (id 0, propulsion): ``energy_consumed`` = the propulsive work done so far [hJ]
(sim/sensors.py ``propulsion_energy_J``); temperature, voltages, current, charge and time remaining
unknown (INT16_MAX, UINT16_MAX, -1, -1, 0), as MAVLink marks values a vehicle does not measure.

EXTENDED_SYS_STATE: no VTOL; landed state IN_AIR, ON_GROUND once the aircraft's CG is at or below the
sim's terrain.

AUTOPILOT_VERSION: the package version (``flight_sw_version`` = major << 24 | minor << 16 | patch << 8
| FIRMWARE_VERSION_TYPE: OFFICIAL for a release, DEV otherwise), the first 8 characters of the git
commit in ``flight_custom_version`` (ASCII, as ArduPilot sends it; zeros outside a git checkout),
``vendor_id`` 0x746F / ``product_id`` 0x7763 ("to", "wc": not USB-registered ids, nonzero so that ground
stations keying on them see a product), ``uid`` 0x746F77.

:class:`VehicleStatus` holds what the endpoint adds to the vehicle's own state: ARMING_CHECK, the
custom mode last commanded (CURRENT_MODE.intended_custom_mode) and the identity.
"""
from __future__ import annotations

import functools
import math
import subprocess
from pathlib import Path

from towcable.modes import CRUISE, LOITER

from .mavlink_dialect import mav

CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
ALWAYS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
          | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
          | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
          | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION)
HOLD = mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
MOTORS = mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
PREARM = mav.MAV_SYS_STATUS_PREARM_CHECK
FENCE = mav.MAV_SYS_STATUS_GEOFENCE
VENDOR_ID, PRODUCT_ID, UID = 0x746F, 0x7763, 0x746F77
UINT16_MAX, INT16_MAX = 65535, 32767


def _u16(n):
    return min(int(n), 65535)


def prearm_failure(v) -> str | None:
    """Why the vehicle ``v`` may not arm now (the pre-arm check), or None."""
    ac = v.aircraft
    for what, vals in (("position", ac.pos_ned), ("velocity", ac.vel_ned), ("attitude", ac.euler_rad),
                       ("airspeed", [ac.airspeed_mps])):
        if not all(math.isfinite(float(x)) for x in vals):
            return f"{what} not finite"
    return None


@functools.lru_cache(maxsize=1)
def identity() -> tuple[int, bytes]:
    """(flight_sw_version, flight_custom_version bytes) of this package (module docstring)."""
    try:
        from importlib.metadata import version
        text = version("towcable")
    except Exception:  # noqa: BLE001 — not installed: a source tree
        text = "0.0.0"
    nums = [int("".join(c for c in part if c.isdigit()) or 0) for part in text.split(".")[:3]]
    nums += [0] * (3 - len(nums))
    kind = mav.FIRMWARE_VERSION_TYPE_OFFICIAL if text.replace(".", "").isdigit() else mav.FIRMWARE_VERSION_TYPE_DEV
    sw = (min(nums[0], 255) << 24) | (min(nums[1], 255) << 16) | (min(nums[2], 255) << 8) | kind
    try:
        out = subprocess.run(["git", "rev-parse", "--short=8", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=2.0)
        sha = out.stdout.strip()[:8] if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return sw, sha.encode("ascii", "replace").ljust(8, b"\0")


class VehicleStatus:
    """``arming_check``: 1 = the pre-arm check runs (ARM refused while it fails), 0 = skipped (the
    ARMING_CHECK param); ``intended_mode``: the custom mode last commanded (the start mode first)."""

    def __init__(self, start_mode=CRUISE):
        self.arming_check = 1.0
        self.intended_mode = int(start_mode)

    def sys_status(self, v, counters):
        """SYS_STATUS of vehicle ``v`` with the endpoint's ``counters``."""
        present = ALWAYS | HOLD | MOTORS | PREARM
        enabled = ALWAYS | (HOLD if v.mode in (CRUISE, LOITER) else 0) | (MOTORS if v.armed else 0)
        health = ALWAYS | HOLD | MOTORS | FENCE
        if self.arming_check:
            enabled |= PREARM
        if prearm_failure(v) is None:
            health |= PREARM
        c = counters
        return mav.MAVLink_sys_status_message(
            present, enabled, health, 0, UINT16_MAX, -1, -1, 0, _u16(c["bad_packets"]),
            _u16(c["rejected"] + v.rejected_setpoints), _u16(c["ignored"] + c["unsigned"]),
            _u16(c["handler_errors"]), _u16(v.failsafes), 0, 0, 0)

    def autopilot_version(self):
        sw, custom = identity()
        return mav.MAVLink_autopilot_version_message(CAPABILITIES, sw, 0, 0, 0, list(custom), [0] * 8, [0] * 8,
                                                     VENDOR_ID, PRODUCT_ID, UID, [0] * 18)


def battery_status(v):
    """BATTERY_STATUS of vehicle ``v`` (module docstring)."""
    hj = int(getattr(v.sensors, "propulsion_energy_J", 0.0) / 100.0)
    return mav.MAVLink_battery_status_message(
        0, mav.MAV_BATTERY_FUNCTION_PROPULSION, mav.MAV_BATTERY_TYPE_UNKNOWN, INT16_MAX, [UINT16_MAX] * 10,
        -1, -1, min(hj, 2**31 - 1), -1, 0, mav.MAV_BATTERY_CHARGE_STATE_UNDEFINED, [0] * 4, 0, 0)


def extended_sys_state(v):
    """EXTENDED_SYS_STATE of vehicle ``v``: IN_AIR, or ON_GROUND with the CG at or below the terrain."""
    landed = mav.MAV_LANDED_STATE_IN_AIR
    ground = getattr(v, "ground", None)
    if ground is not None:
        n, e, d = (float(x) for x in v.aircraft.pos_ned)
        h = float(ground.height_up(n, e))
        if math.isfinite(h) and -d <= h:
            landed = mav.MAV_LANDED_STATE_ON_GROUND
    return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, landed)
