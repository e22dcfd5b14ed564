"""Physics tests of the sim's lumped-mass cable (sim/cable.py): energy balance, settled start as a fixed
point of the dynamics, exact mass bookkeeping under winch pay-out, tension-only segments, ground contact."""
import dataclasses
import math

import numpy as np
import pytest

from towcable.errors import UserError
from towcable.params import Atmosphere, Cable, Payload, Winch as WinchParams, Wind as WindParams
from towcable.terrain_io import TerrainGrid
from sim.cable import TowCable
from sim.cable_equilibrium import static_residual
from sim.ground import Ground
from sim.winch import Winch
from sim.wind import Wind

CABLE = Cable(name="steel", diameter_m=0.0025, density_kgpm3=7850.0, cd_normal=1.2, cd_tangential=0.01,
              youngs_modulus_Pa=1.0e11, damping_ratio=1.0)
PAYLOAD = Payload(name="sphere", mass_kg=150.0, area_m2=0.75, cd=1.0)
ISA, VAC = Atmosphere(), Atmosphere(model="vacuum")
DT = 1.0 / 120.0


def released_cable(integrator, zeta, n=10, length=100.0):
    """Cable in vacuum hanging from a fixed tow point at the origin, released at rest from a straight line
    30 deg below the horizontal (it swings down; segments go slack and snap taut on the way)."""
    c = TowCable(dataclasses.replace(CABLE, damping_ratio=zeta), PAYLOAD, VAC, n, length, 1e6,
                 integrator=integrator)
    s = np.concatenate([[0.0], np.cumsum(c.segment_lengths_m)])
    c._x = s[:, None] * np.array([math.cos(math.radians(30)), 0.0, math.sin(math.radians(30))])
    c._v[:] = 0.0
    return c


def energy_history(c, seconds=5.0):
    E = [c.total_energy()]
    for i in range(int(round(seconds / DT))):
        c.step(DT, i * DT, np.zeros(3), np.zeros(3), c.length_m)
        E.append(c.total_energy())
    return np.array(E)


@pytest.mark.parametrize("integrator", ["explicit", "implicit"])
def test_energy_conserved_in_vacuum_without_damping(integrator):
    c = released_cable(integrator, zeta=0.0)
    scale = PAYLOAD.mass_kg * c.g * c.length_m          # energy the swing exchanges, ~1.5e5 J
    E = energy_history(c)
    dev = np.abs(E - E[0]).max() / scale
    print(f"\n{integrator}: max |E - E0| / (m_p g L) = {dev:.2e}, final {(E[-1] - E[0]) / scale:+.2e}, "
          f"tip moved {np.linalg.norm(c.tip_pos_ned):.1f} m from the tow point")
    # the swing really happened: the payload fell from 50 m to ~100 m below the tow point and back up
    assert c.kinetic_energy() > 1e-3 * scale or abs(c.tip_pos_ned[2] - 50.0) > 10.0
    if integrator == "explicit":     # symplectic: bounded energy error, no drift
        assert dev < 5e-4
    else:                            # axial-implicit (theta = 1): only numerical dissipation, small
        assert dev < 3e-3
        assert np.diff(E).max() < 2e-5 * scale


@pytest.mark.parametrize("integrator", ["explicit", "implicit"])
def test_energy_only_decreases_with_damping(integrator):
    c = released_cable(integrator, zeta=1.0)
    scale = PAYLOAD.mass_kg * c.g * c.length_m
    E = energy_history(c)
    print(f"\n{integrator}: largest frame-to-frame increase {np.diff(E).max() / scale:.2e}, "
          f"total change {(E[-1] - E[0]) / scale:+.2e} (of m_p g L)")
    assert np.diff(E).max() < 2e-5 * scale       # never gains energy beyond round-off of the integrator
    assert E[-1] < E[0]


@pytest.mark.parametrize("integrator", ["explicit", "implicit"])
def test_work_of_the_aircraft_equals_energy_gained_by_the_cable(integrator):
    """Vacuum, no damping: a hanging cable jerked into a steady climbing tow.  The power the aircraft puts
    into the free nodes is T_0 e_0 . v_0 = -(F_aircraft - m_0 g) . v_0; it must equal the gain of kinetic +
    gravity + elastic energy of the free nodes (an independent check of the returned tow force)."""
    c = TowCable(dataclasses.replace(CABLE, damping_ratio=0.0), PAYLOAD, VAC, 10, 100.0, 1e6,
                 integrator=integrator)
    p = np.zeros(3)
    c.settle(p, np.zeros(3))

    def e_free():
        m, v, x = c.masses_kg, c.vel_ned, c.nodes_ned
        return (0.5 * np.sum(m[1:] * np.sum(v[1:] ** 2, axis=1)) - c.g * np.sum(m[1:] * x[1:, 2])
                + c.elastic_energy())

    E0, W = e_free(), 0.0
    v0 = np.array([6.0, 0.0, -3.0])
    lump_weight = c.masses_kg[0] * c.g * np.array([0.0, 0.0, 1.0])
    for i in range(600):
        F = c.step(DT, i * DT, p, v0, c.length_m)
        W += DT * float(-(F - lump_weight) @ v0)
        p = p + v0 * DT
    dE = e_free() - E0
    print(f"\n{integrator}: work {W:.1f} J, energy gained {dE:.1f} J, mismatch {(dE - W) / W:+.2e}")
    assert W > 1e4
    if integrator == "explicit":
        assert abs(dE - W) < 2e-4 * W
    else:                                      # numerical dissipation of the jerk only
        assert -0.03 * W < dE - W <= 1e-6 * W


def test_tensions_never_negative_and_slack_segments_carry_nothing():
    c = released_cable("implicit", zeta=1.0)
    for i in range(240):
        c.step(DT, i * DT, np.zeros(3), np.zeros(3), c.length_m)
        T = c.segment_tensions_N
        assert np.all(T >= 0.0)
        x = c.nodes_ned
        l = np.linalg.norm(x[:-1] - x[1:], axis=1)
        slack = l < c.segment_lengths_m * (1 - 1e-6)
        assert np.all(T[slack] == 0.0)


def paper_cable(n=20, wind=None, ground=None):
    return TowCable(CABLE, PAYLOAD, ISA, n, 600.0, 45.0, wind, ground, 2.0e4, 0.5)


@pytest.mark.parametrize("wind_ned", [(0.0, 0.0, 0.0), (5.0, -8.0, 0.0)])
def test_settle_is_a_fixed_point(wind_ned):
    wind = Wind(WindParams(velocity_mps=[wind_ned[0], wind_ned[1], -wind_ned[2]]))
    c = paper_cable(wind=wind)
    chi = math.radians(10.0)
    V = 50.0 * np.array([math.cos(chi), math.sin(chi), 0.0])
    p = np.array([-2000.0, -200.0, -500.0])
    F0 = c.settle(p, V)
    assert np.abs(static_residual(c, V)).max() < 1e-6          # N, on lumps carrying ~10 N weight
    rel0 = c.nodes_ned - p
    for i in range(360):                                        # 3 s
        F = c.step(DT, i * DT, p + V * i * DT, V, 600.0, 0.0)
    rel = c.nodes_ned - (p + V * 360 * DT)
    tip_move = np.linalg.norm(rel[-1] - rel0[-1])
    print(f"\nwind {wind_ned}: tip moved {tip_move:.2e} m, max node {np.abs(rel - rel0).max():.2e} m, "
          f"|dF| = {np.linalg.norm(F - F0):.2e} N of {np.linalg.norm(F0):.0f} N")
    assert tip_move < 0.01
    assert np.abs(rel - rel0).max() < 0.01
    assert np.linalg.norm(F - F0) < 1e-3 * np.linalg.norm(F0)


def test_payout_keeps_mass_bookkeeping_exact():
    w_params = WinchParams(length_min_m=50.0, length_max_m=700.0, rate_max_mps=10.0, accel_max_mps2=2.0)
    winch = Winch(w_params, 600.0, lower_links_m=300.0)
    c = paper_cable()
    V = np.array([50.0, 0.0, 0.0])
    p = np.array([0.0, 0.0, -500.0])
    F_prev = c.settle(p, V)
    wl = CABLE.mass_per_length_kgpm
    counts, max_jump = set(), 0.0
    t = 0.0
    plan = [(+10.0, 30.0), (-10.0, 50.0), (0.0, 5.0)]
    for rate, dur in plan:
        winch.command_rate(rate)
        for _ in range(int(round(dur / DT))):
            winch.tension_N = c.top_tension_N
            L = winch.update(DT)
            F = c.step(DT, t, p, V, L, winch.rate_mps)
            t += DT
            p = p + V * DT
            m = c.masses_kg
            Ls = c.segment_lengths_m
            assert abs(c.length_m - L) < 1e-9
            assert abs(c.total_mass_kg - (wl * L + PAYLOAD.mass_kg)) < 1e-12 * c.total_mass_kg
            assert abs(m[-1] - wl * Ls[-1] / 2 - PAYLOAD.mass_kg) < 1e-9          # payload unchanged
            assert c.L_short - 1e-9 <= Ls[0] <= c.L_max + 1e-9
            assert np.allclose(Ls[1:], c.L_nom, rtol=0, atol=1e-9)
            assert np.all(np.isfinite(c.nodes_ned))
            counts.add(c.segments)
            max_jump = max(max_jump, np.linalg.norm(F - F_prev) / np.linalg.norm(F_prev))
            F_prev = F
    print(f"\nsegment counts seen: {sorted(counts)}; largest frame-to-frame tow-force change "
          f"{100 * max_jump:.2f} %; final length {c.length_m:.2f} m")
    assert min(counts) < 20 < max(counts)                      # nodes were inserted and removed
    # 600 + 25 (ramp 0 -> 10 at 2 m/s^2) + 250 - 0 (ramp +10 -> -10) - 400 - 25 (ramp -10 -> 0) = 450 m
    assert abs(c.length_m - 450.0) < 1e-6
    assert max_jump < 0.05                                     # remeshing causes no force spikes


def test_point_at_arc_from_tip():
    c = paper_cable()
    p, V = np.array([0.0, 0.0, -500.0]), np.array([50.0, 0.0, 0.0])
    c.settle(p, V)
    assert np.allclose(c.point_at_arc_from_tip(0.0), c.tip_pos_ned)
    assert np.allclose(c.point_at_arc_from_tip(c.length_m), p)
    # the joint of the companion's 2-link model (300 m from the tip) is node 10 of 20 equal segments
    assert np.allclose(c.point_at_arc_from_tip(300.0), c.nodes_ned[10])


def test_payload_on_flat_ground_settles_without_blowing_up():
    """Lower a hanging payload onto flat ground (z = 0) while creeping forward, then hold the tow point."""
    x = np.arange(-200.0, 201.0, 25.0)
    g = Ground(TerrainGrid(x_m=x, y_m=x, h_m=np.zeros((x.size, x.size))))
    c = TowCable(CABLE, PAYLOAD, ISA, 5, 25.0, 1e6, None, g, 2.0e4, 0.5)
    p = np.array([0.0, 0.0, -27.0])
    c.settle(p, np.zeros(3))                                          # hanging straight down, at rest
    assert -c.tip_pos_ned[2] - c.r_p > 1.0                            # starts clear of the ground
    t, vmax = 0.0, 0.0
    for i in range(int(12.0 / DT)):
        v = np.array([0.5, 0.0, 1.0]) if t < 4.0 else np.zeros(3)     # down 4 m while creeping North
        c.step(DT, t, p, v, 25.0)
        p = p + v * DT
        t += DT
        assert np.all(np.isfinite(c.nodes_ned))
        vmax = max(vmax, float(np.abs(c.vel_ned).max()))
    pen = c.tip_pos_ned[2] + c.r_p                                    # sphere bottom below z = 0 [m]
    expected = PAYLOAD.mass_kg * c.g / 2.0e4
    print(f"\npayload penetration {pen:.4f} m (its weight on the spring: {expected:.4f} m), "
          f"tip speed {np.linalg.norm(c.tip_vel_ned):.2e} m/s, largest node speed {vmax:.2f} m/s, "
          f"substeps {c.substeps_last}")
    assert vmax < 5.0
    assert 0.8 * expected < pen < 1.1 * expected     # resting on the ground, the slack cable holds little
    assert np.linalg.norm(c.tip_vel_ned) < 0.01
    assert np.all(c.nodes_ned[1:, 2] < 0.02)         # no node sinks into the ground


def test_reported_contact_forces_carry_the_weight_at_rest():
    """contact_forces_N at rest on flat ground (z = 0): the payload's is its spring force k_g x
    penetration, and all the nodes' together carry the weight of nodes 1..k less what the top segment
    holds up (vertical equilibrium of the cable below the tow point); zero while hanging clear."""
    x = np.arange(-200.0, 201.0, 25.0)
    g = Ground(TerrainGrid(x_m=x, y_m=x, h_m=np.zeros((x.size, x.size))))
    c = TowCable(CABLE, PAYLOAD, ISA, 5, 25.0, 1e6, None, g, 2.0e4, 0.5)
    p = np.array([0.0, 0.0, -27.0])
    c.settle(p, np.zeros(3))
    c.step(DT, 0.0, p, np.zeros(3), 25.0)
    assert not c.contact_forces_N.any()
    t = DT
    for _ in range(int(12.0 / DT)):
        v = np.array([0.0, 0.0, 1.0]) if t < 4.0 else np.zeros(3)
        c.step(DT, t, p, v, 25.0)
        p = p + v * DT
        t += DT
    f = c.contact_forces_N
    assert f.shape == (c.segments + 1,) and f[0] == 0.0
    pen = c.tip_pos_ned[2] + c.r_p
    assert f[-1] == pytest.approx(2.0e4 * pen, rel=1e-3)
    e0 = (c.nodes_ned[0] - c.nodes_ned[1]) / np.linalg.norm(c.nodes_ned[0] - c.nodes_ned[1])
    held = c.segment_tensions_N[0] * -e0[2]                       # upward pull of the top segment [N]
    weight = c.masses_kg[1:].sum() * c.g
    assert f.sum() == pytest.approx(weight - held, rel=1e-3)
    assert f.sum() > 0.5 * weight


def test_turbulent_wind_runs_and_moves_the_cable():
    wind = Wind(WindParams(velocity_mps=[0.0, 5.0, 0.0], turbulence_intensity=0.3, seed=3))
    c = paper_cable(wind=wind)
    V, p = np.array([50.0, 0.0, 0.0]), np.array([0.0, 0.0, -500.0])
    c.settle(p, V)
    F0 = c.tow_force_ned
    Fs = []
    for i in range(600):
        Fs.append(c.step(DT, i * DT, p + V * i * DT, V, 600.0))
        wind.update(DT)
    Fs = np.array(Fs)
    assert np.all(np.isfinite(Fs))
    assert np.std(np.linalg.norm(Fs, axis=1)) > 1.0            # gusts are felt at the tow point
    assert np.abs(np.linalg.norm(Fs, axis=1).mean() / np.linalg.norm(F0) - 1.0) < 0.2


def test_settling_into_the_terrain_is_a_user_error():
    x = np.arange(-3000.0, 3001.0, 100.0)
    g = Ground(TerrainGrid(x_m=x, y_m=x, h_m=np.zeros((x.size, x.size))))
    c = TowCable(CABLE, PAYLOAD, ISA, 20, 600.0, 45.0, None, g, 2.0e4, 0.5)
    with pytest.raises(UserError, match="into the terrain"):
        c.settle(np.array([0.0, 0.0, -300.0]), np.array([50.0, 0.0, 0.0]))   # the tip hangs ~360 m down
    c.settle(np.array([0.0, 0.0, -500.0]), np.array([50.0, 0.0, 0.0]))
