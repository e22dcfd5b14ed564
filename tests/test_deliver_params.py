"""The delivery's scenario fields (towcable/params.py ``Target``: mode, dwell_s, tip_height_m,
tip_speed_max_mps, dwell_radius_m) and the ``towcable plan --mode`` flag: defaults, shipped scenarios,
one-line errors for bad values (ParamsError / exit 2)."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from companion.cli import main
from towcable.params import ParamsError, load_scenario

ROOT = Path(__file__).resolve().parent.parent


def _copy(tmp_path, name):
    for sub in ("scenarios", "aircraft", "cable", "payload", "terrain"):
        shutil.copytree(ROOT / "params" / sub, tmp_path / sub)
    return tmp_path / "scenarios" / f"{name}.toml"


def test_defaults_and_shipped_delivery_scenarios():
    t = load_scenario("params/scenarios/paper.toml").target
    assert t.mode == "pass" and t.dwell_s > 0 and t.tip_height_m >= 0
    for name, L, v in (("deliver_600m", 600.0, 12.0), ("deliver_1200m", 1200.0, 5.0), ("deliver_1200m_wind", 1200.0, 8.0)):
        s = load_scenario(f"params/scenarios/{name}.toml")
        assert s.target.mode == "deliver" and s.target.tip_speed_max_mps == v
        assert s.initial.cable_length_m == L


@pytest.mark.parametrize("key,value,reason", [
    ("mode", '"sideways"', "must be one of 'pass', 'deliver'"),
    ("dwell_s", "-1.0", "must be in [0, 3600]"),
    ("tip_height_m", "-2.0", "must be in [0, 500]"),
    ("tip_speed_max_mps", "0.0", "must be > 0"),
    ("dwell_radius_m", "-5.0", "must be > 0"),
    ("mode", "3", "must be str"),
])
def test_bad_target_values_are_one_line_errors(tmp_path, key, value, reason):
    scn = _copy(tmp_path, "deliver_600m")
    text = scn.read_text()
    line = next(l for l in text.splitlines() if l.startswith(f"{key} ="))
    scn.write_text(text.replace(line, f"{key} = {value}"))
    with pytest.raises(ParamsError) as exc:
        load_scenario(scn)
    msg = str(exc.value)
    assert "\n" not in msg and f"target.{key}" in msg and reason in msg


def test_bad_mode_flag_exit_2(capsys, tmp_path):
    assert main(["plan", "paper", "--mode", "sideways", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--mode" in err[0]
    assert main(["plan", "deliver_600m", "--solver", "fatrop", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ipopt" in err[0]


def test_pass_mode_reports_the_tip_speed_at_the_rendezvous():
    from companion.deliver.report import rendezvous_tip_speed
    from companion.planner.planner import Planner
    from companion.planner.result import state_at
    s = load_scenario("params/scenarios/paper.toml")
    P = Planner(s, N=20)
    plan = P.solve()
    assert plan.success
    rep = rendezvous_tip_speed(P.model, s, plan.X[-1])
    dt = 1e-3
    a, b = (P.model.tip(z) for z in state_at(P.model, plan, [plan.T - dt, plan.T]))
    v_fd = float(np.linalg.norm(np.asarray(b).ravel() - np.asarray(a).ravel()) / dt)
    assert rep["tip_speed_at_rendezvous_mps"] == pytest.approx(v_fd, rel=1e-3)
    assert rep["within_tip_speed_limit"] == (v_fd <= s.target.tip_speed_max_mps)
    assert rep["tip_speed_at_rendezvous_mps"] > 20.0          # the paper's pass is fast: the reason to deliver
