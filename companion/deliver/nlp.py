"""IPOPT on a Hermite–Simpson transcription of a delivery leg, the way the rendezvous planner runs it.

``LegSolver(ocp, N)`` transcribes with ``companion.planner.hermite_simpson.HermiteSimpson``, gives IPOPT the
structured exact derivatives (per-point Jacobian and Hessian, gcc-compiled and cached by
``companion.planner.compiled``), and ``solve`` returns the unpacked solution (physical units) with IPOPT's
status, iterations, wall and CPU time, and the worst violated constraints by name.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..planner.compiled import compile_functions
from ..planner.hermite_simpson import HermiteSimpson
from ..planner.planner import _Progress, single_thread_blas

single_thread_blas()


class LegSolver:
    def __init__(self, ocp, N, max_iter=500, tol=1e-6, progress=None, obj_scale=1.0):
        self.ocp = ocp
        self.tr = tr = HermiteSimpson(ocp, N)
        self.nlp = tr.build()
        der = tr.structured_derivatives(compile_functions)
        ip = {"print_level": 0, "sb": "yes", "max_iter": int(max_iter), "tol": tol, "linear_solver": "mumps",
              "mu_strategy": "adaptive", "acceptable_iter": 0, "obj_scaling_factor": obj_scale}
        self.cb = _Progress(tr.L.nw, len(tr.lbg), tr.np, tr.lbg, tr.ubg, progress)
        self.progress = progress
        opts = {"expand": False, "ipopt": ip, "print_time": False, "iteration_callback": self.cb,
                "iteration_callback_ignore_errors": True}
        opts.update(der)
        self.S = ca.nlpsol("deliver_leg", "ipopt", self.nlp, opts)

    def pack(self, T, X, U, Z, Xm, Um, Zm):
        return self.tr.pack(T, X, U, Z, Xm, Um, Zm)

    def solve(self, x0, T_lb, T_ub, p, w0):
        """x0: the initial state (NaN entries free); T in [T_lb, T_ub]; p the parameter vector; w0 the guess."""
        tr = self.tr
        lbx, ubx = tr.bounds(x0, T_lb, T_ub)
        self.cb.it = 0
        t0, c0 = time.perf_counter(), time.process_time()
        sol = self.S(x0=np.clip(w0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=tr.lbg, ubg=tr.ubg, p=p)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if self.progress is not None:
            self.progress.write("\n")
        st = self.S.stats()
        w = np.array(sol["x"]).ravel()
        g = np.array(sol["g"]).ravel()
        viol = np.maximum(tr.lbg - g, g - tr.ubg)
        worst = [{"constraint": tr.g_names[i], "violation_scaled": float(viol[i])}
                 for i in np.argsort(-viol)[:5] if viol[i] > 0]
        out = tr.unpack(w)
        out.update(success=bool(st.get("success", False)), status=str(st.get("return_status", "?")),
                   iterations=int(st.get("iter_count", -1)), cost=float(sol["f"]), w=w,
                   cost_parts=dict(zip(self.ocp.integrand_parts, np.array(tr.parts_fn(w, p)).ravel().tolist())),
                   solve_time_s=wall, solve_cpu_s=cpu, max_violation=float(max(0.0, viol.max())),
                   violations=worst)
        return out
