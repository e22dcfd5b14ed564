"""The companion's own estimate of the mean wind, from air data and ground velocity.

Measurements (MAVLink, vehicle = system 1; paper frame x N, y E, z up, towcable/frames.py):
  * VFR_HUD.airspeed: the true airspeed V_a [m/s] (docs/protocol.md);
  * ATTITUDE roll, pitch, yaw [rad]: the body axes.  With no sideslip (the model's assumption, paper
    §2) the air velocity lies in the body x-z plane: its component along the body y axis is zero;
  * LOCAL_POSITION_NED vx, vy, vz: the ground (inertial) velocity v_g [m/s];
  * optionally WIND_COV (the vehicle's own estimate, NED, with its accuracy): ``fuse_vehicle``.

State: the horizontal wind w = [w_N, w_E] [m/s, velocity of the air].  Its vertical component is
held at the prior's: the sideslip and the airspeed do not separate it from the angle of attack.
An extended Kalman filter (the airspeed + synthetic-sideslip fusion of autopilot EKFs):

    predict     w_k = w_{k-1} + n,   n ~ N(0, q^2 dt I)        (a random walk: the mean wind drifts)
    v_a = v_g - w                                            (air velocity, 3-vector)
    airspeed    z_1 = |v_a| + e_1,              e_1 ~ N(0, sigma_V^2)
                H_1 = -v_a,h^T / |v_a|
    sideslip    z_2 = 0 = y_b . v_a / |v_a| + e_2,   e_2 ~ N(0, sigma_beta^2)   (synthetic: beta = 0)
                H_2 = -(y_b,h - (y_b . v_a) v_a,h / |v_a|^2)^T / |v_a|
    vehicle     z_3 = w_vehicle,h + e_3,        e_3 ~ N(0, s^2 I), s = WIND_COV horiz_accuracy
                (or var_horiz, or 1 m/s), times ``vehicle_weight``^-1/2

(y_b the body y axis, ",h" the horizontal part), updated in Joseph form, once per
airspeed sample (at the aircraft position that follows it, with the newest attitude).

Steady state (straight, level, wings-level flight): H_1 and H_2 are orthogonal (along and across
the air velocity), so each axis is a scalar random-walk filter with Q = q^2 dt and R = sigma_V^2
along, R = (V_a sigma_beta)^2 across:

    P^- = (Q + sqrt(Q^2 + 4 Q R)) / 2,   K = P^- / (P^- + R),   P^+ = K R

A constant wind seen through white measurement noise is then estimated with error variance
K R / (2 - K) per axis, and an initial error decays as (1 - K)^k: time constant
tau = -dt / ln(1 - K) (``steady_state``; tests/test_wind.py checks both).  From a wide prior the
filter first converges like a least-squares fit (its gain falls as 1/k), then settles at K.  The
default walk (q = 0.005 m/s/sqrt(s); sigma_V = 1 m/s, sigma_beta = 0.03 rad, 20 Hz airspeed,
V_a = 50 m/s) makes it a slow one, tau = 45 s along and 67 s across the track: nearly the mean of
the flight so far, not the local gusts (the tip-bias loop of the flight absorbs a steady error of
the model's wind, a wandering one it follows late: docs/flight.md).  Turbulence is coloured, not
white: its share of the error does not average out as fast as white noise.

``restart(after_t)`` starts the filter afresh from its prior (the flight calls it when the
telemetry is re-phased under lockstep, with the estimator's restart: what was fused before depended
on when the companion connected, so it is forgotten); messages stamped at or before ``after_t`` are
ignored from then on (what a link latency still delivers from before).

All times are the vehicle's sim time [s].  Thread-safe: fed by the link's receive thread (``feed``),
read by the others (``at``, ``latest``).
"""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from . import setpoints as sp

__all__ = ["WindEstimator", "WindEstimate", "steady_state"]


@dataclass(frozen=True)
class WindEstimate:
    t: float                      # sim time [s]
    wind: tuple                   # (w_N, w_E, w_up) [m/s, velocity of the air, paper frame]
    std: tuple                    # 1-sigma of (w_N, w_E) [m/s]
    samples: int                  # airspeed samples fused so far
    nis: float = float("nan")     # normalised innovation squared of the last air-data update (2 dof)


def _stamp(msg, typ):
    """The sim time [s] a message is stamped with; VFR_HUD has none: +inf (never ignored by its stamp:
    it is dropped until a stamped message sets the newest time seen)."""
    if typ in ("ATTITUDE", "LOCAL_POSITION_NED"):
        return msg.time_boot_ms * 1e-3
    if typ == "WIND_COV":
        return msg.time_usec * 1e-6
    return math.inf


def steady_state(q, dt, R):
    """(K, P^+, constant-wind error variance, tau [s]) of the scalar random-walk filter (module docstring)."""
    Q = q * q * dt
    Pm = 0.5 * (Q + math.sqrt(Q * Q + 4.0 * Q * R))
    K = Pm / (Pm + R)
    return K, K * R, K * R / (2.0 - K), -dt / math.log(1.0 - K)


class WindEstimator:
    """The mean-wind EKF (module docstring).  ``prior``: the wind the companion is told [m/s, paper
    frame] (its scenario's: calm or a forecast); ``prior_std_mps``: its 1-sigma per horizontal axis."""

    def __init__(self, prior=(0.0, 0.0, 0.0), prior_std_mps=5.0, walk_mps_per_sqrt_s=0.005, airspeed_std_mps=1.0,
                 sideslip_std_rad=0.03, fuse_vehicle=False, vehicle_weight=1.0, vehicle_sysid=1, min_airspeed_mps=10.0):
        self.prior = np.asarray(prior, float)
        self.prior_std = float(prior_std_mps)
        self.q = float(walk_mps_per_sqrt_s)
        self.R_V = float(airspeed_std_mps) ** 2
        self.R_b = float(sideslip_std_rad) ** 2
        self.fuse_vehicle = bool(fuse_vehicle)
        self.vehicle_weight = float(vehicle_weight)
        self.vsys = vehicle_sysid
        self.min_airspeed = float(min_airspeed_mps)
        self._lock = threading.Lock()
        self._ignore_to = None        # messages stamped at or before this are ignored [s sim] (restart)
        self.nis = deque(maxlen=100000)   # NIS of every air-data update (2 dof)
        self._hist = deque(maxlen=4000)   # WindEstimate, oldest first
        self._reset(0.0)

    def _reset(self, t):
        """The filter at its prior, as of sim time t [s] (a prior estimate stamped t in the history)."""
        self.w = self.prior[:2].copy()
        self.w_up = float(self.prior[2])
        self.P = np.eye(2) * self.prior_std ** 2
        self._t = None                # time of the filter state [s]
        self._t_seen = None           # newest vehicle time stamp seen [s]
        self._att = None              # (t, roll, pitch, yaw)
        self._tas = None              # (t, airspeed) not yet fused
        self.samples = 0
        self.vehicle_samples = 0
        self._hist.append(self._estimate(t, float("nan")))

    def restart(self, after_t=None):
        """Start afresh from the prior (module docstring): what was fused so far is forgotten, the
        estimates made so far stay in the history; messages stamped at or before ``after_t`` [s sim]
        are ignored from now on.  The prior holds from the newest time seen (or ``after_t``) on."""
        with self._lock:
            t = max([x for x in (self._t_seen, self._t, after_t, self._hist[-1].t) if x is not None])
            self._ignore_to = None if after_t is None else float(after_t)
            self._reset(t)

    # ------------------------------------------------------------------ MAVLink
    def feed(self, msg):
        """One MAVLink message (others than the vehicle's ATTITUDE, VFR_HUD, LOCAL_POSITION_NED and
        WIND_COV are ignored).  Returns the new :class:`WindEstimate` when one was made, else None."""
        if msg.get_srcSystem() != self.vsys:
            return None
        typ = msg.get_type()
        if self._ignore_to is not None and _stamp(msg, typ) <= self._ignore_to:
            return None
        if typ == "ATTITUDE":
            self._t_seen = msg.time_boot_ms * 1e-3
            self._att = (self._t_seen, msg.roll, msg.pitch, msg.yaw)
        elif typ == "VFR_HUD":            # no time stamp of its own: the newest vehicle time
            if self._t_seen is not None:
                self._tas = (self._t_seen, float(msg.airspeed))
        elif typ == "LOCAL_POSITION_NED":
            t = msg.time_boot_ms * 1e-3
            self._t_seen = t if self._t_seen is None else max(self._t_seen, t)
            return self.update_air_data(t, (msg.vx, msg.vy, -msg.vz))
        elif typ == "WIND_COV" and self.fuse_vehicle:
            acc = float(msg.horiz_accuracy) if msg.horiz_accuracy > 0 else float(msg.var_horiz)
            return self.update_vehicle(msg.time_usec * 1e-6, (msg.wind_x, msg.wind_y), acc if acc > 0 else 1.0)
        return None

    def set_attitude(self, t, roll, pitch, yaw):
        self._t_seen = t
        self._att = (t, roll, pitch, yaw)

    def set_airspeed(self, t, airspeed_mps):
        self._tas = (t, float(airspeed_mps))

    # ------------------------------------------------------------------ updates
    def update_air_data(self, t, v_ground, max_age_s=0.1):
        """Fuse the pending airspeed sample with the ground velocity ``v_ground`` [m/s, paper frame]
        at sim time t and the newest attitude (both within ``max_age_s`` of t)."""
        if self._tas is None or self._att is None:
            return None
        tv, tas = self._tas
        ta, roll, pitch, yaw = self._att
        if abs(t - tv) > max_age_s or abs(t - ta) > max_age_s or tas < self.min_airspeed:
            return None
        self._tas = None
        C_bn = sp.dcm_from_euler(roll, pitch, yaw)
        yb = C_bn[1].copy()
        yb[2] = -yb[2]                       # body y axis in the paper frame (z up)
        with self._lock:
            self._predict(t)
            v_a = np.asarray(v_ground, float) - np.array([self.w[0], self.w[1], self.w_up])
            Va = float(np.linalg.norm(v_a))
            s = float(yb @ v_a)
            H = np.vstack([-v_a[:2] / Va, -(yb[:2] - s * v_a[:2] / Va ** 2) / Va])
            nu = np.array([tas - Va, 0.0 - s / Va])
            R = np.diag([self.R_V, self.R_b])
            S = H @ self.P @ H.T + R
            nis = float(nu @ np.linalg.solve(S, nu))
            self._correct(H, nu, R)
            self.samples += 1
            self.nis.append(nis)
            e = self._estimate(t, nis)
            self._hist.append(e)
        return e

    def update_vehicle(self, t, wind_ne, accuracy_mps):
        """Fuse the vehicle's own estimate (N, E) [m/s] of 1-sigma ``accuracy_mps`` per axis."""
        with self._lock:
            self._predict(t)
            R = np.eye(2) * float(accuracy_mps) ** 2 / max(self.vehicle_weight, 1e-9)
            self._correct(np.eye(2), np.asarray(wind_ne, float) - self.w, R)
            self.vehicle_samples += 1
            e = self._estimate(t, float("nan"))
            self._hist.append(e)
        return e

    def _predict(self, t):
        if self._t is not None and t > self._t:
            self.P = self.P + np.eye(2) * self.q ** 2 * (t - self._t)
        self._t = t if self._t is None else max(self._t, t)

    def _correct(self, H, nu, R):
        """The EKF update (Joseph form) with Jacobian H, innovation nu and noise covariance R."""
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        self.w = self.w + K @ nu
        A = np.eye(2) - K @ H
        self.P = A @ self.P @ A.T + K @ R @ K.T

    def _estimate(self, t, nis):
        return WindEstimate(t=float(t), wind=(float(self.w[0]), float(self.w[1]), self.w_up),
                            std=(math.sqrt(self.P[0, 0]), math.sqrt(self.P[1, 1])), samples=self.samples, nis=nis)

    # ------------------------------------------------------------------ queries
    def at(self, t) -> WindEstimate:
        """The newest estimate made at or before sim time t (the prior before any)."""
        with self._lock:
            for e in reversed(self._hist):
                if e.t <= t + 1e-9:
                    return e
            return self._hist[0]

    def wind_at(self, t) -> np.ndarray:
        """The wind [m/s, paper frame] estimated at or before sim time t."""
        return np.asarray(self.at(t).wind, float)

    @property
    def latest(self) -> WindEstimate:
        with self._lock:
            return self._hist[-1]
