"""Property test: any valid frame survives write -> read (within the writer's rounding)."""

import json

import numpy as np
from hypothesis import given, settings, strategies as st

from rpfd.io.observations import _parse_line, frame_to_json, parse_frame
from rpfd.types import Detection, FrameObservations, Pose2D

coord = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
unit = st.floats(0.0, 1.0, allow_nan=False)


@st.composite
def detections(draw):
    x1, y1 = draw(coord), draw(coord)
    w, h = draw(st.floats(0, 1e3)), draw(st.floats(0, 1e3))
    kp = np.array([[draw(coord), draw(coord), draw(unit)] for _ in range(17)])
    feat = draw(st.none() | st.lists(st.floats(-10, 10), min_size=1, max_size=8))
    return Detection(np.array([x1, y1, x1 + w, y1 + h]), draw(unit), kp, None if feat is None else np.array(feat))


@st.composite
def frames(draw):
    dets = draw(st.lists(detections(), max_size=4))
    odom = draw(st.none() | st.builds(Pose2D, coord, coord, st.floats(-3.2, 3.2)))
    target = draw(st.none() | st.integers(0, len(dets) - 1)) if dets else None
    return FrameObservations(draw(st.floats(0, 1e6)), dets, odom, target)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(frames())
def test_frame_round_trip(fr):
    back = parse_frame(_parse_line(json.dumps(frame_to_json(fr))))
    assert back.t == round(fr.t, 6) and back.target == fr.target
    assert len(back.detections) == len(fr.detections)
    for a, b in zip(fr.detections, back.detections):
        np.testing.assert_allclose(b.box, a.box, atol=0.0051)
        np.testing.assert_allclose(b.keypoints, a.keypoints, atol=0.0051)
        assert (a.feature is None) == (b.feature is None)
    # Idempotent: writing what was read changes nothing.
    assert frame_to_json(back) == frame_to_json(parse_frame(_parse_line(json.dumps(frame_to_json(back)))))
