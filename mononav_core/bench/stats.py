"""Confidence intervals for benchmark tables: Wilson score (rates), percentile bootstrap (means)."""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

Z95 = 1.959963984540054  # standard normal 97.5 % quantile
BOOTSTRAP_RESAMPLES = 4000


def wilson(successes: int, n: int, z: float = Z95) -> tuple[Optional[float], Optional[float]]:
    """Wilson score interval of a binomial rate (Wilson 1927; Brown, Cai & DasGupta 2001 recommend
    it over the normal interval for small n and rates near 0 or 1, which benchmarks are)."""
    if n <= 0:
        return (None, None)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends (no rounding residue)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def bootstrap_mean_ci(values: Sequence[float], seed: int = 0, resamples: int = BOOTSTRAP_RESAMPLES,
                      level: float = 0.95) -> tuple[Optional[float], Optional[float]]:
    """Percentile bootstrap interval of the mean over episodes (seeded: the same data give the same
    interval). One value gives a zero-width interval; none gives (None, None)."""
    x = np.asarray([v for v in values if v is not None], dtype=float)
    if x.size == 0:
        return (None, None)
    if x.size == 1:
        return (float(x[0]), float(x[0]))
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    a = (1 - level) / 2
    return (float(np.quantile(means, a)), float(np.quantile(means, 1 - a)))
