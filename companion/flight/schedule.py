"""The plan schedule: the one owner of the installed plans, the rendezvous time and the lockstep gates.

Three threads share what is here, and nothing else of the flight's plan state: the replanner
installs plans (``offer``), the streamer asks for the plan at a tick (``active``) and claims each
tick before it computes it (``admit``), the supervisor reads and brings forward the rendezvous
(``t_rdv``, ``bring_forward``).  Every method takes the one lock; the streamer waits for a gate to
open on its condition (``wait``).

Sim-time semantics:
  * plans are kept as [(t_eff, plan)]: ``active(t)`` is the newest plan with t_eff <= t (the first
    one before any takes effect); installing at t_eff drops every plan that would take effect later;
  * ``t_rdv`` is the newest installed plan's end (the planned rendezvous), until the supervisor brings
    it forward (an abandoned rendezvous, a pull-out floor): after that no install moves it again;
    ``t_rdv_at(t)`` is the rendezvous *as flown at tick t*: the end of the plan active at t (or the
    brought-forward time if earlier) — what a tick computes from must not depend on whether a replan
    that takes effect later was installed before or after the tick was computed;
  * a replan is *late* when a tick at or past its t_eff was already claimed: ``offer`` then refuses
    it, atomically with the claim, so no tick is ever computed from one plan and followed by an
    earlier-stamped change of plan;
  * lockstep gates (the sim waits for setpoints, so holding a tick holds the sim): the first-plan
    hold (no tick past ``hold_at`` + one period while the first, cold plan is solved; a tick held
    half ``gate_wall_s`` of wall time goes, and the hold moves one period on, so that the sim, which
    runs on after LS_GRACE without a newer setpoint, keeps waiting however long the solve takes, at
    one period of sim time per half ``gate_wall_s``) and the replan gate (no tick at or past a pending replan's
    t_eff until it is decided, for at most ``gate_wall_s`` of wall time).
"""
from __future__ import annotations

import threading
import time

__all__ = ["Schedule"]

_EPS = 1e-9


class Schedule:
    """Installed plans, rendezvous time and lockstep gates behind one lock (module docstring)."""

    def __init__(self, lockstep=False, gate_wall_s=0.8):
        self._cond = threading.Condition()
        self.lockstep = bool(lockstep)
        self.gate_wall_s = float(gate_wall_s)
        self._plans = []               # [(t_eff, PlanTable)] in order of t_eff
        self._t_rdv = None
        self._rdv_final = False        # brought forward: no install moves it
        self._forward = None           # the time it was brought forward to [s sim]
        self._last_claim = -1.0        # newest tick stamp claimed by the streamer [s]
        self._hold_at = None           # first-plan hold [s sim]
        self._pending = None           # t_eff of the replan being decided (replan gate) [s sim]
        self._gate_since = None        # wall time the replan gate first held a tick
        self._hold_since = None        # wall time the first-plan hold first held a tick

    # ------------------------------------------------------------------ plans and rendezvous
    def install(self, t_eff, plan):
        """Install ``plan`` to take effect at t_eff (unconditionally: the first plan)."""
        with self._cond:
            self._install(t_eff, plan)

    def _install(self, t_eff, plan):
        self._plans = [(te, p) for te, p in self._plans if te < t_eff] + [(t_eff, plan)]
        if not self._rdv_final:
            self._t_rdv = plan.t_end
        self._cond.notify_all()

    def offer(self, t_eff, plan) -> bool:
        """Install a replan unless it is late (a tick at or past t_eff already claimed).  True if installed."""
        with self._cond:
            if self._last_claim >= t_eff - _EPS:
                return False
            self._install(t_eff, plan)
            return True

    def is_late(self, t_eff) -> bool:
        """True if a tick at or past t_eff was claimed already."""
        with self._cond:
            return self._last_claim >= t_eff - _EPS

    def active(self, t):
        """The plan flown at sim time t (None before any is installed)."""
        with self._cond:
            best = None
            for t_eff, p in self._plans:
                if t_eff <= t + _EPS:
                    best = p
            return best if best is not None else (self._plans[0][1] if self._plans else None)

    @property
    def t_rdv(self):
        """The planned rendezvous [s sim] (None before the first plan)."""
        with self._cond:
            return self._t_rdv

    def t_rdv_at(self, t):
        """The rendezvous as flown at sim time t: the active plan's end, or the brought-forward time
        if that is earlier [s sim] (None before the first plan)."""
        p = self.active(t)
        with self._cond:
            if p is None:
                return None
            return p.t_end if self._forward is None else min(p.t_end, self._forward)

    def bring_forward(self, t):
        """Rendezvous no later than t (abandoned: recover now); later installs keep it."""
        with self._cond:
            if self._t_rdv is not None:
                self._t_rdv = min(self._t_rdv, t)
                self._rdv_final = True
                self._forward = t if self._forward is None else min(self._forward, t)

    # ------------------------------------------------------------------ lockstep gates
    def hold_first(self, t):
        """Lockstep: no tick past t (+ one period) until ``release_hold``; None clears it."""
        with self._cond:
            self._hold_at = t if self.lockstep else None
            self._hold_since = None
            self._cond.notify_all()

    def creep_hold(self, dt, limit):
        """Move the first-plan hold forward by dt, up to ``limit`` [s sim] (telemetry comes late)."""
        with self._cond:
            if self._hold_at is not None and self._hold_at < limit:
                self._hold_at += dt

    def release_hold(self):
        self.hold_first(None)

    def arm_gate(self, t_eff):
        """The replan taking effect at t_eff is pending (None: no replan pending)."""
        with self._cond:
            self._gate_since = None
            self._pending = t_eff
            self._cond.notify_all()

    def begin_decision(self):
        """A replan starts to be solved: the replan gate's wall-time allowance starts now."""
        with self._cond:
            self._gate_since = None

    def gate_holding(self) -> bool:
        """True while the replan gate holds a tick (the sim is waiting for us, not lost)."""
        with self._cond:
            return self.lockstep and self._pending is not None and self._gate_since is not None

    def admit(self, stamp, period_s, now_wall=None) -> bool:
        """May the streamer send the tick stamped ``stamp``?  True claims it (module docstring);
        False: a gate holds it (call ``wait`` and ask again)."""
        now_wall = time.monotonic() if now_wall is None else now_wall
        with self._cond:
            if self._hold_at is not None and stamp > self._hold_at + period_s + _EPS:
                if self._hold_since is None:
                    self._hold_since = now_wall
                if now_wall - self._hold_since < 0.5 * self.gate_wall_s:
                    return False
                self._hold_at, self._hold_since = self._hold_at + period_s, None     # keep the sim waiting
                if stamp > self._hold_at + period_s + _EPS:
                    return False
            if self.lockstep and self._pending is not None and stamp >= self._pending - _EPS:
                if self._gate_since is None:
                    self._gate_since = now_wall
                if now_wall - self._gate_since < self.gate_wall_s:
                    return False
            self._last_claim = max(self._last_claim, stamp)
            return True

    def wait(self, timeout_s):
        """Wait until a gate may have opened (an install, a gate change) or ``timeout_s`` [s wall]."""
        with self._cond:
            self._cond.wait(timeout_s)
