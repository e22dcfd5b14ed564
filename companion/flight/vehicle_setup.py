"""Vehicle set-up: the parameters the companion sets on the vehicle before it flies a plan.

  * lockstep (``lockstep_for_replans``): LS_GRACE raised to ``lockstep_grace_s`` so that the sim
    waits for a replan, and LS_PERIOD set to one setpoint period (each setpoint applied within a
    tick of its stamp, as in real time); docs/protocol.md;
  * pitch limits (``widen_pitch_limits``): the vehicle clips GUIDED pitch setpoints to its
    LIM_PITCH_MIN/MAX (ArduPlane-like +-20 deg), narrower than the planner's pitch envelope; if the
    plan needs more, they are widened to the planner's envelope plus ``pitch_margin_deg``
    (``adapt_pitch_limits``; otherwise only recorded).
  * telemetry rates (``telemetry_rates``): the streams the estimator needs; under lockstep asked again
    while the sim is held at the first setpoint's gate (``rephase_telemetry``), so that the telemetry's
    sim times (a stream runs on a grid from when its rate was set) do not depend on when the companion
    connected.
Everything set is recorded in ``FlightRecord.vehicle_params``; a refusal is a failsafe entry.
"""
from __future__ import annotations

import math
import time

from .. import setpoints as sp
from ..link import CommandRefused, mavlink

__all__ = ["lockstep_for_replans", "widen_pitch_limits", "telemetry_rates", "rephase_telemetry"]

QUIET_S = 0.3          # wall seconds without vehicle messages: a lockstep sim is held at its gate


def telemetry_rates(link, warn, airspeed_hz=20.0, ack=True):
    """Ask the telemetry rates the estimator (and the wind estimator: VFR_HUD) needs; a refusal is
    ``warn``ed (flown with the default rate).  ``ack`` False: each asked once, unacknowledged."""
    M = mavlink
    for msg_id, hz, target in ((M.MAVLINK_MSG_ID_ATTITUDE, 50, None), (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50, None),
                               (M.MAVLINK_MSG_ID_WINCH_STATUS, 20, None), (M.MAVLINK_MSG_ID_SYSTEM_TIME, 5, None),
                               (M.MAVLINK_MSG_ID_VFR_HUD, airspeed_hz, None),
                               (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20, (2, 0))):   # the payload tracker (any component)
        if not ack:
            link.set_message_interval(msg_id, hz, target=target, ack=False)
            continue
        try:
            link.set_message_interval(msg_id, hz, target=target, retries=2, timeout_s=1.0)
        except CommandRefused as exc:
            warn(f"companion: warning: {exc} (flying with the default rate)")


def rephase_telemetry(link, estimator, t_min, rec, held_to, timeout_s=5.0, ack=True, last_tick=None):
    """Lockstep: once the vehicle clock is past ``t_min`` [s sim], the last tick the hold lets go has been
    sent (``last_tick``) and the vehicle has been silent for QUIET_S since (held at its gate), ask the
    telemetry rates again: the streams then run on a grid from that held instant; the estimator and
    its wind estimate (``Estimator.wind_source``, companion/wind.py) start afresh from the first
    telemetry on it (``restart``: what they had fused came on the phases of the connection, wall-time
    dependent), ignoring telemetry stamped at or before ``held_to`` [s sim] (the vehicle is held at
    or before it: what it sent before the held instant, or a link latency still delivers from
    before, is older).  True if done; False (recorded) if the vehicle never went quiet.

    ``ack`` False (a link latency): the rates are asked unacknowledged (their ACKs would come only
    once the sim runs on).  ``last_tick``: (stamp [s sim] of the last tick the hold admits, a callable
    returning the streamer's ``last_sent`` (stamp, wall time) or None); None: not waited for."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        last = link.last_rx_wall or 0.0
        if last_tick is not None:
            sent = last_tick[1]()
            if sent is None or sent[0] < last_tick[0] - 1e-9:
                time.sleep(0.02)
                continue
            last = max(last, sent[1])
        if link.t_sim is not None and link.t_sim >= t_min and time.monotonic() - last > QUIET_S:
            telemetry_rates(link, rec.failsafe, ack=ack)
            estimator.restart(held_to)
            wind = getattr(estimator, "wind_source", None)
            if wind is not None:
                wind.restart(held_to)
            rec.vehicle_params["telemetry_rephased_at_s"] = link.t_sim
            return True
        time.sleep(0.02)
    rec.failsafe(f"telemetry not re-phased: the vehicle did not wait at t >= {t_min:.2f} s "
                 "(the telemetry's sim times depend on when the companion connected)")
    return False


def lockstep_for_replans(link, settings, rec):
    """Set LS_GRACE and LS_PERIOD (module docstring).  Returns the wall time [s] the replan gate may
    hold a tick: ``gate_wall_s``, or just under the raised grace once the sim accepted it."""
    gate_wall_s = settings.gate_wall_s
    try:
        link.param_set("LS_GRACE", settings.lockstep_grace_s)
        rec.vehicle_params["LS_GRACE"] = settings.lockstep_grace_s
        gate_wall_s = max(gate_wall_s, settings.lockstep_grace_s - 0.5)
    except CommandRefused as exc:
        rec.failsafe(f"could not raise the lockstep grace: {exc}")
    # the sim may run one setpoint period past the newest stamp (not the default 50 ms): every tick is
    # streamed, each setpoint is applied within a tick of its stamp, as in real time
    try:
        link.param_set("LS_PERIOD", 1.0 / settings.setpoint_hz)
        rec.vehicle_params["LS_PERIOD"] = 1.0 / settings.setpoint_hz
    except CommandRefused as exc:
        rec.failsafe(f"could not set the lockstep period: {exc}")
    return gate_wall_s


def plan_pitch_range_deg(plan, index, wind):
    """(lowest, highest) body pitch [deg] of the setpoints a plan asks for (every 5th sample)."""
    ix = index
    pitches = [math.degrees(sp.setpoint_from_model(z[ix["V"]], z[ix["gamma"]], z[ix["chi"]], z[ix["alpha"]],
                                                   z[ix["mu"]], u[1], wind).pitch)
               for z, u in zip(plan.Z[::5], plan.U[::5])]
    return min(pitches), max(pitches)


def widen_pitch_limits(link, plan, index, wind, planner_settings, settings, rec, log):
    """Check the vehicle's LIM_PITCH_MIN/MAX against the plan; widen them if needed (module docstring)."""
    lo, hi = plan_pitch_range_deg(plan, index, wind)
    rec.plan_pitch_range_deg = [lo, hi]
    vmin = link.param_get("LIM_PITCH_MIN", timeout_s=0.3, retries=1)
    vmax = link.param_get("LIM_PITCH_MAX", timeout_s=0.3, retries=1) if vmin is not None else None
    if vmin is None or vmax is None:
        rec.failsafe(f"the vehicle did not answer LIM_PITCH_MIN/MAX: the plan pitches {lo:.1f}..{hi:.1f} deg, "
                     "the vehicle's pitch limits are unknown and were not widened")
        return
    m = settings.pitch_margin_deg
    # replans may use all of the planner's pitch envelope, not only this plan's range; the margin
    # covers the inner loop's overshoot and the wind
    want_min = min(vmin, max(-85.0, min(lo, planner_settings.pitch_min_deg) - m))
    want_max = max(vmax, min(85.0, max(hi, planner_settings.pitch_max_deg) + m))
    if want_min >= vmin - 0.5 and want_max <= vmax + 0.5:       # inside (within the solver's tolerance)
        return
    msg = f"the plan pitches {lo:.1f}..{hi:.1f} deg, beyond the vehicle's LIM_PITCH {vmin:g}..{vmax:g} deg"
    if not settings.adapt_pitch_limits:
        rec.failsafe(msg)
        return
    try:
        link.param_set("LIM_PITCH_MIN", want_min)
        link.param_set("LIM_PITCH_MAX", want_max)
        rec.vehicle_params.update(LIM_PITCH_MIN=[vmin, want_min], LIM_PITCH_MAX=[vmax, want_max])
        log(f"companion: {msg}: widened to {want_min:.0f}..{want_max:.0f} deg")
    except CommandRefused as exc:
        rec.failsafe(f"{msg}; could not widen them: {exc}")
