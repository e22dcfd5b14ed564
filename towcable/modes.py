"""The vehicle's flight modes: MAVLink ``custom_mode`` numbers, ArduPlane's (pymavlink and MAVProxy
name them from these numbers), used by the sim (``sim/vehicle.py``, its MAVLink endpoint) and by the
companion (``companion/link.py``).  Issue 14's standard modes (AVAILABLE_MODES / CURRENT_MODE) are to
map onto these.

    CRUISE  7   hold heading, altitude and airspeed (the start mode)
    LOITER 12   circle; the failsafe's mode
    GUIDED 15   fly the companion's attitude setpoints
"""
from __future__ import annotations

CRUISE, LOITER, GUIDED = 7, 12, 15
MODES = {"CRUISE": CRUISE, "LOITER": LOITER, "GUIDED": GUIDED}      # name -> custom_mode
MODE_NAMES = {v: k for k, v in MODES.items()}                     # custom_mode -> name


def mode_name(custom_mode: int) -> str:
    """The mode's name, or its number as text for a mode the vehicle does not have."""
    return MODE_NAMES.get(custom_mode, str(custom_mode))
