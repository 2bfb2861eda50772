"""Bench: `riskpilot log summary` on a one-hour, 50 Hz log (180 000 ControlCycle records); target <= 10 s.

The log is written with the project's Recorder (lossless, SimClock) into a temporary directory:
cycles flying a straight reference past two islands with a wavy error, a plan request / result /
adoption every 10 s (each with a 60-point reference and envelope), a mode change and a failsafe
every few minutes, link statistics every second.  `summary --json` then runs as its own process
(as a user would run it), so its wall time includes interpreter start-up and its peak RSS is
its own (getrusage of the child).

    python bench/bench_logs.py [--hours 1] [--rate-hz 50] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from autopilot.clock import SimClock
from autopilot.config import builtin_vessel_dict
from autopilot.messages import LinkStats
from autopilot.recorder import Recorder
from autopilot.records import (
    TOPICS,
    ControlCycle,
    EnvelopePoint,
    ErrorVector,
    EstimatedState,
    FailsafeEvent,
    ModeChange,
    PlanEvent,
    PlanEventKind,
    PlanReason,
    ReferencePoint,
    ReferenceState,
)
from logs_tools.world_meta import WORLD_METADATA, world_metadata
from planner.world import Goal, Pose, World

SD = ErrorVector(0.02, 0.02, 0.01, 0.05, 0.04, 0.03)
MEAN = ErrorVector()


def generate(path: Path, hours: float, rate_hz: float) -> int:
    n = int(round(hours * 3600 * rate_hz))
    period = int(round(1e9 / rate_hz))
    islands = (np.array([[50.0, 5.0], [80.0, 5.0], [80.0, 30.0], [50.0, 30.0]]),
               np.array([[50.0, -30.0], [80.0, -30.0], [80.0, -5.0], [50.0, -5.0]]))
    world = World("bench", Pose(0, 0, 0), Goal(1e4, 0, 5), islands, None, (), 0.15)
    clock = SimClock(0)
    rec = Recorder(path, clock, lossless=True)
    for topic, cls in TOPICS.items():
        rec.register(topic, cls)
    rec.register("/riskpilot/link/gcs", LinkStats)
    cfg = builtin_vessel_dict()
    cfg["loop"] = {"rate_hz": rate_hz}
    rec.add_config(cfg, "bench")
    rec.add_metadata(WORLD_METADATA, world_metadata(world))
    rec.start()
    rng = np.random.default_rng(1)
    z = rng.standard_normal((n, 6))
    speed = 0.3
    per_plan = int(10 * rate_hz)
    for k in range(n):
        t = k * period
        clock.set_ns(t)
        ts = t * 1e-9
        x, y = speed * ts, 2.0 * math.sin(ts / 60.0)
        if k % per_plan == 0:
            rid = k // per_plan + 1
            ref = tuple(ReferencePoint(j * 0.5, x + speed * j * 0.5, y, 0.0) for j in range(60))
            env = tuple(EnvelopePoint(j * 0.5, x + speed * j * 0.5, y, 0.05, 0.04) for j in range(60))
            for kind in (PlanEventKind.REQUESTED, PlanEventKind.RESULT, PlanEventKind.ADOPTED):
                rec.write("/riskpilot/plan", PlanEvent(t, rid, kind, PlanReason.PERIODIC, status="exact", code="aaa",
                                                       p_hit=0.001, cost_s=30.0, duration_s=30.0, start_x_m=x,
                                                       start_y_m=y, start_heading_rad=0.0, start_u_mps=speed,
                                                       start_v_mps=0.0, start_r_radps=0.0,
                                                       reference=ref, envelope=env), t)
        if k % int(300 * rate_hz) == 0 and k:
            rec.write("/riskpilot/mode", ModeChange(t, "AUTO", "HOLD", "bench", True), t)
            rec.write("/riskpilot/mode", ModeChange(t, "HOLD", "AUTO", "bench", True), t)
            rec.write("/riskpilot/failsafe", FailsafeEvent(t, ("gcs_lost",), ("gcs_lost",), (), "slow", "bench"), t)
        if k % int(rate_hz) == 0:
            rec.write("/riskpilot/link/gcs", LinkStats(t, tx=k, rx=k, rejected={"unsigned": k // 1000}), t)
        zk = z[k]
        e = ErrorVector(*(float(v) for v in zk * (0.02, 0.02, 0.01, 0.05, 0.04, 0.03)))
        rec.write("/riskpilot/cycle", ControlCycle(
            t_ns=t, cycle=k, mode="AUTO", armed=True,
            state=EstimatedState(x + e.x_m, y + e.y_m, e.psi_rad, speed, 0.0, 0.0), state_age_ns=5_000_000,
            gcs_age_ns=100_000_000, plan_id=1, plan_t_s=ts, maneuver_index=0, maneuver_letter="a",
            maneuver_kind="trim", maneuver_t_s=ts, reference=ReferenceState(x, y, 0.0, speed, 0.0, 0.0),
            error=e, predicted_mean=MEAN, predicted_sd=SD, cmd_thrust_n=2.0, cmd_azimuth_rad=0.01 * float(zk[0]),
            cmd_enable=True, cmd_sent=True, lateness_ns=int(200_000 + 50_000 * abs(float(zk[1]))),
            compute_ns=int(1_500_000 + 100_000 * abs(float(zk[2])))), t)
    health = rec.close()
    assert health.dropped == 0, health
    return n


def _summary(path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "logs_tools", "summary", str(path), "--json"],
                          capture_output=True, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--rate-hz", type=float, default=50.0)
    ap.add_argument("--keep", metavar="DIR", help="write the log into DIR and keep it")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-logs-") as tmp:
        out = Path(args.keep or tmp)
        out.mkdir(parents=True, exist_ok=True)
        small = out / "bench_1min.mcap"                 # memory baseline: the same summary on one minute
        small.unlink(missing_ok=True)
        generate(small, 1 / 60, args.rate_hz)
        _summary(small)
        rss_small = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        path = out / "bench_1h.mcap"
        path.unlink(missing_ok=True)
        t0 = time.perf_counter()
        n = generate(path, args.hours, args.rate_hz)
        gen_s = time.perf_counter() - t0
        size = path.stat().st_size
        t0 = time.perf_counter()
        proc = _summary(path)
        sum_s = time.perf_counter() - t0
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        rss_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        s = json.loads(proc.stdout)
        print(f"log: {n} ControlCycle records ({args.hours:g} h at {args.rate_hz:g} Hz), {size / 2**20:.1f} MiB, "
              f"generated in {gen_s:.1f} s ({1e6 * gen_s / n:.0f} us/cycle)")
        print(f"summary: {sum_s:.2f} s wall (whole CLI process, target <= 10 s), peak RSS {rss_mib:.0f} MiB "
              f"(one-minute log: {rss_small:.0f} MiB)")
        print(f"  cycles {s['mission']['cycles']}, duration {s['mission']['duration_s']} s, "
              f"distance {s['mission']['distance_m']} m, plans {s['plans']['requests']}, "
              f"x band 1 sd {s['bands']['x_m']['within_1sigma']:.4f} / 2 sd {s['bands']['x_m']['within_2sigma']:.4f}, "
              f"min clearance {s['safety']['min_clearance_m']} m")
        return 0 if sum_s <= 10.0 else 1


if __name__ == "__main__":
    sys.exit(main())
