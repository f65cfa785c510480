"""The perception stage as one object: image in, :class:`rpfd.types.FrameObservations` out.

    with Perception(profile.perception) as p:
        obs = p.process(image_bgr, t)       # detector + appearance vectors

Used by ``rpfd detect`` and by the daemon (source -> perception -> tracking).
"""

from __future__ import annotations

import time

import numpy as np

from rpfd.perception.appearance import AppearanceExtractor, create_appearance
from rpfd.perception.base import Detector, create_detector
from rpfd.perception.config import PerceptionConfig
from rpfd.types import FrameObservations


class Perception:
    def __init__(self, cfg: PerceptionConfig | None = None, *, detector: Detector | None = None,
                 appearance: AppearanceExtractor | None | bool = True):
        """``appearance=True`` builds the profile's extractor; pass an instance, or None/False for none."""
        self.cfg = cfg or PerceptionConfig()
        self.detector = detector or create_detector(self.cfg)
        if appearance is True:
            self.appearance = create_appearance(self.cfg)
        else:
            self.appearance = appearance or None
        #: the last frame's parts, s: ``detect`` (the detector's whole call), ``infer`` (its network
        #: inference alone, when the detector tells: ``last_infer_s``), ``appearance``
        self.last_parts: dict[str, float] = {}

    def process(self, image_bgr: np.ndarray, t: float) -> FrameObservations:
        t0 = time.monotonic()
        dets = self.detector.detect(image_bgr)
        t1 = time.monotonic()
        if self.appearance is not None and dets:
            self.appearance.annotate(image_bgr, dets)
        parts = {"detect": t1 - t0, "appearance": time.monotonic() - t1}
        infer = getattr(self.detector, "last_infer_s", None)
        if infer is not None:
            parts["infer"] = infer
        self.last_parts = parts
        h, w = image_bgr.shape[:2]
        return FrameObservations(t=float(t), detections=dets, image_size=(int(w), int(h)))

    def warmup(self, width: int, height: int) -> None:
        """One blank frame through the detector (and nothing else): compiles and allocates before the first real one."""
        self.detector.warmup(width, height)

    def close(self) -> None:
        self.detector.close()

    def __enter__(self) -> "Perception":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
