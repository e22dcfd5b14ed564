"""Every way a flight can end leaves a report (issue 15): `towcable fly` (paper scenario) is ended a
second into TRACK in five ways -- Ctrl-C (SIGINT to fly), SIGTERM to fly, SIGKILL of the companion,
SIGKILL of the sim, SIGKILL of fly -- in lockstep (at full speed) and in real time: ten flights, two
at a time.  Each must leave DIR/report.json with an "aborted" verdict naming the cause and no
process of the flight behind (by the PIDs in DIR/fly.json); fly itself (when not killed) exits 1 and
prints no miss distance.  The companion-kill flights also show, in the sim's tlog, the vehicle's own
reaction: LOITER within 1.5 s (sim time) of the last setpoint it received (under lockstep the sim
first waits LS_GRACE, 10 s of wall time, for a setpoint, then runs on).  Each flight must still be
in TRACK when it is ended (else it ended by itself and the case proves nothing)."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
WAYS = ("ctrl_c", "sigterm_fly", "kill_companion", "kill_sim", "kill_fly")
CAUSE = {"ctrl_c": "interrupted (SIGINT)", "sigterm_fly": "stopped by SIGTERM", "kill_companion": "companion lost",
         "kill_sim": "sim lost", "kill_fly": "towcable fly died"}
# the companion's own exit reason: fly stops it with SIGINT; a dead fly reaches it as SIGTERM
COMPANION_CAUSE = {"ctrl_c": "interrupted (SIGINT)", "sigterm_fly": "interrupted (SIGINT)",
                   "kill_fly": "towcable fly died"}
CASES = [(w, ls) for ls in (True, False) for w in WAYS]
LOITER = 12


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _start(name, lockstep, scn, base):
    out = base / (name + ("_ls" if lockstep else "_rt"))
    argv = [sys.executable, "-m", "companion", "fly", str(scn), "--out", str(out), "--no-figures", "--timeout", "200",
            "--speed", "0" if lockstep else "1"] + (["--lockstep"] if lockstep else [])
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV, cwd=ROOT)
    return {"way": name, "lockstep": lockstep, "out": out, "p": p, "lines": [], "t0": time.monotonic()}


def _kill(case):
    """Wait for TRACK (+1 s), then end the flight the case's way."""
    p, out = case["p"], case["out"]
    for line in p.stdout:
        case["lines"].append(line)
        if "phase TRACK" in line or time.monotonic() - case["t0"] > 150:
            break
    time.sleep(1.0)
    pids = json.loads((out / "fly.json").read_text())["pids"]
    case["still_flying"] = p.poll() is None and _alive(pids["companion"]) and _alive(pids["sim"])
    case["pids"] = pids
    way = case["way"]
    target, sig = {"ctrl_c": (pids["fly"], signal.SIGINT), "sigterm_fly": (pids["fly"], signal.SIGTERM),
                   "kill_companion": (pids["companion"], signal.SIGKILL), "kill_sim": (pids["sim"], signal.SIGKILL),
                   "kill_fly": (pids["fly"], signal.SIGKILL)}[way]
    case["t_kill"] = time.monotonic()
    os.kill(target, sig)


def _collect(case, timeout=120):
    p = case["p"]
    try:
        rest = p.communicate(timeout=timeout)[0]
    except subprocess.TimeoutExpired:
        p.kill()
        rest = p.communicate()[0]
    case["stdout"] = "".join(case["lines"]) + (rest or "")
    case["rc"] = p.returncode
    # a SIGKILLed fly: its companion writes the report once the sim is gone; the children end by themselves
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and (any(_alive(pid) for pid in case["pids"].values())
                                        or not (case["out"] / "report.json").is_file()):
        time.sleep(0.2)
    case["left"] = [(k, pid) for k, pid in case["pids"].items() if _alive(pid)]
    for _, pid in case["left"]:
        os.kill(pid, signal.SIGKILL)
    return case


def _loiter_delay(tlog):
    """Sim seconds from the last SET_ATTITUDE_TARGET the vehicle received to its first LOITER heartbeat
    after it (tlog stamps: wall epoch at start + sim time)."""
    from pymavlink import mavutil
    m = mavutil.mavlink_connection(str(tlog))
    last_sp = loiter = None
    while True:
        x = m.recv_match(type=["SET_ATTITUDE_TARGET", "HEARTBEAT"])
        if x is None:
            break
        if x.get_type() == "SET_ATTITUDE_TARGET":
            last_sp, loiter = x._timestamp, None
        elif x.get_srcSystem() == 1 and x.get_srcComponent() == 1 and x.custom_mode == LOITER and loiter is None:
            loiter = x._timestamp
    m.close()
    return None if last_sp is None or loiter is None else loiter - last_sp


@pytest.fixture(scope="module")
def matrix(tmp_path_factory):
    base = tmp_path_factory.mktemp("kill")
    scn = ROOT / "params" / "scenarios" / "paper.toml"
    done = {}
    todo = list(CASES)
    while todo:
        batch = [_start(w, ls, scn, base) for w, ls in todo[:2]]
        todo = todo[2:]
        try:
            for c in batch:
                _kill(c)
            for c in batch:
                done[(c["way"], c["lockstep"])] = _collect(c)
        finally:
            for c in batch:
                if c["p"].poll() is None:
                    c["p"].kill()
    return done


@pytest.mark.timeout(900)       # the module fixture's 10 flights (5 batches of 2, each up to 150 s to TRACK) count here
@pytest.mark.parametrize("way,lockstep", CASES, ids=[f"{w}-{'lockstep' if ls else 'realtime'}" for w, ls in CASES])
def test_every_ending_leaves_a_report(matrix, way, lockstep):
    c = matrix[(way, lockstep)]
    rep_path = c["out"] / "report.json"
    assert rep_path.is_file(), c["stdout"][-3000:]
    rep = json.loads(rep_path.read_text())
    v = rep["verdict"]
    delay = _loiter_delay(c["out"] / "sim" / "sim.tlog") if way == "kill_companion" else None
    print(f"{way} {'lockstep' if lockstep else 'real time'}: exit {c['rc']}, verdict {v['summary']!r}, "
          f"LOITER delay {delay}, left {c['left']}")
    assert c["left"] == [], f"processes left behind: {c['left']}"
    assert c["still_flying"], "the flight ended before it was killed"
    assert not rep.get("provisional"), rep.get("provisional")
    assert v["met"] is False and v["outcome"] == "aborted"
    assert v["violations"][0]["kind"] == "aborted" and CAUSE[way] in v["summary"], v["summary"]
    assert rep["miss_m"] is None and rep["schema_version"] >= 2
    assert "Traceback" not in c["stdout"], c["stdout"][-3000:]
    if way != "kill_fly":
        assert c["rc"] == 1, c["stdout"][-2000:]
        last = c["stdout"].strip().splitlines()[-1]
        assert last.startswith("towcable fly: verdict: aborted:") and "miss" not in last, last
    else:
        assert rep.get("report_written_by") == "companion"
    if way in COMPANION_CAUSE:
        comp = json.loads((c["out"] / "companion" / "companion.json").read_text())
        assert comp["exit_reason"] == f"aborted: {COMPANION_CAUSE[way]}", comp["exit_reason"]
        assert (c["out"] / "companion" / "flown.npz").is_file()
    if way == "kill_companion":
        assert delay is not None and 0.0 < delay <= 1.5, delay
        assert rep["mode_at_sim_stop"] == "LOITER"


def test_fly_killed_before_its_flight_leaves_a_report(tmp_path):
    """SIGKILL of fly while its companion still builds the planner: report.json exists (fly's provisional
    one, or the companion's), its verdict aborted, and both children end by themselves."""
    out = tmp_path / "early"
    p = subprocess.Popen([sys.executable, "-m", "companion", "fly", "paper", "--out", str(out), "--no-figures",
                          "--quiet", "--speed", "0", "--lockstep"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, env=ENV, cwd=ROOT)
    t_end = time.monotonic() + 60
    pids = {}
    while time.monotonic() < t_end and "companion" not in pids:
        try:
            pids = json.loads((out / "fly.json").read_text())["pids"]
        except (OSError, ValueError, KeyError):
            time.sleep(0.05)
    os.kill(p.pid, signal.SIGKILL)
    p.wait(10)
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and any(_alive(pid) for pid in pids.values()):
        time.sleep(0.2)
    assert "companion" in pids and not any(_alive(pid) for pid in pids.values()), pids
    v = json.loads((out / "report.json").read_text())["verdict"]
    print("verdict:", v["summary"])
    assert v["outcome"] == "aborted" and not v["met"]
    assert v["summary"] in ("aborted: towcable fly died", "aborted: towcable fly ended before its flight")
