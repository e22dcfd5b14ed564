"""A plan as the flight flies it: states and controls sampled densely on absolute sim time.

The planner's own plans run on their own clock (0..T from their start); the backend
(companion/planner/backend.py) tabulates them here so that every part of the flight asks the same
question, "what does the plan say at sim time t?", with ``PlanTable.eval(t)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.cable import tip_np

__all__ = ["PlanTable"]


@dataclass
class PlanTable:
    """A plan sampled on absolute sim time: t [s] (K, increasing), Z (K x nx, eq-28 states),
    U (K x 4, eq-27 controls); the solver's verdict; ``raw`` the planner's own plan (the warm start);
    ``target`` the point its model tip was aimed at [m, paper frame]; ``coarse`` the same plan on the
    in-flight mesh, the next replan's warm start (companion/planner/backend.py), or None."""
    t: np.ndarray
    Z: np.ndarray
    U: np.ndarray
    success: bool = True
    solve_wall_s: float = 0.0
    iterations: int = -1
    status: str = ""
    cost: float = float("nan")
    raw: object = None
    target: list = None
    coarse: object = None
    _tips: object = field(default=None, repr=False, compare=False)

    @property
    def t0(self):
        return float(self.t[0])

    @property
    def t_end(self):
        return float(self.t[-1])

    def eval(self, t):
        """(zeta, u) at sim time t, linear between samples, clamped at the ends."""
        t = min(max(float(t), self.t[0]), self.t[-1])
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        i = min(max(i, 0), len(self.t) - 2)
        w = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return (1 - w) * self.Z[i] + w * self.Z[i + 1], (1 - w) * self.U[i] + w * self.U[i + 1]

    def tips(self, index, lower_lengths):
        """The model tip along the samples, 3 x K [m] (eqs 1-3; cached: a plan does not change)."""
        tips = self._tips
        if tips is None:
            Z = self.Z
            r0 = Z[:, [index["x"], index["y"], index["z"]]].T
            lengths = [Z[:, index["l1"]]] + list(lower_lengths)
            tips = tip_np(r0, lengths, [Z[:, k] for k in index["theta"]], [Z[:, k] for k in index["phi"]])
            self._tips = tips
        return tips
