"""Trigonometric interpolation of a periodic trajectory, numeric and as a CasADi expression of its phase.

A lap sampled at M uniformly spaced times t_j = j T / M (j = 0 … M−1; the Hermite–Simpson nodes and
midpoints of a lap of N intervals are such samples, M = 2N) is represented as

    y(φ) = a_0 + Σ_{k=1}^{K} (a_k cos 2πkφ + b_k sin 2πkφ) + s φ,     φ = t / T  (laps),  K = ⌊(M − 1)/2⌋

with the coefficients of numpy's real FFT (the unmatched Nyquist term of an even M is dropped, so y
interpolates the samples up to that term) and s the per-lap secular increment of a component that is
not periodic (a heading that gains ±2π per lap), removed before the transform.  The series is smooth and
periodic in φ, so a leg may end on the orbit at a free phase φ with exact derivatives.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


class PeriodicInterpolant:
    def __init__(self, samples, increments=None):
        """samples: M × m values at φ_j = j/M; increments: per-lap increment of each column (default 0)."""
        Y = np.asarray(samples, float)
        M, m = Y.shape
        self.s = np.zeros(m) if increments is None else np.asarray(increments, float)
        phi = np.arange(M) / M
        Yp = Y - phi[:, None] * self.s[None, :]
        c = np.fft.rfft(Yp, axis=0) / M
        self.K = (M - 1) // 2
        self.a0 = c[0].real
        self.a = 2 * c[1:self.K + 1].real            # K × m
        self.b = -2 * c[1:self.K + 1].imag
        self.m = m

    def __call__(self, phi):
        """Values at phases phi (numeric, any shape) -> (len × m)."""
        phi = np.atleast_1d(np.asarray(phi, float)).ravel()
        k = np.arange(1, self.K + 1)
        arg = 2 * np.pi * phi[:, None] * k[None, :]
        return self.a0[None, :] + np.cos(arg) @ self.a + np.sin(arg) @ self.b + phi[:, None] * self.s[None, :]

    def casadi(self, phi):
        """m-vector CasADi expression of the (symbolic) phase ``phi``."""
        k = np.arange(1, self.K + 1)
        cs = ca.vertcat(*[ca.cos(2 * np.pi * kk * phi) for kk in k])
        sn = ca.vertcat(*[ca.sin(2 * np.pi * kk * phi) for kk in k])
        return ca.DM(self.a0) + ca.mtimes(ca.DM(self.a).T, cs) + ca.mtimes(ca.DM(self.b).T, sn) + ca.DM(self.s) * phi
