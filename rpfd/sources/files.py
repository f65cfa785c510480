"""OpenCV sources: a video file, a webcam, a folder of images (or one image)."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from rpfd.sources.base import Frame, FrameSource, SourceError

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm"}
VIDEO_SUFFIXES = {".avi", ".mp4", ".mkv", ".mov", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".mjpeg"}


def read_image(path: str | Path) -> np.ndarray:
    """A BGR uint8 image; SourceError naming the file when it is missing or does not decode."""
    p = Path(path)
    buf = np.fromfile(str(p), dtype=np.uint8) if p.is_file() else None
    if buf is None:
        raise SourceError(f"{p}: image file not found")
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if img is None:
        raise SourceError(f"{p}: cannot decode image (unreadable, truncated or not an image)")
    return img


class DepthFolder:
    """Recorded depth beside recorded frames (``source.depth_path``, ``rpfd detect --depth``): a folder of
    16-bit single-channel PNGs (or ``.npy`` arrays) aligned to the colour frames, named like each image
    frame (``000012.jpg`` -> ``000012.png``), or for a video by frame index (``000012.png``): the
    real-pixel harness's ``depth/`` folder. Units times ``scale`` = metres (RealSense z16: 0.001)."""

    def __init__(self, folder: str | Path, scale: float = 0.001) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SourceError(f"{self.folder}: depth folder not found")
        if not (scale > 0 and np.isfinite(scale)):
            raise SourceError(f"{self.folder}: depth scale must be a positive number of metres per unit, got {scale}")
        self.scale = float(scale)

    def attach(self, frame: Frame, by_name: bool, index: int | None = None) -> Frame:
        """Frame with its depth image (``frame.depth``, ``frame.depth_scale``); SourceError naming a missing one.
        ``index``: the frame's index in the file (a looping video starts again at 0)."""
        stem = Path(frame.name).stem if by_name and frame.name else f"{frame.index if index is None else index:06d}"
        for suffix in (".png", ".npy"):
            p = self.folder / (stem + suffix)
            if p.is_file():
                break
        else:
            raise SourceError(f"{self.folder}: no depth image {stem}.png (or .npy) for frame {frame.name or frame.index}")
        d = np.load(p) if p.suffix == ".npy" else cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if d is None or d.ndim != 2:
            raise SourceError(f"{p}: not a single-channel depth image")
        frame.depth, frame.depth_scale = d, self.scale
        return frame


class _Capture(FrameSource):
    """An OpenCV ``VideoCapture`` (file or device) read frame by frame."""

    def __init__(self) -> None:
        super().__init__()
        self._cap: cv2.VideoCapture | None = None
        self._index = 0

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class VideoSource(_Capture):
    """Frames of a video file (anything OpenCV's FFmpeg backend reads), timestamps from the file."""

    finite = True

    def __init__(self, path: str | Path, fps: float = 30.0, loop: bool = False, realtime: bool = True,
                 depth: DepthFolder | None = None) -> None:
        super().__init__()
        self.path = Path(path)
        self.default_fps = fps
        self.loop = loop
        self.realtime = realtime
        self.depth = depth

    @property
    def provides_depth(self) -> bool:
        return self.depth is not None  # every frame gets its depth image (or read() fails naming it)

    def open(self) -> None:
        if not self.path.is_file():
            raise SourceError(f"{self.path}: video file not found")
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise SourceError(f"{self.path}: cannot open video (unreadable, truncated or unsupported codec)")
        self._cap = cap
        fps = cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if fps and fps > 0 and np.isfinite(fps) else self.default_fps
        self.status = {"path": str(self.path), "fps": self.fps,
                       "frames": int(cap.get(cv2.CAP_PROP_FRAME_COUNT))}
        self.count = self.status["frames"] or None

    def read(self) -> Frame | None:
        if self._cap is None:
            raise SourceError(f"{self.path}: read() before open()")
        ok, img = self._cap.read()
        if not ok:
            if self._index == 0:  # it opened, yet not one frame decodes: a broken file, not an empty one
                raise SourceError(f"{self.path}: video has no decodable frame")
            if not self.loop:
                return None
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, img = self._cap.read()
            if not ok:
                return None
        # Frame count / rate: monotonic across loops, the same on every OpenCV backend.
        f = Frame(index=self._index, media_t=self._index / self.fps, image=img, name=f"{self.path.name}#{self._index}")
        if self.depth is not None:
            self.depth.attach(f, by_name=False, index=self._index % self.count if self.count else self._index)
        self._index += 1
        return f


class WebcamSource(_Capture):
    """A V4L2/UVC camera through OpenCV (``/dev/videoN``); timestamps are arrival times."""

    finite = False

    def __init__(self, device: int = 0, width: int | None = None, height: int | None = None, fps: float = 30.0) -> None:
        super().__init__()
        self.device, self.width, self.height, self.fps = device, width, height, fps

    def open(self) -> None:
        cap = cv2.VideoCapture(self.device)
        if not cap.isOpened():
            raise SourceError(f"webcam /dev/video{self.device}: cannot open (is it plugged in, and may we read it?)")
        if self.width and self.height:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        cap.set(cv2.CAP_PROP_FPS, self.fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # latency beats throughput: no stale frames in the driver
        self._cap = cap
        self.status = {"device": self.device}

    def read(self) -> Frame | None:
        if self._cap is None:
            raise SourceError(f"webcam /dev/video{self.device}: read() before open()")
        ok, img = self._cap.read()
        if not ok:
            raise SourceError(f"webcam /dev/video{self.device}: no frame (unplugged?)")
        f = Frame(index=self._index, media_t=time.monotonic(), image=img)
        self._index += 1
        return f


class ImageFolderSource(FrameSource):
    """Every image of a folder, sorted by name, at a given frame rate (or a single image file)."""

    finite = True

    def __init__(self, path: str | Path, fps: float = 10.0, loop: bool = False, realtime: bool = True,
                 depth: DepthFolder | None = None) -> None:
        super().__init__()
        self.path = Path(path)
        self.fps, self.loop, self.realtime = fps, loop, realtime
        self.depth = depth
        self._files: list[Path] = []
        self._index = 0

    @property
    def provides_depth(self) -> bool:
        return self.depth is not None  # every frame gets its depth image (or read() fails naming it)

    def open(self) -> None:
        if self.path.is_file() and self.path.suffix.lower() in IMAGE_SUFFIXES:
            self._files = [self.path]
        elif self.path.is_dir():
            self._files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
        else:
            raise SourceError(f"{self.path}: image folder not found")
        if not self._files:
            raise SourceError(f"{self.path}: no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
        self.status = {"path": str(self.path), "images": len(self._files)}
        self.count = len(self._files)

    def read(self) -> Frame | None:
        n = len(self._files)
        if self._index >= n and not self.loop:
            return None
        p = self._files[self._index % n]
        f = Frame(index=self._index, media_t=self._index / self.fps, image=read_image(p), name=p.name)
        if self.depth is not None:
            self.depth.attach(f, by_name=True)
        self._index += 1
        return f
