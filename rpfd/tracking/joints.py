"""Joint observations of one detection (paper III-A), plus the box cues.

A detection D = {B, P} gives a box B = (u, v, w, h) and the visible subset P of
four joint groups {neck, hip, knee, ankle}. Here each group becomes one pixel
p_j = (u_j, v_j):

* neck = mean of the two shoulders; hip / knee / ankle = the left/right pair.
* v_j = mean v of both sides if both are confident, else the confident side's
  (the paper's rule). If the two sides disagree by more than
  ``pair_max_dv_frac`` of the box height, one side is a mis-detection and only
  the more confident one is kept.
* u_j = mean u of both sides when both are seen: this is the body's mid-line,
  which the person location (between the feet) lies under. The paper takes the
  box centre instead; the box centre is biased by a swinging arm and wrong when
  the image border cuts the box, so we use it only when one side is seen and the
  box is whole. One side with a cut box keeps that side's u and an extra lateral
  noise (``single_side_extra_m``) that the UKF turns into pixels at the person's
  range.
* A keypoint below ``min_confidence`` or within ``border_margin_px`` of the image
  border is rejected: detectors extrapolate joints that fall off the image.

Two box cues are added (REFERENCE.md section 2):

* ``BOTTOM``: the box bottom edge marks the sole on the ground (h = 0, Hoiem et
  al. 2008) when the border does not cut it *and* a confident ankle lies just
  above it (otherwise the legs are occluded and the bottom is the occluder's
  edge).
* ``TOP``: the box top edge marks the head top (height = stature) when the
  border does not cut it and the shoulders are seen (else a nearer person may
  hide the head). With a chest-height camera at close range it is the cue that
  still carries range (the hips and neck are near the camera's height).
* width: w = f_x M_W / z (eq. 6), a range cue whatever the camera height, valid
  when neither side of the box is cut.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpfd.errors import InputFormatError
from rpfd.tracking.config import JointsConfig
from rpfd.types import KP, Detection

NECK, HIP, KNEE, ANKLE, BOTTOM, TOP = 0, 1, 2, 3, 4, 5
N_CUES = 6
CUE_NAMES = ("neck", "hip", "knee", "ankle", "bottom", "top")

_PAIRS = (
    (KP["left_shoulder"], KP["right_shoulder"]),
    (KP["left_hip"], KP["right_hip"]),
    (KP["left_knee"], KP["right_knee"]),
    (KP["left_ankle"], KP["right_ankle"]),
)


@dataclass(eq=False)
class JointObservation:
    """Cues of one detection, in full-frame pixels.

    uv: (6, 2) pixels of neck, hip, knee, ankle, box bottom, box top; valid: (6,) mask;
    sigma_px: (6,) pixel std; lateral_extra_m: (6,) extra lateral std in metres
    (one-sided pairs of a cut box); width / width_valid: the box width cue;
    cut: (left, top, right, bottom) image-border flags of the box;
    full_body: all four joints and the sole seen (usable by the prior fit).
    box_height: px, the scale of the detection.
    """

    uv: np.ndarray
    valid: np.ndarray
    sigma_px: np.ndarray
    lateral_extra_m: np.ndarray
    width: float
    width_valid: bool
    box: np.ndarray
    cut: tuple[bool, bool, bool, bool]
    full_body: bool
    box_height: float = 0.0

    @property
    def n_joints(self) -> int:
        return int(self.valid[:4].sum())

    @property
    def anchored(self) -> bool:
        """Usable by the prior fit: the sole is seen (it fixes the scale) with at least two joints."""
        return bool(self.valid[BOTTOM]) and self.n_joints >= 2


def box_cut_flags(box: np.ndarray, width: int, height: int, margin: float) -> tuple[bool, bool, bool, bool]:
    """Which box edges (left, top, right, bottom) the image border cuts."""
    x1, y1, x2, y2 = (float(b) for b in box[:4])
    return (x1 <= margin, y1 <= margin, x2 >= width - 1 - margin, y2 >= height - 1 - margin)


def validate(det: Detection, index: int) -> None:
    """Raise :class:`InputFormatError` naming the field if a detection is malformed."""
    kp = np.asarray(det.keypoints)
    if kp.shape != (17, 3):
        raise InputFormatError(f"keypoints must be 17 x [u, v, conf] (COCO-17), got shape {kp.shape}",
                               field=f"detections[{index}].keypoints")
    box = np.asarray(det.box, dtype=float)
    if box.shape != (4,) or not np.all(np.isfinite(box)) or box[2] < box[0] or box[3] < box[1]:
        raise InputFormatError(f"box must be finite [x1, y1, x2, y2] with x2 >= x1, y2 >= y1, got {box.tolist()}",
                               field=f"detections[{index}].box")
    if not np.isfinite(float(det.score)):
        raise InputFormatError(f"score is not finite (got {det.score!r})", field=f"detections[{index}].score")


def extract(det: Detection, image_size: tuple[int, int], cfg: JointsConfig) -> JointObservation:
    """Turn one COCO-17 detection into joint/box cues (see the module docstring)."""
    w_img, h_img = image_size
    kp = np.asarray(det.keypoints, dtype=float)
    box = np.asarray(det.box, dtype=float)
    m = cfg.border_margin_px
    cut = box_cut_flags(box, w_img, h_img, m)
    box_h = max(float(box[3] - box[1]), 1.0)
    box_cu = 0.5 * float(box[0] + box[2])
    sides_whole = not cut[0] and not cut[2]

    # A keypoint is seen when confident, finite and off the image border.
    ok = (
        (kp[:, 2] >= cfg.min_confidence) & np.isfinite(kp[:, :2]).all(axis=1)
        & (kp[:, 0] > m) & (kp[:, 0] < w_img - 1 - m) & (kp[:, 1] > m) & (kp[:, 1] < h_img - 1 - m)
    )
    uv = np.zeros((N_CUES, 2))
    valid = np.zeros(N_CUES, dtype=bool)
    sigma = np.empty(N_CUES)
    sigma[:4] = np.asarray(cfg.sigma_px) + cfg.sigma_rel * box_h
    sigma[BOTTOM] = cfg.bottom_sigma_px + cfg.box_sigma_rel * box_h
    sigma[TOP] = cfg.top_sigma_px + cfg.box_sigma_rel * box_h
    lateral = np.zeros(N_CUES)
    for g, (a, b) in enumerate(_PAIRS):
        ca, cb = ok[a], ok[b]
        if ca and cb and abs(kp[a, 1] - kp[b, 1]) > cfg.pair_max_dv_frac * box_h:
            # Sides disagree: keep the more confident one only.
            if kp[a, 2] >= kp[b, 2]:
                cb = False
            else:
                ca = False
        if ca and cb:
            uv[g] = 0.5 * (kp[a, :2] + kp[b, :2])
        elif ca or cb:
            s = a if ca else b
            uv[g, 1] = kp[s, 1]
            if sides_whole:
                uv[g, 0] = box_cu
            else:
                uv[g, 0] = kp[s, 0]
                lateral[g] = cfg.single_side_extra_m
        else:
            continue
        valid[g] = True

    if cfg.use_box_bottom and not cut[3] and valid[ANKLE]:
        ankles = [kp[i, 1] for i in _PAIRS[ANKLE] if ok[i]]
        gap = float(box[3]) - max(ankles)
        if -0.02 * box_h <= gap <= cfg.bottom_max_below_ankle_frac * box_h:
            uv[BOTTOM] = (uv[ANKLE, 0] if lateral[ANKLE] == 0.0 else box_cu, float(box[3]))
            valid[BOTTOM] = True
            lateral[BOTTOM] = lateral[ANKLE]

    if cfg.use_box_top and not cut[1] and valid[NECK] and float(box[1]) < uv[NECK, 1]:
        uv[TOP] = (uv[NECK, 0] if lateral[NECK] == 0.0 else box_cu, float(box[1]))
        valid[TOP] = True
        lateral[TOP] = lateral[NECK]

    width = float(box[2] - box[0])
    width_valid = bool(cfg.use_box_width and sides_whole and width > 1.0)
    full = bool(valid[:5].all())
    return JointObservation(uv, valid, sigma, lateral, width, width_valid, box, cut, full, box_h)


@dataclass
class CueNoise:
    """Per-cue constants of the noise model (from the profile), arrays over the 6 cues."""

    sigma_h: np.ndarray  # height std about the model height, m
    sigma_hor: np.ndarray  # horizontal std about the person location, m
    toward: np.ndarray  # offset of the cue point towards the camera, m
    width_rel: float

    @staticmethod
    def from_config(cfg: JointsConfig) -> "CueNoise":
        sh = np.array(list(cfg.sigma_height_m) + [cfg.bottom_sigma_height_m, cfg.top_sigma_height_m])
        shor = np.array(list(cfg.sigma_horizontal_m) + [cfg.bottom_sigma_horizontal_m, cfg.sigma_horizontal_m[0]])
        tow = np.zeros(N_CUES)
        tow[BOTTOM] = cfg.bottom_toward_camera_m
        return CueNoise(sh, shor, tow, cfg.width_rel_sigma)
