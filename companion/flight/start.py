"""The start of a flight (the PLAN phase): from the first complete estimate to the first plan flying.

    1. the lag (``fix_lag``): the link latency in whole setpoint periods n from a TIMESYNC burst
       (companion/latency.py; asked at INIT, ``measure_lag``), fixed for the flight as the streamer's
       lag ``estimate_lag_s`` + n P
    2. the start (``start_time``): ``start_s``, or the next whole second if the companion is ready later
    3. GUIDED (``enter_guided``) with the SteadyTow law at t_g = t_start - ``guided_lead_s``: asked for
       GUIDED_ASK_S before t_g; under lockstep GUIDED_ASK_LOCKSTEP_S before (or at once, if the
       companion is ready later, up to GUIDED_ASK_S before), with the first setpoint
       (stamped t_g) sent at once, not when due: before GUIDED the sim runs in real time, and a
       companion whose receive thread is behind it (a loaded host: 0.2-0.4 s) would send that
       setpoint after the sim passed t_g (a GUIDED entry on arrival, the start host-dependent); the
       vehicle holds it, and the entry, to its stamp; the steady tow reads no estimate until the
       re-phasing.  The sim then waits at t_g while the telemetry is re-phased (vehicle_setup.py),
       then at t_start
    4. the first plan (``solve_first``, replanner.py ``first_plan``) launched from the estimate made at
       t_start; ``install_first``: the plan installed, its laws (FollowPlan + PlanWinch, or the
       variant's) from its effect time, the exit at the rendezvous, the replan grid armed, the hold
       released, the vehicle's pitch limits widened

Our telemetry is n P older than the vehicle's clock: everything here that waits for telemetry time
waits n P earlier (``extra``).  What the start decides is a function of sim time and the latency
count only, so that lockstep flights repeat (docs/flight.md "Threads and timing").

A part of the supervisor (supervisor.py ``Flight``), which it reads and sets up: ``FlightStart(flight)``.
"""
from __future__ import annotations

import math
import time

from ..link import CommandRefused
from .laws import FollowPlan, PlanWinch, SteadyTow
from .vehicle_setup import rephase_telemetry, widen_pitch_limits

__all__ = ["FlightStart", "GUIDED_ASK_S", "LAG_SAMPLES"]

GUIDED_ASK_S = 0.2     # GUIDED is commanded this long [s sim] before the first setpoint's stamp (at the latest)
GUIDED_ASK_LOCKSTEP_S = 0.6   # ... under lockstep up to this long before, the first setpoint sent with it
LAG_SAMPLES = 16       # TIMESYNC answers (a burst, companion/latency.py) the streamer's lag is fixed from
LAG_WAIT_S = 5.0       # ... waited for at most this long [s wall] (then fixed from what came, 0 if none)
LAG_REASK_S = 0.5      # ... the requests whose answers are missing asked again after this long [s wall]
LAG_MARGIN_S = 0.3     # ... and never past this long [s sim] before GUIDED must be asked for start_s
START_SILENCE_S = 5.0  # before TRACK: a vehicle silent this long [s wall] is lost


class FlightStart:
    """The PLAN phase of ``flight`` (a supervisor.Flight; module docstring)."""

    def __init__(self, flight):
        self.fl = flight
        self._lag_from = None            # (answers before the burst, wall time it was asked) [s wall]

    def measure_lag(self):
        """Ask the TIMESYNC burst ``fix_lag`` reads (at INIT: its answers come while the rest of the
        start is set up, not on the way to the start time)."""
        lat = self.fl.latency
        self._lag_from = (len(lat.burst_samples), time.monotonic())
        lat.burst(LAG_SAMPLES)

    def _t(self):
        t = self.fl.link.t_sim
        return t if t is not None else float("nan")

    def wait_first_estimate(self):
        """INIT: until the estimator has a complete estimate (``estimate_timeout_s`` of wall time)."""
        fl = self.fl
        t_end = time.monotonic() + fl.cfg.estimate_timeout_s
        while True:
            fl.latency.poll()
            e = fl.est.latest
            if e is not None and e.valid:
                return
            if time.monotonic() > t_end:
                raise CommandRefused("no complete telemetry (aircraft position, attitude, winch, payload) "
                                     f"within {fl.cfg.estimate_timeout_s:g} s")
            time.sleep(0.02)

    def check_alive(self):
        """Before TRACK (no watchdog yet): a vehicle silent for START_SILENCE_S of wall time is lost."""
        last = self.fl.link.last_rx_wall
        if last is not None and time.monotonic() - last > START_SILENCE_S:
            raise CommandRefused(f"the vehicle went silent at t={self._t():.2f} s (nothing for "
                                 f"{START_SILENCE_S:g} s of wall time before the first plan flew)")

    def _ask_s(self):
        """How long before the first setpoint's stamp GUIDED is asked for at the earliest [s sim]
        (module docstring; at the latest GUIDED_ASK_S before: ``start_time``)."""
        return GUIDED_ASK_LOCKSTEP_S if self.fl.opt.lockstep else GUIDED_ASK_S

    def start_time(self, extra_s=0.0):
        """Sim time of the first plan's launch: ``start_s``, or the next whole second that leaves
        ``guided_lead_s`` + GUIDED_ASK_S + ``extra_s`` if the companion is ready later (a fixed instant,
        so that the flight does not depend on how long connecting took)."""
        cfg = self.fl.cfg
        return max(cfg.start_s, float(math.ceil(self._t() + cfg.guided_lead_s + GUIDED_ASK_S + extra_s)))

    def fix_lag(self):
        """The streamer's lag from the link latency measured before GUIDED (streamer.py ``fix_lag``):
        a burst of TIMESYNC requests, each sent as a vehicle message arrives, until LAG_SAMPLES answers
        came (at most LAG_WAIT_S of wall time, and, for a companion in time for ``start_s``, not past
        LAG_MARGIN_S before its GUIDED request: a burst that waits for messages handled without a
        receive backlog must not move the start; lost ones asked again), the smallest answer so far in
        whole setpoint periods n (companion/latency.py: the same n from one flight to the next); fixed for the flight,
        so that every tick is computed from the estimate at the same sim-time lag.  Returns n P [s]:
        how much earlier (in telemetry time) GUIDED is asked for and the lockstep holds are set."""
        fl = self.fl
        lat = fl.latency
        if self._lag_from is None:
            self.measure_lag()
        n0, armed = self._lag_from
        t_end = armed + LAG_WAIT_S
        cfg = fl.cfg
        deadline = cfg.start_s - cfg.guided_lead_s - GUIDED_ASK_S - LAG_MARGIN_S      # [s sim]
        in_time = self._t() < deadline
        while len(lat.burst_samples) - n0 < LAG_SAMPLES and time.monotonic() < t_end \
                and not (in_time and self._t() >= deadline):
            if lat.burst_left == 0 and time.monotonic() - armed > LAG_REASK_S:
                lat.burst(LAG_SAMPLES - (len(lat.burst_samples) - n0))
                armed = time.monotonic()
            time.sleep(0.005)
        lat.burst(0)
        P = 1.0 / cfg.setpoint_hz
        n = lat.whole_periods(P, smallest=True)   # not the window's newest: polled, inflated by load
        fl.streamer.fix_lag(n)
        if not lat.samples:
            fl.rec.failsafe("no TIMESYNC answer before GUIDED: the link latency is taken as 0")
        return n * P

    # ------------------------------------------------------------------ the phase
    def run(self, wall0):
        """GUIDED in steady flight, the first plan solved and installed (module docstring).  False if
        the flight ended here."""
        fl = self.fl
        extra = self.fix_lag()
        t_start = self.start_time(extra)
        fl.rec.t_start_s = t_start
        if t_start > fl.cfg.start_s + 1e-9:
            fl.rec.failsafe(f"start moved from t={fl.cfg.start_s:g} s to t={t_start:g} s: the companion was ready "
                            f"at t={self._t():.2f} s (a later start is a different flight)")
        if not self.enter_guided(t_start, extra):
            return False
        t_eff, plan = self.solve_first(t_start, wall0)
        fl.gcs.first_plan(plan)
        if plan is None:
            fl._end("no plan: the first solve failed", 1)
            fl.schedule.release_hold()
            fl._safe_loiter()
            return False
        self.install_first(t_eff, plan)
        return True

    def enter_guided(self, t_start, extra):
        """The SteadyTow law, GUIDED asked for ``_ask_s`` before t_g = t_start - ``guided_lead_s`` (in
        telemetry time, ``extra`` earlier), the setpoint stream started with the tick t_g (under lockstep
        sent at once), with which a lockstep vehicle enters GUIDED (at that stamp: sim/vehicle.py); under
        lockstep the telemetry re-phased while the sim waits at t_g.  False if the flight was stopped
        meanwhile."""
        fl = self.fl
        cfg, link = fl.cfg, fl.link
        # under lockstep the steady tow takes the estimated wind only from the re-phasing on (below)
        steady = SteadyTow.at_trim(fl.af, fl.planner, fl.est.latest, math.inf if fl.opt.lockstep else -math.inf)
        fl.streamer.use(steady)
        t_g = t_start - cfg.guided_lead_s
        ask = self._ask_s()
        while link.t_sim < t_g - ask - extra:
            fl.latency.poll()
            link.wait_clock(t_g - ask - extra, 0.05)
            self.check_alive()
            if fl._stop.is_set():
                return False
        # lockstep: the sim waits at t_g (telemetry re-phased there), then at t_start while the first
        # plan is solved
        fl.schedule.hold_first(t_g + extra)
        fl.streamer.set_monitor(fl.checks)
        fl.gcs.arm()
        link.set_mode("GUIDED")
        fl._threads.append(fl.streamer.start(first_t=t_g, early=fl.opt.lockstep))
        if link.t_sim > t_g:
            fl.rec.failsafe(f"GUIDED asked for late: the vehicle was at t={link.t_sim:.3f} s, past the first "
                            f"setpoint's t={t_g:g} s (the start depends on the host's speed)")
        fl.rec.guided_t0 = max(t_g, link.t_sim) if fl.opt.lockstep else link.t_sim
        fl.rec.guided_wall = (time.monotonic(), None)
        if fl.opt.lockstep:
            # held at or before the last tick the hold admits (the hold + one period) + one period
            # (LS_PERIOD): a sim time, whatever telemetry came last (the phases of the connection)
            P = 1.0 / cfg.setpoint_hz
            held_to = t_g + extra + 2.0 * P + 1e-6
            if rephase_telemetry(link, fl.est, t_g, fl.rec, held_to, ack=extra <= 0,
                                 last_tick=(t_g + extra + P, lambda: fl.streamer.last_sent)):
                steady.wind_from_s = held_to
        fl.schedule.hold_first(t_start + extra)
        return True

    def solve_first(self, t_start, wall0):
        """(t_eff, PlanTable) of the first plan once the vehicle clock is past t_start, or (None, None)."""
        fl = self.fl
        cfg, link = fl.cfg, fl.link
        while not link.wait_clock(t_start + 1e-3, 0.05):
            if time.monotonic() - wall0 > cfg.max_wall_s or fl._stop.is_set():
                raise CommandRefused(f"the vehicle clock did not reach t = {t_start:g} s")
            self.check_alive()
            # telemetry comes late (latency in sim time): the sim must run a little past t_start
            # before we see t_start; let it, one tick at a time
            fl.schedule.creep_hold(1.0 / cfg.setpoint_hz, t_start + 1.0)
        return fl.replanner.first_plan(t_start)

    def install_first(self, t_eff, plan):
        """The first plan installed and flown from t_eff (module docstring, 4)."""
        fl = self.fl
        cfg = fl.cfg
        fl.schedule.install(t_eff, plan)
        fl.rec.plans.append(plan)
        fl.rec.t_rendezvous_planned = plan.t_end
        if fl.variant is not None:
            fl.variant.setup(fl, plan)
            winch = fl.variant.winch(fl)
        else:
            winch = PlanWinch(fl.af, cfg, fl.schedule, fl.s.target.position_m, fl.est.lower, fl.terrain, fl.s,
                              open_loop=fl.opt.open_loop)
        fl._track_t0 = t_eff
        law = fl.variant.law(fl, winch) if fl.variant is not None else FollowPlan(fl.af, cfg, fl.schedule, winch)
        fl.streamer.use(law, from_t=t_eff)
        fl.streamer.exit_at_rendezvous(fl.schedule.t_rdv_at, fl._make_exit, cfg.exit_duration_s)
        if not fl.opt.open_loop:
            fl.replanner.arm_first(t_eff)      # before the sim may run on: no tick can pass its t_eff
        fl.schedule.release_hold()
        # after the hold: under lockstep a held sim would not send the answers its telemetry latency
        # delays (they leave the vehicle only as its clock advances)
        wind = getattr(plan.raw, "wind", None)
        widen_pitch_limits(fl.link, plan, fl.ix, fl.af.wind if wind is None else wind, fl.s.planner, cfg,
                           fl.rec, fl.log)
