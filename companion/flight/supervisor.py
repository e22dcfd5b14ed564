"""The supervisor: the flight's phases and its reactions to faults (the main thread).

    INIT   wait for a complete estimate; under lockstep set LS_GRACE / LS_PERIOD (vehicle_setup.py)
    PLAN   (start.py) the streamer's lag from the link latency; at ``start_s - guided_lead_s`` of sim
           time GUIDED with the SteadyTow law; the first plan (warm from the plan prepared before the
           flight, planner/backend.py) launched from the estimate made at ``start_s`` (replanner.py),
           installed, the pitch limits checked; FollowPlan takes over at its effect time
    TRACK  the replan thread runs (not open loop); the detectors that work on estimates run on every
           setpoint tick (tick_checks.py, in the streamer's thread, on the tick's estimate: what they
           decide is a function of sim time), the others every 10 ms here; the first tick at or past
           the rendezvous t_rdv (schedule.py) flies the exit (streamer.py ``exit_at_rendezvous``) ...
    EXIT   the ExitManoeuvre law for ``exit_duration_s`` of ticks, then LOITER is commanded
    LOITER done: exit reason "completed", or "aborted: <why>" if a fault abandoned the rendezvous

Reactions (``_react_*``; docs/flight.md has the whole table): telemetry lost -> Hold for ``hold_s``,
LOITER; vehicle restarted -> nothing more sent; left GUIDED -> recorded, exit; winch stall or payload
lost too long in TRACK -> the rendezvous abandoned (brought forward to now: EXIT at once); pull-out
floor -> the same; a refused command -> LOITER attempted, exit code 3.  Every fault seen is a
failsafe entry "<what> [t=<sim s>, detected at unix <wall s>]".

Threads: this one, the streamer's (streamer.py) and the replanner's; they share plan state only
through the Schedule, choose laws only through ``Streamer.use`` and see the phase only as the
``tracking`` event.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from towcable.errors import UserError

from ..gcs import FlightReport
from ..latency import LinkLatency
from ..link import MODES, CommandRefused
from ..model.stretch import LineStretch
from ..vehicle_limits import AIRSPEED
from . import faults
from .laws import Airframe, ExitManoeuvre
from .prediction import StatePrediction
from .record import FlightRecord
from .replanner import Replanner
from .schedule import Schedule
from .start import FlightStart
from .streamer import Streamer
from .tick_checks import TickChecks
from .vehicle_setup import lockstep_for_replans

__all__ = ["Flight", "FlightOptions", "companion_terrain"]




@dataclass(frozen=True)
class FlightOptions:
    """Runtime switches (``towcable companion`` flags), not scenario parameters."""
    open_loop: bool = False      # fly the first plan only (the paper's way)
    lockstep: bool = False       # the sim waits for setpoints: hold ticks at pending plans
    progress: bool = True        # a progress line every 2 s of wall time


def companion_terrain(scenario):
    """The companion's terrain model (companion/terrain.py SVDTerrain) of the scenario's grid;
    a missing or unreadable grid is a one-line UserError."""
    from ..terrain import SVDTerrain
    try:
        return SVDTerrain.from_asc(scenario.terrain_path)
    except UserError:                # unreadable or malformed: towcable/terrain_io.py's one line
        raise
    except ValueError as exc:        # a grid the SVD terrain cannot use
        raise UserError(f"{scenario.terrain_path}: terrain unusable: {exc}") from None


def line_stretch(planner, scenario):
    """The line's stretch for the replans' aim (companion/model/stretch.py) when ``[companion]
    aim_stretch`` and the planner has a ``model``, else None."""
    model = getattr(planner, "model", None)
    if not scenario.companion.aim_stretch or model is None or getattr(model, "tensions_w", None) is None:
        return None
    return LineStretch.of_cable(model, scenario.cable)


def replan_judge(planner, scenario, terrain):
    """The replan acceptance rule (acceptance.py) for a planner with a ``model`` (else None: none)."""
    model = getattr(planner, "model", None)
    if model is None or getattr(model, "f_w", None) is None:
        return None
    from .acceptance import ReplanJudge
    return ReplanJudge(model, scenario, terrain)


def progress_line(rec, phase, est, link, t_rdv):
    """The flight's progress line: sim time, phase, mode, estimated tip-to-target, replans, time left."""
    t = link.t_sim
    dd = float("nan") if est is None else float(np.linalg.norm(est.tip - np.asarray(rec.target)))
    inflight = [r for r in rec.replans if not r.get("first")]     # as the final summary counts
    acc = sum(1 for r in inflight if r.get("accepted"))
    return (f"[t={t:7.2f} s] {phase:5s} mode {link.mode_name():6s} tip-target {dd:8.1f} m  "
            f"replans {acc}/{len(inflight)}  to rendezvous {t_rdv - t:6.1f} s")


class Flight:
    """One flight.  ``planner``: ``solve(zeta0, t0, warm, t_end, target, tip_offset, terminal_weight, wind)
    -> PlanTable`` (absolute sim times; ``warm`` the previous PlanTable or None; ``t_end`` the
    rendezvous to keep, None for the first plan) and ``predict(zeta, t_from, t_to, plan)``; it may
    offer ``eq`` and ``trim_eta`` (the steady tow).  ``settings``: towcable.params.Companion (default:
    the scenario's); ``terrain``: an object with ``height(x, y)`` (default: the companion's SVD terrain
    of the scenario).  ``variant``: None (the rendezvous) or an object that changes the flight's law and
    set-up (companion/deliver/fly.py ``DeliveryVariant``): ``open_loop`` (no replan thread),
    ``winch(flight)`` (the winch law), ``law(flight, winch)`` (the law that flies the plan, in place of
    FollowPlan), ``setup(flight, plan)`` once the first plan is installed and ``restore(flight)`` when
    the flight ends.

    The phases and every reaction to a fault of one flight, kept in one place so that each reaction
    sits next to the phase it changes; its parts: the PLAN phase ``start`` (start.py FlightStart), the
    tick detectors ``checks`` (tick_checks.py TickChecks), the detection of faults in faults.py, the
    laws in laws.py, the plan state in schedule.py."""

    def __init__(self, link, estimator, planner, scenario, options=None, settings=None, terrain=None, log=print,
                 variant=None):
        self.link, self.est, self.planner, self.s = link, estimator, planner, scenario
        self.variant = variant
        self.opt = options or FlightOptions()
        if variant is not None and variant.open_loop and not self.opt.open_loop:
            self.opt = FlightOptions(open_loop=True, lockstep=self.opt.lockstep, progress=self.opt.progress)
        self.cfg = settings or scenario.companion
        self.log = log
        self.ix = estimator.index
        self.terrain = terrain if terrain is not None else companion_terrain(scenario)
        self.rec = FlightRecord(target=list(scenario.target.position_m), open_loop=self.opt.open_loop,
                                lockstep=self.opt.lockstep)
        self.af = Airframe(scenario, self.ix)
        self.schedule = Schedule(lockstep=self.opt.lockstep, gate_wall_s=self.cfg.gate_wall_s)
        self.latency = LinkLatency(link, period_s=self.cfg.timesync_period_s)
        if link is not None:      # first: a burst request leaves before the others' work on a message
            link.subscribers.insert(0, self.latency.feed)
        model = getattr(planner, "model", None)
        predict = None if model is None or not self.cfg.latency_compensation else StatePrediction(
            model, self.schedule, estimator.throttle_at, max_s=self.cfg.predict_max_s)
        self.streamer = Streamer(link, estimator, self.schedule, self.rec, self.cfg, lockstep=self.opt.lockstep,
                                 latency=self.latency, predict=predict)
        self._stop = threading.Event()
        self._tracking = threading.Event()       # set while the phase is TRACK (read by the replanner)
        self.replanner = Replanner(planner, self.schedule, estimator, link, self.rec, self.cfg,
                                   scenario.target.position_m, self._tracking.is_set, self._stop,
                                   judge=replan_judge(planner, scenario, self.terrain),
                                   stretch=line_stretch(planner, scenario))
        self.phase = "INIT"
        self._threads = []
        self._abort = None               # why the rendezvous was abandoned (a fault), or None
        self._abort_lock = threading.Lock()
        self._track_t0 = None            # first tick of the first plan [s sim]
        self._watchdog = faults.TelemetryWatchdog(self.cfg.telemetry_timeout_s)
        self._guided = faults.LeftGuided()
        self.checks = TickChecks(self, planner, scenario)   # the estimate detectors on every tick
        self.gcs = FlightReport(self)             # the ground station's view and abort (companion/gcs.py)
        self.start = FlightStart(self)            # the PLAN phase (start.py)

    # ------------------------------------------------------------------ helpers
    def _set_phase(self, p, t=None):
        """Phase ``p`` from sim time t (default: the vehicle clock now)."""
        self.phase = p
        if p == "TRACK":
            self._tracking.set()
        else:
            self._tracking.clear()
        t = self.link.t_sim if t is None else t
        self.rec.phase_log.append((t, p))
        self.gcs.phase(p)
        if self.opt.progress:
            self.log(f"[t={t if t is not None else float('nan'):7.2f} s] phase {p}")

    def _t(self):
        return self.link.t_sim if self.link.t_sim is not None else float("nan")

    def _fault(self, text, wall=None, t=None):
        """A fault seen (at sim time t, default the vehicle clock): a failsafe entry with the sim time
        and the unix wall time of the detection."""
        wall = time.time() if wall is None else wall
        entry = f"{text} [t={self._t() if t is None else t:.2f} s, detected at unix {wall:.3f}]"
        self.rec.failsafe(entry)
        self.log(f"companion: FAULT: {entry}")

    def _stop_all(self):
        self.gcs.disarm()
        self._stop.set()
        self.streamer.stop()

    def _quiet_link(self):
        """The flight is over: the estimator (and the wind estimate it reads) stop taking telemetry.  After
        the flight the sim runs free (LOITER: no lockstep gate), at --speed 0 many times real time, and a
        receive thread that still ran the cable filter on every message fell seconds behind it: the
        parameter restoration's PARAM_VALUE echoes, answered at once by the sim (its tlog), were read
        2-15 s later, after their wait (a restore failure in 19 of 22 delivery flights)."""
        heavy = (self.est, getattr(self.est, "wind_source", None))
        self.link.subscribers[:] = [fn for fn in self.link.subscribers
                                    if not any(getattr(fn, "__self__", None) is h for h in heavy if h is not None)]

    def _safe_loiter(self):
        self.gcs.disarm()
        try:
            if self.link.mode() != MODES["LOITER"]:
                self.link.set_mode("LOITER", retries=2, timeout_s=1.0)
        except Exception as exc:         # the link may be gone: the flight still ends and records
            self.rec.failsafe(f"LOITER command failed: {exc}")

    def _start(self, target, name):
        th = threading.Thread(target=target, name=name, daemon=True)
        th.start()
        self._threads.append(th)

    # ------------------------------------------------------------------ the flight
    def run(self):
        wall0 = time.monotonic()
        try:
            self._run(wall0)
        except CommandRefused as exc:
            self._end(f"vehicle refused a command: {exc}", 3)
            self.log(f"companion: {self.rec.exit_reason}; commanding LOITER and exiting")
            self._safe_loiter()
        except KeyboardInterrupt:
            self._end("interrupted", 130)
            self._safe_loiter()
        except Exception as exc:
            self._end(f"companion error: {exc!r}", 1)
            self._safe_loiter()
            raise
        finally:
            self._stop_all()
            self._quiet_link()
            if self.variant is not None:
                self.variant.restore(self)
            for th in self._threads:
                # the replan thread may be inside a solve (bounded by the solver's wall-time limit)
                th.join(timeout=10.0 if th.name == "replan" else 2.0)
            if self.rec.guided_t0 is not None and self.rec.guided_t1 is None:
                self.rec.guided_t1 = self.link.t_sim
            self.rec.latency = dict(self.latency.summary(), lag_s=self.streamer.lag_s)
            self.rec.ticks_nudged = self.streamer.nudges
            self.rec.observer = self.est.observer_summary()
            if self.checks.monitor is not None:
                self.rec.monitor = self.checks.monitor.summary()
            self.gcs.hand_back()
            self.rec.statustexts = list(self.link.statustexts)
        return self.rec

    def _end(self, reason, code):
        self.rec.exit_reason, self.rec.exit_code = reason, code

    def _run(self, wall0):
        self._set_phase("INIT")
        self.start.measure_lag()
        self.start.wait_first_estimate()
        self.gcs.at_connect()
        self._law_airspeed_limits()
        if self.opt.lockstep:
            self.schedule.gate_wall_s = lockstep_for_replans(self.link, self.cfg, self.rec)
        self._set_phase("PLAN")
        if not self.start.run(wall0):
            return
        self._set_phase("TRACK")
        if not self.opt.open_loop:
            self._start(self.replanner.run, "replan")
        if self.opt.lockstep:
            self._watchdog.excuse(time.monotonic())   # the first plan held the sim: its silence was ours
        last_progress = 0.0
        while not self._step(wall0):
            now = time.monotonic()
            if self.opt.progress and now - last_progress > 2.0:
                last_progress = now
                self.log(progress_line(self.rec, self.phase, self.est.latest, self.link, self.schedule.t_rdv))
            time.sleep(0.01)
        self.rec.closest_est.setdefault("distance_m", math.inf)
        self.rec.closest_est.setdefault("t_s", None)

    def _law_airspeed_limits(self):
        """The laws' airspeed limits from the vehicle's AIRSPEED_MIN/MAX read at connect (laws.py
        ``Airframe.use_vehicle_airspeed``; the aircraft's if unknown), logged and recorded."""
        before = self.rec.vehicle_params_before
        note = self.af.use_vehicle_airspeed(*(before.get(n) for n in AIRSPEED))
        self.rec.law_airspeed = {"limits_mps": list(self.af.airspeed_limits_mps),
                                 "band_mps": list(self.af.airspeed_band_mps), "source": self.af.airspeed_source}
        self.log(f"companion: {note}")

    def _make_exit(self, t):
        """The exit law, taking over at tick t (streamer.py ``exit_at_rendezvous``)."""
        return ExitManoeuvre(self.af, self.cfg, self.schedule.active(t).eval(t)[0])

    # ------------------------------------------------------------------ one supervision step
    def _step(self, wall0):
        """Detect, react, advance the phase.  True when the flight is over."""
        now = time.monotonic()
        if now - wall0 > self.cfg.max_wall_s:
            self.rec.exit_reason = f"wall-clock limit {self.cfg.max_wall_s:g} s"
            self._safe_loiter()
            return True
        # under lockstep the sim sends nothing while we hold it for a replan: that is not a loss
        if self.schedule.gate_holding():
            self._watchdog.excuse(now)
        if self._watchdog.lost(self.link, now):
            self._react_telemetry_lost()
            return True
        if faults.vehicle_restarted(self.link) is not None:
            self._react_vehicle_restarted()
            return True
        self._check_winch_refused()
        if self.gcs.aborted():
            self._end(f"aborted by the ground station: mode {self.rec.gcs_abort[1]}", 1)
            return True
        if self.phase == "TRACK":
            self.gcs.tick(self.est.latest)
        if self._guided.check(self.link, self.rec.guided_wall[0], now):
            self._react_left_guided()
            return True
        if self.phase == "TRACK" and self.streamer.exit_t0 is not None:
            if self._abort is not None:
                self.log(f"companion: rendezvous abandoned ({self._abort}): exit pull-up, then LOITER")
            self._set_phase("EXIT", self.streamer.exit_t0)
        if self.phase == "EXIT" and self.streamer.done.is_set():
            self._finish()
            return True
        code = faults.winch_refusal(self.link, self.rec.guided_wall[0])
        if code is not None:
            raise CommandRefused(f"MAV_CMD_DO_WINCH rate control (result {code})")
        return False

    def _finish(self):
        """EXIT is over: LOITER, and the exit reason."""
        self.gcs.disarm()
        self.streamer.hold()
        self._stop_all()
        self.link.set_mode("LOITER")
        self.link.wait_mode(MODES["LOITER"], 3.0)
        self.rec.guided_t1 = self.link.t_sim
        self._set_phase("LOITER")
        if self._abort is None:
            self._end("completed", 0)
        else:
            self._end(f"aborted: {self._abort}", 1)

    # ------------------------------------------------------------------ reactions
    def _abandon(self, reason, t, tracking):
        """End the manoeuvre at sim time t (a fault): the exit pull-up, then LOITER; exit_reason
        'aborted: ...'."""
        with self._abort_lock:
            if self._abort is None:
                self._abort = reason
        if tracking:
            self.schedule.bring_forward(t)

    def _react_winch_stall(self, why, t, tracking):
        self.streamer.stop_winch()
        self._fault(f"winch stalled ({why}) in {self.phase}", t=t)
        if tracking:
            self._abandon(f"winch stalled at t={t:.2f} s", t, tracking)

    def _check_winch_refused(self):
        """Main thread: a DO_WINCH answered FAILED (the winch's own refusal; wall-time polled)."""
        why = self.checks.winch.check_refusals(self.link, self.rec.guided_wall[0])
        if why is not None:
            t = self._t()
            self._react_winch_stall(why, t, self.phase == "TRACK" and self.checks.tracking_at(t))

    def _react_left_guided(self):
        link = self.link
        msg = "; ".join(txt for _, _, txt in link.statustexts[-3:])
        self.rec.failsafe(f"vehicle left GUIDED (mode {link.mode_name()}) at t={link.t_sim:.2f}: {msg}")
        self._end(f"vehicle left GUIDED: {msg or link.mode_name()}", 1)

    def _react_telemetry_lost(self):
        self._fault(f"telemetry lost for > {self.cfg.telemetry_timeout_s:g} s (wall) at t={self._t():.2f}: "
                    "vehicle lost")
        self.streamer.hold()
        time.sleep(self.cfg.hold_s)
        self._stop_all()
        self._end("telemetry lost", 1)
        if self.link.restart_seen is None:
            self._safe_loiter()
        if self.link.restart_seen is not None:
            self._react_vehicle_restarted(after_loss=True)

    def _react_vehicle_restarted(self, after_loss=False):
        """The vehicle's clock went back (a restarted sim): that vehicle is not the one this flight
        set up (mode, limits, cable state), so nothing more is commanded to it; streams stop, exit."""
        w, t_old, t_new = faults.vehicle_restarted(self.link)
        if not any("vehicle restarted" in f for f in self.rec.failsafes):
            self._fault(f"vehicle restarted: its clock went back from {t_old:.2f} s to {t_new:.2f} s", wall=w)
        self.streamer.hold()
        self._stop_all()
        why = f"vehicle restarted (clock {t_old:.2f} -> {t_new:.2f} s)"
        self._end(f"telemetry lost; {why}" if after_loss else why, 1)
