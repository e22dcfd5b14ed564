"""Equilibrium (trim) of the towed system: steady, level, straight flight (paper §3, "the chosen
initial conditions are the equilibrium configuration ... calculated using a nonlinear root finding").

Definition used: gamma = 0, V and chi constant, every link at rest relative to the aircraft
(theta_j dot = phi_j dot = 0, l1dot = 0), controls l1ddot = alphadot = mudot = 0.  Then every node
moves with the aircraft's constant inertial velocity and every acceleration vanishes, so the
equilibrium is the root of the 3 + 2n equations

    Vdot = gammadot = chidot = 0,   theta_j ddot = phi_j ddot = 0   (j = 1..n)

in the 3 + 2n unknowns (alpha, mu, eta, theta_1..n, phi_1..n), with the model's own f (so the trimmed
state is a fixed point of the dynamics to solver precision).  ``speed_mps`` is the inertial speed V
and ``heading_deg`` the track chi (both are states of eq 28); with wind the air-relative velocity
differs and the cable trails along the air-relative velocity, so in a crosswind phi is nonzero.
A constant wind is only a change of inertial frame for a steady state, so the crosswind trim is
the calm-air trim at the air-relative speed and heading: mu comes out 0 (the cable lies in the
vertical plane of the air-relative velocity), the aircraft crabs instead of banking.  mu is still
an unknown of the root finding, so nothing here assumes it.  scipy.optimize.root (MINPACK hybrj) uses the exact CasADi Jacobian.

An equilibrium outside the aircraft's envelope (alpha above alpha_max = stall - margin or below
alpha_min, throttle outside [eta_min, eta_max]) is reported as "no equilibrium" (UserError): the
linear lift curve would otherwise give a mathematical trim beyond stall at any low speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import root

from towcable.constants import G0
from towcable.errors import UserError
from towcable.isa import density_fn

__all__ = ["Equilibrium", "trim", "best_root"]


@dataclass
class Equilibrium:
    speed_mps: float
    altitude_m: float
    heading_deg: float
    alpha_deg: float
    eta: float
    mu_deg: float
    theta_deg: list
    phi_deg: list
    tension_N: list          # link tensions, aircraft end first [N]
    nodes: np.ndarray        # 3 x (n+1) positions [m], aircraft first
    tip: list                # [x, y, z] of the cable tip [m]
    zeta: np.ndarray         # full state (eq 28 order)
    u: np.ndarray            # trim controls [l1ddot, eta, alphadot, mudot]
    residual: float          # max |f(zeta, u)| at the solution, over every state but x and y


def _residual_function(model):
    """(w, p) -> residual, with w = [alpha, mu, eta, theta.., phi..], p = [V, z, chi, x, y]."""
    n, idx = model.n, model.index
    w = ca.SX.sym("w", 3 + 2 * n)
    p = ca.SX.sym("p", 5)
    zeta = ca.SX.zeros(model.nx)
    zeta[idx["alpha"]] = w[0]
    zeta[idx["mu"]] = w[1]
    for j in range(n):
        zeta[idx["theta"][j]] = w[3 + j]
        zeta[idx["phi"][j]] = w[3 + n + j]
    zeta[idx["V"]] = p[0]
    zeta[idx["z"]] = p[1]
    zeta[idx["chi"]] = p[2]
    zeta[idx["x"]] = p[3]
    zeta[idx["y"]] = p[4]
    zeta[idx["l1"]] = float(model.params.initial.link_lengths_m[0])
    u = ca.vertcat(0, w[2], 0, 0)
    zd = model.f(zeta, u)
    res = ca.vertcat(zd[idx["V"]], zd[idx["gamma"]], zd[idx["chi"]],
                     *[zd[i] for i in idx["thetadot"]], *[zd[i] for i in idx["phidot"]])
    return ca.Function("trim_res", [w, p], [res]), ca.Function("trim_jac", [w, p], [ca.jacobian(res, w)]), \
        ca.Function("trim_state", [w, p], [zeta, u])


def best_root(res_f, jac_f, p, starts, stop_tol):
    """scipy ``root`` (hybr, analytic Jacobian) of res_f(w, p) = 0 from each of ``starts`` in turn, stopping
    at the first whose largest |residual| is below ``stop_tol``: (solution, its largest |residual|) of the
    best start."""
    best = None
    for w0 in starts:
        sol = root(lambda w: np.asarray(res_f(w, p)).ravel(), w0,
                   jac=lambda w: np.asarray(jac_f(w, p)), method="hybr", options={"xtol": 1e-13})
        r = float(np.max(np.abs(np.asarray(res_f(sol.x, p)).ravel())))
        if best is None or r < best[1]:
            best = (sol, r)
        if r < stop_tol:
            break
    return best


def trim(model, speed_mps, altitude_m, heading_deg, position_xy=None, check_limits=True) -> Equilibrium:
    """Steady level straight flight at inertial speed V [m/s], height z [m], track chi [deg] (module docstring).

    The upper link has the scenario's initial length l_1 (model.params.initial.link_lengths_m[0]);
    ``check_limits=False`` returns an equilibrium even outside the aircraft's envelope."""
    s = model.params
    _check_inputs(s, speed_mps, altitude_m, heading_deg)
    x, y = (s.initial.position_m[0], s.initial.position_m[1]) if position_xy is None else position_xy
    res_f, jac_f, state_f = _residual_function(model)
    chi = math.radians(heading_deg)
    p = np.array([speed_mps, altitude_m, chi, x, y], float)
    sol, r = _solve(model, res_f, jac_f, p)
    if not (r < 1e-8 and np.all(np.isfinite(sol.x))):
        raise UserError(f"no equilibrium found at V = {speed_mps} m/s, z = {altitude_m} m "
                        f"(residual {r:.2g}; {sol.message.strip()})")
    w = sol.x
    if check_limits:
        _check_envelope(s.aircraft, math.degrees(w[0]), float(w[2]), speed_mps, altitude_m)
    return _equilibrium(model, state_f, w, p, speed_mps, altitude_m, heading_deg)


def _check_inputs(s, speed_mps, altitude_m, heading_deg):
    for name, v in (("speed", speed_mps), ("altitude", altitude_m), ("heading", heading_deg)):
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise UserError(f"{name} must be a finite number (got {v!r})")
    if speed_mps <= 0:
        raise UserError(f"speed must be > 0 m/s (got {speed_mps})")
    if not -500.0 < altitude_m + s.atmosphere.ground_altitude_m < 11000.0:
        raise UserError(f"altitude {altitude_m} m is outside the ISA troposphere model (-500 to 11000 m MSL)")


def _solve(model, res_f, jac_f, p):
    """(scipy root solution, max |residual|): multi-start root solve, the cable trailing along the
    air-relative velocity at several angles from the vertical; the best start wins."""
    s, n = model.params, model.n
    ac = s.aircraft
    speed_mps, altitude_m, chi = float(p[0]), float(p[1]), float(p[2])
    # initial guess: cable trailing along the air-relative velocity at `beta` from the vertical
    w_air = np.array(s.wind.velocity_mps, float)
    va = speed_mps * np.array([math.cos(chi), math.sin(chi), 0.0]) - w_air
    chi_a = math.atan2(va[1], va[0])
    rho = float(density_fn(s.atmosphere)(altitude_m))
    m_tot = ac.mass_kg + s.payload.mass_kg + s.cable.density_kgpm3 * math.pi * s.cable.diameter_m ** 2 / 4 \
        * sum(s.initial.link_lengths_m)
    q = 0.5 * rho * float(np.dot(va, va))
    alpha0 = m_tot * G0 / max(q * ac.wing_area_m2 * ac.cl_alpha_per_rad, 1e-9) if q > 0 else 0.0
    alpha0 = min(alpha0, 0.5)
    starts = []
    for beta_deg in (40.0, 20.0, 60.0, 5.0, 80.0):
        b = math.radians(beta_deg)
        ev = np.array([math.sin(b) * math.cos(chi_a), math.sin(b) * math.sin(chi_a), math.cos(b)])
        th0 = math.asin(ev[0])
        ph0 = math.atan2(ev[1], ev[2])
        starts.append(np.concatenate([[alpha0, 0.0, 0.3], [th0] * n, [ph0] * n]))
    return best_root(res_f, jac_f, p, starts, 1e-9)


def _check_envelope(ac, alpha_deg, eta, speed_mps, altitude_m):
    """UserError when the trim needs an angle of attack or a throttle outside the aircraft's envelope."""
    if not ac.alpha_min_deg <= alpha_deg <= ac.alpha_max_deg:
        raise UserError(f"no equilibrium within the aircraft's envelope at V = {speed_mps} m/s, "
                        f"z = {altitude_m} m: it needs alpha = {alpha_deg:.2f} deg, outside "
                        f"[{ac.alpha_min_deg}, {ac.alpha_max_deg}] deg")
    if not ac.eta_min <= eta <= ac.eta_max:
        raise UserError(f"no equilibrium within the aircraft's envelope at V = {speed_mps} m/s, "
                        f"z = {altitude_m} m: it needs throttle eta = {eta:.3f}, outside "
                        f"[{ac.eta_min}, {ac.eta_max}]")


def _equilibrium(model, state_f, w, p, speed_mps, altitude_m, heading_deg) -> Equilibrium:
    """The Equilibrium record of the root ``w`` = [alpha, mu, eta, theta.., phi..] at parameters ``p``."""
    n = model.n
    zeta, u = state_f(w, p)
    zeta = np.asarray(zeta).ravel()
    u = np.asarray(u).ravel()
    zd = np.asarray(model.f(zeta, u)).ravel()
    moving = [model.index["x"], model.index["y"]]          # xdot, ydot = V cos/sin chi: the only nonzero rates
    resid = float(np.max(np.abs(np.delete(zd, moving))))
    nodes = np.asarray(model.nodes(zeta))
    return Equilibrium(
        speed_mps=float(speed_mps), altitude_m=float(altitude_m), heading_deg=float(heading_deg),
        alpha_deg=math.degrees(w[0]), eta=float(w[2]), mu_deg=math.degrees(w[1]),
        theta_deg=[math.degrees(v) for v in w[3:3 + n]], phi_deg=[math.degrees(v) for v in w[3 + n:]],
        tension_N=[float(t) for t in np.asarray(model.tensions(zeta, u)).ravel()],
        nodes=nodes, tip=[float(c) for c in nodes[:, -1]], zeta=zeta, u=u, residual=resid)
