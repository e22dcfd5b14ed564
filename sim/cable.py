"""Truth cable of the sim: a lumped-mass elastic tow cable with the payload sphere at its tip (NED, SI).

Nodes and segments (k = number of segments)
    node 0       the tow point (winch exit) on the aircraft: prescribed position / velocity
    nodes 1..k-1 cable lumps;  node k = the payload (sphere centre)
    segment j    joins node j (upper) and node j+1 (lower); unstretched length L_j [m]; segment 0 is the
                 top segment whose length the winch changes; segments 1..k-1 have the nominal length.
State
    x (k+1, 3)  node positions [m, NED];  v (k+1, 3) node velocities [m/s, NED];  L (k,) [m].
Masses (exact lumping, so sum = rho_c A * paid-out length + payload at every instant)
    m_i = w (L_{i-1} + L_i) / 2,   m_k = w L_{k-1} / 2 + m_p,   w = rho_c pi d^2 / 4  [kg/m];
    m_0 = w L_0 / 2 is the tow-point lump, carried by the aircraft (its weight and drag are in the tow force).

Forces on the nodes
    tension   T_j = EA (l_j - L_j)/L_j + BA_j d(eps_j)/dt  for a taut segment (l_j > L_j), 0 otherwise and
              never negative (no compression); EA = E pi d^2/4; internal damping as MoorDyn:
              BA_j = zeta L_j sqrt(EA w)  ->  damping force  c (dl_j/dt - l_j Ldot_j / L_j),  c = zeta sqrt(EA w).
              On node j+1 it pulls +T_j e_j, on node j -T_j e_j,  e_j = (x_j - x_{j+1}) / l_j (upwards).
    drag      Morison drag per segment, half to each end node, and the payload sphere's drag
              (sim/cable_air.py);  gravity m_i g along +z (g = 9.80665).
    ground    penalty contact per node, the payload as its sphere (sim/cable_ground.py);
              ``contact_forces_N`` reports |ground reaction| per node, mean over the last step [N].
    aircraft  force on the aircraft at the tow point:  F = -T_0 e_0 + m_0 g + D_0 / 2.
              (m_0 * a_tow is left out: m_0 is ~1 kg against a 1200 kg aircraft.)

Parts (one physical seam each)
    sim/cable_air.py         segment and payload drag (``CableAir``)
    sim/cable_ground.py      ground contact (``CableGround``)
    sim/cable_integrator.py  the sub-step rule and the axial tension solve, 'implicit' (default) or
                             'explicit' (``CableIntegrator``)
    sim/cable_payout.py      the winch coupling: pay-out into the top segment, node insertion / removal
    sim/cable_equilibrium.py the settled start
    This file: the state, masses, energies and one step (``step``: the sub-steps of ``_substep``).

Settled start: :meth:`settle` solves the *discrete* static equations exactly (see sim/cable_equilibrium.py).

References: /work/shared/reference/notes.md (MoorDyn lumped-mass lines: BA, omega_n; the steady towed-cable
equations that tests/test_sim_cable_convergence.py integrates).  Tests: tests/test_sim_cable*.py.
"""
from __future__ import annotations

import math

import numpy as np

from towcable.constants import G0
from towcable.errors import UserError

from .cable_air import CableAir
from .cable_ground import CableGround
from .cable_integrator import CableIntegrator
from .cable_payout import pay_out, remesh

__all__ = ["TowCable"]

_Z = np.array([0.0, 0.0, 1.0])


class TowCable:
    """Lumped-mass elastic cable + payload; see the module docstring for the model and its parts.

    ``air`` (CableAir), ``contact`` (CableGround) and ``stepper`` (CableIntegrator) are its parts."""

    def __init__(self, cable, payload, atmosphere, segments: int = 20, length_m: float = 600.0,
                 segment_length_max_m: float = 45.0, wind=None, ground=None, ground_stiffness_Npm: float = 2.0e4,
                 ground_friction: float = 0.5, *, integrator: str = "implicit", theta: float = 1.0,
                 ground_damping_ratio: float = 1.0, max_substeps: int = 200, max_substep_s: float | None = None):
        self.stepper = CableIntegrator(integrator, theta, max_substeps, max_substep_s)
        segments = int(segments)
        if segments < 1:
            raise UserError(f"cable segments must be >= 1 (got {segments})")
        if not length_m > 0:
            raise UserError(f"cable length must be > 0 (got {length_m})")
        self.cable, self.payload, self.atmosphere = cable, payload, atmosphere
        self.wind, self.ground = wind, ground
        self.g = G0
        self.w = cable.mass_per_length_kgpm                     # [kg/m]
        self.EA = cable.axial_stiffness_N                        # [N]
        self.c_ax = cable.damping_ratio * math.sqrt(self.EA * self.w)   # [N s/m] = BA_j / L_j
        self.m_p = payload.mass_kg
        self.r_p = math.sqrt(payload.area_m2 / math.pi)         # payload sphere radius [m]
        self.air = CableAir(cable, payload, atmosphere, wind, segments)
        self.contact = CableGround(ground, ground_stiffness_Npm, ground_friction, ground_damping_ratio)

        self.L_nom = float(length_m) / segments
        # the winch's insertion length: segment_length_max_m, but at least 1.5 nominal segments (so a coarse
        # cable such as 10 segments of 60 m with the default 45 m still works)
        self.L_max = max(float(segment_length_max_m), 1.5 * self.L_nom)
        self.L_short = min(0.5 * (self.L_max - self.L_nom), 0.5 * self.L_nom)
        self._L = np.full(segments, self.L_nom)
        self._alloc(segments)
        # a vertical hanging start at the origin until settle() is called
        self._x[:, 2] = np.concatenate([[0.0], np.cumsum(self._L)])
        self.t_s = 0.0
        self._T = np.zeros(segments)
        self._F_tow = np.zeros(3)
        self.substeps_last = 0
        self.substep_s = 0.0
        self._l_last = None

    # ---------------------------------------------------------------------------------- bookkeeping
    def _alloc(self, k):
        self._x = np.zeros((k + 1, 3))
        self._v = np.zeros((k + 1, 3))
        self._update_masses()

    def _update_masses(self):
        L = self._L
        half = 0.5 * self.w * L
        m = np.zeros(L.size + 1)
        m[:-1] += half
        m[1:] += half
        m[-1] += self.m_p
        self._m = m
        self.stepper.axcache = None
        self._weight = np.outer(m * self.g, _Z)
        inv = np.zeros_like(m)
        inv[1:] = 1.0 / m[1:]
        self._invm = inv             # 0 at the prescribed tow point
        r = np.zeros_like(m)
        r[-1] = self.r_p
        self._radius = r
        if getattr(self, "_contact_N", None) is None or self._contact_N.size != m.size:
            self._contact_N = np.zeros(m.size)          # the report (remeshing keeps it aligned)
        self._contact_sum = np.zeros(m.size)            # its accumulator over a step's sub-steps

    def _update_top_masses(self):
        """Masses after a change of L_0 only (the tow lump and node 1)."""
        L0 = self._L[0]
        m0 = 0.5 * self.w * L0
        m1 = 0.5 * self.w * (L0 + self._L[1]) if self._L.size > 1 else m0 + self.m_p
        self._m[0], self._m[1] = m0, m1
        self._invm[1] = 1.0 / m1
        self._weight[0, 2], self._weight[1, 2] = m0 * self.g, m1 * self.g

    @property
    def integrator(self) -> str:
        """'implicit' or 'explicit' (sim/cable_integrator.py)."""
        return self.stepper.kind
    @property
    def segments(self) -> int:
        return self._L.size

    @property
    def nodes_ned(self) -> np.ndarray:
        """(k+1, 3) node positions [m, NED], tow point first, payload last."""
        return self._x.copy()

    @property
    def vel_ned(self) -> np.ndarray:
        return self._v.copy()

    @property
    def segment_lengths_m(self) -> np.ndarray:
        """Unstretched segment lengths [m], top first."""
        return self._L.copy()

    @property
    def masses_kg(self) -> np.ndarray:
        """Lumped masses [kg], tow-point lump first, payload (with its half segment) last."""
        return self._m.copy()

    @property
    def segment_tensions_N(self) -> np.ndarray:
        """Tension of every segment during the last sub-step [N], top first."""
        return self._T.copy()

    @property
    def contact_forces_N(self) -> np.ndarray:
        """|Ground reaction| on every node (normal penalty + damper + friction), mean over the last step
        [N], in ``nodes_ned`` order (the payload last; 0 away from the ground)."""
        return self._contact_N.copy()

    @property
    def tow_force_ned(self) -> np.ndarray:
        """Force of the cable on the aircraft at the tow point [N, NED] (mean over the last step)."""
        return self._F_tow.copy()

    @property
    def top_tension_N(self) -> float:
        """Tension at the tow point [N] = |force on the aircraft|."""
        return float(np.linalg.norm(self._F_tow))

    @property
    def tip_pos_ned(self) -> np.ndarray:
        return self._x[-1].copy()

    @property
    def tip_vel_ned(self) -> np.ndarray:
        return self._v[-1].copy()

    @property
    def length_m(self) -> float:
        """Paid-out (unstretched) cable length [m]."""
        return float(self._L.sum())

    @property
    def total_mass_kg(self) -> float:
        """Cable (all lumps, incl. the tow-point lump) + payload [kg]."""
        return float(self._m.sum())

    def point_at_arc_from_tip(self, s_m):
        """Position [m, NED] at unstretched arc length ``s_m`` from the payload (linear along segments)."""
        Lr = self._L[::-1]
        S = np.concatenate([[0.0], np.cumsum(Lr)])
        xr = self._x[::-1]
        s = float(np.clip(s_m, 0.0, S[-1]))
        return np.array([np.interp(s, S, xr[:, i]) for i in range(3)])

    # ---------------------------------------------------------------------------------- energies
    def kinetic_energy(self) -> float:
        """1/2 sum m_i |v_i|^2 [J] over all lumps (the tow lump moves with the tow point)."""
        return float(0.5 * np.sum(self._m * np.einsum("ij,ij->i", self._v, self._v)))

    def gravity_energy(self) -> float:
        """sum m_i g h_i [J], h = -z (NED)."""
        return float(-self.g * np.sum(self._m * self._x[:, 2]))

    def elastic_energy(self) -> float:
        """sum over taut segments of 1/2 EA/L_j (l_j - L_j)^2 [J]."""
        d = self._x[:-1] - self._x[1:]
        l = np.sqrt(np.einsum("ij,ij->i", d, d))
        s = np.maximum(l - self._L, 0.0)
        return float(0.5 * np.sum(self.EA / self._L * s * s))

    def ground_energy(self) -> float:
        """1/2 k_g delta^2 summed over nodes in contact [J]."""
        return self.contact.energy(self._x, self._radius)

    def potential_energy(self) -> float:
        return self.gravity_energy() + self.elastic_energy() + self.ground_energy()

    def total_energy(self) -> float:
        return self.kinetic_energy() + self.potential_energy()

    # ---------------------------------------------------------------------------------- stepping
    def _external(self, t_s, x, v, h):
        """External (non-tension) forces on every node (k+1, 3) [N], and (e, l)."""
        dvec = x[:-1] - x[1:]
        l = np.sqrt(np.einsum("ij,ij->i", dvec, dvec))
        e = dvec / l[:, None]
        F = self._weight.copy()
        self.air.add_loads(F, t_s, x, v, e, l)
        self._l_last = l
        self.contact.add_forces(F, x, v, self._m, self._radius, h, self._contact_sum)
        return F, e, l

    def _substep(self, t_s, h, x0_new, v0_new, Ldot0):
        """One sub-step of length h [s] from time t_s; L and the masses are those at the sub-step's start
        (the top segment grows at Ldot0 [m/s] during it).  Returns the force on the aircraft [N, NED]."""
        x, v = self._x, self._v
        F, e, l = self._external(t_s, x, v, h)
        hinv = (h * self._invm)[:, None]
        vt = v + hinv * F
        vt[0] = v0_new
        T = self.stepper.tensions(self, h, e, l, vt, Ldot0)
        Tv = T[:, None] * e
        Fc = np.zeros_like(F)
        Fc[1:] += Tv
        Fc[:-1] -= Tv
        vn = vt + hinv * Fc
        vn[0] = v0_new
        x += h * vn
        x[0] = x0_new
        self._v = vn
        self._T = T
        return F[0] - Tv[0]

    def step(self, dt, t_s, tow_pos_ned, tow_vel_ned, length_m=None, payout_rate_mps=0.0):
        """Advance the cable by ``dt`` [s] from time ``t_s`` [s].

        ``tow_pos_ned``, ``tow_vel_ned``: tow-point state at ``t_s`` [m, m/s, NED]; over the step the tow
        point moves on at that velocity.  ``length_m``: total paid-out length at ``t_s + dt`` (default: the
        present length + payout_rate_mps * dt).  Returns the mean force on the aircraft [N, NED].
        """
        dt = float(dt)
        p0 = np.asarray(tow_pos_ned, float).reshape(3)
        v0 = np.asarray(tow_vel_ned, float).reshape(3)
        self._x[0] = p0
        self._v[0] = v0
        L_end = self.length_m + payout_rate_mps * dt if length_m is None else float(length_m)
        top_end = L_end - float(self._L[1:].sum())
        if top_end <= 0.0:
            raise UserError(f"cable: line length {L_end:.2f} m is shorter than the fixed segments below the top")
        n, h = self.stepper.substeps(self, t_s, dt)
        self.air.need_rates = True
        top0 = float(self._L[0])
        Ldot0 = (top_end - top0) / dt
        Fsum = np.zeros(3)
        self._contact_sum[:] = 0.0
        for i in range(n):
            t = t_s + i * h
            Fsum += self._substep(t, h, p0 + v0 * ((i + 1) * h), v0, Ldot0)
            if Ldot0 != 0.0:
                pay_out(self, top0 + (i + 1) * h * Ldot0, Ldot0)
        self.substeps_last = n
        self.substep_s = h
        self._F_tow = Fsum / n
        self._contact_N = self._contact_sum / n
        self.t_s = t_s + dt
        if remesh(self, Ldot0):
            self._update_masses()
            self._l_last = None
            self.stepper.reset()
        return self._F_tow.copy()

    # ---------------------------------------------------------------------------------- settled start
    def settle(self, tow_pos_ned, tow_vel_ned, t_s=0.0):
        """Put the cable in the exact steady shape of the discrete model for a tow point moving at the
        constant ``tow_vel_ned`` [m/s, NED] through ``tow_pos_ned`` [m, NED] (see sim/cable_equilibrium.py).
        Returns the force on the aircraft [N, NED]."""
        from .cable_equilibrium import settle_discrete
        x, F_tow, T = settle_discrete(self, np.asarray(tow_pos_ned, float).reshape(3),
                                      np.asarray(tow_vel_ned, float).reshape(3), float(t_s))
        if self.ground is not None:
            clear = -x[1:, 2] - self._radius[1:] - self.ground.height_up(x[1:, 0], x[1:, 1])
            if clear.min() < 0.0:
                i = int(np.argmin(clear)) + 1
                raise UserError(f"cable: the settled cable reaches {-clear.min():.1f} m into the terrain "
                                f"(node {i} of {self.segments}, N {x[i, 0]:.0f} m E {x[i, 1]:.0f} m); "
                                f"start higher or with a shorter cable")
        self._x = x
        self._v = np.broadcast_to(np.asarray(tow_vel_ned, float), x.shape).copy()
        self._T = T
        self._F_tow = F_tow
        self.t_s = float(t_s)
        self._l_last = None
        self.stepper.reset()
        return F_tow.copy()
