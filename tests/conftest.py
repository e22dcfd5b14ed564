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
    short_flight     one lockstep flight of the paper scenario with a 2 s exit and its first plan launched
                     at ``SHORT_FLIGHT_START_S`` (no fault, no latency), flown once per session:
                     ``(scenario path, report, companion record, setpoints)`` (tests/flight_harness.py);
                     the latency test's latency-free flight and the determinism test's idle one

Under pytest-xdist (opt-in, README "Development": ``-n 2 --dist loadgroup --no-loadscope-reorder``)
every test module is one scheduling group, so that its module-scoped fixtures are made once and its
tests keep their order; the modules that fly whole lockstep flights at full speed (``FLIGHT_MODULES``:
CPU-bound, some two at a time) and those that assert wall-clock rates share one group, so that no more
flights run at once than in a serial run and no rate is measured beside one.  That group is the
longest; kept in collection order (test_campaign_e2e is the second module) it starts first, and the
other worker runs the rest meanwhile.

Networking is 127.0.0.1 only, ports are picked at run time; every wait is bounded.
"""
from __future__ import annotations

import pytest

from sim_harness import ROOT, Client, SimProc

DEFAULT_SIM_ARGS = ("--speed", "0")
FLIGHT_MODULES = {"test_campaign_e2e", "test_deliver_fly_sitl", "test_flight_determinism", "test_flight_faults",
                  "test_flight_latency", "test_flight_sim", "test_fly_kill_matrix", "test_gcs_flight",
                  # wall-clock rates (setpoint stream Hz, sim pacing): never beside a full-speed flight
                  "test_flight_link", "test_sim_process"}


def pytest_configure(config):
    config.addinivalue_line("markers", "xdist_group(name): pytest-xdist's scheduling group (--dist loadgroup)")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if not any(True for _ in item.iter_markers("xdist_group")):
            stem = item.path.stem
            item.add_marker(pytest.mark.xdist_group("lockstep-flights" if stem in FLIGHT_MODULES else stem))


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


@pytest.fixture(scope="session")
def short_flight(tmp_path_factory):
    from flight_harness import SHORT_FLIGHT_START_S, fly_lockstep, short_exit_scenario
    tmp = tmp_path_factory.mktemp("short_flight")
    scn = short_exit_scenario(tmp, start_s=SHORT_FLIGHT_START_S)
    # the verdict is not asked for: with the 2 s exit the cable still hangs low in LOITER and the sim
    # may see the payload strike after the flight
    return (scn, *fly_lockstep(scn, tmp / "fly", expect_met=False))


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
