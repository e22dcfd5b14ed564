"""The vehicle's limits and parameters, as the companion finds them and as it hands them back (issue 14).

At connect (:meth:`VehicleParams.at_connect`, INIT, before any plan): the parameters the companion may
change or must respect are read (``WATCHED``: the pitch, roll and airspeed limits and, ``lockstep``,
LS_GRACE / LS_PERIOD) and kept as ``before``; the vehicle's pitch limits LIM_PITCH_MIN/MAX are compared
with the planner's envelope (scenario ``planner.pitch_min_deg`` / ``pitch_max_deg``) plus
``companion.pitch_margin_deg``:
  * inside the vehicle's limits: nothing changes;
  * wider, with the scenario's ``companion.adapt_pitch_limits = true``: the scenario asks for wider
    limits; they are set now, before the flight (companion/flight/vehicle_setup.py then finds
    nothing to widen) and announced by STATUSTEXT and on the console;
  * wider, with ``adapt_pitch_limits = false``: the planner is narrowed to the vehicle's limits
    (:func:`narrow_pitch`: the pitch path constraint's bounds), announced the same way.
The other limits are never widened: the planner plans inside min(aircraft, vehicle):
  * bank: LIM_ROLL_DEG (the vehicle clips the body roll φ of GUIDED setpoints to it) below what the
    planner's bound on the velocity roll μ allows (``aircraft.mu_max_deg``): :func:`narrow_bank` bounds μ
    so that φ stays within LIM_ROLL_DEG.  With no sideslip (C_body<-NED = R2(α) R1(μ) R2(γ) R3(χ), as
    companion/setpoints.py) the body's roll and pitch satisfy sin φ cos θ = sin μ cos γ, so
    |sin φ| ≤ |sin μ| / cos θ_max on the planner's pitch envelope |θ| ≤ θ_max: the bound is
    |μ| ≤ asin(sin(LIM_ROLL_DEG) cos θ_max);
  * airspeed: ArduPlane's AIRSPEED_MIN / AIRSPEED_MAX [m/s] inside the aircraft's speed_min_mps /
    speed_max_mps: :func:`narrow_airspeed` (the airspeed path constraint of planner/ocp.py, which is
    air-relative, less planner.airspeed_margin_mps as before).  The setpoint laws use the same limits
    (companion/flight/laws.py ``Airframe.use_vehicle_airspeed``, from ``before`` in the supervisor at
    connect): FollowPlan's airspeed guard and the exit's throttle; the aircraft's, with a logged note,
    if the vehicle did not answer AIRSPEED_MIN/MAX.
These narrowings change only bounds the solver is given at each solve (the state bounds of μ, the rows'
lbg/ubg), in every Planner of the backend (its first-plan mesh, that mesh's coarse starts and the in-flight
replan mesh) and the backend's clip of the initial state: the NLP is not rebuilt.  Each is announced by
STATUSTEXT and on the console.  A vehicle whose limits leave the planner no room (an airspeed band narrower
than twice the margin) is announced and the planner keeps the aircraft's.

Hand-back (:meth:`VehicleParams.restore`, after the flight, LOITER): every watched parameter the
companion set (``FlightRecord.vehicle_params``) is set back to ``before``, and announced; what could not be
restored is a failsafe entry.  Nothing is sent to a vehicle that restarted (it is not the vehicle that was
set up).
"""
from __future__ import annotations

import math

import numpy as np

from .link import CommandRefused
from .planner.airspeed_funnel import AIRSPEED_ROW

__all__ = ["VehicleParams", "narrow_pitch", "narrow_bank", "narrow_airspeed"]

PITCH = ("LIM_PITCH_MIN", "LIM_PITCH_MAX")
ROLL = "LIM_ROLL_DEG"
AIRSPEED = ("AIRSPEED_MIN", "AIRSPEED_MAX")      # ArduPlane's names [m/s] (ARSPD_FBW_MIN/MAX before 4.5)
LOCKSTEP = ("LS_GRACE", "LS_PERIOD")
WATCHED = PITCH + (ROLL,) + AIRSPEED + LOCKSTEP
RESTORE_TIMEOUT_S = 3.0                          # the last try's wait for a restored parameter's echo [s wall] (restore)
PITCH_ROW = "pitch_attitude"
MU_STATE = "mu"


def planners(backend):
    """Every Planner of ``backend`` with a transcription: the first plan's, its coarse starts', the replans'."""
    out = []
    for pl in (getattr(backend, "pl", None), getattr(getattr(backend, "pl", None), "coarse", None),
               getattr(backend, "coarse", None)):
        if pl is not None and getattr(pl, "tr", None) is not None and all(pl is not q for q in out):
            out.append(pl)
    return out


def _rows(tr, prefix):
    return np.array([i for i, n in enumerate(tr.g_names) if str(n).startswith(prefix)], int)


def _narrow_rows(tr, rows, lo, hi):
    """lbg/ubg of ``rows`` (each the constraint divided by its scale) narrowed to [lo, hi] in the
    constraint's own unit; never widened."""
    sc = tr.g_scale[rows]
    tr.lbg[rows] = np.maximum(tr.lbg[rows], lo / sc)
    tr.ubg[rows] = np.minimum(tr.ubg[rows], hi / sc)


def narrow_pitch(backend, lo_deg, hi_deg) -> bool:
    """Narrow the planners' body-pitch path constraint (sin θ_b, planner/ocp.py) to [lo_deg, hi_deg]
    (never widened); False if there are no such rows."""
    done = False
    for pl in planners(backend):
        rows = _rows(pl.tr, PITCH_ROW)
        if rows.size:
            _narrow_rows(pl.tr, rows, math.sin(math.radians(lo_deg)), math.sin(math.radians(hi_deg)))
            done = True
    return done


def pitch_bound_deg(planner) -> float | None:
    """θ_max = the largest |body pitch| [deg] the planner's pitch rows allow, or None without them."""
    rows = _rows(planner.tr, PITCH_ROW)
    if rows.size == 0:
        return None
    sc = planner.tr.g_scale[rows]
    s = np.clip(np.concatenate([np.abs(planner.tr.lbg[rows] * sc), np.abs(planner.tr.ubg[rows] * sc)]), 0.0, 1.0)
    return math.degrees(math.asin(float(s.max())))


def bank_for_roll_deg(roll_deg, pitch_max_deg) -> float:
    """The largest |μ| [deg] whose body roll stays within ``roll_deg`` at any |θ| ≤ ``pitch_max_deg``
    (module docstring: sin φ cos θ = sin μ cos γ)."""
    return math.degrees(math.asin(math.sin(math.radians(roll_deg)) * math.cos(math.radians(pitch_max_deg))))


def narrow_bank(backend, roll_deg) -> float | None:
    """Bound the planners' μ so that the body roll stays within ``roll_deg`` on each planner's pitch
    envelope (module docstring); returns the smallest μ bound set [deg], None if no planner has μ."""
    mu_deg = None
    for pl in planners(backend):
        names = [v.name for v in pl.tr.ocp.states]
        if MU_STATE not in names:
            continue
        k = names.index(MU_STATE)
        theta = pitch_bound_deg(pl)
        m = bank_for_roll_deg(roll_deg, 0.0 if theta is None else theta)
        mu_deg = m if mu_deg is None else min(mu_deg, m)
        pl.tr.xlb[k] = max(pl.tr.xlb[k], -math.radians(m))
        pl.tr.xub[k] = min(pl.tr.xub[k], math.radians(m))
    if mu_deg is not None and hasattr(backend, "bank_max_deg"):
        backend.bank_max_deg = min(backend.bank_max_deg, mu_deg)
    return mu_deg


def airspeed_inside(aircraft, margin_mps, lo_mps, hi_mps):
    """(lo, hi) [m/s]: the vehicle's airspeed limits inside the aircraft's speed_min/max_mps (never
    widened), or None if the band left is not wider than twice ``margin_mps`` (nothing to plan or fly in)."""
    lo, hi = max(lo_mps, aircraft.speed_min_mps), min(hi_mps, aircraft.speed_max_mps)
    return None if hi - lo <= 2 * margin_mps else (lo, hi)


def narrow_airspeed(backend, lo_mps, hi_mps) -> bool:
    """Narrow the planners' airspeed path constraint to [lo_mps, hi_mps] less planner.airspeed_margin_mps
    (never widened); False (nothing changed) without such rows or if the band left is not wider than
    twice the margin."""
    pls = [pl for pl in planners(backend) if _rows(pl.tr, AIRSPEED_ROW).size]
    if not pls:
        return False
    m = pls[0].scenario.planner.airspeed_margin_mps
    inside = airspeed_inside(pls[0].scenario.aircraft, m, lo_mps, hi_mps)
    if inside is None:
        return False
    lo, hi = inside
    for pl in pls:
        _narrow_rows(pl.tr, _rows(pl.tr, AIRSPEED_ROW), lo + m, hi - m)
    if hasattr(backend, "airspeed_limits_mps"):
        a, b = backend.airspeed_limits_mps
        backend.airspeed_limits_mps = (max(a, lo), min(b, hi))
    return True


class VehicleParams:
    """The watched parameters (module docstring): ``before`` name -> value read at connect."""

    def __init__(self, link, say, text):
        self.link, self.say, self.text = link, say, text
        self.before = {}

    def at_connect(self, scenario, settings, backend, rec, lockstep=False):
        for name in WATCHED if lockstep else WATCHED[:-len(LOCKSTEP)]:
            v = self.link.param_get(name, timeout_s=0.4, retries=1)
            if v is not None:
                self.before[name] = v
        rec.vehicle_params_before = dict(self.before)
        self._pitch(scenario, settings, backend, rec)
        self._bank(scenario, backend)
        self._airspeed(scenario, backend)

    def _pitch(self, scenario, settings, backend, rec):
        if not all(n in self.before for n in PITCH):
            self._tell(f"vehicle limits unknown (no {'/'.join(PITCH)}): the planner keeps its envelope")
            return
        vmin, vmax = self.before[PITCH[0]], self.before[PITCH[1]]
        pl, m = scenario.planner, settings.pitch_margin_deg
        want_min, want_max = pl.pitch_min_deg - m, pl.pitch_max_deg + m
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

    def _bank(self, scenario, backend):
        """The planner's bank inside LIM_ROLL_DEG (module docstring), after the pitch envelope is final."""
        roll = self.before.get(ROLL)
        if roll is None or roll >= scenario.aircraft.mu_max_deg:
            return
        mu = narrow_bank(backend, roll)
        if mu is None:
            self._tell(f"LIM_ROLL {roll:g} < planner bank {scenario.aircraft.mu_max_deg:g} deg (not narrowed)")
        else:
            self._tell(f"planner bank held to {mu:.1f} deg: LIM_ROLL {roll:g}")

    def _airspeed(self, scenario, backend):
        """The planner's airspeed inside AIRSPEED_MIN/MAX where they are narrower than the aircraft's."""
        if not all(n in self.before for n in AIRSPEED):
            return
        ac = scenario.aircraft
        vlo, vhi = self.before[AIRSPEED[0]], self.before[AIRSPEED[1]]
        if vlo <= ac.speed_min_mps and vhi >= ac.speed_max_mps:
            return
        lo, hi = max(vlo, ac.speed_min_mps), min(vhi, ac.speed_max_mps)
        if narrow_airspeed(backend, lo, hi):
            self._tell(f"planner airspeed held to AIRSPEED {lo:g}..{hi:g} m/s")
        else:
            self._tell(f"AIRSPEED {vlo:g}..{vhi:g} m/s leaves the planner no room: planned in "
                       f"{ac.speed_min_mps:g}..{ac.speed_max_mps:g}")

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
                # RESTORE_TIMEOUT_S: after the flight the sim runs free (LOITER, no lockstep gate), at --speed 0
                # many times real time, and its answer can queue behind that telemetry for over a second
                self.link.param_set(name, v0, timeout_s=RESTORE_TIMEOUT_S)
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
