"""The flight record: everything the flight did, for companion/report.py to write.

Writers: the supervisor (phases, estimates, failsafes, exit), the replanner (replans, plans) and the
streamer (setpoints); each list has one writing thread, except ``failsafes``, which goes through
``failsafe`` (locked).  The record is always completed, whatever ends the flight.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FlightRecord"]


@dataclass
class FlightRecord:
    exit_reason: str = "not started"
    exit_code: int = 1
    phase_log: list = field(default_factory=list)        # (t_sim, phase)
    replans: list = field(default_factory=list)          # dicts (companion/flight/replanner.py)
    plans: list = field(default_factory=list)            # accepted PlanTables (first one first)
    estimates: list = field(default_factory=list)        # (t, zeta, tip, joint, tip_bias) at 10 Hz
    setpoints: list = field(default_factory=list)        # (t, roll, pitch, yaw, thrust, winch_rate)
    failsafes: list = field(default_factory=list)        # strings
    statustexts: list = field(default_factory=list)
    guided_t0: float = None
    guided_t1: float = None
    guided_wall: tuple = None
    setpoint_count: int = 0
    closest_est: dict = field(default_factory=dict)
    target: list = None
    open_loop: bool = False
    lockstep: bool = False
    t_rendezvous_planned: float = None
    vehicle_params: dict = field(default_factory=dict)   # name -> value set (or [old, new])
    vehicle_params_before: dict = field(default_factory=dict)   # name -> value at connect (companion/vehicle_limits.py)
    vehicle_params_restored: list = field(default_factory=list)  # "NAME value" set back at hand-back
    gcs_abort: list = None                               # [t_sim seen, mode] of a ground station's abort (companion/gcs.py)
    plan_pitch_range_deg: list = None
    t_start_s: float = None                              # sim time the first plan was launched from [s]
    monitor: dict = None                                 # faults.EnvelopeMonitor.summary() at the end
    ticks_nudged: int = 0                                # lockstep ticks sent without their estimate (lost telemetry)
    latency: dict = None                                 # companion/latency.py LinkLatency.summary()
    delivery: dict = None                                # deliver mode: the plan's timeline (companion/deliver/fly.py)
    observer: dict = None                                # the cable observer's kind and innovation statistics
    law_airspeed: dict = None                            # the laws' airspeed limits and band, their source (laws.Airframe)
    _lock: object = field(default_factory=threading.Lock, repr=False, compare=False)

    def facts(self):
        """The flight's own facts for companion.json (companion/report.py ``record_summary``)."""
        return {"t_start_s": self.t_start_s, "ticks_nudged": self.ticks_nudged, "observer": self.observer,
                "law_airspeed": self.law_airspeed}

    def failsafe(self, text):
        """Append one failsafe entry (from any thread)."""
        with self._lock:
            self.failsafes.append(text)

    def add_estimate(self, e):
        """An estimate seen by the supervisor: kept at 10 Hz; the closest estimated tip to the target."""
        d = float(np.linalg.norm(e.tip - np.asarray(self.target)))
        if d < self.closest_est.get("distance_m", math.inf):
            self.closest_est = {"distance_m": d, "t_s": e.t}
        if not self.estimates or e.t - self.estimates[-1][0] >= 0.1:
            b = e.tip_bias if e.tip_bias is not None else np.full(3, np.nan)
            self.estimates.append((e.t, e.zeta.copy(), e.tip.copy(), e.nodes[:, 1].copy(), b.copy()))
