"""`riskpilot log summary`: what happened in one mission, computed in one streaming pass, memory-flat.

Cycles are gathered in batches and reduced with numpy into fixed-size accumulators
(`logs_tools.summary_cycles`), so a one-hour 50 Hz log needs no more memory than a one-minute one.
Event lists (plans, modes, failsafes, cycle gaps) are kept up to `max_events` entries each and
counted beyond.  Times in the result are seconds from the first message of the log.
"""

from __future__ import annotations

import math
from typing import Any

from autopilot.records import (
    TOPIC_CYCLE,
    TOPIC_ESTIMATOR,
    TOPIC_FAILSAFE,
    TOPIC_MISSION,
    TOPIC_MODE,
    TOPIC_MODE_REFUSAL,
    TOPIC_PLAN,
    TOPIC_THRUSTER_STATUS,
)
from logs_tools.logfile import LogFile
from logs_tools.progress import Progress
from logs_tools.summary_cycles import CycleStats
from logs_tools.summary_events import (
    ESTIMATOR_COUNTS,
    LINK_FIELDS,
    RECORDER_FIELDS,
    PlanRequests,
    ThrusterStatuses,
    Timeline,
    estimator_section,
    health_record,
    links_section,
    rounded,
)
from logs_tools.typed import RecordFields, cycle_decoder, missing_note

# the onboard loop's topics (autopilot.records)
CYCLE_TOPIC, PLAN_TOPIC, MODE_TOPIC, FAILSAFE_TOPIC, MISSION_TOPIC, ESTIMATOR_TOPIC = (
    TOPIC_CYCLE, TOPIC_PLAN, TOPIC_MODE, TOPIC_FAILSAFE, TOPIC_MISSION, TOPIC_ESTIMATOR)

_r = rounded


class Summariser:
    """Feeds on decoded messages (`cycle`, `plan`, `mode`, `failsafe`, `other`); `result()` at the end."""

    def __init__(self, world: Any = None, period_ns: int | None = None, budget_ns: int | None = None,
                 near_miss_m: float = 0.1, max_events: int = 200, fields: RecordFields | None = None) -> None:
        self.fields = fields or RecordFields()      # reads the records' fields, counts the missing ones
        self.world = world
        self.max_events = max_events
        self.t0: int | None = None
        self.cycles = CycleStats(self._rel, world, period_ns, budget_ns, near_miss_m, max_events, self.fields)
        self.plans = PlanRequests(max_events, self.fields)
        self.timeline = Timeline(self._rel, max_events, self.fields)
        self.thruster = ThrusterStatuses(self._rel, max_events, self.fields)
        self.links: dict[str, dict[str, Any]] = {}
        self.health: dict[str, Any] | None = None
        self.recorder: dict[str, Any] | None = None
        self.estimator: dict[str, Any] | None = None     # the last EstimatorStats (its counters run from the start)

    def _rel(self, t_ns: int) -> float:
        return (t_ns - (self.t0 or 0)) * 1e-9

    # --- feeding -----------------------------------------------------------------------------
    def start_at(self, t_ns: int) -> None:
        if self.t0 is None:
            self.t0 = t_ns

    def cycle_lite(self, c: Any) -> None:
        """A cycle decoded by logs_tools.typed.CycleLite (attributes instead of keys)."""
        self.cycles.cycle_lite(c)

    def cycle(self, d: dict[str, Any]) -> None:
        """A cycle decoded as a dict (without msgspec): the fields CycleLite has, read through RecordFields."""
        self.cycles.cycle(d)

    def plan(self, d: dict[str, Any]) -> None:
        self.plans.add(d, self._rel(self.fields.need(PLAN_TOPIC, d, "t_ns")))

    def mode(self, d: dict[str, Any]) -> None:
        self.timeline.mode(d)

    def refusal(self, d: dict[str, Any]) -> None:
        """A refused arming or mode request (autopilot.records.ModeRefusalRecord)."""
        self.timeline.refusal(d)

    def mission(self, d: dict[str, Any]) -> None:
        """A step of an uploaded mission (autopilot.records.MissionEvent)."""
        self.timeline.mission(d)

    def failsafe(self, d: dict[str, Any]) -> None:
        self.timeline.failsafe(d)

    def link(self, topic: str, d: dict[str, Any]) -> None:
        """The LinkStats of a link topic (the last one stands): its counters run from the start."""
        self.links[topic] = {k: self.fields.get(topic, d, k) for k in LINK_FIELDS}

    def estimator_stats(self, d: dict[str, Any]) -> None:
        """An EstimatorStats record (the last one stands)."""
        self.estimator = {c: self.fields.get(ESTIMATOR_TOPIC, d, c) for c in ESTIMATOR_COUNTS}

    def loop_health(self, topic: str, d: dict[str, Any]) -> None:
        """A LoopHealth record (the last one stands: its counts run from the start)."""
        self.health = health_record(self.fields, topic, d)

    def recorder_status(self, topic: str, d: dict[str, Any]) -> None:
        """A RecorderStatus record (the last one stands): all its fields, the counted ones read through the fields."""
        rec = dict(d) if isinstance(d, dict) else {}
        rec.update({k: self.fields.get(topic, d, k) for k in RECORDER_FIELDS})
        self.recorder = rec

    def thruster_status(self, d: dict[str, Any]) -> None:
        """A thruster status report (autopilot.records.ThrusterStatusRecord)."""
        self.thruster.add(d)

    # --- result ------------------------------------------------------------------------------
    def result(self) -> dict[str, Any]:
        c = self.cycles
        c.flush()
        span = c.span_s()
        return {
            "mission": self._mission(span),
            "safety": c.safety(),
            "plans": self.plans.section(),
            "tracking": c.tracking(),
            "bands": c.bands(),
            "modes": self.timeline.modes_section(dict(c.modes)),
            "failsafes": self.timeline.failsafes_section(),
            "loop": c.loop(span, self.health),
            "thruster": {**c.thruster(), **self.thruster.section()},
            "links": links_section(self.links),
            "estimator": estimator_section(self.estimator),
            "recorder": self.recorder,
            "missing_fields": self.fields.missing(),
        }

    def _mission(self, span: float) -> dict[str, Any]:
        # without a single position (state.x_m, state.y_m all null) distance and final position are unknown, not 0
        c, tl = self.cycles, self.timeline
        out: dict[str, Any] = {"cycles": c.n, "positions": c.positions,
                               "distance_m": _r(c.distance, 4) if c.positions else None,
                               "duration_s": _r(span), "final_x_m": _r(c.last_xy[0]), "final_y_m": _r(c.last_xy[1])}
        # the goal of the last plan request (a goal changed in flight), else the recorded world's
        g = self.plans.flown_goal if self.plans.flown_goal is not None else \
            None if self.world is None else (self.world.goal.x_m, self.world.goal.y_m, self.world.goal.radius_m)
        if g is not None:
            dist = math.hypot(c.last_xy[0] - g[0], c.last_xy[1] - g[1])
            out["goal"] = {"x_m": g[0], "y_m": g[1], "radius_m": g[2], "final_distance_m": _r(dist, 4)}
            out["goal_reached"] = bool(dist <= g[2]) if math.isfinite(dist) else \
                (True if tl.goal_reached_reason else None)
        else:
            out["goal"] = None
            out["goal_reached"] = True if tl.goal_reached_reason else None
        out["goal_reached_mode_change"] = tl.goal_reached_reason
        out["mission_events"] = tl.mission_events          # an uploaded mission's steps (/riskpilot/mission)
        out["mission_events_total"] = tl.n_mission_events
        return out


def summarise(log: LogFile, near_miss_m: float = 0.1, world: Any = None, progress: Progress | None = None,
              scenario: str | None = None) -> dict[str, Any]:
    """The summary of one log (see the module docstring); `world` is used only when the log records none."""
    return summarise_with(log, near_miss_m, world, progress, scenario)[0]


def log_world(log: LogFile, fallback: Any = None, scenario: str | None = None) -> tuple[Any, str, str | None]:
    """(world, where it came from, a note or None) for the log tools: the world the log records (metadata
    riskpilot.world, else a scenario attachment) wins; `fallback` (the world of `--scenario`, named `scenario`) is
    used only when the log records none.  The note says when the `--scenario` named was not used."""
    world, src = log.world()
    if world is not None:
        given = "--scenario" + (f" {scenario}" if scenario else "")
        return world, src, None if scenario is None else f"{given} not used: the log records its world ({src})"
    if fallback is not None:
        return fallback, "--scenario" + (f" {scenario}" if scenario else ""), None
    return None, "", None


def summarise_with(log: LogFile, near_miss_m: float = 0.1, world: Any = None, progress: Progress | None = None,
                   scenario: str | None = None) -> tuple[dict[str, Any], Summariser]:
    """The summary and the Summariser that made it (its fixed-size accumulators, for calibration).  `world` (that
    of `--scenario`, named `scenario`) is used only when the log records none (`log_world`)."""
    world, world_src, world_note = log_world(log, world, scenario)
    lc = log.loop_config()
    s = Summariser(world, lc.period_ns if lc else None, lc.control_budget_ns if lc else None, near_miss_m,
                   fields=RecordFields(log.path))
    topics = log.topics()
    links = set(log.topics_with_schema("LinkStats"))
    health = set(log.topics_with_schema("LoopHealth"))
    rec = set(log.topics_with_schema("RecorderStatus"))
    wanted = [t for t in topics if t in (CYCLE_TOPIC, PLAN_TOPIC, MODE_TOPIC, TOPIC_MODE_REFUSAL, FAILSAFE_TOPIC,
                                         MISSION_TOPIC, ESTIMATOR_TOPIC, TOPIC_THRUSTER_STATUS)
              or t in links | health | rec]
    tr = log.time_range_ns()
    if tr is not None:
        s.start_at(tr[0])
    prog = progress or Progress(0, "", False)
    prog.total = log.message_count(wanted)
    dec = cycle_decoder()
    on_cycle = s.cycles.cycle if dec is None else s.cycles.cycle_lite
    for i, (topic, _t, d) in enumerate(log.messages(wanted, None if dec is None else {CYCLE_TOPIC: dec})):
        if topic == CYCLE_TOPIC:
            on_cycle(d)
        elif topic == PLAN_TOPIC:
            s.plan(d)
        elif topic == MODE_TOPIC:
            s.mode(d)
        elif topic == TOPIC_MODE_REFUSAL:
            s.refusal(d)
        elif topic == FAILSAFE_TOPIC:
            s.failsafe(d)
        elif topic == MISSION_TOPIC:
            s.mission(d)
        elif topic == ESTIMATOR_TOPIC:
            s.estimator_stats(d)
        elif topic == TOPIC_THRUSTER_STATUS:
            s.thruster_status(d)
        elif topic in links:
            s.link(topic, d)
        elif topic in health:
            s.loop_health(topic, d)
        elif topic in rec:
            s.recorder_status(topic, d)
        if i & 1023 == 0:
            prog.update(i)
    prog.done()
    out = {"file": str(log.path), "bytes": log.size, "software_version": log.software_version(),
           "config_recorded": log.config() is not None, "world_source": world_src or None, "world_note": world_note}
    out.update(s.result())
    missing = s.fields.missing()
    out["missing_note"] = missing_note(missing, {t: log.message_count([t]) for t in missing})
    return out, s
