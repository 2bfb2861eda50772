"""Clamping a thruster setpoint to the vessel's limits and to what the wire format can carry. Pure."""

from __future__ import annotations

import math

from autopilot.messages import ThrusterLimits
from planner.geometry import wrap_pi
from planner.vessel import ThrusterParams


def limits_from_vessel(p: ThrusterParams) -> ThrusterLimits:
    return ThrusterLimits(
        max_thrust_n=p.max_thrust_n,
        azimuth_limit_rad=math.radians(p.azimuth_limit_deg),
        reverse_thrust=p.reverse_thrust,
    )


def clamp_setpoint(
    limits: ThrusterLimits,
    thrust_n: float,
    azimuth_rad: float,
    enable: bool,
    wire_max_thrust_n: float = math.inf,
    wire_max_azimuth_rad: float = math.pi,
) -> tuple[float, float, bool, bool]:
    """(thrust_n, azimuth_rad, enable, limited) within the limits.

    Thrust is clipped to [-max, max] (or [0, max] without reverse) and to the wire range;
    azimuth is wrapped to [-pi, pi) and clipped to +/- the azimuth limit and the wire range.
    A non-finite input gives zero thrust, disabled; a disabled command always carries zero thrust.
    """
    if not (math.isfinite(thrust_n) and math.isfinite(azimuth_rad)):
        return 0.0, 0.0, False, True
    limited = False
    hi = min(limits.max_thrust_n, wire_max_thrust_n)
    lo = -hi if limits.reverse_thrust else 0.0
    t = min(max(thrust_n, lo), hi)
    limited |= t != thrust_n
    a = wrap_pi(azimuth_rad)  # the same direction, not a limit
    a_max = min(limits.azimuth_limit_rad, wire_max_azimuth_rad)
    a2 = min(max(a, -a_max), a_max)
    limited |= a2 != a
    if not enable:
        t = 0.0
    return float(t), float(a2), bool(enable), bool(limited)
