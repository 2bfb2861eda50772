"""Fixtures of the HIL tests: one python-can-remote server process for the session."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from _hil_helpers import free_tcp_port, start_can_server


@pytest.fixture(scope="session")
def can_server_port() -> Iterator[int]:
    """A python-can-remote server (its own process) hosting virtual channel 'hil' on 127.0.0.1 only."""
    port = free_tcp_port()
    try:
        proc = start_can_server(port)
    except RuntimeError as exc:
        pytest.fail(str(exc))
    yield port
    proc.terminate()
    try:
        proc.wait(5)
    except Exception:
        proc.kill()
        proc.wait()
