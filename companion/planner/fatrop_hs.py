"""Hermite–Simpson collocation written stage by stage for fatrop (CasADi's ``fatrop`` nlpsol plugin).

fatrop needs the NLP as an optimal-control stage structure: variables (s_k, c_k) in stage order,
gap-closing constraints with s_{k+1} alone on the left.  The usual implicit Hermite–Simpson form (f at
x_{k+1} inside stage k) is not of that form; this is the exact rewrite of ``notes.md``:

    stage state   s_k = [x_k, d_k, u_k, T]       d_k = f(x_k, u_k) imposed as a path equality
    stage control c_k = [x_m,k, u_m,k, v_k]
    x_{k+1} = 5 x_k + h (d_k + 2 f(x_m,k, u_m,k)) − 4 x_m,k           (Simpson with Hermite eliminated)
    d_{k+1} = d_k + (4 (x_k + x_{k+1}) − 8 x_m,k) / h                  (Hermite solved for f_{k+1})
    u_{k+1} = v_k,   T_{k+1} = T_k,   h = T/N;  no controls at the last stage.

Same scaled variables, cost (Simpson quadrature), path and final constraints as ``hermite_simpson.py``;
only the explicit dynamics f (no algebraic variables) is supported here.  The initial state enters as a
stage-0 equality x_0 = x0 (a parameter), not as equal bounds.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .hermite_simpson import HermiteSimpson


class FatropHS(HermiteSimpson):
    name = "hermite-simpson-fatrop"

    def __init__(self, ocp, N):
        super().__init__(ocp, N)
        if self.L.nz:
            raise ValueError("FatropHS needs the explicit dynamics (implicit=False)")
        nx, nu = self.L.nx, self.L.nu
        self.ns = 2 * nx + nu + 1            # [x, d, u, T]
        self.nc = nx + 2 * nu                # [xm, um, v]
        self.nw_f = N * (self.ns + self.nc) + self.ns

    # p of the fatrop NLP: [ocp params, x0 (scaled)]
    def p_value(self, p, x0):
        return np.concatenate([p, np.asarray(x0, float) / self.sx])

    def build(self, map_mode="serial"):
        N, nx, nu = self.N, self.L.nx, self.L.nu
        ns, nc = self.ns, self.nc
        w = ca.MX.sym("w", self.nw_f)
        p = ca.MX.sym("p", self.np + nx)
        pp, x0 = p[:self.np], p[self.np:]
        z0 = ca.MX(0, 1)
        def S(k):
            o = k * (ns + nc)
            return w[o:o + ns]
        def C(k):
            o = k * (ns + nc) + ns
            return w[o:o + nc]
        g, lbg, ubg, names = [], [], [], []
        self.ng_stage = []
        J = 0
        pl = [c.lb / c.scale for c in self.ocp.path]
        pu = [c.ub / c.scale for c in self.ocp.path]
        pn = [c.name for c in self.ocp.path]
        sn = [v.name for v in self.ocp.states]
        for k in range(N + 1):
            s = S(k)
            x, d, u, Tt = s[:nx], s[nx:2 * nx], s[2 * nx:2 * nx + nu], s[-1]
            T = Tt * self.sT
            h = T / N
            F, _, Lk, G, _ = self.point(x, u, z0, pp)
            # path constraints of stage k (after its variables)
            n0 = len(lbg)
            g0 = len(g)
            if k == 0:
                g.append(x - x0); lbg += [0] * nx; ubg += [0] * nx; names += [f"x0[{n}]" for n in sn]
            g.append(d - F); lbg += [0] * nx; ubg += [0] * nx; names += [f"d=f[{n}] k={k}" for n in sn]
            if k > 0:
                g.append(G); lbg += pl; ubg += pu; names += [f"{n} k={k}" for n in pn]
            wk = 1.0 if k in (0, N) else 2.0
            J = J + h / 6 * wk * Lk
            if k == N:
                J = J + self.mayer_fn(x, T, pp)
                g.append(self.final_fn(x, T, pp)); lbg += [c.lb / c.scale for c in self.ocp.final]
                ubg += [c.ub / c.scale for c in self.ocp.final]; names += [c.name for c in self.ocp.final]
                self.ng_stage.append(len(lbg) - n0)
                break
            c = C(k)
            xm, um, v = c[:nx], c[nx:nx + nu], c[nx + nu:]
            Fm, _, Lm, Gm, _ = self.point(xm, um, z0, pp)
            g.append(Gm); lbg += pl; ubg += pu; names += [f"{n} k={k}+1/2" for n in pn]
            J = J + h / 6 * 4 * Lm
            self.ng_stage.append(len(lbg) - n0)
            # gap-closing constraint: s_{k+1} alone on the left; fatrop wants it before stage k's path rows
            xn = 5 * x + h * (d + 2 * Fm) - 4 * xm
            dn = d + (4 * (x + xn) - 8 * xm) / h
            ng = len(lbg) - n0
            gk, lk, uk, nk = g[-(len(g) - g0):], lbg[n0:], ubg[n0:], names[n0:]
            del g[g0:], lbg[n0:], ubg[n0:], names[n0:]
            g.append(S(k + 1) - ca.vertcat(xn, dn, v, Tt)); lbg += [0] * ns; ubg += [0] * ns
            names += [f"gap k={k}"] * ns
            g += gk; lbg += lk; ubg += uk; names += nk
        self.g_names, self.lbg, self.ubg = names, np.array(lbg, float), np.array(ubg, float)
        self.nlp = {"x": w, "p": p, "f": J, "g": ca.vertcat(*g)}
        self.parts_fn = None
        return self.nlp

    def fatrop_structure(self):
        N = self.N
        return {"structure_detection": "manual", "N": N, "nx": [self.ns] * (N + 1), "nu": [self.nc] * N + [0],
                "ng": self.ng_stage, "equality": [bool(a == b) for a, b in zip(self.lbg, self.ubg)]}

    # ---- bounds, guesses, unpacking in the stage layout ------------------------------------------------
    def _stage_arrays(self, w):
        N, nx, nu, ns, nc = self.N, self.L.nx, self.L.nu, self.ns, self.nc
        body = np.asarray(w[:N * (ns + nc)]).reshape(N, ns + nc)
        last = np.asarray(w[N * (ns + nc):])
        Ss = np.vstack([body[:, :ns], last[None, :]])
        Cs = body[:, ns:]
        return Ss, Cs

    def unpack(self, w):
        N, nx, nu = self.N, self.L.nx, self.L.nu
        Ss, Cs = self._stage_arrays(np.asarray(w, float).ravel())
        T = float(Ss[0, -1] * self.sT)
        X = Ss[:, :nx] * self.sx
        U = Ss[:, 2 * nx:2 * nx + nu] * self.su
        Xm = Cs[:, :nx] * self.sx
        Um = Cs[:, nx:nx + nu] * self.su
        t = np.linspace(0, T, N + 1)
        return dict(T=T, X=X, U=U, Z=np.zeros((N + 1, 0)), Xm=Xm, Um=Um, Zm=np.zeros((N, 0)), t=t,
                    tm=t[:-1] + 0.5 * T / N)

    def pack(self, T, X, U, Z, Xm, Um, Zm, F=None):
        N = self.N
        Xs, Us = np.atleast_2d(X) / self.sx, np.atleast_2d(U) / self.su
        Xms, Ums = np.atleast_2d(Xm) / self.sx, np.atleast_2d(Um) / self.su
        if F is None:          # d_k = f(x_k, u_k) at the guess (scaled), from the point function
            Pm = self.point.map(N + 1)
            D = np.array(Pm(Xs.T, Us.T, np.zeros((0, N + 1)), np.zeros((self.np, N + 1)))[0]).T
        else:
            D = np.atleast_2d(F) / self.sx
        Tt = np.full((N + 1, 1), T / self.sT)
        Ss = np.hstack([Xs, D, Us, Tt])
        Cs = np.hstack([Xms, Ums, Us[1:]])
        return np.concatenate([np.hstack([Ss[:-1], Cs]).ravel(), Ss[-1]])

    def bounds(self, x0, T_lb, T_ub):
        N, nx = self.N, self.L.nx
        inf = np.full(nx, np.inf)
        sl = np.concatenate([self.xlb / self.sx, -inf, self.ulb / self.su, [T_lb / self.sT]])
        su = np.concatenate([self.xub / self.sx, inf, self.uub / self.su, [T_ub / self.sT]])
        cl = np.concatenate([self.xlb / self.sx, self.ulb / self.su, self.ulb / self.su])
        cu = np.concatenate([self.xub / self.sx, self.uub / self.su, self.uub / self.su])
        # the initial state is imposed by the stage-0 equality; keep its bounds open
        sl0, su0 = sl.copy(), su.copy()
        sl0[:nx], su0[:nx] = -np.inf, np.inf
        lbx = np.concatenate([sl0, cl] + [sl, cl] * (N - 1) + [sl])
        ubx = np.concatenate([su0, cu] + [su, cu] * (N - 1) + [su])
        return lbx, ubx
