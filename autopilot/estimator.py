"""State estimation: an extended Kalman filter (filterpy) on [x, y, psi, u, v, r] driven by the commanded thrust.

Why an EKF and not a UKF:

* Every measurement is linear in the state (GNSS position, heading, yaw rate, a full ODOMETRY
  state), so a UKF's sigma points buy nothing on the update side; only the process is nonlinear.
* The process Jacobian is analytic and already in the planner (`VesselModel.jac_nu`, the kinematic
  rotation is two lines), and it is the same linearisation the planner propagates its error
  covariance with, so the covariance we hand the planner as its initial error covariance means
  the same thing as the planner's own predictions.
* The nonlinearity over one control period is mild (quadratic drag, Coriolis, rotation by psi
  over 50 ms), the regime where the EKF and UKF agree; the EKF costs a fraction (13 sigma points
  through RK2 each cycle vs one Jacobian: ECOSYSTEM.md measures 390-475 us for a 5-state UKF) and
  is deterministic in its arithmetic.
* Angles are simpler: one wrapped residual and one wrap of psi after the update, no circular
  sigma-point means.

Model (planner/vessel.py, paper eqs 1-2): X = [x, y, psi, u, v, r] (x north, y east, psi clockwise),
    eta_dot = J(psi) nu,   nu_dot = a(nu) nu + b tau + w,   w ~ white, spectral density W
with tau = (F_x, F_y) the body force actually commanded.  Prediction over h (sub-steps of at most
`max_step_ns`): the mean by the midpoint rule (as the simulator's plant), the covariance by
    P <- Phi P Phi' + Q,   Phi = I + F h + (F h)^2 / 2,
    Q = Qc h + (F Qc + Qc F') h^2/2 + F Qc F' h^3/3,   Qc = diag(0, 0, 0, q_scale * W)
(the Taylor expansion of Van Loan's integral; F = df/dX at the prior mean).  `q_scale` inflates the
model's noise for what the model does not know (waves, thruster lag, current).

Updates are filterpy's Joseph-form EKF update, after an innovation gate: with y the (wrapped)
residual and S = H P H' + R, a measurement with y' S^-1 y > chi2.ppf(gate_probability, dim z) is
rejected and counted in `rejected[sensor]`.  After `max_consecutive_rejections` rejections in a row
of one sensor the next one is accepted ungated (counted in `forced`), after scaling P by
NIS / gate so that the innovation becomes plausible: a filter that drifted must not lock itself
out of the sensor that would correct it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numpy.typing import NDArray
from scipy.stats import chi2

from autopilot.messages import GnssFix, HeadingMeasurement, NavState, YawRateMeasurement
from planner.schema import Field, parse_table
from planner.vessel import VesselConfig, VesselModel

FloatArray = NDArray[np.float64]

SENSORS = ("gnss", "heading", "yaw_rate", "nav")
_TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """An angle wrapped to [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


def _wrap_residual_at(index: int | None) -> Any:  # noqa: ANN401 - a filterpy residual callable
    def residual(z: FloatArray, hx: FloatArray) -> FloatArray:
        y = np.asarray(z, dtype=float) - hx
        if index is not None:
            y[index] = wrap_pi(float(y[index]))
        return y

    return residual


_H_GNSS = np.eye(6)[0:2]
_H_HEADING = np.eye(6)[2:3]
_H_YAW_RATE = np.eye(6)[5:6]
_H_NAV = np.eye(6)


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
        """(Phi, Q) of a step h at X (see the module docstring)."""
        F = self.jacobian(X)
        Fh = F * h
        Phi = np.eye(6) + Fh + 0.5 * (Fh @ Fh)
        FQ = F @ self.Qc
        Q = self.Qc * h + (FQ + FQ.T) * (0.5 * h * h) + (FQ @ F.T) * (h ** 3 / 3.0)
        return Phi, Q


class _VesselEKF(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF with the nonlinear mean propagation (predict_x overridden: u = (tau, h))."""

    def __init__(self, dynamics: VesselDynamics) -> None:
        super().__init__(dim_x=6, dim_z=1)
        self.dynamics = dynamics
        self.x = np.zeros(6)

    def predict_x(self, u: Any = 0) -> None:  # noqa: ANN401 - filterpy's signature
        tau, h = u
        self.x = self.dynamics.step_mean(self.x, tau, h)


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


def estimator_config_from_dict(section: Any, source: str = "<config>") -> EstimatorConfig:
    """Validate an [estimator] table (None or missing keys: defaults)."""
    return EstimatorConfig(**parse_table({} if section is None else section, ESTIMATOR_FIELDS, source, "estimator"))


def _default_sd(value: float, default: float) -> float:
    return value if math.isfinite(value) and value > 0 else default


class StateEstimator:
    """EKF on [x, y, psi, u, v, r] (see the module docstring): predict with the commanded thrust, gated updates."""

    def __init__(
        self,
        cfg: VesselConfig,
        *,
        initial: NavState | None = None,
        q_scale: float = 1.0,
        gnss_sd_m: float = 0.05,
        heading_sd_rad: float = math.radians(2.0),
        yaw_rate_sd_radps: float = math.radians(0.5),
        nav_sd: Sequence[float] = (0.05, 0.05, math.radians(2.0), 0.05, 0.05, math.radians(1.0)),
        initial_sd: Sequence[float] = (100.0, 100.0, math.pi, 1.0, 1.0, 1.0),
        gate_probability: float = 0.9999,
        max_consecutive_rejections: int = 10,
        max_step_ns: int = 50_000_000,
        max_lag_ns: int = 500_000_000,
    ) -> None:
        if not (0.0 < gate_probability < 1.0):
            raise ValueError("gate_probability must be in (0, 1)")
        if max_step_ns <= 0:
            raise ValueError("max_step_ns must be > 0")
        self.cfg = cfg
        self.dynamics = VesselDynamics(cfg, q_scale)
        self.gnss_sd_m = gnss_sd_m
        self.heading_sd_rad = heading_sd_rad
        self.yaw_rate_sd_radps = yaw_rate_sd_radps
        self.nav_R = np.diag(np.square(np.asarray(nav_sd, dtype=float)))
        self.initial_P = np.diag(np.square(np.asarray(initial_sd, dtype=float)))
        self.gate = {m: float(chi2.ppf(gate_probability, m)) for m in (1, 2, 6)}
        self.max_consecutive_rejections = max_consecutive_rejections
        self.max_step_ns = int(max_step_ns)
        self.max_lag_ns = int(max_lag_ns)
        self.ekf = _VesselEKF(self.dynamics)
        self.ekf.P = self.initial_P.copy()
        self.t_ns: int | None = None
        self.force_body_n = np.zeros(2)
        self.initialized = False
        self.accepted: dict[str, int] = dict.fromkeys(SENSORS, 0)
        self.rejected: dict[str, int] = dict.fromkeys(SENSORS, 0)
        self.forced: dict[str, int] = dict.fromkeys(SENSORS, 0)
        self.too_old: dict[str, int] = dict.fromkeys(SENSORS, 0)
        self.last_nis: dict[str, float] = dict.fromkeys(SENSORS, math.nan)
        self.last_update_ns: dict[str, int | None] = dict.fromkeys(SENSORS, None)
        self._consecutive: dict[str, int] = dict.fromkeys(SENSORS, 0)
        if initial is not None:
            self.reset(initial)

    @classmethod
    def from_config(cls, cfg: VesselConfig, ec: EstimatorConfig | None = None,
                    initial: NavState | None = None) -> StateEstimator:
        """A filter tuned by an [estimator] section (None: its defaults)."""
        ec = ec if ec is not None else EstimatorConfig()
        p, h, v, r = ec.nav_position_sd_m, math.radians(ec.nav_heading_sd_deg), ec.nav_speed_sd_mps, \
            math.radians(ec.nav_yaw_rate_sd_deg_s)
        return cls(cfg, initial=initial, q_scale=ec.q_scale, gnss_sd_m=ec.gnss_sd_m,
                   heading_sd_rad=math.radians(ec.heading_sd_deg), yaw_rate_sd_radps=math.radians(ec.yaw_rate_sd_deg_s),
                   nav_sd=(p, p, h, v, v, r), gate_probability=ec.gate_probability,
                   max_consecutive_rejections=ec.max_consecutive_rejections, max_step_ns=round(ec.max_step_s * 1e9),
                   max_lag_ns=round(ec.max_lag_s * 1e9))

    # ------------------------------------------------------------------ state in and out

    @property
    def x(self) -> FloatArray:
        return np.asarray(self.ekf.x, dtype=float)

    @property
    def P(self) -> FloatArray:
        return np.asarray(self.ekf.P, dtype=float)

    @property
    def last_input_ns(self) -> int | None:
        """Time of the newest accepted measurement of any sensor (feeds the stale_state failsafe)."""
        times = [t for t in self.last_update_ns.values() if t is not None]
        return max(times) if times else None

    def reset(self, state: NavState) -> None:
        """Restart the filter at `state` (its covariance, or the initial one when it has none)."""
        self.ekf.x = np.array([state.x_m, state.y_m, wrap_pi(state.heading_rad), state.u_mps, state.v_mps,
                               state.r_radps], dtype=float)
        P = _covariance(state.covariance)
        self.ekf.P = P if P is not None else self.initial_P.copy()
        self.t_ns = int(state.t_ns)
        self.initialized = True

    def state(self, t_ns: int | None = None) -> NavState:
        """The estimate at `t_ns` (propagated with the held thrust, the filter unchanged; None: the filter's time)."""
        x, P = self.x.copy(), self.P.copy()
        t = self.t_ns if self.t_ns is not None else (t_ns or 0)
        if t_ns is not None and t_ns > t:
            x, P = self._propagate(x, P, t_ns - t, self.force_body_n)
            t = t_ns
        P = 0.5 * (P + P.T)
        return NavState(t_ns=int(t), x_m=float(x[0]), y_m=float(x[1]), heading_rad=wrap_pi(float(x[2])),
                        u_mps=float(x[3]), v_mps=float(x[4]), r_radps=float(x[5]),
                        covariance=tuple(tuple(float(c) for c in row) for row in P))

    # ------------------------------------------------------------------ prediction

    def _propagate(self, x: FloatArray, P: FloatArray, dt_ns: int, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Pure propagation of (x, P) over dt_ns (the same arithmetic as `predict`)."""
        n = max(1, -(-dt_ns // self.max_step_ns))
        h = dt_ns / n / 1e9
        dyn = self.dynamics
        for _ in range(n):
            Phi, Q = dyn.discrete(x, h)
            x = dyn.step_mean(x, tau, h)
            P = Phi @ P @ Phi.T + Q
        x[2] = wrap_pi(float(x[2]))
        return x, P

    def predict(self, t_ns: int, force_body_n: Sequence[float] | None = None) -> None:
        """Propagate to `t_ns` with `force_body_n` = (F_x, F_y) (N, body frame): the force that acted since the
        filter's time (the command sent last cycle).  It is held for later propagation; None: the held one.
        A `t_ns` not after the filter's time changes nothing (but the held force).
        """
        tau = self.force_body_n if force_body_n is None else np.asarray(force_body_n, dtype=float).reshape(2)
        if self.t_ns is None:
            self.t_ns = int(t_ns)
        dt_ns = int(t_ns) - self.t_ns
        if dt_ns > 0:
            n = max(1, -(-dt_ns // self.max_step_ns))
            h = dt_ns / n / 1e9
            ekf = self.ekf
            for _ in range(n):
                ekf.F, ekf.Q = self.dynamics.discrete(ekf.x, h)  # F at the prior mean
                ekf.predict(u=(tau, h))
            ekf.x[2] = wrap_pi(float(ekf.x[2]))
            ekf.P = 0.5 * (ekf.P + ekf.P.T)
            self.t_ns = int(t_ns)
        if np.all(np.isfinite(tau)):
            self.force_body_n = tau.copy()

    # ------------------------------------------------------------------ updates

    def _update(self, sensor: str, t_ns: int, z: FloatArray, H: FloatArray, R: FloatArray,
                wrap_index: int | None) -> bool:
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(R))):
            self.rejected[sensor] += 1
            return False
        if self.t_ns is not None and t_ns < self.t_ns - self.max_lag_ns:
            self.too_old[sensor] += 1
            return False
        if self.t_ns is None or t_ns > self.t_ns:
            self.predict(t_ns)
        ekf = self.ekf
        residual = _wrap_residual_at(wrap_index)
        y = residual(z, H @ ekf.x)
        S = H @ ekf.P @ H.T + R
        try:
            nis = float(y @ np.linalg.solve(S, y))
        except np.linalg.LinAlgError:
            self.rejected[sensor] += 1
            return False
        self.last_nis[sensor] = nis
        gated = nis > self.gate[len(z)]
        if gated and self._consecutive[sensor] < self.max_consecutive_rejections:
            self._consecutive[sensor] += 1
            self.rejected[sensor] += 1
            return False
        if gated:  # lockout recovery: inflate P until the innovation is plausible, then fuse
            self.forced[sensor] += 1
            ekf.P = ekf.P * (nis / self.gate[len(z)])
        self._consecutive[sensor] = 0
        ekf.update(z, HJacobian=lambda _x: H, Hx=lambda x: H @ x, R=R, residual=residual)
        ekf.x[2] = wrap_pi(float(ekf.x[2]))
        ekf.P = 0.5 * (ekf.P + ekf.P.T)
        self.accepted[sensor] += 1
        self.last_update_ns[sensor] = t_ns
        self.initialized = True
        return True

    def update_gnss(self, fix: GnssFix) -> bool:
        """Fuse a position fix (`horizontal_sd_m`: 1-sigma per axis; NaN: `gnss_sd_m`). True if accepted."""
        sd = _default_sd(fix.horizontal_sd_m, self.gnss_sd_m)
        return self._update("gnss", fix.t_ns, np.array([fix.x_m, fix.y_m], dtype=float), _H_GNSS,
                            np.eye(2) * sd * sd, None)

    def update_heading(self, m: HeadingMeasurement) -> bool:
        """Fuse a heading (residual wrapped to [-pi, pi)). True if accepted."""
        sd = _default_sd(m.sd_rad, self.heading_sd_rad)
        return self._update("heading", m.t_ns, np.array([m.heading_rad], dtype=float), _H_HEADING,
                            np.array([[sd * sd]]), 0)

    def update_yaw_rate(self, m: YawRateMeasurement) -> bool:
        """Fuse a gyro yaw rate. True if accepted."""
        sd = _default_sd(m.sd_radps, self.yaw_rate_sd_radps)
        return self._update("yaw_rate", m.t_ns, np.array([m.r_radps], dtype=float), _H_YAW_RATE,
                            np.array([[sd * sd]]), None)

    def update_nav(self, nav: NavState) -> bool:
        """Fuse a full state with its covariance (ODOMETRY; None or invalid: `nav_sd`). True if accepted.

        An uninitialised filter starts at the first NavState instead.
        """
        if not self.initialized:
            self.reset(nav)
            self.accepted["nav"] += 1
            self.last_update_ns["nav"] = nav.t_ns
            return True
        R = _covariance(nav.covariance)
        z = np.array([nav.x_m, nav.y_m, nav.heading_rad, nav.u_mps, nav.v_mps, nav.r_radps], dtype=float)
        return self._update("nav", nav.t_ns, z, _H_NAV, R if R is not None else self.nav_R, 2)


def _covariance(cov: tuple[tuple[float, ...], ...] | None) -> FloatArray | None:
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
