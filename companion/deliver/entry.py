"""The entry: from the straight tow (or any measured state) onto the delivery orbit, as one planned leg.

States ζ (eq. 28, 4n+10; paper frame x North, y East, z up [m]) plus two of the leg's own:

    φ [laps]   the join phase: where on the lap the entry ends; a constant (φ' = 0) left free, so the
               optimiser chooses where to join
    τ [s]      a clock, τ' = 1, τ(0) = 0, so that the leg's duration can be priced

Every limit of a leg (envelope.py: terrain clearance of eq. 38 for tip, joints and aircraft, the tip
exempted within target.exemption_radius_m of the target; pitch, bank, α below stall less its margin,
airspeed in the wind, load factor, throttle, winch length, rate, acceleration) holds at every collocation
point, so the turn onto the orbit is a planned spiral, not a roll into it, and the lowering — descent
and/or pay-out to the commanded tip height — happens on the way.  The end is a point of the periodic
solution (orbit.py) at the free phase φ:

    ζ_i(T) = ζ_orbit,i(φ)   for every state but the heading,   χ(T) = χ_orbit(φ) + 2π k

with ζ_orbit(φ) the lap's trigonometric interpolant (fourier.py) and k (a parameter) the number of turns
the heading has made, taken from the guess.  Cost: eq. 29's control smoothness and the throttle
regulariser (tow_ocp), the ride cost w_r ∫(V̇² + (Vγ̇)²) dt (envelope.add_ride_cost: without it the cheapest
entry in eq. 29's terms trades height for speed in 300 m dives and zooms at constant α), plus w_T τ(T),
w_T = ENTRY_TIME_WEIGHT per second: without it the smoothest entry is the longest one allowed.  The initial guess is a simple guidance law flown on the model (guide.py).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .envelope import add_ride_cost, add_smoothness_cost, param_values, tow_leg_ocp
from .fourier import PeriodicInterpolant
from .guide import Goal, GuidanceLaw
from .leg import Leg, implicit_qdd
from .nlp import LegSolver

__all__ = ["EntryProblem", "lap_interpolant", "ENTRY_TIME_WEIGHT"]

ENTRY_TIME_WEIGHT = 1e-3     # cost per second of entry, against eq. 29's ½∫(l̈1² + α̇² + μ̇²) dt
RIDE_WEIGHT = 1e-3           # weight of ∫(V̇² + (Vγ̇)²) dt [s³/m²] (envelope.add_ride_cost)
SMOOTH_WEIGHT = 1e-3         # per second of α̇ = 2°/s, μ̇ = 5°/s or l̈1 = 0.5 m/s² (envelope.add_smoothness_cost)


def lap_interpolant(model, lap, direction):
    """PeriodicInterpolant of the lap's states (model ζ) over its 2N uniformly spaced collocation points."""
    _, X, _ = lap.collocation()
    inc = np.zeros(model.nx)
    inc[model.index["chi"]] = 2 * math.pi * direction
    return PeriodicInterpolant(X[:-1], inc)


def orbit_goal(model, lap, direction):
    """A Goal for the guidance law: the lap's mean aircraft circle, height, speed, reel length, throttle."""
    ix = model.index
    _, X, U = lap.collocation()
    cx, cy = X[:-1, ix["x"]].mean(), X[:-1, ix["y"]].mean()
    R = float(np.mean(np.hypot(X[:-1, ix["x"]] - cx, X[:-1, ix["y"]] - cy)))
    return Goal(speed_mps=float(X[:, ix["V"]].mean()), altitude_m=float(X[:, ix["z"]].mean()),
                l1_m=float(X[:, ix["l1"]].mean()), eta=float(U[:, 1].mean()), center_xy=(cx, cy), radius_m=R,
                direction=direction)


class EntryProblem:
    """The entry OCP (module docstring) onto ``lap`` (a solved orbit Leg), on N intervals."""

    def __init__(self, model, scenario, terrain, eq, lap, direction, N=80, T_bounds=(20.0, 400.0),
                 progress=None):
        self.model, self.scenario, self.terrain, self.eq = model, scenario, terrain, eq
        self.lap, self.direction, self.N, self.T_bounds = lap, direction, int(N), T_bounds
        self.orbit = lap_interpolant(model, lap, direction)
        self.ocp = self._declare()
        self.solver = LegSolver(self.ocp, self.N, progress=progress, max_iter=scenario.planner.max_iter,
                                tol=scenario.planner.tol)

    def _declare(self):
        model = self.model
        ocp, expr = tow_leg_ocp(model, self.scenario, self.terrain, self.eq, self.T_bounds)
        zeta = expr["zeta"]
        phase = ocp.state("join_phase", -1.0, 2.0, 1.0)
        clock = ocp.state("clock", 0.0, np.inf, 100.0)
        ocp.set_der(phase, ca.SX(0))
        ocp.set_der(clock, ca.SX(1))
        k_turns = ocp.parameter("chi_turns", 1)
        zo = self.orbit.casadi(phase)
        ichi = model.index["chi"]
        for i in range(model.nx):
            v = ocp.states[i]
            res = zeta[i] - zo[i] - (2 * math.pi * k_turns if i == ichi else 0)
            ocp.subject_to_final(f"join[{v.name}]", res, scale=v.scale)
        ocp.add_objective_final(ENTRY_TIME_WEIGHT * clock, "entry_time")
        add_ride_cost(ocp, expr, RIDE_WEIGHT)
        add_smoothness_cost(ocp, expr, SMOOTH_WEIGHT)
        return ocp

    def guess(self, zeta0, T):
        """(w0, k) from the guidance law flown for T seconds toward the lap's circle."""
        model, N = self.model, self.N
        law = GuidanceLaw(model, self.scenario, self.eq.alpha_deg * math.pi / 180, self.eq.speed_mps)
        t = np.linspace(0.0, T, N + 1)
        tm = t[:-1] + 0.5 * T / N
        ts = np.sort(np.concatenate([t, tm]))
        Xs, Us = law.fly(zeta0, orbit_goal(model, self.lap, self.direction), T, ts)
        X, U, Xm, Um = Xs[0::2], Us[0::2], Xs[1::2], Us[1::2]
        phi, k = self._nearest_phase(X[-1])
        ext = lambda A, tt: np.c_[A, np.full(len(tt), phi), tt]       # noqa: E731
        w0 = self.solver.pack(T, ext(X, t), U, implicit_qdd(model, X, U), ext(Xm, tm), Um, implicit_qdd(model, Xm, Um))
        return w0, k

    def guess_from(self, leg):
        """w0 on this problem's mesh from a solved entry ``leg`` (its Hermite states and quadratic controls
        re-sampled; the join phase and the clock carried): mesh refinement."""
        model, N, T = self.model, self.N, leg.T
        t = np.linspace(0.0, T, N + 1)
        tm = t[:-1] + 0.5 * T / N
        phi = float(leg.extra["X"][-1, 0])
        X, Xm, U, Um = leg.states(model, t), leg.states(model, tm), leg.controls(t), leg.controls(tm)
        ext = lambda A, tt: np.c_[A, np.full(len(tt), phi), tt]       # noqa: E731
        return self.solver.pack(T, ext(X, t), U, implicit_qdd(model, X, U), ext(Xm, tm), Um,
                                implicit_qdd(model, Xm, Um))

    def _nearest_phase(self, z):
        """The lap's phase closest to state z (aircraft position and heading) and the heading's turns k."""
        ix = self.model.index
        phis = np.linspace(0.0, 1.0, 720, endpoint=False)
        Zo = self.orbit(phis)
        R = self.lap_radius()
        dchi = np.array([(z[ix["chi"]] - c + math.pi) % (2 * math.pi) - math.pi for c in Zo[:, ix["chi"]]])
        d2 = sum((Zo[:, ix[a]] - z[ix[a]]) ** 2 for a in ("x", "y", "z")) + (R * dchi) ** 2
        j = int(np.argmin(d2))
        k = round((z[ix["chi"]] - Zo[j, ix["chi"]]) / (2 * math.pi))
        return float(phis[j]), int(k)

    def lap_radius(self):
        return orbit_goal(self.model, self.lap, self.direction).radius_m

    def solve(self, zeta0, w0, k, exemption_xyz=None):
        """From state zeta0 with the guess (w0, k); ``exemption_xyz``: centre of the tip's terrain exemption
        (tow_ocp's target parameter; default the target)."""
        x0 = np.concatenate([np.asarray(zeta0, float)[:self.model.nx], [np.nan, 0.0]])
        extra = {"chi_turns": [float(k)]}
        if exemption_xyz is not None:
            extra["target"] = list(exemption_xyz)
        p = param_values(self.ocp, self.scenario, self.eq, extra=extra)
        sol = self.solver.solve(x0, *self.T_bounds, p, w0)
        leg = Leg.from_solution("entry", sol, self.model.nx)
        leg.extra["join_phase"] = float(sol["X"][-1, self.model.nx]) % 1.0
        leg.extra["chi_turns"] = int(k)
        return leg
