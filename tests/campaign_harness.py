"""Scaffolding of the campaign tests (test_campaign_*.py): a spec written from TOML text, a uniform
dispersion's table, one run's files rendered and validated."""
from __future__ import annotations

from companion.campaign import dispersion as D
from companion.campaign.scenario_writer import render_run, validate_run, write_files
from companion.campaign.spec import load_spec


def write_spec(tmp_path, body, *, name, scenario, seed, runs=8):
    """The campaign spec ``[campaign]`` (name, scenario, runs, seed, a 5 m miss threshold) + ``body``
    (``[fly]``, ``[dispersions.*]`` tables), written to tmp_path/spec.toml and loaded."""
    p = tmp_path / "spec.toml"
    p.write_text(f'[campaign]\nname = "{name}"\nscenario = "{scenario}"\nruns = {runs}\nseed = {seed}\n'
                 f"miss_threshold_m = 5.0\n{body}")
    return load_spec(p)


def uniform(name, param, low, high, how="set", known=False):
    """The ``[dispersions.NAME]`` table of a uniform dispersion of ``param`` on [low, high]."""
    return (f'[dispersions.{name}]\nparam = "{param}"\nhow = "{how}"\ndist = "uniform"\nlow = {low}\n'
            f"high = {high}\nknown = {'true' if known else 'false'}\n")


def render(tmp_path, spec, i):
    """(run i's sampled values, its folder tmp_path/run<i>): the run's files written there and
    validated (``validate_run``)."""
    v = D.sample_run(spec.seed, i, spec.distributions)
    d = tmp_path / f"run{i}"
    write_files(d, render_run(spec, i, v))
    assert validate_run(d) is None
    return v, d
