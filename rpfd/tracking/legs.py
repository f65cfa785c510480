"""Close-range measurement: the leg cluster of a depth scan near a track's predicted position.

A person 0.5-1 m in front of a 0.19 m camera shows only shins and knees: the image detector
misses them, but the leg-height depth scan (:class:`rpfd.types.DepthScan`, made by
:mod:`rpfd.perception.depth_scan`) has them as the nearest surface. For each track predicted
within ``tracker.legs.max_range_m``, this module looks for its legs in the scan and, when it
finds them, makes a position measurement of the track in base_link, fused in the track's own
UKF (eq. 5 with a 2-D measurement):

* **cluster** (:func:`leg_cluster`): starting at the predicted position p, the scan points within
  ``radius_m`` of the centre, then their mean as the new centre, a few times (a mean shift: with
  one leg ahead of the other in a stride it settles between the two; the scan has one point per
  bearing bin, so two legs at one range weigh the same); at least ``min_points`` bins must
  support it;
* **isolation**: a wall, a table or a sofa is a long surface, legs are two short ones; if the ring
  ``radius_m .. radius_m + clear_m`` around the centre holds more than ``max_ring_frac`` of the
  cluster's own points, the cluster is part of something larger and is not used;
* **one owner**: the cluster's centre must be nearer to this track's prediction than to any other
  track's (two people side by side do not both take the same legs);
* **under its box**: a track matched to a detection this frame looks for its legs only among the scan
  points whose image column lies under that detection's box (``box_margin`` wider each side): two
  people walking side by side, 0.5 m apart, otherwise make one cluster between them, and the track
  placed there hides the second person (no birth next to a track);
* **surface to centre**: depth sees the front of the body at leg height, and the scan keeps the
  *nearest* surface of each bearing bin at any height of its band. The cluster's mean is therefore
  pulled toward the camera by more than a leg's radius, and by how much depends on the pose: standing
  facing the robot ~0.07 m (a thigh's front, (pi/4) r averaged over its width), walking ~0.17 m (the
  front leg's knee ahead; the back leg shows its thigh near the hip), side-on ~0.2 m (the near leg).
  The fix's range is instead the ``range_quantile`` (0.75) of the cluster points' ranges, the far part
  of the visible surface, which lies ``surface_offset_m`` (~0.05-0.1 m: a thigh's edge, 0.66 r, or the
  back leg's hip) in front of the person's ground point in every one of those poses once the band
  shows the thighs (from ~1.5 m with the Dingo's camera; at 0.5 m only the shins: ``surface_offset_near_m``);
  its bearing is the cluster centre's;
* **not occluded**: a nearer surface (nearer than the cluster by more than ``radius_m``) within
  ``clear_m`` of the cluster's edge in bearing may hide part of the legs; the visible part's mean
  would pull the fix toward the unhidden side (a person walking past in front drags a standing
  target's track sideways), so such a cluster gives no fix;
* **noise**: R = diag(sigma_r^2, sigma_t^2) along / across the line of sight, sigma the
  cluster centre's spread around the person's ground point (``sigma_m``: stride, leg shape)
  plus stereo depth's error, which grows as range squared (``depth_sigma_rel`` r^2);
* **gate**: the chi-square gate of a 2-D cue (``tracker.ukf.gate_prob``), as every other cue.

The measurement function is h(X) = base_link position of the state's (x, y): the robot pose of
the frame is applied to each sigma point, so the update compensates the robot's motion exactly
as the image cues do.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from rpfd.tracking.config import LegsTrackingConfig
from rpfd.tracking.frames import odom_to_base_xy
from rpfd.types import DepthScan, Pose2D

if TYPE_CHECKING:
    from rpfd.tracking.ukf import GatedUKF


def leg_cluster(points: np.ndarray, centre: tuple[float, float], cfg: LegsTrackingConfig
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """The legs near ``centre``: (centre (2,), its member points (M, 2): those within ``radius_m`` of it) or None
    (too few points, or not free-standing)."""
    if len(points) < cfg.min_points:
        return None
    c = np.asarray(centre, dtype=float)
    r2 = cfg.radius_m ** 2
    sel = None
    for _ in range(cfg.iterations):
        d2 = ((points - c) ** 2).sum(axis=1)
        sel = d2 <= r2
        if sel.sum() < cfg.min_points:
            return None
        c_new = points[sel].mean(axis=0)
        if float(((c_new - c) ** 2).sum()) < 1e-6:
            c = c_new
            break
        c = c_new
    d2 = ((points - c) ** 2).sum(axis=1)
    members = d2 <= r2
    inside = int(members.sum())
    if inside < cfg.min_points:
        return None
    ring = int(((d2 > r2) & (d2 <= (cfg.radius_m + cfg.clear_m) ** 2)).sum())
    if ring > cfg.max_ring_frac * inside:
        return None
    return c, points[members]


def occluded_beside(points: np.ndarray, members: np.ndarray, c: np.ndarray, origin: np.ndarray,
                    cfg: LegsTrackingConfig) -> bool:
    """A scan point nearer than the cluster at ``c`` by more than ``radius_m`` lies within ``clear_m`` (at
    the cluster's range) of the cluster's bearing extent: part of the legs may be hidden behind it."""
    if len(members) == 0:
        return False
    r_c = float(np.hypot(*(c - origin)))
    b = np.arctan2(members[:, 1] - origin[1], members[:, 0] - origin[0])
    b_c = math.atan2(c[1] - origin[1], c[0] - origin[0])
    rel = np.angle(np.exp(1j * (b - b_c)))  # bearings relative to the centre's, wrapped
    margin = cfg.clear_m / max(r_c, 1e-3)
    lo, hi = float(rel.min()) - margin, float(rel.max()) + margin
    r_p = np.hypot(points[:, 0] - origin[0], points[:, 1] - origin[1])
    rel_p = np.angle(np.exp(1j * (np.arctan2(points[:, 1] - origin[1], points[:, 0] - origin[0]) - b_c)))
    return bool(((rel_p >= lo) & (rel_p <= hi) & (r_p < r_c - cfg.radius_m)).any())


def surface_offset(r: float, cfg: LegsTrackingConfig) -> float:
    """How much farther than the surface's ``range_quantile`` the person's ground point lies at range r: from
    ``surface_offset_near_m`` at 0.5 m (shins only in view) to ``surface_offset_m`` from 1.5 m (thighs, hips)."""
    a = min(1.0, max(0.0, r - 0.5))
    return cfg.surface_offset_near_m + a * (cfg.surface_offset_m - cfg.surface_offset_near_m)


def cluster_measurement(c: np.ndarray, origin: np.ndarray, cfg: LegsTrackingConfig,
                        members: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """z (2,) and R (2, 2) in base_link from a cluster centre ``c`` and its scan points ``members`` seen from
    ``origin`` (the camera's ground point).

    z = origin + (q + s(q)) e, e the unit bearing of c, q the members' ``range_quantile`` of |p_i - origin|
    (module docstring: the far part of the visible surface, whatever the gait), s = :func:`surface_offset`;
    without members the centre's own range stands for q.
    """
    ray = c - origin
    r = float(np.hypot(*ray))
    e = ray / r if r > 1e-6 else np.array([1.0, 0.0])
    if members is not None and len(members):
        r = float(np.quantile(np.hypot(members[:, 0] - origin[0], members[:, 1] - origin[1]), cfg.range_quantile))
    z = origin + (r + surface_offset(r, cfg)) * e
    s_r = math.hypot(cfg.sigma_m, cfg.depth_sigma_rel * r * r)
    s_t = cfg.sigma_m
    E = np.array([[e[0], -e[1]], [e[1], e[0]]])  # columns: along, across the line of sight
    R = E @ np.diag([s_r * s_r, s_t * s_t]) @ E.T
    return z, R


def legs_update(filters: list["GatedUKF"], scan: DepthScan, pose: Pose2D, origin: np.ndarray,
                cfg: LegsTrackingConfig, gate_pair: float, point_u: np.ndarray | None = None,
                columns: list[tuple[float, float] | None] | None = None,
                fixes: list | None = None) -> list[bool]:
    """Update each filter (state [x, y, ..., vx, vy] in odom) whose legs are in the scan; which ones were.

    ``origin``: the camera's position on the ground in base_link (the scan's point of view).
    ``point_u``: the image column of each scan point; ``columns``: per filter, the (x1, x2) columns of the
    detection matched to it this frame (its legs are looked for under it), or None (anywhere near).
    ``fixes``: a list, filled with each filter's accepted measurement (z, R) in base_link, or None.
    """
    out = [False] * len(filters)
    if fixes is not None:
        fixes[:] = [None] * len(filters)
    pts = np.asarray(scan.points, dtype=float).reshape(-1, 2)
    if not filters or len(pts) < cfg.min_points:
        return out
    pred = odom_to_base_xy(np.array([f.x[:2] for f in filters]), pose)
    rng = np.hypot(pred[:, 0] - origin[0], pred[:, 1] - origin[1])
    for i, f in enumerate(filters):
        if rng[i] > cfg.max_range_m:
            continue
        cand = pts
        if columns is not None and columns[i] is not None and point_u is not None:
            x1, x2 = columns[i]
            m = cfg.box_margin * (x2 - x1)
            cand = pts[(point_u >= x1 - m) & (point_u <= x2 + m)]
        found = leg_cluster(cand, (pred[i, 0], pred[i, 1]), cfg)
        if found is None:
            continue
        c, members = found
        d = np.hypot(pred[:, 0] - c[0], pred[:, 1] - c[1])
        if int(np.argmin(d)) != i:  # nearer to another track's prediction: theirs
            continue
        if occluded_beside(pts, members, c, origin, cfg):
            continue
        z, R = cluster_measurement(c, origin, cfg, members)
        sig = f.sigma_points()
        zsig = odom_to_base_xy(sig[:, :2], pose)  # h(X): the sigma points in base_link
        acc = f.update(z, sig, zsig, R, 1, gate_pair, gate_pair)
        out[i] = bool(acc.any())
        if fixes is not None and out[i]:
            fixes[i] = (np.asarray(z, dtype=float).copy(), np.asarray(R, dtype=float).copy())
    return out
