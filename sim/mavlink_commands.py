"""What the vehicle does with the messages it receives: handlers in two tables.

``HANDLERS``: message type -> ``handler(ep, rx)`` (``ep``: the :class:`sim.mavlink_endpoint.
MavlinkEndpoint`; ``rx``: the :class:`sim.mavlink_endpoint.Rx` — message, link, sender address, peer).
``COMMANDS``: MAV_CMD -> ``(handler(ep, rx, who, p) -> (MAV_RESULT, [replies]), systems)`` for
COMMAND_LONG / COMMAND_INT, ``who`` the system addressed (1 vehicle, 2 payload tracker), ``p`` the
params 1-4.  Every command is answered with a COMMAND_ACK to its sender.  The parameter and mission
protocols are in sim/mavlink_params.py and sim/mavlink_mission.py; their handlers join ``HANDLERS``
in the endpoint.  MAV_CMD_DO_SET_STANDARD_MODE and AVAILABLE_MODES are sim/mavlink_modes.py's.

Refusals are counted (SYS_STATUS.errors_count1) and explained by a rate-limited STATUSTEXT where a
user may have meant it (docs/protocol.md).  Stream changes (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM)
change the requesting peer's streams only.
"""
from __future__ import annotations

import math

from pymavlink.quaternion import Quaternion

from towcable.modes import GUIDED, LOITER

from .mavlink_dialect import (MSG_AUTOPILOT_VERSION, MSG_AVAILABLE_MODES, MSG_HOME_POSITION, MSG_PROTOCOL_VERSION, PAYLOAD_COMPID,
                              PAYLOAD_SYSID, VEHICLE_COMPID, VEHICLE_SYSID, finite, mav)
from .mavlink_modes import available_modes, cmd_do_set_standard_mode
from .mavlink_status import prearm_failure
from .mavlink_streams import DATA_STREAMS, streamed
from .params_table import WINCH_LENGTH_RANGE_M, WINCH_RATE_RANGE_MPS

A, D, U, F = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED, mav.MAV_RESULT_UNSUPPORTED, mav.MAV_RESULT_FAILED
T = mav.MAV_RESULT_TEMPORARILY_REJECTED
MAX_STAMP_LEAD_S = 1.0           # lockstep: largest lead of a setpoint stamp over the vehicle clock [s]
BOTH, VEHICLE = (VEHICLE_SYSID, PAYLOAD_SYSID), (VEHICLE_SYSID,)


def target(msg):
    """Which of our systems a targeted message is for: 1, 2 or None (someone else)."""
    ts = getattr(msg, "target_system", 0)
    tc = getattr(msg, "target_component", 0)
    if ts in (0, VEHICLE_SYSID) and tc in (0, VEHICLE_COMPID):
        return VEHICLE_SYSID
    if ts == PAYLOAD_SYSID and tc in (0, PAYLOAD_COMPID):
        return PAYLOAD_SYSID
    return None


# ---------------------------------------------------------------------------------- messages
def on_set_attitude_target(ep, rx):
    msg, v = rx.msg, ep.v
    if target(msg) != VEHICLE_SYSID or msg.target_system == 0:
        ep.counters["ignored"] += 1
        return
    mask = int(msg.type_mask)
    roll = pitch = yaw = 0.0
    if not mask & 0x80:
        q = list(msg.q)
        nq = math.sqrt(sum(x * x for x in q)) if finite(*q) else math.nan
        if not 0.5 < nq < 1.5:           # non-finite or degenerate quaternion
            ep.counters["rejected"] += 1
            v.rejected_setpoints += 1
            return
        roll, pitch, yaw = Quaternion([x / nq for x in q]).euler
    if not v.setpoint(float(roll), float(pitch), float(yaw), float(msg.thrust), mask, msg.time_boot_ms / 1000.0):
        ep.counters["rejected"] += 1
        return
    ep.counters["setpoints"] += 1
    if ep.gate is not None:
        # a setpoint for a future tick opens the gate to that tick + one period, but no stamp
        # (bogus or hostile) can open it more than MAX_STAMP_LEAD_S past the vehicle's clock
        ep.gate.setpoint(min(msg.time_boot_ms / 1000.0, v.t_s + MAX_STAMP_LEAD_S))


def on_set_mode(ep, rx):
    msg = rx.msg
    if msg.target_system != VEHICLE_SYSID:
        ep.counters["ignored"] += 1
        return
    ok = bool(msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and ep.v.set_mode(int(msg.custom_mode))
    if not ok:
        ep.counters["rejected"] += 1
    else:
        ep.status.intended_mode = int(msg.custom_mode)
    # ArduPilot answers SET_MODE with a COMMAND_ACK carrying the message id
    ep.reply(rx, mav.MAVLink_command_ack_message(mav.MAVLINK_MSG_ID_SET_MODE, A if ok else D, 0, 0,
                                                 msg.get_srcSystem(), msg.get_srcComponent()))


def on_command(ep, rx):
    """COMMAND_LONG / COMMAND_INT: the ``COMMANDS`` entry, a COMMAND_ACK, then its replies."""
    msg = rx.msg
    who = target(msg)
    if who is None:
        ep.counters["ignored"] += 1
        return
    ep.counters["commands"] += 1
    cmd = int(msg.command)
    handler, systems = COMMANDS.get(cmd, (None, ()))
    result, replies = handler(ep, rx, who, [msg.param1, msg.param2, msg.param3, msg.param4]) \
        if who in systems else (U, [])
    ep.reply(rx, mav.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()), who)
    if result != A:
        ep.counters["rejected"] += 1
    for m in replies:
        ep.reply(rx, m, who)
        ep.log(m, who)


def on_timesync(ep, rx):
    """TIMESYNC request (tc1 = 0): answered to its sender with tc1 = the vehicle's sim time [ns] and
    ts1 echoed (the requester's stamp); anything else (an answer, a malformed stamp) is ignored."""
    msg = rx.msg
    if msg.tc1 != 0 or not finite(msg.ts1):
        return
    ep.reply(rx, mav.MAVLink_timesync_message(int(round(ep.v.t_s * 1e9)), int(msg.ts1)))


def on_request_data_stream(ep, rx):
    msg = rx.msg
    if target(msg) != VEHICLE_SYSID or rx.peer is None:
        return
    ids = DATA_STREAMS.get(int(msg.req_stream_id))
    if ids is None:
        return
    rate = msg.req_message_rate
    for mid in ids:
        iv = None if (msg.start_stop == 0 or rate == 0) else 1.0 / rate
        rx.peer.streams.set_interval(VEHICLE_SYSID, mid, iv, ep.v.t_s)


# ---------------------------------------------------------------------------------- commands
def cmd_set_message_interval(ep, rx, who, p):
    """p1 message id, p2 interval [us of sim time]: > 0 set (>= one frame), 0 default, -1 off; the
    requesting peer's stream only."""
    if not finite(p[0], p[1]):
        return D, []
    msgid, us = int(p[0]), p[1]
    if not streamed(who, msgid):
        return U, []
    if rx.peer is None:                  # a sender the link has no place for has no streams
        return D, []
    st, t = rx.peer.streams, ep.v.t_s
    if us < 0:
        st.set_interval(who, msgid, None, t)
    elif us == 0:
        st.reset_interval(who, msgid, t)
    else:
        st.set_interval(who, msgid, max(us * 1e-6, ep.v.dt_s), t)
    return A, []


def cmd_request_message(ep, rx, who, p):
    if not finite(p[0]):
        return D, []
    msgid = int(p[0])
    if msgid == MSG_AVAILABLE_MODES and who == VEHICLE_SYSID:
        modes = available_modes(int(p[1]) if finite(p[1]) else -1)
        return (A, modes) if modes else (F, [])
    m = ep.telemetry.build(msgid, who)
    if m is not None:
        return A, [m]
    return (F if streamed(who, msgid) else U), []


def _one_off(msgid):
    def cmd(ep, rx, who, p):
        return A, [m for m in (ep.telemetry.build(msgid, who),) if m is not None]
    return cmd


def cmd_arm_disarm(ep, rx, who, p):
    """p1 1 arm, 0 disarm; an ARM is DENIED while the pre-arm check fails (sim/mavlink_status.py)."""
    if p[0] in (0.0, 1.0):
        if p[0] == 1.0 and ep.status.arming_check and prearm_failure(ep.v) is not None:
            ep.refusal(f"Arm: pre-arm check failed: {prearm_failure(ep.v)}")
            return D, []
        return (A if ep.v.arm(p[0] == 1.0) else D), []
    return D, []


def cmd_do_set_mode(ep, rx, who, p):
    if not finite(p[0], p[1]) or not int(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return D, []
    if not ep.v.set_mode(int(p[1])):
        return U, []
    ep.status.intended_mode = int(p[1])
    return A, []


def cmd_do_winch(ep, rx, who, p):
    """p1 instance (0 or 1), p2 action (0 relax, 1 relative length p3 [m], 2 rate p4 [m/s]; + = pay
    out).  A length or rate beyond the winch's physical range (the documented ranges of WINCH_LEN_MAX and
    WINCH_RATE_MAX) is DENIED, not clamped; within it the winch applies its present limits."""
    if not finite(p[0], p[1]) or int(p[0]) not in (0, 1):
        return D, []
    action = int(p[1])
    for a, value, hi, unit, what in ((1, p[2], WINCH_LENGTH_RANGE_M[1], "m", "length"),
                                     (2, p[3], WINCH_RATE_RANGE_MPS[1], "m/s", "rate")):
        if action == a and finite(value) and abs(value) > hi:
            ep.refusal(f"DO_WINCH {what} {value:.3g} {unit}: beyond +-{hi:g} {unit}")
            return D, []
    ok, why = ep.v.winch_command(action, p[2], p[3])
    if ok:
        return A, []
    ep.refusal(why)
    if ep.v.mode == LOITER:
        return T, []
    return (F if getattr(ep.v.winch, "stalled", False) else D), []


def command_location(msg) -> list:
    """[latitude deg, longitude deg, altitude m, its MAV_FRAME] of a COMMAND_INT (x, y, z, frame;
    INT32_MAX = not given) or COMMAND_LONG (param5..7, altitude relative to home)."""
    if msg.get_type() == "COMMAND_INT":
        lat, lon = (math.nan if abs(c) == 2 ** 31 - 1 else c * 1e-7 for c in (msg.x, msg.y))
        return [lat, lon, float(msg.z), int(msg.frame)]
    return [msg.param5, msg.param6, msg.param7, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT]


def cmd_hold(ep, rx, who, p):
    """MAV_CMD_DO_CHANGE_ALTITUDE / MAV_CMD_DO_REPOSITION: sim/hold_commands.py, with the location."""
    result, why = ep.v.hold_command(int(rx.msg.command), p + command_location(rx.msg))
    if why:
        ep.refusal(why)
    return result, []


def cmd_reboot(ep, rx, who, p):
    """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, p1 = 1 (reboot the autopilot), p2..p4 = 0: after this ACK the
    vehicle restarts at the scenario's initial state (sim/cli.py ``SimRunner``; a new flight without a
    new process).  Refused in GUIDED (a flight is being flown); any other request is unsupported."""
    if p[0] != 1.0 or any(x != 0.0 for x in p[1:]):
        return U, []
    if ep.v.mode == GUIDED:
        ep.refusal("Reboot refused in GUIDED")
        return T, []
    ep.reboot_requested = True
    return A, []


COMMANDS = {
    mav.MAV_CMD_SET_MESSAGE_INTERVAL: (cmd_set_message_interval, BOTH),
    mav.MAV_CMD_REQUEST_MESSAGE: (cmd_request_message, BOTH),
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: (_one_off(MSG_AUTOPILOT_VERSION), VEHICLE),
    mav.MAV_CMD_REQUEST_PROTOCOL_VERSION: (_one_off(MSG_PROTOCOL_VERSION), VEHICLE),
    mav.MAV_CMD_GET_HOME_POSITION: (_one_off(MSG_HOME_POSITION), VEHICLE),
    mav.MAV_CMD_COMPONENT_ARM_DISARM: (cmd_arm_disarm, VEHICLE),
    mav.MAV_CMD_DO_SET_MODE: (cmd_do_set_mode, VEHICLE),
    mav.MAV_CMD_DO_SET_STANDARD_MODE: (cmd_do_set_standard_mode, VEHICLE),
    mav.MAV_CMD_DO_CHANGE_ALTITUDE: (cmd_hold, VEHICLE),
    mav.MAV_CMD_DO_REPOSITION: (cmd_hold, VEHICLE),
    mav.MAV_CMD_DO_WINCH: (cmd_do_winch, VEHICLE),
    mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: (cmd_reboot, VEHICLE),
}

HANDLERS = {
    "SET_ATTITUDE_TARGET": on_set_attitude_target,
    "SET_MODE": on_set_mode,
    "COMMAND_LONG": on_command,
    "COMMAND_INT": on_command,
    "REQUEST_DATA_STREAM": on_request_data_stream,
    "TIMESYNC": on_timesync,
}
