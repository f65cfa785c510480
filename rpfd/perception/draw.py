"""Overlay of detections: boxes, COCO-17 skeletons and the four joint groups the tracker uses."""

from __future__ import annotations

import cv2
import numpy as np

from rpfd.types import Detection

# COCO-17 limbs (index pairs).
SKELETON = (
    (0, 1), (0, 2), (1, 3), (2, 4), (5, 6), (5, 7), (7, 9), (6, 8), (8, 10), (5, 11), (6, 12),
    (11, 12), (11, 13), (13, 15), (12, 14), (14, 16),
)
# Left side blue-ish, right side orange, centre green (BGR): a swapped left/right is visible at a glance.
_SIDE = {1: (255, 160, 0), 3: (255, 160, 0), 5: (255, 160, 0), 7: (255, 160, 0), 9: (255, 160, 0),
         11: (255, 160, 0), 13: (255, 160, 0), 15: (255, 160, 0)}
_PALETTE = ((0, 220, 0), (0, 200, 255), (255, 0, 255), (255, 255, 0), (0, 128, 255), (128, 0, 255))


def _colour(i: int) -> tuple[int, int, int]:
    return _SIDE.get(i, (0, 140, 255) if i > 0 else (255, 255, 255))


def draw_detections(image_bgr: np.ndarray, detections: list[Detection], *, label: str | None = None) -> np.ndarray:
    """A copy of the image with each detection's box (colour per index), score, limbs and joints.

    Only seen joints (conf > 0) are drawn; a joint suppressed as off-image or on the
    border is therefore simply absent.
    """
    out = image_bgr.copy()
    scale = max(1, round(max(out.shape[:2]) / 640))
    for n, d in enumerate(detections):
        c = _PALETTE[n % len(_PALETTE)]
        x1, y1, x2, y2 = (int(round(v)) for v in d.box)
        cv2.rectangle(out, (x1, y1), (x2, y2), c, scale)
        cv2.putText(out, f"{n}:{d.score:.2f}", (x1 + 2, max(12, y1 + 12 * scale)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4 * scale, c, scale, cv2.LINE_AA)
        kp = d.keypoints
        for a, b in SKELETON:
            if kp[a, 2] > 0 and kp[b, 2] > 0:
                cv2.line(out, (int(kp[a, 0]), int(kp[a, 1])), (int(kp[b, 0]), int(kp[b, 1])), _colour(b), scale,
                         cv2.LINE_AA)
        for i in range(17):
            if kp[i, 2] > 0:
                cv2.circle(out, (int(kp[i, 0]), int(kp[i, 1])), 2 * scale, _colour(i), -1, cv2.LINE_AA)
    if label:
        cv2.putText(out, label, (4, 14 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, (255, 255, 255), scale,
                    cv2.LINE_AA)
    return out
