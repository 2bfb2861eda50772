"""Fixture logs written with the project's own Recorder on a SimClock, with a known truth.

`write_mission(path)`: a 20 s, 20 Hz mission in a small world (one island): a real plan from the
real planner (request / result / adoption via autopilot.replan_manager.plan_event), the vessel
flying its reference with designed errors z (so the band shares are known exactly), a replan
that is dropped, a gap in the cycle counter, a mode and failsafe timeline, link statistics.
`write_run(path, p_hit, collide)`: a short straight run with a given predicted P(hit), either
clear of the island or through it (for calibration over many runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.clock import SimClock
from autopilot.config import builtin_vessel_dict, load_vessel
from autopilot.messages import LinkStats
from autopilot.recorder import Recorder
from autopilot.records import (
    TOPIC_THRUSTER_STATUS,
    TOPICS,
    ControlCycle,
    ErrorVector,
    EstimatedState,
    FailsafeEvent,
    ModeChange,
    PlanEvent,
    PlanEventKind,
    PlanReason,
    ReferenceState,
    ThrusterStatusRecord,
)
from autopilot.replan import PlanRequest
from autopilot.replan_manager import plan_event
from autopilot.scheduler import LoopHealth
from logs_tools.world_meta import WORLD_METADATA, world_metadata
from planner.risk import initial_state
from planner.search import Planner
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World

T0_NS = 1_000_000_000
PERIOD_NS = 50_000_000                      # 20 Hz
N_CYCLES = 400
GAP = range(360, 365)                       # cycles never recorded (counter gap of 5)
PLAN_START, PLAN_END = 40, 340              # plan flown on cycles [40, 340): 300 cycles
Z = (0.1, -0.3, 0.5, -0.8, 0.9, 1.5, -1.2, 1.8, -2.5, 3.0)      # |z|<=1: 5/10, |z|<=2: 8/10
SD = (0.02, 0.02, 0.01, 0.05, 0.04, 0.03)
MEAN = (0.0, 0.0, 0.0, 0.01, 0.0, 0.0)
Z_SCALE = (1.0, 1.0, 1.0, 1.0, 1.0, 0.5)    # heading error uses z/2: 8/10 within 1 sd, 10/10 within 2
ISLAND = np.array([[1.2, 0.4], [1.8, 0.4], [1.8, 1.0], [1.2, 1.0]])
SIGMA0 = np.diag([1e-4] * 6)
LINK_GCS = {"unsigned": 3, "bad_signature": 1, "checksum": 2}
LINK_CAN = {"decode": 1}
CAN_BUS_ERRORS = 4
STATUS_EVERY = 2                            # a thruster status report every other cycle (10 Hz)
OVERTEMP = range(280, 300)                  # cycles whose reports carry OVERTEMP (code 1): t 14.0 s to 15.0 s


def status_record(k: int) -> ThrusterStatusRecord:
    """The thruster status report of cycle k: temperature 20 + 0.1 k degC, rpm 100 k, OVERTEMP in OVERTEMP."""
    hot = k in OVERTEMP
    return ThrusterStatusRecord(_t(k), _t(k) - 3_000_000, 2.0, 100.0 * k, 0.01 * k, 20.0 + 0.1 * k,
                                "OVERTEMP" if hot else "OK", 1 if hot else 0, not hot, 0.01 * k)

_PLANNER: Planner | None = None


def planner() -> Planner:
    global _PLANNER
    if _PLANNER is None:
        _PLANNER = Planner(TrimLibrary(load_vessel(None)))
    return _PLANNER


def small_world() -> World:
    cfg = load_vessel(None)
    return World("one-island", Pose(0.0, 0.0, 0.0), Goal(2.5, 0.0, 0.3), (ISLAND,), None, (),
                 cfg.hull.footprint_radius_m)


def config() -> dict[str, Any]:
    c = builtin_vessel_dict()
    c["loop"] = {"rate_hz": 20.0}
    return c


@dataclass
class Truth:
    path: Path
    positions: list[tuple[float, float]] = field(default_factory=list)
    codes: list[str] = field(default_factory=list)
    costs: list[float] = field(default_factory=list)
    p_hits: list[float] = field(default_factory=list)


def _t(k: int) -> int:
    return T0_NS + k * PERIOD_NS


def _recorder(path: Path, clock: SimClock, world: World | None) -> Recorder:
    # small chunks so the 20 s mission spans a dozen of them (the truncation test cuts one)
    rec = Recorder(path, clock, lossless=True, overwrite=True, chunk_size=16 * 1024)
    for topic, cls in TOPICS.items():
        rec.register(topic, cls)
    rec.register("/riskpilot/health", LoopHealth)
    rec.register("/riskpilot/link/gcs", LinkStats)
    rec.register("/riskpilot/link/thruster", LinkStats)
    rec.add_config(config(), "0.test")
    if world is not None:
        rec.add_metadata(WORLD_METADATA, world_metadata(world))
    return rec


def _cycle(k: int, mode: str, armed: bool, xy: tuple[float, float, float], *, plan_id: int = -1, idx: int = -1,
           plan_t: float = math.nan, ref: tuple[float, ...] | None = None, e: tuple[float, ...] | None = None,
           fs: str = "", action: str = "none", thrust: float = 0.0) -> ControlCycle:
    nan6 = ErrorVector(*(math.nan,) * 6)
    late = 30_000_000 if k == 123 else 20_000_000 if k % 100 == 50 else 1_000_000
    comp = 30_000_000 if k in (77, 78) else 2_000_000
    return ControlCycle(
        t_ns=_t(k), cycle=k, mode=mode, armed=armed,
        state=EstimatedState(xy[0], xy[1], xy[2], 0.0, 0.0, 0.0), state_age_ns=10_000_000, gcs_age_ns=200_000_000,
        plan_id=plan_id, plan_t_s=plan_t, maneuver_index=idx, maneuver_letter="b" if idx >= 0 else "",
        maneuver_kind="trim" if idx >= 0 else "hold", maneuver_t_s=0.0,
        reference=ReferenceState(*(ref or (math.nan,) * 3), 0.0, 0.0, 0.0),
        error=ErrorVector(*e) if e else nan6,
        predicted_mean=ErrorVector(*MEAN) if e else nan6, predicted_sd=ErrorVector(*SD) if e else nan6,
        off_band=False, cmd_thrust_n=thrust, cmd_azimuth_rad=0.0, cmd_enable=armed, cmd_sent=True,
        failsafes=fs, failsafe_action=action, lateness_ns=late, compute_ns=comp)


def _request(rid: int, reason: PlanReason, world: World, pose: Pose, k: int) -> tuple[PlanRequest, Any]:
    req = PlanRequest(rid, reason, world.with_start(pose), initial_state(np.zeros(3), np.zeros(3), SIGMA0),
                      _t(k) * 1e-9, 2_000_000_000, None, _t(k))
    return req, planner().plan(req.world, req.start)


def write_mission(path: Path) -> Truth:
    """The 20 s mission described in the module docstring; returns what was written."""
    world = small_world()
    clock = SimClock(T0_NS)
    rec = _recorder(path, clock, world)
    truth = Truth(path)
    rec.start()

    def w(topic: str, msg: Any) -> None:
        clock.set_ns(max(clock.now_ns(), msg.t_ns))
        assert rec.write(topic, msg, msg.t_ns)

    req1, res1 = _request(1, PlanReason.NEW_GOAL, world, world.start, 20)
    assert res1.plan is not None
    ref = res1.plan.reference(0.01)          # rows t, x, y, psi
    req2 = res2 = None
    end = (float(ref[-1, 1]), float(ref[-1, 2]), float(ref[-1, 3]))
    for k in range(N_CYCLES):
        t = _t(k)
        if k == 10:
            w("/riskpilot/mode", ModeChange(t, "HOLD", "HOLD", "ground station: armed", True))
        if k == 20:
            w("/riskpilot/mode", ModeChange(t, "HOLD", "AUTO", "ground station", True))
            w("/riskpilot/plan", plan_event(t, req1, PlanEventKind.REQUESTED))
        if k == 30:
            w("/riskpilot/plan", plan_event(t, req1, PlanEventKind.RESULT, res1, 0.5))
            truth.codes.append(res1.plan.code())
            truth.costs.append(res1.cost_s)
            truth.p_hits.append(res1.p_hit)
        if k == PLAN_START:
            w("/riskpilot/plan", plan_event(t, req1, PlanEventKind.ADOPTED, detail="adopted at its safe point"))
        if k == 200:
            w("/riskpilot/failsafe", FailsafeEvent(t, ("gcs_lost",), ("gcs_lost",), (), "slow", "gcs link lost"))
        if k == 220:
            w("/riskpilot/failsafe", FailsafeEvent(t, (), (), ("gcs_lost",), "none", ""))
        if k == 240:
            pt = (k - PLAN_START) * PERIOD_NS * 1e-9
            pose = Pose(float(np.interp(pt, ref[:, 0], ref[:, 1])), float(np.interp(pt, ref[:, 0], ref[:, 2])),
                        float(np.interp(pt, ref[:, 0], ref[:, 3])))
            req2, res2 = _request(2, PlanReason.PERIODIC, world, pose, k)
            w("/riskpilot/plan", plan_event(t, req2, PlanEventKind.REQUESTED))
        if k == 250 and req2 is not None:
            w("/riskpilot/plan", plan_event(t, req2, PlanEventKind.RESULT, res2, 0.5))
            truth.codes.append(res2.plan.code() if res2.plan else "")
            truth.costs.append(res2.cost_s)
            truth.p_hits.append(res2.p_hit)
        if k == 260 and req2 is not None:
            w("/riskpilot/plan", plan_event(t, req2, PlanEventKind.DROPPED, detail="its adoption point was passed"))
        if k == PLAN_END:
            w("/riskpilot/mode", ModeChange(t, "AUTO", "HOLD", "plan complete: goal reached", True))
        if k % 20 == 19:
            frac = k / N_CYCLES
            w("/riskpilot/link/gcs", LinkStats(t, tx=k, rx=k, rejected={r: round(n * frac) for r, n in LINK_GCS.items()}
                                               if k < N_CYCLES - 1 else dict(LINK_GCS), last_rx_ns=t))
            w("/riskpilot/link/thruster", LinkStats(t, tx=k, rx=k, rejected=dict(LINK_CAN) if k > 100 else {},
                                                    bus_errors=CAN_BUS_ERRORS if k > 300 else 0, last_rx_ns=t))
        if k % STATUS_EVERY == 0:
            w(TOPIC_THRUSTER_STATUS, status_record(k))
        if k in GAP:
            continue
        fs, action = ("gcs_lost", "slow") if 200 <= k < 220 else ("", "none")
        mode = "AUTO" if 20 <= k < PLAN_END else "HOLD"
        armed = k >= 10
        if PLAN_START <= k < PLAN_END:
            j = k - PLAN_START
            pt = j * PERIOD_NS * 1e-9
            rx, ry, rpsi = (float(np.interp(pt, ref[:, 0], ref[:, c])) for c in (1, 2, 3))
            z = Z[(j // 10) % 10]            # each z held for 10 cycles (0.5 s)
            e = tuple(MEAN[a] + SD[a] * z * Z_SCALE[a] for a in range(6))
            c, s = math.cos(rpsi), math.sin(rpsi)
            x, y = rx + c * e[3] - s * e[4], ry + s * e[3] + c * e[4]
            cyc = _cycle(k, mode, armed, (x, y, rpsi + e[5]), plan_id=1, idx=0, plan_t=pt, ref=(rx, ry, rpsi),
                         e=e, fs=fs, action=action, thrust=2.0)
        else:
            x, y, h = (0.0, 0.0, 0.0) if k < PLAN_START else end
            cyc = _cycle(k, mode, armed, (x, y, h), fs=fs, action=action)
        truth.positions.append((x, y))
        w("/riskpilot/cycle", cyc)
    w("/riskpilot/health", LoopHealth(_t(N_CYCLES - 1), cycles=400, misses=1, overruns=2, skipped=0))
    health = rec.close()
    assert health.dropped == 0 and health.encode_errors == 0, health
    return truth


def write_run(path: Path, p_hit: float, collide: bool, n: int = 40, world: bool = True,
              texts_dropped: tuple[int, ...] = ()) -> None:
    """A short straight run (one adopted plan with `p_hit`) clear of the island or through it;
    `world=False` leaves the world (and so the goal and obstacles) out of the log; one LoopHealth per
    `texts_dropped` entry, its running status_texts_dropped count, the last at the last cycle."""
    clock = SimClock(T0_NS)
    rec = _recorder(path, clock, small_world() if world else None)
    rec.start()
    y = 0.7 if collide else 0.0
    rec.write("/riskpilot/plan", PlanEvent(_t(0), 1, PlanEventKind.RESULT, PlanReason.NEW_GOAL, status="exact",
                                           code="a", p_hit=p_hit, cost_s=10.0, duration_s=10.0), _t(0))
    rec.write("/riskpilot/plan", PlanEvent(_t(1), 1, PlanEventKind.ADOPTED, PlanReason.NEW_GOAL), _t(1))
    for k in range(n):
        x = 2.5 * k / (n - 1)
        e = (0.0, 0.0, 0.0, 0.05 * Z[k % 10], 0.04 * Z[k % 10], 0.0)
        rec.write("/riskpilot/cycle", _cycle(k, "AUTO", True, (x, y, 0.0), plan_id=1, idx=0, plan_t=k * 0.05,
                                             ref=(x, y, 0.0), e=e), _t(k))
    for i, dropped in enumerate(texts_dropped):
        t = _t(n - len(texts_dropped) + i)
        rec.write("/riskpilot/health", LoopHealth(t, cycles=n, status_texts_dropped=dropped), t)
    rec.close()


def write_channels(path: Path, channels: list[tuple[str, str, str, bytes, list[bytes]]], chunk_size: int = 1024) -> None:
    """An MCAP file written with python mcap's Writer (not the Recorder): one channel per (topic, message
    encoding, schema encoding, schema data, message payloads), the messages interleaved in log-time order, e.g.
    a CDR or protobuf channel next to JSON ones, or topics whose names collide as file names."""
    import json as _json

    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        w.start("riskpilot-test", "synth.write_channels")
        ids = []
        for k, (topic, enc, sch_enc, sch_data, _msgs) in enumerate(channels):
            sid = w.register_schema(f"test.Schema{k}", sch_enc, sch_data) if sch_enc else 0
            ids.append(w.register_channel(topic, enc, sid))
        n = max((len(c[4]) for c in channels), default=0)
        for i in range(n):
            for cid, (_topic, _enc, _se, _sd, msgs) in zip(ids, channels):
                if i < len(msgs):
                    w.add_message(cid, _t(i), msgs[i], _t(i), i)
        w.add_metadata("riskpilot.test", {"note": _json.dumps("written by synth.write_channels")})
        w.finish()


def rewrite(src: Path, dst: Path, edit: Any) -> None:
    """Copy the log `src` to `dst` (schemas, channels, metadata, messages with their times) with each JSON
    message passed through `edit(topic, dict) -> dict` first: a log as another software version would write it
    (a field missing, say), read back by the tools from a real file."""
    import json as _json

    from mcap.reader import make_reader
    from mcap.writer import Writer

    with src.open("rb") as f, dst.open("wb") as out:
        r = make_reader(f)
        s = r.get_summary()
        assert s is not None
        w = Writer(out, chunk_size=16 * 1024)
        w.start("riskpilot-recorder", "synth.rewrite")
        sid = {k: w.register_schema(sch.name, sch.encoding, sch.data) for k, sch in s.schemas.items()}
        cid = {k: w.register_channel(ch.topic, ch.message_encoding, sid.get(ch.schema_id, 0))
               for k, ch in s.channels.items()}
        for m in r.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        for _sch, ch, msg in r.iter_messages(log_time_order=False):
            data = _json.dumps(edit(ch.topic, _json.loads(msg.data))).encode()
            w.add_message(cid[ch.id], msg.log_time, data, msg.publish_time, msg.sequence)
        w.finish()


def without(topic: str, *keys: str) -> Any:
    """An edit for `rewrite`: the messages on `topic` lose the fields `keys`."""
    def edit(t: str, d: dict[str, Any]) -> dict[str, Any]:
        if t == topic:
            for k in keys:
                d.pop(k, None)
        return d
    return edit
