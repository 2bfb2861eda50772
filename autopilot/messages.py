"""Message types the onboard loop exchanges with its ports: frozen dataclasses, `t_ns` first, units in names.

Frames: local planar frame x north, y east (metres), heading clockwise from north (rad); body
velocities u forward, v starboard (m/s), r clockwise yaw rate (rad/s).  Every `t_ns` is from the
injected clock of the process that built the message (for received data: the time of receipt,
so `clock.now_ns() - msg.t_ns` is its age).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

# --------------------------------------------------------------------------------------------
# Thruster
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ThrusterCommand:
    """What was actually sent to the thruster after limits (or, on the device side, what it obeys).

    `limited` is True when the request was clamped (thrust, azimuth or a non-finite value);
    `sent` is False when the transport failed to put it on the wire (counted in the stats).
    """

    t_ns: int
    thrust_n: float
    azimuth_rad: float
    enable: bool
    limited: bool = False
    sent: bool = True


class ThrusterFault(enum.IntEnum):
    """Fault codes of the thruster controller (THRUSTER_STATUS Fault VAL_ table, drivers/thruster.dbc)."""

    OK = 0
    OVERTEMP = 1
    OVERCURRENT = 2
    STALL = 3
    CMD_TIMEOUT = 4
    CMD_INVALID = 5
    AZIMUTH_FAULT = 6
    UNDERVOLTAGE = 7

    def describe(self) -> str:
        """The fault as the ground station is told it, e.g. 'OVERTEMP (code 1)'."""
        return f"{self.name} (code {int(self)})"


@dataclass(frozen=True)
class ThrusterStatus:
    """Feedback from the thruster; `t_ns` is when it was received (use it for the age)."""

    t_ns: int
    thrust_n: float
    rpm: float
    azimuth_rad: float
    temperature_c: float
    fault: ThrusterFault = ThrusterFault.OK
    enabled: bool = False


@dataclass(frozen=True)
class ThrusterLimits:
    """Limits a thruster link clamps to (from the vessel's [thruster] section)."""

    max_thrust_n: float
    azimuth_limit_rad: float
    reverse_thrust: bool


# --------------------------------------------------------------------------------------------
# Navigation
# --------------------------------------------------------------------------------------------

NAV_STATE_AXES = ("x_m", "y_m", "heading_rad", "u_mps", "v_mps", "r_radps")


@dataclass(frozen=True)
class NavState:
    """Estimated vessel state from a navigation source.

    `covariance` is row-major over NAV_STATE_AXES (6x6, SI units squared), or None when the
    source gave none. `source_time_us` is the sender's own time stamp (not ours), for logs.
    """

    t_ns: int
    x_m: float
    y_m: float
    heading_rad: float
    u_mps: float
    v_mps: float
    r_radps: float
    covariance: tuple[tuple[float, ...], ...] | None = field(
        default=None, metadata={"unit": "SI^2", "doc": "6x6 over x_m, y_m, heading_rad, u_mps, v_mps, r_radps"})
    source_time_us: int = 0
    reset_counter: int = 0
    quality_pct: int = -1


@dataclass(frozen=True)
class GnssFix:
    """A raw position fix converted to the local frame (and the geodetic value it came from)."""

    t_ns: int
    x_m: float
    y_m: float
    lat_deg: float
    lon_deg: float
    horizontal_sd_m: float = float("nan")


@dataclass(frozen=True)
class HeadingMeasurement:
    """A raw heading (compass / dual-antenna GNSS / attitude) reading."""

    t_ns: int
    heading_rad: float
    sd_rad: float = float("nan")


@dataclass(frozen=True)
class YawRateMeasurement:
    """A raw yaw-rate (gyro) reading, clockwise positive."""

    t_ns: int
    r_radps: float
    sd_radps: float = float("nan")


SensorReading = GnssFix | HeadingMeasurement | YawRateMeasurement


# --------------------------------------------------------------------------------------------
# Ground station
# --------------------------------------------------------------------------------------------


class VehicleMode(enum.IntEnum):
    """Modes as MAVLink custom_mode numbers (ArduPilot Rover numbering, so GCSs show the names)."""

    MANUAL = 0
    HOLD = 4
    AUTO = 10
    RTL = 11
    GUIDED = 15


@dataclass(frozen=True)
class ArmCommand:
    """Arm (True) or disarm (False) request; `force` is MAVLink's 21196 magic (skip pre-arm checks)."""

    t_ns: int
    arm: bool
    force: bool = False


@dataclass(frozen=True)
class SetModeCommand:
    t_ns: int
    mode: VehicleMode


class GoalFrame(enum.StrEnum):
    """What a GoalCommand's x_m, y_m (and heading_rad) are measured from; the loop turns an offset into a position in
    the local frame with the vessel's estimated pose when it takes the goal (autopilot.gcs_commands)."""

    LOCAL = "local"                 # a position in the local frame (MAV_FRAME_LOCAL_NED)
    LOCAL_OFFSET = "local_offset"   # metres north and east of the vessel (MAV_FRAME_LOCAL_OFFSET_NED)
    BODY_OFFSET = "body_offset"     # metres forward and to starboard of the vessel, heading relative to its own
                                    # (MAV_FRAME_BODY_NED and MAV_FRAME_BODY_OFFSET_NED, which Rover takes alike)


class RefusalKind(enum.StrEnum):
    """What kind of refusal the loop made of a ground-station request (Refusal): the link answers by it."""

    ARMING = "arming"               # an arming request: a pre-arm check failed, or not in HOLD (ModeManager.arm)
    MODE = "mode"                   # a mode could not be entered (also a goal that enters GUIDED: DO_REPOSITION)
    GUIDED_ONLY = "guided_only"     # a guided-only goal outside GUIDED (GoalCommand.guided_only)
    NO_POSE = "no_pose"             # the vessel's position (or heading) is needed and not known yet: an offset goal
                                    # (GoalCommand.frame), set-home "here"


@dataclass(frozen=True)
class Refusal:
    """Why the loop refused a ground-station request (autopilot.gcs_commands; ports.GroundStationLink.command_result):
    its kind, which the link answers by (MAVLink: the COMMAND_ACK result, a SET_POSITION_TARGET_*'s counter), and one
    sentence for the ground station ("AUTO refused: AUTO needs the vessel armed")."""

    kind: RefusalKind
    text: str


@dataclass(frozen=True)
class GoalCommand:
    """A direct goal position (heading NaN: any), flown in AUTO or GUIDED (in RTL it switches to GUIDED): in the local
    frame, or with `frame` an offset from the vessel (GoalFrame).  As ArduPilot Rover's guided targets
    (autopilot.gcs_commands):
    `guided_only` (MAVLink's guided-mode go-to MISSION_ITEM current = 2, SET_POSITION_TARGET_*, DO_REPOSITION without
    its change-mode flag): refused, and recorded, unless the vessel is in GUIDED;
    `enter_guided` (DO_REPOSITION with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE): switch to GUIDED first, refused if the
    switch is.  `request` names it in a refusal ("SET_POSITION_TARGET_LOCAL_NED refused: needs GUIDED mode")."""

    t_ns: int
    x_m: float
    y_m: float
    heading_rad: float = float("nan")
    guided_only: bool = False
    enter_guided: bool = False
    request: str = "guided go-to"
    frame: GoalFrame = GoalFrame.LOCAL


@dataclass(frozen=True)
class MissionItem:
    """One waypoint of a mission, already converted to the local frame (part of MissionCommand)."""

    seq: int
    x_m: float
    y_m: float
    acceptance_radius_m: float = 0.0
    hold_s: float = 0.0


@dataclass(frozen=True)
class MissionCommand:
    """A complete mission uploaded by the ground station (replaces any previous one; empty = clear)."""

    t_ns: int
    items: tuple[MissionItem, ...]


@dataclass(frozen=True)
class MissionSetCurrent:
    """Fly on from mission item `seq` (MISSION_SET_CURRENT, MAV_CMD_DO_SET_MISSION_CURRENT): "go to waypoint N"."""

    t_ns: int
    seq: int


@dataclass(frozen=True)
class SetHomeCommand:
    """Move home, RTL's goal (MAV_CMD_DO_SET_HOME): to (x_m, y_m) in the local frame, or, with `current`,
    to the vessel's estimated position now."""

    t_ns: int
    x_m: float = float("nan")
    y_m: float = float("nan")
    current: bool = False


GcsCommand = ArmCommand | SetModeCommand | GoalCommand | MissionCommand | MissionSetCurrent | SetHomeCommand


class Severity(enum.IntEnum):
    """Status-text severity (MAV_SEVERITY numbering)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True)
class StatusText:
    """One status text for the ground station (a part of Telemetry, not stamped)."""

    text: str
    severity: Severity = Severity.INFO


@dataclass(frozen=True)
class Telemetry:
    """What the loop reports to the ground station each telemetry cycle.

    `status_texts` are the failsafe status transitions since the previous telemetry, oldest
    first, each to be said once (autopilot.status_texts: at most the newest 16;
    `status_texts_dropped` counts the older ones dropped since start); `plan` is the plan code
    string such as "c(cw)c(aw)", sent when it changes. `mission_seq` is the active mission item
    (-1: none); `reached_seq` the last item reached (-1: none).

    Health, for a ground station that connects after a failsafe was said (drivers/mavlink_health.py):
    `failsafes` are the failsafe causes active now, sorted (autopilot.failsafe.CAUSES), and
    `failsafe_action` the action they take after the fallback chain (an autopilot.failsafe.Action
    value, "none" when none is active); `prearm_ok` whether the pre-arm checks pass now (None: not
    known); `bounds` whether the scenario has operating bounds (the out_of_bounds geofence);
    `logging_ok` whether the log is being written (None: no recorder; autopilot.loop_records.LoggingHealth).
    """

    t_ns: int
    x_m: float
    y_m: float
    heading_rad: float
    u_mps: float = 0.0
    v_mps: float = 0.0
    r_radps: float = 0.0
    mode: VehicleMode = VehicleMode.HOLD
    armed: bool = False
    p_hit: float = float("nan")
    plan_duration_s: float = float("nan")
    plan: str = ""
    status_texts: tuple[StatusText, ...] = ()
    status_texts_dropped: int = field(default=0, metadata={"unit": "1"})
    mission_seq: int = -1
    reached_seq: int = -1
    thrust_n: float = 0.0
    azimuth_rad: float = 0.0
    battery_v: float = float("nan")
    home_x_m: float = float("nan")      # RTL's goal, where the vessel armed (NaN: not known)
    home_y_m: float = float("nan")
    failsafes: tuple[str, ...] = ()
    failsafe_action: str = "none"
    prearm_ok: bool | None = None
    bounds: bool = False
    logging_ok: bool | None = None


# --------------------------------------------------------------------------------------------
# Link health
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinkStats:
    """Counters of one link since it was opened; `rejected` counts by reason, e.g. "checksum".

    `last_rx_ns` is when the last valid message arrived (None: never); `last_heartbeat_ns` when the peer's last
    heartbeat did (None: none seen yet, or a link without heartbeats).  The failsafes take the heartbeat once one
    has been seen (a ground station that keeps sending other traffic after its heartbeat stopped is lost), else
    any valid message.
    """

    t_ns: int
    tx: int = field(default=0, metadata={"unit": "1"})
    rx: int = field(default=0, metadata={"unit": "1"})
    rejected: Mapping[str, int] = field(default_factory=dict, metadata={"unit": "1"})
    bus_errors: int = field(default=0, metadata={"unit": "1"})
    last_rx_ns: int | None = None
    last_heartbeat_ns: int | None = None

    @property
    def liveness_ns(self) -> int | None:
        """What the link-lost failsafes time out on (see the class doc)."""
        return self.last_heartbeat_ns if self.last_heartbeat_ns is not None else self.last_rx_ns

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())
