"""Where a frame's latency goes: per-frame timestamps from arrival to the first command on it.

The daemon's frame-to-command latency (a frame's arrival in the daemon to the first control
command computed on the estimate made from it) crosses the event loop and two executor threads
(inference, tracking) several times. Each crossing waits for whoever holds the loop, a core or
the GIL, so the whole can be much longer than the work done on the frame. :class:`FrameTiming`
records one timestamp (``time.monotonic()``, the real loop's clock) at every crossing; the
differences of consecutive marks are the stages of :data:`STAGES`, which add up exactly to
the frame-to-command latency:

==================  ====================================================================
``queue``           arrival (stamped by the source task) -> the frame task takes it
                    (waiting for the previous frame to be tracked; the loop's other work)
``infer_handoff``   the frame task hands it to the inference thread -> that thread runs
``perceive``        detector + appearance (+ the close-range depth scan), wall clock; its
                    parts in ``parts`` (``detect``, ``infer``, ``appearance``, ``scan``)
``infer_return``    inference thread done -> the frame task runs again (loop wake-up)
``track_handoff``   -> the tracking thread runs
``track``           tracking + identification, wall clock
``track_return``    tracking thread done -> the frame task publishes the estimate
``command_wait``    estimate published -> the first control tick on it
==================  ====================================================================

Besides: ``read`` (the source's read and decode of the frame, before its arrival: not part of
the latency, but it shares the cores), the CPU time of ``perceive`` and ``track`` on their own
threads (wall much longer than CPU: the thread waited for a core or the GIL), and the garbage
collector's pauses (:class:`GcPauses`) inside the frame's interval (a collection holds the GIL
and so stops every thread of the frame path).

:func:`breakdown` summarises a run's timings: each stage's percentiles, the mean of each stage
over the slowest frames (the tail) against the median frame, and the slowest frames one by one.
"""

from __future__ import annotations

import gc
import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

#: the marks in the order they are set, and the stages between consecutive marks
MARKS = ("arrival", "dequeued", "perceive_start", "perceive_end", "perceived", "track_start", "track_end",
         "estimated", "command")
STAGES = ("queue", "infer_handoff", "perceive", "infer_return", "track_handoff", "track", "track_return",
          "command_wait")


@dataclass(slots=True)
class FrameTiming:
    """The timestamps of one frame on its way through the daemon (monotonic seconds)."""

    index: int
    arrival: float
    read_s: float = math.nan  # the source's read (decode) of this frame, before its arrival
    marks: dict[str, float] = field(default_factory=dict)
    perceive_cpu_s: float = math.nan  # CPU time of the inference thread on this frame
    track_cpu_s: float = math.nan  # CPU time of the tracking thread on this frame
    parts: dict[str, float] = field(default_factory=dict)  # perceive's parts, s (detect, infer, appearance, scan)
    gc_s: float = 0.0  # garbage collection pauses inside [arrival, command]
    gc_count: int = 0

    def mark(self, name: str, t: float | None = None) -> None:
        self.marks[name] = time.monotonic() if t is None else t

    @property
    def complete(self) -> bool:
        return "command" in self.marks

    @property
    def total_s(self) -> float:
        return self.marks.get("command", math.nan) - self.arrival

    def stages(self) -> dict[str, float]:
        """Stage durations in s (NaN where a mark is missing, e.g. a source that gives detections)."""
        m = dict(self.marks, arrival=self.arrival)
        return {s: m.get(b, math.nan) - m.get(a, math.nan) for s, a, b in zip(STAGES, MARKS[:-1], MARKS[1:])}

    def to_json(self) -> dict:
        """The log record (``/diagnostics/frame_timing``): stages and parts in ms."""
        ms = lambda v: None if not math.isfinite(v) else round(v * 1e3, 3)  # noqa: E731
        return {"index": self.index, "total_ms": ms(self.total_s),
                "stages_ms": {k: ms(v) for k, v in self.stages().items()},
                "parts_ms": {k: ms(v) for k, v in self.parts.items()},
                "read_ms": ms(self.read_s), "perceive_cpu_ms": ms(self.perceive_cpu_s),
                "track_cpu_ms": ms(self.track_cpu_s), "gc_ms": ms(self.gc_s), "gc_count": self.gc_count}


class GcPauses:
    """The garbage collector's pauses (``gc.callbacks``), kept for the last ``keep`` collections.

    A full collection holds the GIL: every thread of the frame path stands still meanwhile."""

    def __init__(self, keep: int = 4096) -> None:
        self.pauses: deque[tuple[float, float, int]] = deque(maxlen=keep)  # (start, duration s, generation)
        self.by_generation: dict[int, int] = {}  # collections since install, all of them
        self.max_s = 0.0
        self.total_s = 0.0
        self.over_5ms = 0
        self._start: float | None = None
        self.installed = False

    def _cb(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._start = time.monotonic()
        elif self._start is not None:
            d = time.monotonic() - self._start
            g = int(info.get("generation", -1))
            self.pauses.append((self._start, d, g))
            self.by_generation[g] = self.by_generation.get(g, 0) + 1
            self.total_s += d
            self.max_s = max(self.max_s, d)
            self.over_5ms += d > 0.005
            self._start = None

    def install(self) -> "GcPauses":
        if not self.installed:
            gc.callbacks.append(self._cb)
            self.installed = True
        return self

    def remove(self) -> None:
        if self.installed:
            try:
                gc.callbacks.remove(self._cb)
            except ValueError:
                pass
            self.installed = False

    def within(self, t0: float, t1: float) -> tuple[float, int]:
        """(seconds of collection, collections) overlapping [t0, t1]."""
        total, n = 0.0, 0
        for s, d, _ in reversed(self.pauses):
            if s + d < t0:
                break
            if s <= t1:
                total += min(t1, s + d) - max(t0, s)
                n += 1
        return total, n

    def summary(self) -> dict:
        return {"collections": sum(self.by_generation.values()),
                "by_generation": {str(g): n for g, n in sorted(self.by_generation.items())},
                "max_ms": self.max_s * 1e3, "over_5ms": int(self.over_5ms), "total_ms": self.total_s * 1e3}


def _pct(v: np.ndarray, q: float) -> float | None:
    v = v[np.isfinite(v)]
    return float(np.percentile(v, q)) if v.size else None


def breakdown(timings: list[FrameTiming], tail_q: float = 99.0, slowest: int = 5) -> dict:
    """A run's per-frame timings summarised (ms): each stage's p50/p95/p99/max; the mean stage of the
    frames at or above the ``tail_q`` percentile of frame-to-command (``tail``) and of the frames
    within 10 % of the median (``typical``), so that ``tail - typical`` says which stage makes the
    tail; and the ``slowest`` frames with all their stages."""
    done = [t for t in timings if t.complete]
    if not done:
        return {"n": 0}
    total = np.asarray([t.total_s for t in done]) * 1e3
    cols = {s: np.asarray([t.stages()[s] for t in done]) * 1e3 for s in STAGES}
    extra = {"read": np.asarray([t.read_s for t in done]) * 1e3,
             "perceive_cpu": np.asarray([t.perceive_cpu_s for t in done]) * 1e3,
             "track_cpu": np.asarray([t.track_cpu_s for t in done]) * 1e3,
             "gc": np.asarray([t.gc_s for t in done]) * 1e3}
    for name in sorted({k for t in done for k in t.parts}):
        extra[name] = np.asarray([t.parts.get(name, math.nan) for t in done]) * 1e3
    allc = {**cols, **extra}
    stats = {k: {"p50": _pct(v, 50), "p95": _pct(v, 95), "p99": _pct(v, 99),
                 "max": float(np.nanmax(v)) if np.isfinite(v).any() else None} for k, v in allc.items()}
    cut = np.percentile(total, tail_q)
    tail = total >= cut
    med = np.median(total)
    typical = np.abs(total - med) <= 0.1 * med

    def mean_of(mask: np.ndarray) -> dict:
        return {k: (float(np.nanmean(v[mask])) if np.isfinite(v[mask]).any() else None) for k, v in allc.items()}

    order = np.argsort(-total)[:slowest]
    return {"n": len(done), "total": {"p50": float(med), "p95": float(np.percentile(total, 95)),
                                      "p99": float(np.percentile(total, 99)), "max": float(total.max())},
            "stages": stats, "tail_q": tail_q, "tail_n": int(tail.sum()),
            "tail_mean": {"total": float(total[tail].mean()), **mean_of(tail)},
            "typical_mean": {"total": float(total[typical].mean()), **mean_of(typical)},
            "slowest": [dict(done[i].to_json(), arrival=done[i].arrival) for i in order]}


def format_breakdown(b: dict, indent: str = "      ") -> list[str]:
    """Text lines of :func:`breakdown` for the benches: which stage the tail is made of."""
    if not b.get("n"):
        return [indent + "no timed frames"]
    f = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
    names = [s for s in (*STAGES, "read", "perceive_cpu", "track_cpu", "gc",
                         *sorted(k for k in b["stages"] if k not in STAGES and k not in
                                 ("read", "perceive_cpu", "track_cpu", "gc")))]
    tm, ty = b["tail_mean"], b["typical_mean"]
    out = [indent + f"breakdown of {b['n']} frames, ms (sum of the first {len(STAGES)} = frame->command; "
           f"tail = the {b['tail_n']} frames >= p{b['tail_q']:.0f}, typical = within 10 % of the median):",
           indent + f"  {'stage':14s} {'p50':>6s} {'p95':>6s} {'p99':>6s} {'max':>6s}  {'typical':>7s} {'tail':>6s} "
           f"{'tail-typ':>8s}",
           indent + f"  {'frame->command':14s} {f(b['total']['p50']):>6s} {f(b['total']['p95']):>6s} "
           f"{f(b['total']['p99']):>6s} {f(b['total']['max']):>6s}  {f(ty['total']):>7s} {f(tm['total']):>6s} "
           f"{f(tm['total'] - ty['total']):>8s}"]
    for k in names:
        s = b["stages"][k]
        d = None if tm.get(k) is None or ty.get(k) is None else tm[k] - ty[k]
        sep = "" if k in STAGES else "  (not summed)" if k == "read" else ""
        out.append(indent + f"  {k:14s} {f(s['p50']):>6s} {f(s['p95']):>6s} {f(s['p99']):>6s} {f(s['max']):>6s}  "
                   f"{f(ty.get(k)):>7s} {f(tm.get(k)):>6s} {f(d):>8s}{sep}")
    out.append(indent + "  slowest frames (stages in the order above):")
    for r in b["slowest"]:
        st = " ".join(f(r["stages_ms"][k]) for k in STAGES)
        out.append(indent + f"    #{r['index']}: {f(r['total_ms'])} = {st}; read {f(r['read_ms'])}, "
                   f"perceive cpu {f(r['perceive_cpu_ms'])}, gc {f(r['gc_ms'])} ({r['gc_count']})")
    return out
