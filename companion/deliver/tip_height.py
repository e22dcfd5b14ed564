"""Active tip-height control with the winch during the dwell (issue 16 item 3).

The payload hangs on an elastic line: its height responds to the paid-out length through a lightly
damped bounce mode (ω_b ≈ 1.5 rad/s in the SITL; damping ratio ζ_b near 0, the payload's air drag is
all that damps it).  A plain "reel rate ∝ height error" loop lags the bounce by 90° + the winch's lag
and, at ζ_b = 0, is unstable at any gain (``closed_loop_matrix`` with k_a = 0).  The law:

    rate = l̇_plan + k_l (l_plan + Δl − l_meas) + k_a a_tip        (reel rate command [m/s], clipped)
    dΔl/dt = k_i (z_tip − z_ref) / dzdl                            (integral of the height error [m/s])
    a_tip  = (T − T_slow) / m                                      (the payload's acceleration along the
                                                                    line, from the top tension [m/s²])

k_a a_tip pays out while the line pulls the payload up harder than on average: the line's anchor
then moves with the payload's velocity, which is the damping the bounce lacks (ζ added ≈ ω_b k_a / 2,
less the winch's lag).  T_slow is the tension low-passed over ``tension_tau_s`` (the lap's own slow
tension swing is not a bounce).  The damping term is clipped to ±accel_max/ω_b: the rate amplitude
the winch's acceleration limit can follow at the bounce (more only adds lag: a large bounce driven
through the acceleration limit grows instead of decaying).  Δl removes the offset between the plan's tip and the true one; the
inner length loop k_l makes the winch follow it.  The integrator is frozen while the rate command
saturates or the length is on a limit (anti-windup).

Signs: z up [m]; a positive rate pays out (lengthens the line, lowers the tip).  ``dzdl`` =
−∂z_tip/∂l (≈ 1 for a line hanging nearly straight down).

Near the ground (``SinkGuard``): the loop's integrator answers a tip that swings high by paying out, and
in SITL it still paid out while the swing brought the tip down at 5 m/s into the ground.  The guard
predicts the tip's height ``lead_s`` ahead from its measured height and sink rate (differenced, low-passed
over ``tau_s``; a rising tip is taken at its height): predicted below the commanded height, no pay-out
beyond the plan's rate and the loop's integrator adds none; predicted more than ``below_m`` under it, a reel-in
of ``gain`` per metre; what it takes from the loop's rate goes into Δl (``TipHeightLoop.absorb``: the
length loop would otherwise pay it back out and hold the tip under its height).  Nonlinear and one-sided, like a floor: it does not act on a tip that hangs at or
above its commanded height, so the linearised loop below is the loop there.

``closed_loop_matrix``: the loop linearised about a steady hang — the payload on a spring of natural
frequency ω_b and damping ζ_b whose anchor moves down with l, the winch a first-order lag τ_w on the
rate command, the tension measurement delayed by d (first-order Padé), the tension's slow part a
first-order low-pass.  Its eigenvalues decide stability (tests/test_deliver_tip_height.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TipHeightGains", "TipHeightLoop", "SinkGuard", "closed_loop_matrix", "max_real_eig"]


@dataclass(frozen=True)
class TipHeightGains:
    k_i: float = 0.3             # integral of the height error [1/s]
    k_a: float = 0.5             # reel rate per payload acceleration [s]
    k_l: float = 0.3             # inner length loop [1/s]
    tension_tau_s: float = 3.0   # low-pass of the tension's slow part [s]
    max_offset_m: float = 30.0   # |Δl| bound [m]
    omega_b: float = 1.5         # the bounce's frequency the damping term's clip is sized for [rad/s]


class TipHeightLoop:
    """The law of the module docstring for one dwell.  ``rate_max`` [m/s], ``accel_max`` [m/s²] the
    winch's limits; ``l_range`` (l_min, l_max) of the upper link [m]; ``mass_kg`` the mass the line's
    tension accelerates (payload + line)."""

    def __init__(self, gains, rate_max, accel_max, l_range, mass_kg):
        self.g = gains
        self.rate_max = float(rate_max)
        self.damp_max = float(accel_max) / gains.omega_b
        self.l_min, self.l_max = (float(v) for v in l_range)
        self.mass = float(mass_kg)
        self.offset = 0.0          # Δl [m]
        self.dt = 0.0              # the last step [s]
        self.t_slow = None         # T_slow [N]
        self._t = None

    def rate(self, t, z_tip, z_ref, tension_N, l_meas, l_plan, l1dot_plan, dzdl=1.0, hold=False):
        """Reel rate [m/s] at sim time t [s] from the measured tip height [m], its reference [m], the
        top tension [N], the measured and planned upper-link length [m] and the planned rate [m/s];
        ``hold``: the integrator does not add pay-out (SinkGuard)."""
        g = self.g
        dt = 0.0 if self._t is None else max(0.0, min(0.5, t - self._t))
        self._t = t
        self.dt = dt
        if self.t_slow is None:
            self.t_slow = float(tension_N)
        self.t_slow += (float(tension_N) - self.t_slow) * min(1.0, dt / g.tension_tau_s)
        a_tip = (float(tension_N) - self.t_slow) / self.mass
        damp = max(-self.damp_max, min(self.damp_max, g.k_a * a_tip))
        raw = l1dot_plan + g.k_l * (l_plan + self.offset - l_meas) + damp
        rate = max(-self.rate_max, min(self.rate_max, raw))
        err = (z_tip - z_ref) / max(0.3, float(dzdl))     # > 0: too high -> more line
        at_limit = (l_meas >= self.l_max - 0.05 and err > 0) or (l_meas <= self.l_min + 0.05 and err < 0)
        if rate == raw and not at_limit and not (hold and err > 0):
            self.offset = max(-g.max_offset_m, min(g.max_offset_m, self.offset + g.k_i * err * dt))
        return rate


    def absorb(self, rate_less):
        """Take ``rate_less`` [m/s] (< 0: reeled in) that another law (SinkGuard) commanded beyond this
        loop's rate over the last step into Δl, so that the length loop does not pay it back out."""
        self.offset = max(-self.g.max_offset_m, min(self.g.max_offset_m, self.offset + rate_less * self.dt))


class SinkGuard:
    """The near-ground guard of the module docstring; ``update`` once per winch command, then ``apply``."""

    def __init__(self, lead_s=2.0, tau_s=0.5, below_m=2.0, gain=1.0):
        self.lead_s, self.tau_s, self.below_m, self.gain = float(lead_s), float(tau_s), float(below_m), float(gain)
        self.vz = 0.0              # low-passed tip vertical velocity [m/s, up]
        self._last = None          # (t, z_tip)

    def update(self, t, z_tip):
        """Feed the measured tip height [m] at sim time t [s]; returns the predicted height [m]."""
        if self._last is not None and t > self._last[0]:
            dt = t - self._last[0]
            v = (z_tip - self._last[1]) / dt
            self.vz += (v - self.vz) * min(1.0, dt / self.tau_s)
        self._last = (float(t), float(z_tip))
        return float(z_tip) + min(self.vz, 0.0) * self.lead_s

    def holds(self, z_pred, z_cmd):
        """True when the tip is predicted below its commanded height: no pay-out (nor integrated)."""
        return z_pred < z_cmd

    def apply(self, rate, rate_plan, z_pred, z_cmd, dzdl=1.0):
        """The reel rate [m/s] with the guard (positive pays out)."""
        if not self.holds(z_pred, z_cmd):
            return rate
        rate = min(rate, rate_plan)
        low = z_cmd - self.below_m - z_pred
        if low > 0.0:
            rate -= self.gain * low / max(0.3, float(dzdl))
        return rate


def closed_loop_matrix(gains, omega_b=1.5, zeta_b=0.0, tau_w=0.3, delay_s=0.2):
    """A of ẋ = A x, the loop linearised about a steady hang (module docstring).

    x = [z, w, l, r, Δl, q, s]: tip height [m] and its rate w [m/s] about the hang, the length l [m]
    and its rate r [m/s] about the plan's, Δl [m], the Padé state q of the measured acceleration
    [m/s²] and the low-passed acceleration s [m/s²] (T_slow / m):
        ż = w,  ẇ = a = −ω_b² (z + l) − 2 ζ_b ω_b w         (the anchor moves down by l)
        l̇ = r,  ṙ = (k_l (Δl − l) + k_a (a_m − s) − r) / τ_w
        Δl̇ = k_i z,   a_m = 2 q − a,  q̇ = (2 / d)(a − q),   ṡ = (a_m − s) / τ_T"""
    g = gains
    w2, c, p = omega_b ** 2, 2.0 * zeta_b * omega_b, 2.0 / delay_s
    n = 7
    e = np.eye(n)
    acc = -w2 * (e[0] + e[2]) - c * e[1]
    a_m = 2.0 * e[5] - acc
    A = np.zeros((n, n))
    A[0] = e[1]
    A[1] = acc
    A[2] = e[3]
    A[3] = (g.k_l * (e[4] - e[2]) + g.k_a * (a_m - e[6]) - e[3]) / tau_w
    A[4] = g.k_i * e[0]
    A[5] = p * (acc - e[5])
    A[6] = (a_m - e[6]) / g.tension_tau_s
    return A


def max_real_eig(A):
    """The largest real part of A's eigenvalues [1/s] (< 0: asymptotically stable)."""
    return float(np.max(np.linalg.eigvals(A).real))
