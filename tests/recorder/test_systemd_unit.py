"""deploy/riskpilot.service: systemd-analyze verify with debug logging (unknown keys fail), and its contract."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parents[2] / "deploy" / "riskpilot.service"
EXEC = "/usr/local/bin/riskpilot"


def _keys(text: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in text.splitlines():
        if "=" in line and not line.lstrip().startswith(("#", ";", "[")):
            k, v = line.split("=", 1)
            out.setdefault(k.strip(), []).append(v.strip())
    return out


def _verify(unit_text: str, tmp_path: Path) -> tuple[int, list[str]]:
    """Run systemd-analyze verify on a copy; return rc and the problems reported about *our* unit."""
    if shutil.which("systemd-analyze") is None:
        pytest.skip("systemd-analyze is not installed")
    exe = shutil.which("riskpilot") or str(Path(sys.executable).parent / "riskpilot")
    if not Path(exe).exists():
        exe = sys.executable  # verify only needs an existing absolute executable
    path = tmp_path / "riskpilot.service"
    path.write_text(unit_text.replace(f"ExecStart={EXEC}", f"ExecStart={exe}"))
    env = {"SYSTEMD_LOG_LEVEL": "debug", "PATH": "/usr/bin:/bin:/usr/sbin:/sbin"}
    proc = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", str(path)], capture_output=True, text=True, env=env, timeout=120
    )
    ours = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.startswith((str(path), "riskpilot.service"))]
    problems = []
    for ln in ours:
        if not re.search(r"Unknown key|Failed to parse|Unknown section|Invalid|is not valid", ln):
            continue
        # libseccomp here is older than systemd's @system-service list: names it does not know are
        # reported for every unit using the group (systemd's own units too). Only names we wrote count.
        m = re.search(r"Failed to parse system call, ignoring: (\S+)", ln)
        if m and m.group(1) not in unit_text:
            continue
        problems.append(ln)
    return proc.returncode, problems


def test_unit_passes_systemd_analyze_verify_with_debug_logging(tmp_path: Path):
    rc, problems = _verify(UNIT.read_text(), tmp_path)
    assert rc == 0 and problems == [], problems


def test_a_typo_in_a_key_is_caught_by_the_same_check(tmp_path: Path):
    rc, problems = _verify(UNIT.read_text().replace("WatchdogSec=2s", "WatchdogSecc=2s"), tmp_path)
    assert any("Unknown key" in p and "WatchdogSecc" in p for p in problems), problems


def test_unit_declares_the_service_contract():
    k = _keys(UNIT.read_text())
    assert k["Type"] == ["notify"] and k["NotifyAccess"] == ["main"] and k["WatchdogSec"] == ["2s"]
    assert k["Restart"] == ["on-failure"]
    assert k["ExecStart"] == [f"{EXEC} run --config /etc/riskpilot/vessel.toml"]
    assert k["User"] == ["riskpilot"] and k["DynamicUser"] == ["yes"]
    for d in ("StateDirectory", "LogsDirectory", "ConfigurationDirectory"):
        assert k[d] == ["riskpilot"]
    assert k["ProtectSystem"] == ["strict"] and k["ProtectHome"] == ["yes"]
    assert k["NoNewPrivileges"] == ["yes"] and k["PrivateTmp"] == ["yes"]
    assert k["CapabilityBoundingSet"] == [""]
    assert set(k["RestrictAddressFamilies"][0].split()) == {"AF_UNIX", "AF_INET", "AF_INET6", "AF_CAN", "AF_NETLINK"}
    start_s = float(k["TimeoutStartSec"][0].rstrip("s"))
    assert start_s >= 30  # imports alone take seconds on a small board
