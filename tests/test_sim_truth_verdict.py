"""The truth log judges: heights above the sim's terrain, ground contact, and ground strikes as events.

A vehicle of the paper scenario (no MAVLink) is flown two ways with its truth log at every frame:
  * clean: 8 s of steady tow in CRUISE -- no event, contact columns zero, and every height column
    equal to the logged node height minus Ground.height_up at the logged node position;
  * strike: GUIDED, throttle 0, pitch -12 deg: the aircraft dives and the payload hits the ground.
    The strike in events.csv is checked against truth_nodes.csv alone: the first row where the
    payload centre is within its sphere radius of the terrain (the sphere touches), and the speed
    from the payload's logged positions.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim.ground import Ground
from sim.ground_strike import EVENT_COLUMNS
from sim.truth_log import TRUTH_COLUMNS, TruthLog
from sim.vehicle import GUIDED, SEV_CRITICAL, Vehicle
from towcable.params import load_scenario
from towcable.terrain_io import read_asc

from sim_harness import csv_rows


def _nodes_by_time(path):
    """truth_nodes.csv -> {t_s: (k+1, 3) NED positions in node order}."""
    out = {}
    for r in csv_rows(path):
        out.setdefault(float(r["t_s"]), []).append((int(r["node"]), float(r["n_m"]), float(r["e_m"]), float(r["d_m"])))
    return {t: np.array([p[1:] for p in sorted(v)]) for t, v in out.items()}


def _flight(tmp_path, seconds, guided_dive):
    s = load_scenario("params/scenarios/paper.toml")
    v = Vehicle(s, segments=10)
    log = TruthLog(tmp_path, v, rate_hz=1.0 / v.dt_s)         # every frame
    if guided_dive:
        v.failsafe_timeout_s = 1.0e9
        v.set_mode(GUIDED)
    for _ in range(int(round(seconds / v.dt_s))):
        if guided_dive:
            v.setpoint(0.0, math.radians(-12.0), 0.0, 0.0, 0, v.t_s)
        v.step()
        log.maybe_write()
    log.close()
    ground = Ground(read_asc(s.terrain_path))
    return v, ground, csv_rows(tmp_path / "truth.csv"), _nodes_by_time(tmp_path / "truth_nodes.csv"), \
        csv_rows(tmp_path / "events.csv"), (tmp_path / "events.csv").read_text().splitlines()[0]


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return _flight(tmp_path_factory.mktemp("clean"), 8.0, guided_dive=False)


@pytest.fixture(scope="module")
def strike(tmp_path_factory):
    return _flight(tmp_path_factory.mktemp("strike"), 21.0, guided_dive=True)


def test_clean_flight_no_event_and_heights_above_the_terrain(clean):
    v, ground, truth, nodes, events, header = clean
    assert header == ",".join(EVENT_COLUMNS) and events == []
    assert not any(sev == SEV_CRITICAL for sev, _ in v.events)
    assert list(truth[0].keys()) == TRUTH_COLUMNS
    for r in truth[::60]:
        t = float(r["t_s"])
        x = nodes[min(nodes, key=lambda k: abs(k - t))]          # truth.csv has 6 significant digits
        h = lambda p: -p[2] - ground.height_up(p[0], p[1])     # noqa: E731
        tip = np.array([float(r[k]) for k in ("tip_n_m", "tip_e_m", "tip_d_m")])
        joint = np.array([float(r[k]) for k in ("joint_n_m", "joint_e_m", "joint_d_m")])
        acp = np.array([float(r[k]) for k in ("n_m", "e_m", "d_m")])
        np.testing.assert_allclose(tip, x[-1], atol=0.02)
        assert float(r["tip_agl_m"]) == pytest.approx(h(tip), abs=0.02)
        assert float(r["joint_agl_m"]) == pytest.approx(h(joint), abs=0.02)
        assert float(r["aircraft_agl_m"]) == pytest.approx(h(acp), abs=0.02)
        inner = [h(p) for p in x[1:-1]]                           # the cable between tow point and payload
        j = int(np.argmin(inner))
        assert float(r["cable_min_agl_m"]) == pytest.approx(inner[j], abs=0.02)
        assert int(r["cable_min_agl_node"]) == j + 1
        assert float(r["cable_min_agl_arc_m"]) == pytest.approx(600.0 * (len(x) - 2 - j) / (len(x) - 1), abs=0.5)
        assert float(r["tip_contact_N"]) == 0.0 and float(r["cable_contact_N"]) == 0.0
        assert 100.0 < float(r["tip_agl_m"]) < float(r["aircraft_agl_m"])


def test_ground_strike_is_an_event_at_the_instant_and_speed_of_the_truth(strike):
    v, ground, truth, nodes, events, _ = strike
    r_p = math.sqrt(v.scenario.payload.area_m2 / math.pi)
    # independent: the first logged instant the payload sphere reaches the terrain, from truth_nodes
    ts = sorted(nodes)
    clearance = [-nodes[t][-1][2] - r_p - ground.height_up(nodes[t][-1][0], nodes[t][-1][1]) for t in ts]
    i = next(k for k, c in enumerate(clearance) if c <= 0.0)
    t_hit = ts[i]
    speed = np.linalg.norm(nodes[ts[i]][-1] - nodes[ts[i - 1]][-1]) / (ts[i] - ts[i - 1])
    strikes = [e for e in events if e["event"] == "ground_strike"]
    assert strikes and strikes[0]["what"] == "payload"
    e = strikes[0]
    assert float(e["t_s"]) == pytest.approx(t_hit, abs=1e-6)
    assert float(e["speed_mps"]) == pytest.approx(speed, rel=0.01)
    assert float(e["speed_mps"]) > 30.0                           # a dive at throttle 0: a strike, not a landing
    np.testing.assert_allclose([float(e[k]) for k in ("n_m", "e_m", "d_m")], nodes[t_hit][-1], atol=0.02)
    assert float(e["agl_m"]) == pytest.approx(clearance[i] + r_p, abs=0.02) and float(e["arc_m"]) == 0.0
    # the contact is in the truth too: the payload's ground reaction right after, and the episode's end
    after = [float(r["tip_contact_N"]) for r in truth if t_hit < float(r["t_s"]) <= t_hit + 0.1]
    assert max(after) > 1.0e3
    ends = [x for x in events if x["event"] == "ground_contact_end" and x["what"] == "payload"]
    assert ends and float(ends[0]["force_N"]) == pytest.approx(max(float(r["tip_contact_N"]) for r in truth), rel=1e-6)
    assert [t for sev, t in v.events if sev == SEV_CRITICAL][0] == f"Ground strike: payload at {float(e['speed_mps']):.1f} m/s"
    # one strike per contact episode: every strike row starts after CLEAR_S without contact
    starts = [float(x["t_s"]) for x in strikes if x["what"] == "payload"]
    assert len(starts) == len(ends) or len(starts) == len(ends) + 1
