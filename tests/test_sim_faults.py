"""Fault injection in the sim (docs/protocol.md "Fault injection"), through the CLI-started sim at
--speed 1 (so wall and sim time agree and the link latency can be measured on the wall clock):

    --tlm-drop 0.3 --tlm-latency 0.5 --seed 5   companion link only; the --out link is untouched
    --payload-gps-loss 1,1.5                     no payload position from t = 1 s to 2.5 s
    --gust 2,1,-8,0,0                            air velocity + (-8, 0, 0) m/s NED for t in [2, 3) s
    --winch-stall-at 3                           the drum freezes at t = 3 s

One sim, one recording of both links over ~5 s; each test checks one fault against an independent
expectation (the drop hash recomputed here, the other link's arrival times, the truth log's
velocities and the known gust, the winch's own telemetry)."""
from __future__ import annotations

import math
import select
import time

import numpy as np
import pytest

from sim_harness import Client, SimProc, csv_rows, mav

HEALTHY, LOCKED = 1, 16
DT = 1.0 / 120.0
SEED, DROP, LAT = 5, 0.3, 0.5
GPS_LOSS = (1.0, 1.5)
GUST = (2.0, 1.0, np.array([-8.0, 0.0, 0.0]))
STALL_AT = 3.0
T_END = 5.0


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    logdir = tmp_path_factory.mktemp("faultlog")
    watcher = Client.listening()
    sim = SimProc("--speed", "1", "--port", "0", "--log", str(logdir), "--out", f"udp:127.0.0.1:{watcher.port}",
                  "--tlm-drop", str(DROP), "--tlm-latency", str(LAT), "--seed", str(SEED),
                  "--payload-gps-loss", f"{GPS_LOSS[0]},{GPS_LOSS[1]}",
                  "--gust", f"{GUST[0]},{GUST[1]},{','.join(str(x) for x in GUST[2])}",
                  "--winch-stall-at", str(STALL_AT))
    comp = Client(sim.port)
    rec = {"comp": [], "watch": []}
    try:
        watcher.wait("HEARTBEAT")
        watcher.c.mav.command_long_send(1, 1, mav.MAV_CMD_DO_WINCH, 0, 1, 2, 0, 1.0, 0, 0, 0)   # pay out 1 m/s
        socks = {comp.c.port.fileno(): ("comp", comp), watcher.c.port.fileno(): ("watch", watcher)}
        t_watch = 0.0
        deadline = time.monotonic() + 3 * T_END
        while t_watch < T_END and time.monotonic() < deadline:
            r, _, _ = select.select(list(socks), [], [], 0.05)
            for fd in r:
                name, c = socks[fd]
                while True:
                    m = c.c.recv_msg()
                    if m is None:
                        break
                    if m.get_type() == "BAD_DATA":
                        continue
                    rec[name].append((time.monotonic(), m))
                    if name == "watch" and m.get_type() == "ATTITUDE" and m.get_srcSystem() == 1:
                        t_watch = m.time_boot_ms / 1000.0
        yield sim, comp, watcher, rec, logdir
    finally:
        comp.close()
        watcher.close()
        sim.stop()


def _of(rec, mtype, sysid=1):
    return [(w, m) for w, m in rec if m.get_type() == mtype and m.get_srcSystem() == sysid]


def test_drops_are_the_seeded_hash_and_only_on_the_companion_link(run):
    from sim.mavlink_link import drop_draw
    _, _, _, rec, _ = run
    watch = {m.time_boot_ms for _, m in _of(rec["watch"], "ATTITUDE")}
    comp = {m.time_boot_ms for _, m in _of(rec["comp"], "ATTITUDE")}
    lo, hi = 500, int((T_END - LAT - 0.3) * 1000)          # well inside both recordings
    window = sorted(t for t in watch if lo <= t <= hi)
    assert len(window) > 50
    # the watcher (no faults) got every 20 Hz ATTITUDE: consecutive stamps 50 ms apart
    assert max(np.diff(window)) <= 51
    kept = [t for t in window if drop_draw(SEED, round(t * 120 / 1000), 1, mav.MAVLINK_MSG_ID_ATTITUDE, 0) >= DROP]
    got = sorted(t for t in comp if lo <= t <= hi)
    frac = 1 - len(got) / len(window)
    print(f"\ntelemetry drop: {len(window) - len(got)} of {len(window)} ATTITUDE dropped ({frac:.2f}; set {DROP})")
    assert got == kept, "the companion gets exactly the messages the seeded hash keeps"
    assert abs(frac - DROP) < 0.15


def test_drop_draw_is_uniform_and_seeded():
    from sim.mavlink_link import drop_draw
    a = np.array([drop_draw(1, f, 1, 30, 0) for f in range(4000)])
    b = np.array([drop_draw(2, f, 1, 30, 0) for f in range(4000)])
    assert np.array_equal(a, [drop_draw(1, f, 1, 30, 0) for f in range(4000)])     # same seed, same draws
    assert np.mean((a < 0.3) == (b < 0.3)) < 0.7                                    # another seed: others
    for p in (0.1, 0.3, 0.7):   # binomial: 4000 draws, 5 sigma
        assert abs(np.mean(a < p) - p) < 5 * math.sqrt(p * (1 - p) / 4000)


def test_latency_on_the_companion_link(run):
    _, _, _, rec, _ = run
    w_watch = {m.time_boot_ms: w for w, m in _of(rec["watch"], "ATTITUDE")}
    lags = [w - w_watch[m.time_boot_ms] for w, m in _of(rec["comp"], "ATTITUDE") if m.time_boot_ms in w_watch]
    lag = float(np.median(lags))
    print(f"\ntelemetry latency: median {lag:.3f} s wall at --speed 1 (set {LAT} s of sim time), "
          f"spread {np.percentile(lags, 5):.3f}..{np.percentile(lags, 95):.3f} s")
    assert len(lags) > 30 and abs(lag - LAT) < 0.06


def test_payload_gps_loss(run):
    _, _, _, rec, _ = run
    pos = sorted(m.time_boot_ms / 1000.0 for _, m in rec["watch"] if m.get_srcSystem() == 2
                 and m.get_type() in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"))
    t0, t1 = GPS_LOSS[0], GPS_LOSS[0] + GPS_LOSS[1]
    assert not [t for t in pos if t0 + 2 * DT < t < t1 - 2 * DT], "no payload position while its GPS is lost"
    assert [t for t in pos if t0 - 0.5 < t < t0] and [t for t in pos if t1 < t < t1 + 0.5]
    hb = [w for w, m in _of(rec["watch"], "HEARTBEAT", sysid=2)]
    assert len(hb) >= 4, "the tracker keeps its heartbeat"
    texts = [m.text for _, m in _of(rec["watch"], "STATUSTEXT")]
    assert "Payload GPS lost" in texts and "Payload GPS regained" in texts


def test_gust_changes_the_airspeed_by_the_gust(run):
    """truth.csv: airspeed = |v - wind| with wind = the mean (zero in the paper scenario) + the gust
    inside its window; the gust raises the airspeed at once (the ground velocity cannot jump)."""
    sim, _, _, _, logdir = run
    sim.stop()                       # flush the logs
    rows = csv_rows(logdir / "truth.csv")
    t0, dur, g = GUST
    res_in, res_out, jump = [], [], None
    prev = None   # airspeed [m/s]
    for r in rows:
        t = float(r["t_s"])
        v = np.array([float(r["vn_mps"]), float(r["ve_mps"]), float(r["vd_mps"])])
        inside = t0 + 2 * DT < t < t0 + dur - DT
        outside = t < t0 - DT or t > t0 + dur + 2 * DT
        a = float(r["airspeed_mps"])
        if inside:
            res_in.append(a - np.linalg.norm(v - g))
        elif outside:
            res_out.append(a - np.linalg.norm(v))
        if t < t0 - DT:
            prev = a                                    # the last row before the gust
        elif t > t0 + 2 * DT and jump is None:          # the first row inside it
            jump = (a - prev, np.linalg.norm(v - g) - np.linalg.norm(v))
    res_in, res_out = np.abs(res_in), np.abs(res_out)
    print(f"\ngust: airspeed jump {jump[0]:.2f} m/s at t = {t0} s (|v - gust| - |v| = {jump[1]:.2f}); "
          f"|airspeed - |v - wind|| max {res_in.max():.3f} (in) / {res_out.max():.3f} m/s (out)")
    assert len(res_in) > 15 and res_in.max() < 0.3 and res_out.max() < 0.3
    assert abs(jump[0] - jump[1]) < 0.5 and jump[0] > 5.0


def test_winch_stall(run):
    _, _, watcher, rec, _ = run
    ws = [m for _, m in _of(rec["watch"], "WINCH_STATUS")]
    before = [m for m in ws if STALL_AT - 1.0 < m.time_usec * 1e-6 < STALL_AT - DT]
    after = [m for m in ws if m.time_usec * 1e-6 > STALL_AT + 2 * DT]
    assert before and all(m.speed > 0.9 and m.status & HEALTHY for m in before), "paying out before"
    assert after and all(m.speed == 0.0 and not m.status & HEALTHY and m.status & LOCKED for m in after)
    assert max(m.line_length for m in after) - min(m.line_length for m in after) < 1e-6
    texts = [m for _, m in _of(rec["watch"], "STATUSTEXT") if m.text == "Winch stalled"]
    assert texts and texts[0].severity == mav.MAV_SEVERITY_CRITICAL


def test_runtime_params_clear_the_faults(tmp_path):
    """SIM_TLM_DROP / SIM_TLM_LAT / SIM_WINCH_STALL at run time (a sim of its own, --speed 0)."""
    watcher = Client.listening()
    sim = SimProc("--speed", "0", "--port", "0", "--out", f"udp:127.0.0.1:{watcher.port}",
                  "--tlm-drop", "1", "--winch-stall-at", "0")
    comp = Client(sim.port)
    try:
        watcher.wait("HEARTBEAT")
        r = watcher.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 1.0)
        assert r.result == mav.MAV_RESULT_FAILED
        assert comp.c.recv_match(type="ATTITUDE", blocking=True, timeout=0.5) is None   # drop 1: nothing
        for name, val in (("SIM_TLM_DROP", 0.0), ("SIM_WINCH_STALL", 0.0)):
            watcher.c.mav.param_set_send(1, 1, name.encode(), val, mav.MAV_PARAM_TYPE_REAL32)
            assert watcher.wait("PARAM_VALUE", lambda m, n=name: m.param_id == n).param_value == val
        watcher.c.mav.param_set_send(1, 1, b"SIM_WINCH_STALL", 0.5, mav.MAV_PARAM_TYPE_REAL32)   # only 0 / 1
        assert watcher.wait("PARAM_VALUE", lambda m: m.param_id == "SIM_WINCH_STALL").param_value == 0.0
        comp.wait("ATTITUDE", timeout=5.0)
        assert watcher.command(mav.MAV_CMD_DO_WINCH, 1, 2, 0, 1.0).result == mav.MAV_RESULT_ACCEPTED
        watcher.wait("WINCH_STATUS", lambda m: m.speed > 0.5 and m.status & HEALTHY)
        watcher.c.mav.param_set_send(1, 1, b"SIM_TLM_LAT", 9.0, mav.MAV_PARAM_TYPE_REAL32)     # > 5 s: refused
        assert watcher.wait("PARAM_VALUE", lambda m: m.param_id == "SIM_TLM_LAT").param_value == 0.0
    finally:
        comp.close()
        watcher.close()
        assert sim.stop() == 0, sim.stderr()[-2000:]


def test_bad_fault_flags_one_line_exit_2(capsys):
    from sim.cli import main
    for args in (["--tlm-drop", "2"], ["--tlm-latency", "-1"], ["--winch-stall-at", "nan"],
                 ["--payload-gps-loss", "-1,2"], ["--payload-gps-loss", "1"], ["--gust", "1,0,0,0,0"],
                 ["--gust", "1,2,x,0,0"], ["--seed", "one"]):
        assert main(args) == 2, args
        lines = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith("towcable-sim: error:"), (args, lines)


def test_sensor_noise_is_seeded_white_and_telemetry_only():
    """scenario sim.noise_*: the reported aircraft / payload position, velocity, attitude and tension carry
    white noise of the given std (per axis, one draw per frame and system), seeded; the truth is untouched.
    In-process: one vehicle whose sensors device alone is stepped (the state stays put, so reported - truth
    is the noise alone), its messages built by the endpoint's telemetry."""
    import dataclasses

    from sim.mavlink_endpoint import MavlinkEndpoint
    from sim.params_table import build_table
    from sim.vehicle import Vehicle
    from towcable.constants import G0
    from towcable.params import load_scenario

    s = load_scenario(None)
    sig = {"noise_position_m": 2.0, "noise_velocity_mps": 0.3, "noise_attitude_deg": 0.5, "noise_tension_N": 40.0}
    s = dataclasses.replace(s, sim=dataclasses.replace(s.sim, noise_seed=3, **sig))
    v = Vehicle(s)
    ep = MavlinkEndpoint(v, [], build_table(v))
    ac = v.aircraft
    p0, v0, e0 = (np.array(ac.pos_ned, float), np.array(ac.vel_ned, float), np.array(ac.euler_rad, float))
    tip0, T0 = np.array(v.cable.tip_pos_ned, float), v.tension_N

    def build(msgid, sysid, tel=ep.telemetry):
        return tel.build(msgid, sysid)
    dp, dv, de, dT, dtip, first = [], [], [], [], [], None
    for k in range(1, 801):
        v.sensors.update(v.dt_s)
        lp = build(mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1)
        at = build(mav.MAVLINK_MSG_ID_ATTITUDE, 1)
        ws = build(mav.MAVLINK_MSG_ID_WINCH_STATUS, 1)
        pl = build(mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 2)
        dp.append(np.array([lp.x, lp.y, lp.z]) - p0)
        dv.append(np.array([lp.vx, lp.vy, lp.vz]) - v0)
        de.append(np.array([at.roll, at.pitch, at.yaw]) - e0)
        dT.append(ws.tension * G0 - T0)
        dtip.append(np.array([pl.x, pl.y, pl.z]) - tip0)
        first = first if first is not None else (lp.x, at.roll, ws.tension)
    dp, dv, de, dT, dtip = map(np.asarray, (dp, dv, de, dT, dtip))
    n = len(dT)
    for name, d, std in [("position", dp, 2.0), ("velocity", dv, 0.3), ("attitude", de, math.radians(0.5)),
                         ("tension", dT[:, None], 40.0), ("payload position", dtip, 2.0)]:
        got = d.std(axis=0)
        # the std of n normal samples is within 5 / sqrt(2 n) of sigma (5 sigma); float32 fields add ~1e-4 m
        assert np.all(np.abs(got / std - 1) < 5 / math.sqrt(2 * n)), (name, got, std)
        assert np.all(np.abs(d.mean(axis=0)) < 5 * std / math.sqrt(n) + 1e-3), (name, d.mean(axis=0))
    # white: consecutive frames uncorrelated; the payload's draws are not the aircraft's
    assert abs(np.corrcoef(dp[1:, 0], dp[:-1, 0])[0, 1]) < 5 / math.sqrt(n)
    assert abs(np.corrcoef(dp[:, 0], dtip[:, 0])[0, 1]) < 5 / math.sqrt(n)
    # the truth did not move, and the same seed repeats the same noise (a new vehicle, its first frame)
    assert np.array_equal(np.array(ac.pos_ned, float), p0) and v.tension_N == T0
    v2 = Vehicle(s)
    ep2 = MavlinkEndpoint(v2, [], build_table(v2))
    v2.sensors.update(v2.dt_s)
    assert (build(mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1, ep2.telemetry).x,
            build(mav.MAVLINK_MSG_ID_ATTITUDE, 1, ep2.telemetry).roll,
            build(mav.MAVLINK_MSG_ID_WINCH_STATUS, 1, ep2.telemetry).tension) == first


def test_turbulent_scenario_starts_in_steady_tow(tmp_path):
    """Turbulence is a zero-mean disturbance: the vehicle trims in the mean wind, then flies in the gusts.
    (A trim in the local turbulent air had a vertical gust it could not balance and refused to start.)"""
    import math
    import re
    from pathlib import Path

    from towcable.params import load_scenario
    from sim.vehicle import Vehicle

    root = Path(__file__).resolve().parent.parent / "params"
    text = (root / "scenarios" / "paper.toml").read_text().replace('"../', f'"{root.as_posix()}/')
    text = re.sub(r"^velocity_mps = .*$", "velocity_mps = [0.0, 5.0, 0.0]\nturbulence_intensity = 0.15",
                  text, count=1, flags=re.M)
    scn = tmp_path / "turb.toml"
    scn.write_text(text)
    v = Vehicle(load_scenario(scn))
    z0 = float(v.aircraft.pos_ned[2])
    speeds = []
    for _ in range(int(5 / v.dt_s)):
        v.step()
        speeds.append(v.aircraft.airspeed_mps)
    assert abs(float(v.aircraft.pos_ned[2]) - z0) < 15.0          # CRUISE holds altitude in the gusts
    assert 40.0 < min(speeds) and max(speeds) < 60.0
    assert max(speeds) - min(speeds) > 0.2                        # and the gusts are really there
    assert math.isfinite(v.tension_N)
