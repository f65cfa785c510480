"""A minimal, exact person-to-detection renderer for the tracking unit tests.

A standing person of stature S at ground point (x, y) in base_link: COCO-17
joints at the anthropometric heights (shoulders 0.82 S, hips 0.53 S, knees
0.285 S, ankle bones 0.04 S, lateral half-spacings as in the body model), the box
from the head top (S) down to the sole (0) and across the body width M_W, all
projected with ``CameraModel.project_base`` and clipped by the image border the
way a detector's box is. Noise is optional and seeded. The full simulator with
gait, occlusion and detector failures is :mod:`rpfd.sim`.
"""

from __future__ import annotations

import numpy as np

from rpfd.geometry import CameraModel
from rpfd.types import KP, Detection

RATIOS = {"shoulder": 0.82, "hip": 0.53, "knee": 0.285, "ankle": 0.04}
HALF_SPACING = {"shoulder": 0.115, "hip": 0.055, "knee": 0.05, "ankle": 0.05}
# Silhouette seen from the front: (height / S, half-width / (M_W / 2)); widest at the elbows.
_PROFILE = ((0.0, 0.34), (0.285, 0.30), (0.53, 0.62), (0.63, 0.90), (0.75, 1.0), (0.82, 0.95), (0.86, 0.30),
            (0.93, 0.30), (1.0, 0.12))


def person_points(x: float, y: float, stature: float = 1.75) -> dict[int, np.ndarray]:
    """3-D points (base_link) of the 8 limb keypoints used by tracking, facing the camera at the origin."""
    r = max(np.hypot(x, y), 1e-6)
    lat = np.array([-y / r, x / r, 0.0])  # left of the person as the camera sees them
    out = {}
    for part, ratio in RATIOS.items():
        c = np.array([x, y, ratio * stature])
        d = HALF_SPACING[part] * stature * lat
        out[KP[f"left_{part}"]] = c - d
        out[KP[f"right_{part}"]] = c + d
    return out


def render_person(
    camera: CameraModel, x: float, y: float, stature: float = 1.75, width: float = 0.5,
    rng: np.random.Generator | None = None, kp_sigma: float = 0.0, box_sigma: float = 0.0,
    drop: tuple[str, ...] = (), conf: float = 0.9, margin: float = 2.0, foot_toward: float = 0.0, box_margin_px: float = 0.0,
) -> Detection | None:
    """One detection of a person at base_link (x, y); ``None`` if nothing of them is in the image.

    ``drop``: keypoint names to report as not seen (e.g. ``("left_knee",)``);
    ``foot_toward``: the toes reach this far towards the camera (the box bottom is the nearest sole point);
    ``box_margin_px``: the box bottom lies this far below the sole (a detector's margin).
    The defaults match the tracker's default cue model (``tracker.joints``).
    """
    kp = np.zeros((17, 3))
    for j, p in person_points(x, y, stature).items():
        uv = camera.project_base(p)
        if not np.all(np.isfinite(uv)):
            continue
        if rng is not None and kp_sigma > 0:
            uv = uv + rng.normal(0.0, kp_sigma, 2)
        if margin <= uv[0] <= camera.width - 1 - margin and margin <= uv[1] <= camera.height - 1 - margin:
            kp[j] = [uv[0], uv[1], conf]
    for name in drop:
        kp[KP[name]] = 0.0
    r = max(np.hypot(x, y), 1e-6)
    lat = np.array([-y / r, x / r, 0.0])
    corners = []
    for hf, half in _PROFILE:
        for s in (-1.0, 1.0):
            corners.append(np.array([x, y, hf * stature]) + s * half * 0.5 * width * lat)
    if foot_toward > 0:
        corners.append(np.array([x * (1 - foot_toward / r), y * (1 - foot_toward / r), 0.0]))
    uv = camera.project_base(np.array(corners))
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if len(uv) == 0:
        return None
    box = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max() + box_margin_px])
    if rng is not None and box_sigma > 0:
        box = box + rng.normal(0.0, box_sigma, 4)
    box[[0, 2]] = np.clip(box[[0, 2]], 0, camera.width - 1)
    box[[1, 3]] = np.clip(box[[1, 3]], 0, camera.height - 1)
    if box[2] - box[0] < 2 or box[3] - box[1] < 2:
        return None
    return Detection(box=box, score=0.9, keypoints=kp)
