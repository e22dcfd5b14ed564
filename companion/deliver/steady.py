"""The steady circular orbit of the towed system in calm air: a relative equilibrium, found by root finding.

An aircraft flying a horizontal circle of radius R [m] at constant inertial speed V [m/s], height z [m]
(paper frame x North, y East, z up), upper link l_1 [m] fixed, turning at ω = V/R [rad/s] (right turn,
χ increasing, for ``direction`` = +1): in the frame turning with it, at rate ω about the vertical through the
circle's centre, nothing moves.  Every link's unit vector e_j (cable.py, eqs 2-3) turns rigidly,

    e_j(t) = Rz(±ωt) e_j(0),   θ_j = asin(e_j,x),  φ_j = atan2(e_j,y, e_j,z)     (θ̇_j, φ̇_j by differentiation)

and the aircraft's state is x + iy = c + R e^{±iωt}, χ = ±(ωt + π/2), γ = 0, with α, μ, η constant and
l̈_1 = α̇ = μ̇ = 0.  Because calm air and gravity are invariant under rotations about the vertical, the
model's equations hold at every t if they hold at t = 0, which gives 2n + 3 equations

    θ̈_j, φ̈_j of f(ζ(0), u)  =  those of the rotating solution,   V̇ = 0,  γ̇ = 0,  χ̇ = ±ω

in the 2n + 3 unknowns (α, μ, η, θ_j(0), φ_j(0)), solved by scipy's MINPACK hybrj with the exact CasADi
Jacobian.  This is an independent formulation of the orbit that the periodic OCP (orbit.py) finds by
collocation.  In wind there is no such equilibrium on the ground (the tip drifts downwind), which is
why the delivery plans a periodic orbit instead.

``pendulum_estimate`` is the massless-line pendulum driven above resonance: tip circle radius
R/(ω²L/g − 1) on the far side of the centre, tip speed ω times that (≈ gR²/(VL) for ω²L ≫ g).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from towcable.errors import UserError

from ..model.cable import G
from ..model.equilibrium import best_root

__all__ = ["SteadyOrbit", "SteadyOrbitSolver", "pendulum_estimate"]


def pendulum_estimate(radius_m, speed_mps, length_m):
    """(tip circle radius [m], tip speed [m/s]) of a point mass on a massless line of ``length_m`` whose top
    flies a circle of ``radius_m`` at ``speed_mps`` (above resonance: ω²L > g)."""
    om = speed_mps / radius_m
    k = om * om * length_m / G - 1.0
    if k <= 0:
        raise ValueError("driven below resonance: ω²L/g <= 1")
    return radius_m / k, om * radius_m / k


@dataclass
class SteadyOrbit:
    speed_mps: float
    radius_m: float
    altitude_m: float
    l1_m: float
    direction: int              # +1 right turn (χ increasing), -1 left
    center_xy: tuple
    alpha_deg: float
    mu_deg: float
    eta: float
    theta0: np.ndarray          # link angles at t = 0 [rad] (aircraft at centre + (R, 0), heading ±90°)
    phi0: np.ndarray
    residual: float
    tip_radius_m: float         # tip circle radius about the centre [m]
    tip_speed_mps: float
    tip_height_m: float         # tip z [m]
    tip_lag_deg: float          # how far the tip runs behind the aircraft, about the centre [deg]
    tension_N: float            # top link tension [N]
    u: np.ndarray               # [l1ddot, eta, alphadot, mudot]
    _states: ca.Function = None

    @property
    def omega(self):
        return self.speed_mps / self.radius_m

    @property
    def period_s(self):
        return 2 * math.pi / self.omega

    def zeta(self, t):
        """States (len(t) × nx) of the orbit at times t [s]."""
        t = np.atleast_1d(np.asarray(t, float))
        return np.array(self._states.map(t.size)(t[None, :])).T


class SteadyOrbitSolver:
    """Steady circular orbits of ``model`` (companion.model.TowModel, calm air): build once, solve many."""

    def __init__(self, model):
        if np.any(np.asarray(model.params.wind.velocity_mps, float) != 0.0):
            raise UserError("a steady circular orbit exists in calm air only (the scenario has wind)")
        self.model = model
        n, idx = model.n, model.index
        w = ca.SX.sym("w", 3 + 2 * n)                 # alpha, mu, eta, theta_j(0), phi_j(0)
        p = ca.SX.sym("p", 7)                         # V, R, z, l1, direction, cx, cy
        t = ca.SX.sym("t")
        zeta, u = self._rotating_state(w, p, t)
        zd = model.f(zeta, u)
        dz = ca.jacobian(zeta, t)
        rows = list(idx["thetadot"]) + list(idx["phidot"]) + [idx["V"], idx["gamma"], idx["chi"]]
        res = ca.substitute(ca.vertcat(*[zd[r] - dz[r] for r in rows]), t, 0.0)
        self._res = ca.Function("orbit_res", [w, p], [res])
        self._jac = ca.Function("orbit_jac", [w, p], [ca.jacobian(res, w)])
        self._state = ca.Function("orbit_state", [w, p, t], [zeta, u])

    def _rotating_state(self, w, p, t):
        model = self.model
        n, idx = model.n, model.index
        V, R, z, l1, d, cx, cy = (p[k] for k in range(7))
        ps = d * V / R * t
        zeta = ca.SX.zeros(model.nx)
        for j in range(n):
            th0, ph0 = w[3 + j], w[3 + n + j]
            e0 = ca.vertcat(ca.sin(th0), ca.cos(th0) * ca.sin(ph0), ca.cos(th0) * ca.cos(ph0))
            ex = ca.cos(ps) * e0[0] - ca.sin(ps) * e0[1]
            ey = ca.sin(ps) * e0[0] + ca.cos(ps) * e0[1]
            th, ph = ca.asin(ex), ca.atan2(ey, e0[2])
            zeta[idx["theta"][j]], zeta[idx["phi"][j]] = th, ph
            zeta[idx["thetadot"][j]], zeta[idx["phidot"][j]] = ca.jacobian(th, t), ca.jacobian(ph, t)
        zeta[idx["x"]], zeta[idx["y"]], zeta[idx["z"]] = cx + R * ca.cos(ps), cy + R * ca.sin(ps), z
        zeta[idx["l1"]] = l1
        zeta[idx["V"]] = V
        zeta[idx["chi"]] = ps + d * math.pi / 2
        zeta[idx["alpha"]], zeta[idx["mu"]] = w[0], w[1]
        return zeta, ca.vertcat(0, w[2], 0, 0)

    def solve(self, speed_mps, radius_m, altitude_m, l1_m=None, direction=1, center_xy=(0.0, 0.0), guess=None):
        """The orbit at (V, R, z, l1); ``guess`` a previous SteadyOrbit (continuation).  UserError if none."""
        model = self.model
        n = model.n
        l1 = float(model.params.initial.link_lengths_m[0] if l1_m is None else l1_m)
        d = 1 if direction >= 0 else -1
        p = np.array([speed_mps, radius_m, altitude_m, l1, d, *center_xy], float)
        if guess is not None:
            starts = [np.concatenate([[math.radians(guess.alpha_deg), math.radians(guess.mu_deg), guess.eta],
                                      guess.theta0, guess.phi0])]
        else:
            mu0 = d * math.atan(speed_mps ** 2 / (G * radius_m))
            starts = [np.concatenate([[a0, mu0, 0.2], np.zeros(2 * n)]) for a0 in (0.15, 0.1, 0.2)]
        sol, r = best_root(self._res, self._jac, p, starts, 1e-10)
        if not (r < 1e-8 and np.all(np.isfinite(sol.x))):
            raise UserError(f"no steady orbit at V = {speed_mps} m/s, R = {radius_m} m, z = {altitude_m} m "
                            f"(residual {r:.2g})")
        return self._orbit(sol.x, p, r)

    def at_tip_height(self, speed_mps, radius_m, tip_z_m, l1_m, direction=1, center_xy=(0.0, 0.0), guess=None):
        """The orbit at (V, R, l1) whose tip flies at height ``tip_z_m`` (the aircraft's height adjusted)."""
        z = tip_z_m + 0.98 * (l1_m + sum(self.model.lower_lengths)) if guess is None else \
            guess.altitude_m + tip_z_m - guess.tip_height_m
        o = guess
        for _ in range(3):
            o = self.solve(speed_mps, radius_m, z, l1_m, direction, center_xy, guess=o)
            z += tip_z_m - o.tip_height_m
        return o

    def slowest(self, l1_m, tip_z_m, center_xy=(0.0, 0.0), direction=1, load_factor_max=2.0, margin_deg=0.5):
        """A coarse search of (V, R) for the orbit of least tip speed within the aircraft's limits (α, bank,
        throttle, airspeed, ``load_factor_max``), with ``margin_deg`` kept from the α and bank limits: the
        periodic OCP's initial guess.  Speeds from speed_min in 2 m/s steps, radii from 500 m down in 10 m."""
        ac = self.model.params.aircraft
        lift = self.model.extra["lift"]
        best = None
        for V in np.arange(ac.speed_min_mps + 1.0, min(ac.speed_min_mps + 12.0, ac.speed_max_mps), 2.0):
            o = None
            for R in np.arange(500.0, 60.0, -10.0):
                try:
                    o = self.at_tip_height(V, R, tip_z_m, l1_m, direction, center_xy, guess=o)
                except UserError:
                    break
                L, _, T = (float(v) for v in lift(o.zeta(0.0)[0], o.u))
                n = (L + T * math.sin(math.radians(o.alpha_deg))) / (ac.mass_kg * G)
                if (o.alpha_deg > ac.alpha_max_deg - margin_deg or abs(o.mu_deg) > ac.mu_max_deg - margin_deg
                        or not ac.eta_min <= o.eta <= ac.eta_max or n > load_factor_max):
                    break
                if best is None or o.tip_speed_mps < best.tip_speed_mps:
                    best = o
        if best is None:
            raise UserError("no steady orbit within the aircraft's limits for the delivery")
        return best

    def _orbit(self, w, p, r):
        model = self.model
        n = model.n
        zeta0, u = (np.asarray(a, float).ravel() for a in self._state(w, p, 0.0))
        tip = np.asarray(model.tip(zeta0)).ravel()
        vt = np.asarray(model.node_velocities(zeta0))[:, -1]
        V, R, z, l1, d, cx, cy = p
        lag = (math.degrees(math.atan2(tip[1] - cy, tip[0] - cx)) * -d) % 360.0     # aircraft at angle 0
        tsym = ca.SX.sym("t")
        states = ca.Function("orbit_states", [tsym], [self._state(w, p, tsym)[0]])
        return SteadyOrbit(
            speed_mps=float(V), radius_m=float(R), altitude_m=float(z), l1_m=float(l1), direction=int(d),
            center_xy=(float(cx), float(cy)), alpha_deg=math.degrees(w[0]), mu_deg=math.degrees(w[1]),
            eta=float(w[2]), theta0=np.array(w[3:3 + n]), phi0=np.array(w[3 + n:]), residual=r,
            tip_radius_m=float(math.hypot(tip[0] - cx, tip[1] - cy)), tip_speed_mps=float(np.linalg.norm(vt)),
            tip_height_m=float(tip[2]), tip_lag_deg=float(lag),
            tension_N=float(np.asarray(model.tensions(zeta0, u)).ravel()[0]), u=u, _states=states)
