"""Sample message types for the recorder tests and bench, and the golden-schema writer."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path

from autopilot.schemas import schema_bytes

GOLDEN = Path(__file__).parent / "golden"


class SampleMode(enum.StrEnum):
    HOLD = "hold"
    TRACK = "track"


@dataclass(frozen=True)
class SamplePose:
    """Planar pose in the local NED-like frame."""

    x_m: float = field(metadata={"doc": "north position"})
    y_m: float = field(metadata={"doc": "east position"})
    heading_rad: float = field(metadata={"doc": "clockwise from north"})


@dataclass(frozen=True)
class SampleCycle:
    """One control cycle (a small stand-in for the real ControlCycle message)."""

    t_ns: int = field(metadata={"doc": "cycle start, injected clock"})
    cycle: int = field(metadata={"unit": "1", "doc": "cycle counter, +1 per cycle"})
    mode: SampleMode
    pose: SamplePose
    speed_mps: float
    thrust_n: float
    azimuth_rad: float
    covariance_m2: tuple[float, ...] = field(metadata={"unit": "m^2", "doc": "position covariance"})
    sigma_m: float | None = field(metadata={"doc": "predicted 1-sigma cross-track error, None before a plan"})
    maneuver: str
    armed: bool


def sample_cycle(i: int, t_ns: int) -> SampleCycle:
    return SampleCycle(
        t_ns=t_ns,
        cycle=i,
        mode=SampleMode.TRACK if i % 2 else SampleMode.HOLD,
        pose=SamplePose(0.01 * i, -0.02 * i, 0.001 * i),
        speed_mps=0.5,
        thrust_n=1.25,
        azimuth_rad=-0.1,
        covariance_m2=(0.01, 0.0, 0.0, 0.02),
        sigma_m=None if i == 0 else 0.05,
        maneuver="c(cw)",
        armed=True,
    )


# The ~40-field record of ECOSYSTEM §3.2: uint64 + uint32 + string + 37 doubles.
_FLOATS = [f"f{k:02d}_m" for k in range(37)]


def _make_wide() -> type:
    annotations = {"t_ns": int, "cycle": int, "mode": str, **dict.fromkeys(_FLOATS, float)}
    ns: dict[str, object] = {"__annotations__": annotations}
    ns["__doc__"] = "A 40-field control-cycle record for the bench."
    ns["cycle"] = field(metadata={"unit": "1"})
    cls = type("WideCycle", (), ns)
    return dataclass(frozen=True)(cls)


WideCycle = _make_wide()


def wide_cycle(i: int, t_ns: int) -> object:
    return WideCycle(t_ns, i, "track", *[0.001 * i + k for k in range(37)])  # type: ignore[call-arg]


def write_golden() -> Path:
    path = GOLDEN / "SampleCycle.schema.json"
    path.write_bytes(schema_bytes(SampleCycle))
    return path


if __name__ == "__main__":
    print(write_golden())
