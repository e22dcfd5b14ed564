"""The setpoint thread: one SET_ATTITUDE_TARGET per tick of the vehicle clock, a winch command every
1/winch_hz, computed by the law that flies (laws.py) and never waiting for the solver.

Ticks are the sim times k P (P = 1/``setpoint_hz``).  Tick s is *due* once the vehicle clock
(``Link.t_sim``, the newest stamp received) has passed s - L (the lag L = ``estimate_lag_s`` + n P,
n the link latency in whole periods, fixed by the supervisor before the first tick, ``fix_lag``): every
estimate made at or before s - L is then in, and the tick is computed from the newest of them
(``Estimator.at(s - L)``), so what a tick says is a function of sim time alone, not of when this
thread ran.  Under lockstep the ticks are sent one after the other, none skipped (the sim waits at
each); in real time a thread that fell behind jumps to the newest due tick.  Before computing a
tick the streamer claims it from the schedule (schedule.py ``admit``: under lockstep a gate may
hold it while a plan is decided), runs the tick monitor (the supervisor's detectors that work on
estimates, ``set_monitor``), asks the law, tells the estimator the throttle commanded for the tick
and only then sends the winch rate (every 1/winch_hz) and the attitude, stamped with the tick: a
vehicle that holds lockstep setpoints to their stamps applies both at the tick (sim/vehicle.py
``setpoints_at_stamp``).

The rendezvous switch (``exit_at_rendezvous``): the first tick at or past the schedule's rendezvous
flies the exit law, for ``duration_s`` of ticks; after that no more ticks are computed and ``done``
is set (the supervisor then hands the vehicle to LOITER).  ``exit_t0`` is that first exit tick.

Lockstep nudge: when the next tick is not due for ``nudge_s`` of wall time (the vehicle's telemetry
was lost while it waits for us) it is sent anyway, at most ``max_lead_s`` ahead of the vehicle clock,
from the newest estimate; counted in ``nudges`` (a nudged tick depends on wall time).  A
``wall_clocked`` law (Hold) is stamped on wall time instead.  A law that raises is recorded and the
last setpoint is held.

Under lockstep the sim runs at most one period past the newest stamp, and its telemetry reaches us
the link latency later: without the n P a tick would never become due (the sim would wait for it
and we for its telemetry).  The law is given the tick's estimate predicted over the lag (below).

Interface (thread-safe): ``fix_lag(n)`` (before ``start``), ``lag_s``, ``use(law, from_t=None)`` (the supervisor's choice of law, from tick
``from_t`` on), ``exit_at_rendezvous``, ``set_monitor``, ``hold()``, ``stop_winch()``, ``stop()``,
``last_setpoint``, ``last_sent``, ``exit_t0``, ``done``, ``nudges``.

Latency (issue 13 item 4): with ``latency_compensation`` the law is given the tick's estimate
predicted by the model to the tick itself (prediction.py: the vehicle applies the setpoint at its
stamp), and a TIMESYNC request is polled before each setpoint (companion/latency.py: the link
latency, recorded in companion.json).
"""
from __future__ import annotations

import math
import threading
import time

from .laws import Hold

__all__ = ["Streamer"]

_EPS = 1e-9
MAX_BEHIND_S = 0.5      # lockstep: a tick this far behind the newest due one is skipped (before GUIDED)


class Streamer:
    def __init__(self, link, estimator, schedule, record, settings, lockstep=False, latency=None, predict=None):
        self.link, self.est, self.schedule, self.rec = link, estimator, schedule, record
        self.latency = latency           # companion/latency.py LinkLatency (measured, recorded), or None
        self.predict = predict           # prediction.py StatePrediction (the estimate to the tick), or None
        self.cfg = settings
        self.lockstep = bool(lockstep)
        self.P = 1.0 / settings.setpoint_hz
        self.Pw = 1.0 / settings.winch_hz
        self.L = float(settings.estimate_lag_s)
        self._lock = threading.Lock()
        self._law = None
        self._next = None                # (from_t, law): takes over at the first tick >= from_t
        self._active = None              # the law that computed the last tick (enter/exit calls)
        self._last = None                # (AttitudeSetpoint, rate) last sent
        self._exit = None                # (t_rdv(t), make_exit(stamp), duration [s])
        self._monitor = None             # fn(stamp, estimate) run before each tick's law
        self.exit_t0 = None              # first tick of the exit law [s sim]
        self.done = threading.Event()    # the exit's duration is over: no more ticks
        self.nudges = 0
        self.last_sent = None            # (stamp [s sim], wall time [s, time.monotonic]) of the newest tick sent
        self._stop = threading.Event()
        self._winch_off = threading.Event()
        self._thread = None
        self._first_k = None
        self._first_early = False

    # ------------------------------------------------------------------ interface
    def fix_lag(self, latency_periods):
        """The lag L = ``estimate_lag_s`` + n P for a link latency of n whole periods (before ``start``)."""
        self.L = float(self.cfg.estimate_lag_s) + int(latency_periods) * self.P

    @property
    def lag_s(self) -> float:
        """L [s sim]: tick s is computed from the estimate made at or before s - L."""
        return self.L

    def use(self, law, from_t=None):
        """Fly ``law`` from now on, or (``from_t`` [s sim]) from the first tick at or after from_t."""
        with self._lock:
            if from_t is None:
                self._law, self._next = law, None
            else:
                self._next = (from_t, law)

    def exit_at_rendezvous(self, t_rdv, make_exit, duration_s):
        """From the first tick t at or past ``t_rdv(t)`` (the rendezvous as flown at t [s sim]) fly
        ``make_exit(t)`` for ``duration_s``."""
        with self._lock:
            self._exit = (t_rdv, make_exit, float(duration_s))

    def set_monitor(self, fn):
        """``fn(stamp, estimate)`` runs on every tick before its law (the estimate may be None)."""
        self._monitor = fn

    def hold(self):
        """Hold the last setpoint sent (stamped on wall time)."""
        self.use(Hold(self.last_setpoint))

    def stop_winch(self):
        """No more winch commands (the winch stalled)."""
        self._winch_off.set()

    @property
    def last_setpoint(self):
        with self._lock:
            return self._last

    def start(self, first_t=None, early=False):
        """Start the thread; the first tick sent is the one at ``first_t`` [s sim] (default: the newest
        due); none before it.  ``early``: that first tick is sent at once, not when it is due (lockstep:
        a vehicle holds it to its stamp, and the GUIDED entry it carries; its law must not depend on the
        estimate, start.py)."""
        self._first_k = None if first_t is None else int(round(first_t / self.P))
        self._first_early = bool(early) and self._first_k is not None
        self._thread = threading.Thread(target=self._run, name="setpoints", daemon=True)
        self._thread.start()
        return self._thread

    def stop(self):
        self._stop.set()

    # ------------------------------------------------------------------ the thread
    def _law_for(self, t):
        """The law of tick t (the rendezvous switch included), or None when the exit is over."""
        with self._lock:
            if self._next is not None and t >= self._next[0] - _EPS:
                self._law, self._next = self._next[1], None
            if self._exit is not None and self.exit_t0 is None:
                t_rdv = self._exit[0](t)
                if t_rdv is not None and t >= t_rdv - _EPS:
                    self._law = self._exit[1](t)
                    self.exit_t0 = t
            if self.exit_t0 is not None and t >= self.exit_t0 + self._exit[2] - _EPS:
                self.done.set()
                return None
            return self._law

    def _run(self):
        state = {"k": None, "winch": -1e9, "sent_wall": time.monotonic()}
        while not self._stop.is_set():
            with self._lock:
                law = self._law
            if law is not None and law.wall_clocked:
                self._tick_wall_clocked(state, law)
                continue
            if self.done.is_set():
                time.sleep(0.01)
                continue
            k = self._next_tick(state)
            if k is None:
                continue
            if not self.schedule.admit(k * self.P, self.P):
                self.schedule.wait(0.002)       # lockstep: the sim waits here while a plan is decided
                continue
            self._tick(state, k)

    def _tick_wall_clocked(self, state, law):
        """No vehicle clock: advance the stamps with wall time, send the law's (held) setpoint."""
        sp_rate = law.update(None, None)
        if sp_rate is not None:
            state["k"] = (state["k"] or 0) + 1
            s, _ = sp_rate
            self.link.send_attitude(state["k"] * self.P, s.q, s.thrust)
        time.sleep(self.P)

    def _newest_due(self, t):
        """Index of the newest tick due at vehicle time t: the largest k with k P - L < t."""
        return math.ceil((t + self.L) / self.P - 1e-6) - 1

    def _next_tick(self, state):
        """The index of the next tick to send (module docstring), or None (waited for the clock)."""
        t = self.link.t_sim
        if t is None:
            self.link.wait_clock(-math.inf, 0.02)
            return None
        due = self._newest_due(t)
        last = state["k"]
        if last is None:
            if self._first_early:
                return self._first_k
            if self._first_k is None:
                return due
            last = self._first_k - 1
        nxt = last + 1
        if nxt <= due:
            return nxt if self.lockstep and (due - nxt) * self.P < MAX_BEHIND_S else due
        # not due.  Under lockstep the sim may be waiting for us while its telemetry was lost (it runs
        # only one period past our newest stamp): after nudge_s of wall time, send it anyway; not
        # before the vehicle clock reaches the first tick (GUIDED: until then the sim runs in real
        # time, it waits for no one; the first tick went early, ``start``)
        if self.lockstep and state["k"] is not None and time.monotonic() - state["sent_wall"] > self.cfg.nudge_s \
                and nxt * self.P <= t + self.cfg.max_lead_s \
                and (self._first_k is None or t >= self._first_k * self.P - _EPS):
            self.nudges += 1
            return nxt
        self.link.wait_clock(t, 0.02)
        return None

    def _estimate_for(self, stamp):
        """The newest estimate made at or before stamp - L (the newest one if none is that old)."""
        e = self.est.at(stamp - self.L)
        return e if e is not None else self.est.latest

    def _compute(self, stamp, est):
        """(setpoint, rate) of the law for the tick; the last one if the law fails (recorded); None
        when the exit is over."""
        law = self._law_for(stamp)
        if law is None:
            return None
        if law is not self._active:
            if self._active is not None:
                self._active.exit(stamp)
            law.enter(stamp)
            self._active = law
        try:
            if self.predict is not None:
                est = self.predict(est, stamp, with_plan=law.name == "plan")
            return law.update(stamp, est)
        except Exception as exc:  # never let the stream die; hold what we had
            self.rec.failsafe(f"setpoint computation failed at t={stamp:.2f}: {exc!r}")
            return self.last_setpoint

    def _tick(self, state, k):
        stamp = k * self.P
        est = self._estimate_for(stamp)
        if self._monitor is not None:
            try:
                self._monitor(stamp, est)
            except Exception as exc:  # a detector's bug must not stop the setpoints
                self.rec.failsafe(f"tick monitor failed at t={stamp:.2f}: {exc!r}")
        out = self._compute(stamp, est)
        if out is None:
            if not self.done.is_set():
                time.sleep(0.01)
            return
        s, rate = out
        # the throttle is known before the vehicle can fly it (the observer integrates with it)
        self.est.command_throttle(stamp, s.thrust)
        with self._lock:
            self._last = (s, rate)
        if stamp - state["winch"] >= self.Pw - 1e-9 and not self._winch_off.is_set():
            self.link.send_winch_rate(rate)      # before the setpoint it takes effect with (lockstep)
            state["winch"] = stamp
        if self.latency is not None:
            self.latency.poll()
        self.link.send_attitude(stamp, s.q, s.thrust)
        state["sent_wall"] = time.monotonic()
        self.last_sent = (stamp, state["sent_wall"])
        self.rec.setpoints.append((stamp, s.roll, s.pitch, s.yaw, s.thrust, rate))
        self.rec.setpoint_count += 1
        state["k"] = k
