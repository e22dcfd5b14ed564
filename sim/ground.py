"""Terrain truth of the sim: a smooth bicubic interpolating spline of the ESRI ASCII grid.

    h(n, e) = S(n, e),   S = scipy.interpolate.RectBivariateSpline(x_m, y_m, h_m, kx=3, ky=3, s=0)

n = North [m] (the grid's rows, paper x), e = East [m] (columns, paper y); h is the terrain height above the
local z = 0 [m] (up).  S passes through every grid height and is C2.  Outside the grid the coordinates are
clamped to its edge (the terrain continues flat-wise from the border instead of a diverging polynomial).
This is the *truth* terrain; the companion's own (smoothed) terrain model is its belief and is not used here.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import RectBivariateSpline

__all__ = ["Ground"]


class Ground:
    """Terrain height h_up(n, e) [m] and upward unit normal (NED) from a :class:`TerrainGrid`."""

    def __init__(self, grid):
        self.grid = grid
        x, y, h = np.asarray(grid.x_m, float), np.asarray(grid.y_m, float), np.asarray(grid.h_m, float)
        self._spl = RectBivariateSpline(x, y, h, kx=3, ky=3, s=0)
        self.n_range = (float(x[0]), float(x[-1]))
        self.e_range = (float(y[0]), float(y[-1]))
        # an upper bound of the spline (a cubic overshoots the grid values by a fraction of the local range)
        self.h_max = float(h.max() + 0.25 * (h.max() - h.min()) + 1.0)

    def _clamp(self, n_m, e_m):
        n = np.clip(np.asarray(n_m, float), *self.n_range)
        e = np.clip(np.asarray(e_m, float), *self.e_range)
        return n, e

    def height_up(self, n_m, e_m):
        """Terrain height above the local z = 0 [m] at North ``n_m``, East ``e_m`` (scalars or arrays)."""
        n, e = self._clamp(n_m, e_m)
        out = self._spl.ev(n, e)
        return float(out) if np.ndim(out) == 0 else out

    def slope(self, n_m, e_m):
        """(dh/dn, dh/de) [-] (zero outside the grid, where the terrain is held at its edge)."""
        n0, e0 = np.asarray(n_m, float), np.asarray(e_m, float)
        n, e = self._clamp(n0, e0)
        hn = np.where(n == n0, self._spl.ev(n, e, dx=1), 0.0)
        he = np.where(e == e0, self._spl.ev(n, e, dy=1), 0.0)
        return hn, he

    def normal(self, n_m, e_m):
        """Unit terrain normal pointing away from the ground, in NED: (-h_n, -h_e, -1) / norm -> (..., 3)."""
        hn, he = self.slope(n_m, e_m)
        v = np.stack([-hn, -he, -np.ones_like(hn)], axis=-1)
        return v / np.linalg.norm(v, axis=-1, keepdims=True)
