"""Vessel parameters (frozen dataclasses built from the config schema) and the planar 3-DOF model. Pure.

Model (paper eqs 1-2; analytic-risk.md 1.1-1.2), body frame x forward, y starboard, psi clockwise:

    nu_dot  = a(nu) nu + b tau + w_nu,      a(nu) nu = -M^-1 (C(nu) nu + D_l nu + |nu| o D_q nu)
    eta_dot = J(psi) nu

with nu = [u, v, r], eta = [X, Y, psi] (x north, y east), tau = [F_x, F_y] the body-frame force
of the azimuthing thruster acting at x = -l_t, so b = M^-1 [[1, 0], [0, 1], [0, -l_t]].
Process noise w_nu: continuous white noise with spectral density W (Ito form, m^2/s^3 on u, v and
rad^2/s^3 on r): over a step h it adds N(0, W h) to nu.  This is the one convention in riskpilot.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.errors import ConfigError
from planner.schema import Field, parse_table

FloatArray = NDArray[np.float64]

# ----------------------------------------------------------------------------------------------
# Config schema: every field with unit, range and one line of doc.  docs/vessel-config.md is
# generated from these tables (tests/test_config_docs.py keeps it in step).
# ----------------------------------------------------------------------------------------------

HULL_FIELDS = (
    Field("name", "-", "vessel name, for logs and reports", kind=str),
    Field("length_m", "m", "length overall", lo=0.1, hi=100.0),
    Field("beam_m", "m", "beam (width); the default waypoint buffer", lo=0.05, hi=30.0),
    Field("footprint_radius_m", "m", "radius of the disc footprint used for collisions (C-space inflation)",
          lo=0.0, hi=30.0),
)
MODEL_FIELDS = (
    Field("m_u_kg", "kg", "surge mass m11 (rigid body + added mass)", lo=0.01, hi=1e7),
    Field("m_v_kg", "kg", "sway mass m22 (rigid body + added mass)", lo=0.01, hi=1e7),
    Field("m_r_kgm2", "kg m^2", "yaw inertia m33 (rigid body + added inertia)", lo=1e-4, hi=1e9),
    Field("x_u", "N s/m", "linear surge damping D_l[0,0]", lo=0.0, hi=1e7),
    Field("y_v", "N s/m", "linear sway damping D_l[1,1]", lo=0.0, hi=1e7),
    Field("y_r", "N s/rad", "linear sway force per yaw rate D_l[1,2]", lo=-1e7, hi=1e7),
    Field("n_v", "N s", "linear yaw moment per sway speed D_l[2,1]", lo=-1e7, hi=1e7),
    Field("n_r", "N m s/rad", "linear yaw damping D_l[2,2]", lo=0.0, hi=1e7),
    Field("x_uu", "N s^2/m^2", "quadratic surge damping D_q[0]", lo=0.0, hi=1e7),
    Field("y_vv", "N s^2/m^2", "quadratic sway damping D_q[1]", lo=0.0, hi=1e7),
    Field("n_rr", "N m s^2/rad^2", "quadratic yaw damping D_q[2]", lo=0.0, hi=1e7),
    Field("thruster_arm_m", "m", "distance of the thruster aft of the centre of gravity (l_t)", lo=0.0, hi=100.0),
)
THRUSTER_FIELDS = (
    Field("max_thrust_n", "N", "largest thrust magnitude the thruster can produce; it must cover the steady thrust "
          "of every trim the planner uses (refused otherwise; the built-in's turns a and c need 1.55 N)", lo=0.01, hi=1e6),
    Field("thrust_time_constant_s", "s", "first-order lag of the thrust magnitude", lo=0.0, hi=10.0),
    Field("azimuth_rate_deg_s", "deg/s", "azimuth slew-rate limit (the allocator slews the command at it; the "
          "azimuth_stuck failsafe expects the reported azimuth to follow at it)", lo=1.0, hi=3600.0),
    Field("azimuth_limit_deg", "deg", "azimuth range is +/- this angle from straight aft-pushing (180: unlimited); "
          "with reverse_thrust it must reach the steady-force direction of every trim the planner uses (refused "
          "otherwise; the built-in's a/c need 32 deg, d/f 78 deg, g/i 128 deg or 52 deg reversed, h 180 deg or "
          "reverse)", lo=1.0, hi=180.0),
    Field("reverse_thrust", "-", "true if the propeller may run in reverse (negative thrust); without it and with "
          "azimuth_limit_deg < 180 the reversing trims g h i are refused (drop them from planner.trims)", kind=bool),
)
NOISE_FIELDS = (
    Field("w_u", "m^2/s^3", "spectral density of the surge acceleration noise", lo=0.0, hi=10.0),
    Field("w_v", "m^2/s^3", "spectral density of the sway acceleration noise", lo=0.0, hi=10.0),
    Field("w_r", "rad^2/s^3", "spectral density of the yaw acceleration noise", lo=0.0, hi=10.0),
    # the onboard state estimate's steady error eps = truth - estimate, in the reference frame: the LQR acts on
    # the estimate, u = -K (e - eps), so eps enters the closed loop through the gain (planner.trims.feedback_noise);
    # all 0 (the default): perfect state knowledge, the paper's assumption and the Monte Carlo's
    Field("est_surge_sd_mps", "m/s", "sd of the estimate's surge-speed error fed back by the LQR (0: perfect knowledge)",
          lo=0.0, hi=10.0, default=0.0),
    Field("est_sway_sd_mps", "m/s", "sd of the estimate's sway-speed error fed back by the LQR", lo=0.0, hi=10.0,
          default=0.0),
    Field("est_yaw_rate_sd_deg_s", "deg/s", "sd of the estimate's yaw-rate error fed back by the LQR", lo=0.0,
          hi=90.0, default=0.0),
    Field("est_along_sd_m", "m", "sd of the estimate's along-track (reference x) position error", lo=0.0, hi=100.0,
          default=0.0),
    Field("est_cross_sd_m", "m", "sd of the estimate's cross-track (reference y) position error", lo=0.0, hi=100.0,
          default=0.0),
    Field("est_heading_sd_deg", "deg", "sd of the estimate's heading error", lo=0.0, hi=90.0, default=0.0),
    Field("est_surge_along_corr", "-", "correlation of the estimate's surge-speed and along-track errors", lo=-1.0,
          hi=1.0, default=0.0),
    Field("est_sway_cross_corr", "-", "correlation of the estimate's sway-speed and cross-track errors", lo=-1.0,
          hi=1.0, default=0.0),
)
TRIM_FIELDS = (
    Field("speed_mps", "m/s", "nominal forward speed U of the setpoint grid (paper eq 4)", lo=0.01, hi=20.0),
    Field("yaw_rate_deg_s", "deg/s", "nominal yaw rate R of the setpoint grid (paper eq 4)", lo=0.1, hi=90.0),
    Field("reference_sway", "-", "sway of the reference in turns: 'steady' (v_r = v_ss) or 'zero' (paper, v_r = 0)",
          kind=str, choices=("steady", "zero")),
)
LQR_FIELDS = (
    Field("q_u", "1/(m/s)^2", "LQR weight on surge-speed error", lo=0.0, hi=1e9),
    Field("q_v", "1/(m/s)^2", "LQR weight on sway-speed error", lo=0.0, hi=1e9),
    Field("q_r", "1/(rad/s)^2", "LQR weight on yaw-rate error", lo=0.0, hi=1e9),
    Field("q_x", "1/m^2", "LQR weight on along-track error (the position_feedback setpoints)", lo=0.0, hi=1e9),
    Field("q_y", "1/m^2", "LQR weight on cross-track error (the position_feedback setpoints)", lo=0.0, hi=1e9),
    Field("q_psi", "1/rad^2", "LQR weight on heading error (the position_feedback setpoints)", lo=0.0, hi=1e9),
    Field("r_fx", "1/N^2", "LQR weight on surge thrust", lo=1e-9, hi=1e9),
    Field("r_fy", "1/N^2", "LQR weight on lateral thrust", lo=1e-9, hi=1e9),
    Field("position_feedback", "-", "letters of the setpoints whose LQR also feeds back the position and heading "
          "error: any of the moving ones a b c g h i ('' for none; the paper: 'abc'; d e f have no surge and cannot, "
          "paper II-C); the others control the velocity only", kind=str, default="abcghi"),
)
PLANNER_FIELDS = (
    Field("trim_duration_s", "s", "duration of every fixed trim maneuver (paper: 5 s)", lo=0.5, hi=120.0),
    Field("dt_obs_s", "s", "obstacle sample interval of the risk evaluation (calibrate with 'riskpilot calibrate')",
          lo=0.05, hi=30.0),
    Field("waypoint_buffer_m", "m", "waypoints sit this far off convex obstacle corners, beyond the footprint",
          lo=0.0, hi=100.0),
    Field("trims", "-", "letters of the fixed trims the search may use", kind=str),
    Field("turn_trims", "-", "letters of the trims that may align the vessel before a waypoint leg", kind=str),
    Field("max_expansions", "-", "search budget in node expansions", kind=int, lo=1, hi=10_000_000),
    Field("deadline_s", "s", "search budget in seconds (0: none)", lo=0.0, hi=3600.0),
    Field("max_heading_sd_rad", "rad", "a plan whose predicted heading sd exceeds this is rejected", lo=0.01, hi=3.2),
    Field("risk_weight", "-", "1: cost g = T/(1-P) (paper eq 5); 0: duration only ('--no-risk')", lo=0.0, hi=1.0),
    Field("heuristic_weight", "-", "weight on the heuristic: 1 is A* (optimal within the framework); w > 1 is "
          "weighted A*, faster on large maps, cost at most w times the optimum", lo=1.0, hi=10.0),
    Field("merge_heading_deg", "deg", "plans ending in the same cell (same waypoint, or position cell, and this heading "
          "cell) are merged when one is both shorter and safer (0: pure tree search, strictly optimal)", lo=0.0, hi=90.0),
    Field("merge_position_m", "m", "position cell of that merge, for plans ending on a fixed trim", lo=0.001, hi=10.0),
    Field("sample_at", "-", "where each dt_obs interval is tested: 'end' (the paper's fixed grid) or 'closest' "
          "(the interval's point of closest approach of the reference, so brief close passes are not missed)",
          kind=str, choices=("end", "closest")),
    Field("linearization", "-", "error model: 'mean' (relinearised at the predicted mean, statistically "
          "linearised drag) or 'fixed' (one affine model per trim at its steady state)", kind=str,
          choices=("mean", "fixed")),
    Field("relinearize_dt_s", "s", "longest propagation step between relinearisations ('mean')", lo=0.01, hi=5.0),
    Field("fallback_weight", "-", "when the search at heuristic_weight runs out of its share of the budget, a "
          "weighted A* at this weight searches again with the rest; its plan costs at most this times the optimum "
          "(<= heuristic_weight: no fallback)", lo=1.0, hi=10.0, default=3.0),
    Field("fallback_share", "-", "share of the budget (expansions and deadline) of the search at heuristic_weight "
          "before the fallback takes the rest (1: all of it, no fallback)", lo=0.01, hi=1.0, default=0.5),
)

SECTIONS: dict[str, tuple[Field, ...]] = {
    "hull": HULL_FIELDS,
    "model": MODEL_FIELDS,
    "thruster": THRUSTER_FIELDS,
    "noise": NOISE_FIELDS,
    "trims": TRIM_FIELDS,
    "lqr": LQR_FIELDS,
    "planner": PLANNER_FIELDS,
}


@dataclass(frozen=True)
class Hull:
    name: str
    length_m: float
    beam_m: float
    footprint_radius_m: float


@dataclass(frozen=True)
class ModelParams:
    m_u_kg: float
    m_v_kg: float
    m_r_kgm2: float
    x_u: float
    y_v: float
    y_r: float
    n_v: float
    n_r: float
    x_uu: float
    y_vv: float
    n_rr: float
    thruster_arm_m: float


@dataclass(frozen=True)
class ThrusterParams:
    max_thrust_n: float
    thrust_time_constant_s: float
    azimuth_rate_deg_s: float
    azimuth_limit_deg: float
    reverse_thrust: bool


@dataclass(frozen=True)
class NoiseParams:
    w_u: float
    w_v: float
    w_r: float
    est_surge_sd_mps: float = 0.0
    est_sway_sd_mps: float = 0.0
    est_yaw_rate_sd_deg_s: float = 0.0
    est_along_sd_m: float = 0.0
    est_cross_sd_m: float = 0.0
    est_heading_sd_deg: float = 0.0
    est_surge_along_corr: float = 0.0
    est_sway_cross_corr: float = 0.0

    def W(self) -> FloatArray:
        """Spectral density matrix of the velocity noise (m^2/s^3, rad^2/s^3)."""
        return np.diag([self.w_u, self.w_v, self.w_r])

    def estimation_covariance(self) -> FloatArray:
        """Covariance P of the state estimate's error eps = truth - estimate in the error coordinates
        [u, v, r, x_e, y_e, psi_e] (reference frame; rad for angles): the est_* sds on the diagonal, the
        surge/along and sway/cross correlations off it (a velocity error integrates into the position error
        on the same axis); other correlations neglected.  Zero (the default): perfect state knowledge."""
        sd = np.array([self.est_surge_sd_mps, self.est_sway_sd_mps, np.deg2rad(self.est_yaw_rate_sd_deg_s),
                       self.est_along_sd_m, self.est_cross_sd_m, np.deg2rad(self.est_heading_sd_deg)])
        P = np.diag(sd * sd)
        P[0, 3] = P[3, 0] = self.est_surge_along_corr * sd[0] * sd[3]
        P[1, 4] = P[4, 1] = self.est_sway_cross_corr * sd[1] * sd[4]
        return P


@dataclass(frozen=True)
class TrimParams:
    speed_mps: float
    yaw_rate_deg_s: float
    reference_sway: str


@dataclass(frozen=True)
class LqrParams:
    q_u: float
    q_v: float
    q_r: float
    q_x: float
    q_y: float
    q_psi: float
    r_fx: float
    r_fy: float
    position_feedback: str = "abcghi"


@dataclass(frozen=True)
class PlannerParams:
    trim_duration_s: float
    dt_obs_s: float
    waypoint_buffer_m: float
    trims: str
    turn_trims: str
    max_expansions: int
    deadline_s: float
    max_heading_sd_rad: float
    risk_weight: float
    heuristic_weight: float
    merge_heading_deg: float
    merge_position_m: float
    sample_at: str
    linearization: str
    relinearize_dt_s: float
    fallback_weight: float = 3.0
    fallback_share: float = 0.5


@dataclass(frozen=True)
class VesselConfig:
    """Everything the planner needs to know about the vessel."""

    hull: Hull
    model: ModelParams
    thruster: ThrusterParams
    noise: NoiseParams
    trims: TrimParams
    lqr: LqrParams
    planner: PlannerParams

    def with_planner(self, **overrides: Any) -> VesselConfig:
        """A copy with some planner fields replaced (scenario `[planner]` overrides, `--no-risk`)."""
        values = {f.name: getattr(self.planner, f.name) for f in fields(PlannerParams)}
        values.update(overrides)
        return VesselConfig(self.hull, self.model, self.thruster, self.noise, self.trims, self.lqr,
                            PlannerParams(**values))


_CLASSES: dict[str, type] = {
    "hull": Hull, "model": ModelParams, "thruster": ThrusterParams, "noise": NoiseParams,
    "trims": TrimParams, "lqr": LqrParams, "planner": PlannerParams,
}

TRIM_LETTERS = "abcdefghi"


def _check_letters(source: str, key: str, text: str) -> None:
    if not text or any(ch not in TRIM_LETTERS for ch in text) or len(set(text)) != len(text):
        raise ConfigError(f"{source}: '{key}' must be distinct letters from 'abcdefghi', got {text!r}")


def vessel_from_dict(data: Any, source: str, extra_sections: tuple[str, ...] = ()) -> VesselConfig:
    """Build a VesselConfig from a parsed TOML document, rejecting unknown/missing/out-of-range keys.

    `extra_sections` names top-level tables that belong to other layers (e.g. the onboard loop's)
    and are validated there.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a vessel config must be a TOML document of tables")
    for key in data:
        if key not in SECTIONS and key not in extra_sections:
            raise ConfigError(
                f"{source}: unknown section '[{key}]' (expected: {', '.join([*SECTIONS, *extra_sections])})"
            )
    parts: dict[str, Any] = {}
    for name, spec in SECTIONS.items():
        if name not in data:
            raise ConfigError(f"{source}: section '[{name}]' is missing")
        parts[name] = _CLASSES[name](**parse_table(data[name], spec, source, name))
    planner = parts["planner"]
    _check_letters(source, "planner.trims", planner.trims)
    _check_letters(source, "planner.turn_trims", planner.turn_trims)
    bad_turns = [ch for ch in planner.turn_trims if ch in "beh"]
    if bad_turns:
        raise ConfigError(f"{source}: 'planner.turn_trims' may only hold turning trims (a c d f g i), got {bad_turns[0]!r}")
    pf = parts["lqr"].position_feedback
    if any(ch not in "abcghi" for ch in pf) or len(set(pf)) != len(pf):
        raise ConfigError(f"{source}: 'lqr.position_feedback' must be distinct letters from 'abcghi' (the setpoints "
                          f"that move: d e f have no surge, so their position cannot be regulated), got {pf!r}")
    if parts["hull"].footprint_radius_m > 0.5 * parts["hull"].length_m + 1e-9:
        raise ConfigError(f"{source}: 'hull.footprint_radius_m' must not exceed half of 'hull.length_m'")
    return VesselConfig(**parts)


def planner_overrides(data: Any, source: str) -> dict[str, Any]:
    """Validate a partial `[planner]` table (scenario overrides) and return its values."""
    out = parse_table(data, PLANNER_FIELDS, source, "planner", partial=True)
    for key in ("trims", "turn_trims"):
        if key in out:
            _check_letters(source, f"planner.{key}", out[key])
    return out
