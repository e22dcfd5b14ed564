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
With ``tension_std_N`` (``[companion] cable_ekf_tension_std_N`` > 0) the winch tension [N]
(WINCH_STATUS, once per sample: with a new fix, or alone while the payload position is stale) joins
it, against the model's upper-link tension with the force F (``tip_force_tensions``: Newton on the
sub-chain below the link, in the controls and wind of the prediction), linearised by CasADi in the
cable states, l1 (the stretch) and F: the part of F along a rigid link, which only changes its tension,
is then observed.  The innovation nu, its covariance S and the normalised innovation squared NIS =
nu^T S^-1 nu (chi^2 of the measurement's dimension when the filter is consistent) are accumulated in
``stats()``, the tension's nu^2 / S apart.

Output (:class:`~companion.observer.Observation`): ``zeta_model`` the filtered state (the aircraft as
measured); ``tip`` the given tip, or while the payload position is lost the model's tip of the state
propagated with F held (``tip_source`` "model"); ``tip_bias`` = tip - model tip(zeta_model), the
residual the plans aim with (l1 as measured: it holds the stretch), and ``tip_bias_slow`` that
low-passed (``bias_tau_s``); ``tip_force_N`` F.  The planner flies the model without F unless
``[companion] plan_tip_force`` (planner/ocp.py ``tip_force``); adding to the aim what F does to the
model's tip some seconds ahead, and planning with F, were tried and flew worse (docs/flight.md, "The
cable filter").
"""
from __future__ import annotations


import casadi as ca
import numpy as np

from .model.simulate import rk4_step, steps_for
from .model.tip_force import tip_force_dynamics
from .observer import Observation, ShadowCable

__all__ = ["CableEKF", "tip_force_dynamics", "tip_force_tensions"]


def tip_force_tensions(model, f_F=None) -> ca.Function:
    """``T_F(zeta, u, wind, F) -> T``: the n link tensions [N, aircraft end first] of the model with the
    force F [N, paper frame] on the tip (f_F's motion); F = 0 is the model's ``tensions_w``.

    The model's tension of link j is Newton on the sub-chain below it (companion/model/__init__.py
    ``_tensions``): T_j = (sum_{i>j} m_i a_i - F_i) . e_j, e_j the link's unit vector up the cable.  F
    adds -F . e_j, and changes the node accelerations a_i = (d v_i / d zeta) zeta_dot by
    (d v_i / d zeta)(f_F - f_w) (the node velocities of eqs 4-6 are functions of zeta alone)."""
    f_F = tip_force_dynamics(model) if f_F is None else f_F
    z = ca.SX.sym("zeta", model.nx)
    u = ca.SX.sym("u", model.nu)
    w = ca.SX.sym("wind", 3)
    F = ca.SX.sym("F", 3)
    dzd = f_F(z, u, w, F) - model.f_w(z, u, w)
    v = model.node_velocities(z)
    r = model.nodes(z)
    m = model.node_masses(z)
    dma = [m[i] * ca.mtimes(ca.jacobian(v[:, i], z), dzd) for i in range(model.n + 1)]
    T0 = model.tensions_w(z, u, w)
    out = []
    for j in range(model.n):
        e = r[:, j] - r[:, j + 1]
        e = e / ca.norm_2(e)
        out.append(T0[j] + ca.dot(sum(dma[j + 1:], ca.SX.zeros(3)) - F, e))
    return ca.Function("T_F", [z, u, w, F], [ca.vertcat(*out)], ["zeta", "u", "wind", "F"], ["T"], {"cse": True})


class CableEKF(ShadowCable):
    """Extended Kalman filter of the model cable and a tip force (module docstring).  Called from one
    thread; it evaluates its own Functions.  Innovation statistics: :meth:`stats`."""

    def __init__(self, model, equilibrium=None, bias_tau_s=3.0, dt_max_s=0.05, trim=None, tip_std_m=0.5,
                 tip_vel_std_mps=0.2, rate_walk_rad_s_per_sqrt_s=0.003, force_walk_N_per_sqrt_s=20.0,
                 force_std0_N=300.0, angle_std0_rad=0.05, rate_std0_rad_s=0.02, stretch_std0_m=3.0,
                 stretch_walk_m_per_sqrt_s=0.05, tension_std_N=None):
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
        T1 = tip_force_tensions(model, f_F)(zs, us, ws, Fs)[0]          # the upper link's, at the aircraft
        self._meas_T = ca.Function("ekf_meas_T", [zs, us, ws, Fs], [T1, ca.jacobian(T1, zs), ca.jacobian(T1, Fs)])
        self.tension_std_N = None if not tension_std_N else float(tension_std_N)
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
        self._innov = []                            # innovations [m, m/s] (tension's apart)
        self._tension_t = None                      # the winch tension's time last used [s]
        self._nis_T = []                            # (t, tension innovation [N], its variance S [N^2])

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
        """Innovation statistics: count, mean NIS and its dimension (the chi^2 mean when consistent;
        the dimension of most corrections, the payload fix's 3 or 6, plus 1 with the tension), the
        fraction of NIS above the 95 % chi^2 bound, the mean and RMS innovation per component (tip
        position [m] x, y, z, then velocity [m/s] when measured); with the tension, ``tension``: its own
        count, mean normalised innovation squared nu^2 / S (1 when consistent), fraction above the 95 %
        chi^2(1) bound, mean and RMS innovation [N] and the filter's tension 1-sigma R [N]."""
        from scipy.stats import chi2
        out = {"count": 0, "nis_mean": None, "nis_dim": None, "nis_above_95": None,
               "innovation_mean": None, "innovation_rms": None}
        if self._nis:
            dims = [d for _, _, d in self._nis]
            dim = max(set(dims), key=dims.count)
            nis = np.array([v for _, v, d in self._nis if d == dim])
            I = np.array([v for v, d in zip(self._innov, dims) if d == dim and len(v)])
            out.update(count=len(self._nis), nis_mean=float(nis.mean()), nis_dim=int(dim),
                       nis_above_95=float(np.mean(nis > chi2.ppf(0.95, dim))))
            if len(I):
                out.update(innovation_mean=[float(x) for x in I.mean(axis=0)],
                           innovation_rms=[float(x) for x in np.sqrt((I ** 2).mean(axis=0))])
        if self.tension_std_N is not None:
            T = np.array([(nu, S) for _, nu, S in self._nis_T]).reshape(-1, 2)
            q = T[:, 0] ** 2 / T[:, 1] if len(T) else np.zeros(0)
            out["tension"] = {"count": len(T), "std_N": self.tension_std_N,
                              "nis_mean": float(q.mean()) if len(q) else None,
                              "nis_above_95": float(np.mean(q > chi2.ppf(0.95, 1))) if len(q) else None,
                              "innovation_mean_N": float(T[:, 0].mean()) if len(T) else None,
                              "innovation_rms_N": float(np.sqrt((T[:, 0] ** 2).mean())) if len(T) else None}
        return out

    # ---------------------------------------------------------------- one update
    def update(self, t, zeta_meas, tip, throttle_at, tip_fresh=True, wind=None, tip_vel=None,
               tip_t=None, tension_N=None, tension_t=None) -> Observation:
        """Advance to sim time t: predict, and correct with the tip if it is a new fresh fix (module
        docstring).  ``tip_vel`` the tip velocity [m/s, paper frame] or None; ``tip_t`` the payload
        fix's own time [s] (a repeated one is not used twice; None: every fresh tip is new);
        ``tension_N`` the winch's tension [N] (WINCH_STATUS) measured at ``tension_t`` [s] (used once:
        with a new fix, or alone while the payload position is stale; only with ``tension_std_N``)."""
        wind = self.wind_default if wind is None else np.asarray(wind, float)
        zm = self._predict(t, zeta_meas, throttle_at, wind)
        new_fix = tip_fresh and (tip_t is None or tip_t != self._tip_t)
        new_T = (self.tension_std_N is not None and tension_N is not None and (new_fix or not tip_fresh)
                 and (tension_t is None or tension_t != self._tension_t))
        if new_fix or new_T:
            zm = self._correct(t, zm, np.asarray(tip, float) if new_fix else None, tip_vel if new_fix else None,
                               float(tension_N) if new_T else None)
        if new_fix:
            self._tip_t = tip_t
            self._bias_hold = np.zeros(3)           # a fresh fix was seen: the model may stand in for it
        if new_T:
            self._tension_t = tension_t
        zs = self._stretched(zm)
        predict = not tip_fresh and self.can_propagate
        tip = np.asarray(self.model_tip(zs)).ravel() if predict else np.asarray(tip, float)
        bias = tip - np.asarray(self.model_tip(zm)).ravel()
        return Observation(zeta_model=zm, tip=tip, tip_bias=bias, tip_bias_slow=self._low_pass(t, bias),
                           tip_source="model" if predict else "given", tip_force_N=self._Fhat.copy())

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

    def _measurement(self, zs, tip, tip_vel, tension):
        """(y, y_model, H over the filter state, R) of the measurements given (None: not measured): the
        tip [m], its velocity [m/s], the upper link's tension [N] (module docstring)."""
        nc, ix = len(self._cable), self.index
        y, ym, H, R = [], [], [], []
        if tip is not None:
            y_model, Hm = self._meas(zs)
            y_model, Hm = np.asarray(y_model).ravel(), np.asarray(Hm)
            m = 3 if tip_vel is None else 6
            y += [tip] if tip_vel is None else [tip, np.asarray(tip_vel, float)]
            ym.append(y_model[:m])
            H.append(np.hstack([Hm[:m][:, self._cable], np.zeros((m, 3)), Hm[:m, [ix["l1"]]]]))
            R += [self.sigma["tip"] ** 2] * 3 + [self.sigma["vel"] ** 2] * (m - 3)
        if tension is not None:
            _, _, u, wind = self._cov
            T, Jz, JF = (np.asarray(v) for v in self._meas_T(zs, u, wind, self._Fhat))
            y.append([tension])
            ym.append(T.ravel())
            H.append(np.hstack([Jz[:, self._cable], JF, Jz[:, [ix["l1"]]]]).reshape(1, nc + 4))
            R.append(self.tension_std_N ** 2)
        return np.concatenate(y), np.concatenate(ym), np.vstack(H), np.diag(R)

    def _correct(self, t, zm, tip, tip_vel, tension=None):
        """The Kalman update with the tip (and its velocity) and/or the tension; returns the corrected
        state."""
        self._covariance_to(t)
        y, y_model, Hs, R = self._measurement(self._stretched(zm), tip, tip_vel, tension)
        nu = y - y_model
        S = Hs @ self._P @ Hs.T + R
        K = np.linalg.solve(S, Hs @ self._P).T
        dx = K @ nu
        IKH = np.eye(len(self._P)) - K @ Hs
        self._P = IKH @ self._P @ IKH.T + K @ R @ K.T             # Joseph form
        self._nis.append((t, float(nu @ np.linalg.solve(S, nu)), len(nu)))
        self._innov.append(nu[:len(nu) - (tension is not None)].copy())
        if tension is not None:
            self._nis_T.append((t, float(nu[-1]), float(S[-1, -1])))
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
