"""The cable filter's tension measurement (companion/cable_ekf.py): the model's upper-link tension
with a tip force against Newton on the sub-chain, and a steady tow whose payload has more drag than the
model's: the filter told the winch tension recovers that drag (as a tip force) where the filter with
the payload fixes alone cannot (a force along a rigid link changes only its tension)."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from companion.cable_ekf import CableEKF, tip_force_dynamics, tip_force_tensions
from companion.model import build
from companion.model.cable import G
from companion.model.equilibrium import trim
from towcable.params import load_scenario

TIP_STD, VEL_STD = 0.5, 0.2          # the payload fixes' noise [m], [m/s]
TENSION_STD = 30.0                   # the winch tension's noise [N]
CDA_EXTRA = 0.25                     # the truth payload's drag area beyond the model's 0.75 m^2 [m^2]
RHO = 1.2                            # the air density of the truth's extra drag [kg/m^3]


def test_tension_with_a_tip_force_is_newton_on_the_subchain():
    """Drag-free paper model (gravity the only node force) swinging with a tip force F: the sub-chain
    below the upper link accelerates by sum m_i (a_i - g) = F + T_1 e_1, with a_i from finite
    differences of the integrated node velocities; T_1 is tip_force_tensions' (F = 0: tensions_w)."""
    sc = load_scenario("params/scenarios/paper.toml")
    sc = dataclasses.replace(sc, cable=dataclasses.replace(sc.cable, cd_normal=0.0, cd_tangential=0.0),
                             payload=dataclasses.replace(sc.payload, cd=0.0))
    m = build(sc)
    eq = trim(build(load_scenario("params/scenarios/paper.toml")), 50.0, 500.0, 10.0, (-2000.0, -200.0))
    fF, TF = tip_force_dynamics(m), tip_force_tensions(m)
    F = np.array([-300.0, 150.0, 120.0])
    u = np.array([0.0, eq.eta, 0.0, 0.0])
    w = np.zeros(3)
    z0 = np.asarray(eq.zeta, float).copy()
    z0[m.index["l1dot"]] = 0.0
    assert np.allclose(np.asarray(TF(z0, u, w, np.zeros(3))), np.asarray(m.tensions_w(z0, u, w)), atol=1e-9)
    sol = solve_ivp(lambda t, z: np.asarray(fF(z, u, w, F)).ravel(), (0.0, 3.0), z0, method="DOP853",
                    rtol=1e-11, atol=1e-11, dense_output=True)
    h = 1e-3
    worst = 0.0
    for t in (0.5, 1.5, 2.5):
        z = sol.sol(t)
        a = (np.asarray(m.node_velocities(sol.sol(t + h))) - np.asarray(m.node_velocities(sol.sol(t - h)))) / (2 * h)
        mass = np.asarray(m.node_masses(z)).ravel()
        r = np.asarray(m.nodes(z))
        e1 = (r[:, 0] - r[:, 1]) / np.linalg.norm(r[:, 0] - r[:, 1])
        lhs = sum(mass[i] * (a[:, i] - np.array([0.0, 0.0, -G])) for i in range(1, m.n + 1)) - F
        T1 = float(np.asarray(TF(z, u, w, F))[0, 0])
        print(f"t {t}: T1 {T1:.1f} N, Newton {lhs} vs T1 e1 {T1 * e1}")
        worst = max(worst, np.linalg.norm(lhs - T1 * e1) / abs(T1))
    assert worst < 1e-4


def _extra_drag(m, z):
    """The truth's drag beyond the model's payload drag [N]: -1/2 rho CdA |v| v of the tip (calm air)."""
    v = np.asarray(m.node_velocities(z))[:, m.n]
    return -0.5 * RHO * CDA_EXTRA * np.linalg.norm(v) * v


@pytest.fixture(scope="module")
def steady_tow():
    """The paper model towing a payload of drag area 0.75 + CDA_EXTRA m^2 straight and level at the
    trim's controls, from the trim of the model's own payload (so the cable settles back), by DOP853."""
    m = build(load_scenario("params/scenarios/paper.toml"))
    eq = trim(m, 50.0, 500.0, 10.0, (-2000.0, -200.0))
    fF = tip_force_dynamics(m)
    u = np.asarray(eq.u, float)
    w = np.asarray(m.wind_default, float)
    sol = solve_ivp(lambda t, z: np.asarray(fF(z, u, w, _extra_drag(m, z))).ravel(), (0.0, 40.0), eq.zeta,
                    method="DOP853", rtol=1e-9, atol=1e-9, dense_output=True)
    return m, eq, u, w, sol


def _fly(steady_tow, ekf, t_end=40.0, seed=2):
    """Telemetry at 50 Hz, payload fixes and winch tension at 20 Hz (noisy); returns [(t, F est, F true)]."""
    m, eq, u, w, sol = steady_tow
    TF = tip_force_tensions(m)
    rng = np.random.default_rng(seed)
    out, fix = [], None
    for k in range(int(round(t_end / 0.02)) + 1):
        t = 0.02 * k
        tp = 0.05 * math.floor(t / 0.05 + 1e-9)
        if fix is None or fix[0] != tp:
            zp = sol.sol(tp)
            T1 = float(np.asarray(TF(zp, u, w, _extra_drag(m, zp)))[0, 0])
            fix = (tp, np.asarray(m.tip(zp)).ravel() + TIP_STD * rng.standard_normal(3),
                   np.asarray(m.node_velocities(zp))[:, m.n] + VEL_STD * rng.standard_normal(3),
                   T1 + TENSION_STD * rng.standard_normal())
        z = sol.sol(t)
        ekf.update(t, z, fix[1], lambda tt: float(u[1]), tip_vel=fix[2], tip_t=fix[0], tension_N=fix[3],
                   tension_t=fix[0])
        out.append((t, ekf.force_N, _extra_drag(m, z)))
    return out


def test_tension_recovers_a_payload_drag_the_fixes_alone_do_not(steady_tow):
    """A steady tow with 33 % more payload drag than the model's: over the last 10 s the filter with
    the tension has the extra drag (the tip force) within 20 % of its size, and at least twice closer
    than the filter without it; its tension innovations are consistent (mean nu^2/S near 1)."""
    m, eq, _, _, _ = steady_tow
    kw = dict(tip_std_m=TIP_STD, tip_vel_std_mps=VEL_STD, force_walk_N_per_sqrt_s=2.0, rate_walk_rad_s_per_sqrt_s=0.001)
    res = {}
    for name, std in (("with", TENSION_STD), ("without", None)):
        ekf = CableEKF(m, eq, tension_std_N=std, **kw)
        run = _fly(steady_tow, ekf)
        late = [(Fh, Ft) for t, Fh, Ft in run if t >= 30.0]
        res[name] = (max(np.linalg.norm(Fh - Ft) for Fh, Ft in late), ekf)
        print(name, "tension: largest tip force error after 30 s [N]", res[name][0], "estimate", ekf.force_N,
              "true", late[-1][1], "stats", ekf.stats())
    size = np.linalg.norm(_extra_drag(m, steady_tow[4].sol(40.0)))
    assert res["with"][0] < 0.2 * size
    assert res["without"][0] > 2 * res["with"][0]
    st = res["with"][1].stats()
    assert st["nis_dim"] == 7 and st["tension"]["count"] == st["count"]
    assert 0.5 < st["tension"]["nis_mean"] < 1.5
    assert res["without"][1].stats().get("tension") is None and res["without"][1].stats()["nis_dim"] == 6


def test_plan_with_the_tip_force_predicts_the_flown_tip():
    """The planner's tip_force parameter (planner/ocp.py): a plan made for a model whose tip feels a
    constant force F, its controls flown on that model (f_F, RK4), puts the tip on the target; the plan
    made without F, flown on the same forced model, misses by metres (what the replans gain by knowing
    the force)."""
    from companion.model.simulate import Simulator, steps_for
    from companion.planner.planner import Planner
    from companion.planner.result import control_at
    s = load_scenario("params/scenarios/paper.toml")
    P = Planner(s, N=20)
    F = np.array([-250.0, 60.0, 40.0])
    plain = P.solve()
    forced = P.solve(warm=plain, tip_force=F)
    assert plain.success and forced.success, (plain.status, forced.status)
    assert np.allclose(forced.params[P.pslice["tip_force"]], F)
    sim = Simulator(tip_force_dynamics(P.model))
    w = np.asarray(P.model.wind_default, float)
    target = np.asarray(s.target.position_m, float)

    def flown_miss(plan):
        n, h = steps_for(plan.T, 0.01)
        Z = sim.simulate(plan.X[0], lambda t: control_at(plan, np.array([min(t, plan.T)]))[0], h, n, 0.0, w, F)
        return float(np.linalg.norm(np.asarray(P.model.tip(Z[-1])).ravel() - target))
    m_forced, m_plain = flown_miss(forced), flown_miss(plain)
    print("tip miss flown on the forced model [m]: plan with F", m_forced, "plan without", m_plain)
    assert m_forced < 1.0 and m_plain > 3 * max(m_forced, 1.0)
