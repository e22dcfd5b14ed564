"""A constant force on the model's tip: its generalised force, the forced dynamics, and their integration.

The companion's model (companion/model/__init__.py) has no force on its tip beyond the payload's own
weight and drag.  A force F [N, paper frame: x N, y E, z up] there — the cable filter's estimate of what
the model's tip does not feel (companion/cable_ekf.py), or a planner parameter (planner/ocp.py
``tip_force``) — enters eq. 22's F_n, i.e. Kane's right-hand side B of eq. 25 gains the generalised force

    Q_F = (d r_tip / d q)^T F,    q = (x, y, z, θ_1, φ_1, …, θ_n, φ_n) of eq. 24,

and q̈ = M⁻¹ (B + Q_F) (an LDLᵀ solve, model/kane.py).  F = 0 is the model's ``f_w``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .kane import ldl_solve
from .simulate import Simulator

__all__ = ["tip_generalised_force", "forced_zdot", "tip_force_dynamics", "ForcedSimulator"]


def tip_generalised_force(model, zeta, force):
    """(d r_tip / d q)^T F: the generalised force of a force F [N] on the tip (eq. 22, q of eq. 24)."""
    ix = model.index
    q_idx = [ix["x"], ix["y"], ix["z"]] + [a for j in range(model.n) for a in (ix["theta"][j], ix["phi"][j])]
    tip = model.tip(zeta)
    J = ca.horzcat(*[ca.jacobian(tip, zeta[i]) for i in q_idx])          # d r_tip / d q (3 x nq)
    return ca.mtimes(J.T, force)


def forced_zdot(model, zeta, u, wind, force):
    """ζ̇ of the model in ``wind`` with the force F on the tip (module docstring), as an expression."""
    B = model.rhs_w(zeta, u, wind) + tip_generalised_force(model, zeta, force)
    return model.qdd_to_zdot(zeta, u, ldl_solve(model.mass_matrix(zeta, u), B))


def tip_force_dynamics(model) -> ca.Function:
    """``f_F(zeta, u, wind, F) -> zeta_dot``: the model's f_w with the force F [N, paper frame] on the
    tip (module docstring); F = 0 is f_w."""
    z = ca.SX.sym("zeta", model.nx)
    u = ca.SX.sym("u", model.nu)
    w = ca.SX.sym("wind", 3)
    F = ca.SX.sym("F", 3)
    return ca.Function("f_F", [z, u, w, F], [forced_zdot(model, z, u, w, F)], ["zeta", "u", "wind", "F"],
                       ["zeta_dot"], {"cse": True})


class ForcedSimulator:
    """RK4 (model/simulate.py) of the model's ``f_w``, or of ``f_F`` for a nonzero tip force: a plan is
    flown with the force it was planned with (the replan judge, the replan's latency prediction).
    Evaluates its own Functions: one per thread."""

    def __init__(self, model):
        self.sim = Simulator(model.f_w)
        self.sim_F = Simulator(tip_force_dynamics(model))

    def simulate(self, zeta0, controls, dt, n_steps, t0, wind, force=None):
        """``Simulator.simulate`` in ``wind`` [m/s], with ``force`` [N] on the tip (None or 0: f_w)."""
        if force is not None and np.any(np.asarray(force, float) != 0):
            return self.sim_F.simulate(zeta0, controls, dt, n_steps, t0, wind, np.asarray(force, float))
        return self.sim.simulate(zeta0, controls, dt, n_steps, t0, wind)
