"""``rpfd replay LOG.mcap [-o OUT.mcap] [--from frames|detections]``: re-run the pipeline on a recorded log.

The replay is offline and synchronous, hence deterministic (same log + profile = the
same output messages) and as fast as the stages go:

* the clock is the log's own time (``log_time``); output messages keep the input's times;
* ``--from detections`` feeds the logged ``FrameObservations`` (raw, JSON) to tracking and
  identification: the stages after perception are reproduced exactly; ``--from frames``
  re-runs perception on the logged JPEG frames (a new detector, new settings);
* control ticks at ``daemon.control_hz`` between frames; the controller and the safety
  monitor act on a :class:`RecordedBase` - the logged odometry, commands captured, nothing
  driven - so the output shows what the robot would have commanded.

The profile is the one stored in the log (attachment ``profile.yaml``) unless ``--profile``
is given. A corrupt or truncated input is refused before anything is written (``--allow-
truncated`` replays the readable part of a crashed run's log); the output goes to a
temporary file renamed into place at the end, and never over the input.
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import sys
import time
from pathlib import Path

from drivers.base import Driver, DriverStatus
from rpfd.daemon.recorder import Recorder
from rpfd.daemon.stages import ControlStep, Estimate, FrameStep, build_stages, camera_model
from rpfd.config import parse_yaml
from rpfd.errors import InputFormatError, RpfdError
from rpfd.io.atomic import check_output_path, temporary_path
from rpfd.io.observations import frame_from_json
from rpfd.mcaplog.messages import calibration_fields
from rpfd.mcaplog.reader import LogInfo, LogReader
from rpfd.mcaplog.writer import McapLogger
from rpfd.profile import load_profile, parse_profile
from rpfd.types import Odometry, Pose2D, Twist

OBS, IMG, ODOM, CALIB = "/perception/observations", "/camera/image", "/odom/json", "/camera/calibration"


class RecordedBase(Driver):
    """A wheel base that is a recording: odometry from the log at the replay clock, commands captured."""

    def __init__(self, times_ns: list[int], odoms: list[Odometry], base: str = "diff") -> None:
        self.base = base
        self._t = times_ns
        self._odom = odoms
        self.now_ns = 0
        self.commands: list[Twist] = []
        self.stops = 0

    def connect(self) -> None:
        return None

    def command(self, twist: Twist) -> None:
        self.commands.append(Twist(twist.vx, twist.vy, twist.wz))

    def odometry(self) -> Odometry:
        if not self._t:
            return Odometry(t=self.now_ns / 1e9)
        i = max(0, bisect.bisect_right(self._t, self.now_ns) - 1)  # the last odometry logged before now
        o = self._odom[i]
        return Odometry(t=self.now_ns / 1e9, pose=Pose2D(o.pose.x, o.pose.y, o.pose.yaw), twist=o.twist)

    def status(self) -> DriverStatus:
        return DriverStatus(t=self.now_ns / 1e9, connected=True, configured=True)

    def stop(self) -> None:
        self.stops += 1

    def close(self) -> None:
        return None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="an MCAP log written by rpfd run")
    p.add_argument("-o", "--output", help="output MCAP (default: LOG-replay.mcap beside the input)")
    p.add_argument("--from", dest="source", choices=("frames", "detections"), default="detections",
                   help="re-run perception on the logged frames, or start from the logged detections (default)")
    p.add_argument("--profile", help="profile to replay with (default: the one stored in the log)")
    p.add_argument("--allow-truncated", action="store_true",
                   help="replay the readable part of a truncated log (a crash) instead of refusing it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def _profile_for(args: argparse.Namespace, info: LogInfo):
    if args.profile:
        return load_profile(args.profile), Path(args.profile).read_text(encoding="utf-8")
    text = info.profile_yaml
    if text is None:
        return parse_profile({}, "<defaults>"), ""
    where = f"{args.log}: attachment profile.yaml"
    return parse_profile(parse_yaml(text, where), where), text


def _output_path(args: argparse.Namespace) -> Path:
    src = Path(args.log)
    out = Path(args.output) if args.output else src.with_name(src.stem + "-replay.mcap")
    check_output_path(out, "replay output")  # a folder (-o DIR/), a missing folder: one clear line
    if out.exists() and src.exists() and os.path.samefile(out, src):
        raise RpfdError(f"{out}: refusing to overwrite the input log")
    if out.resolve() == src.resolve():
        raise RpfdError(f"{out}: refusing to overwrite the input log")
    return out


def replay(log_path: str, out_path: str | Path, *, source: str = "detections", profile=None, profile_text: str = "",
           allow_truncated: bool = False, progress: bool = False) -> dict:
    """Replay ``log_path`` into ``out_path`` (written via a temporary file). Returns the summary."""
    reader = LogReader(log_path, allow_truncated=allow_truncated)
    info = reader.check()
    if profile is None:
        ns = argparse.Namespace(log=log_path, profile=None)
        profile, profile_text = _profile_for(ns, info)
    want = OBS if source == "detections" else IMG
    n_frames = info.per_topic.get(want, 0)
    if n_frames == 0:
        raise InputFormatError(f"no {want} messages to replay from (topics: {', '.join(sorted(info.per_topic))})",
                               path=log_path)

    # Odometry, the frames' robot poses and the calibration, in one pass.
    odo_t: list[int] = []
    odos: list[Odometry] = []
    frame_pose: dict[int, Pose2D] = {}
    intrinsics, color = None, None
    for m in reader.messages({ODOM, OBS, CALIB}):
        if m.topic == ODOM:
            d = reader.decode(m)
            odo_t.append(m.log_time_ns)
            odos.append(Odometry(t=d["t"], pose=Pose2D(d["x"], d["y"], d["yaw"]), twist=Twist(d["vx"], d["vy"], d["wz"])))
        elif m.topic == OBS and source == "frames":
            o = reader.decode(m).get("odom")
            if o:
                frame_pose[m.log_time_ns] = Pose2D(o["x"], o["y"], o["yaw"])
        elif m.topic == CALIB and intrinsics is None:
            intrinsics, color = calibration_fields(reader.decode(m))
    order = sorted(range(len(odo_t)), key=lambda i: odo_t[i])  # rotated/merged logs: keep time order
    odo_t, odos = [odo_t[i] for i in order], [odos[i] for i in order]

    camera = camera_model(profile, intrinsics)
    base = RecordedBase(odo_t, odos, profile.driver.base)
    stages = build_stages(profile, camera, with_perception=(source == "frames"), driver=base)

    out = Path(out_path)
    tmp = temporary_path(out)
    logger = McapLogger(profile.logging.model_copy(update={"enabled": True, "rotate_mb": 1e9, "rotate_minutes": 1e9,
                                                           "min_free_mb": 0.0}),
                        profile_yaml=profile_text, metadata={"replay_of": str(log_path), "from": source},
                        path=tmp, blocking=True)
    rec = Recorder(logger, camera, 0.0, {"color": color} if color else None)
    fstep, cstep = FrameStep(stages, rec), ControlStep(stages, rec)
    period_ns = int(round(1e9 / profile.daemon.control_hz))
    # Past a frame, ticks run until the safety monitor has stopped the wheels for stale perception (and a
    # little more), not through every period of an hour-long gap (108k ticks) or a year-long one.
    gap_hold_ns = int(max(1.0, 2.0 * profile.safety.perception_timeout_s) * 1e9)
    gaps = ticks_skipped = 0
    last_frame_ns = 0
    next_tick: int | None = None
    latest: Estimate | None = None
    found = 0
    target_ids: list[int] = []
    wall0 = time.monotonic()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_frames, unit="frame", desc="replay", file=sys.stderr, leave=False)
    try:
        logger.start()
        first = True
        for m in reader.messages({want}):
            t_ns = m.log_time_ns
            if first:
                rec.calibration(t_ns / 1e9)
                next_tick = t_ns
                first = False
            # control ticks due before this frame, on the latest estimate; across a gap in the log (a pause,
            # a paused recording, a clock jump) only until the wheels are stopped, then the clock jumps
            while next_tick is not None and next_tick < t_ns:
                if next_tick - last_frame_ns > gap_hold_ns and t_ns - next_tick > period_ns:
                    skip = (t_ns - next_tick - 1) // period_ns
                    next_tick += skip * period_ns
                    gaps += 1
                    ticks_skipped += skip
                    continue
                base.now_ns = next_tick
                od = base.odometry()
                cstep.tick(next_tick / 1e9, latest, od)
                rec.odometry(next_tick / 1e9, od)
                next_tick += period_ns
            base.now_ns = t_ns
            last_frame_ns = t_ns
            t = t_ns / 1e9
            if source == "detections":
                fo = frame_from_json(reader.decode(m), where=f"{log_path}: t={t_ns} ns")
                fo.t = t
            else:
                img_msg = reader.decode(m)
                import cv2
                import numpy as np

                jpeg = bytes(img_msg.data)
                img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
                if img is None:
                    raise InputFormatError(f"image at t={t_ns} ns does not decode", path=log_path, field=IMG)
                rec.frame(t, 0, None, jpeg)
                fo = fstep.perceive(img, t)
                fo.odom = frame_pose.get(t_ns) or base.odometry().pose
            target = fstep.track(fo)
            latest = Estimate(target, t, t, others=fstep.others(fo, target, fstep.last_tracks),
                              obstacles=fstep.last_obstacles)
            if profile.daemon.tick_on_estimate:  # as the live control loop does on a fresh estimate
                od = base.odometry()
                cstep.tick(t, latest, od)
                rec.odometry(t, od)
            if target.found:
                found += 1
                if not target_ids or target_ids[-1] != target.track_id:
                    target_ids.append(int(target.track_id))
            if bar is not None:
                bar.update(1)
        logger.close()
        if logger.stats.failures:
            raise RpfdError(f"{out}: writing the output failed: {logger.stats.last_error}")
        os.replace(tmp, out)
    except BaseException:
        logger.close()
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise
    finally:
        if bar is not None:
            bar.close()
        stages.tracker = None
    wall = time.monotonic() - wall0
    dur = info.duration_s
    return {
        "input": str(log_path), "output": str(out), "from": source, "frames": fstep.frames,
        "target_found_frames": found, "target_track_ids": target_ids,
        "target_changes": max(0, len(target_ids) - 1), "control_ticks": cstep.ticks,
        "commands_moving": sum(1 for c in base.commands if math.hypot(c.vx, c.vy) > 1e-6 or abs(c.wz) > 1e-6),
        "log_duration_s": round(dur, 3), "wall_s": round(wall, 3),
        "speed_x_realtime": round(dur / wall, 2) if wall > 0 else None,
        "input_complete": info.complete, "time_gaps": gaps, "ticks_skipped": ticks_skipped,
    }


def run(args: argparse.Namespace) -> int:
    out = _output_path(args)
    profile = text = None
    if args.profile:
        profile, text = load_profile(args.profile), Path(args.profile).read_text(encoding="utf-8")
    s = replay(args.log, out, source=args.source, profile=profile, profile_text=text or "",
               allow_truncated=args.allow_truncated, progress=not args.no_progress)
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        print(f"rpfd replay: {s['frames']} frames from {s['from']} in {s['wall_s']:.1f} s "
              f"({s['speed_x_realtime']}x real time) -> {s['output']}")
        print(f"  target reported in {s['target_found_frames']} frames; target tracks {s['target_track_ids']} "
              f"({s['target_changes']} changes); {s['control_ticks']} control ticks, "
              f"{s['commands_moving']} moving commands")
        if s["time_gaps"]:
            print(f"  {s['time_gaps']} time gap(s) in the log: wheels stopped, {s['ticks_skipped']} control ticks "
                  f"skipped")
        if not s["input_complete"]:
            print("  note: the input log was truncated; only its readable part was replayed")
    return 0
