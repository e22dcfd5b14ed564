"""Time stepping of the truth cable (sim/cable.py): the stable sub-step rule and the axial tension solve.

``integrator``
    'implicit' (default): semi-implicit Euler (v first, then x += h v_new) with the axial forces implicit
        along the segment directions frozen at the start of the sub-step: for each taut segment
            T_j+ = EA (l_j - L_j)/L_j + (theta h EA/L_j + c) * e_j.(v_j+ - v_{j+1}+),
        which, with v_i+ = v_i + h/m_i (F_i + T_{i-1}+ e_{i-1} - T_i+ e_i), is a tridiagonal, diagonally
        dominant system in the k tensions (LAPACK dgtsv); negative tensions are then clipped to 0.  The
        axial stiffness and damping do not limit the step.  With pay-out the top segment's prediction
        uses L_0 + theta h Ldot_0 and the strain rate dl/dt - l Ldot_0 / L_0.  Active set: a segment takes
        part in the solve when it is stretched at the start of the sub-step (l_j > L_j); the others are
        slack (T = 0) for the sub-step (choosing the set from the predicted tension instead pumps energy
        into a swinging, snapping cable).
        theta = 1 (default) is L-stable: the stiff axial modes are damped numerically, the slow
        payload-bounce mode (omega ~ sqrt(EA/(L m_p))) gets a numerical damping ratio ~ h omega / 2;
        theta = 1/2 is less dissipative but leaves undamped axial modes at the step frequency when zeta = 0.
        The sub-step comes from what stays explicit:
            omega_x^2 = max_i (1/m_i) [ 2 (T_{i-1}/l_{i-1} + T_i/l_i)  (transverse, geometric stiffness)
                                        + k_g (nodes near the ground) ],
            gamma     = max_i (1/m_i) [ drag damping rho l (Cdn d |u_n| + ...) + 2 zeta_g sqrt(k_g m_i) ],
            h <= safety * 2/omega_x * (sqrt(1 + zeta_x^2) - zeta_x),  zeta_x = gamma / (2 omega_x).
    'explicit': symplectic (semi-implicit) Euler with every force explicit, for reference and for the
        energy test.  The same rule with the axial terms added (Gershgorin bound of M^-1 K):
            omega_max^2 <= max_i 2 (k_{i-1} + k_i) / m_i,  k_j = EA / L_j   (= 2 sqrt(k/m) for equal lumps,
            MoorDyn's omega_n = 2 (N/L) sqrt(EA/w));  gamma_max <= max_i 2 (c_{i-1} + c_i)/m_i.
    safety = 0.5.  The number of sub-steps per call is ceil(dt / h), fixed for the call (``max_substep_s``
    caps h further for accuracy studies).  Away from the ground the rule is re-evaluated every 8 steps (and
    after every node insertion / removal); when a node may touch the ground within the step it is
    evaluated every step, with the contact terms of the nodes near it.  docs/sim.md has the measured
    accuracy of the default against the explicit integrator.

:class:`CableIntegrator` reads the cable's state arrays (``_x``, ``_v``, ``_L``, ``_T``, ``_m``, ``_invm``,
``_l_last``) and keeps only its own: the last stable sub-step and the implicit solve's matrix cache.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from towcable.errors import UserError

__all__ = ["CableIntegrator"]

_SAFETY = 0.5
_RULE_EVERY = 8      # frames between full evaluations of the stable-step rule away from the ground


class CableIntegrator:
    """The cable's sub-step rule and tension solve (module docstring).

    State: ``h_stable`` the last stable sub-step [s] (None: evaluate the rule next step), the frames since
    the rule was evaluated, and the implicit solve's matrix coefficients for (h, L_0, k)."""

    def __init__(self, integrator: str = "implicit", theta: float = 1.0, max_substeps: int = 200,
                 max_substep_s: float | None = None):
        if integrator not in ("implicit", "explicit"):
            raise UserError(f"cable integrator must be 'implicit' or 'explicit' (got {integrator!r})")
        self.kind, self.theta, self.max_substeps = integrator, float(theta), int(max_substeps)
        self.max_substep_s = None if max_substep_s is None else float(max_substep_s)   # optional accuracy cap
        self.h_stable = None
        self.frames_since_rule = 0
        self.axcache = None

    def reset(self):
        """Forget the stable sub-step (after a remesh or a settle)."""
        self.h_stable = None

    def substeps(self, cable, t_s, dt):
        """(n, h): the number of sub-steps and their length [s] for a step of ``dt`` [s] from ``t_s``."""
        self.frames_since_rule += 1
        if (self.h_stable is None or self.frames_since_rule >= _RULE_EVERY or cable.contact.near
                or cable._l_last is None or cable.contact.may_touch(cable._x, cable._v, cable._radius, dt)):
            self.h_stable = self.stable_step(cable, t_s, dt)
            self.frames_since_rule = 0
        h_stable = self.h_stable if self.max_substep_s is None else min(self.h_stable, self.max_substep_s)
        n = min(self.max_substeps, max(1, math.ceil(dt / h_stable - 1e-9)))
        return n, dt / n

    def stable_step(self, cable, t_s, dt):
        """Largest stable sub-step [s] by the rule of the module docstring, from the quantities of the
        previous sub-step (segment lengths, tensions, drag rates)."""
        x, v, L, air = cable._x, cable._v, cable._L, cable.air
        if cable._l_last is None or cable._l_last.size != L.size or air.drag_rate.size != L.size:
            cable.contact.near = False
            air.need_rates = True
            cable._external(t_s, x, v, dt)
        l = cable._l_last
        EA = cable.EA
        T = np.maximum(cable._T, EA * (l - L) / L) if cable._T.size == L.size else EA * (l - L) / L
        kg_geo = 2.0 * np.maximum(T, 0.0) / l
        stiff = np.zeros(L.size + 1)
        stiff[:-1] += kg_geo
        stiff[1:] += kg_geo
        damp = np.zeros(L.size + 1)
        if not air.vacuum:
            dr = 0.5 * air.drag_rate
            damp[:-1] += dr
            damp[1:] += dr
            damp[-1] += air.tip_rate
        if self.kind == "explicit":
            kax = 2.0 * EA / L
            stiff[:-1] += kax
            stiff[1:] += kax
            damp[:-1] += 2.0 * cable.c_ax
            damp[1:] += 2.0 * cable.c_ax
        idx = cable.contact.find_near(x, v, cable._radius, dt)
        if idx.size:
            stiff[1 + idx] += cable.contact.kg
            damp[1 + idx] += cable.contact.damping_coefficient(cable._m[1 + idx])
        invm = cable._invm
        om2 = float(np.max(stiff[1:] * invm[1:]))
        gam = float(np.max(damp[1:] * invm[1:]))
        if om2 <= 0.0:
            return dt if gam <= 0 else min(dt, _SAFETY * 2.0 / gam)
        om = math.sqrt(om2)
        zeta = gam / (2.0 * om)
        return _SAFETY * 2.0 / om * (math.sqrt(1.0 + zeta * zeta) - zeta)

    def tensions(self, cable, h, e, l, v_pred, Ldot0):
        """Segment tensions T (k,) [N], >= 0, over a sub-step of h [s]: implicit along the frozen directions
        e (k, 3) with the velocities v_pred (k+1, 3) predicted from the other forces, or explicit from the
        present velocities.  ``l`` (k,) stretched lengths [m]; the top segment grows at Ldot0 [m/s]."""
        if self.kind == "implicit":
            T = self._implicit(cable, h, e, l, v_pred, Ldot0)
        else:
            L, v = cable._L, cable._v
            kax = cable.EA / L
            g = kax * (l - L)
            sdot = np.einsum("ij,ij->i", e, v[:-1] - v[1:])
            if Ldot0 != 0.0:
                sdot[0] -= l[0] / L[0] * Ldot0
            T = np.where(l > L, g + cable.c_ax * sdot, 0.0)
        return np.maximum(T, 0.0)

    def _implicit(self, cable, h, e, l, vt, Ldot0):
        L, invm, c_ax = cable._L, cable._invm, cable.c_ax
        key = (h, float(L[0]), L.size)
        if self.axcache is None or self.axcache[0] != key:
            kax = cable.EA / L
            b = self.theta * h * kax + c_ax
            bh = b * h
            self.axcache = (key, kax, b, bh, 1.0 + bh * (invm[:-1] + invm[1:]), -bh[1:] * invm[1:-1],
                            -bh[:-1] * invm[1:-1])
        _, kax, b, bh, diag, offl, offu = self.axcache
        g = kax * (l - L)
        if Ldot0 != 0.0:
            g[0] -= (self.theta * h * kax[0] + c_ax * l[0] / L[0]) * Ldot0
        sdot = np.einsum("ij,ij->i", e, vt[:-1] - vt[1:])
        rhs = g + b * sdot
        taut = l > L                   # active set: segments stretched at the start of the sub-step
        if not taut.all():             # slack rows: T = 0
            rhs = np.where(taut, rhs, 0.0)
            bh = np.where(taut, bh, 0.0)
            diag = 1.0 + bh * (invm[:-1] + invm[1:])
            offl, offu = -bh[1:] * invm[1:-1], -bh[:-1] * invm[1:-1]
        if L.size > 1:
            cosn = np.einsum("ij,ij->i", e[1:], e[:-1])
            return lapack.dgtsv(offl * cosn, diag, offu * cosn, rhs[:, None])[3][:, 0]
        return rhs / diag
