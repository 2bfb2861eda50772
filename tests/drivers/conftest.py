"""Fixtures of the driver tests: the python-can-remote server process and the port rigs."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator

import pytest
from _drv_common import free_tcp_port
from _drv_proc import start_can_remote
from _drv_thruster import (
    ThrusterRig,
    can_remote_rig,
    can_virtual_rig,
    mavlink_2proc_rig,
    mavlink_thruster_rig,
    stop_children,
)
from _drv_vehicle import VehicleRig, vehicle_rig


@pytest.fixture(scope="session")
def can_remote_url() -> Iterator[str]:
    """A python-can-remote server (its own process) hosting virtual channel 'hil' on 127.0.0.1 only."""
    port = free_tcp_port()
    try:
        proc = start_can_remote(port)
    except RuntimeError as exc:
        pytest.fail(str(exc))
    yield f"ws://127.0.0.1:{port}/"
    proc.terminate()
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()


THRUSTER_KINDS = ["can-virtual", "can-remote-2proc", "mavlink-udp", "mavlink-udp-signed", "mavlink-udp-2proc"]
VEHICLE_KINDS = ["udp", "udp-signed", "serial"]
SOURCE_KINDS = ["udp", "udp-signed", "serial", "udp-navlink"]


@pytest.fixture(scope="session", autouse=True)
def _stop_fake_thrusters() -> Iterator[None]:
    yield
    stop_children()


@pytest.fixture(params=THRUSTER_KINDS)
def thruster_rig(request: pytest.FixtureRequest) -> Iterator[ThrusterRig]:
    kind = request.param
    if kind == "can-virtual":
        rig = can_virtual_rig()
    elif kind == "can-remote-2proc":
        rig = can_remote_rig(request.getfixturevalue("can_remote_url"))
    elif kind == "mavlink-udp-2proc":
        rig = mavlink_2proc_rig()
    else:
        rig = mavlink_thruster_rig(signed=kind.endswith("signed"))
    yield rig
    rig.close()


@pytest.fixture(params=VEHICLE_KINDS)
def vehicle(request: pytest.FixtureRequest) -> Iterator[VehicleRig]:
    rig = vehicle_rig(request.param)
    yield rig
    rig.close()


@pytest.fixture(params=SOURCE_KINDS)
def nav_rig(request: pytest.FixtureRequest) -> Iterator[VehicleRig]:
    rig = vehicle_rig(request.param)
    yield rig
    rig.close()
