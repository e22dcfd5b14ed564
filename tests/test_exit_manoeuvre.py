"""The exit manoeuvre's throttle (companion/flight/laws.py ExitManoeuvre) against the airspeed band.

The rendezvous dive ends fast: in a lockstep wind flight the exit's fixed 0.7 throttle took the aircraft
from 74 to 77.5 m/s airspeed after the rendezvous, past the aircraft's 75 m/s limit.  The exit must give
the throttle up as the airspeed nears the top of the planner's band and add it near the bottom; in the
middle of the band it flies the scenario's exit_eta."""
import math

import numpy as np
import pytest

from companion.estimator import state_index
from companion.flight.laws import Airframe, ExitManoeuvre
from towcable.params import load_scenario

SCN = load_scenario("params/scenarios/paper.toml")
IX = state_index(SCN.n_links)


class _Est:
    def __init__(self, zeta, wind=None):
        self.zeta, self.wind = zeta, wind


def _state(V, gamma_deg=-10.0, chi_deg=0.0):
    z = np.zeros(4 * SCN.n_links + 10)
    z[IX["V"]], z[IX["gamma"]], z[IX["chi"]] = V, math.radians(gamma_deg), math.radians(chi_deg)
    z[IX["l1"]] = 300.0
    return z


def _throttle(V, wind=None, **kw):
    af = Airframe(SCN, IX)
    law = ExitManoeuvre(af, SCN.companion, _state(V, **kw))
    s, _ = law.update(40.0, _Est(_state(V, **kw), wind))
    return s.thrust


def test_mid_band_flies_the_exit_throttle():
    lo, hi = Airframe(SCN, IX).airspeed_band_mps
    assert _throttle(0.5 * (lo + hi)) == pytest.approx(SCN.companion.exit_eta)


def test_throttle_idles_at_the_top_of_the_band_and_is_full_at_the_bottom():
    af = Airframe(SCN, IX)
    lo, hi = af.airspeed_band_mps
    assert _throttle(hi) == pytest.approx(af.eta_range[0])
    assert _throttle(hi + 3.0) == pytest.approx(af.eta_range[0])
    assert _throttle(lo) == pytest.approx(af.eta_range[1])
    # monotone in airspeed across the band
    ts = [_throttle(v) for v in np.linspace(lo - 2, hi + 2, 41)]
    assert all(b <= a + 1e-12 for a, b in zip(ts, ts[1:]))


def test_the_band_is_air_relative():
    """A 10 m/s tailwind at the top of the band in ground speed is 10 m/s of airspeed inside it."""
    af = Airframe(SCN, IX)
    lo, hi = af.airspeed_band_mps
    tail = (10.0, 0.0, 0.0)        # from the south, blowing north (paper frame, x North)
    assert _throttle(hi, wind=tail, gamma_deg=0.0) == pytest.approx(SCN.companion.exit_eta)
    assert _throttle(hi, wind=None, gamma_deg=0.0) == pytest.approx(af.eta_range[0])
