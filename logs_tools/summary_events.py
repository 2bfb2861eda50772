"""Parts of `riskpilot log summary` (logs_tools.summary) fed by events and status messages, not by cycles.

`PlanRequests` follows each plan request of /riskpilot/plan (requested, result, adopted / refused /
dropped) in fixed memory; `Timeline` keeps the mode changes, refusals, failsafe events and mission
steps, `ThrusterStatuses` the thruster status reports and their fault episodes; `links_section` and
`estimator_section` turn the last LinkStats of each link topic and the last EstimatorStats into their
summary sections (the counters run from when the link or the loop started, so the last message holds
the whole run).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any

from autopilot.records import (
    TOPIC_FAILSAFE,
    TOPIC_MISSION,
    TOPIC_MODE,
    TOPIC_MODE_REFUSAL,
    TOPIC_PLAN,
    TOPIC_THRUSTER_STATUS,
)
from logs_tools.stats import finite_or_none
from logs_tools.typed import RecordFields
from logs_tools.world_meta import plan_goal

SECURITY_REJECTS = ("unsigned", "bad_signature", "replay", "stale_stream")
ESTIMATOR_COUNTS = ("accepted", "rejected", "forced", "too_old")   # of EstimatorStats, per sensor
LINK_FIELDS = ("tx", "rx", "rejected", "bus_errors")                # of LinkStats
HEALTH_FIELDS = ("cycles", "misses", "overruns", "skipped")          # of LoopHealth
# of LoopHealth, newer than most logs: absent means the log's software did not count it, an expected absence that
# is n/a (None) where it is shown but not named in missing_note (see health_record)
HEALTH_NEWER_FIELDS = ("status_texts_dropped",)
RECORDER_FIELDS = ("written_count", "dropped_full_count", "encode_error_count")  # of RecorderStatus

__all__ = [
    "ESTIMATOR_COUNTS",
    "HEALTH_FIELDS",
    "HEALTH_NEWER_FIELDS",
    "LINK_FIELDS",
    "RECORDER_FIELDS",
    "SECURITY_REJECTS",
    "PlanRequests",
    "ThrusterStatuses",
    "Timeline",
    "as_float",
    "estimator_section",
    "health_record",
    "links_section",
    "rounded",
]


def rounded(v: float | None, nd: int = 6) -> float | None:
    """v rounded to nd digits; None for None, NaN or infinity (JSON has neither)."""
    return round(float(v), nd) if v is not None and math.isfinite(v) else None


def as_float(v: Any) -> float:
    """A JSON number, NaN for null."""
    return math.nan if v is None else float(v)


class PlanRequests:
    """The plan requests of a log, up to `max_events` kept in full and all of them counted."""

    def __init__(self, max_events: int = 200, fields: RecordFields | None = None) -> None:
        self.fields = fields or RecordFields()
        self.max_events = max_events
        self.requests: dict[int, dict[str, Any]] = {}
        self.n_requests = 0
        self._last_rid = -1                 # request ids increase: counts distinct ids in fixed memory
        self.events = Counter[str]()
        self.flown_goal: tuple[float, float, float] | None = None   # the goal of the latest request

    def add(self, d: dict[str, Any], t_s: float) -> None:
        """One PlanEvent (decoded JSON) at t_s seconds from the start of the log.  Its kind and request id are
        needed; a result without a status or a code (a log of another version) shows them as n/a (None)."""
        f, T = self.fields, TOPIC_PLAN
        kind = f.need(T, d, "event")
        self.events[kind] += 1
        rid = int(f.need(T, d, "request_id"))
        r = self.requests.get(rid)
        if r is None:
            if rid > self._last_rid:
                self.n_requests += 1
                self._last_rid = rid
            if len(self.requests) >= self.max_events:
                return
            r = self.requests[rid] = {"id": rid, "reason": f.get(T, d, "reason"), "t_request_s": rounded(t_s),
                                      "status": "", "code": "", "p_hit": None, "cost_s": None, "duration_s": None,
                                      "planning_time_s": None, "outcome": "pending", "detail": ""}
        goal = plan_goal(d) if kind == "requested" else None
        if goal is not None:
            self.flown_goal = goal       # a goal changed in flight
        if kind == "result":
            status, code = f.get(T, d, "status"), f.get(T, d, "code")
            r.update(status=None if status is None else status or "failed", code=code,
                     p_hit=finite_or_none(as_float(f.get(T, d, "p_hit"))), cost_s=rounded(as_float(f.get(T, d, "cost_s"))),
                     duration_s=rounded(as_float(f.get(T, d, "duration_s"))),
                     planning_time_s=rounded(as_float(f.get(T, d, "planning_time_s"))),
                     detail=f.get(T, d, "detail", ""), iterations=f.get(T, d, "iterations", 0))
            if code == "" or (code is None and status == ""):     # no plan (an unrecorded code: as its status says)
                r["outcome"] = "failed"
        elif kind in ("adopted", "refused", "dropped"):
            r["outcome"] = kind
            r["t_" + kind + "_s"] = rounded(t_s)
            if d.get("detail"):
                r["detail"] = d["detail"]

    def section(self) -> dict[str, Any]:
        """The summary's `plans` section."""
        reqs = sorted(self.requests.values(), key=lambda r: r["id"])
        adopted = [r for r in reqs if r["outcome"] == "adopted"]
        return {"requests": self.n_requests, "replans": max(self.n_requests - 1, 0),
                "events": dict(self.events), "adopted": len(adopted),
                "refused": sum(r["outcome"] == "refused" for r in reqs),
                "dropped": sum(r["outcome"] == "dropped" for r in reqs),
                "failed": sum(r["outcome"] == "failed" for r in reqs),
                "max_adopted_p_hit": max((r["p_hit"] for r in adopted if r["p_hit"] is not None), default=None),
                "list": reqs}


def _counts(v: Any) -> dict[str, int]:
    """A per-name count mapping of a record ({} when the record did not have it, None)."""
    return {str(k): int(n) for k, n in v.items()} if isinstance(v, Mapping) else {}


def estimator_section(d: dict[str, Any] | None) -> dict[str, Any]:
    """Per sensor: measurements taken, gated out, forced in and too old (the last EstimatorStats, or None); a count
    the record did not have is 0 for every sensor (the summary's missing_note names it)."""
    if d is None:
        return {"sensors": {}, "note": "no estimator statistics recorded"}
    counts = {c: _counts(d.get(c)) for c in ESTIMATOR_COUNTS}
    names = sorted({k for c in ESTIMATOR_COUNTS for k in counts[c]})
    return {"sensors": {n: {c: counts[c].get(n, 0) for c in ESTIMATOR_COUNTS} for n in names},
            "rejected_total": sum(counts["rejected"].values())}


def health_record(fields: RecordFields, topic: str, d: Any) -> dict[str, Any]:
    """The counts of a LoopHealth record the summary shows: HEALTH_FIELDS read through `fields` (one the record lacks
    is None and named in missing_note), then HEALTH_NEWER_FIELDS, None when the record lacks them but not counted as
    missing: every log from before the loop counted them lacks them (status_texts_dropped: before the failsafe
    status texts were queued), so naming them would put a note on every such log and bury the notes that flag a
    real gap; the text says n/a with the reason in place instead."""
    out = {k: fields.get(topic, d, k) for k in HEALTH_FIELDS}
    out.update({k: d.get(k) if isinstance(d, Mapping) else None for k in HEALTH_NEWER_FIELDS})
    return out


def links_section(links: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """tx, rx, rejections by reason and bus errors of each link topic (its last LinkStats), and the totals; a count
    the record did not have is None (n/a) and left out of the totals (the summary's missing_note names it)."""
    if not links:
        return {"topics": {}, "note": "no link statistics recorded"}
    topics, rej, sec, bus = {}, 0, 0, 0
    for topic, d in sorted(links.items()):
        rj = _counts(d.get("rejected"))
        be = d.get("bus_errors")
        topics[topic] = {"tx": d.get("tx"), "rx": d.get("rx"), "rejected": rj,
                         "rejected_total": sum(rj.values()), "bus_errors": be}
        rej += sum(rj.values())
        sec += sum(v for k, v in rj.items() if k in SECURITY_REJECTS)
        bus += int(be or 0)
    return {"topics": topics, "rejected_total": rej, "security_rejects": sec, "bus_errors": bus}


def _running_max(old: float | None, v: float | None) -> float | None:
    """The larger of a running maximum (None: none yet) and a record's value (None or not finite: left out)."""
    if v is None or not math.isfinite(v):
        return old
    return v if old is None else max(old, v)


class Timeline:
    """The mode changes, refused requests, failsafe events and mission steps of a log, up to `max_events` of each
    kept in full and all of them counted; `rel` turns a time into seconds from the start of the log."""

    def __init__(self, rel: Callable[[int], float], max_events: int = 200, fields: RecordFields | None = None) -> None:
        self._rel = rel
        self.fields = fields or RecordFields()
        self.max_events = max_events
        self.mode_changes: list[dict[str, Any]] = []
        self.failsafe_events: list[dict[str, Any]] = []
        self.mission_events: list[dict[str, Any]] = []
        self.n_mode_changes = self.n_failsafe_events = self.n_mission_events = 0
        self.refusals: list[dict[str, Any]] = []
        self.n_refusals = 0
        self.goal_reached_reason = False

    def mode(self, d: dict[str, Any]) -> None:
        f, T = self.fields, TOPIC_MODE
        self.n_mode_changes += 1
        t_ns, reason = f.need(T, d, "t_ns"), f.get(T, d, "reason", "")
        if "goal reached" in reason:
            self.goal_reached_reason = True
        if len(self.mode_changes) < self.max_events:
            self.mode_changes.append({"t_s": rounded(self._rel(t_ns)), "old": f.get(T, d, "old"),
                                      "new": f.get(T, d, "new"), "armed": f.get(T, d, "armed"), "reason": reason})

    def refusal(self, d: dict[str, Any]) -> None:
        """A refused arming or mode request (autopilot.records.ModeRefusalRecord)."""
        self.n_refusals += 1
        if len(self.refusals) < self.max_events:
            t_ns = self.fields.need(TOPIC_MODE_REFUSAL, d, "t_ns")
            f, T = self.fields, TOPIC_MODE_REFUSAL
            self.refusals.append({"t_s": rounded(self._rel(t_ns)), "requested": f.get(T, d, "requested", ""),
                                  "because": f.get(T, d, "refused_because", ""), "mode": f.get(T, d, "mode", ""),
                                  "source": f.get(T, d, "source", "")})

    def mission(self, d: dict[str, Any]) -> None:
        """A step of an uploaded mission (autopilot.records.MissionEvent)."""
        f, T = self.fields, TOPIC_MISSION
        self.n_mission_events += 1
        if len(self.mission_events) < self.max_events:
            ev: dict[str, Any] = {"t_s": rounded(self._rel(f.need(T, d, "t_ns"))), "event": f.need(T, d, "event"),
                                  "seq": f.get(T, d, "seq", -1)}
            for k in ("x_m", "y_m", "radius_m", "hold_s"):
                if d.get(k) is not None:
                    ev[k] = d[k]
            if ev["event"] == "loaded":
                ev["items"] = d.get("items", 0)
            self.mission_events.append(ev)

    def failsafe(self, d: dict[str, Any]) -> None:
        f, T = self.fields, TOPIC_FAILSAFE
        self.n_failsafe_events += 1
        if len(self.failsafe_events) < self.max_events:
            self.failsafe_events.append({"t_s": rounded(self._rel(f.need(T, d, "t_ns"))),
                                         "active": list(f.get(T, d, "active", ())),
                                         "raised": list(f.get(T, d, "raised", ())),
                                         "cleared": list(f.get(T, d, "cleared", ())),
                                         "action": f.get(T, d, "action"), "reasons": f.get(T, d, "reasons", "")})

    def modes_section(self, cycles_by_mode: dict[str, int]) -> dict[str, Any]:
        """The summary's `modes` section; `cycles_by_mode` counts the cycles flown in each mode."""
        return {"cycles_by_mode": cycles_by_mode, "changes": self.mode_changes,
                "changes_total": self.n_mode_changes, "refusals": self.refusals,
                "refusals_total": self.n_refusals}

    def failsafes_section(self) -> dict[str, Any]:
        """The summary's `failsafes` section."""
        return {"events": self.failsafe_events, "events_total": self.n_failsafe_events}


class ThrusterStatuses:
    """The thruster status reports of a log (autopilot.records.ThrusterStatusRecord): counts, the hottest motor
    temperature, the largest |rpm|, and each run of one fault code from its first report to the first report
    without it (up to `max_events` runs kept, all counted); `rel` as for `Timeline`."""

    def __init__(self, rel: Callable[[int], float], max_events: int = 200, fields: RecordFields | None = None) -> None:
        self._rel = rel
        self.fields = fields or RecordFields()
        self.max_events = max_events
        self.status_reports = 0                         # /riskpilot/thruster_status messages
        self.max_temperature_c: float | None = None
        self.max_abs_rpm: float | None = None
        self.fault_episodes: list[dict[str, Any]] = []   # runs of one fault code other than OK, in order
        self.n_fault_episodes = 0
        self._fault: str = "OK"

    def add(self, d: dict[str, Any]) -> None:
        """One thruster status report (decoded JSON)."""
        f, T = self.fields, TOPIC_THRUSTER_STATUS
        self.status_reports += 1
        t_s = rounded(self._rel(f.need(T, d, "t_ns")))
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

    def section(self) -> dict[str, Any]:
        """The reported half of the summary's `thruster` section (the commanded half: summary_cycles.CycleStats)."""
        return {"status_reports": self.status_reports, "max_temperature_c": rounded(self.max_temperature_c),
                "max_abs_rpm": rounded(self.max_abs_rpm), "faults": self.fault_episodes,
                "faults_total": self.n_fault_episodes}
