"""Typed messages passed between the pipeline stages.

Frames (REP-103): ``base_link`` x forward, y left, z up; ``odom`` fixed to the
world where the daemon started; camera optical frame x right, y down, z forward.
Keypoints are COCO-17, ``[u, v, confidence]`` in full-frame pixels, ``[0, 0, 0]``
meaning "not seen".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

COCO17 = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)
KP = {name: i for i, name in enumerate(COCO17)}

#: The regions of an appearance vector that were seen: region name -> [start, stop) of its block.
FeatureParts = dict[str, tuple[int, int]]


@dataclass
class Detection:
    """One person seen in one image (perception output, tracking input).

    box: [x1, y1, x2, y2] pixels; keypoints: (17, 3) [u, v, conf];
    feature: optional appearance vector (identification input);
    parts: the body regions the feature describes and were *seen*, each with its block
    ``[start, stop)`` of ``feature`` (e.g. ``{"torso": (0, 68), "legs": (68, 136)}``); a region
    not seen (out of the image, joints missing) is absent. ``None``: one vector of the whole
    person (or a feature without a layout), compared as a whole.
    """

    box: np.ndarray
    score: float
    keypoints: np.ndarray
    feature: np.ndarray | None = None
    parts: FeatureParts | None = None

    @property
    def center_u(self) -> float:
        return 0.5 * float(self.box[0] + self.box[2])

    @property
    def width(self) -> float:
        return float(self.box[2] - self.box[0])


@dataclass
class Pose2D:
    """Planar pose of base_link in odom (m, m, rad)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def to_odom(self, x: float, y: float) -> tuple[float, float]:
        """A point given in base_link -> odom."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * x - s * y, self.y + s * x + c * y

    def to_base(self, x: float, y: float) -> tuple[float, float]:
        """A point given in odom -> base_link."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.x, y - self.y
        return c * dx + s * dy, -s * dx + c * dy

    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s], [s, c]])


@dataclass
class DepthScan:
    """What the depth camera sees at leg height, as a planar scan (a laser at knee height would see
    the same): per bearing bin the nearest surface between two heights above the ground, in
    base_link at the frame's time (made by :mod:`rpfd.perception.depth_scan`).

    points: (n, 2) x, y in base_link, m (bins without a return have no point);
    max_range: the scan's reach, m (no point farther away means "not looked at", not "free").
    """

    points: np.ndarray
    max_range: float


@dataclass
class FrameObservations:
    """All detections of one image, with the robot's odometry when known."""

    t: float
    detections: list[Detection]
    odom: Pose2D | None = None
    target: int | None = None  # index into detections naming the person to follow
    image_size: tuple[int, int] | None = None  # (width, height)
    scan: DepthScan | None = None  # leg-height depth scan (close-range path), when made
    # The close-range path wanted this frame's scan but the frame came without a depth image (colour and
    # depth reach the host separately): the depth stop then holds the last scan's obstacles, see
    # tracker.obstacles.hold_s.
    depth_missing: bool = False


BODY_KEYS = ("stature", "neck", "hip", "knee", "ankle", "width", "toe", "heel")


@dataclass
class BodyModel:
    """A tracked person's body as the tracker has fitted it so far (paper eq. 1, extended): stature (the
    head top), standing heights above the ground of the neck (shoulders), hip, knee and ankle bone, the
    width with the arms (eq. 6), the foot's reach in front of / behind the ankle; each with its std. m."""

    values: dict[str, float]
    stds: dict[str, float]


@dataclass
class Track:
    """A tracked person (tracking output). Position/velocity in odom."""

    track_id: int
    x: float
    y: float
    vx: float
    vy: float
    cov: np.ndarray  # 2x2 position covariance, odom
    confirmed: bool
    hits: int
    misses: int
    box: np.ndarray | None = None  # last associated detection box [x1,y1,x2,y2]
    detection_index: int | None = None  # index of the detection associated this frame
    feature: np.ndarray | None = None  # appearance vector of that detection
    keypoints: np.ndarray | None = None  # keypoints of that detection
    body: BodyModel | None = None  # the person's fitted body (visible-joint tracker)
    parts: FeatureParts | None = None  # regions of that feature seen (Detection.parts)


@dataclass
class TargetEstimate:
    """The person to follow, in base_link at the frame's time (identification output).

    ``state``: ``initial``, ``training``, ``tracking``, ``occluded`` (the target's track is not
    seen on this frame and is coasting: ``x, y, vx, vy, cov`` are the tracker's prediction, the
    covariance growing while it stays unseen), ``lost`` or ``re-identifying``.
    """

    t: float
    track_id: int | None
    x: float | None = None
    y: float | None = None
    vx: float | None = None
    vy: float | None = None
    cov: np.ndarray | None = None
    box: np.ndarray | None = None
    state: str = "initial"
    confidence: float = 0.0

    @property
    def found(self) -> bool:
        return self.track_id is not None and self.x is not None

    @property
    def occluded(self) -> bool:
        """Found but not seen on this frame: the position is a prediction (see ``state``)."""
        return self.found and self.state == "occluded"


@dataclass
class Bystander:
    """Another tracked person (not the target), in base_link at the frame's time, like
    :class:`TargetEstimate`: the controller keeps clear of them (``vx, vy`` = their ground
    velocity in base_link axes)."""

    t: float
    track_id: int
    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0


@dataclass
class Obstacle:
    """Something near in the leg-height depth scan that no track owns (tracking output, for the
    controller's depth stop): a passer-by's legs the image detector does not see (out of view a moment
    ago, merged into another person's box, too close for the detector), a chair, a wall. In base_link at
    the frame's time ``t``.

    ``x, y``: its point nearest the robot (base_link origin), m; ``cx, cy``: its centroid, m;
    ``width``: the distance between its two ends, m; ``points``: scan points (bearing bins) in it;
    ``kind``: ``legs`` (about a leg's or a pair of legs' width) or ``surface``; ``vx, vy``: its ground
    velocity in base_link axes (as :class:`Bystander`), from its centroid's motion since the previous
    frame's scan (0 when it was not seen then).
    """

    t: float
    x: float
    y: float
    cx: float = 0.0
    cy: float = 0.0
    width: float = 0.0
    points: int = 0
    kind: str = "surface"
    vx: float = 0.0
    vy: float = 0.0


@dataclass
class Twist:
    """Body velocity command in base_link: vx, vy (m/s), wz (rad/s)."""

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    @staticmethod
    def zero() -> "Twist":
        return Twist()


@dataclass
class Odometry:
    """Wheel odometry from a driver: pose in odom and body twist."""

    t: float
    pose: Pose2D = field(default_factory=Pose2D)
    twist: Twist = field(default_factory=Twist)
