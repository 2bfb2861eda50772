"""docs/scenario.md documents the scenario file as the loader reads it: the [start] and [goal] tables are the
loader's own field tables, every top-level key is described, the limits are the loader's, and the example
is the built-in two-islands file."""

from __future__ import annotations

from pathlib import Path

from autopilot.scenario import GOAL_FIELDS, MAX_COORD_M, MAX_MOVING_SPEED_MPS, START_FIELDS, TOP_KEYS
from planner.schema import reference_table

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "scenario.md").read_text(encoding="utf-8")


def test_the_start_and_goal_tables_are_the_loaders_fields() -> None:
    for fields in (START_FIELDS, GOAL_FIELDS):
        assert "\n".join(reference_table(fields)) in DOC


def test_every_top_level_key_is_described() -> None:
    for key in TOP_KEYS:
        assert f"`{key}`" in DOC or f"`[{key}]`" in DOC or f"`[[{key}]]`" in DOC, key


def test_the_limits_and_the_example_are_the_loaders() -> None:
    assert f"+/-{MAX_COORD_M:g} m" in DOC and f"at most {MAX_MOVING_SPEED_MPS:g} m/s" in DOC
    example = (ROOT / "autopilot" / "data" / "scenarios" / "two-islands.toml").read_text(encoding="utf-8")
    assert example.rstrip("\n") in DOC
