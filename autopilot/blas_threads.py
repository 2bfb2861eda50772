"""Limit the BLAS thread pools of this process (OpenBLAS as bundled with numpy and scipy) to one thread.

The onboard program's linear algebra is 6x6 to 12x12 (EKF, LQR, Van Loan exponentials): BLAS
threads buy nothing there, and on a loaded two-core computer they cost a lot - measured here,
scipy.linalg.expm of a 12x12 matrix takes 41 us single-threaded and 9 ms with the default thread
pool while other processes run (the threads spin against each other and against the control
thread).  The planner worker calls this at start; the lockstep harness, the bench and the loop
tests call it too.  Implementation: the `*openblas_set_num_threads*` entry point of every OpenBLAS
library mapped into the process (the same thing threadpoolctl does), found in /proc/self/maps;
a no-op where there is none (another BLAS, or not Linux).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

_SETTERS = ("openblas_set_num_threads", "openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "scipy_openblas_set_num_threads64_")


def limit_blas_threads(n: int = 1) -> int:
    """Set every loaded OpenBLAS to `n` threads; returns how many libraries were set."""
    import numpy  # noqa: F401  - load the BLAS libraries first, or there is nothing to set
    import scipy.linalg  # noqa: F401

    maps = Path("/proc/self/maps")
    if not maps.exists():
        return 0
    paths = {line.split()[-1] for line in maps.read_text().splitlines() if line.count(" ") >= 5}
    libs = sorted(p for p in paths if "openblas" in Path(p).name.lower() and ".so" in Path(p).name)
    done = 0
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                done += 1
                break
    return done
