"""Winch commands of the vehicle: MAV_CMD_DO_WINCH and the winch limits the parameter table tunes.

    MAV_CMD_DO_WINCH (42600)  action 0 relaxed, 1 relative length [m, + = pay out], 2 rate [m/s, + = pay
        out].  Refused in LOITER (the hold mode keeps the drum locked) and while the drum is stalled.
        With ``setpoints_at_stamp`` (lockstep) a rate command in GUIDED (or with GUIDED asked for) rides
        with the next attitude setpoint and takes effect at that setpoint's stamp (sim/vehicle.py).
    limits  WINCH_RATE_MAX, WINCH_ACC_MAX, WINCH_LEN_MIN, WINCH_LEN_MAX (sim/params_table.py): rate [m/s],
        acceleration [m/s^2] and the bounds of the companion's upper link l1 [m] (the drum holds the whole
        line: l1 + the lower links).

Each function takes the :class:`sim.vehicle.Vehicle` whose ``winch`` it commands.
"""
from __future__ import annotations

import math

from towcable.modes import GUIDED, LOITER

__all__ = ["winch_command", "winch_limit", "set_winch_limit"]

SEV_INFO = 6


def winch_command(vehicle, action: int, length_m: float, rate_mps: float) -> tuple[bool, str]:
    """MAV_CMD_DO_WINCH on ``vehicle``: (accepted, reason it was refused or "")."""
    v, winch = vehicle, vehicle.winch
    if v.mode == LOITER:
        return False, "winch held in LOITER"
    if winch.stalled:
        return False, "winch stalled"
    if action == 0:
        winch.relax()
        v.event(SEV_INFO, "Winch relaxed")
    elif action == 1:
        if not math.isfinite(length_m):
            return False, "winch length not finite"
        winch.command_length(float(length_m))
        v.event(SEV_INFO, f"Winch length {length_m:+.1f} m")
    elif action == 2:
        if not math.isfinite(rate_mps):
            return False, "winch rate not finite"
        if v.setpoints_at_stamp and (v.mode == GUIDED or v._with_next.get("guided")):
            v._with_next["winch"] = float(rate_mps)       # with the next setpoint, at its stamp
        else:
            winch.command_rate(float(rate_mps))
    else:
        return False, f"winch action {action} unsupported"
    return True, ""


def winch_limit(vehicle, name: str) -> float:
    """The winch limit ``name`` (rate_max_mps, accel_max_mps2, length_min_m, length_max_m) now."""
    w = vehicle.winch
    return float({"rate_max_mps": lambda: w.rate_max_mps, "accel_max_mps2": lambda: w.accel_max_mps2,
                  "length_min_m": lambda: w.length_lo_m - w.lower_links_m,
                  "length_max_m": lambda: w.length_hi_m - w.lower_links_m}[name]())


def set_winch_limit(vehicle, name: str, value: float) -> None:
    """Change a winch limit at run time.  Length bounds (of the upper link l1) must keep the
    line's present length inside them: a bound moved across it would make the drum jump (ValueError)."""
    lim = {k: winch_limit(vehicle, k) for k in ("length_min_m", "length_max_m")}
    lim[name] = float(value)
    if lim["length_max_m"] <= lim["length_min_m"]:
        raise ValueError("WINCH_LEN_MAX must exceed WINCH_LEN_MIN")
    l1 = float(vehicle.winch.length_m) - vehicle.joint_arc_m
    if name == "length_max_m" and value < l1:
        raise ValueError(f"below the upper link paid out now ({l1:.1f} m)")
    if name == "length_min_m" and value > l1:
        raise ValueError(f"above the upper link paid out now ({l1:.1f} m)")
    vehicle.winch.set_limits(**{name: float(value)})
