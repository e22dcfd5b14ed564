"""FollowPlan's airspeed guard and the laws' airspeed band from the vehicle (companion/flight/laws.py; issue 12
items 1 and 7).

The planner keeps the planned airspeed planner.airspeed_margin_mps inside the limits, but the flown airspeed
lags the plan's: lockstep flights on main went to 36.7-36.9 m/s (paper, wind: the top of the zoom climb,
band bottom 38) and 74.6-75.6 m/s (the turn-around's final dive, band top 73, limit 75), and the plan
follower flew the plan's throttle whatever the airspeed.  The guard must push back: the throttle towards
idle and the path up near the top of the band, towards full and the path down near its bottom; in the
middle of the band it flies the plan as before.  The band is the vehicle's AIRSPEED_MIN/MAX (read at
connect) where narrower than the aircraft's, for every law (the exit manoeuvre's too)."""
import dataclasses
import math

import numpy as np
import pytest

from companion.estimator import state_index
from companion.flight import PlanTable
from companion.flight.laws import GUARD_GAMMA_MAX, Airframe, ExitManoeuvre, FollowPlan
from companion.flight.schedule import Schedule
from towcable.params import load_scenario

SCN = load_scenario("params/scenarios/paper.toml")
IX = state_index(SCN.n_links)
NX = 4 * SCN.n_links + 10
ETA_PLAN = 0.3


def _plan(V):
    """Straight and level northwards at V [m/s] for 40 s, throttle ETA_PLAN."""
    t = np.linspace(0.0, 40.0, 801)
    Z = np.zeros((t.size, NX))
    Z[:, IX["x"]], Z[:, IX["z"]], Z[:, IX["V"]] = V * t, 500.0, V
    Z[:, IX["alpha"]], Z[:, IX["l1"]] = 0.08, 300.0
    U = np.zeros((t.size, 4))
    U[:, 1] = ETA_PLAN
    return PlanTable(t, Z, U)


class _Winch:
    def rate(self, t, plan, est):
        return 0.0


class _Est:
    def __init__(self, zeta, wind=None):
        self.zeta, self.wind = zeta, wind
        self.zeta_model = self.tip_bias = None


GUARD_RAMP_MPS = 2.0     # the guard as measured (docs/flight.md); off by default in towcable/params.py


def _fly(V, V_flown=None, wind=None, af=None, **settings):
    """The setpoint FollowPlan asks at t = 10 s on a level plan at V with the aircraft on it at V_flown."""
    af = af or Airframe(SCN, IX)
    sched = Schedule()
    sched.install(0.0, _plan(V))
    settings.setdefault("airspeed_guard_ramp_mps", GUARD_RAMP_MPS)
    law = FollowPlan(af, dataclasses.replace(SCN.companion, **settings), sched, _Winch())
    z = np.array(sched.active(10.0).eval(10.0)[0], float)
    z[IX["V"]] = V if V_flown is None else V_flown
    return law.update(10.0, _Est(z, wind))[0]


def _off(**kw):
    return _fly(airspeed_guard_ramp_mps=0.0, **kw)


def test_mid_band_flies_the_plan_as_without_the_guard():
    lo, hi = Airframe(SCN, IX).airspeed_band_mps
    on, off = _fly(0.5 * (lo + hi)), _off(V=0.5 * (lo + hi))
    assert on.thrust == pytest.approx(ETA_PLAN) == pytest.approx(off.thrust)
    assert on.pitch == pytest.approx(off.pitch, abs=1e-12)


def test_at_the_top_of_the_band_the_throttle_idles_and_the_path_rises():
    af = Airframe(SCN, IX)
    lo, hi = af.airspeed_band_mps
    edge = _fly(hi)
    assert edge.thrust == pytest.approx(af.eta_range[0])            # pushes back at the edge itself
    assert edge.pitch == pytest.approx(_off(V=hi).pitch, abs=1e-12)
    beyond, k = _fly(hi + 1.0), math.radians(SCN.companion.airspeed_guard_gain_deg_per_mps)
    assert beyond.thrust == pytest.approx(af.eta_range[0])
    assert beyond.pitch - _off(V=hi + 1.0).pitch == pytest.approx(k * 1.0, rel=1e-6)   # 1 m/s past: k up
    far = _fly(hi + 50.0)
    assert far.pitch - _off(V=hi + 50.0).pitch == pytest.approx(GUARD_GAMMA_MAX, rel=1e-6)   # bounded


def test_at_the_bottom_of_the_band_the_throttle_is_full_and_the_path_falls():
    af = Airframe(SCN, IX)
    lo, _ = af.airspeed_band_mps
    assert _fly(lo).thrust == pytest.approx(af.eta_range[1])
    below, k = _fly(lo - 1.0), math.radians(SCN.companion.airspeed_guard_gain_deg_per_mps)
    assert below.thrust == pytest.approx(af.eta_range[1])
    assert _off(V=lo - 1.0).pitch - below.pitch == pytest.approx(k * 1.0, rel=1e-6)


def test_throttle_is_monotone_across_the_band():
    lo, hi = Airframe(SCN, IX).airspeed_band_mps
    ts = [_fly(v).thrust for v in np.linspace(lo - 2, hi + 2, 45)]
    assert all(b <= a + 1e-12 for a, b in zip(ts, ts[1:]))
    assert ts[0] > ETA_PLAN > ts[-1]


def test_the_guard_is_air_relative():
    """Flying north at the band's top in ground speed with a 10 m/s tailwind is 10 m/s of airspeed inside it."""
    _, hi = Airframe(SCN, IX).airspeed_band_mps
    assert _fly(hi, wind=(10.0, 0.0, 0.0)).thrust == pytest.approx(ETA_PLAN)
    assert _fly(hi - 10.0, wind=(-10.0, 0.0, 0.0)).thrust == pytest.approx(0.0)   # headwind: at the top


def test_the_guard_anticipates_the_plans_own_acceleration():
    """A plan speeding up by 3 m/s over lead_s: the flown airspeed 3 m/s under the top is judged at the top."""
    af = Airframe(SCN, IX)
    _, hi = af.airspeed_band_mps
    sched = Schedule()
    p = _plan(hi - 3.0)
    p.Z[:, IX["V"]] = hi - 3.0 + 3.0 / SCN.companion.lead_s * (p.t - 10.0)
    sched.install(0.0, p)
    law = FollowPlan(af, dataclasses.replace(SCN.companion, airspeed_guard_ramp_mps=GUARD_RAMP_MPS), sched, _Winch())
    z = np.array(p.eval(10.0)[0], float)
    assert law.update(10.0, _Est(z))[0].thrust == pytest.approx(af.eta_range[0], abs=1e-6)


# ---------------------------------------------------------------- the band from the vehicle


def test_the_vehicles_narrower_limits_set_the_band_for_every_law():
    af = Airframe(SCN, IX)
    m = SCN.planner.airspeed_margin_mps
    note = af.use_vehicle_airspeed(40.0, 65.0)
    assert af.airspeed_limits_mps == (40.0, 65.0) and af.airspeed_band_mps == (40.0 + m, 65.0 - m)
    assert af.airspeed_source == "vehicle" and "40..65" in note
    # FollowPlan: at 63 m/s (the vehicle's band top; the aircraft's is 73) the throttle idles
    assert _fly(65.0 - m, af=af).thrust == pytest.approx(af.eta_range[0])
    assert _fly(65.0 - m).thrust == pytest.approx(ETA_PLAN)
    # the exit manoeuvre: the same band
    z = np.array(_plan(65.0 - m).eval(10.0)[0], float)
    z[IX["gamma"]] = math.radians(-10.0)
    exit_law = ExitManoeuvre(af, SCN.companion, z)
    assert exit_law.update(40.0, _Est(z))[0].thrust == pytest.approx(af.eta_range[0])
    assert ExitManoeuvre(Airframe(SCN, IX), SCN.companion, z).update(40.0, _Est(z))[0].thrust == \
        pytest.approx(SCN.companion.exit_eta)


def test_the_vehicles_wider_limits_leave_the_aircrafts():
    """The aircraft's limits are what the planner plans in and the verdict judges: never widened."""
    af = Airframe(SCN, IX)
    ac = SCN.aircraft
    af.use_vehicle_airspeed(20.0, 120.0)
    assert af.airspeed_limits_mps == (ac.speed_min_mps, ac.speed_max_mps)


@pytest.mark.parametrize("lims, word", [((None, None), "unknown"), ((None, 70.0), "unknown"),
                                        ((50.0, 53.0), "no room")])
def test_unknown_or_roomless_vehicle_limits_fall_back_to_the_aircraft_with_a_note(lims, word):
    af = Airframe(SCN, IX)
    ac = SCN.aircraft
    af.use_vehicle_airspeed(40.0, 65.0)                # a previous setting is not kept either
    note = af.use_vehicle_airspeed(*lims)
    assert af.airspeed_limits_mps == (ac.speed_min_mps, ac.speed_max_mps) and af.airspeed_source == "aircraft"
    assert word in note and f"{ac.speed_min_mps:g}..{ac.speed_max_mps:g}" in note


def test_the_flight_reads_the_band_from_the_parameters_read_at_connect():
    """Flight._law_airspeed_limits (supervisor.py) hands AIRSPEED_MIN/MAX of rec.vehicle_params_before to
    the airframe, records and logs what it uses."""
    from companion.flight.record import FlightRecord
    from companion.flight.supervisor import Flight

    class _F:
        _law_airspeed_limits = Flight._law_airspeed_limits

    f, said = _F(), []
    f.af, f.rec, f.log = Airframe(SCN, IX), FlightRecord(), said.append
    f.rec.vehicle_params_before = {"AIRSPEED_MIN": 42.0, "AIRSPEED_MAX": 70.0, "LIM_ROLL_DEG": 45.0}
    f._law_airspeed_limits()
    assert f.af.airspeed_limits_mps == (42.0, 70.0)
    assert f.rec.law_airspeed["source"] == "vehicle" and f.rec.law_airspeed["limits_mps"] == [42.0, 70.0]
    assert len(said) == 1 and said[0].startswith("companion: ")
    f.rec.vehicle_params_before = {}
    f._law_airspeed_limits()
    assert f.rec.law_airspeed["source"] == "aircraft" and "unknown" in said[-1]
