"""Wind truth of the sim: a constant mean wind plus an optional seeded turbulence field, in NED.

State / frames
    mean_ned (3,)  mean air velocity [m/s], NED (x North, y East, z Down).  The params give it in the
                   paper frame (z up); it is converted once here.
    t_s            time of the wind's own clock [s] (advanced by :meth:`update`; used by :meth:`gust`).

Turbulence (sim only) is a *frozen* random field carried along with the mean wind (Taylor's hypothesis)
built from M random Fourier modes (a "random-phase synthetic turbulence" field):

    u'(x, t) = sum_k a_k d_k cos(kappa_k . (x - X_adv(t)) + phi_k),      X_adv(t) = integral of mean dt

with wavenumber magnitudes |kappa_k| spread logarithmically over [0.05, 30] / L, isotropic random directions,
amplitude directions d_k perpendicular to kappa_k (so the field is divergence free) and amplitudes weighted
by the von Karman energy spectrum E(kappa) ~ (kappa L)^4 / (1 + (kappa L)^2)^(17/6), normalised so the
standard deviation of every component is sigma = turbulence_intensity * |mean| (0.5 m/s when the intensity is
> 0 and there is no mean wind).  L = turbulence_length_m.  A vehicle flying through it at airspeed V sees
gusts with correlation time ~ L / V, and points along a 600 m cable see partly correlated gusts.  The field
is a pure function of (t, x): deterministic for a seed and independent of the caller's step size.
"""
from __future__ import annotations

import numpy as np

from towcable.frames import paper_to_ned

__all__ = ["Wind"]

_N_MODES = 48
_SIGMA_CALM = 0.5   # [m/s] turbulence level used when intensity > 0 but the mean wind is zero


class Wind:
    """Air velocity field [m/s, NED]: constant mean + optional frozen turbulence + optional gusts."""

    def __init__(self, wind_params, n_modes: int = _N_MODES):
        self.params = wind_params
        self.intensity = float(wind_params.turbulence_intensity)
        self.length_m = float(wind_params.turbulence_length_m)
        self.seed = int(wind_params.seed)
        self.t_s = 0.0
        self._gusts: list[tuple[float, float, np.ndarray]] = []   # (start_s, end_s, extra_ned)
        self._adv_t0 = 0.0
        self._adv_x0 = np.zeros(3)
        self.mean_ned = paper_to_ned(np.asarray(wind_params.velocity_mps, float))
        self._build_modes(n_modes)

    # ---------------------------------------------------------------------------------- turbulence
    def _build_modes(self, n):
        rng = np.random.default_rng(self.seed)
        L = self.length_m
        kL = np.geomspace(0.05, 30.0, n)                       # kappa * L, log spaced
        dlog = np.log(kL[1] / kL[0])
        spec = kL ** 4 / (1.0 + kL ** 2) ** (17.0 / 6.0)       # von Karman energy spectrum shape
        w = spec * kL * dlog                                   # E(kappa) dkappa on a log grid
        w = w / w.sum()
        dirs = rng.normal(size=(n, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        self._kappa = dirs * (kL / L)[:, None]                 # (n, 3) wavenumber vectors [rad/m]
        a = rng.normal(size=(n, 3))
        a -= np.sum(a * dirs, axis=1, keepdims=True) * dirs   # perpendicular to kappa: divergence free
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        # a cos with random phase has mean square 1/2; a random direction perpendicular to kappa puts on
        # average 1/3 of its square in each component -> variance per component = sum(amp^2) / 3.
        amp = np.sqrt(2.0 * 3.0 * w)
        self._amp_dir = a * amp[:, None]                       # (n, 3), unit-sigma amplitude vectors
        self._phase = rng.uniform(0.0, 2.0 * np.pi, n)

    @property
    def sigma_mps(self) -> float:
        """Turbulence standard deviation per component [m/s]."""
        if self.intensity <= 0.0:
            return 0.0
        speed = float(np.linalg.norm(self.mean_ned))
        return self.intensity * speed if speed > 0.0 else _SIGMA_CALM

    @property
    def steady(self) -> bool:
        """True when the air velocity is the mean wind everywhere (no turbulence, no gust)."""
        return self.sigma_mps == 0.0 and not self._gusts

    def _advection(self, t_s):
        return self._adv_x0 + self.mean_ned * (t_s - self._adv_t0)

    # ---------------------------------------------------------------------------------- interface
    def velocity_ned(self, t_s, pos_ned):
        """Air velocity [m/s, NED] at time ``t_s`` [s] and positions ``pos_ned`` (k, 3) [m] -> (k, 3)."""
        pos = np.asarray(pos_ned, float)
        out = np.broadcast_to(self.mean_ned, pos.shape).copy()
        sigma = self.sigma_mps
        if sigma > 0.0:
            arg = (pos - self._advection(t_s)) @ self._kappa.T + self._phase    # (k, n)
            out += sigma * (np.cos(arg) @ self._amp_dir)
        if self._gusts:
            for t0, t1, extra in self._gusts:
                if t0 <= t_s < t1:
                    out += extra
        return out

    def update(self, dt):
        """Advance the wind's clock by ``dt`` [s] and forget gusts that have ended."""
        self.t_s += float(dt)
        if self._gusts:
            self._gusts = [g for g in self._gusts if g[1] > self.t_s]

    def set_mean_ned(self, vec, t_s=None):
        """Change the mean wind [m/s, NED] from time ``t_s`` (default: the wind's clock) on; the turbulence
        field continues without a jump in its advection."""
        t = self.t_s if t_s is None else float(t_s)
        self._adv_x0 = self._advection(t)
        self._adv_t0 = t
        self.mean_ned = np.asarray(vec, float).reshape(3).copy()

    def gust(self, extra_ned, duration_s, t_s=None):
        """Add a uniform ``extra_ned`` [m/s] to the air velocity for ``duration_s`` [s] from ``t_s`` (default:
        the wind's clock)."""
        t = self.t_s if t_s is None else float(t_s)
        self._gusts.append((t, t + float(duration_s), np.asarray(extra_ned, float).reshape(3).copy()))
