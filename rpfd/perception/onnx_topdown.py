"""``onnx-topdown`` backend: any YOLOX-style person detector ONNX + any top-down pose ONNX.

Stage 1, detector (YOLOX export with ``decode_in_inference``): input float32
[1, 3, H, W] BGR 0-255, the frame letterboxed (scale r = min(H/h, W/w), pad
right/bottom with 114); output [1, N, 5 + C] rows (cx, cy, w, h, objectness,
class scores...) in input pixels. Person score = objectness x class[person];
boxes are mapped back by 1/r, thresholded and NMS'd.

Stage 2, pose, per person: the box is grown by ``box_padding`` and to the pose
input's aspect ratio, warped by the affine A (box -> input) to [1, 3, h, w]
float32 RGB normalised by mean/std, then decoded by output kind (auto):

* heatmap, one output [1, 17, Hh, Wh]: per joint the argmax (x, y), refined by
  a quarter pixel towards the higher neighbour, scaled by w/Wh, h/Hh; conf = peak.
* SimCC, two outputs [1, 17, Wx], [1, 17, Wy] (Wx = w * split_ratio):
  x = argmax_x / split_ratio, y = argmax_y / split_ratio, conf = min of both peaks.

Joints go back to full-frame pixels through A^-1 and are sanitised like every
backend's: off-image / border / low-confidence joints become [0, 0, 0].
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from rpfd.perception.base import Detector, ModelError, check_image, clip_box, nms, sanitize_keypoints
from rpfd.perception.config import PerceptionConfig, TopDownConfig
from rpfd.perception.models import models_dir, open_onnx
from rpfd.types import Detection


def _static_hw(shape, what: str, path: str) -> tuple[int, int] | None:
    """(w, h) of an NCHW input when the model fixes it."""
    if len(shape) != 4:
        raise ModelError(f"{path}: {what} input must be NCHW [1, 3, H, W], got {shape}")
    h, w = shape[2], shape[3]
    return (int(w), int(h)) if isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0 else None


def box_affine(box: np.ndarray, out_w: int, out_h: int, padding: float) -> np.ndarray:
    """2x3 affine mapping the padded, aspect-corrected box onto the out_w x out_h pose input."""
    x1, y1, x2, y2 = (float(v) for v in box)
    cx, cy = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
    bw, bh = max(x2 - x1, 1.0) * padding, max(y2 - y1, 1.0) * padding
    aspect = out_w / out_h
    if bw / bh > aspect:  # grow the short side: no anisotropic squeeze of the body
        bh = bw / aspect
    else:
        bw = bh * aspect
    s = out_w / bw
    return np.array([[s, 0.0, out_w / 2.0 - s * cx], [0.0, s, out_h / 2.0 - s * cy]])


def decode_heatmaps(hm: np.ndarray, in_w: int, in_h: int) -> np.ndarray:
    """(17, Hh, Wh) heatmaps -> (17, 3) [x, y, conf] in pose-input pixels."""
    k, hh, wh = hm.shape
    flat = hm.reshape(k, -1)
    idx = flat.argmax(axis=1)
    conf = flat[np.arange(k), idx]
    ys, xs = np.divmod(idx, wh)
    xf, yf = xs.astype(np.float64), ys.astype(np.float64)
    for j in range(k):  # quarter-pixel shift towards the higher neighbour (standard refinement)
        x, y = xs[j], ys[j]
        if 0 < x < wh - 1:
            xf[j] += 0.25 * np.sign(hm[j, y, x + 1] - hm[j, y, x - 1])
        if 0 < y < hh - 1:
            yf[j] += 0.25 * np.sign(hm[j, y + 1, x] - hm[j, y - 1, x])
    # Heatmap cell centres: pixel = (i + 0.5) * stride - 0.5.
    sx, sy = in_w / wh, in_h / hh
    return np.stack([(xf + 0.5) * sx - 0.5, (yf + 0.5) * sy - 0.5, conf], axis=1)


def decode_simcc(sx: np.ndarray, sy: np.ndarray, split: float) -> np.ndarray:
    """(17, Wx), (17, Wy) SimCC logits/probabilities -> (17, 3) [x, y, conf] in pose-input pixels."""
    ix, iy = sx.argmax(axis=1), sy.argmax(axis=1)
    k = np.arange(sx.shape[0])
    conf = np.minimum(sx[k, ix], sy[k, iy])
    return np.stack([ix / split, iy / split, conf], axis=1).astype(np.float64)


class TopDownDetector(Detector):
    name = "onnx-topdown"

    def __init__(self, detector_model, pose_model, cfg: TopDownConfig | None = None, *, threads: int = 2,
                 min_keypoint_score: float = 0.2, border_margin_px: float = 4.0, spin: bool = False,
                 runtime: str = "onnxruntime", precision: str = "f32"):
        self.cfg = cfg or TopDownConfig()
        self.min_keypoint_score, self.border_margin_px = float(min_keypoint_score), float(border_margin_px)
        self.det = open_onnx(detector_model, threads, spin, runtime, precision)
        self.pose = open_onnx(pose_model, threads, spin, runtime, precision)
        self.det_path, self.pose_path = str(detector_model), str(pose_model)
        di = self.det.get_inputs()[0]
        self.det_input_name = di.name
        self.det_wh = self.cfg.detector_input or _static_hw(di.shape, "detector", self.det_path)
        if self.det_wh is None:
            raise ModelError(f"{self.det_path}: detector input size is dynamic; set perception.onnx_topdown.detector_input")
        do = self.det.get_outputs()
        if len(do) != 1 or len(do[0].shape) != 3:
            raise ModelError(f"{self.det_path}: expected one YOLOX output [1, N, 5+C], got {[o.shape for o in do]}")
        pi = self.pose.get_inputs()[0]
        self.pose_input_name = pi.name
        self.pose_wh = self.cfg.pose_input or _static_hw(pi.shape, "pose", self.pose_path)
        if self.pose_wh is None:
            raise ModelError(f"{self.pose_path}: pose input size is dynamic; set perception.onnx_topdown.pose_input")
        po = self.pose.get_outputs()
        if len(po) == 1 and len(po[0].shape) == 4:
            self.kind = "heatmap"
        elif len(po) == 2 and all(len(o.shape) == 3 for o in po):
            self.kind = "simcc"
        else:
            raise ModelError(f"{self.pose_path}: pose output must be heatmaps [1,17,H,W] or SimCC "
                             f"[1,17,Wx] + [1,17,Wy], got {[o.shape for o in po]}")
        self.mean = np.array(self.cfg.mean, np.float32)
        self.std = np.array(self.cfg.std, np.float32)

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> "TopDownDetector":
        t = cfg.onnx_topdown
        if not t.detector_model or not t.pose_model:
            raise ModelError("detector 'onnx-topdown' needs perception.onnx_topdown.detector_model and pose_model")
        base = models_dir(cfg.models_dir)

        def resolve(p: str) -> Path:
            q = Path(p).expanduser()
            return q if q.is_absolute() else base / q

        return cls(resolve(t.detector_model), resolve(t.pose_model), t, threads=cfg.threads,
                   min_keypoint_score=cfg.min_keypoint_score, border_margin_px=cfg.border_margin_px,
                   spin=cfg.spin_threads, runtime=cfg.runtime, precision=cfg.precision)

    # -- stage 1 ---------------------------------------------------------------
    def detect_people(self, image_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Person boxes [x1,y1,x2,y2] (full frame) and scores, NMS'd, best first."""
        h, w = image_bgr.shape[:2]
        iw, ih = self.det_wh
        r = min(iw / w, ih / h)
        canvas = np.full((ih, iw, 3), 114, np.uint8)
        nw, nh = max(1, int(round(w * r))), max(1, int(round(h * r)))
        canvas[:nh, :nw] = cv2.resize(image_bgr, (nw, nh), interpolation=cv2.INTER_LINEAR)
        x = canvas.transpose(2, 0, 1)[None].astype(np.float32)
        out = self.det.run(None, {self.det_input_name: x})[0][0]
        c = self.cfg.person_class
        if out.shape[1] < 6 + c:
            raise ModelError(f"{self.det_path}: output rows have {out.shape[1]} values, no class {c}")
        score = out[:, 4] * out[:, 5 + c]
        keep = score >= self.cfg.min_person_score
        out, score = out[keep], score[keep]
        if len(out) == 0:
            return np.zeros((0, 4)), np.zeros(0)
        cx, cy, bw, bh = out[:, 0] / r, out[:, 1] / r, out[:, 2] / r, out[:, 3] / r
        boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
        boxes = np.array([clip_box(b, w, h) for b in boxes])
        idx = nms(boxes, score, self.cfg.nms_iou)
        return boxes[idx], score[idx]

    # -- stage 2 ---------------------------------------------------------------
    def pose_for_box(self, image_bgr: np.ndarray, box: np.ndarray) -> np.ndarray:
        """(17, 3) [u, v, conf] full-frame keypoints of the person in ``box`` (not yet sanitised)."""
        pw, ph = self.pose_wh
        a = box_affine(box, pw, ph, self.cfg.box_padding)
        crop = cv2.warpAffine(image_bgr, a, (pw, ph), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0))
        rgb = (cv2.cvtColor(crop, cv2.COLOR_BGR2RGB).astype(np.float32) - self.mean) / self.std
        outs = self.pose.run(None, {self.pose_input_name: rgb.transpose(2, 0, 1)[None]})
        if self.kind == "heatmap":
            kp = decode_heatmaps(outs[0][0], pw, ph)
        else:
            kp = decode_simcc(outs[0][0], outs[1][0], self.cfg.simcc_split_ratio)
        if kp.shape[0] != 17:
            raise ModelError(f"{self.pose_path}: {kp.shape[0]} keypoints, expected COCO-17")
        inv = cv2.invertAffineTransform(a)
        uv = kp[:, :2] @ inv[:, :2].T + inv[:, 2]
        return np.concatenate([uv, kp[:, 2:3]], axis=1)

    def detect(self, image_bgr: np.ndarray) -> list[Detection]:
        w, h = check_image(image_bgr)
        boxes, scores = self.detect_people(image_bgr)
        dets = []
        for b, s in zip(boxes, scores):
            if b[2] - b[0] < 2 or b[3] - b[1] < 2:
                continue
            kp = sanitize_keypoints(self.pose_for_box(image_bgr, b), w, h, self.min_keypoint_score,
                                    self.border_margin_px)
            dets.append(Detection(box=b, score=float(s), keypoints=kp))
        return dets
