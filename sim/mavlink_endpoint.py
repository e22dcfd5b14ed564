"""The vehicle's MAVLink side: links, message streams, commands, params, mission handshake, and
the payload tracker (its own system, id 2).  All bytes through pymavlink (MAVLink 2, dialect
ardupilotmega).  The contract is docs/protocol.md; this file implements it.

Links: the companion link (``udpin:127.0.0.1:P``; replies go to every peer that has sent to it)
and one ``udpout`` link per ``--out`` address (a ground station listening there answers to our
source port).  Every link accepts commands.  Each link has its own message intervals (as
ArduPilot's channels do), so a ground station's REQUEST_DATA_STREAM does not slow the companion.

Time: every stamp the vehicle sends is sim time (``time_boot_ms`` = sim ms since start;
SYSTEM_TIME.time_unix_usec = wall clock at start + sim time).  Intervals are in sim time.

Hostile input: bad CRC / garbage (BAD_DATA), out-of-range or NaN fields, messages for other
systems: ignored, never raised; counted in :attr:`MavlinkEndpoint.counters` and reported in
SYS_STATUS (errors_comm = bad packets, errors_count1 = rejected messages/fields, errors_count2 =
failed signing + messages for others / with our ids).  Each datagram is parsed on its own
(:meth:`Link.recv_msgs`); a sender becomes a peer only with a valid message; input is time-boxed per
frame by the caller (``poll(deadline)``).

Signing (``Link.enable_signing``, towcable/signing.py): pymavlink's; unsigned / badly signed / replayed
messages other than HEARTBEAT and RADIO_STATUS arrive as BAD_DATA "Invalid signature" and are only
counted.  Fault injection on the companion link (``Link.set_faults``): seeded drops (:func:`drop_draw`)
and a FIFO latency in sim time; the payload's position is withheld while ``vehicle.payload_gps_lost``.
"""
from __future__ import annotations

import collections
import errno
import hashlib
import math
import os
import select
import socket
import struct
import time

import numpy as np

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.quaternion import Quaternion  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mav = mavutil.mavlink

from .vehicle import GUIDED, LOITER, MODE_NAMES  # noqa: E402

VEHICLE_SYSID, VEHICLE_COMPID = 1, 1
PAYLOAD_SYSID, PAYLOAD_COMPID = 2, 1

MSG_HEARTBEAT, MSG_SYS_STATUS, MSG_SYSTEM_TIME = 0, 1, 2
MSG_GPS_RAW_INT, MSG_ATTITUDE, MSG_LOCAL_POSITION_NED, MSG_GLOBAL_POSITION_INT = 24, 30, 32, 33
MSG_VFR_HUD, MSG_HOME_POSITION, MSG_WINCH_STATUS = 74, 242, 9005
MSG_ATTITUDE_TARGET = 83
MSG_AUTOPILOT_VERSION, MSG_PROTOCOL_VERSION = 148, 300

# default intervals [s of sim time]
VEHICLE_STREAMS = {MSG_HEARTBEAT: 1.0, MSG_SYS_STATUS: 1.0, MSG_SYSTEM_TIME: 1.0, MSG_GPS_RAW_INT: 0.2,
                   MSG_ATTITUDE: 0.05, MSG_LOCAL_POSITION_NED: 0.05, MSG_GLOBAL_POSITION_INT: 0.1,
                   MSG_VFR_HUD: 0.25, MSG_HOME_POSITION: 5.0, MSG_WINCH_STATUS: 0.05,
                   MSG_ATTITUDE_TARGET: None}     # off by default; SET_MESSAGE_INTERVAL / REQUEST_MESSAGE
PAYLOAD_STREAMS = {MSG_HEARTBEAT: 1.0, MSG_GLOBAL_POSITION_INT: 0.1, MSG_LOCAL_POSITION_NED: 0.1}
ONE_OFF = {MSG_AUTOPILOT_VERSION, MSG_PROTOCOL_VERSION}

# REQUEST_DATA_STREAM groups (ArduPilot's assignment, restricted to what the vehicle sends)
DATA_STREAMS = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: [MSG_SYS_STATUS, MSG_GPS_RAW_INT],
    mav.MAV_DATA_STREAM_POSITION: [MSG_GLOBAL_POSITION_INT, MSG_LOCAL_POSITION_NED],
    mav.MAV_DATA_STREAM_EXTRA1: [MSG_ATTITUDE],
    mav.MAV_DATA_STREAM_EXTRA2: [MSG_VFR_HUD],
    mav.MAV_DATA_STREAM_EXTRA3: [MSG_SYSTEM_TIME, MSG_WINCH_STATUS],
}
DATA_STREAMS[mav.MAV_DATA_STREAM_ALL] = sorted({m for v in DATA_STREAMS.values() for m in v})

MAX_MSGS_PER_POLL = 500          # per link and poll: a flood cannot starve the sim
MIN_INTERVAL_S = 1e-3
PARAM_LIST_MIN_GAP_S = 0.25      # per link: PARAM_REQUEST_LIST served at most this often [s wall]
MAX_STAMP_LEAD_S = 1.0           # lockstep: largest lead of a setpoint stamp over the vehicle clock [s]
MAX_PEERS = 16                   # companion link: peers the vehicle answers at most
PEER_IDLE_S = 30.0               # ... a peer silent this long [s wall] gives its place to a new one
UDP_MAX = 65535
MAX_DATAGRAM = 4096              # larger datagrams are dropped unparsed (a frame is <= 280 bytes)
REFUSAL_TEXTS_PER_S = 5          # STATUSTEXTs about refused commands / params per second of sim time
SIGNING_TEXT_GAP_S = 5.0         # signing rejections: at most one STATUSTEXT per this much sim time [s]
BAD_SIGNATURE = "Invalid signature"   # pymavlink's BAD_DATA reason for unsigned / bad / replayed messages

CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)


class MAVLink_protocol_version_message(mav.MAVLink_message):
    """PROTOCOL_VERSION (300), missing from pymavlink 2.4.50's generated dialects; defined the way
    the generator defines every message, so pymavlink packs it (CRC extra 217 from common.xml)."""
    id = MSG_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8s8s")
    instance_field = None
    instance_offset = -1

    def __init__(self, version, min_version, max_version, spec_version_hash, library_version_hash):
        mav.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash = bytes(spec_version_hash)
        self.library_version_hash = bytes(library_version_hash)

    def pack(self, mavobj, force_mavlink1=False):
        return self._pack(mavobj, self.crc_extra,
                          self.unpacker.pack(self.version, self.min_version, self.max_version,
                                             self.spec_version_hash, self.library_version_hash),
                          force_mavlink1=force_mavlink1)


def _command_location(msg) -> list:
    """[latitude deg, longitude deg, altitude m, its MAV_FRAME] of a COMMAND_INT (x, y, z, frame;
    INT32_MAX = not given) or COMMAND_LONG (param5..7, altitude relative to home)."""
    if msg.get_type() == "COMMAND_INT":
        lat, lon = (math.nan if abs(c) == 2 ** 31 - 1 else c * 1e-7 for c in (msg.x, msg.y))
        return [lat, lon, float(msg.z), int(msg.frame)]
    return [msg.param5, msg.param6, msg.param7, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT]


def _finite(*xs) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


def _i32(x):
    return int(max(-2**31, min(2**31 - 1, round(x)))) if math.isfinite(x) else 0


def _i16(x):
    return int(max(-2**15, min(2**15 - 1, round(x)))) if math.isfinite(x) else 0


def drop_draw(seed, frame, sysid, msgid, k) -> float:
    """The uniform [0, 1) number that decides whether the k-th send of message ``msgid`` of system
    ``sysid`` in frame ``frame`` is dropped (dropped if < the drop fraction): a hash of those numbers and
    the seed, so a drop depends neither on what else was sent nor on wall time."""
    h = hashlib.blake2b(struct.pack("<qqIIq", int(seed), int(frame), int(sysid), int(msgid), int(k)),
                        digest_size=8).digest()
    return int.from_bytes(h, "little") / 2.0**64


class Link:
    """One MAVLink connection with two encoders (vehicle sysid 1, payload sysid 2) and its own
    message intervals [s of sim time] (None = off)."""

    def __init__(self, name: str, device: str):
        self.name = name
        self.device = device
        self.conn = mavutil.mavlink_connection(device, source_system=VEHICLE_SYSID,
                                               source_component=VEHICLE_COMPID, dialect="ardupilotmega")
        self.enc = {VEHICLE_SYSID: self.conn.mav,
                    PAYLOAD_SYSID: mav.MAVLink(self.conn, srcSystem=PAYLOAD_SYSID, srcComponent=PAYLOAD_COMPID)}
        self.interval = {VEHICLE_SYSID: dict(VEHICLE_STREAMS), PAYLOAD_SYSID: dict(PAYLOAD_STREAMS)}
        self.next_due = {VEHICLE_SYSID: {k: 0.0 for k in VEHICLE_STREAMS},
                         PAYLOAD_SYSID: {k: 0.0 for k in PAYLOAD_STREAMS}}
        self.sent = 0
        self.received = 0
        self.last_param_list_wall = -1e9
        self.next_any = 0.0          # earliest next_due over all streams [s sim]
        self.signed = False
        # fault injection (companion link): drop fraction, added latency [s sim], seed, and the
        # vehicle clock as a callable -> (t_s, frame); see set_faults()
        self.drop = 0.0
        self.latency_s = 0.0
        self.seed = 0
        self._now = None
        self._delayed = collections.deque()      # (due sim time [s], msg, sysid), FIFO
        self._drop_k = {}                        # (sysid, msgid) -> sends in the current frame
        self._drop_frame = -1
        self.dropped = 0

    @property
    def port(self) -> int:
        return self.conn.port.getsockname()[1]

    def fileno(self):
        return self.conn.port.fileno()

    def recv_msgs(self):
        """The messages of the next UDP datagram (a list; None when no datagram is pending).

        Over UDP a MAVLink frame never spans datagrams, so bytes of an incomplete frame left at the
        end of a datagram are discarded (returned as one BAD_DATA) instead of being glued to the next
        datagram, which may come from another peer.  On the companion link (``udpin``) a sender
        becomes a peer the vehicle answers only once it has sent a valid message for it (untargeted or
        addressed to 0, 1 or 2, not claiming our own ids; with signing: an authenticated one, or an
        unsigned HEARTBEAT / RADIO_STATUS), and at most MAX_PEERS of them
        (an idle one, PEER_IDLE_S, gives its place): garbage from many ports cannot multiply the
        telemetry."""
        c = self.conn
        try:
            data, addr = c.port.recvfrom(UDP_MAX)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                return None
            raise
        m = c.mav
        if len(data) > MAX_DATAGRAM:
            return [mav.MAVLink_bad_data(bytearray(data[:64]), "oversized datagram")]
        try:
            msgs = m.parse_buffer(data) or []
        except Exception:   # noqa: BLE001 — pymavlink raised on a hostile frame
            msgs = [mav.MAVLink_bad_data(bytearray(data[:64]), "parser error")]
        if m.buf_len() > 0:
            msgs.append(mav.MAVLink_bad_data(bytearray(m.buf[m.buf_index:][:64]), "truncated frame"))
            m.buf = bytearray()
            m.buf_index = 0
            m.expected_length = mav.HEADER_LEN_V1 + 2
            m.have_prefix_error = False
        good = False
        for msg in msgs:
            if msg.get_type() != "BAD_DATA":
                c.post_message(msg)
                # a peer: someone else (not our own ids) talking to us (untargeted, broadcast or 1 / 2)
                good = good or ((msg.get_srcSystem() not in (VEHICLE_SYSID, PAYLOAD_SYSID)
                                 or msg.get_srcComponent() != 1)
                                and getattr(msg, "target_system", 0) in (0, VEHICLE_SYSID, PAYLOAD_SYSID))
        if good and c.udp_server:
            self._admit(addr)
        return msgs

    def _admit(self, addr):
        c = self.conn
        now = time.time()
        if addr not in c.clients:
            for a in [a for a in c.clients if now - c.clients_last_alive.get(a, 0.0) > PEER_IDLE_S]:
                c.clients.discard(a)
                c.clients_last_alive.pop(a, None)
            if len(c.clients) >= MAX_PEERS:
                return
            c.clients.add(addr)
        c.clients_last_alive[addr] = now

    def enable_signing(self, key: bytes, link_id: int) -> None:
        """MAVLink 2 signing on this link (both encoders), through pymavlink (towcable.signing)."""
        from towcable.signing import apply_signing
        apply_signing(self.conn, key, link_id)
        apply_signing(None, key, link_id, mavobj=self.enc[PAYLOAD_SYSID])
        self.signed = True

    def set_faults(self, now, drop=None, latency_s=None, seed=None) -> None:
        """Fault injection: ``drop`` fraction of the sends lost, ``latency_s`` [s of sim time] added
        to every send (FIFO, never reordered); ``now()`` -> (sim time [s], frame number)."""
        self._now = now
        if drop is not None:
            self.drop = min(max(float(drop), 0.0), 1.0)
        if latency_s is not None:
            self.latency_s = max(float(latency_s), 0.0)
        if seed is not None:
            self.seed = int(seed)

    def _dropped(self, frame, sysid, msgid) -> bool:
        if frame != self._drop_frame:
            self._drop_frame = frame
            self._drop_k.clear()
        k = self._drop_k.get((sysid, msgid), 0)
        self._drop_k[(sysid, msgid)] = k + 1
        return drop_draw(self.seed, frame, sysid, msgid, k) < self.drop

    def send(self, msg, sysid=VEHICLE_SYSID):
        if self._now is not None and (self.drop > 0.0 or self.latency_s > 0.0 or self._delayed):
            t, frame = self._now()
            if self.drop > 0.0 and self._dropped(frame, sysid, msg.id):
                self.dropped += 1
                return
            if self.latency_s > 0.0 or self._delayed:
                self._delayed.append((t + self.latency_s, msg, sysid))
                return
        self.enc[sysid].send(msg)
        self.sent += 1

    def flush_delayed(self, t_s) -> None:
        """Send the delayed messages that are due at sim time ``t_s`` [s]."""
        q = self._delayed
        while q and q[0][0] <= t_s + 1e-9:
            _, msg, sysid = q.popleft()
            self.enc[sysid].send(msg)
            self.sent += 1

    def set_interval(self, sysid, msgid, interval_s, t_s):
        table = self.interval[sysid]
        if interval_s is None:
            table[msgid] = None
        else:
            table[msgid] = max(MIN_INTERVAL_S, float(interval_s))
        self.next_due[sysid][msgid] = t_s
        self.next_any = min(self.next_any, t_s)

    def default_interval(self, sysid, msgid):
        return (VEHICLE_STREAMS if sysid == VEHICLE_SYSID else PAYLOAD_STREAMS).get(msgid)

    def close(self):
        try:
            self.conn.close()
        except OSError:
            pass


class MavlinkEndpoint:
    """Serves one :class:`sim.vehicle.Vehicle` on ``links``.  ``gate``: the lockstep gate (or
    None); ``params``: the :class:`sim.params_table.ParamsTable`; ``tlog``: a
    :class:`sim.truth_log.Tlog` (or None) that records every message sent and received."""

    def __init__(self, vehicle, links, params, gate=None, tlog=None, wall_epoch_s=None):
        self.v = vehicle
        self.links = list(links)
        self.params = params
        self.gate = gate
        self.tlog = tlog
        self.wall_epoch_s = time.time() if wall_epoch_s is None else wall_epoch_s
        self.counters = {"bad_packets": 0, "rejected": 0, "ignored": 0, "setpoints": 0,
                         "commands": 0, "handler_errors": 0, "unsigned": 0}
        self._cache = {}
        self._cache_t = None
        self._hb_mode = vehicle.mode
        self.last_error = ""
        self._unsigned_told = 0            # signing rejections already announced by STATUSTEXT
        self._unsigned_told_t = -math.inf  # sim time of that STATUSTEXT [s]
        self._scratch = {sid: mav.MAVLink(None, srcSystem=sid, srcComponent=1)
                         for sid in (VEHICLE_SYSID, PAYLOAD_SYSID)}
        self._refusal_second = None        # sim second of the refusal texts counted in _refusals
        self._refusals = 0
        sim = getattr(getattr(vehicle, "scenario", None), "sim", None)
        sig = [float(getattr(sim, k, 0.0) or 0.0) for k in
               ("noise_position_m", "noise_velocity_mps", "noise_attitude_deg", "noise_tension_N")]
        sig[2] = math.radians(sig[2])
        self.noise_std = sig if any(x > 0 for x in sig) else None   # pos m, vel m/s, att rad, tension N
        self.noise_seed = int(getattr(sim, "noise_seed", 0) or 0) & 0xFFFFFFFFFFFFFFFF
        self._noise_cache = {}

    # ------------------------------------------------------------------ receive
    def fds(self):
        return [lk.fileno() for lk in self.links]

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
            if lk.fileno() not in ready:
                continue
            k = 0
            while k < MAX_MSGS_PER_POLL:
                try:
                    msgs = lk.recv_msgs()
                except Exception:  # a hostile packet must never stop the sim
                    self.counters["bad_packets"] += 1
                    k += 1
                    continue
                if msgs is None:
                    break
                k += max(1, len(msgs))
                if deadline is not None and k >= 4 and time.monotonic() > deadline:
                    k = MAX_MSGS_PER_POLL
                for msg in msgs:
                    lk.received += 1
                    n += 1
                    self._handle(lk, msg)
        if self.counters["unsigned"] != self._unsigned_told:
            self._tell_unsigned()
        return n

    def _refusal(self, text):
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

    def _handle(self, lk, msg):
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            if lk.signed and getattr(msg, "reason", "") == BAD_SIGNATURE:
                self.counters["unsigned"] += 1      # unsigned, wrongly signed or replayed: never handled
            else:
                self.counters["bad_packets"] += 1
            return
        if self.tlog is not None:
            self.tlog.write(self.v.t_s, msg.get_msgbuf())
        if msg.get_srcSystem() in (VEHICLE_SYSID, PAYLOAD_SYSID) and msg.get_srcComponent() == 1:
            self.counters["ignored"] += 1   # someone using our own ids (or a loop): not a peer
            return
        h = self._HANDLERS.get(mtype)
        if h is None:
            return
        try:
            h(self, lk, msg)
        except Exception as exc:  # noqa: BLE001 — malformed field types etc.: count, never crash
            self.counters["handler_errors"] += 1
            self.last_error = f"{mtype}: {type(exc).__name__}: {exc}"

    @staticmethod
    def _target(msg):
        """Which of our systems a targeted message is for: 1, 2 or None (someone else)."""
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts in (0, VEHICLE_SYSID) and tc in (0, VEHICLE_COMPID):
            return VEHICLE_SYSID
        if ts == PAYLOAD_SYSID and tc in (0, PAYLOAD_COMPID):
            return PAYLOAD_SYSID
        return None

    # ------------------------------------------------------------------ handlers
    def _on_set_attitude_target(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID or msg.target_system == 0:
            self.counters["ignored"] += 1
            return
        mask = int(msg.type_mask)
        roll = pitch = yaw = 0.0
        if not mask & 0x80:
            q = list(msg.q)
            if not _finite(*q):
                self.counters["rejected"] += 1
                self.v.rejected_setpoints += 1
                return
            nq = math.sqrt(sum(x * x for x in q))
            if not 0.5 < nq < 1.5:
                self.counters["rejected"] += 1
                self.v.rejected_setpoints += 1
                return
            roll, pitch, yaw = Quaternion([x / nq for x in q]).euler
        thrust = float(msg.thrust)
        if not self.v.setpoint(float(roll), float(pitch), float(yaw), thrust, mask, msg.time_boot_ms / 1000.0):
            self.counters["rejected"] += 1
            return
        self.counters["setpoints"] += 1
        if self.gate is not None:
            # a setpoint for a future tick opens the gate to that tick + one period, but no stamp
            # (bogus or hostile) can open it more than MAX_STAMP_LEAD_S past the vehicle's clock
            self.gate.setpoint(min(msg.time_boot_ms / 1000.0, self.v.t_s + MAX_STAMP_LEAD_S))

    def _on_set_mode(self, lk, msg):
        if msg.target_system != VEHICLE_SYSID:
            self.counters["ignored"] += 1
            return
        ok = bool(msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and self.v.set_mode(int(msg.custom_mode))
        if not ok:
            self.counters["rejected"] += 1
        # ArduPilot answers SET_MODE with a COMMAND_ACK carrying the message id
        lk.send(mav.MAVLink_command_ack_message(mav.MAVLINK_MSG_ID_SET_MODE,
                                                mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_DENIED,
                                                0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command(self, lk, msg):
        who = self._target(msg)
        if who is None:
            self.counters["ignored"] += 1
            return
        self.counters["commands"] += 1
        p = [msg.param1, msg.param2, msg.param3, msg.param4] + _command_location(msg)
        result, reply = self._command(lk, who, int(msg.command), p)
        lk.send(mav.MAVLink_command_ack_message(int(msg.command), result, 0, 0,
                                                msg.get_srcSystem(), msg.get_srcComponent()), who)
        if result != mav.MAV_RESULT_ACCEPTED:
            self.counters["rejected"] += 1
        for m in reply:
            lk.send(m, who)
            if self.tlog is not None:
                self.tlog.write(self.v.t_s, self._packed(m, who))

    def _command(self, lk, who, cmd, p):
        """Returns (MAV_RESULT, [messages to send after the ACK])."""
        A, D, U, F = (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED, mav.MAV_RESULT_UNSUPPORTED,
                      mav.MAV_RESULT_FAILED)
        if cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not _finite(p[0], p[1]):
                return D, []
            msgid, us = int(p[0]), p[1]
            streams = VEHICLE_STREAMS if who == VEHICLE_SYSID else PAYLOAD_STREAMS
            if msgid not in streams:
                return U, []
            if us < 0:
                lk.set_interval(who, msgid, None, self.v.t_s)
            elif us == 0:
                lk.set_interval(who, msgid, lk.default_interval(who, msgid), self.v.t_s)
            else:
                lk.set_interval(who, msgid, max(us * 1e-6, self.v.dt_s), self.v.t_s)
            return A, []
        if cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            if not _finite(p[0]):
                return D, []
            msgid = int(p[0])
            m = self._build(msgid, who)
            if m is not None:
                return A, [m]
            streams = VEHICLE_STREAMS if who == VEHICLE_SYSID else PAYLOAD_STREAMS
            return (F if msgid in streams else U), []
        if who == PAYLOAD_SYSID:
            return U, []
        if cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return A, [self._build(MSG_AUTOPILOT_VERSION, who)]
        if cmd == mav.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            return A, [self._build(MSG_PROTOCOL_VERSION, who)]
        if cmd == mav.MAV_CMD_GET_HOME_POSITION:
            return A, [self._build(MSG_HOME_POSITION, who)]
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                return (A if self.v.arm(True) else D), []
            if p[0] == 0.0:
                return (A if self.v.arm(False) else D), []
            return D, []
        if cmd == mav.MAV_CMD_DO_SET_MODE:
            if not _finite(p[0], p[1]) or not int(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return D, []
            return (A if self.v.set_mode(int(p[1])) else U), []
        if cmd in (mav.MAV_CMD_DO_CHANGE_ALTITUDE, mav.MAV_CMD_DO_REPOSITION):
            result, why = self.v.hold_command(cmd, p)
            if why:
                self._refusal(why)
            return result, []
        if cmd == mav.MAV_CMD_DO_WINCH:
            if not _finite(p[0], p[1]) or int(p[0]) not in (0, 1):
                return D, []
            ok, why = self.v.winch_command(int(p[1]), p[2], p[3])
            if not ok:
                self._refusal(why)
                if self.v.mode == LOITER:
                    return mav.MAV_RESULT_TEMPORARILY_REJECTED, []
                return (F if getattr(self.v.winch, "stalled", False) else D), []
            return A, []
        return U, []

    def _on_request_data_stream(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID:
            return
        ids = DATA_STREAMS.get(int(msg.req_stream_id))
        if ids is None:
            return
        rate = msg.req_message_rate
        for mid in ids:
            if msg.start_stop == 0 or rate == 0:
                lk.set_interval(VEHICLE_SYSID, mid, None, self.v.t_s)
            else:
                lk.set_interval(VEHICLE_SYSID, mid, 1.0 / rate, self.v.t_s)

    def _param_value(self, i):
        p = self.params.by_index(i)
        return mav.MAVLink_param_value_message(p.name.encode(), float(p.get()), mav.MAV_PARAM_TYPE_REAL32,
                                               len(self.params), i)

    def _on_param_request_list(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID:
            return
        now = time.monotonic()
        if now - lk.last_param_list_wall < PARAM_LIST_MIN_GAP_S:
            self.counters["ignored"] += 1     # a flood of list requests must not amplify
            return
        lk.last_param_list_wall = now
        for i in range(len(self.params)):
            lk.send(self._param_value(i))

    def _on_param_request_read(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID:
            return
        i = int(msg.param_index)
        if i < 0:
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
            name = name.rstrip("\x00")
            if self.params.by_name(name) is None:
                self.counters["rejected"] += 1
                return
            i = self.params.index(name)
        if self.params.by_index(i) is None:
            self.counters["rejected"] += 1
            return
        lk.send(self._param_value(i))

    def _on_param_set(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID:
            return
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        name = name.rstrip("\x00")
        if self.params.by_name(name) is None:
            self.counters["rejected"] += 1
            return
        ok, why = self.params.set(name, msg.param_value)
        if not ok:
            self.counters["rejected"] += 1
            self._refusal(f"PARAM_SET refused: {why}")
        pv = self._param_value(self.params.index(name))
        for other in self.links:   # the new (or unchanged) value goes to everyone
            other.send(pv)

    def _on_mission_request_list(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID:
            return
        lk.send(mav.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                  getattr(msg, "mission_type", 0)))

    def _on_mission_count(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID:
            return
        res = mav.MAV_MISSION_ACCEPTED if msg.count == 0 else mav.MAV_MISSION_UNSUPPORTED
        lk.send(mav.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), res,
                                                getattr(msg, "mission_type", 0)))

    def _on_mission_clear_all(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID:
            return
        lk.send(mav.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                mav.MAV_MISSION_ACCEPTED, getattr(msg, "mission_type", 0)))

    def _on_mission_request(self, lk, msg):
        if self._target(msg) != VEHICLE_SYSID:
            return
        lk.send(mav.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                mav.MAV_MISSION_INVALID_SEQUENCE, getattr(msg, "mission_type", 0)))

    _HANDLERS = {
        "SET_ATTITUDE_TARGET": _on_set_attitude_target,
        "SET_MODE": _on_set_mode,
        "COMMAND_LONG": _on_command,
        "COMMAND_INT": _on_command,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_REQUEST_LIST": _on_mission_request_list,
        "MISSION_COUNT": _on_mission_count,
        "MISSION_CLEAR_ALL": _on_mission_clear_all,
        "MISSION_REQUEST": _on_mission_request,
        "MISSION_REQUEST_INT": _on_mission_request,
    }

    # ------------------------------------------------------------------ send
    def _build(self, msgid, sysid):
        """The message ``msgid`` of system ``sysid`` for the current state (cached per frame)."""
        if self._cache_t != self.v.frame:
            self._cache.clear()
            self._cache_t = self.v.frame
        key = (sysid, msgid)
        m = self._cache.get(key)
        if m is None:
            try:
                m = (self._vehicle_msg if sysid == VEHICLE_SYSID else self._payload_msg)(msgid)
            except (ValueError, OverflowError, TypeError, struct.error) as exc:
                # a non-finite state (a diverged model) must not stop the telemetry
                self.counters["handler_errors"] += 1
                self.last_error = f"build {msgid}: {type(exc).__name__}: {exc}"
                m = None
            if m is not None:
                self._cache[key] = m
        return m

    def _noise(self, sysid):
        """Sensor noise of system ``sysid`` in this frame (white, seeded by (noise_seed, frame, sysid);
        the same draw for every message of the frame): (dpos [m], dvel [m/s], datt [rad], dtension [N]) in
        NED, or None when the scenario's noise is off.  Telemetry only: the truth is never touched."""
        if self.noise_std is None:
            return None
        key = (self.v.frame, sysid)
        n = self._noise_cache.get(key)
        if n is None:
            if len(self._noise_cache) > 8:
                self._noise_cache.clear()
            z = np.random.Generator(np.random.PCG64([self.noise_seed, int(self.v.frame), int(sysid)])).standard_normal(10)
            sp, sv, sa, st = self.noise_std
            n = self._noise_cache[key] = (sp * z[0:3], sv * z[3:6], sa * z[6:9], st * z[9])
        return n

    def _sensed(self, sysid, pos, vel):
        n = self._noise(sysid)
        pos, vel = np.asarray(pos, float), np.asarray(vel, float)
        return (pos, vel) if n is None else (pos + n[0], vel + n[1])

    def _ms(self):
        return int(round(self.v.t_s * 1000.0)) & 0xFFFFFFFF

    def _vehicle_msg(self, msgid):
        v, ac = self.v, self.v.aircraft
        if msgid == MSG_HEARTBEAT:
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
            if v.mode == GUIDED:
                base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
            if v.armed:
                base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
            status = mav.MAV_STATE_CRITICAL if (v.mode == LOITER and v.failsafes) else mav.MAV_STATE_ACTIVE
            return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_GENERIC,
                                                 base, v.mode, status, 3)
        if msgid == MSG_SYS_STATUS:
            sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                       | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                       | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
            c = self.counters
            return mav.MAVLink_sys_status_message(sensors, sensors, sensors, 0, 25200, -1, -1, 0,
                                                  min(c["bad_packets"], 65535),
                                                  min(c["rejected"] + v.rejected_setpoints, 65535),
                                                  min(c["ignored"] + c["unsigned"], 65535),
                                                  min(c["handler_errors"], 65535),
                                                  min(v.failsafes, 65535), 0, 0, 0)
        if msgid == MSG_SYSTEM_TIME:
            return mav.MAVLink_system_time_message(int((self.wall_epoch_s + v.t_s) * 1e6), self._ms())
        if msgid == MSG_ATTITUDE:
            r, p, y = (float(x) for x in ac.euler_rad)
            n = self._noise(VEHICLE_SYSID)
            if n is not None:
                r, p = r + float(n[2][0]), max(-math.pi / 2, min(math.pi / 2, p + float(n[2][1])))
                y = (y + float(n[2][2]) + math.pi) % (2 * math.pi) - math.pi
            pr, qr, rr = (float(x) for x in ac.body_rates)
            return mav.MAVLink_attitude_message(self._ms(), r, p, y, pr, qr, rr)
        if msgid == MSG_LOCAL_POSITION_NED:
            return self._local(*self._sensed(VEHICLE_SYSID, ac.pos_ned, ac.vel_ned))
        if msgid == MSG_GLOBAL_POSITION_INT:
            return self._global(*self._sensed(VEHICLE_SYSID, ac.pos_ned, ac.vel_ned),
                                math.degrees(float(ac.euler_rad[2])))
        if msgid == MSG_GPS_RAW_INT:
            pos, vel = self._sensed(VEHICLE_SYSID, ac.pos_ned, ac.vel_ned)
            lat, lon, alt = v.geodetic(pos)
            vn, ve, _ = (float(x) for x in vel)
            gs = math.hypot(vn, ve)
            cog = math.degrees(math.atan2(ve, vn)) % 360.0
            return mav.MAVLink_gps_raw_int_message(int(v.t_s * 1e6), mav.GPS_FIX_TYPE_3D_FIX, _i32(lat * 1e7),
                                                   _i32(lon * 1e7), _i32(alt * 1000), 80, 120,
                                                   min(_i32(gs * 100), 65534), min(_i32(cog * 100), 35999), 14)
        if msgid == MSG_VFR_HUD:
            vn, ve, vd = (float(x) for x in ac.vel_ned)
            _, _, alt = v.geodetic(ac.pos_ned)
            hdg = int(round(math.degrees(float(ac.euler_rad[2])))) % 360
            thr = int(round(100 * min(max(float(ac.throttle), 0.0), 1.0)))
            return mav.MAVLink_vfr_hud_message(float(ac.airspeed_mps), math.hypot(vn, ve), hdg, thr, alt, -vd)
        if msgid == MSG_HOME_POSITION:
            lat, lon, alt = v.home_lat_deg, v.home_lon_deg, v.home_alt_m
            return mav.MAVLink_home_position_message(_i32(lat * 1e7), _i32(lon * 1e7), _i32(alt * 1000),
                                                     0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                     int(v.t_s * 1e6))
        if msgid == MSG_WINCH_STATUS:
            w = v.winch
            n = self._noise(VEHICLE_SYSID)
            tension = float(v.tension_N) + (0.0 if n is None else float(n[3]))
            return mav.MAVLink_winch_status_message(int(v.t_s * 1e6), float(w.length_m), float(w.rate_mps),
                                                    tension / 9.80665, float("nan"), float("nan"),
                                                    32767, int(w.status_flags))
        if msgid == MSG_ATTITUDE_TARGET:
            ap = v.autopilot
            q = Quaternion([float(ap.target_roll), float(ap.target_pitch), float(ap.target_yaw)]).q
            rates = [float(x) for x in getattr(ap, "target_rates", (0.0, 0.0, 0.0))]
            return mav.MAVLink_attitude_target_message(self._ms(), int(ap.target_type_mask) & 0xFF,
                                                       [float(x) for x in q], *rates, float(ap.target_thrust))
        if msgid == MSG_AUTOPILOT_VERSION:
            return mav.MAVLink_autopilot_version_message(CAPABILITIES, 0x00010000 | 0xFF, 0, 0, 0,
                                                         [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x746F77, [0] * 18)
        if msgid == MSG_PROTOCOL_VERSION:
            return MAVLink_protocol_version_message(200, 100, 200, bytes(8), bytes(8))
        return None

    def _payload_msg(self, msgid):
        c = self.v.cable
        if msgid in (MSG_LOCAL_POSITION_NED, MSG_GLOBAL_POSITION_INT) and getattr(self.v, "payload_gps_lost", False):
            return None     # fault injection: the tracker has no fix, so it reports no position
        if msgid == MSG_HEARTBEAT:
            return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GENERIC, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 mav.MAV_STATE_ACTIVE, 3)
        if msgid == MSG_LOCAL_POSITION_NED:
            return self._local(*self._sensed(PAYLOAD_SYSID, c.tip_pos_ned, c.tip_vel_ned))
        if msgid == MSG_GLOBAL_POSITION_INT:
            pos, vel = self._sensed(PAYLOAD_SYSID, c.tip_pos_ned, c.tip_vel_ned)
            vn, ve, _ = (float(x) for x in vel)
            return self._global(pos, vel, math.degrees(math.atan2(ve, vn)))
        return None

    def _local(self, p, vel):
        return mav.MAVLink_local_position_ned_message(self._ms(), *(float(x) for x in p), *(float(x) for x in vel))

    def _global(self, p, vel, hdg_deg):
        lat, lon, alt = self.v.geodetic(p)
        vn, ve, vd = (float(x) for x in vel)
        return mav.MAVLink_global_position_int_message(
            self._ms(), _i32(lat * 1e7), _i32(lon * 1e7), _i32(alt * 1000), _i32(-float(p[2]) * 1000),
            _i16(vn * 100), _i16(ve * 100), _i16(vd * 100), _i32(hdg_deg * 100) % 36000)

    def send_due(self) -> None:
        """Send the streams that are due at the vehicle's current sim time, and queued events."""
        t = self.v.t_s
        events, self.v.events[:] = list(self.v.events), []
        logged = set()
        mode_changed = self.v.mode != self._hb_mode
        self._hb_mode = self.v.mode
        for lk in self.links:
            if lk._delayed:
                lk.flush_delayed(t)
            if mode_changed:   # a mode change is announced at once, not at the next 1 Hz beat
                lk.next_due[VEHICLE_SYSID][MSG_HEARTBEAT] = t
                lk.next_any = t
            if t + 1e-9 < lk.next_any and not events:
                continue
            nxt = math.inf
            for sysid in (VEHICLE_SYSID, PAYLOAD_SYSID):
                due = lk.next_due[sysid]
                for msgid, iv in lk.interval[sysid].items():
                    if iv is None:
                        continue
                    d0 = due.get(msgid, 0.0)
                    if t + 1e-9 < d0:
                        nxt = min(nxt, d0)
                        continue
                    nd = d0 + iv
                    due[msgid] = nd = nd if nd > t else t + iv
                    nxt = min(nxt, nd)
                    m = self._build(msgid, sysid)
                    if m is None:
                        continue
                    lk.send(m, sysid)
                    if self.tlog is not None and (sysid, msgid) not in logged:
                        logged.add((sysid, msgid))
                        self.tlog.write(t, self._packed(m, sysid))
            lk.next_any = nxt
            for sev, text in events:
                m = mav.MAVLink_statustext_message(sev, text.encode()[:50], 0, 0)
                lk.send(m)
                if self.tlog is not None and lk is self.links[0]:
                    self.tlog.write(t, self._packed(m, VEHICLE_SYSID))
        if not self.links and self.tlog is not None:
            for sev, text in events:
                m = mav.MAVLink_statustext_message(sev, text.encode()[:50], 0, 0)
                m.pack(mav.MAVLink(None, srcSystem=VEHICLE_SYSID, srcComponent=VEHICLE_COMPID))
                self.tlog.write(t, m.get_msgbuf())

    def _packed(self, m, sysid):
        """The bytes of ``m`` as sent, or, if no link has packed it yet (delayed or dropped by fault
        injection), as packed by an unsigned scratch encoder of ``sysid``."""
        buf = getattr(m, "_msgbuf", None)
        if not buf:
            m.pack(self._scratch[sysid])
        return m.get_msgbuf()

    def close(self):
        for lk in self.links:
            lk.close()


def mode_name(custom_mode: int) -> str:
    return MODE_NAMES.get(custom_mode, str(custom_mode))
