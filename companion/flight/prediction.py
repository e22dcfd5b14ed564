"""The estimate carried forward to the vehicle time a setpoint takes effect at (latency compensation).

A setpoint is stamped with the tick t it takes effect at (streamer.py: the newest telemetry time +
the link latency, companion/latency.py); the newest estimate is of an earlier time t_e.  The law
(laws.py) is given the estimate *predicted to t*:

    zeta(t) = RK4 of the model's f_w (companion/model/simulate.py, steps <= ``dt_max_s``) from
              zeta(t_e) over [t_e, t], in the estimate's wind (``Estimate.wind``), with
              u(s) = the active plan's controls (while a plan flies: what the setpoints realise), or
              u = [0, throttle commanded at t_e, 0, 0] (steady tow, exit: the attitude held);

from the model-consistent state (``Estimate.zeta_model``, companion/observer.py) when there is one,
else the measured one.  The predicted estimate has t, zeta (aircraft states, l1 and l1dot from the
prediction, the cable angles as estimated), zeta_model (the prediction) and the tip moved by the model
tip's displacement (the tip bias is held); ``extra["predicted_s"]`` = t - t_e.  No prediction (the
estimate as it is) when t - t_e <= 0 or > ``max_s``.

Called from the setpoint thread only: it evaluates its own copies of the model's Functions.
"""
from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ..model.simulate import Simulator, steps_for

__all__ = ["StatePrediction"]

_MEASURED = ("x", "y", "z", "V", "gamma", "chi", "alpha", "mu", "l1", "l1dot")


class StatePrediction:
    """``model``: the companion's TowModel (f_w, tip, index, wind_default); ``schedule``: the plan
    schedule (``active(t)``); ``throttle_at(t)``: the throttle commanded for sim time t."""

    def __init__(self, model, schedule, throttle_at, dt_max_s=0.05, max_s=1.0):
        self.sim = Simulator(ca.Function.deserialize(model.f_w.serialize()))
        self.tip = ca.Function.deserialize(model.tip.serialize())
        self.ix = model.index
        self.wind_default = np.asarray(model.wind_default, float)
        self.schedule = schedule
        self.throttle_at = throttle_at
        self.dt_max_s = float(dt_max_s)
        self.max_s = float(max_s)

    def controls(self, t_e, with_plan):
        """u(s) over the prediction (module docstring)."""
        plan = self.schedule.active(t_e) if with_plan else None
        if plan is not None:
            return lambda s: plan.eval(s)[1]
        return np.array([0.0, self.throttle_at(t_e), 0.0, 0.0])

    def __call__(self, est, t, with_plan=False):
        """``est`` predicted to sim time t (module docstring); ``with_plan``: a plan is being flown."""
        if est is None:
            return None
        dt = float(t) - est.t
        if not 1e-6 < dt <= self.max_s:
            return est
        z0 = np.asarray(est.zeta_model if est.zeta_model is not None else est.zeta, float)
        wind = self.wind_default if est.wind is None else np.asarray(est.wind, float)
        n, h = steps_for(dt, self.dt_max_s)
        z1 = self.sim.simulate(z0, self.controls(est.t, with_plan), h, n, est.t, wind)[-1]
        zeta = np.array(est.zeta, float)
        for k in _MEASURED:
            zeta[self.ix[k]] = z1[self.ix[k]]
        dtip = np.asarray(self.tip(z1)).ravel() - np.asarray(self.tip(z0)).ravel()
        return dataclasses.replace(est, t=float(t), zeta=zeta,
                                   zeta_model=z1 if est.zeta_model is not None else None,
                                   tip=np.asarray(est.tip, float) + dtip,
                                   extra=dict(est.extra, predicted_s=dt))
