"""Process helpers shared by the benchmarks: start ``towcable-sim`` as a user would, stop by PID."""
from __future__ import annotations

import os
import re
import select
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def start_sim(*args, speed="1"):
    """``python -m sim --speed SPEED --port 0 ARGS``; returns (process, its companion port)."""
    p = subprocess.Popen([sys.executable, "-m", "sim", "--speed", speed, "--port", "0", *args], cwd=ROOT,
                         env=env(), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    r, _, _ = select.select([p.stdout], [], [], 60.0)
    line = p.stdout.readline() if r else ""
    m = re.search(r"companion udp:127\.0\.0\.1:(\d+)", line)
    if not m:
        stop(p)
        raise SystemExit(f"sim did not get ready: {line!r}")
    return p, int(m.group(1))


def stop(p, timeout=15.0):
    """SIGTERM by PID (``towcable fly`` stops its own children), then SIGKILL."""
    if p is None or p.poll() is not None:
        return
    p.terminate()
    try:
        p.wait(timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(5)
