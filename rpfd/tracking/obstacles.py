"""The depth stop's input: what the leg-height depth scan shows near the robot that no track owns.

The camera's image detector misses people it sees only in part: a passer-by who walks in from
beside the robot (outside the 55 deg field of view until ~1 m away), one merged into one box
with the target, legs too close for the detector. The controller's ``keep_clear`` keeps clear
only of *tracked* people, so it has nobody to yield to. The leg-height depth scan
(:class:`rpfd.types.DepthScan`, :mod:`rpfd.perception.depth_scan`) sees them all the same, as
the nearest surface in front of the robot. This module hands the controller every part of the
scan that is not a tracked person's legs, as :class:`rpfd.types.Obstacle`:

1. **clusters**: the scan points within ``max_range_m`` of the robot, in bearing order, are cut
   into clusters wherever two neighbours lie more than ``join_m`` apart (a leg, a pair of legs, a
   chair leg, a stretch of wall); clusters of fewer than ``min_points`` bins are depth noise;
2. **owned**: a cluster whose nearest point to a track lies within that track's ownership radius
   belongs to the track::

       r_own = min(own_radius_m + k sigma_r, own_max_m),   sigma_r = sqrt(u^T C u),  u = p / |p|

   with p, C the track's position and covariance in base_link (eq. 5's state) and k = ``own_sigmas``.
   The owners are the target's track (its own legs must never stop the follow) and every confirmed
   track (the controller already keeps clear of them, :class:`rpfd.types.Bystander`); a tentative
   track owns nothing (the controller does not keep clear of it, so its legs stay an obstacle);
3. the rest are obstacles: each with its point nearest the robot (what the robot would hit first),
   its centroid, width and a label (``legs`` up to ``legs_width_m`` wide, else ``surface``);
4. **motion** (:class:`ObstacleMotion`): a ``legs`` obstacle is matched to the nearest ``legs`` obstacle
   of the previous scan (in odom, so the robot's own motion is not theirs) whose centroid lies within
   ``match_m``; its velocity is the centroid's displacement over the frame interval, averaged with the
   previous one once there is one (v = (v_prev + dc / dt) / 2) and capped at ``max_speed_mps``, so that the controller can
   stop for a passer-by about to step into the path (its look-ahead, as for tracked people). A cluster
   entering the field of view from the side grows inward, so its centroid moves toward the path faster
   than the person: the error is on the safe side. Surfaces get no velocity (their visible part
   changes as the robot moves).

The scan has at most one point per 0.5 deg bin (~110 over the field of view), so this costs a few
tens of microseconds a frame (numpy on ~100 points).
"""

from __future__ import annotations

import math

import numpy as np

from rpfd.tracking.config import ObstaclesConfig
from rpfd.tracking.frames import base_to_odom_xy, track_in_base
from rpfd.types import DepthScan, Obstacle, Pose2D, Track


def scan_clusters(points: np.ndarray, origin: np.ndarray, join_m: float) -> list[np.ndarray]:
    """The scan points (n, 2) cut into clusters: in bearing order from ``origin`` (the camera's ground
    point), a new cluster wherever two neighbours lie more than ``join_m`` apart. Each cluster is an
    index array into ``points``."""
    n = len(points)
    if n == 0:
        return []
    bearing = np.arctan2(points[:, 1] - origin[1], points[:, 0] - origin[0])
    order = np.argsort(bearing, kind="stable")
    p = points[order]
    gaps = np.hypot(*(p[1:] - p[:-1]).T) > join_m
    cuts = np.flatnonzero(gaps) + 1
    return [order[s] for s in np.split(np.arange(n), cuts)]


def ownership_radius(track: Track, pose: Pose2D | None, cfg: ObstaclesConfig) -> tuple[np.ndarray, float]:
    """(position in base_link, ownership radius) of a track (module docstring, step 2)."""
    x, y, _, _, C = track_in_base(track, pose)
    p = np.array([x, y])
    d = float(np.hypot(x, y))
    sigma = 0.0
    if d > 1e-6 and np.all(np.isfinite(C)):
        u = p / d
        sigma = math.sqrt(max(float(u @ C @ u), 0.0))
    return p, min(cfg.own_radius_m + cfg.own_sigmas * sigma, cfg.own_max_m)


def depth_obstacles(scan: DepthScan | None, tracks: list[Track], pose: Pose2D | None, t: float,
                    target_id: int | None, cfg: ObstaclesConfig,
                    origin: np.ndarray | tuple[float, float] = (0.0, 0.0)) -> list[Obstacle]:
    """The scan's clusters that no track owns (module docstring), nearest first; [] without a scan.

    ``tracks`` in odom, ``pose`` the frame's robot pose (None = identity), ``target_id`` the
    identifier's target track (None when it is lost: then only confirmed tracks own), ``origin`` the
    camera's ground point in base_link."""
    if scan is None or not cfg.enabled:
        return []
    pts = np.asarray(scan.points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return []
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= cfg.max_range_m]
    if len(pts) < cfg.min_points:
        return []
    owners = [ownership_radius(tr, pose, cfg) for tr in tracks
              if tr.confirmed or (target_id is not None and tr.track_id == target_id)]
    origin = np.asarray(origin, dtype=float)
    out: list[Obstacle] = []
    for idx in scan_clusters(pts, origin, cfg.join_m):
        if len(idx) < cfg.min_points:
            continue
        c = pts[idx]
        if any(float(np.min(np.hypot(c[:, 0] - p[0], c[:, 1] - p[1]))) <= r for p, r in owners):
            continue
        rng = np.hypot(c[:, 0], c[:, 1])
        k = int(np.argmin(rng))
        width = float(np.hypot(*(c[-1] - c[0]))) if len(c) > 1 else 0.0
        cen = c.mean(axis=0)
        out.append(Obstacle(t=float(t), x=float(c[k, 0]), y=float(c[k, 1]), cx=float(cen[0]), cy=float(cen[1]),
                            width=width, points=int(len(c)), kind="legs" if width <= cfg.legs_width_m else "surface"))
    out.sort(key=lambda o: math.hypot(o.x, o.y))
    return out


class ObstacleMotion:
    """Velocities of the ``legs`` obstacles from one scan to the next (module docstring, step 4)."""

    def __init__(self, cfg: ObstaclesConfig) -> None:
        self.cfg = cfg
        self._prev: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, centroids odom (n, 2), v odom (n, 2))

    def reset(self) -> None:
        """A frame without a scan: the next scan starts afresh (no velocities)."""
        self._prev = None

    def update(self, obstacles: list[Obstacle], pose: Pose2D | None, t: float) -> list[Obstacle]:
        """``obstacles`` of the frame at ``t`` (robot pose ``pose``), with ``vx, vy`` set (in place; returned)."""
        legs = [o for o in obstacles if o.kind == "legs"]
        pose = pose if pose is not None else Pose2D()
        c_odom = base_to_odom_xy(np.array([[o.cx, o.cy] for o in legs], dtype=float).reshape(-1, 2), pose)
        v_odom = np.zeros_like(c_odom)
        prev, self._prev = self._prev, None
        if prev is not None and len(legs) and len(prev[1]) and t > prev[0]:
            dt = t - prev[0]
            d = np.hypot(c_odom[:, None, 0] - prev[1][None, :, 0], c_odom[:, None, 1] - prev[1][None, :, 1])
            taken: set[int] = set()
            for i, j in sorted(np.ndindex(*d.shape), key=lambda ij: d[ij]):
                if d[i, j] > self.cfg.match_m:
                    break
                if i in taken or -j - 1 in taken:
                    continue
                taken.update((i, -j - 1))
                v = (c_odom[i] - prev[1][j]) / dt
                if np.any(prev[2][j]):  # averaged with its previous velocity (the first one is taken as it is)
                    v = 0.5 * (prev[2][j] + v)
                n = float(np.hypot(*v))
                v_odom[i] = v if n <= self.cfg.max_speed_mps else v * (self.cfg.max_speed_mps / n)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        for o, v in zip(legs, v_odom):
            o.vx, o.vy = float(c * v[0] + s * v[1]), float(-s * v[0] + c * v[1])
        self._prev = (float(t), c_odom, v_odom)
        return obstacles
