"""``movenet`` backend: MoveNet MultiPose Lightning on ONNX Runtime (the default detector).

One pass gives up to 6 people. The frame (W x H) is padded at the right/bottom to
an m x m square, m = max(W, H), so that the aspect ratio is kept and the
normalised outputs map back to pixels by one scale: u = x_n * m, v = y_n * m.
It is then resized to S x S (S = ``perception.movenet.input_size``, a multiple
of 32) and fed as int32 RGB [1, S, S, 3]. Output [1, 6, 56] per person:
17 x (y_n, x_n, score), then box (ymin, xmin, ymax, xmax) normalised, then the
person score.

Joints landing in the padding, outside the frame or within
``perception.border_margin_px`` of its border are emitted as [0, 0, 0]
(:func:`rpfd.perception.base.sanitize_keypoints`): MoveNet extrapolates a
plausible body beyond a cut, which the tracker must not take as a seen joint.
"""

from __future__ import annotations

import cv2
import numpy as np

from rpfd.perception.base import Detector, ModelError, check_image, clip_box, nms, sanitize_keypoints
from rpfd.perception.config import PerceptionConfig
from rpfd.perception.models import model_path, open_onnx
from rpfd.types import Detection


class MoveNetDetector(Detector):
    name = "movenet"

    def __init__(self, model_file, *, input_size: int = 256, threads: int = 2, min_person_score: float = 0.15,
                 nms_iou: float = 0.6, min_keypoint_score: float = 0.15, border_margin_px: float = 4.0):
        if input_size % 32:
            raise ValueError(f"input_size must be a multiple of 32, got {input_size}")
        self.model_file = str(model_file)
        self.session = open_onnx(model_file, threads)
        inp = self.session.get_inputs()[0]
        out = self.session.get_outputs()[0]
        if inp.type != "tensor(int32)" or len(inp.shape) != 4 or out.shape[-1:] != [56]:
            raise ModelError(f"{model_file}: not a MoveNet MultiPose model (input {inp.shape} {inp.type}, "
                             f"output {out.shape}; expected int32 [1,H,W,3] -> [1,6,56])")
        self.input_name = inp.name
        self.input_size = int(input_size)
        self.min_person_score = float(min_person_score)
        self.nms_iou = float(nms_iou)
        self.min_keypoint_score = float(min_keypoint_score)
        self.border_margin_px = float(border_margin_px)
        self._square: np.ndarray | None = None  # reused padding buffer

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> "MoveNetDetector":
        m = cfg.movenet
        return cls(model_path(m.model, cfg.models_dir), input_size=m.input_size, threads=cfg.threads,
                   min_person_score=m.min_person_score, nms_iou=m.nms_iou,
                   min_keypoint_score=cfg.min_keypoint_score, border_margin_px=cfg.border_margin_px)

    def preprocess(self, image_bgr: np.ndarray) -> tuple[np.ndarray, int]:
        """Pad right/bottom to a square (black), resize to S x S, BGR -> RGB int32. Returns (tensor, m)."""
        h, w = image_bgr.shape[:2]
        m = max(h, w)
        if self._square is None or self._square.shape[0] != m:
            self._square = np.zeros((m, m, 3), np.uint8)
        else:
            self._square[h:, :] = 0
            self._square[:, w:] = 0
        self._square[:h, :w] = image_bgr
        # INTER_AREA when shrinking a lot keeps thin limbs (anti-aliasing); it costs ~1 ms more at 1280x720.
        small = cv2.resize(self._square, (self.input_size, self.input_size), interpolation=cv2.INTER_AREA)
        rgb = cv2.cvtColor(small, cv2.COLOR_BGR2RGB)
        return rgb[None].astype(np.int32), m

    def decode(self, raw: np.ndarray, width: int, height: int, m: int) -> list[Detection]:
        """[6, 56] normalised rows -> detections in full-frame pixels, thresholded and NMS'd."""
        rows = raw.reshape(-1, 56)
        rows = rows[rows[:, 55] >= self.min_person_score]
        if len(rows) == 0:
            return []
        boxes = np.stack([rows[:, 52], rows[:, 51], rows[:, 54], rows[:, 53]], axis=1) * m  # x1 y1 x2 y2
        boxes = np.array([clip_box(b, width, height) for b in boxes])
        scores = rows[:, 55]
        dets = []
        for i in nms(boxes, scores, self.nms_iou):
            k = rows[i, :51].reshape(17, 3)
            kp = np.stack([k[:, 1] * m, k[:, 0] * m, k[:, 2]], axis=1)  # (y, x, s) -> (u, v, c)
            kp = sanitize_keypoints(kp, width, height, self.min_keypoint_score, self.border_margin_px)
            b = boxes[i]
            if b[2] - b[0] < 2 or b[3] - b[1] < 2:  # the whole box fell into the padding
                continue
            dets.append(Detection(box=b, score=float(scores[i]), keypoints=kp))
        return dets

    def detect(self, image_bgr: np.ndarray) -> list[Detection]:
        width, height = check_image(image_bgr)
        x, m = self.preprocess(image_bgr)
        raw = self.session.run(None, {self.input_name: x})[0]
        return self.decode(raw[0], width, height, m)
