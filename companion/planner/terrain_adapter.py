"""Terrain height for the planner: a CasADi-callable smooth h(x, y) [m above local z = 0] with exact
derivatives, plus a numpy version for reports.  Paper frame: x North, y East.

Uses ``companion.terrain.SVDTerrain`` (the paper's SVD interpolation, eq. 38's h_terrain) when it is
importable; otherwise a bicubic B-spline through the grid (CasADi ``interpolant('bspline')``, SX-evaluable,
so its gradient and Hessian are exact).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from towcable.terrain_io import read_asc


class PlannerTerrain:
    def __init__(self, grid, prefer="auto"):
        self.grid = grid
        self.source = "bspline"
        x = ca.SX.sym("x")
        y = ca.SX.sym("y")
        h = None
        if prefer in ("auto", "svd"):
            try:
                from companion.terrain import SVDTerrain  # noqa: WPS433
                t = SVDTerrain(grid)
                self._svd = t
                h = t.casadi_function()(x, y)
                self.source = f"companion.terrain.SVDTerrain (rank {t.rank})"
            except ImportError:
                pass
        if h is None:
            bs = ca.interpolant("terrain", "bspline", [np.asarray(grid.x_m, float), np.asarray(grid.y_m, float)],
                                np.asarray(grid.h_m, float).ravel(order="F"))
            h = bs(ca.vertcat(x, y))
        self.fn = ca.Function("h_terrain", [x, y], [h])

    def __call__(self, x, y):
        """Symbolic or numeric: the smooth height the planner constrains against."""
        return self.fn(x, y)

    def height(self, x, y):
        """numpy arrays of any (equal) shape -> heights (the planner's smooth surface)."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        xs = np.clip(x, self.grid.x_m[0], self.grid.x_m[-1]).ravel()
        ys = np.clip(y, self.grid.y_m[0], self.grid.y_m[-1]).ravel()
        out = np.array(self.fn.map(xs.size)(xs[None, :], ys[None, :])).ravel()
        return out.reshape(x.shape)


def load_terrain(scenario, prefer="auto"):
    return PlannerTerrain(read_asc(scenario.terrain_path), prefer=prefer)
