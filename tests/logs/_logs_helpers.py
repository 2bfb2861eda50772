"""Helpers of the log-tools tests (plain names, importable from the tests; the fixtures are in conftest.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MCAP_JS = ROOT / "tools" / "mcap-js"

# (predicted P(hit), collided) of the runs for the calibration test
RUNS = ((0.0005, False), (0.002, False), (0.004, False), (0.03, True), (0.04, False), (0.3, True), (0.4, False))


def run_cli(*args: str, module: str = "logs_tools") -> subprocess.CompletedProcess[str]:
    """`python -m logs_tools ARGS` (or `python -m riskpilot ARGS`) as a user runs it."""
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=120,
                          cwd=ROOT)
