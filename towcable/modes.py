"""The vehicle's flight modes: MAVLink ``custom_mode`` numbers, ArduPlane's (pymavlink and MAVProxy
name them from these numbers), used by the sim (``sim/vehicle.py``, its MAVLink endpoint) and by the
companion (``companion/link.py``), and the MAVLink *standard mode* each one is (the standard-modes
microservice: AVAILABLE_MODES / CURRENT_MODE / MAV_CMD_DO_SET_STANDARD_MODE, common.xml
MAV_STANDARD_MODE), for ground stations that cannot name a custom autopilot's modes.

    mode    custom  standard mode                  behaviour
    CRUISE   7      MAV_STANDARD_MODE_CRUISE (3)   hold heading, altitude and airspeed (the start mode)
    LOITER  12      MAV_STANDARD_MODE_ORBIT (2)    circle about a point; the failsafe's mode
    GUIDED  15      none (0, NON_STANDARD)         fly the companion's attitude setpoints; not for a
                                                   ground station to select (without a companion
                                                   streaming setpoints it ends in the failsafe)
"""
from __future__ import annotations

CRUISE, LOITER, GUIDED = 7, 12, 15
MODES = {"CRUISE": CRUISE, "LOITER": LOITER, "GUIDED": GUIDED}      # name -> custom_mode
MODE_NAMES = {v: k for k, v in MODES.items()}                     # custom_mode -> name

STANDARD_NON_STANDARD, STANDARD_ORBIT, STANDARD_CRUISE = 0, 2, 3  # MAV_STANDARD_MODE values
STANDARD_MODES = {CRUISE: STANDARD_CRUISE, LOITER: STANDARD_ORBIT, GUIDED: STANDARD_NON_STANDARD}
FROM_STANDARD = {std: mode for mode, std in STANDARD_MODES.items() if std != STANDARD_NON_STANDARD}
NOT_USER_SELECTABLE = frozenset({GUIDED})


def mode_name(custom_mode: int) -> str:
    """The mode's name, or its number as text for a mode the vehicle does not have."""
    return MODE_NAMES.get(custom_mode, str(custom_mode))
