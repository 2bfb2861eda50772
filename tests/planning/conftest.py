"""Shared fixtures of the planner tests: the built-in vessel, trim libraries, the built-in scenarios."""

from __future__ import annotations

import pytest

from autopilot.config import load_vessel
from autopilot.scenario import Scenario, load_scenario
from planner.trims import TrimLibrary
from planner.vessel import VesselConfig


@pytest.fixture(scope="session")
def cfg() -> VesselConfig:
    return load_vessel(None)


@pytest.fixture(scope="session")
def trims(cfg: VesselConfig) -> TrimLibrary:
    return TrimLibrary(cfg)


@pytest.fixture(scope="session")
def small_trims(cfg: VesselConfig) -> TrimLibrary:
    """Forward trims only, pure tree search (no dominance merging), plain A*: strictly optimal."""
    return TrimLibrary(cfg.with_planner(trims="abc", turn_trims="ac", merge_heading_deg=0.0, heuristic_weight=1.0))


@pytest.fixture(scope="session")
def two_islands() -> Scenario:
    return load_scenario("two-islands")


@pytest.fixture(scope="session")
def harbour() -> Scenario:
    return load_scenario("harbour")


@pytest.fixture(scope="session")
def two_islands_trims(two_islands: Scenario) -> TrimLibrary:
    return TrimLibrary(two_islands.vessel)


@pytest.fixture(scope="session")
def harbour_trims(harbour: Scenario) -> TrimLibrary:
    return TrimLibrary(harbour.vessel)
