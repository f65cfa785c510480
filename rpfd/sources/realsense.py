"""Intel RealSense colour camera through pyrealsense2, with optional depth and IMU, reconnecting on unplug.

The sensor-level API is used (``device.query_sensors()``, ``sensor.open(profile)``,
``sensor.start(frame_queue)``): it is the same SDK path for a real camera and for
``rs.software_device`` (how the tests inject frames without hardware).

Intrinsics are read from the device's colour stream profile (``get_intrinsics()``)
and replace the profile's ``camera`` intrinsics when ``use_device_intrinsics`` is set.
When frames stop (unplugged cable, USB reset, firmware hang) for ``frame_timeout_s``,
the sensors are closed and the device is searched for again with exponential
back-off (``reconnect_min_s`` doubling up to ``reconnect_max_s``); no frame comes
out meanwhile, so the daemon's stale-perception rule keeps the wheels stopped.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable

import numpy as np

from rpfd.sources.config import RealSenseConfig
from rpfd.sources.base import Frame, FrameSource, SourceError


def _rs():
    try:
        import pyrealsense2 as rs
    except ImportError as e:  # missing wheel or libusb-1.0-0 (scripts/setup.sh installs both)
        raise SourceError(f"pyrealsense2 is not importable ({e}); run scripts/setup.sh "
                          "(pip extra 'realsense' + Debian libusb-1.0-0)") from None
    return rs


def _pinhole(intr: Any) -> dict[str, float]:
    return {"width": int(intr.width), "height": int(intr.height), "fx": float(intr.fx), "fy": float(intr.fy),
            "cx": float(intr.ppx), "cy": float(intr.ppy)}


def _model_name(model: Any) -> str:
    """rs2_distortion as its SDK name: ``distortion.inverse_brown_conrady`` -> ``inverse_brown_conrady``."""
    return str(model).rsplit(".", 1)[-1]


def _extrinsics(p: Any, to: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, t) with p_to = R p_from + t between two stream profiles, or None if unknown."""
    if p is None:
        return None
    try:
        e = p.get_extrinsics_to(to)
    except RuntimeError:  # not registered (a software device, or an older firmware)
        return None
    return np.array(e.rotation, dtype=float).reshape(3, 3).T, np.array(e.translation, dtype=float)  # column-major


class RealSenseSource(FrameSource):
    """Colour frames (BGR) of a RealSense camera; depth/IMU attached when enabled."""

    finite = False

    def __init__(self, cfg: RealSenseConfig, find_device: Callable[[], Any] | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self._find = find_device or self._find_device
        self._closing = threading.Event()
        self._sensors: list[Any] = []
        self._color_q: Any = None
        self._depth_q: Any = None
        self._imu_q: Any = None
        self._depth_scale: float | None = None
        self.depth_intrinsics: dict | None = None
        self.extrinsics: dict = {}
        self._index = 0
        self._last_frame = time.monotonic()
        self.status = {"state": "closed", "reconnects": 0, "timeouts": 0, "serial": cfg.serial}

    @property
    def provides_depth(self) -> bool:
        # From the configuration, not the device: a depth stream the camera never starts must count as missing.
        return self.cfg.depth

    # -- device discovery --------------------------------------------------
    def _find_device(self) -> Any:
        rs = _rs()
        for dev in rs.context().query_devices():
            serial = dev.get_info(rs.camera_info.serial_number) if dev.supports(rs.camera_info.serial_number) else ""
            if self.cfg.serial is None or serial == self.cfg.serial:
                return dev
        return None

    @staticmethod
    def _pick(sensor: Any, stream: Any, fmt: Any, width: int | None, height: int | None, fps: int | None) -> Any:
        best = None
        for p in sensor.get_stream_profiles():
            if p.stream_type() != stream or (fmt is not None and p.format() != fmt):
                continue
            if fps is not None and p.fps() != fps:
                continue
            if width is not None:
                v = p.as_video_stream_profile()
                if (v.width(), v.height()) != (width, height):
                    continue
            best = p
            break
        return best

    def _start(self) -> None:
        rs = _rs()
        dev = self._find()
        if dev is None:
            raise SourceError("RealSense: no camera found" + (f" with serial {self.cfg.serial}" if self.cfg.serial else ""))
        c = self.cfg
        color_sensor = depth_sensor = motion_sensor = None
        color_p = depth_p = None
        motion_ps: list[Any] = []
        for s in dev.query_sensors():
            if color_p is None:
                p = self._pick(s, rs.stream.color, rs.format.bgr8, c.width, c.height, c.fps)
                if p is not None:
                    color_sensor, color_p = s, p
                    continue
            if c.depth and depth_p is None:
                p = self._pick(s, rs.stream.depth, rs.format.z16, None, None, c.fps)
                if p is not None:
                    depth_sensor, depth_p = s, p
                    continue
            if c.imu and not motion_ps:
                # One profile per motion stream (a sensor lists several rates of each: open one).
                ps = [next((p for p in s.get_stream_profiles() if p.stream_type() == st), None)
                      for st in (rs.stream.accel, rs.stream.gyro)]
                ps = [p for p in ps if p is not None]
                if ps:
                    motion_sensor, motion_ps = s, ps
        if color_p is None:
            raise SourceError(f"RealSense: no colour stream {c.width}x{c.height} @ {c.fps} BGR8 on this camera")
        self._color_q = rs.frame_queue(2, True)  # small: latency beats throughput
        color_sensor.open(color_p)
        color_sensor.start(self._color_q)
        self._sensors = [color_sensor]
        intr = color_p.as_video_stream_profile().get_intrinsics()
        self.intrinsics = _pinhole(intr)
        self.calibration = {"color": {"model": _model_name(intr.model), "coeffs": [float(c) for c in intr.coeffs]}}
        self.status["distortion"] = self.calibration["color"]["model"]
        # Depth intrinsics and the depth / accelerometer axes relative to the colour camera
        # (p_color = R p + t): what `rpfd calibrate` needs to put the ground and gravity in
        # the colour camera's frame, and what the log's depth calibration and /tf carry.
        # None when the device does not report them.
        self.depth_intrinsics = None
        self.extrinsics = {"depth": _extrinsics(depth_p, color_p),
                           "accel": _extrinsics(next((p for p in motion_ps if p.stream_type() == rs.stream.accel),
                                                     None), color_p)}
        if depth_p is not None:
            di = depth_p.as_video_stream_profile().get_intrinsics()
            self.depth_intrinsics = _pinhole(di)
            ext = self.extrinsics["depth"]
            self.calibration["depth"] = {**self.depth_intrinsics, "model": _model_name(di.model),
                                         "coeffs": [float(c) for c in di.coeffs],
                                         "rotation": None if ext is None else ext[0].tolist(),
                                         "translation": None if ext is None else ext[1].tolist()}
        if depth_p is not None and depth_sensor is not None:
            self._depth_q = rs.frame_queue(2, True)
            depth_sensor.open(depth_p)
            depth_sensor.start(self._depth_q)
            self._sensors.append(depth_sensor)
            try:
                self._depth_scale = float(depth_sensor.as_depth_sensor().get_depth_scale())
            except (RuntimeError, AttributeError):
                self._depth_scale = 0.001
        if motion_ps and motion_sensor is not None:
            self._imu_q = rs.frame_queue(64, True)
            motion_sensor.open(motion_ps)
            motion_sensor.start(self._imu_q)
            self._sensors.append(motion_sensor)
        self.status["state"] = "streaming"
        self._last_frame = time.monotonic()

    def _stop_sensors(self) -> None:
        for s in self._sensors:
            for fn in (s.stop, s.close):
                try:
                    fn()
                except RuntimeError:  # already stopped / device gone
                    pass
        self._sensors = []
        self._color_q = self._depth_q = self._imu_q = None

    # -- FrameSource ---------------------------------------------------------
    def open(self) -> None:
        self._closing.clear()
        self._start()

    def _reconnect(self) -> bool:
        """Back-off loop; True once streaming again, False if closing."""
        self._stop_sensors()
        self.status["state"] = "reconnecting"
        delay = self.cfg.reconnect_min_s
        while not self._closing.is_set():
            if self._closing.wait(delay):
                return False
            try:
                self._start()
                self.status["reconnects"] += 1
                return True
            except (SourceError, RuntimeError) as e:
                self.status["last_error"] = str(e)
                delay = min(delay * 2.0, self.cfg.reconnect_max_s)
        return False

    def read(self) -> Frame | None:
        rs = _rs()
        while not self._closing.is_set():
            q = self._color_q
            if q is None:
                if not self._reconnect():
                    return None
                continue
            try:
                ok, f = q.try_wait_for_frame(100)
            except RuntimeError:
                ok, f = False, None
            if not ok:
                if time.monotonic() - self._last_frame > self.cfg.frame_timeout_s:
                    self.status["timeouts"] += 1
                    if not self._reconnect():
                        return None
                continue
            self._last_frame = time.monotonic()
            img = np.array(f.get_data(), dtype=np.uint8, copy=True)  # copy: the SDK recycles its buffer
            frame = Frame(index=self._index, media_t=float(f.get_timestamp()) / 1e3, image=img)
            self._index += 1
            if self._depth_q is not None:
                ok, d = self._depth_q.try_wait_for_frame(0)
                if ok:
                    frame.depth = np.array(d.get_data(), dtype=np.uint16, copy=True)
                    frame.depth_scale = self._depth_scale
            if self._imu_q is not None:
                while True:
                    ok, m = self._imu_q.try_wait_for_frame(0)
                    if not ok:
                        break
                    v = m.as_motion_frame().get_motion_data()
                    kind = "accel" if m.get_profile().stream_type() == rs.stream.accel else "gyro"
                    frame.imu.append({"t": float(m.get_timestamp()) / 1e3, "kind": kind,
                                      "x": float(v.x), "y": float(v.y), "z": float(v.z)})
            return frame
        return None

    def close(self) -> None:
        self._closing.set()
        self._stop_sensors()
        self.status["state"] = "closed"
