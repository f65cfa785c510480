"""RealSense source through pyrealsense2's software_device: the real SDK path, no camera."""

import contextlib
import logging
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

    def push_color(self, ts_ms: float, value: int, domain=rs.timestamp_domain.hardware_clock):
        """One colour frame stamped ts_ms (device time) in ``domain``, all pixels ``value``."""
        f = rs.software_video_frame()
        f.pixels, f.stride, f.bpp = np.full((H, W, 3), value, np.uint8), W * 3, 3
        f.timestamp, f.domain, f.frame_number = ts_ms, domain, self.n
        f.profile = self.color_profile.as_video_stream_profile()
        self.color.on_video_frame(f)
        self.n += 1

    def push_depth(self, ts_ms: float, value: int, domain=rs.timestamp_domain.hardware_clock):
        """One depth frame stamped ts_ms, all pixels ``value`` (which depth a colour frame got is read back)."""
        d = rs.software_video_frame()
        d.pixels, d.stride, d.bpp = np.full((H, W), value, np.uint16), W * 2, 2
        d.timestamp, d.domain, d.frame_number = ts_ms, domain, self.n
        d.profile = self.depth_profile.as_video_stream_profile()
        self.depth.on_video_frame(d)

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
    with _paired() as (cam, src):
        cam.feed(7)
        time.sleep(0.05)
        cam.feed(8)
        f = src.read()
        f2 = src.read() if f.depth is None else f
        assert f2.depth is not None and f2.depth.dtype == np.uint16 and f2.depth.shape == (H, W)
        assert f2.depth_scale == pytest.approx(0.001)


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


# -- colour/depth pairing by device timestamp ---------------------------------------------------------
P = 1000.0 / 30  # frame period at 30 fps, ms; the default tolerance is half of it


def _depth_value(f):
    return None if f.depth is None else int(f.depth[0, 0])


@contextlib.contextmanager
def _paired(**cfg):
    """A software camera with depth and a RealSense source open on it, ``cfg`` its settings; closed after."""
    cam = SoftwareCamera(depth=True)
    with RealSenseSource(_cfg(depth=True, **cfg), find_device=lambda: cam.dev) as src:
        yield cam, src


def _run(cam, src, events):
    """Push ("d", ts, value) / ("c", ts) events in order; read a frame after each colour one. The depth
    value each colour frame got (None: no depth)."""
    got = []
    for ev in events:
        if ev[0] == "d":
            cam.push_depth(ev[1], ev[2])
        else:
            cam.push_color(ev[1], 0)
            f = src.read()
            assert f.media_t == pytest.approx(ev[1] / 1e3)
            got.append(_depth_value(f))
    return got


def test_depth_is_paired_by_timestamp_not_by_queue_order():
    """Out of step (colour 12 ms after depth), a dropped depth frame, depth running ahead: each colour frame
    gets the depth frame nearest to it in device time if within half a period, else none."""
    with _paired() as (cam, src):
        got = _run(cam, src, [
            ("d", 0.0, 100), ("d", P, 101), ("c", 12.0),          # nearest 0 (12 ms); 33.3 is 21 ms off
            ("d", 2 * P, 102), ("c", P + 12.0),                    # 101, not 102 (the newest queued)
            # depth 3P is dropped: colour at 3P has 2P and 4P a whole period away -> none
            ("d", 4 * P, 104), ("c", 3 * P),
            ("d", 5 * P, 105), ("d", 6 * P, 106), ("c", 4 * P + 16.0),   # 104 (16 ms), not a newer one
            ("c", 6 * P - 3.0),                                    # 106, buffered in the previous read
        ])
        assert got == [100, 101, None, 104, 106]
        assert src.status["depth_unmatched"] == 1


def test_depth_from_long_before_or_after_is_not_attached():
    with _paired(depth_wait_s=0.05) as (cam, src):
        got = _run(cam, src, [
            ("d", 0.0, 100), ("c", 0.0),        # paired
            ("d", 1.0 * P, 101),                # the last depth before depth stalls
            ("c", 30 * P),                      # a second later: that depth is stale -> none
            ("c", 31 * P),
            ("d", 500 * P, 150), ("c", 32 * P),  # a depth frame from far ahead (another clock) -> none
            ("d", 33 * P + 2.0, 133), ("c", 33 * P),  # depth of the instant again -> paired
        ])
        assert got == [100, None, None, None, 133]


def test_a_tighter_tolerance_leaves_frames_out_of_step_without_depth():
    with _paired(depth_tolerance_s=0.005) as (cam, src):
        got = _run(cam, src, [("d", 0.0, 100), ("d", P, 101), ("c", 12.0),   # 12 ms > 5 ms
                              ("d", 2 * P, 102), ("c", 2 * P + 4.0)])         # 4 ms: paired
        assert got == [None, 102]


def test_colour_frame_waits_briefly_for_its_depth_frame():
    """Depth arriving just after its colour frame is still paired; a depth stream that has stopped costs each
    colour frame at most depth_wait_s (one frame period by default)."""
    with _paired() as (cam, src):
        cam.push_depth(0.0, 100)
        cam.push_color(P, 0)  # depth 0 is a period away: a depth frame near P may be on its way
        th = threading.Timer(0.01, lambda: cam.push_depth(P + 3.0, 101))
        th.start()
        f = src.read()
        th.join()
        assert _depth_value(f) == 101
        t0 = time.monotonic()
        cam.push_color(2 * P, 0)  # no depth comes
        f = src.read()
        assert f.depth is None and time.monotonic() - t0 < 0.2


def test_depth_stamped_in_another_time_domain_is_not_compared(caplog):
    with _paired(depth_wait_s=0.0) as (cam, src):
        with caplog.at_level(logging.WARNING, logger="rpfd.sources.realsense"):
            cam.push_depth(0.0, 100, domain=rs.timestamp_domain.system_time)
            time.sleep(0.02)
            cam.push_color(0.0, 0)  # hardware_clock: the same number, not the same clock
            assert src.read().depth is None
        assert "hardware_clock" in caplog.text and "system_time" in caplog.text


def test_depth_from_before_a_reconnection_is_not_paired_after_it():
    cam = SoftwareCamera(depth=True)
    src = RealSenseSource(_cfg(depth=True, frame_timeout_s=0.3, reconnect_min_s=0.1, depth_wait_s=0.05),
                          find_device=lambda: cam.dev)
    src.open()
    try:
        assert _run(cam, src, [("d", 0.0, 100), ("d", P, 101), ("c", 0.0)]) == [100]
        # Depth P stays buffered; colour stops, the source reconnects, and the camera's clock restarts.
        th = threading.Timer(1.0, lambda: cam.push_color(P, 0))
        th.start()
        f = src.read()
        th.join()
        assert src.status["reconnects"] >= 1 and f.depth is None
    finally:
        src.close()


def test_depth_configured_on_a_camera_without_it_is_a_warning(caplog):
    cam = SoftwareCamera(depth=False)
    src = RealSenseSource(_cfg(depth=True), find_device=lambda: cam.dev)
    with caplog.at_level(logging.WARNING, logger="rpfd.sources.realsense"):
        src.open()
    src.close()
    msgs = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(msgs) == 1 and "0042" in msgs[0] and "no depth sensor" in msgs[0]
    assert src.status["serial"] == "0042"
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="rpfd.sources.realsense"):  # depth not asked for: silent
        other = RealSenseSource(_cfg(depth=False), find_device=lambda: cam.dev)
        other.open()
        other.close()
    assert not caplog.records
