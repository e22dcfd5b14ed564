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
        """The NLP in fatrop's stage order: stage k's gap-closing rows (s_{k+1} alone on the left: fatrop
        wants them before stage k's own rows), then its own rows (``_stage``); no controls at k = N."""
        N, nx = self.N, self.L.nx
        w = ca.MX.sym("w", self.nw_f)
        p = ca.MX.sym("p", self.np + nx)
        pp, x0 = p[:self.np], p[self.np:]
        rows, J = _Rows(), 0
        self.ng_stage = []
        for k in range(N + 1):
            stage, gap, J = self._stage(w, k, pp, x0, J)
            self.ng_stage.append(len(stage))
            if gap is not None:
                rows.extend(gap)
            rows.extend(stage)
        self.g_names, self.lbg, self.ubg = rows.names, np.array(rows.lb, float), np.array(rows.ub, float)
        self.g_scale, self.g_unit = np.array(rows.scales, float), rows.units
        self.nlp = {"x": w, "p": p, "f": J, "g": ca.vertcat(*rows.g)}
        self.parts_fn = None
        return self.nlp

    def _s(self, w, k):
        """Stage state s_k = [x_k, d_k, u_k, T] (scaled) of w."""
        ns, nc = self.ns, self.nc
        return w[k * (ns + nc):k * (ns + nc) + ns]

    def _c(self, w, k):
        """Stage control c_k = [x_m,k, u_m,k, v_k] (scaled) of w."""
        ns, nc = self.ns, self.nc
        return w[k * (ns + nc) + ns:(k + 1) * (ns + nc)]

    def _stage(self, w, k, pp, x0, J):
        """(stage k's own rows, its gap-closing rows or None at k = N, J plus the stage's Simpson share
        of the cost and, at k = N, the Mayer terms).  Own rows: x_0 = x0 (k = 0), d_k = f(x_k, u_k),
        the path constraints at x_k (k > 0) and x_m,k, the final constraints (k = N)."""
        N, nx, nu, ocp = self.N, self.L.nx, self.L.nu, self.ocp
        z0 = ca.MX(0, 1)
        sn, su = [v.name for v in ocp.states], [v.unit for v in ocp.states]
        s = self._s(w, k)
        x, d, u, Tt = s[:nx], s[nx:2 * nx], s[2 * nx:2 * nx + nu], s[-1]
        T = Tt * self.sT
        h = T / N
        F, _, Lk, G, _ = self.point(x, u, z0, pp)
        stage = _Rows()
        if k == 0:
            stage.add(x - x0, 0.0, 0.0, [f"x0[{n}]" for n in sn], self.sx, su)
        stage.add(d - F, 0.0, 0.0, [f"d=f[{n}] k={k}" for n in sn], self.sx, [f"{un}/s" for un in su])
        if k > 0:
            stage.path(ocp.path, G, f"k={k}")
        J = J + h / 6 * (1.0 if k in (0, N) else 2.0) * Lk
        if k == N:
            J = J + self.mayer_fn(x, T, pp)
            stage.add(self.final_fn(x, T, pp), [c.lb / c.scale for c in ocp.final],
                      [c.ub / c.scale for c in ocp.final], [c.name for c in ocp.final],
                      [c.scale for c in ocp.final], [c.unit for c in ocp.final])
            return stage, None, J
        c = self._c(w, k)
        xm, um, v = c[:nx], c[nx:nx + nu], c[nx + nu:]
        Fm, _, Lm, Gm, _ = self.point(xm, um, z0, pp)
        stage.path(ocp.path, Gm, f"k={k}+1/2")
        J = J + h / 6 * 4 * Lm
        xn = 5 * x + h * (d + 2 * Fm) - 4 * xm
        dn = d + (4 * (x + xn) - 8 * xm) / h
        return stage, self._gap(k, self._s(w, k + 1) - ca.vertcat(xn, dn, v, Tt)), J

    def _gap(self, k, expr):
        """The gap-closing rows s_{k+1} − (x_{k+1}, d_{k+1}, v_k, T_k) = 0 of stage k, labelled."""
        ocp = self.ocp
        sn, su = [v.name for v in ocp.states], [v.unit for v in ocp.states]
        gap = _Rows()
        gap.add(expr, 0.0, 0.0,
                [f"gap[{n}] k={k}" for n in sn + [f"d_{m}" for m in sn] + [c.name for c in ocp.controls] + ["T"]],
                list(self.sx) + list(self.sx) + list(self.su) + [self.sT],
                su + [f"{un}/s" for un in su] + [c.unit for c in ocp.controls] + ["s"])
        return gap

    def fatrop_structure(self):
        N = self.N
        return {"structure_detection": "manual", "N": N, "nx": [self.ns] * (N + 1), "nu": [self.nc] * N + [0],
                "ng": self.ng_stage, "equality": [bool(a == b) for a, b in zip(self.lbg, self.ubg)]}

    # ---- bounds, guesses, unpacking in the stage layout ------------------------------------------------
    def _stage_arrays(self, w):
        N, ns, nc = self.N, self.ns, self.nc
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


class _Rows:
    """Constraint rows in order: expressions, bounds, names, scales (row × scale = the constraint in its
    unit) and units."""

    def __init__(self):
        self.g, self.lb, self.ub, self.names, self.scales, self.units = [], [], [], [], [], []

    def __len__(self):
        return len(self.lb)

    def add(self, expr, lb, ub, names, scales, units):
        m = len(names)
        self.g.append(expr)
        self.lb += list(np.broadcast_to(lb, (m,)))
        self.ub += list(np.broadcast_to(ub, (m,)))
        self.names += list(names)
        self.scales += list(scales)
        self.units += list(units)

    def path(self, cons, G, tag):
        """The path constraints ``cons`` at one point, values G (scaled)."""
        self.add(G, [c.lb / c.scale for c in cons], [c.ub / c.scale for c in cons], [f"{c.name} {tag}" for c in cons],
                 [c.scale for c in cons], [c.unit for c in cons])

    def extend(self, other):
        for a in ("g", "lb", "ub", "names", "scales", "units"):
            getattr(self, a).extend(getattr(other, a))
