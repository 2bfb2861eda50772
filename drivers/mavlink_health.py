"""What SYS_STATUS and HEARTBEAT say of the vessel's health: the loop's Telemetry as MAV_SYS_STATUS_* bits and a
MAV_STATE, as ArduPilot Rover reports them (docs/drivers.md, "Health in SYS_STATUS and HEARTBEAT").  Pure: no I/O.

A bit is *present* when the vessel has that part, *enabled* when it is in use, *healthy* when present and no active
failsafe cause of its own says otherwise.  Causes without a sensor of their own (gcs_lost, the planner's, loop_overrun)
set no bit; the heartbeat's CRITICAL says they stop or hold the vessel.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.failsafe import Action
from autopilot.messages import Telemetry

GPS = mavlink2.MAV_SYS_STATUS_SENSOR_GPS
AHRS = mavlink2.MAV_SYS_STATUS_AHRS
MOTOR_OUTPUTS = mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
GEOFENCE = mavlink2.MAV_SYS_STATUS_GEOFENCE
PREARM_CHECK = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
LOGGING = mavlink2.MAV_SYS_STATUS_LOGGING

# each bit and the failsafe causes (autopilot.failsafe.CAUSES) that make it unhealthy while active
UNHEALTHY_WHEN: dict[int, frozenset[str]] = {
    GPS: frozenset({"position_lost"}),
    AHRS: frozenset({"stale_state"}),
    MOTOR_OUTPUTS: frozenset({"thruster_lost", "thruster_fault", "azimuth_stuck"}),
    GEOFENCE: frozenset({"out_of_bounds"}),
}
ALWAYS_PRESENT = GPS | AHRS | MOTOR_OUTPUTS     # present and enabled whenever the loop reports
# the failsafe actions that stop or hold the vessel (Telemetry.failsafe_action is their value): CRITICAL while armed
STOPPING_ACTIONS: frozenset[str] = frozenset({Action.HOLD, Action.ZERO_THRUST, Action.DISARM})


@dataclass(frozen=True)
class SensorFlags:
    """SYS_STATUS's onboard_control_sensors_present / _enabled / _health."""

    present: int = 0
    enabled: int = 0
    health: int = 0


def sensor_flags(tel: Telemetry | None, stalled: bool = False) -> SensorFlags:
    """The SYS_STATUS bits of the loop's latest telemetry (None: the loop has not reported, nothing is known: 0s).

    GPS, AHRS, MOTOR_OUTPUTS: always present and enabled (no safety switch: ArduPilot enables the motor outputs unless
    one is set to disarmed).  GEOFENCE: present and enabled when the scenario has bounds (or out_of_bounds is active).
    PREARM_CHECK: present and enabled when the loop says whether its checks pass; healthy when armed or they pass.
    LOGGING: present and enabled when the loop has a recorder (`logging_ok` not None); healthy while it writes.
    A bit is healthy when none of its UNHEALTHY_WHEN causes is active.  While the loop has stopped reporting
    (`stalled`, as the heartbeat's CRITICAL) no bit is healthy: its last telemetry no longer says how the vessel is."""
    if tel is None:
        return SensorFlags()
    active = frozenset(tel.failsafes)
    present = ALWAYS_PRESENT
    if tel.bounds or "out_of_bounds" in active:
        present |= GEOFENCE
    health = 0
    for bit, causes in UNHEALTHY_WHEN.items():
        if present & bit and not causes & active:
            health |= bit
    if tel.prearm_ok is not None:
        present |= PREARM_CHECK
        if tel.armed or tel.prearm_ok:
            health |= PREARM_CHECK
    if tel.logging_ok is not None:
        present |= LOGGING
        if tel.logging_ok:
            health |= LOGGING
    return SensorFlags(present, present, 0 if stalled else health)


def system_status(tel: Telemetry | None, armed: bool, stalled: bool) -> int:
    """HEARTBEAT's system_status: CRITICAL when the loop stopped reporting (`stalled`), or while `armed` with an active
    failsafe whose action stops or holds the vessel (STOPPING_ACTIONS; Rover is CRITICAL while a failsafe is
    triggered); else ACTIVE when armed, STANDBY when not.  Never EMERGENCY (docs/drivers.md says why)."""
    if stalled:
        return int(mavlink2.MAV_STATE_CRITICAL)
    if armed and tel is not None and tel.failsafes and tel.failsafe_action in STOPPING_ACTIONS:
        return int(mavlink2.MAV_STATE_CRITICAL)
    return int(mavlink2.MAV_STATE_ACTIVE if armed else mavlink2.MAV_STATE_STANDBY)
