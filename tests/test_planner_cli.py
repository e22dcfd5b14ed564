"""``towcable plan`` failure paths: an unreachable target (within the pre-flight time bound, beyond the
planner) exits 1 with plan.json success false, the worst violations by name and the binding constraint
families — one line naming the equation, the amount and the time; bad input exits 2 with one line."""
import json
import subprocess
import sys
from pathlib import Path

from companion.cli import main

ROOT = Path(__file__).resolve().parent.parent


def _scenario(tmp_path, planner_extra):
    src = (ROOT / "params/scenarios/paper.toml").read_text()
    base = ROOT / "params/scenarios"
    lines = []
    for line in src.splitlines():
        k = line.split("=")[0].strip()
        if k in ("aircraft", "cable", "payload", "terrain") and '"' in line:
            rel = line.split('"')[1]
            line = f'{k} = "{(base / rel).resolve()}"'
        if k in ("tf_min_s", "tf_max_s"):
            continue
        lines.append(line)
        if line.strip() == "[planner]":
            lines += planner_extra
    p = tmp_path / "unreachable.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_unreachable_target_fails_cleanly(tmp_path):
    # 1.46 km from tip to target, but at most 12 s at <= 75 m/s: unreachable
    scn = _scenario(tmp_path, ["tf_min_s = 5.0", "tf_max_s = 12.0", "max_iter = 60"])
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "companion", "plan", str(scn), "--out", str(out), "--nodes", "20",
                        "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=100)
    assert r.returncode == 1, r.stderr
    doc = json.loads((out / "plan.json").read_text())
    assert doc["success"] is False
    assert doc["status"]
    assert doc["worst_violations"] and all("constraint" in v for v in doc["worst_violations"])
    assert "Traceback" not in r.stderr
    # which constraint binds (companion/planner/diagnose.py): the terminal condition, by equation, at t_f
    line = r.stderr.strip().splitlines()
    assert len(line) == 1 and "FAILED" in line[0]
    assert "(tf)=target (eq 3" in line[0] and "violated by" in line[0] and "at t = 12.0 s" in line[0]
    b = doc["binding_constraints"]
    assert b and b[0]["constraint"].startswith("tip_") and b[0]["unit"] == "m" and b[0]["violation"] > 1.0
    assert b[0]["t_s"] == doc["tf_s"] and b[0]["message"] in line[0]


def test_bad_input_exit_2(capsys, tmp_path):
    assert main(["plan", "--nodes", "abc", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--nodes" in err[0]
    assert main(["plan", str(tmp_path / "missing.toml"), "--out", str(tmp_path)]) == 2
