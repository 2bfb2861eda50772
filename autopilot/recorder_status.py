"""The recorder's state, its health snapshot, the RecorderStatus message it logs, and its setup error.

Plain types shared by autopilot.recorder (the control thread's API, which returns RecorderHealth) and
autopilot.recorder_thread (the writer thread, which keeps the counters and logs RecorderStatus).
No behaviour here.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from planner.errors import RiskpilotError


class RecorderError(RiskpilotError):
    """The recorder cannot be set up as asked (a log file exists and overwrite was not requested)."""


class RecorderState(enum.StrEnum):
    IDLE = "idle"
    RECORDING = "recording"
    FAILED = "failed"
    CLOSED = "closed"


@dataclass(frozen=True)
class RecorderStatus:
    """Recorder health, logged by the writer thread at each flush so drops are visible in the file itself."""

    t_ns: int
    written_count: int = field(metadata={"unit": "1", "doc": "messages handed to the MCAP writer so far"})
    dropped_full_count: int = field(metadata={"unit": "1", "doc": "write() calls refused: queue full"})
    dropped_failed_count: int = field(metadata={"unit": "1", "doc": "write() calls refused: logging stopped"})
    encode_error_count: int = field(metadata={"unit": "1", "doc": "messages that could not be encoded"})
    queue_depth_count: int = field(metadata={"unit": "1", "doc": "messages waiting in the queue"})
    file_index_count: int = field(metadata={"unit": "1", "doc": "index of the current file in the rotation"})
    bytes_written_bytes: int = field(metadata={"doc": "bytes written to all files so far"})


@dataclass(frozen=True)
class RecorderHealth:
    """A snapshot the loop can read at any time (cheap; no locks)."""

    state: RecorderState
    written: int
    dropped_full: int
    dropped_failed: int
    encode_errors: int
    write_errors: int
    queued: int
    flushes: int
    bytes_written: int
    files: tuple[str, ...]
    error: str

    @property
    def dropped(self) -> int:
        return self.dropped_full + self.dropped_failed
