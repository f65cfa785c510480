"""Profile sections owned by the daemon: ``source``, ``logging``, ``daemon`` and ``sim``.

Every field's description is the documentation of that key (``rpfd profile --doc``).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from rpfd.config import Section


class RealSenseConfig(Section):
    """Intel RealSense colour camera (pyrealsense2)."""

    serial: str | None = Field(None, description="device serial number; null = the first camera found")
    width: int = Field(1280, gt=0, description="colour stream width, px")
    height: int = Field(720, gt=0, description="colour stream height, px")
    fps: int = Field(30, gt=0, le=90, description="colour stream rate, frames/s")
    depth: bool = Field(False, description="also stream depth (aligned timestamps, logged, not used by the method)")
    imu: bool = Field(False, description="also stream the IMU (accel + gyro; logged)")
    use_device_intrinsics: bool = Field(
        True, description="replace camera.fx/fy/cx/cy/width/height by the intrinsics read from the device")
    frame_timeout_s: float = Field(1.0, gt=0, description="no frame for this long = camera stalled; reconnect")
    reconnect_min_s: float = Field(0.5, gt=0, description="first reconnection delay after an unplug, s")
    reconnect_max_s: float = Field(8.0, gt=0, description="reconnection back-off cap, s (doubles each failure)")


class SourceConfig(Section):
    """Frame source: RealSense, video, webcam, image folder, MCAP log or the simulated world."""

    kind: Literal["sim", "realsense", "video", "webcam", "images", "mcap"] = Field(
        "sim", description="where frames come from: sim (perception bypassed), realsense, video file, "
        "webcam (OpenCV), images (a folder, sorted by name) or mcap (a log written by rpfd)")
    path: str | None = Field(None, description="file/folder for video, images and mcap sources")
    device: int = Field(0, ge=0, description="webcam: OpenCV device index (/dev/videoN)")
    fps: float = Field(30.0, gt=0, description="images: frame rate to assume; video/webcam: used when the file "
                       "or device does not say")
    realtime: bool = Field(True, description="video/images/mcap: pace frames at their recorded rate "
                           "(false = as fast as the pipeline takes them, no frame dropped)")
    loop: bool = Field(False, description="video/images: start again at the end instead of stopping")
    mcap_from: Literal["frames", "detections"] = Field(
        "frames", description="mcap source: re-run perception on the logged images, or use the logged detections")
    realsense: RealSenseConfig = Field(default_factory=RealSenseConfig, description="RealSense settings")

    @model_validator(mode="after")
    def _path_needed(self) -> "SourceConfig":
        if self.kind in ("video", "images", "mcap") and not self.path:
            raise ValueError(f"source.path is required when source.kind is {self.kind!r}")
        return self


class LoggingConfig(Section):
    """MCAP logging of everything (frames, calibration, detections, tracks, target, commands, odometry, status)."""

    enabled: bool = Field(True, description="write an MCAP log of the run")
    directory: str = Field("logs", description="directory of the logs (created); relative to the working directory")
    prefix: str = Field("rpfd", description="file name prefix: PREFIX-YYYYmmdd-HHMMSS-NNN.mcap")
    images: bool = Field(True, description="log camera frames as JPEG (foxglove.CompressedImage)")
    image_every: int = Field(1, ge=1, description="log one frame in N (the detections of every frame are logged)")
    jpeg_quality: int = Field(80, ge=10, le=100, description="JPEG quality of logged frames")
    compression: Literal["zstd", "lz4", "none"] = Field("zstd", description="MCAP chunk compression")
    chunk_kib: int = Field(1024, ge=16, description="chunk size, KiB: a crash loses at most the last chunk")
    flush_s: float = Field(1.0, gt=0, description="close the current chunk at least this often, s (bounds loss on a crash)")
    rotate_mb: float = Field(1024.0, gt=0, description="start a new file beyond this size, MB")
    rotate_minutes: float = Field(30.0, gt=0, description="start a new file after this long, minutes")
    min_free_mb: float = Field(500.0, ge=0, description="disk-space guard: below this free space, stop logging "
                               "images; below a quarter of it, stop logging entirely (driving continues)")
    keep_files: int = Field(0, ge=0, description="delete the oldest logs beyond this many files (0 = keep all)")


class DaemonConfig(Section):
    """Daemon loop rates, queues, executor, health and failure policy."""

    control_hz: float = Field(30.0, gt=0, le=200, description="control loop rate on the latest estimate, Hz")
    queue_size: int = Field(1, ge=1, le=16, description="bounded queues between stages; the oldest frame is "
                            "dropped when full (latency beats throughput)")
    tick_on_estimate: bool = Field(True, description="also run a control tick as soon as a new estimate is ready "
                                   "(frame-to-command latency = processing time, not up to one control period more)")
    inference_threads: int = Field(1, ge=1, le=8, description="executor threads for model inference")
    diagnostics_hz: float = Field(1.0, gt=0, le=50, description="health/diagnostics publication rate, Hz")
    on_driver_error: Literal["exit", "recover"] = Field(
        "exit", description="a driver failure: exit non-zero (systemd restarts us) or stop and reconnect")
    driver_retries: int = Field(5, ge=0, description="recover mode: reconnection attempts before giving up")
    driver_retry_s: float = Field(1.0, gt=0, description="recover mode: delay between reconnection attempts, s")
    on_source_end: Literal["stop", "wait"] = Field(
        "stop", description="when a finite source (file, log) ends: stop the daemon or keep the wheels stopped and wait")
    duration_s: float | None = Field(None, gt=0, description="stop after this long (clock seconds); null = run until "
                                     "stopped (the sim uses sim.duration_s)")
    watchdog: bool = Field(True, description="send systemd WATCHDOG=1 keep-alives when $WATCHDOG_USEC is set "
                           "(only while the control loop is alive)")
    stop_timeout_s: float = Field(2.0, gt=0, description="clean shutdown budget before the log is closed anyway, s")
    command_socket: str | None = Field(
        None, description="Unix socket for operator commands (rpfd ctl: select, reset, estop, release, status); "
        "null = $RUNTIME_DIRECTORY/rpfd.sock when systemd sets RUNTIME_DIRECTORY, else no command socket")


def _default_people():
    from rpfd.sim.scenario import PersonSpec

    return [
        # The target: a long walk with turns and stops; the robot starts at the origin facing +x.
        PersonSpec(role="target", speed=0.8, stature=1.70, width=0.52, jitter=0.0,
                   waypoints=[(2.0, 0.0), (6.0, 0.0), (8.0, 3.0), (6.0, 6.0), (2.0, 6.5), (0.0, 3.0), (2.0, 0.5),
                              (6.0, 0.0)],
                   dwell=[2.0, 1.0, 0.0, 1.5, 0.0, 0.0, 1.0, 2.0]),
        # A passer-by crossing the target's path ahead of the robot, back and forth.
        PersonSpec(role="other", speed=1.0, stature=1.82, width=0.55, jitter=0.0, start_time=4.0,
                   waypoints=[(7.5, -3.0), (7.5, 4.0), (8.5, 6.5), (4.0, 8.0), (3.5, 2.0), (6.0, -2.0)]),
        # Someone standing, then walking across the room later.
        PersonSpec(role="other", speed=0.9, stature=1.62, width=0.48, jitter=0.0, start_time=20.0,
                   waypoints=[(9.5, 8.0), (3.0, 4.0), (-1.5, 1.0)]),
    ]


class SimConfig(Section):
    """Simulated world (people, robot, duration): a closed loop through the mock driver."""

    duration_s: float = Field(60.0, gt=0, description="length of the simulated run, s")
    realtime: bool = Field(False, description="run at wall-clock speed (true) or as fast as the CPU allows on a "
                           "simulated clock the whole pipeline uses (false)")
    seed: int = Field(0, description="random seed: the same seed and profile give the same run")
    scenario: str | None = Field(None, description="name of a harness preset (rpfd.sim.scenario.PRESETS) whose "
                                 "people and detector noise replace sim.people / sim.noise; null = those keys")
    people: list[Any] = Field(default_factory=_default_people, description="the people (rpfd.sim.scenario."
                              "PersonSpec: role, waypoints in odom, speed, dwell, start_time, stature...); "
                              "people[0] is the target; the robot starts at the origin facing +x")
    noise: Any = Field(default=None, validate_default=True, description="simulated detector noise "
                       "(rpfd.sim.render.RenderNoise keys); null = its defaults")
    camera_fps: float = Field(30.0, gt=0, le=120, description="simulated camera rate, frames/s")
    physics_hz: float = Field(100.0, gt=0, le=1000, description="world integration rate, Hz")
    camera_latency_s: float = Field(0.0, ge=0, le=0.5, description="delay from exposure to delivery of a frame, s")
    feature_dim: int = Field(32, ge=2, le=4096, description="length of the simulated appearance vectors")
    truth_hz: float = Field(10.0, gt=0, le=100, description="rate of the ground truth written to the log, Hz")
    settle_s: float = Field(3.0, ge=0, description="summary: ignore the distance error during the first seconds "
                            "(the robot is still closing in)")
    match_radius_m: float = Field(0.75, gt=0, description="summary: an estimate within this distance of a person "
                                  "is attributed to them (identity switches, lost time)")

    @field_validator("people", mode="before")
    @classmethod
    def _people(cls, v: Any) -> Any:
        from rpfd.sim.scenario import PersonSpec

        out = [p if isinstance(p, PersonSpec) else PersonSpec.model_validate(p) for p in v]
        if not out or out[0].role != "target" or [p.role for p in out].count("target") != 1:
            raise ValueError("people[0] must be the one person with role 'target'")
        return out

    @field_validator("noise", mode="before")
    @classmethod
    def _noise(cls, v: Any) -> Any:
        from rpfd.sim.render import RenderNoise

        if v is None:
            return RenderNoise()
        return v if isinstance(v, RenderNoise) else RenderNoise.model_validate(v)

    @field_validator("scenario")
    @classmethod
    def _scenario(cls, v: str | None) -> str | None:
        if v is not None:
            from rpfd.sim.scenario import PRESETS

            if v not in PRESETS:
                raise ValueError(f"unknown scenario {v!r}; presets: {', '.join(sorted(PRESETS))}")
        return v
