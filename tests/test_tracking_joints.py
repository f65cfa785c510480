"""Joint grouping (paper III-A): left/right merging, thresholds, border rejection, box cues."""

import numpy as np
import pytest

from rpfd.errors import InputFormatError
from rpfd.geometry import CameraModel
from rpfd.tracking.config import JointsConfig
from rpfd.tracking.joints import ANKLE, BOTTOM, HIP, KNEE, NECK, TOP, extract, validate
from rpfd.tracking.synthetic import render_person
from rpfd.types import KP, Detection

CFG = JointsConfig()
SIZE = (640, 480)


def det_with(points: dict[str, tuple[float, float, float]], box=(200, 50, 300, 400)) -> Detection:
    kp = np.zeros((17, 3))
    for name, val in points.items():
        kp[KP[name]] = val
    return Detection(box=np.array(box, float), score=0.9, keypoints=kp)


def test_both_sides_mean_u_and_v():
    o = extract(det_with({"left_hip": (240, 200, 0.9), "right_hip": (260, 210, 0.8)}), SIZE, CFG)
    assert o.valid[HIP]
    assert o.uv[HIP] == pytest.approx([250, 205])
    assert o.lateral_extra_m[HIP] == 0.0


def test_one_side_takes_its_v_and_box_centre_u_when_box_whole():
    o = extract(det_with({"left_knee": (230, 300, 0.9), "right_knee": (270, 310, 0.1)}), SIZE, CFG)
    assert o.valid[KNEE]
    assert o.uv[KNEE] == pytest.approx([250.0, 300.0])  # box centre u, confident side's v


def test_one_side_of_cut_box_keeps_its_u_with_extra_lateral_noise():
    o = extract(det_with({"right_hip": (20, 200, 0.9)}, box=(0, 50, 60, 400)), SIZE, CFG)
    assert o.cut[0] and o.valid[HIP]
    assert o.uv[HIP, 0] == pytest.approx(20.0)
    assert o.lateral_extra_m[HIP] == pytest.approx(CFG.single_side_extra_m)
    assert not o.width_valid  # a cut box says nothing about the person's width


def test_confidence_threshold():
    o = extract(det_with({"left_shoulder": (240, 100, 0.29), "right_shoulder": (260, 100, 0.2)}), SIZE, CFG)
    assert not o.valid[NECK]
    cfg = JointsConfig(min_confidence=0.1)
    assert extract(det_with({"left_shoulder": (240, 100, 0.29)}), SIZE, cfg).valid[NECK]


def test_border_rejection():
    d = det_with({"left_ankle": (250, 478.5, 0.9), "right_ankle": (255, 477.9, 0.9)}, box=(200, 50, 300, 479))
    o = extract(d, SIZE, CFG)
    assert not o.valid[ANKLE]  # within border_margin_px of the bottom edge
    o2 = extract(d, SIZE, JointsConfig(border_margin_px=0.5))
    assert o2.valid[ANKLE]


def test_disagreeing_pair_keeps_the_more_confident_side():
    # Sides 120 px apart vertically on a 350 px box: one is a mis-detection.
    o = extract(det_with({"left_hip": (240, 200, 0.6), "right_hip": (260, 320, 0.9)}), SIZE, CFG)
    assert o.uv[HIP, 1] == pytest.approx(320.0)


def test_box_bottom_is_a_ground_cue_only_under_a_seen_ankle():
    pts = {"left_ankle": (245, 390, 0.9), "right_ankle": (255, 392, 0.9)}
    o = extract(det_with(pts, box=(200, 50, 300, 400)), SIZE, CFG)
    assert o.valid[BOTTOM] and o.uv[BOTTOM, 1] == pytest.approx(400.0 - CFG.bottom_offset_px)
    # No ankle: the bottom may be an occluder's edge.
    assert not extract(det_with({"left_knee": (245, 300, 0.9)}), SIZE, CFG).valid[BOTTOM]
    # Ankle far above the box bottom (legs hidden, box extended by something else).
    far = {"left_ankle": (245, 250, 0.9)}
    assert not extract(det_with(far, box=(200, 50, 300, 400)), SIZE, CFG).valid[BOTTOM]
    # Bottom cut by the image border.
    assert not extract(det_with(pts, box=(200, 50, 300, 479)), SIZE, CFG).valid[BOTTOM]


def test_box_top_needs_shoulders_and_an_uncut_top():
    pts = {"left_shoulder": (240, 100, 0.9), "right_shoulder": (260, 100, 0.9)}
    o = extract(det_with(pts, box=(200, 50, 300, 400)), SIZE, CFG)
    assert o.valid[TOP] and o.uv[TOP, 1] == pytest.approx(50.0)
    assert not extract(det_with(pts, box=(200, 0, 300, 400)), SIZE, CFG).valid[TOP]
    assert not extract(det_with({}, box=(200, 50, 300, 400)), SIZE, CFG).valid[TOP]


def test_full_body_render_gives_all_cues_and_scales_noise_with_size():
    cam = CameraModel(640, 480, 380, 380, 320, 240, (0, 0, 0.19), 0, -17.5, 0)
    near = extract(render_person(cam, 2.2, 0.0), SIZE, CFG)
    far = extract(render_person(cam, 5.0, 0.0), SIZE, CFG)
    assert near.full_body and far.full_body
    assert near.sigma_px[NECK] > far.sigma_px[NECK]  # detector error grows with the person's image size


@pytest.mark.parametrize("bad,field", [
    (dict(keypoints=np.zeros((16, 3))), "detections[0].keypoints"),
    (dict(box=np.array([10.0, 10.0, 5.0, 20.0])), "detections[0].box"),
    (dict(box=np.array([np.nan, 10.0, 5.0, 20.0])), "detections[0].box"),
])
def test_malformed_detection_names_the_field(bad, field):
    d = Detection(box=np.array([0.0, 0, 10, 10]), score=0.5, keypoints=np.zeros((17, 3)))
    for k, v in bad.items():
        setattr(d, k, v)
    with pytest.raises(InputFormatError, match=field.replace("[", r"\[").replace("]", r"\]")):
        validate(d, 0)
