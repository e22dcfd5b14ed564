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

Detectors keep only the state they need to report a fault once.  Those that look at estimates
(WinchStall's flags, PayloadLoss, PulloutFloor) run on every setpoint tick in the streamer's thread
(supervisor.py ``_on_tick``); the others on the supervisor's thread.
"""
from __future__ import annotations

import math
import threading

from ..link import MODES, mavlink

__all__ = ["WinchStall", "PayloadLoss", "TelemetryWatchdog", "LeftGuided", "PulloutFloor",
           "vehicle_restarted", "winch_refusal"]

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
