"""``--log DIR``: the telemetry log and the true state.

``DIR/sim.tlog``  every MAVLink message the vehicle sent (once, as packed for its first link) and
                  received, written through pymavlink's log file (``mavutil.mavlogfile``) in the
                  tlog format MAVProxy uses: an 8-byte big-endian timestamp [us] before each
                  message.  The timestamp is wall clock at start + *sim* time, so the log replays
                  at sim pace (``mavlogdump.py``, MAVProxy's ``mavplayback``).
``DIR/truth.csv`` the true state at a fixed rate (``rate_hz`` of sim time, default 20 Hz); fixed
                  columns (NED metres, m/s, rad, N; frames in docs/protocol.md):
                      t_s, mode, n_m, e_m, d_m, vn_mps, ve_mps, vd_mps, roll_rad, pitch_rad,
                      yaw_rad, airspeed_mps, alpha_rad, throttle, winch_length_m, winch_rate_mps,
                      tension_N, tip_n_m, tip_e_m, tip_d_m, tip_vn_mps, tip_ve_mps, tip_vd_mps,
                      joint_n_m, joint_e_m, joint_d_m
                  (aircraft position/velocity/attitude; winch paid-out length and rate, + = paying
                  out; tension at the tow point; payload tip; the joint: the cable point at arc
                  length sum(initial.link_lengths_m[1:]) from the tip), then the verdict columns:
                      tip_agl_m, joint_agl_m, aircraft_agl_m, cable_min_agl_m, cable_min_agl_node,
                      cable_min_agl_arc_m, tip_contact_N, cable_contact_N
                  heights above the sim's own terrain (sim/ground.py: -d - Ground.height_up(n, e)
                  [m]) of the payload centre, the joint and the aircraft CG; the least of the cable
                  nodes between them (nodes 1 .. k-1 of truth_nodes.csv: not the tow point, not the
                  payload), that node's number and its unstretched arc length from the payload [m]
                  (empty with a one-segment cable); the ground reaction on the payload node and the
                  sum over the other nodes [N] (sim/cable.py contact_forces_N, mean over the step).
``DIR/events.csv`` ground strikes (sim/ground_strike.py EVENT_COLUMNS): one row per strike the frame it
                  is detected and one when its contact ends, flushed at once.
``DIR/truth_nodes.csv`` every cable node at the same instants, long format:
                      t_s, node, n_m, e_m, d_m, tension_N
                  node 0 is the first entry of ``cable.nodes_ned``; tension_N is the tension of
                  the segment from this node to the next (empty on the last node).

truth.csv, truth_nodes.csv and sim.tlog are flushed at least once per second of wall time and once
per second of sim time, so a crash loses at most the last second; events.csv at every row.
"""
from __future__ import annotations

import math
import os
import struct
import time
from pathlib import Path

import numpy as np

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from .ground_strike import EVENT_COLUMNS  # noqa: E402
from .vehicle import MODE_NAMES  # noqa: E402

TRUTH_COLUMNS = ["t_s", "mode", "n_m", "e_m", "d_m", "vn_mps", "ve_mps", "vd_mps", "roll_rad", "pitch_rad",
                 "yaw_rad", "airspeed_mps", "alpha_rad", "throttle", "winch_length_m", "winch_rate_mps",
                 "tension_N", "tip_n_m", "tip_e_m", "tip_d_m", "tip_vn_mps", "tip_ve_mps", "tip_vd_mps",
                 "joint_n_m", "joint_e_m", "joint_d_m", "tip_agl_m", "joint_agl_m", "aircraft_agl_m",
                 "cable_min_agl_m", "cable_min_agl_node", "cable_min_agl_arc_m", "tip_contact_N",
                 "cable_contact_N"]
NODE_COLUMNS = ["t_s", "node", "n_m", "e_m", "d_m", "tension_N"]


class Tlog:
    """A tlog through pymavlink's ``mavlogfile`` writer; stamps are wall epoch at start + sim time."""

    def __init__(self, path, wall_epoch_s: float):
        self.path = Path(path)
        self.log = mavutil.mavlogfile(str(self.path), write=True)
        self.epoch = wall_epoch_s
        self.count = 0

    def write(self, t_s: float, msgbuf: bytes) -> None:
        usec = int((self.epoch + t_s) * 1e6) & ~3
        self.log.write(struct.pack(">Q", usec) + bytes(msgbuf))
        self.count += 1

    def flush(self):
        self.log.f.flush()

    def close(self):
        try:
            self.flush()
            self.log.close()
        except (OSError, ValueError):
            pass


def _fmt(x) -> str:
    if x is None:
        return ""
    return f"{x:.6g}" if isinstance(x, float) else str(x)


def verdict_values(vehicle, nodes, joint) -> list:
    """The verdict columns of truth.csv (module docstring) for the vehicle's present state."""
    v, c = vehicle, vehicle.cable
    pts = np.vstack([nodes[1:], joint[None, :], np.asarray(v.aircraft.pos_ned, float)[None, :]])
    agl = -pts[:, 2] - np.asarray(v.ground.height_up(pts[:, 0], pts[:, 1]), float).reshape(-1)
    cable_agl = agl[:-3]                  # nodes 1 .. k-1
    tip, jnt, acp = agl[-3], agl[-2], agl[-1]
    if cable_agl.size:
        j = int(np.argmin(cable_agl))
        L = np.asarray(c.segment_lengths_m, float)
        least = [float(cable_agl[j]), j + 1, float(L[j + 1:].sum())]
    else:
        least = [None, None, None]
    f = getattr(c, "contact_forces_N", None)
    f = np.zeros(len(nodes)) if f is None else np.asarray(f, float)
    return [float(tip), float(jnt), float(acp), *least, float(f[-1]), float(f[1:-1].sum())]


class TruthLog:
    """Writes truth.csv and truth_nodes.csv for a :class:`sim.vehicle.Vehicle`."""

    def __init__(self, directory, vehicle, rate_hz: float = 20.0, tlog: Tlog | None = None):
        self.dir = Path(directory)
        self.v = vehicle
        self.period_frames = max(1, int(round(1.0 / (rate_hz * vehicle.dt_s))))
        self.tlog = tlog
        self.f = open(self.dir / "truth.csv", "w", buffering=1 << 16)
        self.fn = open(self.dir / "truth_nodes.csv", "w", buffering=1 << 16)
        self.fe = open(self.dir / "events.csv", "w")
        self.f.write(",".join(TRUTH_COLUMNS) + "\n")
        self.fn.write(",".join(NODE_COLUMNS) + "\n")
        self.fe.write(",".join(EVENT_COLUMNS) + "\n")
        self.fe.flush()
        self.rows = 0
        self.events_written = 0
        self._last_flush_wall = time.monotonic()
        self._last_flush_sim = 0.0

    def maybe_write(self) -> None:
        self.write_events()
        if self.v.frame % self.period_frames == 0:
            self.write()
        now = time.monotonic()
        if now - self._last_flush_wall >= 1.0 or self.v.t_s - self._last_flush_sim >= 1.0:
            self.flush()
            self._last_flush_wall = now
            self._last_flush_sim = self.v.t_s

    def rebooted(self) -> None:
        """The vehicle was rebooted: its strike records start again (the rows go on, t from 0)."""
        self.events_written = 0
        self._last_flush_sim = 0.0

    def write_events(self) -> None:
        """New ground-strike records of the vehicle -> events.csv, flushed at once."""
        recs = getattr(getattr(self.v, "strikes", None), "records", ())
        if len(recs) <= self.events_written:
            return
        for r in recs[self.events_written:]:
            self.fe.write(",".join("" if r.get(k) is None else f"{r[k]:.10g}" if isinstance(r[k], float)
                                   else str(r[k]) for k in EVENT_COLUMNS) + "\n")
        self.events_written = len(recs)
        self.fe.flush()

    def write(self) -> None:
        v, ac, c, w = self.v, self.v.aircraft, self.v.cable, self.v.winch
        t = round(v.t_s, 6)
        nodes = np.asarray(c.nodes_ned, float)
        joint = np.asarray(v.joint_ned(), float)
        vals = [t, MODE_NAMES.get(v.mode, str(v.mode)), *map(float, ac.pos_ned), *map(float, ac.vel_ned),
                *map(float, ac.euler_rad), float(ac.airspeed_mps), float(ac.alpha_rad), float(ac.throttle),
                float(w.length_m), float(w.rate_mps), float(v.tension_N), *map(float, c.tip_pos_ned),
                *map(float, c.tip_vel_ned), *map(float, joint), *verdict_values(v, nodes, joint)]
        self.f.write(",".join(_fmt(x) for x in vals) + "\n")
        ten = list(c.segment_tensions_N)
        lines = []
        for i in range(len(nodes)):
            n, e, d = (float(x) for x in nodes[i])
            tn = f"{float(ten[i]):.6g}" if i < len(ten) and math.isfinite(float(ten[i])) else ""
            lines.append(f"{t},{i},{n:.6g},{e:.6g},{d:.6g},{tn}")
        self.fn.write("\n".join(lines) + "\n")
        self.rows += 1

    def flush(self) -> None:
        self.f.flush()
        self.fn.flush()
        if self.tlog is not None:
            self.tlog.flush()

    def close(self) -> None:
        try:
            self.write_events()
            self.flush()
        finally:
            self.f.close()
            self.fn.close()
            self.fe.close()
