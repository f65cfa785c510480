"""Profile section ``source``: where frames come from (RealSense, video, webcam, images, MCAP log, sim).

Every field's description is the documentation of that key (``rpfd profile --doc``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from rpfd.config import Section


class RealSenseConfig(Section):
    """Intel RealSense colour camera (pyrealsense2)."""

    serial: str | None = Field(None, description="device serial number; null = the first camera found")
    width: int = Field(1280, gt=0, description="colour stream width, px")
    height: int = Field(720, gt=0, description="colour stream height, px")
    fps: int = Field(30, gt=0, le=90, description="colour stream rate, frames/s")
    depth: bool = Field(False, description="also stream depth (each colour frame gets the depth frame of its "
                        "instant, see depth_tolerance_s; logged; the close-range path perception.legs uses it)")
    depth_tolerance_s: float | None = Field(
        None, gt=0, description="a colour frame gets the depth frame nearest to it in device time (same timestamp "
        "domain) if at most this far apart, else none (a frame without depth: the tracker holds the last scan's "
        "obstacles, safety.depth_timeout_s stops the wheels if it lasts); null = half a frame period, 1/(2 fps)")
    depth_wait_s: float | None = Field(
        None, ge=0, description="how long a colour frame may wait for the depth frame of its instant when that "
        "has not arrived yet (depth lagging colour, a dropped depth frame): the frame is handed on, and stamped "
        "with the pipeline clock and odometry, up to that much later; 0 = never wait; null = one frame period, 1/fps")
    imu: bool = Field(False, description="also stream the IMU (accel + gyro; logged)")
    use_device_intrinsics: bool = Field(
        True, description="replace camera.fx/fy/cx/cy/width/height by the intrinsics read from the device")
    frame_timeout_s: float = Field(1.0, gt=0, description="no frame for this long = camera stalled; reconnect")
    reconnect_min_s: float = Field(0.5, gt=0, description="first reconnection delay after an unplug, s")
    reconnect_max_s: float = Field(8.0, gt=0, description="reconnection back-off cap, s (doubles each failure)")


class SourceConfig(Section):
    """Frame source: RealSense, video, webcam, image folder, MCAP log or the simulated world."""

    kind: Literal["sim", "pixels", "realsense", "video", "webcam", "images", "mcap"] = Field(
        "sim", description="where frames come from: sim (perception bypassed), pixels (the simulated world "
        "rendered as real-pixel images, perception runs), realsense, video file, "
        "webcam (OpenCV), images (a folder, sorted by name) or mcap (a log written by rpfd)")
    path: str | None = Field(None, description="file/folder for video, images and mcap sources")
    device: int = Field(0, ge=0, description="webcam: OpenCV device index (/dev/videoN)")
    fps: float = Field(30.0, gt=0, description="images: frame rate to assume; video/webcam: used when the file "
                       "or device does not say")
    realtime: bool = Field(True, description="video/images/mcap: pace frames at their recorded rate "
                           "(false = as fast as the pipeline takes them, no frame dropped)")
    loop: bool = Field(False, description="video/images: start again at the end instead of stopping")
    depth_path: str | None = Field(
        None, description="video/images: a folder of recorded depth images aligned to the frames (16-bit PNG or "
        ".npy, named like each image, or by frame index 000012.png for a video: the real-pixel harness's depth/)")
    depth_scale: float = Field(0.001, gt=0, description="video/images depth_path: metres per depth unit")
    mcap_from: Literal["frames", "detections"] = Field(
        "frames", description="mcap source: re-run perception on the logged images, or use the logged detections")
    realsense: RealSenseConfig = Field(default_factory=RealSenseConfig, description="RealSense settings")

    @property
    def simulated(self) -> bool:
        """The simulated world is the source (``sim``: detections, ``pixels``: rendered images)."""
        return self.kind in ("sim", "pixels")

    @model_validator(mode="after")
    def _path_needed(self) -> "SourceConfig":
        if self.kind in ("video", "images", "mcap") and not self.path:
            raise ValueError(f"source.path is required when source.kind is {self.kind!r}")
        return self
