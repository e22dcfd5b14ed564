"""Hermite–Simpson direct collocation of a :class:`companion.planner.declare.OCP` (separated form).

Mesh: N equal intervals of h = T/N on [0, T] (T free).  Variables, all *scaled* (x = s_x·x̃, …), laid out
stage by stage:

    w = [(T̃_k, x̃_k, ũ_k, z̃_k, x̃_m,k, ũ_m,k, z̃_m,k) for k = 0…N−1,  (x̃_N, ũ_N, z̃_N)]

with T̃_k the final time as seen by interval k and T̃_{k+1} = T̃_k (so w[0] is T̃ and w[1:1+nx] is x̃_0).

where _m,k is the interval midpoint.  With F = ẋ/s_x evaluated at the 2N+1 collocation points
(one point Function mapped over the whole mesh — CasADi ``map``):

    Simpson   x̃_{k+1} − x̃_k − h/6 (F_k + 4 F_m,k + F_{k+1}) = 0
    Hermite   x̃_m,k − (x̃_k + x̃_{k+1})/2 − h/8 (F_k − F_{k+1}) = 0
    algebraic residuals (implicit dynamics) = 0           at every point
    path constraints lb <= g <= ub                        at every point except the fixed initial node
    final constraints                                     at x̃_N
    cost  h/6 Σ (L_k + 4 L_m,k + L_{k+1})                 (Simpson quadrature of the integrand;
                                                          divided by T for ocp.objective_per_time)
          + the Mayer terms at x̃_N
    periodic  x̃_N − x̃_0 = offset/s_x, ũ_N = ũ_0           (ocp.subject_to_periodic; rows appended last)

The state is a C¹ piecewise cubic (the Hermite interpolant through x_k, x_{k+1} with slopes f_k, f_{k+1}),
the control a piecewise quadratic through u_k, u_m,k, u_{k+1}.  The local error of the state is
O(h⁵), the global error O(h⁴).  The initial state is fixed by bounds (lbx = ubx = x0/s_x) except for
the entries of x0 that are NaN.  Path constraints are not imposed at node 0 (fixed); a periodic problem
has them at node N, which equals node 0 up to the offsets.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .declare import OCP


@dataclass
class Layout:
    N: int
    nx: int
    nu: int
    nz: int

    @property
    def pt(self):
        return self.nx + self.nu + self.nz

    @property
    def blk(self):
        return 1 + 2 * self.pt

    @property
    def nw(self):
        return self.N * self.blk + self.pt


def _labels(rows, tag=None):
    """(names, scales, units) of constraint rows (declare.py's), each name followed by ``tag``."""
    return ([c.name if tag is None else f"{c.name} {tag}" for c in rows], [c.scale for c in rows],
            [c.unit for c in rows])


class HermiteSimpson:
    """Transcribe ``ocp`` on ``N`` intervals.  ``expand`` turns the MX graph into SX for the solver."""

    name = "hermite-simpson"

    def __init__(self, ocp: OCP, N: int):
        self.ocp, self.N = ocp, int(N)
        nx, nu, nz = len(ocp.states), len(ocp.controls), len(ocp.algebraics)
        self.L = Layout(self.N, nx, nu, nz)
        self.xlb, self.xub, self.sx = OCP.bounds(ocp.states)
        self.ulb, self.uub, self.su = OCP.bounds(ocp.controls)
        self.zlb, self.zub, self.sz = OCP.bounds(ocp.algebraics)
        self.sT = max(ocp.T_guess, 1e-3)
        self.np = int(ocp.p.numel())

        # ---- the point function, in scaled variables --------------------------------------------
        xs, us, zs = ca.SX.sym("xs", nx), ca.SX.sym("us", nu), ca.SX.sym("zs", nz)
        p = ocp.p
        subs_from = [ocp.x, ocp.u, ocp.z]
        subs_to = [xs * self.sx, us * self.su, zs * self.sz]
        def sub(e):
            return ca.substitute([e], subs_from, subs_to)[0]
        F = sub(ocp.xdot()) / self.sx
        A = sub(ca.vertcat(*[c.expr / c.scale for c in ocp.alg])) if ocp.alg else ca.SX(0, 1)
        Lint = sub(ocp.integrand) if ocp.integrand is not None else ca.SX(0)
        parts = ca.vertcat(*[sub(e) for e in ocp.integrand_parts.values()]) if ocp.integrand_parts else ca.SX(0, 1)
        G = sub(ca.vertcat(*[c.expr / c.scale for c in ocp.path])) if ocp.path else ca.SX(0, 1)
        self.point = ca.Function("point", [xs, us, zs, p], [F, A, Lint, G, parts],
                                 ["x", "u", "z", "p"], ["F", "alg", "L", "path", "parts"])
        Tsym = ca.SX.sym("T")
        Gf = ca.substitute([ca.vertcat(*[c.expr / c.scale for c in ocp.final])], [ocp.x], [xs * self.sx])[0] \
            if ocp.final else ca.SX(0, 1)
        self.final_fn = ca.Function("final", [xs, Tsym, p], [Gf])
        # Mayer terms (ocp.add_objective_final): their sum and each one, at the last node
        Mp = [ca.substitute([e], [ocp.x], [xs * self.sx])[0] for e in ocp.mayer.values()]
        self.mayer_fn = ca.Function("mayer", [xs, Tsym, p], [sum(Mp) if Mp else ca.SX(0)])
        self.mayer_parts_fn = ca.Function("mayer_parts", [xs, Tsym, p], [ca.vertcat(*Mp) if Mp else ca.SX(0, 1)])
        self.nalg, self.npath, self.nfin = int(A.numel()), int(G.numel()), int(Gf.numel())
        self.nparts = int(parts.numel())

    # ---- NLP ---------------------------------------------------------------------------------------
    def split(self, w):
        """(T (1×N, per interval), X (nx×N+1), U, Z, Xm (nx×N), Um, Zm) of a (symbolic or numeric) w, scaled."""
        L = self.L
        S = ca.reshape(w[:L.N * L.blk], L.blk, L.N)
        T = S[0, :] * self.sT
        S = S[1:, :]
        last = w[L.N * L.blk:]
        o = [0, L.nx, L.nx + L.nu, L.pt, L.pt + L.nx, L.pt + L.nx + L.nu, 2 * L.pt]
        X = ca.horzcat(S[o[0]:o[1], :], last[0:L.nx])
        U = ca.horzcat(S[o[1]:o[2], :], last[L.nx:L.nx + L.nu])
        Z = ca.horzcat(S[o[2]:o[3], :], last[L.nx + L.nu:])
        return T, X, U, Z, S[o[3]:o[4], :], S[o[4]:o[5], :], S[o[5]:o[6], :]

    def _point_layout(self):
        """w-index of every point's (x̃, ũ, z̃) entries: nv × (2N+1), nodes 0..N then midpoints 0..N−1."""
        T, X, U, Z, Xm, Um, Zm = (np.array(ca.DM(a)).astype(int) for a in self.split(ca.DM(np.arange(self.L.nw))))
        return np.vstack([np.hstack([X, Xm]), np.hstack([U, Um]), np.hstack([Z, Zm])])

    def _glin(self):
        """The transcription's own algebra, in SX: (J, g) = GL(w, Y, p) with Y (ny × 2N+1) the point outputs
        [F; alg; L; path].  Linear in Y and in w except through h = T/N and the final constraints."""
        L, N = self.L, self.N
        nx, na, npth = L.nx, self.nalg, self.npath
        self.ny = ny = nx + na + 1 + npth
        w = ca.SX.sym("w", L.nw)
        Y = ca.SX.sym("Y", ny, 2 * N + 1)
        p = ca.SX.sym("p", self.np)
        T, X, U, Z, Xm, Um, Zm = self.split(w)
        h = T / N                                                 # 1 x N: each interval's own copy
        hx = ca.repmat(h, nx, 1)
        F, A, Lc, G = Y[:nx, :], Y[nx:nx + na, :], Y[nx + na, :], Y[nx + na + 1:, :]
        Fn, Fm = F[:, :N + 1], F[:, N + 1:]
        simpson = X[:, 1:] - X[:, :-1] - hx / 6 * (Fn[:, :-1] + 4 * Fm + Fn[:, 1:])
        hermite = Xm - 0.5 * (X[:, :-1] + X[:, 1:]) - hx / 8 * (Fn[:, :-1] - Fn[:, 1:])
        J = ca.sum2(h / 6 * (Lc[:, :N] + Lc[:, 1:N + 1] + 4 * Lc[:, N + 1:]))
        if self.ocp.per_time:
            J = J / T[0, -1]
        J = J + self.mayer_fn(X[:, -1], T[0, -1], p)
        Gpath = ca.horzcat(G[:, 1:N + 1], G[:, N + 1:])          # node 0 is fixed: no path constraint there
        gfin = self.final_fn(X[:, -1], T[0, -1], p)
        # T is a variable of every interval, equal across intervals: keeps the KKT matrix banded
        # (one global T couples every defect row; MUMPS then scaled ~11x per 4x nodes, measured)
        tcont = (T[0, 1:] - T[0, :-1]).T / self.sT
        g = ca.vertcat(ca.vec(simpson), ca.vec(hermite), ca.vec(A), ca.vec(Gpath), gfin, tcont,
                       self._periodic_rows(X, U))
        return w, Y, p, J, g

    def _periodic_rows(self, X, U):
        """x̃_N − x̃_0 − offset/s_x for the periodic states, ũ_N − ũ_0 (ocp.subject_to_periodic)."""
        ocp = self.ocp
        ix = [k for k, v in enumerate(ocp.states) if v.name in ocp.periodic]
        off = np.array([ocp.periodic[ocp.states[k].name] / self.sx[k] for k in ix])
        rows = [X[ix, -1] - X[ix, 0] - off] if ix else []
        if ocp.periodic_controls:
            rows.append(U[:, -1] - U[:, 0])
        return ca.vertcat(*rows) if rows else ca.SX(0, 1)

    def build(self, map_mode="serial"):
        """The NLP dict {x, p, f, g} (MX: the point Function mapped over the 2N+1 points, then the
        transcription algebra GL), with lbg/ubg and a name for every constraint row."""
        L, N = self.L, self.N
        ws, Ys, ps, Js, gs = self._glin()
        self.GL = ca.Function("hs_glin", [ws, ca.vec(Ys), ps], [Js, gs])
        self._sym = (ws, Ys, ps, Js, gs)
        self.widx = self._point_layout()
        w = ca.MX.sym("w", L.nw)
        p = ca.MX.sym("p", self.np)
        V = w[self.widx.T.ravel().tolist()]                       # points' entries, point-major
        V = ca.reshape(V, L.pt, 2 * N + 1)
        self.Pm = Pm = self.point.map(2 * N + 1, map_mode)
        F, A, Lc, G, parts = Pm(V[:L.nx, :], V[L.nx:L.nx + L.nu, :], V[L.nx + L.nu:, :], ca.repmat(p, 1, 2 * N + 1))
        Y = ca.vertcat(F, A, Lc, G)
        J, g = self.GL(w, ca.vec(Y), p)
        self.g_names, self.g_scale, self.g_unit = self._row_labels()
        self.lbg, self.ubg = self._row_bounds()
        self.nlp = {"x": w, "p": p, "f": J, "g": g}
        Tm = w[0] * self.sT
        h = Tm / N
        quad = h / 6 * (ca.sum2(parts[:, :N]) + ca.sum2(parts[:, 1:N + 1]) + 4 * ca.sum2(parts[:, N + 1:]))
        self.parts_fn = ca.Function("parts", [w, p], [quad / Tm if self.ocp.per_time else quad])
        self.path_fn = ca.Function("pathvals", [w, p], [G])
        return self.nlp

    def _row_labels(self):
        """(name, scale, unit) of every row of g, in _glin's order (simpson, hermite, algebraic, path,
        final, T continuity, periodic).  A row's value times its scale is the constraint in its own
        unit (diagnose.py)."""
        ocp, N = self.ocp, self.N
        names, scales, units = [], [], []

        def add(labels, row_scales, row_units):
            names.extend(labels)
            scales.extend(row_scales)
            units.extend(row_units)
        x_units = [v.unit for v in ocp.states]
        for tag in ("simpson", "hermite"):
            for k in range(N):
                add([f"{tag}[{v.name}] k={k}" for v in ocp.states], self.sx, x_units)
        pts = [f"k={k}" for k in range(N + 1)] + [f"k={k}+1/2" for k in range(N)]
        for pt in pts:
            add(*_labels(ocp.alg, pt))
        for pt in pts[1:]:
            add(*_labels(ocp.path, pt))
        add(*_labels(ocp.final))
        add([f"T continuity k={k + 1}" for k in range(N - 1)], [self.sT] * (N - 1), ["s"] * (N - 1))
        pv = [k for k, v in enumerate(ocp.states) if v.name in ocp.periodic]
        add([f"periodic[{ocp.states[k].name}]" for k in pv], self.sx[pv], [x_units[k] for k in pv])
        if ocp.periodic_controls:
            add([f"periodic[{v.name}]" for v in ocp.controls], self.su, [v.unit for v in ocp.controls])
        return names, np.array(scales, float), units

    def _row_bounds(self):
        """(lbg, ubg), scaled, in _glin's row order: the defects, algebraic, T continuity and periodic
        rows are equalities (0); path and final rows have their constraints' bounds."""
        ocp, N, L = self.ocp, self.N, self.L
        nper = len(ocp.periodic) + (L.nu if ocp.periodic_controls else 0)
        zeros_head = np.zeros(2 * N * L.nx + (2 * N + 1) * self.nalg)
        zeros_tail = np.zeros(N - 1 + nper)

        def side(bound):
            return np.concatenate([zeros_head, np.tile([bound(c) / c.scale for c in ocp.path], 2 * N),
                                   [bound(c) / c.scale for c in ocp.final], zeros_tail])
        return side(lambda c: c.lb), side(lambda c: c.ub)

    # ---- exact derivatives assembled from per-point derivatives -----------------------------------
    def structured_derivatives(self, compile_fn=None):
        """nlpsol options {grad_f, jac_g, hess_lag}: exact first and second derivatives assembled from
        the derivatives of the *point* function (one point's Jacobian and Lagrangian Hessian, mapped
        over the 2N+1 points) and of the cheap transcription algebra GL.  ``compile_fn(Function) ->
        Function`` may replace the two point-derivative Functions by compiled ones (list in, list out)."""
        L, N = self.L, self.N
        M = 2 * N + 1
        ny, ng = self.ny, self._sym[4].numel()
        PJ, PH, Jp, Hp = self._point_derivatives(compile_fn)
        spJ, order = self._mapped_sparsity(Jp, M, jacobian=True)
        spH, horder = self._mapped_sparsity(Hp, M, jacobian=False)
        GLd, GLh = self._glin_derivatives()
        # -- MX assembly
        w = ca.MX.sym("w", L.nw)
        p = ca.MX.sym("p", self.np)
        lf = ca.MX.sym("lam_f")
        lg = ca.MX.sym("lam_g", ng)
        V = ca.reshape(w[self.widx.T.ravel().tolist()], L.pt, M)
        PJm, PHm = PJ.map(M, "serial"), PH.map(M, "serial")
        Ym, Jnz = PJm(V, ca.repmat(p, 1, M))
        Yvec = ca.vec(Ym)
        Jy = ca.MX(spJ, ca.vec(Jnz)[order.tolist()])
        Jgw, JgY, gJw, gJY = GLd(w, Yvec, p)
        J, g = self.GL(w, Yvec, p)
        jac = Jgw + ca.mtimes(JgY, Jy)
        grad = gJw + ca.mtimes(Jy.T, gJY)
        Hww, C, muYv = GLh(w, Yvec, p, lf, lg)
        Hnz = PHm(V, ca.repmat(p, 1, M), ca.reshape(muYv, ny, M))
        Hpts = ca.MX(spH, ca.vec(Hnz)[horder.tolist()])
        H = ca.triu(Hww + Hpts + ca.mtimes(C, Jy))
        jac_g = ca.Function("nlp_jac_g", [w, p], [g, jac], ["x", "p"], ["g", "jac_g_x"])
        grad_f = ca.Function("nlp_grad_f", [w, p], [J, grad], ["x", "p"], ["f", "grad_f_x"])
        hess = ca.Function("nlp_hess_l", [w, p, lf, lg], [H], ["x", "p", "lam_f", "lam_g"],
                           ["triu_hess_gamma_x_x"])
        return {"jac_g": jac_g, "grad_f": grad_f, "hess_lag": hess}

    def _point_derivatives(self, compile_fn):
        """(PJ, PH, Jp, Hp): the point outputs y = [F; alg; L; path] with the nonzeros of dy/dv (PJ) and
        of the upper triangle of d²(μ·y)/dv² (PH), v = (x̃, ũ, z̃) of one point; Jp, Hp their SX
        expressions (for the sparsity).  ``compile_fn`` may replace PJ, PH by compiled ones."""
        xs, us, zs, pp = self.point.sx_in()
        v = ca.vertcat(xs, us, zs)
        F, A, Lc, G, _ = self.point.call([xs, us, zs, pp])
        y = ca.vertcat(F, A, Lc, G)
        Jp = ca.jacobian(y, v)
        mu = ca.SX.sym("mu", self.ny)
        Hp = ca.triu(ca.hessian(ca.dot(mu, y), v)[0])
        PJ = ca.Function("hs_point_jac", [v, pp], [y, Jp.nz[:]], {"cse": True})
        PH = ca.Function("hs_point_hess", [v, pp, mu], [Hp.nz[:]], {"cse": True})
        if compile_fn is not None:
            PJ, PH = compile_fn([PJ, PH])
        self.PJ, self.PH = PJ, PH
        return PJ, PH, Jp, Hp

    def _mapped_sparsity(self, D, M, jacobian):
        """(sparsity, order) of one point's derivative ``D`` repeated over the M points, in w's indices:
        the Jacobian (ny·M × nw, row = point · ny + output) or the Hessian (nw × nw); ``order`` takes
        the mapped Function's nonzeros (point-major) to the sparsity's column-major order."""
        r, c = (np.array(a) for a in D.sparsity().get_triplet())
        point = np.arange(M)[:, None]
        cols = self.widx[c[None, :].repeat(M, 0), point.repeat(len(c), 1)].ravel()
        if jacobian:
            rows = (point * self.ny + r[None, :]).ravel()
            shape = (self.ny * M, self.L.nw)
        else:
            rows = self.widx[r[None, :].repeat(M, 0), point.repeat(len(r), 1)].ravel()
            shape = (self.L.nw, self.L.nw)
        order = np.lexsort((rows, cols))
        sp = ca.Sparsity.triplet(*shape, rows[order].tolist(), cols[order].tolist())
        if jacobian:
            assert sp.nnz() == rows.size
        return sp, order

    def _glin_derivatives(self):
        """Derivatives of the transcription algebra GL(w, Y, p) (SX, small): GLd = (dg/dw, dg/dY, dJ/dw,
        dJ/dY); GLh = (upper d²Lag/dw², d(μ_Y)/dw ᵀ, μ_Y) with Lag = σ J + λ·g and μ_Y = dLag/dY the
        multipliers of the point outputs."""
        ws, Ys, ps, Js, gs = self._sym
        Yv = ca.vec(Ys)
        lam_g = ca.SX.sym("lam_g", gs.numel())
        sig = ca.SX.sym("sigma")
        Lag = sig * Js + ca.dot(lam_g, gs)
        GLd = ca.Function("hs_glin_der", [ws, Yv, ps], [ca.jacobian(gs, ws), ca.jacobian(gs, Yv),
                                                         ca.gradient(Js, ws), ca.gradient(Js, Yv)])
        muY = ca.gradient(Lag, Yv)
        GLh = ca.Function("hs_glin_hess", [ws, Yv, ps, sig, lam_g],
                          [ca.triu(ca.hessian(Lag, ws)[0]), ca.jacobian(muY, ws).T, muY])
        return GLd, GLh

    # ---- bounds, guesses, unpacking ------------------------------------------------------------------
    def pack(self, T, X, U, Z, Xm, Um, Zm):
        """w (scaled) from physical arrays: X (N+1, nx), U (N+1, nu), Z (N+1, nz), Xm (N, nx), Um, Zm."""
        L = self.L
        X, U, Z = np.atleast_2d(X) / self.sx, np.atleast_2d(U) / self.su, np.reshape(Z, (L.N + 1, L.nz)) / self.sz
        Xm, Um, Zm = np.atleast_2d(Xm) / self.sx, np.atleast_2d(Um) / self.su, np.reshape(Zm, (L.N, L.nz)) / self.sz
        stages = np.hstack([np.full((L.N, 1), T / self.sT), X[:-1], U[:-1], Z[:-1], Xm, Um, Zm])
        return np.concatenate([stages.ravel(), X[-1], U[-1], Z[-1]])

    def unpack(self, w):
        """Physical arrays {T, X, U, Z, Xm, Um, Zm, t, tm} from a numeric w."""
        T, X, U, Z, Xm, Um, Zm = (np.array(ca.DM(a)) for a in self.split(ca.DM(w)))
        T = float(np.asarray(T).ravel()[0])
        out = dict(T=T, X=(X * self.sx[:, None]).T, U=(U * self.su[:, None]).T, Z=(Z * self.sz[:, None]).T,
                   Xm=(Xm * self.sx[:, None]).T, Um=(Um * self.su[:, None]).T, Zm=(Zm * self.sz[:, None]).T)
        out["t"] = np.linspace(0.0, T, self.N + 1)
        out["tm"] = out["t"][:-1] + 0.5 * T / self.N
        return out

    def bounds(self, x0, T_lb, T_ub):
        """lbx, ubx with the initial state fixed to ``x0`` (physical) and T in [T_lb, T_ub]."""
        L = self.L
        pt_lb = np.concatenate([self.xlb / self.sx, self.ulb / self.su, self.zlb / self.sz])
        pt_ub = np.concatenate([self.xub / self.sx, self.uub / self.su, self.zub / self.sz])
        lbx = np.concatenate([np.tile(np.concatenate([[T_lb / self.sT], pt_lb, pt_lb]), L.N), pt_lb])
        ubx = np.concatenate([np.tile(np.concatenate([[T_ub / self.sT], pt_ub, pt_ub]), L.N), pt_ub])
        x0s = np.asarray(x0, float) / self.sx
        fixed = np.isfinite(x0s)                          # NaN entries of x0: free initial states
        lbx[1:1 + L.nx][fixed] = x0s[fixed]
        ubx[1:1 + L.nx][fixed] = x0s[fixed]
        return lbx, ubx
