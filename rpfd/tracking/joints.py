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

Two box cues are added (docs/tracking.md, "What it does per frame"):

* ``BOTTOM``: the box bottom edge marks the sole on the ground (h = 0, Hoiem et
  al. 2008) when the border does not cut it *and* a confident ankle lies just
  above it (otherwise the legs are occluded and the bottom is the occluder's
  edge).
* ``TOP``: the box top edge marks the head top (height = stature) when the
  border does not cut it and the shoulders are seen (else a nearer person may
  hide the head). With a chest-height camera at close range it is the cue that
  still carries range (the hips and neck are near the camera's height).
* width: w = f_x M_W / z (eq. 6), a range cue whatever the camera height, valid
  when neither side of the box is cut; when exactly one side is cut, the whole
  edge u_bar -+ f_x M_W / (2 z) takes its place (a person close to a chest
  camera, cut by the border, whose hips at the camera's height say nothing of range).
"""

from __future__ import annotations

import math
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
    edge_side: int = 0  # box cut on exactly one side: -1 = the left edge is whole, +1 = the right one, 0 = neither
    # The person's ground point measured by depth this frame (their legs in the scan): (xy (2,), cov (2, 2)) in
    # base_link, or None. Set only on the views a track's fit window keeps (it fixes the scale, as the sole does).
    anchor: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def edge_valid(self) -> bool:
        return self.edge_side != 0

    @property
    def edge_u(self) -> float:
        return float(self.box[0] if self.edge_side < 0 else self.box[2])

    @property
    def n_joints(self) -> int:
        return int(self.valid[:4].sum())

    @property
    def anchored(self) -> bool:
        """Usable by the prior fit: the sole is seen (it fixes the scale) with at least two joints."""
        return bool(self.valid[BOTTOM]) and self.n_joints >= 2

    @property
    def n_scale_cues(self) -> int:
        """Cues whose rows a known range turns into heights: neck, hip, knee, head top. (The ankle is left
        out: with a low camera it sits near the camera's height, where its row says nothing of it.)"""
        return int(self.valid[[NECK, HIP, KNEE, TOP]].sum())


def box_cut_flags(box: np.ndarray, width: int, height: int, margin: float) -> tuple[bool, bool, bool, bool]:
    """Which box edges (left, top, right, bottom) the image border cuts."""
    x1, y1, x2, y2 = (float(b) for b in box[:4])
    return (x1 <= margin, y1 <= margin, x2 >= width - 1 - margin, y2 >= height - 1 - margin)


def validate(det: Detection, index: int) -> None:
    """Raise :class:`InputFormatError` naming the field if a detection is malformed."""
    shape = getattr(det.keypoints, "shape", None)
    if shape is None:
        shape = np.shape(det.keypoints)
    if tuple(shape) != (17, 3):
        raise InputFormatError(f"keypoints must be 17 x [u, v, conf] (COCO-17), got shape {tuple(shape)}",
                               field=f"detections[{index}].keypoints")
    b = det.box
    try:
        ok = len(b) == 4 and float(b[0]) <= float(b[2]) < math.inf and float(b[1]) <= float(b[3]) < math.inf
        ok = ok and float(b[0]) > -math.inf and float(b[1]) > -math.inf  # NaN fails every comparison above
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputFormatError(f"box must be finite [x1, y1, x2, y2] with x2 >= x1, y2 >= y1, got {list(b)!r}",
                               field=f"detections[{index}].box")
    try:
        score_ok = math.isfinite(float(det.score))
    except (TypeError, ValueError):
        score_ok = False
    if not score_ok:
        raise InputFormatError(f"score is not a finite number (got {det.score!r})", field=f"detections[{index}].score")


_PA = np.array([a for a, _ in _PAIRS])
_PB = np.array([b for _, b in _PAIRS])


def extract(det: Detection, image_size: tuple[int, int], cfg: JointsConfig) -> JointObservation:
    """Turn one COCO-17 detection into joint/box cues (see the module docstring)."""
    return extract_all([det], image_size, cfg)[0]


def extract_all(dets: list[Detection], image_size: tuple[int, int], cfg: JointsConfig) -> list[JointObservation]:
    """:func:`extract` for all detections of a frame at once (vectorised over detections)."""
    D = len(dets)
    if D == 0:
        return []
    w_img, h_img = image_size
    kp = np.array([d.keypoints for d in dets], dtype=float).reshape(D, 17, 3)
    box = np.array([d.box for d in dets], dtype=float).reshape(D, 4)
    m = cfg.border_margin_px
    cut = np.concatenate([box[:, :2] <= m, box[:, 2:] >= np.array([w_img - 1 - m, h_img - 1 - m])], axis=1)  # l, t, r, b
    box_h = np.maximum(box[:, 3] - box[:, 1], 1.0)
    box_cu = 0.5 * (box[:, 0] + box[:, 2])
    sides_whole = ~cut[:, 0] & ~cut[:, 2]
    # A keypoint is seen when confident, finite and off the image border (the border test
    # also rejects NaN and infinite pixels: every comparison with them is False or out of bounds).
    with np.errstate(invalid="ignore"):
        xy = kp[..., :2]
        ok = (kp[..., 2] >= cfg.min_confidence) & ((xy > m) & (xy < np.array([w_img - 1 - m, h_img - 1 - m]))).all(axis=-1)
    A, B = kp[:, _PA], kp[:, _PB]  # (D, 4, 3) left / right sides of the four groups
    ca, cb = ok[:, _PA], ok[:, _PB]
    # Sides disagreeing by more than pair_max_dv_frac of the box height: keep the more confident one.
    bad = ca & cb & (np.abs(A[..., 1] - B[..., 1]) > cfg.pair_max_dv_frac * box_h[:, None])
    a_wins = A[..., 2] >= B[..., 2]
    cb = cb & ~(bad & a_wins)
    ca = ca & ~(bad & ~a_wins)
    both, one = ca & cb, ca ^ cb
    single = np.where(ca[..., None], A[..., :2], B[..., :2])
    uv = np.zeros((D, N_CUES, 2))
    valid = np.zeros((D, N_CUES), dtype=bool)
    lateral = np.zeros((D, N_CUES))
    u_one = np.where(sides_whole[:, None], box_cu[:, None], single[..., 0])
    uv[:, :4, 0] = np.where(both, 0.5 * (A[..., 0] + B[..., 0]), np.where(one, u_one, 0.0))
    uv[:, :4, 1] = np.where(both, 0.5 * (A[..., 1] + B[..., 1]), np.where(one, single[..., 1], 0.0))
    valid[:, :4] = both | one
    lateral[:, :4] = np.where(one & ~sides_whole[:, None], cfg.single_side_extra_m, 0.0)
    sigma = np.empty((D, N_CUES))
    sigma[:, :4] = np.array(cfg.sigma_px) + (cfg.sigma_rel * np.array(cfg.sigma_rel_factor)) * box_h[:, None]
    sigma[:, BOTTOM] = cfg.bottom_sigma_px + cfg.box_sigma_rel * box_h
    sigma[:, TOP] = cfg.top_sigma_px + cfg.box_sigma_rel * box_h
    if cfg.use_box_bottom:
        ank_ok = ok[:, [_PA[ANKLE], _PB[ANKLE]]]
        ank_v = np.where(ank_ok, kp[:, [_PA[ANKLE], _PB[ANKLE]], 1], -np.inf).max(axis=1)
        gap = box[:, 3] - ank_v
        vb = (~cut[:, 3] & valid[:, ANKLE] & (gap >= -0.02 * box_h)
              & (gap <= cfg.bottom_max_below_ankle_frac * box_h))
        uv[:, BOTTOM, 0] = np.where(lateral[:, ANKLE] == 0.0, uv[:, ANKLE, 0], box_cu)
        uv[:, BOTTOM, 1] = box[:, 3] - cfg.bottom_offset_px
        valid[:, BOTTOM] = vb
        lateral[:, BOTTOM] = lateral[:, ANKLE]
    if cfg.use_box_top:
        uv[:, TOP, 0] = np.where(lateral[:, NECK] == 0.0, uv[:, NECK, 0], box_cu)
        uv[:, TOP, 1] = box[:, 1]
        valid[:, TOP] = ~cut[:, 1] & valid[:, NECK] & (box[:, 1] < uv[:, NECK, 1])
        lateral[:, TOP] = lateral[:, NECK]
    uv[~valid] = 0.0
    width = box[:, 2] - box[:, 0]
    width_valid = cfg.use_box_width & sides_whole & (width > 1.0)
    # One side cut by the border: the other edge, u_bar +- f_x M_W / (2 z), is still a range cue.
    edge = np.where(cut[:, 0] & ~cut[:, 2], 1, np.where(cut[:, 2] & ~cut[:, 0], -1, 0)) * int(cfg.use_box_width)
    full = valid[:, :5].all(axis=1)
    # Python scalars through tolist (the same values as float() / bool() / int() of each element).
    return [
        JointObservation(uv[i], valid[i], sigma[i], lateral[i], wi, wv, box[i], tuple(ci), fi, bh, ei)
        for i, wi, wv, ci, fi, bh, ei in zip(range(D), width.tolist(), width_valid.tolist(), cut.tolist(),
                                             full.tolist(), box_h.tolist(), edge.tolist())
    ]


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
