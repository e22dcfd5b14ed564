"""The winch at the tow point: pays out / reels in the cable with rate, acceleration and length limits.

State (all scalars)
    length_m   total paid-out cable length [m] (tow point to payload, unstretched)
    rate_mps   pay-out rate dl/dt [m/s] (positive = paying out, line lengthens)
    mode       'rate' | 'length' | 'hold' | 'relax'
    tension_N  line tension at the tow point [N] (the vehicle sets it from the cable every step)

Limits (params.Winch): |rate| <= rate_max_mps, |d rate/dt| <= accel_max_mps2 and
    length_min_m + lower_links_m <= length_m <= length_max_m + lower_links_m,
where lower_links_m = sum of the lower model links (scenario.initial.link_lengths_m[1:]): the params bound
the companion's upper link l1, the winch holds the whole line.

Discrete braking rule (exact for the update used, length += rate_new * dt, rate changes <= a dt per
step): from rate v the shortest stop covers dt * sum_k max(v - k a dt, 0) after this step, so the largest
rate that still lands exactly on a limit or target at distance d is, with n = floor((sqrt(1 + 8 d/(a dt^2))
- 1) / 2),   v_allow(d) = (d/dt + a dt n (n+1)/2) / (n + 1)   (piecewise linear in d; v_allow = d/dt when
d < a dt^2).  Capping the rate by v_allow keeps that possible at every later step (the maximal deceleration
is always admissible), so limits and targets are met exactly and the acceleration limit is never exceeded.

Modes
    rate    command_rate(r): track r (clipped to +-rate_max) at the acceleration limit.
    length  command_length(rel): go to length + rel (clipped to the limits) and stop there.
    hold    hold(): brake to rate 0 at the acceleration limit, then LOCKED.
    relax   relax(): clutch open, free spooling: the line pays out under tension against a drum drag,
            the rate tends to tension / free_spool_drag_Nspm (still within the limits); it never reels in.
Fault: ``stalled = True`` freezes the drum (rate 0 at once, length held, HEALTHY cleared).
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as _mav

__all__ = ["Winch"]

# MAV_WINCH_STATUS_FLAG bits.  pymavlink 2.4.50 ships the first four; the later ones carry the values
# the MAVLink standard assigns them.
HEALTHY = getattr(_mav, "MAV_WINCH_STATUS_HEALTHY", 1)
FULLY_RETRACTED = getattr(_mav, "MAV_WINCH_STATUS_FULLY_RETRACTED", 2)
MOVING = getattr(_mav, "MAV_WINCH_STATUS_MOVING", 4)
CLUTCH_ENGAGED = getattr(_mav, "MAV_WINCH_STATUS_CLUTCH_ENGAGED", 8)
LOCKED = getattr(_mav, "MAV_WINCH_STATUS_LOCKED", 16)
DROPPING = getattr(_mav, "MAV_WINCH_STATUS_DROPPING", 32)
RETRACTING = getattr(_mav, "MAV_WINCH_STATUS_RETRACTING", 256)

_MOVING_EPS = 1e-3   # [m/s]


class Winch:
    """Rate/acceleration/length-limited winch; see the module docstring for states and modes."""

    def __init__(self, winch_params, initial_length_m, lower_links_m=0.0, free_spool_drag_Nspm=500.0):
        self.params = winch_params
        self.lower_links_m = float(lower_links_m)
        self.rate_max_mps = float(winch_params.rate_max_mps)
        self.accel_max_mps2 = float(winch_params.accel_max_mps2)
        self.length_lo_m = float(winch_params.length_min_m) + self.lower_links_m
        self.length_hi_m = float(winch_params.length_max_m) + self.lower_links_m
        self.free_spool_drag_Nspm = float(free_spool_drag_Nspm)
        L = float(initial_length_m)
        if not self.length_lo_m - 1e-9 <= L <= self.length_hi_m + 1e-9:
            from towcable.errors import UserError
            raise UserError(f"winch: initial line length {L:.3f} m outside [{self.length_lo_m:.3f}, "
                            f"{self.length_hi_m:.3f}] m (winch.length_min_m/length_max_m + lower links)")
        self.length_m = min(max(L, self.length_lo_m), self.length_hi_m)
        self.rate_mps = 0.0
        self.mode = "hold"
        self.rate_cmd_mps = 0.0
        self.target_length_m = self.length_m
        self.tension_N = 0.0
        self.stalled = False

    # ------------------------------------------------------------------------------ limits (run time)
    def set_limits(self, length_min_m=None, length_max_m=None, rate_max_mps=None, accel_max_mps2=None):
        """Change limits at run time (PARAM_SET); lengths are upper-link bounds like the params."""
        if length_min_m is not None:
            self.length_lo_m = float(length_min_m) + self.lower_links_m
        if length_max_m is not None:
            self.length_hi_m = float(length_max_m) + self.lower_links_m
        if rate_max_mps is not None:
            self.rate_max_mps = float(rate_max_mps)
        if accel_max_mps2 is not None:
            self.accel_max_mps2 = float(accel_max_mps2)

    # ------------------------------------------------------------------------------ commands
    def command_rate(self, rate_mps):
        """Rate control [m/s], positive = pay out (MAV_CMD_DO_WINCH action 2)."""
        self.mode = "rate"
        self.rate_cmd_mps = max(-self.rate_max_mps, min(self.rate_max_mps, float(rate_mps)))

    def command_length(self, relative_m):
        """Pay out (positive) / reel in (negative) ``relative_m`` [m] and stop (action 1)."""
        self.mode = "length"
        self.target_length_m = min(max(self.length_m + float(relative_m), self.length_lo_m), self.length_hi_m)

    def hold(self):
        """Brake to a stop at the acceleration limit and lock."""
        self.mode = "hold"

    def relax(self):
        """Open the clutch: free spooling under tension (action 0)."""
        self.mode = "relax"

    # ------------------------------------------------------------------------------ dynamics
    def _v_allow(self, dist_m, dt):
        """Largest rate [m/s] that can still stop within ``dist_m`` and does not pass it this step."""
        a_dt = self.accel_max_mps2 * dt
        d = max(dist_m, 0.0)
        q = d / (a_dt * dt)
        n = max(0, math.floor((math.sqrt(1.0 + 8.0 * q) - 1.0) / 2.0 + 1e-12))
        if n * (n + 1) / 2.0 > q:         # round-off guard
            n -= 1
        return (d / dt + a_dt * n * (n + 1) / 2.0) / (n + 1)

    def update(self, dt):
        """Advance ``length_m`` and ``rate_mps`` by ``dt`` [s]; returns length_m."""
        dt = float(dt)
        if dt <= 0.0:
            return self.length_m
        if self.stalled:
            self.rate_mps = 0.0
            return self.length_m
        a_dt = self.accel_max_mps2 * dt
        if self.mode == "rate":
            want = self.rate_cmd_mps
        elif self.mode == "length":
            d = self.target_length_m - self.length_m
            v = min(self.rate_max_mps, self._v_allow(abs(d), dt))
            want = math.copysign(v, d) if abs(d) > 1e-9 else 0.0
        elif self.mode == "relax":
            want = max(0.0, self.tension_N / self.free_spool_drag_Nspm)
        else:  # hold
            want = 0.0
        want = max(-self.rate_max_mps, min(self.rate_max_mps, want))
        # never run through a length limit: cap the rate by the discrete braking curve
        want = min(want, self._v_allow(self.length_hi_m - self.length_m, dt))
        want = max(want, -self._v_allow(self.length_m - self.length_lo_m, dt))
        r = self.rate_mps + max(-a_dt, min(a_dt, want - self.rate_mps))
        L = self.length_m + r * dt
        if L > self.length_hi_m:
            if L > self.length_hi_m + 1e-9:   # only after a run-time limit change: stop hard
                r = 0.0
            L = self.length_hi_m
        elif L < self.length_lo_m:
            if L < self.length_lo_m - 1e-9:
                r = 0.0
            L = self.length_lo_m
        if self.mode == "length" and abs(self.target_length_m - L) <= 1e-9:
            L = self.target_length_m      # round-off only: the braking rule lands on the target
        self.length_m, self.rate_mps = L, r
        return L

    # ------------------------------------------------------------------------------ status
    @property
    def upper_link_m(self) -> float:
        """The companion's l1 = line length - lower model links [m]."""
        return self.length_m - self.lower_links_m

    @property
    def status_flags(self) -> int:
        f = 0 if self.stalled else HEALTHY
        if self.length_m <= self.length_lo_m + 1e-6:
            f |= FULLY_RETRACTED
        if abs(self.rate_mps) > _MOVING_EPS:
            f |= MOVING
            f |= DROPPING if self.rate_mps > 0 else RETRACTING
        if self.mode != "relax":
            f |= CLUTCH_ENGAGED
        at_target = self.mode == "length" and abs(self.length_m - self.target_length_m) <= 1e-9
        if (self.mode == "hold" or self.stalled or at_target) and abs(self.rate_mps) <= _MOVING_EPS:
            f |= LOCKED
        return f
