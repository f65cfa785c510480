"""Frame sources: RealSense, video file, webcam, image folder, MCAP log (and the simulated world,
:mod:`rpfd.sim.world`, which produces detections directly).

``make_source(cfg)`` builds the source named by ``source.kind`` (not opened).
"""

from __future__ import annotations

from rpfd.sources.base import Frame, FrameSource, SourceError

__all__ = ["Frame", "FrameSource", "SourceError", "make_source"]


def make_source(cfg) -> FrameSource:
    """The source of a ``source`` profile section (``SourceConfig``); ``kind: sim`` is not a frame source."""
    kind = cfg.kind
    if kind == "realsense":
        from rpfd.sources.realsense import RealSenseSource

        return RealSenseSource(cfg.realsense)
    if kind == "video":
        from rpfd.sources.files import VideoSource

        return VideoSource(cfg.path, fps=cfg.fps, loop=cfg.loop, realtime=cfg.realtime)
    if kind == "webcam":
        from rpfd.sources.files import WebcamSource

        return WebcamSource(cfg.device, fps=cfg.fps)
    if kind == "images":
        from rpfd.sources.files import ImageFolderSource

        return ImageFolderSource(cfg.path, fps=cfg.fps, loop=cfg.loop, realtime=cfg.realtime)
    if kind == "mcap":
        from rpfd.sources.mcap_source import McapSource

        return McapSource(cfg.path, mode=cfg.mcap_from, realtime=cfg.realtime)
    raise SourceError(f"source.kind: {kind!r} is not a frame source (the sim world is built by the daemon)")
