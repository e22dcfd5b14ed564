"""The companion's model of the coupled aircraft + cable + payload (paper §2), in CasADi SX.

``build(scenario, n_links=None) -> TowModel``.  Everything is symbolic SX, so every derivative the
planner or the trim takes is exact; the planner may ``expand``/``map`` the functions.

State (eq 28 generalised to n links; 4n + 10 states; 18 for n = 2)::

    zeta = [th_1, ph_1, ..., th_n, ph_n,      link angles [rad] (eqs 2-3; cable.py)
            x, y, z,                          aircraft position [m], paper frame x N, y E, z up
            l_1,                              upper (reeled) link length [m]
            th_1dot, ph_1dot, ..., th_ndot, ph_ndot,   link angle rates [rad/s]
            V, gamma, chi,                    aircraft inertial speed [m/s], flight-path angle
                                              [rad], heading from North towards East [rad] (eqs 7-9)
            l_1dot,                           reel rate [m/s] (positive paying out)
            alpha, mu]                        angle of attack [rad], velocity roll angle [rad]

Controls (eq 27): ``u = [l_1ddot [m/s^2], eta [-], alphadot [rad/s], mudot [rad/s]]``.

Generalised coordinates q = [x, y, z, th_1, ph_1, ..., th_n, ph_n] and speeds (eq 24)
qdot = [xdot, ydot, zdot, th_1dot, ...] with (xdot, ydot, zdot) from eqs 7-9.  Kane's equations
(kane.py) give M(q) qddot = B; (xdd, ydd, zdd) are turned into (Vdot, gammadot, chidot) by
inverting eqs 10-12 (aircraft.py).  The lower links l_2..l_n are fixed at the scenario's
``initial.link_lengths_m[1:]`` (or, for ``n_links`` given, the cable length minus l_1 split equally).

Forces: aircraft.py (lift, drag, thrust, gravity, with wind), cable.py (segment drag as inclined
cylinders lumped half to each end, payload sphere drag, gravity).  Tensions are recovered from the
accelerations: ``T_j e_j = sum_{i >= j} (m_i a_i - F_i)`` (the force link j transmits; positive when
the link pulls).

TowModel attributes (all CasADi SX Functions unless stated):
    n, nx = 4n+10, nu = 4, state_names, control_names (with units), index (name -> index; 'theta',
    'phi', 'thetadot', 'phidot' are lists), q_names (order of q in M, B), lower_lengths (l2..ln [m]),
    params (the scenario);
    f(zeta, u) -> zeta_dot;  simulate(zeta0, controls, dt, n_steps) -> states (RK4, simulate.py);  tip(zeta) -> 3 (eqs 34-36);  nodes(zeta), node_velocities(zeta) -> 3 x (n+1)
    (aircraft first);  tensions(zeta, u) -> n [N] (aircraft end first);  mass_matrix(zeta, u) -> M,
    rhs(zeta, u) -> B (M qdd = B, eq 25);  qdd_to_zdot(zeta, u, qdd) -> zeta_dot (so that an implicit
    transcription may carry qdd and impose M qdd = B);  energy(zeta) -> kinetic + potential energy of
    aircraft + nodes [J] (potential from z = 0);  node_masses(zeta) -> n+1 [kg];
    aircraft_force(zeta, u) -> aero + thrust + gravity on the aircraft [N];
    extra['lift'](zeta, u) -> (L, D, T) [N].

Wind as an input: ``f_w(zeta, u, wind)``, ``rhs_w``, ``tensions_w`` and ``extra['lift_w']`` take the
constant air velocity ``wind`` [m/s, x N, y E, z up] as a third argument (so a planner can make it a
parameter and plan in a wind estimated in flight); the two-argument functions above are the same
expressions with the scenario's ``wind.velocity_mps`` (``wind_default``) substituted.

The model's evaluation cost is in the README (Model and equilibrium).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from towcable.errors import UserError
from towcable.isa import density_fn

from . import aircraft as _ac
from . import cable as _cb
from . import kane as _kane

__all__ = ["build", "TowModel"]


@dataclass
class TowModel:
    n: int
    nx: int
    nu: int
    state_names: list
    control_names: list
    index: dict
    f: ca.Function
    tip: ca.Function
    nodes: ca.Function
    node_velocities: ca.Function
    tensions: ca.Function
    mass_matrix: ca.Function
    rhs: ca.Function
    energy: ca.Function
    lower_lengths: list
    params: object
    node_masses: ca.Function = None          # zeta -> (n+1) masses [kg], aircraft first
    aircraft_force: ca.Function = None       # (zeta, u) -> 3-vector [N]: aero + thrust + gravity
    qdd_to_zdot: ca.Function = None          # (zeta, u, qdd) -> zeta_dot, = f when M qdd = B (implicit form)
    q_names: list = None                     # order of q in mass_matrix / rhs: x, y, z, theta1, phi1, ...
    extra: dict = field(default_factory=dict)
    f_w: ca.Function = None                  # (zeta, u, wind) -> zeta_dot: f in the given wind [m/s]
    rhs_w: ca.Function = None                # (zeta, u, wind) -> B of eq 25 in the given wind
    tensions_w: ca.Function = None           # (zeta, u, wind) -> n link tensions [N]
    wind_default: list = None                # the scenario's wind [m/s], which f, rhs, tensions use
    _simulator: object = field(default=None, repr=False, compare=False)

    def simulator(self):
        """This model's :class:`~companion.model.simulate.Simulator` (RK4 of f; built once).  A thread
        other than the caller's takes ``simulator().copy()``."""
        if self._simulator is None:
            from .simulate import Simulator
            self._simulator = Simulator(self.f)
        return self._simulator

    def simulate(self, zeta0, controls, dt, n_steps, t0=0.0):
        """States (n_steps + 1) x nx of fixed-step RK4 from zeta0 (companion/model/simulate.py);
        ``controls`` a vector held constant or a callable u(t)."""
        return self.simulator().simulate(zeta0, controls, dt, n_steps, t0)

    def zeta(self, **kw):
        """A numeric state vector from named values (missing ones 0); 'theta'/'phi' etc. take lists."""
        import numpy as np
        z = np.zeros(self.nx)
        for k, v in kw.items():
            idx = self.index[k]
            z[idx] = v
        return z


def _state_names(n):
    names = []
    for j in range(1, n + 1):
        names += [f"theta{j} [rad]", f"phi{j} [rad]"]
    names += ["x [m]", "y [m]", "z [m]", "l1 [m]"]
    for j in range(1, n + 1):
        names += [f"theta{j}dot [rad/s]", f"phi{j}dot [rad/s]"]
    names += ["V [m/s]", "gamma [rad]", "chi [rad]", "l1dot [m/s]", "alpha [rad]", "mu [rad]"]
    return names


def state_index(n):
    """Index of the state vector of eq. (28) generalised to n links: name -> position (lists for the
    per-link angles and rates)."""
    idx = {"theta": [2 * j for j in range(n)], "phi": [2 * j + 1 for j in range(n)]}
    b = 2 * n
    idx.update(x=b, y=b + 1, z=b + 2, l1=b + 3)
    b += 4
    idx["thetadot"] = [b + 2 * j for j in range(n)]
    idx["phidot"] = [b + 2 * j + 1 for j in range(n)]
    b += 2 * n
    idx.update(V=b, gamma=b + 1, chi=b + 2, l1dot=b + 3, alpha=b + 4, mu=b + 5)
    return idx


def _link_lengths(scenario, n_links):
    """(n, lower link lengths [m]): the scenario's links, or n_links with the lower cable split equally."""
    lengths0 = list(scenario.initial.link_lengths_m)
    if n_links is None:
        return len(lengths0), lengths0[1:]
    n = int(n_links)
    if n < 1:
        raise UserError(f"n_links must be >= 1 (got {n_links})")
    rest = sum(lengths0) - lengths0[0]
    if n > 1 and rest <= 0:
        raise UserError("n_links > 1 needs a cable longer than its upper link")
    return n, [rest / (n - 1)] * (n - 1) if n > 1 else []


def _node_forces(scenario, n, r, vel, e, lengths, masses, pos, V, gamma, chi, alpha, mu, eta, rho, wind):
    """External forces per node (eq 22's F_j): gravity, the aircraft's aerodynamics and thrust at node 0,
    half of each link's air force at either end, the payload's drag at the tip.  Returns
    (F, F_ac, lift, drag, thrust)."""
    ac, cb, pl = scenario.aircraft, scenario.cable, scenario.payload
    F_ac, lift, drag, thrust = _ac.force(ac, V, gamma, chi, alpha, mu, eta, rho(pos[2]), wind)
    grav = [ca.vertcat(0, 0, -m * _cb.G) for m in masses]
    F = [grav[0] + F_ac - ca.vertcat(0, 0, -ac.mass_kg * _cb.G)] + grav[1:]   # F_ac already has m0 g
    for j in range(n):
        zmid = 0.5 * (r[j][2] + r[j + 1][2])
        fs = _cb.segment_force(vel[j], vel[j + 1], e[j], lengths[j], rho(zmid), cb, wind)
        F[j] = F[j] + 0.5 * fs
        F[j + 1] = F[j + 1] + 0.5 * fs
    F[n] = F[n] + _cb.payload_force(vel[n], rho(r[n][2]), pl, wind)
    return F, F_ac, lift, drag, thrust


def _tensions(n, masses, acc, F, e):
    """Link tensions: the net force on everything below link j along its direction (Newton on the
    sub-chain j+1..n)."""
    tens = []
    for j in range(n):
        s = sum((masses[i] * acc[i] - F[i] for i in range(j + 1, n + 1)), ca.SX.zeros(3))
        tens.append(ca.dot(s, e[j]))
    return ca.vertcat(*tens)


def build(scenario, n_links=None) -> TowModel:
    """The model of ``scenario`` (a towcable.params.Scenario) with n links (default: the scenario's).

    One function of ~100 lines on purpose: it reads top to bottom as paper §2 (symbols in eq-28 order,
    kinematics eqs 1-6, forces, Kane eqs 20-25, the substitution of eqs 7-9, the model's functions), and
    its steps share a dozen CasADi symbols that pieces would have to pass around; the link lengths, the
    node forces and the tensions are functions of their own."""
    n, lower = _link_lengths(scenario, n_links)
    ac, cb, pl = scenario.aircraft, scenario.cable, scenario.payload
    rho = density_fn(scenario.atmosphere)
    wind = ca.SX.sym("wind", 3)                    # the air's velocity [m/s]: an input of the *_w functions
    wind0 = [float(w) for w in scenario.wind.velocity_mps]

    # ---- symbols, in the order of eq 28 --------------------------------------------------------
    th = ca.SX.sym("theta", n)
    ph = ca.SX.sym("phi", n)
    pos = ca.SX.sym("r0", 3)
    l1 = ca.SX.sym("l1")
    thd = ca.SX.sym("thetadot", n)
    phd = ca.SX.sym("phidot", n)
    V, gamma, chi = ca.SX.sym("V"), ca.SX.sym("gamma"), ca.SX.sym("chi")
    l1d = ca.SX.sym("l1dot")
    alpha, mu = ca.SX.sym("alpha"), ca.SX.sym("mu")
    angles = ca.vertcat(*[ca.vertcat(th[j], ph[j]) for j in range(n)])
    rates = ca.vertcat(*[ca.vertcat(thd[j], phd[j]) for j in range(n)])
    zeta = ca.vertcat(angles, pos, l1, rates, V, gamma, chi, l1d, alpha, mu)
    l1dd, eta, alphad, mud = ca.SX.sym("l1ddot"), ca.SX.sym("eta"), ca.SX.sym("alphadot"), ca.SX.sym("mudot")
    u = ca.vertcat(l1dd, eta, alphad, mud)

    # ---- generalised coordinates and speeds (eq 24), with a free symbol for qdot ----------------
    q = ca.vertcat(pos, angles)
    nq = 3 + 2 * n
    qd = ca.SX.sym("qd", nq)
    lengths = [l1] + [ca.SX(l) for l in lower]
    r = _cb.node_positions(pos, lengths, [th[j] for j in range(n)], [ph[j] for j in range(n)])   # eqs 1-3
    total_length = l1 + sum(lower)
    masses = [ca.SX(ac.mass_kg)] + _cb.node_masses(cb, pl, total_length, n)                      # eq 23
    # velocities as functions of (q, qd, l1, l1d), for the forces
    vel = [ca.mtimes(ca.jacobian(rj, q), qd) + ca.jacobian(rj, l1) * l1d for rj in r]            # eqs 4-6
    e = [_cb.unit_vector(th[j], ph[j]) for j in range(n)]

    # ---- external forces per node (eq 22's F_j) -----------------------------------------------
    F, F_ac, lift, drag, thrust = _node_forces(scenario, n, r, vel, e, lengths, masses, pos, V, gamma, chi,
                                               alpha, mu, eta, rho, wind)

    # ---- Kane (eqs 20-22, 25) ------------------------------------------------------------------
    M, B, kin = _kane.kane(q, qd, l1, l1d, l1dd, r, masses, F)
    qdd = _kane.ldl_solve(M, B)

    # ---- substitute the actual generalised speeds: (xdot, ydot, zdot) from eqs 7-9 --------------
    v0 = _ac.velocity(V, gamma, chi)
    qd_actual = ca.vertcat(v0, rates)
    sub = lambda ex: ca.substitute(ex, qd, qd_actual)   # noqa: E731
    qdd_a = sub(qdd)
    def zdot_of(qdd_):
        Vdot, gammadot, chidot = _ac.path_rates(qdd_[0:3], V, gamma, chi)   # eqs 10-12 inverted
        return ca.vertcat(rates, v0, l1d, qdd_[3:], Vdot, gammadot, chidot, l1dd, alphad, mud)
    zeta_dot = zdot_of(qdd_a)
    qdd_sym = ca.SX.sym("qdd", nq)

    # accelerations of the nodes and tensions
    acc = [ca.mtimes(J, qdd) + h for (J, h, _v) in kin]
    tens = sub(_tensions(n, masses, acc, F, e))

    vel_a = [sub(v) for v in vel]
    energy = sum((0.5 * masses[j] * ca.dot(vel_a[j], vel_a[j]) + masses[j] * _cb.G * r[j][2]
                  for j in range(n + 1)), ca.SX(0))

    names = _state_names(n)
    cnames = ["l1ddot [m/s^2]", "eta [-]", "alphadot [rad/s]", "mudot [rad/s]"]
    # cse: common-subexpression elimination, ~25% fewer operations in f and in its derivatives
    f_w = ca.Function("f_w", [zeta, u, wind], [zeta_dot], ["zeta", "u", "wind"], ["zeta_dot"], {"cse": True})
    at0 = lambda ex: ca.substitute(ex, wind, ca.DM(wind0))   # noqa: E731  the scenario's wind
    f = ca.Function("f", [zeta, u], [at0(zeta_dot)], ["zeta", "u"], ["zeta_dot"], {"cse": True})
    return TowModel(
        n=n, nx=4 * n + 10, nu=4, state_names=names, control_names=cnames, index=state_index(n),
        f=f,
        tip=ca.Function("tip", [zeta], [r[n]], ["zeta"], ["tip"]),
        nodes=ca.Function("nodes", [zeta], [ca.horzcat(*r)], ["zeta"], ["nodes"]),
        node_velocities=ca.Function("node_velocities", [zeta], [ca.horzcat(*vel_a)], ["zeta"], ["v"]),
        tensions=ca.Function("tensions", [zeta, u], [at0(tens)], ["zeta", "u"], ["T"]),
        mass_matrix=ca.Function("mass_matrix", [zeta, u], [sub(M)], ["zeta", "u"], ["M"]),
        rhs=ca.Function("rhs", [zeta, u], [at0(sub(B))], ["zeta", "u"], ["B"]),
        energy=ca.Function("energy", [zeta], [energy], ["zeta"], ["E"]),
        lower_lengths=list(lower), params=scenario,
        node_masses=ca.Function("node_masses", [zeta], [ca.vertcat(*masses)], ["zeta"], ["m"]),
        aircraft_force=ca.Function("aircraft_force", [zeta, u], [at0(F_ac)], ["zeta", "u"], ["F"]),
        qdd_to_zdot=ca.Function("qdd_to_zdot", [zeta, u, qdd_sym], [zdot_of(qdd_sym)], ["zeta", "u", "qdd"],
                                ["zeta_dot"]),
        q_names=["x", "y", "z"] + [f"{a}{j}" for j in range(1, n + 1) for a in ("theta", "phi")],
        extra={"lift": ca.Function("lift", [zeta, u], [at0(lift), at0(drag), at0(thrust)], ["zeta", "u"],
                                   ["L", "D", "T"]),
               "lift_w": ca.Function("lift_w", [zeta, u, wind], [lift, drag, thrust], ["zeta", "u", "wind"],
                                     ["L", "D", "T"])},
        f_w=f_w,
        rhs_w=ca.Function("rhs_w", [zeta, u, wind], [sub(B)], ["zeta", "u", "wind"], ["B"]),
        tensions_w=ca.Function("tensions_w", [zeta, u, wind], [tens], ["zeta", "u", "wind"], ["T"]),
        wind_default=wind0,
    )
