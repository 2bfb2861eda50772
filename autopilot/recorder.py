"""MCAP recorder for the control loop: non-blocking write(), one named writer thread, fsync, rotation.

Threads: exactly one, ``riskpilot-recorder``, created by ``start()`` and joined by ``close()``
(none with ``inline=True``, lockstep simulation's mode: see Recorder).
It owns the ``mcap.writer.Writer`` and the file and polls the queue every ``poll_period_ns``; the
control thread only appends ``(topic, log_time_ns, message)`` to a bounded deque (no lock, no
wake-up; a full queue is a counted drop, never a wait).  Encoding (JSON, see
``autopilot.schemas``), compression (zstd chunks),
``Writer.flush()`` + ``os.fsync`` about once per ``flush_period_ns`` of the injected clock, file
rotation and error handling all happen on the writer thread, so a ``kill -9`` loses at most about
one flush period and a full disk (ENOSPC, EIO, ...) stops logging with ``state == FAILED`` and a
reason in ``health()``; nothing is ever raised into the control thread except programming
errors (an unregistered topic).

Log time always comes from the injected clock (or the caller's ``log_time_ns``).

Files: a directory gives ``<prefix>_0000.mcap``, ``<prefix>_0001.mcap`` ... (continuing after the
highest index already there, so a restarted service never overwrites the file of the crashed
run); a ``.mcap`` path gives exactly that file, or ``<stem>_0000.mcap`` ... when rotation is on.
Each rotated file gets every registered schema and channel and all metadata again, so each file
stands alone.

This module is the control thread's side (setup, write(), health(), start/close); what runs on the
writer thread is autopilot.recorder_thread (WriterThread, which Recorder inherits), the state and
health types are autopilot.recorder_status, and the file series is autopilot.mcap_files.
"""

from __future__ import annotations

import collections
import json
import os
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType

from autopilot import foxglove
from autopilot.clock import Clock
from autopilot.mcap_files import LogTopic, McapFileSeries
from autopilot.recorder_status import RecorderError, RecorderHealth, RecorderState, RecorderStatus
from autopilot.recorder_thread import WriterThread, _describe, log
from autopilot.schemas import Encoder, encode_data, schema_bytes, schema_name

THREAD_NAME = "riskpilot-recorder"
STATUS_TOPIC = "/riskpilot/recorder"
LIBRARY = "riskpilot-recorder"

# the names this module held before recorder_status and recorder_thread were split off stay importable here
__all__ = ["LIBRARY", "STATUS_TOPIC", "THREAD_NAME", "Recorder", "RecorderError", "RecorderHealth", "RecorderState",
           "RecorderStatus", "WriterThread", "_describe", "_metadata_strings", "log"]


def _metadata_strings(data: Mapping[str, Any]) -> dict[str, str]:
    return {str(k): v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str) for k, v in data.items()}


class Recorder(WriterThread):
    """Records registered topics to MCAP without ever blocking or raising into the caller's thread.

    ``lossless=True`` is for lockstep simulation only, where the loop outruns the disk and there is
    no deadline to miss: write() then waits (up to 5 s) for queue space instead of dropping.
    Never set it on the vessel.

    ``inline=True`` is for lockstep simulation too: no writer thread at all; each write() (and
    add_metadata(), add_attachment()) is encoded and written on the caller's thread at once, and
    the flush with its status message happens in the write() that finds a flush period of the
    injected clock elapsed.  The file is then a function of the calls and the clock alone, byte
    for byte the same run to run (with a thread, the status messages fall wherever the thread
    happens to wake).  It implies lossless; the caller waits for the disk.  Never on the vessel.

    Use: ``rec = Recorder(dir, clock)``; ``rec.register("/cycle", ControlCycle)``;
    ``rec.add_metadata(...)``; ``rec.start()``; each cycle ``rec.write("/cycle", msg)``;
    read ``rec.health()`` for the loop's health checks; ``rec.close()`` at shutdown.
    """

    def __init__(
        self,
        path_or_dir: str | os.PathLike[str],
        clock: Clock,
        *,
        chunk_size: int = 256 * 1024,
        compression: CompressionType = CompressionType.ZSTD,
        flush_period_ns: int = 1_000_000_000,
        queue_size: int = 1024,
        rotate_bytes: int | None = None,
        rotate_ns: int | None = None,
        prefix: str = "riskpilot",
        overwrite: bool = False,
        status_topic: str | None = STATUS_TOPIC,
        opener: Callable[[str], IO[bytes]] | None = None,
        library: str = LIBRARY,
        lossless: bool = False,
        poll_period_ns: int = 20_000_000,
        inline: bool = False,
    ) -> None:
        self._target = Path(path_or_dir)
        self._clock = clock
        self._overwrite = overwrite
        self._lossless = lossless
        self._inline = inline
        self._files = McapFileSeries(
            self._target,
            prefix=prefix,
            rotating=rotate_bytes is not None or rotate_ns is not None,
            overwrite=overwrite,
            chunk_size=int(chunk_size),
            compression=compression,
            library=library,
            opener=opener,
        )
        self._init_queue(queue_size, poll_period_ns)
        self._init_writer(flush_period_ns, rotate_bytes, rotate_ns)
        self._topics = {}
        self._status_topic = status_topic
        if status_topic is not None:
            self.register(status_topic, RecorderStatus)

    def _init_queue(self, queue_size: int, poll_period_ns: int) -> None:
        """The queue, the thread's events, the state and the control-side counters."""
        # A deque, not queue.Queue: append/popleft need no lock and wake nobody, so write() costs
        # about a microsecond and the writer (which polls every poll_period_ns) never contends for
        # the GIL right after each write.  The bound is checked before the append.
        self._q = collections.deque()
        self._queue_size = int(queue_size)
        self._poll_s = poll_period_ns / 1e9
        self._stop = threading.Event()
        self._nap = threading.Event()  # never set: a GIL-releasing 1 ms pause for lossless mode
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._state = RecorderState.IDLE
        self._error = ""
        # control-side counters (written only by producers)
        self._dropped_full = 0
        self._dropped_failed = 0

    # --- setup (control thread, before or after start) ------------------------------------------

    def register(
        self,
        topic: str,
        message_type: type,
        metadata: Mapping[str, str] | None = None,
        strict_units: bool = True,
    ) -> None:
        """Declare a topic carrying one frozen message dataclass; its JSON schema is generated here.

        strict_units=False accepts numeric fields without a unit (marked "unspecified" in the schema).
        """
        enc = Encoder(message_type, strict=strict_units)
        schema = schema_bytes(message_type, strict=strict_units)
        self._add_topic(LogTopic(topic, schema_name(message_type), schema, enc, metadata or {}))

    def register_foxglove(self, topic: str, schema: str) -> None:
        """Declare a topic carrying dicts of a Foxglove well-known schema (see autopilot.foxglove)."""
        self._add_topic(LogTopic(topic, schema, foxglove.schema_bytes(schema), encode_data, {}))

    def _add_topic(self, t: LogTopic) -> None:
        old = self._topics.get(t.name)
        if old is not None and old.schema != t.schema:
            raise ValueError(f"topic {t.name!r} is already registered with schema {old.schema_name}")
        self._topics = {**self._topics, t.name: t}  # copy-on-write: the writer thread may be iterating

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Add an MCAP metadata record (non-str values JSON-encoded); repeated in every rotated file."""
        self._enqueue(("meta", name, _metadata_strings(data)))

    def add_config(self, config: Mapping[str, Any], software_version: str, name: str = "riskpilot.config") -> str:
        """Record the resolved config, its sha256 and the software version as metadata; returns the hash."""
        import hashlib

        text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
        self.add_metadata(name, {"config_json": text, "config_sha256": digest, "software_version": software_version})
        return digest

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time_ns: int | None = None) -> None:
        """Attach a file (e.g. the scenario or config text) to the log."""
        t = self._clock.now_ns() if log_time_ns is None else int(log_time_ns)
        self._enqueue(("att", name, media_type, bytes(data), t))

    def start(self) -> None:
        """Start the writer thread ``riskpilot-recorder``; the first file is opened on that thread."""
        if self._thread is not None:
            raise RuntimeError("Recorder.start() called twice")
        self._files.scan_first_index()
        if self._files.single_file and self._target.exists() and not self._overwrite:
            raise RecorderError(f"log file {self._target} already exists (pass overwrite=True or choose another path)")
        self._state = RecorderState.RECORDING
        self._last_flush_ns = self._clock.now_ns()
        if self._inline:
            self._inline_step(lambda: self._files.open_next(self._topics.values(), self._metadata))
            self._inline_step(self._drain_all)   # what was queued before start()
            return
        self._thread = threading.Thread(target=self._run, name=THREAD_NAME, daemon=True)
        self._thread.start()

    def _inline_step(self, step: Callable[[], None]) -> None:
        """inline mode: one writer step on the caller's thread; an error stops logging as on the thread."""
        if self._state is not RecorderState.RECORDING:
            return
        try:
            step()
        except Exception as exc:  # nothing but programming errors reaches the caller, as with the thread
            self._io_error(exc)

    def _drain_all(self) -> None:
        while self._q and self._state is RecorderState.RECORDING:
            self._drain()

    def close(self, timeout_s: float = 10.0) -> RecorderHealth:
        """Drain the queue, finish the file (indexes, summary), fsync and join the writer thread."""
        self._stop.set()
        self._wake.set()
        if self._inline:
            if self._state is RecorderState.RECORDING:
                self._inline_step(self._drain_all)
                self._inline_step(self._finish)
            while self._q:   # left after a failure: counted as discarded (dropped_failed), as the thread does
                self._handle(self._q.popleft())
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                self._fail(f"writer thread did not finish within {timeout_s:g} s")
        if self._state is not RecorderState.FAILED:
            self._state = RecorderState.CLOSED
        return self.health()

    def __enter__(self) -> Recorder:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the control thread's hot path ------------------------------------------------------------

    def write(self, topic: str, msg: Any, log_time_ns: int | None = None) -> bool:
        """Queue one message; never blocks. Returns False (and counts a drop) when it cannot be recorded."""
        t = self._topics.get(topic)
        if t is None:
            raise KeyError(f"topic {topic!r} is not registered with the recorder")
        if self._state is not RecorderState.RECORDING:
            self._dropped_failed += 1
            return False
        if log_time_ns is None:
            log_time_ns = self._clock.now_ns()
        q = self._q
        if len(q) >= self._queue_size and not (self._lossless and self._wait_for_room()):
            self._dropped_full += 1
            return False
        q.append(("msg", t, log_time_ns, msg))
        if self._inline:
            self._inline_step(self._drain)
        return True

    def _wait_for_room(self) -> bool:
        """lossless mode only (lockstep sims): wait up to 5 s for the writer to make room."""
        self._wake.set()
        for _ in range(5000):
            if len(self._q) < self._queue_size or self._state is not RecorderState.RECORDING:
                break
            self._nap.wait(0.001)
        return len(self._q) < self._queue_size

    @property
    def state(self) -> RecorderState:
        return self._state

    def health(self) -> RecorderHealth:
        return RecorderHealth(
            state=self._state,
            written=self._written,
            dropped_full=self._dropped_full,
            dropped_failed=self._dropped_failed + self._discarded,
            encode_errors=self._encode_errors,
            write_errors=self._write_errors,
            queued=len(self._q),
            flushes=self._flushes,
            bytes_written=self._files.bytes_written,
            files=tuple(self._files.paths),
            error=self._error,
        )

    def _enqueue(self, item: tuple[Any, ...]) -> None:
        if self._state in (RecorderState.FAILED, RecorderState.CLOSED):
            self._dropped_failed += 1
            return
        if len(self._q) >= self._queue_size:
            self._dropped_full += 1
        else:
            self._q.append(item)
            if self._inline:
                self._inline_step(self._drain)
