"""The exit: from the delivery orbit back to a straight climb-out with the payload clear of the ground.

States ζ (eq. 28; paper frame x North, y East, z up [m]) plus the leg's clock τ [s] (τ' = 1).  The leg
starts on the orbit (a fixed state: the lap's state at the join phase, after the dwell) and ends with

    μ(T) = 0,  γ(T) ≥ 0,  l̇1(T) = 0,   z_tip(T) − h(x_tip, y_tip) ≥ aircraft.clearance_m

— wings level, not descending, the winch at rest, and the payload as high over the ground as the aircraft
must keep itself; the climb and any reel-in between are the optimiser's.  Every limit of a leg holds on
the way (envelope.py), and the airspeed keeps ``AIRSPEED_MARGIN_MPS`` above the aircraft's minimum:

    |v − w|² ≥ v_exit²,   v_exit = min(speed_min + AIRSPEED_MARGIN_MPS, |v − w|(0) − 0.5 m/s)

(the start's airspeed is the lap's, which may be lower: then the leg may not lose any more of it).  Why:
the exit's pull-up is flown 4–5 m/s slower than planned when the aircraft leaves the wind lap low on
energy, and a plan on the band's bottom (38 m/s) was flown at 33.8–34.7 m/s (docs/deliver.md).  Cost: eq. 29 and the throttle regulariser (tow_ocp), the ride cost
(envelope.add_ride_cost) and w_T τ(T) (entry.ENTRY_TIME_WEIGHT per second).  The initial guess is the
guidance law (guide.py) rolling out on the current heading, climbing at 4° toward the tow speed and
reeling back to the scenario's initial upper-link length.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .entry import ENTRY_TIME_WEIGHT, RIDE_WEIGHT, SMOOTH_WEIGHT
from .envelope import add_ride_cost, add_smoothness_cost, param_values, tow_leg_ocp
from .guide import Goal, GuidanceLaw
from .leg import Leg, implicit_qdd

__all__ = ["ExitProblem"]

CLIMB_GUESS_RAD = math.radians(4.0)
AIRSPEED_MARGIN_MPS = 6.0      # the exit's airspeed above aircraft.speed_min_mps [m/s] (module docstring)


class ExitProblem:
    def __init__(self, model, scenario, terrain, eq, N=40, T_bounds=(15.0, 150.0), progress=None):
        from .nlp import LegSolver
        self.model, self.scenario, self.terrain, self.eq = model, scenario, terrain, eq
        self.N, self.T_bounds = int(N), T_bounds
        self.ocp = self._declare()
        self.solver = LegSolver(self.ocp, self.N, progress=progress, max_iter=scenario.planner.max_iter,
                                tol=scenario.planner.tol)

    def _declare(self):
        model, sc = self.model, self.scenario
        ocp, expr = tow_leg_ocp(model, sc, self.terrain, self.eq, self.T_bounds)
        zeta, ix = expr["zeta"], model.index
        clock = ocp.state("clock", 0.0, np.inf, 100.0)
        ocp.set_der(clock, ca.SX(1))
        ocp.subject_to_final("mu(tf)=0", zeta[ix["mu"]], scale=0.1)
        ocp.subject_to_final("gamma(tf)>=0", zeta[ix["gamma"]], lb=0.0, ub=np.inf, scale=0.1)
        ocp.subject_to_final("l1dot(tf)=0", zeta[ix["l1dot"]], scale=1.0)
        v_exit = ocp.parameter("exit_airspeed_min")
        ocp.subject_to_path("exit_airspeed", expr["airspeed2"] - v_exit ** 2, lb=0.0, scale=2500.0)
        tip = expr["tip"]
        ocp.subject_to_final("tip_clearance(tf)", tip[2] - self.terrain(tip[0], tip[1]),
                             lb=sc.aircraft.clearance_m, ub=np.inf, scale=10.0)
        ocp.add_objective_final(ENTRY_TIME_WEIGHT * clock, "exit_time")
        add_ride_cost(ocp, expr, RIDE_WEIGHT)
        add_smoothness_cost(ocp, expr, SMOOTH_WEIGHT)
        return ocp

    def guess(self, zeta0, T):
        model, N, sc = self.model, self.N, self.scenario
        ix = model.index
        law = GuidanceLaw(model, sc, math.radians(self.eq.alpha_deg), self.eq.speed_mps)
        goal = Goal(speed_mps=self.eq.speed_mps, altitude_m=0.0, l1_m=float(sc.initial.link_lengths_m[0]),
                    eta=float(self.eq.u[1]), chi_goal=float(zeta0[ix["chi"]]), gamma_goal=CLIMB_GUESS_RAD)
        t = np.linspace(0.0, T, N + 1)
        tm = t[:-1] + 0.5 * T / N
        Xs, Us = law.fly(zeta0, goal, T, np.sort(np.concatenate([t, tm])))
        X, U, Xm, Um = Xs[0::2], Us[0::2], Xs[1::2], Us[1::2]
        return self.solver.pack(T, np.c_[X, t], U, implicit_qdd(model, X, U), np.c_[Xm, tm], Um,
                                implicit_qdd(model, Xm, Um))

    def airspeed_floor(self, zeta0):
        """v_exit [m/s] (module docstring) for the exit from zeta0."""
        ix, ac = self.model.index, self.scenario.aircraft
        V, gam, chi = (float(zeta0[ix[k]]) for k in ("V", "gamma", "chi"))
        v = V * np.array([math.cos(gam) * math.cos(chi), math.cos(gam) * math.sin(chi), math.sin(gam)])
        va = float(np.linalg.norm(v - np.asarray(self.scenario.wind.velocity_mps, float)))
        return min(ac.speed_min_mps + AIRSPEED_MARGIN_MPS, va - 0.5)

    def solve(self, zeta0, w0, exemption_xyz=None):
        """From state zeta0 with the guess w0; ``exemption_xyz`` as for the entry."""
        x0 = np.concatenate([np.asarray(zeta0, float)[:self.model.nx], [0.0]])
        extra = {"target": list(exemption_xyz)} if exemption_xyz is not None else {}
        extra["exit_airspeed_min"] = [self.airspeed_floor(zeta0)]
        p = param_values(self.ocp, self.scenario, self.eq, extra=extra)
        return Leg.from_solution("exit", self.solver.solve(x0, *self.T_bounds, p, w0), self.model.nx)
