"""What the onboard loop (autopilot.loop) records: the topics it registers, and per control cycle the thruster's new
status reports, failsafe changes, plan events, mode changes and refusals and the ControlCycle; the links' and the
estimator's counters with each loop-health tick.  Writes through the loop's sink, in the loop's order; no I/O of its own.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from autopilot.clock import Clock
from autopilot.estimator import StateEstimator
from autopilot.executor import PlanExecutor, Tracking
from autopilot.failsafe import FailsafeDecision
from autopilot.messages import LinkStats, NavState, ThrusterCommand, ThrusterFault, ThrusterStatus
from autopilot.modes import ModeManager
from autopilot.ports import GroundStationLink, StateSource, ThrusterLink
from autopilot.recorder_status import RecorderState
from autopilot.records import (
    TOPIC_ESTIMATOR,
    TOPIC_FAILSAFE,
    TOPIC_LINKS,
    TOPIC_MODE,
    TOPIC_MODE_REFUSAL,
    TOPIC_PLAN,
    TOPIC_THRUSTER_STATUS,
    TOPICS,
    ControlCycle,
    ErrorVector,
    EstimatedState,
    EstimatorStats,
    FailsafeEvent,
    ModeChange,
    ModeRefusalRecord,
    ReferenceState,
    ThrusterStatusRecord,
)
from autopilot.replan_manager import ReplanManager
from autopilot.scheduler import LoopHealth

TOPIC_HEALTH = "/riskpilot/health"
_UPPER = np.triu_indices(6)

Port = GroundStationLink | ThrusterLink | StateSource


def register_topics(recorder: object) -> None:
    """Register every topic the loop writes, with its record type, on the MCAP recorder."""
    for topic, cls in TOPICS.items():
        recorder.register(topic, cls)  # type: ignore[attr-defined]
    recorder.register(TOPIC_HEALTH, LoopHealth)  # type: ignore[attr-defined]
    for topic in TOPIC_LINKS.values():
        recorder.register(topic, LinkStats)  # type: ignore[attr-defined]
    recorder.register(TOPIC_ESTIMATOR, EstimatorStats)  # type: ignore[attr-defined]


class CycleRecorder:
    """The loop's records, built from its parts and written through `write` (the loop's sink).  It remembers what
    was already written: the last thruster status report, the mode changes and refusals."""

    def __init__(self, write: Callable[[str, object], None], clock: Clock, modes: ModeManager, manager: ReplanManager,
                 executor: PlanExecutor, estimator: StateEstimator, band_k_sigma: float, links: bool) -> None:
        self._write = write
        self.clock, self.modes, self.manager, self.executor, self.estimator = clock, modes, manager, executor, estimator
        self.band_k_sigma = band_k_sigma
        self.record_links = links           # the links' counters are read only when there is a recorder
        self._modes_seen = len(modes.history)
        self._refusals_seen = len(modes.refusals)
        self._status_t: int | None = None   # the t_ns of the last thruster status recorded

    def thruster_status(self, t_ns: int, status: ThrusterStatus | None, az_on_wire: float) -> None:
        """A new report (a t_ns not seen before) on /riskpilot/thruster_status, with the azimuth commanded before it."""
        if status is not None and status.t_ns != self._status_t:
            self._status_t = status.t_ns
            fault = ThrusterFault(status.fault)
            self._write(TOPIC_THRUSTER_STATUS, ThrusterStatusRecord(
                t_ns, status.t_ns, status.thrust_n, status.rpm, status.azimuth_rad, status.temperature_c, fault.name,
                int(fault), bool(status.enabled), az_on_wire))

    def failsafe(self, t_ns: int, prev: FailsafeDecision | None, d: FailsafeDecision) -> None:
        """A failsafe event when the active set, the action or (while active) the reason changed since `prev`: a new
        fault code of an active thruster_fault is recorded as it is said to the ground station (autopilot.status_texts)."""
        if d.changed or (prev is not None and (prev.action != d.action or (d.active and prev.reason != d.reason))):
            self._write(TOPIC_FAILSAFE, FailsafeEvent(t_ns, tuple(sorted(d.active)), tuple(sorted(d.newly_raised)),
                                                      tuple(sorted(d.newly_cleared)), d.action.value, d.reason))

    def cycle(self, t_ns: int, cycle: int, nav: NavState | None, tr: Tracking, fx: float, fy: float,
              achieved: tuple[float, float], sent: ThrusterCommand, d: FailsafeDecision, lateness: int, compute: int,
              gcs_rx: int | None) -> ControlCycle:
        """Write the cycle's plan events, mode changes and refusals; build its ControlCycle (the loop writes it)."""
        for ev in self.manager.events:
            self._write(TOPIC_PLAN, ev)
        self.manager.events.clear()
        modes = self.modes
        hist = modes.history
        for mc in hist[self._modes_seen:]:
            self._write(TOPIC_MODE, ModeChange(mc.t_ns, mc.old.name, mc.new.name, mc.reason, mc.new_armed))
        self._modes_seen = len(hist)
        refusals = modes.refusals
        for mr in refusals[self._refusals_seen:]:
            self._write(TOPIC_MODE_REFUSAL, ModeRefusalRecord(mr.t_ns, mr.requested, mr.refused_because, mr.reason,
                                                              modes.mode.name, modes.armed, mr.source))
        self._refusals_seen = len(refusals)
        if nav is not None:
            cov = () if nav.covariance is None else tuple(float(v) for v in np.asarray(nav.covariance)[_UPPER])
            state = EstimatedState(nav.x_m, nav.y_m, nav.heading_rad, nav.u_mps, nav.v_mps, nav.r_radps, cov)
        else:
            state = EstimatedState(*(math.nan,) * 6)
        last_in = self.estimator.last_input_ns
        band = self.executor.band()
        m = tr.maneuver
        off = band is not None and self.executor.off_band(tr.e, self.band_k_sigma)
        return ControlCycle(
            t_ns=t_ns, cycle=cycle, mode=modes.mode.name, armed=modes.armed, state=state,
            state_age_ns=-1 if last_in is None else t_ns - last_in, gcs_age_ns=-1 if gcs_rx is None else t_ns - gcs_rx,
            plan_id=tr.plan_id, plan_t_s=tr.plan_t_s, maneuver_index=tr.index,
            maneuver_letter="" if m is None else m.letter, maneuver_kind="hold" if m is None else m.kind,
            maneuver_t_s=tr.local_s,
            reference=ReferenceState(float(tr.ref[0]), float(tr.ref[1]), float(tr.ref[2]), float(tr.nu_r[0]),
                                     float(tr.nu_r[1]), float(tr.nu_r[2])),
            error=ErrorVector.of(tr.e),
            predicted_mean=ErrorVector.of(band.mean) if band is not None else ErrorVector(*(math.nan,) * 6),
            predicted_sd=ErrorVector.of(band.sd) if band is not None else ErrorVector(*(math.nan,) * 6),
            off_band=off, force_x_n=fx, force_y_n=fy, achieved_x_n=achieved[0], achieved_y_n=achieved[1],
            cmd_thrust_n=sent.thrust_n, cmd_azimuth_rad=sent.azimuth_rad,
            cmd_enable=sent.enable, cmd_limited=sent.limited, cmd_sent=sent.sent,
            failsafes=",".join(sorted(d.active)), failsafe_action=d.action.value, speed_scale=tr.speed_scale,
            lateness_ns=lateness, compute_ns=compute)

    def links(self, ports: dict[str, Port]) -> None:
        """Each port's LinkStats (tx, rx, rejections by reason, bus errors) on its /riskpilot/link/* topic (`ports` by
        TOPIC_LINKS name), and the estimator's measurement counters on /riskpilot/estimator."""
        if not self.record_links:
            return
        for name, port in ports.items():
            self._write(TOPIC_LINKS[name], port.stats())
        e = self.estimator
        self._write(TOPIC_ESTIMATOR, EstimatorStats(self.clock.now_ns(), dict(e.accepted), dict(e.rejected),
                                                    dict(e.forced), dict(e.too_old)))


LOGGING_BAD_S = 5.0     # s: the log reads unhealthy this long after its last refused or failed message


class LoggingHealth:
    """Whether the log is being written, for the ground station (Telemetry.logging_ok; SYS_STATUS's LOGGING bit): None
    without a recorder (or one that cannot say), False while it has failed or stopped, and for LOGGING_BAD_S after a
    message was refused (queue full, logging stopped), could not be encoded or met a write error; True otherwise.
    `recorder.health()` is a lock-free snapshot (autopilot.recorder.Recorder.health)."""

    def __init__(self, recorder: object | None) -> None:
        self._health = getattr(recorder, "health", None)
        self._losses = 0
        self._bad_until_ns: int | None = None

    def ok(self, t_ns: int) -> bool | None:
        if self._health is None:
            return None
        h = self._health()
        losses = h.dropped + h.encode_errors + h.write_errors
        if losses > self._losses:
            self._losses = losses
            self._bad_until_ns = t_ns + round(LOGGING_BAD_S * 1e9)
        recent = self._bad_until_ns is not None and t_ns < self._bad_until_ns
        return h.state in (RecorderState.IDLE, RecorderState.RECORDING) and not recent
