"""Flying the delivery (issue 16 item 1): the plan of plan.py on the flight's machinery (companion/flight).

``towcable companion SCENARIO --mode deliver`` (and ``towcable fly``) builds a ``DeliveryBackend`` in
place of the rendezvous planner and hands ``DeliveryVariant`` to ``companion.flight.Flight``:

  * the plan: ``DeliveryPlanner.plan`` from the state the first plan takes effect in (the supervisor's
    first plan, replanner.py ``first_plan``), tabulated on absolute sim time (``PlanTable``) — straight
    tow → spiral entry → the periodic lap repeated for the dwell → exit.  The flight's start is moved to
    ``DELIVER_START_S`` (GUIDED half a second before, the plan flown from 3 s after: ``first_latency_s``)
    so that a companion that connects late on a loaded host still starts at the time the plan was made
    for.  The lap is solved with
    ``LAP_RESERVE_M`` of line left on the drum so that the tip-height loop can pay out as well as reel
    in.  The plan for the nominal start (``start_s + first_latency_s`` of straight tow from the
    scenario's equilibrium) is solved before the vehicle is connected (``prepare``): a cold delivery
    plan takes tens of seconds, longer than the lockstep sim waits;  a start state more than
    ``PREPARED_TOLERANCE_M`` from that prediction is planned cold from the measured state instead.
  * flown on that plan without replanning (the replan thread does not run): ``FollowDelivery`` —
    FollowPlan's attitude setpoints (the planned α and μ about the flown path) with a cross-track
    feedback on the bank: μ = μ_plan + k_y e_y + k_χ Δχ, e_y [m] the planned path's point nearest the
    aircraft (within ±``NEAREST_WINDOW_S`` of the tick) off to the right of the flown course, Δχ the
    course error to it (a PD loop on the path's offset, ω_n ≈ 0.2 rad/s), and FollowPlan's height
    feedback on the path angle (``HEIGHT_GAIN``; bounded to ±``HEIGHT_GAMMA_MAX_DEG``, no pull-up with α
    within ``ALPHA_GUARD_DEG`` of the stall) — and ``DeliveryWinch``: the planned reel rate with the
    length feedback, and from one lap before the join to the end of the plan the tip-height loop
    (tip_height.py) with the plan's tip height as its reference, under the sink guard (tip_height.py
    ``SinkGuard``: on the tip height predicted ``SINK_LEAD_S`` ahead, no pay-out below the commanded
    height, a reel-in of ``FLOOR_GAIN`` per metre more than ``FLOOR_BELOW_M`` under it; what it takes
    goes into the loop's length offset).  Why each is there: docs/deliver.md.
  * the bank feedback's priority: no more bank than the plan's while the aircraft is low or near the
    stall (``BANK_GUARD_LOW_M``; FollowDelivery.bank), the height first;
  * the exit's airspeed: full throttle within ``EXIT_GUARD_RAMP_MPS`` of the airspeed band's bottom, no
    height-feedback pull-up there, the path pushed down below it (FollowDelivery.airspeed_guard);
  * bank: the plan is made with the aircraft's mu_max_deg less ``BANK_MARGIN_DEG`` (the lap banks on
    its limit and the vehicle's roll loop overshoots a setpoint by ~1°); the vehicle's own limit
    LIM_ROLL_DEG (which clips GUIDED setpoints; 45° by default) is set to the aircraft's mu_max_deg
    for the flight and restored when it ends.
  * the exit: the plan's exit leg, then the flight's ExitManoeuvre and LOITER as after a rendezvous.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..flight.laws import GUARD_GAMMA_MAX, FollowPlan
from ..flight.plan_table import PlanTable
from ..flight.replanner import straight_prediction
from ..link import CommandRefused
from ..vehicle_limits import RESTORE_TIMEOUT_S
from .plan import DeliveryPlanner
from .tip_height import SinkGuard, TipHeightGains, TipHeightLoop

__all__ = ["DeliveryBackend", "DeliveryWinch", "DeliveryVariant", "LAP_RESERVE_M", "DELIVER_START_S"]

LAP_RESERVE_M = 15.0          # line kept on the drum in the lap: the tip-height loop's pay-out authority [m]
DELIVER_START_S = 8.0         # sim time the delivery's first plan is launched at (start_s) [s]
PREPARED_TOLERANCE_M = 30.0   # the prepared plan is flown if the start is this close to its prediction [m]
BANK_MARGIN_DEG = 3.0         # the plan banks at most mu_max_deg - this [deg]
FLOOR_BELOW_M = 2.0           # the tip lower than this under its commanded height ...
FLOOR_GAIN = 1.0              # ... is reeled in at this rate per metre [1/s]
SINK_LEAD_S = 2.0             # the floor and the no-pay-out guard act on the tip height predicted this far
                              # ahead from its sink rate [s] (tip_height.py SinkGuard)
DT_TABLE_S = 0.05
NEAREST_WINDOW_S = 5.0        # the planned path's nearest point is looked for this far either side [s]
K_CROSS = 0.004               # bank per metre of path offset [rad/m] (ω_n² / g, ω_n = 0.2 rad/s)
K_COURSE = 1.2                # bank per radian of course error [-] (2 ζ ω_n V / g, ζ = 0.7, V = 42 m/s)
CROSS_BANK_MAX_DEG = 10.0     # the feedback's share of the bank, at most [deg]
HEIGHT_GAIN = 0.5             # planned-minus-flown aircraft height on the path angle asked [1/s] (FollowPlan's
                              # height_gain, for the delivery when the [companion] section leaves it at 0;
                              # FollowPlan blends it in by path_gain (0.5): 0.25 /s on the flown path)
HEIGHT_GAMMA_MAX_DEG = 3.0    # the height feedback's share of the path angle asked, at most [deg] ...
ALPHA_GUARD_DEG = 2.0         # ... and no pull-up from it while the estimated α is within this of the stall
BANK_GUARD_LOW_M = 3.0        # the cross-track feedback adds no bank while the aircraft is this far under its
                              # planned height (or α near the stall: ALPHA_GUARD_DEG) [m] (FollowDelivery.bank)
EXIT_GUARD_RAMP_MPS = 4.0     # in the exit: the throttle eased to full over this above the airspeed band's
                              # bottom (speed_min + planner.airspeed_margin_mps), no height-feedback pull-up
                              # within it, and the path pushed down below it (FollowDelivery.airspeed_guard)


def planning_scenario(scenario, margin_deg=BANK_MARGIN_DEG):
    """The scenario the delivery is planned with: the bank limit less ``margin_deg``."""
    ac = scenario.aircraft
    return dataclasses.replace(scenario, aircraft=dataclasses.replace(ac, mu_max_deg=ac.mu_max_deg - margin_deg))


def lap_scenario(scenario, reserve_m=LAP_RESERVE_M):
    """The scenario the lap is planned with: the upper link's longest length less ``reserve_m``."""
    wi = scenario.winch
    top = max(wi.length_min_m + 1.0, wi.length_max_m - reserve_m)
    return dataclasses.replace(scenario, winch=dataclasses.replace(wi, length_max_m=top))


class DeliveryBackend:
    """The delivery planner behind the flight's ``solve`` / ``predict`` interface (supervisor.py)."""

    def __init__(self, scenario, lap_nodes=40, progress=None):
        self.scenario = scenario
        plan_sc = planning_scenario(scenario)
        self.dp = DeliveryPlanner(plan_sc, lap_nodes=lap_nodes, progress=progress, lap_scenario=lap_scenario(plan_sc))
        self.model = self.dp.model
        self.eq = self.dp.eq
        self.trim_eta = float(self.eq.u[1])
        self.terrain = self.dp.terrain.svd if hasattr(self.dp.terrain, "svd") else self.dp.terrain
        self.z_cmd = self.dp.z_cmd
        self._prepared = None          # (t_eff, zeta0, DeliveryPlan)
        self.last = None               # the DeliveryPlan flown
        self.log = []

    def prepare(self, t_eff):
        """Solve the plan for the nominal start: steady tow from the equilibrium until t_eff [s sim]."""
        z0 = straight_prediction(np.asarray(self.eq.zeta, float), float(t_eff), self.model.index)
        w0 = time.monotonic()
        plan = self.dp.plan(z0)
        self._prepared = (float(t_eff), z0, plan)
        self.log.append({"prepared_for_t_s": float(t_eff), "wall_s": time.monotonic() - w0,
                         "success": bool(plan.success)})
        return plan

    def _prepared_for(self, zeta0, t0):
        if self._prepared is None:
            return None
        t_p, z_p, plan = self._prepared
        ix = self.model.index
        d = math.dist([zeta0[ix[k]] for k in ("x", "y", "z")], [z_p[ix[k]] for k in ("x", "y", "z")])
        self.log.append({"start_t_s": float(t0), "start_offset_m": d, "prepared_t_s": t_p})
        return plan if abs(t0 - t_p) < 1e-6 and d <= PREPARED_TOLERANCE_M else None

    def solve(self, zeta0, t0, warm=None, t_end=None, target=None, tip_offset=None, terminal_weight=None,
              wind=None):
        """The delivery plan from ``zeta0`` at sim time t0 as a PlanTable (the prepared one if it fits).
        ``wind`` (the flight's estimate) is not used: the delivery is planned in the companion scenario's
        wind, before the flight (an open item of issue 16: the orbit is not replanned in flight)."""
        zeta0 = np.asarray(zeta0, float)
        w0 = time.monotonic()
        plan = self._prepared_for(zeta0, t0)
        used = plan is not None
        if plan is None:
            plan = self.dp.plan(zeta0)
        self.last = plan
        table = self.tabulate(plan, t0)
        table.solve_wall_s = 0.0 if used else time.monotonic() - w0
        table.status = ("prepared" if used else "cold") + ("" if plan.success else ": a leg failed")
        return table

    def tabulate(self, plan, t0):
        K = int(math.ceil(plan.t_end / DT_TABLE_S)) + 1
        tt = np.linspace(0.0, plan.t_end, K)
        return PlanTable(t0 + tt, plan.state_at(tt), plan.control_at(tt), bool(plan.success), 0.0, -1,
                         "", float("nan"), plan, list(self.scenario.target.position_m))

    def predict(self, zeta, t_from, t_to, plan, dt=0.05):
        """Straight flight (the flight's interface; the delivery is not replanned, so nothing calls it)."""
        return straight_prediction(zeta, t_to - t_from, self.model.index)


class DeliveryWinch:
    """The reel rate [m/s] while the delivery flies: the plan's rate + ``winch_gain`` × (planned −
    measured l1) in the entry; from one lap before the join to the end of the plan the tip-height loop
    (tip_height.py) on the plan's tip height (never below the commanded one) and the floor (module
    docstring)."""

    def __init__(self, airframe, settings, schedule, backend, scenario, gains=None):
        self.af, self.cfg, self.schedule, self.be = airframe, settings, schedule, backend
        wi = scenario.winch
        mass = scenario.payload.mass_kg + scenario.cable.mass_per_length_kgpm * scenario.initial.cable_length_m
        self.loop = TipHeightLoop(gains or TipHeightGains(), wi.rate_max_mps, wi.accel_max_mps2,
                                  (wi.length_min_m, wi.length_max_m), mass)
        self.guard = SinkGuard(SINK_LEAD_S, below_m=FLOOR_BELOW_M, gain=FLOOR_GAIN)
        self._ff = None               # (plan, d/dt of its aircraft-minus-tip height [m/s] along plan.t)

    def holds_height(self, t, plan):
        """True from one lap before the join (the tip comes down in that lap) to the end of the plan."""
        dp = plan.raw
        if dp is None:
            return False
        return dp.t_join - dp.lap.T <= t - plan.t0

    def dwell_feedforward(self, t, plan, dzdl):
        """In the dwell: (ż_aircraft − ż_tip) of the plan / dzdl [m/s] — the pay-out that keeps the tip where
        the plan has it when the line hangs from the aircraft as a whole (the truth tip follows the
        aircraft's height; the model's lap holds its tip level through the aircraft's height swing by the
        line's geometry alone).  0 outside the dwell and in a level lap."""
        dp = plan.raw
        if dp is None or not dp.t_join <= t - plan.t0 < dp.t_exit:
            return 0.0
        if self._ff is None or self._ff[0] is not plan:
            tips = plan.tips(self.af.ix, list(self.be.model.lower_lengths))
            self._ff = (plan, np.gradient(plan.Z[:, self.af.ix["z"]] - tips[2], plan.t))
        return float(np.interp(t, plan.t, self._ff[1])) / max(0.3, dzdl)

    def planned_tip_z(self, t, plan, est):
        """The plan's model tip height at t [m]."""
        tips = plan.tips(self.af.ix, list(self.be.model.lower_lengths))
        return float(np.interp(t, plan.t, tips[2]))

    def rate(self, t, plan, est):
        ix, cfg = self.af.ix, self.cfg
        zl, _ = plan.eval(t)
        rate = zl[ix["l1dot"]]
        if est is None:
            return self.af.clip_rate(rate)
        l_meas = est.zeta[ix["l1"]]
        if not self.holds_height(t, plan):
            return self.af.clip_rate(rate + cfg.winch_gain * (zl[ix["l1"]] - l_meas))
        dzdl = math.cos(zl[ix["theta"][0]]) * math.cos(zl[ix["phi"][0]])
        z_ref = max(self.be.z_cmd, self.planned_tip_z(t, plan, est))
        ff = self.dwell_feedforward(t, plan, dzdl)
        rate += ff
        self.loop.absorb(ff)          # the length the feed-forward pays out is the loop's reference too
        z_tip = float(est.tip[2])
        z_pred = self.guard.update(t, z_tip)
        hold = self.guard.holds(z_pred, self.be.z_cmd)
        out = self.loop.rate(t, z_tip, z_ref, est.tension_N, l_meas, zl[ix["l1"]], rate, dzdl, hold=hold)
        guarded = self.guard.apply(out, rate, z_pred, self.be.z_cmd, dzdl)
        self.loop.absorb(min(0.0, guarded - out))
        return self.af.clip_rate(guarded)


class FollowDelivery(FollowPlan):
    """FollowPlan with the cross-track feedback on the bank and its height feedback on the path angle
    (``HEIGHT_GAIN`` unless the flight's settings give one; module docstring)."""
    name = "deliver"
    _exit = False            # the active plan is in its exit leg at the tick being computed (``update``)

    def __init__(self, airframe, settings, schedule, winch, mu_max_deg, alpha_stall_deg):
        if settings.height_gain <= 0.0:
            settings = dataclasses.replace(settings, height_gain=HEIGHT_GAIN)
        super().__init__(airframe, settings, schedule, winch)
        self.mu_max = math.radians(mu_max_deg - BANK_MARGIN_DEG / 2)
        self.alpha_guard = math.radians(alpha_stall_deg - ALPHA_GUARD_DEG)

    def path_error(self, t, plan, zf):
        """(e_y, Δχ): the nearest planned point's offset to the right of the flown course [m] and the
        course error to its course [rad]."""
        ix = self.af.ix
        lo, hi = np.searchsorted(plan.t, [t - NEAREST_WINDOW_S, t + NEAREST_WINDOW_S])
        Z = plan.Z[lo:max(hi, lo + 1)]
        dx, dy = Z[:, ix["x"]] - zf[ix["x"]], Z[:, ix["y"]] - zf[ix["y"]]
        k = int(np.argmin(dx ** 2 + dy ** 2))
        chi = zf[ix["chi"]]
        e_y = -math.sin(chi) * dx[k] + math.cos(chi) * dy[k]
        dchi = (Z[k, ix["chi"]] - chi + math.pi) % (2 * math.pi) - math.pi
        return e_y, dchi

    def update(self, t, est):
        self._exit = self._in_exit(t)
        return super().update(t, est)

    def _in_exit(self, t):
        plan = self.schedule.active(t)
        dp = getattr(plan, "raw", None)
        return dp is not None and hasattr(dp, "segment_at") and dp.segment_at(t - plan.t0) == "exit"

    def _slow(self, est):
        """The estimated airspeed's shortfall below the band's bottom + EXIT_GUARD_RAMP_MPS [m/s] (≥ 0)."""
        zf, ix = est.zeta, self.af.ix
        va = self.af.airspeed(zf[ix["V"]], zf[ix["gamma"]], zf[ix["chi"]], self.af.wind_of(est))
        return max(0.0, self.af.airspeed_band_mps[0] + EXIT_GUARD_RAMP_MPS - va), va

    def climb(self, dgamma, est):
        """The height feedback's path angle [rad], within ±HEIGHT_GAMMA_MAX_DEG and without pull-up while the
        estimated α is within ALPHA_GUARD_DEG of the stall (in the 5 m/s wind lap an unbounded pull-up of
        7° at 62° of bank stalled the aircraft; the calm laps fly α up to 12-13°, on their limit), nor in
        the exit while the airspeed is within EXIT_GUARD_RAMP_MPS of the band's bottom (the wind lap's
        aircraft left the dwell 14 m under its plan, and the height feedback's pull-up there took the
        airspeed to 33.8 m/s)."""
        lim = math.radians(HEIGHT_GAMMA_MAX_DEG)
        dgamma = max(-lim, min(lim, dgamma))
        if est is not None and est.zeta[self.af.ix["alpha"]] > self.alpha_guard:
            dgamma = min(dgamma, 0.0)
        if est is not None and self._exit and self._slow(est)[0] > 0.0:
            dgamma = min(dgamma, 0.0)
        return dgamma

    def airspeed_guard(self, t, plan, z_lead, gamma, eta, est):
        """In the dwell and entry: the plan's path angle and throttle, unchanged (FollowPlan's airspeed guard
        is not flown there: the laps ride the band's bottom, 38–45 m/s planned, where it would ask full
        throttle and a sink; the delivery keeps its own stall guard in ``climb``).  In the exit: the
        throttle eased to full over EXIT_GUARD_RAMP_MPS above the band's bottom (Airframe.throttle_in_band)
        and, below the bottom, the path pushed down by airspeed_guard_gain_deg_per_mps per m/s (at most
        GUARD_GAMMA_MAX): the exit's climb is what cost the wind flight its airspeed."""
        if est is None or not self._exit:
            return gamma, eta
        _, va = self._slow(est)
        eta = self.af.throttle_in_band(eta, va, EXIT_GUARD_RAMP_MPS)
        short = max(0.0, self.af.airspeed_band_mps[0] - va)
        dgamma = math.radians(self.cfg.airspeed_guard_gain_deg_per_mps) * short
        return gamma - min(GUARD_GAMMA_MAX, dgamma), eta

    def bank(self, t, plan, est, mu_plan):
        """μ_plan + k_y e_y + k_χ Δχ (the feedback's share ≤ CROSS_BANK_MAX_DEG), within ±(mu_max − half
        the bank margin) [rad]; the feedback's share that would bank steeper than the plan is dropped while
        the aircraft is short of lift (``_short_of_lift``: more than BANK_GUARD_LOW_M under its planned
        height, or α within ALPHA_GUARD_DEG of the stall).  Why: in the 5 m/s wind lap's slow upwind turn,
        on its bank limit right after the join, the feedback banked up to 4° beyond the plan (less of the
        lift vertical) while the aircraft sank 13 m at α 14° (the height feedback blocked by its stall
        guard), and the payload struck the ground once a lap.  Measured with the guard (docs/deliver.md,
        branch d16): no strike, the tip 3.4–14.1 m over the ground instead of 0.4–18.5 m — though the
        aircraft still sinks about as far (1142–1156 m against 1139–1156 m); why the tip swings less is
        not isolated."""
        if est is None:
            return mu_plan
        e_y, dchi = self.path_error(t, plan, est.zeta)
        lim = math.radians(CROSS_BANK_MAX_DEG)
        dmu = max(-lim, min(lim, K_CROSS * e_y + K_COURSE * dchi))
        if self._short_of_lift(t, plan, est) and dmu * mu_plan > 0.0:
            dmu = 0.0                         # no more bank than the plan's while low or near the stall
        return max(-self.mu_max, min(self.mu_max, mu_plan + dmu))

    def _short_of_lift(self, t, plan, est):
        """True while the aircraft is more than BANK_GUARD_LOW_M under its planned height or its estimated α
        within ALPHA_GUARD_DEG of the stall."""
        ix = self.af.ix
        zp, _ = plan.eval(t)
        return (zp[ix["z"]] - est.zeta[ix["z"]] > BANK_GUARD_LOW_M
                or est.zeta[ix["alpha"]] > self.alpha_guard)


class DeliveryVariant:
    """What ``Flight`` does differently for a delivery (supervisor.py's ``variant`` hooks)."""
    open_loop = True

    def __init__(self, backend):
        self.be = backend
        self._roll = None            # (old, new) LIM_ROLL_DEG
        self._law = None

    def winch(self, flight):
        return DeliveryWinch(flight.af, flight.cfg, flight.schedule, self.be, flight.s)

    def law(self, flight, winch):
        ac = flight.s.aircraft
        self._law = FollowDelivery(flight.af, flight.cfg, flight.schedule, winch, ac.mu_max_deg, ac.alpha_stall_deg)
        return self._law

    def setup(self, flight, plan):
        """The plan's timeline into the record; LIM_ROLL_DEG for the flight (module docstring)."""
        link, rec = flight.link, flight.rec
        dp = plan.raw
        rec.delivery = {"t_start_s": plan.t0, "t_join_s": plan.t0 + dp.t_join, "t_exit_s": plan.t0 + dp.t_exit,
                        "t_end_s": plan.t0 + dp.t_end, "laps": dp.laps, "lap_s": dp.lap.T,
                        "tip_z_cmd_m": self.be.z_cmd, "plan_success": bool(dp.success), "plan_source": plan.status,
                        "lap_reserve_m": LAP_RESERVE_M, "bank_margin_deg": BANK_MARGIN_DEG,
                        "open_loop": True, "planner_log": self.be.log}
        want = min(89.0, flight.s.aircraft.mu_max_deg)
        old = link.param_get("LIM_ROLL_DEG", timeout_s=0.3, retries=1)
        if old is None or abs(old - want) < 1e-3:
            return
        try:
            link.param_set("LIM_ROLL_DEG", want)
            self._roll = (old, want)
            rec.vehicle_params["LIM_ROLL_DEG"] = [old, want]
        except CommandRefused as exc:
            rec.failsafe(f"could not raise LIM_ROLL_DEG to {want:g}: {exc}")

    def restore(self, flight):
        """The tip-height loop's length offset into the record; LIM_ROLL_DEG back to what it was."""
        if self._law is not None and flight.rec.delivery is not None:
            flight.rec.delivery["tip_height_offset_m"] = self._law.winch.loop.offset
        if self._roll is None:
            return
        try:
            flight.link.param_set("LIM_ROLL_DEG", self._roll[0], timeout_s=RESTORE_TIMEOUT_S)
        except Exception as exc:          # the link may be gone: recorded, the flight still ends
            flight.rec.failsafe(f"could not restore LIM_ROLL_DEG: {exc}")
        self._roll = None
