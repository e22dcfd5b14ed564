"""The cable from the tip: an extended Kalman filter of the model cable's state and of a tip force.

A drop-in for the shadow cable (companion/observer.py, same ``update(...) -> Observation`` and
``reset()``): where the shadow integrates the link angles open loop and low-passes the tip bias, this
filter corrects them with every fresh payload fix.

Filter state (4n + 4; 12 for the paper's 2 links)::

    s = [th_1, ph_1, ..., th_n, ph_n          link angles [rad] (eq 28's order)
         th_1dot, ph_1dot, ..., ph_ndot       link angle rates [rad/s]
         F_x, F_y, F_z,                       a force on the tip [N, paper frame x N, y E, z up]
         dl]                                  the upper link's elastic extension [m] (l1 = measured + dl)

F stands for everything the model's tip does not feel and the true one does (the payload's unknown
drag, the truth cable's distributed drag): a random walk of intensity ``force_walk_N_per_sqrt_s``.
dl is the stretch of the real (elastic) line that rigid links lack (without it the filter can reach a
tip beyond the links' reach only by straightening the joint against the model's drag, with a large F):
a random walk of ``stretch_walk_m_per_sqrt_s``.  The aircraft states, l1 and l1dot are not filtered: they are taken as
measured at every update, as the shadow does (their errors are the estimator's, companion/estimator.py).

Dynamics: the model's Kane equations (companion/model/__init__.py, eq 25) with F's generalised force
added, M(q) qddot = B + (d r_tip / d q)^T F (eq 22's F_n gains F; r_tip of eqs 2-3 and 34-36), solved
by the model's own LDL^T (kane.py) and turned into zeta_dot by ``qdd_to_zdot``; F = 0 gives f_w
exactly.  Prediction over [t_prev, t]: RK4 (companion/model/simulate.py ``rk4_step``, steps <=
``dt_max_s``) with u = [l1ddot from the winch speed, the throttle commanded at t_prev, 0, 0]; the
covariance is propagated only before a correction (from the state it is of, over the time since,
in the latest controls): the transition matrix is the product of the steps' CasADi Jacobians of the
cable states with respect to the cable states, l1 (for dl) and F, and P <- Phi P Phi^T + Q with Q the
rates' white acceleration (``rate_walk_rad_s_per_sqrt_s``) and the random walks of F and dl, all
times the interval.

Measurement (only for a *new* payload fix, ``tip_t`` changed, and ``tip_fresh``): the tip position
[m] (std ``tip_std_m`` per axis) and, when given, its velocity [m/s] (``tip_vel_std_mps``), against
the model's tip and tip velocity (``model.tip``, ``model.node_velocities``), linearised by CasADi.
The innovation nu, its covariance S and the normalised innovation squared NIS = nu^T S^-1 nu (chi^2
of the measurement's dimension when the filter is consistent) are accumulated in ``stats()``.

Output (:class:`~companion.observer.Observation`): ``zeta_model`` the filtered state (the aircraft as
measured); ``tip`` the given tip, or while the payload position is lost the model's tip of the state
propagated with F held (``tip_source`` "model"); ``tip_bias`` = tip - model tip(zeta_model), the
residual the plans aim with (l1 as measured: it holds the stretch), and ``tip_bias_slow`` that
low-passed (``bias_tau_s``).  The planner flies the model without F; adding to the aim what F does to
the model's tip some seconds ahead was tried and flew worse (docs/flight.md, "The cable filter").
"""
from __future__ import annotations


import casadi as ca
import numpy as np

from .model.kane import ldl_solve
from .model.simulate import rk4_step, steps_for
from .observer import Observation, ShadowCable

__all__ = ["CableEKF", "tip_force_dynamics"]


def tip_force_dynamics(model) -> ca.Function:
    """``f_F(zeta, u, wind, F) -> zeta_dot``: the model's f_w with the force F [N, paper frame] on the
    tip (module docstring); F = 0 is f_w."""
    ix = model.index
    z = ca.SX.sym("zeta", model.nx)
    u = ca.SX.sym("u", model.nu)
    w = ca.SX.sym("wind", 3)
    F = ca.SX.sym("F", 3)
    q_idx = [ix["x"], ix["y"], ix["z"]] + [a for j in range(model.n) for a in (ix["theta"][j], ix["phi"][j])]
    tip = model.tip(z)
    J = ca.horzcat(*[ca.jacobian(tip, z[i]) for i in q_idx])          # d r_tip / d q (3 x nq)
    qdd = ldl_solve(model.mass_matrix(z, u), model.rhs_w(z, u, w) + ca.mtimes(J.T, F))
    return ca.Function("f_F", [z, u, w, F], [model.qdd_to_zdot(z, u, qdd)], ["zeta", "u", "wind", "F"],
                       ["zeta_dot"], {"cse": True})


class CableEKF(ShadowCable):
    """Extended Kalman filter of the model cable and a tip force (module docstring).  Called from one
    thread; it evaluates its own Functions.  Innovation statistics: :meth:`stats`."""

    def __init__(self, model, equilibrium=None, bias_tau_s=3.0, dt_max_s=0.05, trim=None, tip_std_m=0.5,
                 tip_vel_std_mps=0.2, rate_walk_rad_s_per_sqrt_s=0.003, force_walk_N_per_sqrt_s=20.0,
                 force_std0_N=300.0, angle_std0_rad=0.05, rate_std0_rad_s=0.02, stretch_std0_m=3.0,
                 stretch_walk_m_per_sqrt_s=0.05):
        super().__init__(model, equilibrium, bias_tau_s=bias_tau_s, dt_max_s=dt_max_s, trim=trim)
        self.n = model.n
        self.nx = model.nx
        f_F = tip_force_dynamics(model)
        step = rk4_step(f_F)
        zs, us, hs = ca.SX.sym("zeta", model.nx), ca.SX.sym("u", model.nu), ca.SX.sym("h")
        ws, Fs = ca.SX.sym("wind", 3), ca.SX.sym("F", 3)
        z1 = step(zs, us, us, us, hs, ws, Fs)
        ix = model.index
        self._cable_l1 = self._cable + [ix["l1"]]
        self._plain = ca.Function("ekf_step", [zs, us, hs, ws, Fs], [z1])
        zc = z1[self._cable]                  # the Jacobians the covariance needs: cable and l1, F
        self._stepjac = ca.Function("ekf_step_jac", [zs, us, hs, ws, Fs],
                                    [z1, ca.jacobian(zc, zs)[:, self._cable_l1], ca.jacobian(zc, Fs)])
        tipv = ca.vertcat(model.tip(zs), model.node_velocities(zs)[:, model.n])
        self._meas = ca.Function("ekf_meas", [zs], [tipv, ca.jacobian(tipv, zs)])
        self.sigma = dict(tip=float(tip_std_m), vel=float(tip_vel_std_mps), rate=float(rate_walk_rad_s_per_sqrt_s),
                          force=float(force_walk_N_per_sqrt_s), F0=float(force_std0_N), a0=float(angle_std0_rad),
                          r0=float(rate_std0_rad_s), dl0=float(stretch_std0_m),
                          dl=float(stretch_walk_m_per_sqrt_s))
        n2 = 2 * self.n
        self._ang = list(range(n2))                      # positions in s of the angles, rates, F
        self._rat = list(range(n2, 2 * n2))
        self._F = list(range(2 * n2, 2 * n2 + 3))
        self._dl = 2 * n2 + 3
        self._clear()

    # ---------------------------------------------------------------- state
    def _clear(self):
        self._Fhat = np.zeros(3)
        self._dlhat = 0.0
        self._P = None
        self._cov = None                            # (sim time, stretched state, u, wind) P is of
        self._tip_t = None
        self._nis = []                              # (t, NIS, dim)
        self._innov = []                            # innovations [m, m/s]

    def reset(self):
        """Forget everything (ShadowCable.reset, and the covariance, the force and the statistics)."""
        super().reset()
        self._clear()

    def _P0(self):
        s = self.sigma
        d = [s["a0"]] * len(self._ang) + [s["r0"]] * len(self._rat) + [s["F0"]] * 3 + [s["dl0"]]
        return np.diag(np.square(d))

    @property
    def force_N(self) -> np.ndarray:
        """The estimated tip force [N, paper frame]."""
        return self._Fhat.copy()

    def force_std_N(self) -> np.ndarray:
        """1-sigma of the tip force estimate [N] (per axis; the prior's before the first update)."""
        P = self._P0() if self._P is None else self._P
        return np.sqrt(np.diag(P)[self._F])

    def stats(self) -> dict:
        """Innovation statistics: count, mean NIS and its dimension (the chi^2 mean when consistent),
        the fraction of NIS above the 95 % chi^2 bound, the mean and RMS innovation per component
        (tip position [m] x, y, z, then velocity [m/s] when measured)."""
        if not self._nis:
            return {"count": 0, "nis_mean": None, "nis_dim": None, "nis_above_95": None,
                    "innovation_mean": None, "innovation_rms": None}
        nis = np.array([v for _, v, _ in self._nis])
        dim = int(self._nis[-1][2])
        from scipy.stats import chi2
        lim = chi2.ppf(0.95, dim)
        I = np.array([v for v in self._innov if len(v) == dim])
        return {"count": len(nis), "nis_mean": float(nis.mean()), "nis_dim": dim,
                "nis_above_95": float(np.mean(nis > lim)),
                "innovation_mean": [float(x) for x in I.mean(axis=0)],
                "innovation_rms": [float(x) for x in np.sqrt((I ** 2).mean(axis=0))]}

    # ---------------------------------------------------------------- one update
    def update(self, t, zeta_meas, tip, throttle_at, tip_fresh=True, wind=None, tip_vel=None,
               tip_t=None) -> Observation:
        """Advance to sim time t: predict, and correct with the tip if it is a new fresh fix (module
        docstring).  ``tip_vel`` the tip velocity [m/s, paper frame] or None; ``tip_t`` the payload
        fix's own time [s] (a repeated one is not used twice; None: every fresh tip is new)."""
        wind = self.wind_default if wind is None else np.asarray(wind, float)
        zm = self._predict(t, zeta_meas, throttle_at, wind)
        if tip_fresh and (tip_t is None or tip_t != self._tip_t):
            zm = self._correct(t, zm, np.asarray(tip, float), tip_vel)
            self._tip_t = tip_t
            self._bias_hold = np.zeros(3)           # a fresh fix was seen: the model may stand in for it
        zs = self._stretched(zm)
        predict = not tip_fresh and self.can_propagate
        tip = np.asarray(self.model_tip(zs)).ravel() if predict else np.asarray(tip, float)
        bias = tip - np.asarray(self.model_tip(zm)).ravel()
        return Observation(zeta_model=zm, tip=tip, tip_bias=bias, tip_bias_slow=self._low_pass(t, bias),
                           tip_source="model" if predict else "given")

    def _stretched(self, zm):
        """zm with the estimated extension added to l1 (the filter's own view of the line)."""
        zs = np.array(zm, float)
        zs[self.index["l1"]] += self._dlhat
        return zs

    def _predict(self, t, z_meas, throttle_at, wind):
        """The state at t (its cable predicted with the estimated force and stretch, the rest as
        measured; l1 as measured): ShadowCable._step with this filter's integration."""
        if self._state is None:
            self._P = self._P0()
        return self._step(t, z_meas, throttle_at, wind, l1_offset=self._dlhat)

    def _integrate(self, t0, zs, u, dt, wind):
        """RK4 of f_F with the estimated tip force; P is propagated at the next correction, in the latest
        controls and wind, from the state it is of (recorded here at its first interval)."""
        self._cov = (t0, zs.copy(), u, wind) if self._cov is None else self._cov[:2] + (u, wind)
        if dt > 0:
            n, h = steps_for(dt, self.dt_max_s)
            for _ in range(n):
                zs = np.asarray(self._plain(zs, u, h, wind, self._Fhat)).ravel()
        return zs

    def _covariance_to(self, t):
        """P propagated from its own time to t: the steps' Jacobians from the state P is of (its controls
        and wind held), P <- Phi P Phi^T + Q (module docstring); only before a correction."""
        t0, z, u, wind = self._cov
        dt = t - t0
        if dt <= 0:
            return
        nc = len(self._cable)
        n, h = steps_for(dt, self.dt_max_s)
        Phi = np.eye(nc + 4)
        for _ in range(n):
            z1, Jc, JF = self._stepjac(z, u, h, wind, self._Fhat)
            step = np.eye(nc + 4)
            step[:nc, :nc] = np.asarray(Jc)[:, :nc]
            step[:nc, self._dl] = np.asarray(Jc)[:, nc]
            step[:nc, nc:nc + 3] = np.asarray(JF)
            Phi = step @ Phi
            z = np.asarray(z1).ravel()
        Q = np.zeros(nc + 4)
        Q[self._rat] = self.sigma["rate"] ** 2 * dt
        Q[self._F] = self.sigma["force"] ** 2 * dt
        Q[self._dl] = self.sigma["dl"] ** 2 * dt
        P = Phi @ self._P @ Phi.T + np.diag(Q)
        self._P = 0.5 * (P + P.T)

    def _correct(self, t, zm, tip, tip_vel):
        """The Kalman update with the tip (and its velocity); returns the corrected state."""
        self._covariance_to(t)
        y_model, H = self._meas(self._stretched(zm))
        y_model, H = np.asarray(y_model).ravel(), np.asarray(H)
        m = 3 if tip_vel is None else 6
        y = tip if tip_vel is None else np.concatenate([tip, np.asarray(tip_vel, float)])
        Hs = np.hstack([H[:m][:, self._cable], np.zeros((m, 3)), H[:m, [self.index["l1"]]]])
        R = np.diag([self.sigma["tip"] ** 2] * 3 + [self.sigma["vel"] ** 2] * (m - 3))
        nu = y - y_model[:m]
        S = Hs @ self._P @ Hs.T + R
        K = np.linalg.solve(S, Hs @ self._P).T
        dx = K @ nu
        IKH = np.eye(len(self._P)) - K @ Hs
        self._P = IKH @ self._P @ IKH.T + K @ R @ K.T             # Joseph form
        self._nis.append((t, float(nu @ np.linalg.solve(S, nu)), m))
        self._innov.append(nu.copy())
        nc = len(self._cable)
        zm = zm.copy()
        zm[self._cable] += dx[:nc]
        self._Fhat = self._Fhat + dx[nc:nc + 3]
        self._dlhat += float(dx[self._dl])
        self._state = (t, zm.copy())
        _, _, u, wind = self._cov
        self._cov = (t, self._stretched(zm), u, wind)
        return zm

    @property
    def stretch_m(self) -> float:
        """The estimated extension of the upper link [m]."""
        return self._dlhat
