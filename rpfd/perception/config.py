"""Profile section ``perception``: detector backend, model cache and appearance features.

Every key carries its default and a description (``rpfd profile --doc`` prints
them; ``docs/perception.md`` explains the choices and their measured cost).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from rpfd.config import Section


class MoveNetConfig(Section):
    """MoveNet MultiPose: boxes + COCO-17 joints of up to 6 people in one pass (on perception.runtime)."""

    model: str = Field("movenet-multipose", description="model name in the models dir (see `rpfd models list`)")
    input_size: int = Field(
        256, ge=96, le=1024,
        description="square network input, px, multiple of 32; the frame is padded to a square then resized. "
                    "192 is faster, loses small/far people; 320 finds more, costs ~1.6x")
    min_person_score: float = Field(
        0.15, ge=0.0, le=1.0,
        description="drop people whose MoveNet person score is lower (small/far people score 0.15-0.3, near ones 0.4-0.8)")
    nms_iou: float = Field(0.6, gt=0.0, le=1.0, description="suppress a person box overlapping a better one by more IoU")
    square_input: bool = Field(
        True, description="pad the frame to an input_size square (MoveNet's usual input); false = pad only to the "
                          "next multiple of 32: 256x160 instead of 256x256 for 16:9 (0.69x the inference measured), "
                          "256x192 for 4:3 (0.74x); the same people and joints (0.3-0.8 % of the box height apart), "
                          "person scores ~0.01 lower, so people at the score threshold (far, small) drop out")

    @field_validator("input_size")
    @classmethod
    def _mult32(cls, v: int) -> int:
        if v % 32:
            raise ValueError(f"input_size must be a multiple of 32 (MoveNet's stride), got {v}")
        return v


class TopDownConfig(Section):
    """Two-stage ONNX backend: any YOLOX-style person detector + any top-down pose model (heatmap or SimCC)."""

    detector_model: str | None = Field(None, description="person-detector ONNX path (absolute, or relative to the models dir)")
    pose_model: str | None = Field(None, description="top-down pose ONNX path (absolute, or relative to the models dir)")
    detector_input: tuple[int, int] | None = Field(
        None, description="detector input (width, height), px; None = read from the model")
    pose_input: tuple[int, int] | None = Field(
        None, description="pose input (width, height), px; None = read from the model")
    min_person_score: float = Field(0.3, ge=0.0, le=1.0, description="drop person boxes with a lower objectness x class score")
    nms_iou: float = Field(0.5, gt=0.0, le=1.0, description="IoU of non-maximum suppression of person boxes")
    person_class: int = Field(0, ge=0, description="class index of 'person' in the detector's output")
    box_padding: float = Field(1.25, ge=1.0, le=2.0, description="person box scale before cropping for the pose model")
    mean: tuple[float, float, float] = Field((123.675, 116.28, 103.53), description="pose input mean, RGB (ImageNet)")
    std: tuple[float, float, float] = Field((58.395, 57.12, 57.375), description="pose input std, RGB (ImageNet)")
    simcc_split_ratio: float = Field(2.0, gt=0.0, description="SimCC bins per input pixel (RTMPose: 2.0)")


class AppearanceConfig(Section):
    """Per-person appearance vector from joint-guided torso and leg regions (identification input)."""

    backend: Literal["hsv", "mobilenet", "hsv+mobilenet", "none"] = Field(
        "hsv", description="hsv = colour histograms (default, measured better on vtest.avi and ~20x cheaper); "
                           "mobilenet = MobileNetV2 ImageNet embedding of the person box (needs the weights "
                           "from `rpfd models fetch` and torch); hsv+mobilenet = both concatenated; none = no feature")
    hue_bins: int = Field(16, ge=4, le=90, description="hue bins of the H-S histogram")
    sat_bins: int = Field(4, ge=1, le=32, description="saturation bins of the H-S histogram")
    gray_bins: int = Field(4, ge=1, le=32, description="value bins for low-saturation (grey) pixels, whose hue is noise")
    min_saturation: int = Field(40, ge=0, le=255, description="pixels below this saturation count as grey")
    min_region_px: int = Field(40, ge=1, description="a region with fewer pixels contributes zeros (unseen)")
    cnn_input: tuple[int, int] = Field((64, 128), description="mobilenet crop size (width, height), px")
    threads: int = Field(1, ge=1, le=64, description="torch threads of the mobilenet backend")


class LegsConfig(Section):
    """Close-range path: the depth camera's view at leg height, used when the target is close or lost near the robot."""

    enabled: bool = Field(
        False, description="make a leg-height depth scan from the depth stream (needs depth: source.realsense.depth, "
                           "or the simulated pixel world) and let the tracker locate close people from it")
    active_range_m: float = Field(
        4.0, gt=0, description="the scan is made only while the target's estimate is nearer than this, or it was "
                               "lost less than lost_hold_s ago nearer than this (the cost is spent only then): up to "
                               "max_range_m the measured range of the legs also fixes the person's scale "
                               "(tracker.prior.depth_views)")
    lost_hold_s: float = Field(3.0, ge=0, description="see active_range_m, s")
    scan_while_moving: bool = Field(
        False, description="also make the scan on every frame while the robot moves (its odometry between the last "
                           "two frames faster than 0.02 m/s), wherever the target is, and while the last scan showed an "
                           "obstacle (a robot the depth stop has stopped keeps looking at what stopped it): the "
                           "controller's depth stop (controller.depth_stop) needs it to see what is in the robot's "
                           "path (~1.5 ms a frame)")
    min_height_m: float = Field(
        0.08, ge=0, description="lowest point of the leg band above the ground, m (below: the floor, its depth noise)")
    max_height_m: float = Field(
        1.0, gt=0, description="highest point of the leg band, m (about the hips: at 0.5-1 m the camera sees no higher)")
    max_range_m: float = Field(
        4.0, gt=0, description="reach of the scan on the ground, m (stereo depth error grows as range squared: a "
                               "D435's ~2 % at 4 m, 8 cm, still fixes a person's scale better than a low camera's "
                               "image rows there)")
    bin_deg: float = Field(0.5, gt=0, le=10, description="bearing bin of the scan, deg")
    step_px: int | None = Field(
        None, ge=1, le=32, description="use every step_px-th depth pixel in u and v (cost ~ 1/step^2); null = the "
                                       "pixels one bearing bin apart (fx * bin_deg in rad: 5 px at 640x480, 8 at 1280x720)")
    support: int = Field(
        3, ge=1, le=16, description="a bin's range is its support-th nearest pixel: fewer pixels nearer are taken "
                                    "for flying pixels at depth edges")


class PerceptionConfig(Section):
    """Perception: detector backend, model cache and appearance features."""

    detector: str = Field(
        "movenet", description="detector backend by name: built-in movenet | onnx-topdown, or a plug-in "
                               "registered under the entry point group rpfd.detectors")
    models_dir: str | None = Field(
        None, description="model cache; None = $RPFD_MODELS_DIR, else $XDG_CACHE_HOME/rpfd/models (~/.cache/rpfd/models)")
    runtime: Literal["openvino", "onnxruntime"] = Field(
        "openvino", description="inference runtime of the ONNX models: openvino (measured ~1.4x faster than "
                                "onnxruntime on MoveNet at f32, same outputs) or onnxruntime")
    precision: Literal["f32", "bf16"] = Field(
        "bf16", description="openvino inference precision: f32 = the model's own results; bf16 = ~2x faster on "
                           "CPUs with AMX/AVX512-BF16 (joints move ~1 % of the box height, a few more/fewer "
                           "weak detections; f32 where the CPU has no bf16)")
    threads: int = Field(2, ge=1, le=64, description="inference threads (one per core is best)")
    spin_threads: bool = Field(
        False, description="let ONNX Runtime's threads busy-wait between ops: a little faster on an idle CPU, "
                           "much slower (and CPU-hungry) when tracking/control/logging share the cores")
    min_keypoint_score: float = Field(
        0.2, ge=0.0, le=1.0, description="joints below this confidence come out as [0, 0, 0] (not seen)")
    border_margin_px: float = Field(
        4.0, ge=0.0, description="joints placed outside the image, in the square padding or within this many px "
                                 "of the border come out as [0, 0, 0]: the model guesses there, it does not see")
    movenet: MoveNetConfig = Field(default_factory=MoveNetConfig, description="movenet backend")
    onnx_topdown: TopDownConfig = Field(default_factory=TopDownConfig, description="onnx-topdown backend")
    appearance: AppearanceConfig = Field(default_factory=AppearanceConfig, description="appearance features")
    legs: LegsConfig = Field(default_factory=LegsConfig, description=LegsConfig.__doc__)
