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


def scheduling_probe(seconds: float = 5.0, work_ms: float = 2.0, period_ms: float = 10.0) -> dict[str, float]:
    """How often this machine takes the CPU away: a fixed ~``work_ms`` CPU task every ``period_ms``.

    On a dedicated computer the task takes the same time every run; on a shared virtual
    machine it sometimes takes tens of milliseconds longer (the virtual CPU was descheduled,
    or kernel work ran), whatever the program does. The latency figures of a run are read
    against this: a pipeline whose frame takes T ms cannot have a p99 below T plus the
    stalls that hit ~1 % of such windows. Run it when nothing else of ours runs.
    """
    import time

    def chunk(n: int) -> None:
        s = 0
        for i in range(n):
            s += i

    n = 20000
    t0 = time.perf_counter()
    chunk(n)
    n = max(1000, int(n * (work_ms / 1e3) / max(time.perf_counter() - t0, 1e-6)))  # calibrated to ~work_ms
    durs = []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        a = time.perf_counter()
        chunk(n)
        durs.append(time.perf_counter() - a)
        time.sleep(period_ms / 1e3)
    d = np.asarray(durs) * 1e3
    med = float(np.median(d))
    return {"n": int(d.size), "seconds": float(seconds), "task_median_ms": med,
            "task_p99_ms": float(np.percentile(d, 99)), "task_max_ms": float(d.max()),
            "stalls_over_10ms_per_s": float(np.sum(d - med > 10.0) / seconds),
            "stalls_over_30ms_per_s": float(np.sum(d - med > 30.0) / seconds)}
