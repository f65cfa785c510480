"""The depth camera at leg height as a planar scan: the close-range path's observation (issue: see the legs).

A person 0.5-1 m in front of a low camera fills the image with trousers: the image detector
finds no person there (MoveNet's person score 0.02-0.10), but the depth stream sees the legs
as the nearest surface in front of the robot. This module turns a depth image into what a
laser at knee height would report (:class:`rpfd.types.DepthScan`):

1. every ``step_px``-th depth pixel (u, v) with depth z > 0 (by default the pixels one bearing bin
   apart) is deprojected through the depth
   camera's pinhole, p_opt = z K_d^-1 [u, v, 1]^T, and moved to base_link,
   p = R_base_depth p_opt + t_base_depth (the depth camera's pose: the colour camera's from the
   profile, composed with the device's depth -> colour extrinsics when the depth stream is not
   aligned to colour);
2. points outside the leg band ``min_height_m`` <= p_z <= ``max_height_m`` (above the floor,
   below the hips) or farther than ``max_range_m`` on the ground plane are dropped;
3. the rest are binned by bearing from the camera's ground point (``bin_deg`` wide); per bin
   the ``support``-th nearest point is kept, so that a few flying pixels at depth edges (stereo
   depth has them) do not make a surface.

Which scan point belongs to whom is the tracker's business (:mod:`rpfd.tracking.legs`): the
scan is made without any feedback, so a log replays it exactly. Cost: ~1-3 ms per frame (numpy, ~12-15k
pixels at 640x480 and 1280x720), and the daemon makes it only while the target is close
(``perception.legs.active_range_m``).
"""

from __future__ import annotations

import math

import numpy as np
from rpfd.errors import RpfdError
from rpfd.geometry import CameraModel
from rpfd.perception.config import LegsConfig
from rpfd.types import DepthScan


def depth_pose(camera: CameraModel, depth_to_color: tuple[np.ndarray, np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """(R_base_depth, t_base_depth): the depth camera's optical frame in base_link.

    ``depth_to_color`` = (R, t) with p_color = R p_depth + t (RealSense extrinsics); None = the depth
    image is aligned to the colour camera (the simulated world, or an aligned stream).
    """
    if depth_to_color is None:
        return camera.R_base_opt, camera.t_base
    R, t = (np.asarray(a, dtype=float) for a in depth_to_color)
    return camera.R_base_opt @ R, camera.R_base_opt @ t + camera.t_base


class DepthScanner:
    """Depth image -> :class:`DepthScan` for one depth camera (the rays are computed once per image size)."""

    def __init__(self, cfg: LegsConfig, camera: CameraModel, depth_intrinsics: dict | None = None,
                 depth_to_color: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        if cfg.max_height_m <= cfg.min_height_m:
            raise RpfdError(f"perception.legs: max_height_m ({cfg.max_height_m}) must be above min_height_m "
                            f"({cfg.min_height_m})")
        self.cfg = cfg
        self.intr = dict(depth_intrinsics) if depth_intrinsics else {
            k: getattr(camera, k) for k in ("width", "height", "fx", "fy", "cx", "cy")}
        self.R, self.t = depth_pose(camera, depth_to_color)
        self._shape: tuple[int, int] | None = None

    def _rays(self, h: int, w: int) -> None:
        """Per sampled pixel: its ray in base_link per metre of optical z, and its bearing bin."""
        i = self.intr
        sx, sy = w / float(i["width"]), h / float(i["height"])  # a depth image of another size: same camera
        s = self.cfg.step_px or max(1, int(round(i["fx"] * sx * math.radians(self.cfg.bin_deg))))
        vv, uu = np.mgrid[s // 2:h:s, s // 2:w:s]
        self._rows, self._cols = slice(s // 2, h, s), slice(s // 2, w, s)
        ray_opt = np.stack([(uu - i["cx"] * sx) / (i["fx"] * sx), (vv - i["cy"] * sy) / (i["fy"] * sy),
                            np.ones(uu.shape)], axis=-1).reshape(-1, 3)
        self._d = ray_opt @ self.R.T  # (N, 3): p_base = t + z d
        bearing = np.arctan2(self._d[:, 1], self._d[:, 0])
        self._bin = np.floor(bearing / math.radians(self.cfg.bin_deg)).astype(np.int64)
        self._dxy = np.hypot(self._d[:, 0], self._d[:, 1])
        self._shape = (h, w)

    def sample_pixels(self, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows, columns) of the pixels a depth image of h x w is read at, in the order :meth:`scan` reads
        them (a simulated depth camera need only render those)."""
        if self._shape != (h, w):
            self._rays(h, w)
        vv, uu = np.mgrid[self._rows, self._cols]
        return vv.reshape(-1), uu.reshape(-1)

    def scan(self, depth: np.ndarray, depth_scale: float) -> DepthScan:
        """The scan of one depth image (uint16 or float units, times ``depth_scale`` = metres)."""
        d = np.asarray(depth)
        if d.ndim != 2:
            raise RpfdError(f"depth image must be 2-D (H, W), got shape {d.shape}")
        if not (depth_scale and math.isfinite(depth_scale) and depth_scale > 0):
            raise RpfdError(f"depth scale must be a positive number of metres per unit, got {depth_scale!r}")
        if self._shape != d.shape:
            self._rays(*d.shape)
        c = self.cfg
        z = d[self._rows, self._cols].reshape(-1).astype(np.float64) * depth_scale
        hgt = self.t[2] + z * self._d[:, 2]
        rng = z * self._dxy  # on the ground, from the camera's ground point
        keep = (z > 0) & (hgt >= c.min_height_m) & (hgt <= c.max_height_m) & (rng <= c.max_range_m)
        idx = np.flatnonzero(keep)
        if len(idx) == 0:
            return DepthScan(points=np.zeros((0, 2)), max_range=c.max_range_m)
        b, r = self._bin[idx], rng[idx]
        order = np.lexsort((r, b))
        b_sorted = b[order]
        starts = np.flatnonzero(np.r_[True, b_sorted[1:] != b_sorted[:-1]])
        counts = np.diff(np.r_[starts, len(order)])
        k = c.support - 1
        ok = counts > k
        pick = idx[order[starts[ok] + k]]
        pts = self.t[:2] + z[pick, None] * self._d[pick, :2]
        return DepthScan(points=pts, max_range=c.max_range_m)


MOVING_MPS = 0.02  # robot speed (odometry between two frames) above which it counts as moving, m/s


class CloseGate:
    """When the close-range path runs: the target is close, or was lost close to the robot not long ago;
    with ``scan_while_moving`` also while the robot moves (the depth stop's view of its path), and while
    the last scan showed an obstacle (:meth:`obstacles_seen`: a robot the depth stop has stopped keeps
    looking at what stopped it; without that the scan ended when the robot stood, the obstacle vanished
    with it, the robot drove on, scanned again, braked: a creep of ~2 cm/s into a standing obstacle).

    ``update(target, odom, t)`` is given each frame's identification output (base_link estimate) and the
    frame's robot pose and time; ``active(t)`` says whether the next frame gets a depth scan. Before any
    estimate (start-up) it is off unless the robot moves: the target is chosen from image detections first.
    """

    def __init__(self, cfg: LegsConfig) -> None:
        self.cfg = cfg
        self._near_t: float | None = None  # last time the target was reported nearer than active_range_m
        self._found = False
        self._near = False
        self._moving = False
        self._obstacle = False  # the last scan showed an obstacle (obstacles_seen)
        self._last_pose: tuple[float, float, float] | None = None  # (t, x, y) of the last frame with odometry

    def update(self, target, odom=None, t: float | None = None) -> None:
        self._found = bool(target is not None and target.found)
        self._near = self._found and math.hypot(target.x, target.y) < self.cfg.active_range_m
        if self._near:
            self._near_t = float(target.t)
        if odom is not None and t is not None:
            last, self._last_pose = self._last_pose, (float(t), float(odom.x), float(odom.y))
            if last is not None and t > last[0]:
                self._moving = math.hypot(odom.x - last[1], odom.y - last[2]) / (t - last[0]) > MOVING_MPS
            elif last is None:
                self._moving = False

    def obstacles_seen(self, seen: bool) -> None:
        """What the depth stop made of the last scan: ``seen`` = it had an obstacle (a cluster no track owns).
        With ``scan_while_moving`` the scan goes on, the robot standing, until a scan shows none."""
        self._obstacle = bool(seen)

    @property
    def moving(self) -> bool:
        """The robot moved between the last two frames (odometry)."""
        return self._moving

    def active(self, t: float) -> bool:
        if self._near or (self.cfg.scan_while_moving and (self._moving or self._obstacle)):
            return True
        return (not self._found and self._near_t is not None
                and float(t) - self._near_t <= self.cfg.lost_hold_s)
