"""The HIL config: the shipped example loads for both processes, URL mirroring, [sim.hil] validation, docs in step."""

from __future__ import annotations

from pathlib import Path

import pytest
from _hil_helpers import HIL_EXAMPLE, REPO, example_text

from autopilot.config import load_vessel
from hil_sim.hil_config import build_sim, config_reference_markdown, load_hil_config, parse_hil, peer_url
from planner.errors import ConfigError


def test_the_example_loads_for_the_hil_and_for_the_service() -> None:
    cfg = load_hil_config(HIL_EXAMPLE)
    assert cfg.nav_url == "udpout:127.0.0.1:14551"
    assert cfg.drivers.drivers.thruster == "can" and cfg.drivers.can.interface == "remote"
    assert cfg.plant_vessel == cfg.vessel == load_vessel(HIL_EXAMPLE)   # the service reads the same file
    sim = build_sim(cfg)
    assert sim.h_ns == 5_000_000 and sim._sqrt_wh is None   # process_noise = false in the example


def test_the_example_vessel_is_the_builtin_vessel() -> None:
    """deploy/hil.toml repeats the built-in vessel (the service needs every section): keep them in step."""
    import tomllib

    from autopilot.config import builtin_vessel_dict

    example = tomllib.loads(HIL_EXAMPLE.read_text(encoding="utf-8"))
    for section, table in builtin_vessel_dict().items():
        assert example.get(section) == table, f"deploy/hil.toml [{section}] differs from autopilot/data/vessel.toml"


@pytest.mark.parametrize("url, mirror", [
    ("udpin:127.0.0.1:14551", "udpout:127.0.0.1:14551"),
    ("udpin:0.0.0.0:14551", "udpout:127.0.0.1:14551"),
    ("udpout:127.0.0.1:14560", "udpin:127.0.0.1:14560"),
])
def test_peer_url_takes_the_other_end(url: str, mirror: str) -> None:
    assert peer_url(url, "x") == mirror


def test_serial_urls_cannot_be_mirrored() -> None:
    with pytest.raises(ConfigError, match="cannot be mirrored"):
        peer_url("serial:/dev/ttyUSB0:57600", "x")


def test_mavlink_thruster_and_plant_vessel_and_overrides(tmp_path: Path) -> None:
    text = example_text()
    heavy = text.replace("m_u_kg = 22.0", "m_u_kg = 44.0")
    (tmp_path / "heavy.toml").write_text(heavy, encoding="utf-8")
    text = text.replace('thruster = "can"', 'thruster = "mavlink"')
    text = text.replace('plant_vessel = ""', 'plant_vessel = "heavy.toml"\nnav_url = "udpout:127.0.0.1:15000"')
    (tmp_path / "hil.toml").write_text(text, encoding="utf-8")
    cfg = load_hil_config(tmp_path / "hil.toml")
    assert cfg.thruster_url == "udpin:127.0.0.1:14560" and cfg.nav_url == "udpout:127.0.0.1:15000"
    assert cfg.plant_vessel.model.m_u_kg == 44.0 and cfg.vessel.model.m_u_kg == 22.0


@pytest.mark.parametrize("table, needle", [
    ({"bogus": 1}, "sim.hil.bogus"),
    ({"step_hz": 333.0}, "sim.hil.step_hz"),
    ({"overtemp_c": 25.0}, "overtemp_c"),
    ({"faults": {"thruster_fault_start_s": 5.0, "thruster_fault_end_s": 1.0}}, "thruster_fault_end_s"),
    ({"faults": {"thruster_fault_code": "ok"}}, "thruster_fault_code"),
    ({"faults": {"latency_ms": -1.0}}, "latency_ms"),
    ({"raw_sensors": "yes"}, "raw_sensors"),
])
def test_bad_hil_tables_are_config_errors_naming_the_key(table: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        parse_hil(table, "f.toml")


def test_docs_hold_the_generated_config_tables() -> None:
    doc = (REPO / "docs" / "hil.md").read_text(encoding="utf-8")
    assert config_reference_markdown() in doc
    assert "## 1. Running it against `riskpilot run`" in doc and "# Real-time HIL" in doc


def test_control_commands_parse_and_refuse_bad_input(tmp_path: Path) -> None:
    from hil_sim.hil import HilRunner

    p = tmp_path / "hil.toml"
    p.write_text(example_text(), encoding="utf-8")
    runner = HilRunner(load_hil_config(p))
    assert runner.control("fault sensor_dropout=gnss,odometry latency_ms=40 azimuth_stuck=on") is None
    assert runner._override is not None and runner._override.sensor_dropout == {"gnss", "odometry"}
    assert runner._override.latency_ms == 40.0 and runner._override.azimuth_stuck
    assert runner.control("fault thruster_failed=1") is None
    assert runner._override.azimuth_stuck and runner._override.thruster_failed   # changes accumulate
    for bad, needle in (("fault state_loss_pct=200", "state_loss_pct"), ("fault thruster_failed=maybe", "0/1"),
                        ("fault sensor_dropout=sonar", "sonar"), ("fault speed=3", "unknown key"),
                        ("fault latency_ms", "KEY=VALUE"), ("fault thruster_fault_code=ok", "expected one of"),
                        ("reboot", "unknown control command")):
        err = runner.control(bad)
        assert err is not None and needle in err, (bad, err)
    assert runner.control("clear") is None and runner._override is None
    assert runner.control("") is None
    assert runner.control("stop") is None and runner._stop.is_set()
