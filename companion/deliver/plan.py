"""A delivery plan: entry, dwell (the periodic lap repeated), exit — planned on the companion's model.

    dp = DeliveryPlanner(scenario)          # model (n links: links_for_line), terrain, tow trim, the lap
    plan = dp.plan()                        # from the scenario's straight-tow equilibrium
    plan = dp.plan(zeta_measured)           # from any state (a closed-loop flight's re-plan of the entry)
    plan.state_at(t), plan.control_at(t)    # ζ(t) (eq. 28), u(t) (eq. 27) on the plan's clock [s]
    plan.segment_at(t)                      # 'entry' | 'dwell' | 'exit'

Timeline: [0, t_join] the entry (entry.py) ends on the lap (orbit.py) at its join phase φ; [t_join, t_exit]
the dwell, ``laps`` = ⌈target.dwell_s / T_lap⌉ whole laps from that phase, so the dwell ends at the same
phase; [t_exit, t_end] the exit (exit.py) from there.  The heading gains 2π d per lap (d = +1 right turn);
every other state repeats.  Frames: paper frame x North, y East, z up [m].

Terrain exemption: the lap's tip clearance uses the exemption radius around the target (the tip hangs
target.tip_height_m over it); the entry and exit keep the full target.terrain_tolerance_m for the tip
everywhere, unless the commanded tip height is below that tolerance (then the join itself needs it).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

import companion.model as cm
from ..model.equilibrium import trim
from ..planner.terrain_adapter import load_terrain
from .entry import EntryProblem, orbit_goal
from .envelope import load_factor_max
from .exit import ExitProblem
from .leg import Leg
from .orbit import OrbitProblem, commanded_tip_z
from .steady import SteadyOrbitSolver

__all__ = ["DeliveryPlanner", "DeliveryPlan", "links_for_line", "MAX_LINK_M"]

MAX_LINK_M = 300.0      # longest model link for the delivery (the model-vs-SITL orbit table, docs)
ENTRY_STEP_S = 1.25     # entry mesh: one interval per this many seconds of the guessed duration
FAR = 1.0e7             # an exemption centre no node can approach: the full clearance everywhere


def links_for_line(length_m):
    """Model links for a line of ``length_m``: at least 2, none longer than MAX_LINK_M."""
    return max(2, int(math.ceil(length_m / MAX_LINK_M - 1e-9)))


@dataclass
class DeliveryPlan:
    model: object
    scenario: object
    lap: Leg
    entry: Leg
    exit: Leg
    direction: int
    join_phase: float              # [laps] where the entry joins the lap, in [0, 1)
    laps: int
    chi_offset: float              # χ_entry(t_join) − χ_lap(φ T_lap) [rad] (a multiple of 2π)

    @property
    def t_join(self):
        return self.entry.T

    @property
    def t_exit(self):
        return self.entry.T + self.laps * self.lap.T

    @property
    def t_end(self):
        return self.t_exit + self.exit.T

    @property
    def success(self):
        return self.lap.success and self.entry.success and self.exit.success

    def segment_at(self, t):
        t = float(t)
        return "entry" if t < self.t_join else ("dwell" if t < self.t_exit else "exit")

    def _lap_time(self, tau):
        """(time within the lap, whole laps completed) of dwell time ``tau`` [s]."""
        s = self.join_phase * self.lap.T + np.asarray(tau, float)
        w = np.floor(s / self.lap.T)
        return s - w * self.lap.T, w

    def _dwell_state(self, tau):
        s, w = self._lap_time(tau)
        X = self.lap.states(self.model, s)
        X[:, self.model.index["chi"]] += 2 * math.pi * self.direction * w + self.chi_offset
        return X

    def _by_segment(self, t, width, entry, dwell, exit_):
        """Rows of width ``width`` at times t, each segment's from its function of the segment's own time."""
        t = np.atleast_1d(np.asarray(t, float))
        out = np.empty((t.size, width))
        e, x = t < self.t_join, t >= self.t_exit
        d = ~(e | x)
        for mask, fn, t0 in ((e, entry, 0.0), (d, dwell, self.t_join), (x, exit_, self.t_exit)):
            if mask.any():
                out[mask] = fn(t[mask] - t0)
        return out

    def state_at(self, t):
        """ζ(t) (len(t) × nx) on the plan's clock."""
        m = self.model
        return self._by_segment(t, m.nx, lambda s: self.entry.states(m, s), self._dwell_state,
                                lambda s: self.exit.states(m, s))

    def control_at(self, t):
        """u(t) (len(t) × nu) on the plan's clock."""
        return self._by_segment(t, self.model.nu, self.entry.controls,
                                lambda s: self.lap.controls(self._lap_time(s)[0]), self.exit.controls)

    def exit_start(self):
        """The state at t_exit (the lap at the join phase, heading continued): the exit's initial state."""
        return self._dwell_state(np.array([self.laps * self.lap.T]))[0]

    def collocation(self):
        """(t, X, U, segment) at every collocation point in time order: entry, each lap, exit."""
        te, Xe, Ue = self.entry.collocation()
        parts = [(te, Xe, Ue, "entry")]
        tl, Xl, Ul = (a[:-1] for a in self.lap.collocation())
        tau = (tl - self.join_phase * self.lap.T) % self.lap.T         # the lap's own points, from the join on
        order = np.argsort(tau)
        ichi = self.model.index["chi"]
        for k in range(self.laps):
            X = Xl[order].copy()
            wraps = np.floor((self.join_phase * self.lap.T + tau[order]) / self.lap.T) + k
            X[:, ichi] += 2 * math.pi * self.direction * wraps + self.chi_offset
            parts.append((self.t_join + k * self.lap.T + tau[order], X, Ul[order], "dwell"))
        tx, Xx, Ux = self.exit.collocation()
        parts.append((self.t_exit + tx, Xx, Ux, "exit"))
        return (np.concatenate([q[0] for q in parts]), np.vstack([q[1] for q in parts]),
                np.vstack([q[2] for q in parts]), np.concatenate([[q[3]] * len(q[0]) for q in parts]))


class DeliveryPlanner:
    """Builds the delivery's model, terrain, tow trim and NLPs once; ``plan`` solves from a state."""

    def __init__(self, scenario, n_links=None, lap_nodes=40, entry_nodes=None, exit_nodes=40, direction=1,
                 progress=None, lap_scenario=None):
        self.scenario = scenario
        self.lap_scenario = lap_scenario or scenario   # the lap's limits (e.g. line kept on the drum)
        L = scenario.initial.cable_length_m
        n = n_links or max(scenario.n_links, links_for_line(L))
        self.model = cm.build(scenario, n_links=None if n == scenario.n_links else n)
        self.terrain = load_terrain(scenario)
        ini = scenario.initial
        self.eq = trim(self.model, ini.speed_mps, ini.position_m[2], ini.heading_deg, ini.position_m[:2])
        self.direction = 1 if direction >= 0 else -1
        self.lap_nodes, self.entry_nodes, self.exit_nodes = int(lap_nodes), entry_nodes, int(exit_nodes)
        self.progress = progress
        self.z_cmd = commanded_tip_z(scenario, self.terrain)
        self.lap = None
        self._entry = {}
        self._exit = None

    # ---- the lap ---------------------------------------------------------------------------------
    def steady_guess(self):
        """The calm-air steady orbit of least tip speed within the limits, centred on the target."""
        sc = self.lap_scenario
        calm = dataclasses.replace(sc, wind=dataclasses.replace(sc.wind, velocity_mps=[0.0, 0.0, 0.0]))
        model = self.model if not any(sc.wind.velocity_mps) else cm.build(calm, n_links=self.model.n)
        return SteadyOrbitSolver(model).slowest(sc.winch.length_max_m, self.z_cmd, tuple(sc.target.position_m[:2]), self.direction,
                                                load_factor_max(sc))

    def solve_lap(self):
        """Solve (once) the periodic OCP of the lap; returns the lap Leg."""
        if self.lap is not None:
            return self.lap
        o = self.steady_guess()
        P = OrbitProblem(self.model, self.lap_scenario, self.terrain, self.eq, N=self.lap_nodes,
                         direction=self.direction, period_bounds=(0.5 * o.period_s, 2.0 * o.period_s),
                         progress=self.progress)
        w0 = P.guess(o.zeta, lambda t: np.tile(o.u, (np.size(t), 1)), o.period_s)
        self.lap = P.solve(w0, float(o.zeta(0.0)[0, self.model.index["chi"]]))
        self.steady = o
        return self.lap

    # ---- the legs ---------------------------------------------------------------------------------
    def _exemption(self):
        tg = self.scenario.target
        if tg.tip_height_m < tg.terrain_tolerance_m:
            return list(tg.position_m)
        return [FAR, FAR, 0.0]

    def entry_guess_T(self, zeta0):
        """The entry's duration guess [s]: twice the straight flight to the lap's circle plus three laps."""
        ix = self.model.index
        g = orbit_goal(self.model, self.lap, self.direction)
        d = math.hypot(zeta0[ix["x"]] - g.center_xy[0], zeta0[ix["y"]] - g.center_xy[1])
        return float(np.clip(2 * d / zeta0[ix["V"]] + 3 * self.lap.T, 60.0, 400.0))

    def _entry_problem(self, N, T_bounds):
        if N not in self._entry:
            self._entry[N] = EntryProblem(self.model, self.scenario, self.terrain, self.eq, self.lap,
                                          self.direction, N=N, T_bounds=T_bounds, progress=self.progress)
        E = self._entry[N]
        E.T_bounds = T_bounds
        return E

    def solve_entry(self, zeta0):
        """The entry from zeta0: guidance-law guess, solve; if the duration found leaves the mesh coarser than
        1.5 ENTRY_STEP_S, once more on a mesh of ENTRY_STEP_S from that solution (mesh refinement)."""
        T = self.entry_guess_T(zeta0)
        bounds = (0.5 * T, 2.0 * T)
        E = self._entry_problem(self.entry_nodes or int(math.ceil(T / ENTRY_STEP_S)), bounds)
        w0, k = E.guess(zeta0, T)
        leg = E.solve(zeta0, w0, k, exemption_xyz=self._exemption())
        if self.entry_nodes is None and leg.success and leg.T / leg.N > 1.5 * ENTRY_STEP_S:
            E2 = self._entry_problem(int(math.ceil(leg.T / ENTRY_STEP_S)), bounds)
            leg = E2.solve(zeta0, E2.guess_from(leg), k, exemption_xyz=self._exemption())
        return leg

    def solve_exit(self, zeta0):
        if self._exit is None:
            self._exit = ExitProblem(self.model, self.scenario, self.terrain, self.eq, N=self.exit_nodes,
                                     progress=self.progress)
        X = self._exit
        w0 = X.guess(zeta0, 0.4 * (X.T_bounds[0] + X.T_bounds[1]))
        return X.solve(zeta0, w0, exemption_xyz=self._exemption())

    def plan(self, zeta0=None):
        """A DeliveryPlan from state ``zeta0`` (default: the scenario's straight-tow equilibrium)."""
        zeta0 = np.asarray(self.eq.zeta if zeta0 is None else zeta0, float)
        lap = self.solve_lap()
        entry = self.solve_entry(zeta0)
        phi = entry.extra["join_phase"]
        ix = self.model.index
        chi_lap = float(lap.states(self.model, np.array([phi * lap.T]))[0, ix["chi"]])
        off = 2 * math.pi * round((entry.X[-1, ix["chi"]] - chi_lap) / (2 * math.pi))
        laps = max(1, int(math.ceil(self.scenario.target.dwell_s / lap.T - 1e-9)))
        dp = DeliveryPlan(self.model, self.scenario, lap, entry, None, self.direction, phi, laps, off)
        dp.exit = self.solve_exit(dp.exit_start())
        return dp
