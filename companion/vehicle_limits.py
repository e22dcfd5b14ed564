"""The vehicle's limits and parameters, as the companion finds them and as it hands them back (issue 14).

At connect (:meth:`VehicleParams.at_connect`, INIT, before any plan): the parameters the companion may
change are read (``WATCHED``: the pitch and roll limits and, ``lockstep``, LS_GRACE / LS_PERIOD) and
kept as ``before``; the vehicle's pitch limits LIM_PITCH_MIN/MAX are compared with the planner's
envelope (scenario ``planner.pitch_min_deg`` / ``pitch_max_deg``) plus ``companion.pitch_margin_deg``:
  * inside the vehicle's limits: nothing changes;
  * wider, with the scenario's ``companion.adapt_pitch_limits = true``: the scenario asks for wider
    limits; they are set now, before the flight (companion/flight/vehicle_setup.py then finds
    nothing to widen) and announced by STATUSTEXT and on the console;
  * wider, with ``adapt_pitch_limits = false``: the planner is narrowed to the vehicle's limits
    (:func:`narrow_pitch`: the pitch path constraint's bounds), announced the same way.
LIM_ROLL_DEG below the aircraft's bank limit (``aircraft.mu_max_deg``) is announced (the vehicle clips
the bank; the planner's bank bound is fixed at its build).  The simulated vehicle has no airspeed-limit
parameters; the planner keeps the aircraft's ``speed_min_mps`` / ``speed_max_mps``.

Hand-back (:meth:`VehicleParams.restore`, after the flight, LOITER): every watched parameter the
companion set (``FlightRecord.vehicle_params``) is set back to ``before``, and announced; what could not be restored is a failsafe
entry.  Nothing is sent to a vehicle that restarted (it is not the vehicle that was set up).
"""
from __future__ import annotations

import math

import numpy as np

from .link import CommandRefused

__all__ = ["VehicleParams", "narrow_pitch"]

PITCH = ("LIM_PITCH_MIN", "LIM_PITCH_MAX")
WATCHED = PITCH + ("LIM_ROLL_DEG", "LS_GRACE", "LS_PERIOD")
PITCH_ROW = "pitch_attitude"


def narrow_pitch(backend, lo_deg, hi_deg) -> bool:
    """Narrow the planner's body-pitch path constraint to [lo_deg, hi_deg] (never widened); False if
    the planner has no such rows."""
    tr = getattr(getattr(backend, "pl", None), "tr", None)
    if tr is None:
        return False
    rows = np.array([i for i, n in enumerate(tr.g_names) if str(n).startswith(PITCH_ROW)], int)
    if rows.size == 0:
        return False
    pl = backend.pl.scenario.planner if hasattr(backend.pl, "scenario") else None
    lo0, hi0 = (pl.pitch_min_deg, pl.pitch_max_deg) if pl is not None else (-89.0, 89.0)
    lo, hi = max(lo_deg, lo0), min(hi_deg, hi0)
    s = math.sin
    # the rows hold sin(pitch) / scale: scale the bounds by the ratio of the sines
    tr.lbg[rows] = tr.lbg[rows] * (s(math.radians(lo)) / s(math.radians(lo0)))
    tr.ubg[rows] = tr.ubg[rows] * (s(math.radians(hi)) / s(math.radians(hi0)))
    return True


class VehicleParams:
    """The watched parameters (module docstring): ``before`` name -> value read at connect."""

    def __init__(self, link, say, text):
        self.link, self.say, self.text = link, say, text
        self.before = {}

    def at_connect(self, scenario, settings, backend, rec, lockstep=False):
        for name in WATCHED if lockstep else WATCHED[:3]:
            v = self.link.param_get(name, timeout_s=0.4, retries=1)
            if v is not None:
                self.before[name] = v
        rec.vehicle_params_before = dict(self.before)
        if not all(n in self.before for n in PITCH):
            self._tell(f"vehicle limits unknown (no {'/'.join(PITCH)}): the planner keeps its envelope")
            return
        vmin, vmax = self.before[PITCH[0]], self.before[PITCH[1]]
        pl, m = scenario.planner, settings.pitch_margin_deg
        want_min, want_max = pl.pitch_min_deg - m, pl.pitch_max_deg + m
        roll = self.before.get("LIM_ROLL_DEG")
        if roll is not None and roll < scenario.aircraft.mu_max_deg:
            self._tell(f"LIM_ROLL {roll:g} < planner bank {scenario.aircraft.mu_max_deg:g} deg")
        if want_min >= vmin and want_max <= vmax:
            return
        if settings.adapt_pitch_limits:
            lo, hi = max(-85.0, min(vmin, want_min)), min(85.0, max(vmax, want_max))
            try:
                self.link.param_set(PITCH[0], lo)
                self.link.param_set(PITCH[1], hi)
            except CommandRefused as exc:
                rec.failsafe(f"could not widen LIM_PITCH: {exc}")
                return
            rec.vehicle_params.update(LIM_PITCH_MIN=[vmin, lo], LIM_PITCH_MAX=[vmax, hi])
            self._tell(f"scenario widens LIM_PITCH {vmin:g}/{vmax:g} to {lo:g}/{hi:g}")
        elif narrow_pitch(backend, vmin, vmax):
            self._tell(f"planner pitch held to LIM_PITCH {vmin:g}/{vmax:g} deg")

    def restore(self, rec):
        """Set back every watched parameter the companion changed (``rec.vehicle_params``) to its value
        at connect (written, not read first: a read's late answer could be taken for the write's echo)."""
        if faults_restarted(self.link):
            return
        restored = []
        for name in list(rec.vehicle_params):
            if name not in self.before:
                continue
            v0 = self.before[name]
            try:
                self.link.param_set(name, v0)
                restored.append(f"{name} {v0:g}")
            except CommandRefused as exc:
                rec.failsafe(f"could not restore {name} to {v0:g}: {exc}")
        rec.vehicle_params_restored = restored
        if restored:
            self._tell("restored " + ", ".join(restored))

    def _tell(self, text):
        self.say(f"companion: {text}")
        self.text(text)


def faults_restarted(link) -> bool:
    return getattr(link, "restart_seen", None) is not None
