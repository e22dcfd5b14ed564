"""The MAVLink parameter protocol of the vehicle, on the table of sim/params_table.py.

* PARAM_REQUEST_LIST: every PARAM_VALUE (REAL32) to the requester; served at most every
  PARAM_LIST_MIN_GAP_S of wall time per link (a flood of list requests cannot amplify).
* PARAM_REQUEST_READ by name or index: the PARAM_VALUE to the requester; an unknown one: PARAM_ERROR
  (MAV_PARAM_ERROR_DOES_NOT_EXIST).
* PARAM_SET: checked against the parameter's documented range and meaning (``ParamsTable.set``);
  accepted: applied, the new PARAM_VALUE to every peer of every link.  Refused: a PARAM_ERROR to the
  requester (VALUE_OUT_OF_RANGE / READ_ONLY / DOES_NOT_EXIST), then — as ArduPilot answers — the
  unchanged PARAM_VALUE to every peer (clients that do not know PARAM_ERROR see the old value come
  back), and a STATUSTEXT saying why (rate-limited).  An unknown name gets the PARAM_ERROR only.
"""
from __future__ import annotations

import functools
import time

from .mavlink_commands import target
from .mavlink_dialect import VEHICLE_SYSID, mav, text_field

PARAM_LIST_MIN_GAP_S = 0.25      # per link: PARAM_REQUEST_LIST served at most this often [s wall]


def param_value(params, i):
    p = params.by_index(i)
    return mav.MAVLink_param_value_message(p.name.encode(), float(p.get()), mav.MAV_PARAM_TYPE_REAL32, len(params), i)


def param_error(msg, name, index, error):
    return mav.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(), name.encode()[:16],
                                           int(index), int(error))


def _refuse(ep, rx, name, index, error):
    """Count the request as rejected and answer its sender with PARAM_ERROR ``error`` (MAV_PARAM_ERROR_*)."""
    ep.counters["rejected"] += 1
    ep.reply(rx, param_error(rx.msg, name, index, error))


def _to_vehicle(handler):
    """``handler`` for the requests addressed to the vehicle; the others (the payload's, another
    system's) are not a parameter request of ours and are dropped."""
    @functools.wraps(handler)
    def addressed(ep, rx):
        if target(rx.msg) == VEHICLE_SYSID:
            handler(ep, rx)
    return addressed


@_to_vehicle
def on_param_request_list(ep, rx):
    now = time.monotonic()
    if now - rx.link.last_param_list_wall < PARAM_LIST_MIN_GAP_S:
        ep.counters["ignored"] += 1     # a flood of list requests must not amplify
        return
    rx.link.last_param_list_wall = now
    for i in range(len(ep.params)):
        ep.reply(rx, param_value(ep.params, i))


@_to_vehicle
def on_param_request_read(ep, rx):
    msg = rx.msg
    i = int(msg.param_index)
    name = text_field(msg.param_id)
    if i < 0:
        i = ep.params.index(name) if ep.params.by_name(name) is not None else -1
    if ep.params.by_index(i) is None:
        _refuse(ep, rx, name, msg.param_index, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST)
        return
    ep.reply(rx, param_value(ep.params, i))


@_to_vehicle
def on_param_set(ep, rx):
    msg = rx.msg
    name = text_field(msg.param_id)
    error, why = ep.params.set_checked(name, msg.param_value)
    if error == mav.MAV_PARAM_ERROR_DOES_NOT_EXIST:
        _refuse(ep, rx, name, -1, error)
        return
    if error:
        _refuse(ep, rx, name, ep.params.index(name), error)
        ep.refusal(f"PARAM_SET refused: {why}")
    ep.broadcast(param_value(ep.params, ep.params.index(name)))   # the new (or unchanged) value


HANDLERS = {
    "PARAM_REQUEST_LIST": on_param_request_list,
    "PARAM_REQUEST_READ": on_param_request_read,
    "PARAM_SET": on_param_set,
}
