"""``movenet`` backend: MoveNet MultiPose Lightning on OpenVINO or ONNX Runtime (the default detector).

One pass gives up to 6 people. The frame (W x H) is resized, aspect kept, so that its
longer side is S (``perception.movenet.input_size``, a multiple of 32), into the corner of
the input, padded black at the right/bottom up to the next multiple of 32 (or to S x S with
``movenet.square_input``), and fed as int32 RGB [1, Hi, Wi, 3]. Output [1, 6, 56] per person:
17 x (y_n, x_n, score), then box (ymin, xmin, ymax, xmax) normalised, then the
person score.

Joints landing in the padding, outside the frame or within
``perception.border_margin_px`` of its border are emitted as [0, 0, 0]
(:func:`rpfd.perception.base.sanitize_keypoints`): MoveNet extrapolates a
plausible body beyond a cut, which the tracker must not take as a seen joint.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from rpfd.perception.base import Detector, ModelError, check_image, clip_box, nms, sanitize_keypoints
from rpfd.perception.config import PerceptionConfig
from rpfd.perception.models import model_path, open_onnx
from rpfd.types import Detection


class MoveNetDetector(Detector):
    name = "movenet"

    def __init__(self, model_file, *, input_size: int = 256, threads: int = 2, min_person_score: float = 0.15,
                 nms_iou: float = 0.6, min_keypoint_score: float = 0.2, border_margin_px: float = 4.0,
                 spin: bool = False, runtime: str = "onnxruntime", precision: str = "f32", square: bool = True):
        if input_size % 32:
            raise ValueError(f"input_size must be a multiple of 32, got {input_size}")
        self.model_file = str(model_file)
        self.session = open_onnx(model_file, threads, spin, runtime, precision)
        inp = self.session.get_inputs()[0]
        out = self.session.get_outputs()[0]
        if inp.type != "tensor(int32)" or len(inp.shape) != 4 or out.shape[-1:] != [56]:
            raise ModelError(f"{model_file}: not a MoveNet MultiPose model (input {inp.shape} {inp.type}, "
                             f"output {out.shape}; expected int32 [1,H,W,3] -> [1,6,56])")
        self.input_name = inp.name
        self.input_size = int(input_size)
        self.square = bool(square)
        if not self.square and len(inp.shape) == 4 and all(isinstance(d, int) for d in inp.shape[1:3]):
            self.square = True  # a model with a fixed input shape takes only that
        self.min_person_score = float(min_person_score)
        self.nms_iou = float(nms_iou)
        self.min_keypoint_score = float(min_keypoint_score)
        self.border_margin_px = float(border_margin_px)
        self._square: np.ndarray | None = None  # reused padding buffer
        self.last_infer_s: float | None = None  # the last detect()'s network inference alone, s

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> "MoveNetDetector":
        m = cfg.movenet
        return cls(model_path(m.model, cfg.models_dir), input_size=m.input_size, threads=cfg.threads,
                   min_person_score=m.min_person_score, nms_iou=m.nms_iou,
                   min_keypoint_score=cfg.min_keypoint_score, border_margin_px=cfg.border_margin_px,
                   spin=cfg.spin_threads, runtime=cfg.runtime, precision=cfg.precision, square=m.square_input)

    def input_shape(self, width: int, height: int) -> tuple[int, int, int, int]:
        """(input H, input W, resized h, resized w) for a frame: the longer side becomes S, the other is
        padded only up to the next multiple of 32 (``square``: up to S)."""
        s = self.input_size
        m = max(height, width)
        nw, nh = max(1, round(width * s / m)), max(1, round(height * s / m))
        if self.square:
            return s, s, nh, nw
        return -(-nh // 32) * 32, -(-nw // 32) * 32, nh, nw

    def preprocess(self, image_bgr: np.ndarray) -> tuple[np.ndarray, tuple[float, float]]:
        """Frame -> int32 RGB [1, Hi, Wi, 3] and the (x, y) factors mapping normalised outputs to pixels.

        The frame is resized so that its longer side is S (aspect kept) into the top-left corner
        of the input, the rest black. The input is S x S (``square``, as MoveNet is usually fed)
        or only as large as the frame needs, each side a multiple of 32 (the network is fully
        convolutional; a 16:9 frame then costs 256 x 160 instead of 256 x 256: ~0.6x the inference,
        the same people and joints). Only the frame is resampled, never the padding, and each axis
        keeps its own exact scale, kx = Wi * W / w', ky = Hi * H / h' (u = x_n kx, v = y_n ky, with
        w' x h' the resized frame and (x_n, y_n) normalised to the input).
        """
        h, w = image_bgr.shape[:2]
        hi, wi, nh, nw = self.input_shape(w, h)
        # INTER_AREA: proper anti-aliasing when shrinking 2-5x keeps thin limbs visible.
        small = cv2.resize(image_bgr, (nw, nh), interpolation=cv2.INTER_AREA)
        if self._square is None or self._square.shape[:2] != (hi, wi):
            self._square = np.zeros((hi, wi, 3), np.int32)
        buf = self._square
        buf[nh:, :] = 0
        buf[:, nw:] = 0
        buf[:nh, :nw] = cv2.cvtColor(small, cv2.COLOR_BGR2RGB)
        return buf[None], (wi * w / nw, hi * h / nh)

    def decode(self, raw: np.ndarray, width: int, height: int, scale: tuple[float, float]) -> list[Detection]:
        """[6, 56] normalised rows -> detections in full-frame pixels (u = x_n kx, v = y_n ky), NMS'd."""
        kx, ky = scale
        rows = raw.reshape(-1, 56)
        rows = rows[rows[:, 55] >= self.min_person_score]
        if len(rows) == 0:
            return []
        boxes = np.stack([rows[:, 52] * kx, rows[:, 51] * ky, rows[:, 54] * kx, rows[:, 53] * ky], axis=1)
        boxes = np.array([clip_box(b, width, height) for b in boxes])
        scores = rows[:, 55]
        dets = []
        for i in nms(boxes, scores, self.nms_iou):
            k = rows[i, :51].reshape(17, 3)
            kp = np.stack([k[:, 1] * kx, k[:, 0] * ky, k[:, 2]], axis=1)  # (y, x, s) -> (u, v, c)
            kp = sanitize_keypoints(kp, width, height, self.min_keypoint_score, self.border_margin_px)
            b = boxes[i]
            if b[2] - b[0] < 2 or b[3] - b[1] < 2:  # the whole box fell into the padding
                continue
            dets.append(Detection(box=b, score=float(scores[i]), keypoints=kp))
        return dets

    def detect(self, image_bgr: np.ndarray) -> list[Detection]:
        width, height = check_image(image_bgr)
        x, scale = self.preprocess(image_bgr)
        t0 = time.monotonic()
        raw = self.session.run(None, {self.input_name: x})[0]
        self.last_infer_s = time.monotonic() - t0
        return self.decode(raw[0], width, height, scale)
