"""Rigs for the HIL tests: a python-can-remote server and `riskpilot sim hil` as separate processes on loopback."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from riskpilot import rig
from riskpilot.rig import free_tcp_port, free_udp_port  # noqa: F401  (re-exported: the tests' free loopback ports)

REPO = Path(__file__).resolve().parent.parent.parent
HIL_EXAMPLE = REPO / "deploy" / "hil.toml"


def wait_until(pred: Callable[[], Any], timeout_s: float = 3.0, step_s: float = 0.01) -> Any:
    """Poll `pred` until truthy (returns its value) or the timeout (returns the last value)."""
    end = time.monotonic() + timeout_s
    while True:
        v = pred()
        if v or time.monotonic() > end:
            return v
        time.sleep(step_s)


def start_can_server(port: int) -> subprocess.Popen[bytes]:
    """python -m can_remote hosting virtual channel 'hil' on 127.0.0.1:port; returns once it accepts."""
    return rig.start_can_server(port, timeout_s=10.0)


def example_text() -> str:
    """deploy/hil.toml with its vessel sections replaced by the built-in vessel's (see hil_config_text)."""
    from autopilot.config import builtin_text

    example = HIL_EXAMPLE.read_text(encoding="utf-8")
    return builtin_text("vessel.toml") + "\n" + example[example.index("# ---- the wires"):]


def hil_config_text(can_port: int, nav_port: int, thruster: str = "can", thruster_port: int = 0,
                    hil_extra: str = "", faults: str = "", sim_extra: str = "", gcs_port: int = 0) -> str:
    """deploy/hil.toml pointed at test ports; `hil_extra` / `faults` / `sim_extra` append keys to those tables.

    The vessel sections come from the built-in vessel (autopilot/data/vessel.toml), so a new planner key
    does not break these tests; test_hil_config checks that deploy/hil.toml repeats them.
    """
    text = example_text()
    if gcs_port:
        text = text.replace("udpout:127.0.0.1:14550", f"udpout:127.0.0.1:{gcs_port}")
    text = text.replace("ws://127.0.0.1:54701/", f"ws://127.0.0.1:{can_port}/")
    text = text.replace("udpin:127.0.0.1:14551", f"udpin:127.0.0.1:{nav_port}")
    text = text.replace('thruster = "can"', f'thruster = "{thruster}"')
    if thruster_port:
        text = text.replace("udpout:127.0.0.1:14560", f"udpout:127.0.0.1:{thruster_port}")
    if hil_extra:
        text = text.replace("[sim.hil]\n", "[sim.hil]\n" + hil_extra + "\n")
    if sim_extra:
        text = text.replace("[sim]\nseed = 1\n", "[sim]\nseed = 1\n" + sim_extra + "\n")
    if faults:
        head, _, _ = text.partition("[sim.hil.faults]")
        text = head + "[sim.hil.faults]\n" + faults + "\n"
    return text


def start_hil(config: Path, *extra: str) -> subprocess.Popen[str]:
    """`python -m riskpilot sim hil --config FILE`; returns after its 'hil: ready' line (stdin is a pipe
    with --control-stdin, else /dev/null)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    stdin = subprocess.PIPE if "--control-stdin" in extra else subprocess.DEVNULL
    p = subprocess.Popen([sys.executable, "-m", "riskpilot", "sim", "hil", "--config", str(config), *extra],
                         stdin=stdin, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=env)
    assert p.stdout is not None
    line = p.stdout.readline()
    if not line.startswith("hil: ready"):  # (the line ends with seed=N)
        p.kill()
        out, err = p.communicate(timeout=5)
        raise RuntimeError(f"riskpilot sim hil did not start: {line!r} {out!r} {err!r}")
    p.args_ready_line = line  # type: ignore[attr-defined]
    return p


def stop(p: subprocess.Popen[Any], sig: int = 15, timeout_s: float = 5.0) -> tuple[int, str, str]:
    """Send `sig`, wait; (returncode, stdout, stderr).  Kills it if it does not exit in time."""
    return rig.stop_process(p, sig, timeout_s)


def summary(stdout: str) -> dict[str, str]:
    """The key=value pairs of the 'hil: stopped ...' line."""
    for line in stdout.splitlines():
        if line.startswith("hil: stopped"):
            out = {}
            for tok in line.split()[2:]:
                k, _, v = tok.partition("=")
                out[k] = v
            return out
    return {}
