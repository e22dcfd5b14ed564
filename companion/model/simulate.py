"""The one way the companion integrates its model: classical fixed-step RK4 as a CasADi Function.

    zeta_{k+1} = zeta_k + h/6 (k1 + 2 k2 + 2 k3 + k4)
    k1 = f(zeta_k, u(t_k)),            k2 = f(zeta_k + h/2 k1, u(t_k + h/2)),
    k3 = f(zeta_k + h/2 k2, u(t_k + h/2)),   k4 = f(zeta_k + h k3, u(t_k + h))

One step is a Function ``rk4_step(zeta, u_a, u_m, u_b, h, *p) -> zeta_next`` with the controls at the
start, the middle and the end of the step (a control held over the step: u_a = u_m = u_b); ``p`` are
the model's further inputs, if f has any (passed through unchanged).  ``mapaccum`` chains n steps, so
one call integrates a whole horizon and returns every step's state.  The state is eq. (28)'s zeta,
the controls eq. (27)'s u (companion/model/__init__.py).

Accuracy: global error O(h^4) (tests/test_model_simulate.py measures the order against scipy's DOP853
at rtol = atol = 1e-11).  Users: the shadow cable (companion/observer.py), the flight's latency
prediction (companion/planner/backend.py) and the plan check (companion/planner/result.py).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["rk4_step", "Simulator", "steps_for"]


def rk4_step(f: ca.Function) -> ca.Function:
    """One RK4 step of zeta_dot = f(zeta, u, *p) (module docstring) as an SX Function."""
    z = ca.SX.sym("zeta", f.size1_in(0))
    nu = f.size1_in(1)
    ua, um, ub = ca.SX.sym("u_a", nu), ca.SX.sym("u_m", nu), ca.SX.sym("u_b", nu)
    h = ca.SX.sym("h")
    p = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(2, f.n_in())]
    k1 = f(z, ua, *p)
    k2 = f(z + 0.5 * h * k1, um, *p)
    k3 = f(z + 0.5 * h * k2, um, *p)
    k4 = f(z + h * k3, ub, *p)
    z1 = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4_step", [z, ua, um, ub, h] + p, [z1],
                       ["zeta", "u_a", "u_m", "u_b", "h"] + [f.name_in(i) for i in range(2, f.n_in())], ["zeta_next"])


def steps_for(duration_s: float, dt_max_s: float) -> tuple[int, float]:
    """(n, h): the fewest equal steps h <= dt_max_s that cover duration_s (at least one)."""
    n = max(1, int(math.ceil(duration_s / dt_max_s)))
    return n, duration_s / n


class Simulator:
    """RK4 integration of one model's f, the n-step Functions built once per n and kept.

    Each instance evaluates its own Functions: give every thread its own Simulator (see
    :meth:`copy`)."""

    def __init__(self, f: ca.Function):
        self.f = f
        self.step = rk4_step(f)
        self.nx, self.nu = f.size1_in(0), f.size1_in(1)
        self._horizon = {}

    def copy(self) -> "Simulator":
        """An independent Simulator (own Function instances) for use from another thread."""
        return Simulator(ca.Function.deserialize(self.f.serialize()))

    def horizon(self, n: int) -> ca.Function:
        """n chained steps: (zeta0, U_a, U_m, U_b [nu x n], h [1 x n], *p) -> states [nx x n] after each step."""
        F = self._horizon.get(n)
        if F is None:
            F = self._horizon[n] = self.step.mapaccum("rk4_horizon", n)
        return F

    def _params(self, p):
        if p:
            return list(p)
        return [self.f.default_in(i) for i in range(2, self.f.n_in())]

    def simulate(self, zeta0, controls, dt: float, n_steps: int, t0: float = 0.0, *p) -> np.ndarray:
        """States (n_steps + 1) x nx at t0, t0 + dt, ... of RK4 with step dt from zeta0.

        ``controls``: a vector (held) or a callable u(t) evaluated at each step's start, middle and end."""
        n = int(n_steps)
        if n < 1:
            return np.asarray(zeta0, float).reshape(1, -1).copy()
        if callable(controls):
            tt = t0 + dt * np.arange(n)
            Ua = np.array([controls(t) for t in tt], float)
            Um = np.array([controls(t + 0.5 * dt) for t in tt], float)
            Ub = np.array([controls(t + dt) for t in tt], float)
        else:
            Ua = Um = Ub = np.tile(np.asarray(controls, float).reshape(1, -1), (n, 1))
        return self.integrate(zeta0, Ua, Um, Ub, dt, *p)

    def integrate(self, zeta0, Ua, Um, Ub, dt: float, *p) -> np.ndarray:
        """States (n + 1) x nx of n RK4 steps dt, the controls of step k at its start, middle and end
        given as rows k of Ua, Um, Ub (n x nu)."""
        n = len(Ua)
        params = [np.tile(np.asarray(q, float).reshape(-1, 1), (1, n)) for q in self._params(p)]
        Z = np.asarray(self.horizon(n)(np.asarray(zeta0, float), np.asarray(Ua, float).T, np.asarray(Um, float).T,
                                       np.asarray(Ub, float).T, np.full((1, n), float(dt)), *params))
        return np.vstack([np.asarray(zeta0, float).reshape(1, -1), Z.T])

    def final(self, zeta0, controls, duration_s: float, dt_max_s: float, t0: float = 0.0, *p) -> np.ndarray:
        """The state after ``duration_s`` (the fewest equal steps <= dt_max_s)."""
        n, h = steps_for(duration_s, dt_max_s)
        return self.simulate(zeta0, controls, h, n, t0, *p)[-1]
