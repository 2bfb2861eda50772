"""The loop tests plan and filter with small matrices: one BLAS thread (see autopilot.blas_threads)."""

from autopilot.blas_threads import limit_blas_threads

limit_blas_threads(1)
