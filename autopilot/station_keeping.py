"""Station keeping while holding (loiter, as ArduPilot Rover/boat LOITER): a PD on the earth-frame position
error outside a radius, turned into a body-frame force for the azimuth thruster. Pure: no I/O, no clock.

On entering the hold the executor latches the hold point p_h (the estimated position then, or the plan's
end when a plan completes).  Each cycle, with p the estimated position, psi the heading and nu = [u, v, r]
the body velocity over ground:

    tau_stop = -K_e nu                      trim 'e''s velocity-only LQR (the plain 'stop' hold): damps u, v, r
    d = p - p_h,  excess = |d| - r_hold,  v_e = R(psi) [u, v]                              (earth frame)
    F_e = 0                                                             if excess <= 0 (inside the radius)
    F_e = -k_p excess d / |d| - w k_d v_e,  w = min(excess / r_hold, 1)  otherwise           (N)
    |F_e| limited to F_max (direction kept);   tau = tau_stop + R(psi)' F_e                 (body frame)

So the derivative action is the trim-'e' LQR (designed with the [lqr] weights; it also damps the yaw rate,
which a pure earth-frame term cannot see), stiffened outside the radius by k_d (faded in over one radius,
so that the force is continuous at the circle); the proportional action is k_p on the distance beyond
the radius.  Inside the radius the hold is exactly the plain stop: the vessel is brought to rest and
then drifts (thrust small, only what damps the wave-induced motion); outside it the proportional term
pushes it back, so against a steady drift force F_w it settles about F_w / k_p beyond the radius.
The heading is free: one thruster aft of the centre of gravity cannot hold a heading and a position at
once (its lateral force also yaws the hull), so the force is recomputed in the body frame every cycle
and the hull weathervanes stern-first into the push, the stable orientation for a force acting at the
stern.  The allocator then points the azimuth thruster along tau within its azimuth range, slew rate
and thrust limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class StationKeeper:
    """The position part of the hold controller (see the module docstring); built from [loop] hold_*."""

    radius_m: float          # r_hold: no position feedback inside this distance of the hold point
    kp_n_per_m: float        # k_p on the distance beyond the radius
    kd_n_s_per_m: float      # extra k_d on the velocity over ground (on top of trim e's LQR)
    max_force_n: float       # F_max: magnitude limit of F_e

    def force(self, pos: FloatArray, psi: float, nu: FloatArray, hold_xy: FloatArray) -> FloatArray:
        """R(psi)' F_e: the body-frame force [F_x, F_y] (N) that pushes the vessel at `pos` (heading `psi`, body
        velocity `nu`) back towards `hold_xy`; the executor adds trim e's damping."""
        c, s = math.cos(psi), math.sin(psi)
        dx, dy = float(pos[0]) - float(hold_xy[0]), float(pos[1]) - float(hold_xy[1])
        dist = math.hypot(dx, dy)
        excess = dist - self.radius_m
        if not (excess > 0.0 and dist > 0.0):
            return np.zeros(2)                    # inside the radius: trim e's damping alone
        u, v = float(nu[0]), float(nu[1])
        w = 1.0 if self.radius_m <= 0.0 else min(excess / self.radius_m, 1.0)
        fx = -self.kp_n_per_m * excess * dx / dist - w * self.kd_n_s_per_m * (c * u - s * v)
        fy = -self.kp_n_per_m * excess * dy / dist - w * self.kd_n_s_per_m * (s * u + c * v)
        mag = math.hypot(fx, fy)
        if mag > self.max_force_n:
            fx, fy = fx * self.max_force_n / mag, fy * self.max_force_n / mag
        return np.array([c * fx + s * fy, -s * fx + c * fy])
