"""The sim's wind (sim/wind.py) and terrain truth (sim/ground.py)."""
import numpy as np
import pytest

from towcable.params import Wind as WindParams
from towcable.terrain_io import TerrainGrid
from sim.ground import Ground
from sim.wind import Wind


def test_mean_wind_is_converted_from_the_paper_frame_to_ned():
    w = Wind(WindParams(velocity_mps=[3.0, -4.0, 1.0]))      # x N, y E, z up
    v = w.velocity_ned(12.3, np.zeros((5, 3)))
    assert v.shape == (5, 3)
    assert np.allclose(v, [3.0, -4.0, -1.0])
    assert w.steady


def test_turbulence_is_deterministic_for_a_seed_and_has_the_requested_intensity():
    p = WindParams(velocity_mps=[10.0, 0.0, 0.0], turbulence_intensity=0.2, turbulence_length_m=150.0, seed=4)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-5000.0, 5000.0, size=(4000, 3))
    a = Wind(p).velocity_ned(7.0, pts)
    b = Wind(p).velocity_ned(7.0, pts)
    assert np.array_equal(a, b)
    c = Wind(WindParams(velocity_mps=[10.0, 0.0, 0.0], turbulence_intensity=0.2, seed=5)).velocity_ned(7.0, pts)
    assert not np.allclose(a, c)
    dev = a - [10.0, 0.0, 0.0]
    assert np.abs(dev.mean(axis=0)).max() < 0.3
    sigma = np.sqrt((dev ** 2).mean())                   # rms over the components
    assert sigma == pytest.approx(0.2 * 10.0, rel=0.35)  # a 48-mode field: the realised level scatters
    # calm air with turbulence asked for: 0.5 m/s
    calm = Wind(WindParams(turbulence_intensity=0.3, seed=1))
    assert calm.sigma_mps == 0.5 and not calm.steady


def test_turbulence_is_frozen_and_carried_by_the_mean_wind():
    p = WindParams(velocity_mps=[0.0, 8.0, 0.0], turbulence_intensity=0.3, seed=2)
    w = Wind(p)
    x = np.array([[100.0, -50.0, -300.0]])
    W = np.array([0.0, 8.0, 0.0])
    assert np.allclose(w.velocity_ned(0.0, x), w.velocity_ned(5.0, x + 5.0 * W))     # Taylor's hypothesis
    # correlation falls off with separation on the length scale
    rng = np.random.default_rng(3)
    pts = rng.uniform(-3000, 3000, size=(3000, 3))
    u0 = w.velocity_ned(0.0, pts) - W
    near = w.velocity_ned(0.0, pts + [5.0, 0, 0]) - W
    far = w.velocity_ned(0.0, pts + [2000.0, 0, 0]) - W
    r_near = np.sum(u0 * near) / np.sum(u0 * u0)
    r_far = np.sum(u0 * far) / np.sum(u0 * u0)
    assert r_near > 0.9 and abs(r_far) < 0.3


def test_turbulence_is_divergence_free():
    w = Wind(WindParams(velocity_mps=[5.0, 0.0, 0.0], turbulence_intensity=0.3, seed=9))
    x = np.random.default_rng(1).uniform(-500, 500, size=(50, 3))
    h = 1e-3
    div = np.zeros(50)
    scale = 0.0
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        d = (w.velocity_ned(1.0, x + e)[:, i] - w.velocity_ned(1.0, x - e)[:, i]) / (2 * h)
        div += d
        scale = max(scale, np.abs(d).max())
    assert np.abs(div).max() < 1e-6 * max(scale, 1e-3) + 1e-9


def test_set_mean_changes_wind_without_a_jump_in_the_turbulence_and_gusts_expire():
    w = Wind(WindParams(velocity_mps=[5.0, 0.0, 0.0], turbulence_intensity=0.2, seed=1))
    x = np.zeros((1, 3))
    for _ in range(100):
        w.update(0.01)
    before = w.velocity_ned(w.t_s, x) - w.mean_ned
    w.set_mean_ned([0.0, 5.0, 0.0])
    after = w.velocity_ned(w.t_s, x) - w.mean_ned
    assert np.allclose(before, after)
    w.gust([0.0, 0.0, -3.0], 0.5)
    in_gust = w.velocity_ned(w.t_s + 0.1, x)
    for _ in range(60):
        w.update(0.01)
    after_gust = w.velocity_ned(w.t_s, x)
    assert in_gust[0, 2] < after_gust[0, 2] - 2.0


def _grid():
    x = np.arange(0.0, 501.0, 25.0)
    y = np.arange(-250.0, 251.0, 25.0)
    X, Y = np.meshgrid(x, y, indexing="ij")
    h = 20.0 * np.sin(X / 120.0) * np.cos(Y / 90.0) + 0.01 * X
    return TerrainGrid(x_m=x, y_m=y, h_m=h), (lambda n, e: 20.0 * np.sin(n / 120.0) * np.cos(e / 90.0) + 0.01 * n)


def test_ground_interpolates_the_grid_smoothly():
    grid, f = _grid()
    g = Ground(grid)
    X, Y = np.meshgrid(grid.x_m, grid.y_m, indexing="ij")
    assert np.allclose(g.height_up(X, Y), grid.h_m, atol=1e-9)               # passes through the posts
    rng = np.random.default_rng(0)
    n, e = rng.uniform(50, 450, 500), rng.uniform(-200, 200, 500)
    assert np.abs(g.height_up(n, e) - f(n, e)).max() < 0.05                  # bicubic: ~h^4 f'''' small
    # slope from the spline agrees with finite differences of the height (C1 surface)
    hn, he = g.slope(n, e)
    d = 1e-4
    assert np.allclose(hn, (g.height_up(n + d, e) - g.height_up(n - d, e)) / (2 * d), atol=1e-5)
    nrm = g.normal(n, e)
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0) and np.all(nrm[:, 2] < 0)   # points up (NED)
    # outside the grid the edge height continues
    assert g.height_up(-100.0, 0.0) == pytest.approx(g.height_up(0.0, 0.0))
    assert float(np.max(grid.h_m)) <= g.h_max


def test_crosswind_start_flies_the_scenario_ground_velocity():
    """The scenario's initial speed and heading are the inertial V and track chi of eq. (28): in a steady
    crosswind the vehicle starts crabbed (air-relative heading = the track minus the drift angle), with its
    ground velocity V (cos chi, sin chi) — and keeps it in CRUISE.  (A JSBSim initial condition re-used
    from the first trim once made the second trim keep the old ground track as the heading: the aircraft
    then flew 6 deg off the scenario's track and the cable drifted 80 m sideways.)"""
    import dataclasses
    import math
    from towcable.params import load_scenario
    from sim.vehicle import Vehicle
    s = load_scenario("params/scenarios/wind.toml")
    s = dataclasses.replace(s, wind=dataclasses.replace(s.wind, turbulence_intensity=0.0))
    v = Vehicle(s)
    chi = math.radians(s.initial.heading_deg)
    want = s.initial.speed_mps * np.array([math.cos(chi), math.sin(chi)])
    w = np.asarray(s.wind.velocity_mps[:2], float)           # x N, y E
    air = want - w
    seen = []
    for k in range(3 * 120):
        if k % 120 == 0:
            seen.append((np.asarray(v.aircraft.vel_ned, float)[:2], v.aircraft.euler_rad[2]))
        v.step()
    for vel, yaw in seen:
        assert np.linalg.norm(vel - want) < 0.1, (vel, want)
    # no sideslip: the nose along the air-relative velocity (the drift angle here is 5.7 deg)
    assert math.degrees(seen[0][1]) == pytest.approx(math.degrees(math.atan2(air[1], air[0])), abs=0.2)
