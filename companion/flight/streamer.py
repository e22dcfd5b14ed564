"""The setpoint thread: one SET_ATTITUDE_TARGET per tick of the vehicle clock, a winch command every
1/winch_hz, computed by the law that flies (laws.py) and never waiting for the solver.

Ticks: for every k/P of sim time (P = 1/``setpoint_hz``) past the vehicle clock (``Link.t_sim``) the
streamer claims the tick from the schedule (schedule.py ``admit``: under lockstep a gate may hold it
while a plan is being decided — the sim waits for setpoints), computes (attitude, winch rate) with the
law, sends them stamped with the tick, tells the estimator the throttle it commanded and records them.
Lockstep nudge: with no newer vehicle time for ``nudge_s`` of wall time the next tick is sent anyway
(at most ``max_lead_s`` ahead), so lost telemetry cannot stall a sim that waits for us.  A
``wall_clocked`` law (Hold) is stamped on wall time instead.  A law that raises is recorded and the
last setpoint is held.

Interface (thread-safe): ``use(law, from_t=None)`` (the supervisor's choice of law, from tick
``from_t`` on), ``stop_winch()``, ``stop()``, ``last_setpoint``.
"""
from __future__ import annotations

import math
import threading
import time

from .laws import Hold

__all__ = ["Streamer"]


class Streamer:
    def __init__(self, link, estimator, schedule, record, settings, lockstep=False):
        self.link, self.est, self.schedule, self.rec = link, estimator, schedule, record
        self.cfg = settings
        self.lockstep = bool(lockstep)
        self.P = 1.0 / settings.setpoint_hz
        self.Pw = 1.0 / settings.winch_hz
        self._lock = threading.Lock()
        self._law = None
        self._next = None                # (from_t, law): takes over at the first tick >= from_t
        self._active = None              # the law that computed the last tick (enter/exit calls)
        self._last = None                # (AttitudeSetpoint, rate) last sent
        self._stop = threading.Event()
        self._winch_off = threading.Event()
        self._thread = None

    # ------------------------------------------------------------------ interface
    def use(self, law, from_t=None):
        """Fly ``law`` from now on, or (``from_t`` [s sim]) from the first tick at or after from_t."""
        with self._lock:
            if from_t is None:
                self._law, self._next = law, None
            else:
                self._next = (from_t, law)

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

    def start(self):
        self._thread = threading.Thread(target=self._run, name="setpoints", daemon=True)
        self._thread.start()
        return self._thread

    def stop(self):
        self._stop.set()

    # ------------------------------------------------------------------ the thread
    def _law_for(self, t):
        with self._lock:
            if self._next is not None and t >= self._next[0] - 1e-9:
                self._law, self._next = self._next[1], None
            return self._law

    def _run(self):
        state = {"stamp": -1.0, "winch": -1e9, "sent_wall": time.monotonic()}
        while not self._stop.is_set():
            with self._lock:
                law = self._law
            if law is not None and law.wall_clocked:
                self._tick_wall_clocked(state, law)
                continue
            stamp = self._next_stamp(state)
            if stamp is None:
                continue
            if not self.schedule.admit(stamp, self.P):
                self.schedule.wait(0.002)       # lockstep: the sim waits here while a plan is decided
                continue
            self._tick(state, stamp)

    def _tick_wall_clocked(self, state, law):
        """No vehicle clock: advance the stamps with wall time, send the law's (held) setpoint."""
        sp_rate = law.update(None, None)
        if sp_rate is not None:
            state["stamp"] += self.P
            s, _ = sp_rate
            self.link.send_attitude(state["stamp"], s.q, s.thrust)
        time.sleep(self.P)

    def _next_stamp(self, state):
        """The next tick past the vehicle clock, the lockstep nudge, or None (waited for the clock)."""
        t = self.link.t_sim
        stamp = (math.floor(t / self.P + 1e-9) + 1) * self.P
        if stamp > state["stamp"] + 1e-9:
            return stamp
        # no newer vehicle time.  Under lockstep the sim may be waiting for us while its telemetry
        # was lost (it runs only one period past our newest stamp): after nudge_s of wall time,
        # send the next tick anyway (at most max_lead_s ahead)
        if self.lockstep and time.monotonic() - state["sent_wall"] > self.cfg.nudge_s \
                and state["stamp"] + self.P <= t + self.cfg.max_lead_s:
            return state["stamp"] + self.P
        self.link.wait_clock(t, 0.02)
        return None

    def _compute(self, stamp):
        """(setpoint, rate) of the law for the tick; the last one if the law fails (recorded)."""
        law = self._law_for(stamp)
        if law is not self._active:
            if self._active is not None:
                self._active.exit(stamp)
            law.enter(stamp)
            self._active = law
        try:
            return law.update(stamp, self.est.latest)
        except Exception as exc:  # never let the stream die; hold what we had
            self.rec.failsafe(f"setpoint computation failed at t={stamp:.2f}: {exc!r}")
            return self.last_setpoint

    def _tick(self, state, stamp):
        out = self._compute(stamp)
        if out is None:
            time.sleep(0.01)
            return
        s, rate = out
        self.link.send_attitude(stamp, s.q, s.thrust)
        state["sent_wall"] = time.monotonic()
        self.est.command_throttle(stamp, s.thrust)
        with self._lock:
            self._last = (s, rate)
        if stamp - state["winch"] >= self.Pw - 1e-9 and not self._winch_off.is_set():
            self.link.send_winch_rate(rate)
            state["winch"] = stamp
        self.rec.setpoints.append((stamp, s.roll, s.pitch, s.yaw, s.thrust, rate))
        self.rec.setpoint_count += 1
        state["stamp"] = stamp
