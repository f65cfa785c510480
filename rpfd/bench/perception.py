"""Perception: detection + joints latency per frame (640x480, 1280x720), appearance cost per person, peak RSS.

Frames are real pixels (vtest.avi from ``rpfd data fetch``) resized to each
resolution, so that the decode and appearance costs see real people. Latency is
the whole ``Detector.detect`` call (pad, resize, inference, decode). With
``--identity`` it also measures how often nearest-appearance matching agrees
with the true identity across frames (see rpfd.perception.appearance_eval).
The CPU may be shared: run it on an idle machine for figures to rely on.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import cv2
import numpy as np

from rpfd.bench.stats import peak_rss_mb, summarize_ms


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", type=int, default=200, help="timed frames per resolution (default 200)")
    p.add_argument("--warmup", type=int, default=10, help="untimed frames first (default 10)")
    p.add_argument("--sizes", default="640x480,1280x720", help="frame resolutions WxH, comma-separated")
    p.add_argument("--input-size", type=int, default=None, help="MoveNet input size (default: profile, 256)")
    p.add_argument("--threads", type=int, default=None, help="inference threads (default: profile, 2)")
    p.add_argument("--spin", action="store_true", help="let ONNX Runtime threads busy-wait (perception.spin_threads)")
    p.add_argument("--runtime", choices=("openvino", "onnxruntime"), default=None,
                   help="inference runtime (default: profile, openvino)")
    p.add_argument("--precision", choices=("f32", "bf16"), default=None,
                   help="openvino precision (default: profile)")
    p.add_argument("--appearance", default="hsv,mobilenet",
                   help="appearance backends to time, comma-separated (hsv, mobilenet); '' for none")
    p.add_argument("--identity", action="store_true",
                   help="also measure nearest-appearance identity agreement on all of vtest.avi (slow, ~1 min)")
    p.add_argument("--profile", help="robot profile YAML (perception section)")
    p.add_argument("--size-recall", metavar="SIZES",
                   help="instead of timing: recall by the person's height in the network input, for these "
                        "input sizes (comma-separated, e.g. 192,256), on zoomed vtest.avi crops")
    p.add_argument("--legs", action="store_true",
                   help="also time each frame with the close-range path active (perception.legs: the leg-height "
                        "depth scan of a real-pixel depth frame with a person at 0.7 m, and the tracker's leg "
                        "cluster update), alternating with the frame alone")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def _stream(n: int):
    """n real frames of vtest.avi, looping, read one at a time (no frame store inflating the RSS figure)."""
    from rpfd.perception.data import data_path

    path = data_path("vtest.avi")
    cap = cv2.VideoCapture(str(path))
    i = 0
    while i < n:
        ok, img = cap.read()
        if not ok:
            cap.release()
            cap = cv2.VideoCapture(str(path))
            continue
        yield img
        i += 1
    cap.release()


def run(args: argparse.Namespace) -> int:
    from rpfd.perception.appearance import HsvHistogram, MobileNetEmbedding
    from rpfd.perception.base import create_detector
    from rpfd.perception.models import model_path
    from rpfd.profile import load_profile

    cfg = load_profile(args.profile).perception
    if args.input_size is not None:
        cfg.movenet.input_size = args.input_size
    if args.threads is not None:
        cfg.threads = args.threads
    if args.runtime is not None:
        cfg.runtime = args.runtime
    if args.precision is not None:
        cfg.precision = args.precision
    if args.spin:
        cfg.spin_threads = True
    if args.size_recall:  # builds its own detectors, one per input size
        return _print_size_recall(cfg, [int(x) for x in args.size_recall.split(",") if x], args.json)
    rss_start = peak_rss_mb()
    det = create_detector(cfg)
    from rpfd.perception.models import effective_precision

    result: dict = {"detector": cfg.detector, "input_size": cfg.movenet.input_size, "threads": cfg.threads,
                    "runtime": cfg.runtime, "precision": cfg.precision, "precision_effective": effective_precision(det),
                    "spin_threads": cfg.spin_threads, "load_average_start": os.getloadavg()[0], "cores": os.cpu_count(),
                    "source": "vtest.avi (real frames, resized)", "latency": {}, "appearance": {}}
    sizes = args.sizes.split(",")
    for spec in sizes:
        w, h = (int(v) for v in spec.lower().split("x"))
        close = _close_path(cfg, w, h) if args.legs else None
        ts, cpu, people, wall, ts_close = [], [], 0, 0.0, []
        for i, f in enumerate(_stream(args.frames + args.warmup)):
            f = cv2.resize(f, (w, h), interpolation=cv2.INTER_LINEAR)  # untimed: the camera delivers this size
            c0, t0 = time.process_time(), time.perf_counter()
            d = det.detect(f)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            if close is not None:  # the close-range path's own work on this frame (CPU time of this thread)
                c0, t0 = time.thread_time(), time.perf_counter()
                close()
                if i >= args.warmup:
                    ts_close.append((time.perf_counter() - t0, time.thread_time() - c0))
            if i >= args.warmup:
                ts.append(dt)
                cpu.append(dc)
                wall += dt
                people += len(d)
        s = summarize_ms(ts)
        if close is not None:
            s["close_path"] = summarize_ms([a for a, _ in ts_close])
            s["close_path"]["cpu_median_ms"] = float(np.median([c for _, c in ts_close]) * 1e3)
            s["with_close_path"] = summarize_ms([a + d for (a, _), d in zip(ts_close, ts)])
        # CPU seconds of all our threads per frame: less sensitive to other processes than wall time
        # (on a shared CPU, wall time includes waiting for a core).
        s["cpu_median_ms"] = float(np.median(cpu) * 1e3)
        s["fps_median"] = 1e3 / s["median_ms"]
        s["fps_mean"] = len(ts) / wall
        s["people_per_frame"] = people / max(len(ts), 1)
        result["latency"][spec] = s
    result["peak_rss_mb_detection"] = peak_rss_mb()
    # Appearance: cost per person on the first resolution's frames and detections (hsv first: RSS order).
    w, h = (int(v) for v in sizes[0].lower().split("x"))
    for name in [b for b in args.appearance.split(",") if b]:
        if name == "hsv":
            ex = HsvHistogram(cfg.appearance)
        elif name == "mobilenet":
            ex = MobileNetEmbedding(model_path("mobilenetv2-bottleneck", cfg.models_dir), cfg.appearance)
        else:
            raise SystemExit(f"unknown appearance backend {name}")
        per_person = []
        for i, f in enumerate(_stream(args.frames + args.warmup)):
            f = cv2.resize(f, (w, h), interpolation=cv2.INTER_LINEAR)
            d = det.detect(f)
            if not d:
                continue
            t0 = time.perf_counter()
            ex.features(f, d)
            if i >= args.warmup:
                per_person.append((time.perf_counter() - t0) / len(d))
        s = summarize_ms(per_person)
        s["dim"] = ex.dim
        s["peak_rss_mb_after"] = peak_rss_mb()
        result["appearance"][name] = s
    result["peak_rss_mb"] = peak_rss_mb()
    result["rss_mb_before_models"] = rss_start
    if args.identity:
        result["identity"] = identity_agreement(cfg, [b for b in args.appearance.split(",") if b])
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    eff = result["precision_effective"]
    asked = result["precision"] + (f", runs {eff}: not on this CPU" if eff not in (None, result["precision"]) else "")
    print(f"perception bench: detector {result['detector']} ({result['runtime']} {asked}), "
          f"input {result['input_size']}, "
          f"threads {result['threads']}, {args.frames} frames of {result['source']}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for spec, s in result["latency"].items():
        print(f"  {spec:>9}: median {s['median_ms']:.1f} ms  p95 {s['p95_ms']:.1f} ms  p99 {s['p99_ms']:.1f} ms  "
              f"-> {s['fps_median']:.1f} fps at the median ({s['fps_mean']:.1f} fps mean), "
              f"{s['people_per_frame']:.2f} people/frame; CPU {s['cpu_median_ms']:.1f} ms/frame (median)")
        if "close_path" in s:
            c, w = s["close_path"], s["with_close_path"]
            print(f"  {'':>9}  close-range path active: +{c['median_ms']:.2f} ms a frame (p95 {c['p95_ms']:.2f}, CPU "
                  f"{c['cpu_median_ms']:.2f} ms); frame with it: median {w['median_ms']:.1f} ms  p95 {w['p95_ms']:.1f} ms")
    for name, s in result["appearance"].items():
        if s.get("n"):
            print(f"  appearance {name:<9}: median {s['median_ms']:.3f} ms/person  p95 {s['p95_ms']:.3f} ms  "
                  f"({s['dim']}-d), peak RSS after it {s['peak_rss_mb_after']:.0f} MB")
    print(f"  peak RSS: {result['rss_mb_before_models']:.0f} MB before the model, "
          f"{result['peak_rss_mb_detection']:.0f} MB after detection, {result['peak_rss_mb']:.0f} MB at the end")
    for row in result.get("identity", []):
        print(f"  identity {row['backend']:<9} lag {row['lag']:>2} frames: agreement {row['agreement']:.3f} "
              f"(chance {row['chance']:.3f}, {row['queries']} queries)")
    return 0


def _close_path(cfg, width: int, height: int):
    """The close-range path's per-frame work at this resolution, as a callable: the leg-height scan of a
    real-pixel depth frame (the approach scene, target at ~0.7 m, legs filling the view: the most points)
    and the tracker's leg cluster update of the target's filter."""
    from filterpy.kalman import MerweScaledSigmaPoints
    from scipy.stats import chi2

    from rpfd.camera import CameraConfig
    from rpfd.perception.depth_scan import DepthScanner
    from rpfd.sim.pixels.scenes import PRESETS, SceneRenderer
    from rpfd.tracking.config import TrackerConfig
    from rpfd.tracking.legs import legs_update
    from rpfd.tracking.ukf import GatedUKF
    from rpfd.types import Pose2D

    f = 615.0 * width / 640.0 if width * 3 == height * 4 else 910.0 * width / 1280.0  # the Dingo's 4:3 / 16:9 modes
    scene = PRESETS["approach"].model_copy(deep=True)
    scene.camera = CameraConfig(width=width, height=height, fx=f, fy=f, cx=width / 2, cy=height / 2,
                                position=(0.0, 0.0, 0.19), pitch_deg=-17.5)
    r = SceneRenderer(scene, 0)
    depth = np.clip(np.round(r.render_at(Pose2D(), 9.3).depth * 1000.0), 0, 65535).astype(np.uint16)
    cam = scene.camera.model()
    legs_cfg = cfg.legs.model_copy(update={"enabled": True})
    scanner = DepthScanner(legs_cfg, cam)
    tcfg = TrackerConfig().legs
    points = MerweScaledSigmaPoints(4, alpha=0.5, beta=2.0, kappa=0.0)
    gate = float(chi2.ppf(0.999, 2))

    def step() -> None:
        filt = GatedUKF(np.array([0.9, 0.0, -0.5, 0.0]), np.diag([0.05, 0.05, 0.2, 0.2]), points)
        legs_update([filt], scanner.scan(depth, 0.001), Pose2D(), cam.t_base[:2], tcfg, gate)

    return step


def identity_agreement(cfg, backends: list[str], max_frames: int | None = None) -> list[dict]:
    """Nearest-appearance identity agreement on vtest.avi (all, or the first max_frames) at lags 10/30/60
    frames (1/3/6 s)."""
    from rpfd.perception.appearance import HsvHistogram, MobileNetEmbedding
    from rpfd.perception.appearance_eval import link_tracklets, nearest_agreement
    from rpfd.perception.data import data_path
    from rpfd.perception.models import model_path
    from rpfd.perception.movenet import MoveNetDetector
    from rpfd.sources import iter_frames

    # Far view: 512 px input finds the small pedestrians (see docs/perception.md).
    det = MoveNetDetector(model_path(cfg.movenet.model, cfg.models_dir), input_size=512, threads=cfg.threads,
                          min_person_score=0.2)
    imgs, frames = [], []
    for fr in iter_frames(data_path("vtest.avi")):
        if max_frames is not None and len(imgs) >= max_frames:
            break
        imgs.append(fr.image)
        frames.append(det.detect(fr.image))
    lab = link_tracklets(frames)
    rows = []
    for name in backends:
        ex = HsvHistogram(cfg.appearance) if name == "hsv" else MobileNetEmbedding(
            model_path("mobilenetv2-bottleneck", cfg.models_dir), cfg.appearance)
        feats = [ex.features(im, d) for im, d in zip(imgs, frames)]
        for lag in (10, 30, 60):
            r = nearest_agreement(lab, feats, lag)
            r["backend"] = name
            rows.append(r)
    return rows


SIZE_BINS_PX = (0, 20, 30, 40, 50, 80, 10_000)  # person height in the network input, px


def size_recall(cfg, sizes: list[int], every: int = 20, zooms=(1.0, 1.5, 2.0, 2.5, 3.0)) -> list[dict]:
    """Recall of the movenet detector by the person's height *in the network input*, per input size.

    Reference people: the 512-input detections (score >= 0.3) of vtest.avi frames (every
    ``every``-th, 640x480). Each frame is also cut to a window 1/z of its size (3 x 2 positions)
    and zoomed back to 640x480, which makes the same people z times taller; a reference person
    wholly inside the window counts as found when a detection overlaps its zoomed box by
    IoU >= 0.4. Height in the network input = box height x z x S / 640.
    """
    from rpfd.boxes import iou_matrix
    from rpfd.perception.data import data_path
    from rpfd.perception.models import model_path
    from rpfd.perception.movenet import MoveNetDetector

    model = model_path(cfg.movenet.model, cfg.models_dir)
    kw = dict(threads=cfg.threads, runtime=cfg.runtime, precision=cfg.precision,
              min_person_score=cfg.movenet.min_person_score, nms_iou=cfg.movenet.nms_iou)
    ref = MoveNetDetector(model, input_size=512, **kw)
    dets = {s: MoveNetDetector(model, input_size=s, **kw) for s in sizes}
    hits: dict[tuple[int, int], list[int]] = {}  # (size, bin) -> [found, total]
    cap = cv2.VideoCapture(str(data_path("vtest.avi")))
    k = 0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        k += 1
        if (k - 1) % every:
            continue
        frame = cv2.resize(img, (640, 480), interpolation=cv2.INTER_AREA)
        people = [d.box for d in ref.detect(frame) if d.score >= 0.3]
        for z in zooms:
            cw, ch = int(640 / z), int(480 / z)
            xs = np.linspace(0, 640 - cw, 3).astype(int) if z > 1 else [0]
            ys = np.linspace(0, 480 - ch, 2).astype(int) if z > 1 else [0]
            for x0 in xs:
                for y0 in ys:
                    inside = [np.array([(b[0] - x0) * z, (b[1] - y0) * z, (b[2] - x0) * z, (b[3] - y0) * z])
                              for b in people
                              if b[0] >= x0 + 4 and b[1] >= y0 + 4 and b[2] <= x0 + cw - 4 and b[3] <= y0 + ch - 4]
                    if not inside:
                        continue
                    crop = cv2.resize(frame[y0:y0 + ch, x0:x0 + cw], (640, 480), interpolation=cv2.INTER_LINEAR)
                    for s, det in dets.items():
                        best = iou_matrix(np.array(inside), np.array([d.box for d in det.detect(crop)]).reshape(-1, 4))
                        best = best.max(axis=1) if best.shape[1] else np.zeros(len(inside))
                        for b, iou in zip(inside, best):
                            h_in = (b[3] - b[1]) * s / 640.0
                            j = int(np.searchsorted(SIZE_BINS_PX, h_in, side="right")) - 1
                            cell = hits.setdefault((s, j), [0, 0])
                            cell[0] += int(iou >= 0.4)
                            cell[1] += 1
    cap.release()
    rows = []
    for (s, j), (f, n) in sorted(hits.items()):
        rows.append({"input_size": s, "height_px": [SIZE_BINS_PX[j], SIZE_BINS_PX[j + 1]], "found": f, "people": n,
                     "recall": f / n})
    return rows


def _print_size_recall(cfg, sizes: list[int], as_json: bool) -> int:
    rows = size_recall(cfg, sizes)
    if as_json:
        print(json.dumps({"runtime": cfg.runtime, "precision": cfg.precision, "rows": rows}, indent=2))
        return 0
    print(f"recall by person height in the network input ({cfg.runtime} {cfg.precision}; reference: input 512)")
    for r in rows:
        lo, hi = r["height_px"]
        band = f"{lo}-{hi} px" if hi < 10_000 else f">= {lo} px"
        print(f"  input {r['input_size']:>3}  {band:>10}: {r['recall']:.2f}  ({r['found']} of {r['people']})")
    return 0
