"""Single-joint baseline (Koide 2020): neck (+ ankle), state [x, y, h, vx, vy], same API."""

import math

import numpy as np
import pytest

from rpfd.errors import InputFormatError, ProfileError
from rpfd.geometry import CameraModel
from rpfd.tracking import make_tracker
from rpfd.tracking.config import SingleJointConfig, TrackerConfig
from rpfd.tracking.synthetic import render_person
from rpfd.types import Detection, FrameObservations, Track

DINGO = CameraModel(640, 480, 380, 380, 320, 240, (0, 0, 0.19), 0, -17.5, 0)
NO_NECK = ("left_shoulder", "right_shoulder")


def frames(xy, n, seed, drop=(), stature=1.75, cam=DINGO):
    rng = np.random.default_rng(seed)
    return [FrameObservations(t=0.1 * k, detections=[render_person(cam, *xy, stature=stature, rng=rng, kp_sigma=2.0,
                                                                   box_sigma=2.0, drop=drop)], image_size=(640, 480))
            for k in range(n)]


@pytest.mark.parametrize("method", ["visible-joint", "single-joint"])
def test_same_api_and_outputs(method):
    trk = make_tracker(method, DINGO, TrackerConfig())
    out = None
    for f in frames((3.0, 0.3), 10, seed=0):
        out = trk.update(f)
    assert len(out) == 1 and isinstance(out[0], Track)
    t = out[0]
    assert t.confirmed and t.detection_index == 0 and t.box is not None and t.keypoints is not None
    assert t.cov.shape == (2, 2) and np.all(np.linalg.eigvalsh(t.cov) > 0)


def test_baseline_tracks_a_full_view_person():
    trk = make_tracker("single-joint", DINGO)
    for f in frames((3.0, 0.3), 40, seed=1, stature=1.72):  # neck 1.41 m: the default 1.40 is right
        out = trk.update(f)
    assert math.hypot(out[0].x - 3.0, out[0].y - 0.3) < 0.15


def test_baseline_needs_the_neck_visible_joint_does_not():
    legs_only = frames((1.0, 0.0), 15, seed=2, drop=NO_NECK)
    sj = make_tracker("single-joint", DINGO)
    vj = make_tracker("visible-joint", DINGO)
    for f in legs_only:
        out_sj = sj.update(f)
        out_vj = vj.update(f)
    assert out_sj == []
    assert len(out_vj) == 1 and out_vj[0].confirmed
    assert math.hypot(out_vj[0].x - 1.0, out_vj[0].y) < 0.1


def test_baseline_neck_plus_ankle_estimates_the_height():
    cfg = TrackerConfig(single_joint=SingleJointConfig(use_ankle=True))
    chest = CameraModel(640, 480, 380, 380, 320, 240, (0, 0, 1.0), 0, 10.0, 0)
    trk = make_tracker("single-joint", chest, cfg)
    for f in frames((2.5, 0.0), 30, seed=3, stature=1.9, cam=chest):
        trk.update(f)
    h = trk.tracks[0].ukf.x[2]
    # The neck height leaves the default 1.40 m for the true 1.56 m (a bit above: the ankle bone,
    # 7.6 cm up, is taken on the ground, which puts the person ~8 % too far).
    assert 1.48 < h < 1.72


def test_unknown_method_and_bad_time_are_clear_errors():
    with pytest.raises(ProfileError, match="unknown tracking method"):
        make_tracker("three-joint", DINGO)
    for m in ("visible-joint", "single-joint"):
        trk = make_tracker(m, DINGO)
        trk.update(FrameObservations(t=1.0, detections=[]))
        with pytest.raises(InputFormatError, match="backwards"):
            trk.update(FrameObservations(t=0.5, detections=[]))
        bad = Detection(box=np.array([0.0, 0, 10, 10]), score=0.9, keypoints=np.zeros((5, 3)))
        with pytest.raises(InputFormatError, match=r"detections\[0\]\.keypoints"):
            trk.update(FrameObservations(t=2.0, detections=[bad]))
