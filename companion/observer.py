"""The shadow cable: an observer of the model-consistent cable state and of the tip bias.

The estimator (companion/estimator.py) turns measurements into the measured state; this observer
answers "where would the *model's* cable be, flown as the aircraft was flown?" and "how far is the
true tip from the model's?".  Its interface is one call (the cable filter, companion/cable_ekf.py, takes
its place with the same calls; towcable/params.py `cable_observer` chooses)::

    obs = ShadowCable(model, equilibrium)
    out = obs.update(t, zeta_meas, tip, throttle_at, tip_fresh=True, wind=None)   # -> Observation
    obs.reset()                                                        # start afresh at the next update

Inputs: sim time t [s]; ``zeta_meas`` the measured eq-28 state (only the aircraft states x, y, z
[m, paper frame], V [m/s], gamma, chi, alpha, mu [rad] and l1 [m], l1dot [m/s] are used: the
measured, unstretched upper link); ``tip`` the tip position [m, paper frame] the estimator has
(payload position, or its extrapolation); ``throttle_at(t)`` the throttle commanded for sim time t;
``tip_fresh`` False while the payload position is stale; ``wind`` the wind [m/s, paper frame] the
model flies in (the companion's estimate; default: the model's scenario wind).

What it does (every aircraft update):
  * the shadow's link angles and rates are integrated with the model's own f_w in ``wind`` (RK4,
    companion/model/simulate.py, steps <= ``dt_max_s``) over [t_prev, t] with u = [l1ddot from
    the winch speed, the throttle commanded at t_prev, 0, 0], while its aircraft states, l1 and
    l1dot are reset to the measured ones; it starts in the model's equilibrium (trim) at the first
    measured state, in ``wind`` (the trim at the air-relative velocity: a constant wind is a change of
    inertial frame, companion/model/equilibrium.py);
  * tip bias = tip - model tip(zeta_model): the output disturbance that offset-free planning
    removes (the flight plans from zeta_model towards target - bias); ``tip_bias_slow`` is that
    bias low-passed (first order, time constant ``bias_tau_s`` of sim time; 0: no filter);
  * payload position lost (``tip_fresh`` False, after a fresh one was seen): the tip is
    *propagated by the model*, model tip + the last bias measured with a fresh position
    (``Observation.tip``, ``tip_source`` "model"); the bias is held at that value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from towcable.errors import UserError

from .model.simulate import Simulator, steps_for

__all__ = ["ShadowCable", "Observation"]

_AIRCRAFT = ("x", "y", "z", "V", "gamma", "chi", "alpha", "mu")


@dataclass
class Observation:
    zeta_model: np.ndarray        # shadow model state (eq 28)
    tip: np.ndarray               # the tip to use [m]: the given one, or the model-propagated one
    tip_bias: np.ndarray          # tip - model tip(zeta_model) [m, paper frame]
    tip_bias_slow: np.ndarray     # tip_bias low-passed [m]
    tip_source: str               # "given" | "model"
    tip_force_N: np.ndarray = None  # the cable filter's estimated tip force [N, paper frame] (None: the shadow's)


class ShadowCable:
    """Shadow model cable + tip bias (module docstring).  Called from one thread (the link's receive
    thread, through the estimator); it evaluates its own copies of the model's Functions."""

    def __init__(self, model, equilibrium=None, bias_tau_s=3.0, dt_max_s=0.05, trim=None):
        self.index = model.index
        self.lower = [float(v) for v in model.lower_lengths]
        # own copies: CasADi evaluation from this (receive) thread and the planner's at once
        self.sim = Simulator(ca.Function.deserialize(model.f_w.serialize()))
        self.wind_default = np.asarray(model.wind_default, float)
        self.model_tip = ca.Function.deserialize(model.tip.serialize())
        if trim is None:
            from .model.equilibrium import trim as trim_fn

            def trim(V, z, chi_deg, xy):
                return trim_fn(model, V, z, chi_deg, xy, check_limits=False)
        self.trim = trim
        self.trim_eta = float(equilibrium.u[1]) if equilibrium is not None else 0.3
        self.bias_tau_s = float(bias_tau_s)
        self.dt_max_s = float(dt_max_s)
        ix = self.index
        self._cable = ix["theta"] + ix["phi"] + ix["thetadot"] + ix["phidot"]
        self._state = None            # (t, zeta) of the shadow
        self._prev_speed = None       # (t, l1dot) of the previous update
        self._bias_hold = None        # last bias measured with a fresh tip [m]
        self._bias_slow = None        # (t, low-passed bias)

    def reset(self):
        """Forget everything: the next ``update`` starts the shadow afresh (in the model's equilibrium
        at that measured state) and the bias filter with its first bias."""
        self._state = self._prev_speed = self._bias_hold = self._bias_slow = None

    @property
    def can_propagate(self) -> bool:
        """True once a fresh tip was seen: a lost payload position can be replaced by the model's."""
        return self._bias_hold is not None and self._state is not None

    def update(self, t, zeta_meas, tip, throttle_at, tip_fresh=True, wind=None, tip_vel=None,
               tip_t=None, tension_N=None, tension_t=None) -> Observation:
        """Advance to sim time t (module docstring); returns the :class:`Observation`.  ``tip_vel``,
        ``tip_t``, ``tension_N`` and ``tension_t`` (the tip's velocity, the payload fix's time, the winch
        tension and its time) are not used by the shadow: they are the cable filter's
        (companion/cable_ekf.py), which takes its place."""
        predict = not tip_fresh and self.can_propagate
        wind = self.wind_default if wind is None else np.asarray(wind, float)
        zm = self._step(t, zeta_meas, throttle_at, wind)
        model_tip = np.asarray(self.model_tip(zm)).ravel()
        if predict:
            bias = self._bias_hold.copy()
            tip = model_tip + bias
        else:
            tip = np.asarray(tip, float)
            bias = tip - model_tip
            if tip_fresh:
                self._bias_hold = bias.copy()
        return Observation(zeta_model=zm, tip=tip, tip_bias=bias, tip_bias_slow=self._low_pass(t, bias),
                           tip_source="model" if predict else "given")

    def _low_pass(self, t, bias):
        if self._bias_slow is None or self.bias_tau_s <= 0:
            slow = bias.copy()
        else:
            t0, b0 = self._bias_slow
            a = 1.0 - math.exp(-max(t - t0, 0.0) / self.bias_tau_s)
            slow = b0 + a * (bias - b0)
        self._bias_slow = (t, slow)
        return slow

    def _start(self, t, z_meas, wind):
        ix = self.index
        V, chi = float(z_meas[ix["V"]]), float(z_meas[ix["chi"]])
        # the same air-relative velocity in the model's own wind (module docstring)
        v = np.array([V * math.cos(chi), V * math.sin(chi)]) - wind[:2] + self.wind_default[:2]
        try:
            eq = self.trim(float(np.hypot(*v)), z_meas[ix["z"]], math.degrees(math.atan2(v[1], v[0])),
                           (z_meas[ix["x"]], z_meas[ix["y"]]))
            zs = np.asarray(eq.zeta, float).copy()
        except UserError:                 # no equilibrium at the measured state: start from it as measured
            zs = np.asarray(z_meas, float).copy()
        self._state = (t, zs)
        self._prev_speed = (t, float(z_meas[ix["l1dot"]]))

    def _step(self, t, z_meas, throttle_at, wind, l1_offset=0.0):
        """The full state at t: the cable integrated from the previous update (:meth:`_integrate`), the
        rest as measured (l1, l1dot as measured; ``l1_offset`` [m] added to the integrated l1, the cable
        filter's stretch)."""
        ix = self.index
        l1, speed = float(z_meas[ix["l1"]]), float(z_meas[ix["l1dot"]])
        if self._state is None:
            self._start(t, z_meas, wind)
        t0, zs = self._state
        zs = zs.copy()
        for k in _AIRCRAFT:
            zs[ix[k]] = z_meas[ix[k]]
        l1dd = 0.0
        if t > self._prev_speed[0]:
            l1dd = (speed - self._prev_speed[1]) / (t - self._prev_speed[0])
        self._prev_speed = (t, speed)
        # the measured l1, l1dot at the start of the step (the step is short: <= 0.1 s)
        zs[ix["l1"]] = l1 - speed * (t - t0) + l1_offset
        zs[ix["l1dot"]] = speed
        u = np.array([l1dd, throttle_at(t0), 0.0, 0.0])
        zs = self._integrate(t0, zs, u, t - t0, wind)
        out = np.asarray(z_meas, float).copy()
        out[self._cable] = zs[self._cable]
        out[ix["l1"]] = l1
        out[ix["l1dot"]] = speed
        self._state = (t, out)
        return out

    def _integrate(self, t0, zs, u, dt, wind):
        """The model's state zs at t0 integrated over dt [s] in controls u and ``wind`` (RK4)."""
        n, h = steps_for(dt, self.dt_max_s)
        return self.sim.simulate(zs, u, h, n, 0.0, wind)[-1]
