"""A solved leg (entry, lap or exit) as the Hermite–Simpson collocation implies it, in the attributes
``companion.planner.result`` reads (T, X, U, Xm, Um), so its interpolation and propagation apply: the
planner's ``Plan`` with a name and the leg's own extra states.

States X are the model's ζ (eq. 28 order, 4n+10, paper frame x North, y East, z up [m]); columns beyond
the model's (a leg's own extra states, e.g. the entry's join phase) are kept in ``extra``.  Times [s] from
the leg's start.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..planner import result as _res
from ..planner.planner import Plan


@dataclass
class Leg(Plan):
    """A solved leg: the planner's ``Plan`` (its trajectory and solve record; no multipliers kept) with the
    leg's ``name`` and ``extra`` (the leg's own states, by position, and what the leg adds to them)."""
    name: str = ""
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_solution(cls, name, sol, nx):
        """From ``LegSolver.solve``'s dict; states past the first ``nx`` go to ``extra`` (by position)."""
        keys = ("success", "status", "iterations", "cost", "cost_parts", "solve_time_s", "solve_cpu_s",
                "max_violation", "violations", "w")
        leg = cls(name=name, T=sol["T"], t=sol["t"], tm=sol["tm"], X=sol["X"][:, :nx], U=sol["U"],
                  Xm=sol["Xm"][:, :nx], Um=sol["Um"], Z=sol["Z"], Zm=sol["Zm"], lam_x=None, lam_g=None,
                  **{k: sol[k] for k in keys})
        leg.extra = {"X": sol["X"][:, nx:], "Xm": sol["Xm"][:, nx:]}
        return leg

    @property
    def N(self):
        return self.X.shape[0] - 1

    def collocation(self):
        """(t, X, U) at the nodes and midpoints in time order (2N+1 points)."""
        return _res.collocation_points(self)

    def states(self, model, t):
        """ζ(t) (Hermite cubic through the nodes with the model's slopes)."""
        return _res.state_at(model, self, np.clip(t, 0.0, self.T))

    def controls(self, t):
        """u(t) (quadratic through node and midpoint controls)."""
        return _res.control_at(self, np.clip(t, 0.0, self.T))

    def propagate(self, model, zeta0=None, samples_per_interval=8):
        """scipy DOP853 of ζ̇ = f(ζ, u(t)) with this leg's controls (companion.planner.result.propagate)."""
        return _res.propagate(model, self, zeta0=zeta0, samples_per_interval=samples_per_interval)


def implicit_qdd(model, X, U):
    """q̈ with M(ζ, u) q̈ = B(ζ, u) (eq. 25) at each row of X, U: the implicit transcription's algebraic
    variables, for a guess."""
    return np.array([np.linalg.solve(np.array(model.mass_matrix(x, u)), np.array(model.rhs(x, u)).ravel())
                     for x, u in zip(X, U)])
