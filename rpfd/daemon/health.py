"""Health of the running pipeline: per-stage heartbeats and rates, and the diagnostics record.

Each task calls ``beat(name, now)`` when it completes a unit of work. ``alive(name)``
says whether it did so recently; the systemd watchdog is fed only while the control
loop is alive, so a hung control loop gets the daemon restarted.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class _Stage:
    count: int = 0
    last: float | None = None
    times: deque = field(default_factory=lambda: deque(maxlen=120))
    durations: deque = field(default_factory=lambda: deque(maxlen=120))


class Health:
    def __init__(self) -> None:
        self.stages: dict[str, _Stage] = {}
        self.events: deque[tuple[float, str]] = deque(maxlen=50)

    def beat(self, name: str, now: float, duration_s: float | None = None) -> None:
        st = self.stages.setdefault(name, _Stage())
        st.count += 1
        st.last = now
        st.times.append(now)
        if duration_s is not None:
            st.durations.append(duration_s)

    def event(self, now: float, text: str) -> None:
        self.events.append((now, text))

    def age(self, name: str, now: float) -> float | None:
        st = self.stages.get(name)
        return None if st is None or st.last is None else now - st.last

    def alive(self, name: str, now: float, within_s: float) -> bool:
        a = self.age(name, now)
        return a is not None and a <= within_s

    def rate(self, name: str) -> float:
        st = self.stages.get(name)
        if st is None or len(st.times) < 2:
            return 0.0
        span = st.times[-1] - st.times[0]
        return (len(st.times) - 1) / span if span > 0 else 0.0

    def report(self, now: float) -> dict:
        out = {}
        for name, st in self.stages.items():
            d = np.asarray(st.durations, float)
            out[name] = {
                "count": st.count,
                "rate_hz": round(self.rate(name), 2),
                "age_s": None if st.last is None else round(now - st.last, 4),
                "median_ms": float(np.median(d) * 1e3) if d.size else None,
                "p95_ms": float(np.percentile(d, 95) * 1e3) if d.size else None,
            }
        return out
