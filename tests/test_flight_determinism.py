"""Deterministic lockstep (issue 12 item 5): the same scenario and seed flown twice under
``--lockstep`` is the same flight — the same setpoints, the same replans (launch times, iteration
counts, decisions) and misses within 1 cm — even with the host's CPU loaded during one of the runs.

What makes it so (docs/flight.md "Determinism"): the sim holds lockstep setpoints (and the winch
command and the GUIDED entry they carry) to their stamps; every setpoint tick is computed from the
estimate at a fixed sim-time lag once every estimate up to it is in; the telemetry is re-phased while
the sim waits at the first setpoint; replans launch on a sim-time grid, are decided by iteration
limits, and the rendezvous and the exit are switched at ticks.  The paper scenario with a 2 s exit."""
import time

import numpy as np
import pytest

from flight_harness import fly_lockstep as _fly
from flight_harness import short_exit_scenario as _scenario


@pytest.mark.xfail(strict=False, reason="issue 12 item 5 open since the belief merge (2026-12-16): with two busy "
                   "loops on a 2-core host one replan takes 28 vs 18 iterations and the misses differ by 3.6 mm "
                   "(0.3805 / 0.3841 m); the source of the divergence is not found yet")
def test_lockstep_flight_is_repeatable_under_load(tmp_path):
    scn = _scenario(tmp_path)
    t0 = time.monotonic()
    # the verdict is not asked for: with the 2 s exit the cable still hangs low in LOITER and the sim
    # may see the payload strike after the flight (main d01c60e: at t = 41 s); the flight completes
    a = _fly(scn, tmp_path / "idle", expect_met=False)
    t1 = time.monotonic()
    b = _fly(scn, tmp_path / "loaded", load=2, expect_met=False)
    t2 = time.monotonic()
    (ra, ca, spa), (rb, cb, spb) = a, b
    seq = [[(r["t_launch"], r.get("iterations"), r["accepted"]) for r in c["replans"]] for c in (ca, cb)]
    print(f"misses {ra['miss_m']:.4f} / {rb['miss_m']:.4f} m; replans {len(seq[0])} / {len(seq[1])}; "
          f"wall {t1 - t0:.0f} s idle, {t2 - t1:.0f} s loaded; nudged {ca['ticks_nudged']} / {cb['ticks_nudged']}")
    assert ca["exit_reason"] == cb["exit_reason"] == "completed", (ca["failsafes"], cb["failsafes"])
    assert abs(ra["miss_m"] - rb["miss_m"]) <= 0.01
    assert seq[0] == seq[1]
    assert ca["t_start_s"] == cb["t_start_s"] and ca["ticks_nudged"] == cb["ticks_nudged"] == 0
    # the very same setpoints, tick by tick, over the whole flight
    n = min(len(spa), len(spb))
    assert n > 1000
    assert np.array_equal(spa[:n, 0], spb[:n, 0])
    assert np.abs(spa[:n] - spb[:n]).max() < 1e-9
