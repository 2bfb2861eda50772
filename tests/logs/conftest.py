"""Fixtures of the log-tools tests: MCAP logs written by the project's Recorder (see synth.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import synth  # noqa: E402
from _logs_helpers import MCAP_JS, RUNS  # noqa: E402


@pytest.fixture(scope="session")
def mission(tmp_path_factory: pytest.TempPathFactory) -> synth.Truth:
    """The 20 s mission log (synth.write_mission) and what was written into it."""
    return synth.write_mission(tmp_path_factory.mktemp("mission") / "mission.mcap")


@pytest.fixture(scope="session")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    d = tmp_path_factory.mktemp("runs")
    paths = []
    for i, (p, hit) in enumerate(RUNS):
        path = d / f"run{i}.mcap"
        synth.write_run(path, p, hit)
        paths.append(path)
    return paths


@pytest.fixture
def mcap_js() -> Any:
    """Run tools/mcap-js/read_mcap.mjs on a file; skips (with the reason) without node or node_modules."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the @mcap/core cross-check needs node 20")
    if not (MCAP_JS / "node_modules" / "@mcap" / "core").is_dir():
        pytest.skip("tools/mcap-js/node_modules missing: run `npm install` in tools/mcap-js")

    def run(path: str | Path, *extra: str) -> dict[str, Any]:
        proc = subprocess.run([node, str(MCAP_JS / "read_mcap.mjs"), str(path), *extra],
                              capture_output=True, text=True, timeout=60, cwd=MCAP_JS)
        assert proc.returncode == 0, f"read_mcap.mjs failed: {proc.stderr}"
        return json.loads(proc.stdout)

    return run
