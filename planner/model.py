"""The vessel's planar 3-DOF dynamics (paper eqs 1-2): forces, accelerations, their Jacobian, and the
quadratic drag's expectations over a Gaussian velocity (statistical linearisation). Pure.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf as scipy_erf

if TYPE_CHECKING:
    from planner.vessel import ModelParams

FloatArray = NDArray[np.float64]

class VesselModel:
    """Planar 3-DOF dynamics a(nu) nu + b tau (vectorised over leading axes) and its Jacobian."""

    def __init__(self, p: ModelParams) -> None:
        self.p = p
        self.m = np.array([p.m_u_kg, p.m_v_kg, p.m_r_kgm2])
        self.Minv = np.diag(1.0 / self.m)
        self.D_l = np.array([[p.x_u, 0.0, 0.0], [0.0, p.y_v, p.y_r], [0.0, p.n_v, p.n_r]])
        self.D_q = np.array([p.x_uu, p.y_vv, p.n_rr])
        self.B_t = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, -p.thruster_arm_m]])
        self.b: FloatArray = self.Minv @ self.B_t

    def forces(self, nu: FloatArray) -> FloatArray:
        """C(nu) nu + D_l nu + |nu| o D_q nu (N, N, N m), vectorised: nu is (..., 3)."""
        u, v, r = nu[..., 0], nu[..., 1], nu[..., 2]
        m11, m22 = self.m[0], self.m[1]
        cor = np.stack([-m22 * v * r, m11 * u * r, (m22 - m11) * u * v], axis=-1)
        return np.asarray(cor + nu @ self.D_l.T + np.abs(nu) * nu * self.D_q, dtype=float)

    def forces_expected(self, nu_mean: FloatArray, nu_sd: FloatArray) -> FloatArray:
        """E[C(nu) nu + D(nu) nu] for nu ~ N(nu_mean, diag(nu_sd^2)) (Coriolis at the mean, exact drag)."""
        u, v, r = (float(x) for x in nu_mean)
        m11, m22 = self.m[0], self.m[1]
        cor = np.array([-m22 * v * r, m11 * u * r, (m22 - m11) * u * v])
        return np.asarray(cor + self.D_l @ nu_mean + self.D_q * expected_abs_square(nu_mean, nu_sd), dtype=float)

    def jac_nu_expected(self, nu_mean: FloatArray, nu_sd: FloatArray) -> FloatArray:
        """Statistically linearised A_nu: the quadratic drag slope 2|nu| replaced by E[2|nu|]."""
        u, v, r = (float(x) for x in nu_mean)
        m11, m22 = self.m[0], self.m[1]
        dcor = np.array([
            [0.0, -m22 * r, -m22 * v],
            [m11 * r, 0.0, m11 * u],
            [(m22 - m11) * v, (m22 - m11) * u, 0.0],
        ])
        dq = np.diag(self.D_q * expected_abs_slope(nu_mean, nu_sd))
        return np.asarray(-(dcor + self.D_l + dq) / self.m[:, None], dtype=float)

    def expected_point(self, u: float, v: float, r: float, su: float, sv: float,
                       sr: float) -> tuple[tuple[float, float, float], tuple[tuple[float, float, float], ...]]:
        """forces_expected and jac_nu_expected at one nu ~ N([u, v, r], diag([su, sv, sr]^2)) in scalar
        arithmetic (the per-cell path of TrimDesign.piece, where numpy on 3-vectors costs more than the
        arithmetic): (F, rows of A_nu).  The same operations in the same order as the vectorised pair, up to
        the rounding of math.erf and math.exp against scipy's and numpy's and of numpy's dot product D_l nu."""
        p = self.p
        m11, m22, m33 = p.m_u_kg, p.m_v_kg, p.m_r_kgm2
        (eu, ev, er), (du, dv, dr) = expected_abs_moments((u, v, r), (su, sv, sr))
        dm = m22 - m11
        forces = (-m22 * v * r + p.x_u * u + p.x_uu * eu,
                  m11 * u * r + (p.y_v * v + p.y_r * r) + p.y_vv * ev,
                  dm * u * v + (p.n_v * v + p.n_r * r) + p.n_rr * er)
        jac = ((-(p.x_u + p.x_uu * du) / m11, -(-m22 * r) / m11, -(-m22 * v) / m11),
               (-(m11 * r) / m22, -(p.y_v + p.y_vv * dv) / m22, -(m11 * u + p.y_r) / m22),
               (-(dm * v) / m33, -(dm * u + p.n_v) / m33, -(p.n_r + p.n_rr * dr) / m33))
        return forces, jac

    def accel(self, nu: FloatArray, tau: FloatArray) -> FloatArray:
        """nu_dot without noise: a(nu) nu + b tau (m/s^2, rad/s^2); nu (..., 3), tau (..., 2)."""
        return np.asarray((tau @ self.B_t.T - self.forces(nu)) / self.m, dtype=float)

    def jac_nu(self, nu: FloatArray) -> FloatArray:
        """A_nu = d(a(nu) nu)/d nu at one nu (3x3)."""
        return self.jac_nu_expected(np.asarray(nu, dtype=float), np.zeros(3))


def expected_abs_square(mu: FloatArray, sd: FloatArray) -> FloatArray:
    """E[X |X|] for X ~ N(mu, sd^2), elementwise: (mu^2 + s^2)(1 - 2 Phi(-mu/s)) + 2 mu s phi(mu/s)."""
    mu = np.asarray(mu, dtype=float)
    sd = np.asarray(sd, dtype=float)
    out = np.abs(mu) * mu
    pos = sd > 1e-12
    if np.any(pos):
        m, s = mu[pos], sd[pos]
        z = m / s
        phi = np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)
        erf_term = _erf(z / np.sqrt(2.0))  # 1 - 2 Phi(-z)
        out = out.copy()
        out[pos] = (m * m + s * s) * erf_term + 2.0 * m * s * phi
    return out


def expected_abs_slope(mu: FloatArray, sd: FloatArray) -> FloatArray:
    """E[2 |X|] = d/dmu E[X |X|] for X ~ N(mu, sd^2): 2 (mu (1 - 2 Phi(-mu/s)) + 2 s phi(mu/s))."""
    mu = np.asarray(mu, dtype=float)
    sd = np.asarray(sd, dtype=float)
    out = 2.0 * np.abs(mu)
    pos = sd > 1e-12
    if np.any(pos):
        m, s = mu[pos], sd[pos]
        z = m / s
        phi = np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)
        out = out.copy()
        out[pos] = 2.0 * (m * _erf(z / np.sqrt(2.0)) + 2.0 * s * phi)
    return out


_SQRT_2PI = math.sqrt(2.0 * math.pi)
_SQRT_2 = math.sqrt(2.0)


def expected_abs_moments(mu: tuple[float, ...], sd: tuple[float, ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(E[X |X|], E[2 |X|]) per component for X ~ N(mu, sd^2): expected_abs_square and expected_abs_slope
    in scalar arithmetic (math.erf, math.exp), the two sharing z, phi and the erf term."""
    sq: list[float] = []
    sl: list[float] = []
    for m, s in zip(mu, sd, strict=True):
        if s > 1e-12:
            z = m / s
            phi = math.exp(-0.5 * z * z) / _SQRT_2PI
            erf_term = math.erf(z / _SQRT_2)
            sq.append((m * m + s * s) * erf_term + 2.0 * m * s * phi)
            sl.append(2.0 * (m * erf_term + 2.0 * s * phi))
        else:
            sq.append(abs(m) * m)
            sl.append(2.0 * abs(m))
    return tuple(sq), tuple(sl)


def _erf(x: FloatArray) -> FloatArray:
    return np.asarray(scipy_erf(x), dtype=float)
