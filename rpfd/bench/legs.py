"""Close-range options compared on real pixels: where is the target at 0.5-1.5 m when only legs are in view

``python3 -m rpfd bench legs [--scenes approach] [--seeds 0,1] [--pred-error 0.2] [--thunder] [--json]``

Each scene is rendered with its exact depth (the real-pixel harness, docs/pixels.md); on every
frame with the target in view nearer than 1.5 m, each option locates the target from a
*prediction* (the true ground point moved ``--pred-error`` m along the line of sight: what a
tracker that has followed the person in knows), and the located point is compared with the
truth:

* ``depth`` (option c): the leg cluster of the leg-height depth scan next to the prediction
  (:mod:`rpfd.perception.depth_scan`, :mod:`rpfd.tracking.legs`), as the tracker fuses it;
* ``low-score`` (option d): the default MoveNet MultiPose pass with no person-score threshold,
  the detection nearest to the predicted box (ByteTrack's second stage), its knees/hips;
* ``thunder`` / ``lightning`` (option a, with ``--thunder``: needs ``rpfd models fetch
  movenet-thunder movenet-lightning``): MoveNet single-pose on a square crop around the visible
  part of the predicted box, its knees/hips.

A joint gives the ground point by eq. 3 with the joint's height taken from the person's *true*
stature (knee 0.285 H, hip 0.53 H): the image options are helped, not the depth one. Per band of
true range: frames, ``found`` (share located), ``in0.3m`` (share located within 0.3 m, of all
frames of the band), median error of the located ones, and the option's own cost per frame (ms,
median, measured in this run: compare ratios only on a shared machine).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

BANDS = ((0.3, 0.5), (0.5, 1.0), (1.0, 1.5))
JOINTS = ((13, 14, 0.285), (11, 12, 0.53))  # (left, right, height / stature): knees, hips


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenes", default="approach", help="comma-separated pixel scenes (default approach)")
    p.add_argument("--seeds", default="0,1", help="comma-separated seeds (default 0,1)")
    p.add_argument("--pred-error", type=float, default=0.2,
                   help="the prediction is the truth moved this far along the line of sight, m (default 0.2)")
    p.add_argument("--thunder", action="store_true",
                   help="also the single-pose MoveNet Thunder/Lightning crops (models movenet-thunder, movenet-lightning)")
    p.add_argument("--work", help="keep the rendered scenes here (default: a temporary folder)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")


def joint_location(camera, kp: np.ndarray, stature: float, min_conf: float) -> np.ndarray | None:
    """Mean ground point (base_link x, y) of the knees/hips seen (eq. 3 at each joint's height)."""
    locs = []
    for left, right, frac in JOINTS:
        seen = [kp[j, :2] for j in (left, right) if kp[j, 2] >= min_conf]
        if not seen:
            continue
        uv = np.mean(seen, axis=0)
        p, ok = camera.locate_from_joint(uv[None], frac * stature)
        if bool(ok[0]):
            locs.append(p[0, :2])
    return np.mean(locs, axis=0) if locs else None


def predicted_box(camera, xy: np.ndarray, stature: float = 1.70, width: float = 0.6) -> np.ndarray | None:
    """The box a person at xy would fill (sole to head, +-width/2), clipped to the image; None if not in it."""
    e = np.array([-xy[1], xy[0]]) / max(np.hypot(*xy), 1e-6)  # across the line of sight
    pts = [np.r_[xy + s * 0.5 * width * e, h] for s in (-1, 1) for h in (0.0, stature)]
    uv = camera.project_base(np.array(pts))
    if not np.isfinite(uv).all():
        return None
    x1, y1 = np.clip(uv.min(axis=0), 0, [camera.width, camera.height])
    x2, y2 = np.clip(uv.max(axis=0), 0, [camera.width, camera.height])
    if x2 - x1 < 4 or y2 - y1 < 4:
        return None
    return np.array([x1, y1, x2, y2])


def square_crop(box: np.ndarray, grow: float = 1.25) -> tuple[float, float, float]:
    cx, cy = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
    side = grow * max(box[2] - box[0], box[3] - box[1])
    return cx - side / 2, cy - side / 2, side


def run_scene(name: str, seed: int, work: Path, pred_error: float, single: dict) -> list[dict]:
    from rpfd.geometry import CameraModel
    from rpfd.perception.config import LegsConfig, PerceptionConfig
    from rpfd.perception.depth_scan import DepthScanner
    from rpfd.perception.movenet import MoveNetDetector
    from rpfd.sim.pixels.cli import load_scene
    from rpfd.sim.pixels.scenes import write_scene
    from rpfd.tracking.config import LegsTrackingConfig
    from rpfd.tracking.legs import cluster_measurement, leg_cluster

    scene = load_scene(name, None)
    out = write_scene(scene, seed, work / f"{name}-s{seed}", depth=True)
    meta = json.loads((out / "scene.json").read_text())
    cam = CameraModel.from_dict(meta["camera"])
    pc = PerceptionConfig()
    low_cfg = pc.model_copy(deep=True)  # the default detector with no person or keypoint threshold
    low_cfg.min_keypoint_score, low_cfg.movenet.min_person_score = 0.0, 0.0
    low = MoveNetDetector.from_config(low_cfg)
    scanner = DepthScanner(LegsConfig(enabled=True), cam)
    lt = LegsTrackingConfig()
    origin = cam.t_base[:2]
    rows = []
    truth = [json.loads(line) for line in (out / "truth.jsonl").open()]
    for k, g in enumerate(truth):
        tg = g.get("target")
        if not tg or tg.get("box") is None:
            continue
        xy = np.array([tg["x"], tg["y"]])
        r = float(np.hypot(*(xy - origin)))
        if r >= BANDS[-1][1]:
            continue
        pred = xy + pred_error * (xy - origin) / r
        img = cv2.imread(str(out / "frames" / f"{k:06d}.jpg"))
        dep = cv2.imread(str(out / "depth" / f"{k:06d}.png"), cv2.IMREAD_UNCHANGED)
        row = {"scene": name, "seed": seed, "frame": k, "range": r, "loc": {}, "ms": {}}
        # (c) depth: scan + the cluster next to the prediction
        t0 = time.perf_counter()
        found = leg_cluster(scanner.scan(dep, 0.001).points, (pred[0], pred[1]), lt)
        loc = None if found is None else cluster_measurement(found[0], origin, lt, found[1])[0]
        row["ms"]["depth"], row["loc"]["depth"] = 1e3 * (time.perf_counter() - t0), loc
        # (d) low-score detections of the default pass (its cost is the default pass's: 0 extra)
        pbox = predicted_box(cam, pred)
        t0 = time.perf_counter()
        dets = low.detect(img)
        row["ms"]["default pass"] = 1e3 * (time.perf_counter() - t0)
        loc = None
        if dets and pbox is not None:
            c = np.array([(pbox[0] + pbox[2]) / 2, (pbox[1] + pbox[3]) / 2])
            best = min(dets, key=lambda d: float(np.hypot(*(np.array([(d.box[0] + d.box[2]) / 2,
                                                                       (d.box[1] + d.box[3]) / 2]) - c))))
            loc = joint_location(cam, best.keypoints, tg["stature"], pc.min_keypoint_score)
        row["loc"]["low-score"], row["ms"]["low-score"] = loc, 0.0  # no extra cost: the default pass
        # (a) single-pose crops around the visible part of the predicted box
        for nm, model in single.items():
            loc, t0 = None, time.perf_counter()
            if pbox is not None:
                kp = model.pose(img, square_crop(pbox))
                loc = joint_location(cam, kp, tg["stature"], pc.min_keypoint_score)
            row["ms"][nm], row["loc"][nm] = 1e3 * (time.perf_counter() - t0), loc
        row["err"] = {o: (None if p is None else float(np.hypot(*(np.asarray(p) - xy)))) for o, p in row["loc"].items()}
        del row["loc"]
        rows.append(row)
    return rows


def summarize(rows: list[dict]) -> list[dict]:
    opts = [o for o in rows[0]["err"]] if rows else []
    out = []
    for o in opts:
        for lo, hi in BANDS:
            band = [r for r in rows if lo <= r["range"] < hi]
            if not band:
                continue
            errs = [r["err"][o] for r in band if r["err"][o] is not None]
            out.append({"option": o, "band": f"{lo}-{hi} m", "frames": len(band), "found": len(errs) / len(band),
                        "in0.3m": sum(e <= 0.3 for e in errs) / len(band),
                        "median_err_m": float(np.median(errs)) if errs else None,
                        "ms": float(np.median([r["ms"][o] for r in band]))})
    base = [r["ms"]["default pass"] for r in rows]
    if base:
        out.append({"option": "default pass", "band": "all", "frames": len(base), "ms": float(np.median(base))})
    return out


def run(args: argparse.Namespace) -> int:
    from rpfd.sim.pixels.scoring import parse_seeds

    single = {}
    if args.thunder:
        from rpfd.perception.config import PerceptionConfig
        from rpfd.perception.models import model_path
        from rpfd.perception.movenet_single import SinglePoseMoveNet

        pc = PerceptionConfig()
        for nm in ("thunder", "lightning"):
            single[nm] = SinglePoseMoveNet(model_path(f"movenet-{nm}", pc.models_dir), threads=pc.threads,
                                           runtime=pc.runtime, precision=pc.precision,
                                           min_keypoint_score=0.0, border_margin_px=pc.border_margin_px)
    seeds = parse_seeds(args.seeds)
    tmp = None if args.work else tempfile.TemporaryDirectory(prefix="rpfd-legs-")
    work = Path(args.work or tmp.name)
    rows: list[dict] = []
    try:
        for name in [s for s in args.scenes.split(",") if s]:
            for seed in seeds:
                rows += run_scene(name, seed, work, args.pred_error, single)
                print(f"rpfd bench legs: {name} seed {seed} done", file=sys.stderr)
    finally:
        if tmp is not None:
            tmp.cleanup()
    table = summarize(rows)
    if args.json:
        json.dump(table, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print(f"{'option':14s} {'band':10s} {'frames':>6s} {'found':>6s} {'in0.3m':>7s} {'med err m':>9s} {'ms':>7s}")
    for t in table:
        fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
        print(f"{t['option']:14s} {t['band']:10s} {t['frames']:6d} {fmt(t.get('found'), '6.2f')} "
              f"{fmt(t.get('in0.3m'), '7.2f')} {fmt(t.get('median_err_m'), '9.3f')} {t['ms']:7.1f}")
    print(f"prediction = truth + {args.pred_error} m along the line of sight; joints placed with the true stature; "
          "ms = the option's own cost per frame (the default pass: MoveNet MultiPose, which low-score reuses)")
    return 0
