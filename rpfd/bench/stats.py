"""Small helpers shared by the benchmarks."""

from __future__ import annotations

import resource

import numpy as np


def summarize_ms(samples_s: list[float] | np.ndarray) -> dict[str, float]:
    """Median / p95 / p99 / mean of durations given in seconds, as milliseconds."""
    a = np.asarray(samples_s, dtype=float) * 1e3
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "median_ms": float(np.median(a)),
        "p95_ms": float(np.percentile(a, 95)),
        "p99_ms": float(np.percentile(a, 99)),
        "mean_ms": float(a.mean()),
    }


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, MB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
