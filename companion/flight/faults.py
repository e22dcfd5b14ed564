"""Fault detectors: each looks at the link, the estimate or the clock and says *what* went wrong;
the supervisor (supervisor.py ``_react``) decides what to do about it (docs/flight.md, fault table).

  WinchStall       WINCH_STATUS HEALTHY cleared (after it was seen set; from the estimate's flags) or
                   MAV_CMD_DO_WINCH FAILED (from the link's ACKs)
  PayloadLoss      payload position older than ``payload_lost_s``; longer than ``payload_loss_limit_s``
  TelemetryWatchdog  no vehicle message for ``telemetry_timeout_s`` of wall time (not while the
                   lockstep gate holds the sim for a replan)
  vehicle_restarted  the vehicle's clock went back (companion/link.py ``restart_seen``)
  LeftGuided       the vehicle left GUIDED by itself (its failsafe) or never entered it
  PulloutFloor     diving lower than the pull-out needs above the companion's terrain
  winch_refusal    a DO_WINCH refused other than FAILED (a refused command: the flight exits)
  EnvelopeMonitor  the estimate's airspeed and load factor against the aircraft's limits, and the
                   estimated tip, joints and aircraft against the terrain (outside the exemption radius
                   for tip and joints): recorded (companion.json ``monitor``), not reacted to

Detectors keep only the state they need to report a fault once.  Those that look at estimates
(WinchStall's flags, PayloadLoss, PulloutFloor) run on every setpoint tick in the streamer's thread
(tick_checks.py); the others on the supervisor's thread.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from ..link import MODES, mavlink

__all__ = ["WinchStall", "PayloadLoss", "TelemetryWatchdog", "LeftGuided", "PulloutFloor",
           "vehicle_restarted", "winch_refusal", "EnvelopeMonitor"]

WINCH_HEALTHY = mavlink.MAV_WINCH_STATUS_HEALTHY


class WinchStall:
    """The winch stalled: its WINCH_STATUS HEALTHY flag cleared after it was seen set (``check_status``,
    on the flags an estimate carries: a function of sim time), or a MAV_CMD_DO_WINCH answered FAILED
    (``check_refusals``, on the link's ACKs).  Reported once, from either thread."""

    def __init__(self):
        self.stalled = False
        self._healthy_seen = False
        self._lock = threading.Lock()

    def _once(self, why):
        with self._lock:
            if self.stalled:
                return None
            self.stalled = True
            return why

    def check_status(self, status):
        """The reason, once, when the flags ``status`` (WINCH_STATUS.status, or None) show a stall."""
        if status is None or self.stalled:
            return None
        # HEALTHY *cleared* (a vehicle that never reports it, e.g. a bare test double, is not stalled)
        if int(status) & WINCH_HEALTHY:
            self._healthy_seen = True
            return None
        return self._once("WINCH_STATUS not HEALTHY") if self._healthy_seen else None

    def check_refusals(self, link, since_wall):
        """The reason, once, when a DO_WINCH sent since ``since_wall`` was answered FAILED."""
        if self.stalled:
            return None
        if any(r == mavlink.MAV_RESULT_FAILED for r in link.winch_refusals(since_wall)):
            return self._once("MAV_CMD_DO_WINCH answered FAILED")
        return None


def winch_refusal(link, since_wall):
    """The result code of a DO_WINCH refused other than FAILED (the stall's), or None."""
    refused = [r for r in link.winch_refusals(since_wall) if r != mavlink.MAV_RESULT_FAILED]
    return refused[-1] if refused else None


class PayloadLoss:
    def __init__(self, lost_s, limit_s):
        self.lost_s, self.limit_s = lost_s, limit_s
        self.lost_since = None           # sim time the payload position was last fresh, while lost

    def check(self, est):
        """Events of the estimate ``est``: [("lost", age)], [("too long", age)] (both when both hold),
        [("regained", duration [s])] or []."""
        age = est.extra.get("payload_age_s", 0.0)
        out = []
        if age > self.lost_s:
            if self.lost_since is None:
                self.lost_since = est.t - age
                out.append(("lost", age))
            if age > self.limit_s:
                out.append(("too long", age))
        elif self.lost_since is not None:
            out.append(("regained", est.t - self.lost_since))
            self.lost_since = None
        return out


class TelemetryWatchdog:
    def __init__(self, timeout_s):
        self.timeout_s = timeout_s
        self._quiet_ok_wall = None       # newest wall time the silence was ours (a lockstep hold)

    def excuse(self, now_wall):
        """The vehicle is silent because we hold it (lockstep): not a loss."""
        self._quiet_ok_wall = now_wall

    def lost(self, link, now_wall):
        quiet_since = max(link.last_rx_wall or 0.0, self._quiet_ok_wall or 0.0)
        return link.last_rx_wall is not None and now_wall - quiet_since > self.timeout_s


def vehicle_restarted(link):
    """(wall, t_old, t_new) if the vehicle's clock went back, else None."""
    if link.restart_seen is None:
        return None
    w, _, t_old, t_new = link.restart_seen
    return w, t_old, t_new


class LeftGuided:
    def __init__(self):
        self._guided_seen_wall = None

    def check(self, link, guided_wall, now_wall):
        """True if the vehicle left GUIDED by itself or never entered it (3 s after the command)."""
        if link.mode() == MODES["GUIDED"]:
            self._guided_seen_wall = now_wall
            return False
        hb = link.heartbeats.get(link.vsys)
        # only a heartbeat sent after GUIDED was accepted counts (on a lossy link the newest one
        # received may be older; under lockstep the held sim sends none for seconds)
        fresh = hb is not None and hb[0] > guided_wall
        return fresh and (self._guided_seen_wall is not None or now_wall - guided_wall > 3.0)


class PulloutFloor:
    """Is the aircraft, diving, lower than it needs to pull out?

    The vehicle pitches up at about ``pullout_rate_dps``, so from flight-path angle gamma < 0 at speed
    V a pull-out to level loses V/q (1 - cos gamma) plus V sin|gamma| over ``pullout_delay_s``; the
    aircraft keeps ``aircraft.clearance_m``/2 on top.  The planner ends its plans recoverable, but a
    late or failed replan can leave the aircraft steeper than planned, so the companion guards it."""

    def __init__(self, settings, aircraft, terrain, index):
        self.q = math.radians(settings.pullout_rate_dps)
        self.delay = settings.pullout_delay_s
        self.margin = 0.5 * aircraft.clearance_m
        self.terrain, self.ix = terrain, index

    def check(self, est):
        """None, or (height above terrain [m], gamma [rad], V [m/s], height needed [m]) when breached."""
        ix, z = self.ix, est.zeta
        gam = z[ix["gamma"]]
        if gam >= 0:
            return None
        V = z[ix["V"]]
        need = V / self.q * (1 - math.cos(gam)) + V * math.sin(-gam) * self.delay + self.margin
        h = z[ix["z"]] - float(self.terrain.height(z[ix["x"]], z[ix["y"]]))
        return (h, gam, V, need) if h < need else None


class EnvelopeMonitor:
    """What the companion sees of the limits while it flies (issue 12 items 1-2): per estimate, the
    airspeed |v - w| [m/s] and load factor n [-] (planner/air_envelope.py ``quantities``, the controls
    those the flight commands, ``u``), and the heights above the companion's terrain [m] of the
    estimated tip (less the payload's floor: radius + payload_clearance_m, everywhere), the joints and
    the aircraft.  ``summary()``: the extremes with their sim times and the sim time spent beyond each
    limit (samples ``update``d at most every ``dt_s``).  The verdict judges the sim's truth; this is the
    companion's own view, for the record."""

    def __init__(self, model, scenario, terrain, dt_s=0.1):
        from ..planner.air_envelope import quantities
        from ..planner.ocp import tip_floor_m
        self.q, self.sc, self.terrain, self.ix, self.dt = quantities(model, scenario), scenario, terrain, model.index, dt_s
        self.wind = [float(c) for c in scenario.wind.velocity_mps]
        self.floor = tip_floor_m(scenario)
        self._t = -math.inf
        self.ext, self.beyond = {}, {}

    def _note(self, key, value, t, lowest, limit):
        old = self.ext.get(key)
        if old is None or (value < old["value"] if lowest else value > old["value"]):
            self.ext[key] = {"value": float(value), "t_s": float(t)}
        if limit is not None and (value < limit if lowest else value > limit):
            self.beyond[key] = self.beyond.get(key, 0.0) + self.dt

    def update(self, t, est, u):
        """One estimate at sim time t [s] with the commanded controls u (eq 27)."""
        if t < self._t + self.dt - 1e-9:
            return
        self._t = t
        ac, tg = self.sc.aircraft, self.sc.target
        va, n = np.asarray(self.q(est.zeta, u, self.wind), float).ravel()[:2]
        self._note("airspeed_min_mps", va, t, True, ac.speed_min_mps)
        self._note("airspeed_max_mps", va, t, False, ac.speed_max_mps)
        self._note("load_factor_max", n, t, False, ac.load_factor_max)
        P = est.nodes
        h = P[2] - self.terrain.height(P[0], P[1])
        far = np.hypot(P[0] - tg.position_m[0], P[1] - tg.position_m[1]) > tg.exemption_radius_m
        self._note("aircraft_agl_min_m", h[0], t, True, ac.clearance_m)
        self._note("tip_above_floor_min_m", float(est.tip[2] - self.terrain.height(est.tip[0], est.tip[1])) - self.floor,
                   t, True, 0.0)
        if far[-1]:
            self._note("tip_agl_outside_min_m", h[-1], t, True, tg.terrain_tolerance_m)
        if len(h) > 2 and far[1:-1].any():
            self._note("joint_agl_outside_min_m", float(h[1:-1][far[1:-1]].min()), t, True, tg.terrain_tolerance_m)

    def summary(self):
        return {"extremes": self.ext, "seconds_beyond_limit": self.beyond}
