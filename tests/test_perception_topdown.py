"""onnx-topdown backend on tiny ONNX graphs with the real signatures (YOLOX detector, heatmap / SimCC pose).

The graphs output fixed tensors (plus 0 x the input, so that the input is used)
whose decoding we know exactly; the tests check letterbox/affine geometry,
score combination, NMS, decoding and the border rule.
"""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from rpfd.perception.base import ModelError, create_detector
from rpfd.perception.config import PerceptionConfig, TopDownConfig
from rpfd.perception.onnx_topdown import TopDownDetector, box_affine, decode_heatmaps, decode_simcc


def _const_model(path, in_shape, outputs: dict[str, np.ndarray], in_name="images"):
    """ONNX graph: input [in_shape] float -> each output = const + 0 * ReduceSum(input)."""
    nodes, inits = [], []
    nodes.append(helper.make_node("ReduceSum", [in_name], ["s"], keepdims=0))
    inits.append(numpy_helper.from_array(np.array(0.0, np.float32), "zero"))
    nodes.append(helper.make_node("Mul", ["s", "zero"], ["z"]))
    outs = []
    for name, arr in outputs.items():
        inits.append(numpy_helper.from_array(arr.astype(np.float32), name + "_c"))
        nodes.append(helper.make_node("Add", [name + "_c", "z"], [name]))
        outs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, list(arr.shape)))
    g = helper.make_graph(nodes, "tiny", [helper.make_tensor_value_info(in_name, TensorProto.FLOAT, in_shape)],
                          outs, initializer=inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 13)])
    m.ir_version = 8
    onnx.checker.check_model(m)
    onnx.save(m, str(path))
    return path


def _yolox(path, rows):
    """Detector 320x320 with the given rows (cx, cy, w, h, obj, cls0, cls1) in input pixels."""
    return _const_model(path, [1, 3, 320, 320], {"output": np.array(rows, np.float32)[None]})


def _heatmap_pose(path, peaks, w=48, h=64, stride=4):
    """Pose input 48x64 (w x h), heatmaps 12x16 with one peak per joint at the given heatmap cells."""
    hm = np.zeros((1, 17, h // stride, w // stride), np.float32)
    for j, (x, y, v) in enumerate(peaks):
        hm[0, j, y, x] = v
    return _const_model(path, [1, 3, h, w], {"heatmaps": hm}, in_name="input")


def _simcc_pose(path, xs, ys, w=48, h=64, split=2.0, conf=0.9):
    sx = np.zeros((1, 17, int(w * split)), np.float32)
    sy = np.zeros((1, 17, int(h * split)), np.float32)
    for j in range(17):
        sx[0, j, xs[j]] = conf
        sy[0, j, ys[j]] = conf
    return _const_model(path, [1, 3, h, w], {"simcc_x": sx, "simcc_y": sy}, in_name="input")


def _centre_peaks(v=0.9):
    # Joint j at heatmap cell (6, 2 + j // 2 * 1) ... a column of joints down the middle.
    return [(6, min(15, 1 + j), v) for j in range(17)]


def test_affine_keeps_aspect_and_centres_box():
    a = box_affine(np.array([100, 50, 140, 210]), 48, 64, 1.25)
    # Box centre -> input centre; the 160 px tall box (x1.25 = 200) spans the 64 px height.
    c = a @ np.array([120, 130, 1.0])
    assert np.allclose(c, [24, 32])
    assert np.isclose(a[0, 0], 64 / 200) and np.isclose(a[1, 1], 64 / 200)


def test_decode_heatmaps_and_simcc():
    hm = np.zeros((17, 16, 12), np.float32)
    hm[:, 5, 7] = 1.0
    hm[:, 5, 8] = 0.5  # right neighbour higher than the left: +0.25 cell
    kp = decode_heatmaps(hm, 48, 64)
    assert np.allclose(kp[:, 0], (7.25 + 0.5) * 4 - 0.5)
    assert np.allclose(kp[:, 1], (5 + 0.5) * 4 - 0.5)
    assert np.allclose(kp[:, 2], 1.0)
    sx, sy = np.zeros((17, 96)), np.zeros((17, 128))
    sx[:, 30] = 0.8
    sy[:, 100] = 0.6
    kp = decode_simcc(sx, sy, 2.0)
    assert np.allclose(kp, [[15.0, 50.0, 0.6]] * 17)


def test_topdown_heatmap_end_to_end(tmp_path):
    # Two overlapping candidates (NMS keeps the better) + one below threshold + one non-person.
    rows = [
        [160, 160, 40, 160, 0.9, 0.9, 0.1],   # person, score 0.81
        [162, 158, 42, 158, 0.8, 0.8, 0.1],   # duplicate, suppressed
        [60, 60, 20, 20, 0.9, 0.1, 0.9],      # a class-1 object (score 0.09)
        [260, 100, 30, 60, 0.2, 0.9, 0.0],    # weak person (0.18 < 0.3)
    ]
    det = _yolox(tmp_path / "det.onnx", rows)
    pose = _heatmap_pose(tmp_path / "pose.onnx", _centre_peaks())
    d = TopDownDetector(det, pose, TopDownConfig(box_padding=1.25))
    img = np.zeros((480, 640, 3), np.uint8)  # letterbox r = 0.5: input px * 2 = frame px
    out = d.detect(img)
    assert len(out) == 1
    assert out[0].score == pytest.approx(0.81, abs=1e-5)
    assert np.allclose(out[0].box, [280, 160, 360, 480])  # cx 320, cy 320, 80 x 320 in the frame
    # Joint 0: heatmap cell (6, 1) -> input (25.5, 5.5); the 48x64 input spans a 300x400 frame window
    # (80x320 box x 1.25, widened to 3:4) centred at (320, 320): scale 0.16 ->
    # frame u = 320 + (25.5 - 24)/0.16, v = 320 + (5.5 - 32)/0.16.
    kp = out[0].keypoints
    assert kp[0, 0] == pytest.approx(320 + 1.5 / 0.16, abs=1e-3)
    assert kp[0, 1] == pytest.approx(320 - 26.5 / 0.16, abs=1e-3)
    # Joints the pose model puts below the frame or on its border (v > 480 - 1 - 4) must not be confident.
    beyond = (320 + ((np.minimum(15, 1 + np.arange(17)) + 0.5) * 4 - 0.5 - 32) / 0.16) > 480 - 1 - 4
    assert beyond.any() and (kp[beyond] == 0).all()
    assert (kp[~beyond, 2] > 0.5).all()


def test_topdown_simcc_and_registry(tmp_path):
    det = _yolox(tmp_path / "det.onnx", [[100, 100, 50, 100, 1.0, 1.0, 0.0]])
    xs = [48] * 17  # SimCC bin 48 / 2 = input x 24 = crop centre
    ys = list(range(20, 20 + 17 * 4, 4))
    pose = _simcc_pose(tmp_path / "pose.onnx", xs, ys)
    cfg = PerceptionConfig(detector="onnx-topdown", models_dir=str(tmp_path),
                           onnx_topdown={"detector_model": "det.onnx", "pose_model": "pose.onnx",
                                         "box_padding": 1.0})
    d = create_detector(cfg)
    assert isinstance(d, TopDownDetector) and d.kind == "simcc"
    img = np.zeros((320, 320, 3), np.uint8)  # r = 1
    out = d.detect(img)
    assert len(out) == 1
    kp = out[0].keypoints
    assert np.allclose(kp[:, 0], 100.0)  # box centre u
    # input y = bin / 2; scale = 64 / 100 px; frame v = 100 + (y - 32) / 0.64
    assert np.allclose(kp[:, 1], 100 + (np.array(ys) / 2 - 32) / 0.64)
    assert np.allclose(kp[:, 2], 0.9)


def test_topdown_bad_models(tmp_path):
    bad = tmp_path / "truncated.onnx"
    good = _yolox(tmp_path / "det.onnx", [[1, 1, 1, 1, 1, 1, 1]])
    bad.write_bytes(good.read_bytes()[:100])
    pose = _heatmap_pose(tmp_path / "pose.onnx", _centre_peaks())
    with pytest.raises(ModelError, match="truncated.onnx"):
        TopDownDetector(bad, pose)
    # A pose model given as the detector: wrong output rank, named in the error.
    with pytest.raises(ModelError, match="pose.onnx"):
        TopDownDetector(pose, pose)
    with pytest.raises(ModelError, match="detector_model"):
        create_detector(PerceptionConfig(detector="onnx-topdown"))
