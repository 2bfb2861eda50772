"""Onboard loop benchmarks: lockstep speed of the whole autopilot, and real-time cycle cost while replanning.

Run: python bench/bench_loop.py [--sim-s 3600] [--rt-s 60] [--skip-lockstep] [--skip-realtime]

1. Lockstep: the unchanged Autopilot (20 Hz, EKF on GNSS/compass/gyro, executor, allocation, failsafes,
   in-line planner) flies a patrol of four goals in open water with the paper's regular waves on a
   SimClock against VesselSim (200 Hz plant) for `--sim-s` simulated seconds (default: one hour).
   Prints simulated seconds per wall second and per CPU second of this process (target >= 300x); then the
   same patrol recorded to MCAP with the lockstep's inline Recorder (every cycle, plan and status, as
   `sim lockstep --log` writes), and the log's size.
2. Real time: the same loop at 50 Hz on MonotonicClock, the planner in its worker process
   (ProcessReplanner) asked to replan every second, for `--rt-s` seconds.  Prints the p99 and max of the
   control cycle's compute time over every cycle and the share of deadline misses (targets: p99 <= 5 ms,
   misses <= 0.1 %).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from autopilot.blas_threads import limit_blas_threads
from autopilot.clock import MonotonicClock
from autopilot.config import load_vessel
from autopilot.failsafe import FailsafeConfig
from autopilot.loop import Autopilot, AutopilotConfig
from autopilot.loop_config import LoopConfig
from autopilot.messages import ArmCommand, GoalCommand, SetModeCommand, VehicleMode
from autopilot.replan import ProcessReplanner
from autopilot.scenario import Scenario
from hil_sim.lockstep import SLICE_NS, build_mission, sil_config, waves_config
from hil_sim.lockstep_ports import LockstepState, LockstepThruster, ScriptedGcs
from hil_sim.vessel_sim import VesselSim
from planner.trims import TrimLibrary
from planner.world import Goal, Pose, World

PATROL = ((3.0, 0.0), (3.0, 3.0), (0.0, 3.0), (0.0, 0.0))


def open_water() -> Scenario:
    v = load_vessel(None)
    world = World("patrol", Pose(0.0, 0.0, 0.0), Goal(*PATROL[0], 0.2), (),
                  np.array([[-5.0, -5.0], [8.0, -5.0], [8.0, 8.0], [-5.0, 8.0]]),
                  footprint_radius_m=v.hull.footprint_radius_m)
    return Scenario("patrol", "<bench>", world, v, (0.0, 0.0, 0.0))


def bench_lockstep(sim_s: float, record: Path | None = None) -> float:
    sc = open_water()
    m = build_mission(sc, waves_config("paper", 1), 1, config=sil_config(risk_budget=0.5), record_path=record)
    ap, gcs = m.autopilot, m.gcs
    leg = 0
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    t = 0
    end = round(sim_s * 1e9)
    while t < end:
        t += SLICE_NS
        ap.run(until_ns=t)
        if ap.goal_reached:
            leg += 1
            x, y = PATROL[leg % len(PATROL)]
            now_s = t * 1e-9
            gcs.script.extend([(now_s, GoalCommand(0, x, y)), (now_s, SetModeCommand(0, VehicleMode.AUTO))])
            ap.commands.goal_reached = False
    ap.stop()
    if m.recorder is not None:
        m.recorder.close()
    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    what = "lockstep" if record is None else f"lockstep recorded ({record.stat().st_size / 2**20:.1f} MiB of MCAP)"
    print(f"{what}: {sim_s:.0f} s simulated ({ap.cycle} cycles at "
          f"{ap.cfg.loop.rate_hz:g} Hz, {leg} goals reached, {ap.plans_adopted} plans adopted) in {wall:.1f} s wall "
          f"= {sim_s / wall:.0f}x real time [CPU {cpu:.1f} s: {sim_s / cpu:.0f}x] (target >= 300x)")
    return wall


class _SinceStart:
    """MonotonicClock counted from its creation (the simulator's sensor grids start at t = 0)."""

    def __init__(self) -> None:
        self._mono = MonotonicClock()
        self._t0 = self._mono.now_ns()

    def now_ns(self) -> int:
        return self._mono.now_ns() - self._t0

    def sleep_until_ns(self, t_ns: int) -> None:
        self._mono.sleep_until_ns(t_ns + self._t0)


def bench_realtime(rt_s: float) -> None:
    sc = open_water()
    clock = _SinceStart()
    cfg = AutopilotConfig(LoopConfig(rate_hz=50.0, replan_period_s=1.0, planner_deadline_s=0.5, telemetry_hz=4.0),
                          FailsafeConfig(risk_budget=0.5), replan_lead_s=0.5)
    w = sc.world
    rp = ProcessReplanner(sc.vessel)
    rp.start(wait_ready_s=60.0)
    trims = TrimLibrary(sc.vessel)
    sim = VesselSim(sc.vessel, waves_config("paper", 1), 1, start=(w.start.x_m, w.start.y_m, w.start.psi_rad),
                    t0_ns=clock.now_ns())
    far = Goal(6.0, 6.0, 0.2)    # a long way: the vessel flies (and replans every second) for the whole run
    gcs = ScriptedGcs(clock, [(0.0, ArmCommand(0, True, force=True)), (0.0, GoalCommand(0, far.x_m, far.y_m)),
                              (0.0, SetModeCommand(0, VehicleMode.AUTO))])
    ap = Autopilot(sc.vessel, w, clock, LockstepThruster(sim, clock), LockstepState(sim, clock), gcs, rp, None, cfg,
                   trims=trims)
    compute: list[int] = []
    ap.observers.append(lambda c, tr: compute.append(c.compute_ns))
    ap.run(until_ns=clock.now_ns() + round(rt_s * 1e9))
    health = ap.scheduler.health() if ap.scheduler is not None else None
    ap.stop()
    arr = np.array(compute[50:], dtype=float) * 1e-6      # skip the first second (start-up)
    ctl = health.task("control") if health is not None else None
    requests = ap.manager._next_id - 1
    share = ctl.misses / max(ctl.runs, 1) if ctl is not None else float("nan")
    print(f"real time 50 Hz, {rt_s:.0f} s, planner process replanning every 1 s ({requests} requests, "
          f"{ap.plans_adopted} plans adopted): control compute p50 {np.percentile(arr, 50):.2f} ms, "
          f"p99 {np.percentile(arr, 99):.2f} ms, max {arr.max():.2f} ms (target p99 <= 5 ms); "
          f"deadline misses {ctl.misses if ctl else -1} of {ctl.runs if ctl else -1} = {share:.3%} (target <= 0.1 %), "
          f"releases skipped {ctl.skipped if ctl else -1}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=3600.0, help="lockstep simulated duration (s)")
    ap.add_argument("--rt-s", type=float, default=60.0, help="real-time run duration (s)")
    ap.add_argument("--skip-lockstep", action="store_true")
    ap.add_argument("--skip-realtime", action="store_true")
    args = ap.parse_args()
    limit_blas_threads(1)
    if not args.skip_lockstep:
        bare = bench_lockstep(args.sim_s)
        with tempfile.TemporaryDirectory() as tmp:
            recorded = bench_lockstep(args.sim_s, Path(tmp) / "patrol.mcap")
        print(f"recording costs {100 * (recorded / bare - 1):+.0f} % wall time in lockstep")
    if not args.skip_realtime:
        bench_realtime(args.rt_s)


if __name__ == "__main__":
    main()
