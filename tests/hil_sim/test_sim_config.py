"""The [sim] config: defaults, validation with clear errors, builders, and the generated reference in the docs."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from autopilot.config import load_vessel
from hil_sim.disturbance_file import ReplayDisturbance, record_disturbance, write_disturbance
from hil_sim.sensors import Gnss
from hil_sim.sim_config import SUBTABLES, build_disturbance, build_sensors, config_reference_markdown, parse_sim
from hil_sim.waves import CalmWater, WaveDisturbance
from planner.errors import ConfigError

VESSEL = load_vessel(None)
DOC = Path(__file__).resolve().parents[2] / "docs" / "simulator.md"


def test_an_empty_sim_section_gives_calm_water_and_the_default_sensors() -> None:
    cfg = parse_sim({}, "v.toml")
    assert cfg.waves.kind == "none" and cfg.seed == 1 and cfg.dvl is None
    assert cfg.gnss is not None and cfg.gnss.timing.rate_hz == 5.0
    assert isinstance(build_disturbance(cfg, VESSEL), CalmWater)
    assert set(build_sensors(cfg).sensors) == {"gnss", "heading", "gyro"}


def test_a_toml_sim_section_builds_a_jonswap_sea_with_current_and_outages() -> None:
    doc = tomllib.loads("""
        [sim]
        seed = 4
        [sim.waves]
        kind = "jonswap"
        hs_m = 0.03
        tp_s = 0.6
        spreading_s = 6
        [sim.current]
        speed_mps = 0.05
        direction_to_deg = 90
        [sim.gnss]
        outages_s = [[10.0, 12.0]]
        dropout_prob = 0.1
        [sim.dvl]
        enabled = true
        [sim.plant]
        dt_s = 0.01
    """)
    cfg = parse_sim(doc["sim"], "v.toml", extra=("plant",))
    dist = build_disturbance(cfg, VESSEL)
    assert isinstance(dist, WaveDisturbance) and dist.comp.m0_m2 == pytest.approx((0.03 / 4) ** 2)
    assert dist.current_ne_mps(0) == pytest.approx((0.0, 0.05), abs=1e-15)
    assert cfg.gnss is not None and cfg.gnss.timing.outages_s == ((10.0, 12.0),)
    sensors = build_sensors(cfg)
    assert isinstance(sensors.sensors["gnss"], Gnss) and "dvl" in sensors.sensors


def test_replay_kind_reads_the_file_relative_to_the_config_folder(tmp_path: Path) -> None:
    rec = record_disturbance(CalmWater(), 100, 10_000_000)
    write_disturbance(tmp_path / "calm.npz", rec)
    cfg = parse_sim({"waves": {"kind": "replay", "file": "calm.npz", "replay_end": "hold"}}, "v.toml",
                    base_dir=tmp_path)
    dist = build_disturbance(cfg, VESSEL)
    assert isinstance(dist, ReplayDisturbance) and dist.end == "hold"


@pytest.mark.parametrize("table,words", [
    ({"waves": {"kind": "tsunami"}}, "'sim.waves.kind' must be one of"),
    ({"waves": {"kind": "replay"}}, "'sim.waves.file' must name"),
    ({"waves": {"hs_m": -1.0}}, "'sim.waves.hs_m' = -1 is out of range"),
    ({"waves": {"kind": "pm", "hs_m": 1.0, "tp_s": 0.5}}, "steeper than breaking"),
    ({"gnss": {"outages_s": [[5.0, 1.0]]}}, "'sim.gnss.outages_s'"),
    ({"gnss": {"outages_s": 3}}, "array of [start_s, end_s]"),
    ({"gyro": {"rate_hz": "fast"}}, "'sim.gyro.rate_hz' must be a number"),
    ({"heading": {"kind": "dual_antenna", "deviation_deg": 2.0}}, "[sim.heading]"),
    ({"plant": {}}, "unknown key 'sim.plant'"),
    ({"current": {"knots": 2}}, "unknown key 'sim.current.knots'"),
])
def test_bad_values_are_one_config_error_naming_the_key(table: dict, words: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_sim(table, "v.toml")
    assert words in str(info.value) and str(info.value).startswith("v.toml")


def test_the_docs_hold_the_generated_reference_of_every_field() -> None:
    text = DOC.read_text(encoding="utf-8")
    assert config_reference_markdown() in text, "regenerate docs/simulator.md sec. 5 from config_reference_markdown()"
    for name, spec in SUBTABLES.items():
        assert f"`[sim.{name}]`" in text and all(f"`{f.key}`" in text for f in spec)
