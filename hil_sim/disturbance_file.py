"""Recorded disturbance series: the `.npz` file format, its writer and reader, and bit-exact replay.

File format, version 1 (docs/simulator.md sec. 3).  A zip archive (numpy `.npz`, deflated, every
entry dated 1980-01-01 so the same record always gives the same bytes) of these `.npy` arrays:

    header          uint8 (L,)   UTF-8 JSON: format, version, t0_ns, dt_ns, n_samples,
                                 sample_rate_hz, units, frame, reference_pose, source
    t_ns            int64 (n,)   sample times, exactly t0_ns + k dt_ns
    zeta_m          float64 (n,) wave elevation at the reference point (m)
    x_n, y_n        float64 (n,) body-frame surge and sway force on the hull (N)
    n_nm            float64 (n,) yaw moment, positive bow to starboard (N m)
    current_n_mps   float64 (n,) current velocity, north component (m/s)
    current_e_mps   float64 (n,) current velocity, east component (m/s)

The forces are those on the hull held at `reference_pose` (or whatever the writer's source
says); replay ignores the replaying vessel's pose, which is what makes the series a repeatable
regression input.

Replay rule (zero-order hold): sample k applies on [t0 + k dt, t0 + (k + 1) dt).  A plant
stepping at the file's dt on the same grid reads every sample exactly once; a faster plant
holds each sample; `strict=True` rejects step times off the file's grid.  Values are returned
as stored (no arithmetic), so replay is bit-exact.  Past the end: `end="error"` (default),
`"hold"` (keep the last sample) or `"repeat"` (wrap around).
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil_sim.waves import Disturbance
from planner.errors import RiskpilotError

FORMAT = "riskpilot-disturbance"
VERSION = 1
CHANNELS = ("zeta_m", "x_n", "y_n", "n_nm", "current_n_mps", "current_e_mps")
UNITS = {"t_ns": "ns", "zeta_m": "m", "x_n": "N", "y_n": "N", "n_nm": "N m",
         "current_n_mps": "m/s", "current_e_mps": "m/s"}
FRAME = ("x_n, y_n, n_nm: body frame (x forward, y starboard, N clockwise) on the hull at the "
         "reference pose; current: global frame (north, east); heading clockwise from north")
END_RULES = ("error", "hold", "repeat")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)

FloatArray = NDArray[np.float64]


class DisturbanceFileError(RiskpilotError):
    """A disturbance file is missing, malformed, of another version, or replayed outside its span."""


@dataclass(frozen=True, eq=False)
class DisturbanceRecord:
    """A uniformly sampled disturbance series (the content of one file); arrays are read-only."""

    t0_ns: int
    dt_ns: int
    zeta_m: FloatArray
    x_n: FloatArray
    y_n: FloatArray
    n_nm: FloatArray
    current_n_mps: FloatArray
    current_e_mps: FloatArray
    reference_pose: Mapping[str, float] = field(
        default_factory=lambda: {"x_m": 0.0, "y_m": 0.0, "psi_deg": 0.0})
    source: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.dt_ns <= 0:
            raise DisturbanceFileError(f"the sample step must be a positive number of ns, got {self.dt_ns}")
        n = None
        for name in CHANNELS:
            a = np.array(getattr(self, name), dtype=np.float64)  # a private, read-only copy
            if a.ndim != 1 or (n is not None and a.size != n):
                raise DisturbanceFileError(f"channel '{name}' must be 1-D with one value per sample")
            n = a.size
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if not n:
            raise DisturbanceFileError("a disturbance record needs at least one sample")

    @property
    def n_samples(self) -> int:
        return int(self.zeta_m.size)

    @property
    def t_ns(self) -> NDArray[np.int64]:
        return self.t0_ns + self.dt_ns * np.arange(self.n_samples, dtype=np.int64)

    @property
    def end_ns(self) -> int:
        """First time not covered by the record: t0 + n dt."""
        return self.t0_ns + self.n_samples * self.dt_ns

    def header(self) -> dict[str, Any]:
        return {
            "format": FORMAT, "version": VERSION, "t0_ns": int(self.t0_ns), "dt_ns": int(self.dt_ns),
            "n_samples": self.n_samples, "sample_rate_hz": 1e9 / self.dt_ns, "units": UNITS, "frame": FRAME,
            "reference_pose": dict(self.reference_pose), "source": dict(self.source),
        }


def record_disturbance(dist: Disturbance, n_samples: int, dt_ns: int, t0_ns: int = 0,
                       x_m: float = 0.0, y_m: float = 0.0, psi_rad: float = 0.0,
                       source: Mapping[str, Any] | None = None) -> DisturbanceRecord:
    """Sample `dist` at a fixed pose on the grid t0 + k dt (the same `forces` call the live plant makes,
    so a vessel held at that pose feels bit-identical forces live and in replay)."""
    if n_samples < 1:
        raise DisturbanceFileError(f"a record needs at least one sample, got {n_samples}")
    out = np.empty((len(CHANNELS), n_samples))
    for k in range(n_samples):
        t = t0_ns + k * dt_ns
        fx, fy, mz = dist.forces(t, x_m, y_m, psi_rad)
        cn, ce = dist.current_ne_mps(t)
        out[:, k] = (float(dist.elevation(t, x_m, y_m)), fx, fy, mz, cn, ce)
    pose = {"x_m": float(x_m), "y_m": float(y_m), "psi_deg": float(np.degrees(psi_rad))}
    return DisturbanceRecord(t0_ns, dt_ns, out[0], out[1], out[2], out[3], out[4], out[5],
                             reference_pose=pose, source=dict(source or {}))


def write_disturbance(path: str | Path, rec: DisturbanceRecord) -> Path:
    """Write `rec` as a version-1 disturbance file (deterministic bytes); returns the path."""
    p = Path(path)
    arrays: dict[str, NDArray[Any]] = {
        "header": np.frombuffer(json.dumps(rec.header(), sort_keys=True).encode("utf-8"), dtype=np.uint8),
        "t_ns": rec.t_ns,
    }
    arrays.update({name: getattr(rec, name) for name in CHANNELS})
    try:
        with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, a in arrays.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.ascontiguousarray(a), allow_pickle=False)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, buf.getvalue())
    except OSError as exc:
        raise DisturbanceFileError(f"{p}: cannot write the disturbance file ({exc.strerror or exc})") \
            from None
    return p


ZIP_MAGIC = b"PK\x03\x04"   # the first bytes of every .npz (a zip archive with at least one member)


def read_disturbance(path: str | Path) -> DisturbanceRecord:
    """Read and validate a disturbance file; any problem is one DisturbanceFileError naming the file."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            magic = fh.read(4)
        if magic != ZIP_MAGIC:   # np.load would read a .npy as one array, and anything else as a refused pickle
            raise DisturbanceFileError(f"{p}: not a disturbance file (not an .npz archive)")
        with np.load(p, allow_pickle=False) as z:
            data = {name: z[name] for name in z.files}
    except FileNotFoundError:
        raise DisturbanceFileError(f"{p}: no such disturbance file") from None
    except IsADirectoryError:
        raise DisturbanceFileError(f"{p}: is a directory, expected a disturbance .npz file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DisturbanceFileError(f"{p}: not a disturbance file ({exc})") from None
    missing = [n for n in ("header", "t_ns", *CHANNELS) if n not in data]
    if missing:
        raise DisturbanceFileError(f"{p}: not a disturbance file (missing '{missing[0]}')")
    try:
        head = json.loads(data["header"].astype(np.uint8).tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, ValueError):
        raise DisturbanceFileError(f"{p}: the header is not valid UTF-8 JSON") from None
    if not isinstance(head, dict) or head.get("format") != FORMAT:
        raise DisturbanceFileError(f"{p}: not a riskpilot disturbance file (format is {head.get('format')!r})"
                                   if isinstance(head, dict) else f"{p}: the header is not a JSON object")
    if head.get("version") != VERSION:
        raise DisturbanceFileError(f"{p}: disturbance file version {head.get('version')!r} is not supported "
                                   f"(this reader knows version {VERSION})")
    try:
        t0, dt, n = int(head["t0_ns"]), int(head["dt_ns"]), int(head["n_samples"])
    except (KeyError, TypeError, ValueError):
        raise DisturbanceFileError(f"{p}: the header lacks a valid t0_ns, dt_ns or n_samples") from None
    t = data["t_ns"]
    if t.dtype != np.int64 or t.shape != (n,) or dt <= 0 or not np.array_equal(
            t, t0 + dt * np.arange(n, dtype=np.int64)):
        raise DisturbanceFileError(f"{p}: t_ns is not the uniform grid t0_ns + k dt_ns of the header")
    for name in CHANNELS:
        a = data[name]
        if a.dtype != np.float64 or a.shape != (n,):
            raise DisturbanceFileError(f"{p}: channel '{name}' must be float64 with {n} samples")
        if not np.all(np.isfinite(a)):
            raise DisturbanceFileError(f"{p}: channel '{name}' holds non-finite values")
    zeta, fx, fy, mz, cn, ce = (data[name] for name in CHANNELS)
    return DisturbanceRecord(t0, dt, zeta, fx, fy, mz, cn, ce,
                             reference_pose=head.get("reference_pose", {}), source=head.get("source", {}))


class ReplayDisturbance:
    """A Disturbance that returns exactly the recorded values (zero-order hold on the file's grid)."""

    def __init__(self, rec: DisturbanceRecord, end: str = "error", strict: bool = False) -> None:
        if end not in END_RULES:
            raise DisturbanceFileError(f"replay end rule must be one of {', '.join(END_RULES)}, got {end!r}")
        self.rec, self.end, self.strict = rec, end, strict
        # one row per sample, as Python floats: a step is a list lookup, no arithmetic on the values
        self._rows: list[tuple[float, ...]] = [tuple(r) for r in np.stack(
            [getattr(rec, c) for c in CHANNELS], axis=1).tolist()]
        self._n = rec.n_samples

    @classmethod
    def from_file(cls, path: str | Path, end: str = "error", strict: bool = False) -> ReplayDisturbance:
        return cls(read_disturbance(path), end=end, strict=strict)

    def index(self, t_ns: int) -> int:
        """Sample index in force at t_ns under the zero-order-hold rule and the end rule."""
        off = int(t_ns) - self.rec.t0_ns
        k, rem = divmod(off, self.rec.dt_ns)
        if off < 0:
            raise DisturbanceFileError(
                f"replay time {t_ns} ns is before the record's start {self.rec.t0_ns} ns")
        if self.strict and rem:
            raise DisturbanceFileError(
                f"replay time {t_ns} ns is not on the record's {self.rec.dt_ns} ns grid (strict replay)")
        if k >= self._n:
            if self.end == "hold":
                return self._n - 1
            if self.end == "repeat":
                return k % self._n
            raise DisturbanceFileError(f"replay time {t_ns} ns is past the record's end {self.rec.end_ns} ns "
                                       "(use a longer file, or end = 'hold' / 'repeat')")
        return k

    def forces(self, t_ns: int, x_m: ArrayLike, y_m: ArrayLike,
               psi_rad: ArrayLike) -> tuple[Any, Any, Any]:
        """Recorded (X, Y, N) at t_ns, whatever the pose; floats for a scalar pose, else filled arrays."""
        row = self._rows[self.index(t_ns)]
        if isinstance(psi_rad, float | int) and isinstance(x_m, float | int) and isinstance(y_m, float | int):
            return row[1], row[2], row[3]
        shape = np.broadcast_shapes(np.shape(x_m), np.shape(y_m), np.shape(psi_rad))
        return np.full(shape, row[1]), np.full(shape, row[2]), np.full(shape, row[3])

    def elevation(self, t_ns: int, x_m: ArrayLike, y_m: ArrayLike) -> Any:
        """Recorded elevation at the reference point (the position is ignored)."""
        z = self._rows[self.index(t_ns)][0]
        if isinstance(x_m, float | int) and isinstance(y_m, float | int):
            return z
        return np.full(np.broadcast_shapes(np.shape(x_m), np.shape(y_m)), z)

    def current_ne_mps(self, t_ns: int) -> tuple[float, float]:
        row = self._rows[self.index(t_ns)]
        return row[4], row[5]

    def extra_forces(self, t_ns: int, pos_m: ArrayLike, psi_rad: ArrayLike) -> FloatArray:
        """The recorded (X, Y, N) as an (n, 3) array for n vessels (the plant's `extra`)."""
        row = self._rows[self.index(t_ns)]
        return np.broadcast_to(np.array(row[1:4]), (np.shape(psi_rad) or (1,)) + (3,)).copy()
