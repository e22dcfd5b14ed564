"""The mission protocol of the vehicle (MAVLink's mission microservice), over the missions of
sim/mavlink_mission_store.py; docs/protocol.md "Mission".  Both systems serve it: system 1 (the
aircraft path and the target) and system 2 (the payload tracker: the tip's planned path).

Download (a ground station): MISSION_REQUEST_LIST(type) -> MISSION_COUNT n; MISSION_REQUEST_INT(seq)
-> MISSION_ITEM_INT, MISSION_REQUEST(seq) -> MISSION_ITEM (float); a seq out of range -> MISSION_ACK
INVALID_SEQUENCE.  Each requester downloads the snapshot taken at its MISSION_REQUEST_LIST, so a
mission replaced meanwhile never mixes two missions in one download (SNAPSHOTS kept, least recently
used dropped first).  Fence and rally: always 0 items.

Upload (the companion; any sender may): MISSION_COUNT n (MISSION type) -> the vehicle requests every
item with MISSION_REQUEST_INT(seq) from the uploader, in order, re-requesting after REQUEST_GAP_S of
wall time without it, up to REQUEST_TRIES times (then MISSION_ACK OPERATION_CANCELLED); each item is
checked (``check_item``: a bad one ends the upload with its MAV_MISSION_RESULT, the old mission
stays); after the last, MISSION_ACK ACCEPTED and the new mission replaces the old one at once
(MISSION_CURRENT to everyone).  One upload per system at a time: a MISSION_COUNT from another sender
meanwhile is DENIED; from the same sender it restarts the upload.  n = 0 or MISSION_CLEAR_ALL: the
mission is cleared (ACCEPTED).  n > MAX_ITEMS: NO_SPACE; fence or rally items: UNSUPPORTED.
Every answer goes to the requester only.
"""
from __future__ import annotations

import collections
import time

from .mavlink_commands import target
from .mavlink_dialect import VEHICLE_SYSID, mav
from .mavlink_mission_store import MAX_ITEMS, Item, Progress, check_item

SNAPSHOTS = 16           # downloads in progress remembered (requesters)
REQUEST_GAP_S = 0.5      # upload: wall time before an item is requested again [s]
REQUEST_TRIES = 6        # ... and how often, then the upload is cancelled
MISSION = 0              # MAV_MISSION_TYPE_MISSION


class _Upload:
    __slots__ = ("rx", "count", "items", "asked_wall", "tries")

    def __init__(self, rx, count):
        self.rx, self.count, self.items = rx, int(count), []
        self.asked_wall, self.tries = -1e9, 0

    def sender(self):
        return _who(self.rx)


class MissionService:
    """The missions of both systems, the downloads' snapshots and the uploads in progress.
    ``home``: () -> (lat, lon, alt MSL) of the local origin; ``position``: () -> aircraft NED [m]."""

    def __init__(self, home, position):
        self.home, self.position = home, position
        self.missions = {}                          # sysid -> tuple of Items (MISSION type)
        self.progress = Progress()
        self.changed = False                        # system 1's mission or progress changed: MISSION_CURRENT now
        self._snap = collections.OrderedDict()      # (link, addr, sys, comp, our sysid) -> items
        self._uploads = {}                          # our sysid -> _Upload

    def items(self, sysid):
        return self.missions.get(sysid, ())

    def install(self, sysid, items):
        self.missions[sysid] = tuple(items)
        if sysid == VEHICLE_SYSID:
            self.progress = Progress(items, self.home(), self.position())
            self.changed = True

    def snapshot(self, key, items):
        self._snap[key] = items
        self._snap.move_to_end(key)
        while len(self._snap) > SNAPSHOTS:
            self._snap.popitem(last=False)

    def tick(self, ep, wall):
        """Uploads waiting for an item: ask again, or cancel after REQUEST_TRIES."""
        for sysid, up in list(self._uploads.items()):
            if wall - up.asked_wall < REQUEST_GAP_S:
                continue
            if up.tries >= REQUEST_TRIES:
                del self._uploads[sysid]
                _ack(ep, up.rx, mav.MAV_MISSION_OPERATION_CANCELLED, sysid)
                continue
            _request(ep, up, sysid, wall)


def _who(rx):
    m = rx.msg
    return (id(rx.link), rx.addr, m.get_srcSystem(), m.get_srcComponent())


def _ack(ep, rx, result, sysid, mission_type=MISSION):
    m = rx.msg
    ep.reply(rx, mav.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(), result, mission_type),
             sysid)


def _request(ep, up, sysid, wall):
    m = up.rx.msg
    up.asked_wall, up.tries = wall, up.tries + 1
    ep.reply(up.rx, mav.MAVLink_mission_request_int_message(m.get_srcSystem(), m.get_srcComponent(),
                                                            len(up.items), MISSION), sysid)


# ---------------------------------------------------------------------------------- download
def on_mission_request_list(ep, rx):
    who = target(rx.msg)
    if who is None:
        return
    mtype = getattr(rx.msg, "mission_type", MISSION)
    items = ep.mission.items(who) if mtype == MISSION else ()
    ep.mission.snapshot(_who(rx) + (who, mtype), items)
    m = rx.msg
    ep.reply(rx, mav.MAVLink_mission_count_message(m.get_srcSystem(), m.get_srcComponent(), len(items), mtype), who)


def on_mission_request(ep, rx):
    who = target(rx.msg)
    if who is None:
        return
    m = rx.msg
    mtype = getattr(m, "mission_type", MISSION)
    items = ep.mission._snap.get(_who(rx) + (who, mtype))
    if items is None:
        items = ep.mission.items(who) if mtype == MISSION else ()
    seq = int(m.seq)
    if not 0 <= seq < len(items):
        ep.counters["rejected"] += 1
        _ack(ep, rx, mav.MAV_MISSION_INVALID_SEQUENCE, who, mtype)
        return
    current = who == VEHICLE_SYSID and seq == ep.mission.progress.current
    build = Item.int_msg if m.get_type() == "MISSION_REQUEST_INT" else Item.float_msg
    ep.reply(rx, build(items[seq], (m.get_srcSystem(), m.get_srcComponent()), seq, mtype, current), who)


def on_mission_ack(ep, rx):
    """A downloader's final MISSION_ACK: its snapshot is no longer needed."""
    who = target(rx.msg)
    if who is not None:
        ep.mission._snap.pop(_who(rx) + (who, getattr(rx.msg, "mission_type", MISSION)), None)


# ---------------------------------------------------------------------------------- upload
def on_mission_count(ep, rx):
    who = target(rx.msg)
    if who is None:
        return
    m = rx.msg
    mtype, n = getattr(m, "mission_type", MISSION), int(m.count)
    svc = ep.mission
    up = svc._uploads.get(who)
    busy = up is not None and up.sender() != _who(rx)
    if n == 0 and not busy:
        if mtype == MISSION:
            svc.install(who, ())
        _ack(ep, rx, mav.MAV_MISSION_ACCEPTED, who, mtype)
        return
    if mtype != MISSION or n > MAX_ITEMS or busy or n < 0:
        result = (mav.MAV_MISSION_UNSUPPORTED if mtype != MISSION else mav.MAV_MISSION_DENIED if busy
                  else mav.MAV_MISSION_NO_SPACE)
        ep.counters["rejected"] += 1
        _ack(ep, rx, result, who, mtype)
        return
    up = svc._uploads[who] = _Upload(rx, n)
    _request(ep, up, who, time.monotonic())


def on_mission_item(ep, rx):
    """MISSION_ITEM_INT / MISSION_ITEM of the upload in progress (from its sender, the seq asked)."""
    who = target(rx.msg)
    svc = ep.mission
    up = svc._uploads.get(who) if who is not None else None
    if up is None or up.sender() != _who(rx) or getattr(rx.msg, "mission_type", MISSION) != MISSION:
        return
    if int(rx.msg.seq) != len(up.items):
        return                                      # a repeat or one ahead: the next request follows
    item = Item.from_msg(rx.msg)
    result = check_item(item)
    if result != mav.MAV_MISSION_ACCEPTED:
        del svc._uploads[who]
        ep.counters["rejected"] += 1
        _ack(ep, rx, result, who)
        return
    up.items.append(item)
    up.rx, up.tries = rx, 0
    if len(up.items) < up.count:
        _request(ep, up, who, time.monotonic())
        return
    del svc._uploads[who]
    svc.install(who, up.items)
    _ack(ep, rx, mav.MAV_MISSION_ACCEPTED, who)


def on_mission_clear_all(ep, rx):
    who = target(rx.msg)
    if who is not None:
        if getattr(rx.msg, "mission_type", MISSION) in (MISSION, mav.MAV_MISSION_TYPE_ALL):
            ep.mission.install(who, ())
        _ack(ep, rx, mav.MAV_MISSION_ACCEPTED, who, getattr(rx.msg, "mission_type", MISSION))


HANDLERS = {
    "MISSION_REQUEST_LIST": on_mission_request_list,
    "MISSION_REQUEST": on_mission_request,
    "MISSION_REQUEST_INT": on_mission_request,
    "MISSION_ACK": on_mission_ack,
    "MISSION_COUNT": on_mission_count,
    "MISSION_ITEM_INT": on_mission_item,
    "MISSION_ITEM": on_mission_item,
    "MISSION_CLEAR_ALL": on_mission_clear_all,
}
