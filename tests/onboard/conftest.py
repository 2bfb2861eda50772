"""Shared fixtures of the onboard-loop tests: the built-in vessel config."""

from __future__ import annotations

import pytest

from autopilot.config import load_vessel
from planner.vessel import VesselConfig


@pytest.fixture(scope="session")
def cfg() -> VesselConfig:
    return load_vessel(None)
