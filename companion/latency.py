"""Link latency: how far the vehicle's clock runs ahead of the newest telemetry the companion has.

A setpoint computed from telemetry stamped t_seen (``Link.t_sim``, the newest vehicle time seen)
reaches the vehicle when its clock reads t_seen + L, where L [s of sim time] is the downlink
latency, the age of the newest sample and the uplink latency together.  L is measured with
MAVLink TIMESYNC (docs/protocol.md): the companion sends a request with ``ts1`` = t_seen [ns] and
``tc1`` = 0; the vehicle answers with ``tc1`` = its clock when the request arrived [ns] and ``ts1``
echoed, so one answer is one sample

    L_k = (tc1 - ts1) * 1e-9                                        [s of sim time]

in sim time on both sides, whatever the pacing (real time, faster, lockstep).  Every sample is at
least the true L (t_seen cannot be newer than what the vehicle had sent; the vehicle's clock only
advances while a request travels), so the estimate is the *smallest* of the last ``window``
samples (the sample least inflated by queueing), and it follows a latency that changes within
``window`` x ``period_s`` of sim time.  Samples outside [-STAMP_ROUNDING_S, ``max_s``] (an answer to
someone else's request, a restarted vehicle) are ignored, those just under 0 (a request stamped with a
time_boot_ms rounded up past the vehicle's clock) taken as 0; so are answers whose ``ts1`` this
companion did not send.

    lat = LinkLatency(link)            # link.subscribers gets lat.feed
    lat.poll()                         # from the setpoint thread, before each setpoint: a request
                                       # every ``period_s`` of vehicle time (or poll(other period))
    lat.wait_first(timeout_s)          # before the flight: poll until a first answer (or the timeout)
    lat.burst(n)                       # n requests, each sent from ``feed`` on the next vehicle message
                                       # stamped later than the last request (ts1 = that stamp)
    lat.estimate_s                     # L [s] (0 before the first answer)
    lat.vehicle_now()                  # t_seen + L: the vehicle time a setpoint sent now takes effect
    lat.whole_periods(P)               # L in whole periods P
    lat.whole_periods(P, smallest=True)  # ... from the smallest answer so far (the streamer's lag, streamer.py)

``whole_periods``: n = ceil(L / P - 1/4), at least 0: a sample inflated by up to a quarter period
over a whole number of periods (the vehicle's clock advanced while the request travelled, its
time stamps rounded to the millisecond) counts as that number, so that the same latency gives the
same n from one flight to the next.

``burst``: a request polled from another thread carries the newest stamp seen, which has aged by
however long ago it came (up to a telemetry period, and more on a loaded host): a wall-time quantity.
A burst request is sent from the receive thread the moment a newer stamp arrives (``feed`` first
among the link's subscribers), and only on a message handled with no more of the vehicle's bytes
waiting behind it (companion/link.py ``_rx_backlog``: a receive thread that is behind the vehicle, on
a loaded host, handles every message late — by 0.2-0.4 s in one flight at load ~35, all 16 answers of
a burst inflated by that), so its sample is L itself unless the host delayed that round trip;
the smallest of a burst is then L, the same from one flight to the next (the streamer's lag, fixed
before GUIDED from a burst, flight/start.py ``fix_lag``).  That lag is counted from the smallest
answer so far (``smallest_s``: every answer is at least L), not from the rolling window: the last 16
answers before GUIDED are mostly polled ones, inflated by the stamp's age on a loaded host (a lag
fixed from that window was 0.06 s in one flight and 0.12 s in the next, the same scenario under
lockstep: another flight).  The burst's answers are also kept apart (``burst_samples``, recorded).

Thread-safe: ``feed`` runs on the link's receive thread, the rest on others.
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque

from .link import vehicle_stamp_s

__all__ = ["LinkLatency"]

STAMP_ROUNDING_S = 1e-3     # telemetry stamps are whole ms: a request may be up to this ahead of the clock


class LinkLatency:
    """TIMESYNC latency of one link (module docstring)."""

    def __init__(self, link, period_s=0.25, window=16, max_s=2.0, vehicle_sysid=1):
        self.link = link
        self.period_s = float(period_s)
        self.max_s = float(max_s)
        self.vsys = vehicle_sysid
        self._lock = threading.Lock()
        self._window = deque(maxlen=int(window))
        self._pending = deque(maxlen=64)      # ts1 [ns] of requests not yet answered
        self._last_request_t = None           # vehicle time [s] of the last request
        self.samples = []                     # (t_seen [s], L_k [s]) of every accepted answer
        self.requests = 0
        self._burst = 0                       # requests still to send on arrivals (``burst``)
        self._burst_ts1 = set()               # ts1 [ns] of the burst's requests
        self.burst_samples = []               # L_k [s] of the burst's answers
        self.burst_stale = 0                  # messages a burst request was not sent on (``Link`` backlog)

    # ------------------------------------------------------------------ requests
    def poll(self, period_s=None):
        """Send a TIMESYNC request if ``period_s`` (default: the instance's) of vehicle time passed since
        the last one."""
        t = self.link.t_sim
        if t is None:
            return False
        period_s = self.period_s if period_s is None else float(period_s)
        if self._last_request_t is not None and t - self._last_request_t < period_s - 1e-9:
            return False
        self._request(t)
        return True

    def _request(self, t, burst=False):
        ts1 = int(round(t * 1e9))
        with self._lock:
            self._pending.append(ts1)
            if burst:
                self._burst_ts1.add(ts1)
            self._last_request_t = t
            self.requests += 1
        self.link.send_timesync(ts1)

    def burst(self, count):
        """Send ``count`` requests from ``feed``, one on each vehicle message stamped later than the
        last request (module docstring); a later call replaces what is left of an earlier burst."""
        with self._lock:
            self._burst = int(count)

    @property
    def burst_left(self) -> int:
        """Requests of the burst not yet sent."""
        with self._lock:
            return self._burst

    def wait_first(self, timeout_s):
        """Poll until a first answer arrives or ``timeout_s`` of wall time passes; True if one did."""
        t_end = time.monotonic() + float(timeout_s)
        while not self.samples and time.monotonic() < t_end:
            self.poll()
            time.sleep(0.02)
        return bool(self.samples)

    # ------------------------------------------------------------------ answers
    def feed(self, msg):
        """One MAVLink message; a TIMESYNC answer from the vehicle to one of our requests adds a sample;
        during a burst a vehicle message stamped later than the last request sends the next request."""
        if msg.get_srcSystem() != self.vsys:
            return None
        typ = msg.get_type()
        if typ != "TIMESYNC":
            if self._burst > 0:
                if getattr(msg, "_rx_backlog", False):     # stale: the receive thread is behind
                    self.burst_stale += 1
                else:
                    self._burst_request(vehicle_stamp_s(msg))
            return None
        if msg.tc1 == 0:
            return None
        ts1 = int(msg.ts1)
        with self._lock:
            if ts1 not in self._pending:
                return None
            self._pending.remove(ts1)
            sample = (int(msg.tc1) - ts1) * 1e-9
            if not -STAMP_ROUNDING_S <= sample <= self.max_s:
                return None
            sample = max(sample, 0.0)
            self._window.append(sample)
            self.samples.append((ts1 * 1e-9, sample))
            if ts1 in self._burst_ts1:
                self._burst_ts1.discard(ts1)
                self.burst_samples.append(sample)
        return sample

    def _burst_request(self, t):
        if t is None:
            return
        with self._lock:
            if self._burst <= 0 or (self._last_request_t is not None and t <= self._last_request_t + 1e-9):
                return
            self._burst -= 1
        self._request(t, burst=True)

    @property
    def estimate_s(self) -> float:
        """The latency L [s of sim time]: the smallest recent sample (0 before any)."""
        with self._lock:
            return min(self._window) if self._window else 0.0

    def vehicle_now(self):
        """The vehicle time [s] a setpoint sent now takes effect at (None before any telemetry)."""
        t = self.link.t_sim
        return None if t is None else t + self.estimate_s

    @property
    def smallest_s(self) -> float:
        """The smallest answer so far [s of sim time] (0 before any): every answer is at least L."""
        with self._lock:
            return min(x for _, x in self.samples) if self.samples else 0.0

    def whole_periods(self, period_s, smallest=False) -> int:
        """The latency (``estimate_s``, or with ``smallest`` ``smallest_s``) in whole periods of
        ``period_s`` [s] (module docstring; 0 before any answer)."""
        est = self.smallest_s if smallest else self.estimate_s
        return max(0, math.ceil(est / float(period_s) - 0.25))

    def summary(self) -> dict:
        """For the flight record: requests, answers, the estimate and the samples' spread [s]."""
        with self._lock:
            s = [x for _, x in self.samples]
            est = min(self._window) if self._window else 0.0
            b = sorted(self.burst_samples)
        burst = {"burst_answers": len(b), "burst_stale": self.burst_stale}
        if b:
            burst.update(burst_min_s=b[0], burst_median_s=b[len(b) // 2], burst_max_s=b[-1])
        if not s:
            return {"requests": self.requests, "answers": 0, "estimate_s": est, **burst}
        s_sorted = sorted(s)
        return {"requests": self.requests, "answers": len(s), "estimate_s": est,
                "min_s": s_sorted[0], "median_s": s_sorted[len(s) // 2], "max_s": s_sorted[-1], **burst}
