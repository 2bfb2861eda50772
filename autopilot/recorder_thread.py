"""The recorder's writer thread: drain the queue, encode, write, rotate, flush + fsync, and turn any
I/O error into the FAILED state with a reason.  Runs on ``riskpilot-recorder`` (but _init_writer, called
by Recorder.__init__, and _fail, also called by close()).

WriterThread is the half of autopilot.recorder.Recorder (its base class) that runs on the writer
thread; it declares what it reads of the control side (the queue, the topics, the state) and owns
the writer-side counters (_init_writer).  Not the control thread's API (register, write, health,
start, close: autopilot.recorder) nor the file series itself (autopilot.mcap_files).
"""

from __future__ import annotations

import collections
import errno
import logging
import threading
from collections.abc import Callable
from typing import Any

from autopilot.clock import Clock
from autopilot.mcap_files import LogTopic, McapFileSeries
from autopilot.recorder_status import RecorderHealth, RecorderState, RecorderStatus

log = logging.getLogger("autopilot.recorder")   # the recorder's messages keep the logger name they always had


def _describe(exc: BaseException, path: str) -> str:
    if isinstance(exc, OSError) and exc.errno is not None:
        name = errno.errorcode.get(exc.errno, str(exc.errno))
        return f"{name}: {exc.strerror} while writing {path}"
    return f"{type(exc).__name__}: {exc} while writing {path}"


class WriterThread:
    """The writer-thread methods of autopilot.recorder.Recorder (its base class)."""

    # set by Recorder.__init__ (the control side); read here
    _clock: Clock
    _files: McapFileSeries
    _q: collections.deque[tuple[Any, ...]]
    _poll_s: float
    _topics: dict[str, LogTopic]
    _stop: threading.Event
    _wake: threading.Event
    _state: RecorderState
    _error: str
    _dropped_full: int
    _status_topic: str | None
    health: Callable[[], RecorderHealth]     # Recorder.health, which _status reports

    def _init_writer(self, flush_period_ns: int, rotate_bytes: int | None, rotate_ns: int | None) -> None:
        """The writer side's settings and state (touched only by the writer thread once started)."""
        self._flush_period_ns = int(flush_period_ns)
        self._rotate_bytes = rotate_bytes
        self._rotate_ns = rotate_ns
        self._written = 0
        self._discarded = 0  # queued before logging stopped, thrown away after
        self._encode_errors = 0
        self._write_errors = 0
        self._flushes = 0
        self._metadata: list[tuple[str, dict[str, str]]] = []
        self._unflushed = 0
        self._last_flush_ns = 0

    def _run(self) -> None:
        try:
            self._files.open_next(self._topics.values(), self._metadata)
            q = self._q
            while True:
                stopping = self._stop.is_set()
                self._drain()
                if stopping and not q:
                    break
                if not q:
                    self._wake.wait(self._poll_s)  # close() (and lossless writers) wake it at once
                    self._wake.clear()
            if self._state is RecorderState.RECORDING:
                self._guarded(self._finish)
        except BaseException as exc:  # the writer must never die silently
            self._io_error(exc)

    def _drain(self) -> None:
        """One pass of the writer: handle what is queued (up to 256 items, so flushes stay on time), then
        flush and log the status if a flush period of the clock has passed since the last flush."""
        q = self._q
        for _ in range(256):
            try:
                item = q.popleft()
            except IndexError:
                break
            self._handle(item)
        if (
            self._state is RecorderState.RECORDING
            and self._unflushed
            and self._clock.now_ns() - self._last_flush_ns >= self._flush_period_ns
        ):
            self._guarded(self._flush)

    def _guarded(self, step: Callable[[], None]) -> None:
        try:
            step()
        except OSError as exc:
            self._io_error(exc)

    def _io_error(self, exc: BaseException) -> None:
        self._write_errors += 1
        self._fail(_describe(exc, self._files.current))
        self._files.abandon()

    def _handle(self, item: tuple[Any, ...]) -> None:
        if self._state is not RecorderState.RECORDING:
            self._discarded += 1
            return
        kind = item[0]
        if kind == "msg":
            self._guarded(lambda: self._write_message(item[1], item[2], item[3]))
        elif kind == "meta":
            self._metadata.append((item[1], item[2]))
            self._guarded(lambda: self._files.add_metadata(item[1], item[2]))
        elif kind == "att":
            self._guarded(lambda: self._files.add_attachment(item[1], item[2], item[3], item[4]))

    def _write_message(self, topic: LogTopic, log_time_ns: int, msg: Any) -> None:
        try:
            data = topic.encode(msg)
        except (TypeError, ValueError, AttributeError) as exc:
            self._encode_errors += 1
            self._error = f"cannot encode a message on {topic.name}: {exc}"
            return
        files = self._files
        if (
            self._rotate_ns is not None
            and files.file_start_ns is not None
            and log_time_ns - files.file_start_ns >= self._rotate_ns
        ):
            self._rotate()
        pub = getattr(msg, "t_ns", log_time_ns)
        if not isinstance(pub, int) or pub < 0:
            pub = log_time_ns
        files.add_message(topic, log_time_ns, pub, data)
        self._written += 1
        self._unflushed += 1
        if self._rotate_bytes is not None and files.current_bytes >= self._rotate_bytes:
            self._rotate()

    def _rotate(self) -> None:
        self._finish()
        self._files.open_next(self._topics.values(), self._metadata)

    def _finish(self) -> None:
        self._files.finish()
        self._flushes += 1
        self._unflushed = 0

    def _flush(self) -> None:
        started_ns = self._clock.now_ns()   # the period runs from the flush's start: a slow fsync does not stretch it
        if self._status_topic is not None:
            self._write_message(self._topics[self._status_topic], started_ns, self._status())
        self._files.flush_and_sync()
        self._flushes += 1
        self._unflushed = 0
        self._last_flush_ns = started_ns
        if self._dropped_full:
            log.warning("recorder: %d messages dropped so far (queue full)", self._dropped_full)

    def _status(self) -> RecorderStatus:
        h = self.health()
        return RecorderStatus(
            t_ns=max(self._clock.now_ns(), 0),
            written_count=h.written,
            dropped_full_count=h.dropped_full,
            dropped_failed_count=h.dropped_failed,
            encode_error_count=h.encode_errors,
            queue_depth_count=h.queued,
            file_index_count=len(h.files) - 1,
            bytes_written_bytes=h.bytes_written,
        )

    def _fail(self, reason: str) -> None:
        if self._state is not RecorderState.FAILED:
            log.error("recorder: logging stopped: %s", reason)
        self._error = reason
        self._state = RecorderState.FAILED
