"""What the companion tells a ground station, and the one thing it takes from one (issue 14).

The companion (system 1, component 191) sends to the vehicle, which routes what has no target on
to every ground station (sim/mavlink_routing.py):

* STATUSTEXT: each phase change ("towcable: phase TRACK"), each plan accepted / rejected with its
  predicted miss, the time to the rendezvous, the ground station's abort, the verdict at the end
  (:meth:`GroundStation.text`; 50 characters, MAVLink's limit);
* NAMED_VALUE_FLOAT at VALUES_HZ in TRACK: ``miss_m`` (predicted miss of the active plan: its model
  tip at the rendezvous to the point it aimed at [m]), ``tgo_s`` (time to the rendezvous [s sim]),
  ``tension_N`` (WINCH_STATUS tension [N]), ``solve_s`` (wall time of the newest solve [s]);
* the verdict, once ``towcable fly`` has judged the flight (:func:`tell_verdict`, sent by fly to the
  ``--gcs`` station directly: the sim has stopped by then);
* the plan as the vehicle's mission (MAVLink mission upload, pymavlink): system 1 gets the planned
  aircraft path as MAV_CMD_NAV_WAYPOINT items (at most PATH_ITEMS, evenly spaced in time, the last at
  the rendezvous) followed by the target as MAV_CMD_NAV_PAYLOAD_PLACE; system 2 (the payload tracker)
  the planned tip path the same way.  Frame GLOBAL_RELATIVE_ALT_INT: latitude / longitude of the
  paper frame's (x North, y East) from the vehicle's HOME_POSITION (the scenario's home until one
  has arrived), altitude = paper z [m above the local origin].  Uploaded again on each accepted
  replan; an upload in progress is restarted by the next (the vehicle allows it from the same sender).

The ground station's command: a mode change of the vehicle away from GUIDED that the companion did not
command, while the companion flies (``armed``), is an abort: seen in the link's receive thread at
the HEARTBEAT that announces it (the vehicle sends it at once), ``abort`` = (sim time seen [s], mode
name) and ``on_abort(mode_name)`` is called there, so the setpoints stop within one tick.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np

from towcable.frames import ned_to_geodetic
from towcable.modes import GUIDED, MODE_NAMES

from .link import mavlink

__all__ = ["GroundStation", "FlightReport", "mission_items", "tell_verdict"]

PATH_ITEMS = 40              # waypoints of a planned path at most
VALUES_HZ = 2.0              # NAMED_VALUE_FLOAT rate in TRACK [1/s wall]
MISSION = 0                  # MAV_MISSION_TYPE_MISSION


def tell_verdict(gcs_url, summary):
    """The flight's verdict (judged by ``towcable fly`` from the sim's truth, after the sim has
    stopped) as a STATUSTEXT straight to the ground station of ``fly --gcs udp:HOST:PORT``, from
    system 1, component 191 like the companion's texts (chunked over 50 characters).  Best effort:
    a ``tcp:`` station (its server was the sim) or an unreachable one is skipped silently."""
    kind, _, rest = str(gcs_url).partition(":")
    if kind not in ("udp", "udpout"):
        return
    from pymavlink import mavutil
    try:
        conn = mavutil.mavlink_connection(f"udpout:{rest}", source_system=1, source_component=191)
    except Exception:  # noqa: BLE001 — best effort
        return
    try:
        raw = f"verdict: {summary}".encode("ascii", "replace")[:200]
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)]
        for k, c in enumerate(chunks):
            conn.mav.statustext_send(mavlink.MAV_SEVERITY_NOTICE, c, 1 if len(chunks) > 1 else 0, k)
    except OSError:
        pass
    finally:
        conn.close()


def mission_items(path_xyz, target_xyz, home):
    """MISSION_ITEM_INT field tuples (frame, command, x, y, z) of a planned path (3 x K, paper frame
    [m]) and the target (paper frame [m]); ``home`` (lat deg, lon deg, alt MSL m) of the origin."""
    path = np.asarray(path_xyz, float)
    k = path.shape[1]
    picks = sorted(set(np.linspace(0, k - 1, min(PATH_ITEMS, k)).round().astype(int)))
    lat0, lon0, alt0 = home
    out = []
    for cmd, (x, y, z) in [(mavlink.MAV_CMD_NAV_WAYPOINT, path[:, i]) for i in picks] + \
            [(mavlink.MAV_CMD_NAV_PAYLOAD_PLACE, np.asarray(target_xyz, float))]:
        lat, lon, _ = ned_to_geodetic(float(x), float(y), 0.0, lat0, lon0, alt0)
        out.append((mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, int(round(lat * 1e7)), int(round(lon * 1e7)),
                    float(z)))
    return out


class _Upload:
    """One mission upload to system ``sysid``: the items, answered as the vehicle requests them."""

    def __init__(self, sysid, items):
        self.sysid, self.items = sysid, items
        self.started = time.monotonic()
        self.result = None                  # MAV_MISSION_RESULT of the vehicle's MISSION_ACK


class GroundStation:
    """The companion's side of issue 14 (module docstring) over a companion.link.Link.  ``home``:
    (lat, lon, alt MSL) of the local origin from the scenario, until the vehicle's HOME_POSITION."""

    def __init__(self, link, home, log=print):
        self.link, self.home, self.log = link, tuple(home), log
        self.armed = False                  # the companion flies (GUIDED commanded by it)
        self._guided_seen = False           # ... and the vehicle has said GUIDED since
        self.abort = None                   # (t_sim seen, mode name) of a ground station's abort
        self.on_abort = None
        self.uploads = {}                   # sysid -> _Upload in progress or done
        self.accepted = {}                  # sysid -> items count of the last upload the vehicle accepted
        self.texts_sent = []                # (t_sim, text)
        self._text_id = 0                   # id of the last chunked STATUSTEXT
        self._next_values = 0.0
        self._lock = threading.Lock()
        if link is not None:                # (a Flight made without a link: its checks only)
            link.subscribers.append(self._on_message)

    # ------------------------------------------------------------------ sending
    def text(self, text, severity=mavlink.MAV_SEVERITY_INFO):
        """A STATUSTEXT to the vehicle, which routes it to the ground stations; a text longer than
        MAVLink's 50 characters goes in chunks of one ``id`` (MAVLink 2's chunked STATUSTEXT)."""
        raw = text.encode("ascii", "replace")[:200]
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)] or [b""]
        self._text_id = self._text_id % 65535 + 1
        tid = self._text_id if len(chunks) > 1 else 0
        for k, c in enumerate(chunks):
            self.link._send(lambda mav, c=c, k=k: mav.statustext_send(severity, c, tid, k))
        self.texts_sent.append((self.link.t_sim, raw.decode()))

    def values(self, **named):
        """NAMED_VALUE_FLOATs (name: value), stamped with the vehicle's sim time."""
        ms = int(max(0.0, self.link.t_sim or 0.0) * 1000) & 0xFFFFFFFF
        for name, value in named.items():
            if value is not None and math.isfinite(value):
                self.link._send(lambda mav, n=name, v=value: mav.named_value_float_send(ms, n.encode()[:10], float(v)))

    def tick(self, plan_miss_m, t_rdv, tension_N, solve_s):
        """The live numbers, at most VALUES_HZ (called from the supervisor's loop)."""
        now = time.monotonic()
        if now < self._next_values:
            return
        self._next_values = now + 1.0 / VALUES_HZ
        t = self.link.t_sim
        self.values(miss_m=plan_miss_m, tgo_s=None if t is None else t_rdv - t, tension_N=tension_N,
                    solve_s=solve_s)

    def publish(self, aircraft_path, tip_path, target):
        """The plan as the missions of system 1 (aircraft path + target) and 2 (tip path + target)."""
        home = self._home()
        for sysid, path in ((self.link.vsys, aircraft_path), (self.link.psys, tip_path)):
            items = mission_items(path, target, home)
            with self._lock:
                self.uploads[sysid] = _Upload(sysid, items)
            self.link._send(lambda mav, s=sysid, n=len(items): mav.mission_count_send(s, 0, n, MISSION))

    def _home(self):
        hp = self.link.latest.get((self.link.vsys, "HOME_POSITION"))
        if hp is not None:
            return hp.latitude * 1e-7, hp.longitude * 1e-7, hp.altitude * 1e-3
        return self.home

    # ------------------------------------------------------------------ receiving (the link's thread)
    def _on_message(self, msg):
        typ = msg.get_type()
        if typ == "HEARTBEAT":
            self._watch_mode(msg)
        elif typ in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"):
            if getattr(msg, "target_component", 0) == self.link._src[1]:
                self._serve(msg, typ)

    def _watch_mode(self, msg):
        if msg.get_srcSystem() != self.link.vsys or msg.get_srcComponent() != 1 or not self.armed:
            return
        if msg.custom_mode == GUIDED:
            self._guided_seen = True
            return
        # the vehicle's own setpoint failsafe says CRITICAL: not a ground station's command
        if self._guided_seen and self.abort is None and msg.system_status != mavlink.MAV_STATE_CRITICAL:
            name = MODE_NAMES.get(msg.custom_mode, str(msg.custom_mode))
            self.abort = (self.link.t_sim, name)
            if self.on_abort is not None:
                self.on_abort(name)

    def _serve(self, msg, typ):
        with self._lock:
            up = self.uploads.get(msg.get_srcSystem())
        if up is None or getattr(msg, "mission_type", MISSION) != MISSION:
            return
        if typ == "MISSION_ACK":
            up.result = msg.type
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                self.accepted[up.sysid] = len(up.items)
            return
        seq = int(msg.seq)
        if not 0 <= seq < len(up.items):
            return
        frame, cmd, x, y, z = up.items[seq]
        self.link._send(lambda mav: mav.mission_item_int_send(up.sysid, 0, seq, frame, cmd, 0, 1, 0.0, 0.0, 0.0,
                                                              float("nan"), x, y, z, MISSION))


class FlightReport:
    """The hooks of companion/flight/supervisor.py's Flight into the ground station's view: the
    phases, the plans, the live numbers, the abort, the vehicle's limits at connect and hand-back
    (companion/vehicle_limits.py)."""

    def __init__(self, flight):
        from .vehicle_limits import VehicleParams
        f = self.f = flight
        s = f.s
        self.gs = GroundStation(f.link, (s.sim.home_lat_deg, s.sim.home_lon_deg, s.atmosphere.ground_altitude_m),
                                f.log)
        self.gs.on_abort = self._abort_now
        self.params = VehicleParams(f.link, f.log, self.gs.text)
        f.replanner.on_decision = self.replan
        self.miss_m = math.nan
        self.solve_s = math.nan

    def _miss(self, plan):
        tgt = plan.target if plan.target is not None else self.f.s.target.position_m
        tip = plan.tips(self.f.ix, self.f.est.lower)[:, -1]
        return float(np.linalg.norm(np.asarray(tip) - np.asarray(tgt, float)))

    def _publish(self, plan):
        f = self.f
        ix = f.ix
        path = plan.Z[:, [ix["x"], ix["y"], ix["z"]]].T
        self.gs.publish(path, plan.tips(ix, f.est.lower), f.s.target.position_m)

    def phase(self, p):
        self.gs.text(f"phase {p}")

    def at_connect(self):
        f = self.f
        self.params.at_connect(f.s, f.cfg, f.planner, f.rec, lockstep=f.opt.lockstep)

    def arm(self):
        self.gs.armed = True

    def disarm(self):
        self.gs.armed = False

    def first_plan(self, plan):
        if plan is None:
            self.gs.text("first plan failed", mavlink.MAV_SEVERITY_WARNING)
            return
        self.miss_m, self.solve_s = self._miss(plan), plan.solve_wall_s
        t = self.f.link.t_sim or 0.0
        self.gs.text(f"plan accepted: miss {self.miss_m:.2f} m, rendezvous in {plan.t_end - t:.1f} s")
        self._publish(plan)

    def replan(self, entry, plan):
        """A replan decided (the replan thread): accepted -> text and mission; else a text."""
        if self.gs.abort is not None:
            return                        # decided after the abort: not flown
        self.solve_s = entry.get("solve_wall_s", math.nan)
        if plan is None:
            self.gs.text(f"replan rejected: {entry.get('status', '')}"[:50], mavlink.MAV_SEVERITY_NOTICE)
            return
        self.miss_m = self._miss(plan)
        t = self.f.link.t_sim or 0.0
        self.gs.text(f"replan ok: miss {self.miss_m:.2f} m, rdv in {plan.t_end - t:.1f} s")
        self._publish(plan)

    def tick(self, est):
        tension = None if est is None else getattr(est, "tension_N", None)
        self.gs.tick(self.miss_m, self.f.schedule.t_rdv, tension, self.solve_s)

    def _abort_now(self, mode):
        """The link's thread: a ground station took the vehicle out of GUIDED: no more setpoints."""
        self.f.streamer.stop()

    def aborted(self) -> bool:
        """A ground station's abort seen: recorded and announced (once); True from then on."""
        ab = self.gs.abort
        if ab is None:
            return False
        if self.f.rec.gcs_abort is None:
            self.f.rec.gcs_abort = [ab[0], ab[1]]
            self.f.log(f"companion: the ground station took the vehicle to {ab[1]} at t={ab[0]:.2f} s: "
                       "rendezvous aborted")
            self.gs.text(f"rendezvous aborted: ground station set {ab[1]}", mavlink.MAV_SEVERITY_WARNING)
        return True

    def hand_back(self):
        """After the flight: the vehicle's parameters restored, the companion's last word."""
        f = self.f
        if f.link.restart_seen is None and "telemetry lost" not in str(f.rec.exit_reason):
            try:
                self.params.restore(f.rec)
            except Exception as exc:  # noqa: BLE001 — the record must still be written
                f.rec.failsafe(f"restoring the vehicle's parameters failed: {exc!r}")
        d = f.rec.closest_est.get("distance_m", math.inf)
        self.gs.text(f"end: {f.rec.exit_reason}; closest est. {d:.1f} m")
