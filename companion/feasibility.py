"""Can this scenario be flown at all?  Checks made before anything flies (``towcable plan``, ``trim``, ``fly``),
each failure one line with its cause and the number, e.g. ``target is 20.0 m below the terrain at
(-1000.0, 0.0)``.  Frame: paper frame, x North, y East, z up [m]; heights h(x, y) from the companion's own
terrain (the planner's SVD surface, clamped at the grid's edges).

Start (the scenario's initial state, ``check_start``):
  * ``start_outside_terrain``: the aircraft's (x, y) lies on the terrain grid;
  * ``start_below_clearance``: z0 − h(x0, y0) ≥ aircraft.clearance_m;
  * ``start_airspeed``: |v0 − w| within [speed_min, speed_max] (v0 from the initial speed, heading, γ);
  * ``no_trim``: the steady tow of eq. 31 exists at the initial state (companion.model.equilibrium);
  * ``cable_on_ground``: every cable node of that equilibrium (joints and tip) at least z_tol +
    planner.clearance_margin_m (what the planner keeps) above the terrain (within target.exemption_radius_m of the target, as eq. 38's relaxation: the tip its floor
    ``tip_floor_m``, a joint target.payload_clearance_m).
Target (``check_target``):
  * ``target_below_terrain``: z_T ≥ h(x_T, y_T);
  * ``target_below_floor``: z_T − h(x_T, y_T) ≥ the tip's floor, payload.radius_m +
    target.payload_clearance_m (planner/ocp.py ``tip_floor_m``): the payload's centre cannot be lower
    without the payload touching the ground;
  * ``target_out_of_reach``: some aircraft position holding its clearance (z ≥ h + clearance_m) lies within
    the longest cable L_max = winch.length_max_m + the lower links of the target — searched on a polar grid
    around it (``REACH_RINGS`` × ``REACH_RAYS``): the tip cannot be further from the aircraft than L_max;
  * ``target_too_far``: a lower bound on the time to bring the aircraft within reach of the target is
    ≤ planner.tf_max_s.  The bound: in the air's frame (where the target drifts at −w) the aircraft flies
    at most speed_max and turns on a radius of at least speed_min²/(g tan μ_max) (the tightest level turn
    the bank and speed limits allow); the tip is at most the cable's length from it, and the cable at
    time t at most L0 + winch.rate_max_mps·t (≤ L_max) long; the shortest such path to the circle of that
    radius around the target (``dubins.length_lower_bound``, the circle sampled every ``RAY_DEG``) must
    fit in speed_max·t (t searched in steps of ``TIME_STEP_S`` up to ``TIME_SEARCH_FACTOR`` × tf_max).

``check(scenario)`` returns every failure (a list of :class:`Infeasible`, empty when feasible) — what a
campaign calls to count infeasible draws apart; ``require_feasible(scenario)`` raises the first as a
:class:`towcable.errors.UserError` (exit 2) and returns what it built (model, terrain, equilibrium) for
the planner to reuse.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from towcable.constants import G0
from towcable.errors import UserError

from .planner.dubins import length_lower_bound
from .planner.ocp import tip_floor_m

REACH_RINGS = 40          # radii of the reach search, 0 .. L_max
REACH_RAYS = 72           # bearings of the reach search
RAY_DEG = 1.0             # sampling of the reach circle in the time bound [deg]
TIME_STEP_S = 0.25        # resolution of the time bound [s]
TIME_SEARCH_FACTOR = 10.0 # the time bound is searched up to this many times planner.tf_max_s


@dataclass(frozen=True)
class Infeasible:
    cause: str            # one of the names in the module docstring
    message: str          # one line, with the number
    value: float          # the number (its unit in the message)


@dataclass
class Context:
    """What the checks built, for the planner to reuse: model, terrain (h(x, y) and its grid), equilibrium."""
    model: object
    terrain: object
    eq: object = None


def _xy(p):
    return f"({p[0]:.1f}, {p[1]:.1f})"


def max_cable_m(s):
    """The longest cable the winch can pay out: winch.length_max_m plus the fixed lower links [m]."""
    return float(s.winch.length_max_m + sum(s.initial.link_lengths_m[1:]))


def check_start(s, ctx, eq=None, speed=None, altitude=None, heading=None):
    """Failures of the start (module docstring); ``eq``: an equilibrium already found (else one is trimmed
    at ``speed``/``altitude``/``heading``, default the scenario's).  Returns (failures, equilibrium)."""
    ini, ac = s.initial, s.aircraft
    x0, y0 = ini.position_m[0], ini.position_m[1]
    z0 = ini.position_m[2] if altitude is None else altitude
    g = ctx.terrain.grid
    xr, yr = (float(g.x_m[0]), float(g.x_m[-1])), (float(g.y_m[0]), float(g.y_m[-1]))
    out = []
    dx = max(xr[0] - x0, x0 - xr[1], 0.0)
    dy = max(yr[0] - y0, y0 - yr[1], 0.0)
    if dx > 0 or dy > 0:
        out.append(Infeasible("start_outside_terrain", f"start {_xy((x0, y0))} is {math.hypot(dx, dy):.1f} m outside "
                              f"the terrain grid x [{xr[0]:g}, {xr[1]:g}], y [{yr[0]:g}, {yr[1]:g}]", math.hypot(dx, dy)))
        return out, None
    h0 = float(ctx.terrain.height(x0, y0))
    short = h0 + ac.clearance_m - z0
    if short > 0:
        out.append(Infeasible("start_below_clearance", f"start altitude {z0:.1f} m is {short:.1f} m below the terrain "
                              f"plus the aircraft's clearance ({h0:.1f} + {ac.clearance_m:g} m) at {_xy((x0, y0))}",
                              short))
    out += _start_airspeed(s, speed)
    if eq is None:
        from .model.equilibrium import trim
        try:
            eq = trim(ctx.model, ini.speed_mps if speed is None else speed, z0,
                      ini.heading_deg if heading is None else heading, (x0, y0))
        except UserError as exc:
            out.append(Infeasible("no_trim", f"no steady tow at the start: {exc}", float("nan")))
            return out, None
    out += _cable_clear(s, ctx, eq)
    return out, eq


def _start_airspeed(s, speed=None):
    ini, ac = s.initial, s.aircraft
    V = ini.speed_mps if speed is None else speed
    chi, gam = math.radians(ini.heading_deg), math.radians(ini.flight_path_deg)
    v = V * np.array([math.cos(gam) * math.cos(chi), math.cos(gam) * math.sin(chi), math.sin(gam)])
    va = float(np.linalg.norm(v - np.asarray(s.wind.velocity_mps, float)))
    wind = float(np.linalg.norm(s.wind.velocity_mps))
    for lim, bad, word in ((ac.speed_min_mps, va < ac.speed_min_mps, "below the minimum"),
                           (ac.speed_max_mps, va > ac.speed_max_mps, "above the maximum")):
        if bad:
            return [Infeasible("start_airspeed", f"start airspeed {va:.1f} m/s (speed {V:g} m/s in a {wind:.1f} m/s "
                               f"wind) is {word} {lim:g} m/s of the aircraft", va)]
    return []


def _cable_clear(s, ctx, eq):
    """Cable nodes of the equilibrium (joints and tip) at least z_tol above the terrain (0 near the target)."""
    P = np.asarray(eq.nodes, float)               # 3 x (n+1), aircraft first
    n = P.shape[1] - 1
    tg = s.target
    worst = None
    for j in range(1, n + 1):
        h = float(ctx.terrain.height(P[0, j], P[1, j]))
        near = math.hypot(P[0, j] - tg.position_m[0], P[1, j] - tg.position_m[1]) <= tg.exemption_radius_m
        floor = tip_floor_m(s) if j == n else tg.payload_clearance_m
        need = max(floor, tg.terrain_tolerance_m + s.planner.clearance_margin_m) if not near else floor
        short = h + need - P[2, j]
        if short > 0 and (worst is None or short > worst[0]):
            worst = (short, j, h, need)
    if worst is None:
        return []
    short, j, h, need = worst
    what = "tip" if j == n else f"joint {j}"
    gap = P[2, j] - h
    where = "below the terrain" if gap < 0 else "above the terrain"
    return [Infeasible("cable_on_ground", f"cable {what} hangs {abs(gap):.1f} m {where} at the start, at "
                       f"{_xy(P[:, j])} (it must clear it by {need:g} m): climb, fly faster or reel in", short)]


def check_target(s, ctx):
    """Failures of the target (module docstring)."""
    tg = np.asarray(s.target.position_m, float)
    hT = float(ctx.terrain.height(tg[0], tg[1]))
    if s.target.mode == "deliver":          # the tip is held tip_height_m over the ground there
        tg[2] = hT + s.target.tip_height_m
    if tg[2] < hT:
        return [Infeasible("target_below_terrain", f"target is {hT - tg[2]:.1f} m below the terrain at {_xy(tg)}",
                           hT - tg[2])]
    floor = tip_floor_m(s)
    if tg[2] - hT < floor:
        return [Infeasible("target_below_floor", f"target is {tg[2] - hT:.2f} m above the terrain at {_xy(tg)}, lower "
                           f"than the payload's centre can pass ({floor:.2f} m: payload radius "
                           f"{s.payload.radius_m:.2f} m + target.payload_clearance_m)", floor - (tg[2] - hT))]
    out = []
    L = max_cable_m(s)
    excess = _reach_excess(s, ctx, tg, L)
    if excess > 0:
        out.append(Infeasible("target_out_of_reach", f"target {_xy(tg)} is out of the payload's reach: within "
                              f"{L:.0f} m of cable of it the aircraft, {s.aircraft.clearance_m:g} m above the terrain, "
                              f"stays at least {excess:.1f} m too high", excess))
    T = time_lower_bound(s, L)
    if T > s.planner.tf_max_s:
        txt = f"{T:.1f} s" if math.isfinite(T) else f"{TIME_SEARCH_FACTOR * s.planner.tf_max_s:g} s"
        out.append(Infeasible("target_too_far", f"target needs at least {txt} to reach at the aircraft's speeds "
                              f"(<= {s.aircraft.speed_max_mps:g} m/s, turns of radius >= {turn_radius_m(s):.0f} m, "
                              f"wind {np.linalg.norm(s.wind.velocity_mps):.1f} m/s), more than planner.tf_max_s = "
                              f"{s.planner.tf_max_s:g} s", T))
    return out


def _reach_excess(s, ctx, tg, L):
    """min over aircraft positions within L of the target of (h + clearance − z_T) − √(L² − d²) [m]."""
    r = np.linspace(0.0, L, REACH_RINGS + 1)
    b = np.linspace(0.0, 2 * math.pi, REACH_RAYS, endpoint=False)
    R, B = np.meshgrid(r, b)
    x, y = tg[0] + R * np.cos(B), tg[1] + R * np.sin(B)
    h = np.asarray(ctx.terrain.height(x, y), float)
    return float(np.min(h + s.aircraft.clearance_m - tg[2] - np.sqrt(np.maximum(L ** 2 - R ** 2, 0.0))))


def turn_radius_m(s):
    """Tightest level-turn radius the limits allow: speed_min² / (g tan μ_max) [m]."""
    ac = s.aircraft
    return ac.speed_min_mps ** 2 / (G0 * math.tan(math.radians(max(ac.mu_max_deg, 1e-3))))


def time_lower_bound(s, reach_m):
    """Lower bound [s] on the time to bring the aircraft within reach of the target (module docstring): the
    reach at time t is the cable paid out at full reel speed, min(L0 + winch.rate_max_mps t, ``reach_m``);
    inf beyond TIME_SEARCH_FACTOR × planner.tf_max_s."""
    ini, ac = s.initial, s.aircraft
    w = np.asarray(s.wind.velocity_mps[:2], float)
    chi = math.radians(ini.heading_deg)
    va = ini.speed_mps * np.array([math.cos(chi), math.sin(chi)]) - w
    chi_a = math.atan2(va[1], va[0])
    p0 = np.asarray(ini.position_m[:2], float)
    tg = np.asarray(s.target.position_m[:2], float)
    R = turn_radius_m(s)
    ang = np.radians(np.arange(0.0, 360.0, RAY_DEG))
    ring = np.column_stack([np.cos(ang), np.sin(ang)])
    L0 = ini.cable_length_m
    for t in np.arange(0.0, TIME_SEARCH_FACTOR * s.planner.tf_max_s + TIME_STEP_S, TIME_STEP_S):
        c = tg - w * t                                  # the target in the air's frame at time t
        reach = min(L0 + s.winch.rate_max_mps * t, reach_m)
        if np.hypot(*(c - p0)) <= reach:
            return float(t)
        if length_lower_bound(p0, chi_a, c + reach * ring, R).min() <= ac.speed_max_mps * t:
            return float(t)
    return float("inf")


def context(s, model=None, terrain=None):
    if model is None:
        from .model import build
        model = build(s)
    if terrain is None:
        from .planner.terrain_adapter import load_terrain
        terrain = load_terrain(s)
    return Context(model, terrain)


def check(s, model=None, terrain=None, eq=None):
    """Every failure of the start and the target of scenario ``s`` ([] when it is feasible)."""
    ctx = context(s, model, terrain)
    start, _ = check_start(s, ctx, eq)
    return start + check_target(s, ctx)


def require_feasible(s, model=None, terrain=None):
    """Raise the first failure as a UserError (one line); else a :class:`Context` with the equilibrium."""
    ctx = context(s, model, terrain)
    start, eq = check_start(s, ctx)
    fails = start + check_target(s, ctx)
    if fails:
        raise UserError(fails[0].message)
    ctx.eq = eq
    return ctx
