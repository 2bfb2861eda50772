"""The vessel a service log was flown with, recovered by the log tools: the service records its resolved config
(ServiceConfig.resolved, not a vessel config) and attaches its config file; replay must use that vessel, with the
scenario's planner overrides, not the built-in default."""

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


def _service_log(path: Path, cfg, attach: bool) -> Path:
    """The metadata and attachment calls of riskpilot.service.Service, on a lockstep-style recorder."""
    rec = Recorder(path, SimClock(), inline=True)
    rec.add_config(cfg.resolved(), "test")
    if attach:
        rec.add_attachment(Path(cfg.source).name, "application/toml", cfg.text.encode("utf-8"))
    rec.start()
    rec.close()
    return path


def test_a_service_log_gives_back_its_vessel_with_the_scenarios_planner_overrides(tmp_path: Path) -> None:
    cfg = load_service_config(REPO / "deploy" / "vessel.toml", scenario="harbour")
    assert cfg.vessel.planner.heuristic_weight == 1.5        # the harbour's [planner] override
    vessel, source = open_log(_service_log(tmp_path / "svc.mcap", cfg, attach=True)).vessel_with_source()
    assert vessel is not None and _as_json(vessel) == _as_json(cfg.vessel)
    assert source == "attachment vessel.toml with the recorded [planner]"


def test_a_service_log_without_its_config_file_says_the_vessel_is_not_usable(tmp_path: Path) -> None:
    cfg = load_service_config(REPO / "deploy" / "vessel.toml")
    log = open_log(_service_log(tmp_path / "svc.mcap", cfg, attach=False))
    with pytest.raises(LogError, match="no vessel config file attached"):
        log.vessel()


def test_replay_of_a_service_log_flies_its_vessel_and_says_so(tmp_path: Path) -> None:
    from logs_tools.replay import _setup

    cfg = load_service_config(REPO / "deploy" / "vessel.toml", scenario="two-islands")
    world, vessel, notes = _setup(open_log(_service_log(tmp_path / "svc.mcap", cfg, attach=True)), "two-islands")
    assert _as_json(vessel) == _as_json(cfg.vessel)
    assert any(n.startswith("vessel config from the log: attachment vessel.toml with the recorded [planner]")
               for n in notes), notes
    assert not any("built-in default vessel" in n for n in notes)
