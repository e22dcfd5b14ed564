"""A simple guidance law flown on the companion's model: the initial guesses of the entry and exit legs.

The optimiser needs a first trajectory that already obeys the dynamics; a law that rolls gently onto
a circle, descends or climbs at a limited flight-path angle, holds a speed and reels the winch to a
length, integrated with the model's own ζ̇ = f(ζ, u) (scipy DOP853), gives one.  It is not a controller
meant to fly: its gains are loose and it knows nothing of the optimum, only where to go.

States and frames as in companion.model (eq. 28; paper frame x North, y East, z up [m]; angles [rad]).
Law, evaluated from the state (``Goal`` holds the set values):

    lateral   circle of centre c, radius R, direction d (None: hold the heading χ_goal):
              χ_d = ∠(p − c) + d (π/2 + atan(k_vf (ρ − R)/R)),  ρ = |p − c|  (a vector field into the circle)
              μ_cmd = clip(μ_ff σ + k_χ wrap(χ_d − χ), ±μ_lim),  μ_ff = d atan(V²/(gR)), σ = clip(2 − ρ/R, 0, 1)
              μ̇ = clip((μ_cmd − μ)/τ_μ, ±μ̇_max)
    vertical  γ_cmd = clip(k_z (z_goal − z)/V, ±γ_max) (or γ_goal);  α_cmd = α_ref (V_ref/V)²/cos μ
              + k_γ (γ_cmd − γ), within [α_min, α_max − 1°];  α̇ = (α_cmd − α)/τ_α
    speed     η = clip(η_goal + k_V (V_goal − V), η_min, η_max)
    winch     l̈1 = clip(k_l (l1_goal − l1) − k_l̇ l̇1, ±a_max), with l̇1 kept within the rate limit
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ..model.cable import G


@dataclass
class Goal:
    speed_mps: float
    altitude_m: float
    l1_m: float
    eta: float
    center_xy: tuple = None          # circle to join (None: fly the heading chi_goal)
    radius_m: float = 150.0
    direction: int = 1
    chi_goal: float = 0.0
    gamma_goal: float = None         # a fixed flight-path angle [rad] instead of the altitude loop
    mu_limit: float = None           # [rad]; default 0.9 of the aircraft's


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


class GuidanceLaw:
    def __init__(self, model, scenario, alpha_ref, speed_ref):
        self.model, self.sc = model, scenario
        self.alpha_ref, self.speed_ref = float(alpha_ref), float(speed_ref)

    def _mudot(self, z, goal):
        ix, ac = self.model.index, self.sc.aircraft
        V, chi, mu = z[ix["V"]], z[ix["chi"]], z[ix["mu"]]
        lim = goal.mu_limit if goal.mu_limit is not None else 0.9 * math.radians(ac.mu_max_deg)
        if goal.center_xy is None:
            mu_cmd = 1.5 * _wrap(goal.chi_goal - chi)
        else:
            px, py = z[ix["x"]] - goal.center_xy[0], z[ix["y"]] - goal.center_xy[1]
            rho, R, d = math.hypot(px, py), goal.radius_m, goal.direction
            chi_d = math.atan2(py, px) + d * (math.pi / 2 + math.atan(1.5 * (rho - R) / R))
            sigma = min(max(2.0 - rho / R, 0.0), 1.0)
            mu_cmd = d * math.atan(V * V / (G * R)) * sigma + 1.5 * _wrap(chi_d - chi)
        mu_cmd = min(max(mu_cmd, -lim), lim)
        return min(max((mu_cmd - mu) / 2.0, -math.radians(6.0)), math.radians(6.0))

    def _alphadot(self, z, goal):
        ix, ac = self.model.index, self.sc.aircraft
        V, gam, alpha, mu = z[ix["V"]], z[ix["gamma"]], z[ix["alpha"]], z[ix["mu"]]
        if goal.gamma_goal is not None:
            gam_cmd = goal.gamma_goal
        else:
            gam_cmd = min(max(0.05 * (goal.altitude_m - z[ix["z"]]) / V, -0.07), 0.07)
        a_cmd = self.alpha_ref * (self.speed_ref / V) ** 2 / math.cos(mu) + 1.5 * (gam_cmd - gam)
        a_cmd = min(max(a_cmd, math.radians(ac.alpha_min_deg) + 0.01), math.radians(ac.alpha_max_deg - 1.0))
        return (a_cmd - alpha) / 1.0

    def controls(self, z, goal):
        """u = [l̈1, η, α̇, μ̇] of the law at state z."""
        ix, ac, wi = self.model.index, self.sc.aircraft, self.sc.winch
        eta = min(max(goal.eta + 0.05 * (goal.speed_mps - z[ix["V"]]), ac.eta_min), ac.eta_max)
        l1dot = z[ix["l1dot"]]
        l1dd = 0.05 * (goal.l1_m - z[ix["l1"]]) - 0.5 * l1dot
        l1dd = min(max(l1dd, -wi.accel_max_mps2), wi.accel_max_mps2)
        if abs(l1dot) > 0.9 * wi.rate_max_mps and l1dd * l1dot > 0:
            l1dd = 0.0
        return np.array([l1dd, eta, self._alphadot(z, goal), self._mudot(z, goal)])

    def fly(self, zeta0, goal, T, t_eval):
        """(X, U) at times t_eval of the law flown for T seconds from zeta0."""
        f = self.model.f
        fun = lambda t, z: np.asarray(f(z, self.controls(z, goal))).ravel()   # noqa: E731
        sol = solve_ivp(fun, (0.0, T), np.asarray(zeta0, float), method="DOP853", t_eval=t_eval,
                        rtol=1e-7, atol=1e-7, max_step=1.0)
        if not sol.success:
            raise RuntimeError(f"guidance guess: integration failed: {sol.message}")
        X = sol.y.T
        U = np.array([self.controls(x, goal) for x in X])
        return X, U
