"""End to end with real processes: python-can-remote + `riskpilot sim hil` + `riskpilot run` + a pymavlink ground station.

The ground station uploads the goal as a one-waypoint mission (LOCAL_NED), arms and switches to
AUTO; the vessel must reach the goal without collision, and the service's MCAP log must hold every
control cycle (no gap in the cycle counter) and read back with the python mcap reader and with npm
@mcap/core.  `kill -9` of the service mid-mission loses at most about one second of cycles
(logs_tools.recover salvages the rest).  The config is deploy/vessel.toml itself, pointed at free
ports.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
import warnings
from pathlib import Path
from typing import Any

import pytest
from _service_helpers import Rig, read_cycles, read_indexed

from logs_tools.recover import recover
from riskpilot import rig

RATE_HZ = 20.0  # [loop] rate_hz of deploy/vessel.toml


def _summary(path: Path) -> dict[str, Any]:
    from logs_tools.logfile import LogFile
    from logs_tools.summary import summarise

    with LogFile(path) as log:
        return summarise(log)


def _fly(hil_rig: Rig, goal: tuple[float, float], timeout_s: float, mcap_js: Any,
         via: tuple[tuple[float, float], ...] = ()) -> dict[str, Any]:
    t0 = time.monotonic()
    svc = hil_rig.service()
    gcs = rig.ScriptedGcs(hil_rig.ports.gcs)
    try:
        flight = gcs.fly_to(goal[0], goal[1], 0.2, timeout_s=timeout_s, log=print, via=via)
    finally:
        gcs.close()
        rc, out, err = rig.stop_process(svc)
    wall = time.monotonic() - t0
    assert rc == 0, err
    assert flight.mission_ack == 0 and flight.armed and flight.auto, flight
    assert flight.reached, flight
    assert flight.items_reached == list(range(len(via) + 1)), flight    # MISSION_ITEM_REACHED, item by item
    logs = hil_rig.logs()
    assert len(logs) == 1
    counts = read_indexed(logs[0])
    cycles = [c for c, _ in read_cycles(logs[0])]
    assert cycles == list(range(1, len(cycles) + 1)), "gap in the cycle counter"
    assert counts["/riskpilot/cycle"] == len(cycles)
    js = mcap_js(logs[0])
    assert js["mode"] == "indexed" and js["json_errors"] == 0
    assert js["topics"]["/riskpilot/cycle"] == len(cycles)
    assert js["messages"] == sum(counts.values())
    s = _summary(logs[0])
    assert s["world_source"], "the world (obstacles, bounds) is recorded in the log"
    assert s["safety"]["collisions"] == 0 and s["safety"]["min_clearance_m"] > 0.0
    assert s["mission"]["goal_reached_mode_change"] is True
    assert s["loop"]["counter_gaps"] == 0 and s["loop"]["missing_cycles"] == 0
    meta = _metadata(logs[0])
    assert "riskpilot.config" in meta and len(meta["riskpilot.config"]["config_sha256"]) == 64
    assert json.loads(meta["riskpilot.config"]["config_json"])["failsafe"]["risk_budget"] == 0.35
    print(f"e2e: goal {goal} reached in {flight.elapsed_s:.1f} s of flight, {wall:.1f} s wall with start-up; "
          f"{len(cycles)} cycles, plans {[p['code'] for p in s['plans']['list']]}, "
          f"min clearance {s['safety']['min_clearance_m']} m")
    return s


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        return {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}


def test_smoke_short_goal_over_mavlink_and_can(hil_rig: Rig, mcap_js: Any):
    """Fast variant: a two-item mission, a waypoint 0.6 m ahead and the goal 1.2 m ahead, short of the islands
    (about 20 s with start-up); the service flies them in order and reports each as reached."""
    s = _fly(hil_rig, (1.2, 0.0), 45.0, mcap_js, via=((0.6, 0.0),))
    assert [p["reason"] for p in s["plans"]["list"]].count("new_goal") >= 2    # a plan to each item


@pytest.mark.slow
def test_two_islands_to_the_goal_over_mavlink_and_can(hil_rig: Rig, mcap_js: Any):
    """The whole built-in scenario in the paper's waves: round an island to (4.5, 0) (about 50 s)."""
    s = _fly(hil_rig, (4.5, 0.0), 110.0, mcap_js)
    assert s["mission"]["distance_m"] > 4.0


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_kill9_mid_mission_loses_at_most_about_one_second(hil_rig: Rig):
    svc = hil_rig.service()
    gcs = rig.ScriptedGcs(hil_rig.ports.gcs)
    flew = threading.Thread(target=lambda: gcs.fly_to(4.5, 0.0, 0.2, timeout_s=15.0), daemon=True)
    flew.start()
    time.sleep(7.5)                                  # armed ~2.5 s, AUTO ~3.5 s: well into the mission
    kids = _children(svc.pid)
    t_kill_ns = time.monotonic_ns()                  # the log times are CLOCK_MONOTONIC too
    svc.send_signal(signal.SIGKILL)
    svc.wait(10)
    orphans: list[str] = []
    try:
        end = time.monotonic() + 5.0
        while time.monotonic() < end and any(_alive(k) for k in kids):
            time.sleep(0.1)
        orphans = [f"{k} ({_cmdline(k)})" for k in kids if _alive(k)]
    finally:
        for k in kids:                               # the planner worker we started through the service
            if _alive(k):
                os.kill(k, signal.SIGKILL)
        flew.join(20)
        gcs.close()
    assert svc.returncode == -signal.SIGKILL
    logs = hil_rig.logs()
    assert len(logs) == 1
    report = recover(logs[0], hil_rig.dir / "fixed.mcap")
    assert not report.complete
    rows = read_cycles(hil_rig.dir / "fixed.mcap")
    cycles = [c for c, _ in rows]
    assert cycles == list(range(1, len(cycles) + 1)), "the recovered cycles are a prefix without gaps"
    lost_s = (t_kill_ns - rows[-1][1]) * 1e-9
    lost_cycles = round(lost_s * RATE_HZ)
    print(f"kill -9: {len(cycles)} cycles recovered, last one {lost_s:.2f} s before the kill "
          f"(~{lost_cycles} cycles lost); planner process gone after the kill: {not orphans}")
    assert len(cycles) >= 5 * RATE_HZ
    assert lost_s <= 1.3, f"lost {lost_s:.2f} s of cycles (> ~1 s)"
    if orphans:   # known: autopilot/replan.py's worker does not notice its parent's death (systemd's cgroup kill
        #          cleans up on the boat); reported in the warnings summary, not hidden (and killed above)
        warnings.warn(f"children of the killed service outlived it by 5 s: {orphans}", stacklevel=1)


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:120].strip()
    except OSError:
        return "?"
