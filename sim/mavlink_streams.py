"""Message streams: what the vehicle sends each peer, and when.

Every peer (a ground station, the companion) has its own :class:`Streams`: an interval per
(system, message) [s of sim time; None = off] and the sim time each is next due.  A new peer's default
streams are due at k * interval (k = 0, 1, ...), in phase with every other peer's.  A peer's
SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM changes its own streams only.  A stream set at sim time
t0 is due at t0, t0 + interval, ... (the first frame at or after each); a frame that is late by more
than an interval restarts the chain from then (no burst to catch up).  The peers due for the same
message in a frame get it packed once.

The HEARTBEAT is also a liveness signal: besides its sim-time schedule it goes out at least every
``HEARTBEAT_WALL_MAX_S`` of wall time (:meth:`Streams.heartbeat_overdue`), so a host that slows sim
time or a lockstep hold never silences it for longer.
"""
from __future__ import annotations

import math

from .mavlink_dialect import (MSG_ATTITUDE, MSG_ATTITUDE_TARGET, MSG_AUTOPILOT_VERSION, MSG_BATTERY_STATUS,
                              MSG_CURRENT_MODE, MSG_EXTENDED_SYS_STATE, MSG_GLOBAL_POSITION_INT,
                              MSG_GPS_RAW_INT, MSG_HEARTBEAT, MSG_HOME_POSITION, MSG_LOCAL_POSITION_NED,
                              MSG_MISSION_CURRENT, MSG_PROTOCOL_VERSION, MSG_SYS_STATUS, MSG_SYSTEM_TIME, MSG_VFR_HUD, MSG_WIND, MSG_WIND_COV,
                              MSG_WINCH_STATUS, PAYLOAD_SYSID, VEHICLE_SYSID, mav)

# default intervals [s of sim time]
VEHICLE_STREAMS = {MSG_HEARTBEAT: 1.0, MSG_SYS_STATUS: 1.0, MSG_SYSTEM_TIME: 1.0, MSG_GPS_RAW_INT: 0.2,
                   MSG_ATTITUDE: 0.05, MSG_LOCAL_POSITION_NED: 0.05, MSG_GLOBAL_POSITION_INT: 0.1,
                   MSG_VFR_HUD: 0.25, MSG_HOME_POSITION: 5.0, MSG_WINCH_STATUS: 0.05,
                   MSG_BATTERY_STATUS: 1.0, MSG_EXTENDED_SYS_STATE: 1.0, MSG_CURRENT_MODE: 2.0,
                   MSG_MISSION_CURRENT: 1.0, MSG_WIND_COV: 0.5, MSG_WIND: 0.5,
                   MSG_ATTITUDE_TARGET: None}     # off by default; SET_MESSAGE_INTERVAL / REQUEST_MESSAGE
PAYLOAD_STREAMS = {MSG_HEARTBEAT: 1.0, MSG_GLOBAL_POSITION_INT: 0.1, MSG_LOCAL_POSITION_NED: 0.1,
                   MSG_ATTITUDE: 0.2}
DEFAULTS = {VEHICLE_SYSID: VEHICLE_STREAMS, PAYLOAD_SYSID: PAYLOAD_STREAMS}
ONE_OFF = {MSG_AUTOPILOT_VERSION, MSG_PROTOCOL_VERSION}     # sent on request only

# REQUEST_DATA_STREAM groups (ArduPilot's assignment, restricted to what the vehicle sends)
DATA_STREAMS = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: [MSG_SYS_STATUS, MSG_GPS_RAW_INT, MSG_MISSION_CURRENT,
                                          MSG_BATTERY_STATUS, MSG_EXTENDED_SYS_STATE],
    mav.MAV_DATA_STREAM_POSITION: [MSG_GLOBAL_POSITION_INT, MSG_LOCAL_POSITION_NED],
    mav.MAV_DATA_STREAM_EXTRA1: [MSG_ATTITUDE],
    mav.MAV_DATA_STREAM_EXTRA2: [MSG_VFR_HUD],
    mav.MAV_DATA_STREAM_EXTRA3: [MSG_SYSTEM_TIME, MSG_WINCH_STATUS, MSG_WIND, MSG_WIND_COV],
}
DATA_STREAMS[mav.MAV_DATA_STREAM_ALL] = sorted({m for v in DATA_STREAMS.values() for m in v})

MIN_INTERVAL_S = 1e-3
HEARTBEAT_WALL_MAX_S = 1.1      # longest wall time between two heartbeats to a peer [s]
EPS = 1e-9


def streamed(sysid, msgid) -> bool:
    """Does system ``sysid`` have a stream of ``msgid`` (on or off)?"""
    return msgid in DEFAULTS.get(sysid, {})


def _on_grid(t_s, iv, after):
    """The first k * iv >= t_s (``after``: > t_s): a peer that appears at t_s joins the default streams
    in the phase every peer has (the phase of a stream running since t = 0)."""
    if iv is None:
        return t_s
    k = math.floor(t_s / iv + EPS) + 1 if after else math.ceil(t_s / iv - EPS)
    return k * iv


class Streams:
    """The streams of one peer.  ``t_s`` / ``wall_s``: sim time [s] and wall instant [s,
    time.monotonic] the peer appeared; ``after``: this frame's messages have gone out already (a peer
    admitted while input is handled), so its streams start at the next grid point after ``t_s``.

    State: ``interval[sysid][msgid]`` [s sim, None = off], ``next_due[sysid][msgid]`` [s sim],
    ``next_any`` (earliest due time of all) [s sim], ``heartbeat_wall[sysid]`` (wall instant of the
    last heartbeat sent, time.monotonic) [s].
    """

    def __init__(self, t_s: float = 0.0, wall_s: float = -math.inf, after: bool = False):
        self.interval = {sid: dict(d) for sid, d in DEFAULTS.items()}
        self.next_due = {sid: {k: _on_grid(t_s, iv, after) for k, iv in d.items()} for sid, d in DEFAULTS.items()}
        self.next_any = min(x for d in self.next_due.values() for x in d.values())
        # the floor counts from the peer's arrival: its first heartbeat is the sim-time one (the next
        # whole second), unless that takes longer than HEARTBEAT_WALL_MAX_S of wall time
        self.heartbeat_wall = {sid: wall_s for sid in DEFAULTS}

    def set_interval(self, sysid, msgid, interval_s, t_s) -> None:
        """Stream ``msgid`` of ``sysid`` every ``interval_s`` [s sim] (None: off) from ``t_s`` on."""
        self.interval[sysid][msgid] = None if interval_s is None else max(MIN_INTERVAL_S, float(interval_s))
        self.due_now(sysid, msgid, t_s)

    def reset_interval(self, sysid, msgid, t_s) -> None:
        self.set_interval(sysid, msgid, DEFAULTS[sysid].get(msgid), t_s)

    def due_now(self, sysid, msgid, t_s) -> None:
        """Send ``msgid`` at the next chance (e.g. a mode change's heartbeat)."""
        self.next_due[sysid][msgid] = t_s
        self.next_any = min(self.next_any, t_s)

    def take_due(self, t_s) -> list:
        """The (sysid, msgid) due at sim time ``t_s``, in stream order; their next due times advance."""
        if t_s + EPS < self.next_any:
            return []
        out, nxt = [], math.inf
        for sysid, table in self.interval.items():
            due = self.next_due[sysid]
            for msgid, iv in table.items():
                if iv is None:
                    continue
                d0 = due.get(msgid, 0.0)
                if t_s + EPS < d0:
                    nxt = min(nxt, d0)
                    continue
                nd = d0 + iv
                due[msgid] = nd = nd if nd > t_s else t_s + iv
                nxt = min(nxt, nd)
                out.append((sysid, msgid))
        self.next_any = nxt
        return out

    def heartbeat_sent(self, sysid, wall_s) -> None:
        self.heartbeat_wall[sysid] = wall_s

    def heartbeat_overdue(self, wall_s) -> list:
        """The systems whose heartbeat this peer has not had for HEARTBEAT_WALL_MAX_S of wall time
        (and whose heartbeat stream is on)."""
        return [sid for sid, w in self.heartbeat_wall.items()
                if self.interval[sid].get(MSG_HEARTBEAT) is not None and wall_s - w >= HEARTBEAT_WALL_MAX_S]
