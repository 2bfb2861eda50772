"""The [loop] section: defaults, 20 Hz by default and 50 Hz on request, ranges and cross-field checks."""

from __future__ import annotations

import tomllib

import pytest

from autopilot.config import SERVICE_SECTIONS, builtin_text, load_vessel
from autopilot.loop_config import LOOP_FIELDS, LoopConfig, default_loop_config, loop_config_from_dict
from planner.errors import ConfigError


def test_defaults_are_20_hz_with_a_0_2_s_watchdog() -> None:
    cfg = default_loop_config()
    assert cfg == LoopConfig()
    assert (cfg.rate_hz, cfg.period_ns, cfg.control_budget_ns) == (20.0, 50_000_000, 25_000_000)
    assert cfg.watchdog_ns == 200_000_000
    assert (cfg.telemetry_period_ns, cfg.health_period_ns) == (250_000_000, 1_000_000_000)
    assert (cfg.replan_period_ns, cfg.planner_deadline_ns) == (10_000_000_000, 2_000_000_000)
    assert loop_config_from_dict(None) == cfg


def test_50_hz_is_one_key() -> None:
    cfg = loop_config_from_dict({"rate_hz": 50}, "boat.toml")
    assert cfg.period_ns == 20_000_000 and cfg.control_budget_ns == 10_000_000


@pytest.mark.parametrize("table, match", [
    ({"rate_hz": 0.5}, r"boat.toml: 'loop.rate_hz' = 0.5 is out of range \[1, 100\] Hz"),
    ({"rate_hz": 101}, "out of range"),
    ({"rate_hz": "fast"}, "must be a number"),
    ({"stats_window": 10.5}, "must be an integer"),
    ({"rate": 20}, "unknown key 'loop.rate'"),
    ({"rate_hz": 5, "telemetry_hz": 10}, "'loop.telemetry_hz' = 10 exceeds 'loop.rate_hz' = 5"),
    ({"rate_hz": 5, "watchdog_s": 0.3}, "shorter than two control periods"),
    ({"health_hz": 30}, "'loop.health_hz' = 30 exceeds"),
])
def test_bad_values_are_one_clear_error(table: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        loop_config_from_dict(table, "boat.toml")


def test_every_field_documents_unit_range_default_and_matches_the_dataclass() -> None:
    assert [f.key for f in LOOP_FIELDS] == list(LoopConfig.__dataclass_fields__)
    for f in LOOP_FIELDS:
        assert f.unit and f.doc and f.default is not None
        assert getattr(LoopConfig(), f.key) == f.default


def test_a_vessel_config_with_loop_and_failsafe_sections_still_loads(tmp_path) -> None:
    assert "loop" in SERVICE_SECTIONS and "failsafe" in SERVICE_SECTIONS
    text = builtin_text("vessel.toml") + "\n[loop]\nrate_hz = 50\n\n[failsafe]\nrisk_budget = 0.01\n"
    path = tmp_path / "vessel.toml"
    path.write_text(text)
    load_vessel(path)  # the planner's loader accepts the onboard sections
    data = tomllib.loads(text)
    from autopilot.failsafe import failsafe_config_from_dict

    assert loop_config_from_dict(data["loop"], str(path)).rate_hz == 50.0
    assert failsafe_config_from_dict(data["failsafe"], str(path)).risk_budget == 0.01
