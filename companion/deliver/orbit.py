"""The delivery orbit: one lap of a periodic optimal control problem on the companion's model.

States ζ (eq. 28, 4n+10; paper frame x North, y East, z up [m]), controls u = [l̈1, η, α̇, μ̇] (eq. 27), the
implicit dynamics and every limit of one leg (envelope.py: terrain clearance of eq. 38 for tip, joints
and aircraft — the tip exempted near the target —, pitch envelope, bank, α below stall less its margin,
airspeed in the wind, load factor, throttle, winch length, rate and acceleration).  The lap period T [s]
is free.  Boundary conditions (``OCP.subject_to_periodic``):

    ζ_i(T) = ζ_i(0) for every state but the heading,   χ(T) = χ(0) + 2π d   (d = +1 right turn, −1 left),
    u(T) = u(0)

so the cable state, the aircraft's position and its speed, attitude and the reel close on themselves
over one lap and the lap can be repeated; the aircraft's ground path is free (not a circle in wind).

Cost (``OCP.objective_per_time``: the lap's mean, so that the period is not driven short):

    J = (1/T) ∫ [ |v_tip|²/v_ref² + ((x_tip − x_T)² + (y_tip − y_T)²)/r_ref² + (z_tip − z_cmd)²/z_ref² ] dt
        + eq. 29's control smoothness and the throttle regulariser (tow_ocp; also per unit time)
        + ((z − z̄)/AIRCRAFT_Z_REF_M)²   (the aircraft's height about its lap mean z̄, a free constant state)

with v_ref = target.tip_speed_max_mps, r_ref = target.dwell_radius_m, z_ref = 1 m and
z_cmd = h(x_T, y_T) + target.tip_height_m.  The three terms are the quantities a delivery is judged by —
the tip's speed, its horizontal distance from the target, its height error —, each normalised by what
the scenario accepts, so that 1 means "at the limit"; the height error is priced per metre because a tip
meant to hang a few metres above the ground has little room.  Minimising the mean square (not the
maximum) keeps the cost smooth; the maxima are reported.  In calm air the optimum is a circle centred on
the target (the pendulum driven above resonance: steady.py); its speed is set by how slow and tight the
aircraft may turn, i.e. by the bank, α and airspeed limits, which end up active.  The aircraft's height
term keeps the lap level: without it the 5 m/s wind lap swings the aircraft ±16 m per lap (an energy
exchange with the wind) that the model's tip rides out by its line's geometry and the truth line's tip
does not (it followed the aircraft onto the ground in SITL; docs/deliver.md).  Level, the reel holds the tip.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .envelope import add_smoothness_cost, param_values, tow_leg_ocp
from .leg import Leg, implicit_qdd
from .nlp import LegSolver

__all__ = ["OrbitProblem", "lap_metrics"]

Z_REF_M = 1.0          # height error priced per metre (module docstring)
SMOOTH_WEIGHT = 0.05   # control smoothness on the scale of the delivery cost (envelope.add_smoothness_cost)
THROTTLE_WEIGHT = 10.0 # throttle regulariser on the scale of the delivery cost (module docstring)
AIRCRAFT_Z_REF_M = 2.0 # the aircraft's height about its own lap mean, priced per this [m] (module docstring)


def commanded_tip_z(scenario, terrain):
    """z_cmd [m]: the commanded tip height above the terrain under the target."""
    x, y = scenario.target.position_m[:2]
    return float(terrain.height(np.array(x), np.array(y))) + scenario.target.tip_height_m


class OrbitProblem:
    """The periodic OCP of one lap (module docstring), transcribed on N intervals."""

    def __init__(self, model, scenario, terrain, eq, N=30, direction=1, period_bounds=(8.0, 90.0), progress=None,
                 aircraft_z_ref_m=None, tip_distance_max_m=None):
        self.model, self.scenario, self.terrain, self.eq = model, scenario, terrain, eq
        self.tip_distance_max_m = tip_distance_max_m       # None: the distance is priced only
        self.aircraft_z_ref_m = AIRCRAFT_Z_REF_M if aircraft_z_ref_m is None else aircraft_z_ref_m   # 0: off
        self.N, self.direction = int(N), (1 if direction >= 0 else -1)
        self.period_bounds = period_bounds
        self.z_cmd = commanded_tip_z(scenario, terrain)
        self.ocp, self.expr = self._declare()
        self.p = param_values(self.ocp, scenario, eq)
        self.solver = LegSolver(self.ocp, self.N, progress=progress, max_iter=scenario.planner.max_iter,
                                tol=scenario.planner.tol)

    def _declare(self):
        sc, tg = self.scenario, self.scenario.target
        ocp, expr = tow_leg_ocp(self.model, sc, self.terrain, self.eq, self.period_bounds)
        tip, vt = expr["tip"], expr["tip_velocity"]
        xt, yt = tg.position_m[:2]
        ocp.add_objective_integral(ca.sumsqr(vt) / tg.tip_speed_max_mps ** 2, "tip_speed")
        ocp.add_objective_integral(((tip[0] - xt) ** 2 + (tip[1] - yt) ** 2) / tg.dwell_radius_m ** 2,
                                   "tip_excursion")
        ocp.add_objective_integral(((tip[2] - self.z_cmd) / Z_REF_M) ** 2, "tip_height")
        if self.tip_distance_max_m is not None:
            ocp.subject_to_path("tip_distance", (tip[0] - xt) ** 2 + (tip[1] - yt) ** 2,
                                ub=float(self.tip_distance_max_m) ** 2, scale=float(self.tip_distance_max_m) ** 2)
        # the throttle's variation about its own lap mean η̄ (a constant state: free, periodic)
        ac = sc.aircraft
        eta_bar = ocp.state("eta_mean", ac.eta_min, ac.eta_max, 0.5)
        ocp.set_der(eta_bar, ca.SX(0))
        ocp.add_objective_integral(THROTTLE_WEIGHT * (expr["u"][1] - eta_bar) ** 2, "throttle_variation")
        if self.aircraft_z_ref_m:
            # the aircraft's height about its own lap mean z̄ (a constant state: free, periodic)
            z_bar = ocp.state("z_mean", -1e4, 1e5, float(self.eq.zeta[self.model.index["z"]]))
            ocp.set_der(z_bar, ca.SX(0))
            z_ac = expr["zeta"][self.model.index["z"]]
            ocp.add_objective_integral(((z_ac - z_bar) / self.aircraft_z_ref_m) ** 2, "aircraft_height_swing")
        add_smoothness_cost(ocp, expr, SMOOTH_WEIGHT)
        ocp.subject_to_periodic(offsets={"chi": 2 * math.pi * self.direction})
        ocp.objective_per_time()
        return ocp, expr

    def guess(self, zeta_fn, u_fn, T):
        """w from functions of time: ζ(t) (len × nx) and u(t) (len × nu) over one lap of period T; the
        algebraic q̈ from M q̈ = B at each point."""
        N = self.N
        t = np.linspace(0.0, T, N + 1)
        tm = t[:-1] + 0.5 * T / N
        X, Xm, U, Um = zeta_fn(t), zeta_fn(tm), u_fn(t), u_fn(tm)
        Q, Qm = implicit_qdd(self.model, X, U), implicit_qdd(self.model, Xm, Um)
        eta = np.mean(U[:, 1])
        X, Xm = np.c_[X, np.full(N + 1, eta)], np.c_[Xm, np.full(N, eta)]
        if self.aircraft_z_ref_m:
            zbar = np.mean(X[:, self.model.index["z"]])
            X, Xm = np.c_[X, np.full(N + 1, zbar)], np.c_[Xm, np.full(N, zbar)]
        return self.solver.pack(T, X, U, Q, Xm, Um, Qm)

    def solve(self, w0, chi0):
        """Solve from the guess ``w0``.  The lap's phase is pinned by its start heading χ(0) = ``chi0`` [rad]
        (any time shift of a periodic solution is another one: left free, the NLP is degenerate)."""
        lo, hi = self.period_bounds
        x0 = np.full(len(self.ocp.states), np.nan)
        x0[self.model.index["chi"]] = chi0
        sol = self.solver.solve(x0, lo, hi, self.p, w0)
        return Leg.from_solution("orbit", sol, self.model.nx)


def lap_metrics(model, scenario, lap, target_xy, z_ground, samples=600):
    """Tip over one lap (dense Hermite samples): speed, horizontal distance to the target, height above
    the ground under the target, and the fraction of the lap within target.dwell_radius_m."""
    t = np.linspace(0.0, lap.T, samples, endpoint=False)
    Z = lap.states(model, t)
    tip = np.array([np.array(model.tip(z)).ravel() for z in Z])
    vt = np.array([np.linalg.norm(np.array(model.node_velocities(z))[:, -1]) for z in Z])
    d = np.hypot(tip[:, 0] - target_xy[0], tip[:, 1] - target_xy[1])
    h = tip[:, 2] - z_ground
    R = scenario.target.dwell_radius_m
    return {"tip_speed_max_mps": float(vt.max()), "tip_speed_mean_mps": float(vt.mean()),
            "tip_distance_max_m": float(d.max()), "tip_distance_rms_m": float(np.sqrt(np.mean(d ** 2))),
            "tip_centre_offset_m": float(np.hypot(tip[:, 0].mean() - target_xy[0], tip[:, 1].mean() - target_xy[1])),
            "tip_height_min_m": float(h.min()), "tip_height_max_m": float(h.max()),
            "fraction_within_dwell_radius": float(np.mean(d <= R)), "period_s": float(lap.T)}
