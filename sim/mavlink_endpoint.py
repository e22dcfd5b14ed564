"""The vehicle's MAVLink endpoint: the loop that joins its links, its handlers and its telemetry.
The contract is docs/protocol.md.  The parts:

    sim/mavlink_dialect.py    pymavlink set-up (MAVLink 2, ardupilotmega), system ids, PROTOCOL_VERSION
    sim/mavlink_link.py       one UDP link: socket, parsing per datagram, signing, drops / latency
    sim/mavlink_peers.py      the peers of a link (a small table a flood cannot fill)
    sim/mavlink_streams.py    each peer's message intervals and the heartbeat's wall-clock floor
    sim/mavlink_telemetry.py  message builders from the vehicle and its sensors (sim/sensors.py)
    sim/mavlink_commands.py   handlers: message type -> handler, MAV_CMD -> handler
    sim/mavlink_params.py     the parameter protocol      sim/mavlink_mission.py   the mission protocol

Each step of the loop (sim/cli.py): :meth:`MavlinkEndpoint.poll` handles pending input (time-boxed),
:meth:`send_due` sends each peer the streams due at the vehicle's sim time and the queued STATUSTEXTs,
:meth:`keepalive` sends a heartbeat to any peer that has had none for ~1 s of wall time.

Issue 14's parts: the standard modes (sim/mavlink_modes.py), the missions (sim/mavlink_mission.py over
sim/mavlink_mission_store.py), SYS_STATUS / BATTERY_STATUS / EXTENDED_SYS_STATE / AUTOPILOT_VERSION
(sim/mavlink_status.py), routing of other components' messages, e.g. the companion's (component 191),
between the links (sim/mavlink_routing.py, called in :meth:`MavlinkEndpoint._handle` after admission),
``tcpin:`` links (sim/mavlink_tcp.py) and a tlog per link (sim/mavlink_link.py).

Hostile input: bad CRC / garbage (BAD_DATA), out-of-range or NaN fields, messages for other systems:
ignored, never raised; counted in :attr:`MavlinkEndpoint.counters` and reported in SYS_STATUS
(errors_comm = bad packets, errors_count1 = rejected messages / fields, errors_count2 = failed
signing + messages for others / with our ids, errors_count3 = handler errors).  With signing
(towcable/signing.py), unsigned / badly signed / replayed messages other than HEARTBEAT and
RADIO_STATUS arrive as BAD_DATA "Invalid signature" and are only counted.
"""
from __future__ import annotations

import math
import select
import time

from . import mavlink_commands, mavlink_mission, mavlink_params
from .mavlink_dialect import (MSG_CURRENT_MODE, MSG_HEARTBEAT, MSG_MISSION_CURRENT, OUR_SYSIDS, PAYLOAD_COMPID,
                              VEHICLE_COMPID, VEHICLE_SYSID, mav)
from .mavlink_link import BAD_SIGNATURE
from .mavlink_mission import MissionService
from .mavlink_routing import Router
from .mavlink_status import VehicleStatus
from .mavlink_telemetry import Telemetry

MAX_MSGS_PER_POLL = 500          # per link and poll: a flood cannot starve the sim
REFUSAL_TEXTS_PER_S = 5          # STATUSTEXTs about refused commands / params per second of sim time
SIGNING_TEXT_GAP_S = 5.0         # signing rejections: at most one STATUSTEXT per this much sim time [s]
KEEPALIVE_CHECK_S = 0.05         # wall time between two heartbeat-floor checks [s]
TLOG_RX_PER_S = 2000             # received messages the tlog records per second of sim time (the companion sends
                                 # ~100; a flood's excess is counted and announced, not logged)
PEER_EXPIRE_CHECK_S = 1.0        # wall time between two sweeps of idle peers [s]

HANDLERS = {**mavlink_commands.HANDLERS, **mavlink_params.HANDLERS, **mavlink_mission.HANDLERS}


class Rx:
    """A received message: ``msg``, the ``link`` and sender ``addr`` it came from, and the sender's
    ``peer`` on that link (None if it is not one)."""
    __slots__ = ("link", "addr", "peer", "msg")

    def __init__(self, link, addr, peer, msg):
        self.link, self.addr, self.peer, self.msg = link, addr, peer, msg


class MavlinkEndpoint:
    """Serves one :class:`sim.vehicle.Vehicle` on ``links`` (:class:`sim.mavlink_link.Link`).
    ``params``: the :class:`sim.params_table.ParamsTable`; ``gate``: the lockstep gate (or None);
    ``tlog``: a :class:`sim.truth_log.Tlog` (or None) that records every message sent and received
    (received ones up to TLOG_RX_PER_S per second of sim time)."""

    def __init__(self, vehicle, links, params, gate=None, tlog=None, wall_epoch_s=None, status=None):
        self.v = vehicle
        self.links = list(links)
        self.params = params
        self.gate = gate
        self.tlog = tlog
        self.counters = {"bad_packets": 0, "rejected": 0, "ignored": 0, "setpoints": 0,
                         "commands": 0, "handler_errors": 0, "unsigned": 0}
        self.status = status if status is not None else VehicleStatus(vehicle.mode)
        self.mission = MissionService(lambda: (vehicle.home_lat_deg, vehicle.home_lon_deg, vehicle.home_alt_m),
                                      lambda: tuple(float(x) for x in vehicle.aircraft.pos_ned))
        self.router = Router(self.links)
        self.telemetry = Telemetry(vehicle, self.counters, time.time() if wall_epoch_s is None else wall_epoch_s,
                                   status=self.status, mission=self.mission)
        for lk in self.links:
            lk.clock = lambda: vehicle.t_s
        self.last_error = ""
        self._hb_mode = vehicle.mode
        self._unsigned_told = 0            # signing rejections already announced by STATUSTEXT
        self._unsigned_told_t = -math.inf  # sim time of that STATUSTEXT [s]
        self._scratch = {sid: mav.MAVLink(None, srcSystem=sid, srcComponent=1) for sid in OUR_SYSIDS}
        self._refusal_second = None        # sim second of the refusal texts counted in _refusals
        self._refusals = 0
        self._next_keepalive = self._next_expire = -math.inf
        self._rx_log_second, self._rx_logged, self.rx_not_logged = None, 0, 0
        self.reboot_requested = False      # set by MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN; the runner reboots

    # ------------------------------------------------------------------ receive
    def fds(self):
        return [fd for lk in self.links for fd in lk.fds()]

    def wait(self, timeout_s: float) -> None:
        """Block up to ``timeout_s`` wall seconds for input on any link."""
        if timeout_s <= 0:
            return
        try:
            select.select(self.fds(), [], [], timeout_s)
        except (OSError, ValueError):
            time.sleep(timeout_s)

    def poll(self, deadline=None) -> int:
        """Handle the pending messages on every link (at most MAX_MSGS_PER_POLL per link, and none
        after the wall instant ``deadline`` [time.monotonic()], if given, once the first has been
        handled: a flood delays no frame); returns how many were handled."""
        n = 0
        try:
            ready, _, _ = select.select(self.fds(), [], [], 0)
        except (OSError, ValueError):
            ready = self.fds()
        ready = set(ready)
        for lk in self.links:
            if not ready.intersection(lk.fds()):
                continue
            k = 0
            while k < MAX_MSGS_PER_POLL:
                try:
                    got = lk.recv()
                except Exception:  # noqa: BLE001 — a hostile packet must never stop the sim
                    self.counters["bad_packets"] += 1
                    k += 1
                    continue
                if got is None:
                    break
                addr, msgs = got
                k += max(1, len(msgs))
                if deadline is not None and k >= 4 and time.monotonic() > deadline:
                    k = MAX_MSGS_PER_POLL
                for msg in msgs:
                    lk.received += 1
                    n += 1
                    self._handle(lk, addr, msg)
        if self.counters["unsigned"] != self._unsigned_told:
            self._tell_unsigned()
        return n

    def _handle(self, lk, addr, msg):
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            if lk.signed and getattr(msg, "reason", "") == BAD_SIGNATURE:
                self.counters["unsigned"] += 1      # unsigned, wrongly signed or replayed: never handled
            else:
                self.counters["bad_packets"] += 1
            return
        if self.tlog is not None:
            self._log_received(msg)
        if lk.tlog is not None:
            self._log_link_received(lk, msg)
        if msg.get_srcSystem() in OUR_SYSIDS and msg.get_srcComponent() in (VEHICLE_COMPID, PAYLOAD_COMPID):
            self.counters["ignored"] += 1   # someone using our own ids (or a loop): not a peer
            return
        peer = lk.admit(addr, msg, self.v.t_s)
        rx = Rx(lk, addr, peer, msg)
        self.router.route(rx)
        h = HANDLERS.get(mtype)
        if h is None:
            return
        try:
            h(self, rx)
        except Exception as exc:  # noqa: BLE001 — malformed field types etc.: count, never crash
            self.counters["handler_errors"] += 1
            self.last_error = f"{mtype}: {type(exc).__name__}: {exc}"

    def _log_received(self, msg):
        """Into the tlog, at most TLOG_RX_PER_S received messages per second of sim time; the number
        left out is announced by STATUSTEXT (``tlog: N received msgs not logged``)."""
        sec = int(self.v.t_s)
        if sec != self._rx_log_second:
            if self._rx_log_second is not None and self._rx_logged > TLOG_RX_PER_S:
                self.v.event(4, f"tlog: {self._rx_logged - TLOG_RX_PER_S} received msgs not logged")
            self._rx_log_second, self._rx_logged = sec, 0
        self._rx_logged += 1
        if self._rx_logged <= TLOG_RX_PER_S:
            self.tlog.write(self.v.t_s, msg.get_msgbuf())
        else:
            self.rx_not_logged += 1

    def _log_link_received(self, lk, msg):
        """Into the link's own tlog, at most TLOG_RX_PER_S received messages per second of sim time."""
        sec = int(self.v.t_s)
        if sec != lk.rx_log_second:
            lk.rx_log_second, lk.rx_logged = sec, 0
        lk.rx_logged += 1
        if lk.rx_logged <= TLOG_RX_PER_S:
            lk.tlog.write(self.v.t_s, msg.get_msgbuf())

    # ------------------------------------------------------------------ what handlers call
    def reply(self, rx, m, sysid=VEHICLE_SYSID) -> None:
        """Send ``m`` (from system ``sysid``) to the sender of ``rx`` only."""
        rx.link.send(m, sysid, (rx.addr,))

    def broadcast(self, m, sysid=VEHICLE_SYSID) -> None:
        """Send ``m`` to every peer of every link."""
        for lk in self.links:
            lk.send(m, sysid)

    def log(self, m, sysid) -> None:
        if self.tlog is not None:
            self.tlog.write(self.v.t_s, self._packed(m, sysid))

    def refusal(self, text) -> None:
        """A STATUSTEXT about a refused command or param, at most REFUSAL_TEXTS_PER_S per second of
        sim time (a flood of bad commands must not become a flood of texts on every link)."""
        sec = int(self.v.t_s)
        if sec != self._refusal_second:
            self._refusal_second, self._refusals = sec, 0
        if self._refusals < REFUSAL_TEXTS_PER_S:
            self._refusals += 1
            self.v.event(4, text)

    def _tell_unsigned(self):
        """Rate-limited STATUSTEXT about messages refused by signing (the first at once)."""
        if self.v.t_s - self._unsigned_told_t < SIGNING_TEXT_GAP_S:
            return
        n = self.counters["unsigned"]
        self.v.event(4, f"Signing: {n} unsigned/bad-signature msgs rejected")
        self._unsigned_told, self._unsigned_told_t = n, self.v.t_s

    # ------------------------------------------------------------------ send
    def send_due(self) -> None:
        """Send every peer the streams due at the vehicle's current sim time, then the queued events."""
        t, tel = self.v.t_s, self.telemetry
        mode_changed = self.v.mode != self._hb_mode
        self._hb_mode = self.v.mode
        self._mission_progress()
        mission_changed, self.mission.changed = self.mission.changed, False
        logged, wall = set(), time.monotonic()
        for lk in self.links:
            if lk._delayed:
                lk.flush_delayed(t)
            groups = {}                      # (sysid, msgid) -> the peers it is due for, in stream order
            for peer in lk.peers:
                if mode_changed:             # a mode change is announced at once, not at the next beat
                    peer.streams.due_now(VEHICLE_SYSID, MSG_HEARTBEAT, t)
                    peer.streams.due_now(VEHICLE_SYSID, MSG_CURRENT_MODE, t)
                if mission_changed:
                    peer.streams.due_now(VEHICLE_SYSID, MSG_MISSION_CURRENT, t)
                for key in peer.streams.take_due(t):
                    groups.setdefault(key, []).append(peer)
            for (sysid, msgid), peers in groups.items():
                m = tel.build(msgid, sysid)
                if m is None:
                    continue
                lk.send(m, sysid, [p.addr for p in peers])
                if msgid == MSG_HEARTBEAT:
                    for p in peers:
                        p.streams.heartbeat_sent(sysid, wall)
                if (sysid, msgid) not in logged:
                    logged.add((sysid, msgid))
                    self.log(m, sysid)
        self.send_events()

    def _mission_progress(self) -> None:
        """System 1's mission progress (sim/mavlink_mission_store.py): MISSION_ITEM_REACHED for each
        item reached now, to every peer."""
        v = self.v
        for seq in self.mission.progress.update(v.mode, v.aircraft.pos_ned):
            self.mission.changed = True
            m = mav.MAVLink_mission_item_reached_message(seq)
            self.broadcast(m)
            self.log(m, VEHICLE_SYSID)

    def send_events(self) -> None:
        """The queued STATUSTEXTs (``vehicle.events``) to every peer, logged once."""
        if not self.v.events:
            return
        events, self.v.events[:] = list(self.v.events), []
        for sev, text in events:
            m = mav.MAVLink_statustext_message(sev, text.encode()[:50], 0, 0)
            self.broadcast(m)
            self.log(m, VEHICLE_SYSID)

    def keepalive(self) -> None:
        """What must not wait for sim time (called every loop, acting at most every KEEPALIVE_CHECK_S
        of wall time): the heartbeat's wall-clock floor — a HEARTBEAT (of each system) to every peer
        that has had none for HEARTBEAT_WALL_MAX_S of wall time, whatever sim time does (a slow host, a
        lockstep hold) —, the queued STATUSTEXTs (so no queue grows while the clock is held), and the
        sweep of idle peers."""
        wall = time.monotonic()
        if wall < self._next_keepalive:
            return
        self._next_keepalive = wall + KEEPALIVE_CHECK_S
        self.send_events()
        self.mission.tick(self, wall)
        expire = wall >= self._next_expire
        if expire:
            self._next_expire = wall + PEER_EXPIRE_CHECK_S
        for lk in self.links:
            if expire:
                lk.peers.expire(wall)
            for peer in lk.peers:
                for sysid in peer.streams.heartbeat_overdue(wall):
                    m = self.telemetry.build(MSG_HEARTBEAT, sysid)
                    if m is not None:
                        lk.send(m, sysid, (peer.addr,))
                        peer.streams.heartbeat_sent(sysid, wall)

    def rebooted(self) -> None:
        """After :meth:`sim.vehicle.Vehicle.reboot` (sim time is 0 again): each peer's streams start
        anew at their default rates on the new clock (its heartbeat floor kept), messages held back by
        the old clock's latency injection are dropped, nothing built for the old state is reused."""
        from .mavlink_streams import Streams
        self.reboot_requested = False
        self.telemetry.clear()
        self._hb_mode = self.v.mode
        self._rx_log_second = None
        self._unsigned_told_t = -math.inf
        for lk in self.links:
            lk.drop_delayed()
            for peer in lk.peers:
                fresh = Streams(0.0)
                fresh.heartbeat_wall = dict(peer.streams.heartbeat_wall)
                peer.streams = fresh

    def _packed(self, m, sysid):
        """The bytes of ``m`` as sent, or, if no link has packed it yet (no peer, delayed or dropped
        by fault injection), as packed by an unsigned scratch encoder of ``sysid``."""
        if not getattr(m, "_msgbuf", None):
            m.pack(self._scratch[sysid])
        return m.get_msgbuf()

    def close(self):
        for lk in self.links:
            lk.close()
