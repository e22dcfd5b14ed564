"""The vehicle's MAVLink parameter table (PARAM_REQUEST_LIST / _READ / PARAM_SET).

Every entry is a REAL32 parameter (MAV_PARAM_TYPE_REAL32) with a name of at most 16 characters,
a unit, a valid range and a getter/setter acting on the live :class:`sim.vehicle.Vehicle` (and its
runner, for the lockstep settings).  Values outside the range, NaN or infinite values are refused:
the vehicle answers with the unchanged value, as ArduPilot does.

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
plus one entry per autopilot gain (``autopilot.gains``: name -> float), range +-1e4.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

MAX_NAME = 16


@dataclass
class Param:
    name: str
    doc: str
    get: Callable[[], float]
    set: Callable[[float], None] | None
    lo: float = -math.inf
    hi: float = math.inf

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
        p = self._by_name.get(name)
        if p is None:
            self.rejected += 1
            return False, f"unknown param {name!r}"
        if p.readonly:
            self.rejected += 1
            return False, f"{name} is read only"
        try:
            v = float(value)
        except (TypeError, ValueError):
            self.rejected += 1
            return False, f"{name}: not a number"
        if not math.isfinite(v) or not p.lo <= v <= p.hi:
            self.rejected += 1
            return False, f"{name}: {v:g} outside [{p.lo:g}, {p.hi:g}]"
        try:
            p.set(v)
        except (ValueError, ArithmeticError) as exc:
            self.rejected += 1
            return False, f"{name}: {exc}"
        return True, ""


def build_table(vehicle, gate=None, links=()) -> ParamsTable:
    """The table for a live vehicle (and the runner's lockstep gate and links, if any)."""
    v = vehicle
    comp = [lk for lk in links if getattr(lk, "name", "") == "companion"]
    ps = [
        Param("SYSID_THISMAV", "vehicle system id", lambda: 1.0, None),
        Param("FS_TIMEOUT", "GUIDED setpoint age that triggers LOITER [s sim]",
              lambda: v.failsafe_timeout_s, lambda x: setattr(v, "failsafe_timeout_s", x), 0.05, 60.0),
    ]
    if gate is not None:
        ps += [
            Param("LS_PERIOD", "lockstep: run-ahead past the newest setpoint [s sim]",
                  lambda: gate.period_s, lambda x: setattr(gate, "period_s", x), 0.001, 1.0),
            Param("LS_GRACE", "lockstep: wait for a silent companion [s wall]",
                  lambda: gate.grace_s, lambda x: setattr(gate, "grace_s", x), 0.01, 10.0),
        ]
    ps += [
        Param("WINCH_RATE_MAX", "reel speed limit [m/s]", lambda: v.winch_limit("rate_max_mps"),
              lambda x: v.set_winch_limit("rate_max_mps", x), 0.01, 100.0),
        Param("WINCH_ACC_MAX", "reel acceleration limit [m/s^2]", lambda: v.winch_limit("accel_max_mps2"),
              lambda x: v.set_winch_limit("accel_max_mps2", x), 0.01, 100.0),
        Param("WINCH_LEN_MIN", "shortest upper link [m]", lambda: v.winch_limit("length_min_m"),
              lambda x: v.set_winch_limit("length_min_m", x), 1.0, 1.0e4),
        Param("WINCH_LEN_MAX", "longest upper link [m]", lambda: v.winch_limit("length_max_m"),
              lambda x: v.set_winch_limit("length_max_m", x), 1.0, 1.0e4),
    ]
    for k, axis in enumerate("NED"):
        ps.append(Param(f"WIND_{axis}", f"mean wind {axis} (velocity of the air) [m/s]",
                        lambda k=k: float(v.wind_mean_ned[k]),
                        lambda x, k=k: v.set_wind_component(k, x), -60.0, 60.0))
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
    if hasattr(v.autopilot, "loiter_alt_param_m"):
        ps.append(Param("LOITER_ALT", "LOITER altitude, 0 = altitude at entry [m above the local origin]",
                        lambda: v.autopilot.loiter_alt_param_m,
                        lambda x: setattr(v.autopilot, "loiter_alt_param_m", x), 0.0, 1.0e4))
    gains = getattr(v.autopilot, "gains", None) or {}
    for name in sorted(gains):
        if not 0 < len(name) <= MAX_NAME:
            continue

        def _set(x, name=name):
            gains[name] = float(x)
        ps.append(Param(name, "autopilot gain", lambda name=name: float(gains[name]), _set, -1.0e4, 1.0e4))
    return ParamsTable(ps)
