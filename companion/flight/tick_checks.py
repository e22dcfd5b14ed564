"""The detectors that work on estimates, run on every setpoint tick (the streamer's thread).

``TickChecks(flight)`` is the streamer's tick monitor (streamer.py ``set_monitor``): for tick t [s sim]
with the tick's estimate, before the tick's law (a rendezvous brought forward to t exits at t), it

  * records the estimate (``FlightRecord.add_estimate``);
  * winch status (faults.WinchStall) -> the supervisor's ``_react_winch_stall``;
  * payload position lost / too long / regained (faults.PayloadLoss) -> a failsafe entry, the
    rendezvous abandoned (``_abandon``) when lost too long while the plan flies;
  * the envelope monitor (faults.EnvelopeMonitor: recorded, no reaction) at the tick's commanded controls;
  * while the plan flies: the pull-out floor (faults.PulloutFloor) -> the rendezvous brought forward.

What it decides is a function of sim time and the tick's estimate (lockstep repeats it).  Detection
of faults is faults.py; the reactions are the supervisor's (supervisor.py); this file dispatches.
"""
from __future__ import annotations

import math

from . import faults

__all__ = ["TickChecks"]


class TickChecks:
    """The tick monitor of ``flight`` (a supervisor.Flight; module docstring)."""

    def __init__(self, flight, planner, scenario):
        self.fl = flight
        cfg = flight.cfg
        self.winch = faults.WinchStall()
        self.payload = faults.PayloadLoss(cfg.payload_lost_s, cfg.payload_loss_limit_s)
        self.floor = faults.PulloutFloor(cfg, scenario.aircraft, flight.terrain, flight.ix)
        model = getattr(planner, "model", None)
        self.monitor = faults.EnvelopeMonitor(model, scenario, flight.terrain) if model is not None else None
        self.trim_u = [0.0, float(getattr(planner, "trim_eta", 0.5)), 0.0, 0.0]

    def tracking_at(self, t):
        """True if tick t [s sim] flies the plan: at or past the first plan's start, before the exit."""
        fl = self.fl
        return (fl._track_t0 is not None and t >= fl._track_t0 - 1e-9 and fl.streamer.exit_t0 is None
                and t < fl.schedule.t_rdv_at(t) - 1e-9)

    def __call__(self, t, e):
        """Tick t [s sim] with its estimate ``e`` (module docstring)."""
        if e is None:
            return
        fl = self.fl
        fl.rec.add_estimate(e)
        tracking = self.tracking_at(t)
        why = self.winch.check_status(e.extra.get("winch_status"))
        if why is not None:
            fl._react_winch_stall(why, t, tracking)
        self._check_payload(e, t, tracking)
        if self.monitor is not None:
            plan = fl.schedule.active(t) if tracking else None
            self.monitor.update(t, e, plan.eval(t)[1] if plan is not None else self.trim_u)
        if tracking:
            self._check_floor(e, t)

    def _check_payload(self, e, t, tracking):
        fl = self.fl
        lim = fl.cfg.payload_loss_limit_s
        for kind, value in self.payload.check(e):
            if kind == "lost":
                fl._fault(f"payload position lost (tip from the {e.extra.get('tip_source', '?')}) in {fl.phase}",
                          t=t)
            elif kind == "too long" and tracking:
                fl._fault(f"payload position lost for > {lim:g} s: rendezvous abandoned", t=t)
                fl._abandon(f"payload position lost for > {lim:g} s at t={t:.2f} s", t, tracking)
            elif kind == "regained":
                fl._fault(f"payload position regained after {value:.2f} s", t=t)

    def _check_floor(self, e, t):
        breach = self.floor.check(e)
        if breach is None:
            return
        fl = self.fl
        h, gam, V, need = breach
        fl.rec.failsafe(f"pull-out floor at t={e.t:.2f}: aircraft {h:.0f} m above terrain, "
                        f"diving at {math.degrees(gam):.0f} deg, {V:.0f} m/s, needs {need:.0f} m: "
                        f"rendezvous abandoned {fl.schedule.t_rdv_at(t) - t:.2f} s early")
        fl.schedule.bring_forward(t)          # abandon the rendezvous: recover now
