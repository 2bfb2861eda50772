"""Failsafe SLOW's trims: SlowFlight (the speed fraction and the trim library designed for the scaled grid)
and scaled_vessel.  Pure: no I/O, no clock.

Slowed flight (failsafe SLOW, `PlanExecutor.step(..., slow=True)`): the same plan flown at s = SlowFlight.scale of
its speed, by *time dilation* of the reference.  Each maneuver's reference is a function of its
local time tau (p(tau), psi(tau): Maneuver.reference); the executor keeps a plan clock that advances at rate s
instead of 1, so the reference pose moves along exactly the same path at s times the speed, and its
velocity is s nu_r.  Straight legs keep their line; a turn of (U, R) becomes (sU, sR), whose radius
|(u, v)| / r is unchanged, so the geometry the planner checked against the obstacles is the
geometry flown.  The tracking setpoint is s nu_r; the feed-forward tau_ss, the steady state nu_ss and
the LQR gain K come from a second trim library designed once for the scaled grid (trims.speed_mps
and yaw_rate_deg_s times s, SlowFlight.build), so the controller is linearised where the vessel
actually is; e_off is taken against s nu_r, so the velocity term drives nu to the slow trim's own
steady state (its sideslip differs from s v_ss(U, R) by a few mm/s; the position feedback absorbs the
< 1 cm difference in turning radius).  Termination rules are geometric (crossing line, end heading)
and keep working; timed trims end on the plan clock, so they last T / s; the give-up time likewise.
Entering or leaving SLOW changes only the clock's rate, never its value, so the reference pose is
continuous (its velocity steps between nu_r and s nu_r and the LQR absorbs the step).  Why not simply
scale the speed setpoint: with the reference still advancing at full speed the vessel would fall
behind it, the along-track error would grow without bound and the LQR would fight the slow-down.
The planner's predicted band is for full-speed flight, so `band()` is None while slowed (no band
replans, no band in the record); the start state of a replan requested while slowed carries the
actual velocity (e against s nu_r), which the planner re-expresses against its own trims.

The plan clock, the dilated reference and the tracking against s nu_r are autopilot.executor.PlanExecutor's;
this module only designs what they use.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from planner.trims import TrimLibrary
from planner.vessel import VesselConfig


def scaled_vessel(cfg: VesselConfig, scale: float) -> VesselConfig:
    """The vessel config with its trim grid scaled: speed_mps and yaw_rate_deg_s times `scale` (same radii)."""
    trims = dataclasses.replace(cfg.trims, speed_mps=cfg.trims.speed_mps * scale,
                                yaw_rate_deg_s=cfg.trims.yaw_rate_deg_s * scale)
    return dataclasses.replace(cfg, trims=trims)


@dataclass(frozen=True)
class SlowFlight:
    """Failsafe SLOW: the plan's reference clock runs at `scale`; `trims` are designed for the scaled grid."""

    scale: float
    trims: TrimLibrary

    @staticmethod
    def build(trims: TrimLibrary, scale: float) -> SlowFlight:
        """Design the scaled library once (about 0.15 s); scale 1 reuses `trims`."""
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"slow speed fraction must be in (0, 1], got {scale!r}")
        return SlowFlight(scale, trims if scale == 1.0 else TrimLibrary(scaled_vessel(trims.cfg, scale)))
