"""Whether a replan may replace the installed plan: it must predict no worse a miss, and break no limit.

Both plans are flown, on the model (companion/model/simulate.py, RK4 in ``wind``: the wind the replan was
planned in, ``PlanTable.raw.wind``, the companion's current estimate; with the tip force the replan was
planned with, ``PlanTable.raw.tip_force``, the cable filter's current estimate, 0 without: the model's
f_w, companion/model/tip_force.py), from the same state: the replan's predicted state at its t_eff (replanner.py), each with its own controls, to its
own end + ``TAIL_S``.  Along each propagation (time t [s sim], eq-28 state ζ, paper frame, z up):

  predicted miss  min over t of |model tip(ζ) − aim| [m], aim = the point the model tip is aimed at
                  now (the target less the tip bias: replanner.plan_input), the same for both plans
  limits          (of the replan only; the installed one flies anyway)
    airspeed      |v − w| within [aircraft.speed_min_mps, speed_max_mps] ± AIRSPEED_TOL_MPS; from a start
                  outside them, the funnel the planner allows (planner/airspeed_funnel.py ``allowance``:
                  back inside at planner.airspeed_recovery_mps2)
    load factor   n ≤ aircraft.load_factor_max + LOAD_TOL (planner/ocp.py ``load_factor``)
    terrain       the tip (model tip + tip offset) ≥ its floor (payload radius + payload_clearance_m)
                  everywhere, and ≥ target.terrain_tolerance_m outside the exemption radius; a joint
                  ≥ payload_clearance_m, and z_tol outside the radius; the aircraft ≥ aircraft.clearance_m;
                  each less TERRAIN_TOL_M (the companion's own SVD terrain)

A replan is accepted when its predicted miss ≤ the installed plan's + MISS_TOL_M and it breaks no
limit; else rejected with the reason "worse_miss" or "limit_<airspeed|load_factor|terrain_tip|
terrain_joint|terrain_aircraft>".  The tolerances are the propagation's own inaccuracy (the plan's
collocated bounds are kept with margins: planner.airspeed_margin_mps), not slack on the limits.
"""
from __future__ import annotations

import numpy as np

from ..model.simulate import steps_for
from ..model.tip_force import ForcedSimulator
from ..planner.air_envelope import quantities
from ..planner.airspeed_funnel import allowance
from ..planner.ocp import tip_floor_m

__all__ = ["ReplanJudge", "MISS_TOL_M"]

MISS_TOL_M = 0.05          # "no worse": predicted misses equal to this [m]
AIRSPEED_TOL_MPS = 0.5     # a propagated airspeed this far past a limit breaks it [m/s]
LOAD_TOL = 0.05            # load factor [-]
TERRAIN_TOL_M = 0.1        # terrain [m]
TAIL_S = 0.5               # propagated past the plan's end (the closest approach may follow it) [s]
DT_S = 0.05                # RK4 step [s]


class ReplanJudge:
    """``judge(z_eff, t_eff, new, old, aim, offset)`` for one model (``model``: companion.model.TowModel
    with ``f_w``), scenario and terrain (``height(x, y)``).  One instance per thread (own Functions)."""

    def __init__(self, model, scenario, terrain, wind=None):
        self.model, self.sc, self.terrain = model, scenario, terrain
        self.ix = model.index
        self.sim = ForcedSimulator(model)    # f_w, or f_F for a plan made with a tip force
        self.set_wind(scenario.wind.velocity_mps if wind is None else wind)
        self.force = np.zeros(3)             # the tip force the plans are flown with [N] (``judge``)
        self._q = quantities(model, scenario)

    def set_wind(self, wind):
        """The wind the plans are flown in [m/s, x N, y E, z up] (the estimate's, when it has one)."""
        self.wind = np.asarray(wind, float)

    def fly(self, z0, t0, plan):
        """(t, Z, U) of the model flown from (z0, t0) with ``plan``'s controls to its end + TAIL_S."""
        n, h = steps_for(max(plan.t_end + TAIL_S - t0, DT_S), DT_S)
        Z = self.sim.simulate(z0, lambda t: plan.eval(t)[1], h, n, t0, self.wind, self.force)
        t = t0 + h * np.arange(n + 1)
        U = np.array([plan.eval(tt)[1] for tt in t])
        return t, Z, U

    def miss(self, Z, aim):
        """Least |model tip − aim| along the states Z [m] (between samples: on the chord)."""
        tips = np.asarray(self.model.tip.map(len(Z))(np.asarray(Z).T)).T
        a, b = tips[:-1], tips[1:]
        d = b - a
        rel = np.asarray(aim, float) - a
        s = np.clip(np.einsum("ij,ij->i", rel, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0.0, 1.0)
        if len(tips) < 2:
            return float(np.linalg.norm(tips[0] - aim))
        return float(np.min(np.linalg.norm(a + s[:, None] * d - aim, axis=1)))

    def _quantities(self, t, Z, U):
        """[v_a, n, α, μ, ρ] × samples along (t, Z, U) in the judge's wind (air_envelope.quantities)."""
        return np.array(self._q.map(len(t))(np.asarray(Z).T, np.asarray(U).T, np.tile(self.wind[:, None], len(t))))

    def air(self, t, Z, U, Q=None):
        """{airspeed_min_mps, airspeed_max_mps, load_factor_max} along (t, Z, U) in the judge's wind
        (``Q``: its ``_quantities`` if already computed)."""
        Q = self._quantities(t, Z, U) if Q is None else Q
        return {"airspeed_min_mps": float(Q[0].min()), "airspeed_max_mps": float(Q[0].max()),
                "load_factor_max": float(Q[1].max())}

    def limits(self, t, Z, U, offset, Q=None):
        """The limits the propagation (t, Z, U) breaks: list of (kind, text) (``Q`` as for ``air``)."""
        ac = self.sc.aircraft
        Q = self._quantities(t, Z, U) if Q is None else Q
        va, nf = Q[0], Q[1]
        rate, tau = self.sc.planner.airspeed_recovery_mps2, np.asarray(t, float) - t[0]
        lo = ac.speed_min_mps - AIRSPEED_TOL_MPS - allowance(ac.speed_min_mps - va[0], tau, rate)
        hi = ac.speed_max_mps + AIRSPEED_TOL_MPS + allowance(va[0] - ac.speed_max_mps, tau, rate)
        out = []
        if np.any(va < lo) or np.any(va > hi):
            out.append(("limit_airspeed", f"airspeed {va.min():.1f}..{va.max():.1f} m/s"))
        if nf.max() > ac.load_factor_max + LOAD_TOL:
            out.append(("limit_load_factor", f"load factor {nf.max():.2f}"))
        out += self._terrain(t, Z, offset)
        return out

    def _terrain(self, t, Z, offset):
        ac, tg = self.sc.aircraft, self.sc.target
        n = self.model.n
        P = np.asarray(self.model.nodes.map(len(Z))(np.asarray(Z).T)).reshape(3, len(Z), n + 1).transpose(1, 0, 2)
        P[:, :, n] += np.asarray(offset, float)
        agl = P[:, 2, :] - self.terrain.height(P[:, 0, :], P[:, 1, :])
        far = np.hypot(P[:, 0, :] - tg.position_m[0], P[:, 1, :] - tg.position_m[1]) > tg.exemption_radius_m
        need = np.where(far, tg.terrain_tolerance_m, 0.0)
        need[:, n] = np.maximum(need[:, n], tip_floor_m(self.sc))
        need[:, 1:n] = np.maximum(need[:, 1:n], tg.payload_clearance_m)
        need[:, 0] = ac.clearance_m
        short = need - agl - TERRAIN_TOL_M
        out = []
        for kind, cols in (("limit_terrain_aircraft", [0]), ("limit_terrain_joint", list(range(1, n))),
                           ("limit_terrain_tip", [n])):
            if cols and short[:, cols].max() > 0:
                k = int(np.argmax(short[:, cols].max(axis=1)))
                out.append((kind, f"{kind[6:]} {agl[:, cols].min():.2f} m above the terrain (worst at "
                                  f"t = {t[k]:.2f} s)"))
        return out

    def judge(self, z_eff, t_eff, new, old, aim, offset):
        """{accepted, reason, miss_pred_new_m, miss_pred_old_m, limits, air} (module docstring; ``air``:
        the new plan's propagated airspeed range and greatest load factor, ``air``)."""
        w = getattr(new.raw, "wind", None)          # the wind the replan was made in: the current estimate
        if w is not None:
            self.set_wind(w)
        F = getattr(new.raw, "tip_force", None)     # and the tip force (None: a plan without one)
        self.force = np.zeros(3) if F is None else np.asarray(F, float)
        t, Z, U = self.fly(z_eff, t_eff, new)
        m_new = self.miss(Z, aim)
        _, Zo, _ = self.fly(z_eff, t_eff, old)
        m_old = self.miss(Zo, aim)
        Q = self._quantities(t, Z, U)
        broken = self.limits(t, Z, U, offset, Q)
        air = self.air(t, Z, U, Q)
        if broken:
            reason = broken[0][0]
        elif m_new > m_old + MISS_TOL_M:
            reason = "worse_miss"
        else:
            reason = "accepted"
        return {"accepted": reason == "accepted", "reason": reason, "miss_pred_new_m": m_new,
                "miss_pred_old_m": m_old, "limits": [txt for _, txt in broken], "air": air}
