"""State estimate: the model's state zeta of eq. (28) (n links, 4n + 10 states) from telemetry.

Sources (MAVLink, NED; converted to the paper frame x N, y E, z up, towcable/frames.py):
  * vehicle (sysid 1) LOCAL_POSITION_NED  -> x, y, z [m]; V [m/s], gamma, chi [rad] of the inertial
    velocity (eqs 7-9: V = |v|, gamma = asin(vz_up / V), chi = atan2(vE, vN));
  * vehicle ATTITUDE (roll, pitch, yaw) + the air-velocity direction (inertial velocity minus the
    wind: the companion's estimate at that time, ``wind_source`` = companion/wind.py, or a constant
    ``wind_xyz_up``; ``Estimate.wind``) -> alpha, mu by the no-sideslip kinematics (companion/setpoints.py,
    ``path_from_euler``: alpha = atan2(w, u) of the air velocity in body axes, mu the roll of the
    wind axes); the residual sideslip beta is kept as a diagnostic;
  * vehicle WINCH_STATUS -> l1 = line_length - sum(lower links) [m], l1dot = speed [m/s]
    (positive paying out), tension [kg -> N] (diagnostic), its status flags (``extra["winch_status"]``,
    MAV_WINCH_STATUS_FLAG bits, None if not given);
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

Model-consistent state and tip bias: with a model (``from_model``) the estimator hands every
measured state, the tip, its velocity and the payload fix's time to its observer (companion/observer.py
``ShadowCable``, or the cable filter companion/cable_ekf.py ``CableEKF``; ``make_observer``), which returns
the model's state (``Estimate.zeta_model``), the tip bias (``tip_bias``, ``tip_bias_slow``) and, while the
payload position is stale (older than ``payload_stale_s``), the tip propagated by the model
(``extra["tip_source"]`` "model"; "payload" otherwise, "extrapolated" without an observer: the last
position moved with its velocity).  ``extra["payload_age_s"]`` is the payload position's age [s]; the
flight decides how long it is trusted (companion/flight/faults.py).  ``extra["tip_vel_mps"]`` is the
payload's last reported velocity [m/s, paper frame] (the winch's tip-height feedback, flight/laws.py).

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
from .model.cable import G, chain_tip_np, node_positions_np

__all__ = ["Estimator", "Estimate", "state_index", "place_nodes", "angles_from_nodes", "make_observer", "OBSERVERS"]

OBSERVERS = ("shadow", "ekf")     # the model-cable observers (``make_observer``)


def make_observer(kind, model, equilibrium=None, bias_tau_s=3.0, **kw):
    """The model-cable observer ``kind``: "shadow" (companion/observer.py ShadowCable, open loop + tip
    bias) or "ekf" (companion/cable_ekf.py CableEKF, its keyword tuning ``kw``)."""
    if kind == "shadow":
        from .observer import ShadowCable
        return ShadowCable(model, equilibrium, bias_tau_s=bias_tau_s)
    if kind == "ekf":
        from .cable_ekf import CableEKF
        return CableEKF(model, equilibrium, bias_tau_s=bias_tau_s, **kw)
    raise ValueError(f"unknown cable observer {kind!r} (one of {', '.join(OBSERVERS)})")


_STAMPED = ("ATTITUDE", "LOCAL_POSITION_NED", "WINCH_STATUS")


def _stamp(msg, typ):
    """The vehicle time [s] of a message of type ``typ`` in _STAMPED."""
    return msg.time_usec * 1e-6 if typ == "WINCH_STATUS" else msg.time_boot_ms * 1e-3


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
    """Link angles that put the model's tip on ``tip``, closest (min-norm steps) to the prior; the
    tip and its Jacobian are companion/model/cable.py's (``chain_tip_np``).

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
        t, J = chain_tip_np(r0, lengths, a)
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
    wind: np.ndarray = None        # the wind the estimate was made with [m/s, paper frame, velocity of the air]
    tip_force_N: np.ndarray = None  # the cable filter's tip force [N, paper frame] (companion/cable_ekf.py), or None


class Estimator:
    """Feeds on MAVLink messages (``feed``, from the link's receive thread) and keeps the latest
    :class:`Estimate` (``latest``, thread-safe).  ``lower_lengths`` = [l2, ..., ln] [m];
    ``observer``: the shadow cable (companion/observer.py) or None; ``wind_source``: an object with
    ``wind_at(t)`` (companion/wind.py ``WindEstimator``), else the constant ``wind_xyz_up``."""

    def __init__(self, n, lower_lengths, wind_xyz_up=(0.0, 0.0, 0.0), index=None, prior_nodes=None,
                 prior_heading=0.0, rate_window_s=0.5, vehicle_sysid=1, payload_sysid=2, observer=None,
                 wind_source=None):
        self.n = int(n)
        self.lower = [float(l) for l in lower_lengths]
        if len(self.lower) != self.n - 1:
            raise ValueError(f"need {self.n - 1} lower link lengths (got {len(self.lower)})")
        self.wind = np.asarray(wind_xyz_up, float)
        self.wind_source = wind_source
        self.index = index or state_index(self.n)
        self.nx = 4 * self.n + 10
        self.rate_window_s = float(rate_window_s)
        self.vsys, self.psys = vehicle_sysid, payload_sysid
        self._lock = threading.Lock()
        self._att = None       # (t, roll, pitch, yaw)
        self._winch = None     # (t, length, speed, tension_kg, status flags or None)
        self._pay = None       # (t, pos(3), vel(3)) paper frame
        self._hist = deque()   # (t, angles(2n))
        self._latest = None
        self._past = deque(maxlen=1000)      # recent estimates, oldest first (``at``)
        self._last_t = -1.0
        self.set_prior(prior_nodes, prior_heading)
        self.observer = observer
        self.trim_eta = observer.trim_eta if observer is not None else 0.3   # throttle before any is commanded
        self._eta_cmds = deque(maxlen=256)   # (stamp [s sim], throttle) commanded (command_throttle)
        self.payload_stale_s = 0.3     # payload position older than this: tip from the model [s]
        self._restart_observer = False
        self._ignore_to = None         # telemetry stamped at or before this is ignored [s sim] (restart)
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
    def from_model(cls, model, equilibrium=None, wind_xyz_up=(0.0, 0.0, 0.0), shadow=True, bias_tau_s=3.0,
                   observer="shadow", observer_kw=None, **kw):
        """An estimator for ``model`` with its prior shape from ``equilibrium`` and (``shadow``) an
        observer of the model cable: ``observer`` "shadow" (companion/observer.py) or "ekf" (the cable
        filter, companion/cable_ekf.py; ``observer_kw`` its tuning), low-pass time constant
        ``bias_tau_s`` [s]."""
        nodes = heading = None
        if equilibrium is not None:
            nodes, heading = np.asarray(equilibrium.nodes, float), math.radians(equilibrium.heading_deg)
        obs = make_observer(observer, model, equilibrium, bias_tau_s, **(observer_kw or {})) if shadow else None
        return cls(model.n, model.lower_lengths, wind_xyz_up, index=model.index, prior_nodes=nodes,
                   prior_heading=heading or 0.0, observer=obs, **kw)

    # ---------------------------------------------------------------- inputs
    def feed(self, msg):
        """One MAVLink message (any type; those not used are ignored).  Returns the new
        :class:`Estimate` when an aircraft position completed one, else None."""
        typ = msg.get_type()
        src = msg.get_srcSystem()
        if self._ignore_to is not None and typ in _STAMPED and _stamp(msg, typ) <= self._ignore_to:
            return None
        if src == self.vsys:
            if typ == "ATTITUDE":
                self._att = (msg.time_boot_ms * 1e-3, msg.roll, msg.pitch, msg.yaw)
            elif typ == "WINCH_STATUS":
                self._winch = (msg.time_usec * 1e-6, msg.line_length, msg.speed, msg.tension, int(msg.status))
            elif typ == "LOCAL_POSITION_NED":
                return self.update_aircraft(msg.time_boot_ms * 1e-3, (msg.x, msg.y, msg.z),
                                            (msg.vx, msg.vy, msg.vz))
        elif src == self.psys and typ == "LOCAL_POSITION_NED":
            self.update_payload(msg.time_boot_ms * 1e-3, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz))
        return None

    def update_attitude(self, t, roll, pitch, yaw):
        self._att = (t, roll, pitch, yaw)

    def update_winch(self, t, line_length, speed, tension_kg, status=None):
        self._winch = (t, line_length, speed, tension_kg, status)

    def update_payload(self, t, pos_ned, vel_ned):
        self._pay = (t, np.array([pos_ned[0], pos_ned[1], -pos_ned[2]], float),
                     np.array([vel_ned[0], vel_ned[1], -vel_ned[2]], float))

    def restart(self, after_t=None):
        """Start afresh from the next complete telemetry: the attitude, winch and payload messages, the
        angle history (the rates) and the observer are forgotten; the next estimate waits for a new one
        of each (what came before arrived in an order that depends on wall time).
        (The flight calls it when the telemetry's timing changed, so that what follows does not depend
        on what came before.)  ``after_t`` [s sim]: telemetry stamped at or before it is ignored from
        now on (what a link latency still delivers from before the change).  The estimates made so
        far stay available to ``at``."""
        with self._lock:
            self._ignore_to = None if after_t is None else float(after_t)
            self._att = self._winch = self._pay = None
            self._hist.clear()
            self._restart_observer = self.observer is not None

    def update_aircraft(self, t, pos_ned, vel_ned):
        """Aircraft position/velocity (NED) at sim time t: builds the estimate for t."""
        if self._att is None or self._winch is None or self._pay is None:
            return None
        if t <= self._last_t:
            return None
        self._last_t = t
        if self._restart_observer:
            self._restart_observer = False
            self.observer.reset()
        wind = self.wind if self.wind_source is None else np.asarray(self.wind_source.wind_at(t), float)
        z, beta = self._measured_state(pos_ned, vel_ned, wind)
        tw, length, speed, tension_kg, winch_status = self._winch
        tp, ppos, pvel = self._pay
        tip = ppos + pvel * (t - tp)
        fresh = t - tp <= self.payload_stale_s
        source = "payload" if fresh else "extrapolated"
        obs = None
        if self.observer is not None:
            obs = self.observer.update(t, z, tip, self.throttle_at, tip_fresh=fresh, wind=wind, tip_vel=pvel, tip_t=tp,
                                       tension_N=float(tension_kg) * G, tension_t=tw)
            tip = obs.tip
            if obs.tip_source == "model":
                source = "model"
        used, res = self._place_cable(t, z, tip)
        ix = self.index
        est = Estimate(t=t, zeta=z, tip=tip,
                       nodes=node_positions_np(z[[ix["x"], ix["y"], ix["z"]]], used, z[ix["theta"]], z[ix["phi"]]),
                       beta=beta, tension_N=float(tension_kg) * G, stretch_m=used[0] - (float(length) - sum(self.lower)),
                       valid=len(self._hist) >= 3, zeta_model=None if obs is None else obs.zeta_model,
                       tip_bias=None if obs is None else obs.tip_bias,
                       tip_bias_slow=None if obs is None else obs.tip_bias_slow,
                       extra={"tip_residual_m": res, "payload_age_s": t - tp, "winch_age_s": t - tw,
                              "tip_source": source, "winch_status": winch_status,
                              "tip_vel_mps": pvel.copy()}, wind=wind,
                       tip_force_N=None if obs is None else obs.tip_force_N)
        with self._lock:
            self._latest = est
            self._past.append(est)
        return est

    def _measured_state(self, pos_ned, vel_ned, wind):
        """(z, beta): the measured part of the state (aircraft, l1, l1dot; cable angles 0) and the
        residual sideslip beta [rad]; alpha and mu about the air velocity in ``wind``."""
        r0 = np.array([pos_ned[0], pos_ned[1], -pos_ned[2]], float)
        v = np.array([vel_ned[0], vel_ned[1], -vel_ned[2]], float)
        V = float(np.linalg.norm(v))
        gamma = math.asin(max(-1.0, min(1.0, v[2] / V))) if V > 1e-6 else 0.0
        chi = math.atan2(v[1], v[0])
        _, ga, ca_ = sp.air_angles(V, gamma, chi, wind)
        _, roll, pitch, yaw = self._att
        alpha, mu, beta = sp.path_from_euler(roll, pitch, yaw, ga, ca_)
        _, length, speed, _, _ = self._winch
        ix = self.index
        z = np.zeros(self.nx)
        z[ix["x"]], z[ix["y"]], z[ix["z"]] = r0
        z[ix["V"]], z[ix["gamma"]], z[ix["chi"]] = V, gamma, chi
        z[ix["alpha"]], z[ix["mu"]] = alpha, mu
        z[ix["l1"]], z[ix["l1dot"]] = float(length) - sum(self.lower), float(speed)
        return z, beta

    def _place_cable(self, t, z, tip):
        """Link angles (tip-matched, ``place_nodes``) and their rates into z (in place); returns
        (lengths used, tip residual [m])."""
        ix = self.index
        r0 = z[[ix["x"], ix["y"], ix["z"]]]
        pth, pph = self._prior_angles(z[ix["chi"]], r0)
        th, ph, used, res = place_nodes(r0, tip, [z[ix["l1"]]] + self.lower, pth, pph)
        ang = np.empty(2 * self.n)
        ang[0::2], ang[1::2] = th, ph
        self._hist.append((t, ang))
        while self._hist and self._hist[0][0] < t - self.rate_window_s:
            self._hist.popleft()
        rates = self._rates()
        z[ix["theta"]], z[ix["phi"]] = th, ph
        z[ix["l1"]] = used[0]
        z[ix["thetadot"]], z[ix["phidot"]] = rates[0::2], rates[1::2]
        return used, res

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

    def observer_summary(self) -> dict | None:
        """The observer's kind and innovation statistics (CableEKF.stats) for the flight record; None
        without an observer."""
        if self.observer is None:
            return None
        stats = getattr(self.observer, "stats", None)
        return {"kind": type(self.observer).__name__, **(stats() if stats is not None else {})}

    def command_throttle(self, stamp_s, eta):
        """The flight commanded throttle ``eta`` for sim time ``stamp_s`` (the setpoint's stamp)."""
        with self._lock:
            self._eta_cmds.append((float(stamp_s), float(eta)))

    def throttle_at(self, t):
        """The throttle commanded for sim time t: that of the newest setpoint stamped at or before t
        (so the shadow model does not depend on when the setpoint thread ran); the trim before any.
        Called from the setpoint thread (``command_throttle``) and the receive thread: locked."""
        with self._lock:
            for st, e in reversed(self._eta_cmds):
                if st <= t + 1e-9:
                    return e
        return self.trim_eta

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
