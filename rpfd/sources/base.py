"""The frame-source interface: where images (or, for the simulated world and logs, detections) come from.

A source's ``read()`` blocks until the next frame and returns it, or ``None`` when a
finite source has ended; the daemon calls it from an I/O thread so that a slow
camera never stalls the control loop. ``Frame.t`` is left to the daemon, which stamps
each frame with the pipeline clock on arrival; ``Frame.media_t`` keeps the source's
own timestamp (device clock, file position).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rpfd.errors import RpfdError
from rpfd.types import FrameObservations, Pose2D


class SourceError(RpfdError):
    """A frame source cannot be opened or failed for good (the message names the device/file)."""


@dataclass
class Frame:
    """One captured frame. ``image`` is BGR uint8 (H, W, 3); ``observations`` replaces it for sources
    that bypass perception (the simulated world, a log replayed from its detections)."""

    index: int
    media_t: float  # source timestamp, s (device clock, file position, log time)
    image: np.ndarray | None = None
    observations: FrameObservations | None = None
    t: float = 0.0  # pipeline clock at capture, set by the daemon
    depth: np.ndarray | None = None  # uint16 depth image (RealSense, optional)
    depth_scale: float | None = None  # metres per depth unit
    imu: list[dict[str, Any]] = field(default_factory=list)  # IMU samples since the previous frame
    jpeg: bytes | None = None  # the compressed form when the source has it (logs): logged as is
    odom: Pose2D | None = None  # robot pose at capture when the source knows it (sim, logs); else the driver's
    name: str = ""  # file name / frame label (files, logs), for messages and overlays
    read_s: float | None = None  # how long the source's read (and decode) of it took, set by the daemon, s


class FrameSource(abc.ABC):
    """A camera, file or log. Not thread-safe: one reader thread."""

    #: True when the source ends by itself (files, logs); False for cameras.
    finite: bool = True
    #: recorded media are paced by their own timestamps when ``realtime`` is set.
    realtime: bool = False

    def __init__(self) -> None:
        # Intrinsics when the source knows them (device, log): width, height, fx, fy, cx, cy.
        self.intrinsics: dict[str, float] | None = None
        # Beyond the pinhole (rpfd.daemon.recorder.Recorder logs it): {"color": {"model", "coeffs"},
        # "depth": {intrinsics, model, coeffs, rotation, translation}} when the source knows them.
        self.calibration: dict[str, Any] = {}
        self.status: dict[str, Any] = {}
        #: Number of frames once open, when the source knows it cheaply (files, logs; for progress bars).
        self.count: int | None = None

    @abc.abstractmethod
    def open(self) -> None:
        """Open the device/file; raise :class:`SourceError` if it cannot be."""

    @abc.abstractmethod
    def read(self) -> Frame | None:
        """The next frame (blocking); None at the end of a finite source."""

    def close(self) -> None:  # noqa: B027 - optional
        """Release the device/file. Idempotent."""

    @property
    def provides_depth(self) -> bool:
        """The source is set up to deliver a depth image with its frames (``Frame.depth``). The daemon then
        expects depth from the first frame on: a depth stream that never starts is a stop, not a blind
        depth stop (``safety.depth_timeout_s``). False unless a source says so."""
        return False

    def __enter__(self) -> "FrameSource":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
