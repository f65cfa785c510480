"""The stages as the daemon sees them, each built from its profile section, and the small
synchronous steps the pipeline's tasks (and ``rpfd replay``) run.

* :func:`build_stages` - perception (only if frames are images), tracker, identifier,
  controller, safety monitor and driver, each chosen by the profile (``tracker.method``,
  ``perception.backend``, ``driver.name``...), so any of them can be swapped there.
* :class:`FrameStep` - one frame: perception (optional) -> tracking -> identification.
* :class:`ControlStep` - one control tick: controller on the latest estimate -> safety
  -> driver.
* :class:`LatestQueue` - a bounded queue that drops the oldest item when full.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from rpfd.control.safety import StopKind
from rpfd.daemon.timing import FrameTiming, GcPauses
from rpfd.geometry import CameraModel
from rpfd.profile import Profile
from rpfd.tracking.frames import bystanders_in_base
from rpfd.tracking.config import ObstaclesConfig
from rpfd.tracking.obstacles import ObstacleMotion, depth_obstacles
from rpfd.types import Bystander, FrameObservations, Obstacle, Odometry, TargetEstimate, Twist


class LatestQueue:
    """asyncio queue of bounded size that keeps the newest items: latency beats throughput."""

    def __init__(self, maxsize: int = 1) -> None:
        self._q: asyncio.Queue = asyncio.Queue(maxsize)
        self.dropped = 0
        self.put_count = 0

    def put(self, item: Any) -> None:
        while self._q.full():
            self._q.get_nowait()
            self._q.task_done()  # a dropped frame counts as handled for join()
            self.dropped += 1
        self._q.put_nowait(item)
        self.put_count += 1

    async def put_wait(self, item: Any) -> None:
        """Wait for room instead of dropping (offline sources, where every frame counts)."""
        await self._q.put(item)
        self.put_count += 1

    async def get(self) -> Any:
        return await self._q.get()

    def task_done(self) -> None:
        self._q.task_done()

    async def join(self) -> None:
        """Wait until every item put has been handled (task_done) or dropped."""
        await self._q.join()

    def qsize(self) -> int:
        return self._q.qsize()


@dataclass
class Stages:
    camera: CameraModel
    tracker: Any
    identifier: Any
    controller: Any
    safety: Any
    driver: Any
    perception: Any | None = None
    legs: Any | None = None  # the close-range path's depth scanner (perception.legs), None when off
    obstacles: Any | None = None  # tracker.obstacles: the depth stop's input from the scan (None: not made)


def camera_model(profile: Profile, intrinsics: dict | None = None) -> CameraModel:
    """The profile's camera, with the source's intrinsics (device/log) when it knows them."""
    d = profile.camera.model_dump()
    if intrinsics:
        d.update({k: v for k, v in intrinsics.items() if k in ("width", "height", "fx", "fy", "cx", "cy")})
    return CameraModel.from_dict(d)


def build_stages(profile: Profile, camera: CameraModel, *, with_perception: bool, driver: Any = None,
                 depth_camera: tuple[dict | None, Any] | None = None) -> Stages:
    """Every stage from its profile section; ``driver`` may be given (tests, the sim world).

    ``depth_camera``: (depth intrinsics, depth -> colour extrinsics) of the source's depth stream
    (RealSense); None = depth aligned to the colour camera (the simulated pixel world)."""
    from drivers import open_driver
    from rpfd.control.controller import FollowController
    from rpfd.control.safety import SafetyMonitor
    from rpfd.ident import make_identifier
    from rpfd.tracking import make_tracker

    perception = None
    if with_perception:
        from rpfd.perception.pipeline import Perception

        perception = Perception(profile.perception)
    legs = None
    if with_perception and profile.perception.legs.enabled:
        from rpfd.perception.depth_scan import DepthScanner

        intr, extr = depth_camera or (None, None)
        legs = DepthScanner(profile.perception.legs, camera, intr, extr)
    drv = driver if driver is not None else open_driver(profile.driver)
    base = getattr(drv, "base", profile.driver.base)
    return Stages(
        camera=camera,
        tracker=make_tracker(None, camera, profile.tracker),
        identifier=make_identifier(profile.identification, camera),
        controller=FollowController(profile.controller, base),
        safety=SafetyMonitor(profile.safety, base),
        driver=drv,
        perception=perception,
        legs=legs,
        obstacles=profile.tracker.obstacles if profile.tracker.obstacles.enabled else None,
    )


@dataclass
class Estimate:
    """The latest result of the frame step, as the control loop reads it."""

    target: TargetEstimate
    frame_t: float  # capture time of the frame (pipeline clock)
    done_t: float  # when tracking finished
    used: bool = False  # already used by a control tick (for the frame-to-command latency)
    others: list[Bystander] = field(default_factory=list)  # the other tracked people, kept clear of
    obstacles: list[Obstacle] = field(default_factory=list)  # the scan's unowned clusters (depth stop)
    timing: FrameTiming | None = None  # the frame's way through the daemon (real clock only)
    depth: bool = False  # the frame brought a depth image the close-range path uses (arms the stale-depth stop)


class FrameStep:
    """One frame through perception (if needed), tracking and identification, logged."""

    def __init__(self, stages: Stages, recorder) -> None:
        self.s = stages
        self.rec = recorder
        self.frames = 0
        self.last_tracks: list = []
        self.last_obstacles: list[Obstacle] = []  # of the last frame :meth:`track` handled
        self._scanned: tuple[float, list[Obstacle]] | None = None  # the last scan's time and obstacles
        self.depth_missing = 0  # frames that wanted a scan and had no depth image
        self.obstacle_motion = ObstacleMotion(stages.obstacles or ObstaclesConfig())
        self.scans = 0  # frames that got a leg-height depth scan (the close-range path active)
        # The tracker's deferrable work (model refits) after the estimate is out, not before (``record``
        # does it): the daemon on the real clock sets it. Trackers without it (plug-ins) are updated as usual.
        self.defer = False
        self.deferred = 0  # frames whose deferrable work ran after their estimate
        self.close_gate = None
        if stages.legs is not None:
            from rpfd.perception.depth_scan import CloseGate

            self.close_gate = CloseGate(stages.legs.cfg)

    def perceive(self, image, t: float, depth=None, depth_scale: float | None = None,
                 timing: FrameTiming | None = None) -> FrameObservations:
        """Perception of one frame; with its depth image, the leg-height scan too while the close path is on.
        ``timing``: the frame's timestamps, given the perception's start, end, parts and CPU time."""
        assert self.s.perception is not None, "perception stage not built (source gives detections)"
        if timing is not None:
            timing.mark("perceive_start")
            cpu0 = time.thread_time()
        fo = self.s.perception.process(image, t)
        if self.close_gate is not None and self.close_gate.active(t):
            if depth is None:
                fo.depth_missing = True
                self.depth_missing += 1
            else:
                t0 = time.monotonic()
                fo.scan = self.s.legs.scan(depth, depth_scale or 0.001)
                self.scans += 1
                if timing is not None:
                    timing.parts["scan"] = time.monotonic() - t0
        if timing is not None:
            timing.parts.update(getattr(self.s.perception, "last_parts", {}))
            timing.perceive_cpu_s = time.thread_time() - cpu0
            timing.mark("perceive_end")
        return fo

    def track(self, fo: FrameObservations) -> TargetEstimate:
        """Tracking + identification + logging of one frame (its obstacles kept in ``last_obstacles``)."""
        target, tracks = self.track_only(fo)
        self.last_obstacles = self.obstacles(fo, target, tracks)
        self.record(fo, target, tracks, self.last_obstacles)
        return target

    def track_only(self, fo: FrameObservations, timing: FrameTiming | None = None) -> tuple[TargetEstimate, list]:
        """Tracking + identification, without logging (the daemon publishes the estimate first,
        then logs it with :meth:`record`, on the same thread, before the next frame is tracked)."""
        if timing is not None:
            timing.mark("track_start")
            cpu0 = time.thread_time()
        if self.defer and hasattr(self.s.tracker, "finish_deferred"):
            tracks = self.s.tracker.update(fo, defer=True)
        else:
            tracks = self.s.tracker.update(fo)
        target = self.s.identifier.update(fo, tracks)
        if self.close_gate is not None:
            self.close_gate.update(target, fo.odom, fo.t)
        self.frames += 1
        self.last_tracks = tracks
        if timing is not None:
            timing.track_cpu_s = time.thread_time() - cpu0
            timing.mark("track_end")
        return target, tracks

    @staticmethod
    def others(fo: FrameObservations, target: TargetEstimate, tracks: list) -> list[Bystander]:
        """The frame's other people (confirmed tracks but the target's) in base_link, for the controller."""
        return bystanders_in_base(tracks, fo.odom, fo.t, target.track_id if target.found else None)

    def obstacles(self, fo: FrameObservations, target: TargetEstimate, tracks: list) -> list[Obstacle]:
        """What the frame's depth scan shows that no track owns (the controller's depth stop), in base_link;
        [] without a scan (``rpfd.tracking.obstacles``).

        A frame that wanted a scan but came without its depth image (``fo.depth_missing``) returns the last
        scan's list itself for up to ``tracker.obstacles.hold_s``: the controller, which takes a list it
        already has as no news, keeps those obstacles (moved on at their velocity) instead of driving on
        as if the path had cleared."""
        cfg = self.s.obstacles
        if cfg is None or fo.scan is None:
            held = self._scanned
            if cfg is not None and fo.depth_missing and held is not None and fo.t - held[0] <= cfg.hold_s:
                return held[1]
            self.obstacle_motion.reset()
            self._scanned = None
            return []
        obs = depth_obstacles(fo.scan, tracks, fo.odom, fo.t, target.track_id if target.found else None,
                              cfg, self.s.camera.t_base[:2])
        if self.close_gate is not None:  # a robot stopped for an obstacle keeps scanning (CloseGate)
            self.close_gate.obstacles_seen(bool(obs))
        obs = self.obstacle_motion.update(obs, fo.odom, fo.t)
        self._scanned = (float(fo.t), obs)
        return obs

    def record(self, fo: FrameObservations, target: TargetEstimate, tracks: list,
               obstacles: list[Obstacle] | None = None) -> None:
        """Log a frame's detections and estimate (what :meth:`track` logs), and its obstacles when it had a scan;
        then the tracker's deferred work of that frame (:attr:`defer`), before the next frame is tracked."""
        self.rec.observations(fo, target.box if target.found else None)
        self.rec.estimate(fo.t, target, tracks)
        if fo.scan is not None and obstacles is not None:
            self.rec.obstacles(fo.t, obstacles)
        if self.defer and hasattr(self.s.tracker, "finish_deferred") and self.s.tracker.finish_deferred():
            self.deferred += 1


@dataclass
class ControlResult:
    twist: Twist
    reason: str
    latency_s: float | None
    stop: bool
    driver_error: bool


@dataclass
class ControlStep:
    """One control tick on the latest estimate; the safety monitor decides what is sent."""

    stages: Stages
    recorder: Any
    latencies: deque = field(default_factory=lambda: deque(maxlen=100_000))  # recent frame->command, s
    timings: deque = field(default_factory=lambda: deque(maxlen=100_000))  # their FrameTiming (real clock)
    gc_pauses: GcPauses | None = None  # the collector's pauses, counted into each frame's timing
    # The source promises depth and the close-range path uses it: the stale-depth stop is armed by the first
    # frame, not only by the first depth image (a depth stream that never starts would leave it blind).
    depth_expected: bool = False
    ticks: int = 0
    stops: int = 0
    _last_estimate_t: float | None = None

    def tick(self, now: float, est: Estimate | None, odom: Odometry | None) -> ControlResult:
        s = self.stages
        target, others, obstacles = None, (), ()
        latency = None
        if est is not None:
            target, others, obstacles = est.target, est.others, est.obstacles
            if est.done_t != self._last_estimate_t:
                s.safety.perception_update(est.done_t)
                if est.depth:
                    s.safety.depth_update(est.done_t)
                elif self.depth_expected:
                    s.safety.expect_depth(est.frame_t)  # the first call wins: timed from the first colour frame
                self._last_estimate_t = est.done_t
            if not est.used:
                est.used = True
                latency = now - est.frame_t
                self.latencies.append(latency)
                if est.timing is not None:
                    self._finish_timing(est.timing, now)
        cmd = s.controller.update(target, now, odom, others, obstacles)
        d = s.safety.tick(s.driver, now, cmd, now)
        self.ticks += 1
        self.stops += int(d.stop)
        reason = "; ".join(d.reasons) if d.stop else ("clamped" if d.clamped else "ok")
        driver_error = any(r.kind is StopKind.DRIVER_ERROR for r in d.reasons)
        info = s.controller.info
        self.recorder.command(now, d.twist, reason, latency, mode=info.mode, yield_to=info.yield_to,
                              obstacle_m=info.obstacle_m)
        return ControlResult(d.twist, reason, latency, d.stop, driver_error)

    def _finish_timing(self, timing: FrameTiming, now: float) -> None:
        """The frame's first command: its timing is complete, kept and logged."""
        timing.mark("command", now)
        if self.gc_pauses is not None:
            timing.gc_s, timing.gc_count = self.gc_pauses.within(timing.arrival, now)
        self.timings.append(timing)
        self.recorder.frame_timing(now, timing)
