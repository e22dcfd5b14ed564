"""Planning in flight: the first plan and the replans on a fixed grid of sim time.

First plan (``first_plan``, called by the supervisor at ``start_s``): launched from the estimate made
at t_start, to take effect ``first_latency_s`` later, from the state the steady flight until then
predicts (``straight_prediction``), solved without a warm plan of the flight's own (the planner
backend starts it from the plan prepared before the flight, in real time and under lockstep alike).
A late or failed attempt is retried from the newest estimate with a budget sized by the sim time that
attempt took.

Replans (``run``, the replan thread, TRACK only, not open loop): launch k at t_k = t_eff of the first
plan + k ``replan_period_s``, from the estimate made at or before t_k (``Estimator.at``), predicting
the state at t_eff = t_k + ``latency_s`` with the model and the active plan's controls (the planner
backend's ``predict``; alpha and mu taken from the active plan at t_eff: they are commanded, the
vehicle's inner loops realise them), solved warm towards the same rendezvous (shrinking horizon)
with the elastic terminal condition, starting from the newest re-solve's result, converged or cut at
its iteration cap (``_warm_start``, ``[companion] replan_warm``).  The schedule (schedule.py) installs
the result unless a tick at or past t_eff was already sent (late); a failed or late replan leaves the
last good plan flying.
Under lockstep the replan gate is armed at the next t_eff as soon as the previous replan is decided.
Neither the grid, nor the inputs, nor the iteration limit depend on the host's speed.

Planning inputs (``plan_input``, offset-free): from the shadow model's state (companion/observer.py)
towards the target moved by the low-passed tip bias, with that bias as the tip offset the planner's
terrain clearance applies to; a replan's bias gains the change of the line's elastic stretch from now to
the active plan's end (``[companion] aim_stretch``, companion/model/stretch.py: the bias holds today's); the measured state and the target itself without an observer.  Every
plan is made in the wind of the estimate it starts from (``Estimate.wind``: the companion's own
estimate, companion/wind.py), the planner's ``wind`` parameter.

Every launch is one dict in ``FlightRecord.replans``: t_launch, t_estimate, t_eff, target, wind, success,
iterations, status, solve_wall_s, wall_s, t_done, late, accepted (``first``: the first plan), and
``reason``: accepted, late, failed, worse_miss or limit_<kind> (acceptance.py, which judges a
successful replan before it is offered: a predicted miss no worse than the installed plan's from the
same state, no limit broken), with ``miss_pred_new_m`` / ``miss_pred_old_m`` when judged.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..planner.airspeed_funnel import start_airspeed

__all__ = ["Replanner", "straight_prediction", "plan_input"]


def straight_prediction(zeta, dt, index):
    """Steady straight flight for dt [s]: position advanced along (V, gamma, chi); the rest held."""
    z = np.array(zeta, float)
    V, g, c = z[index["V"]], z[index["gamma"]], z[index["chi"]]
    z[index["x"]] += V * math.cos(g) * math.cos(c) * dt
    z[index["y"]] += V * math.cos(g) * math.sin(c) * dt
    z[index["z"]] += V * math.sin(g) * dt
    z[index["l1"]] += z[index["l1dot"]] * dt
    return z


def _wind_entry(est):
    """The wind a plan was made in, for the record [m/s] (None if the estimate has none)."""
    w = getattr(est, "wind", None)
    return None if w is None else [float(c) for c in w]


def plan_input(est, target, stretch_shift=None):
    """(state to plan from, target for the model's tip, tip offset [m]) of an estimate (module docstring);
    ``stretch_shift`` [m, paper frame]: the change of the line's stretch to the rendezvous, added to the
    bias (companion/model/stretch.py), or None."""
    tgt = np.asarray(target, float)
    if est.zeta_model is not None and est.tip_bias is not None:
        b = np.asarray(est.tip_bias_slow if est.tip_bias_slow is not None else est.tip_bias, float)
        if stretch_shift is not None:
            b = b + np.asarray(stretch_shift, float)
        eff = tgt - b
        return est.zeta_model, eff, tgt - eff
    return est.zeta, tgt, np.zeros(3)


class Replanner:
    """``planner``: ``solve(zeta0, t0, warm, t_end, target, tip_offset, terminal_weight, wind) -> PlanTable``
    and ``predict(zeta, t_from, t_to, plan)`` (companion/planner/backend.py); ``tracking()``: True
    while the supervisor is in TRACK."""

    def __init__(self, planner, schedule, estimator, link, record, settings, target, tracking, stop, judge=None,
                 stretch=None):
        self.planner, self.schedule, self.est, self.link, self.rec = planner, schedule, estimator, link, record
        self.judge = judge               # acceptance.ReplanJudge (None: every successful replan offered)
        self.stretch = stretch           # model/stretch.py LineStretch (None: the aim holds today's stretch)
        self.cfg = settings
        self.ix = estimator.index
        self.target = np.asarray(target, float)
        self.tracking = tracking
        self.stop = stop
        self._first_launch = None        # the grid's first launch [s sim] (``arm_first``)
        self._newest = None              # the newest re-solve's PlanTable, whatever its outcome (``_warm_start``)

    on_decision = None     # (entry, accepted PlanTable or None) after each replan decision

    def _t(self):
        return self.link.t_sim if self.link.t_sim is not None else float("nan")

    def _force(self, est):
        """{"tip_force": the cable filter's tip force [N]} for the planner when ``plan_tip_force`` and the
        estimate has one (companion/cable_ekf.py), else {} (the planner's model without it)."""
        F = getattr(est, "tip_force_N", None)
        if not self.cfg.plan_tip_force or F is None:
            return {}
        return {"tip_force": [float(c) for c in F]}

    def _stretch_shift(self, plan, t, est):
        """The active plan's change of the line's stretch from t [s] to its end [m, paper frame], in the
        estimate's wind (companion/model/stretch.py), or None (no ``stretch``, no plan, not finite)."""
        if self.stretch is None or plan is None:
            return None
        wind = est.wind if getattr(est, "wind", None) is not None else self.planner.plan_wind(plan)
        try:
            shift = self.stretch.shift(plan, t, wind)
        except Exception:               # a model that cannot say: the aim as before
            return None
        return shift if np.all(np.isfinite(shift)) else None

    # ------------------------------------------------------------------ the first plan
    def first_plan(self, t_start):
        """(t_eff, PlanTable) of the first accepted plan, or (None, None) (module docstring)."""
        cfg = self.cfg
        L = cfg.first_latency_s
        for attempt in range(8):
            est = (self.est.at(t_start) if attempt == 0 else None) or self.est.latest
            t_l = t_start if attempt == 0 else est.t
            t_eff = t_l + L
            z_now, target, offset = plan_input(est, self.target)
            z_eff = straight_prediction(z_now, t_eff - est.t, self.ix)
            w0 = time.monotonic()
            plan = self.planner.solve(z_eff, t_eff, None, None, target=target, tip_offset=offset,
                                      terminal_weight=cfg.terminal_weight, wind=est.wind, **self._force(est))
            plan.target = [float(c) for c in target]
            wall = time.monotonic() - w0
            t_done = self._t()
            ok = plan.success and t_done <= t_eff - 0.2
            self.rec.replans.append({"t_launch": t_l, "t_eff": t_eff, "success": bool(plan.success),
                                     "iterations": plan.iterations, "status": plan.status,
                                     "solve_wall_s": plan.solve_wall_s, "wall_s": wall, "t_done": t_done,
                                     "late": t_done > t_eff - 0.2, "accepted": bool(ok), "first": True,
                                     "wind": _wind_entry(est)})
            if ok:
                if self.judge is not None:
                    self.rec.replans[-1]["plan_air"] = self.judge.air(plan.t, plan.Z, plan.U)
                return t_eff, plan
            # late (or cut short): again, with a budget sized by the sim time this attempt took
            rate = max(0.1, (t_done - t_l) / max(wall, 1e-3))
            L = min(max(L, 1.5 * rate * wall + 0.5), 60.0)
            self.schedule.release_hold()          # lockstep: let the sim fly on steadily meanwhile
            if self.stop.is_set():
                break
        return None, None

    # ------------------------------------------------------------------ the replan thread
    def arm_first(self, t0):
        """The grid starts at t0 [s sim] (the first plan's t_eff): the replan gate armed at the first
        launch's t_eff now (the supervisor calls this before the sim may run on)."""
        self._first_launch = float(t0)
        self.schedule.arm_gate(t0 + self.cfg.latency_s)

    def _late(self, t_eff):
        """Too late to launch for t_eff: under lockstep a tick at or past it was sent (only when the gate
        gave up waiting); in real time the vehicle clock is past it."""
        if self.schedule.lockstep:
            return self.schedule.is_late(t_eff)
        return self._t() > t_eff - 1e-9

    def run(self):
        """Replans on the grid until the horizon is too short, the phase leaves TRACK or the flight stops."""
        cfg = self.cfg
        # the grid starts at the first plan's t_eff (when it starts to be flown)
        if self._first_launch is not None:
            next_launch = self._first_launch
        else:
            next_launch = self.rec.plans[0].t0 if self.rec.plans else self._t() + cfg.replan_period_s
        while self._late(next_launch + cfg.latency_s):
            next_launch += cfg.replan_period_s
        self.schedule.arm_gate(next_launch + cfg.latency_s)
        try:
            while not self.stop.is_set() and self.tracking():
                # the clock past t_k: every estimate up to t_k is in (the link feeds them in order)
                if not self.link.wait_clock(next_launch + 1e-3, 0.05):
                    continue
                if not self.tracking():
                    break
                t_k, next_launch = next_launch, next_launch + cfg.replan_period_s
                est = self.est.at(t_k) or self.est.latest
                t_eff = t_k + cfg.latency_s
                if self.schedule.t_rdv - t_eff < cfg.min_horizon_s:
                    break
                if self._late(t_eff):
                    next_launch = self._skip(t_k, est.t, t_eff, next_launch)
                    continue
                self._replan(t_k, est, t_eff)
                more = self.schedule.t_rdv - (next_launch + cfg.latency_s) >= cfg.min_horizon_s
                self.schedule.arm_gate(next_launch + cfg.latency_s if more else None)
        finally:
            self.schedule.arm_gate(None)

    def _judged(self, entry, z_eff, t_eff, new, plan, target, offset):
        """The acceptance rule (acceptance.py) on a successful replan; its verdict into ``entry``."""
        try:
            v = self.judge.judge(z_eff, t_eff, new, plan, target, offset)
        except Exception as exc:        # a judge that cannot judge keeps the installed plan
            entry.update(reason="rejected: judge failed", judge_error=repr(exc))
            return False
        entry.update(reason=v["reason"], miss_pred_new_m=v["miss_pred_new_m"], miss_pred_old_m=v["miss_pred_old_m"],
                     plan_air=v["air"])
        if v["limits"]:
            entry["limits"] = v["limits"]
        return v["accepted"]

    def _skip(self, t_k, t_l, t_eff, next_launch):
        """Woke too late for this launch (a stalled host, real time): record it, keep the grid."""
        cfg = self.cfg
        self.rec.replans.append({"t_launch": t_k, "t_estimate": t_l, "t_eff": t_eff, "success": False,
                                 "accepted": False, "late": True, "status": "skipped: launched after its t_eff",
                                 "wall_s": 0.0, "t_done": self._t()})
        while self._late(next_launch + cfg.latency_s):
            next_launch += cfg.replan_period_s
        self.schedule.arm_gate(next_launch + cfg.latency_s)
        return next_launch

    def _warm_start(self, plan, t_eff):
        """The PlanTable a replan starts from: with ``replan_warm`` 'newest' the newest re-solve's result,
        converged or not (its last iterate: a re-solve cut at ``warm_max_iter`` hands its progress to the
        next one, half a second later, instead of every re-solve starting again from the plan being
        flown, further from each new state), when its primal is finite and it reaches past t_eff; else
        (and with 'installed', or before the first re-solve) the active ``plan``.  Measured on the wind
        campaign's draw 11 (docs/flight.md "Replans that add up"): 29 of 48 re-solves from the installed
        plan stopped at the 30-iteration cap; re-solved offline from the same inputs each converged in
        33-143 iterations, and warm from the newest iterate 42 of 47 converged within 30."""
        n = self._newest
        if self.cfg.replan_warm != "newest" or n is None or n.raw is None or plan is None:
            return plan
        w = getattr(n.raw, "w", None)
        if w is None or not np.all(np.isfinite(w)) or n.t_end <= t_eff + self.cfg.replan_period_s:
            return plan
        return n

    def _replan(self, t_k, est, t_eff):
        """One replan launched at t_k from ``est``, to take effect at t_eff (module docstring)."""
        cfg, ix = self.cfg, self.ix
        t_l = est.t
        plan = self.schedule.active(t_l)
        shift = self._stretch_shift(plan, t_l, est)
        z_now, target, offset = plan_input(est, self.target, shift)
        self.schedule.begin_decision()
        entry = {"t_launch": t_k, "t_estimate": t_l, "t_eff": t_eff, "target": [float(c) for c in target],
                 "wind": _wind_entry(est), **{k + "_N": v for k, v in self._force(est).items()}}
        if shift is not None:
            entry["stretch_shift_m"] = [float(c) for c in shift]
        w0 = time.monotonic()
        try:
            z_eff = self.planner.predict(z_now, t_l, t_eff, plan)
            zc, _ = plan.eval(t_eff)            # commanded, not measured: the active plan's alpha, mu
            for k in ("alpha", "mu"):
                z_eff[ix[k]] = zc[ix[k]]
            w = est.wind if getattr(est, "wind", None) is not None else getattr(plan.raw, "wind", None)
            if w is not None:                   # where it starts in the air (planner/airspeed_funnel.py)
                entry["airspeed_start_mps"] = start_airspeed(z_eff, ix, w)
            new = self.planner.solve(z_eff, t_eff, self._warm_start(plan, t_eff), self.schedule.t_rdv, target=target,
                                     tip_offset=offset, terminal_weight=cfg.terminal_weight, wind=est.wind,
                                     **self._force(est))
            new.target = [float(c) for c in target]
            self._newest = new
            entry.update(success=bool(new.success), iterations=new.iterations, status=new.status,
                         solve_wall_s=new.solve_wall_s)
        except Exception as exc:        # a failed replan leaves the last good plan flying
            new = None
            entry.update(success=False, status=f"exception: {exc!r}", solve_wall_s=time.monotonic() - w0)
        ok = new is not None and new.success
        if ok and self.judge is not None:
            ok = self._judged(entry, z_eff, t_eff, new, plan, target, offset)
        entry["wall_s"] = time.monotonic() - w0
        entry["t_done"] = self._t()
        accepted = ok and self.schedule.offer(t_eff, new)
        entry["late"] = not accepted and self.schedule.is_late(t_eff)
        entry["accepted"] = bool(accepted)
        entry.setdefault("reason", "accepted" if accepted else ("late" if entry["late"] else "failed"))
        if entry["reason"] == "accepted" and not accepted:
            entry["reason"] = "late"
        if accepted:
            self.rec.plans.append(new)
        self.rec.replans.append(entry)
        if self.on_decision is not None:           # the ground-station report (companion/gcs.py)
            self.on_decision(entry, new if accepted else None)
