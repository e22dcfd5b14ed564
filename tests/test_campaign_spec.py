"""Campaign spec, dispersions and dispersed scenarios (companion/campaign/{spec,dispersion,scenario_writer}.py).

No flights here: reproducibility of the dispersion table, the distributions against scipy/analytic
moments, one-line spec errors naming file and key, and the dispersed values read back through the
params loader (towcable.params.load_scenario) from the files the writer produced.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from companion.campaign import dispersion as D
from companion.campaign.scenario_writer import dumps_toml, render_run, validate_run, write_files
from companion.campaign.spec import load_spec
from towcable.params import ParamsError, load_scenario

from campaign_harness import render

REPO = Path(__file__).resolve().parents[1]
WIND = REPO / "params" / "campaigns" / "wind.toml"
CI = REPO / "params" / "campaigns" / "ci.toml"
PAPER = REPO / "params" / "scenarios" / "paper.toml"


def _spec_text(dispersions: str, campaign_extra: str = "", fly: str = "") -> str:
    return (f'[campaign]\nname = "t"\nscenario = "{PAPER}"\nruns = 5\nseed = 3\nmiss_threshold_m = 10.0\n'
            f"{campaign_extra}\n{fly}\n{dispersions}")


def _write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ------------------------------------------------------------------------------------ reproducibility
def test_shipped_specs_load():
    w = load_spec(WIND)
    assert w.runs == 50 and len(w.dispersions) >= 15
    params = {d.param for d in w.dispersions.values()}
    for p in ("wind.speed_mps", "wind.from_deg", "wind.turbulence_intensity", "payload.mass_kg", "payload.cd",
              "cable.cd_normal", "aircraft.cd0", "initial.position_m[0]", "initial.heading_deg",
              "initial.speed_mps", "sim.noise_position_m", "sim.telemetry_latency_s"):
        assert p in params, p
    assert load_spec(CI).runs == 4
    # every run of the shipped campaign is a valid scenario (ranges of the params loader)
    table = D.sample_table(w.seed, w.runs, w.distributions)
    assert len(table) == 50


def test_identical_seeds_identical_tables_different_seeds_differ():
    s = load_spec(WIND)
    a = D.sample_table(s.seed, 20, s.distributions)
    b = D.sample_table(s.seed, 20, s.distributions)
    assert a == b
    c = D.sample_table(s.seed + 1, 20, s.distributions)
    for name, d in s.distributions.items():
        if d.kind != "constant":
            assert [r[name] for r in a] != [r[name] for r in c], name
    # no two runs share a draw of a continuous variable
    speeds = [r["wind_speed"] for r in a]
    assert len(set(speeds)) == len(speeds)


def test_run_values_independent_of_run_count_order_and_other_variables():
    s = load_spec(WIND)
    dists = s.distributions
    long = D.sample_table(s.seed, 30, dists)
    short = D.sample_table(s.seed, 7, dists)
    assert long[:7] == short
    # run 23 alone
    assert D.sample_run(s.seed, 23, dists) == long[23]
    # dropping variables and reversing their order changes none of the remaining draws
    some = dict(reversed([(k, v) for k, v in dists.items() if k not in ("wind_speed", "payload_cd")]))
    alone = D.sample_run(s.seed, 23, some)
    assert alone == {k: long[23][k] for k in some}


def test_variables_are_independent_streams():
    u = D.make_distribution("uniform", {"low": 0.0, "high": 1.0})
    dists = {"a": u, "b": u, "c": u}
    t = np.array([[r["a"], r["b"], r["c"]] for r in D.sample_table(5, 2000, dists)])
    c = np.corrcoef(t.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.1)        # same distribution, different streams
    # consecutive runs are not correlated either (no shared sequential generator)
    assert abs(np.corrcoef(t[:-1, 0], t[1:, 0])[0, 1]) < 0.1


def test_quantiles_against_scipy():
    from scipy import stats
    u = np.linspace(0.001, 0.999, 97)
    cases = [("normal", dict(mean=2.0, std=3.0), stats.norm(2.0, 3.0)),
             ("truncnormal", dict(mean=1.0, std=0.1, low=0.85, high=1.3), stats.truncnorm(-1.5, 3.0, loc=1.0, scale=0.1)),
             ("lognormal", dict(median=2.0, sigma=0.5), stats.lognorm(0.5, scale=2.0)),
             ("triangular", dict(low=0.0, mode=1.0, high=4.0), stats.triang(0.25, loc=0.0, scale=4.0)),
             ("uniform", dict(low=-1.0, high=5.0), stats.uniform(-1.0, 6.0))]
    for kind, p, ref in cases:
        d = D.make_distribution(kind, p)
        assert [d.ppf(x) for x in u] == pytest.approx(ref.ppf(u), rel=1e-9, abs=1e-12), kind


def test_distributions_statistics():
    n = 4000

    def draws(kind, **p):
        d = D.make_distribution(kind, p)
        return np.array([D.sample_run(11, i, {"x": d})["x"] for i in range(n)], float)

    from scipy import stats
    x = draws("normal", mean=2.0, std=3.0)
    assert abs(x.mean() - 2.0) < 4 * 3.0 / math.sqrt(n) and abs(x.std() - 3.0) < 0.15
    assert stats.kstest(x, "norm", args=(2.0, 3.0)).pvalue > 1e-3
    x = draws("uniform", low=-1.0, high=5.0)
    assert x.min() >= -1.0 and x.max() < 5.0 and stats.kstest(x, "uniform", args=(-1.0, 6.0)).pvalue > 1e-3
    x = draws("truncnormal", mean=1.0, std=0.1, low=0.9, high=1.3)
    assert x.min() >= 0.9 and x.max() <= 1.3
    tn = stats.truncnorm((0.9 - 1.0) / 0.1, (1.3 - 1.0) / 0.1, loc=1.0, scale=0.1)
    assert abs(x.mean() - tn.mean()) < 4 * tn.std() / math.sqrt(n) and stats.kstest(x, tn.cdf).pvalue > 1e-3
    x = draws("lognormal", median=2.0, sigma=0.5)
    assert abs(np.median(np.log(x)) - math.log(2.0)) < 0.05 and abs(np.log(x).std() - 0.5) < 0.03
    x = draws("triangular", low=0.0, mode=1.0, high=4.0)
    assert abs(x.mean() - 5.0 / 3.0) < 4 * math.sqrt((16 + 1 - 4) / 18) / math.sqrt(n)
    assert stats.kstest(x, stats.triang(0.25, loc=0.0, scale=4.0).cdf).pvalue > 1e-3
    assert stats.kstest(draws("triangular", low=1.0, mode=1.0, high=2.0), stats.triang(0.0, loc=1.0, scale=1.0).cdf).pvalue > 1e-3
    x = draws("integers", low=3, high=6)
    assert set(x.astype(int)) == {3, 4, 5, 6} and all(abs((x == k).mean() - 0.25) < 0.04 for k in (3, 4, 5, 6))
    x = draws("choice", values=[1.0, 2.0, 7.0], weights=[1.0, 0.0, 3.0])
    assert set(x) == {1.0, 7.0} and abs((x == 7.0).mean() - 0.75) < 0.04
    assert set(draws("constant", value=4.5)) == {4.5}


# ------------------------------------------------------------------------------------ spec errors
BAD = [
    # (dispersions/campaign text, key expected in the message)
    ('[dispersions.a]\nparam = "wind.speed_mps"\ndist = "uniform"\nlow = 2.0\nhigh = 1.0\n', "dispersions.a.high"),
    ('[dispersions.a]\nparam = "payload.mass_kg"\ndist = "normal"\nmean = 1.0\nstd = 0.0\n', "dispersions.a.std"),
    ('[dispersions.a]\nparam = "payload.mass_kg"\ndist = "gauss"\nmean = 1.0\n', "dispersions.a.dist"),
    ('[dispersions.a]\nparam = "payload.mass_kg"\ndist = "normal"\nmean = 1.0\n', "dispersions.a.std"),
    ('[dispersions.a]\nparam = "payload.mass_kg"\ndist = "normal"\nmean = 1.0\nstd = 1.0\nsdt = 2\n',
     "dispersions.a.sdt"),
    ('[dispersions.a]\nparam = "payload.mas_kg"\ndist = "constant"\nvalue = 1.0\n', "dispersions.a.param"),
    ('[dispersions.a]\nparam = "engine.mass_kg"\ndist = "constant"\nvalue = 1.0\n', "dispersions.a.param"),
    ('[dispersions.a]\nparam = "initial.position_m"\ndist = "constant"\nvalue = 1.0\n', "dispersions.a.param"),
    ('[dispersions.a]\nparam = "initial.position_m[3]"\ndist = "constant"\nvalue = 1.0\n', "dispersions.a.param"),
    ('[dispersions.a]\nparam = "planner.nodes"\ndist = "uniform"\nlow = 10.0\nhigh = 20.0\n', "dispersions.a.dist"),
    ('[dispersions.a]\nparam = "planner.solver"\ndist = "constant"\nvalue = 1.0\n', "dispersions.a.param"),
    ('[dispersions.a]\nparam = "payload.cd"\nhow = "times"\ndist = "constant"\nvalue = 1.0\n', "dispersions.a.how"),
    ('[dispersions.a]\nparam = "payload.cd"\ndist = "choice"\nvalues = [1.0, "x"]\n', "dispersions.a.values"),
    ('[dispersions.a]\nparam = "payload.cd"\ndist = "constant"\nvalue = 1.0\n'
     '[dispersions.b]\nparam = "payload.cd"\ndist = "constant"\nvalue = 2.0\n', "dispersions.b.param"),
    ('[dispersions.a]\nparam = "wind.speed_mps"\ndist = "constant"\nvalue = 1.0\n'
     '[dispersions.b]\nparam = "wind.velocity_mps[1]"\ndist = "constant"\nvalue = 2.0\n', "dispersions.b.param"),
    ('[dispersions.a]\ndist = "constant"\nvalue = 1.0\n', "dispersions.a.param"),
    ('[dispersions]\na = 3\n', "dispersions.a"),
    ('[flyy]\nspeed = 1.0\n', "flyy"),
]


@pytest.mark.parametrize("text,key", BAD)
def test_spec_errors_are_one_line_naming_file_and_key(tmp_path, text, key):
    p = _write(tmp_path, _spec_text(text))
    with pytest.raises(ParamsError) as ei:
        load_spec(p)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(f"{p.resolve()}: {key}"), msg


@pytest.mark.parametrize("extra,key", [
    ("runs = 0\n", "campaign.runs"), ('runs = "5"\n', "campaign.runs"), ("seed = -1\n", "campaign.seed"),
    ("miss_threshold_m = 0.0\n", "campaign.miss_threshold_m"), ("colour = 1\n", "campaign.colour"),
])
def test_campaign_table_errors(tmp_path, extra, key):
    base = _spec_text("").replace("runs = 5\n", "").replace("seed = 3\n", "").replace("miss_threshold_m = 10.0\n", "")
    fields = {"runs": "runs = 5\n", "seed": "seed = 3\n", "miss_threshold_m": "miss_threshold_m = 10.0\n"}
    for k, v in fields.items():
        if not extra.startswith(k):
            base = base.replace("[campaign]\n", "[campaign]\n" + v)
    p = _write(tmp_path, base.replace("[campaign]\n", "[campaign]\n" + extra))
    with pytest.raises(ParamsError) as ei:
        load_spec(p)
    assert str(ei.value).startswith(f"{p.resolve()}: {key}") and "\n" not in str(ei.value)


def test_spec_file_and_scenario_errors(tmp_path):
    with pytest.raises(ParamsError, match=r"missing\.toml: file not found"):
        load_spec(tmp_path / "missing.toml")
    p = _write(tmp_path, "[campaign\n")
    with pytest.raises(ParamsError, match="not valid TOML"):
        load_spec(p)
    p = _write(tmp_path, _spec_text("").replace(str(PAPER), "nowhere.toml"))
    with pytest.raises(ParamsError, match=r"campaign\.scenario: file not found"):
        load_spec(p)
    p = _write(tmp_path, _spec_text("", fly="[fly]\nspeed = -1.0\n"))
    with pytest.raises(ParamsError, match=r"fly\.speed: must be >= 0"):
        load_spec(p)


def test_cli_bad_spec_one_line_exit_2(tmp_path, capsys):
    from companion.cli import main
    p = _write(tmp_path, _spec_text('[dispersions.a]\nparam = "wind.speed_mps"\ndist = "uniform"\nlow = 1.0\nhigh = 1.0\n'))
    assert main(["campaign", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("towcable campaign: error: ") and "dispersions.a.high" in err


# ------------------------------------------------------------------------------------ dispersed files
def _rendered_runs(spec, tmp_path, n):
    """(draws, loaded scenario) of the first n runs, each written as files and validated."""
    for i in range(n):
        v, d = render(tmp_path, spec, i)
        yield v, load_scenario(d / "scenario.toml")


def test_dispersed_scenario_reads_back(tmp_path):
    text = _spec_text(
        '[dispersions.ws]\nparam = "wind.speed_mps"\ndist = "uniform"\nlow = 2.0\nhigh = 6.0\n'
        '[dispersions.wf]\nparam = "wind.from_deg"\ndist = "uniform"\nlow = 0.0\nhigh = 360.0\n'
        '[dispersions.m]\nparam = "payload.mass_kg"\nhow = "scale"\ndist = "uniform"\nlow = 0.9\nhigh = 1.1\n'
        '[dispersions.n]\nparam = "initial.position_m[0]"\nhow = "add"\ndist = "normal"\nmean = 0.0\nstd = 20.0\n'
        '[dispersions.cd]\nparam = "cable.cd_normal"\ndist = "uniform"\nlow = 1.0\nhigh = 1.4\n'
        '[dispersions.lat]\nparam = "sim.telemetry_latency_s"\ndist = "uniform"\nlow = 0.0\nhigh = 0.2\n'
        '[dispersions.nodes]\nparam = "planner.nodes"\nhow = "add"\ndist = "integers"\nlow = -5\nhigh = 5\n')
    spec = load_spec(_write(tmp_path, text))
    base = spec.base
    for v, s in _rendered_runs(spec, tmp_path, 3):
        chi = math.radians(v["wf"])
        # the air moves towards chi + 180 deg: from the North (chi = 0) it blows South (-x)
        assert s.wind.velocity_mps == pytest.approx([-v["ws"] * math.cos(chi), -v["ws"] * math.sin(chi), 0.0], abs=1e-12)
        assert s.payload.mass_kg == base.payload.mass_kg * v["m"]
        assert s.initial.position_m[0] == base.initial.position_m[0] + v["n"]
        assert s.initial.position_m[1:] == base.initial.position_m[1:]
        assert s.cable.cd_normal == v["cd"]
        assert s.sim.telemetry_latency_s == v["lat"]
        assert s.planner.nodes == base.planner.nodes + v["nodes"]
        # everything not dispersed is the base scenario's
        for sec in ("aircraft", "atmosphere", "target", "winch"):
            assert getattr(s, sec) == getattr(base, sec), sec
        assert dataclasses.replace(s.cable, cd_normal=base.cable.cd_normal) == base.cable
        assert dataclasses.replace(s.payload, mass_kg=base.payload.mass_kg) == base.payload
        assert s.terrain_path.read_text() == base.terrain_path.read_text()


def test_companion_dispersion_reaches_the_flight_settings(tmp_path):
    """A ``companion.*`` key (the flight's settings, towcable/params.py Companion) disperses like any
    other: it is written into the run's scenario and is what the companion flies with."""
    import argparse
    from companion.cmd_companion import _settings
    text = _spec_text(
        '[dispersions.g]\nparam = "companion.winch_gain"\nhow = "scale"\ndist = "uniform"\nlow = 0.5\nhigh = 1.5\n'
        '[dispersions.it]\nparam = "companion.warm_max_iter"\nhow = "add"\ndist = "integers"\nlow = -5\nhigh = 5\n')
    spec = load_spec(_write(tmp_path, text))
    base = spec.base.companion
    for v, s in _rendered_runs(spec, tmp_path, 3):
        assert s.companion.winch_gain == base.winch_gain * v["g"]
        assert s.companion.warm_max_iter == base.warm_max_iter + v["it"]
        assert dataclasses.replace(s.companion, winch_gain=base.winch_gain, warm_max_iter=base.warm_max_iter) == base
        flown = _settings(s, argparse.Namespace(latency=None, replan_period=None))
        assert flown.winch_gain == s.companion.winch_gain and flown.warm_max_iter == s.companion.warm_max_iter


def test_dispersed_value_outside_a_params_range_is_reported(tmp_path):
    spec = load_spec(_write(tmp_path, _spec_text(
        '[dispersions.t]\nparam = "wind.turbulence_intensity"\ndist = "constant"\nvalue = 1.5\n')))
    d = tmp_path / "r"
    write_files(d, render_run(spec, 0, {"t": 1.5}))
    msg = validate_run(d)
    assert msg is not None and "wind.turbulence_intensity: must be in [0, 1]" in msg and "\n" not in msg


_scalar = st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1),
                    st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=20))
_key = st.text(min_size=1, max_size=10)


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(_key, st.dictionaries(_key, st.one_of(_scalar, st.lists(
    st.floats(allow_nan=False, allow_infinity=False), max_size=4)), max_size=5), max_size=4))
def test_toml_writer_round_trip(doc):
    assert tomllib.loads(dumps_toml(doc, "a header\nof two lines")) == doc
