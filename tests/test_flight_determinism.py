"""Deterministic lockstep (issue 12 item 5): the same scenario and seed flown twice under
``--lockstep`` is the same flight — the same setpoints, the same replans (launch times, iteration
counts, decisions) and misses within 1 cm — even with the host's CPU loaded during one of the runs.

What makes it so (docs/flight.md "Determinism"): the sim holds lockstep setpoints (and the winch
command and the GUIDED entry they carry) to their stamps; every setpoint tick is computed from the
estimate at a fixed sim-time lag once every estimate up to it is in; the telemetry is re-phased while
the sim waits at the first setpoint; replans launch on a sim-time grid, are decided by iteration
limits, and the rendezvous and the exit are switched at ticks.  The paper scenario with a 2 s exit."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCN = ROOT / "params" / "scenarios" / "paper.toml"
ENV = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _scenario(tmp):
    text = SCN.read_text()
    base = SCN.parent.resolve()
    for key in ("aircraft", "cable", "payload", "terrain"):       # the component files, absolute
        for line in text.splitlines():
            if line.startswith(f"{key} = "):
                rel = line.split("=", 1)[1].split("#")[0].strip().strip('"')
                text = text.replace(line, f'{key} = "{(base / rel).resolve()}"')
    path = tmp / "short_exit.toml"
    path.write_text(text + "\n[companion]\nexit_duration_s = 2.0\n")
    return path


def _fly(scn, out, load=0):
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    try:
        r = subprocess.run([sys.executable, "-m", "companion", "fly", str(scn), "--out", str(out), "--speed", "0",
                            "--lockstep", "--quiet", "--no-figures"], capture_output=True, text=True, timeout=400,
                           env=ENV, cwd=ROOT)
    finally:
        for p in busy:
            p.kill()
            p.wait(5)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    comp = json.loads((out / "companion" / "companion.json").read_text())
    sp = np.load(out / "companion" / "flown.npz")["setpoints"]
    return rep, comp, sp


def test_lockstep_flight_is_repeatable_under_load(tmp_path):
    scn = _scenario(tmp_path)
    t0 = time.monotonic()
    a = _fly(scn, tmp_path / "idle")
    t1 = time.monotonic()
    b = _fly(scn, tmp_path / "loaded", load=2)
    t2 = time.monotonic()
    (ra, ca, spa), (rb, cb, spb) = a, b
    seq = [[(r["t_launch"], r.get("iterations"), r["accepted"]) for r in c["replans"]] for c in (ca, cb)]
    print(f"misses {ra['miss_m']:.4f} / {rb['miss_m']:.4f} m; replans {len(seq[0])} / {len(seq[1])}; "
          f"wall {t1 - t0:.0f} s idle, {t2 - t1:.0f} s loaded; nudged {ca['ticks_nudged']} / {cb['ticks_nudged']}")
    assert abs(ra["miss_m"] - rb["miss_m"]) <= 0.01
    assert seq[0] == seq[1]
    assert ca["t_start_s"] == cb["t_start_s"] and ca["ticks_nudged"] == cb["ticks_nudged"] == 0
    # the very same setpoints, tick by tick, over the whole flight
    n = min(len(spa), len(spb))
    assert n > 1000
    assert np.array_equal(spa[:n, 0], spb[:n, 0])
    assert np.abs(spa[:n] - spb[:n]).max() < 1e-9
