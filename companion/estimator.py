"""State estimate: the model's state zeta of eq. (28) (n links, 4n + 10 states) from telemetry.

Sources (MAVLink, NED; converted to the paper frame x N, y E, z up, towcable/frames.py):
  * vehicle (sysid 1) LOCAL_POSITION_NED  -> x, y, z [m]; V [m/s], gamma, chi [rad] of the inertial
    velocity (eqs 7-9: V = |v|, gamma = asin(vz_up / V), chi = atan2(vE, vN));
  * vehicle ATTITUDE (roll, pitch, yaw) + the air-velocity direction (inertial velocity minus the
    scenario's wind) -> alpha, mu by the no-sideslip kinematics (companion/setpoints.py,
    ``path_from_euler``: alpha = atan2(w, u) of the air velocity in body axes, mu the roll of the
    wind axes); the residual sideslip beta is kept as a diagnostic;
  * vehicle WINCH_STATUS -> l1 = line_length - sum(lower links) [m], l1dot = speed [m/s]
    (positive paying out), tension [kg -> N] (diagnostic);
  * payload (sysid 2) LOCAL_POSITION_NED -> cable tip position, extrapolated with its own velocity
    to the time stamp of the aircraft's position.

The cable's inner nodes are not observed.  How they are estimated (``place_nodes``):
  1. A *prior shape* is taken from the model's equilibrium (companion.model.equilibrium.trim at the
     scenario's start): each node's offset from the aircraft in the heading frame (forward, right,
     up), re-rotated to the current heading chi.  Without an equilibrium a straight cable trailing
     45 deg down and back is used.
  2. The link angles are then corrected by Gauss-Newton steps of minimum norm in angle space,
     delta = J^T (J J^T)^-1 (tip_measured - tip(angles)), until the model's tip (eqs 2-3 and 34-36)
     equals the measured tip (to < 1 mm).  The 3 tip equations fix 3 of the 2n angles; the other
     2n - 3 (for the paper's 2 links: the rotation of the joint about the aircraft-tip chord) are the
     ones closest to the prior shape.
  3. The truth cable is elastic and bowed; if the measured aircraft-tip distance exceeds what the
     rigid links can reach (sum of lengths, less 0.1 %), the excess is added to l1 so that the tip is
     still matched (``Estimate.stretch_m`` reports it).
Link angle rates come from a least-squares line through the angles of the last ``rate_window_s``
of sim time (a finite difference filtered over the window; its lag is half the window).

Model-consistent state and tip bias (offset-free planning, ``Estimate.zeta_model``, ``tip_bias``):
the tip-matched cable above is the best *geometric* estimate, but the 2-link model's cable does
not hang like the true, continuous, elastic one (in the paper scenario's steady tow the true tip
is ~8 m higher and ~8 m further back than the model's equilibrium tip), so planning from it makes
the model's cable swing towards its own shape and every replan is surprised in the same direction.
With a model (``from_model``) the estimator therefore also runs a *shadow* of the model's cable:
its link angles and rates are integrated with the model's own f (RK4, every aircraft update)
while the aircraft states (x, y, z, V, gamma, chi, alpha, mu), l1 and l1dot are reset to the
measured ones at every step (l1ddot from the winch speed, eta the throttle last commanded or the
trim).  It starts in the model's equilibrium at the first measured state.  The difference
``tip_bias = measured tip - model tip(zeta_model)`` is the output disturbance: the flight plans
from ``zeta_model`` towards ``target - tip_bias`` (offset-free MPC), so a slowly varying model
error is removed at every replan.  ``tip_bias_slow`` is that bias low-passed (first order, time
constant ``bias_tau_s`` = 3 s of sim time): a gust swings the true cable while the shadow, driven by
the mean wind, does not, so the raw bias jumps and then decays as the cable swings back; aiming with
it chases the swing (measured, paper scenario, 8 m/s gust across the track for 3 s: miss 11.2 m with
the raw bias, 4.2 m low-passed, 5.7 m open loop; without a gust 0.75-0.86 m raw, 0.94-1.20 m low-passed).

Payload position loss (the tracker's GPS; docs/protocol.md fault injection): while the newest
payload position is older than ``payload_stale_s`` (0.3 s; it comes at 20 Hz) and the shadow model
runs, the tip is *propagated by the model*: tip = model tip(zeta_model) + the last tip bias measured
with a fresh payload position (the shadow cable is integrated from the measured aircraft states as
always); ``extra["tip_source"]`` is "model" then ("payload" otherwise, "extrapolated" without a model:
the last position moved with its velocity), ``extra["payload_age_s"]`` the age [s].  The flight
decides how long that is trusted (companion/flight.py).

All times are the vehicle's sim time [s] (time_boot_ms / time_usec of the messages).
"""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from . import setpoints as sp
from .model import state_index  # noqa: F401  (re-exported: the layout of eq. 28)
from .model.cable import G

__all__ = ["Estimator", "Estimate", "state_index", "link_unit", "link_geometry", "place_nodes",
           "angles_from_nodes"]


def link_unit(th, ph):
    """e_j (eqs 2-3): unit vector along link j pointing up the cable; element-wise for arrays of
    angles (3 x K for K samples)."""
    return np.array([np.sin(th), np.cos(th) * np.sin(ph), np.cos(th) * np.cos(ph)])


def link_geometry(r0, lengths, thetas, phis):
    """Node positions [r0, r1, ..., rn] (3 x (n+1), paper frame) by eqs 1-3."""
    out = [np.asarray(r0, float)]
    for l, th, ph in zip(lengths, thetas, phis):
        out.append(out[-1] - l * link_unit(th, ph))
    return np.array(out).T


def angles_from_nodes(nodes):
    """(thetas, phis) of the links between consecutive nodes (3 x (n+1))."""
    th, ph = [], []
    for j in range(nodes.shape[1] - 1):
        d = nodes[:, j] - nodes[:, j + 1]
        e = d / np.linalg.norm(d)
        th.append(math.asin(max(-1.0, min(1.0, e[0]))))
        ph.append(math.atan2(e[1], e[2]))
    return np.array(th), np.array(ph)


def _heading_frame(chi):
    return (np.array([math.cos(chi), math.sin(chi), 0.0]), np.array([-math.sin(chi), math.cos(chi), 0.0]),
            np.array([0.0, 0.0, 1.0]))


def place_nodes(r0, tip, lengths, prior_thetas, prior_phis, iters=8, tol=1e-4):
    """Link angles that put the model's tip on ``tip``, closest (min-norm steps) to the prior.

    Returns (thetas, phis, lengths_used, residual_m).  lengths_used[0] is stretched if the tip
    is out of reach of the rigid links (module docstring, step 3)."""
    lengths = [float(l) for l in lengths]
    r0 = np.asarray(r0, float)
    tip = np.asarray(tip, float)
    chord = float(np.linalg.norm(tip - r0))
    reach = 0.999 * sum(lengths)
    if chord > reach:
        lengths[0] += chord - reach
    n = len(lengths)
    a = np.empty(2 * n)
    a[0::2], a[1::2] = prior_thetas, prior_phis
    res = np.inf
    for _ in range(iters):
        th, ph = a[0::2], a[1::2]
        t = r0.copy()
        J = np.zeros((3, 2 * n))
        for j in range(n):
            c, s, cp, sp_ = math.cos(th[j]), math.sin(th[j]), math.cos(ph[j]), math.sin(ph[j])
            t -= lengths[j] * np.array([s, c * sp_, c * cp])
            J[:, 2 * j] = -lengths[j] * np.array([c, -s * sp_, -s * cp])
            J[:, 2 * j + 1] = -lengths[j] * np.array([0.0, c * cp, -c * sp_])
        r = tip - t
        res = float(np.linalg.norm(r))
        if res < tol:
            break
        a += J.T @ np.linalg.solve(J @ J.T + 1e-9 * np.eye(3), r)
    return a[0::2].copy(), a[1::2].copy(), lengths, res


@dataclass
class Estimate:
    t: float                      # sim time of the estimate [s]
    zeta: np.ndarray              # eq 28 state
    tip: np.ndarray               # measured tip (paper frame) [m]
    nodes: np.ndarray             # 3 x (n+1) estimated node positions [m]
    beta: float                   # residual sideslip [rad] (model assumes 0)
    tension_N: float              # WINCH_STATUS tension [N]
    stretch_m: float              # l1 added to reach the measured tip [m]
    valid: bool = True
    zeta_model: np.ndarray = None  # shadow model state (module docstring), or None
    tip_bias: np.ndarray = None    # measured tip - model tip of zeta_model [m, paper frame]
    tip_bias_slow: np.ndarray = None  # tip_bias low-passed (time constant bias_tau_s) [m]
    extra: dict = field(default_factory=dict)


class Estimator:
    """Feeds on MAVLink messages (``feed``, from the link's receive thread) and keeps the latest
    :class:`Estimate` (``latest``, thread-safe).  ``lower_lengths`` = [l2, ..., ln] [m]."""

    def __init__(self, n, lower_lengths, wind_xyz_up=(0.0, 0.0, 0.0), index=None, prior_nodes=None,
                 prior_heading=0.0, rate_window_s=0.5, vehicle_sysid=1, payload_sysid=2, bias_tau_s=3.0):
        self.n = int(n)
        self.lower = [float(l) for l in lower_lengths]
        if len(self.lower) != self.n - 1:
            raise ValueError(f"need {self.n - 1} lower link lengths (got {len(self.lower)})")
        self.wind = np.asarray(wind_xyz_up, float)
        self.index = index or state_index(self.n)
        self.nx = 4 * self.n + 10
        self.rate_window_s = float(rate_window_s)
        self.vsys, self.psys = vehicle_sysid, payload_sysid
        self._lock = threading.Lock()
        self._att = None       # (t, roll, pitch, yaw)
        self._winch = None     # (t, length, speed, tension_kg)
        self._pay = None       # (t, pos(3), vel(3)) paper frame
        self._hist = deque()   # (t, angles(2n))
        self._latest = None
        self._past = deque(maxlen=1000)      # recent estimates, oldest first (``at``)
        self._last_t = -1.0
        self.set_prior(prior_nodes, prior_heading)
        self.model_f = None            # shadow model (from_model)
        self.model_tip = None
        self.trim_fn = None
        self.trim_eta = 0.3                  # throttle assumed before any is commanded (from_model: the trim's)
        self._eta_cmds = deque(maxlen=256)   # (stamp [s sim], throttle) commanded (command_throttle)
        self._shadow = None            # (t, zeta) of the shadow model
        self._prev_speed = None
        self.payload_stale_s = 0.3     # payload position older than this: tip from the model [s]
        self._bias_hold = None         # last tip bias measured with a fresh payload position [m]
        self.bias_tau_s = float(bias_tau_s)
        self._bias_slow = None         # (t, low-passed tip bias)

    # ---------------------------------------------------------------- prior shape
    def set_prior(self, nodes=None, heading=0.0):
        """Prior cable shape: node offsets (3 x (n+1), paper frame) of an equilibrium flown at
        ``heading`` [rad]; stored in the heading frame (forward, right, up)."""
        if nodes is None:
            total = sum(self.lower) + 300.0
            s = np.linspace(0.0, total, self.n + 1)
            off = np.vstack([-s / math.sqrt(2), np.zeros_like(s), -s / math.sqrt(2)])
        else:
            nodes = np.asarray(nodes, float)
            off = nodes - nodes[:, :1]
            f, r, u = _heading_frame(heading)
            off = np.vstack([f @ off, r @ off, u @ off])
        self._prior_off = off

    def _prior_angles(self, chi, r0):
        f, r, u = _heading_frame(chi)
        nodes = r0[:, None] + np.outer(f, self._prior_off[0]) + np.outer(r, self._prior_off[1]) \
            + np.outer(u, self._prior_off[2])
        return angles_from_nodes(nodes)

    @classmethod
    def from_model(cls, model, equilibrium=None, wind_xyz_up=(0.0, 0.0, 0.0), shadow=True, **kw):
        nodes = heading = None
        if equilibrium is not None:
            nodes, heading = np.asarray(equilibrium.nodes, float), math.radians(equilibrium.heading_deg)
        self = cls(model.n, model.lower_lengths, wind_xyz_up, index=model.index, prior_nodes=nodes,
                   prior_heading=heading or 0.0, **kw)
        if shadow:
            import casadi as ca
            # own copies: CasADi evaluation from this (receive) thread and the planner's at once
            self.model_f = ca.Function.deserialize(model.f.serialize())
            self.model_tip = ca.Function.deserialize(model.tip.serialize())
            from .model.equilibrium import trim

            def trim_fn(V, z, chi_deg, xy):
                return trim(model, V, z, chi_deg, xy, check_limits=False)
            self.trim_fn = trim_fn
            self.trim_eta = float(equilibrium.u[1]) if equilibrium is not None else 0.3
        return self

    # ---------------------------------------------------------------- inputs
    def feed(self, msg):
        """One MAVLink message (any type; those not used are ignored).  Returns the new
        :class:`Estimate` when an aircraft position completed one, else None."""
        typ = msg.get_type()
        src = msg.get_srcSystem()
        if src == self.vsys:
            if typ == "ATTITUDE":
                self._att = (msg.time_boot_ms * 1e-3, msg.roll, msg.pitch, msg.yaw)
            elif typ == "WINCH_STATUS":
                self._winch = (msg.time_usec * 1e-6, msg.line_length, msg.speed, msg.tension)
            elif typ == "LOCAL_POSITION_NED":
                return self.update_aircraft(msg.time_boot_ms * 1e-3, (msg.x, msg.y, msg.z),
                                            (msg.vx, msg.vy, msg.vz))
        elif src == self.psys and typ == "LOCAL_POSITION_NED":
            self.update_payload(msg.time_boot_ms * 1e-3, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz))
        return None

    def update_attitude(self, t, roll, pitch, yaw):
        self._att = (t, roll, pitch, yaw)

    def update_winch(self, t, line_length, speed, tension_kg):
        self._winch = (t, line_length, speed, tension_kg)

    def update_payload(self, t, pos_ned, vel_ned):
        self._pay = (t, np.array([pos_ned[0], pos_ned[1], -pos_ned[2]], float),
                     np.array([vel_ned[0], vel_ned[1], -vel_ned[2]], float))

    def update_aircraft(self, t, pos_ned, vel_ned):
        """Aircraft position/velocity (NED) at sim time t: builds the estimate for t."""
        if self._att is None or self._winch is None or self._pay is None:
            return None
        if t <= self._last_t:
            return None
        self._last_t = t
        r0 = np.array([pos_ned[0], pos_ned[1], -pos_ned[2]], float)
        v = np.array([vel_ned[0], vel_ned[1], -vel_ned[2]], float)
        V = float(np.linalg.norm(v))
        gamma = math.asin(max(-1.0, min(1.0, v[2] / V))) if V > 1e-6 else 0.0
        chi = math.atan2(v[1], v[0])
        _, ga, ca_ = sp.air_angles(V, gamma, chi, self.wind)
        _, roll, pitch, yaw = self._att
        alpha, mu, beta = sp.path_from_euler(roll, pitch, yaw, ga, ca_)
        tw, length, speed, tension_kg = self._winch
        tp, ppos, pvel = self._pay
        tip = ppos + pvel * (t - tp)
        l1 = float(length) - sum(self.lower)
        ix = self.index
        # the measured part of the state (the cable angles and rates follow from the tip below)
        z = np.zeros(self.nx)
        z[ix["x"]], z[ix["y"]], z[ix["z"]] = r0
        z[ix["V"]], z[ix["gamma"]], z[ix["chi"]] = V, gamma, chi
        z[ix["alpha"]], z[ix["mu"]] = alpha, mu
        z[ix["l1"]], z[ix["l1dot"]] = l1, float(speed)
        zm = None
        source = "payload"
        if t - tp > self.payload_stale_s:
            source = "extrapolated"
            if self.model_f is not None and self._bias_hold is not None and self._shadow is not None:
                # payload position lost: the shadow model's tip plus the last measured bias
                zm = self._shadow_step(t, z, l1, float(speed))
                tip = np.asarray(self.model_tip(zm)).ravel() + self._bias_hold
                source = "model"
        lengths = [l1] + self.lower
        pth, pph = self._prior_angles(chi, r0)
        th, ph, used, res = place_nodes(r0, tip, lengths, pth, pph)
        ang = np.empty(2 * self.n)
        ang[0::2], ang[1::2] = th, ph
        self._hist.append((t, ang))
        while self._hist and self._hist[0][0] < t - self.rate_window_s:
            self._hist.popleft()
        rates = self._rates()
        z[ix["theta"]], z[ix["phi"]] = th, ph
        z[ix["l1"]] = used[0]
        z[ix["thetadot"]], z[ix["phidot"]] = rates[0::2], rates[1::2]
        bias = None
        if source == "model":
            bias = self._bias_hold.copy()
        elif self.model_f is not None:
            zm = self._shadow_step(t, z, float(length) - sum(self.lower), float(speed))
            bias = tip - np.asarray(self.model_tip(zm)).ravel()
            if source == "payload":
                self._bias_hold = bias.copy()
        slow = None
        if bias is not None:
            if self._bias_slow is None or self.bias_tau_s <= 0:
                slow = bias.copy()
            else:
                t0b, b0 = self._bias_slow
                a = 1.0 - math.exp(-max(t - t0b, 0.0) / self.bias_tau_s)
                slow = b0 + a * (bias - b0)
            self._bias_slow = (t, slow)
        est = Estimate(t=t, zeta=z, tip=tip, nodes=link_geometry(r0, used, th, ph), beta=beta,
                       tension_N=float(tension_kg) * G, stretch_m=used[0] - l1,
                       valid=len(self._hist) >= 3, zeta_model=zm, tip_bias=bias, tip_bias_slow=slow,
                       extra={"tip_residual_m": res, "payload_age_s": t - tp, "winch_age_s": t - tw,
                              "tip_source": source})
        with self._lock:
            self._latest = est
            self._past.append(est)
        return est

    _AIRCRAFT = ("x", "y", "z", "V", "gamma", "chi", "alpha", "mu")

    def _shadow_step(self, t, z_meas, l1, speed):
        """Advance the shadow model's cable to t (module docstring); returns its full state."""
        ix = self.index
        cable = ix["theta"] + ix["phi"] + ix["thetadot"] + ix["phidot"]
        if self._shadow is None:
            try:
                eq = self.trim_fn(z_meas[ix["V"]], z_meas[ix["z"]], math.degrees(z_meas[ix["chi"]]),
                                  (z_meas[ix["x"]], z_meas[ix["y"]]))
                zs = np.asarray(eq.zeta, float).copy()
            except Exception:
                zs = z_meas.copy()
            self._shadow = (t, zs)
            self._prev_speed = (t, speed)
        t0, zs = self._shadow
        zs = zs.copy()
        for k in self._AIRCRAFT:
            zs[ix[k]] = z_meas[ix[k]]
        l1dd = 0.0
        if self._prev_speed is not None and t > self._prev_speed[0]:
            l1dd = (speed - self._prev_speed[1]) / (t - self._prev_speed[0])
        self._prev_speed = (t, speed)
        # the measured l1, l1dot at the start of the step (the step is short: <= 0.1 s)
        zs[ix["l1"]] = l1 - speed * (t - t0)
        zs[ix["l1dot"]] = speed
        eta = self.throttle_at(t0)
        u = np.array([l1dd, eta, 0.0, 0.0])
        dt_total = t - t0
        nsub = max(1, int(math.ceil(dt_total / 0.05)))
        h = dt_total / nsub
        f = self.model_f
        for _ in range(nsub):
            k1 = np.asarray(f(zs, u)).ravel()
            k2 = np.asarray(f(zs + 0.5 * h * k1, u)).ravel()
            k3 = np.asarray(f(zs + 0.5 * h * k2, u)).ravel()
            k4 = np.asarray(f(zs + h * k3, u)).ravel()
            zs = zs + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out = z_meas.copy()
        out[cable] = zs[cable]
        out[ix["l1"]] = l1
        out[ix["l1dot"]] = speed
        self._shadow = (t, out)
        return out

    def _rates(self):
        if len(self._hist) < 3:
            return np.zeros(2 * self.n)
        t = np.array([h[0] for h in self._hist])
        A = np.array([h[1] for h in self._hist])
        tc = t - t.mean()
        den = float(tc @ tc)
        if den <= 0:
            return np.zeros(2 * self.n)
        return tc @ (A - A.mean(axis=0)) / den

    def command_throttle(self, stamp_s, eta):
        """The flight commanded throttle ``eta`` for sim time ``stamp_s`` (the setpoint's stamp)."""
        self._eta_cmds.append((float(stamp_s), float(eta)))

    def throttle_at(self, t):
        """The throttle commanded for sim time t: that of the newest setpoint stamped at or before t
        (so the shadow model does not depend on when the setpoint thread ran); the trim before any."""
        eta = None
        for st, e in reversed(self._eta_cmds):
            if st <= t + 1e-9:
                eta = e
                break
        return eta if eta is not None else self.trim_eta

    def at(self, t) -> Estimate | None:
        """The newest estimate made at or before sim time t (None if there is none kept): what was
        known at t, whenever this is asked — the flight's replans are launched from it, so that
        their input does not depend on thread timing or the host's speed."""
        with self._lock:
            for e in reversed(self._past):
                if e.t <= t + 1e-9:
                    return e
        return None

    @property
    def latest(self) -> Estimate | None:
        with self._lock:
            return self._latest
