"""MCAP record types of the onboard loop (one control cycle, plan events, mode changes, failsafes).

Frozen dataclasses, `t_ns` first, units in names or metadata, so that `autopilot.schemas`
builds strict self-describing schemas from them.  Frames as in `autopilot.messages`; the
tracking error is the planner's reference-frame error (analytic-risk.md 2.1):
e = [u - u_r, v - v_r, r - r_r, x_e (along track), y_e (cross track), wrap(psi - psi_r)].

Topics (see `TOPICS`): `/riskpilot/cycle` ControlCycle at the control rate, `/riskpilot/plan`
PlanEvent on every request, result, adoption or refusal, `/riskpilot/mode` ModeChange,
`/riskpilot/failsafe` FailsafeEvent whenever the active set or the action changes, `/riskpilot/mission`
MissionEvent when an uploaded mission is loaded, an item becomes current or is reached, and at its end,
`/riskpilot/thruster_status` ThrusterStatusRecord once per new thruster status report.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

# Covariance / mixed-unit vectors are over NAV_STATE_AXES (x_m, y_m, heading_rad, u_mps, v_mps, r_radps).
_COV_UNIT = "SI^2 over (x m, y m, heading rad, u m/s, v m/s, r rad/s)"
_ONE = {"unit": "1"}


class PlanReason(enum.StrEnum):
    """Why a replan was requested (or why an event happened)."""

    NEW_GOAL = "new_goal"
    MANEUVER_BOUNDARY = "maneuver_boundary"
    OFF_BAND = "off_band"
    OBSTACLES_CHANGED = "obstacles_changed"
    PERIODIC = "periodic"
    FAILSAFE = "failsafe"


class PlanEventKind(enum.StrEnum):
    """Life cycle of one planning request: requested -> result -> adopted | refused | dropped."""

    REQUESTED = "requested"
    RESULT = "result"
    ADOPTED = "adopted"
    REFUSED = "refused"
    DROPPED = "dropped"


@dataclass(frozen=True)
class ErrorVector:
    """A 6-vector in the reference-frame error coordinates (analytic-risk.md 2.1)."""

    u_mps: float = 0.0
    v_mps: float = 0.0
    r_radps: float = 0.0
    x_m: float = field(default=0.0, metadata={"unit": "m", "doc": "along-track (reference heading)"})
    y_m: float = field(default=0.0, metadata={"unit": "m", "doc": "cross-track (starboard of the reference)"})
    psi_rad: float = 0.0

    @staticmethod
    def of(v: object) -> ErrorVector:
        """From any 6-sequence of floats (numpy array included), in axis order."""
        a = [float(x) for x in v]  # type: ignore[attr-defined]
        return ErrorVector(a[0], a[1], a[2], a[3], a[4], a[5])


NAN_ERROR = ErrorVector(*(float("nan"),) * 6)


@dataclass(frozen=True)
class EstimatedState:
    """The estimator's state at the cycle time, with the upper triangle of its covariance."""

    x_m: float
    y_m: float
    heading_rad: float
    u_mps: float
    v_mps: float
    r_radps: float
    cov_upper: tuple[float, ...] = field(
        default=(), metadata={"unit": _COV_UNIT, "doc": "upper triangle, row-major (21 values; empty: none)"})


@dataclass(frozen=True)
class ReferenceState:
    """The reference of the active maneuver at the cycle time: pose and body velocity."""

    x_m: float
    y_m: float
    heading_rad: float
    u_mps: float
    v_mps: float
    r_radps: float


@dataclass(frozen=True)
class ControlCycle:
    """One control cycle: inputs, estimate, reference, error vs prediction, control, command, timing."""

    t_ns: int
    cycle: int
    mode: str
    armed: bool
    state: EstimatedState
    state_age_ns: int = field(metadata={"doc": "age of the freshest state/sensor input (-1: none yet)"})
    gcs_age_ns: int = field(metadata={"doc": "age of the last ground-station message (-1: none yet)"})
    plan_id: int = field(metadata={**_ONE, "doc": "id of the active plan (-1: none)"})
    plan_t_s: float = field(metadata={"unit": "s", "doc": "time since the active plan started"})
    maneuver_index: int = field(metadata={**_ONE, "doc": "index in the active plan (-1: holding)"})
    maneuver_letter: str = ""
    maneuver_kind: str = ""
    maneuver_t_s: float = field(default=0.0, metadata={"unit": "s", "doc": "time in the maneuver on the plan's "
                                                                           "reference clock"})
    reference: ReferenceState = field(default_factory=lambda: ReferenceState(*(float("nan"),) * 6))
    error: ErrorVector = NAN_ERROR
    predicted_mean: ErrorVector = NAN_ERROR
    predicted_sd: ErrorVector = NAN_ERROR
    off_band: bool = False
    force_x_n: float = field(default=0.0, metadata={"unit": "N", "doc": "LQR surge force request (body)"})
    force_y_n: float = field(default=0.0, metadata={"unit": "N", "doc": "LQR sway force request (body)"})
    achieved_x_n: float = field(default=0.0, metadata={"unit": "N", "doc": "force the sent command produces"})
    achieved_y_n: float = field(default=0.0, metadata={"unit": "N", "doc": "force the sent command produces"})
    cmd_thrust_n: float = 0.0
    cmd_azimuth_rad: float = 0.0
    cmd_enable: bool = False
    cmd_limited: bool = False
    cmd_sent: bool = False
    failsafes: str = field(default="", metadata={"doc": "active failsafe causes, comma separated"})
    failsafe_action: str = ""
    speed_scale: float = field(default=1.0, metadata={**_ONE, "doc": "rate of the plan's reference clock: 1, or "
                                                                     "loop.slow_speed_fraction while failsafe SLOW acts"})
    lateness_ns: int = field(default=0, metadata={"doc": "cycle start minus its deadline"})
    compute_ns: int = field(default=0, metadata={"doc": "time spent in this cycle"})


@dataclass(frozen=True)
class ManeuverRecord:
    """One maneuver of a plan, flattened (see planner.maneuvers.Maneuver)."""

    kind: str
    letter: str
    termination: str
    duration_s: float
    start_x_m: float
    start_y_m: float
    start_heading_rad: float
    end_x_m: float
    end_y_m: float
    end_heading_rad: float
    u_mps: float
    v_mps: float
    r_radps: float
    waypoint_index: int = -1


@dataclass(frozen=True)
class ReferencePoint:
    """A point of the reference polyline; `t_s` from the plan start."""

    t_s: float
    x_m: float
    y_m: float
    heading_rad: float


@dataclass(frozen=True)
class EnvelopePoint:
    """Predicted position envelope at one sample: mean position and sd along/across the reference."""

    t_s: float
    x_m: float
    y_m: float
    sd_along_m: float
    sd_cross_m: float


@dataclass(frozen=True)
class PlanEvent:
    """A planning request, its result, its adoption or refusal, with what the planner was given."""

    t_ns: int
    request_id: int = field(metadata={**_ONE, "doc": "tags the request and its result"})
    event: PlanEventKind
    reason: PlanReason
    status: str = ""
    code: str = ""
    detail: str = ""
    duration_s: float = float("nan")
    p_hit: float = float("nan")
    cost_s: float = float("nan")
    iterations: int = field(default=0, metadata=_ONE)
    evaluations: int = field(default=0, metadata=_ONE)
    heuristic_weight: float = field(default=float("nan"), metadata={
        **_ONE, "doc": "weight of the search that ended the request: [planner] fallback_weight when the fallback "
                       "found the plan (NaN: not recorded)"})
    planning_time_s: float = float("nan")
    deadline_s: float = float("nan")
    adopt_at_ns: int = field(default=-1, metadata={"doc": "planned start time of the new plan (-1: unknown)"})
    start_x_m: float = float("nan")
    start_y_m: float = float("nan")
    start_heading_rad: float = float("nan")
    start_u_mps: float = float("nan")
    start_v_mps: float = float("nan")
    start_r_radps: float = float("nan")
    sigma0_diag: tuple[float, ...] = field(
        default=(), metadata={"unit": "SI^2 over error axes (u, v, r, x, y, psi)", "doc": "initial error covariance"})
    sigma0: tuple[float, ...] = field(
        default=(), metadata={"unit": "SI^2 over error axes (u, v, r, x, y, psi)",
                              "doc": "initial error covariance, all 36 entries row by row (replay)"})
    start_pose_error: tuple[float, ...] = field(
        default=(), metadata={"unit": "m, m, rad (x, y, psi in the first reference frame)",
                              "doc": "initial mean pose error (replay)"})
    goal_x_m: float = field(default=float("nan"), metadata={"doc": "the goal the planner was given (NaN: not recorded)"})
    goal_y_m: float = float("nan")
    goal_radius_m: float = float("nan")
    t0_abs_s: float = field(default=float("nan"), metadata={
        "doc": "the plan's start on the moving obstacles' clock (since the loop started; NaN: not recorded)"})
    maneuvers: tuple[ManeuverRecord, ...] = ()
    reference: tuple[ReferencePoint, ...] = ()
    envelope: tuple[EnvelopePoint, ...] = ()


@dataclass(frozen=True)
class ModeChange:
    """A mode or arming change, always with its reason."""

    t_ns: int
    old: str
    new: str
    reason: str
    armed: bool = False


@dataclass(frozen=True)
class ModeRefusalRecord:
    """A refused arming or mode request (autopilot.modes.ModeRefusal), with the mode and arming it left unchanged."""

    t_ns: int
    requested: str          # a mode name, "ARM" or "DISARM"
    refused_because: str
    reason: str             # the request's own reason ("ground station", "mission", ...)
    mode: str
    armed: bool = False
    source: str = ""


@dataclass(frozen=True)
class FailsafeEvent:
    """The active failsafe causes, the action or (while active) the reasons changed."""

    t_ns: int
    active: tuple[str, ...]
    raised: tuple[str, ...]
    cleared: tuple[str, ...]
    action: str
    reasons: str = ""


class MissionEventKind(enum.StrEnum):
    LOADED = "loaded"          # a mission was uploaded (`items` of them); its first item follows as CURRENT
    CURRENT = "current"        # item `seq` is the goal now (its position, acceptance radius and hold time)
    REACHED = "reached"        # the plan to item `seq` ended inside its circle
    COMPLETE = "complete"      # that was the last item
    CLEARED = "cleared"        # an empty upload stopped the mission
    REPLACED = "replaced"      # a fly-to goal replaced it


@dataclass(frozen=True)
class MissionEvent:
    """A step of an uploaded mission (autopilot.mission); -1 / NaN where the event has no item."""

    t_ns: int
    event: MissionEventKind
    seq: int = field(default=-1, metadata=_ONE)
    items: int = field(default=0, metadata={"unit": "1", "doc": "items in the mission"})
    x_m: float = float("nan")
    y_m: float = float("nan")
    radius_m: float = float("nan")
    hold_s: float = float("nan")


@dataclass(frozen=True)
class EstimatorStats:
    """The state estimator's measurement counters since the loop started, by sensor (gnss, heading, yaw_rate,
    nav): updates taken, rejected by the innovation gate, taken anyway after too many rejections in a row
    (`forced`, with P inflated), and dropped as older than the filter can run back (`too_old`)."""

    t_ns: int
    accepted: Mapping[str, int] = field(default_factory=dict, metadata=_ONE)
    rejected: Mapping[str, int] = field(default_factory=dict, metadata=_ONE)
    forced: Mapping[str, int] = field(default_factory=dict, metadata=_ONE)
    too_old: Mapping[str, int] = field(default_factory=dict, metadata=_ONE)


@dataclass(frozen=True)
class ThrusterStatusRecord:
    """A thruster status report (autopilot.messages.ThrusterStatus) as the loop read it, once per new report."""

    t_ns: int = field(metadata={"doc": "the control cycle that read the report"})
    status_t_ns: int = field(metadata={"doc": "when the report was received (the status's own t_ns, loop clock)"})
    thrust_n: float = field(metadata={"unit": "N", "doc": "thrust the thruster reports (negative: reverse)"})
    rpm: float = field(metadata={"unit": "rev/min", "doc": "propeller speed the thruster reports, signed like the "
                                                           "thrust"})
    azimuth_rad: float = field(metadata={"unit": "rad", "doc": "azimuth the thruster reports (0 pushes the hull "
                                                               "forward, clockwise positive)"})
    temperature_c: float = field(metadata={"unit": "degC", "doc": "motor temperature the thruster reports"})
    fault: str = field(metadata={"doc": "fault name (ThrusterFault, drivers/thruster.dbc VAL_ table): OK, OVERTEMP, "
                                        "..."})
    fault_code: int = field(metadata={"unit": "1", "doc": "fault code (0 OK)"})
    enabled: bool = field(metadata={"doc": "the thruster reports itself enabled"})
    cmd_azimuth_rad: float = field(default=float("nan"), metadata={
        "unit": "rad", "doc": "the azimuth of the last command put on the wire before the report (NaN: none yet)"})


TOPIC_CYCLE = "/riskpilot/cycle"
TOPIC_PLAN = "/riskpilot/plan"
TOPIC_MODE = "/riskpilot/mode"
TOPIC_MODE_REFUSAL = "/riskpilot/mode_refusal"
TOPIC_FAILSAFE = "/riskpilot/failsafe"
TOPIC_MISSION = "/riskpilot/mission"
TOPIC_THRUSTER_STATUS = "/riskpilot/thruster_status"   # ThrusterStatusRecord, once per new status report
TOPIC_ESTIMATOR = "/riskpilot/estimator"    # EstimatorStats, written with the link counters
# one LinkStats topic per port (autopilot.ports), written with the loop health and once more at stop: the
# counters run from when the link opened, so the last message of each topic is the whole run's
TOPIC_LINKS = {"gcs": "/riskpilot/link/gcs", "thruster": "/riskpilot/link/thruster", "state": "/riskpilot/link/state"}

TOPICS: dict[str, type] = {
    TOPIC_CYCLE: ControlCycle,
    TOPIC_PLAN: PlanEvent,
    TOPIC_MODE: ModeChange,
    TOPIC_MODE_REFUSAL: ModeRefusalRecord,
    TOPIC_FAILSAFE: FailsafeEvent,
    TOPIC_MISSION: MissionEvent,
    TOPIC_THRUSTER_STATUS: ThrusterStatusRecord,
}
