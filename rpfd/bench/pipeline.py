"""Daemon pipeline: frame-to-command latency (sim, recorded frames + real detector) and memory over a sim soak.

Latency of a frame = from its arrival in the daemon (stamped by the source task) to the
first control command computed on the estimate made from it; it includes perception
(executor), tracking + identification, and the wait for the next control tick (up to
1 / control_hz). ``frame->estimate`` is the same without that wait.

    rpfd bench pipeline                      # all three, soak 10 simulated minutes
    rpfd bench pipeline --only sim --seconds 20
    rpfd bench pipeline --only frames [--log LOG.mcap]   # default: vtest.avi at 640x480
    rpfd bench pipeline --only soak --minutes 10
    rpfd bench pipeline --only viewer --seconds 30 --rounds 2   # live view: none / absent / stalled viewer
    rpfd bench pipeline --only close720 [--profile configs/dingo-d.yaml] [--runs 2]   # 1280x720 30 fps, legs on/off

A scheduling probe runs before and after (``--probe-seconds``): on a shared virtual machine
the CPU is taken away for tens of milliseconds at random, which sets a floor under p99
that no change to the pipeline moves; the probe measures that floor in the same run.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from rpfd.bench.stats import scheduling_probe, summarize_ms
from rpfd.daemon.timing import breakdown, format_breakdown

_REPO = Path(__file__).resolve().parents[2]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--only", choices=("sim", "frames", "soak", "viewer", "close720"), action="append",
                   help="run only these parts (repeatable); default sim, frames, soak. viewer: the recorded-frames "
                        "run without the live view, with it and no viewer, with a stalled viewer (interleaved); "
                        "close720: a 30 fps video of the approach scene (1280x720 in the Dingo profile) in real "
                        "time, the close-range path on and off")
    p.add_argument("--rounds", type=int, default=2, help="viewer: rounds of the three runs (default 2)")
    p.add_argument("--seconds", type=float, default=30.0, help="sim / frames latency runs: seconds (default 30)")
    p.add_argument("--minutes", type=float, default=10.0, help="soak: simulated minutes (default 10)")
    p.add_argument("--log", help="frames: an rpfd MCAP log with images (default: make one from vtest.avi, 640x480)")
    p.add_argument("--profile", default=str(_REPO / "configs" / "sim.yaml"), help="profile (default configs/sim.yaml)")
    p.add_argument("--probe-seconds", type=float, default=5.0,
                   help="machine scheduling probe before and after the runs, seconds each (0: none)")
    p.add_argument("--runs", type=int, default=2,
                   help="close720: runs per setting, alternated (close path on, off, on, off...; default 2)")
    p.add_argument("--close-gated", action="store_true",
                   help="close720: scan only when the profile's close gate opens (default: on every frame, the worst case)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def _run(daemon, virtual: bool, rss_every_s: float | None = None):
    """Run the daemon; with ``rss_every_s``, also sample (pipeline time, RSS MB) that often.
    Returns (RunResult, samples)."""
    from rpfd.daemon import clock

    samples: list[tuple[float, float]] = []
    ticks: list[tuple[float, int]] = []  # (pipeline time, control ticks so far): the control rate while running

    async def sampler(loop):
        while True:
            samples.append((loop.time(), _rss_mb()))
            ctl = getattr(daemon, "control", None)
            if ctl is not None:
                ticks.append((loop.time(), ctl.ticks))
            await asyncio.sleep(rss_every_s)

    async def main():
        loop = asyncio.get_running_loop()
        task = loop.create_task(sampler(loop)) if rss_every_s else None
        try:
            return await daemon.run()
        finally:
            if task:
                task.cancel()

    res = clock.run(main(), virtual=virtual)
    if len(ticks) >= 2 and ticks[-1][0] > ticks[0][0]:
        res.summary["control_hz_running"] = (ticks[-1][1] - ticks[0][1]) / (ticks[-1][0] - ticks[0][0])
    return res, samples


def _effective_precision(d) -> str | None:
    """The precision the detector really runs at: OpenVINO runs ``bf16`` only where the CPU has it
    (AMX / AVX512-BF16), f32 elsewhere, whatever the profile asks."""
    from rpfd.perception.models import effective_precision

    return effective_precision(getattr(getattr(getattr(d, "stages", None), "perception", None), "detector", None))


def _frame_step_ms(d) -> dict:
    """The frame task's own time per frame (taken -> estimate published), over the whole run."""
    return summarize_ms([t.marks["estimated"] - t.marks["dequeued"] for t in d.control.timings])


def bench_sim(profile_path: str, seconds: float, tmp: Path) -> dict:
    from rpfd.daemon.pipeline import Daemon
    from rpfd.profile import load_profile

    prof = load_profile(profile_path)
    prof.sim.duration_s = seconds
    prof.sim.realtime = True  # wall clock: tracking costs real time
    prof.logging.directory = str(tmp / "sim")
    d = Daemon(prof, install_signals=False, virtual_clock=False)
    res, _ = _run(d, virtual=False)
    lat = summarize_ms(d.control.latencies)
    est = summarize_ms(d.estimate_latencies)
    return {"frame_to_command": lat, "frame_to_estimate": est, "frames": res.summary["frames"],
            "dropped": res.summary["frames_dropped"], "sim": res.summary.get("sim")}


def make_frames_log(out: Path, seconds: float) -> Path:
    """An rpfd log of real frames: vtest.avi (pedestrians, 10 fps) resized to 640x480."""
    import cv2

    from rpfd.mcaplog.config import LoggingConfig
    from rpfd.mcaplog import messages as M
    from rpfd.mcaplog.writer import McapLogger
    from rpfd.profile import load_profile

    try:
        from rpfd.perception.data import data_path

        video = Path(data_path("vtest.avi"))
    except Exception:
        video = Path.home() / ".cache" / "rpfd" / "data" / "vtest.avi"
    if not video.is_file():
        raise SystemExit(f"bench pipeline: {video} missing; run `rpfd data fetch` (scripts/setup.sh does)")
    cap = cv2.VideoCapture(str(video))
    fps = cap.get(cv2.CAP_PROP_FPS) or 10.0
    cam = load_profile(None).camera.model()
    lg = McapLogger(LoggingConfig(directory=str(out.parent), jpeg_quality=90), path=out, blocking=True).start()
    n = int(seconds * fps)
    for k in range(n):
        ok, img = cap.read()
        if not ok:
            cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, img = cap.read()
        img = cv2.resize(img, (640, 480), interpolation=cv2.INTER_AREA)
        t_ns = int(round(k / fps * 1e9))
        if k == 0:
            lg.log("/camera/calibration", t_ns, M.calibration(t_ns, cam))
        lg.log_image(t_ns, img, k)
    lg.close()
    return out


def bench_frames(profile_path: str, seconds: float, log: str | None, tmp: Path, viewer: str | None = None) -> dict:
    """The daemon on recorded frames with the real detector. ``viewer``: None (no live view), "absent"
    (the live view on, nobody connected) or "stalled" (a viewer subscribed to every topic that never
    reads again, on a 4 KiB TCP window)."""
    from drivers.config import DriverConfig
    from drivers.mock import MockDriver
    from rpfd.daemon.pipeline import Daemon
    from rpfd.profile import load_profile

    path = Path(log) if log else make_frames_log(tmp / "frames.mcap", seconds)
    prof = load_profile(profile_path)
    from rpfd.sources.config import SourceConfig

    # paced as the camera delivered them (realtime), perception re-run on the images
    prof.source = SourceConfig(kind="mcap", path=str(path), mcap_from="frames", realtime=True)
    prof.logging.directory = str(tmp / "frames-out")
    prof.daemon.duration_s = seconds + 5.0
    if viewer is not None:
        prof.logging.live.enabled, prof.logging.live.address, prof.logging.live.port = True, "127.0.0.1", 0
    d = Daemon(prof, driver=MockDriver(DriverConfig(name="mock")), install_signals=False)
    stall = None
    if viewer == "stalled":
        from rpfd.bench.viewer import StalledViewer

        stall = StalledViewer(lambda: d.live).start()
    t0 = time.monotonic()
    try:
        res, samples = _run(d, virtual=False, rss_every_s=2.0)  # RSS with the real detector loaded
    finally:
        if stall is not None:
            stall.close()
    rss = [m for _, m in samples]
    perc = d.health.stages.get("frames")
    warm = rss[len(rss) // 10:] if len(rss) >= 10 else rss  # after the first tenth (model, caches, first file)
    return {"log": str(path), "frame_to_command": summarize_ms(d.control.latencies),
            "frame_to_estimate": summarize_ms(d.estimate_latencies),
            "frame_step": _frame_step_ms(d) if perc else {}, "frames": res.summary["frames"],
            "dropped": res.summary["frames_dropped"], "wall_s": round(time.monotonic() - t0, 1),
            "breakdown": breakdown(list(d.control.timings)), "gc": d.gc_pauses.summary(),
            "detector": prof.perception.detector, "runtime": prof.perception.runtime,
            "precision": prof.perception.precision, "precision_effective": _effective_precision(d),
            "input_size": prof.perception.movenet.input_size,
            "threads": prof.perception.threads,
            "rss_mb_start": warm[0] if warm else None, "rss_mb_end": warm[-1] if warm else None,
            "rss_mb_max": max(warm) if warm else None,
            "control_hz": round(res.summary.get("control_hz_running", 0.0), 1),
            "viewer": viewer or "none", "live_published": d.live.published if d.live is not None else 0,
            "stalled_subscribed": stall.subscribed if stall is not None else None}


def bench_viewer(profile_path: str, seconds: float, log: str | None, tmp: Path, rounds: int) -> dict:
    """The recorded-frames run without the live view, with it and nobody watching, with a stalled viewer,
    interleaved ``rounds`` times (the machine's load drifts: compare within a round)."""
    path = Path(log) if log else make_frames_log(tmp / "frames.mcap", seconds)
    runs: list[dict] = []
    for r in range(rounds):
        for mode in (None, "absent", "stalled"):
            res = bench_frames(profile_path, seconds, str(path), tmp / f"viewer-{r}-{mode}", viewer=mode)
            res["round"] = r
            runs.append(res)
    ratios: dict[str, dict[str, list[float]]] = {}
    for r in range(rounds):
        base = next(x for x in runs if x["round"] == r and x["viewer"] == "none")["frame_to_command"]
        for x in runs:
            if x["round"] != r or x["viewer"] == "none" or not base.get("n"):
                continue
            for q in ("median_ms", "p95_ms", "p99_ms"):
                ratios.setdefault(x["viewer"], {}).setdefault(q, []).append(x["frame_to_command"][q] / base[q])
    return {"log": str(path), "rounds": rounds, "runs": runs, "ratios": ratios}


def make_close_video(out: Path, profile_path: str) -> tuple[Path, Path]:
    """The approach scene (the target walks from 6 m to 0.5 m, legs only close up, and back) rendered
    into the profile's camera at 30 fps: an MJPG video and its depth as .npy frames (a RealSense delivers
    raw depth: nothing to decode). Made once per folder."""
    import cv2

    from rpfd.profile import load_profile
    from rpfd.sim.pixels.scenes import PRESETS, SceneRenderer

    video, depth = out / "approach-30fps.avi", out / "depth"
    if video.is_file() and depth.is_dir():
        return video, depth
    depth.mkdir(parents=True, exist_ok=True)
    scene = PRESETS["approach"].model_copy(deep=True)
    scene.camera = load_profile(profile_path).camera
    scene.fps = 30.0
    cam = scene.camera
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (cam.width, cam.height))
    for k, f in enumerate(SceneRenderer(scene, 0).frames()):
        vw.write(f.image)
        np.save(depth / f"{k:06d}.npy", np.clip(np.round(f.depth * 1000.0), 0, 65535).astype(np.uint16))
    vw.release()
    return video, depth


def bench_close720(profile_path: str, runs: int, tmp: Path, work: Path | None = None, gated: bool = False) -> dict:
    """Frame-to-command latency on a 30 fps video of the approach scene played in real time through the
    daemon (as ``rpfd run`` with ``source.kind: video``), the profile's perception and tracker, a mock
    driver; the close-range path on (depth from ``source.depth_path``) and off, runs alternated.

    With the path on, the depth scan is made on every frame from the first estimate on (the worst case:
    its cost on each frame), unless ``gated``: then only when the profile's close gate opens
    (``perception.legs.active_range_m``, ``lost_hold_s``: the target close, or lost close)."""
    from drivers.config import DriverConfig
    from drivers.mock import MockDriver
    from rpfd.daemon.pipeline import Daemon
    from rpfd.profile import load_profile
    from rpfd.sources.config import SourceConfig

    video, depth = make_close_video(work or tmp, profile_path)
    out: dict = {"video": str(video), "profile": profile_path, "on": [], "off": []}
    timed: dict[str, list] = {"on": [], "off": []}
    for k in range(2 * runs):
        on = k % 2 == 0
        prof = load_profile(profile_path)
        prof.source = SourceConfig(kind="video", path=str(video), realtime=True,
                                   depth_path=str(depth) if on else None)
        prof.perception.legs.enabled = on
        if on and not gated:  # the gate always open: the target is always "near", a loss held for ever
            prof.perception.legs.active_range_m = 1e3
            prof.perception.legs.lost_hold_s = 1e9
        prof.logging.directory = str(tmp / f"close720-{k}")
        prof.daemon.watchdog = False
        d = Daemon(prof, driver=MockDriver(DriverConfig(name="mock", model=prof.driver.model)), install_signals=False)
        res, _ = _run(d, virtual=False)
        key = "on" if on else "off"
        timed[key] += list(d.control.timings)
        out[key].append({
            "frame_to_command": summarize_ms(d.control.latencies), "frames": res.summary["frames"],
            "dropped": res.summary["frames_dropped"], "scans": d.frame_step.scans if d.frame_step else 0,
            "frame_step": _frame_step_ms(d), "gc": d.gc_pauses.summary(),
            "precision_effective": _effective_precision(d), "breakdown": breakdown(list(d.control.timings))})
    out["breakdown"] = {k: breakdown(v) for k, v in timed.items()}
    return out


def bench_soak(profile_path: str, minutes: float, tmp: Path) -> dict:
    from rpfd.daemon.pipeline import Daemon
    from rpfd.profile import load_profile

    prof = load_profile(profile_path)
    prof.sim.duration_s = minutes * 60.0
    prof.sim.realtime = False
    prof.logging.directory = str(tmp / "soak")
    prof.logging.rotate_mb = 200.0
    prof.logging.keep_files = 2  # the soak measures the process, not the disk
    # People keep walking for the whole soak (their paths repeated): tracks are born and die throughout.
    people = []
    for spec in prof.sim.people:
        n = max(1, int(math.ceil(minutes * 60.0 / 40.0)))
        wp = list(spec.waypoints) * n
        dwell = list(spec.dwell) * n if isinstance(spec.dwell, list) else spec.dwell
        people.append(spec.model_copy(update={"waypoints": wp, "dwell": dwell}))
    prof.sim.people = people
    d = Daemon(prof, install_signals=False, virtual_clock=True)
    t0 = time.monotonic()
    res, samples = _run(d, virtual=True, rss_every_s=10.0)
    rss = np.asarray([m for _, m in samples])
    t = np.asarray([s for s, _ in samples])
    warm = rss[t >= min(60.0, t[-1] / 2)]  # after the first simulated minute (imports, caches, first file)
    growth = (warm[-1] - warm[0]) / warm[0] * 100.0 if warm.size >= 2 else float("nan")
    per_min = [round(float(m), 1) for s_, m in samples if abs(s_ / 60.0 - round(s_ / 60.0)) < 1e-6]
    return {"sim_minutes": minutes, "wall_s": round(time.monotonic() - t0, 1), "rss_mb_start": float(warm[0]),
            "rss_mb_per_minute": per_min,
            "rss_mb_end": float(warm[-1]), "rss_mb_max": float(warm.max()), "growth_pct": float(growth),
            "samples": len(rss), "frames": res.summary["frames"], "sim": res.summary.get("sim")}


def _gc_line(g: dict) -> str:
    gens = ", ".join(f"gen{k} {v}" for k, v in g.get("by_generation", {}).items())
    return (f"garbage collections {g.get('collections', 0)} ({gens}), longest {g.get('max_ms', 0.0):.1f} ms, "
            f"{g.get('over_5ms', 0)} over 5 ms")


def run(args: argparse.Namespace) -> int:
    parts = args.only or ["sim", "frames", "soak"]
    if args.rounds < 1:
        raise SystemExit("bench pipeline: --rounds must be >= 1")
    out: dict = {"load_average": os.getloadavg(), "cpus": os.cpu_count()}
    if args.probe_seconds > 0:
        out["probe_before"] = scheduling_probe(args.probe_seconds)
    with tempfile.TemporaryDirectory(prefix="rpfd-bench-") as td:
        tmp = Path(td)
        if "sim" in parts:
            out["sim"] = bench_sim(args.profile, args.seconds, tmp)
        if "frames" in parts:
            out["frames"] = bench_frames(args.profile, args.seconds, args.log, tmp)
        if "soak" in parts:
            out["soak"] = bench_soak(args.profile, args.minutes, tmp)
        if "viewer" in parts:
            out["viewer"] = bench_viewer(args.profile, args.seconds, args.log, tmp, args.rounds)
        if "close720" in parts:
            prof = args.profile if args.profile != str(_REPO / "configs" / "sim.yaml") else \
                str(_REPO / "configs" / "dingo-d.yaml")
            out["close720"] = bench_close720(prof, args.runs, tmp, gated=args.close_gated)
    if args.probe_seconds > 0:
        out["probe_after"] = scheduling_probe(args.probe_seconds)
    out["load_average_end"] = os.getloadavg()
    if args.json:
        print(json.dumps(out, indent=2, default=float))
        return 0
    print(f"rpfd bench pipeline  (cpus {out['cpus']}, load average {out['load_average'][0]:.1f} -> "
          f"{out['load_average_end'][0]:.1f})")
    for name in ("sim", "frames"):
        if name in out:
            r = out[name]
            fc, fe = r["frame_to_command"], r["frame_to_estimate"]
            label = "sim (real time)" if name == "sim" else (
                f"recorded 640x480 frames + real detector ({r['detector']} {r['input_size']} px, {r['runtime']} "
                f"{r['precision']}" + (f" (runs {r['precision_effective']}: not on this CPU)"
                                       if r.get("precision_effective") not in (None, r["precision"]) else "")
                + f", {r['threads']} threads)")
            print(f"  {label}: {r['frames']} frames, {r['dropped']} dropped")
            if fc.get("n"):
                print(f"    frame->command  p50 {fc['median_ms']:.1f} ms  p95 {fc['p95_ms']:.1f} ms  "
                      f"p99 {fc['p99_ms']:.1f} ms  (n {fc['n']})")
            if fe.get("n"):
                print(f"    frame->estimate p50 {fe['median_ms']:.1f} ms  p95 {fe['p95_ms']:.1f} ms  "
                      f"p99 {fe['p99_ms']:.1f} ms")
            if r.get("rss_mb_start"):
                print(f"    RSS {r['rss_mb_start']:.1f} -> {r['rss_mb_end']:.1f} MB (max {r['rss_mb_max']:.1f}) "
                      f"after the first tenth of the run")
            if r.get("breakdown"):
                print("\n".join(format_breakdown(r["breakdown"], "    ")))
                print(f"    {_gc_line(r['gc'])}")
    for key in ("probe_before", "probe_after"):
        if key in out:
            pr = out[key]
            print(f"  machine probe {key[6:]}: a {pr['task_median_ms']:.1f} ms CPU task every 10 ms took up to "
                  f"{pr['task_max_ms']:.0f} ms (p99 {pr['task_p99_ms']:.1f}); stalls > 10 ms "
                  f"{pr['stalls_over_10ms_per_s']:.1f}/s, > 30 ms {pr['stalls_over_30ms_per_s']:.1f}/s")
    if "viewer" in out:
        v = out["viewer"]
        print(f"  live view, recorded 640x480 frames + real detector, {v['rounds']} rounds "
              f"(ratios to the run without the live view in the same round):")
        for x in v["runs"]:
            fc = x["frame_to_command"]
            if fc.get("n"):
                extra = f", {x['live_published']} messages to viewers" if x["viewer"] != "none" else ""
                print(f"    round {x['round']} {x['viewer']:>8}: frame->command p50 {fc['median_ms']:.1f} p95 "
                      f"{fc['p95_ms']:.1f} p99 {fc['p99_ms']:.1f} ms, control {x['control_hz']:.1f} Hz, "
                      f"{x['frames']} frames ({x['dropped']} dropped){extra}")
        for mode, qs in v["ratios"].items():
            print(f"    {mode:>8} / none: " + ", ".join(
                f"{q[:-3].replace('median', 'p50')} {' '.join(f'{r:.2f}' for r in vals)}" for q, vals in qs.items()))
    if "close720" in out:
        c = out["close720"]
        print(f"  30 fps video of the approach scene in real time ({c['profile']}), frame->command:")
        for key in ("on", "off"):
            for r in c[key]:
                fc = r["frame_to_command"]
                print(f"    close path {key:3s}: p50 {fc['median_ms']:.1f} ms  p95 {fc['p95_ms']:.1f} ms  p99 "
                      f"{fc['p99_ms']:.1f} ms; {r['frames']} frames, {r['dropped']} dropped, {r['scans']} depth scans; "
                      f"frame step p50 {r['frame_step'].get('median_ms', float('nan')):.1f} p99 "
                      f"{r['frame_step'].get('p99_ms', float('nan')):.1f} ms; {_gc_line(r['gc'])}")
        prec = {r.get("precision_effective") for k in ("on", "off") for r in c[k]}
        print(f"    detector precision in use: {', '.join(sorted(str(p) for p in prec))}")
        for key in ("on", "off"):
            if c["breakdown"].get(key, {}).get("n"):
                print(f"    close path {key}, all its runs:")
                print("\n".join(format_breakdown(c["breakdown"][key], "      ")))
    if "soak" in out:
        s = out["soak"]
        print(f"  soak: {s['sim_minutes']:.0f} simulated min in {s['wall_s']:.0f} s wall; RSS {s['rss_mb_start']:.1f} -> "
              f"{s['rss_mb_end']:.1f} MB (max {s['rss_mb_max']:.1f}), growth {s['growth_pct']:+.1f} %")
        print(f"    RSS each simulated minute, MB: {s['rss_mb_per_minute']}")
        sm = s.get("sim") or {}
        if sm.get("mean_distance_error_m") is not None:
            print(f"    following: mean distance error {sm['mean_distance_error_m']:.3f} m, "
                  f"identity switches {sm['identity_switches']}")
    return 0
