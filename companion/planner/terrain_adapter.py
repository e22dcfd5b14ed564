"""Terrain height for the planner: the companion's SVD terrain (companion/terrain.py, the paper's SVD
interpolation, eq. 38's h_terrain) as a CasADi-callable smooth h(x, y) [m above local z = 0] with exact
derivatives, plus a numpy version for reports.  Paper frame: x North, y East.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from towcable.terrain_io import read_asc

from ..terrain import SVDTerrain


class PlannerTerrain:
    """``svd``: the SVDTerrain (numpy ``height``); calling the object evaluates the CasADi h(x, y)."""

    def __init__(self, grid):
        self.grid = grid
        x = ca.SX.sym("x")
        y = ca.SX.sym("y")
        self.svd = SVDTerrain(grid)
        h = self.svd.casadi_function()(x, y)
        self.source = f"companion.terrain.SVDTerrain (rank {self.svd.rank})"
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


def load_terrain(scenario):
    return PlannerTerrain(read_asc(scenario.terrain_path))
