"""One link of the vehicle: its transport, its pymavlink encoders (vehicle sysid 1, payload tracker
sysid 2), its peers, its tlog, signing, and the fault injection of the companion link.

Kinds (``device``): ``udpin:HOST:PORT`` (the companion link: the vehicle listens; a sender becomes a
peer as sim/mavlink_peers.py says), ``udpout:HOST:PORT`` (a ground station listening there: one
pinned peer; HOST must be a numeric IPv4 address, ``sim/cli.py`` resolves names) and
``tcpin:HOST:PORT`` (a TCP server, ArduPilot SITL's ``tcp:5760``: sim/mavlink_tcp.py, the same
interface: ``recv``, ``send``, ``forward``, ``peers``, ``fds``).

Receive (:meth:`Link.recv`): one datagram at a time, parsed by pymavlink on its own (a frame never
spans datagrams: bytes of a truncated frame at the end are discarded, one BAD_DATA, never glued to the
next datagram, which may come from another peer); larger than MAX_DATAGRAM: dropped unparsed.  No
per-message state is kept (pymavlink's ``mavfile.post_message`` would keep every system, message type
and parameter name it ever saw): memory does not grow with traffic.

Send (:meth:`Link.send`): a message packed once by pymavlink (signed when signing is on) and sent to
the given peers; :meth:`Link.forward`: a frame received elsewhere, its bytes unchanged (routing,
sim/mavlink_routing.py).  Fault injection (``set_faults``): seeded drops (:func:`drop_draw`) and a FIFO
latency in sim time, on everything this link sends but forwarded frames.

tlog (``tlog``, a sim/truth_log.py Tlog, or None): what went over this link, as a ground station on it
records it — every message sent (once per packing, whichever peers it went to; a message dropped or
delayed by fault injection when it was sent, as the vehicle packed it) and every frame forwarded onto
it; the endpoint adds what was received on it.  Stamps: the sim time of ``clock()``.
"""
from __future__ import annotations

import collections
import errno
import hashlib
import socket
import struct

from .mavlink_dialect import OUR_SYSIDS, PAYLOAD_COMPID, PAYLOAD_SYSID, VEHICLE_COMPID, VEHICLE_SYSID, mav
from .mavlink_peers import PeerTable

UDP_MAX = 65535
MAX_DATAGRAM = 4096              # larger datagrams are dropped unparsed (a frame is <= 280 bytes)
MAX_DELAYED = 20000              # latency queue bound (a few seconds of every stream) [messages]
BAD_SIGNATURE = "Invalid signature"   # pymavlink's BAD_DATA reason for unsigned / bad / replayed messages
_QUIET_ERRNOS = (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED, errno.ENOBUFS, errno.EHOSTUNREACH,
                 errno.ENETUNREACH, errno.EPERM, errno.EMSGSIZE)


def drop_draw(seed, frame, sysid, msgid, k) -> float:
    """The uniform [0, 1) number that decides whether the k-th send of message ``msgid`` of system
    ``sysid`` in frame ``frame`` is dropped (dropped if < the drop fraction): a hash of those numbers and
    the seed, so a drop depends neither on what else was sent nor on wall time."""
    m = 0xFFFFFFFFFFFFFFFF
    h = hashlib.blake2b(struct.pack("<QqIIq", int(seed) & m, int(frame), int(sysid) & 0xFFFFFFFF,
                                    int(msgid) & 0xFFFFFFFF, int(k)), digest_size=8).digest()
    return int.from_bytes(h, "little") / 2.0**64


def parse_device(device: str):
    """``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` / ``tcpin:HOST:PORT`` -> (kind, host, port);
    ValueError if malformed."""
    parts = device.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udpout", "tcpin") or not parts[1]:
        raise ValueError(f"expected udpin:HOST:PORT, udpout:HOST:PORT or tcpin:HOST:PORT, got {device!r}")
    return parts[0], parts[1], int(parts[2])


def open_link(name: str, device: str):
    """The link of ``device``'s kind (module docstring)."""
    if device.startswith("tcpin:"):
        from .mavlink_tcp import TcpLink
        return TcpLink(name, device)
    return Link(name, device)


class _Writer:
    """The ``file`` of the link's pymavlink encoders: ``write(buf)`` goes to the current peers."""

    def __init__(self, link):
        self.link = link
        self.dest = ()

    def write(self, buf):
        for addr in self.dest:
            self.link._transmit(buf, addr)


class Link:
    """One MAVLink link over UDP (module docstring); ``name``: "companion" or "gcs"."""

    def __init__(self, name: str, device: str):
        self.name = name
        self.device = device
        self.kind, host, port = parse_device(device)
        self._open(host, port)
        self._writer = _Writer(self)
        self.enc = {VEHICLE_SYSID: mav.MAVLink(self._writer, srcSystem=VEHICLE_SYSID, srcComponent=VEHICLE_COMPID),
                    PAYLOAD_SYSID: mav.MAVLink(self._writer, srcSystem=PAYLOAD_SYSID, srcComponent=PAYLOAD_COMPID)}
        self.parser = self.enc[VEHICLE_SYSID]     # receives (and checks signatures) for the link
        self.parser.robust_parsing = True         # bad frames come out as BAD_DATA (as mavutil sets it)
        self.peers = PeerTable()
        if self.kind == "udpout":
            self.peers.pin((host, port))
        self.tlog = None
        self.clock = lambda: 0.0                  # sim time [s] for the tlog's stamps
        self.rx_log_second, self.rx_logged = None, 0
        self.send_errors = 0
        self.sent = self.received = self.dropped = 0
        self.last_param_list_wall = -1e9
        self.signed = False
        # fault injection: drop fraction, added latency [s sim], seed, the vehicle clock () -> (t_s, frame)
        self.drop = 0.0
        self.latency_s = 0.0
        self.seed = 0
        self._now = None
        self._delayed = collections.deque()      # (due sim time [s], msg, sysid, dest), FIFO
        self._drop_k = {}                        # (sysid, msgid) -> sends in the current frame
        self._drop_frame = -1

    def _open(self, host, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.kind == "udpin":
                self.sock.bind((host, port))
            self.sock.setblocking(False)
        except OSError:
            self.sock.close()
            raise

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def fds(self) -> list:
        """The file descriptors to select on for this link's input."""
        return [self.sock.fileno()]

    def _transmit(self, buf, addr) -> None:
        try:
            self.sock.sendto(buf, addr)
        except OSError as exc:
            if exc.errno not in _QUIET_ERRNOS:
                raise
            self.send_errors += 1

    # ------------------------------------------------------------------ receive
    def recv(self):
        """(sender address, messages of its next datagram), or None when no datagram is pending."""
        try:
            data, addr = self.sock.recvfrom(UDP_MAX)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as exc:
            if exc.errno in _QUIET_ERRNOS:
                return None
            raise
        if len(data) > MAX_DATAGRAM:
            return addr, [mav.MAVLink_bad_data(bytearray(data[:64]), "oversized datagram")]
        m = self.parser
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
        return addr, msgs

    @staticmethod
    def peer_worthy(msg) -> bool:
        """Does ``msg`` (valid, not BAD_DATA) make its sender a peer?  Someone else (not our own
        ids) talking to us: untargeted, broadcast (0) or addressed to system 1 or 2."""
        return ((msg.get_srcSystem() not in OUR_SYSIDS or msg.get_srcComponent() != 1)
                and getattr(msg, "target_system", 0) in (0, *OUR_SYSIDS))

    def admit(self, addr, msg, t_s):
        """The sender's peer after ``msg`` (admitted if the message is worthy and there is room),
        or None.  ``signed``: authenticated on a signing link (an unsigned HEARTBEAT is not)."""
        p = self.peers.get(addr)
        if p is not None and (p.pinned or not self.peer_worthy(msg)):
            return p
        if self.kind != "udpin" or not self.peer_worthy(msg):
            return p
        return self.peers.heard(addr, self.signed and bool(msg.get_signed()), t_s)

    # ------------------------------------------------------------------ signing and faults
    def enable_signing(self, key: bytes, link_id: int) -> None:
        """MAVLink 2 signing on this link (both encoders), through pymavlink (towcable.signing)."""
        from towcable.signing import apply_signing
        for enc in self.enc.values():
            apply_signing(None, key, link_id, mavobj=enc)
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

    # ------------------------------------------------------------------ send
    def send(self, msg, sysid=VEHICLE_SYSID, dest=None) -> None:
        """Send ``msg`` from system ``sysid`` to the peer addresses ``dest`` (default: every peer)."""
        dest = tuple(p.addr for p in self.peers) if dest is None else tuple(dest)
        if not dest:
            return
        if self._now is not None and (self.drop > 0.0 or self.latency_s > 0.0 or self._delayed):
            t, frame = self._now()
            if self.drop > 0.0 and self._dropped(frame, sysid, msg.id):
                self.dropped += 1
                self._log_packed(msg, sysid)
                enc = self.enc[sysid]
                enc.seq = (enc.seq + 1) % 256        # a lost message used its sequence number
                return
            if self.latency_s > 0.0 or self._delayed:
                if len(self._delayed) >= MAX_DELAYED:
                    self.dropped += 1
                    return
                self._log_packed(msg, sysid)
                self._delayed.append((t + self.latency_s, msg, sysid, dest))
                return
        self._emit(msg, sysid, dest)
        if self.tlog is not None:
            self.tlog.write(self.clock(), msg.get_msgbuf())

    def forward(self, buf: bytes, dest) -> None:
        """Send the frame ``buf`` (received elsewhere, bytes unchanged) to the peer addresses ``dest``."""
        for addr in dest:
            self._transmit(buf, addr)
        self.sent += 1
        if self.tlog is not None:
            self.tlog.write(self.clock(), buf)

    def _log_packed(self, msg, sysid) -> None:
        """Into the tlog, ``msg`` as this link's encoder packs it now (not sent yet, or never)."""
        if self.tlog is not None:
            self.tlog.write(self.clock(), msg.pack(self.enc[sysid]))

    def _emit(self, msg, sysid, dest) -> None:
        self._writer.dest = dest
        try:
            self.enc[sysid].send(msg)
        finally:
            self._writer.dest = ()
        self.sent += 1

    def flush_delayed(self, t_s) -> None:
        """Send the delayed messages that are due at sim time ``t_s`` [s]."""
        q = self._delayed
        while q and q[0][0] <= t_s + 1e-9:
            _, msg, sysid, dest = q.popleft()
            self._emit(msg, sysid, dest)

    def drop_delayed(self) -> None:
        """Forget the messages held back by the latency injection (counted as dropped)."""
        self.dropped += len(self._delayed)
        self._delayed.clear()

    def close(self):
        try:
            self.sock.close()
        except OSError:
            pass
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None
