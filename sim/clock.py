"""Sim time, real-time pacing (``--speed``) and the lockstep gate (``--lockstep``).

States (all scalars):
    t_s       sim time since start [s]; advances only by whole frames of ``dt_s`` [s]
    speed     pacing factor: 1 real time, 10 ten times faster, 0 as fast as the host allows [-]
    wall0/sim0  the wall-clock instant [s, time.monotonic] and sim time [s] pacing is measured from

Pacing: frame k may start no earlier than ``wall0 + (t_k - sim0) / speed``.  If the host falls
more than ``MAX_LAG_S`` of wall time behind (a slow host, or a lockstep stall), pacing is re-based
instead of sprinting to catch up.

Lockstep (see docs/protocol.md, "Lockstep"): in GUIDED the sim may advance to a frame ending at
``t_next`` only while ``t_next <= newest setpoint stamp + period``.  When it is held there for more
than ``grace_s`` of *wall* time without a newer stamp arriving it runs on (the companion went
silent; the sim-time failsafe then fires) until a setpoint with a newer stamp re-arms the gate.
"""
from __future__ import annotations

import math
import time

MAX_LAG_S = 0.25  # wall seconds behind schedule before pacing is re-based


class SimClock:
    """Frame counter plus pacing.  ``dt_s``: frame length [s of sim time]."""

    def __init__(self, dt_s: float, speed: float = 1.0, monotonic=time.monotonic):
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s must be > 0 (got {dt_s!r})")
        if not (speed >= 0 and math.isfinite(speed)):
            raise ValueError(f"speed must be >= 0 (got {speed!r})")
        self.dt_s = float(dt_s)
        self.speed = float(speed)
        self.frame = 0
        self._mono = monotonic
        self.wall0 = monotonic()
        self.sim0 = 0.0

    @property
    def t_s(self) -> float:
        return self.frame * self.dt_s

    @property
    def t_next_s(self) -> float:
        return (self.frame + 1) * self.dt_s

    def tick(self) -> None:
        self.frame += 1

    def restart(self) -> None:
        """Frame 0 again (the vehicle was rebooted), paced from now."""
        self.frame = 0
        self.rebase()

    def rebase(self) -> None:
        """Measure pacing from now (after a stall, so the sim does not sprint to catch up)."""
        self.wall0 = self._mono()
        self.sim0 = self.t_s

    def wait_s(self) -> float:
        """Wall seconds to wait before the next frame may run (0 if it may run now)."""
        if self.speed <= 0:
            return 0.0
        due = self.wall0 + (self.t_s - self.sim0) / self.speed
        lag = self._mono() - due
        if lag > MAX_LAG_S:
            self.rebase()
            return 0.0
        return max(0.0, -lag)


class LockstepGate:
    """Holds the sim back to one setpoint period past the newest setpoint stamp (GUIDED only).

    ``period_s``: sim seconds the sim may run past the newest stamp [s];
    ``grace_s``: wall seconds it waits for a newer stamp before running on [s].
    """

    def __init__(self, period_s: float = 0.05, grace_s: float = 1.0, monotonic=time.monotonic):
        self.period_s = float(period_s)
        self.grace_s = float(grace_s)
        self._mono = monotonic
        self.newest_stamp_s = -math.inf
        self.held_since = None      # wall instant the gate started holding, or None
        self.released = False       # grace expired: run on until a newer stamp arrives
        self.stalls = 0             # how many times the gate held the sim
        self.grace_expiries = 0     # how many times a silent companion was run past

    def reset(self, t_s: float) -> None:
        """Entering GUIDED at sim time ``t_s``: the companion gets one period from now."""
        self.newest_stamp_s = t_s
        self.held_since = None
        self.released = False

    def setpoint(self, stamp_s: float) -> bool:
        """A setpoint stamped ``stamp_s`` [s of sim time] arrived; True if it advanced the gate."""
        if stamp_s > self.newest_stamp_s:
            self.newest_stamp_s = stamp_s
            self.released = False
            self.held_since = None
            return True
        return False

    def allows(self, t_next_s: float, eps: float = 1e-9) -> bool:
        """May the frame ending at ``t_next_s`` run now?  (Starts the grace timer when it may not.)"""
        if self.released or t_next_s <= self.newest_stamp_s + self.period_s + eps:
            self.held_since = None
            return True
        now = self._mono()
        if self.held_since is None:
            self.held_since = now
            self.stalls += 1
            return False
        if now - self.held_since >= self.grace_s:
            self.released = True
            self.held_since = None
            self.grace_expiries += 1
            return True
        return False

    def remaining_grace_s(self) -> float:
        if self.held_since is None:
            return self.grace_s
        return max(0.0, self.grace_s - (self._mono() - self.held_since))
