"""The airspeed limit relaxed near the start, when the flown aircraft is outside it: a funnel back into the band.

The planned airspeed is bounded by [speed_min + m, speed_max − m] (ocp.py ``_air_limits``, m =
planner.airspeed_margin_mps) at every collocation point but the fixed initial node.  The flown aircraft
can be outside that band when a replan starts (it lags the plan inside the margin, or overshoots at the
end of a dive).  With the initial state fixed there, and the airspeed able to change only at a bounded
rate, the NLP is then infeasible near the start.  The state used to be moved into the band (V clipped,
``PlannerBackend.clip_to_envelope``): the plan then started from a state the aircraft was not in, by
up to several m/s — over a 20 s horizon tens of metres along the path — and the replan judge, which flies
each plan from the *true* predicted state (flight/acceptance.py), rejected such plans (limit_terrain_tip,
worse_miss) although they had converged.

Instead the initial state is kept and the band is relaxed at the points near the start: with the
initial airspeed v₀ = |v(0) − w| (eqs 7-9, the plan's wind w) below the lower bound b_lo by e₀ = b_lo − v₀ > 0,

    lower bound at time t:   b_lo − a(t),   a(t) = max(0, e₀ + FUNNEL_SLACK_MPS − r t)

(and likewise above b_hi), r = planner.airspeed_recovery_mps2: the plan must bring the airspeed back into
the band at that rate at least, and is held to the band itself from t = (e₀ + slack)/r on.  The bounds of
those rows of g are solve-time values (no rebuild); the point times t are the collocation points'
fractions of the horizon times the primal start's T.  The judge allows the same funnel
(``allowance``) on the limits themselves.
"""
from __future__ import annotations

import re

import numpy as np

__all__ = ["AIRSPEED_ROW", "FUNNEL_SLACK_MPS", "allowance", "airspeed_rows", "relax", "start_airspeed"]

AIRSPEED_ROW = "airspeed (eq 28 limits)"   # the row name ocp.py gives the airspeed path constraint
FUNNEL_SLACK_MPS = 0.5                      # the funnel starts this far outside v₀ [m/s]
_POINT = re.compile(r" k=(\d+)(\+1/2)?$")


def start_airspeed(zeta, index, wind):
    """|v − w| [m/s] of the eq-28 state ``zeta`` (``index``: the model's) in ``wind`` [m/s, x N, y E, z up];
    NaN when V, γ or χ is not given (a free initial state)."""
    z = np.asarray(zeta, float)
    V, gam, chi = z[index["V"]], z[index["gamma"]], z[index["chi"]]
    v = V * np.array([np.cos(gam) * np.cos(chi), np.cos(gam) * np.sin(chi), np.sin(gam)])
    return float(np.linalg.norm(v - np.asarray(wind, float)))


def allowance(excess0_mps, t_s, rate_mps2, slack_mps=FUNNEL_SLACK_MPS):
    """a(t) [m/s] of the module docstring: how far past a bound the airspeed may be at t [s] after the
    start, given the start's excess e₀ [m/s] (≤ 0: inside, then 0 throughout)."""
    e0 = np.asarray(excess0_mps, float)
    a = np.maximum(e0 + slack_mps - rate_mps2 * np.asarray(t_s, float), 0.0)
    return np.where(e0 > 0, a, 0.0)


def airspeed_rows(tr):
    """(rows, fractions): the indices of the airspeed rows of ``tr``'s g and each row's point time as a
    fraction of the horizon (k/N, (k + 1/2)/N); empty when there are none (speed_bounds='inertial', or a
    transcription without such row names).  Cached on ``tr``."""
    cached = getattr(tr, "_airspeed_rows", None)
    if cached is None:
        rows, frac = [], []
        for i, name in enumerate(getattr(tr, "g_names", ())):
            if name.startswith(AIRSPEED_ROW):
                m = _POINT.search(name)
                if m:
                    rows.append(i)
                    frac.append((int(m.group(1)) + (0.5 if m.group(2) else 0.0)) / tr.N)
        cached = (np.array(rows, int), np.array(frac, float))
        tr._airspeed_rows = cached
    return cached


def relax(tr, lbg, ubg, v0_mps, T_s, rate_mps2, scale):
    """(lbg, ubg) with the airspeed rows' bounds widened by the funnel for a start at airspeed v0 [m/s]
    (copies when anything changes; the given arrays when v0 is inside the band).  ``T_s``: the horizon [s]
    the point times are taken from; ``scale``: the rows' scale (g holds airspeed / scale)."""
    rows, frac = airspeed_rows(tr)
    if rows.size == 0:
        return lbg, ubg
    lo, hi = float(np.min(lbg[rows])) * scale, float(np.max(ubg[rows])) * scale
    below, above = lo - v0_mps, v0_mps - hi
    if below <= 0 and above <= 0:
        return lbg, ubg
    t = frac * float(T_s)
    lbg, ubg = lbg.copy(), ubg.copy()
    lbg[rows] = lbg[rows] - allowance(below, t, rate_mps2) / scale
    ubg[rows] = ubg[rows] + allowance(above, t, rate_mps2) / scale
    return lbg, ubg
