"""The state estimator's models and tuning: process model (f, F, discrete Phi and Q), measurement models, [estimator].

Pure: no I/O, no filter state; `autopilot.estimator.StateEstimator` holds the filter and its gating.

Process model (planner/vessel.py, paper eqs 1-2): X = [x, y, psi, u, v, r] (x north, y east, psi clockwise),
    eta_dot = J(psi) nu,   nu_dot = a(nu) nu + b tau + w,   w ~ white, spectral density W
with tau = (F_x, F_y) the body force actually commanded.  Over one step h: the mean by the midpoint
rule (as the simulator's plant), the covariance by
    P <- Phi P Phi' + Q,   Phi = I + F h + (F h)^2 / 2,
    Q = Qc h + (F Qc + Qc F') h^2/2 + F Qc F' h^3/3,   Qc = diag(0, 0, 0, q_scale * W)
(the Taylor expansion of Van Loan's integral; F = df/dX at the prior mean).  `q_scale` inflates the
model's noise for what the model does not know (waves, thruster lag, current).

Measurement models: every sensor is linear in the state, z = H X + v (`H_GNSS`, `H_HEADING`,
`H_YAW_RATE`, `H_NAV`), with the heading component of the residual wrapped to [-pi, pi)
(`wrap_residual_at`); `default_sd` and `covariance_or_none` turn a message's own uncertainty into R.
A GNSS fix measured `d` before the filter's time is compared with the state run back over d
(`VesselDynamics.back`: the mean step with -h, H_GNSS times the product of the backward Phi), see
`autopilot.estimator` (delay compensation).

Tuning: `ESTIMATOR_FIELDS` declares the [estimator] keys (unit, range, default, doc) and
`estimator_config_from_dict` validates a table into an `EstimatorConfig` (no filter needed to check a config).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.geometry import wrap_pi
from planner.model import VesselModel
from planner.schema import Field, parse_table
from planner.vessel import VesselConfig

FloatArray = NDArray[np.float64]



def wrap_residual_at(index: int | None) -> Any:  # noqa: ANN401 - a filterpy residual callable
    """The residual z - H X with component `index` wrapped to [-pi, pi) (None: no angle), as filterpy calls it."""

    def residual(z: FloatArray, hx: FloatArray) -> FloatArray:
        y: FloatArray = np.asarray(z, dtype=float) - hx
        if index is not None:
            y[index] = wrap_pi(float(y[index]))
        return y

    return residual


H_GNSS = np.eye(6)[0:2]
H_HEADING = np.eye(6)[2:3]
H_YAW_RATE = np.eye(6)[5:6]
H_NAV = np.eye(6)


class VesselDynamics:
    """f(X, tau), its Jacobian and the discrete (Phi, Q) of one step: the process model of the filter."""

    def __init__(self, cfg: VesselConfig, q_scale: float = 1.0) -> None:
        self.model = VesselModel(cfg.model)
        m = self.model
        self._m = m.m.copy()
        self._m11, self._m22 = float(m.m[0]), float(m.m[1])
        self._Dl = m.D_l.copy()
        self._Dq = m.D_q.copy()
        self._b = m.b.copy()  # (3, 2): M^-1 B_t
        self.Qc = np.zeros((6, 6))
        self.Qc[3:, 3:] = q_scale * cfg.noise.W()

    def accel(self, nu: FloatArray, tau: FloatArray) -> FloatArray:
        """nu_dot = a(nu) nu + b tau, the planner's model (m/s^2, rad/s^2)."""
        u, v, r = nu
        cor = np.array([-self._m22 * v * r, self._m11 * u * r, (self._m22 - self._m11) * u * v])
        forces = cor + self._Dl @ nu + np.abs(nu) * nu * self._Dq
        return np.asarray(self._b @ tau - forces / self._m, dtype=float)

    def step_mean(self, X: FloatArray, tau: FloatArray, h: float) -> FloatArray:
        """The midpoint rule over h (the simulator's integrator): returns X(t + h) without noise."""
        psi, nu = X[2], X[3:]
        nu_mid = nu + 0.5 * h * self.accel(nu, tau)
        psi_mid = psi + 0.5 * h * nu[2]
        c, s = math.cos(psi_mid), math.sin(psi_mid)
        out = np.empty(6)
        out[0] = X[0] + h * (c * nu_mid[0] - s * nu_mid[1])
        out[1] = X[1] + h * (s * nu_mid[0] + c * nu_mid[1])
        out[2] = psi + h * nu_mid[2]
        out[3:] = nu + h * self.accel(nu_mid, tau)
        return out

    def back(self, X: FloatArray, tau: FloatArray, dt: float, max_step: float) -> tuple[FloatArray, FloatArray]:
        """The state dt (s, >= 0) before X by the model run backwards (mean step with -h, sub-steps of at most
        `max_step`) and its Jacobian d X(t - dt) / d X(t) (the product of the backward Phi)."""
        n = max(1, math.ceil(dt / max_step - 1e-9))
        h = dt / n
        J = np.eye(6)
        for _ in range(n):
            Phi, _q = self.discrete(X, -h)
            X = self.step_mean(X, tau, -h)
            J = Phi @ J
        return X, J

    def jacobian(self, X: FloatArray) -> FloatArray:
        """F = df/dX (6x6) at X."""
        psi = X[2]
        u, v, r = X[3:]
        c, s = math.cos(psi), math.sin(psi)
        m11, m22 = self._m11, self._m22
        F = np.zeros((6, 6))
        F[0, 2] = -s * u - c * v
        F[1, 2] = c * u - s * v
        F[0, 3], F[0, 4] = c, -s
        F[1, 3], F[1, 4] = s, c
        F[2, 5] = 1.0
        dcor = np.array([[0.0, -m22 * r, -m22 * v],
                         [m11 * r, 0.0, m11 * u],
                         [(m22 - m11) * v, (m22 - m11) * u, 0.0]])
        F[3:, 3:] = -(dcor + self._Dl + np.diag(2.0 * self._Dq * np.abs(X[3:]))) / self._m[:, None]
        return F

    def discrete(self, X: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """(Phi, Q) of a step h at X (see the module docstring: Phi, Q)."""
        F = self.jacobian(X)
        Fh = F * h
        Phi = np.eye(6) + Fh + 0.5 * (Fh @ Fh)
        FQ = F @ self.Qc
        Q = self.Qc * h + (FQ + FQ.T) * (0.5 * h * h) + (FQ @ F.T) * (h ** 3 / 3.0)
        return Phi, Q


ESTIMATOR_FIELDS = (
    Field("q_scale", "-", "multiplier of the vessel's [noise] densities in the filter (unmodelled waves, lag, current)",
          lo=0.1, hi=1000.0, default=1.0),
    Field("gnss_sd_m", "m", "GNSS position sd per axis when a fix carries none", lo=0.001, hi=100.0, default=0.05),
    Field("heading_sd_deg", "deg", "heading sd when a reading carries none", lo=0.01, hi=90.0, default=2.0),
    Field("yaw_rate_sd_deg_s", "deg/s", "yaw-rate sd when a reading carries none", lo=0.001, hi=90.0, default=0.5),
    Field("nav_position_sd_m", "m", "ODOMETRY position sd when it carries no covariance", lo=0.001, hi=100.0,
          default=0.05),
    Field("nav_heading_sd_deg", "deg", "ODOMETRY heading sd when it carries no covariance", lo=0.01, hi=90.0,
          default=2.0),
    Field("nav_speed_sd_mps", "m/s", "ODOMETRY u, v sd when it carries no covariance", lo=0.0001, hi=10.0,
          default=0.05),
    Field("nav_yaw_rate_sd_deg_s", "deg/s", "ODOMETRY yaw-rate sd when it carries no covariance", lo=0.001, hi=90.0,
          default=1.0),
    Field("gate_probability", "-", "innovation gate: reject a measurement beyond this chi-square quantile",
          lo=0.9, hi=0.9999999, default=0.9999),
    Field("max_consecutive_rejections", "-", "after this many rejections in a row a sensor is accepted (P inflated)",
          kind=int, lo=1, hi=100_000, default=10),
    Field("max_step_s", "s", "longest prediction sub-step", lo=0.001, hi=1.0, default=0.05),
    Field("max_lag_s", "s", "measurements older than the filter by more than this are dropped", lo=0.0, hi=10.0,
          default=0.5),
    Field("gnss_latency_s", "s", "age of a GNSS fix when it arrives (stamped on receipt): fused at its measurement time; "
          "0 fuses it as current", lo=0.0, hi=1.0, default=0.0),
    Field("position_reset_s", "s", "after this long without an accepted position (GNSS or ODOMETRY), the next one "
          "outside the gate is taken at once (P inflated), not after max_consecutive_rejections; 0: never",
          lo=0.0, hi=3600.0, default=2.0),
)


@dataclass(frozen=True)
class EstimatorConfig:
    """Validated [estimator] values (the StateEstimator's tuning)."""

    q_scale: float = 1.0
    gnss_sd_m: float = 0.05
    heading_sd_deg: float = 2.0
    yaw_rate_sd_deg_s: float = 0.5
    nav_position_sd_m: float = 0.05
    nav_heading_sd_deg: float = 2.0
    nav_speed_sd_mps: float = 0.05
    nav_yaw_rate_sd_deg_s: float = 1.0
    gate_probability: float = 0.9999
    max_consecutive_rejections: int = 10
    max_step_s: float = 0.05
    max_lag_s: float = 0.5
    gnss_latency_s: float = 0.0
    position_reset_s: float = 2.0


def estimator_config_from_dict(section: Any, source: str = "<config>") -> EstimatorConfig:
    """Validate an [estimator] table (None or missing keys: defaults)."""
    return EstimatorConfig(**parse_table({} if section is None else section, ESTIMATOR_FIELDS, source, "estimator"))


def default_sd(value: float, default: float) -> float:
    """A message's own sd when it is finite and positive, else the configured default."""
    return value if math.isfinite(value) and value > 0 else default


def covariance_or_none(cov: tuple[tuple[float, ...], ...] | None) -> FloatArray | None:
    """A 6x6 covariance from nested tuples, or None when absent, malformed, non-finite or not positive definite."""
    if cov is None:
        return None
    try:
        P = np.array(cov, dtype=float)
    except (TypeError, ValueError):
        return None
    if P.shape != (6, 6) or not np.all(np.isfinite(P)):
        return None
    P = 0.5 * (P + P.T)
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return None
    return np.asarray(P, dtype=float)
