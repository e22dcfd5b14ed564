"""MAVLink routing on the vehicle: what a peer sends that is meant for someone else is forwarded to
the peers it is meant for, as an autopilot's router does (the MAVLink routing rules; ArduPilot's
MAVLink_routing).  So the companion (system 1, component 191) is seen by every ground station —
its HEARTBEAT, STATUSTEXTs, NAMED_VALUE_FLOATs — and a ground station's broadcasts reach it.

Routes: the (system, component) of each valid message received is remembered with the peer it came
from (link, address), at most ROUTES of them (the least recently heard dropped first).

What is forwarded, the received frame's bytes unchanged (sequence number and signature too), never
back to its sender, only from an admitted peer, and on a signing link only when it was signed and
authenticated (an unsigned HEARTBEAT is accepted there but not relayed):
    no target field, or target_system 0 (a broadcast)   -> every other peer of every link;
    target (1, 0): everyone in system 1                  -> handled here, and to the peers of system 1's
                                                            other components (the companion);
    target (1, c), c not 1 (the companion)               -> the peer of (1, c);
    target (1, 1), (2, 0) or (2, 35): the vehicle's own  -> not forwarded;
    target (s, c), another system                        -> the peer of (s, c), or with c = 0 (or c
                                                            unknown) every peer that system was seen on.
A forwarded frame is not subject to the companion link's fault injection; it is recorded in the
tlog of the link it goes out on (sim/mavlink_link.py).
"""
from __future__ import annotations

import collections

from .mavlink_dialect import OUR_SYSIDS, PAYLOAD_COMPID, PAYLOAD_SYSID, VEHICLE_COMPID, VEHICLE_SYSID

ROUTES = 64


class Router:
    """The routes and the forwarding rule (module docstring) over the endpoint's ``links``."""

    def __init__(self, links):
        self.links = links
        self.routes = collections.OrderedDict()      # (sysid, compid) -> (link, addr)
        self.forwarded = 0

    def learn(self, rx) -> None:
        m = rx.msg
        key = (m.get_srcSystem(), m.get_srcComponent())
        if key[0] in OUR_SYSIDS and key[1] in (VEHICLE_COMPID, PAYLOAD_COMPID):
            return
        self.routes[key] = (rx.link, rx.addr)
        self.routes.move_to_end(key)
        while len(self.routes) > ROUTES:
            self.routes.popitem(last=False)

    def route(self, rx) -> None:
        """Forward ``rx`` (an admitted peer's valid message) where it is meant to go."""
        if rx.peer is None or (rx.link.signed and not rx.msg.get_signed()):
            return
        self.learn(rx)
        dests = self._destinations(rx.msg)
        if dests is None:
            return
        buf = bytes(rx.msg.get_msgbuf())
        for lk in self.links:
            addrs = [p.addr for p in lk.peers if (lk is not rx.link or p.addr != rx.addr)
                     and (dests == "all" or (lk, p.addr) in dests)]
            if addrs:
                lk.forward(buf, addrs)
                self.forwarded += 1

    def _destinations(self, m):
        """"all", a set of (link, addr), or None (not forwarded)."""
        ts = getattr(m, "target_system", None)
        if ts is None or ts == 0:
            return "all"
        tc = getattr(m, "target_component", 0)
        if ts == VEHICLE_SYSID and tc == VEHICLE_COMPID or ts == PAYLOAD_SYSID and tc in (0, PAYLOAD_COMPID):
            return None
        if tc != 0 and (ts, tc) in self.routes:
            return {self.routes[(ts, tc)]}
        if ts == VEHICLE_SYSID and tc != 0:
            return None                               # a component of ours nobody has heard of
        return {r for (s, c), r in self.routes.items() if s == ts} or None
