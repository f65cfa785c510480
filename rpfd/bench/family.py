"""Accuracy on the randomised body family: both methods, per range band and per sequence, optionally
with the tracker's camera mounted otherwise than the one that made the sequences (sensitivity).

The family (:mod:`rpfd.sim.family`) is generated once; each method then runs over every member from a
fresh tracker with an oracle identity (:func:`rpfd.tracking.scoring.score_sequence`). Cells: ALE m /
recall / median(est_range / true_range) - 1, frames pooled over the members; then the mean and the
worst per-sequence ALE and the lowest per-sequence recall.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--members", type=int, default=None, metavar="N", help="the family's first N members (default all)")
    p.add_argument("--camera", default="d435", choices=["d435", "sim"],
                   help="the Dingo's D435 (1280x720, default) or the presets' 640x480 camera")
    p.add_argument("--methods", nargs="+", default=["visible-joint", "single-joint"],
                   choices=["visible-joint", "single-joint"])
    p.add_argument("--pitch-error", type=float, default=0.0, help="the tracker's camera pitch is off by this, deg")
    p.add_argument("--height-error", type=float, default=0.0, help="the tracker's camera height is off by this, m")
    p.add_argument("--sensitivity", action="store_true", help="nominal, pitch +-1 deg and height +-2 cm")
    p.add_argument("--per-sequence", action="store_true", help="also one line per sequence")
    p.add_argument("--depth", action="store_true",
                   help="the frames also carry the depth camera's leg-height scan (the Dingo with perception.legs on)")


def family_sequences(n: int | None = None, camera: str = "d435", depth: bool = False):
    """(member, generated sequence) of the family's first n members (all by default)."""
    from rpfd.sim.family import FAMILY_SIZE, family
    from rpfd.sim.scenario import generate

    return [(m, generate(m.config, m.seed)) for m in family(FAMILY_SIZE if n is None else n, camera, depth)]


def run(args: argparse.Namespace) -> int:
    from rpfd.errors import RpfdError
    from rpfd.tracking.scoring import SENSITIVITY, family_table, score_family, sequence_table

    if args.members is not None and args.members < 1:
        raise RpfdError(f"--members must be >= 1 (got {args.members})")
    seqs = family_sequences(args.members, args.camera, args.depth)
    cases = SENSITIVITY if args.sensitivity else (("", args.pitch_error, args.height_error),)
    print(f"## family: {len(seqs)} sequences, camera {args.camera}{', depth scan' if args.depth else ''}; "
          "cells: ALE m / recall / median range bias")
    results = {}
    for m in args.methods:
        for label, dp, dh in cases:
            name = m if not label else f"{m}, {label}"
            if not args.sensitivity and (dp or dh):
                name += f" (pitch {dp:+g} deg, height {dh:+g} m)"
            results[name] = score_family(seqs, m, pitch_error_deg=dp, height_error_m=dh)
            print(f"... {name}: mean ALE {results[name].mean_ale:.3f}", file=sys.stderr)
    print(family_table(results))
    if args.per_sequence:
        for name, fs in results.items():
            print(f"\n### {name}, per sequence\n")
            print(sequence_table(fs))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rpfd.bench.family", description=__doc__.splitlines()[0])
    add_arguments(ap)
    return run(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
