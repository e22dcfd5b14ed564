"""Truth and belief apart (issue 13 item 1, campaign side): the sim's scenario gets every dispersion, the
companion's belief (``[fly] belief = "nominal"``) only the known ones, no wind or a forecast with an error,
and its own terrain map; ``towcable fly --belief FILE`` starts the companion with FILE and records both
scenarios in report.json.  No flights here (fly's children are stand-ins that record their argv)."""
from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from companion.campaign import dispersion as D
from companion.campaign.scenario_writer import render_run
from towcable.params import ParamsError, load_scenario

from campaign_harness import render, uniform, write_spec

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "params" / "scenarios" / "paper.toml"
WIND = REPO / "params" / "scenarios" / "wind.toml"


def _spec(tmp_path, dispersions, fly='belief = "nominal"\n', scenario=PAPER, runs=8):
    return write_spec(tmp_path, f"[fly]\n{fly}\n{dispersions}", name="b", scenario=scenario, seed=5, runs=runs)


_u = uniform


def _both(tmp_path, spec, i):
    """(values, truth scenario, belief scenario, folder) of run i."""
    v, d = render(tmp_path, spec, i)
    return v, load_scenario(d / "scenario.toml"), load_scenario(d / "belief" / "scenario.toml"), d


MIXED = (_u("m", "payload.mass_kg", 0.6, 1.6, how="scale") + _u("cd", "payload.cd", 0.5, 1.5, known=True)
         + _u("ws", "wind.speed_mps", 2, 10) + _u("wf", "wind.from_deg", 0, 360)
         + _u("a", "target.along_m", -400, 600, known=True) + _u("c", "target.across_m", -400, 400)
         + _u("d", "initial.heading_offset_deg", -90, 90, known=True) + _u("L", "cable.length_m", 400, 900, known=True)
         + _u("z", "initial.altitude_m", 350, 700, known=True))


def test_unknown_dispersions_reach_only_the_truth(tmp_path):
    spec = _spec(tmp_path, MIXED)
    base = spec.base
    for i in range(4):
        v, truth, belief, d = _both(tmp_path, spec, i)
        # the truth has every draw
        assert truth.payload.mass_kg == pytest.approx(base.payload.mass_kg * v["m"])
        assert math.hypot(*truth.wind.velocity_mps[:2]) == pytest.approx(v["ws"])
        # unknown: the belief keeps the base values; no wind is given
        assert belief.payload.mass_kg == base.payload.mass_kg
        assert belief.wind.velocity_mps == [0.0, 0.0, 0.0]
        # known: the belief has the truth's values
        assert belief.payload.cd == truth.payload.cd == v["cd"]
        assert belief.initial.heading_deg == truth.initial.heading_deg != base.initial.heading_deg
        assert belief.initial.link_lengths_m == truth.initial.link_lengths_m
        assert (belief.winch.length_min_m, belief.winch.length_max_m) == (truth.winch.length_min_m,
                                                                          truth.winch.length_max_m)
        assert belief.initial.position_m == truth.initial.position_m
        # the target was moved by a known and an unknown offset: the belief keeps the base target
        assert truth.target.position_m != base.target.position_m
        assert belief.target.position_m == base.target.position_m
        # its own files: components and terrain map inside belief/
        for k in ("aircraft", "cable", "payload", "terrain"):
            assert Path(belief.files[k]).parent == (d / "belief").resolve()
        assert Path(belief.files["terrain"]).read_bytes() == Path(base.terrain_path).read_bytes()
        assert belief.sim == base.sim


def test_known_target_and_known_wind(tmp_path):
    spec = _spec(tmp_path, _u("a", "target.along_m", -400, 600, known=True) + _u("c", "target.across_m", -400, 400, known=True)
                 + _u("ws", "wind.speed_mps", 2, 10, known=True) + _u("wf", "wind.from_deg", 0, 360, known=True)
                 + _u("t", "wind.turbulence_intensity", 0.0, 0.15))
    for i in range(3):
        v, truth, belief, _ = _both(tmp_path, spec, i)
        assert belief.target.position_m == truth.target.position_m
        assert belief.wind.velocity_mps == truth.wind.velocity_mps and math.hypot(*belief.wind.velocity_mps[:2]) > 1
        assert truth.wind.turbulence_intensity == v["t"] and belief.wind.turbulence_intensity == 0.0


def test_the_companions_own_settings_always_reach_its_belief(tmp_path):
    spec = _spec(tmp_path, _u("tf", "planner.tf_max_s", 90, 150) + _u("g", "companion.winch_gain", 0.5, 2, how="scale")
                 + _u("m", "payload.mass_kg", 100, 200))
    v, truth, belief, _ = _both(tmp_path, spec, 0)
    assert belief.planner.tf_max_s == truth.planner.tf_max_s == v["tf"]
    assert belief.companion.winch_gain == truth.companion.winch_gain == spec.base.companion.winch_gain * v["g"]
    assert belief.payload.mass_kg == spec.base.payload.mass_kg != truth.payload.mass_kg


def test_base_wind_is_not_given_to_a_nominal_companion(tmp_path):
    spec = _spec(tmp_path, _u("m", "payload.mass_kg", 100, 200), scenario=WIND)
    _, truth, belief, _ = _both(tmp_path, spec, 0)
    assert truth.wind.velocity_mps == spec.base.wind.velocity_mps and math.hypot(*truth.wind.velocity_mps) > 4
    assert belief.wind.velocity_mps == [0.0, 0.0, 0.0]


def test_forecast_error_statistics(tmp_path):
    sigma = 1.5
    spec = _spec(tmp_path, _u("ws", "wind.speed_mps", 0, 10) + _u("wf", "wind.from_deg", 0, 360),
                 fly=f'belief = "nominal"\nbelief_wind = "forecast"\nforecast_error_mps = {sigma}\n', runs=400)
    import tomllib
    errs = []
    for i in range(400):
        v = D.sample_run(spec.seed, i, spec.distributions)
        files = render_run(spec, i, v)
        wt = tomllib.loads(files["scenario.toml"])["wind"]["velocity_mps"]
        wb = tomllib.loads(files["belief/scenario.toml"])["wind"]["velocity_mps"]
        chi = math.radians(v["wf"])
        assert wt == pytest.approx([-v["ws"] * math.cos(chi), -v["ws"] * math.sin(chi), 0.0])
        assert wb[2] == wt[2]
        errs.append(np.subtract(wb[:2], wt[:2]))
        if i == 0:
            assert render_run(spec, 0, v) == files          # reproducible from (seed, run)
    e = np.array(errs)
    n = len(e)
    assert np.all(np.abs(e.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    assert np.all(np.abs(e.std(axis=0, ddof=1) / sigma - 1) < 0.12)
    assert abs(np.corrcoef(e.T)[0, 1]) < 0.15


def test_belief_truth_writes_no_belief_files(tmp_path):
    spec = _spec(tmp_path, _u("m", "payload.mass_kg", 100, 200), fly="")
    assert spec.fly.belief == "truth"
    files = render_run(spec, 0, D.sample_run(spec.seed, 0, spec.distributions))
    assert not [f for f in files if f.startswith("belief/")]


@pytest.mark.parametrize("fly,disp,key", [
    ('belief = "oracle"\n', "", "fly.belief"),
    ('belief_wind = "forecast"\n', "", "fly.belief_wind"),
    ('belief = "nominal"\nbelief_wind = "gfs"\n', "", "fly.belief_wind"),
    ('belief = "nominal"\nforecast_error_mps = -1.0\n', "", "fly.forecast_error_mps"),
    ("open_loop = true\ncompare_open_loop = true\n", "", "fly.compare_open_loop"),
    ("", '[dispersions.m]\nparam = "payload.mass_kg"\ndist = "constant"\nvalue = 1.0\nknown = "yes"\n',
     "dispersions.m.known"),
])
def test_spec_errors(tmp_path, fly, disp, key):
    with pytest.raises(ParamsError) as ei:
        _spec(tmp_path, disp, fly=fly)
    msg = str(ei.value)
    assert "\n" not in msg and f": {key}: " in msg, msg


# ------------------------------------------------------------------------------- towcable fly --belief
class _FakeProc:
    returncode = 0

    def wait(self, timeout=None):
        return 0

    def poll(self):
        return 0


class _FakeChild:
    """Stands in for fly's sim and companion processes: records argv, says 'ready', exits 0."""
    started: list = []

    pid = None

    def __init__(self, name, argv, echo, env=None, log_path=None):
        self.name, self.argv, self.all, self.p = name, list(argv), [], _FakeProc()
        _FakeChild.started.append(self)

    def wait_line(self, pattern, timeout):
        return re.search(pattern, "planner ready; ready")

    def stop(self, grace=5.0):
        return 0


def _digest(scn):
    h = hashlib.sha256()
    for k in ("scenario", "aircraft", "cable", "payload", "terrain"):
        h.update(k.encode() + b"\0" + Path(scn.files[k]).read_bytes() + b"\0")
    return h.hexdigest()


def _fly(monkeypatch, argv):
    import companion.cmd_fly as F
    from companion.cli import main
    _FakeChild.started = []
    monkeypatch.setattr(F, "_Child", _FakeChild)
    rc = main(["fly"] + argv)
    return rc, {c.name: c.argv for c in _FakeChild.started}


def test_fly_belief_starts_the_companion_with_it_and_records_both(tmp_path, monkeypatch):
    spec = _spec(tmp_path, MIXED)
    _, truth, belief, d = _both(tmp_path, spec, 1)
    out = tmp_path / "fly"
    rc, argv = _fly(monkeypatch, [str(d / "scenario.toml"), "--belief", str(d / "belief" / "scenario.toml"),
                                  "--out", str(out), "--no-figures", "--quiet"])
    assert rc == 1                     # the stand-in children fly nothing: the verdict is "aborted"
    comp, sim = argv["companion"], argv["sim"]
    assert comp[3] == "companion" and Path(comp[4]) == (d / "belief" / "scenario.toml").resolve()
    assert sim[2] == "sim" and Path(sim[3]).resolve() == (d / "scenario.toml").resolve()
    rep = json.loads((out / "report.json").read_text())
    sf = rep["scenario_files"]
    assert Path(sf["truth"]["path"]) == truth.path and Path(sf["belief"]["path"]) == belief.path
    assert sf["truth"]["sha256"] == _digest(truth) and sf["belief"]["sha256"] == _digest(belief)
    assert sf["truth"]["sha256"] != sf["belief"]["sha256"]
    assert rep["scenario"] == str(truth.path)                   # the report measures the truth


def test_fly_without_belief_gives_the_companion_the_scenario_without_its_wind(tmp_path, monkeypatch):
    """Issue 13 item 1: without --belief the companion is given DIR/companion/belief.toml, the truth
    scenario with no wind (or its forecast), no [sim] section and the same component files; the sim
    flies the truth; ``--belief-wind truth`` hands over the true wind (companion/belief.py)."""
    wind = WIND
    truth = load_scenario(wind)
    for mode, want in (("auto", [0.0, 0.0, 0.0]), ("truth", truth.wind.velocity_mps)):
        out = tmp_path / f"fly-{mode}"
        rc, argv = _fly(monkeypatch, [str(wind), "--out", str(out), "--no-figures", "--quiet", "--belief-wind", mode])
        assert rc == 1 and Path(argv["sim"][3]).resolve() == wind.resolve()   # stand-ins fly nothing: aborted
        path = Path(argv["companion"][4])
        assert path == (out / "companion" / "belief.toml").resolve()
        b = load_scenario(path)
        assert b.wind.velocity_mps == want and b.wind.turbulence_intensity == 0.0
        assert "\n[sim]" not in path.read_text()
        assert b.target == truth.target and b.initial == truth.initial and b.planner == truth.planner
        for k in ("aircraft", "cable", "payload", "terrain"):
            assert Path(b.files[k]) == Path(truth.files[k]).resolve()
        rep = json.loads((out / "report.json").read_text())
        assert rep["belief_wind"] == ("calm" if mode == "auto" else "truth")
        sf = rep["scenario_files"]
        assert sf["truth"]["sha256"] == _digest(truth) and Path(sf["belief"]["path"]) == path


def test_fly_belief_wind_forecast(tmp_path, monkeypatch):
    """A scenario's wind.forecast_mps becomes the belief's wind (auto and forecast); asking for a
    forecast the scenario does not have is one line, exit 2."""
    text = WIND.read_text().replace(
        "seed = 1\n", "seed = 1\nforecast_mps = [-1.0, 4.0, 0.0]\n").replace('"../', f'"{REPO}/params/')
    scn = tmp_path / "wind_forecast.toml"
    scn.write_text(text)
    rc, argv = _fly(monkeypatch, [str(scn), "--out", str(tmp_path / "f"), "--no-figures", "--quiet"])
    assert rc == 1 and load_scenario(argv["companion"][4]).wind.velocity_mps == [-1.0, 4.0, 0.0]
    rc, argv = _fly(monkeypatch, [str(PAPER), "--out", str(tmp_path / "g"), "--quiet", "--belief-wind", "forecast"])
    assert rc == 2 and not argv


def test_fly_bad_belief_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    bad = tmp_path / "belief.toml"
    bad.write_text("[scenario\n")
    rc, argv = _fly(monkeypatch, [str(PAPER), "--belief", str(bad), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not argv and "\n" not in err and err.startswith("towcable fly: error: ") and "belief.toml" in err
