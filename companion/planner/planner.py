"""The planner: builds the tow OCP (``ocp.py``), transcribes it (``hermite_simpson.py`` for IPOPT,
``fatrop_hs.py`` for fatrop), solves it and returns a :class:`Plan`.

    pl = Planner(scenario)                 # builds model, equilibrium (eq. 31), NLP and solver
    plan = pl.solve()                      # cold: from the equilibrium (cold.py: turning starts)
    plan2 = pl.solve(zeta0, warm=plan, t_now=3.0)   # replanning: shrinking horizon, same target
    plan3 = pl.solve(zeta0, target=aim, tip_offset=bias, terminal_weight=0.1, wind=[wN, wE, wUp])

``solve`` parameters change only the NLP's parameter vector (target, tip offset, terminal weight, wind:
ocp.py), never the NLP or its compiled derivatives.  A cold solve (no ``warm``, no ``w0``) follows
``cold.py``: several turning starts on a coarse mesh, the best kept, and for ``terminal_weight`` > 0 the
hard problem first and the elastic one warm from its optimum.

Configuration (the benchmark compares them): ``implicit`` (q̈ as NLP variables with M q̈ = B, vs the
explicit f with its symbolic solve), ``expand`` (the MX graph with the mapped point Function turned into
one SX graph), ``hessian`` ('exact' or 'limited-memory'), ``jacobian`` ('exact' or 'finite-difference' —
IPOPT's own finite differences of constraint values, as the paper's DIRECT/SNOPT did), ``guess`` ('auto':
cold.py on the coarse mesh for N > COARSE_N; 'turning': cold.py on this mesh; 'descent' / 'straight': one
straight guess, descending to the target's height or level, the paper's), ``speed_bounds`` ('air' or
'inertial', ocp.py).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import cold, guess as _guess
from .airspeed_funnel import AIRSPEED_ROW, airspeed_rows, relax, start_airspeed
from .diagnose import binding
from .hermite_simpson import HermiteSimpson
from .model_adapter import load_model
from .ocp import tow_ocp
from .terrain_adapter import load_terrain
from .warm import shifted, shifted_duals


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
# The link angles of eqs (2)-(3) are singular at |θ_j| = 90° (the link along the x axis: cos θ_j = 0, the mass
# matrix loses rank and the implicit M q̈ = B leaves q̈ free along φ_j).  A cold plan whose links come within
# 90° − THETA_TRIGGER_DEG of it is re-solved with the box bound |θ_j| ≤ THETA_BOUND_DEG on every node and
# midpoint, and the replans warm from it keep that bound (``Plan.theta_bound_rad``).  A bound only there:
# a bound always present (even inactive at the optimum, as a path row cos θ_j ≥ sin 10°) moved another
# cold solve to another optimum (git log 9578435); plans that stay below the trigger (the paper's, the
# wind's, the pull-out's: 65-74°) are solved exactly as without it.
THETA_TRIGGER_DEG = 85.0
THETA_BOUND_DEG = 80.0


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
    coarse_iterations: int = 0        # iterations on the coarse mesh (cold.py)
    binding: list = field(default_factory=list)   # violated constraint families at the last iterate (diagnose.py)
    stages: list = field(default_factory=list)    # the solver calls of a cold solve (cold.py)
    params: np.ndarray = None         # the NLP parameter vector it was solved with (ocp.py order)
    wind: np.ndarray = None           # the wind [m/s, x N, y E, z up] it was planned in
    tip_force: np.ndarray = None      # the force on the model's tip [N, x N, y E, z up] it was planned with
    theta_bound_rad: float = None     # the |θ_j| box bound it was solved with (THETA_BOUND_DEG), or None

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
    """Model + equilibrium + OCP + transcription + solvers of one scenario (module docstring)."""

    def __init__(self, scenario, N=None, solver=None, implicit=True, expand=True, hessian="exact",
                 jacobian="exact", derivatives="structured-c", guess="auto", progress=None, model=None, terrain=None,
                 eq=None, prefer_model="auto", ipopt_options=None, speed_bounds="air"):
        self.scenario = scenario
        self.N = int(N or scenario.planner.nodes)
        self.solver_name = solver or scenario.planner.solver
        self.implicit, self.expand, self.hessian, self.jacobian = implicit, expand, hessian, jacobian
        self.derivatives = derivatives if (hessian == "exact" and jacobian == "exact") else "casadi"
        if self.solver_name == "fatrop":
            self.implicit = implicit = False      # fatrop_hs.py supports the explicit dynamics only
        if guess not in ("auto", "turning", "descent", "straight"):
            raise ValueError(f"guess must be 'auto', 'turning', 'descent' or 'straight' (got {guess!r})")
        self.progress_stream = progress
        self.guess = guess
        self.extra_opts = dict(ipopt_options or {})
        t0 = time.perf_counter()
        model, eq = self._load_model(model, terrain, eq, prefer_model)
        self.model_time_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        self._transcribe(implicit, speed_bounds)
        self._default_params()
        self._solvers = {}
        self._theta_w = None                      # (positions of θ_j in w, their scales): ``_theta_box``
        self._solver("cold")
        # guess 'auto', N > COARSE_N: the starts of cold.py run on COARSE_N intervals
        self.coarse = None
        if guess == "auto" and self.N > COARSE_N and self.solver_name == "ipopt":
            self.coarse = Planner(scenario, N=COARSE_N, solver="ipopt", implicit=implicit, expand=expand,
                                  hessian=hessian, jacobian=jacobian, derivatives=derivatives, guess="turning",
                                  progress=progress, model=model, terrain=self.terrain, eq=eq,
                                  ipopt_options=ipopt_options, speed_bounds=speed_bounds)
        self.build_time_s = time.perf_counter() - t0

    def _load_model(self, model, terrain, eq, prefer_model):
        """self.model (the given one, or the scenario's by ``load_model``), self.terrain, self.eq (the
        given equilibrium, or the trim at the scenario's initial state, eq. 31); returns (model, eq)."""
        scenario = self.scenario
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
        return model, eq

    def _transcribe(self, implicit, speed_bounds):
        """self.ocp (ocp.py), self.tr (Hermite–Simpson for IPOPT, its stage form for fatrop), self.nlp and,
        for IPOPT with structured derivatives, self._der (compiled to C for 'structured-c')."""
        self.ocp, self.expr = tow_ocp(self.model, self.scenario, self.terrain, self.eq, implicit=implicit,
                                      speed_bounds=speed_bounds, tip_force=True)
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

    def _default_params(self):
        """self.pslice (each parameter's slice of p), self.p_default (the scenario's target and wind,
        the trim throttle, no tip offset, the hard terminal condition) and the tip-target rows of g."""
        scenario = self.scenario
        self.pslice = {name: self.ocp.param_index(name) for name, _ in self.ocp.params}
        self.p_default = np.zeros(self.tr.np)
        self.p_default[self.pslice["target"]] = scenario.target.position_m
        self.p_default[self.pslice["eta_ref"]] = float(self.eq.u[1])
        self.p_default[self.pslice["wind"]] = scenario.wind.velocity_mps
        self._tip_rows = np.array([i for i, n in enumerate(self.tr.g_names) if "(tf)=target" in n], int)

    # ---- parameters ----------------------------------------------------------------------------------
    def with_params(self, p=None, target=None, tip_offset=None, terminal_weight=None, wind=None, tip_force=None):
        """The NLP parameter vector (ocp.py): ``p`` (default: scenario target, trim throttle, no tip
        offset, the hard terminal condition, the scenario's wind, no tip force) with the given entries
        replaced."""
        p = (self.p_default if p is None else p).copy()
        for name, v in (("target", target), ("tip_offset", tip_offset), ("w_miss", terminal_weight), ("wind", wind),
                        ("tip_force", tip_force)):
            if v is not None:
                p[self.pslice[name]] = v
        return p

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
    def solve(self, zeta0=None, warm=None, t_now=0.0, target=None, T_guess=None, w0=None, tip_offset=None,
              terminal_weight=None, wind=None, tip_force=None):
        """Solve from state ``zeta0`` (default: the equilibrium, eq. 31).  ``warm``: a previous
        :class:`Plan` (primal and dual start); ``t_now``: time since that plan's start (shrinking horizon:
        t_f bounds become [tf_min − t_now, tf_max − t_now] of the original plan's clock).  ``target``: where
        the model's tip must be at t_f (default the scenario's); ``tip_offset`` [m]: true tip − model tip,
        for the tip's terrain clearance (ocp.py; default 0).  ``terminal_weight`` [1/m²]: the elastic
        terminal condition (ocp.py; default None: the hard eqs 34-36).  ``wind`` [m/s, x N, y E, z up]: the
        air's velocity to plan in (default: the scenario's).  ``tip_force`` [N, x N, y E, z up]: a constant force
        on the model's tip (ocp.py; default 0).  ``w0``: a start for one solver call; without
        ``warm`` and ``w0``, a cold solve (cold.py)."""
        pl = self.scenario.planner
        zeta0 = np.array(self.eq.zeta if zeta0 is None else zeta0, float)
        p = self.with_params(target=target, tip_offset=tip_offset, terminal_weight=terminal_weight or 0.0, wind=wind,
                             tip_force=tip_force)
        t_off = (warm.t_offset if warm is not None else 0.0) + t_now
        T_lb = max(pl.tf_min_s - t_off, 0.5)
        T_ub = max(pl.tf_max_s - t_off, T_lb + 0.5)
        if warm is not None:
            x0 = warm.w.copy() if t_now == 0.0 else shifted(self, warm, t_now)
            if self.solver_name == "fatrop" or warm.nodes != self.N:   # the primal alone: fatrop's own
                lam = (None, None)                                      # layout, or a plan on another mesh
            else:
                lam = (warm.lam_x, warm.lam_g) if t_now == 0.0 else shifted_duals(self, warm, t_now)
                x0[1:1 + self.tr.L.nx] = zeta0 / self.tr.sx
            return self.run(zeta0, p, (T_lb, T_ub), x0, *lam, t_offset=t_off,
                            theta_bound=getattr(warm, "theta_bound_rad", None))
        if w0 is not None:
            return self.run(zeta0, p, (T_lb, T_ub), w0)
        if self.guess in ("descent", "straight"):
            T = float(np.clip(T_guess or _guess.straight_time(self, zeta0, p[self.pslice["target"]]), T_lb, T_ub))
            gam = _guess.descent_angle(self, zeta0, T, p[self.pslice["target"]]) if self.guess == "descent" \
                else float(zeta0[self.model.index["gamma"]])
            w0 = _guess.flown(self, zeta0, T, gam, set_gamma=self.guess == "descent")
            plan = self.run(zeta0, p, (T_lb, T_ub), w0)
        else:
            plan = cold.solve(self, zeta0, p, T_lb, T_ub, T_guess)
        return self.away_from_link_axis(zeta0, p, (T_lb, T_ub), plan)

    def link_angle_peak_deg(self, plan):
        """The largest |θ_j| [deg] of ``plan`` over its nodes and midpoints (90°: eqs 2-3 singular)."""
        th = np.vstack([plan.X, plan.Xm])[:, self.model.index["theta"]]
        return float(np.degrees(np.abs(th).max()))

    def away_from_link_axis(self, zeta0, p, T_bounds, plan):
        """``plan``, or, when it converged with a link beyond THETA_TRIGGER_DEG, its re-solve from its own
        optimum with |θ_j| ≤ THETA_BOUND_DEG (module constants; kept when that converges)."""
        if not plan.success or self.link_angle_peak_deg(plan) <= THETA_TRIGGER_DEG:
            return plan
        bounded = self.run(zeta0, p, T_bounds, plan.w, theta_bound=np.radians(THETA_BOUND_DEG))
        stages = list(plan.stages) or [cold._stage(self, plan, self.guess, p)]
        stages.append(cold._stage(self, bounded, "link-axis bound", p))
        return cold._finish(self, bounded if bounded.success else plan, stages)

    def _theta_box(self, lbx, ubx, zeta0, bound_rad):
        """|θ_j| ≤ bound_rad (at least the initial |θ_j| + 2°) on every free node and midpoint, in place."""
        if self._theta_w is None:                 # positions of the θ_j in w (from an index-coded w)
            u = self.tr.unpack(np.arange(self.tr.L.nw, dtype=float))
            th = self.model.index["theta"]
            idx = np.vstack([u["X"][:, th] / self.tr.sx[th], u["Xm"][:, th] / self.tr.sx[th]])
            self._theta_w = (np.rint(idx).astype(int), self.tr.sx[th])
        idx, sx = self._theta_w
        b = np.maximum(bound_rad, np.abs(np.asarray(zeta0, float)[self.model.index["theta"]]) + np.radians(2.0)) / sx
        free = lbx[idx] < ubx[idx]
        lbx[idx] = np.where(free, np.maximum(lbx[idx], -b), lbx[idx])
        ubx[idx] = np.where(free, np.minimum(ubx[idx], b), ubx[idx])

    def run(self, zeta0, p, T_bounds, x0, lam_x0=None, lam_g0=None, t_offset=0.0, theta_bound=None):
        """One solver call from primal ``x0`` (and, for IPOPT, duals: then the warm-start solver) with
        parameters ``p``; a :class:`Plan` with the binding constraints of its last iterate.  ``theta_bound``
        [rad]: the link-axis box bound (``away_from_link_axis``), None: none."""
        lbg, ubg = self.tr.lbg, self.tr.ubg
        elastic = float(p[self.pslice["w_miss"]][0]) > 0
        if elastic:
            lbg, ubg = lbg.copy(), ubg.copy()
            lbg[self._tip_rows], ubg[self._tip_rows] = -np.inf, np.inf
        lbx, ubx = self.tr.bounds(zeta0, *T_bounds)
        lbg, ubg = self._airspeed_funnel(lbg, ubg, zeta0, p, np.clip(x0, lbx, ubx))
        if theta_bound is not None:
            self._theta_box(lbx, ubx, zeta0, theta_bound)
        p_nlp = self.tr.p_value(p, zeta0) if hasattr(self.tr, "p_value") else p
        args = dict(x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p_nlp)
        kind = "warm" if lam_x0 is not None and self.solver_name == "ipopt" else "cold"
        if kind == "warm":
            args["lam_x0"], args["lam_g0"] = lam_x0, np.array(lam_g0, float)
            if elastic:
                args["lam_g0"][self._tip_rows] = 0.0      # freed rows: no multiplier
        S, cb = self._solver(kind)
        if cb is not None:
            cb.it = 0
        t0, c0 = time.perf_counter(), time.process_time()
        sol = S(**args)
        dt, dcpu = time.perf_counter() - t0, time.process_time() - c0
        if cb is not None and self.progress_stream is not None:
            self.progress_stream.write("\n")
            self.progress_stream.flush()
        plan = self._plan(S.stats(), sol, p, lbg, ubg, dt, dcpu, t_offset)
        plan.theta_bound_rad = theta_bound
        return plan

    def _airspeed_funnel(self, lbg, ubg, zeta0, p, x0):
        """lbg, ubg with the airspeed rows relaxed near the start when zeta0's airspeed (in p's wind) is
        outside their band (airspeed_funnel.py); the point times from the primal start's T."""
        if not isinstance(self.tr, HermiteSimpson) or not airspeed_rows(self.tr)[0].size:
            return lbg, ubg
        v0 = start_airspeed(zeta0, self.model.index, p[self.pslice["wind"]])
        if not np.isfinite(v0):                              # a free initial state (a periodic problem)
            return lbg, ubg
        scale = next(c.scale for c in self.ocp.path if c.name == AIRSPEED_ROW)
        return relax(self.tr, lbg, ubg, v0, float(x0[0]) * self.tr.sT, self.scenario.planner.airspeed_recovery_mps2,
                     scale)

    def _plan(self, st, sol, p, lbg, ubg, dt, dcpu, t_off):
        w = np.array(sol["x"]).ravel()
        g = np.array(sol["g"]).ravel()
        viol = np.maximum(lbg - g, g - ubg)
        order = np.argsort(-viol)[:5]
        worst = [{"constraint": self.tr.g_names[i], "violation_scaled": float(viol[i])} for i in order if viol[i] > 0]
        u = self.tr.unpack(w)
        status = str(st.get("return_status", "?"))
        if self.solver_name == "fatrop":
            status = "Solve_Succeeded" if st.get("success") else f"fatrop_status_{status}"
        return Plan(success=bool(st.get("success", False)), status=status,
                    iterations=int(st.get("iter_count", -1)), cost=float(sol["f"]),
                    cost_parts=self._named_parts(self.cost_parts(u, p), u, p),
                    T=u["T"], t=u["t"], tm=u["tm"], X=u["X"], U=u["U"], Xm=u["Xm"], Um=u["Um"], Z=u["Z"],
                    Zm=u["Zm"], w=w, lam_x=np.array(sol["lam_x"]).ravel(), lam_g=np.array(sol["lam_g"]).ravel(),
                    solve_time_s=dt, t_offset=t_off, violations=worst, solve_cpu_s=dcpu,
                    max_violation=float(max(0.0, viol.max())), solver=self.solver_name, nodes=self.N,
                    binding=binding(self.tr.g_names, self.tr.g_scale, self.tr.g_unit, g, lbg, ubg, u["T"], self.N),
                    params=p.copy(), wind=p[self.pslice["wind"]].copy(),
                    tip_force=p[self.pslice["tip_force"]].copy() if "tip_force" in self.pslice else None)
