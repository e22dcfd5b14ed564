"""Moving a plan onto the mesh of a later solve (shrinking horizon): the warm start of a replan.

``shifted(planner, plan, t_now)``: the primal w of ``plan`` re-sampled on [t_now, T] with N intervals of the
planner's transcription (Hermite cubic states, quadratic controls: the interpolation the collocation
implies, ``result.interp_plan``).  ``shifted_duals``: its multipliers, linearly in time (per-point rows at
the collocation points, defect rows at the interval centres).  Hermite–Simpson layout only
(``hermite_simpson.py``); fatrop re-solves take the primal alone.
"""
from __future__ import annotations

import numpy as np

from .result import interp_plan


def shifted(planner, plan, t_now):
    """w of ``plan`` re-sampled on the new mesh [t_now, T_prev] (Hermite cubic states, quadratic controls)."""
    T = plan.T - t_now
    N = planner.N
    t = t_now + np.linspace(0, T, N + 1)
    tm = t[:-1] + 0.5 * T / N
    X, U, Z = interp_plan(planner, plan, t)
    Xm, Um, Zm = interp_plan(planner, plan, tm)
    return planner.tr.pack(T, X, U, Z, Xm, Um, Zm)


def shifted_duals(planner, plan, t_now):
    """Multipliers of ``plan`` re-sampled (linearly in time) on the shrunk mesh: per-point rows at the
    collocation points, defect rows at the interval centres."""
    tr, L, N = planner.tr, planner.tr.L, planner.N
    T_old, T_new = plan.T, plan.T - t_now
    tc_old = np.empty(2 * N + 1)
    tc_old[0::2] = np.linspace(0, T_old, N + 1)
    tc_old[1::2] = tc_old[0:-1:2] + 0.5 * T_old / N
    tc_new = t_now + (tc_old / T_old) * T_new
    tk_old = (np.arange(N) + 0.5) * T_old / N
    tk_new = t_now + tk_old / T_old * T_new

    def interp(tq, t, A):            # A: len(t) x m
        return np.array([np.interp(tq, t, A[:, j]) for j in range(A.shape[1])]).T if A.size else A

    # lam_x: per collocation point blocks (x, u, z), in time order
    lx = plan.lam_x
    S = lx[:N * L.blk].reshape(N, L.blk)
    pts = np.empty((2 * N + 1, L.pt))
    pts[0:-1:2], pts[1::2], pts[-1] = S[:, 1:1 + L.pt], S[:, 1 + L.pt:], lx[N * L.blk:]
    new = interp(tc_new, tc_old, pts)
    S2 = np.hstack([S[:, :1], new[0:-1:2], new[1::2]])
    lam_x = np.concatenate([S2.ravel(), new[-1]])
    # lam_g
    lg = plan.lam_g
    nd = N * L.nx
    simpson = lg[:nd].reshape(N, L.nx)
    hermite = lg[nd:2 * nd].reshape(N, L.nx)
    o = 2 * nd
    na = (2 * N + 1) * tr.nalg
    alg = lg[o:o + na].reshape(2 * N + 1, tr.nalg)            # nodes 0..N, then mids
    o += na
    npth = 2 * N * tr.npath
    path = lg[o:o + npth].reshape(2 * N, tr.npath)            # nodes 1..N, then mids
    fin = lg[o + npth:]
    t_alg_old = np.concatenate([tc_old[0::2], tc_old[1::2]])
    t_alg_new = np.concatenate([tc_new[0::2], tc_new[1::2]])
    order = np.argsort(t_alg_old)
    alg_new = interp(t_alg_new, t_alg_old[order], alg[order])
    t_p_old = np.concatenate([tc_old[2::2], tc_old[1::2]])
    t_p_new = np.concatenate([tc_new[2::2], tc_new[1::2]])
    order = np.argsort(t_p_old)
    path_new = interp(t_p_new, t_p_old[order], path[order]) if tr.npath else path
    lam_g = np.concatenate([interp(tk_new, tk_old, simpson).ravel(), interp(tk_new, tk_old, hermite).ravel(),
                            alg_new.ravel(), path_new.ravel(), fin])
    return lam_x, lam_g
