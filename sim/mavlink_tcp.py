"""A TCP server link of the vehicle (``--out tcp:HOST:PORT``, as ArduPilot SITL serves ``tcp:5760``):
ground stations connect (MAVProxy ``--master=tcp:127.0.0.1:5760``, QGroundControl's TCP link) and each
connected client is a pinned peer of the link while it is connected (sim/mavlink_link.py has the link
interface; this class changes only the transport).

* At most MAX_CLIENTS at once: a client beyond them is accepted and closed at once.
* Receive: each client's byte stream is parsed by its own pymavlink parser (a TCP stream carries
  frames across reads), signing checked as on every link; a client that closes or errs is dropped.
  Clients are read in turn, one read each per call, so one client cannot starve the others.
* Send: non-blocking; what the kernel does not take at once waits in the client's buffer, flushed at
  the next send or read; a client whose buffer exceeds MAX_PENDING (a ground station that stopped
  reading) is dropped, so the vehicle never blocks on a slow client and its memory stays bounded.
"""
from __future__ import annotations

import errno
import socket

from .mavlink_dialect import VEHICLE_COMPID, VEHICLE_SYSID, mav
from .mavlink_link import Link

MAX_CLIENTS = 8
MAX_PENDING = 1 << 20       # bytes waiting for a client that does not read [B]
READ_SIZE = 65536


class _Client:
    __slots__ = ("sock", "parser", "pending")

    def __init__(self, sock, parser):
        self.sock, self.parser, self.pending = sock, parser, bytearray()


class TcpLink(Link):
    """``tcpin:HOST:PORT`` (module docstring).  ``port`` is the listening port (0 picks a free one)."""

    def _open(self, host, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind((host, port))
            self.sock.listen(MAX_CLIENTS)
            self.sock.setblocking(False)
        except OSError:
            self.sock.close()
            raise
        self.clients = {}
        self._signing = None
        self.refused_clients = 0

    def fds(self) -> list:
        return [self.sock.fileno()] + [c.sock.fileno() for c in self.clients.values()]

    def enable_signing(self, key: bytes, link_id: int) -> None:
        super().enable_signing(key, link_id)
        self._signing = (key, link_id)
        for c in self.clients.values():
            self._sign_parser(c.parser)

    def _sign_parser(self, parser):
        from towcable.signing import apply_signing
        if self._signing is not None:
            apply_signing(None, self._signing[0], self._signing[1], mavobj=parser)

    # ------------------------------------------------------------------ connections
    def _accept(self):
        while True:
            try:
                sock, addr = self.sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if len(self.clients) >= MAX_CLIENTS:
                self.refused_clients += 1
                sock.close()
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            parser = mav.MAVLink(None, srcSystem=VEHICLE_SYSID, srcComponent=VEHICLE_COMPID)
            parser.robust_parsing = True
            self._sign_parser(parser)
            self.clients[addr] = _Client(sock, parser)
            self.peers.pin(addr, self._now()[0] if self._now is not None else self.clock())

    def _drop(self, addr):
        c = self.clients.pop(addr, None)
        if c is not None:
            try:
                c.sock.close()
            except OSError:
                pass
        self.peers.remove(addr)

    # ------------------------------------------------------------------ receive / send
    def recv(self):
        """(client address, messages of its next read), or None when no client has input."""
        self._accept()
        for addr in list(self.clients):
            c = self.clients.get(addr)
            if c is None:
                continue
            try:
                data = c.sock.recv(READ_SIZE)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                self._drop(addr)
                continue
            if not data:
                self._drop(addr)
                continue
            self.clients[addr] = self.clients.pop(addr)       # to the end: the others are read first next time
            self._flush(addr, c)
            try:
                msgs = c.parser.parse_buffer(data) or []
            except Exception:   # noqa: BLE001 — pymavlink raised on a hostile frame
                msgs = [mav.MAVLink_bad_data(bytearray(data[:64]), "parser error")]
            return addr, msgs
        return None

    def _transmit(self, buf, addr) -> None:
        c = self.clients.get(addr)
        if c is None:
            return
        c.pending += buf
        self._flush(addr, c)

    def _flush(self, addr, c):
        while c.pending:
            try:
                n = c.sock.send(c.pending)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                    break
                self._drop(addr)
                return
            del c.pending[:n]
        if len(c.pending) > MAX_PENDING:
            self.send_errors += 1
            self._drop(addr)

    def close(self):
        for addr in list(self.clients):
            self._drop(addr)
        super().close()
