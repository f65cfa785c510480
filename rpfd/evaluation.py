"""``rpfd eval``: score target estimates against ground truth (the paper's metrics, sec. IV).

Frames are matched by time stamp. Over the frames where the ground truth has the
target in view (truth ``target`` not null), with e_k the ground-plane distance
between the estimate and the truth in base_link:

* ALE = mean e_k over the frames where the method reports the target (m);
* recall = reported frames / frames;
* WLE = ALE / recall (weighted location error; infinite when nothing is reported);
* box accuracy (PT-dataset criterion): a frame counts when the reported box centre
  is within 50 px of the true box centre; frames with a true box and no reported
  box count as misses (only computed when the estimates carry boxes).

The same figures are given per band of true range |(x, y)| (0.5-1, 1-1.5, 1.5-3,
3-6 m by default). Also: median / p95 error, false reports (a target reported
while the truth has none in view) and the number of changes of the reported
target's track id (a proxy of identity switches).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field

import numpy as np

from rpfd.errors import InputFormatError
from rpfd.io.observations import EstimateFrame, GroundTruth, read_estimates, read_ground_truth

DEFAULT_BANDS: tuple[tuple[float, float], ...] = ((0.5, 1.0), (1.0, 1.5), (1.5, 3.0), (3.0, 6.0))
BOX_RADIUS_PX = 50.0


@dataclass
class Scores:
    """Metrics over a set of frames; None where undefined (no frames / nothing reported)."""

    frames: int = 0
    reported: int = 0
    ale: float | None = None
    recall: float | None = None
    wle: float | None = None
    median_error: float | None = None
    p95_error: float | None = None
    box_frames: int = 0
    box_accuracy: float | None = None


@dataclass
class Evaluation:
    overall: Scores
    bands: dict[str, Scores] = field(default_factory=dict)
    false_reports: int = 0
    truth_frames: int = 0
    missing_estimates: int = 0  # truth frames with no estimate line at that time
    target_id_changes: int = 0

    def to_dict(self) -> dict:
        """Plain JSON-able dict; an infinite WLE (nothing reported) becomes null."""

        def clean(s: Scores) -> dict:
            return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(s).items()}

        return {
            "overall": clean(self.overall), "bands": {k: clean(v) for k, v in self.bands.items()},
            "false_reports": self.false_reports, "truth_frames": self.truth_frames,
            "missing_estimates": self.missing_estimates, "target_id_changes": self.target_id_changes,
        }


def _box_centre(b) -> tuple[float, float]:
    return 0.5 * (float(b[0]) + float(b[2])), 0.5 * (float(b[1]) + float(b[3]))


def scores(errors: list[float | None], box_hits: list[bool | None]) -> Scores:
    """Metrics of one set of frames.

    errors: per frame with the target in view, the location error (m) or None when not reported.
    box_hits: per frame with a true box, whether the reported box centre is within 50 px
    (False when no box was reported); None entries (no true box) are ignored.
    """
    s = Scores(frames=len(errors))
    rep = np.array([e for e in errors if e is not None], dtype=float)
    s.reported = int(rep.size)
    if s.frames:
        s.recall = s.reported / s.frames
    if rep.size:
        s.ale = float(rep.mean())
        s.median_error = float(np.median(rep))
        s.p95_error = float(np.percentile(rep, 95))
        s.wle = s.ale / s.recall if s.recall else None
    elif s.frames:
        s.wle = math.inf
    hits = [h for h in box_hits if h is not None]
    s.box_frames = len(hits)
    if hits:
        s.box_accuracy = float(np.mean(hits))
    return s


def band_name(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g}m"


def evaluate(estimates: list[EstimateFrame], truth: list[GroundTruth],
             bands: tuple[tuple[float, float], ...] = DEFAULT_BANDS, with_boxes: bool | None = None) -> Evaluation:
    """Score estimates against ground truth (module docstring).

    with_boxes: compute the 50-px box accuracy; None = when any estimate carries a target box.
    """
    by_t = {round(e.t, 6): e for e in estimates}
    if with_boxes is None:
        with_boxes = any(e.target is not None and e.target.box is not None for e in estimates)
    common = sum(1 for g in truth if round(g.t, 6) in by_t)
    if truth and estimates and common == 0:
        raise InputFormatError("no frame time in common between the estimates and the ground truth "
                               "(were they made from the same observation file?)")
    errors: list[float | None] = []
    hits: list[bool | None] = []
    ranges: list[float] = []
    ev = Evaluation(overall=Scores(), truth_frames=len(truth))
    last_id = None
    for g in truth:
        e = by_t.get(round(g.t, 6))
        if e is None:
            ev.missing_estimates += 1
        est = e.target if e is not None and e.target is not None and e.target.found else None
        if est is not None:
            if last_id is not None and est.track_id != last_id:
                ev.target_id_changes += 1
            last_id = est.track_id
        if g.target is None:
            if est is not None:
                ev.false_reports += 1
            continue
        ranges.append(g.target.range)
        errors.append(None if est is None else math.hypot(est.x - g.target.x, est.y - g.target.y))
        if not with_boxes or g.target.box is None:
            hits.append(None)
        elif est is None or est.box is None:
            hits.append(False)
        else:
            (cu, cv), (tu, tv) = _box_centre(est.box), _box_centre(g.target.box)
            hits.append(math.hypot(cu - tu, cv - tv) <= BOX_RADIUS_PX)
    ev.overall = scores(errors, hits)
    r = np.array(ranges)
    for lo, hi in bands:
        idx = np.flatnonzero((r >= lo) & (r < hi)) if hi != bands[-1][1] else np.flatnonzero((r >= lo) & (r <= hi))
        ev.bands[band_name(lo, hi)] = scores([errors[i] for i in idx], [hits[i] for i in idx])
    return ev


def _fmt(v, nd=3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:.{nd}f}" if isinstance(v, float) else str(v)


def format_table(ev: Evaluation) -> str:
    rows = [("all", ev.overall)] + list(ev.bands.items())
    head = f"{'range':<10}{'frames':>7}{'reported':>9}{'ALE m':>8}{'recall':>8}{'WLE m':>8}{'med m':>8}{'p95 m':>8}{'box50':>8}"
    lines = [head]
    for name, s in rows:
        lines.append(f"{name:<10}{s.frames:>7}{s.reported:>9}{_fmt(s.ale):>8}{_fmt(s.recall):>8}{_fmt(s.wle):>8}"
                     f"{_fmt(s.median_error):>8}{_fmt(s.p95_error):>8}{_fmt(s.box_accuracy):>8}")
    lines.append(f"truth frames {ev.truth_frames}, target out of view {ev.truth_frames - ev.overall.frames}, "
                 f"false reports {ev.false_reports}, target id changes {ev.target_id_changes}, "
                 f"missing estimate lines {ev.missing_estimates}")
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("estimates", help="estimate file written by rpfd track (JSON Lines)")
    p.add_argument("truth", help="ground-truth file (JSON Lines)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--lenient", action="store_true", help="skip malformed lines instead of failing")


def run(args: argparse.Namespace) -> int:
    est = read_estimates(args.estimates, lenient=args.lenient)
    gt = read_ground_truth(args.truth, lenient=args.lenient)
    ev = evaluate(est, gt)
    if args.json:
        json.dump(ev.to_dict(), sys.stdout, indent=1, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(format_table(ev))
    return 0
