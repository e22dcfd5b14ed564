"""Equilibrium (trim) of the towed system, and the ``towcable trim`` command.

* The paper's case (Table 1, 50 m/s, 500 m, 600 m of cable as 2 x 300 m) trims at the paper's
  alpha = 4.73 deg (§4) within 0.05 deg.
* The trimmed state is a fixed point of the model's f (every rate but x, y zero to 1e-8), and the
  independent Newton–Euler formulation (tests/newton_euler_reference.py) finds zero accelerations
  there as well.
* Steady-state physics that follows without the model: the external forces sum to zero, so
  L + T sin(alpha) + (upward part of the cable's air force) = total weight; in a constant crosswind
  the trim is the calm-air trim seen from the moving air (Galilean invariance): the cable trails
  along the *air-relative* velocity, phi is nonzero, mu = 0.
* ``towcable trim --json`` prints one parseable JSON object; bad input exits 2 with one line.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.model import build
from companion.model.equilibrium import trim
from towcable.errors import UserError
from towcable.params import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))   # the reference sits beside this file
import newton_euler_reference as ref  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def paper(paper_scenario, paper_model):
    return paper_scenario, paper_model


def test_paper_alpha_and_fixed_point(paper):
    s, model = paper
    e = trim(model, 50.0, 500.0, 10.0)
    print(f"paper trim: alpha {e.alpha_deg:.4f} deg, eta {e.eta:.4f}, theta {e.theta_deg}, phi {e.phi_deg}, "
          f"T {e.tension_N}, tip {e.tip}")
    assert abs(e.alpha_deg - 4.73) < 0.05
    zd = np.asarray(model.f(e.zeta, e.u)).ravel()
    ix = model.index
    still = np.delete(zd, [ix["x"], ix["y"]])
    assert np.abs(still).max() < 1e-8
    np.testing.assert_allclose(zd[[ix["x"], ix["y"]]], 50.0 * np.array([math.cos(math.radians(10)),
                                                                         math.sin(math.radians(10))]))
    assert e.zeta[ix["gamma"]] == 0 and e.zeta[ix["l1dot"]] == 0
    assert abs(e.mu_deg) < 1e-8                               # no wind: symmetric, wings level
    # independent check: Newton–Euler accelerations vanish at the trim
    a, T = ref.newton_euler(s, e.zeta, e.u, model.n, model.lower_lengths)
    assert np.abs(a).max() < 1e-8
    np.testing.assert_allclose(e.tension_N, T, rtol=1e-9)
    # the cable trails straight behind the track (heading 10 deg): tip bearing from aircraft = 190 deg
    d = np.asarray(e.tip) - e.nodes[:, 0]
    assert abs(math.degrees(math.atan2(d[1], d[0])) % 360 - 190.0) < 1e-6
    # tip of eqs 34-36
    th, ph = np.radians(e.theta_deg), np.radians(e.phi_deg)
    l = [300.0, 300.0]
    tip = e.nodes[:, 0] - sum(l[j] * np.array([math.sin(th[j]), math.cos(th[j]) * math.sin(ph[j]),
                                               math.cos(th[j]) * math.cos(ph[j])]) for j in range(2))
    np.testing.assert_allclose(e.tip, tip, rtol=1e-12)


def test_vertical_balance(paper):
    """Weight of everything = lift + thrust's vertical part + the cable's aerodynamic lift (no wind)."""
    s, model = paper
    e = trim(model, 50.0, 500.0, 10.0)
    F, m, _ = ref.external_forces(s, e.zeta, e.u, model.n, model.lower_lengths)
    assert abs(F.sum(0)).max() < 1e-6 * m.sum() * 9.80665
    L, D, T = (float(v) for v in model.extra["lift"](e.zeta, e.u))
    a = math.radians(e.alpha_deg)
    cable_air_up = F[:, 2].sum() + m.sum() * 9.80665 - (L + T * math.sin(a))
    assert cable_air_up > 100.0          # an inclined cylinder in a cross-flow is pushed up: a kite effect
    assert abs(L + T * math.sin(a) + cable_air_up - m.sum() * 9.80665) < 1e-6


def test_crosswind_trim():
    """A constant wind is a Galilean change of frame: the crosswind trim at track chi and inertial
    speed V is the calm-air trim at the air-relative speed |v - w| and heading chi_a = atan2 of v - w.
    So alpha, eta and the tensions agree, mu = 0 (the whole cable lies in the vertical plane of the
    air-relative velocity), while phi is nonzero because the cable trails along v - w, not the track."""
    s = load_scenario(ROOT / "params/scenarios/paper.toml")
    w = np.array([0.0, 8.0, 0.0])            # the air moves towards the East
    sw = dataclasses.replace(s, wind=dataclasses.replace(s.wind, velocity_mps=list(w)))
    model = build(sw)
    e = trim(model, 50.0, 500.0, 0.0)        # track North
    zd = np.asarray(model.f(e.zeta, e.u)).ravel()
    ix = model.index
    assert np.abs(np.delete(zd, [ix["x"], ix["y"]])).max() < 1e-8
    a, _ = ref.newton_euler(sw, e.zeta, e.u, model.n, model.lower_lengths)
    assert np.abs(a).max() < 1e-8
    # the air-relative velocity points North-West: the cable trails South-East of the aircraft
    d = np.asarray(e.tip) - e.nodes[:, 0]
    assert d[0] < 0 and d[1] > 0
    assert all(p < -1.0 for p in e.phi_deg)  # phi < 0: nodes to +y (East)
    assert abs(e.mu_deg) < 1e-8
    va = 50.0 * np.array([1.0, 0.0, 0.0]) - w
    calm = trim(build(s), float(np.linalg.norm(va)), 500.0, math.degrees(math.atan2(va[1], va[0])))
    assert abs(e.alpha_deg - calm.alpha_deg) < 1e-9 and abs(e.eta - calm.eta) < 1e-10
    np.testing.assert_allclose(e.tension_N, calm.tension_N, rtol=1e-10)
    np.testing.assert_allclose(e.nodes - e.nodes[:, :1], calm.nodes - calm.nodes[:, :1], atol=1e-7)


def test_no_equilibrium_is_a_user_error(paper):
    _, model = paper
    with pytest.raises(UserError, match="alpha"):
        trim(model, 20.0, 500.0, 10.0)               # needs alpha beyond stall
    with pytest.raises(UserError, match="throttle"):
        trim(model, 200.0, 500.0, 10.0)              # needs more than full thrust
    with pytest.raises(UserError):
        trim(model, -5.0, 500.0, 10.0)


def _cli(*args):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "companion", "trim", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)


def test_cli_json_and_bad_input():
    r = _cli("--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("alpha_deg", "eta", "theta_deg", "phi_deg", "tension_N", "tip", "mu_deg", "speed", "altitude"):
        assert key in out
    assert abs(out["alpha_deg"] - 4.73) < 0.05 and len(out["theta_deg"]) == 2 and len(out["tip"]) == 3
    for bad in (["--speed", "fast"], ["--speed", "10"], ["no/such/scenario.toml"], ["--altitude", "nan"]):
        r = _cli(*bad, "--json")
        assert r.returncode == 2, (bad, r.stdout, r.stderr)
        assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1, (bad, r.stderr)
