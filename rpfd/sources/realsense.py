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

Depth comes from its own sensor and queue; each colour frame is paired with the depth
frame nearest to it in device time, if within ``depth_tolerance_s`` (half a frame period
by default), else it carries no depth (see ``RealSenseSource._pair_depth``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Any, Callable

import numpy as np

from rpfd.sources.config import RealSenseConfig
from rpfd.sources.base import Frame, FrameSource, SourceError

log = logging.getLogger(__name__)

# Depth frames kept for pairing: colour frames are read at most a couple of frames behind the newest
# (their queue holds 2), and the buffer is pruned as colour time advances; this only bounds a stuck clock.
_DEPTH_BUFFER = 8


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
    """An SDK enum value as its name: ``distortion.inverse_brown_conrady`` -> ``inverse_brown_conrady``,
    ``timestamp_domain.global_time`` -> ``global_time``."""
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
        # Depth frames not yet too old to pair: (timestamp ms, timestamp domain, frame), oldest first.
        self._depth_buf: deque[tuple[float, Any, Any]] = deque(maxlen=_DEPTH_BUFFER)
        fps = float(cfg.fps)
        self._depth_tol_ms = 1e3 * (cfg.depth_tolerance_s if cfg.depth_tolerance_s is not None else 0.5 / fps)
        self._depth_wait_s = cfg.depth_wait_s if cfg.depth_wait_s is not None else 1.0 / fps
        self._domain_warned: set[tuple[str, str]] = set()
        self.depth_intrinsics: dict | None = None
        self.extrinsics: dict = {}
        self._index = 0
        self._last_frame = time.monotonic()
        self.status = {"state": "closed", "reconnects": 0, "timeouts": 0, "serial": cfg.serial,
                       "depth_unmatched": 0}  # colour frames handed on without depth (none near enough in time)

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
        # Here, on the reader's thread (open, reconnection), not in _stop_sensors (close() may come from
        # another): depth from before a reconnection never pairs with a frame after it.
        self._depth_buf.clear()
        dev = self._find()
        if dev is None:
            raise SourceError("RealSense: no camera found" + (f" with serial {self.cfg.serial}" if self.cfg.serial else ""))
        c = self.cfg
        serial = (dev.get_info(rs.camera_info.serial_number) if dev.supports(rs.camera_info.serial_number)
                  else c.serial or "?")
        color_sensor = depth_sensor = motion_sensor = None
        color_p = depth_p = None
        motion_ps: list[Any] = []
        any_depth = False  # some sensor offers a depth stream at all (for the warning below)
        for s in dev.query_sensors():
            any_depth = any_depth or any(p.stream_type() == rs.stream.depth for p in s.get_stream_profiles())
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
        if c.depth and depth_p is None:
            # Not an error: colour alone still drives perception, and the safety monitor stops the wheels
            # (no depth image since start, safety.depth_timeout_s); the operator must learn why.
            what = (f"no depth stream Z16 @ {c.fps} fps on a sensor other than the colour one" if any_depth
                    else "no depth sensor")
            log.warning("RealSense %s: source.realsense.depth is set but the camera has %s; its frames come "
                        "without depth (with the close-range path on, the stale-depth stop, "
                        "safety.depth_timeout_s, keeps the wheels stopped)", serial, what)
        self.status["serial"] = serial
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
            # Global time (device clock mapped to the host's) on both sensors, where the device has it (D400:
            # on by default): colour and depth timestamps then share a domain and can be compared.
            for sen in (color_sensor, depth_sensor):
                try:
                    if sen.supports(rs.option.global_time_enabled):
                        sen.set_option(rs.option.global_time_enabled, 1.0)
                except RuntimeError:
                    pass
            self._depth_q = rs.frame_queue(4, True)  # drained into _depth_buf on every colour frame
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
            dq = self._depth_q  # local: close() on another thread drops the attribute
            if dq is not None:
                d = self._pair_depth(f, dq)
                if d is not None:
                    frame.depth = np.array(d.get_data(), dtype=np.uint16, copy=True)
                    frame.depth_scale = self._depth_scale
                else:
                    self.status["depth_unmatched"] += 1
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

    # -- colour/depth pairing ------------------------------------------------
    # Why not rs.syncer: its match window is fixed (half the slower stream's period), across timestamp
    # domains it silently falls back to host arrival time, and with depth stalled it holds colour frames
    # back up to ~8 frame periods before releasing them alone (the daemon stamps a frame's time and
    # odometry on arrival, so that hold-up would misplace it). Frame numbers do not help either: colour and
    # depth count independently. So the pairing is done here, on the SDK's own frame timestamps
    # (get_timestamp(), ms) and their domain (get_frame_timestamp_domain()): a tolerance of our choosing, a
    # bounded wait, and frames of different domains never compared.
    def _take_depth(self, d: Any) -> None:
        self._depth_buf.append((float(d.get_timestamp()), d.get_frame_timestamp_domain(), d))

    def _drain_depth(self, q: Any) -> None:
        while True:
            try:
                ok, d = q.try_wait_for_frame(0)
            except RuntimeError:  # device gone: the colour path notices and reconnects
                return
            if not ok:
                return
            self._take_depth(d)

    def _pair_depth(self, color: Any, q: Any) -> Any | None:
        """The depth frame nearest in device time to ``color`` (same timestamp domain, at most the tolerance
        apart), or None. Waits up to ``_depth_wait_s`` while a nearer depth frame may still be on its way."""
        tc = float(color.get_timestamp())
        dom = color.get_frame_timestamp_domain()
        deadline = time.monotonic() + self._depth_wait_s
        self._drain_depth(q)
        # Depth timestamps increase: once one at or past tc is here, none to come can be nearer.
        while not any(t >= tc and dd == dom for t, dd, _ in self._depth_buf):
            left = deadline - time.monotonic()
            if left <= 0 or self._closing.is_set():
                break
            try:
                ok, d = q.try_wait_for_frame(max(1, int(left * 1e3)))
            except RuntimeError:
                break
            if ok:
                self._take_depth(d)
                self._drain_depth(q)
        best, best_dt = None, self._depth_tol_ms
        for t, dd, d in self._depth_buf:
            if dd != dom:
                self._warn_domain(dom, dd)
                continue
            if abs(t - tc) <= best_dt:
                best, best_dt = d, abs(t - tc)
        # Colour time advances too: depth older than tc - tolerance (or of another domain) is of no later use.
        keep = [e for e in self._depth_buf if e[1] == dom and e[0] >= tc - self._depth_tol_ms]
        self._depth_buf.clear()
        self._depth_buf.extend(keep)
        return best

    def _warn_domain(self, color_dom: Any, depth_dom: Any) -> None:
        key = (str(color_dom), str(depth_dom))
        if key not in self._domain_warned:
            self._domain_warned.add(key)
            log.warning("RealSense %s: colour frames are stamped in %s, depth frames in %s: not comparable, "
                        "those depth frames are not used", self.status.get("serial"), _model_name(color_dom),
                        _model_name(depth_dom))

    def close(self) -> None:
        self._closing.set()
        self._stop_sensors()
        self.status["state"] = "closed"
