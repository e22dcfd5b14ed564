"""The planner plans inside the vehicle's limits (companion/vehicle_limits.py), and the vehicle has them.

* Pitch (``narrow_pitch``): with the paper scenario's planner envelope (-30..+25 deg, which its optimum
  presses against) narrowed to a vehicle's LIM_PITCH -20..+20 deg, the solved plan's body pitch —
  recomputed by ``companion.setpoints.euler_from_path``, not by the OCP's expression — stays inside
  -20..+20 deg and reaches the new bound (the constraint shapes the plan).
* The vehicle (the CLI-started sim, tests/conftest.py): ArduPlane's AIRSPEED_MIN / AIRSPEED_MAX [m/s] are
  served over PARAM_*, equal to the aircraft file's speed limits, range-checked (MIN < MAX), and an
  excursion of the airspeed outside them is announced by STATUSTEXT, its end too.
* The companion at connect, over a real link to that vehicle set to LIM_ROLL_DEG = 20 and AIRSPEED 40..65
  m/s: the turn-around plan (start heading 120 deg off the target line) never banks beyond 20 deg body
  roll nor leaves 40..65 m/s airspeed, and presses against the narrowed bank bound; at hand-back every
  watched parameter is what it was at connect.  (20 deg, not 30: the turn-around's optimum with the
  aircraft's 45 deg banks 24 deg at most, so a 30 deg limit would not shape it; its airspeed spans 38..73.)
"""
import math
import time

import numpy as np
import pytest

from companion.planner.planner import Planner
from companion.planner.result import collocation_points
from companion.setpoints import euler_from_path
from companion.vehicle_limits import WATCHED, bank_for_roll_deg, narrow_pitch
from sim_harness import ROOT, mav
from towcable.params import load_scenario


class _Backend:
    def __init__(self, planner):
        self.pl = planner


def _euler_deg(P, X):
    i = P.model.index
    return np.degrees([euler_from_path(x[i["gamma"]], x[i["chi"]], x[i["alpha"]], x[i["mu"]]) for x in X])


def test_planner_narrowed_to_the_vehicle_pitch_limits():
    s = load_scenario("params/scenarios/paper.toml")
    P = Planner(s, N=40)
    assert narrow_pitch(_Backend(P), -20.0, 20.0)
    plan = P.solve()
    assert plan.success, plan.status
    _, X, _ = collocation_points(plan)
    pitch = _euler_deg(P, X)[:, 1]
    print(f"\npitch {pitch.min():.2f} .. {pitch.max():.2f} deg")
    assert pitch.min() >= -20.0 - 0.05 and pitch.max() <= 20.0 + 0.05
    assert pitch.min() < -19.5 or pitch.max() > 19.5          # the narrowed bound binds


def test_bank_bound_keeps_the_body_roll_within_the_limit_at_any_pitch_inside_the_envelope():
    """sin φ cos θ = sin μ cos γ (no sideslip): at |μ| = bank_for_roll_deg(φ_max, θ_max) no attitude with
    |θ| <= θ_max rolls the body beyond φ_max, and some attitude reaches it (the bound is not loose)."""
    rng = np.random.default_rng(5)
    worst = 0.0
    for roll_max, theta_max in ((30.0, 30.0), (30.0, 20.0), (20.0, 45.0)):
        mu = math.radians(bank_for_roll_deg(roll_max, theta_max))
        for _ in range(4000):
            gamma, alpha, chi = rng.uniform(-1.0, 1.0), rng.uniform(-0.07, 0.21), rng.uniform(-3, 3)
            m = mu * rng.choice([-1.0, 1.0])
            phi, theta, _ = euler_from_path(gamma, chi, alpha, m)
            if abs(theta) <= math.radians(theta_max):
                worst = max(worst, abs(phi) - math.radians(roll_max))
                assert abs(phi) <= math.radians(roll_max) + 1e-9, (roll_max, theta_max, gamma, alpha)
        alpha = math.asin(math.sin(math.radians(theta_max)) / math.cos(mu))    # γ = 0 and θ = θ_max
        phi, theta, _ = euler_from_path(0.0, 0.0, alpha, mu)
        assert theta == pytest.approx(math.radians(theta_max), abs=1e-9)
        assert abs(phi) == pytest.approx(math.radians(roll_max), abs=1e-9)
    assert worst > -math.radians(1.0)


# ---------------------------------------------------------------- the vehicle's airspeed limits (real endpoint)
def _set(gcs, name, value, timeout=10.0):
    gcs.c.mav.param_set_send(1, 1, name.encode(), float(value), mav.MAV_PARAM_TYPE_REAL32)
    return gcs.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout=timeout).param_value


def test_vehicle_serves_the_aircraft_files_airspeed_limits_and_checks_them(gcs, paper_scenario):
    gcs.hello()
    ac = paper_scenario.aircraft
    assert gcs.param("AIRSPEED_MIN") == pytest.approx(ac.speed_min_mps)
    assert gcs.param("AIRSPEED_MAX") == pytest.approx(ac.speed_max_mps)
    assert _set(gcs, "AIRSPEED_MIN", ac.speed_max_mps + 1.0) == pytest.approx(ac.speed_min_mps), "MIN < MAX"
    assert _set(gcs, "AIRSPEED_MAX", -5.0) == pytest.approx(ac.speed_max_mps), "outside its range"
    assert _set(gcs, "AIRSPEED_MAX", 70.0) == pytest.approx(70.0)
    assert _set(gcs, "AIRSPEED_MAX", ac.speed_max_mps) == pytest.approx(ac.speed_max_mps)


def test_vehicle_warns_when_the_airspeed_leaves_its_limits_and_when_it_is_back(gcs, paper_scenario):
    """The vehicle cruises at the scenario's 50 m/s: AIRSPEED_MIN raised to 55 m/s is an excursion."""
    gcs.hello()
    texts = []

    def note(m):
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
    _set(gcs, "AIRSPEED_MIN", 55.0)
    gcs.wait("STATUSTEXT", lambda m: "below AIRSPEED_MIN 55" in m.text, on_msg=note)
    _set(gcs, "AIRSPEED_MIN", paper_scenario.aircraft.speed_min_mps)
    gcs.wait("STATUSTEXT", lambda m: "back within limits" in m.text, on_msg=note)
    assert sum("below AIRSPEED_MIN" in t for t in texts) == 1, texts       # one warning per excursion


# ---------------------------------------------------------------- the companion plans inside them
def test_companion_plans_inside_the_vehicles_roll_and_airspeed_limits_and_restores(sim):
    from companion.flight.record import FlightRecord
    from companion.link import Link
    from companion.planner.backend import PlannerBackend
    from companion.vehicle_limits import VehicleParams
    s = load_scenario(ROOT / "params/scenarios/turn_around.toml")
    link = Link(f"udpout:127.0.0.1:{sim.port}").open()
    said = []
    try:
        link.wait_for_systems(10.0)
        for name, v in (("LIM_ROLL_DEG", 20.0), ("AIRSPEED_MIN", 40.0), ("AIRSPEED_MAX", 65.0)):
            link.param_set(name, v)
        # the companion's connect: its watched parameters read and compared with its planner's envelope
        be = PlannerBackend(s, nodes=20, cold_wall_s=None)
        vp, rec = VehicleParams(link, said.append, said.append), FlightRecord()
        vp.at_connect(s, s.companion, be, rec)
        plan = be.pl.solve(be.clip_to_envelope(be.eq.zeta))
        vp.restore(rec)
        after = {n: link.param_get(n) for n in vp.before}
    finally:
        link.close()
    assert vp.before["LIM_ROLL_DEG"] == 20.0 and vp.before["AIRSPEED_MIN"] == 40.0, vp.before
    assert any("bank held" in t for t in said) and any("airspeed held" in t for t in said), said
    assert after == vp.before, "every watched parameter is back at its value at connect"
    assert set(vp.before) <= set(WATCHED)
    assert plan.success, plan.status
    _, X, _ = collocation_points(plan)
    roll = _euler_deg(be.pl, X)[:, 0]
    ix = be.pl.model.index
    va = X[:, ix["V"]]                     # calm air: the airspeed is the speed
    mu_max = be.bank_max_deg
    print(f"\nbody roll {roll.min():.2f} .. {roll.max():.2f} deg (mu bound {mu_max:.2f}); "
          f"airspeed {va.min():.2f} .. {va.max():.2f} m/s")
    assert np.abs(roll).max() <= 20.0 + 0.05
    assert np.degrees(np.abs(X[:, ix["mu"]])).max() > mu_max - 0.5       # the narrowed bank bound binds
    assert 40.0 - 0.05 <= va.min() and va.max() <= 65.0 + 0.05


def test_mavproxy_sets_airspeed_min_and_sees_the_vehicles_warning(tmp_path, paper_scenario):
    """A headless MAVProxy (``param set``, repeated until its parameter download knows the name) raises
    AIRSPEED_MIN above the 50 m/s cruise; it receives the new PARAM_VALUE and the vehicle's warning."""
    import importlib.util
    import subprocess
    import sys
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.skip("MAVProxy not installed (pip install --no-deps mavproxy)")
    from companion.cmd_fly import free_udp_port
    from proc_tools import stop_by_pid
    from sim_harness import SimProc
    q = free_udp_port()
    sim = SimProc("--speed", "2", "--port", "0", "--out", f"udp:127.0.0.1:{q}")
    out = open(tmp_path / "mavproxy.out", "w+")
    mp = subprocess.Popen(
        [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{q}", "--daemon",
         f"--state-basedir={tmp_path}", "--aircraft=tow", "--default-modules=log,param,mode,misc",
         "--cmd=repeat add 2 param set AIRSPEED_MIN 55"],
        cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT)
    text = ""
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and "below AIRSPEED_MIN 55" not in text:
            time.sleep(0.5)
            out.seek(0)
            text = out.read()
            assert mp.poll() is None, text
        time.sleep(1.5)         # MAVProxy's tlog written past the PARAM_VALUE echo before it is stopped
    finally:
        stop_by_pid(mp)
        rc = sim.stop()
        out.close()
    assert rc == 0
    assert "AP: Airspeed" in text and "below AIRSPEED_MIN 55" in text, text[-3000:]
    # what MAVProxy received (its own tlog): the aircraft file's limits in the download, then the value it set
    from sim_harness import mavutil
    tlogs = list(tmp_path.glob("tow/logs/*/flight*/flight.tlog"))
    assert len(tlogs) == 1, tlogs
    log = mavutil.mavlink_connection(str(tlogs[0]), dialect="ardupilotmega")
    seen = {"AIRSPEED_MIN": [], "AIRSPEED_MAX": []}
    while (m := log.recv_match(type="PARAM_VALUE")) is not None:
        if m.get_srcSystem() == 1 and m.param_id in seen:
            seen[m.param_id].append(round(m.param_value, 3))
    ac = paper_scenario.aircraft                   # the sim's default scenario
    assert seen["AIRSPEED_MIN"][0] == ac.speed_min_mps and seen["AIRSPEED_MIN"][-1] == 55.0, seen
    assert seen["AIRSPEED_MAX"] and set(seen["AIRSPEED_MAX"]) == {ac.speed_max_mps}, seen


def test_after_the_flight_the_estimator_stops_taking_telemetry():
    """Flight._quiet_link: the estimator's and its wind estimate's feeds leave the link's subscribers (the
    free-running sim after the flight outran a receive thread that still filtered every message, and the
    parameter restoration's echoes were read seconds late); the other subscribers stay."""
    import types
    from companion.flight.supervisor import Flight

    class Feed:
        def __init__(self):
            self.n = 0

        def feed(self, msg):
            self.n += 1

    wind, latency, gcs, est = Feed(), Feed(), Feed(), Feed()
    est.wind_source = wind                          # as Estimator's
    link = types.SimpleNamespace(subscribers=[latency.feed, wind.feed, est.feed, gcs.feed])
    Flight._quiet_link(types.SimpleNamespace(est=est, link=link))
    assert link.subscribers == [latency.feed, gcs.feed]
