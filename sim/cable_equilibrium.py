"""Exact steady shape of the *discrete* lumped cable (sim/cable.py) for a tow point at constant velocity.

In steady tow every node moves with the tow velocity V, so there is no inertia and no damping (no strain
rate) and the static balance of node i (1..k) is, with P_j = T_j e_j the tension vector of segment j
(e_j from its lower to its upper node):

    P_{i-1} = P_i - F_i,   F_i = m_i g z_hat + D_{i-1}/2 + D_i/2  (+ payload drag at i = k),  P_k = 0,

where the drag D_j of segment j depends on its own direction e_j = P_j/|P_j| and stretched length
l_j = L_j (1 + |P_j|/EA).  Shooting from the payload up, each segment is one 3-unknown root-finding problem
P_j + D_j(P_j)/2 = P_{j+1} - m_{j+1} g z_hat - D_{j+1}/2 (- payload drag) (scipy.optimize.root, started from
the right-hand side; |dD/dP| << 1 so it converges in a few iterations).  Then the nodes are placed from the
tow point down, x_{j+1} = x_j - l_j e_j.  Air density and wind depend on where the nodes are, so the
shooting is repeated with the new positions until they move less than 1e-9 m (an outer fixed point that
contracts quickly: the density changes ~1e-4 per metre).  The force on the aircraft is
F = -P_0 + m_0 g z_hat + D_0 / 2, the same expression the time stepping uses.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import root

__all__ = ["settle_discrete", "static_residual"]

_Z = np.array([0.0, 0.0, 1.0])


def _air(cable, t_s, x, v_tow):
    v = np.broadcast_to(v_tow, x.shape)
    if cable.air.vacuum:
        return np.zeros_like(x), np.zeros(x.shape[0])
    return cable.air.relative(t_s, x, v)


def settle_discrete(cable, p_tow, v_tow, t_s=0.0, tol_m=1e-9, max_outer=60):
    """(positions (k+1, 3), tow force (3,), tensions (k,)) of the steady discrete cable."""
    L, m, g, EA = cable._L, cable._m, cable.g, cable.EA
    k = L.size
    # first guess: hanging straight down from the tow point (only used for densities and winds)
    x = p_tow + np.outer(np.concatenate([[0.0], np.cumsum(L)]), _Z)
    P = np.zeros((k, 3))
    D = np.zeros((k, 3))
    lseg = L.copy()
    for _ in range(max_outer):
        u, rho = _air(cable, t_s, x, v_tow)
        P_below = np.zeros(3)
        D_below = np.zeros(3)
        for j in range(k - 1, -1, -1):
            node = j + 1
            A = P_below - m[node] * g * _Z - 0.5 * D_below
            if node == k and not cable.air.vacuum:
                A = A - cable.air.payload_drag(u[-1], rho[-1])
            uj, rj = u[j:j + 2], rho[j:j + 2]

            def drag(Pv, j=j, uj=uj, rj=rj):
                T = np.sqrt(Pv @ Pv)
                e = (Pv / T)[None, :]
                l = np.array([L[j] * (1.0 + T / EA)])
                return cable.air.segment_drag(e, l, uj, rj)[0]

            if cable.air.vacuum:
                Pj = A
            else:
                sol = root(lambda Pv: Pv + 0.5 * drag(Pv) - A, A, method="hybr", tol=1e-14)
                Pj = sol.x
            T = np.sqrt(Pj @ Pj)
            P[j] = Pj
            lseg[j] = L[j] * (1.0 + T / EA)
            D[j] = 0.0 if cable.air.vacuum else drag(Pj)
            P_below, D_below = Pj, D[j]
        e = P / np.linalg.norm(P, axis=1, keepdims=True)
        x_new = np.empty_like(x)
        x_new[0] = p_tow
        x_new[1:] = p_tow - np.cumsum(lseg[:, None] * e, axis=0)
        moved = float(np.max(np.abs(x_new - x)))
        x = x_new
        if moved < tol_m:
            break
    F_tow = -P[0] + m[0] * g * _Z + 0.5 * D[0]
    return x, F_tow, np.linalg.norm(P, axis=1)


def static_residual(cable, v_tow, t_s=0.0):
    """Net force on every free node (k, 3) [N] of the present shape moving rigidly at ``v_tow``."""
    x = cable._x
    v = np.broadcast_to(np.asarray(v_tow, float), x.shape).copy()
    saved = cable.contact.near
    cable.contact.near = False
    F, e, l = cable._external(t_s, x, v, 1.0)
    cable.contact.near = saved
    T = np.maximum(cable.EA * (l - cable._L) / cable._L, 0.0)
    Tv = T[:, None] * e
    F[1:] += Tv
    F[:-1] -= Tv
    return F[1:]
