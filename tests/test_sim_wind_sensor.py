"""What the vehicle reports of the air (issue 13 item 2, vehicle side): the pitot's true airspeed in
VFR_HUD (with its noise and scale-error options), its own wind estimate (sim/wind_sensor.py) as
WIND_COV and ArduPilot's WIND, and TIMESYNC answered (issue 13 item 4).

* the wind sensor against its stated first-order filter: the lag 1 - exp(-t / tau) of a step and
  the white-noise attenuation sqrt(a / (2 - a)), with stand-in sensors;
* the sim (wind scenario without turbulence, in CRUISE): VFR_HUD airspeed = the truth's airspeed;
  WIND_COV converges to the scenario's wind within the lag; WIND says the same;
* TIMESYNC: tc1 = the vehicle's sim time at the request, ts1 echoed; with --tlm-latency L the
  answer shows the vehicle L ahead of the newest telemetry the requester had.
"""
from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest

from sim.wind_sensor import WindSensor
from sim_harness import ROOT, Client, SimProc, mav

WIND_NED = np.array([-0.868, 4.924, 0.0])


class _Sensors:
    """Stand-in sensors: level flight north at 50 m/s of airspeed in ``wind`` (NED), optional noise."""

    def __init__(self, wind, rng=None, s_v=0.0):
        self.wind, self.rng, self.s_v = np.asarray(wind, float), rng, s_v
        self.alpha = 0.05

    def aircraft_pos_vel(self):
        v = np.array([50.0, 0.0, 0.0]) + self.wind
        if self.rng is not None:
            v = v + self.rng.normal(0.0, self.s_v, 3)
        return np.zeros(3), v

    def attitude(self):
        return 0.0, self.alpha, 0.0        # pitched up by alpha, the air velocity level: v_body along alpha

    def vanes(self):
        return self.alpha, 0.0

    def airspeed_mps(self):
        return 50.0


def test_wind_sensor_lag_and_noise_attenuation():
    dt, tau = 1.0 / 120.0, 2.0
    ws = WindSensor(SimpleNamespace(wind_estimate_tau_s=tau), _Sensors(np.zeros(3)), dt)
    ws.update(dt)
    assert np.allclose(ws.wind_ned, 0.0, atol=1e-9)          # starts at the first triangle
    ws.sensors = _Sensors(WIND_NED)                           # a step of the wind
    got = []
    for k in range(1, 600):
        ws.update(dt)
        got.append(ws.wind_ned.copy())
    t = dt * np.arange(1, 600)
    want = np.outer(1.0 - np.exp(-t / tau), WIND_NED)
    assert np.max(np.abs(np.array(got) - want)) < 1e-9
    # white noise of 0.3 m/s per axis on the GPS velocity: the estimate's spread is attenuated
    ws = WindSensor(SimpleNamespace(wind_estimate_tau_s=tau), _Sensors(WIND_NED, np.random.default_rng(1), 0.3), dt)
    err = []
    for k in range(60000):
        ws.update(dt)
        if k > 2000:
            err.append(ws.wind_ned - WIND_NED)
    a = 1.0 - math.exp(-dt / tau)
    assert np.std(np.array(err)[:, 0]) == pytest.approx(0.3 * math.sqrt(a / (2 - a)), rel=0.15)
    assert ws.spread[0] == pytest.approx(0.3, rel=0.1) and ws.accuracy[0] == pytest.approx(
        0.3 * math.sqrt(a / (2 - a)), rel=0.1)


@pytest.fixture(scope="module")
def calm_turbulence(tmp_path_factory):
    """The wind scenario without turbulence (absolute component paths)."""
    d = tmp_path_factory.mktemp("scn")
    text = (ROOT / "params" / "scenarios" / "wind.toml").read_text()
    text = text.replace("turbulence_intensity = 0.1", "turbulence_intensity = 0.0").replace('"../',
                                                                                         f'"{ROOT}/params/')
    p = d / "wind_steady.toml"
    assert "[sim]\n" in text
    p.write_text(text.replace("[sim]\n", "[sim]\nwind_estimate_tau_s = 2.0\n"))
    return p


def test_vehicle_reports_airspeed_wind_and_answers_timesync(calm_turbulence, tmp_path):
    sim = SimProc(str(calm_turbulence), "--speed", "4", "--port", "0", "--log", str(tmp_path), "--duration", "16")
    c = Client(sim.port)
    try:
        for mid, hz in ((mav.MAVLINK_MSG_ID_WIND_COV, 10), (mav.MAVLINK_MSG_ID_VFR_HUD, 10), (168, 2)):
            assert c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz).result == mav.MAV_RESULT_ACCEPTED
        c.wait("WIND_COV", lambda m: m.time_usec > 12e6, timeout=30)
        cov = c.wait("WIND_COV", timeout=5)
        wind = c.wait("WIND", timeout=5)
        hud = [c.wait("VFR_HUD", timeout=5) for _ in range(3)]
        t_req = c.sim_time_s()
        c.c.mav.timesync_send(0, int(t_req * 1e9))
        ts = c.wait("TIMESYNC", lambda m: m.ts1 == int(t_req * 1e9), timeout=5)
    finally:
        c.close()
        sim.stop()
    # 12 s = 6 tau after the start from the steady state: the wind to the lag's 0.25 %
    assert np.linalg.norm([cov.wind_x - WIND_NED[0], cov.wind_y - WIND_NED[1], cov.wind_z]) < 0.05
    assert cov.horiz_accuracy < 0.05 and cov.var_horiz < 0.2
    assert wind.speed == pytest.approx(5.0, abs=0.05) and wind.direction == pytest.approx(280.0, abs=0.6)
    from companion.report import read_truth
    T = read_truth(tmp_path / "truth.csv")
    assert all(abs(h.airspeed - np.interp(t_req, T["t_s"], T["airspeed_mps"])) < 0.2 for h in hud)
    assert 0.0 <= ts.tc1 * 1e-9 - t_req < 0.5          # answered at the vehicle's time of the request


def test_timesync_shows_the_telemetry_latency(tmp_path):
    """--tlm-latency 0.25: what the requester knows of the vehicle clock is (at least) 0.25 s old."""
    sim = SimProc("params/scenarios/paper.toml", "--speed", "2", "--port", "0", "--tlm-latency", "0.25",
                  "--duration", "8")
    c = Client(sim.port)
    try:
        gaps = []
        for _ in range(5):
            t_req = c.sim_time_s()
            while True:                 # the newest stamp we have
                m = c.recv(0.0)
                if m is None:
                    break
                if m.get_type() == "ATTITUDE":
                    t_req = m.time_boot_ms / 1000.0
            c.c.mav.timesync_send(0, int(t_req * 1e9))
            ts = c.wait("TIMESYNC", lambda m, s=int(t_req * 1e9): m.ts1 == s, timeout=5)
            gaps.append(ts.tc1 * 1e-9 - t_req)
            time.sleep(0.1)
    finally:
        c.close()
        sim.stop()
    # never less than the latency; the requester's own lag behind its socket adds to it
    assert all(g >= 0.25 - 1.0 / 120 for g in gaps) and min(gaps) < 0.25 + 0.05, gaps
