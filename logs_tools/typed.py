"""Typed msgspec decoders for the hot topics: decode only the fields the analysis uses (about 3x faster
than a dict).  `cycle_decoder()` is None when msgspec is not installed (callers then use dicts)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

try:
    import msgspec
except ImportError:  # pragma: no cover - depends on the environment
    msgspec = None  # type: ignore[assignment]

if msgspec is not None:
    F = float | None

    class _State(msgspec.Struct):
        x_m: F = None
        y_m: F = None

    class _Err(msgspec.Struct):
        u_mps: F = None
        v_mps: F = None
        r_radps: F = None
        x_m: F = None
        y_m: F = None
        psi_rad: F = None

    class CycleLite(msgspec.Struct):
        """The ControlCycle fields logs_tools.summary reads."""

        t_ns: int = 0
        cycle: int = 0
        mode: str = ""
        state: _State = msgspec.field(default_factory=_State)
        plan_id: int = -1
        maneuver_index: int = -1
        error: _Err = msgspec.field(default_factory=_Err)
        predicted_mean: _Err = msgspec.field(default_factory=_Err)
        predicted_sd: _Err = msgspec.field(default_factory=_Err)
        cmd_thrust_n: F = None
        cmd_limited: bool = False
        cmd_sent: bool = True
        cmd_enable: bool = False
        lateness_ns: int = 0
        compute_ns: int = 0


def cycle_decoder() -> Callable[[bytes], Any] | None:
    if msgspec is None:
        return None
    return msgspec.json.Decoder(CycleLite).decode
