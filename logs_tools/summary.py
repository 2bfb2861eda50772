"""`riskpilot log summary`: what happened in one mission, computed in one streaming pass, memory-flat.

Cycles are gathered in batches of `BATCH` and reduced with numpy into fixed-size accumulators
(`logs_tools.stats`), so a one-hour 50 Hz log needs no more memory than a one-minute one.
Event lists (plans, modes, failsafes, cycle gaps) are kept up to `max_events` entries each and
counted beyond.  Times in the result are seconds from the first message of the log.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import numpy as np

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
from logs_tools.stats import LogHistogram, ZStats
from logs_tools.summary_events import (
    ESTIMATOR_COUNTS,
    HEALTH_FIELDS,
    LINK_FIELDS,
    RECORDER_FIELDS,
    PlanRequests,
    estimator_section,
    links_section,
    rounded,
)
from logs_tools.typed import RecordFields, cycle_decoder, missing_note
from logs_tools.world_meta import Clearance

BATCH = 4096
ERR_KEYS = ("u_mps", "v_mps", "r_radps", "x_m", "y_m", "psi_rad")
TRACK_AXES = {"along_m": 3, "cross_m": 4, "heading_rad": 5}
# the onboard loop's topics (autopilot.records)
CYCLE_TOPIC, PLAN_TOPIC, MODE_TOPIC, FAILSAFE_TOPIC, MISSION_TOPIC, ESTIMATOR_TOPIC = (
    TOPIC_CYCLE, TOPIC_PLAN, TOPIC_MODE, TOPIC_FAILSAFE, TOPIC_MISSION, TOPIC_ESTIMATOR)



_r = rounded


def _running_max(old: float | None, v: float | None) -> float | None:
    """The larger of a running maximum (None: none yet) and a record's value (None or not finite: left out)."""
    if v is None or not math.isfinite(v):
        return old
    return v if old is None else max(old, v)


class Summariser:
    """Feeds on decoded messages (`cycle`, `plan`, `mode`, `failsafe`, `other`); `result()` at the end."""

    def __init__(self, world: Any = None, period_ns: int | None = None, budget_ns: int | None = None,
                 near_miss_m: float = 0.1, max_events: int = 200, fields: RecordFields | None = None) -> None:
        self.fields = fields or RecordFields()      # reads the records' fields, counts the missing ones
        self.world = world
        self.clear = Clearance(world) if world is not None else None
        self.period_ns = period_ns
        self.budget_ns = budget_ns
        self.near_miss_m = near_miss_m
        self.max_events = max_events
        self.t0: int | None = None
        self._rows: list[tuple[Any, ...]] = []
        self._ints: list[tuple[int, int, int, int]] = []
        self.n = 0
        self.first_t: int | None = None
        self.last_t: int | None = None
        self.prev_cycle: int | None = None
        self.prev_xy: tuple[float, float] | None = None
        self.prev_t: int | None = None
        self.last_xy = (math.nan, math.nan)
        self.distance = 0.0
        self.positions = 0                  # cycles with a finite position (state.x_m, state.y_m)
        self.gaps: list[dict[str, Any]] = []
        self.n_gaps = self.missing = self.time_gaps = 0
        self.modes = Counter[str]()
        self.track = {k: LogHistogram() for k in TRACK_AXES}
        self.z = [ZStats() for _ in ERR_KEYS]
        self.late = LogHistogram()
        self.compute = LogHistogram()
        self.overruns = 0
        self.early = 0
        self.thrust = LogHistogram()
        self.limited = self.unsent = self.enabled = 0
        self.min_clear = math.inf
        self.min_clear_t: int | None = None
        self.in_collision = self.in_near = False
        self.collision_cycles = self.collision_episodes = self.near_episodes = 0
        self.plans = PlanRequests(max_events, self.fields)
        self.mode_changes: list[dict[str, Any]] = []
        self.failsafe_events: list[dict[str, Any]] = []
        self.mission_events: list[dict[str, Any]] = []
        self.n_mode_changes = self.n_failsafe_events = self.n_mission_events = 0
        self.refusals: list[dict[str, Any]] = []
        self.n_refusals = 0
        self.goal_reached_reason = False
        self.links: dict[str, dict[str, Any]] = {}
        self.health: dict[str, Any] | None = None
        self.recorder: dict[str, Any] | None = None
        self.estimator: dict[str, Any] | None = None     # the last EstimatorStats (its counters run from the start)
        self.status_reports = 0                         # /riskpilot/thruster_status messages
        self.max_temperature_c: float | None = None
        self.max_abs_rpm: float | None = None
        self.fault_episodes: list[dict[str, Any]] = []   # runs of one fault code other than OK, in order
        self.n_fault_episodes = 0
        self._fault: str = "OK"

    def _rel(self, t_ns: int) -> float:
        return (t_ns - (self.t0 or 0)) * 1e-9

    # --- feeding -----------------------------------------------------------------------------
    def start_at(self, t_ns: int) -> None:
        if self.t0 is None:
            self.t0 = t_ns

    def cycle_lite(self, c: Any) -> None:
        """A cycle decoded by logs_tools.typed.CycleLite (attributes instead of keys)."""
        e, pm, ps = c.error, c.predicted_mean, c.predicted_sd
        if e is None or pm is None or ps is None:        # a log of another version: not recorded
            from logs_tools.typed import NO_ERROR

            for k, v in (("error", e), ("predicted_mean", pm), ("predicted_sd", ps)):
                if v is None:
                    self.fields.count(CYCLE_TOPIC, k)
            e, pm, ps = e or NO_ERROR, pm or NO_ERROR, ps or NO_ERROR
        self._ints.append((c.t_ns, c.cycle, c.lateness_ns, c.compute_ns))
        self._rows.append((c.state.x_m, c.state.y_m, c.maneuver_index, c.plan_id, c.cmd_thrust_n, c.cmd_limited,
                           c.cmd_sent, c.cmd_enable, e.u_mps, e.v_mps, e.r_radps, e.x_m, e.y_m, e.psi_rad,
                           pm.u_mps, pm.v_mps, pm.r_radps, pm.x_m, pm.y_m, pm.psi_rad,
                           ps.u_mps, ps.v_mps, ps.r_radps, ps.x_m, ps.y_m, ps.psi_rad))
        self.modes[c.mode] += 1
        if len(self._rows) >= BATCH:
            self.flush()

    def cycle(self, d: dict[str, Any]) -> None:
        """A cycle decoded as a dict (without msgspec): the fields CycleLite has, read through RecordFields."""
        f, T = self.fields, CYCLE_TOPIC
        t_ns, cyc, st = f.need(T, d, "t_ns"), f.need(T, d, "cycle"), f.need(T, d, "state")
        e, pm, ps = (f.get(T, d, k, None) or {} for k in ("error", "predicted_mean", "predicted_sd"))
        self._ints.append((t_ns, cyc, f.get(T, d, "lateness_ns", 0), f.get(T, d, "compute_ns", 0)))
        self._rows.append((st.get("x_m"), st.get("y_m"), f.get(T, d, "maneuver_index", -1), f.get(T, d, "plan_id", -1),
                           f.get(T, d, "cmd_thrust_n"), f.get(T, d, "cmd_limited", False), f.get(T, d, "cmd_sent", True),
                           f.get(T, d, "cmd_enable", False),
                           *(e.get(k) for k in ERR_KEYS), *(pm.get(k) for k in ERR_KEYS), *(ps.get(k) for k in ERR_KEYS)))
        self.modes[f.get(T, d, "mode", "")] += 1
        if len(self._rows) >= BATCH:
            self.flush()

    def flush(self) -> None:
        """Reduce the gathered cycles into the accumulators (every BATCH cycles, and from result())."""
        if not self._rows:
            return
        a = np.array(self._rows, dtype=float)
        ints = np.array(self._ints, dtype=np.int64)
        self._rows, self._ints = [], []
        t, cyc, late, comp = ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3]
        self.n += len(a)
        if self.first_t is None:
            self.first_t = int(t[0])
            if self.period_ns is None and len(t) > 1:
                self.period_ns = int(np.median(np.diff(t)))
        self.last_t = int(t[-1])
        self._flush_gaps(t, cyc)
        x, y = a[:, 0], a[:, 1]
        ok = np.isfinite(x) & np.isfinite(y)
        self.positions += int(ok.sum())
        self._flush_distance(x[ok], y[ok])
        if self.clear is not None and ok.any():
            self._flush_clearance(self.clear, t, x, y, ok)
        self._flush_tracking(a)
        self._flush_timing(late, comp)
        self._flush_thruster(a)

    def _flush_gaps(self, t: np.ndarray, cyc: np.ndarray) -> None:
        """Cycle counter gaps (continuing from the previous batch) and time gaps over 1.5 periods."""
        prev_c = np.concatenate([[self.prev_cycle if self.prev_cycle is not None else cyc[0] - 1], cyc[:-1]])
        jump = cyc - prev_c
        for k in np.nonzero(jump != 1)[0]:
            self.n_gaps += 1
            self.missing += int(max(jump[k] - 1, 0))
            if len(self.gaps) < self.max_events:
                self.gaps.append({"after_cycle": int(prev_c[k]), "next_cycle": int(cyc[k]),
                                  "missing": int(jump[k] - 1), "t_s": _r(self._rel(int(t[k])))})
        self.prev_cycle = int(cyc[-1])
        if self.period_ns:
            prev_t = np.concatenate([[self.prev_t if self.prev_t is not None else t[0]], t[:-1]])
            self.time_gaps += int(((t - prev_t) > 1.5 * self.period_ns).sum())
        self.prev_t = int(t[-1])

    def _flush_distance(self, xs: np.ndarray, ys: np.ndarray) -> None:
        """Distance travelled over the finite positions, joined to the previous batch's last one."""
        if xs.size:
            if self.prev_xy is not None:
                xs, ys = np.concatenate([[self.prev_xy[0]], xs]), np.concatenate([[self.prev_xy[1]], ys])
            self.distance += float(np.hypot(np.diff(xs), np.diff(ys)).sum())
            self.prev_xy = self.last_xy = (float(xs[-1]), float(ys[-1]))

    def _flush_clearance(self, clear: Clearance, t: np.ndarray, x: np.ndarray, y: np.ndarray,
                         ok: np.ndarray) -> None:
        """Minimum clearance (at the finite positions `ok`), collision and near-miss cycles and episodes."""
        c = np.full(len(x), math.inf)
        c[ok] = clear.of(x[ok], y[ok])
        kmin = int(np.argmin(c))
        if c[kmin] < self.min_clear:
            self.min_clear, self.min_clear_t = float(c[kmin]), int(t[kmin])
        hit, near = c < 0.0, c < self.near_miss_m
        self.collision_cycles += int(hit.sum())
        self.collision_episodes += int((hit & ~np.concatenate([[self.in_collision], hit[:-1]])).sum())
        self.near_episodes += int((near & ~np.concatenate([[self.in_near], near[:-1]])).sum())
        self.in_collision, self.in_near = bool(hit[-1]), bool(near[-1])

    def _flush_tracking(self, a: np.ndarray) -> None:
        """Tracking error and band statistics, only on cycles flying a plan."""
        active = (a[:, 2] >= 0) & (a[:, 3] >= 0)
        e, m, s = a[:, 8:14], a[:, 14:20], a[:, 20:26]
        for name, ax in TRACK_AXES.items():
            self.track[name].add(e[active, ax])
        for ax in range(6):
            self.z[ax].add(e[active, ax], m[active, ax], s[active, ax])

    def _flush_timing(self, late: np.ndarray, comp: np.ndarray) -> None:
        """Start lateness, compute time and budget overruns."""
        self.early += int((late < 0).sum())
        self.late.add(np.maximum(late, 0) * 1e-9)
        self.compute.add(comp * 1e-9)
        if self.budget_ns:
            self.overruns += int((comp > self.budget_ns).sum())

    def _flush_thruster(self, a: np.ndarray) -> None:
        """Thrust magnitudes and the limited / unsent / enabled cycle counts."""
        self.thrust.add(a[:, 4])
        self.limited += int((a[:, 5] > 0).sum())
        self.unsent += int((a[:, 6] == 0).sum())
        self.enabled += int((a[:, 7] > 0).sum())

    def plan(self, d: dict[str, Any]) -> None:
        self.plans.add(d, self._rel(self.fields.need(PLAN_TOPIC, d, "t_ns")))

    def mode(self, d: dict[str, Any]) -> None:
        f, T = self.fields, MODE_TOPIC
        self.n_mode_changes += 1
        t_ns, reason = f.need(T, d, "t_ns"), f.get(T, d, "reason", "")
        if "goal reached" in reason:
            self.goal_reached_reason = True
        if len(self.mode_changes) < self.max_events:
            self.mode_changes.append({"t_s": _r(self._rel(t_ns)), "old": f.get(T, d, "old"), "new": f.get(T, d, "new"),
                                      "armed": f.get(T, d, "armed"), "reason": reason})

    def refusal(self, d: dict[str, Any]) -> None:
        """A refused arming or mode request (autopilot.records.ModeRefusalRecord)."""
        self.n_refusals += 1
        if len(self.refusals) < self.max_events:
            t_ns = self.fields.need(TOPIC_MODE_REFUSAL, d, "t_ns")
            f, T = self.fields, TOPIC_MODE_REFUSAL
            self.refusals.append({"t_s": _r(self._rel(t_ns)), "requested": f.get(T, d, "requested", ""),
                                  "because": f.get(T, d, "refused_because", ""), "mode": f.get(T, d, "mode", ""),
                                  "source": f.get(T, d, "source", "")})

    def mission(self, d: dict[str, Any]) -> None:
        """A step of an uploaded mission (autopilot.records.MissionEvent)."""
        f, T = self.fields, MISSION_TOPIC
        self.n_mission_events += 1
        if len(self.mission_events) < self.max_events:
            ev: dict[str, Any] = {"t_s": _r(self._rel(f.need(T, d, "t_ns"))), "event": f.need(T, d, "event"),
                                  "seq": f.get(T, d, "seq", -1)}
            for k in ("x_m", "y_m", "radius_m", "hold_s"):
                if d.get(k) is not None:
                    ev[k] = d[k]
            if ev["event"] == "loaded":
                ev["items"] = d.get("items", 0)
            self.mission_events.append(ev)

    def failsafe(self, d: dict[str, Any]) -> None:
        f, T = self.fields, FAILSAFE_TOPIC
        self.n_failsafe_events += 1
        if len(self.failsafe_events) < self.max_events:
            self.failsafe_events.append({"t_s": _r(self._rel(f.need(T, d, "t_ns"))),
                                         "active": list(f.get(T, d, "active", ())),
                                         "raised": list(f.get(T, d, "raised", ())),
                                         "cleared": list(f.get(T, d, "cleared", ())),
                                         "action": f.get(T, d, "action"), "reasons": f.get(T, d, "reasons", "")})

    def link(self, topic: str, d: dict[str, Any]) -> None:
        """The LinkStats of a link topic (the last one stands): its counters run from the start."""
        self.links[topic] = {k: self.fields.get(topic, d, k) for k in LINK_FIELDS}

    def estimator_stats(self, d: dict[str, Any]) -> None:
        """An EstimatorStats record (the last one stands)."""
        self.estimator = {c: self.fields.get(ESTIMATOR_TOPIC, d, c) for c in ESTIMATOR_COUNTS}

    def loop_health(self, topic: str, d: dict[str, Any]) -> None:
        """A LoopHealth record (the last one stands)."""
        self.health = {k: self.fields.get(topic, d, k) for k in HEALTH_FIELDS}

    def recorder_status(self, topic: str, d: dict[str, Any]) -> None:
        """A RecorderStatus record (the last one stands): all its fields, the counted ones read through the fields."""
        rec = dict(d) if isinstance(d, dict) else {}
        rec.update({k: self.fields.get(topic, d, k) for k in RECORDER_FIELDS})
        self.recorder = rec

    def thruster_status(self, d: dict[str, Any]) -> None:
        """A thruster status report (autopilot.records.ThrusterStatusRecord): counts, the hottest motor temperature,
        and each run of one fault code from its first report to the first report without it."""
        f, T = self.fields, TOPIC_THRUSTER_STATUS
        self.status_reports += 1
        t_s = _r(self._rel(f.need(T, d, "t_ns")))
        self.max_temperature_c = _running_max(self.max_temperature_c, f.get(T, d, "temperature_c"))
        rpm = f.get(T, d, "rpm")
        self.max_abs_rpm = _running_max(self.max_abs_rpm, None if rpm is None else abs(rpm))
        fault = str(f.get(T, d, "fault", "OK"))
        if fault == self._fault:
            return
        if self._fault != "OK" and self.fault_episodes and self.fault_episodes[-1]["end_t_s"] is None:
            self.fault_episodes[-1]["end_t_s"] = t_s
        self._fault = fault
        if fault != "OK":
            self.n_fault_episodes += 1
            if len(self.fault_episodes) < self.max_events:
                self.fault_episodes.append({"t_s": t_s, "end_t_s": None, "fault": fault,
                                            "code": f.get(T, d, "fault_code")})

    # --- result ------------------------------------------------------------------------------
    def result(self) -> dict[str, Any]:
        self.flush()
        span = (self.last_t - self.first_t) * 1e-9 if self.first_t is not None and self.last_t is not None else 0.0
        return {
            "mission": self._mission(span),
            "safety": self._safety(),
            "plans": self.plans.section(),
            "tracking": {name: {"samples": h.n, "rms": _r(h.rms), "p95": _r(h.percentile(95)), "max": _r(h.max)}
                         for name, h in self.track.items()},
            "bands": {k: z.bands() for k, z in zip(ERR_KEYS, self.z)},
            "modes": {"cycles_by_mode": dict(self.modes), "changes": self.mode_changes,
                      "changes_total": self.n_mode_changes, "refusals": self.refusals,
                      "refusals_total": self.n_refusals},
            "failsafes": {"events": self.failsafe_events, "events_total": self.n_failsafe_events},
            "loop": self._loop(span),
            "thruster": {"mean_abs_thrust_n": _r(self.thrust.mean), "max_abs_thrust_n": _r(self.thrust.max),
                         "limited_cycles": self.limited, "unsent_cycles": self.unsent, "enabled_cycles": self.enabled,
                         "status_reports": self.status_reports, "max_temperature_c": _r(self.max_temperature_c),
                         "max_abs_rpm": _r(self.max_abs_rpm), "faults": self.fault_episodes,
                         "faults_total": self.n_fault_episodes},
            "links": links_section(self.links),
            "estimator": estimator_section(self.estimator),
            "recorder": self.recorder,
            "missing_fields": self.fields.missing(),
        }

    def _mission(self, span: float) -> dict[str, Any]:
        # without a single position (state.x_m, state.y_m all null) distance and final position are unknown, not 0
        out: dict[str, Any] = {"cycles": self.n, "positions": self.positions,
                               "distance_m": _r(self.distance, 4) if self.positions else None,
                               "duration_s": _r(span), "final_x_m": _r(self.last_xy[0]), "final_y_m": _r(self.last_xy[1])}
        # the goal of the last plan request (a goal changed in flight), else the recorded world's
        g = self.plans.flown_goal if self.plans.flown_goal is not None else \
            None if self.world is None else (self.world.goal.x_m, self.world.goal.y_m, self.world.goal.radius_m)
        if g is not None:
            dist = math.hypot(self.last_xy[0] - g[0], self.last_xy[1] - g[1])
            out["goal"] = {"x_m": g[0], "y_m": g[1], "radius_m": g[2], "final_distance_m": _r(dist, 4)}
            out["goal_reached"] = bool(dist <= g[2]) if math.isfinite(dist) else \
                (True if self.goal_reached_reason else None)
        else:
            out["goal"] = None
            out["goal_reached"] = True if self.goal_reached_reason else None
        out["goal_reached_mode_change"] = self.goal_reached_reason
        out["mission_events"] = self.mission_events        # an uploaded mission's steps (/riskpilot/mission)
        out["mission_events_total"] = self.n_mission_events
        return out

    def _safety(self) -> dict[str, Any]:
        if self.clear is None:
            return {"world_known": False, "clearance_computed": False,
                    "note": "the log records no world (metadata riskpilot.world or a scenario attachment): "
                            "clearance and collisions not computed"}
        if not self.positions:
            return {"world_known": True, "clearance_computed": False,
                    "note": f"no cycle on {CYCLE_TOPIC} records a position (state.x_m, state.y_m): clearance and "
                            "collisions not computed"}
        return {"world_known": True, "clearance_computed": True, "min_clearance_m": _r(self.min_clear, 4),
                "min_clearance_t_s": None if self.min_clear_t is None else _r(self._rel(self.min_clear_t)),
                "collision_cycles": self.collision_cycles, "collisions": self.collision_episodes,
                "near_misses": self.near_episodes, "near_miss_threshold_m": self.near_miss_m,
                "footprint_radius_m": self.world.footprint_radius_m}

    def _loop(self, span: float) -> dict[str, Any]:
        rate = (self.n - 1) / span if span > 0 and self.n > 1 else None
        nominal = 1e9 / self.period_ns if self.period_ns else None
        out: dict[str, Any] = {
               "nominal_rate_hz": _r(nominal, 3) if nominal else None, "achieved_rate_hz": _r(rate, 3) if rate else None,
               "jitter_p50_ms": _r(self.late.percentile(50) * 1e3, 3),
               "jitter_p99_ms": _r(self.late.percentile(99) * 1e3, 3),
               "jitter_max_ms": _r(self.late.max * 1e3, 3), "compute_p99_ms": _r(self.compute.percentile(99) * 1e3, 3),
               "compute_max_ms": _r(self.compute.max * 1e3, 3),
               "budget_ms": self.budget_ns * 1e-6 if self.budget_ns else None, "overruns": self.overruns,
               "counter_gaps": self.n_gaps, "missing_cycles": self.missing, "gaps": self.gaps,
               "time_gaps": self.time_gaps}
        if self.health is not None:
            out["scheduler"] = dict(self.health)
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
    on_cycle = s.cycle if dec is None else s.cycle_lite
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
