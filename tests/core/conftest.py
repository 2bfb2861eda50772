"""Shared fixtures of the core (planner math) tests: the built-in vessel, its trim library, simple worlds."""

from __future__ import annotations

import pytest

from autopilot.config import load_vessel
from planner.model import VesselModel
from planner.trims import TrimLibrary
from planner.vessel import VesselConfig


@pytest.fixture(scope="session")
def cfg() -> VesselConfig:
    return load_vessel(None)


@pytest.fixture(scope="session")
def lib(cfg: VesselConfig) -> TrimLibrary:
    return TrimLibrary(cfg)


@pytest.fixture(scope="session")
def fixed_lib(cfg: VesselConfig) -> TrimLibrary:
    """The trim library with one affine model per trim (no relinearisation): the paper's predictor."""
    return TrimLibrary(cfg.with_planner(linearization="fixed"))


@pytest.fixture(scope="session")
def model(cfg: VesselConfig) -> VesselModel:
    return VesselModel(cfg.model)

