"""Tracking-side scoring on simulated sequences, with an oracle identity.

This isolates the tracker from identification: at every frame the target is the
track associated with the target's detection (the simulator knows which one);
when the target is not detected the last such track, while it lives, keeps
reporting (coasting). Per the paper's metrics, ALE is the mean ground-plane
error (m, base_link) over frames where a confirmed target track is reported,
recall = reported frames / frames where the target is in view, WLE = ALE / recall,
here per range band of the true distance.

``python -m rpfd.tracking.scoring [PRESET ...] [--seeds N]`` prints the table.
The end-to-end figures (with identification) come from ``rpfd eval``.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field

import numpy as np

from rpfd.tracking import make_tracker, track_in_base
from rpfd.tracking.config import TrackerConfig

BANDS = ((0.5, 1.0), (1.0, 1.5), (1.5, 3.0), (3.0, 6.0))


@dataclass
class BandScore:
    frames: int = 0
    reported: int = 0
    errors: list = field(default_factory=list)

    @property
    def ale(self) -> float:
        return float(np.mean(self.errors)) if self.errors else float("nan")

    @property
    def recall(self) -> float:
        return self.reported / self.frames if self.frames else float("nan")

    @property
    def wle(self) -> float:
        return self.ale / self.recall if self.frames and self.reported else float("nan")

    def add(self, other: "BandScore") -> None:
        self.frames += other.frames
        self.reported += other.reported
        self.errors.extend(other.errors)


@dataclass
class SequenceScore:
    bands: dict = field(default_factory=dict)  # (lo, hi) -> BandScore
    total: BandScore = field(default_factory=BandScore)
    id_switches: int = 0
    max_tracks: int = 0


def score_sequence(seq, method: str, cfg: TrackerConfig | None = None, bands=BANDS) -> SequenceScore:
    """Run a tracker over a generated sequence and score the target (oracle identity)."""
    tracker = make_tracker(method, seq.camera, cfg or TrackerConfig())
    out = SequenceScore(bands={b: BandScore() for b in bands})
    target_id = None
    for frame, gt in zip(seq.frames, seq.truth):
        tracks = tracker.update(frame)
        out.max_tracks = max(out.max_tracks, len(tracks))
        tgt = gt.target
        if tgt is not None and tgt.detection_index is not None:
            for tr in tracks:
                if tr.detection_index == tgt.detection_index:
                    if target_id is not None and tr.track_id != target_id:
                        out.id_switches += 1
                    target_id = tr.track_id
                    break
        if tgt is None:
            continue
        rng = math.hypot(tgt.x, tgt.y)
        band = next((b for b in bands if b[0] <= rng < b[1]), None)
        cur = next((tr for tr in tracks if tr.track_id == target_id and tr.confirmed), None)
        s = BandScore(frames=1)
        if cur is not None:
            x, y, *_ = track_in_base(cur, frame.odom)
            s.reported = 1
            s.errors.append(math.hypot(x - tgt.x, y - tgt.y))
        if band is not None:
            out.bands[band].add(s)
        if bands[0][0] <= rng < bands[-1][1]:
            out.total.add(s)
    return out


def table(scores: dict[str, SequenceScore], bands=BANDS) -> str:
    """Markdown table: per method, ALE / recall / WLE per band and overall."""
    head = "| method | " + " | ".join(f"{lo:g}-{hi:g} m" for lo, hi in bands) + " | all 0.5-6 m | id switches |"
    lines = [head, "|" + "---|" * (len(bands) + 3)]
    for name, sc in scores.items():
        cells = []
        for b in list(bands) + [None]:
            s = sc.total if b is None else sc.bands[b]
            cells.append(f"ALE {s.ale:.3f} / R {s.recall:.3f} / WLE {s.wle:.3f} (n={s.frames})")
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {sc.id_switches} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from rpfd.sim.scenario import PRESETS, generate

    ap = argparse.ArgumentParser(prog="python -m rpfd.tracking.scoring", description=__doc__.splitlines()[0])
    ap.add_argument("presets", nargs="*", default=["dingo-pl"], help="scenario presets (default dingo-pl)")
    ap.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 per preset")
    ap.add_argument("--methods", default="visible-joint,single-joint")
    args = ap.parse_args(argv)
    for name in args.presets:
        if name not in PRESETS:
            print(f"unknown preset {name!r}; known: {', '.join(PRESETS)}", file=sys.stderr)
            return 2
        agg: dict[str, SequenceScore] = {}
        for seed in range(args.seeds):
            seq = generate(PRESETS[name], seed=seed)
            for m in args.methods.split(","):
                sc = score_sequence(seq, m)
                a = agg.setdefault(m, SequenceScore(bands={b: BandScore() for b in BANDS}))
                for b in BANDS:
                    a.bands[b].add(sc.bands[b])
                a.total.add(sc.total)
                a.id_switches += sc.id_switches
        print(f"## {name} (seeds 0..{args.seeds - 1})")
        print(table(agg))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
