"""The missions the vehicle holds and the progress along the aircraft's (docs/protocol.md "Mission").

The vehicle flies no mission itself (it has no AUTO mode): a mission is what the companion uploads
to show the operation on a ground station's map — the planned aircraft path as MAV_CMD_NAV_WAYPOINT
items and the target as a MAV_CMD_NAV_PAYLOAD_PLACE item — and the payload tracker (system 2) holds
the tip's planned path the same way.  One mission per (system, mission type); only MISSION type items
are held (fence and rally stay empty).

Items (:class:`Item`, MISSION_ITEM_INT's fields): ``frame`` MAV_FRAME_GLOBAL_INT (5, altitude above
MSL) or GLOBAL_RELATIVE_ALT_INT (6, above home = the local origin); ``command`` 16, 17 or 94; ``x``,
``y`` latitude / longitude [deg * 1e7]; ``z`` altitude [m]; ``p1..p4`` the command's params (finite or
NaN).  MISSION_ITEM (float) items are converted (frames 0 / 3 -> 5 / 6).  :func:`check_item` says what
is wrong with an item as a MAV_MISSION_RESULT.

Progress (:class:`Progress`, system 1's mission only, updated in GUIDED, when the companion flies the
plan): the current item is the first waypoint not yet reached; a waypoint is reached when the aircraft
is within its acceptance radius (p2, if > 0) or has crossed the plane through it normal to the leg
that leads to it (horizontal: ArduPlane's "passed the waypoint" test; the first leg runs from the
aircraft's position when the mission was installed).  Reaching the last waypoint (the planned
rendezvous) also reaches the target item after it.  Each reach is one MISSION_ITEM_REACHED.
MISSION_CURRENT: seq = the current item (``total`` when all are reached), total, mission_state
NO_MISSION / NOT_STARTED / ACTIVE (in GUIDED) / PAUSED / COMPLETE, mission_mode 1 in GUIDED (the plan
is being flown), 2 otherwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from towcable.frames import geodetic_to_ned
from towcable.modes import GUIDED

from .mavlink_dialect import mav

MAX_ITEMS = 500
COMMANDS = (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_PAYLOAD_PLACE)
INT_FRAMES = (mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
FLOAT_TO_INT_FRAME = {mav.MAV_FRAME_GLOBAL: mav.MAV_FRAME_GLOBAL_INT,
                      mav.MAV_FRAME_GLOBAL_RELATIVE_ALT: mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
INT_TO_FLOAT_FRAME = {v: k for k, v in FLOAT_TO_INT_FRAME.items()}
ALT_MAX_M = 1.0e5


@dataclass(frozen=True)
class Item:
    frame: int
    command: int
    autocontinue: int
    p1: float
    p2: float
    p3: float
    p4: float
    x: int
    y: int
    z: float

    @classmethod
    def from_msg(cls, m):
        """An Item of a MISSION_ITEM_INT or MISSION_ITEM (float lat/lon [deg], its frame mapped), or
        None when a field cannot be read (wrong type)."""
        try:
            if m.get_type() == "MISSION_ITEM":
                frame = FLOAT_TO_INT_FRAME.get(int(m.frame), -1)
                x, y = (round(c * 1e7) if math.isfinite(c) and abs(c) <= 360 else 2**31 for c in (m.x, m.y))
            else:
                frame, x, y = int(m.frame), int(m.x), int(m.y)
            return cls(frame, int(m.command), int(m.autocontinue), float(m.param1), float(m.param2),
                       float(m.param3), float(m.param4), x, y, float(m.z))
        except (TypeError, ValueError, OverflowError):
            return None

    def int_msg(self, target, seq, mission_type, current):
        s, c = target
        return mav.MAVLink_mission_item_int_message(s, c, seq, self.frame, self.command, int(current),
                                                    self.autocontinue, self.p1, self.p2, self.p3, self.p4,
                                                    self.x, self.y, self.z, mission_type)

    def float_msg(self, target, seq, mission_type, current):
        s, c = target
        return mav.MAVLink_mission_item_message(s, c, seq, INT_TO_FLOAT_FRAME[self.frame], self.command,
                                                int(current), self.autocontinue, self.p1, self.p2, self.p3,
                                                self.p4, self.x * 1e-7, self.y * 1e-7, self.z, mission_type)


def check_item(item) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT that says what is wrong with ``item``."""
    if item is None:
        return mav.MAV_MISSION_INVALID
    if item.command not in COMMANDS:
        return mav.MAV_MISSION_UNSUPPORTED
    if item.frame not in INT_FRAMES:
        return mav.MAV_MISSION_UNSUPPORTED_FRAME
    for k, p in enumerate((item.p1, item.p2, item.p3, item.p4)):
        if math.isinf(p):
            return mav.MAV_MISSION_INVALID_PARAM1 + k
    if abs(item.x) > 900_000_000:
        return mav.MAV_MISSION_INVALID_PARAM5_X
    if abs(item.y) > 1_800_000_000:
        return mav.MAV_MISSION_INVALID_PARAM6_Y
    if not math.isfinite(item.z) or abs(item.z) > ALT_MAX_M:
        return mav.MAV_MISSION_INVALID_PARAM7
    return mav.MAV_MISSION_ACCEPTED


class Progress:
    """Progress along system 1's mission (module docstring).  ``home``: (lat, lon, alt MSL) of the
    local origin; ``items``: the mission; ``start_ned``: the aircraft's position at installation."""

    def __init__(self, items=(), home=(0.0, 0.0, 0.0), start_ned=(0.0, 0.0, 0.0)):
        self.items = tuple(items)
        self.total = len(self.items)
        self.current = 0
        self.was_active = False
        lat0, lon0, alt0 = home
        self._ne = [geodetic_to_ned(it.x * 1e-7, it.y * 1e-7, 0.0, lat0, lon0, alt0)[:2] for it in self.items]
        self._prev = [tuple(float(c) for c in start_ned[:2])] + self._ne[:-1]
        self._nav = [i for i, it in enumerate(self.items) if it.command == mav.MAV_CMD_NAV_WAYPOINT]

    def update(self, mode, pos_ned) -> list:
        """Advance in GUIDED; the seqs reached now (in order)."""
        active = mode == GUIDED
        self.was_active = self.was_active or active
        if not active or not self._nav or self.current >= self.total:
            return []
        reached = []
        n, e = float(pos_ned[0]), float(pos_ned[1])
        while self.current < self.total and self._reached(self.current, n, e):
            reached.append(self.current)
            self.current += 1
            if self.current > self._nav[-1]:          # the planned rendezvous: the items after it too
                reached.extend(range(self.current, self.total))
                self.current = self.total
        return reached

    def _reached(self, i, n, e):
        if self.items[i].command != mav.MAV_CMD_NAV_WAYPOINT:
            return i > self._nav[-1]
        wn, we = self._ne[i]
        r = self.items[i].p2
        if r > 0 and math.hypot(n - wn, e - we) <= r:
            return True
        pn, pe = self._prev[i]
        ln, le = wn - pn, we - pe
        return (ln or le) and (n - wn) * ln + (e - we) * le >= 0.0

    def mission_current(self, mode):
        if self.total == 0:
            state = mav.MISSION_STATE_NO_MISSION
        elif self.current >= self.total:
            state = mav.MISSION_STATE_COMPLETE
        elif mode == GUIDED:
            state = mav.MISSION_STATE_ACTIVE
        else:
            state = mav.MISSION_STATE_PAUSED if self.was_active else mav.MISSION_STATE_NOT_STARTED
        return mav.MAVLink_mission_current_message(min(self.current, self.total), self.total, state,
                                                   1 if mode == GUIDED else 2)
