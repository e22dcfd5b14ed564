"""Kane's equations for a system of point masses (paper eqs 20-22, 25).

Given node positions r_j(q, l1) as CasADi SX expressions of the generalised coordinates q and of the
prescribed (rheonomic) length l1(t), their masses m_j and the external forces F_j:

    v_j  = J_j qdot + (dr_j/dl1) l1dot,         J_j = dr_j/dq = dv_j/dqdot (partial velocities)
    a_j  = J_j qddot + h_j,    h_j = (dv_j/dq) qdot + (dv_j/dl1) l1dot + (dv_j/dl1dot) l1ddot
    F*_k + F_k = 0  (eq 20):   sum_j J_j^T (F_j - m_j a_j) = 0                     (eqs 21-22)
    =>  M qddot = B,   M = sum_j m_j J_j^T J_j,   B = sum_j J_j^T (F_j - m_j h_j)   (eq 25)

J_j comes from casadi.jacobian and h_j from casadi.jtimes (a forward directional derivative), so
both are exact.  M is symmetric positive definite (as long as the partial velocities are
independent); it is solved by an explicit LDL^T factorisation written in SX (``ldl_solve``): no
pivoting is needed for an SPD matrix, the formula is a fixed short sequence of scalar operations
(O(k^3/6) for k coordinates), and it differentiates cheaply.  Structural zeros of M (the aircraft
block is m_total * I) are skipped.
"""
from __future__ import annotations

import casadi as ca


def kane(q, qd, l1, l1d, l1dd, positions, masses, forces):
    """Returns M, B and, per node, (J_j, h_j, v_j) so that a_j = J_j qdd + h_j."""
    xs = ca.vertcat(q, l1, l1d)
    xds = ca.vertcat(qd, l1d, l1dd)
    M = ca.SX.zeros(q.numel(), q.numel())
    B = ca.SX.zeros(q.numel(), 1)
    nodes = []
    for r, m, F in zip(positions, masses, forces):
        J = ca.jacobian(r, q)
        v = ca.mtimes(J, qd) + ca.jacobian(r, l1) * l1d
        h = ca.jtimes(v, xs, xds)
        M = M + m * ca.mtimes(J.T, J)
        B = B + ca.mtimes(J.T, F - m * h)
        nodes.append((J, h, v))
    return M, B, nodes


def ldl_solve(M, b):
    """x with M x = b for a symmetric positive-definite SX matrix M: explicit LDL^T, no pivoting."""
    k = M.shape[0]
    Mij = [[M[i, j] for j in range(k)] for i in range(k)]
    L = [[None] * k for _ in range(k)]
    D = [None] * k

    def is_zero(e):
        return e.is_zero()

    for j in range(k):
        d = Mij[j][j]
        for p in range(j):
            if not is_zero(L[j][p]):
                d = d - L[j][p] * L[j][p] * D[p]
        D[j] = d
        for i in range(j + 1, k):
            s = Mij[i][j]
            for p in range(j):
                if not (is_zero(L[i][p]) or is_zero(L[j][p])):
                    s = s - L[i][p] * L[j][p] * D[p]
            L[i][j] = ca.SX(0) if is_zero(s) else s / D[j]
    y = [None] * k
    for i in range(k):
        s = b[i]
        for p in range(i):
            if not is_zero(L[i][p]):
                s = s - L[i][p] * y[p]
        y[i] = s
    x = [None] * k
    for i in reversed(range(k)):
        s = y[i] / D[i]
        for p in range(i + 1, k):
            if not is_zero(L[p][i]):
                s = s - L[p][i] * x[p]
        x[i] = s
    return ca.vertcat(*x)
