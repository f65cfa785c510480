"""A log written by rpfd as a frame source: its images (perception re-run) or its detections."""

from __future__ import annotations

import bisect
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from rpfd.io.observations import frame_from_json
from rpfd.mcaplog.messages import calibration_fields
from rpfd.mcaplog.reader import LogFormatError, LogInfo, LogReader
from rpfd.sources.base import Frame, FrameSource, SourceError
from rpfd.types import Pose2D

IMAGE_TOPIC = "/camera/image"
OBS_TOPIC = "/perception/observations"
ODOM_TOPIC = "/odom/json"
CALIB_TOPIC = "/camera/calibration"


class McapSource(FrameSource):
    """Frames of an rpfd MCAP log, in log order.

    ``mode="frames"``: the logged JPEG images (the robot pose of each from the logged
    observations of the same frame, else the nearest logged odometry);
    ``mode="detections"``: the logged ``FrameObservations`` as they were (perception bypassed),
    which reproduces tracking exactly.
    """

    finite = True

    def __init__(self, path: str | Path, mode: str = "frames", realtime: bool = False,
                 allow_truncated: bool = False) -> None:
        super().__init__()
        if mode not in ("frames", "detections"):
            raise SourceError(f"mcap source: mode must be 'frames' or 'detections', got {mode!r}")
        self.path = Path(path)
        self.mode = mode
        self.realtime = realtime
        try:
            self.reader = LogReader(self.path, allow_truncated=allow_truncated)
        except LogFormatError as e:
            raise SourceError(str(e)) from None
        self.info: LogInfo | None = None
        self._it: Iterator[Frame] | None = None
        self._obs_odom: dict[int, Pose2D] = {}
        self._odom_t: list[int] = []
        self._odom: list[Pose2D] = []

    @property
    def provides_depth(self) -> bool:
        # Only the logged images are played back, never the log's /camera/depth: its frames carry no depth.
        return False

    def open(self) -> None:
        try:
            self.info = self.reader.check()
        except LogFormatError as e:
            raise SourceError(str(e)) from None
        # First pass: poses of the robot at each frame, calibration.
        for m in self.reader.messages({OBS_TOPIC, ODOM_TOPIC, CALIB_TOPIC}, LogInfo(path=str(self.path))):
            if m.topic == OBS_TOPIC:
                d = self.reader.decode(m)
                o = d.get("odom")
                if o:
                    self._obs_odom[m.log_time_ns] = Pose2D(float(o["x"]), float(o["y"]), float(o["yaw"]))
            elif m.topic == ODOM_TOPIC:
                d = self.reader.decode(m)
                self._odom_t.append(m.log_time_ns)
                self._odom.append(Pose2D(float(d["x"]), float(d["y"]), float(d["yaw"])))
            elif m.topic == CALIB_TOPIC and self.intrinsics is None:
                self.intrinsics, color = calibration_fields(self.reader.decode(m))
                self.calibration = {"color": color}
        want = IMAGE_TOPIC if self.mode == "frames" else OBS_TOPIC
        self.status = {"path": str(self.path), "mode": self.mode, "messages": self.info.messages,
                       "complete": self.info.complete}
        self._want = want
        self.count = self.info.per_topic.get(want)
        if not self.count:  # nothing to play: say so now, not after the model has loaded
            topics = ", ".join(sorted(self.info.per_topic)) or "none"
            hint = "; was it recorded with logging.images: false?" if want == IMAGE_TOPIC else ""
            raise SourceError(f"{self.path}: no {want} messages in the log (topics: {topics}){hint}")
        self._it = self._frames()

    def _pose_at(self, t_ns: int) -> Pose2D | None:
        p = self._obs_odom.get(t_ns)
        if p is not None or not self._odom_t:
            return p
        i = bisect.bisect_left(self._odom_t, t_ns)
        cands = [j for j in (i - 1, i) if 0 <= j < len(self._odom_t)]
        j = min(cands, key=lambda k: abs(self._odom_t[k] - t_ns))
        return self._odom[j]

    def _frames(self) -> Iterator[Frame]:
        index = 0
        for m in self.reader.messages({self._want}):
            if self.mode == "detections":
                fo = frame_from_json(self.reader.decode(m), where=f"{self.path}: t={m.log_time_ns} ns")
                yield Frame(index=index, media_t=m.log_time_ns / 1e9, observations=fo, odom=fo.odom,
                            name=f"{self.path.name}#{index}")
            else:
                img_msg = self.reader.decode(m)
                jpeg = bytes(img_msg.data)
                img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
                if img is None:
                    raise SourceError(f"{self.path}: t={m.log_time_ns} ns: image does not decode "
                                      f"(format {img_msg.format!r})")
                yield Frame(index=index, media_t=m.log_time_ns / 1e9, image=img, jpeg=jpeg,
                            odom=self._pose_at(m.log_time_ns), name=f"{self.path.name}#{index}")
            index += 1

    def read(self) -> Frame | None:
        if self._it is None:
            raise SourceError(f"{self.path}: read() before open()")
        try:
            return next(self._it)
        except StopIteration:
            return None
        except LogFormatError as e:
            raise SourceError(str(e)) from None
