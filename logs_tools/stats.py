"""Fixed-memory streaming statistics: log-binned histograms for percentiles, normalised-error counters.

Memory does not grow with the log: a `LogHistogram` has a fixed number of bins (relative
resolution 0.1 %, so a percentile is within 0.05 % of the exact sample value); `ZStats` counts
normalised errors z = (e - predicted mean) / predicted sd into fixed bins.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm

COVERAGE_LEVELS = (0.50, 0.68, 0.90, 0.95)
QUANTILE_LEVELS = (0.025, 0.05, 0.16, 0.25, 0.5, 0.75, 0.84, 0.95, 0.975)


class LogHistogram:
    """Histogram of non-negative values on a log grid from `lo` to `hi` (ratio 1 + `rel`); exact max."""

    def __init__(self, lo: float = 1e-9, hi: float = 1e9, rel: float = 1e-3) -> None:
        self.lo, self.hi = lo, hi
        self.log_r = math.log1p(rel)
        self.nbins = int(math.ceil(math.log(hi / lo) / self.log_r)) + 2
        self.counts = np.zeros(self.nbins, dtype=np.int64)
        self.n = 0
        self.max = -math.inf
        self.sum = 0.0
        self.sumsq = 0.0

    def add(self, values: np.ndarray) -> None:
        v = np.asarray(values, dtype=float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return
        v = np.abs(v)
        self.n += int(v.size)
        self.max = max(self.max, float(v.max()))
        self.sum += float(v.sum())
        self.sumsq += float(np.dot(v, v))
        with np.errstate(divide="ignore"):
            idx = np.floor(np.log(np.maximum(v, 1e-300) / self.lo) / self.log_r).astype(np.int64) + 1
        idx = np.clip(idx, 0, self.nbins - 1)
        idx[v < self.lo] = 0
        self.counts += np.bincount(idx, minlength=self.nbins)

    def percentile(self, q: float) -> float:
        """Nearest-rank percentile (q in 0..100) to 0.1 %; nan when empty."""
        if self.n == 0:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.n))
        k = int(np.searchsorted(np.cumsum(self.counts), rank))
        if k == 0:
            return 0.0
        val = self.lo * math.exp((k - 0.5) * self.log_r)
        return min(val, self.max)

    @property
    def rms(self) -> float:
        return math.sqrt(self.sumsq / self.n) if self.n else math.nan

    @property
    def mean(self) -> float:
        return self.sum / self.n if self.n else math.nan


class ZStats:
    """Normalised errors z of one axis: band shares, coverage, PIT histogram, quantiles (fixed bins)."""

    Z_LO, Z_HI, Z_BINS = -8.0, 8.0, 3200     # quantiles to 0.005 sigma
    PIT_BINS = 10

    def __init__(self) -> None:
        self.n = 0
        self.in1 = 0
        self.in2 = 0
        self.cover = np.zeros(len(COVERAGE_LEVELS), dtype=np.int64)
        self.half_widths = norm.ppf(0.5 + 0.5 * np.array(COVERAGE_LEVELS))
        self.pit = np.zeros(self.PIT_BINS, dtype=np.int64)
        self.zhist = np.zeros(self.Z_BINS + 2, dtype=np.int64)
        self.sum = 0.0
        self.sumsq = 0.0

    def add(self, e: np.ndarray, mean: np.ndarray, sd: np.ndarray) -> None:
        ok = np.isfinite(e) & np.isfinite(mean) & np.isfinite(sd) & (sd > 0)
        if not ok.any():
            return
        z = (e[ok] - mean[ok]) / sd[ok]
        az = np.abs(z)
        self.n += int(z.size)
        self.in1 += int((az <= 1.0).sum())
        self.in2 += int((az <= 2.0).sum())
        self.cover += (az[:, None] <= self.half_widths[None, :]).sum(axis=0)
        u = norm.cdf(z)
        self.pit += np.bincount(np.minimum((u * self.PIT_BINS).astype(np.int64), self.PIT_BINS - 1),
                                minlength=self.PIT_BINS)
        w = (self.Z_HI - self.Z_LO) / self.Z_BINS
        idx = np.clip(np.floor((z - self.Z_LO) / w).astype(np.int64) + 1, 0, self.Z_BINS + 1)
        self.zhist += np.bincount(idx, minlength=self.Z_BINS + 2)
        self.sum += float(z.sum())
        self.sumsq += float(np.dot(z, z))

    def merge(self, other: ZStats) -> None:
        self.n += other.n
        self.in1 += other.in1
        self.in2 += other.in2
        self.cover += other.cover
        self.pit += other.pit
        self.zhist += other.zhist
        self.sum += other.sum
        self.sumsq += other.sumsq

    def quantile(self, p: float) -> float:
        if self.n == 0:
            return math.nan
        rank = max(1, math.ceil(p * self.n))
        k = int(np.searchsorted(np.cumsum(self.zhist), rank))
        if k == 0:
            return -math.inf
        if k > self.Z_BINS:
            return math.inf
        w = (self.Z_HI - self.Z_LO) / self.Z_BINS
        return self.Z_LO + (k - 0.5) * w

    def bands(self) -> dict[str, float | int | None]:
        return {"cycles": self.n, "within_1sigma": _share(self.in1, self.n), "within_2sigma": _share(self.in2, self.n),
                "expected_1sigma": 0.6827, "expected_2sigma": 0.9545}

    def calibration(self) -> dict[str, object]:
        sd = math.sqrt(max(self.sumsq / self.n - (self.sum / self.n) ** 2, 0.0)) if self.n else math.nan
        return {
            "samples": self.n,
            "z_mean": self.sum / self.n if self.n else None,
            "z_sd": sd if self.n else None,
            "coverage": [{"nominal": c, "observed": _share(int(k), self.n)} for c, k in zip(COVERAGE_LEVELS, self.cover)],
            "quantiles": [{"p": p, "predicted_z": float(norm.ppf(p)), "observed_z": finite_or_none(self.quantile(p))}
                          for p in QUANTILE_LEVELS],
            "pit_histogram": [int(v) for v in self.pit],
        }


def _share(k: int, n: int) -> float | None:
    return k / n if n else None


def finite_or_none(v: float) -> float | None:
    """v, or None for NaN and infinity (JSON has neither)."""
    return v if math.isfinite(v) else None


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))
