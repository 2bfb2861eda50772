"""Recording cost of a ~40-field control-cycle record at 50 Hz: control-thread overhead and writer-thread cost.

Run: python bench/bench_recorder.py [--seconds 10] [--rate-hz 50] [--out DIR]
Prints the control thread's per-cycle cost of Recorder.write() (median, p99, max, in µs; target
<= 300 µs), the writer thread's CPU time per record and per second, flush/fsync counts, and the
writer's offline throughput (encode + mcap add_message) in records/s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import make_dataclass
from pathlib import Path

from autopilot.clock import MonotonicClock
from autopilot.recorder import THREAD_NAME, Recorder
from autopilot.schemas import Encoder

FLOATS = [f"f{k:02d}_m" for k in range(37)]
# ECOSYSTEM §3.2's record: uint64 + uint32 + string + 37 doubles.
Cycle = make_dataclass(
    "BenchCycle",
    [("t_ns", int), ("cycle_count", int), ("mode", str)] + [(n, float) for n in FLOATS],
    frozen=True,
)


def make(i: int, t_ns: int) -> object:
    return Cycle(t_ns, i, "track", *[0.001 * i + k for k in range(37)])


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


def thread_cpu_ns(name: str) -> int:
    """CPU time consumed so far by the thread called `name` (Linux: per-thread CPU clock)."""
    for t in threading.enumerate():
        if t.name == name and t.ident is not None:
            return time.clock_gettime_ns(time.pthread_getcpuclockid(t.ident))
    return 0


def realtime_run(out: Path, seconds: float, rate_hz: float) -> None:
    clock = MonotonicClock()
    period_ns = int(1e9 / rate_hz)
    rec = Recorder(out, clock)
    rec.register("/cycle", Cycle)
    rec.start()
    n = int(seconds * rate_hz)
    write_us: list[float] = []
    build_write_us: list[float] = []
    deadline = clock.now_ns()
    cpu0 = thread_cpu_ns(THREAD_NAME)
    for i in range(n):
        deadline += period_ns
        clock.sleep_until_ns(deadline)
        t0 = clock.now_ns()
        msg = make(i, t0)
        t1 = clock.now_ns()
        rec.write("/cycle", msg, log_time_ns=t0)
        t2 = clock.now_ns()
        write_us.append((t2 - t1) / 1e3)
        build_write_us.append((t2 - t0) / 1e3)
    cpu1 = thread_cpu_ns(THREAD_NAME)
    h = rec.close()
    size = sum(Path(f).stat().st_size for f in h.files)
    wcpu_ms = (cpu1 - cpu0) / 1e6
    print(f"real-time run: {n} cycles at {rate_hz:g} Hz ({seconds:g} s), {len(Cycle.__dataclass_fields__)} fields")
    print(
        f"  control thread, write() only:      median {statistics.median(write_us):7.1f} µs   "
        f"p99 {pct(write_us, 0.99):7.1f} µs   max {max(write_us):8.1f} µs"
    )
    print(
        f"  control thread, build msg + write: median {statistics.median(build_write_us):7.1f} µs   "
        f"p99 {pct(build_write_us, 0.99):7.1f} µs   max {max(build_write_us):8.1f} µs   (target <= 300 µs)"
    )
    print(
        f"  writer thread CPU: {wcpu_ms:.1f} ms total = {1e3 * wcpu_ms / max(n, 1):.1f} µs/record, "
        f"{wcpu_ms / seconds:.2f} ms per second ({wcpu_ms / seconds / 10:.2f}% of a core)"
    )
    print(
        f"  written {h.written}, dropped {h.dropped}, flushes {h.flushes}, file {size} B "
        f"({size / max(h.written, 1):.0f} B/record, zstd)"
    )


def offline_throughput(out: Path, n: int) -> None:
    from mcap.writer import Writer

    enc = Encoder(Cycle)
    msgs = [make(i, i * 20_000_000) for i in range(n)]
    mono = MonotonicClock()
    t0 = mono.now_ns()
    blobs = [enc(m) for m in msgs]
    t1 = mono.now_ns()
    with open(out / "offline.mcap", "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("riskpilot.BenchCycle", "jsonschema", b"{}")
        cid = w.register_channel("/cycle", "json", sid)
        for i, b in enumerate(blobs):
            w.add_message(cid, i * 20_000_000, b, i * 20_000_000, i)
        w.finish()
    t2 = mono.now_ns()
    print(
        f"writer offline: encode {(t1 - t0) / n / 1e3:.1f} µs/record, mcap add_message {(t2 - t1) / n / 1e3:.1f} µs/record"
    )
    print(f"  -> {n / ((t2 - t0) / 1e9):,.0f} records/s on one thread ({len(blobs[0])} B JSON each)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--rate-hz", type=float, default=50.0)
    p.add_argument("--out", type=Path, default=None, help="directory for the files (default: a temp dir)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        offline_throughput(out, 5000)
        realtime_run(out, args.seconds, args.rate_hz)
    return 0


if __name__ == "__main__":
    sys.exit(main())
