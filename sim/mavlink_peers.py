"""The peers of a link: who the vehicle streams to, in a small table a flood cannot fill.

A peer is a UDP address that has sent the vehicle a valid message meant for it (sim/mavlink_link.py
decides which messages count).  Each peer has its own streams (sim/mavlink_streams.py).

State of a :class:`Peer`: ``addr`` (host, port); ``signed`` (it has sent an authenticated, signed
message: with signing on only a key holder can be signed); ``first_wall_s`` / ``last_wall_s`` (wall
instants, time.monotonic, of its first and newest valid message) [s]; ``count`` (valid messages);
``streams``.  ``pinned``: the fixed destination of an ``--out`` link (or a
client connected to a TCP link, while it is connected), never evicted.

The table holds at most ``capacity`` peers.  A peer silent for ``idle_s`` of wall time is dropped.
When the table is full, a newcomer takes the place of the weakest peer, ranked (weakest first):
unsigned before signed; on probation (fewer than 2 messages, or all of them within ``establish_s``)
or silent for ``stale_s`` before established; then the least recently heard.  A signed newcomer
always gets in (it evicts the weakest, signed or not); an unsigned newcomer only evicts an unsigned
peer that is on probation or stale.  So one-shot datagrams from fresh source ports (a spoofed-port
flood) only ever displace each other, a key holder is never locked out, and an established peer
keeps its place against newcomers.  Without signing the vehicle cannot tell a patient attacker from a
ground station: unsigned peers that keep talking keep their places.
"""
from __future__ import annotations

import time

from .mavlink_streams import Streams

MAX_PEERS = 16          # per link
PEER_IDLE_S = 30.0      # a peer silent this long [s wall] is dropped
PEER_STALE_S = 3.0      # ... this long, it may be displaced by a newcomer (3 missed heartbeats)
ESTABLISH_S = 1.0       # a peer is established after 2 messages at least this far apart [s wall]


class Peer:
    __slots__ = ("addr", "signed", "first_wall_s", "last_wall_s", "count", "streams", "pinned")

    def __init__(self, addr, signed, wall_s, t_s, pinned=False):
        self.addr = addr
        self.signed = bool(signed)
        self.first_wall_s = self.last_wall_s = wall_s
        self.count = 1
        self.streams = Streams(t_s, wall_s, after=not pinned)   # admitted after this frame was sent
        self.pinned = pinned

    def heard(self, signed, wall_s) -> None:
        self.signed = self.signed or bool(signed)
        self.last_wall_s = wall_s
        self.count += 1

    def established(self, wall_s) -> bool:
        return (self.count >= 2 and self.last_wall_s - self.first_wall_s >= ESTABLISH_S
                and wall_s - self.last_wall_s < PEER_STALE_S)

    def rank(self, wall_s):
        """Sort key, weakest first."""
        return (self.pinned, self.signed, self.established(wall_s), self.last_wall_s)


class PeerTable:
    """The peers of one link (module docstring); ``clock``: wall clock [s] (time.monotonic)."""

    def __init__(self, capacity=MAX_PEERS, idle_s=PEER_IDLE_S, clock=time.monotonic):
        self.capacity = int(capacity)
        self.idle_s = float(idle_s)
        self._clock = clock
        self._peers: dict = {}
        self.refused = 0        # newcomers turned away (table full of stronger peers)
        self.evicted = 0

    def __len__(self):
        return len(self._peers)

    def __iter__(self):
        return iter(list(self._peers.values()))

    def get(self, addr):
        return self._peers.get(addr)

    def pin(self, addr, t_s=0.0) -> Peer:
        """The fixed destination of an ``--out`` link."""
        p = self._peers[addr] = Peer(addr, False, self._clock(), t_s, pinned=True)
        return p

    def remove(self, addr) -> None:
        """A pinned peer that went away (a TCP client that disconnected)."""
        self._peers.pop(addr, None)

    def heard(self, addr, signed: bool, t_s: float):
        """A valid message from ``addr`` (``signed``: authenticated) at sim time ``t_s``: the peer
        (admitted now if new), or None if the table has no place for it."""
        now = self._clock()
        p = self._peers.get(addr)
        if p is not None:
            p.heard(signed, now)
            return p
        self.expire(now)
        if len(self._peers) >= self.capacity and not self._make_room(signed, now):
            self.refused += 1
            return None
        p = self._peers[addr] = Peer(addr, signed, now, t_s)
        return p

    def _make_room(self, signed, now) -> bool:
        victim = min(self._peers.values(), key=lambda q: q.rank(now))
        if victim.pinned:
            return False
        if not signed and (victim.signed or victim.established(now)):
            return False
        del self._peers[victim.addr]
        self.evicted += 1
        return True

    def expire(self, now=None) -> None:
        """Drop the peers silent for ``idle_s`` (never a pinned one)."""
        now = self._clock() if now is None else now
        for a in [a for a, p in self._peers.items() if not p.pinned and now - p.last_wall_s > self.idle_s]:
            del self._peers[a]
