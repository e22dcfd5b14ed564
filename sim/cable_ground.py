"""Ground contact of the truth cable's nodes (sim/cable.py): a penalty contact with damping and friction.

Per node (the payload: its sphere, radius r = sqrt(A/pi); cable lumps r = 0), with the terrain height
h_terrain(N, E) [m, up] and the node's z_up = -D [m]: penetration delta = h_terrain + r - z_up > 0 gives
    k_g delta along the terrain normal n (up),
    a normal damper 2 zeta_g sqrt(k_g m) (-v.n), only while the node moves into the ground,
    Coulomb friction mu k_g delta against the sliding direction, limited to m |v_t| / h so it cannot
    reverse the sliding within one sub-step h (a regularised, unconditionally stable Coulomb law).

State:
    near        a node may touch the ground within the present step (chosen by ``find_near``)
    candidates  indices (into nodes 1..k, i.e. node index - 1) of the nodes close to the ground
The terrain (``sim.ground.Ground``: height_up, normal, h_max) may be None: no contact at all.
"""
from __future__ import annotations

import numpy as np

__all__ = ["CableGround"]


class CableGround:
    """Penalty contact of the nodes with ``terrain``: stiffness [N/m], friction coefficient, damping ratio."""

    def __init__(self, terrain, stiffness_Npm: float, friction: float, damping_ratio: float):
        self.terrain = terrain
        self.kg = float(stiffness_Npm)
        self.mu = float(friction)
        self.zeta_g = float(damping_ratio)
        self.near = False
        self.candidates = np.zeros(0, dtype=int)

    def damping_coefficient(self, m):
        """Normal damper 2 zeta_g sqrt(k_g m) [N s/m] of nodes of mass m [kg]."""
        return 2.0 * self.zeta_g * np.sqrt(self.kg * m)

    def energy(self, x, radius) -> float:
        """1/2 k_g delta^2 summed over the free nodes in contact [J]."""
        if self.terrain is None:
            return 0.0
        h = self.terrain.height_up(x[1:, 0], x[1:, 1])
        pen = np.maximum(h + radius[1:] + x[1:, 2], 0.0)
        return float(0.5 * self.kg * np.sum(pen * pen))

    @staticmethod
    def _margin(v, dt):
        return 1.0 + 2.0 * dt * float(np.abs(v[1:]).max())

    def may_touch(self, x, v, radius, dt) -> bool:
        """Cheap test: could any node touch the ground within ``dt`` (grid maximum, no spline)?"""
        if self.terrain is None:
            return False
        return bool((-x[1:, 2] - radius[1:]).min() < self.terrain.h_max + self._margin(v, dt))

    def find_near(self, x, v, radius, dt):
        """The free nodes (indices into nodes 1..k) that may touch the ground within ``dt``; sets ``near``
        and ``candidates``.  The cheap grid-maximum test first, then the terrain spline."""
        self.near = False
        if self.terrain is None:
            return np.zeros(0, dtype=int)
        z_up = -x[1:, 2] - radius[1:]
        margin = self._margin(v, dt)
        if z_up.min() < self.terrain.h_max + margin:
            clear = z_up - self.terrain.height_up(x[1:, 0], x[1:, 1])
            idx = np.nonzero(clear < margin)[0]
            if idx.size:
                self.near = True
                self.candidates = idx
                return idx
        return np.zeros(0, dtype=int)

    def add_forces(self, F, x, v, m, radius, h, magnitude_sum):
        """Add the ground reaction on the candidate nodes to F (k+1, 3) [N] (in place) for a sub-step of h [s];
        their |reaction| is added to ``magnitude_sum`` (k+1,).  Nothing unless ``near``."""
        if self.terrain is None or not self.near:
            return
        cand = self.candidates + 1
        cand = cand[cand < x.shape[0]]
        xs = x[cand]
        pen = self.terrain.height_up(xs[:, 0], xs[:, 1]) + radius[cand] + xs[:, 2]
        sel = pen > 0.0
        if not sel.any():
            return
        idx = cand[sel]
        p = pen[sel]
        n = self.terrain.normal(x[idx, 0], x[idx, 1])            # (c, 3) unit, pointing up (NED)
        mi = m[idx]
        vv = v[idx]
        vn = np.einsum("ij,ij->i", vv, n)
        fn = self.kg * p
        damp = np.where(vn < 0.0, -2.0 * self.zeta_g * np.sqrt(self.kg * mi) * vn, 0.0)
        f = (fn + damp)[:, None] * n
        vt = vv - vn[:, None] * n
        vtm = np.sqrt(np.einsum("ij,ij->i", vt, vt))
        fr = np.minimum(self.mu * fn, mi * vtm / h)
        f -= (fr / np.maximum(vtm, 1e-12))[:, None] * vt
        F[idx] += f
        magnitude_sum[idx] += np.sqrt(np.einsum("ij,ij->i", f, f))
