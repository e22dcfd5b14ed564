"""The planner: builds the tow OCP (``ocp.py``), transcribes it (``hermite_simpson.py`` for IPOPT,
``fatrop_hs.py`` for fatrop), solves it and returns a :class:`Plan`.

    pl = Planner(scenario)                 # builds model, equilibrium (eq. 31), NLP and solver
    plan = pl.solve()                      # cold: from the equilibrium, paper's initial guess
    plan2 = pl.solve(zeta0, warm=plan, t_now=3.0)   # replanning: shrinking horizon, same target

Configuration (the benchmark compares them): ``implicit`` (q̈ as NLP variables with M q̈ = B, vs the
explicit f with its symbolic solve), ``expand`` (the MX graph with the mapped point Function turned into
one SX graph), ``hessian`` ('exact' or 'limited-memory'), ``jacobian`` ('exact' or 'finite-difference' —
IPOPT's own finite differences of constraint values, as the paper's DIRECT/SNOPT did).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .hermite_simpson import HermiteSimpson
from .model_adapter import load_model
from .ocp import tow_ocp
from .terrain_adapter import load_terrain


def single_thread_blas():
    """Run the OpenBLAS that CasADi's MUMPS uses single-threaded.  On this 2-core machine shared by
    several processes its worker threads contend: N = 160 solved in 9.1 s with them, 4.4 s without
    (measured).  Set once, at runtime (the library reads its environment only when it is loaded)."""
    import ctypes
    import os
    for name in ("libcasadi-tp-openblas.so.0", "libcasadi-tp-openblas.so"):
        path = os.path.join(os.path.dirname(ca.__file__), name)
        if os.path.exists(path):
            try:
                ctypes.CDLL(path).openblas_set_num_threads(1)
            except (OSError, AttributeError):
                pass
            return


single_thread_blas()

# J of eq. (29) is O(1e-4) in SI units (α̇, μ̇ in rad/s): IPOPT sees the objective multiplied by this, so
# that its dual infeasibility and the constraint residuals are of comparable size.  Without it the
# N = 160 solve did not converge in 500 iterations; with it, 21 (measured).  Reported costs are unscaled.
OBJ_SCALE = 100.0
COARSE_N = 20          # mesh of the coarse solve that seeds larger N (guess 'auto')


@dataclass
class Plan:
    success: bool
    status: str
    iterations: int
    cost: float
    cost_parts: dict
    T: float
    t: np.ndarray
    tm: np.ndarray
    X: np.ndarray
    U: np.ndarray
    Xm: np.ndarray
    Um: np.ndarray
    Z: np.ndarray
    Zm: np.ndarray
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    solve_time_s: float
    t_offset: float = 0.0
    violations: list = field(default_factory=list)
    max_violation: float = 0.0
    solver: str = "ipopt"
    nodes: int = 0
    solve_cpu_s: float = 0.0          # process CPU time of the solve (robust to other load on the machine)
    coarse_iterations: int = 0        # iterations of the coarse solve that made the initial guess (guess 'auto')

    @property
    def cost_without_regulariser(self):
        return self.cost_parts.get("J29", self.cost)


class _Progress(ca.Callback):
    """IPOPT iteration callback: one updating line (iteration, objective, infeasibility)."""

    def __init__(self, nx, ng, np_, lbg, ubg, stream):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.np_ = nx, ng, np_
        self.lbg, self.ubg, self.stream = lbg, ubg, stream
        self.it = 0
        self.construct("progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        if self.stream is not None:
            g = np.array(arg[ca.nlpsol_out().index("g")]).ravel()
            inf = float(np.max(np.concatenate([[0.0], self.lbg - g, g - self.ubg])))
            f = float(arg[ca.nlpsol_out().index("f")])
            self.stream.write(f"\r  iter {self.it:4d}   J = {f:12.6g}   infeasibility = {inf:9.3e}   ")
            self.stream.flush()
        self.it += 1
        return [0]


class Planner:
    def __init__(self, scenario, N=None, solver=None, implicit=True, expand=True, hessian="exact",
                 jacobian="exact", derivatives="structured-c", guess="auto", progress=None, model=None, terrain=None, eq=None, prefer_model="auto",
                 ipopt_options=None):
        self.scenario = scenario
        self.N = int(N or scenario.planner.nodes)
        self.solver_name = solver or scenario.planner.solver
        self.implicit, self.expand, self.hessian, self.jacobian = implicit, expand, hessian, jacobian
        self.derivatives = derivatives if (hessian == "exact" and jacobian == "exact") else "casadi"
        if self.solver_name == "fatrop":
            self.implicit = implicit = False      # fatrop_hs.py supports the explicit dynamics only
        self.progress_stream = progress
        self.guess = guess
        self.extra_opts = dict(ipopt_options or {})
        t0 = time.perf_counter()
        if model is None:
            model, trim, self.model_source = load_model(scenario, prefer_model)
        else:
            self.model_source = getattr(model, "source_name", type(model).__module__)
        self.model = model
        self.terrain = terrain or load_terrain(scenario)
        ini = scenario.initial
        if eq is None:
            eq = trim(model, ini.speed_mps, ini.position_m[2], ini.heading_deg, ini.position_m[:2])
        self.eq = eq
        self.model_time_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        self.ocp, self.expr = tow_ocp(model, scenario, self.terrain, eq, implicit=implicit)
        if self.solver_name == "fatrop":
            from .fatrop_hs import FatropHS
            self.tr = FatropHS(self.ocp, self.N)
        else:
            self.tr = HermiteSimpson(self.ocp, self.N)
        self.nlp = self.tr.build()
        self._der = None
        if self.solver_name == "ipopt" and self.derivatives.startswith("structured"):
            comp = None
            if self.derivatives == "structured-c":
                from .compiled import compile_functions
                comp = compile_functions
            self._der = self.tr.structured_derivatives(comp)
        # ocp.py parameters: target (3), eta_ref, tip_offset (3), w_miss
        self.p_default = np.concatenate([scenario.target.position_m, [float(eq.u[1])], np.zeros(3), [0.0]])
        self._tip_rows = np.array([i for i, n in enumerate(self.tr.g_names) if "(tf)=target" in n], int)
        self._solvers = {}
        self._solver("cold")
        # guess 'auto': N <= COARSE_N: the descent guess; larger N: solve on COARSE_N intervals from the
        # descent guess and interpolate that solution (Hermite states, quadratic controls) onto this mesh
        self.coarse = None
        if guess == "auto" and self.N > COARSE_N and self.solver_name == "ipopt":
            self.coarse = Planner(scenario, N=COARSE_N, solver="ipopt", implicit=implicit, expand=expand,
                                  hessian=hessian, jacobian=jacobian, derivatives=derivatives, guess="descent",
                                  progress=progress, model=model, terrain=self.terrain, eq=eq,
                                  ipopt_options=ipopt_options)
        self.build_time_s = time.perf_counter() - t0

    # ---- solver instances ------------------------------------------------------------------------
    def _solver(self, kind):
        if kind in self._solvers:
            return self._solvers[kind]
        pl = self.scenario.planner
        if self.solver_name == "fatrop":
            opts = {"expand": True, "print_time": False,
                    "fatrop": {"print_level": 0, "max_iter": pl.max_iter, "tol": pl.tol}}
            opts.update(self.tr.fatrop_structure())
            if kind == "warm":
                opts["fatrop"].update({"warm_start_init_point": True, "mu_init": 1e-4})
            S = ca.nlpsol(f"plan_{kind}", "fatrop", self.nlp, opts)
            self._solvers[kind] = (S, None)
            return self._solvers[kind]
        ip = {"print_level": 0, "sb": "yes", "max_iter": pl.max_iter, "tol": pl.tol,
              "linear_solver": "mumps", "mu_strategy": "adaptive", "acceptable_iter": 0,
              "obj_scaling_factor": OBJ_SCALE}
        if self.hessian != "exact":
            ip["hessian_approximation"] = "limited-memory"
        if self.jacobian == "finite-difference":
            ip["jacobian_approximation"] = "finite-difference-values"
            ip["gradient_approximation"] = "finite-difference-values"
        if kind == "warm":
            ip.update({"warm_start_init_point": "yes", "mu_init": 1e-5, "warm_start_bound_push": 1e-6,
                       "warm_start_slack_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6,
                       "mu_strategy": "monotone"})
        ip.update(self.extra_opts)
        cb = _Progress(self.tr.L.nw, len(self.tr.lbg), self.tr.np, self.tr.lbg, self.tr.ubg, self.progress_stream)
        opts = {"expand": self.expand, "ipopt": ip, "print_time": False, "iteration_callback": cb,
                "iteration_callback_ignore_errors": True}
        if self._der is not None:
            opts.update(self._der)
            opts["expand"] = False
        S = ca.nlpsol(f"plan_{kind}", "ipopt", self.nlp, opts)
        self._solvers[kind] = (S, cb)
        return self._solvers[kind]

    # ---- initial guess -------------------------------------------------------------------------------
    def straight_guess(self, zeta0, T):
        """The paper's guess: the equilibrium flown straight at constant speed along its flight path, no control."""
        return self._flown_guess(zeta0, T, float(zeta0[self.model.index["gamma"]]))

    def descent_guess(self, zeta0, T, target):
        """Better than the paper's: the equilibrium flown straight at constant speed along the heading, but
        descending (or climbing) at the constant flight-path angle that brings the equilibrium tip height
        to the target height at T; cable angles and controls as in the equilibrium."""
        tip0 = np.array(self.model.tip(zeta0)).ravel()
        V = zeta0[self.model.index["V"]]
        gam = float(np.clip(np.arctan2(target[2] - tip0[2], V * T), -0.25, 0.25))
        return self._flown_guess(zeta0, T, gam, set_gamma=True)

    def _flown_guess(self, zeta0, T, gam, set_gamma=False):
        """zeta0 flown straight at constant speed and flight-path angle ``gam`` for T, equilibrium controls."""
        idx, N = self.model.index, self.N
        V, chi = zeta0[idx["V"]], zeta0[idx["chi"]]
        t = np.linspace(0, T, N + 1)
        tm = t[:-1] + 0.5 * T / N

        def traj(tt):
            X = np.tile(zeta0, (tt.size, 1))
            if set_gamma:
                X[:, idx["gamma"]] = gam
            X[:, idx["x"]] += V * np.cos(gam) * np.cos(chi) * tt
            X[:, idx["y"]] += V * np.cos(gam) * np.sin(chi) * tt
            X[:, idx["z"]] += V * np.sin(gam) * tt
            return X
        u0 = np.array(self.eq.u, float)
        nz = self.tr.L.nz
        return self.tr.pack(T, traj(t), np.tile(u0, (N + 1, 1)), np.zeros((N + 1, nz)),
                            traj(tm), np.tile(u0, (N, 1)), np.zeros((N, nz)))

    def guess_T(self, zeta0, target):
        """Final-time guess: horizontal tip-to-target distance at the current speed, within bounds."""
        tip = np.array(self.model.tip(zeta0)).ravel()
        d = np.hypot(target[0] - tip[0], target[1] - tip[1])
        pl = self.scenario.planner
        return float(np.clip(d / zeta0[self.model.index["V"]], pl.tf_min_s, pl.tf_max_s))

    def shifted(self, plan, t_now):
        """w of ``plan`` re-sampled on the new mesh [t_now, T_prev] (Hermite cubic states, quadratic controls)."""
        from .result import interp_plan
        T = plan.T - t_now
        N = self.N
        t = t_now + np.linspace(0, T, N + 1)
        tm = t[:-1] + 0.5 * T / N
        X, U, Z = interp_plan(self, plan, t)
        Xm, Um, Zm = interp_plan(self, plan, tm)
        return self.tr.pack(T, X, U, Z, Xm, Um, Zm)

    def shifted_duals(self, plan, t_now):
        """Multipliers of ``plan`` re-sampled (linearly in time) on the shrunk mesh: per-point rows at the
        collocation points, defect rows at the interval centres."""
        tr, L, N = self.tr, self.tr.L, self.N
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

    def _named_parts(self, parts, u, p):
        out = dict(zip(self.ocp.integrand_parts.keys(), map(float, parts)))
        if self.ocp.mayer:
            xN = np.asarray(u["X"][-1], float) / self.tr.sx
            vals = np.array(self.tr.mayer_parts_fn(xN, u["T"], p)).ravel()
            out.update(zip(self.ocp.mayer.keys(), map(float, vals)))
        return out

    def cost_parts(self, u, p):
        """Each named integrand of the cost, by the transcription's Simpson quadrature."""
        N, tr = self.N, self.tr
        pts = 2 * N + 1
        Xs = np.vstack([u["X"], u["Xm"]]).T / tr.sx[:, None]
        Us = np.vstack([u["U"], u["Um"]]).T / tr.su[:, None]
        Zs = np.vstack([u["Z"], u["Zm"]]).T / (tr.sz[:, None] if tr.L.nz else 1.0)
        parts = np.array(tr.point.map(pts)(Xs, Us, Zs.reshape(tr.L.nz, pts), np.tile(p[:, None], pts))[4])
        h = u["T"] / N
        return h / 6 * (parts[:, :N].sum(1) + parts[:, 1:N + 1].sum(1) + 4 * parts[:, N + 1:].sum(1))

    # ---- solve ---------------------------------------------------------------------------------------
    def solve(self, zeta0=None, warm=None, t_now=0.0, target=None, T_guess=None, w0=None, tip_offset=None, terminal_weight=None):
        """Solve from state ``zeta0`` (default: the equilibrium, eq. 31).  ``warm``: a previous
        :class:`Plan` (primal and dual start); ``t_now``: time since that plan's start (shrinking horizon:
        t_f bounds become [tf_min − t_now, tf_max − t_now] of the original plan's clock).  ``target``: where
        the model's tip must be at t_f (default the scenario's); ``tip_offset`` [m]: true tip − model tip,
        for the tip's terrain clearance (ocp.py; default 0).  ``terminal_weight`` [1/m²]: the elastic
        terminal condition (ocp.py; default None: the hard eqs 34-36)."""
        pl = self.scenario.planner
        coarse_time, coarse_its, coarse_cpu = 0.0, 0, 0.0
        zeta0 = np.array(self.eq.zeta if zeta0 is None else zeta0, float)
        p = self.p_default.copy()
        if target is not None:
            p[:3] = target
        if tip_offset is not None:
            p[4:7] = tip_offset
        lbg, ubg = self.tr.lbg, self.tr.ubg
        if terminal_weight:
            p[7] = float(terminal_weight)
            lbg, ubg = lbg.copy(), ubg.copy()
            lbg[self._tip_rows], ubg[self._tip_rows] = -np.inf, np.inf
        t_off = (warm.t_offset if warm is not None else 0.0) + t_now
        T_lb = max(pl.tf_min_s - t_off, 0.5)
        T_ub = max(pl.tf_max_s - t_off, T_lb + 0.5)
        lbx, ubx = self.tr.bounds(zeta0, T_lb, T_ub)
        p_nlp = self.tr.p_value(p, zeta0) if hasattr(self.tr, "p_value") else p
        args = dict(lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p_nlp)
        if warm is not None and self.solver_name == "fatrop":
            S, cb = self._solver("cold")
            args["x0"] = warm.w.copy() if t_now == 0.0 else self.shifted(warm, t_now)
        elif warm is not None:
            S, cb = self._solver("warm")
            if t_now == 0.0:
                args["x0"] = warm.w.copy()
                args["lam_x0"], args["lam_g0"] = warm.lam_x, warm.lam_g
            else:
                args["x0"] = self.shifted(warm, t_now)
                args["lam_x0"], args["lam_g0"] = self.shifted_duals(warm, t_now)
            args["x0"][1:1 + self.tr.L.nx] = zeta0 / self.tr.sx
            if terminal_weight:
                args["lam_g0"] = np.array(args["lam_g0"], float)
                args["lam_g0"][self._tip_rows] = 0.0      # freed rows: no multiplier
        else:
            S, cb = self._solver("cold")
            if w0 is None:
                Tg = T_guess or self.guess_T(zeta0, p[:3])
                if self.coarse is not None:
                    pc = self.coarse.solve(zeta0, target=target, T_guess=Tg, tip_offset=tip_offset)
                    coarse_time, coarse_its, coarse_cpu = pc.solve_time_s, pc.iterations, pc.solve_cpu_s
                    w0 = self.shifted(pc, 0.0) if pc.success else self.descent_guess(zeta0, Tg, p[:3])
                elif self.guess in ("descent", "auto"):
                    w0 = self.descent_guess(zeta0, Tg, p[:3])
                else:
                    w0 = self.straight_guess(zeta0, Tg)
            args["x0"] = w0
        args["x0"] = np.clip(args["x0"], lbx, ubx)
        if cb is not None:
            cb.it = 0
        t0, c0 = time.perf_counter(), time.process_time()
        sol = S(**args)
        dt = time.perf_counter() - t0 + coarse_time
        dcpu = time.process_time() - c0 + coarse_cpu
        if cb is not None and self.progress_stream is not None:
            self.progress_stream.write("\n")
            self.progress_stream.flush()
        st = S.stats()
        w = np.array(sol["x"]).ravel()
        g = np.array(sol["g"]).ravel()
        viol = np.maximum(lbg - g, g - ubg)
        order = np.argsort(-viol)[:5]
        worst = [{"constraint": self.tr.g_names[i], "violation_scaled": float(viol[i])} for i in order if viol[i] > 0]
        u = self.tr.unpack(w)
        parts = self.cost_parts(u, p)
        status = st.get("return_status", "?")
        if self.solver_name == "fatrop":
            status = "Solve_Succeeded" if st.get("success") else f"fatrop_status_{status}"
        return Plan(success=bool(st.get("success", False)), status=str(status),
                    iterations=int(st.get("iter_count", -1)), cost=float(sol["f"]),
                    cost_parts=self._named_parts(parts, u, p),
                    T=u["T"], t=u["t"], tm=u["tm"], X=u["X"], U=u["U"], Xm=u["Xm"], Um=u["Um"], Z=u["Z"],
                    Zm=u["Zm"], w=w, lam_x=np.array(sol["lam_x"]).ravel(), lam_g=np.array(sol["lam_g"]).ravel(),
                    solve_time_s=dt, t_offset=t_off, violations=worst, coarse_iterations=coarse_its, solve_cpu_s=dcpu,
                    max_violation=float(max(0.0, viol.max())), solver=self.solver_name, nodes=self.N)
