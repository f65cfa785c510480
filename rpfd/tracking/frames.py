"""Frame changes between odom (where tracks live) and base_link (where the camera is).

Tracks are kept in the odom frame so that the robot's own motion does not look
like person motion (ego-motion compensation): at each frame the measurement
function maps an odom state through the robot pose T_odom_base of that frame
into base_link, then into the camera.

For a pose (x_r, y_r, yaw) with rotation R(yaw):

    p_base = R^T (p_odom - t),   v_base = R^T v_odom,   C_base = R^T C_odom R.

The velocity in base_link is the person's own (world) velocity expressed in
base_link axes, not the velocity relative to the moving robot.
"""

from __future__ import annotations

import math

import numpy as np

from rpfd.types import Bystander, Pose2D, Track

IDENTITY = Pose2D(0.0, 0.0, 0.0)


def pose_or_identity(pose: Pose2D | None) -> Pose2D:
    return IDENTITY if pose is None else pose


def odom_to_base_xy(xy: np.ndarray, pose: Pose2D) -> np.ndarray:
    """Points (..., 2) in odom -> base_link (vectorised ``Pose2D.to_base``)."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx = xy[..., 0] - pose.x
    dy = xy[..., 1] - pose.y
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def base_to_odom_xy(xy: np.ndarray, pose: Pose2D) -> np.ndarray:
    """Points (..., 2) in base_link -> odom (vectorised ``Pose2D.to_odom``)."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    x, y = xy[..., 0], xy[..., 1]
    return np.stack([pose.x + c * x - s * y, pose.y + s * x + c * y], axis=-1)


def track_in_base(track: Track, pose: Pose2D | None) -> tuple[float, float, float, float, np.ndarray]:
    """A track's (x, y, vx, vy, cov 2x2) in base_link at the given robot pose.

    ``pose`` is base_link in odom at the frame of interest (``None`` = identity,
    i.e. the frame carried no odometry). The covariance is rotated,
    C_base = R^T C_odom R; velocities are rotated, not differenced with the robot's.
    """
    pose = pose_or_identity(pose)
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx, dy = track.x - pose.x, track.y - pose.y
    x = c * dx + s * dy
    y = -s * dx + c * dy
    vx = c * track.vx + s * track.vy
    vy = -s * track.vx + c * track.vy
    r = np.array([[c, -s], [s, c]])
    cov = r.T @ np.asarray(track.cov, dtype=float) @ r
    return float(x), float(y), float(vx), float(vy), 0.5 * (cov + cov.T)


def bystanders_in_base(tracks: list[Track], pose: Pose2D | None, t: float,
                       target_id: int | None) -> list[Bystander]:
    """Every confirmed track but the target's, in base_link at ``pose`` (the frame's), for the
    controller to keep clear of. Tentative tracks are left out: a spurious detection must not
    stop the robot."""
    out = []
    for tr in tracks:
        if tr.confirmed and tr.track_id != target_id:
            x, y, vx, vy, _ = track_in_base(tr, pose)
            out.append(Bystander(t=float(t), track_id=int(tr.track_id), x=x, y=y, vx=vx, vy=vy))
    return out
