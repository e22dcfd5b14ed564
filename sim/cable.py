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
    drag      per segment, relative air velocity u_j = mean over its two nodes of (wind - v), split into
              tangential u_t = (u.e) e and normal u_n = u - u_t (inclined-cylinder / Morison form):
              D_j = 1/2 rho_j l_j [ Cdn d |u_n| u_n + Cdt pi d |u.e| (u.e) e ],  half to each end node
              (Cdn on the projected area d l, Cdt on the wetted area pi d l, as params.Cable documents);
              rho_j = mean ISA density of the two nodes (towcable.isa, at the node altitudes).
    payload   1/2 rho Cd A |u| u at the tip, u = wind - v_tip;  gravity m_i g along +z (g = 9.80665).
    ground    penalty contact per node (the payload: its sphere, radius sqrt(A/pi)): penetration
              delta = h_terrain + r - z_up > 0 gives k_g delta along the terrain normal, a normal damper
              2 zeta_g sqrt(k_g m) (only while moving into the ground) and Coulomb friction
              mu k_g delta against the sliding direction, limited so it cannot reverse the sliding within
              one sub-step (a regularised, unconditionally stable Coulomb law).
              ``contact_forces_N`` reports |ground reaction| per node, mean over the last step [N].
    aircraft  force on the aircraft at the tow point:  F = -T_0 e_0 + m_0 g + D_0 / 2.
              (m_0 * a_tow is left out: m_0 is ~1 kg against a 1200 kg aircraft.)

Time stepping (``integrator``)
    'implicit' (default): semi-implicit Euler (v first, then x += h v_new) with the axial forces implicit
        along the segment directions frozen at the start of the sub-step: for each taut segment
            T_j+ = EA (l_j - L_j)/L_j + (theta h EA/L_j + c) * e_j.(v_j+ - v_{j+1}+),
        which, with v_i+ = v_i + h/m_i (F_i + T_{i-1}+ e_{i-1} - T_i+ e_i), is a tridiagonal, diagonally
        dominant system in the k tensions (LAPACK dgtsv); negative tensions are then clipped to 0.  The
        axial stiffness and damping no longer limit the step.  With pay-out the top segment's prediction
        uses L_0 + theta h Ldot_0 and the strain rate dl/dt - l Ldot_0 / L_0.  Active set: a segment takes
        part in the solve when it is stretched at the start of the sub-step (l_j > L_j); the others are
        slack (T = 0) for the sub-step.  (Choosing the set from the predicted tension instead pumped energy
        into a swinging, snapping cable: measured +26 % in the vacuum energy test.)
        theta = 1 (default) is L-stable: the stiff axial modes are damped numerically, the slow
        payload-bounce mode (omega ~ sqrt(EA/(L m_p))) gets a numerical damping ratio ~ h omega / 2 ~ 0.01
        at h = 1/120 s; theta = 1/2 is less dissipative but leaves undamped axial modes at the step frequency
        when zeta = 0 (it pumped energy into the vacuum test cable).
        The sub-step comes from what stays explicit:
            omega_x^2 = max_i (1/m_i) [ 2 (T_{i-1}/l_{i-1} + T_i/l_i)  (transverse, geometric stiffness)
                                        + k_g (nodes near the ground) ],
            gamma     = max_i (1/m_i) [ drag damping rho l (Cdn d |u_n| + ...) + 2 zeta_g sqrt(k_g m_i) ],
            h <= safety * 2/omega_x * (sqrt(1 + zeta_x^2) - zeta_x),  zeta_x = gamma / (2 omega_x).
    'explicit': symplectic (semi-implicit) Euler with every force explicit, for reference and for the
        energy test.  The same rule with the axial terms added (Gershgorin bound of M^-1 K):
            omega_max^2 <= max_i 2 (k_{i-1} + k_i) / m_i,  k_j = EA / L_j   (= 2 sqrt(k/m) for equal lumps,
            MoorDyn's omega_n = 2 (N/L) sqrt(EA/w));  gamma_max <= max_i 2 (c_{i-1} + c_i)/m_i.
    safety = 0.5.  The number of sub-steps per call is ceil(dt / h), fixed for the call (``max_substep_s``
    caps h further for accuracy studies; ``substeps_last`` and ``substep_s`` report what was used).
    Accuracy of the default (implicit, one sub-step at dt = 1/120 s, 20 segments, ~2 kN tow force) against
    the explicit integrator with 40 sub-steps per frame, over 20 s of a 6 deg/s turn with instantaneous
    pay-out rate steps 0 -> 5 -> 0 m/s (sampled at 1 Hz): tip within 6 cm (first order: 3 cm with 2
    sub-steps, 1.4 cm with 4), tow force median error 0.9 N, largest 48 N right after the rate steps; the
    explicit integrator (6 sub-steps) gives 0.9 cm and 1.6 N at a third of the speed.  Away from the ground
    the rule is re-evaluated every 8 steps (and after every node insertion / removal); when a node may touch
    the ground within the step it is evaluated every step, with the contact terms of the nodes near it.

Winch
    ``step(..., length_m, ...)``: the total paid-out length at the end of the step; L_0 moves linearly
    across the sub-steps and the masses m_0, m_1 follow (material entering node 1 brings the velocity it
    leaves the winch with, v_exit = v_0 - Ldot_0 e_0).  At the end of a step, while L_0 > L_max a node
    is inserted on the chord at the unstretched distance L_nom above node 1 (equal strains in both
    halves, velocity interpolated between v_exit and v_1: the material velocity), and when
    L_0 < L_short = min((L_max - L_nom)/2, L_nom/2) segment 0 is merged into segment 1 (node 1 removed, its
    mass handed to its neighbours with its momentum), so segment lengths stay in [L_short, L_max];
    L_nom = initial length / segments, L_max = max(segment_length_max_m, 1.5 L_nom).

Settled start: :meth:`settle` solves the *discrete* static equations exactly (see sim/cable_equilibrium.py).

References: /work/shared/reference/notes.md (MoorDyn lumped-mass lines: BA, omega_n; the steady towed-cable
equations that tests/test_sim_cable_convergence.py integrates).  Tests: tests/test_sim_cable*.py.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from towcable.errors import UserError
from towcable.isa import G0, density_fn

__all__ = ["TowCable"]

_SAFETY = 0.5
_RULE_EVERY = 8      # frames between full evaluations of the stable-step rule away from the ground
_Z = np.array([0.0, 0.0, 1.0])


class TowCable:
    """Lumped-mass elastic cable + payload; see the module docstring for the model and integrator."""

    def __init__(self, cable, payload, atmosphere, segments: int = 20, length_m: float = 600.0,
                 segment_length_max_m: float = 45.0, wind=None, ground=None, ground_stiffness_Npm: float = 2.0e4,
                 ground_friction: float = 0.5, *, integrator: str = "implicit", theta: float = 1.0,
                 ground_damping_ratio: float = 1.0, max_substeps: int = 200, max_substep_s: float | None = None):
        if integrator not in ("implicit", "explicit"):
            raise UserError(f"cable integrator must be 'implicit' or 'explicit' (got {integrator!r})")
        segments = int(segments)
        if segments < 1:
            raise UserError(f"cable segments must be >= 1 (got {segments})")
        if not length_m > 0:
            raise UserError(f"cable length must be > 0 (got {length_m})")
        self.cable, self.payload, self.atmosphere = cable, payload, atmosphere
        self.wind, self.ground = wind, ground
        self.integrator, self.theta, self.max_substeps = integrator, float(theta), int(max_substeps)
        self.max_substep_s = None if max_substep_s is None else float(max_substep_s)   # optional accuracy cap
        self.g = G0
        self.w = cable.mass_per_length_kgpm                     # [kg/m]
        self.EA = cable.youngs_modulus_Pa * cable.area_m2       # [N]
        self.c_ax = cable.damping_ratio * math.sqrt(self.EA * self.w)   # [N s/m] = BA_j / L_j
        d = cable.diameter_m
        self.kdn = 0.5 * cable.cd_normal * d                    # normal drag: kdn rho l |u_n| u_n
        self.kdt = 0.5 * cable.cd_tangential * math.pi * d      # tangential drag: kdt rho l |u_t| u_t
        self.kdp = 0.5 * payload.cd * payload.area_m2           # payload drag: kdp rho |u| u
        self.m_p = payload.mass_kg
        self.r_p = math.sqrt(payload.area_m2 / math.pi)         # payload sphere radius [m]
        self.kg = float(ground_stiffness_Npm)
        self.mu = float(ground_friction)
        self.zeta_g = float(ground_damping_ratio)
        self._rho = density_fn(atmosphere)
        self._vacuum = atmosphere.model == "vacuum"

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
        self._near_ground = False
        self._contact_idx = np.zeros(0, dtype=int)
        self._need_rates = True
        self._h_stable = None
        self._axcache = None
        self._frames_since_rule = 0
        self._l_last = None
        self._drag_rate = np.zeros(segments)
        self._tip_rate = 0.0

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
        self._axcache = None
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
        if self.ground is None:
            return 0.0
        h = self.ground.height_up(self._x[1:, 0], self._x[1:, 1])
        pen = np.maximum(h + self._radius[1:] + self._x[1:, 2], 0.0)
        return float(0.5 * self.kg * np.sum(pen * pen))

    def potential_energy(self) -> float:
        return self.gravity_energy() + self.elastic_energy() + self.ground_energy()

    def total_energy(self) -> float:
        return self.kinetic_energy() + self.potential_energy()

    # ---------------------------------------------------------------------------------- forces
    def _air(self, t_s, x, v):
        """Air velocity relative to the nodes (wind - v) (k+1, 3) and densities (k+1,)."""
        if self.wind is None:
            u = -v
        elif self.wind.steady:
            u = self.wind.mean_ned - v
        else:
            u = self.wind.velocity_ned(t_s, x) - v
        rho = self._rho(-x[:, 2])
        return u, rho

    def _drag_segments(self, e, l, u_nodes, rho_nodes, scale=1.0):
        """Segment drag D_j (k, 3) [N] (times ``scale``) for unit directions e (k, 3), stretched lengths l (k,)."""
        us = 0.5 * (u_nodes[:-1] + u_nodes[1:])
        rs = 0.5 * (rho_nodes[:-1] + rho_nodes[1:]) * l
        ut = np.einsum("ij,ij->i", us, e)
        un = us - ut[:, None] * e
        unm = np.sqrt(np.einsum("ij,ij->i", un, un))
        aut = np.abs(ut)
        if self._need_rates:            # |dD/du| bound, for the stable-step rule (once per step)
            self._drag_rate = rs * (2.0 * self.kdn * unm + 2.0 * self.kdt * aut)
            self._need_rates = False
        return (rs * (self.kdn * scale) * unm)[:, None] * un + (rs * (self.kdt * scale) * aut * ut)[:, None] * e

    def _external(self, t_s, x, v, h):
        """External (non-tension) forces on every node (k+1, 3) [N], and (e, l)."""
        dvec = x[:-1] - x[1:]
        l = np.sqrt(np.einsum("ij,ij->i", dvec, dvec))
        e = dvec / l[:, None]
        F = self._weight.copy()
        if not self._vacuum:
            u, rho = self._air(t_s, x, v)
            Dh = self._drag_segments(e, l, u, rho, 0.5)      # half of each segment's drag
            F[:-1] += Dh
            F[1:] += Dh
            ut = u[-1]
            ua = math.sqrt(ut @ ut)
            F[-1] += self.kdp * rho[-1] * ua * ut
            self._tip_rate = 2.0 * self.kdp * rho[-1] * ua
        self._l_last = l
        if self.ground is not None and self._near_ground:
            self._contact(x, v, F, h)
        return F, e, l

    def _contact(self, x, v, F, h):
        """Ground reaction on the nodes found near the ground by _stable_step (this call's candidates)."""
        cand = self._contact_idx + 1
        cand = cand[cand < x.shape[0]]
        xs = x[cand]
        pen = self.ground.height_up(xs[:, 0], xs[:, 1]) + self._radius[cand] + xs[:, 2]
        sel = pen > 0.0
        if not sel.any():
            return
        idx = cand[sel]
        p = pen[sel]
        n = self.ground.normal(x[idx, 0], x[idx, 1])            # (c, 3) unit, pointing up (NED)
        m = self._m[idx]
        vv = v[idx]
        vn = np.einsum("ij,ij->i", vv, n)
        fn = self.kg * p
        damp = np.where(vn < 0.0, -2.0 * self.zeta_g * np.sqrt(self.kg * m) * vn, 0.0)
        f = (fn + damp)[:, None] * n
        vt = vv - vn[:, None] * n
        vtm = np.sqrt(np.einsum("ij,ij->i", vt, vt))
        fr = np.minimum(self.mu * fn, m * vtm / h)
        f -= (fr / np.maximum(vtm, 1e-12))[:, None] * vt
        F[idx] += f
        self._contact_sum[idx] += np.sqrt(np.einsum("ij,ij->i", f, f))

    # ---------------------------------------------------------------------------------- stepping
    def _quick_near_ground(self, dt):
        """Cheap test: could any node touch the ground within this step (grid maximum, no spline)?"""
        if self.ground is None:
            return False
        margin = 1.0 + 2.0 * dt * float(np.abs(self._v[1:]).max())
        return bool((-self._x[1:, 2] - self._radius[1:]).min() < self.ground.h_max + margin)

    def _stable_step(self, t_s, dt):
        """Largest stable sub-step [s] by the rule of the module docstring, from the quantities of the
        previous sub-step (segment lengths, tensions, drag rates)."""
        x, v, L = self._x, self._v, self._L
        if self._l_last is None or self._l_last.size != L.size or self._drag_rate.size != L.size:
            self._near_ground = False
            self._need_rates = True
            self._external(t_s, x, v, dt)
        l = self._l_last
        T = np.maximum(self._T, self.EA * (l - L) / L) if self._T.size == L.size else self.EA * (l - L) / L
        kg_geo = 2.0 * np.maximum(T, 0.0) / l
        stiff = np.zeros(L.size + 1)
        stiff[:-1] += kg_geo
        stiff[1:] += kg_geo
        damp = np.zeros(L.size + 1)
        if not self._vacuum:
            dr = 0.5 * self._drag_rate
            damp[:-1] += dr
            damp[1:] += dr
            damp[-1] += self._tip_rate
        if self.integrator == "explicit":
            kax = 2.0 * self.EA / L
            stiff[:-1] += kax
            stiff[1:] += kax
            damp[:-1] += 2.0 * self.c_ax
            damp[1:] += 2.0 * self.c_ax
        self._near_ground = False
        if self.ground is not None:
            z_up = -x[1:, 2] - self._radius[1:]
            margin = 1.0 + 2.0 * dt * float(np.abs(v[1:]).max())
            if z_up.min() < self.ground.h_max + margin:          # cheap test first, then the spline
                clear = z_up - self.ground.height_up(x[1:, 0], x[1:, 1])
                idx = np.nonzero(clear < margin)[0]
                if idx.size:
                    self._near_ground = True
                    self._contact_idx = idx
                    stiff[1 + idx] += self.kg
                    damp[1 + idx] += 2.0 * self.zeta_g * np.sqrt(self.kg * self._m[1 + idx])
        om2 = float(np.max(stiff[1:] * self._invm[1:]))
        gam = float(np.max(damp[1:] * self._invm[1:]))
        if om2 <= 0.0:
            return dt if gam <= 0 else min(dt, _SAFETY * 2.0 / gam)
        om = math.sqrt(om2)
        zeta = gam / (2.0 * om)
        return _SAFETY * 2.0 / om * (math.sqrt(1.0 + zeta * zeta) - zeta)

    def _substep(self, t_s, h, x0_new, v0_new, Ldot0):
        """One sub-step of length h [s] from time t_s; L and the masses are those at the sub-step's start
        (the top segment grows at Ldot0 [m/s] during it).  Returns the force on the aircraft [N, NED]."""
        x, v, L = self._x, self._v, self._L
        F, e, l = self._external(t_s, x, v, h)
        invm = self._invm
        hinv = (h * invm)[:, None]
        vt = v + hinv * F
        vt[0] = v0_new
        if self.integrator == "implicit":
            key = (h, float(L[0]), L.size)
            if self._axcache is None or self._axcache[0] != key:
                kax = self.EA / L
                b = self.theta * h * kax + self.c_ax
                bh = b * h
                self._axcache = (key, kax, b, bh, 1.0 + bh * (invm[:-1] + invm[1:]), -bh[1:] * invm[1:-1],
                                 -bh[:-1] * invm[1:-1])
            _, kax, b, bh, diag, offl, offu = self._axcache
            g = kax * (l - L)
            if Ldot0 != 0.0:
                g[0] -= (self.theta * h * kax[0] + self.c_ax * l[0] / L[0]) * Ldot0
            sdot = np.einsum("ij,ij->i", e, vt[:-1] - vt[1:])
            rhs = g + b * sdot
            taut = l > L                   # active set: segments stretched at the start of the sub-step
            if not taut.all():             # slack rows: T = 0
                rhs = np.where(taut, rhs, 0.0)
                bh = np.where(taut, bh, 0.0)
                diag = 1.0 + bh * (invm[:-1] + invm[1:])
                offl, offu = -bh[1:] * invm[1:-1], -bh[:-1] * invm[1:-1]
            if L.size > 1:
                cosn = np.einsum("ij,ij->i", e[1:], e[:-1])
                T = lapack.dgtsv(offl * cosn, diag, offu * cosn, rhs[:, None])[3][:, 0]
            else:
                T = rhs / diag
        else:
            kax = self.EA / L
            g = kax * (l - L)
            sdot = np.einsum("ij,ij->i", e, v[:-1] - v[1:])
            if Ldot0 != 0.0:
                sdot[0] -= l[0] / L[0] * Ldot0
            T = np.where(l > L, g + self.c_ax * sdot, 0.0)
        T = np.maximum(T, 0.0)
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
        self._frames_since_rule += 1
        if (self._h_stable is None or self._frames_since_rule >= _RULE_EVERY or self._near_ground
                or self._l_last is None or self._quick_near_ground(dt)):
            self._h_stable = self._stable_step(t_s, dt)
            self._frames_since_rule = 0
        h_stable = self._h_stable if self.max_substep_s is None else min(self._h_stable, self.max_substep_s)
        self._need_rates = True
        n = min(self.max_substeps, max(1, math.ceil(dt / h_stable - 1e-9)))
        h = dt / n
        top0 = float(self._L[0])
        Ldot0 = (top_end - top0) / dt
        Fsum = np.zeros(3)
        w_half = 0.5 * self.w
        self._contact_sum[:] = 0.0
        for i in range(n):
            t = t_s + i * h
            Fsum += self._substep(t, h, p0 + v0 * ((i + 1) * h), v0, Ldot0)
            if Ldot0 != 0.0:
                Lnew = top0 + (i + 1) * h * Ldot0
                dm = w_half * (Lnew - self._L[0])
                if dm > 0.0:   # material paid out into node 1 brings the velocity it leaves the winch with
                    m1 = self._m[1]
                    self._v[1] = (m1 * self._v[1] + dm * self._exit_velocity(Ldot0)) / (m1 + dm)
                self._L[0] = Lnew
                self._update_top_masses()
        self.substeps_last = n
        self.substep_s = h
        self._F_tow = Fsum / n
        self._contact_N = self._contact_sum / n
        self.t_s = t_s + dt
        self._remesh(Ldot0)
        return self._F_tow.copy()

    # ---------------------------------------------------------------------------------- remeshing
    def _exit_velocity(self, Ldot0):
        """Velocity [m/s, NED] of the cable material leaving the winch: the tow point's plus the pay-out
        rate along the top segment, away from the tow point."""
        d = self._x[0] - self._x[1]
        return self._v[0] - Ldot0 * d / math.sqrt(d @ d)

    def _remesh(self, Ldot0=0.0):
        changed = False
        while self._L[0] > self.L_max:
            self._insert(Ldot0)
            changed = True
        while self._L[0] < self.L_short and self._L.size > 1:
            self._remove()
            changed = True
        if changed:
            self._update_masses()
            self._l_last = None
            self._h_stable = None

    def _insert(self, Ldot0=0.0):
        L0 = self._L[0]
        f = self.L_nom / L0                      # fraction of segment 0 from node 1 up to the new node
        xn = self._x[1] + f * (self._x[0] - self._x[1])
        # material velocity along the top segment: from the winch-exit velocity to node 1's
        vn = self._v[1] + f * (self._exit_velocity(Ldot0) - self._v[1])
        self._x = np.insert(self._x, 1, xn, axis=0)
        self._v = np.insert(self._v, 1, vn, axis=0)
        self._contact_N = np.insert(self._contact_N, 1, 0.0)
        self._L = np.concatenate([[L0 - self.L_nom, self.L_nom], self._L[1:]])
        self._T = np.concatenate([[self._T[0]], self._T])

    def _remove(self):
        L0, L1 = self._L[0], self._L[1]
        # node 1's mass w (L0 + L1)/2 goes: w L1/2 to the tow lump (at the tow velocity), w L0/2 to node 2
        m2_old = self._m[2]
        dm = 0.5 * self.w * L0
        v2 = (m2_old * self._v[2] + dm * self._v[1]) / (m2_old + dm)
        self._x = np.delete(self._x, 1, axis=0)
        self._v = np.delete(self._v, 1, axis=0)
        self._v[1] = v2
        c = self._contact_N
        self._contact_N = np.concatenate([c[:1], [c[1] + c[2]], c[3:]])   # node 1's report goes to node 2
        self._L = np.concatenate([[L0 + L1], self._L[2:]])
        self._T = np.concatenate([[self._T[0]], self._T[2:]])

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
        self._h_stable = None
        return F_tow.copy()
