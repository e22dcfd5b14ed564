"""One leg of a delivery (entry, lap, exit) as an OCP: the tow problem of ``companion/planner/ocp.py``
without its rendezvous, plus the aircraft's air-relative limits.

``tow_leg_ocp`` declares the tow problem with ``ocp.tow_ocp`` (states ζ of eq. 28, controls of eq. 27,
implicit dynamics M q̈ = B, eq. 29's cost with the throttle regulariser, terrain clearance of eq. 38 for
tip, joints and aircraft with the exemption radius around the target, the pitch attitude envelope) and
then removes what belongs to the rendezvous only — every final constraint (eqs 34-37, the terminal
recovery) and Mayer term — so that each leg states its own ends.  It adds, at every collocation point:

    airspeed       v_min² ≤ |v − w|² ≤ v_max²,  v = V (cos γ cos χ, cos γ sin χ, sin γ), w the scenario's
                   wind [m/s] (aircraft.speed_min_mps, speed_max_mps); the inertial V is then bounded only
                   loosely, by these ± |w|;
    load factor    n = (L + T sin α) / (m0 g) ≤ n_max (lift and thrust normal to the air path, over the
                   aircraft's weight) with n_max = aircraft.load_factor_max when the aircraft file states
                   one, else planner.pullup_load_factor (the load factor the rendezvous already assumes
                   the aircraft can pull);

and it bounds the link angles, |θ_j|, |φ_j| ≤ 75° (a towed or orbiting cable hangs well below that; the
bound keeps the solver's iterates away from the singular cos θ_j = 0 of eqs 2-3), and their rates to
1 rad/s.  Bank |μ| ≤ aircraft.mu_max_deg, α ≤ alpha_stall − stall_margin, throttle and the winch's length,
rate and acceleration limits are ``tow_ocp``'s bounds.  ``series`` evaluates the same quantities
(and the tension, the stall-speed ratio √(CL_max/CL)) along a trajectory, for the margins of plan.json.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..model.cable import G
from ..planner.ocp import tow_ocp

__all__ = ["tow_leg_ocp", "param_values", "load_factor_max", "series", "add_ride_cost", "add_smoothness_cost"]

LINK_ANGLE_MAX = math.radians(75.0)   # |θ_j|, |φ_j| [rad]: away from the parametrisation's cos θ = 0 (cable.py)
LINK_RATE_MAX = 1.0                   # |θ̇_j|, |φ̇_j| [rad/s]: a towed cable's swing, with margin


def load_factor_max(scenario):
    """The load factor limit [-] (module docstring)."""
    n = getattr(scenario.aircraft, "load_factor_max", None)
    return float(n) if n else float(scenario.planner.pullup_load_factor)


def _air(model, zeta):
    """(|v − w|², v − w) of the aircraft [m²/s², m/s]."""
    ix = model.index
    V, gam, chi = zeta[ix["V"]], zeta[ix["gamma"]], zeta[ix["chi"]]
    v = ca.vertcat(V * ca.cos(gam) * ca.cos(chi), V * ca.cos(gam) * ca.sin(chi), V * ca.sin(gam))
    va = v - ca.DM(list(model.params.wind.velocity_mps))
    return ca.sumsqr(va), va


def _load_factor(model, zeta, u):
    lift, _drag, thrust = model.extra["lift"](zeta, u)
    alpha = zeta[model.index["alpha"]]
    return (lift + thrust * ca.sin(alpha)) / (model.params.aircraft.mass_kg * G)


def tow_leg_ocp(model, scenario, terrain, eq, tf_bounds):
    """(ocp, expr) of one leg: ``tow_ocp`` without its terminal rows, with the airspeed and load-factor
    limits; ``expr`` adds 'airspeed2', 'load_factor', 'tip_velocity' to tow_ocp's expressions."""
    ocp, expr = tow_ocp(model, scenario, terrain, eq, implicit=True, tf_bounds=tf_bounds, air_limits=False)
    ocp.final.clear()
    ocp.mayer.clear()
    ac = scenario.aircraft
    wmag = float(np.linalg.norm(scenario.wind.velocity_mps))
    for v in ocp.states:
        if v.name == "V":
            v.lb, v.ub = max(ac.speed_min_mps - wmag, 1.0), ac.speed_max_mps + wmag
        elif v.name.startswith(("theta", "phi")) and not v.name.endswith("dot"):
            v.lb, v.ub = -LINK_ANGLE_MAX, LINK_ANGLE_MAX
        elif v.name.startswith(("theta", "phi")):
            v.lb, v.ub = -LINK_RATE_MAX, LINK_RATE_MAX
    zeta, u = expr["zeta"], expr["u"]
    a2, _ = _air(model, zeta)
    ocp.subject_to_path("airspeed", a2, lb=ac.speed_min_mps ** 2, ub=ac.speed_max_mps ** 2, scale=2500.0)
    nz = _load_factor(model, zeta, u)
    ocp.subject_to_path("load_factor", nz, ub=load_factor_max(scenario), scale=1.0)
    expr = dict(expr, airspeed2=a2, load_factor=nz, tip_velocity=model.node_velocities(zeta)[:, -1])
    return ocp, expr


ALPHADOT_REF = math.radians(2.0)    # [rad/s] reference rates of the smoothness cost: a gentle pitch,
MUDOT_REF = math.radians(5.0)       # roll and reel acceleration [m/s²]
L1DDOT_REF = 0.5


def add_smoothness_cost(ocp, expr, weight):
    """+ weight ∫ ((α̇/α̇_ref)² + (μ̇/μ̇_ref)² + (l̈1/l̈1_ref)²) dt: eq. 29's smoothness on the scale of the leg's
    own cost (eq. 29's ½∫(l̈1² + α̇² + μ̇²) in SI units is ~1e-4 of it, too small to keep a leg priced in
    metres and seconds from exploiting the mesh with node-to-node swings)."""
    u = expr["u"]
    ocp.add_objective_integral(weight * ((u[2] / ALPHADOT_REF) ** 2 + (u[3] / MUDOT_REF) ** 2
                                         + (u[0] / L1DDOT_REF) ** 2), "smoothness")


def add_ride_cost(ocp, expr, weight):
    """+ weight ∫ (V̇² + (V γ̇)²) dt: the aircraft's acceleration along its path and normal to it in the
    vertical plane [m/s²] — what a phugoid (dives and zooms at near-constant α) is made of, and what eq. 29's
    ½∫(l̈1² + α̇² + μ̇²) does not see."""
    V = expr["zeta"][[i for i, v in enumerate(ocp.states) if v.name == "V"][0]]
    ocp.add_objective_integral(weight * (ocp.der["V"] ** 2 + (V * ocp.der["gamma"]) ** 2), "ride")


def param_values(ocp, scenario, eq, extra=None):
    """The parameter vector of ``tow_ocp`` by name: the target, η_ref (trim throttle), no tip offset, no
    elastic miss; 'wind' (if declared) the scenario's; a leg's own parameters from ``extra`` (name -> list)."""
    known = {"target": list(scenario.target.position_m), "eta_ref": [float(eq.u[1])],
             "tip_offset": [0.0, 0.0, 0.0], "w_miss": [0.0], "wind": list(scenario.wind.velocity_mps)}
    known.update(extra or {})
    out = []
    for name, sym in ocp.params:
        if name not in known or len(known[name]) != sym.numel():
            raise RuntimeError(f"deliver: no value for the tow OCP's parameter {name!r} ({sym.numel()})")
        out += known[name]
    return np.array(out, float)


def series(model, scenario, X, U):
    """Along states X (k × nx) and controls U (k × nu): dict of arrays airspeed [m/s], load_factor [-],
    bank_deg, alpha_deg, eta, tension_N (top link), stall_ratio (airspeed / the speed at which the same
    lift would need CL_max: √(CL_max/CL)), tip_speed [m/s], tip [k × 3]."""
    zs, us = ca.SX.sym("z", model.nx), ca.SX.sym("u", model.nu)
    a2, _ = _air(model, zs)
    nz = _load_factor(model, zs, us)
    f = ca.Function("env", [zs, us], [ca.sqrt(a2), nz, model.tensions(zs, us)[0],
                                      ca.norm_2(model.node_velocities(zs)[:, -1]), model.tip(zs)])
    k = X.shape[0]
    va, n, T, vt, tip = (np.array(a) for a in f.map(k)(X[:, :model.nx].T, U.T))
    ix, ac = model.index, scenario.aircraft
    alpha = X[:, ix["alpha"]]
    cl_max = ac.cl_alpha_per_rad * math.radians(ac.alpha_stall_deg)
    cl = ac.cl_alpha_per_rad * alpha
    ratio = np.where(cl > 1e-6, np.sqrt(cl_max / np.maximum(cl, 1e-6)), np.inf)
    return {"airspeed": va.ravel(), "load_factor": n.ravel(), "bank_deg": np.degrees(X[:, ix["mu"]]),
            "alpha_deg": np.degrees(alpha), "eta": U[:, 1], "tension_N": T.ravel(), "stall_ratio": ratio,
            "tip_speed": vt.ravel(), "tip": tip.T}
