"""RealSense source through pyrealsense2's software_device: the real SDK path, no camera."""

import threading
import time

import numpy as np
import pytest

import pyrealsense2 as rs  # needs Debian libusb-1.0-0: scripts/setup.sh installs it

from rpfd.sources.config import RealSenseConfig
from rpfd.sources.realsense import RealSenseSource

W, H = 320, 240


class SoftwareCamera:
    """A software_device with a BGR8 colour stream and a depth stream; frames pushed by feed()."""

    def __init__(self, depth=True, color_model=None, depth_intrinsics=None):
        self.dev = rs.software_device()
        self.dev.register_info(rs.camera_info.name, "rpfd test camera")
        self.dev.register_info(rs.camera_info.serial_number, "0042")
        self.color = self.dev.add_sensor("Color")
        intr = rs.intrinsics()
        intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = W, H, 300.0, 301.0, 161.5, 119.5
        intr.model, intr.coeffs = color_model or (rs.distortion.none, [0.0] * 5)
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt, vs.intrinsics = (
            rs.stream.color, 0, 1, W, H, 30, 3, rs.format.bgr8, intr)
        self.color_profile = self.color.add_video_stream(vs)
        self.depth_profile = None
        if depth:
            self.depth = self.dev.add_sensor("Depth")
            ds = rs.video_stream()
            ds.type, ds.index, ds.uid, ds.width, ds.height, ds.fps, ds.bpp, ds.fmt, ds.intrinsics = (
                rs.stream.depth, 0, 2, W, H, 30, 2, rs.format.z16, depth_intrinsics or intr)
            self.depth_profile = self.depth.add_video_stream(ds)
            self.depth.add_read_only_option(rs.option.depth_units, 0.001)
        self.n = 0

    def feed(self, value: int):
        img = np.full((H, W, 3), value, np.uint8)
        f = rs.software_video_frame()
        f.pixels, f.stride, f.bpp = img, W * 3, 3
        f.timestamp, f.domain, f.frame_number = self.n * 33.3, rs.timestamp_domain.hardware_clock, self.n
        f.profile = self.color_profile.as_video_stream_profile()
        if self.depth_profile is not None:
            d = rs.software_video_frame()
            dep = np.full((H, W), 1000 + value, np.uint16)
            d.pixels, d.stride, d.bpp = dep, W * 2, 2
            d.timestamp, d.domain, d.frame_number = self.n * 33.3, rs.timestamp_domain.hardware_clock, self.n
            d.profile = self.depth_profile.as_video_stream_profile()
            self.depth.on_video_frame(d)
        self.color.on_video_frame(f)
        self.n += 1


def _cfg(**kw):
    return RealSenseConfig(width=W, height=H, fps=30, **kw)


def test_frames_and_device_intrinsics():
    cam = SoftwareCamera(depth=False)
    src = RealSenseSource(_cfg(), find_device=lambda: cam.dev)
    src.open()
    try:
        assert src.intrinsics == {"width": W, "height": H, "fx": 300.0, "fy": 301.0, "cx": 161.5, "cy": 119.5}
        for k in range(3):
            cam.feed(10 * k)
            f = src.read()
            assert f.image.shape == (H, W, 3) and int(f.image[0, 0, 0]) == 10 * k and f.index == k
            assert f.media_t == pytest.approx(k * 0.0333, abs=1e-6)
    finally:
        src.close()


def test_depth_is_attached_when_enabled():
    cam = SoftwareCamera(depth=True)
    src = RealSenseSource(_cfg(depth=True), find_device=lambda: cam.dev)
    src.open()
    try:
        cam.feed(7)
        time.sleep(0.05)
        cam.feed(8)
        f = src.read()
        f2 = src.read() if f.depth is None else f
        assert f2.depth is not None and f2.depth.dtype == np.uint16 and f2.depth.shape == (H, W)
        assert f2.depth_scale == pytest.approx(0.001)
    finally:
        src.close()


def test_depth_is_promised_as_configured_even_by_a_camera_without_it():
    """provides_depth follows source.realsense.depth, not the device: a depth stream that never starts (here a
    camera with none) must leave the daemon expecting depth, so that its stale-depth stop fires."""
    cam = SoftwareCamera(depth=False)
    src = RealSenseSource(_cfg(depth=True), find_device=lambda: cam.dev)
    src.open()
    try:
        assert src.provides_depth
        for k in range(3):
            cam.feed(k)
            assert src.read().depth is None
    finally:
        src.close()
    assert not RealSenseSource(_cfg(depth=False), find_device=lambda: cam.dev).provides_depth


def test_stall_reconnects_with_backoff_and_resumes():
    cam = SoftwareCamera(depth=False)
    finds = []

    def find():
        finds.append(time.monotonic())
        return cam.dev

    src = RealSenseSource(_cfg(frame_timeout_s=0.3, reconnect_min_s=0.1, reconnect_max_s=0.4), find_device=find)
    src.open()
    cam.feed(1)
    assert src.read() is not None

    def resume():
        time.sleep(1.0)  # unplugged for a second
        for v in range(5):
            cam.feed(100 + v)
            time.sleep(0.05)

    th = threading.Thread(target=resume)
    th.start()
    try:
        f = src.read()  # blocks through the stall and the reconnection
        assert f is not None and int(f.image[0, 0, 0]) >= 100
        assert src.status["timeouts"] >= 1 and src.status["reconnects"] >= 1
        assert len(finds) >= 2  # searched for the device again
    finally:
        th.join()
        src.close()


def test_missing_camera_is_a_clear_error():
    from rpfd.sources.base import SourceError

    src = RealSenseSource(_cfg(serial="nope"), find_device=lambda: None)
    with pytest.raises(SourceError, match="no camera found with serial nope"):
        src.open()


def test_close_unblocks_a_waiting_read():
    cam = SoftwareCamera(depth=False)
    src = RealSenseSource(_cfg(frame_timeout_s=0.2, reconnect_min_s=0.1), find_device=lambda: cam.dev)
    src.open()
    out = {}
    th = threading.Thread(target=lambda: out.setdefault("f", src.read()))
    th.start()
    time.sleep(0.5)
    src.close()
    th.join(3.0)
    assert not th.is_alive() and out["f"] is None
