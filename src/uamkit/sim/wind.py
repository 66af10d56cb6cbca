"""Wind turbulence: the Dryden model of MIL-F-8785C (MIL-HDBK-1797), low-altitude form.

Gust velocities along the mean wind (u), across it (v) and vertically (w) are white noise shaped
by the specification's filters, whose power spectral densities (one-sided, per rad/s) are::

    Phi_u(w) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u w / V)^2)
    Phi_v(w) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v w / V)^2) / (1 + (L_v w / V)^2)^2   (w alike)

for an air-relative speed V. Each channel is discretized exactly (its continuous state-space
form through the matrix exponential, the noise covariance by Van Loan's method), so the samples
have the continuous process's variance and autocorrelation at any time step. Low-altitude
scales and intensities (h in feet in the specification; SI here): L_w = h,
L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W20,
sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, with the wind speed at 20 ft W20 of 15
knots (light), 30 (moderate) or 45 (severe).

The simulator's ``[sim.wind]`` table drives it (``uamkit.sim.environment``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.linalg import expm, solve_discrete_lyapunov

from uamkit.errors import ParameterError

FT = 0.3048  # m
KNOT = 0.514444  # m/s
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}


@dataclass(frozen=True)
class DrydenParams:
    """Intensities (m/s) and scale lengths (m) of the three channels."""

    sigma: tuple[float, float, float]
    length: tuple[float, float, float]

    @classmethod
    def low_altitude(
        cls, altitude_m: float, intensity: str = "light", w20_m_s: float | None = None
    ) -> DrydenParams:
        """MIL-F-8785C's low-altitude model at ``altitude_m`` (at least 1 m) for a named
        intensity, or for the wind speed at 20 ft ``w20_m_s`` when given."""
        if w20_m_s is None and intensity not in W20_KNOTS:
            raise ParameterError("intensity", intensity, f"one of {', '.join(W20_KNOTS)}")
        if w20_m_s is not None and not (0 < w20_m_s < 100):
            raise ParameterError("w20_m_s", w20_m_s, "a wind speed in (0, 100) m/s")
        if not 1.0 <= altitude_m <= 300.0:
            raise ParameterError("altitude_m", altitude_m, "1 to 300 m (the low-altitude model)")
        h = altitude_m / FT
        k = 0.177 + 0.000823 * h
        sigma_w = 0.1 * (w20_m_s if w20_m_s is not None else W20_KNOTS[intensity] * KNOT)
        sigma_uv = sigma_w / k**0.4
        L_uv = h / k**1.2 * FT
        return cls((sigma_uv, sigma_uv, sigma_w), (L_uv, L_uv, altitude_m))


def psd(params: DrydenParams, airspeed: float, omega: np.ndarray) -> np.ndarray:
    """The specification's one-sided spectra (3, len(omega)) of u, v, w at ``omega`` (rad/s)."""
    out = []
    for k, (s, L) in enumerate(zip(params.sigma, params.length, strict=True)):
        x = (L * np.asarray(omega, dtype=float) / airspeed) ** 2
        if k == 0:
            out.append(s * s * (2 * L / (math.pi * airspeed)) / (1 + x))
        else:
            out.append(s * s * (L / (math.pi * airspeed)) * (1 + 3 * x) / (1 + x) ** 2)
    return np.array(out)


def _channel(sigma: float, L: float, V: float, dt: float, longitudinal: bool):
    """(Phi, chol(Q), C) of one channel's exact discretization."""
    T = L / V
    if longitudinal:  # sigma sqrt(2L / (pi V)) / (1 + T s)
        A = np.array([[-1.0 / T]])
        B = np.array([[1.0 / T]])
        C = np.array([[sigma * math.sqrt(2 * L / (math.pi * V))]])
    else:  # sigma sqrt(L / (pi V)) (1 + sqrt3 T s) / (1 + T s)^2
        A = np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 / T]])
        B = np.array([[0.0], [1.0 / T**2]])
        g = sigma * math.sqrt(L / (math.pi * V))
        C = np.array([[g, g * math.sqrt(3.0) * T]])
    n = A.shape[0]
    # white noise of two-sided PSD pi makes |H|^2 the one-sided spectrum above (variance sigma^2)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = math.pi * (B @ B.T)
    M[n:, n:] = A.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    Q = Phi @ E[:n, n:]
    Q = 0.5 * (Q + Q.T) + 1e-18 * np.eye(n)
    return np.ascontiguousarray(Phi), np.ascontiguousarray(np.linalg.cholesky(Q)), C


class DrydenTurbulence:
    """Gust velocities (u, v, w in m/s, along, across and up the mean wind) sampled every
    ``dt`` for a constant air-relative speed, from a seeded generator."""

    def __init__(self, params: DrydenParams, airspeed: float, dt: float, rng: np.random.Generator):
        if airspeed <= 0 or dt <= 0:
            raise ParameterError("airspeed / dt", (airspeed, dt), "positive numbers")
        self.rng = rng
        self.channels = [
            _channel(s, L, airspeed, dt, k == 0)
            for k, (s, L) in enumerate(zip(params.sigma, params.length, strict=True))
        ]
        # start each channel in its stationary distribution (no warm-up transient)
        self.state = [self._stationary(Phi, Lq) for Phi, Lq, _ in self.channels]

    def _stationary(self, Phi: np.ndarray, Lq: np.ndarray) -> np.ndarray:
        P = solve_discrete_lyapunov(Phi, Lq @ Lq.T)
        return np.linalg.cholesky(
            0.5 * (P + P.T) + 1e-18 * np.eye(len(P))
        ) @ self.rng.standard_normal(len(P))

    def sample(self, n: int) -> np.ndarray:
        """The next ``n`` gust velocities, (n, 3)."""
        out = np.empty((n, 3))
        for c, (Phi, Lq, C) in enumerate(self.channels):
            w = self.rng.standard_normal((n, len(self.state[c])))
            out[:, c] = _propagate(Phi, Lq, np.ascontiguousarray(C[0]), self.state[c], w)
        return out


@numba.njit("f8[::1](f8[:, ::1], f8[:, ::1], f8[::1], f8[::1], f8[:, ::1])", cache=True)
def _propagate(Phi, Lq, C, x, w):
    """y_k = C x_k for x_k = Phi x_(k-1) + Lq w_k (``x`` advanced in place)."""
    n, m = w.shape[0], x.shape[0]
    out = np.empty(n)
    nxt = np.empty(m)
    for k in range(n):
        for i in range(m):
            s = 0.0
            for j in range(m):
                s += Phi[i, j] * x[j] + Lq[i, j] * w[k, j]
            nxt[i] = s
        y = 0.0
        for i in range(m):
            x[i] = nxt[i]
            y += C[i] * x[i]
        out[k] = y
    return out
