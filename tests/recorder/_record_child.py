"""Child process for the kill -9 test: records 50 Hz cycles with the real clock until killed.

Usage: python _record_child.py OUT_DIR.  Prints "cycle N" (flushed) after each write() returns,
so the parent knows how many cycles the loop handed to the recorder before the SIGKILL.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from recorder_samples import SampleCycle, sample_cycle  # noqa: E402

from autopilot.clock import MonotonicClock  # noqa: E402
from autopilot.recorder import Recorder  # noqa: E402

PERIOD_NS = 20_000_000


def main(out_dir: str) -> None:
    clock = MonotonicClock()
    rec = Recorder(out_dir, clock)  # defaults: zstd, 256 KiB chunks, flush + fsync every 1 s
    rec.register("/cycle", SampleCycle)
    rec.start()
    print("ready", flush=True)
    deadline = clock.now_ns()
    i = 0
    while True:
        deadline += PERIOD_NS
        clock.sleep_until_ns(deadline)
        rec.write("/cycle", sample_cycle(i, clock.now_ns()))
        print(f"cycle {i}", flush=True)
        i += 1


if __name__ == "__main__":
    main(sys.argv[1])
