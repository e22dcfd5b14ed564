"""The planner as the flight uses it: ``solve`` and ``predict`` on absolute sim time.

The planner's plans run on their own clock (0..T from their start, ``t_now`` = time since the warm
plan's start, tf bounds shrinking with the accumulated offset); here they are tabulated on absolute
sim time (companion/flight/plan_table.py), densely (``dt_table_s``) with the interpolation the
collocation implies (Hermite cubic states, quadratic controls: result.py).  ``predict`` integrates
the model with a plan's controls in the plan's wind (companion/model/simulate.py, f_w): the latency
prediction of a replan.  ``solve(..., wind=)`` plans in the given wind [m/s, paper frame] (the
companion's estimate; default: its scenario's), a parameter of the NLP (no rebuild); ``solve(...,
tip_force=)`` likewise with a constant force on the model's tip [N, paper frame] (the cable filter's
estimate, companion/cable_ekf.py; ocp.py ``tip_force``), and ``predict`` integrates the plan's model
with the force it was planned with (model/tip_force.py ``ForcedSimulator``; F = 0 is f_w).

Solver limits: the cold (first) solve is cut at the scenario's ``max_iter`` per solver call and at
``cold_wall_s`` of wall time (None: no wall limit, as the companion flies: under lockstep the sim waits,
in real time the first plan starts warm from the prepared plan);
an in-flight warm re-solve is cut at ``warm_max_iter`` iterations (an iteration count, not a wall time,
decides it, so a fast and a slow host fly the same replans) and, as a safety net, at ``warm_wall_s``; it
starts from an adaptive barrier at mu = 1e-3 (docs/flight.md).

In-flight mesh (``replan_nodes``, the [companion] ``replan_solver`` 'ipopt-coarse'): the replans are
solved on a coarser mesh than the first plan (benchmarks/replan_solvers.md: half the time per replan at
N = 20 against 40).  The first plan stays the planner's own N-interval cold solve (what ``towcable plan``
makes); it is re-solved on the coarse mesh from its own optimum (primal; converged, not timed against a
replan) and that coarse plan is the warm start of the first replan, carried as ``PlanTable.coarse``
(without it, the first replan starts from the N-interval plan's primal alone, with the cold solver).

Prepared first plan (``prepare``, real time and lockstep): before the flight, the cold solve from the state
the scenario's steady flight predicts at the first plan's nominal time, with no wall limit.  A first plan
solved in flight then starts warm from it (the warm solver's limits): a loaded host cannot make the
first plan time out.  Without one (its cold solve failed), the first plan is the cold solve itself.
"""
from __future__ import annotations

import math

import numpy as np

from ..flight.plan_table import PlanTable
from ..model.simulate import steps_for
from ..model.tip_force import ForcedSimulator
from .result import control_at, state_at
from .warm import shifted

__all__ = ["PlannerBackend", "clip_airspeed"]


def clip_airspeed(V, gamma, chi, wind, va_min, va_max):
    """The inertial speed V [m/s] along the path (gamma, chi [rad]) nearest to V whose airspeed
    |V e - w| lies in [va_min, va_max] (e the path's unit vector, w the wind [m/s, paper frame]).
    |V e - w|² = V² - 2 V (e·w) + |w|² is convex in V; V keeps its value when inside."""
    e = np.array([math.cos(gamma) * math.cos(chi), math.cos(gamma) * math.sin(chi), math.sin(gamma)])
    ew, w2 = float(e @ wind), float(wind @ wind)
    va = math.sqrt(max(V * V - 2 * V * ew + w2, 0.0))
    if va_min <= va <= va_max:
        return float(V)
    c = va_max if va > va_max else va_min
    disc = ew * ew - w2 + c * c
    if disc < 0:                 # no V along this path has that airspeed (a wind stronger than c)
        return float(max(ew, 0.0))
    return float(ew + math.sqrt(disc))        # the forward root (V > 0)


class PlannerBackend:
    """companion.planner.Planner behind the ``solve``/``predict`` interface of companion.flight.Flight;
    ``terrain`` is the planner's SVD terrain (companion/terrain.py), for the flight's safety checks."""

    def __init__(self, scenario, nodes=None, solver=None, dt_table_s=0.02, planner=None, cold_wall_s=6.0,
                 warm_wall_s=0.75, warm_max_iter=None, replan_nodes=None):
        if planner is None:
            from .planner import Planner
            cold = {} if cold_wall_s is None else {"max_wall_time": float(cold_wall_s)}
            planner = Planner(scenario, N=nodes, solver=solver, progress=None, ipopt_options=cold)
            self._warm_limits(planner, warm_wall_s, warm_max_iter)
            if replan_nodes is not None and planner.solver_name == "ipopt" and int(replan_nodes) != planner.N:
                self.coarse = Planner(scenario, N=int(replan_nodes), solver="ipopt", progress=None,
                                      model=planner.model, terrain=planner.terrain, eq=planner.eq)
                self._warm_limits(self.coarse, warm_wall_s, warm_max_iter)
        self.pl = planner
        ac = planner.scenario.aircraft
        # the envelope the first state is clipped into: the aircraft's, narrowed to the vehicle's limits
        # at connect (companion/vehicle_limits.py) together with the planner's bounds
        self.airspeed_limits_mps = (ac.speed_min_mps, ac.speed_max_mps)
        self.bank_max_deg = ac.mu_max_deg
        self.model = planner.model
        self.eq = planner.eq
        self.trim_eta = float(planner.eq.u[1])
        self.dt = float(dt_table_s)
        self.build_time_s = planner.build_time_s
        self.terrain = planner.terrain.svd
        self.sim = ForcedSimulator(self.model)   # used from the replan thread only
        self.prepared = None                   # PlanTable of ``prepare`` (real time), or None

    coarse = None                              # the in-flight mesh's Planner (module docstring), or None

    @staticmethod
    def _warm_limits(planner, warm_wall_s, warm_max_iter):
        """The in-flight limits on ``planner``'s warm solver, built now (not in flight)."""
        if planner.solver_name != "ipopt":
            return
        if warm_wall_s is not None:            # None: iteration limits alone
            planner.extra_opts["max_wall_time"] = float(warm_wall_s)
        planner.extra_opts.update(mu_init=1e-3, mu_strategy="adaptive")
        if warm_max_iter is not None:
            planner.extra_opts["max_iter"] = int(warm_max_iter)
        planner._solver("warm")

    @classmethod
    def for_flight(cls, scenario, settings, lockstep, nodes=None):
        """The backend ``towcable companion`` flies with (``settings``: towcable.params.Companion).
        Iteration limits decide the solves; in real time the warm solve also has a wall-time limit,
        80 % of the latency budget (a later result could not take effect anyway); under lockstep none
        (the sim waits: the first-plan hold, the replan gate up to ``gate_wall_s``): a limit of
        LS_GRACE - 1 s (9 s) cut the first plan's warm solve from the prepared plan on a host at load
        ~50 (it took 7.8 s at load ~30), whose cold fallback then took 43 iterations to the warm
        one's 26: another flight.  The cold solve has its iteration limits alone:
        under lockstep the sim waits for it (the first-plan hold, flight/schedule.py).  In real time
        and under lockstep alike the first plan starts warm from the plan ``prepare`` makes here,
        before the flight (one first-plan path: the same optimum in both).  The replans run on
        ``replan_nodes`` intervals with ``replan_solver`` 'ipopt-coarse'."""
        warm = None if lockstep else 0.8 * settings.latency_s
        coarse = settings.replan_nodes if settings.replan_solver == "ipopt-coarse" else None
        be = cls(scenario, nodes=nodes, cold_wall_s=None, warm_wall_s=warm, warm_max_iter=settings.warm_max_iter,
                 replan_nodes=coarse)
        be.prepare(settings)
        return be

    def tabulate(self, plan, t0):
        """The planner's ``plan`` as a PlanTable starting at sim time t0."""
        K = max(50, int(math.ceil(plan.T / self.dt)) + 1)
        tt = np.linspace(0.0, plan.T, K)
        Z = state_at(self.model, plan, tt)
        U = control_at(plan, tt)
        return PlanTable(t0 + tt, np.asarray(Z), np.asarray(U), bool(plan.success), float(plan.solve_time_s),
                         int(plan.iterations), str(plan.status), float(plan.cost), plan)

    def clip_to_envelope(self, zeta0, wind=None, airspeed=True):
        """The initial state moved just inside the planner's bounds.  The flown aircraft can overshoot
        them (e.g. past speed_max at the end of a dive); a fixed initial state outside a bound makes
        the NLP infeasible (every late replan would hit its iteration limit).  The speed limits are
        airspeeds (ocp.py, less planner.airspeed_margin_mps) in ``wind`` [m/s, x N, y E, z up; default
        the scenario's]: with ``airspeed``, V is moved along the flown path until |v - w| is inside them
        (``solve`` does not: its planners relax the band near the start instead, airspeed_funnel.py, so
        that a plan starts from the state the aircraft is in).  Airspeed and bank limits:
        ``airspeed_limits_mps``, ``bank_max_deg`` (the vehicle's where narrower)."""
        z = np.array(zeta0, float)
        ix, sc = self.model.index, self.pl.scenario
        ac, wi, mg = sc.aircraft, sc.winch, sc.planner.airspeed_margin_mps
        w = np.asarray(sc.wind.velocity_mps if wind is None else wind, float)
        va_lo, va_hi = self.airspeed_limits_mps
        if airspeed:
            z[ix["V"]] = clip_airspeed(z[ix["V"]], z[ix["gamma"]], z[ix["chi"]], w, va_lo + mg + 0.5,
                                       va_hi - mg - 0.5)
        d = math.radians
        for k, lo, hi, m in (("alpha", d(ac.alpha_min_deg), d(ac.alpha_max_deg), d(0.2)),
                             ("mu", -d(self.bank_max_deg), d(self.bank_max_deg), d(0.5)),
                             ("l1", wi.length_min_m, wi.length_max_m, 0.5),
                             ("l1dot", -wi.rate_max_mps, wi.rate_max_mps, 0.1)):
            z[ix[k]] = min(max(z[ix[k]], lo + m), hi - m)
        return z

    @property
    def relaxes_airspeed(self):
        """True when every planner of the backend relaxes its airspeed band near the start
        (airspeed_funnel.py) rather than needing the start clipped into it."""
        from .airspeed_funnel import airspeed_rows
        from .hermite_simpson import HermiteSimpson
        pls = [p for p in (self.pl, self.coarse) if p is not None]
        return all(isinstance(p.tr, HermiteSimpson) and airspeed_rows(p.tr)[0].size for p in pls)

    def solve(self, zeta0, t0, warm, t_end, target=None, tip_offset=None, terminal_weight=None, wind=None,
              tip_force=None):
        """A plan from zeta0 at sim time t0 (warm-started from the PlanTable ``warm`` if given), as a
        PlanTable.  ``t_end`` (the rendezvous to keep) is implied by the warm plan's shrinking horizon.
        Without ``warm``: the first plan (module docstring: cold, or warm from the prepared plan).
        ``tip_force`` [N, paper frame]: the force on the model's tip to plan with (None: none)."""
        vec = lambda v: None if v is None else [float(c) for c in v]   # noqa: E731
        kw = dict(target=vec(target), tip_offset=vec(tip_offset), terminal_weight=terminal_weight, wind=vec(wind),
                  tip_force=vec(tip_force))
        zeta0 = np.asarray(self.clip_to_envelope(zeta0, wind=wind, airspeed=not self.relaxes_airspeed), float)
        if warm is None and self.prepared is not None:
            plan = self.pl.solve(zeta0, warm=self.prepared.raw, t_now=float(t0 - self.prepared.t0), **kw)
            if not plan.success:
                plan = self.pl.solve(zeta0, **kw)
        elif warm is None or warm.raw is None:
            plan = self.pl.solve(zeta0, **kw)
        else:
            pl, raw = self.pl, warm.raw
            if self.coarse is not None:
                pl, raw = self.coarse, warm.coarse if warm.coarse is not None else raw
            plan = pl.solve(zeta0, warm=raw, t_now=float(t0 - warm.t0), **kw)
        table = self.tabulate(plan, t0)
        if warm is None and self.coarse is not None and plan.success:
            table.coarse = self._on_coarse_mesh(plan, zeta0)
        return table

    def _on_coarse_mesh(self, plan, zeta0):
        """``plan`` re-solved on the in-flight mesh from its own optimum (cold solver: converged)."""
        c, pl = self.coarse, self.coarse.scenario.planner
        T_lb = max(pl.tf_min_s - plan.t_offset, 0.5)
        T_b = (T_lb, max(pl.tf_max_s - plan.t_offset, T_lb + 0.5))
        out = c.run(zeta0, plan.params, T_b, shifted(c, plan, 0.0), t_offset=plan.t_offset,
                    theta_bound=plan.theta_bound_rad)
        return out if out.success else None

    def prepare(self, settings):
        """The prepared first plan (module docstring): from the scenario's steady flight at the first
        plan's nominal effect time ``start_s + first_latency_s``, aimed at the scenario's target."""
        from ..flight.replanner import straight_prediction
        t_eff = settings.start_s + settings.first_latency_s
        z = straight_prediction(self.eq.zeta, t_eff, self.model.index)
        plan = self.pl.solve(np.asarray(self.clip_to_envelope(z), float), terminal_weight=settings.terminal_weight)
        self.prepared = self.tabulate(plan, t_eff) if plan.success else None
        return self.prepared

    def predict(self, zeta, t_from, t_to, plan, dt=0.05):
        """zeta at t_to: RK4 (steps <= dt) of the model from (zeta, t_from) with the plan's controls,
        in the plan's wind."""
        n, h = steps_for(t_to - t_from, dt)
        return self.sim.simulate(zeta, lambda t: plan.eval(t)[1], h, n, t_from, self.plan_wind(plan),
                                 self.plan_tip_force(plan))[-1]

    def plan_tip_force(self, plan):
        """The tip force [N, paper frame] a PlanTable was planned with (0 if not recorded)."""
        F = getattr(plan.raw, "tip_force", None) if plan is not None else None
        return np.zeros(3) if F is None else np.asarray(F, float)

    def plan_wind(self, plan):
        """The wind [m/s, paper frame] a PlanTable was planned in (the scenario's if not recorded)."""
        w = getattr(plan.raw, "wind", None) if plan is not None else None
        return np.asarray(self.model.wind_default if w is None else w, float)
