"""The vessel a service log was flown with, recovered by the log tools: the service records its resolved config
(ServiceConfig.resolved: the vessel as plain data under 'vessel', not a vessel config itself); replay must use that
vessel, with the scenario's planner overrides, not the built-in default.  Lockstep logs record the planner's vessel
the same way."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from autopilot.clock import SimClock
from autopilot.recorder import Recorder
from logs_tools.logfile import LogError, open_log
from riskpilot.service_config import load_service_config

REPO = Path(__file__).resolve().parents[2]


def _as_json(obj: object) -> str:
    return json.dumps(dataclasses.asdict(obj), default=str, sort_keys=True)  # type: ignore[call-overload]


def _service_log(path: Path, cfg) -> Path:
    """The config and attachment calls of riskpilot.service.Service, on a lockstep-style recorder."""
    rec = Recorder(path, SimClock(), inline=True)
    rec.add_config(cfg.resolved(), "test")
    rec.add_attachment(Path(cfg.source).name, "application/toml", cfg.text.encode("utf-8"))
    rec.start()
    rec.close()
    return path


def test_a_service_log_gives_back_its_vessel_with_the_scenarios_planner_overrides(tmp_path: Path) -> None:
    cfg = load_service_config(REPO / "deploy" / "vessel.toml", scenario="harbour")
    assert cfg.vessel.planner.heuristic_weight == 1.5        # the harbour's [planner] override
    vessel, source = open_log(_service_log(tmp_path / "svc.mcap", cfg)).vessel_with_source()
    assert vessel is not None and _as_json(vessel) == _as_json(cfg.vessel)
    assert source == "metadata riskpilot.config (vessel)"


def test_a_recorded_vessel_that_is_not_valid_is_a_log_error_naming_it(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "bad.mcap", SimClock(), inline=True)
    rec.add_config({"vessel": {"hull": {}}}, "test")
    rec.start()
    rec.close()
    with pytest.raises(LogError, match=r"the recorded vessel config is not usable .*riskpilot.config vessel"):
        open_log(tmp_path / "bad.mcap").vessel_with_source()


def test_a_lockstep_log_records_the_planners_vessel(tmp_path: Path) -> None:
    from autopilot.scenario import load_scenario
    from hil_sim.lockstep import run_mission, sil_vessel, waves_config

    sc = load_scenario("two-islands")
    run_mission(sc, waves_config("none", 1), 1, max_time_s=4.0, record_path=tmp_path / "ls.mcap")
    vessel, source = open_log(tmp_path / "ls.mcap").vessel_with_source()
    assert vessel is not None and _as_json(vessel) == _as_json(sil_vessel(sc.vessel))


def test_a_lockstep_log_replays_to_the_same_decisions(tmp_path: Path) -> None:
    """With the planner's vessel, the whole Sigma0 and the start's mean pose error in the log, every replan of
    a mission in waves replays to the same plan, cost and P(hit) (before: 'same plan' with other numbers)."""
    from autopilot.scenario import load_scenario
    from hil_sim.lockstep import run_mission, waves_config
    from logs_tools.replay import replay

    run_mission(load_scenario("two-islands"), waves_config("paper", 1), 1, max_time_s=16.0,
                record_path=tmp_path / "ls.mcap")
    log = open_log(tmp_path / "ls.mcap")
    events = [d for _t, _ts, d in log.messages(["/riskpilot/plan"]) if d["event"] == "result"]
    assert len(events) >= 3 and all(len(d["sigma0"]) == 36 and len(d["start_pose_error"]) == 3 for d in events)
    assert any(abs(v) > 1e-4 for d in events[1:] for v in d["start_pose_error"])      # replans start off the reference
    out = replay(log)
    assert out["requests"] == len(events) and out["same"] == len(events), out


def test_replay_of_a_service_log_flies_its_vessel_and_says_so(tmp_path: Path) -> None:
    from logs_tools.replay import _setup

    cfg = load_service_config(REPO / "deploy" / "vessel.toml", scenario="two-islands")
    world, vessel, notes = _setup(open_log(_service_log(tmp_path / "svc.mcap", cfg)), "two-islands")
    assert _as_json(vessel) == _as_json(cfg.vessel)
    assert any(n.startswith("vessel config from the log: metadata riskpilot.config (vessel)") for n in notes), notes
    assert not any("built-in default vessel" in n for n in notes)
