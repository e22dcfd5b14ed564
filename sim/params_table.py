"""The vehicle's MAVLink parameter table (PARAM_REQUEST_LIST / _READ / PARAM_SET).

Every entry is a REAL32 parameter (MAV_PARAM_TYPE_REAL32) with a name of at most 16 characters,
a unit, its documented range [lo, hi], optionally a check of its meaning (``check(value)`` -> None,
or the reason it is refused: e.g. LIM_PITCH_MIN must stay below LIM_PITCH_MAX) and a getter/setter
acting on the live :class:`sim.vehicle.Vehicle` (and its runner, for the lockstep settings).  Values
outside the range, NaN or infinite values, or values the check refuses are not applied
(:meth:`ParamsTable.set_checked` says why, with a MAV_PARAM_ERROR code; the vehicle answers PARAM_ERROR
and the unchanged value, sim/mavlink_params.py).  A parameter without a documented range is read only.

Fixed entries (units):
    SYSID_THISMAV   vehicle system id (read only)                          [-]
    FS_TIMEOUT      GUIDED setpoint age that triggers LOITER                [s of sim time]
    LS_PERIOD       lockstep: sim may run this far past the newest setpoint [s of sim time]
    LS_GRACE        lockstep: wall time waited for a silent companion       [s of wall time]
    WINCH_RATE_MAX  reel speed limit                                        [m/s]
    WINCH_ACC_MAX   reel acceleration limit                                 [m/s^2]
    WINCH_LEN_MIN   shortest upper link l1                                  [m]
    WINCH_LEN_MAX   longest upper link l1                                   [m]
    WIND_N, WIND_E, WIND_D   mean wind, velocity of the air in NED          [m/s]
    SIM_TLM_DROP    fault injection: fraction of companion-link sends lost  [-] (only with a companion link)
    SIM_TLM_LAT     fault injection: latency added on the companion link    [s of sim time] (idem)
    SIM_WINCH_STALL fault injection: 1 = winch drum stalled now, 0 = free   [-]
    LOITER_ALT      LOITER altitude, 0 = the altitude at entry; read every step [m above the local origin]
    ARMING_CHECK    1 = the pre-arm check runs (ARM refused while it fails), 0 = skipped [-]
                    (ArduPilot's name and meaning of 1; only with the endpoint's status, sim/mavlink_status.py)
plus one entry per autopilot gain (``autopilot.gains``: name -> float) with its range from
:data:`GAIN_RANGES` (a gain missing there is read only).  A negative limit is not a limit: bank and
pitch limits, integrator limits and gains are >= 0 (LIM_PITCH_MIN <= 0), THR_MIN < THR_MAX,
LIM_PITCH_MIN < LIM_PITCH_MAX, AIRSPEED_MIN < AIRSPEED_MAX [m/s; ArduPlane's names, the aircraft file's
speed limits unless set], 1 m <= |WP_LOITER_RAD| (its sign is the direction).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

MAX_NAME = 16
# MAV_PARAM_ERROR codes (common.xml)
OK, DOES_NOT_EXIST, OUT_OF_RANGE, READ_ONLY = 0, 1, 2, 5
# documented ranges that also bound MAV_CMD_DO_WINCH (sim/mavlink_commands.py): the winch's physical envelope
WINCH_RATE_RANGE_MPS = (0.01, 50.0)
WINCH_ACCEL_RANGE_MPS2 = (0.01, 50.0)
WINCH_LENGTH_RANGE_M = (1.0, 1.0e4)

# documented range of each autopilot gain / limit (sim/autopilot.py DEFAULT_GAINS: meaning and units)
GAIN_RANGES = {
    "RLL2SRV_P": (0.0, 20.0), "RLL2SRV_I": (0.0, 10.0), "RLL2SRV_D": (0.0, 10.0), "RLL2SRV_IMAX": (0.0, 1.0),
    "PTCH2SRV_P": (0.0, 20.0), "PTCH2SRV_I": (0.0, 10.0), "PTCH2SRV_D": (0.0, 10.0), "PTCH2SRV_IMAX": (0.0, 1.0),
    "YAW2SRV_SLIP": (0.0, 20.0), "YAW2SRV_INT": (0.0, 20.0), "YAW2SRV_DAMP": (0.0, 10.0),
    "YAW2SRV_RLL": (0.0, 3.0), "YAW2SRV_PFF": (0.0, 3.0), "YAW2SRV_IMAX": (0.0, 1.0),
    "SCALING_SPEED": (5.0, 200.0),          # [m/s]
    "LIM_ROLL_DEG": (1.0, 89.0),            # [deg]
    "LIM_PITCH_MAX": (0.0, 89.0),           # [deg]
    "LIM_PITCH_MIN": (-89.0, 0.0),          # [deg]
    "LIM_AOA_DEG": (1.0, 30.0),             # [deg]
    "HDG2RLL_P": (0.0, 10.0), "ALT_HOLD_P": (0.0, 10.0),
    "CLMB_MAX": (0.1, 50.0),                # [m/s]
    "CLMB_ACC": (0.05, 20.0),               # [m/s^2]
    "CLMB_P": (0.0, 2.0), "CLMB_I": (0.0, 2.0), "SPD2THR_P": (0.0, 5.0), "SPD2THR_I": (0.0, 5.0),
    "THR_MIN": (0.0, 1.0), "THR_MAX": (0.0, 1.0),
    "WP_LOITER_RAD": (-1.0e5, 1.0e5),       # [m]; sign = direction, |R| >= 1 m (the autopilot's range)
    "LOIT_RAD_GAIN": (0.0, 10.0),
    "LOIT_TOW_FF": (0.0, 1.0),              # fraction of the measured cable force
    "AIRSPEED_MIN": (5.0, 150.0),           # [m/s] ArduPlane's airspeed limits (the vehicle warns outside them)
    "AIRSPEED_MAX": (5.0, 150.0),           # [m/s]
}


def _gain_checks(gains):
    """Checks of meaning between gains: name -> check(value) -> None or the reason it is refused."""
    def below(other, what):
        return lambda x: None if x < gains.get(other, math.inf) else f"must be below {other} ({what})"

    def above(other, what):
        return lambda x: None if x > gains.get(other, -math.inf) else f"must be above {other} ({what})"
    return {"LIM_PITCH_MIN": below("LIM_PITCH_MAX", "pitch limits"),
            "LIM_PITCH_MAX": above("LIM_PITCH_MIN", "pitch limits"),
            "THR_MIN": below("THR_MAX", "throttle limits"), "THR_MAX": above("THR_MIN", "throttle limits"),
            "AIRSPEED_MIN": below("AIRSPEED_MAX", "airspeed limits"),
            "AIRSPEED_MAX": above("AIRSPEED_MIN", "airspeed limits"),
            "WP_LOITER_RAD": lambda x: None if abs(x) >= 1.0 else "|radius| must be >= 1 m"}


@dataclass
class Param:
    name: str
    doc: str
    get: Callable[[], float]
    set: Callable[[float], None] | None
    lo: float = -math.inf
    hi: float = math.inf
    check: Callable[[float], str | None] | None = None

    @property
    def readonly(self) -> bool:
        return self.set is None


class ParamsTable:
    """Ordered table: ``names`` gives the index order used by PARAM_VALUE.param_index."""

    def __init__(self, params: list[Param]):
        for p in params:
            if not 0 < len(p.name) <= MAX_NAME:
                raise ValueError(f"param name {p.name!r} must have 1..{MAX_NAME} characters")
        self._list = list(params)
        self._by_name = {p.name: p for p in self._list}
        if len(self._by_name) != len(self._list):
            raise ValueError("duplicate param names")
        self.rejected = 0

    def __len__(self):
        return len(self._list)

    @property
    def names(self):
        return [p.name for p in self._list]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def by_index(self, i: int) -> Param | None:
        return self._list[i] if 0 <= i < len(self._list) else None

    def by_name(self, name: str) -> Param | None:
        return self._by_name.get(name)

    def value(self, name: str) -> float:
        return float(self._by_name[name].get())

    def set(self, name: str, value: float) -> tuple[bool, str]:
        """Try to set; returns (accepted, reason)."""
        error, why = self.set_checked(name, value)
        return error == OK, why

    def set_checked(self, name: str, value: float) -> tuple[int, str]:
        """Try to set; returns (MAV_PARAM_ERROR code, reason): (OK, "") when applied."""
        error, why = self._refusal(name, value)
        if error == OK:
            try:
                self._by_name[name].set(float(value))
            except (ValueError, ArithmeticError) as exc:
                error, why = OUT_OF_RANGE, f"{name}: {exc}"
        if error != OK:
            self.rejected += 1
        return error, why

    def _refusal(self, name, value) -> tuple[int, str]:
        p = self._by_name.get(name)
        if p is None:
            return DOES_NOT_EXIST, f"unknown param {name!r}"
        if p.readonly:
            return READ_ONLY, f"{name} is read only"
        try:
            v = float(value)
        except (TypeError, ValueError):
            return OUT_OF_RANGE, f"{name}: not a number"
        if not math.isfinite(v) or not p.lo <= v <= p.hi:
            return OUT_OF_RANGE, f"{name}: {v:g} outside [{p.lo:g}, {p.hi:g}]"
        why = p.check(v) if p.check is not None else None
        return (OK, "") if why is None else (OUT_OF_RANGE, f"{name}: {v:g} {why}")


def _vehicle_params(v, gate, status) -> list:
    """System id, the setpoint failsafe, the pre-arm switch and the lockstep gate."""
    ps = [
        Param("SYSID_THISMAV", "vehicle system id", lambda: 1.0, None),
        Param("FS_TIMEOUT", "GUIDED setpoint age that triggers LOITER [s sim]",
              lambda: v.failsafe_timeout_s, lambda x: setattr(v, "failsafe_timeout_s", x), 0.05, 60.0),
    ]
    if status is not None:
        ps.append(Param("ARMING_CHECK", "1 = pre-arm check on, 0 = skipped [-]", lambda: float(status.arming_check),
                        lambda x: setattr(status, "arming_check", x), 0.0, 1.0,
                        check=lambda x: None if x in (0.0, 1.0) else "must be 0 or 1"))
    if gate is not None:
        ps += [
            Param("LS_PERIOD", "lockstep: run-ahead past the newest setpoint [s sim]",
                  lambda: gate.period_s, lambda x: setattr(gate, "period_s", x), 0.001, 1.0),
            Param("LS_GRACE", "lockstep: wait for a silent companion [s wall]",
                  lambda: gate.grace_s, lambda x: setattr(gate, "grace_s", x), 0.01, 10.0),
        ]
    return ps


def _winch_and_wind_params(v) -> list:
    """The winch's limits and the mean wind's components."""
    ps = [
        Param("WINCH_RATE_MAX", "reel speed limit [m/s]", lambda: v.winch_limit("rate_max_mps"),
              lambda x: v.set_winch_limit("rate_max_mps", x), *WINCH_RATE_RANGE_MPS),
        Param("WINCH_ACC_MAX", "reel acceleration limit [m/s^2]", lambda: v.winch_limit("accel_max_mps2"),
              lambda x: v.set_winch_limit("accel_max_mps2", x), *WINCH_ACCEL_RANGE_MPS2),
        Param("WINCH_LEN_MIN", "shortest upper link [m]", lambda: v.winch_limit("length_min_m"),
              lambda x: v.set_winch_limit("length_min_m", x), *WINCH_LENGTH_RANGE_M),
        Param("WINCH_LEN_MAX", "longest upper link [m]", lambda: v.winch_limit("length_max_m"),
              lambda x: v.set_winch_limit("length_max_m", x), *WINCH_LENGTH_RANGE_M),
    ]
    for k, axis in enumerate("NED"):
        ps.append(Param(f"WIND_{axis}", f"mean wind {axis} (velocity of the air) [m/s]",
                        lambda k=k: float(v.wind_mean_ned[k]),
                        lambda x, k=k: v.set_wind_component(k, x), -60.0, 60.0))
    return ps


def _fault_params(v, comp) -> list:
    """The injected faults: companion-link drops and latency, a stalled winch drum."""
    ps = []
    if comp:
        def _set_link(**kw):
            for lk in comp:
                lk.set_faults(lk._now, **kw)
        ps += [
            Param("SIM_TLM_DROP", "fault: fraction of companion-link sends dropped [-]",
                  lambda: comp[0].drop, lambda x: _set_link(drop=x), 0.0, 1.0),
            Param("SIM_TLM_LAT", "fault: latency added on the companion link [s sim]",
                  lambda: comp[0].latency_s, lambda x: _set_link(latency_s=x), 0.0, 5.0),
        ]
    if hasattr(v, "set_winch_stall"):
        def _stall(x):
            if x not in (0.0, 1.0):
                raise ValueError("0 (free) or 1 (stalled)")
            v.set_winch_stall(x == 1.0)
        ps.append(Param("SIM_WINCH_STALL", "fault: winch drum stalled (1) or free (0)",
                        lambda: 1.0 if getattr(v.winch, "stalled", False) else 0.0, _stall, 0.0, 1.0))
    return ps


def _autopilot_params(v) -> list:
    """LOITER's altitude and the autopilot's gains and limits (its ``gains`` dict)."""
    ps = []
    if hasattr(v.autopilot, "loiter_alt_param_m"):
        ps.append(Param("LOITER_ALT", "LOITER altitude, 0 = altitude at entry [m above the local origin]",
                        lambda: v.autopilot.loiter_alt_param_m,
                        lambda x: setattr(v.autopilot, "loiter_alt_param_m", x), 0.0, 1.0e4))
    gains = getattr(v.autopilot, "gains", None) or {}
    checks = _gain_checks(gains)
    for name in sorted(gains):
        if not 0 < len(name) <= MAX_NAME:
            continue

        def _set(x, name=name):
            gains[name] = float(x)
        rng = GAIN_RANGES.get(name)
        ps.append(Param(name, "autopilot gain", lambda name=name: float(gains[name]), _set if rng else None,
                        *(rng or (-math.inf, math.inf)), check=checks.get(name)))
    return ps


def build_table(vehicle, gate=None, links=(), status=None) -> ParamsTable:
    """The table for a live vehicle (and the runner's lockstep gate, links and the endpoint's
    VehicleStatus, if any)."""
    comp = [lk for lk in links if getattr(lk, "name", "") == "companion"]
    return ParamsTable(_vehicle_params(vehicle, gate, status) + _winch_and_wind_params(vehicle)
                       + _fault_params(vehicle, comp) + _autopilot_params(vehicle))
