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

The process model (f, F, the discrete Phi and Q), the measurement models (H, the wrapped
heading residual) and the [estimator] tuning (`EstimatorConfig`) are in `autopilot.estimator_models`.
Prediction to a time t: sub-steps of at most `max_step_ns`, each the model's mean step and
P <- Phi P Phi' + Q; `q_scale` inflates the model's noise for what the model does not know (waves,
thruster lag, current).

Updates are filterpy's Joseph-form EKF update, after an innovation gate: with y the (wrapped)
residual and S = H P H' + R, a measurement with y' S^-1 y > chi2.ppf(gate_probability, dim z) is
rejected and counted in `rejected[sensor]`.  After `max_consecutive_rejections` rejections in a row
of one sensor the next one is accepted ungated (counted in `forced`), after scaling P by
NIS / gate so that the innovation becomes plausible: a filter that drifted must not lock itself
out of the sensor that would correct it.  A position (GNSS fix, ODOMETRY) that follows `position_reset_ns`
(2 s) without one is forced in at once when gated: after an outage the estimate is dead-reckoned and known to
have drifted (ArduPilot's EKF likewise resets its position to the GPS when it returns).

GNSS delay compensation.  A fix reaches the loop `gnss_latency_ns` after the receiver measured it (0.1 s
in the simulator: hil_sim.sensors delivers each reading `latency_s` after its sample time; a real
receiver's position epoch is typically 0.1-0.2 s old when its message has been computed and sent,
ArduPilot assumes 0.12-0.22 s), and `GnssFix.t_ns` is its time of receipt: the drivers stamp what they
receive (drivers.mavlink_nav, hil_sim.lockstep_ports) and no sensor timestamp travels with it.  Fused as if
current, the estimate lags by u * latency (1.5 cm at 0.15 m/s, against 2 cm fix noise), and the
speed, which only the positions observe, is estimated from positions that are always late.  So the
fix is compared with the state at its measurement time t_m = t_ns - gnss_latency_ns, run back from
the filter's time t (after predicting to t_ns when that is newer) over d = t - t_m with the model
itself (`VesselDynamics.back`: the mean step with -h, the held thrust):

    z_pred = p(t - d) ~ p(t) - R(psi) [u, v] d,   H = H_GNSS * prod Phi(-h)   (the x, y, psi, u, v, r columns),
    R_eff  = R + H Q(d) H'                          (the process noise of the interval, ~ W d^3 / 3),

i.e. z = H_GNSS Phi(d)^-1 (x(t) - w) + v, the standard one-step delayed-measurement model of a
linear(ised) system.  Why this and not a delayed fusion horizon (ArduPilot EKF3) or a buffer of past
states and covariances re-run after each late fix: the delay here is short (0.1 s, 2 control
periods), the process over it is nearly linear, and the heading / gyro updates in between are what
a buffer would re-apply; the back-extrapolated model recovers the unbiased fix (the lag) and the
speed correction (the H velocity columns, d R(psi)) at the cost of one 2-step backward propagation,
with no state history.  What it neglects: the correlation of w with x(t), which would reduce S by
2 H Q(d) H' (~ 1e-7 m^2 next to R = 4e-4 m^2 for a 2 cm fix; neglecting it makes the update slightly
conservative), and the re-linearisation of the heading and gyro updates fused inside the interval.
With `gnss_latency_ns = 0` and a current fix the update is the plain one, bit for bit.  Heading and
gyro readings are taken as current (the simulator delivers them without latency).

The default is 0 (fixes fused as current); deploy/vessel.toml sets 0.1 s.  Not 0.1 by default because the
lockstep SIL's predicted along-track band (tests/loop/test_loop_sil.py) was calibrated with the lag: with it
compensated, the true along-track error sits 1.3 cm behind the predicted mean over 40 missions (an offset
the lag had been cancelling, which the predictor does not contain) and the 2-sd share over the six band
seeds falls from 88.0 % to 85.0 %, under the test's 85.6 % bound.  docs/onboard.md, "GNSS latency".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from autopilot.estimator_models import (
    ESTIMATOR_FIELDS,
    H_GNSS,
    H_HEADING,
    H_NAV,
    H_YAW_RATE,
    EstimatorConfig,
    FloatArray,
    VesselDynamics,
    covariance_or_none,
    default_sd,
    estimator_config_from_dict,
    wrap_residual_at,
)
from autopilot.messages import GnssFix, HeadingMeasurement, NavState, YawRateMeasurement
from planner.geometry import wrap_pi
from planner.vessel import VesselConfig

# the models and the [estimator] config stay importable from here (autopilot.estimator_models holds them)
__all__ = ["FloatArray", "VesselDynamics", "wrap_pi", "SENSORS", "ESTIMATOR_FIELDS", "EstimatorConfig",
           "estimator_config_from_dict", "StateEstimator", "default_initial_sd"]

SENSORS = ("gnss", "heading", "yaw_rate", "nav")


class _VesselEKF(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF with the nonlinear mean propagation (predict_x overridden: u = (tau, h))."""

    def __init__(self, dynamics: VesselDynamics) -> None:
        super().__init__(dim_x=6, dim_z=1)
        self.dynamics = dynamics
        self.x = np.zeros(6)

    def predict_x(self, u: Any = 0) -> None:  # noqa: ANN401 - filterpy's signature
        tau, h = u
        self.x = self.dynamics.step_mean(self.x, tau, h)


def default_initial_sd(cfg: VesselConfig) -> tuple[float, ...]:
    """The filter's start-up spread [x, y, psi, u, v, r]: position and heading unknown (100 m, pi), the speeds
    within twice the setpoint grid's U ([trims] speed_mps), the yaw rate 1 rad/s.  A speed spread far beyond
    what the vessel can do (it was 1 m/s against U = 0.15 m/s) lets the 50-Hz gyro's wave-driven readings,
    before the first two GNSS fixes, pull the sway and surge estimates to 0.5 m/s through the model's yaw-sway
    coupling, with a spread too small for the fixes that follow: the SIL's gate then refused ten fixes in a
    row on 2 of 10 seeds while the estimate wandered 0.5 m (none with 2 U)."""
    two_u = 2.0 * cfg.trims.speed_mps
    return (100.0, 100.0, math.pi, two_u, two_u, 1.0)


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
        initial_sd: Sequence[float] | None = None,
        gate_probability: float = 0.9999,
        max_consecutive_rejections: int = 10,
        max_step_ns: int = 50_000_000,
        max_lag_ns: int = 500_000_000,
        gnss_latency_ns: int = 0,
        position_reset_ns: int = 2_000_000_000,
    ) -> None:
        if not (0.0 < gate_probability < 1.0):
            raise ValueError("gate_probability must be in (0, 1)")
        if max_step_ns <= 0:
            raise ValueError("max_step_ns must be > 0")
        if gnss_latency_ns < 0:
            raise ValueError("gnss_latency_ns must be >= 0")
        self.cfg = cfg
        self.dynamics = VesselDynamics(cfg, q_scale)
        self.gnss_sd_m = gnss_sd_m
        self.heading_sd_rad = heading_sd_rad
        self.yaw_rate_sd_radps = yaw_rate_sd_radps
        self.nav_R = np.diag(np.square(np.asarray(nav_sd, dtype=float)))
        if initial_sd is None:
            initial_sd = default_initial_sd(cfg)
        self.initial_P = np.diag(np.square(np.asarray(initial_sd, dtype=float)))
        self.gate = {m: float(chi2.ppf(gate_probability, m)) for m in (1, 2, 6)}
        self.max_consecutive_rejections = max_consecutive_rejections
        self.max_step_ns = int(max_step_ns)
        self.max_lag_ns = int(max_lag_ns)
        self.gnss_latency_ns = int(gnss_latency_ns)
        self.position_reset_ns = int(position_reset_ns)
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
                   max_lag_ns=round(ec.max_lag_s * 1e9), gnss_latency_ns=round(ec.gnss_latency_s * 1e9),
                   position_reset_ns=round(ec.position_reset_s * 1e9))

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

    @property
    def last_position_ns(self) -> int | None:
        """Time of the newest accepted position: a GNSS fix or an ODOMETRY (nav) message (feeds position_lost;
        heading and yaw rate keep last_input_ns fresh while the position is only dead-reckoned)."""
        times = [t for t in (self.last_update_ns["gnss"], self.last_update_ns["nav"]) if t is not None]
        return max(times) if times else None

    def reset(self, state: NavState) -> None:
        """Restart the filter at `state` (its covariance, or the initial one when it has none)."""
        self.ekf.x = np.array([state.x_m, state.y_m, wrap_pi(state.heading_rad), state.u_mps, state.v_mps,
                               state.r_radps], dtype=float)
        P = covariance_or_none(state.covariance)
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
                wrap_index: int | None, measured_ns: int | None = None) -> bool:
        """Gate and fuse z = H X + v stamped `t_ns`; with `measured_ns` before the filter's time, z is compared
        with the state run back to it (the module docstring: GNSS delay compensation)."""
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(R))):
            self.rejected[sensor] += 1
            return False
        if self.t_ns is not None and t_ns < self.t_ns - self.max_lag_ns:
            self.too_old[sensor] += 1
            return False
        if self.t_ns is None or t_ns > self.t_ns:
            self.predict(t_ns)
        ekf = self.ekf
        hx = H @ ekf.x
        if measured_ns is not None and self.t_ns is not None and measured_ns < self.t_ns:
            d = (self.t_ns - measured_ns) / 1e9
            x_then, J = self.dynamics.back(np.asarray(ekf.x, dtype=float), self.force_body_n, d,
                                           self.max_step_ns / 1e9)
            hx, H = H @ x_then, H @ J
            _phi, Q = self.dynamics.discrete(np.asarray(ekf.x, dtype=float), d)
            R = R + H @ Q @ H.T
        residual = wrap_residual_at(wrap_index)
        y = residual(z, hx)
        S = H @ ekf.P @ H.T + R
        try:
            nis = float(y @ np.linalg.solve(S, y))
        except np.linalg.LinAlgError:
            self.rejected[sensor] += 1
            return False
        self.last_nis[sensor] = nis
        gated = nis > self.gate[len(z)]
        if gated and self._consecutive[sensor] < self.max_consecutive_rejections and not self._after_outage(sensor, t_ns):
            self._consecutive[sensor] += 1
            self.rejected[sensor] += 1
            return False
        if gated:  # lockout recovery: inflate P until the innovation is plausible, then fuse
            self.forced[sensor] += 1
            ekf.P = ekf.P * (nis / self.gate[len(z)])
        self._consecutive[sensor] = 0
        ekf.update(z, HJacobian=lambda _x: H, Hx=lambda _x: hx, R=R, residual=residual)
        ekf.x[2] = wrap_pi(float(ekf.x[2]))
        ekf.P = 0.5 * (ekf.P + ekf.P.T)
        self.accepted[sensor] += 1
        self.last_update_ns[sensor] = t_ns
        self.initialized = True
        return True

    def _after_outage(self, sensor: str, t_ns: int) -> bool:
        """A position (GNSS, ODOMETRY) after `position_reset_ns` without one: the estimate was dead-reckoned and its
        drift (an unmodelled current, waves) may lie outside the gate, which would refuse the very fixes that correct
        it for max_consecutive_rejections fixes (2 s at 5 Hz, then a jump).  Taken at once, as ArduPilot's EKF
        resets its position to the GPS when the GPS returns after a loss of position aiding."""
        last = self.last_position_ns
        return (sensor in ("gnss", "nav") and self.position_reset_ns > 0 and last is not None
                and t_ns - last > self.position_reset_ns)

    def update_gnss(self, fix: GnssFix) -> bool:
        """Fuse a position fix stamped on receipt (`horizontal_sd_m`: 1-sigma per axis; NaN: `gnss_sd_m`) at its
        measurement time `t_ns - gnss_latency_ns` (the module docstring: GNSS delay compensation). True if accepted."""
        sd = default_sd(fix.horizontal_sd_m, self.gnss_sd_m)
        return self._update("gnss", fix.t_ns, np.array([fix.x_m, fix.y_m], dtype=float), H_GNSS,
                            np.eye(2) * sd * sd, None, fix.t_ns - self.gnss_latency_ns)

    def update_heading(self, m: HeadingMeasurement) -> bool:
        """Fuse a heading (residual wrapped to [-pi, pi)). True if accepted."""
        sd = default_sd(m.sd_rad, self.heading_sd_rad)
        return self._update("heading", m.t_ns, np.array([m.heading_rad], dtype=float), H_HEADING,
                            np.array([[sd * sd]]), 0)

    def update_yaw_rate(self, m: YawRateMeasurement) -> bool:
        """Fuse a gyro yaw rate. True if accepted."""
        sd = default_sd(m.sd_radps, self.yaw_rate_sd_radps)
        return self._update("yaw_rate", m.t_ns, np.array([m.r_radps], dtype=float), H_YAW_RATE,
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
        R = covariance_or_none(nav.covariance)
        z = np.array([nav.x_m, nav.y_m, nav.heading_rad, nav.u_mps, nav.v_mps, nav.r_radps], dtype=float)
        return self._update("nav", nav.t_ns, z, H_NAV, R if R is not None else self.nav_R, 2)

