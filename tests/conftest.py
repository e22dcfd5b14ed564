"""Shared test scaffolding: the paper scenario, a running sim process, a ground-station client.

Fixtures:
    paper_scenario   the paper scenario (params/scenarios/paper.toml), loaded once per session
    sim              a ``python -m sim --port 0`` process for the test module, stopped by its PID at the
                     end (SIGTERM, then SIGKILL; it must exit 0); its arguments are the module's ``SIM_ARGS`` (default
                     ``--speed 0``: as fast as possible).  ``sim.port`` is the companion port it serves.
    logdir           an empty directory for the test module (a sim's ``--log DIR``)
    gcs              a pymavlink ground station (tests/sim_harness.py ``Client``) on ``sim``'s port
    start_sim        a factory: ``start_sim(*args)`` starts one more sim process for this test;
                     every one is stopped by its PID when the test ends

Networking is 127.0.0.1 only, ports are picked at run time; every wait is bounded.
"""
from __future__ import annotations

import pytest

from sim_harness import ROOT, Client, SimProc

DEFAULT_SIM_ARGS = ("--speed", "0")


@pytest.fixture(scope="session")
def paper_scenario():
    from towcable.params import load_scenario
    return load_scenario(ROOT / "params/scenarios/paper.toml")


@pytest.fixture(scope="module")
def sim(request):
    args = tuple(getattr(request.module, "SIM_ARGS", DEFAULT_SIM_ARGS))
    s = SimProc(*args, "--port", "0")
    yield s
    assert s.stop() == 0, s.stderr()[-2000:]       # SIGTERM: a clean exit, logs flushed


@pytest.fixture(scope="module")
def logdir(tmp_path_factory):
    return tmp_path_factory.mktemp("simlog")


@pytest.fixture(scope="module")
def gcs(sim):
    c = Client(sim.port)
    yield c
    c.close()


@pytest.fixture
def start_sim():
    started = []

    def start(*args, **kw):
        s = SimProc(*args, "--port", "0", **kw)
        started.append(s)
        return s
    yield start
    for s in started:
        s.stop()


@pytest.fixture(scope="module")
def listening_gcs():
    """A ground station listening on a port of its own (``Client.listening``; ``.port``), as MAVProxy and
    QGroundControl do: a sim started with ``--out udp:127.0.0.1:PORT`` pushes its telemetry to it."""
    c = Client.listening()
    yield c
    c.close()


@pytest.fixture(scope="session")
def paper_model(paper_scenario):
    """The companion's model of the paper scenario (companion.model.build), built once per session."""
    from companion.model import build
    return build(paper_scenario)
