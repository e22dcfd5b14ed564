"""Whole lockstep flights for the tests: ``towcable fly`` (sim + companion) as a subprocess on a copy of
the paper scenario with a short exit, its report, companion record and setpoints read back.

Every process started is stopped by its PID; the flight is bounded by ``timeout``."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCN = ROOT / "params" / "scenarios" / "paper.toml"
SHORT_FLIGHT_START_S = 7.0      # tests/conftest.py short_flight: first plan at this sim time (latency delays a start) [s]
ENV = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def short_exit_scenario(tmp, exit_s=2.0, **companion):
    """The paper scenario written to ``tmp`` with absolute component paths, a ``exit_s`` exit and the
    [companion] settings ``companion`` (name=number)."""
    text = SCN.read_text()
    base = SCN.parent.resolve()
    for key in ("aircraft", "cable", "payload", "terrain"):       # the component files, absolute
        for line in text.splitlines():
            if line.startswith(f"{key} = "):
                rel = line.split("=", 1)[1].split("#")[0].strip().strip('"')
                text = text.replace(line, f'{key} = "{(base / rel).resolve()}"')
    path = tmp / "short_exit.toml"
    extra = "".join(f"{k} = {v!r}\n" for k, v in companion.items())
    path.write_text(text + f"\n[companion]\nexit_duration_s = {exit_s:g}\n{extra}")
    return path


def fly_lockstep(scn, out, load=0, sim_args=(), timeout=400, expect_met=True):
    """``towcable fly scn --speed 0 --lockstep`` (``load`` busy processes beside it, ``sim_args``
    passed to the sim); asserts it exited 0 (the verdict met) if ``expect_met``, else that it wrote
    its report; returns (report, companion record, setpoints array)."""
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    try:
        r = subprocess.run([sys.executable, "-m", "companion", "fly", str(scn), "--out", str(out), "--speed", "0",
                            "--lockstep", "--quiet", "--no-figures", *[f"--sim-arg={a}" for a in sim_args]],
                           capture_output=True, text=True, timeout=timeout, env=ENV, cwd=ROOT)
    finally:
        for p in busy:
            p.kill()
            p.wait(5)
    assert r.returncode == 0 or not expect_met, r.stdout[-2000:] + r.stderr[-2000:]
    assert (out / "report.json").exists(), r.stdout[-2000:] + r.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    comp = json.loads((out / "companion" / "companion.json").read_text())
    sp = np.load(out / "companion" / "flown.npz")["setpoints"]
    return rep, comp, sp
