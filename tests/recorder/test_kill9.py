"""kill -9 of a real recording process: the recovered file holds all but at most ~1 s of cycles."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from recorder_helpers import read_mcap

from logs_tools.recover import recover

CHILD = Path(__file__).parent / "_record_child.py"
RATE_HZ = 50


def _kill_and_recover(tmp_path: Path, kill_after_cycle: int) -> tuple[int, list[int]]:
    """Run the child until it has written `kill_after_cycle`, SIGKILL it, recover; (written, recovered cycles)."""
    proc = subprocess.Popen(
        [sys.executable, str(CHILD), str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    last = -1
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("cycle "):
                last = int(line.split()[1])
                if last >= kill_after_cycle:
                    proc.send_signal(signal.SIGKILL)
                    break
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read() if proc.stderr else ""
    files = sorted(tmp_path.glob("riskpilot_*.mcap"))
    assert len(files) == 1
    report = recover(files[0], tmp_path / "fixed.mcap")
    assert not report.complete  # the killed writer never wrote a summary
    cycles = [m.data["cycle"] for m in read_mcap(tmp_path / "fixed.mcap") if m.topic == "/cycle"]
    return last + 1, cycles


def test_sigkill_after_3_s_at_50_hz_loses_at_most_about_one_second(tmp_path: Path):
    written, cycles = _kill_and_recover(tmp_path, 3 * RATE_HZ + 30)  # ~3.6 s: past a flush, before the next
    lost = written - len(cycles)
    print(f"kill -9: {written} cycles written, {len(cycles)} recovered, {lost} lost ({lost / RATE_HZ:.2f} s)")
    assert cycles == list(range(len(cycles)))  # a prefix, no gaps
    assert len(cycles) >= 2 * RATE_HZ  # at least two flushes made it to disk
    assert lost <= int(1.2 * RATE_HZ), f"lost {lost} cycles (> ~1 s at {RATE_HZ} Hz)"


@pytest.mark.slow
@pytest.mark.parametrize("kill_after_s", [2.2, 2.5, 2.8, 2.95])
def test_sigkill_anywhere_between_two_flushes_loses_at_most_about_one_second(tmp_path: Path, kill_after_s):
    written, cycles = _kill_and_recover(tmp_path, int(kill_after_s * RATE_HZ))
    lost = written - len(cycles)
    print(f"kill -9 at {kill_after_s} s: {written} written, {len(cycles)} recovered, {lost} lost")
    assert cycles == list(range(len(cycles))) and lost <= int(1.2 * RATE_HZ)
