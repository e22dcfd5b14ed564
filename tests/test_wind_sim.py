"""The companion's wind estimator (companion/wind.py) on the SITL vehicle's telemetry: the sim flies
the wind scenario (5 m/s crosswind, turbulence sigma 0.5 m/s) straight in CRUISE; after 10 s the
estimate is within 1 m/s of the scenario's mean wind (issue 13's target), its prior calm."""
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from companion.cmd_fly import _Child, free_udp_port
from towcable.params import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCN = ROOT / "params" / "scenarios" / "wind.toml"
ENV = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def test_wind_estimate_after_10_s_of_straight_flight(tmp_path):
    from companion.link import Link, mavlink as M
    from companion.wind import WindEstimator
    truth = np.asarray(load_scenario(SCN).wind.velocity_mps, float)
    port = free_udp_port()
    sim = _Child("sim", [sys.executable, "-m", "sim", str(SCN), "--port", str(port), "--log", str(tmp_path),
                         "--speed", "3", "--duration", "14"], echo=False, env=ENV)
    seen = []
    try:
        assert sim.wait_line("ready", 60), sim.all
        link = Link(f"udpout:127.0.0.1:{port}").open()
        wind = WindEstimator(prior=(0.0, 0.0, 0.0))
        link.subscribers.append(lambda m: (lambda e: e is not None and seen.append(e))(wind.feed(m)))
        link.wait_for_systems(10)
        for mid, hz in ((M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50), (M.MAVLINK_MSG_ID_ATTITUDE, 50),
                        (M.MAVLINK_MSG_ID_VFR_HUD, 20)):
            link.set_message_interval(mid, hz)
        t_end = time.monotonic() + 30
        while (link.t_sim or 0) < 12.5 and time.monotonic() < t_end:
            time.sleep(0.05)
        link.close()
    finally:
        sim.stop()
    assert seen, "no air-data sample fused"
    t0 = seen[0].t
    at10 = wind.at(t0 + 10.0)
    err = float(np.linalg.norm(np.asarray(at10.wind[:2]) - truth[:2]))
    err2 = float(np.linalg.norm(np.asarray(wind.at(t0 + 2.0).wind[:2]) - truth[:2]))
    print(f"wind estimate error: {err2:.2f} m/s after 2 s, {err:.2f} m/s after 10 s "
          f"({at10.samples} samples, 1-sigma {at10.std[0]:.2f}, {at10.std[1]:.2f} m/s)")
    assert at10.t >= t0 + 9.5
    assert err <= 1.0
    assert math.isfinite(at10.std[0]) and at10.std[0] < 1.0
