"""The conditions of the failsafe causes (autopilot.failsafe) from what the loop observes, with the [failsafe]
thresholds: input ages (stale_state, position_lost, gcs_lost, thruster_lost), the plan's P(hit) (risk_over_budget),
the thruster's azimuth reports against the commands (azimuth_stuck) and the loop's deadline misses (loop_overrun);
`cycle_conditions` gathers one control cycle's.  Pure: times are given.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping

import numpy as np

from autopilot.failsafe import FailsafeConfig, _ns
from autopilot.messages import NavState, ThrusterFault, ThrusterStatus
from planner.geometry import point_in_polygon, wrap_pi


def input_stale(t_ns: int, last_ns: int | None, limit_s: float) -> bool:
    """No input accepted (None) or the last one more than limit_s before t_ns: the failsafes' timeouts and the
    pre-arm freshness checks (autopilot.loop) alike."""
    return last_ns is None or t_ns - last_ns > _ns(limit_s)


def link_conditions(cfg: FailsafeConfig, t_ns: int, state_ns: int | None, gcs_ns: int | None,
                    thruster_ns: int | None, position_ns: int | None) -> dict[str, bool]:
    """stale_state / position_lost / gcs_lost / thruster_lost from the time of the last accepted input of each
    (None: never).  position_lost is the loss of a position once had: before the first one the pre-arm check
    `position_fresh` refuses arming instead (a boat waiting for its first fix is not in a failsafe)."""
    lost = position_ns is not None and input_stale(t_ns, position_ns, cfg.position_lost_s)
    return {"stale_state": input_stale(t_ns, state_ns, cfg.stale_state_s), "position_lost": lost,
            "gcs_lost": input_stale(t_ns, gcs_ns, cfg.gcs_lost_s),
            "thruster_lost": input_stale(t_ns, thruster_ns, cfg.thruster_lost_s)}


def risk_condition(cfg: FailsafeConfig, p_hit: float) -> bool:
    """risk_over_budget: the plan's predicted P(collision) exceeds the budget (NaN: unknown counts as over)."""
    return not (p_hit <= cfg.risk_budget)


class AzimuthFollow:
    """azimuth_stuck: does the thruster's reported azimuth follow the commands?

    The azimuth a healthy thruster would report is modelled as a slew-rate-limited follower of the command: from the
    first report, at each new report it moves towards the azimuth commanded before it by at most the slew rate
    ([thruster] azimuth_rate_deg_s) times the time since the previous report, within the azimuth range (the shorter
    way round for a full-circle thruster, as autopilot.allocation turns it).  The condition is the reported azimuth
    more than `azimuth_stuck_tolerance_deg` from it, so a command that jumps (a reversal) is given the time the slew
    needs, and the debounce (azimuth_stuck_s) starts when even that time is over.  The azimuth is commanded every
    cycle, thrust enabled or not, and the thruster is expected to steer to it (as the drivers' devices and the
    simulator do).  Pure (times are the reports' own)."""

    def __init__(self, tolerance_deg: float, rate_deg_s: float, azimuth_limit_deg: float) -> None:
        self.tolerance_rad = math.radians(tolerance_deg)
        self.rate_radps = math.radians(rate_deg_s)
        self.full_circle = azimuth_limit_deg >= 180.0
        self.limit_rad = math.radians(min(azimuth_limit_deg, 180.0))
        self.expected_rad = math.nan        # where a healthy thruster would be (NaN: not yet known)
        self.error_rad = 0.0                # |reported - expected| at the last report
        self._t_ns: int | None = None

    def _delta(self, a: float, b: float) -> float:
        return wrap_pi(a - b) if self.full_circle else a - b

    def update(self, status_t_ns: int, reported_rad: float, commanded_rad: float) -> bool | None:
        """Feed a status report (its receipt time, its azimuth) and the azimuth commanded before it (NaN: none yet).
        True while the report is off by more than the tolerance; None for a report already fed (no news)."""
        if status_t_ns == self._t_ns:
            return None
        if not math.isfinite(reported_rad):
            return False
        if self._t_ns is None or not math.isfinite(self.expected_rad) or not math.isfinite(commanded_rad):
            self.expected_rad, self._t_ns, self.error_rad = reported_rad, status_t_ns, 0.0    # seeded: no judgement
            return False
        step = self.rate_radps * max(status_t_ns - self._t_ns, 0) * 1e-9
        self._t_ns = status_t_ns
        d = self._delta(commanded_rad, self.expected_rad)
        e = self.expected_rad + min(max(d, -step), step)
        self.expected_rad = wrap_pi(e) if self.full_circle else min(max(e, -self.limit_rad), self.limit_rad)
        self.error_rad = abs(self._delta(reported_rad, self.expected_rad))
        return self.error_rad > self.tolerance_rad


class MissWindow:
    """loop_overrun: at least `loop_overrun_misses` deadline misses within the last window."""

    def __init__(self, cfg: FailsafeConfig) -> None:
        self.limit = cfg.loop_overrun_misses
        self.window_ns = _ns(cfg.loop_overrun_window_s)
        self._samples: deque[tuple[int, int]] = deque()

    def update(self, t_ns: int, total_misses: int) -> bool:
        """Feed the loop's cumulative miss count (LoopHealth.misses); True while the window holds too many."""
        self._samples.append((t_ns, total_misses))
        while len(self._samples) > 1 and t_ns - self._samples[1][0] >= self.window_ns:
            self._samples.popleft()
        return total_misses - self._samples[0][1] >= self.limit


def cycle_conditions(cfg: FailsafeConfig, t_ns: int, *, nav: NavState | None, state_ns: int | None,
                     position_ns: int | None, gcs_ns: int | None, status: ThrusterStatus | None,
                     azimuth: AzimuthFollow, az_on_wire: float, planner: Mapping[str, bool], bounds: np.ndarray | None,
                     overrun: bool, details: dict[str, str]) -> dict[str, bool]:
    """One control cycle's failsafe conditions: the link timeouts (`link_conditions`), thruster_fault from the status,
    azimuth_stuck (`azimuth` fed the status and the azimuth last put on the wire), the planner's conditions, out_of_bounds
    of the estimate and loop_overrun (as the health task last found it).  `details` gets what names a cause's
    condition (the thruster's fault)."""
    conds = link_conditions(cfg, t_ns, state_ns, gcs_ns, None if status is None else status.t_ns, position_ns)
    fault = ThrusterFault.OK if status is None else ThrusterFault(status.fault)
    conds["thruster_fault"] = fault is not ThrusterFault.OK
    if fault is not ThrusterFault.OK:
        details["thruster_fault"] = fault.describe()
    # a new report is judged against the azimuth commanded before it; no news keeps the last judgement
    stuck = False if status is None else azimuth.update(status.t_ns, status.azimuth_rad, az_on_wire)
    if stuck is not None:
        conds["azimuth_stuck"] = stuck
    conds.update(planner)
    conds["out_of_bounds"] = bool(nav is not None and bounds is not None
                                  and not point_in_polygon(np.array([nav.x_m, nav.y_m]), bounds))
    conds["loop_overrun"] = overrun
    return conds
