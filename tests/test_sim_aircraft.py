"""The JSBSim aircraft against Table 1 and against independent formulations.

Checks: the lift and drag coefficients JSBSim assembles (wind-axis aero force / qbar S) equal
CL_alpha alpha and CD0 + k CL^2 of the params, with the XML's own defaults as well; thrust =
Tmax x throttle along body x; the tow force is N/E/D in newtons at the CG (velocity change of two
otherwise identical aircraft = F t / m, no moment); trim = the analytic level-flight balance solved
with scipy; steady wind enters as the velocity of the air; d/dt pos_ned = vel_ned.
"""
import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from sim.aircraft import FT, LBF, JSBSimAircraft, jsbsim_root
from towcable.errors import UserError
from towcable.isa import density
from towcable.params import load_scenario

G0 = 9.80665
HOME = (-37.8, 144.96)
POS = (-2000.0, -200.0, -500.0)   # paper initial state in NED (z up 500 m)


@pytest.fixture(scope="module")
def scn():
    return load_scenario("params/scenarios/paper.toml")


@pytest.fixture(scope="module")
def ac(scn):
    return JSBSimAircraft(scn.aircraft, scn.atmosphere, *HOME)


def _hold_state(fdm, alpha, beta=0.0, vt_mps=50.0):
    """Put the aircraft at a given alpha/beta (no rates, surfaces at zero) and evaluate the forces."""
    for k in ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm", "fcs/rudder-cmd-norm",
              "fcs/pitch-trim-cmd-norm", "fcs/roll-trim-cmd-norm", "fcs/yaw-trim-cmd-norm"):
        fdm[k] = 0.0
    fdm["ic/h-sl-ft"] = 500.0 / FT
    fdm["ic/vt-fps"] = vt_mps / FT
    fdm["ic/alpha-rad"] = alpha
    fdm["ic/beta-rad"] = beta
    fdm["ic/gamma-deg"] = 0.0
    fdm["ic/phi-rad"] = 0.0
    fdm["ic/p-rad_sec"] = fdm["ic/q-rad_sec"] = fdm["ic/r-rad_sec"] = 0.0
    fdm.run_ic()


def _coefficients(fdm):
    qs = fdm["aero/qbar-psf"] * fdm["metrics/Sw-sqft"]
    return fdm["forces/fwz-aero-lbs"] / qs, fdm["forces/fwx-aero-lbs"] / qs


@pytest.mark.parametrize("alpha_deg", [-3.0, 0.0, 2.0, 4.7, 8.0, 12.0])
def test_lift_and_drag_coefficients_match_params(ac, scn, alpha_deg):
    a = scn.aircraft
    assert (a.cl_alpha_per_rad, a.cd0, a.mass_kg, a.wing_area_m2) == (5.2, 0.015, 1200.0, 20.0)  # Table 1
    _hold_state(ac.fdm, math.radians(alpha_deg))
    cl, cd = ac.aero_coefficients()
    assert ac.fdm["aero/alpha-rad"] == pytest.approx(math.radians(alpha_deg), abs=1e-9)
    cl_expected = a.cl_alpha_per_rad * math.radians(alpha_deg)
    assert cl == pytest.approx(cl_expected, abs=1e-6)
    assert cd == pytest.approx(a.cd0 + a.induced_drag_k * cl_expected ** 2, abs=1e-7)
    # qbar S: JSBSim's dynamic pressure and wing area against ISA density and the params
    qs = ac.fdm["aero/qbar-psf"] * ac.fdm["metrics/Sw-sqft"] * LBF
    assert qs == pytest.approx(0.5 * density(500.0) * 50.0 ** 2 * a.wing_area_m2, rel=2e-4)


def test_xml_defaults_are_table1(scn):
    """The XML alone (no overrides from the params) holds Table 1 and the params' k."""
    import jsbsim
    fdm = jsbsim.FGFDMExec(str(jsbsim_root()))
    fdm.set_debug_level(0)
    assert fdm.load_model("towplane")
    a = scn.aircraft
    for alpha_deg in (1.0, 6.0):
        _hold_state(fdm, math.radians(alpha_deg))
        cl, cd = _coefficients(fdm)
        assert cl == pytest.approx(a.cl_alpha_per_rad * math.radians(alpha_deg), abs=1e-6)
        assert cd == pytest.approx(a.cd0 + a.induced_drag_k * cl ** 2, abs=1e-7)
    assert fdm["inertia/mass-slugs"] * 14.593902937 == pytest.approx(a.mass_kg, rel=1e-6)
    assert fdm["metrics/Sw-sqft"] * FT ** 2 == pytest.approx(a.wing_area_m2, rel=1e-6)
    b = fdm["metrics/bw-ft"] * FT
    assert b ** 2 / a.wing_area_m2 == pytest.approx(8.0, rel=1e-3)                    # AR 8
    assert a.induced_drag_k == pytest.approx(1.0 / (math.pi * 0.9 * 8.0), rel=1e-3)  # k = 1/(pi e AR)


def _sweep(ac, alphas_deg):
    """(CL, CD) from JSBSim's wind-axis force at each alpha, and its own CL property."""
    out = []
    for a in alphas_deg:
        _hold_state(ac.fdm, math.radians(a))
        cl, cd = ac.aero_coefficients()
        out.append((cl, cd, ac.fdm["aero/towplane/CL"]))
    return np.array(out)


def test_lift_is_table1_below_the_stall_with_its_maximum_at_the_stall(ac, scn):
    """CL = CL_alpha alpha exactly for |alpha| <= alpha_stall (the companion's model), the greatest
    |CL| of the whole curve at +-alpha_stall, odd CL and even CD (no camber: a mirrored negative stall)."""
    a = scn.aircraft
    a_s = a.alpha_stall_deg
    below = np.linspace(-a_s, a_s, 121)
    c = _sweep(ac, below)
    np.testing.assert_allclose(c[:, 0], a.cl_alpha_per_rad * np.radians(below), atol=1e-6)
    np.testing.assert_allclose(c[:, 2], c[:, 0], atol=1e-9)            # the property is the force's
    np.testing.assert_allclose(c[:, 1], a.cd0 + a.induced_drag_k * c[:, 0] ** 2, atol=1e-7)
    cl_max = a.cl_alpha_per_rad * math.radians(a_s)
    grid = np.arange(-90.0, 90.001, 0.25)
    g = _sweep(ac, grid)
    assert grid[np.argmax(g[:, 0])] == pytest.approx(a_s, abs=0.25)
    assert grid[np.argmin(g[:, 0])] == pytest.approx(-a_s, abs=0.25)
    assert g[:, 0].max() == pytest.approx(cl_max, abs=1e-6)
    np.testing.assert_allclose(g[:, 0], -g[::-1, 0], atol=1e-9)       # odd in alpha
    np.testing.assert_allclose(g[:, 1], g[::-1, 1], atol=1e-9)        # even in alpha


def test_lift_drops_past_the_stall_onto_the_separated_flow_curve(ac, scn):
    """Past the stall: a prompt loss of lift (below 0.7 CL_max within 5 deg) to a trough, then the
    separated-flow (flat-plate) law CL = CN_90 sin a cos a, CD = CN_90 sin^2 a; both continuous at the
    stall, the drag rising monotonically with |alpha| from the Table 1 polar to CN_90 broadside."""
    a = scn.aircraft
    a_s = a.alpha_stall_deg
    cl_max = a.cl_alpha_per_rad * math.radians(a_s)
    cn90 = ac.fdm["towplane/cn-separated"]
    assert 1.2 <= cn90 <= 2.0                                         # finite wing ... 2-D plate
    post = _sweep(ac, [a_s + 0.01, a_s + 5.0, a_s + 10.0])
    assert post[0, 0] == pytest.approx(cl_max, abs=5e-3)              # continuous at the stall
    assert post[1, 0] < 0.7 * cl_max
    assert 0.55 * cl_max < post[2, 0] < 0.7 * cl_max                  # the trough
    high = np.arange(35.0, 90.001, 5.0)
    h = _sweep(ac, high)
    r = np.radians(high)
    np.testing.assert_allclose(h[:, 0], cn90 * np.sin(r) * np.cos(r), atol=0.01)
    np.testing.assert_allclose(h[:, 1], cn90 * np.sin(r) ** 2, atol=0.01)
    grid = np.arange(0.0, 90.001, 0.5)
    cd = _sweep(ac, grid)[:, 1]
    assert np.all(np.diff(cd) > 0.0)
    assert cd[-1] == pytest.approx(cn90, abs=1e-3)


def test_a_pull_past_the_stall_loses_lift(ac):
    """Trimmed at 50 m/s, then an elevator step that trims far past the stall: the load factor
    (lift / weight) peaks as alpha passes alpha_stall and falls by a third while alpha rises 5 deg
    more, at nearly constant dynamic pressure (the lift coefficient falls, not the speed); the
    aircraft then sinks instead of zooming."""
    tr = ac.initialize(POS, 50.0, 0.0)
    a_s = math.degrees(ac.fdm["towplane/alpha-stall-rad"])
    weight = ac.mass_kg * G0
    rec = []
    for _ in range(int(round(6.0 / ac.dt_s))):
        ac.set_controls(0.0, -0.6, 0.0, tr.throttle)
        ac.step()
        rec.append((math.degrees(ac.alpha_rad), ac.fdm["forces/fwz-aero-lbs"] * LBF / weight,
                    ac.fdm["aero/qbar-psf"], -ac.pos_ned[2]))
    alpha, n, qbar, h = np.array(rec).T
    i1, i2 = np.argmax(alpha >= a_s), np.argmax(alpha >= a_s + 5.0)
    assert 0 < i1 < i2
    assert np.argmax(n) in range(i1 - 2, i1 + 2)                     # the greatest load at the stall
    assert n[i1] > 2.5
    assert qbar[i2] > 0.9 * qbar[i1]
    assert n[i2] < 0.75 * n[i1]
    assert np.all(np.diff(alpha[i1:i2]) > 0.0)                        # alpha kept rising meanwhile
    assert alpha.max() > 25.0 and h[-1] < 500.0 + 60.0


@pytest.mark.parametrize("eta", [0.0, 0.25, 0.6, 1.0])
def test_thrust_is_tmax_times_throttle_along_body_x(ac, scn, eta):
    ac.initialize(POS, 50.0, 10.0)
    ac.set_controls(throttle=eta)
    ac.step()
    assert ac.fdm["forces/fbx-prop-lbs"] * LBF == pytest.approx(scn.aircraft.thrust_max_N * eta, rel=1e-6, abs=1e-6)
    assert ac.thrust_N == pytest.approx(scn.aircraft.thrust_max_N * eta, rel=1e-6, abs=1e-6)
    assert abs(ac.fdm["forces/fby-prop-lbs"]) < 1e-9 and abs(ac.fdm["forces/fbz-prop-lbs"]) < 1e-9
    assert abs(ac.fdm["moments/m-prop-lbsft"]) < 1e-6


def test_tow_force_is_ned_newtons_at_the_cg(scn):
    """Two identical trimmed aircraft, one pushed by F [N, NED]: their velocities part at F/m."""
    a = JSBSimAircraft(scn.aircraft, scn.atmosphere, *HOME)
    b = JSBSimAircraft(scn.aircraft, scn.atmosphere, *HOME)
    for x in (a, b):
        x.initialize(POS, 50.0, 10.0)
    force = np.array([1500.0, -2500.0, 1000.0])
    dv = []
    for _ in range(6):
        a.step()
        b.step(force)
        dv.append(b.vel_ned - a.vel_ned)
    dv = np.array(dv)
    per_step = force / scn.aircraft.mass_kg * a.dt_s
    # JSBSim integrates with the previous frame's accelerations (Adams-Bashforth 2): the force set for
    # step k moves the velocity from step k+1 on, by 1.5x then 1x per step
    np.testing.assert_allclose(dv[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(dv[1], 1.5 * per_step, rtol=1e-3)
    # (dv[1] comes from one frame's accelerations, before any aero response to the velocity change:
    # exactly F/m.)  Later increments are F/m dt plus the growing aero response
    np.testing.assert_allclose(dv[2] - dv[1], per_step, rtol=0.06)
    # the body-axis external force JSBSim reports, rotated to NED, is F; and it makes no moment
    fb = np.array([b.fdm[f"forces/fb{c}-external-lbs"] for c in "xyz"]) * LBF
    np.testing.assert_allclose(b.dcm_body_to_ned() @ fb, force, rtol=1e-6, atol=1e-3)
    for c in "lmn":
        assert abs(b.fdm[f"moments/{c}-external-lbsft"]) < 1e-6
    np.testing.assert_allclose(b.tow_point_ned(), b.pos_ned)
    np.testing.assert_allclose(b.tow_point_vel_ned(), b.vel_ned)


def _analytic_trim(scn, speed, tow_ned, heading_deg, rho=None, aircraft=None):
    """Level flight balance in the vertical plane of the heading, thrust along body x (theta = alpha)."""
    a = aircraft or scn.aircraft
    q_s = 0.5 * (density(500.0) if rho is None else rho) * speed ** 2 * a.wing_area_m2
    h = math.radians(heading_deg)
    f_back = -(tow_ned[0] * math.cos(h) + tow_ned[1] * math.sin(h))   # tow force against the motion
    f_down = tow_ned[2]

    def eqs(x):
        alpha, thrust = x
        cl = a.cl_alpha_per_rad * alpha
        return [thrust * math.cos(alpha) - q_s * (a.cd0 + a.induced_drag_k * cl ** 2) - f_back,
                thrust * math.sin(alpha) + q_s * cl - a.mass_kg * G0 - f_down]

    alpha, thrust = fsolve(eqs, [0.07, 1000.0], xtol=1e-12)
    return alpha, thrust / a.thrust_max_N


@pytest.mark.parametrize("tow", [(0.0, 0.0, 0.0), "tow"])
def test_trim_matches_analytic_level_flight(ac, scn, tow):
    h = 10.0
    if tow == "tow":   # ~2 kN backwards-down, as a towed cable pulls
        tow = (-1600.0 * math.cos(math.radians(h)), -1600.0 * math.sin(math.radians(h)), 1200.0)
    tr = ac.initialize(POS, 50.0, h, tow)
    alpha, eta = _analytic_trim(scn, 50.0, tow, h)
    assert tr.alpha_deg == pytest.approx(math.degrees(alpha), abs=0.02)
    assert tr.throttle == pytest.approx(eta, abs=2e-3)
    assert tr.theta_rad == pytest.approx(tr.alpha_rad, abs=1e-3)          # gamma = 0
    assert abs(tr.phi_rad) < 2e-3 and abs(tr.beta_rad) < 1e-3
    # and it stays trimmed open loop for 5 s
    p0 = ac.pos_ned.copy()
    for _ in range(600):
        ac.step(tow)
    assert abs(ac.pos_ned[2] - p0[2]) < 0.5
    assert ac.airspeed_mps == pytest.approx(50.0, abs=0.1)
    assert ac.t_s == pytest.approx(5.0)


def test_wind_is_velocity_of_the_air_and_position_integrates_velocity(ac):
    wind = np.array([6.0, -4.0, 0.0])
    ac.set_wind_ned(wind)
    try:
        ac.initialize(POS, 50.0, 10.0)
        np.testing.assert_allclose(ac.pos_ned, POS, atol=1e-6)
        assert np.linalg.norm(ac.vel_ned - wind) == pytest.approx(ac.airspeed_mps, rel=1e-6)
        assert ac.airspeed_mps == pytest.approx(50.0, rel=1e-6)
        p0, v0 = ac.pos_ned.copy(), ac.vel_ned.copy()
        integral = np.zeros(3)
        vprev = v0
        for _ in range(1200):          # 10 s
            ac.step()
            integral += 0.5 * (vprev + ac.vel_ned) * ac.dt_s
            vprev = ac.vel_ned
        np.testing.assert_allclose(ac.pos_ned - p0, integral, atol=0.05)
        assert np.linalg.norm(ac.vel_ned - wind) == pytest.approx(ac.airspeed_mps, rel=1e-4)
    finally:
        ac.set_wind_ned((0.0, 0.0, 0.0))


def test_geodetic_outputs_follow_the_project_frames(ac):
    from towcable.frames import geodetic_to_ned
    ac.initialize((300.0, -800.0, -400.0), 50.0, 0.0)
    n, e, d = geodetic_to_ned(ac.lat_deg, ac.lon_deg, ac.alt_msl_m, *HOME, 0.0)
    np.testing.assert_allclose((n, e, d), (300.0, -800.0, -400.0), atol=1e-6)
    assert ac.jsbsim_lat_deg == pytest.approx(ac.lat_deg, abs=1e-5)        # ~1 m


def test_unflyable_params_are_user_errors(scn):
    import dataclasses
    with pytest.raises(UserError, match="vacuum"):
        JSBSimAircraft(scn.aircraft, dataclasses.replace(scn.atmosphere, model="vacuum"), *HOME)
    with pytest.raises(UserError, match="thrust_max_N"):
        JSBSimAircraft(dataclasses.replace(scn.aircraft, thrust_max_N=12000.0), scn.atmosphere, *HOME)


@pytest.mark.parametrize("tow", [(-1600.0, 0.0, 1200.0), (-1600.0, 600.0, 1200.0)])
def test_own_trim_agrees_with_jsbsim_trim(ac, tow):
    """Two trim algorithms (JSBSim's FGTrim, scipy root on the accelerations) find the same state;
    a sideways force is balanced by bank: tan(phi) ~ F_east / (m g + F_down)."""
    a = ac.initialize(POS, 50.0, 0.0, tow, trim_method="jsbsim")
    b = ac.initialize(POS, 50.0, 0.0, tow, trim_method="scipy")
    assert (a.method, b.method) == ("jsbsim", "scipy")
    assert b.residual < 1e-6
    for k in ("alpha_rad", "phi_rad", "elevator_rad"):
        assert getattr(b, k) == pytest.approx(getattr(a, k), abs=2e-5), k
    assert b.throttle == pytest.approx(a.throttle, abs=3e-4)   # FGTrim's ~1e-4 rad climb: m g gamma ~ 1 N
    # level flight at bank phi, zero sideslip: tan(theta) = cos(phi) tan(alpha).  FGTrim moves the bank
    # at fixed pitch, leaving a climb angle of ~1e-4 rad; the own trim holds gamma = 0 exactly
    assert math.tan(b.theta_rad) == pytest.approx(math.cos(b.phi_rad) * math.tan(b.alpha_rad), abs=1e-9)
    assert a.theta_rad == pytest.approx(b.theta_rad, abs=2e-4)
    phi_expected = math.atan2(-tow[1], ac.mass_kg * G0 + tow[2])   # bank against the side pull
    assert b.phi_rad == pytest.approx(phi_expected, abs=2e-3)


def _linearise(ac):
    """Jacobian of the rigid-body derivatives at the present trim by central differences of JSBSim's
    accelerations; state [u, v, w, p, q, r, phi, theta] (body axes, ft/s, rad/s, rad).  Each point
    is evaluated with run_ic, so alphadot = 0 (the Cm_alphadot damping is left out: conservative)."""
    f = ac.fdm
    x0 = np.array([f["velocities/u-fps"], f["velocities/v-fps"], f["velocities/w-fps"], 0.0, 0.0, 0.0,
                   f["attitude/phi-rad"], f["attitude/theta-rad"]])

    def deriv(x):
        u, v, w, p, q, r, phi, th = x
        f["ic/u-fps"], f["ic/v-fps"], f["ic/w-fps"] = u, v, w
        f["ic/p-rad_sec"], f["ic/q-rad_sec"], f["ic/r-rad_sec"] = p, q, r
        f["ic/phi-rad"], f["ic/theta-rad"], f["ic/psi-true-rad"] = phi, th, 0.0
        f.run_ic()
        assert f["velocities/u-fps"] == pytest.approx(u) and f["velocities/q-rad_sec"] == pytest.approx(q, abs=1e-12)
        return np.array([f["accelerations/udot-ft_sec2"], f["accelerations/vdot-ft_sec2"],
                         f["accelerations/wdot-ft_sec2"], f["accelerations/pdot-rad_sec2"],
                         f["accelerations/qdot-rad_sec2"], f["accelerations/rdot-rad_sec2"],
                         p + math.tan(th) * (q * math.sin(phi) + r * math.cos(phi)),
                         q * math.cos(phi) - r * math.sin(phi)])

    h = np.array([0.1, 0.1, 0.1, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3])
    a = np.zeros((8, 8))
    for j in range(8):
        e = np.zeros(8)
        e[j] = h[j]
        a[:, j] = (deriv(x0 + e) - deriv(x0 - e)) / (2 * h[j])
    return a


def test_handling_qualities_light_aircraft(ac):
    """Modes of the linearised model at the paper state against MIL-F-8785C, Class I (light
    aircraft), Category B, Level 1: short period 0.3 <= zeta <= 2.0; phugoid zeta >= 0.04; roll-mode
    time constant <= 1.4 s; Dutch roll zeta >= 0.08, zeta*wn >= 0.15, wn >= 0.4 rad/s; spiral not
    diverging faster than doubling in 20 s."""
    ac.initialize(POS, 50.0, 0.0, trim_method="scipy")
    a = _linearise(ac)
    lon = np.linalg.eigvals(a[np.ix_([0, 2, 4, 7], [0, 2, 4, 7])])
    lat = np.linalg.eigvals(a[np.ix_([1, 3, 5, 6], [1, 3, 5, 6])])
    osc = sorted([x for x in lon if x.imag > 0], key=abs)
    assert len(osc) == 2, lon
    phugoid, short = osc
    zeta = lambda x: -x.real / abs(x)
    assert 0.3 <= zeta(short) <= 2.0 and 2.0 < abs(short) < 10.0          # ~5.8 rad/s, zeta ~0.84
    assert zeta(phugoid) >= 0.04 and 0.1 < abs(phugoid) < 0.4              # sqrt(2) g / V = 0.28
    dutch = [x for x in lat if x.imag > 0]
    real = sorted([x.real for x in lat if abs(x.imag) < 1e-9])
    assert len(dutch) == 1 and len(real) == 2, lat
    d = dutch[0]
    assert zeta(d) >= 0.08 and zeta(d) * abs(d) >= 0.15 and abs(d) >= 0.4  # ~3.0 rad/s, zeta ~0.31
    roll, spiral = real
    assert -1.0 / roll <= 1.4                                                # ~0.06 s
    assert spiral < math.log(2) / 20.0                                       # stable here


@pytest.mark.parametrize("atm, mass", [({}, 1000.0), ({"sea_level_temperature_K": 303.15}, 1200.0),
                                       ({"sea_level_temperature_K": 273.15, "sea_level_density_kgpm3": 1.29}, 1500.0),
                                       ({"ground_altitude_m": 800.0}, 1200.0)])
def test_atmosphere_and_mass_follow_the_params(scn, atm, mass):
    """JSBSim's air density = towcable.isa's for the params' T0, rho0 and ground altitude; the mass
    (ballast point mass at the CG) and the trim follow."""
    import dataclasses
    atmos = dataclasses.replace(scn.atmosphere, **atm)
    acft = dataclasses.replace(scn.aircraft, mass_kg=mass)
    x = JSBSimAircraft(acft, atmos, *HOME)
    tr = x.initialize(POS, 50.0, 0.0)
    rho = density(atmos.ground_altitude_m + 500.0, atmos.sea_level_density_kgpm3, atmos.sea_level_temperature_K)
    assert x.fdm["atmosphere/rho-slugs_ft3"] * 14.593902937 / FT ** 3 == pytest.approx(rho, rel=1e-4)
    assert x.alt_msl_m == pytest.approx(atmos.ground_altitude_m + 500.0, abs=1e-6)
    assert x.mass_kg == pytest.approx(mass, rel=1e-6)
    alpha, eta = _analytic_trim(scn, 50.0, (0.0, 0.0, 0.0), 0.0, rho=rho, aircraft=acft)
    assert tr.alpha_deg == pytest.approx(math.degrees(alpha), abs=0.02)
    assert tr.throttle == pytest.approx(eta, abs=2e-3)
