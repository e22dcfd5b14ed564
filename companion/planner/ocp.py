"""The tip-guidance optimal control problem of Sgarioto, Williams & Trivailo (2006) §3, eqs (27)-(38),
declared once, independent of how it is transcribed (see ``hermite_simpson.py``, ``fatrop_hs.py``).

States ζ (eq. 28, n links):  θ_j, φ_j [rad], x, y, z [m] (aircraft, x North, y East, z up), l1 [m],
θ̇_j, φ̇_j [rad/s], V [m/s], γ, χ [rad], l̇1 [m/s], α, μ [rad].
Controls u (eq. 27): l̈1 [m/s²], η [-], α̇ [rad/s], μ̇ [rad/s].
Parameters (in this order in p): target (x_T, y_T, z_T) [m]; η_ref [-] (throttle of the regulariser, the trim throttle);
w_miss [1/m²]: weight of the elastic terminal miss (0: the hard eqs 34-36, the paper's; see below);
tip_offset (3) [m]: the measured output disturbance of the tip, true tip = model tip + tip_offset (0 for
an offline plan; in flight the estimator's tip bias, companion/estimator.py).  The caller aims the model's
tip at target − tip_offset; the tip's terrain clearance (eq. 38) is imposed on the *true* tip, so a model
tip that hangs lower than the real one may aim below the model's ground when the real tip is above it.
wind (3) [m/s]: the constant air velocity w (x N, y E, z up) the dynamics (the model's ``f_w``/``rhs_w``)
and the air-relative limits below are evaluated in: the scenario's by default, in flight an estimate;
changing it changes only a parameter value (no rebuild, the same compiled code).
tip_force (3) [N] (only with ``tip_force=True``, the planner's): a constant force F on the tip (x N, y E, z up),
the cable filter's estimate of what the model's tip does not feel (the payload's unknown drag;
companion/cable_ekf.py): eq. 22's F_n gains F, i.e. the generalised force (d r_tip / d q)^T F is added to
B of eq. 25 (0 for an offline plan: the paper's model).

Air-relative limits (the aircraft's limits are airspeeds, while V, γ, χ of eqs 7-9 are inertial: bounds on V
would allow airspeeds up to speed_max + |w| in a headwind and down to speed_min − |w| in a tailwind):

  * airspeed, every collocation point (except the fixed initial node):
    speed_min ≤ |v − w| ≤ speed_max, v = V (cos γ cos χ, cos γ sin χ, sin γ) (eqs 7-9);
    V itself keeps only the floor V ≥ V_FLOOR_MPS (eqs 14-15 inverted divide by V and V cos γ); a start
    outside the band relaxes it near the start, a funnel back in (airspeed_funnel.py, solve-time bounds);
  * load factor n = (L + T sin α)/(m0 g) ≤ aircraft.load_factor_max (the normal force of eqs 14-15 per
    unit weight, L and T of the model in the same wind);
  * bank |μ| ≤ mu_max and α ≤ α_stall − stall_margin as bounds, as before: with the linear lift curve the
    α bound keeps the airspeed ≥ √(α_stall/α_max) × the stall speed at the current load factor.
``speed_bounds='inertial'`` puts speed_min ≤ V ≤ speed_max back instead (the paper's calm-air reading).

Terrain clearance (eq. 38), for the tip, every cable joint and the aircraft:

    z_j − h(x_j, y_j) ≥ c_j(d_j)

with c = z_tol (target.terrain_tolerance_m) for the tip and joints, c = aircraft.clearance_m for the
aircraft, and d_j the horizontal distance of node j from the target.  Relaxation near the target (the
target sits z_T above ground, closer than z_tol): for the tip and the joints only,

    c_j(d) = c_0 + (z_tol − c_0) · S(min(d²/R², 1)),   S(s) = 3s² − 2s³,   R = target.exemption_radius_m

(z_tol raised by planner.clearance_margin_m: the flown tip follows the plan to within about half a
metre, and the verdict judges the limit itself), so the requirement is
the full z_tol outside R and falls smoothly (C¹ in x, y) to the floor c_0 at the
target: for the tip (the payload's centre) c_0 = the payload sphere's radius (payload.radius_m) +
target.payload_clearance_m, so that the payload itself never touches the ground; for a joint c_0 =
payload_clearance_m.  No decision is taken on the guess: the constraint is the same smooth function at
every collocation point.

Arrival from level (not in the paper): |tip vertical velocity at t_f| ≤ v_a = planner.tip_vz_final_max_mps
(the node velocities of eqs 2-3), and, as a path constraint, the tip's sink rate −ż_tip ≤ v_a wherever
the tip is within R_a = planner.approach_radius_m (horizontally) of the target, relaxed C²-smoothly
(``smootherstep`` of d²) to APPROACH_SINK_FAR_MPS between R_a and APPROACH_RAMP_END · R_a.  The tip's
collocation points cross this ramp as the horizon shrinks, so its curvature is what a warm re-solve meets:
it is C² (the Hessian continuous where the fmin/fmax clip switches, which 3s² − 2s³ is not).  Inside R_a
the bound is v_a exactly.
Without it the optimum swoops: the tip comes down at
10–14 m/s until half a second before t_f and flares at the target, so that a small error in timing or
in the cable's response is a height error at the target a metre up; arriving level, a timing error
costs height at v_a per second only.  (The sink is the inertial −ż; near a target the ground is taken
as level there.)

After the rendezvous (not in the paper): the tip does not stop at t_f.  A tip that arrives sinking at ż_tip < 0
goes on sinking while the aircraft starts its pull-out, and a target 1.5 m above the ground leaves it less than a
metre to its floor: the replan judge (flight/acceptance.py), which flies each plan 0.5 s past its end, rejected
converged replans for the tip under its floor 0.3 s after t_f (wind campaign draw 0: 4 in a row, 2.2–6.3 s before
the rendezvous), and the flown payload struck the ground 0.23 s after the closest approach.  At t_f:

    z_tip − h(x_tip, y_tip) − c(d) + τ ż_tip ≥ 0,   τ = planner.tip_lookahead_s

with c(d) the tip's requirement of eq. 38 below (the floor at the target) and the true tip (model tip + tip
offset): at the sink rate of t_f the tip would reach its floor no sooner than τ later (0: no row).  τ = 1 s
(the default), twice the judge's 0.5 s, leaves room for the tip's downward acceleration (the linear look-ahead does not see it).  A tip
rising at t_f is held only to its floor, as before.

Attitude and recovery (not in the paper; added because without them the paper scenario's optimum ends
diving at γ(t_f) = −37° at the 75 m/s speed limit, pitched −36..+32° on the way, and in-flight replans
ended at the γ bound of −60°, from which the aircraft could not pull out safely):

  * body pitch attitude, every collocation point (except the fixed initial node):

        sin θ_min ≤ sin θ_b = cos α sin γ + sin α cos γ cos μ ≤ sin θ_max

    the pitch of C_body<-NED = R2(α) R1(μ) R2(γ) R3(χ), no sideslip — the same relation as
    ``companion/setpoints.py`` (``euler_from_path``); imposed on sin θ_b (asin is monotonic, and has no
    derivative singularity there).  θ_min, θ_max = planner.pitch_min_deg, pitch_max_deg.  γ here is the
    inertial flight-path angle; the vehicle is commanded the air-relative one (equal without wind);
  * terminal flight-path angle γ(t_f) ≥ planner.gamma_final_min_deg;
  * terminal recovery height: the aircraft at t_f is high enough to pull out of γ(t_f) < 0 along a
    circular arc of radius R = V²/(g (n − 1)) (load factor n = planner.pullup_load_factor, held through
    the pull-out) and still keep its clearance:

        z(t_f) − h(x(t_f), y(t_f)) ≥ aircraft.clearance_m + V(t_f)² / (g (n − 1)) · (1 − cos γ(t_f))

    (one smooth formula for both signs of γ: for a climbing end it asks the same height for the
    push-over, conservative).  Paper scenario, defaults: active constraints are the pitch bounds and
    γ(t_f) = −20°; the recovery height has ~190 m of margin (it binds for n = 1.1).

Cost: J = ½∫(l̈1² + α̇² + μ̇²) dt (eq. 29) + w ∫(η − η_ref)² dt, the throttle regulariser (throttle is not
in eq. 29: a singular control), w = planner.throttle_weight.  Both parts are reported separately.

Elastic terminal condition (not in the paper; in-flight re-solves only): with w_miss > 0 the planner frees
the rows of eqs (34)-(36) and adds ½ w_miss |tip(t_f) − target|² to J.  Where the hard problem is feasible
the optimum moves by O(λ/w_miss) (λ its multipliers); where it is not — seconds before the rendezvous,
when the measured tip bias has moved the aim further than the tip can still go — the re-solve returns the
plan of least priced miss instead of failing, and the last seconds are not flown on an outdated plan.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..model.cable import G as G0              # standard gravity [m/s²], the model's
from ..model.tip_force import forced_zdot, tip_generalised_force
from .declare import OCP
from .airspeed_funnel import AIRSPEED_ROW
from .model_adapter import qdd_to_zdot

GAMMA_MAX_DEG = 60.0        # keeps cos γ of eq. (15) inverted away from 0 (in-flight replans ended on it
                            # before the pitch and terminal-recovery constraints)
V_FLOOR_MPS = 5.0           # the inertial speed's floor: eqs 14-15 inverted divide by V and V cos γ


def pitch_sine(gamma, alpha, mu):
    """sin θ_b of the body pitch attitude, no sideslip (companion/setpoints.py euler_from_path)."""
    return ca.cos(alpha) * ca.sin(gamma) + ca.sin(alpha) * ca.cos(gamma) * ca.cos(mu)


APPROACH_SINK_FAR_MPS = 40.0     # the sink rate the approach bound relaxes to beyond the ramp [m/s]
APPROACH_RAMP_END = 1.5         # the approach bound's ramp runs from R_a to this many R_a [-]


def smootherstep(s):
    """S2(s) = 6s⁵ − 15s⁴ + 10s³ on s in [0, 1]: 0 → 1 with S2' = S2'' = 0 at both ends, so that a ramp
    clipped by fmin/fmax to [0, 1] is C² (its Hessian continuous where the clip switches)."""
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s ** 2)


def recovery_height(V, gamma, clearance_m, n_pullup):
    """Height above terrain [m] the aircraft needs at t_f: clearance + V²/(g (n−1)) (1 − cos γ)."""
    return clearance_m + V ** 2 / (G0 * (n_pullup - 1.0)) * (1.0 - ca.cos(gamma))


def smooth_requirement(z_tol, d2, R, floor=0.0):
    """c(d) = c_0 + (z_tol − c_0) · S(min(d²/R², 1)) — the relaxed tip/joint clearance near the target,
    falling to the floor c_0 (never below it, nor below z_tol outside R)."""
    top = max(z_tol, floor)
    if R <= 0:
        return top
    s = ca.fmin(d2 / R ** 2, 1.0)
    return floor + (top - floor) * (3 * s ** 2 - 2 * s ** 3)


def tip_floor_m(scenario):
    """The least height of the tip (the payload's centre) above the terrain [m]: radius + clearance."""
    return scenario.payload.radius_m + scenario.target.payload_clearance_m


def tow_ocp(model, scenario, terrain, eq, implicit=True, tf_bounds=None, speed_bounds="air", air_limits=True,
            tip_force=False):
    """Declare eqs (27)-(38) for ``model`` (companion.model API, with the wind input ``f_w``/``rhs_w``),
    ``terrain`` (CasADi-callable h(x,y)) and the equilibrium ``eq`` (its ζ gives ranges for scaling; the
    initial state itself is given to the transcription at solve time).  ``speed_bounds``: 'air' (the
    aircraft's speed limits on the airspeed, module docstring) or 'inertial' (on V, as eq. 28's bounds read
    in the paper's calm air).  ``air_limits=False`` leaves out the airspeed and load-factor path constraints
    (for a caller that states its own, companion/deliver/envelope.py).  Returns the :class:`OCP` and a dict
    of named expressions.  ``tip_force``: declare the tip force parameter (module docstring)."""
    if speed_bounds not in ("air", "inertial"):
        raise ValueError(f"speed_bounds must be 'air' or 'inertial' (got {speed_bounds!r})")
    ocp = OCP()
    zeta, u = _variables(ocp, model, scenario, speed_bounds)
    target = ocp.parameter("target", 3)
    eta_ref = ocp.parameter("eta_ref", 1)
    tip_offset = ocp.parameter("tip_offset", 3)
    w_miss = ocp.parameter("w_miss", 1)
    wind = ocp.parameter("wind", 3)
    force = ocp.parameter("tip_force", 3) if tip_force else None
    _dynamics(ocp, model, eq, zeta, u, wind, implicit, force)

    # ---- eq. (29) + throttle regulariser -------------------------------------------------------------
    l1dd, eta, alphadot, mudot = (u[k] for k in range(4))
    ocp.add_objective_integral(0.5 * (l1dd ** 2 + alphadot ** 2 + mudot ** 2), "J29")
    ocp.add_objective_integral(scenario.planner.throttle_weight * (eta - eta_ref) ** 2, "throttle")

    # ---- eqs (34)-(36): tip on the target at t_f; eq. (37): l̇1(t_f) = 0 ----------------------------
    tip = model.tip(zeta)
    for k, ax in enumerate("xyz"):
        ocp.subject_to_final(f"tip_{ax}(tf)=target (eq {34 + k})", tip[k] - target[k], scale=1.0, unit="m")
    ocp.subject_to_final("l1dot(tf)=0 (eq 37)", zeta[model.index["l1dot"]], scale=1.0, unit="m/s")
    # elastic form of eqs (34)-(36) for in-flight re-solves (planner.solve(terminal_weight=w)): the
    # three rows above are freed and the miss is priced instead, ½ w |tip(t_f) − target|²
    ocp.add_objective_final(0.5 * w_miss * ca.sumsqr(tip - target), "terminal_miss")
    nodes = model.nodes(zeta)                       # 3 x (n+1), aircraft first
    _approach(ocp, model, scenario, zeta, nodes, target)
    _clearance(ocp, model, scenario, terrain, nodes, target, tip_offset)
    _after_rendezvous(ocp, model, scenario, terrain, zeta, nodes, target, tip_offset)
    if air_limits:
        _air_limits(ocp, model, scenario, zeta, u, wind, speed_bounds)
    _attitude_and_recovery(ocp, model, scenario, terrain, zeta, nodes)

    pl = scenario.planner
    tf_lo, tf_hi = tf_bounds or (pl.tf_min_s, pl.tf_max_s)
    ocp.free_time(tf_lo, tf_hi, 0.5 * (tf_lo + tf_hi))
    return ocp, {"zeta": zeta, "u": u, "tip": tip, "nodes": nodes}


def _variables(ocp, model, scenario, speed_bounds):
    """Eq. (28): the 4n+10 states, in the model's order, with bounds, scales and units; eq. (27): controls."""
    ac, wi = scenario.aircraft, scenario.winch
    n, idx = model.n, model.index
    deg = np.pi / 180
    L0 = float(sum(scenario.initial.link_lengths_m))
    V_lo, V_hi = (ac.speed_min_mps, ac.speed_max_mps) if speed_bounds == "inertial" else (V_FLOOR_MPS, np.inf)
    spec = {}
    for j in range(n):
        spec[idx["theta"][j]] = (f"theta{j + 1}", -np.inf, np.inf, 1.0, "rad")
        spec[idx["phi"][j]] = (f"phi{j + 1}", -np.inf, np.inf, 1.0, "rad")
        spec[idx["thetadot"][j]] = (f"theta{j + 1}dot", -np.inf, np.inf, 0.1, "rad/s")
        spec[idx["phidot"][j]] = (f"phi{j + 1}dot", -np.inf, np.inf, 0.1, "rad/s")
    spec[idx["x"]] = ("x", -np.inf, np.inf, 1000.0, "m")
    spec[idx["y"]] = ("y", -np.inf, np.inf, 1000.0, "m")
    spec[idx["z"]] = ("z", -np.inf, np.inf, 300.0, "m")
    spec[idx["l1"]] = ("l1", wi.length_min_m, wi.length_max_m, L0 / 2, "m")
    spec[idx["V"]] = ("V", V_lo, V_hi, 50.0, "m/s")
    spec[idx["gamma"]] = ("gamma", -GAMMA_MAX_DEG * deg, GAMMA_MAX_DEG * deg, 0.2, "rad")
    spec[idx["chi"]] = ("chi", -np.inf, np.inf, 1.0, "rad")
    spec[idx["l1dot"]] = ("l1dot", -wi.rate_max_mps, wi.rate_max_mps, 5.0, "m/s")
    spec[idx["alpha"]] = ("alpha", ac.alpha_min_deg * deg, ac.alpha_max_deg * deg, 0.1, "rad")
    spec[idx["mu"]] = ("mu", -ac.mu_max_deg * deg, ac.mu_max_deg * deg, 0.5, "rad")
    zeta = ca.vertcat(*[ocp.state(*spec[i]) for i in range(model.nx)])
    u = ca.vertcat(ocp.control("l1ddot", -wi.accel_max_mps2, wi.accel_max_mps2, 1.0, "m/s^2"),
                   ocp.control("eta", ac.eta_min, ac.eta_max, 0.5, "-"),
                   ocp.control("alphadot", scale=0.05, unit="rad/s"),
                   ocp.control("mudot", scale=0.1, unit="rad/s"))
    return zeta, u


def _dynamics(ocp, model, eq, zeta, u, wind, implicit, force=None):
    """Eq. (30) in the wind parameter (and the tip force, if given): implicit M q̈ = B with q̈ as
    algebraic variables, or explicit f."""
    if implicit:
        B = model.rhs_w(zeta, u, wind)
        if force is not None:
            B = B + tip_generalised_force(model, zeta, force)
        nq = 2 * model.n + 3
        g = qdd_to_zdot(model, eq.zeta, eq.u)
        M0 = np.array(model.mass_matrix(eq.zeta, eq.u))
        # q̈ scales: angles 0.05 rad/s², aircraft 3 m/s²; residual rows scaled by |M_ii|·scale
        ang_rows = _angle_rows(model, g, eq)
        sq = np.array([0.05 if r in ang_rows else 3.0 for r in range(nq)])
        qdd = ca.vertcat(*[ocp.algebraic(f"qdd{r}", scale=sq[r]) for r in range(nq)])
        # row scales rounded to powers of two: the same code (and compile cache entry) for nearby trims
        rs = 2.0 ** np.round(np.log2(np.abs(np.diag(M0)) * sq))
        ocp.add_alg(ca.mtimes(model.mass_matrix(zeta, u), qdd) - B, scale=rs)
        zdot = g(zeta, u, qdd)
    elif force is None:
        zdot = model.f_w(zeta, u, wind)
    else:
        zdot = forced_zdot(model, zeta, u, wind, force)
    for k, v in enumerate(ocp.states):
        ocp.set_der(v.sym, zdot[k])


def _clearance(ocp, model, scenario, terrain, nodes, target, tip_offset):
    """Eq. (38): terrain clearance of tip, joints and aircraft (module docstring)."""
    n, ac, tg = model.n, scenario.aircraft, scenario.target
    R = tg.exemption_radius_m
    margin = scenario.planner.clearance_margin_m        # planned above what is required: the flown tip lags
    for j in range(n + 1):
        r = nodes[:, j] + tip_offset if j == n else nodes[:, j]      # the tip: its true position
        clear = r[2] - terrain(r[0], r[1])
        if j == 0:
            ocp.subject_to_path("clearance_aircraft (eq 38)", clear, lb=ac.clearance_m, scale=10.0, unit="m")
        else:
            # distance to the target the model node is aimed at (= true tip to the true target)
            d2 = (nodes[0, j] - target[0]) ** 2 + (nodes[1, j] - target[1]) ** 2
            what = "tip" if j == n else f"joint{j}"
            floor = tip_floor_m(scenario) if j == n else tg.payload_clearance_m
            ocp.subject_to_path(f"clearance_{what} (eq 38)",
                                clear - smooth_requirement(tg.terrain_tolerance_m + margin, d2, R, floor),
                                lb=0.0, scale=10.0, unit="m")


def _after_rendezvous(ocp, model, scenario, terrain, zeta, nodes, target, tip_offset):
    """The tip, sinking at t_f, keeps its floor for τ = planner.tip_lookahead_s more (module docstring): at
    t_f clear − c(d) + τ ż_tip ≥ 0, clear and c(d) those of the tip's eq-38 row (``_clearance``); no row for τ = 0."""
    tau = scenario.planner.tip_lookahead_s
    if tau <= 0:
        return
    n, tg = model.n, scenario.target
    r = nodes[:, n] + tip_offset
    d2 = (nodes[0, n] - target[0]) ** 2 + (nodes[1, n] - target[1]) ** 2
    need = smooth_requirement(tg.terrain_tolerance_m + scenario.planner.clearance_margin_m, d2,
                              tg.exemption_radius_m, tip_floor_m(scenario))
    vz = model.node_velocities(zeta)[2, n]
    ocp.subject_to_final("tip_clear_after(tf)", r[2] - terrain(r[0], r[1]) - need + tau * vz, lb=0.0,
                         ub=np.inf, scale=1.0, unit="m")


def _approach(ocp, model, scenario, zeta, nodes, target):
    """Arrival from level (module docstring): the tip's vertical speed bounded at t_f, and its sink rate
    bounded wherever it is within planner.approach_radius_m of the target (relaxed C²-smoothly to
    APPROACH_SINK_FAR_MPS by APPROACH_RAMP_END times that radius)."""
    pl = scenario.planner
    v_tip = model.node_velocities(zeta)[:, model.n]
    vz_max = pl.tip_vz_final_max_mps
    ocp.subject_to_final("tip_vz(tf)", v_tip[2], lb=-vz_max, ub=vz_max, scale=1.0, unit="m/s")
    Ra = pl.approach_radius_m
    if Ra <= 0:
        return
    d2 = (nodes[0, model.n] - target[0]) ** 2 + (nodes[1, model.n] - target[1]) ** 2
    allowed = approach_sink_allowed(d2, Ra, vz_max)
    ocp.subject_to_path("tip_sink (approach)", v_tip[2] + allowed, lb=0.0, scale=1.0, unit="m/s")


def approach_sink_allowed(d2, Ra, vz_max):
    """The tip's allowed sink rate [m/s] at squared horizontal distance d2 [m²] from the target: vz_max
    inside Ra [m], rising C²-smoothly (``smootherstep`` of d²) to APPROACH_SINK_FAR_MPS at
    APPROACH_RAMP_END · Ra and beyond (module docstring)."""
    far2 = (APPROACH_RAMP_END * Ra) ** 2
    s = ca.fmin(ca.fmax((d2 - Ra ** 2) / (far2 - Ra ** 2), 0.0), 1.0)     # 0 inside Ra, 1 beyond the ramp's end
    return vz_max + (APPROACH_SINK_FAR_MPS - vz_max) * smootherstep(s)


def airspeed(V, gamma, chi, wind):
    """|v − w| [m/s]: the aircraft's speed through the air (v from eqs 7-9)."""
    v = ca.vertcat(V * ca.cos(gamma) * ca.cos(chi), V * ca.cos(gamma) * ca.sin(chi), V * ca.sin(gamma))
    return ca.norm_2(v - wind)


def load_factor(model, scenario, zeta, u, wind):
    """n = (L + T sin α)/(m0 g): the force normal to the flight path of eqs 14-15 per unit weight."""
    L, _, T = model.extra["lift_w"](zeta, u, wind)
    return (L + T * ca.sin(zeta[model.index["alpha"]])) / (scenario.aircraft.mass_kg * G0)


def _air_limits(ocp, model, scenario, zeta, u, wind, speed_bounds):
    """The aircraft's airspeed limits (in the wind parameter) and its load-factor limit, path constraints."""
    ac, idx = scenario.aircraft, model.index
    if speed_bounds == "air":
        va = airspeed(zeta[idx["V"]], zeta[idx["gamma"]], zeta[idx["chi"]], wind)
        m = scenario.planner.airspeed_margin_mps      # kept inside the limits: the flown airspeed lags the plan's
        ocp.subject_to_path(AIRSPEED_ROW, va, lb=ac.speed_min_mps + m, ub=ac.speed_max_mps - m,
                            scale=10.0, unit="m/s")
    ocp.subject_to_path("load_factor", load_factor(model, scenario, zeta, u, wind), ub=ac.load_factor_max,
                        scale=1.0, unit="g")


def _attitude_and_recovery(ocp, model, scenario, terrain, zeta, nodes):
    """Body pitch attitude (path), γ(t_f) and the terminal recovery height (not in the paper; docstring)."""
    idx, ac, pl = model.index, scenario.aircraft, scenario.planner
    deg = np.pi / 180
    ocp.subject_to_path("pitch_attitude", pitch_sine(zeta[idx["gamma"]], zeta[idx["alpha"]], zeta[idx["mu"]]),
                        lb=np.sin(pl.pitch_min_deg * deg), ub=np.sin(pl.pitch_max_deg * deg), scale=0.1, unit="-")
    ocp.subject_to_final("gamma(tf)>=gamma_final_min", zeta[idx["gamma"]], lb=pl.gamma_final_min_deg * deg,
                         ub=np.inf, scale=0.1, unit="rad")
    ac_f = nodes[:, 0]
    need = recovery_height(zeta[idx["V"]], zeta[idx["gamma"]], ac.clearance_m, pl.pullup_load_factor)
    ocp.subject_to_final("recovery_height(tf)", ac_f[2] - terrain(ac_f[0], ac_f[1]) - need, lb=0.0, ub=np.inf,
                         scale=10.0, unit="m")


def _angle_rows(model, g, eq):
    """Rows of q̈ that feed the angle-rate slots of ζ̇ (from the Jacobian of g w.r.t. q̈)."""
    nq = 2 * model.n + 3
    z = ca.SX.sym("z", model.nx)
    uu = ca.SX.sym("u", model.nu)
    q = ca.SX.sym("q", nq)
    Jf = ca.Function("J", [z, uu, q], [ca.jacobian(g(z, uu, q), q)])
    Jn = np.array(Jf(eq.zeta, eq.u, np.zeros(nq)))
    slots = list(model.index["thetadot"]) + list(model.index["phidot"])
    return {int(np.argmax(np.abs(Jn[s]))) for s in slots}
