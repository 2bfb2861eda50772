"""Thruster allocation: a body force request (Fx, Fy) -> (thrust_n, azimuth_rad) within the limits. Pure.

One azimuthing thruster produces F = T [cos a, sin a] (body frame, a = 0 pushes forward).  The
request is met in direction first: the target azimuth a* = atan2(Fy, Fx) (or a* + pi with negative
thrust when reverse thrust is allowed and that is the shorter slew, so that a force reversal never
costs a 180 deg slew).  The commanded azimuth moves towards a* by at most `rate * dt` per cycle
(the thruster's own slew limit, so the command is one the actuator can follow), stays inside the
azimuth range, and the thrust is the projection of the request onto the commanded direction,
T = clip(F . [cos a, sin a], T_min, T_max), i.e. the least-squares best force in that direction.
`Allocation.force_*` is the force this command produces once the thrust lag has settled: what the
estimator predicts with and what the log shows beside the request.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.geometry import wrap_pi
from planner.vessel import ThrusterParams

DEADBAND_N = 1e-3   # below this request the azimuth is left where it is (no slewing for nothing)


@dataclass(frozen=True)
class Allocation:
    thrust_n: float        # signed; negative only with reverse thrust
    azimuth_rad: float
    force_x_n: float       # body force this command produces
    force_y_n: float
    limited: bool          # the request could not be met exactly (thrust, range or slew)


class Allocator:
    """Stateful allocator: remembers the last commanded azimuth for the slew limit."""

    def __init__(self, p: ThrusterParams, azimuth_rad: float = 0.0) -> None:
        self.max_thrust_n = float(p.max_thrust_n)
        self.min_thrust_n = -self.max_thrust_n if p.reverse_thrust else 0.0
        self.full_circle = p.azimuth_limit_deg >= 180.0
        self.azimuth_limit_rad = math.radians(min(p.azimuth_limit_deg, 180.0))
        self.rate_radps = math.radians(p.azimuth_rate_deg_s)
        self.reverse = bool(p.reverse_thrust)
        self.azimuth_rad = float(azimuth_rad)

    def reset(self, azimuth_rad: float) -> None:
        """Re-seed the slew limit from the thruster's reported azimuth."""
        if math.isfinite(azimuth_rad):
            self.azimuth_rad = float(azimuth_rad)

    def _delta(self, target: float) -> float:
        return wrap_pi(target - self.azimuth_rad) if self.full_circle else target - self.azimuth_rad

    def _in_range(self, a: float) -> float:
        if self.full_circle:
            return wrap_pi(a)
        return min(max(a, -self.azimuth_limit_rad), self.azimuth_limit_rad)

    def allocate(self, fx_n: float, fy_n: float, dt_s: float) -> Allocation:
        """Command for one cycle of dt_s seconds (see the module docstring)."""
        if not (math.isfinite(fx_n) and math.isfinite(fy_n)):
            return Allocation(0.0, self.azimuth_rad, 0.0, 0.0, True)
        mag = math.hypot(fx_n, fy_n)
        a0 = self.azimuth_rad
        if mag < DEADBAND_N:
            target = a0
        else:
            fwd = math.atan2(fy_n, fx_n)
            candidates = [self._in_range(fwd)]
            if self.reverse:
                candidates.append(self._in_range(wrap_pi(fwd + math.pi)))
            # the shortest slew; on a tie the forward direction
            target = min(candidates, key=lambda a: abs(self._delta(a)))
        d = self._delta(target)
        max_step = self.rate_radps * max(dt_s, 0.0)
        step = min(max(d, -max_step), max_step)
        a = self._in_range(a0 + step)
        ca, sa = math.cos(a), math.sin(a)
        along = fx_n * ca + fy_n * sa
        thrust = min(max(along, self.min_thrust_n), self.max_thrust_n)
        self.azimuth_rad = a
        fx, fy = thrust * ca, thrust * sa
        limited = math.hypot(fx - fx_n, fy - fy_n) > 1e-9 * max(1.0, mag)
        return Allocation(thrust, a, fx, fy, limited)


def produced_force(thrust_n: float, azimuth_rad: float) -> tuple[float, float]:
    """Body force of a thrust/azimuth pair (e.g. the command actually sent after the link clamped it)."""
    return thrust_n * math.cos(azimuth_rad), thrust_n * math.sin(azimuth_rad)
