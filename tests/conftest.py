"""Session-wide test settings."""

from __future__ import annotations


def pytest_configure(config: object) -> None:
    # The project's linear algebra is 6x6..13x13: OpenBLAS thread pools only contend on a loaded
    # 2-core machine (expm 12x12: 41 us single-threaded, up to 9 ms threaded). Same as the service.
    from autopilot.blas_threads import limit_blas_threads

    limit_blas_threads(1)
