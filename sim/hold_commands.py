"""Hold-target commands of the vehicle: MAV_CMD_DO_CHANGE_ALTITUDE and MAV_CMD_DO_REPOSITION.

What an operator uses to move an orbit from a ground station (MAVLink common definitions; the
ArduPlane behaviour is followed where this vehicle has the same thing):

    MAV_CMD_DO_CHANGE_ALTITUDE (186)  p1 altitude [m], p2 its MAV_FRAME.  The new altitude target of
        the mode holding one (CRUISE, LOITER); in GUIDED (the companion flies) TEMPORARILY_REJECTED.
    MAV_CMD_DO_REPOSITION (192)       p1 ground speed (not used: LOITER holds its entry airspeed),
        p2 flags (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE: enter LOITER, this vehicle's hold-position
        mode, where ArduPlane enters GUIDED), p3 loiter radius [m] (0 or NaN: keep), p4 direction
        (0 clockwise, other counter-clockwise, NaN: keep), x/y latitude/longitude [deg] of the new
        centre (NaN, or both 0: keep the centre), z altitude [m] in the command's frame (NaN: keep).
        Outside LOITER without the flag: FAILED (ArduPlane: FAILED outside GUIDED).

Altitudes are converted to the height above the local origin (z = 0 at atmosphere.ground_altitude_m,
the home altitude): MAV_FRAME_GLOBAL(_INT) 0/5 is above mean sea level, MAV_FRAME_GLOBAL_RELATIVE_ALT
(_INT) 3/6 above home; other frames (terrain-relative, local) are DENIED.  A COMMAND_LONG's
param5..7 are taken as relative to home.  Results are MAV_RESULT numbers; a refusal comes with a
one-line reason (the endpoint sends it as STATUSTEXT).
"""
from __future__ import annotations

import math

from towcable.frames import geodetic_to_ned

from .vehicle import CRUISE, LOITER

__all__ = ["hold_command", "CMD_DO_CHANGE_ALTITUDE", "CMD_DO_REPOSITION"]

CMD_DO_CHANGE_ALTITUDE, CMD_DO_REPOSITION = 186, 192
RES_ACCEPTED, RES_TEMPORARILY_REJECTED, RES_DENIED, RES_FAILED = 0, 1, 2, 4
REPOSITION_CHANGE_MODE = 1          # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
ALT_FRAMES = {0: "msl", 5: "msl", 3: "home", 6: "home"}
ALT_MAX_M = 1.0e4                   # |altitude| accepted [m] (the autopilot's bound too)
RADIUS_MAX_M = 1.0e5
SEV_INFO = 6


def altitude_up(vehicle, alt_m: float, frame: float):
    """Height above the local origin [m] of an altitude in a MAV_FRAME, or None (NaN, other frame)."""
    kind = ALT_FRAMES.get(int(frame)) if math.isfinite(frame) else None
    if kind is None or not math.isfinite(alt_m) or abs(alt_m) > ALT_MAX_M:
        return None
    return alt_m - vehicle.home_alt_m if kind == "msl" else alt_m


def hold_command(vehicle, cmd: int, p) -> tuple[int, str]:
    """Apply one command to ``vehicle`` (a :class:`sim.vehicle.Vehicle`).  ``p``: param1..4, latitude
    [deg], longitude [deg], altitude [m], altitude MAV_FRAME.  Returns (MAV_RESULT, reason or "")."""
    p = [float(x) for x in p]
    if cmd == CMD_DO_CHANGE_ALTITUDE:
        return _change_altitude(vehicle, p)
    if cmd == CMD_DO_REPOSITION:
        return _reposition(vehicle, p)
    return RES_DENIED, f"command {cmd} is not a hold command"


def _change_altitude(v, p) -> tuple[int, str]:
    alt = altitude_up(v, p[0], p[1])
    if alt is None:
        return RES_DENIED, f"altitude {p[0]:g} in frame {p[1]:g} not usable"
    if v.mode not in (CRUISE, LOITER):
        return RES_TEMPORARILY_REJECTED, f"no altitude target in {v.mode_name}"
    v.autopilot.set_loiter(alt_m=alt)
    v.event(SEV_INFO, f"Altitude target {alt:.0f} m")
    return RES_ACCEPTED, ""


def _reposition_target(v, p):
    """(radius [m] or None, clockwise or None, centre (N, E) [m] or None, altitude [m] or None) of a
    MAV_CMD_DO_REPOSITION (None: keep), or the reason it is refused (a str)."""
    radius = p[2] if math.isfinite(p[2]) and p[2] > 0.0 else None
    if radius is not None and not 1.0 <= radius <= RADIUS_MAX_M:
        return f"reposition: radius {radius:g} m outside [1, {RADIUS_MAX_M:g}]"
    clockwise = None if not math.isfinite(p[3]) else p[3] == 0.0
    lat, lon = p[4], p[5]
    centre = None
    if math.isfinite(lat) and math.isfinite(lon) and (lat, lon) != (0.0, 0.0):
        if abs(lat) > 90.0 or abs(lon) > 180.0:
            return "reposition: latitude/longitude out of range"
        centre = geodetic_to_ned(lat, lon, v.home_alt_m, v.home_lat_deg, v.home_lon_deg, v.home_alt_m)[:2]
    alt = None
    if math.isfinite(p[6]):
        alt = altitude_up(v, p[6], p[7])
        if alt is None:
            return f"reposition: altitude frame {p[7]:g} not usable"
    return radius, clockwise, centre, alt


def _reposition(v, p) -> tuple[int, str]:
    target = _reposition_target(v, p)
    if isinstance(target, str):
        return RES_DENIED, target
    radius, clockwise, centre, alt = target
    if v.mode != LOITER:
        if not int(p[1]) & REPOSITION_CHANGE_MODE:
            return RES_FAILED, "reposition: not in LOITER"
        v.set_mode(LOITER, "reposition")
    v.autopilot.set_loiter(alt_m=alt, radius_m=radius, clockwise=clockwise, center_ne=centre)
    a = v.autopilot
    v.event(SEV_INFO, f"Loiter R {a.loiter_radius_m:.0f} m {'cw' if a.loiter_dir > 0 else 'ccw'} "
                      f"alt {a.hold_alt:.0f} m")
    return RES_ACCEPTED, ""
