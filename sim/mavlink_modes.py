"""The MAVLink standard-modes microservice of the vehicle, beside ArduPlane's custom-mode numbers
(towcable/modes.py maps one onto the other).

* AVAILABLE_MODES (435), on MAV_CMD_REQUEST_MESSAGE(435, p2): p2 = 0 every mode, one message each
  (mode_index 1..n of number_modes n), p2 = i the i-th only; standard_mode, custom_mode, properties
  (GUIDED: MAV_MODE_PROPERTY_NOT_USER_SELECTABLE, it is the companion's mode) and, for a mode that is
  not a standard one, its name (``mode_name`` is omitted for standard modes, as the spec asks).
* CURRENT_MODE (436): standard_mode, custom_mode and intended_custom_mode (the mode last commanded by
  DO_SET_MODE / SET_MODE / DO_SET_STANDARD_MODE: it differs from custom_mode after the setpoint-loss
  failsafe); streamed at 0.5 Hz and sent at every mode change (sim/mavlink_streams.py).
* MAV_CMD_DO_SET_STANDARD_MODE (262), p1 the standard mode: CRUISE (3) and ORBIT (2, = LOITER) are
  set (ACCEPTED); any other, NaN included, FAILED (as the command's definition asks).
"""
from __future__ import annotations

from towcable.modes import FROM_STANDARD, MODE_NAMES, NOT_USER_SELECTABLE, STANDARD_MODES, STANDARD_NON_STANDARD

from .mavlink_dialect import (MAV_MODE_PROPERTY_NOT_USER_SELECTABLE, MAVLink_available_modes_message,
                              MAVLink_current_mode_message, finite, mav)

ORDER = sorted(MODE_NAMES)          # mode_index 1..n in custom-mode order


def available_modes(index: int) -> list:
    """AVAILABLE_MODES messages: every mode (``index`` 0) or the ``index``-th (1-based); [] if none."""
    n = len(ORDER)
    picks = range(1, n + 1) if index == 0 else ([index] if 1 <= index <= n else [])
    out = []
    for i in picks:
        mode = ORDER[i - 1]
        std = STANDARD_MODES[mode]
        props = MAV_MODE_PROPERTY_NOT_USER_SELECTABLE if mode in NOT_USER_SELECTABLE else 0
        name = MODE_NAMES[mode].encode() if std == STANDARD_NON_STANDARD else b""
        out.append(MAVLink_available_modes_message(n, i, std, mode, props, name))
    return out


def current_mode(v, status):
    """CURRENT_MODE of vehicle ``v`` (``status``: sim/mavlink_status.py VehicleStatus)."""
    return MAVLink_current_mode_message(STANDARD_MODES.get(v.mode, STANDARD_NON_STANDARD), int(v.mode),
                                        int(status.intended_mode))


def cmd_do_set_standard_mode(ep, rx, who, p):
    """MAV_CMD_DO_SET_STANDARD_MODE: p1 the standard mode (module docstring)."""
    if not finite(p[0]) or int(p[0]) != p[0] or int(p[0]) not in FROM_STANDARD:
        return mav.MAV_RESULT_FAILED, []
    mode = FROM_STANDARD[int(p[0])]
    if not ep.v.set_mode(mode):
        return mav.MAV_RESULT_FAILED, []
    ep.status.intended_mode = mode
    return mav.MAV_RESULT_ACCEPTED, []
