"""The aircraft's air-relative envelope along a plan: airspeed, load factor, bank and the margins to stall.

For states ζ and controls u at times t (the collocation points of a plan, or a propagated trajectory) in
the wind w [m/s, x N, y E, z up]:

    airspeed        v_a = |v − w|, v from eqs 7-9 [m/s]            limits aircraft.speed_min/max_mps
    load factor     n = (L + T sin α)/(m0 g) [-] (ocp.py)          limit aircraft.load_factor_max
    bank            |μ| [deg]                                       limit aircraft.mu_max_deg
    α to stall      α_stall − α [deg]                               ≥ stall_margin_deg required
    speed to stall  v_a − V_s(n), V_s(n) = √(2 n m0 g / (ρ S CL_max)) [m/s]: the airspeed above the stall
                    speed at the load factor being pulled (CL_max = CL_α α_stall; ρ at the aircraft)

``envelope`` gives the extreme of each with its time; ``plan_envelope`` that of a plan's collocation points
and, given it, of its propagated trajectory (``result.propagate``, integrated here in the plan's own wind).
These are the numbers of plan.json's ``air_envelope``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from towcable.isa import density_fn

from .ocp import airspeed, load_factor


def quantities(model, scenario):
    """Function (ζ, u, w) -> [v_a, n, α, μ, ρ] (one point; map it over many)."""
    z = ca.SX.sym("zeta", model.nx)
    u = ca.SX.sym("u", model.nu)
    w = ca.SX.sym("wind", 3)
    ix = model.index
    rho = density_fn(scenario.atmosphere)(z[ix["z"]])
    out = ca.vertcat(airspeed(z[ix["V"]], z[ix["gamma"]], z[ix["chi"]], w), load_factor(model, scenario, z, u, w),
                     z[ix["alpha"]], z[ix["mu"]], rho)
    return ca.Function("air_quantities", [z, u, w], [out])


def envelope(model, scenario, t, Z, U, wind, fn=None):
    """Extremes of the quantities of the module docstring over the samples (t, Z, U), each with its time."""
    ac = scenario.aircraft
    fn = fn or quantities(model, scenario)
    t = np.asarray(t, float)
    Q = np.array(fn.map(t.size)(np.asarray(Z, float).T, np.asarray(U, float).T,
                                np.tile(np.asarray(wind, float)[:, None], t.size)))
    va, n, alpha, mu, rho = Q
    vs = np.array([ac.stall_speed_mps(max(r, 1e-9), max(nn, 0.0)) for r, nn in zip(rho, n)])

    def at(values, pick):
        i = int(pick(values))
        return {"value": float(values[i]), "t_s": float(t[i])}
    return {"airspeed_min_mps": at(va, np.argmin), "airspeed_max_mps": at(va, np.argmax),
            "load_factor_max": at(n, np.argmax), "bank_max_deg": at(np.degrees(np.abs(mu)), np.argmax),
            "alpha_margin_to_stall_min_deg": at(ac.alpha_stall_deg - np.degrees(alpha), np.argmin),
            "airspeed_margin_to_stall_min_mps": at(va - vs, np.argmin)}


def within_limits(scenario, env, tol=1e-3):
    """The limits an envelope (``envelope``) breaks, as phrases ([] when none)."""
    ac = scenario.aircraft
    out = []
    checks = (("airspeed_min_mps", ac.speed_min_mps, -1, "airspeed {v:.1f} m/s below the minimum {lim:g} m/s"),
              ("airspeed_max_mps", ac.speed_max_mps, +1, "airspeed {v:.1f} m/s above the maximum {lim:g} m/s"),
              ("load_factor_max", ac.load_factor_max, +1, "load factor {v:.2f} above the limit {lim:g}"),
              ("bank_max_deg", ac.mu_max_deg, +1, "bank {v:.1f} deg above the limit {lim:g} deg"),
              ("alpha_margin_to_stall_min_deg", ac.stall_margin_deg, -1,
               "angle of attack {v:.2f} deg from stall, less than the margin {lim:g} deg"))
    for key, lim, sign, text in checks:
        v = env[key]["value"]
        if sign * (v - lim) > tol * max(1.0, abs(lim)):
            out.append(text.format(v=v, lim=lim) + f" at t = {env[key]['t_s']:.1f} s")
    return out


class _InWind:
    """The model's f_w in a fixed wind, as ``result.propagate`` integrates a model (its ``simulator()``)."""

    def __init__(self, model, wind):
        z, u = ca.SX.sym("zeta", model.nx), ca.SX.sym("u", model.nu)
        self.f = ca.Function("f", [z, u], [model.f_w(z, u, ca.DM([float(c) for c in wind]))])
        self._sim = None

    def simulator(self):
        if self._sim is None:
            from ..model.simulate import Simulator
            self._sim = Simulator(self.f)
        return self._sim


def propagate_in_wind(model, plan, wind):
    """(t, ζ, u) of ``result.propagate`` for ``plan`` in ``wind`` (the model's f_w)."""
    from .result import control_at, propagate
    ts, zs, _, _ = propagate(_InWind(model, wind), plan)
    return ts, zs, control_at(plan, ts)


def plan_envelope(planner, plan, propagated=True):
    """{'wind_mps', 'collocation': envelope at the collocation points, 'propagated': along the propagated
    trajectory (or None), 'violations': the limits either breaks}.  ``propagated``: True (integrate here),
    False, or the {'t', 'zeta'} of a propagation already made in the plan's wind (``result.evaluate``)."""
    from .result import collocation_points
    model, sc = planner.model, planner.scenario
    wind = plan.wind if plan.wind is not None else np.asarray(sc.wind.velocity_mps, float)
    fn = quantities(model, sc)
    t, X, U = collocation_points(plan)
    out = {"wind_mps": [float(c) for c in wind], "collocation": envelope(model, sc, t[1:], X[1:], U[1:], wind, fn)}
    out["propagated"] = None
    if isinstance(propagated, dict):
        from .result import control_at
        ts, zs = np.asarray(propagated["t"]), np.asarray(propagated["zeta"])
        us = control_at(plan, ts)
    elif propagated:
        ts, zs, us = propagate_in_wind(model, plan, wind)
    if propagated is not False and propagated is not None:
        out["propagated"] = envelope(model, sc, ts[1:], zs[1:], us[1:], wind, fn)
    out["violations"] = within_limits(sc, out["collocation"]) + \
        (within_limits(sc, out["propagated"]) if out["propagated"] else [])
    return out


__all__ = ["quantities", "envelope", "within_limits", "plan_envelope", "propagate_in_wind"]
