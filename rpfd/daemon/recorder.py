"""What the daemon writes to its MCAP log, one method per pipeline message.

Times: the pipeline clock ``t`` (s) maps to MCAP log time ``(t + offset) * 1e9`` ns;
on the robot ``offset`` turns the monotonic clock into Unix time (Foxglove shows
dates), in the simulated world it is 0, in replay the input's own log times are kept.
With logging disabled every method is a no-op.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from rpfd.geometry import CameraModel
from rpfd.mcaplog import messages as M
from rpfd.io.observations import frame_to_json
from rpfd.mcaplog.codec import estimate_to_json, obstacles_to_json, odometry_to_json, twist_to_json
from rpfd.mcaplog.writer import McapLogger
from rpfd.types import FrameObservations, Obstacle, Odometry, TargetEstimate, Track, Twist


class Recorder:
    """``calibration``: what the source knows beyond the pinhole intrinsics (``FrameSource.calibration``):
    the colour stream's distortion ``{"color": {"model", "coeffs"}}`` and the depth stream's own
    intrinsics, distortion and extrinsics to colour ``{"depth": {width, height, fx, fy, cx, cy, model,
    coeffs, rotation, translation}}``."""

    def __init__(self, logger: McapLogger | None, camera: CameraModel, offset_s: float = 0.0,
                 calibration: dict | None = None) -> None:
        self.logger = logger if logger is not None and logger.enabled else None
        self.camera = camera
        self.offset_s = offset_s
        self.color = (calibration or {}).get("color") or {}
        self.depth = (calibration or {}).get("depth")
        self._calib_logged = False

    def ns(self, t: float) -> int:
        return int(round((t + self.offset_s) * 1e9))

    @property
    def active(self) -> bool:
        return self.logger is not None

    def frame(self, t: float, index: int, image: np.ndarray | None, jpeg: bytes | None = None) -> None:
        if self.logger is None:
            return
        n = self.ns(t)
        if not self._calib_logged:
            self.calibration(t)
        if jpeg is not None:
            self.logger.log_image(n, jpeg, index)
        elif image is not None:
            self.logger.log_image(n, image, index)

    def extras(self, t: float, depth: np.ndarray | None, depth_scale: float | None, imu: list[dict],
               index: int = 0) -> None:
        """RealSense depth (foxglove.RawImage, 16UC1, millimetre-ish units given by depth_scale; one frame
        in ``logging.depth_every``) and IMU samples."""
        if self.logger is None:
            return
        n = self.ns(t)
        every = getattr(getattr(self.logger, "cfg", None), "depth_every", 1)
        if depth is not None and every and index % every == 0:
            self.logger.log("/camera/depth", n, M.raw_depth(n, depth))
            self.logger.log("/camera/depth_scale", n, {"t": t, "metres_per_unit": depth_scale})
        for s in imu:
            self.logger.log("/imu", n, s)

    def calibration(self, t: float) -> None:
        if self.logger is None:
            return
        n = self.ns(t)
        self.logger.log("/camera/calibration", n, M.calibration(n, self.camera, model=self.color.get("model"),
                                                               coeffs=self.color.get("coeffs")))
        if self.depth is not None:
            self.logger.log("/camera/depth/calibration", n, M.calibration(
                n, SimpleNamespace(**{k: self.depth[k] for k in ("width", "height", "fx", "fy", "cx", "cy")}),
                frame_id="camera_depth_optical", model=self.depth.get("model"), coeffs=self.depth.get("coeffs")))
        self._calib_logged = True

    def observations(self, fo: FrameObservations, target_box: np.ndarray | None) -> None:
        if self.logger is None:
            return
        n = self.ns(fo.t)
        self.logger.log("/perception/observations", n, frame_to_json(fo, exact=True))
        self.logger.log("/perception/annotations", n, M.image_annotations(n, fo, target_box))

    def estimate(self, t: float, target: TargetEstimate, tracks: list[Track]) -> None:
        if self.logger is None:
            return
        n = self.ns(t)
        self.logger.log("/tracking/estimate", n, estimate_to_json(t, target, tracks))
        self.logger.log("/tracking/scene", n, M.track_scene(n, tracks, target.track_id if target.found else None))
        if target.found:
            self.logger.log("/target/pose", n, M.target_pose(n, target))

    def obstacles(self, t: float, obstacles: list[Obstacle]) -> None:
        """The depth stop's input of a frame with a depth scan: its clusters that no track owns (base_link)."""
        if self.logger is None:
            return
        self.logger.log("/tracking/obstacles", self.ns(t), obstacles_to_json(t, obstacles))

    def command(self, t: float, twist: Twist, reason: str, latency_s: float | None, **extra: Any) -> None:
        """The command sent, the safety decision's reason, and ``extra`` (the controller's mode)."""
        if self.logger is None:
            return
        self.logger.log("/control/cmd_vel", self.ns(t), twist_to_json(
            t, twist, reason=reason, latency_ms=None if latency_s is None else latency_s * 1e3, **extra))

    def odometry(self, t: float, od: Odometry) -> None:
        if self.logger is None:
            return
        n = self.ns(t)
        self.logger.log("/odom", n, M.odometry(n, od))
        self.logger.log("/odom/json", n, odometry_to_json(od))
        self.logger.log("/tf", n, M.transforms(n, od.pose, self.camera, self.depth))

    def status(self, t: float, status: Any) -> None:
        if self.logger is not None:
            msg = M.to_jsonable(status)
            if isinstance(msg, dict) and hasattr(status, "ok"):
                msg["ok"] = bool(status.ok)  # the one flag that says whether the wheels may be driven
            self.logger.log("/driver/status", self.ns(t), msg)

    def frame_timing(self, t: float, timing: Any) -> None:
        """A frame's latency breakdown (:class:`rpfd.daemon.timing.FrameTiming`), at its first command."""
        if self.logger is not None:
            self.logger.log("/diagnostics/frame_timing", self.ns(t), timing.to_json())

    def diagnostics(self, t: float, diag: dict) -> None:
        if self.logger is not None:
            self.logger.log("/diagnostics", self.ns(t), M.to_jsonable(diag))

    def sim_truth(self, t: float, truth: dict, people: list[tuple[str, float, float, float, bool]]) -> None:
        if self.logger is None:
            return
        n = self.ns(t)
        self.logger.log("/sim/truth", n, M.to_jsonable(truth))
        self.logger.log("/sim/scene", n, M.people_scene(n, people))
