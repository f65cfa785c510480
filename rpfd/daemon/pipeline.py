"""The daemon's wiring: one asyncio process, one task per stage, bounded queues between them.

    source task ──frames (drop oldest)──> frame task ──latest estimate──> control task ──> driver
    (camera/file/log in an I/O thread,     (perception in an executor,    (fixed rate, safety
     or the simulated world)                tracking + identification)     monitor decides)
    health task: diagnostics, systemd watchdog (fed only while the control loop ticks)

The control loop runs at ``daemon.control_hz`` on whatever estimate is newest, so slow
inference lowers the frame rate, never the control rate; the safety monitor stops the
wheels when the estimate goes stale. Every failure path ends in ``driver.stop()``:
a task raising, a driver error (``daemon.on_driver_error``: exit or recover), a source
failing, any catchable terminating signal (:data:`STOP_SIGNALS`: wheels stopped in the
signal callback itself, then the tasks are cancelled and the log closed). One daemon per
robot: the wheel bus and the command socket are locked before anything is opened
(:mod:`rpfd.daemon.lock`). All times are ``loop.time()``: monotonic on the robot,
simulated in the sim world (:mod:`rpfd.daemon.clock`).
"""

from __future__ import annotations

import asyncio
import gc
import logging
import math
import signal
import sys
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from rpfd.blas import restore_blas_threads, set_blas_threads
from rpfd.daemon.health import Health
from rpfd.daemon.lock import RobotLock
from rpfd.daemon.recorder import Recorder
from rpfd.daemon.sdnotify import SdNotifier
from rpfd.daemon.stages import ControlStep, Estimate, FrameStep, LatestQueue, build_stages, camera_model
from rpfd.daemon.timing import FrameTiming, GcPauses
from rpfd.errors import RpfdError
from rpfd.mcaplog.writer import McapLogger
from rpfd.priority import SOURCE_NICE, lower_thread_priority
from rpfd.profile import Profile
from rpfd.sources.base import Frame, SourceError

log = logging.getLogger("rpfd.daemon")

EXIT_OK, EXIT_FAILURE, EXIT_DRIVER, EXIT_SOURCE = 0, 1, 3, 4
# Every catchable signal whose default action ends the process: each one stops the wheels and closes the
# log. TERM (systemctl stop), INT (Ctrl-C) and HUP (the controlling terminal or SSH session went away:
# nobody is watching the robot any more) are requested stops, exit 0; any other one (ABRT: the systemd
# watchdog, QUIT, USR1/2, ALRM, XCPU...) is unexpected and exits 128 + its number, as if it had killed
# the process, so that systemd counts it as a failure. SIGKILL cannot be caught: the driver's own
# command watchdog (driver.command_timeout_s) ramps the wheels to zero.
STOP_SIGNALS = tuple(getattr(signal, n) for n in (
    "SIGTERM", "SIGINT", "SIGHUP", "SIGQUIT", "SIGABRT", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGVTALRM",
    "SIGPROF", "SIGXCPU", "SIGXFSZ", "SIGPWR") if hasattr(signal, n))
REQUESTED_STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
SWITCH_INTERVAL_S = 0.001  # GIL hand-over bound while the daemon runs (Python's default: 5 ms)
# numpy's / scipy's OpenBLAS threads while the daemon runs (rpfd.blas): the cores are the detector's
BLAS_THREADS = 1


def _freeze_startup_objects() -> None:
    """Move everything allocated at start-up (modules, models, profile, driver) out of the
    garbage collector's reach. A full collection holds the GIL and so stops every thread of the
    frame path: measured 25-35 ms with the ~100k start-up objects scanned, about twice a
    minute, each one a frame late. Frozen, a full collection scans only what the run allocated."""
    gc.collect()
    gc.freeze()


def _timed_read(src) -> Frame | None:
    """``src.read()`` on the I/O thread, the time it took kept in the frame (``Frame.read_s``)."""
    t0 = time.monotonic()
    frame = src.read()
    if frame is not None:
        frame.read_s = time.monotonic() - t0
    return frame


class StopCause(Enum):
    """Why the daemon stopped: the text of its reason (``{}``: the detail) and the exit code."""

    FINISHED = ("finished", EXIT_OK)
    DURATION = ("duration reached", EXIT_OK)
    SIM_DURATION = ("sim duration reached", EXIT_OK)
    SOURCE_ENDED = ("source ended", EXIT_OK)
    SIGNAL = ("signal {}", EXIT_OK)  # TERM, INT, HUP: a requested stop
    UNEXPECTED_SIGNAL = ("signal {}", None)  # any other (ABRT: the watchdog): exit 128 + its number
    REQUESTED = ("{}", EXIT_OK)  # by the embedding program (the detail is the whole reason)
    SOURCE_FAILED = ("source failed: {}", EXIT_SOURCE)
    TASK_FAILED = ("{} failed: {}", EXIT_FAILURE)  # detail: (task name, error)
    DRIVER_ERROR = ("driver error: {}", EXIT_DRIVER)
    DRIVER_RECOVERY_FAILED = ("driver error, recovery failed: {}", EXIT_DRIVER)

    def __init__(self, text: str, exit_code: int):
        self.text, self.exit_code = text, exit_code

    def reason(self, *detail: object) -> str:
        return self.text.format(*detail)


@dataclass
class RunResult:
    exit_code: int
    reason: str
    summary: dict = field(default_factory=dict)
    log_files: list[str] = field(default_factory=list)
    cause: StopCause = StopCause.FINISHED


class Daemon:
    """``await Daemon(profile).run()`` runs until the source ends, the duration elapses, a signal or a failure."""

    def __init__(self, profile: Profile, *, profile_text: str = "", driver: Any = None, source: Any = None,
                 logger: McapLogger | None = None, notifier: SdNotifier | None = None,
                 install_signals: bool = True, virtual_clock: bool = False) -> None:
        self.p = profile
        self.sim = profile.source.simulated  # the simulated world is the source (sim, pixels)
        self.virtual = virtual_clock
        self.profile_text = profile_text
        self._driver_in = driver
        self.source = source
        self.logger = logger
        self.notifier = notifier or SdNotifier()
        self.install_signals = install_signals
        self.health = Health()
        self.latest: Estimate | None = None
        self.estimate_latencies: deque = deque(maxlen=100_000)  # recent frame arrival -> estimate ready, s
        self.world = None
        self._stop = asyncio.Event()
        self._new_estimate = asyncio.Event()
        self._stopping = False
        self.cause, self.reason = StopCause.FINISHED, StopCause.FINISHED.reason()
        self.signal_time: float | None = None  # time.monotonic() of SIGTERM/SIGINT
        self.signal_stop_s: float | None = None  # signal -> driver.stop() returned
        # The source's reads (decoding the next frame of a file/log) and driver connects yield to the frame path.
        self._io = ThreadPoolExecutor(1, thread_name_prefix="rpfd-io", initializer=lower_thread_priority,
                                      initargs=(SOURCE_NICE,))
        self._infer = ThreadPoolExecutor(profile.daemon.inference_threads, thread_name_prefix="rpfd-infer")
        self._track = ThreadPoolExecutor(1, thread_name_prefix="rpfd-track")
        self.frames = LatestQueue(profile.daemon.queue_size)
        self._frames_idle = asyncio.Event()  # set while the frame task has nothing to do
        self._frames_idle.set()
        self._record_error: BaseException | None = None
        self._in_flight = 0  # frames taken by the frame task and not yet logged
        self.commands = None  # the operator command server (rpfd.daemon.commands), when a socket is configured
        self.locks = RobotLock()  # one daemon per robot: the wheel bus and the command socket
        self.signal_number: int | None = None
        self._final_stop_logged = False
        self.live = None  # the live view (rpfd.mcaplog.live), with logging.live.enabled
        # Where each frame's latency goes (rpfd.daemon.timing), on the real clock only: the simulated clock
        # stands still while work runs, so its stages would all be 0.
        self.gc_pauses = GcPauses() if not virtual_clock else None

    # -- stopping --------------------------------------------------------------
    @property
    def exit_code(self) -> int:
        if self.cause is StopCause.UNEXPECTED_SIGNAL:
            return 128 + (self.signal_number or 0)  # as if the signal had ended the process
        return self.cause.exit_code

    def request_stop(self, cause: StopCause, *detail: object) -> None:
        """Stop the daemon (the first request wins); ``detail`` fills ``cause``'s text."""
        if not self._stopping:
            self._stopping = True
            self.cause, self.reason = cause, cause.reason(*detail)
            log.info("stopping: %s", self.reason)
        self._stop.set()

    def _wheels_stop(self) -> None:
        st = getattr(self, "stages", None)
        if st is not None:
            st.safety.shutdown()
            try:
                st.driver.stop()
            except Exception as e:  # stop() must not raise; if it does, keep shutting down
                log.error("driver.stop() raised: %s", e)
            self._log_final_stop()

    def _log_final_stop(self) -> None:
        """The log's last /control/cmd_vel is the zero that stopped the wheels, not the last moving command."""
        rec = getattr(self, "rec", None)
        if rec is None or self._final_stop_logged:
            return
        self._final_stop_logged = True
        try:
            now = asyncio.get_running_loop().time()
        except RuntimeError:
            return
        from rpfd.types import Twist

        rec.command(now, Twist(), f"shutdown: {self.reason}" if self._stopping else "shutdown", None, mode="stopped")

    def _on_signal(self, signum: int) -> None:
        self.signal_time = time.monotonic()
        self._wheels_stop()  # first, before anything else can go wrong
        self.signal_stop_s = time.monotonic() - self.signal_time
        self._final_stop_logged = False  # logged again below with the signal's name as the reason
        self.signal_number = int(signum)
        cause = StopCause.SIGNAL if signum in REQUESTED_STOP_SIGNALS else StopCause.UNEXPECTED_SIGNAL
        self.request_stop(cause, signal.Signals(signum).name)
        self._log_final_stop()

    # -- set-up ------------------------------------------------------------------
    async def _setup(self, loop: asyncio.AbstractEventLoop) -> None:
        p = self.p
        await self._start_commands()  # first: its lock tells a second daemon to go away before it opens anything
        if self.logger is None and p.logging.live.enabled:
            self._start_live(loop)
        if self.logger is None and (p.logging.enabled or self.live is not None):
            self.logger = McapLogger(p.logging, profile_yaml=self.profile_text,
                                     metadata={"profile": p.name, "source": p.source.kind}, live=self.live)
        if self.logger is not None:
            self.logger.start()  # an unusable logging.directory is an error before the wheels are brought up
        if self.sim:
            from drivers.mock import MockDriver

            if p.driver.name != "mock":
                raise RpfdError(f"source.kind {p.source.kind!r} drives the simulated robot: driver.name must be 'mock' "
                                f"(got {p.driver.name!r})")
            dcfg = p.driver.model_copy(deep=True)
            dcfg.mock.realtime = False  # the world advances the robot on the pipeline clock
            driver = self._driver_in or MockDriver(dcfg)
            camera = camera_model(p)
            calib = {}
        else:
            if self.source is None:
                from rpfd.sources import make_source

                self.source = make_source(p.source)
            await loop.run_in_executor(self._io, self.source.open)
            intr = self.source.intrinsics
            use = p.source.kind == "mcap" or (p.source.kind == "realsense" and p.source.realsense.use_device_intrinsics)
            camera = camera_model(p, intr if use else None)
            calib = dict(getattr(self.source, "calibration", None) or {})
            if not use:  # the profile's intrinsics: the device's distortion belongs to its own
                calib.pop("color", None)
            driver = self._driver_in
            if driver is None:
                from drivers import open_driver

                driver = open_driver(p.driver)
        self.locks.take_driver(driver)  # before the bus is opened: a second daemon never sends a frame
        await loop.run_in_executor(self._io, driver.connect)
        with_perception = p.source.kind != "sim" and not (p.source.kind == "mcap" and p.source.mcap_from == "detections")
        depth_camera = None
        if p.perception.legs.enabled and with_perception and p.source.kind == "realsense":
            if not p.source.realsense.depth:
                raise RpfdError("perception.legs.enabled needs the depth stream: set source.realsense.depth: true "
                                "(or perception.legs.enabled: false)")
            depth_camera = (getattr(self.source, "depth_intrinsics", None),
                            (getattr(self.source, "extrinsics", None) or {}).get("depth"))
        self.stages = build_stages(p, camera, with_perception=with_perception, driver=driver,
                                   depth_camera=depth_camera)
        if self.stages.perception is not None:
            await loop.run_in_executor(self._infer, self.stages.perception.warmup, camera.width, camera.height)
            from rpfd.perception.models import effective_precision

            eff = effective_precision(self.stages.perception.detector)
            if p.perception.runtime == "openvino" and eff is not None and eff != p.perception.precision:
                # e.g. bf16 asked on a CPU without AMX / AVX512-BF16: about 2x the inference time of bf16
                log.info("perception.precision %s: this CPU runs the detector at %s", p.perception.precision, eff)
        offset = 0.0 if self.virtual else time.time() - loop.time()
        self.rec = Recorder(self.logger, camera, offset, calib)
        self.rec.calibration(loop.time())
        self.frame_step = FrameStep(self.stages, self.rec)
        # The tracker's model refits (7-20 ms CPU, a few per person) run after the frame's estimate is out,
        # off the frame-to-command path (they were the slowest frames' largest stage).
        self.frame_step.defer = not self.virtual
        if p.source.kind == "pixels":
            from rpfd.sim.pixels.world import PixelWorld

            self.world = PixelWorld(p, driver, camera)
        elif self.sim:
            from rpfd.sim.world import SimWorld

            self.world = SimWorld(p, driver, camera)
        # A source that promises depth, with the close-range path on: no depth image within
        # safety.depth_timeout_s of the first frame is a stop (a depth stream that never starts).
        src = self.world if self.sim else self.source
        self.control = ControlStep(self.stages, self.rec, gc_pauses=self.gc_pauses,
                                   depth_expected=src.provides_depth and self.stages.legs is not None)

    # -- tasks -------------------------------------------------------------------
    async def _world_task(self, loop: asyncio.AbstractEventLoop) -> None:
        """The simulated world is the source: physics at physics_hz, a frame at camera_fps."""
        w, c = self.world, self.p.sim
        dt, cam_dt, truth_dt = 1.0 / c.physics_hz, 1.0 / c.camera_fps, 1.0 / c.truth_hz
        t0 = loop.time()
        k, next_cam, next_truth = 0, 0.0, 0.0
        while not self._stopping:
            k += 1
            await asyncio.sleep(max(0.0, t0 + k * dt - loop.time()))
            w.step(dt)  # world time = pipeline time - t0
            if w.t + 1e-9 >= next_cam:
                frame = w.frame(t0 + w.t)
                if frame.image is not None:  # a rendered image (pixels world): logged like a camera's
                    self.rec.frame(frame.t, frame.index, frame.image, None)
                    if frame.depth is not None:
                        self.rec.extras(frame.t, frame.depth, frame.depth_scale, [], frame.index)
                if c.camera_latency_s > 0:
                    loop.call_later(c.camera_latency_s, self.frames.put, frame)
                else:
                    self.frames.put(frame)
                next_cam += cam_dt
            if w.t + 1e-9 >= next_truth:
                self.rec.sim_truth(loop.time(), w.truth_record(), w.scene())
                next_truth += truth_dt
            if w.t >= c.duration_s - 1e-9:
                self.request_stop(StopCause.SIM_DURATION)
                return

    async def _source_task(self, loop: asyncio.AbstractEventLoop) -> None:
        src = self.source
        pace = src.finite and src.realtime
        media0 = wall0 = prev_media = None
        while not self._stopping:
            try:
                frame = await loop.run_in_executor(self._io, _timed_read, src)
            except SourceError as e:
                self.request_stop(StopCause.SOURCE_FAILED, e)
                return
            if frame is None:
                if self.p.daemon.on_source_end == "stop":
                    await self.frames.join()  # the frames already read are processed first
                    self.request_stop(StopCause.SOURCE_ENDED)
                    return
                self.health.event(loop.time(), "source ended; waiting with the wheels stopped")
                await asyncio.Event().wait()
            if pace:
                if media0 is None:
                    media0, wall0 = frame.media_t, loop.time()
                wait = wall0 + (frame.media_t - media0) - loop.time()
                if wait > 0:
                    await asyncio.sleep(wait)
            frame.t = loop.time()
            if frame.odom is None:
                frame.odom = self.stages.driver.odometry().pose
            self.rec.frame(frame.t, frame.index, frame.image, frame.jpeg)
            if frame.depth is not None or frame.imu:
                self.rec.extras(frame.t, frame.depth, frame.depth_scale, frame.imu, frame.index)
            self.health.beat("source", frame.t)
            if src.finite and not src.realtime:
                await self.frames.put_wait(frame)  # offline: take every frame, as fast as the pipeline goes
            else:
                self.frames.put(frame)
            if pace:
                # A recorded file/log read ahead in real time: read (and decode) the next frame once this one
                # is processed, not while the detector runs on it (the two would share the cores and the
                # GIL), but no later than half a frame interval, so that the next one is still on time.
                interval = 0.1 if prev_media is None else frame.media_t - prev_media
                prev_media = frame.media_t
                self._frames_idle.clear()
                try:
                    await asyncio.wait_for(self._frames_idle.wait(), min(0.5, max(0.0, interval / 2)))
                except asyncio.TimeoutError:
                    pass

    async def _frame_task(self, loop: asyncio.AbstractEventLoop) -> None:
        step = self.frame_step
        while True:
            frame = await self.frames.get()
            self._in_flight += 1
            if self._record_error is not None:
                raise self._record_error
            t_start = loop.time()
            timing = None
            if not self.virtual:
                timing = FrameTiming(frame.index, frame.t, frame.read_s if frame.read_s is not None else math.nan)
                timing.mark("dequeued", t_start)
            if frame.observations is not None:
                if timing is not None:  # no perception: its stages are 0
                    for m in ("perceive_start", "perceive_end", "perceived"):
                        timing.mark(m, t_start)
                fo = frame.observations
                fo.t = frame.t
                if fo.odom is None:
                    fo.odom = frame.odom
            else:
                fo = await loop.run_in_executor(self._infer, step.perceive, frame.image, frame.t, frame.depth,
                                                frame.depth_scale, timing)
                if timing is not None:
                    timing.mark("perceived", loop.time())
                fo.odom = frame.odom
                if self.world is not None:
                    self.world.name_target(fo)  # the simulated world names the person to follow
            if self.virtual:
                target, tracks = step.track_only(fo)  # deterministic, costs no simulated time
            else:
                target, tracks = await loop.run_in_executor(self._track, step.track_only, fo, timing)
            obstacles = step.obstacles(fo, target, tracks)  # the depth stop's input (~0.02-0.2 ms)
            now = loop.time()
            if timing is not None:
                timing.mark("estimated", now)
            self.latest = Estimate(target, frame.t, now, others=step.others(fo, target, tracks), obstacles=obstacles,
                                   timing=timing, depth=frame.depth is not None and step.close_gate is not None)
            self.estimate_latencies.append(now - frame.t)
            self._new_estimate.set()  # the control tick on it runs while the frame is logged below
            self.health.beat("frames", now, now - t_start)
            if self.world is not None:
                self.world.judge(target, fo.t)
            # Logging the frame's detections/estimate is off the frame->command path: queued on the
            # tracking thread (FIFO: done before the next frame is tracked, the tracks untouched until
            # then); the frame counts as handled (frames.join(), source end) once it is logged.
            if self.virtual:
                step.record(fo, target, tracks, obstacles)
                self._frame_handled(None)
            else:
                rec = loop.run_in_executor(self._track, step.record, fo, target, tracks, obstacles)
                rec.add_done_callback(self._frame_handled)

    def _frame_handled(self, rec: asyncio.Future | None) -> None:
        """A frame is processed and logged (the done-callback of its logging)."""
        if rec is not None and not rec.cancelled() and rec.exception() is not None:
            self._record_error = rec.exception()  # raised by the frame task: the daemon stops, exit 1
            self.request_stop(StopCause.TASK_FAILED, "frames", self._record_error)
        self.frames.task_done()
        self._in_flight -= 1
        if self._in_flight == 0 and self.frames.qsize() == 0:
            self._frames_idle.set()

    async def _control_task(self, loop: asyncio.AbstractEventLoop) -> None:
        d = self.p.daemon
        period = 1.0 / d.control_hz
        t0, k = loop.time(), 0
        error_since: float | None = None
        n_status = max(1, int(round(d.control_hz / 5)))  # driver status logged at ~5 Hz
        while not self._stopping:
            now = loop.time()
            try:
                odom = self.stages.driver.odometry()
            except Exception as e:
                odom = None
                self.health.event(now, f"odometry failed: {e}")
            res = self.control.tick(now, self.latest, odom)
            if odom is not None:
                self.rec.odometry(now, odom)
            if k % n_status == 0:
                try:
                    self.rec.status(now, self.stages.driver.status())
                except Exception as e:
                    self.health.event(now, f"driver status failed: {e}")
            self.health.beat("control", now)
            if res.driver_error:
                error_since = now if error_since is None else error_since
                if now - error_since >= max(0.2, 2 * period):
                    if d.on_driver_error == "exit":
                        self.request_stop(StopCause.DRIVER_ERROR, res.reason)
                        return
                    if not await self._recover_driver(loop):
                        self.request_stop(StopCause.DRIVER_RECOVERY_FAILED, res.reason)
                        return
                    error_since = None
            else:
                error_since = None
            k += 1
            # Next point of the fixed grid t0 + n * period (missed ones skipped, no burst after a stall);
            # extra ticks on fresh estimates do not shift the grid.
            nxt = t0 + (math.floor((loop.time() - t0) / period + 1e-6) + 1) * period
            await self._wait_tick(loop, nxt, d.tick_on_estimate)

    async def _wait_tick(self, loop: asyncio.AbstractEventLoop, nxt: float, on_estimate: bool) -> None:
        """Sleep until the next fixed tick, or (tick_on_estimate) until a new estimate is ready."""
        delay = max(0.0, nxt - loop.time())
        if not on_estimate:
            await asyncio.sleep(delay)
            return
        if not self._new_estimate.is_set():
            try:
                await asyncio.wait_for(self._new_estimate.wait(), delay)
            except asyncio.TimeoutError:
                pass
        self._new_estimate.clear()

    async def _recover_driver(self, loop: asyncio.AbstractEventLoop) -> bool:
        d, drv = self.p.daemon, self.stages.driver
        for attempt in range(1, d.driver_retries + 1):
            drv.stop()
            self.health.event(loop.time(), f"driver recovery attempt {attempt}")
            await asyncio.sleep(d.driver_retry_s)
            if self._stopping:
                return False
            try:
                await loop.run_in_executor(self._io, drv.connect)
                if drv.status().ok:
                    self.health.event(loop.time(), "driver recovered")
                    return True
            except Exception as e:
                self.health.event(loop.time(), f"driver reconnect failed: {e}")
        return False

    async def _health_task(self, loop: asyncio.AbstractEventLoop) -> None:
        d = self.p.daemon
        wd = self.notifier.watchdog_s if d.watchdog else None
        diag_dt = 1.0 / d.diagnostics_hz
        tick = min(diag_dt, wd / 2.0) if wd else diag_dt
        next_diag = loop.time()
        alive_within = max(0.5, 3.0 / d.control_hz)
        while True:
            now = loop.time()
            if wd and self.health.alive("control", now, alive_within):
                self.notifier.watchdog()
            if now >= next_diag:
                diag = self.diagnostics(now)
                self.rec.diagnostics(now, diag)
                self.notifier.status(self._status_line(diag))
                next_diag += diag_dt
            await asyncio.sleep(tick)

    async def _duration_task(self, duration: float) -> None:
        await asyncio.sleep(duration)
        self.request_stop(StopCause.DURATION)

    # -- reporting -----------------------------------------------------------------
    def diagnostics(self, now: float) -> dict:
        tgt = self.latest.target if self.latest else None
        out: dict[str, Any] = {
            "t": now, "stages": self.health.report(now), "frames_dropped": self.frames.dropped,
            "target": None if tgt is None or not tgt.found else {"track_id": tgt.track_id, "x": tgt.x, "y": tgt.y,
                                                                  "state": tgt.state},
            "safety": self.stages.safety.counters, "events": [e for _, e in list(self.health.events)[-5:]],
        }
        if self.logger is not None:
            st = self.logger.stats
            out["logging"] = {"level": st.level, "messages": st.messages, "dropped_queue": st.dropped_queue,
                              "dropped_disk": st.dropped_disk, "files": len(st.files), "error": st.last_error}
        if self.live is not None:
            out["live"] = {"url": self.live.url, "published": self.live.published}
        if self.source is not None:
            out["source"] = dict(self.source.status)
        return out

    def _status_line(self, diag: dict) -> str:
        ctrl = diag["stages"].get("control", {})
        fr = diag["stages"].get("frames", {})
        tgt = diag["target"]
        who = f"target {tgt['track_id']} at {math.hypot(tgt['x'], tgt['y']):.1f} m" if tgt else "no target"
        line = f"{who}; frames {fr.get('rate_hz', 0):.0f} Hz; control {ctrl.get('rate_hz', 0):.0f} Hz"
        lg = diag.get("logging")
        if lg and lg["level"] != "full":  # a log being lost must show in `systemctl status`, not only inside it
            line += f"; LOGGING {lg['level'].upper()}" + (f": {lg['error']}" if lg.get("error") else "")
        return line

    def summary(self, elapsed_clock: float, elapsed_wall: float) -> dict:
        lat = np.asarray(self.control.latencies, float) if hasattr(self, "control") else np.zeros(0)
        s: dict[str, Any] = {
            "reason": self.reason, "exit_code": self.exit_code, "clock": "simulated" if self.virtual else "wall",
            "clock_s": round(elapsed_clock, 3), "wall_s": round(elapsed_wall, 3),
            "frames": getattr(getattr(self, "frame_step", None), "frames", 0), "frames_dropped": self.frames.dropped,
            "control_ticks": getattr(getattr(self, "control", None), "ticks", 0),
            "stop_ticks": getattr(getattr(self, "control", None), "stops", 0),
        }
        missing = getattr(getattr(self, "frame_step", None), "depth_missing", 0)
        if missing:  # frames the close path / depth stop wanted a scan of and got no depth image
            s["depth_missing"] = int(missing)
        if lat.size:
            s["latency_p50_ms"] = float(np.percentile(lat, 50) * 1e3)
            s["latency_p99_ms"] = float(np.percentile(lat, 99) * 1e3)
        if self.world is not None:
            s["sim"] = self.world.metrics.summary()
        if self.logger is not None:
            s["log_files"] = list(self.logger.stats.files)
            if self.logger.stats.pruned:
                s["log_pruned"] = list(self.logger.stats.pruned)
            if self.logger.stats.failures:
                s["log_failures"] = self.logger.stats.failures
                s["log_error"] = self.logger.stats.last_error
            s["log_level"] = self.logger.stats.level
            s["log_dropped"] = self.logger.stats.dropped_queue + self.logger.stats.dropped_disk
        if self.live is not None:
            s["live_url"] = self.live.url
        if self.signal_stop_s is not None:
            s["signal_to_stop_ms"] = self.signal_stop_s * 1e3
        return s

    # -- main --------------------------------------------------------------------------
    async def run(self) -> RunResult:
        loop = asyncio.get_running_loop()
        wall0, clock0 = time.monotonic(), loop.time()
        switch0 = sys.getswitchinterval()
        if not self.virtual:
            # A thread back from the detector (GIL released) or woken for a control tick gets the GIL
            # within 1 ms of asking, not within Python's default 5 ms, from whichever thread holds it.
            sys.setswitchinterval(min(switch0, SWITCH_INTERVAL_S))
        signals = STOP_SIGNALS if self.install_signals else ()
        for sig in signals:
            loop.add_signal_handler(sig, self._on_signal, sig)
        tasks: list[asyncio.Task] = []
        blas0: dict[str, int] = {}
        try:
            try:
                await self._setup(loop)
            except BaseException:
                self._wheels_stop()
                raise
            # After set-up (numpy, scipy and their OpenBLAS loaded); on both clocks, so that the simulated
            # runs compute as the daemon on the robot does.
            blas0 = set_blas_threads(BLAS_THREADS)
            if not self.virtual:
                _freeze_startup_objects()
                self.gc_pauses.install()
            if self.sim:
                tasks.append(asyncio.create_task(self._world_task(loop), name="world"))
            else:
                tasks.append(asyncio.create_task(self._source_task(loop), name="source"))
                if self.p.daemon.duration_s:
                    tasks.append(asyncio.create_task(self._duration_task(self.p.daemon.duration_s), name="duration"))
            tasks += [asyncio.create_task(self._frame_task(loop), name="frames"),
                      asyncio.create_task(self._control_task(loop), name="control"),
                      asyncio.create_task(self._health_task(loop), name="health")]
            self.notifier.ready(f"running profile {self.p.name}")
            stop_wait = asyncio.create_task(self._stop.wait(), name="stop")
            done, _ = await asyncio.wait([stop_wait, *tasks], return_when=asyncio.FIRST_COMPLETED)
            for t in done:
                if t is not stop_wait and not t.cancelled() and t.exception() is not None:
                    e = t.exception()
                    log.error("task %s failed: %r", t.get_name(), e)
                    self.request_stop(StopCause.TASK_FAILED, t.get_name(), e)
            stop_wait.cancel()
        finally:
            self._wheels_stop()
            self.notifier.stopping(f"stopping: {self.reason}")
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            if self.commands is not None:
                await self.commands.close()
            await self._close(loop)
            for sig in signals:
                loop.remove_signal_handler(sig)
            sys.setswitchinterval(switch0)
            restore_blas_threads(blas0)
            if self.gc_pauses is not None:
                self.gc_pauses.remove()
            self.locks.release()
        summ = self.summary(loop.time() - clock0, time.monotonic() - wall0)
        return RunResult(self.exit_code, self.reason, summ, list(self.logger.stats.files) if self.logger else [],
                         self.cause)

    def _start_live(self, loop: asyncio.AbstractEventLoop) -> None:
        """The Foxglove live view; its operator commands run in this loop, as the Unix socket's do."""
        from rpfd.daemon.commands import CommandServer
        from rpfd.mcaplog.live import LiveView, loop_dispatch

        c = self.p.logging.live
        # the command server's request handling only (no socket of its own: path unused)
        dispatch = loop_dispatch(loop, CommandServer(self, "").handle) if c.commands else None
        self.live = LiveView(c.address, c.port, backlog=c.backlog, dispatch=dispatch,
                             name=f"rpfd ({self.p.name})").start()

    async def _start_commands(self) -> None:
        """Lock and bind the operator socket. A socket that cannot be had is fatal at start: a robot that
        drives with no operator channel (no ``rpfd ctl estop``) must not start (RpfdError, exit 2)."""
        from rpfd.daemon.commands import CommandServer, socket_path

        path = socket_path(self.p.daemon.command_socket)
        if path is None:
            return
        self.locks.take_socket(path)
        server = CommandServer(self, path)
        await server.start()
        self.commands = server

    async def _close(self, loop: asyncio.AbstractEventLoop) -> None:
        from rpfd.control.safety import stop_and_close

        budget = self.p.daemon.stop_timeout_s
        if self.source is not None:
            try:  # a camera stuck in read() must not hold the shutdown
                await asyncio.wait_for(loop.run_in_executor(None, self.source.close), budget)
            except (asyncio.TimeoutError, Exception) as e:
                log.error("source close: %r", e)
        st = getattr(self, "stages", None)
        if st is not None:
            stop_and_close(st.driver)
            if st.perception is not None:
                st.perception.close()
        if self.logger is not None:
            await loop.run_in_executor(None, self.logger.close, budget + 3.0)
        if self.live is not None:
            self.live.stop()
        for ex in (self._io, self._infer, self._track):
            ex.shutdown(wait=False, cancel_futures=True)
