"""The mission protocol of the vehicle: today an empty mission of every type (mission, fence, rally),
so ground stations finish their connect handshake.

MISSION_REQUEST_LIST -> MISSION_COUNT 0; MISSION_COUNT 0 / MISSION_CLEAR_ALL -> MISSION_ACK ACCEPTED;
an upload of n > 0 items -> MISSION_ACK UNSUPPORTED; MISSION_REQUEST(_INT) -> MISSION_ACK
INVALID_SEQUENCE.  Every answer goes to the requester.  Issue 14's mission served to the GCS (the
target and the planned path as MISSION_ITEM_INT) replaces these handlers: a mission store here, its
count in MISSION_REQUEST_LIST, its items in MISSION_REQUEST_INT, MISSION_CURRENT as a stream.
"""
from __future__ import annotations

from .mavlink_commands import target
from .mavlink_dialect import VEHICLE_SYSID, mav


def _ack(ep, rx, result):
    msg = rx.msg
    ep.reply(rx, mav.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                                 getattr(msg, "mission_type", 0)))


def on_mission_request_list(ep, rx):
    msg = rx.msg
    if target(msg) == VEHICLE_SYSID:
        ep.reply(rx, mav.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                       getattr(msg, "mission_type", 0)))


def on_mission_count(ep, rx):
    if target(rx.msg) == VEHICLE_SYSID:
        _ack(ep, rx, mav.MAV_MISSION_ACCEPTED if rx.msg.count == 0 else mav.MAV_MISSION_UNSUPPORTED)


def on_mission_clear_all(ep, rx):
    if target(rx.msg) == VEHICLE_SYSID:
        _ack(ep, rx, mav.MAV_MISSION_ACCEPTED)


def on_mission_request(ep, rx):
    if target(rx.msg) == VEHICLE_SYSID:
        _ack(ep, rx, mav.MAV_MISSION_INVALID_SEQUENCE)


HANDLERS = {
    "MISSION_REQUEST_LIST": on_mission_request_list,
    "MISSION_COUNT": on_mission_count,
    "MISSION_CLEAR_ALL": on_mission_clear_all,
    "MISSION_REQUEST": on_mission_request,
    "MISSION_REQUEST_INT": on_mission_request,
}
