"""Terrain height h(x, y) for the planner: matrix-SVD interpolation (paper §3, eq. 38; ref. [6]).

Long & Long, "Surface approximation and interpolation via matrix SVD", College Math. J. 32(1), 2001:
the grid of heights ``H[i, j] = h(x_i, y_j)`` is factored ``H = U S V^T``; the first ``r`` columns of
``U`` become cubic interpolating splines ``u_k(x)`` in x and the first ``r`` columns of ``V`` cubic
splines ``v_k(y)`` in y, and

    h(x, y) = sum_{k<r} s_k u_k(x) v_k(y).                                            (Long & Long)

Inputs and frames: x [m] North, y [m] East (paper frame, :mod:`towcable.frames`), h [m] up above the
local z = 0; the grid comes from :func:`towcable.terrain_io.read_asc` (``x_m`` rows, ``y_m`` columns).

* Rank: the smallest ``r`` whose largest error at the grid nodes, ``max |H - U_r S_r V_r^T|``, is
  <= ``tol_m`` (default 0.05 m), or full rank if none is (``rank=`` forces a rank).  At full rank the
  surface is the tensor-product cubic spline interpolant of ``H`` (exact at the nodes).
* Splines: scipy ``make_interp_spline(k=3)``, not-a-knot ends (C2 inside, error O(cell^4)).
* Outside the grid the position is clamped to the grid's edge: h(x, y) = h(clip(x), clip(y)), so the
  terrain continues flat-outward from its boundary values and the derivative across the edge is 0
  (h is continuous there but only C0 at the edge itself).
* numpy: :meth:`SVDTerrain.height`, :meth:`SVDTerrain.gradient` (vectorised, broadcasting).
* CasADi: :meth:`SVDTerrain.casadi_function` -> ``Function('terrain_h', [x, y], [h])``, callable on
  SX, MX or numbers, with exact first and second derivatives (CasADi ``BSpline`` nodes, the same
  knots and coefficients as scipy's).  The two 1-D spline evaluations are kept as call nodes
  (``never_inline``), so they also work inside SX graphs (``expand: True``): CasADi's BSpline node has
  no SX form of its own, and a call node stays small (O(1) per evaluation, not O(grid)).
* :meth:`SVDTerrain.clearance` ``(x, y, z) = z - h(x, y)`` for numbers, arrays or CasADi symbols.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.interpolate import make_interp_spline

from towcable.terrain_io import TerrainGrid, read_asc

__all__ = ["SVDTerrain", "choose_rank"]


def choose_rank(H: np.ndarray, tol_m: float) -> tuple[int, float, np.ndarray, np.ndarray, np.ndarray]:
    """SVD of ``H`` and the smallest rank r >= 1 with max node error <= tol_m (else full rank).

    Returns (r, max node error at r [m], U, s, Vt).
    """
    U, s, Vt = np.linalg.svd(H, full_matrices=False)
    R = np.array(H, dtype=float, copy=True)
    err = float(np.max(np.abs(R)))
    for r in range(1, len(s) + 1):
        R -= s[r - 1] * np.outer(U[:, r - 1], Vt[r - 1])
        err = float(np.max(np.abs(R)))
        if err <= tol_m:
            return r, err, U, s, Vt
    return len(s), err, U, s, Vt


class SVDTerrain:
    """h(x, y) [m, up] from a :class:`~towcable.terrain_io.TerrainGrid` by truncated matrix SVD.

    Attributes: ``rank`` (r), ``node_error_m`` (max |h - H| at the grid nodes), ``tol_m``,
    ``singular_values`` (all of them), ``s`` (the r kept), ``x_range``, ``y_range`` [m].
    """

    def __init__(self, grid: TerrainGrid, tol_m: float = 0.05, rank: int | None = None):
        x = np.asarray(grid.x_m, float)
        y = np.asarray(grid.y_m, float)
        H = np.asarray(grid.h_m, float)
        if H.shape != (len(x), len(y)):
            raise ValueError(f"h_m has shape {H.shape}, expected {(len(x), len(y))}")
        if len(x) < 4 or len(y) < 4:
            raise ValueError("a cubic-spline terrain needs at least 4 x 4 grid points")
        if not (np.all(np.diff(x) > 0) and np.all(np.diff(y) > 0)):
            raise ValueError("grid axes must be strictly ascending")
        if not tol_m >= 0:
            raise ValueError(f"tol_m must be >= 0 (got {tol_m!r})")
        self.path = grid.path
        self.x_m, self.y_m, self.tol_m = x, y, float(tol_m)
        r, err, U, s, Vt = choose_rank(H, self.tol_m)
        if rank is not None:
            if not 1 <= rank <= len(s):
                raise ValueError(f"rank must be in [1, {len(s)}] (got {rank})")
            r = int(rank)
            err = float(np.max(np.abs(H - (U[:, :r] * s[:r]) @ Vt[:r])))
        self.rank, self.node_error_m = r, err
        self.singular_values = s
        self.s = s[:r].copy()
        # every kept column of U a cubic spline in x, of V in y (one vector-valued spline each)
        self._su = make_interp_spline(x, U[:, :r] * self.s, k=3)   # s_k u_k(x), shape (..., r)
        self._v = make_interp_spline(y, Vt[:r].T, k=3)             # v_k(y)
        self._dsu = self._su.derivative()
        self._dv = self._v.derivative()
        self.x_range = (float(x[0]), float(x[-1]))
        self.y_range = (float(y[0]), float(y[-1]))
        self._ca = None

    @classmethod
    def from_asc(cls, path, tol_m: float = 0.05, rank: int | None = None) -> "SVDTerrain":
        return cls(read_asc(Path(path)), tol_m=tol_m, rank=rank)

    # ---------------------------------------------------------------- numpy
    def _clip(self, x, y):
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        return np.clip(x, *self.x_range), np.clip(y, *self.y_range)

    def height(self, x, y):
        """h [m] at (x North, y East) [m]; arrays broadcast; clamped outside the grid."""
        xc, yc = self._clip(x, y)
        return np.einsum("...k,...k->...", self._su(xc), self._v(yc))

    def gradient(self, x, y):
        """(dh/dx, dh/dy) [m/m]; zero across the edge outside the grid (clamping)."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        xc, yc = self._clip(x, y)
        su, v = self._su(xc), self._v(yc)
        hx = np.einsum("...k,...k->...", self._dsu(xc), v)
        hy = np.einsum("...k,...k->...", su, self._dv(yc))
        hx = np.where((x < self.x_range[0]) | (x > self.x_range[1]), 0.0, hx)
        hy = np.where((y < self.y_range[0]) | (y > self.y_range[1]), 0.0, hy)
        return hx, hy

    # ---------------------------------------------------------------- CasADi
    def casadi_function(self):
        """``Function('terrain_h', [x, y], [h])``: scalar x, y [m] -> h [m]; exact derivatives.

        Same spline as :meth:`height` (scipy's knots and B-spline coefficients in CasADi ``BSpline``
        nodes), clamped to the grid edges (if_else).  Works on SX and MX symbols and on numbers.
        """
        if self._ca is None:
            import casadi as ca
            r = self.rank
            opts = {"never_inline": True}
            fu = ca.Function.bspline("terrain_su", [self._su.t.tolist()], self._su.c.ravel().tolist(),
                                     [3], r, opts)
            fv = ca.Function.bspline("terrain_v", [self._v.t.tolist()], self._v.c.ravel().tolist(),
                                     [3], r, opts)
            x, y = ca.SX.sym("x"), ca.SX.sym("y")
            # clamp with if_else, not fmin/fmax: on the edge itself the derivative is then the
            # one-sided inner one, as in gradient() (fmax gives 1/2 at a tie)
            (x0, x1), (y0, y1) = self.x_range, self.y_range
            xc = ca.if_else(x < x0, x0, ca.if_else(x > x1, x1, x))
            yc = ca.if_else(y < y0, y0, ca.if_else(y > y1, y1, y))
            h = ca.dot(fu(xc), fv(yc))
            self._ca = ca.Function("terrain_h", [x, y], [h], ["x", "y"], ["h"])
        return self._ca

    def height_ca(self, x, y):
        """h(x, y) as a CasADi expression (SX/MX/DM in, same out)."""
        return self.casadi_function()(x, y)

    # ---------------------------------------------------------------- helpers
    def clearance(self, x, y, z):
        """z - h(x, y) [m]: height of a point above the terrain (numpy or CasADi)."""
        if any(type(a).__module__.startswith("casadi") for a in (x, y, z)):
            return z - self.height_ca(x, y)
        return np.asarray(z, float) - self.height(x, y)

    def summary(self) -> str:
        s = self.singular_values
        name = Path(self.path).name if self.path is not None else "grid"
        return (f"{name}: {len(self.x_m)} x {len(self.y_m)} nodes, x [{self.x_range[0]:g}, {self.x_range[1]:g}] m, "
                f"y [{self.y_range[0]:g}, {self.y_range[1]:g}] m; SVD rank {self.rank} of {len(s)} "
                f"(tol {self.tol_m:g} m, max node error {self.node_error_m:.3g} m, "
                f"s_1 = {s[0]:.4g}, s_r = {s[self.rank - 1]:.3g})")

    def __repr__(self) -> str:
        return f"SVDTerrain({self.summary()})"
