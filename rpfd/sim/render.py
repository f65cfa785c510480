"""Simulated pose detector: people in the world -> the detections a camera would give.

For each person (body model :mod:`rpfd.sim.body`) at the true robot pose:

1. the 3D joints and the silhouette outline go base_link -> optical frame ->
   pixels through :class:`rpfd.geometry.CameraModel` (g(), sec. III-B), the outline
   clipped at a near plane so that a person beside the lens cannot wrap round;
2. silhouettes are rasterised nearest first into a label image (at ``raster_scale``
   of the full resolution), so that each pixel belongs to the nearest person:
   the visible part of a person is what nearer people and static obstacles
   (:class:`Obstacle`, vertical panels: tables, counters, crates) leave uncovered,
   and the image border cuts it as a real camera does;
3. a detection is reported when enough of the person is visible (area, share not
   occluded, number of joints seen), its box = the visible (clipped) extent of
   the silhouette with noise on every edge not lying on the image border (a low
   camera close to a person gives a box cut at the top, a chest camera one cut
   at the bottom: then the box bottom does not mark the feet); other detector
   conventions (``RenderNoise.box_convention``, ``box_bias_rel``): the keypoints'
   extent plus a margin, as boxes derived from pose annotations are, and a
   systematic bias of each edge;
4. keypoints: joints outside the image or within ``border_px`` of its edge, or
   behind a nearer person, are ``[0, 0, 0]``; the others get pixel noise growing
   with the person's image size (per joint in proportion to COCO's keypoint
   sigmas: hips noisiest, head least), random misses, outliers and left/right swaps;
5. a score from the visible share, an appearance vector (mixed with the main
   occluder's when partly hidden, as a crop-based embedding is), and sometimes
   false-positive detections; finally the detections are shuffled (a detector
   keeps no identity order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from typing import TYPE_CHECKING, Literal

from pydantic import Field

from rpfd.config import Section
from rpfd.geometry import CameraModel
from rpfd.sim.body import silhouette
from rpfd.sim.people import Person
from rpfd.types import COCO17, Detection, FrameObservations, Pose2D

if TYPE_CHECKING:
    from rpfd.sim.depth import LegScanSim

_LR_PAIRS = [(1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16)]
# Per-keypoint spread of COCO's keypoint annotations (the OKS sigmas, Lin et al. 2014), relative
# to the shoulders': where a joint is hard to place (hips under clothing) detectors err more.
_COCO_SIGMAS = np.array([.026, .025, .025, .035, .035, .079, .079, .072, .072, .062, .062,
                         .107, .107, .087, .087, .089, .089])
JOINT_NOISE_FACTOR = _COCO_SIGMAS / 0.079


class RenderNoise(Section):
    """Noise and failure model of the simulated pose detector."""

    kp_sigma_px: float = Field(1.5, ge=0, description="keypoint pixel noise std, constant part, px")
    kp_sigma_rel: float = Field(0.008, ge=0, description="keypoint noise std per px of visible box height, "
                                "shoulders; other joints scaled by COCO's per-keypoint sigmas (hips x1.35)")
    p_joint_miss: float = Field(0.05, ge=0, le=1, description="probability a visible joint is not reported")
    p_outlier: float = Field(0.02, ge=0, le=1, description="probability a reported joint is an outlier")
    outlier_rel: float = Field(0.15, ge=0, description="outlier displacement std per px of box height")
    p_swap: float = Field(0.01, ge=0, le=1, description="probability a detection has its left/right joints swapped")
    box_sigma_px: float = Field(1.0, ge=0, description="box edge noise std, constant part, px")
    box_sigma_rel: float = Field(0.02, ge=0, description="box edge noise std per px of box size")
    p_det_miss: float = Field(0.02, ge=0, le=1, description="probability a visible person is not detected")
    fp_rate: float = Field(0.05, ge=0, description="mean number of false-positive detections per frame")
    max_occluded: float = Field(0.7, ge=0, le=1, description="drop a detection when this share of its in-image silhouette is hidden")
    min_area_px: float = Field(300.0, ge=0, description="drop a detection whose visible silhouette is smaller, px^2")
    min_keypoints: int = Field(3, ge=0, le=17, description="drop a detection with fewer visible joints")
    border_px: float = Field(2.0, ge=0, description="keypoints this close to the image edge are dropped")
    raster_scale: float = Field(0.5, gt=0, le=1, description="resolution of the occlusion raster relative to the image")
    occluder_mix: float = Field(0.5, ge=0, le=1, description="appearance mixed with the occluder's, times the hidden share")
    box_convention: Literal["silhouette", "joints"] = Field(
        "silhouette", description="what the detector's box encloses: the silhouette's extent (head top to the "
        "nearest sole), or the keypoints' extent widened by box_joint_margin (boxes made from pose annotations)")
    box_joint_margin: tuple[float, float, float, float] = Field(
        (0.10, 0.10, 0.10, 0.10), description="'joints' boxes: margin added to the keypoints' extent on the left, top, "
        "right and bottom, as fractions of that extent's height")
    box_bias_rel: tuple[float, float, float, float] = Field(
        (0.0, 0.0, 0.0, 0.0), description="systematic outward shift of the left, top, right, bottom box edges, as "
        "fractions of the box height (a detector's bias; negative = inward); edges on the image border stay there")

    @classmethod
    def none(cls) -> "RenderNoise":
        """A perfect detector (for geometry tests)."""
        return cls(kp_sigma_px=0, kp_sigma_rel=0, p_joint_miss=0, p_outlier=0, p_swap=0, box_sigma_px=0,
                   box_sigma_rel=0, p_det_miss=0, fp_rate=0, occluder_mix=0)


class Obstacle(Section):
    """A static occluder: a vertical panel (table, counter, crates) standing on the ground
    between (x1, y1) and (x2, y2) in the world (odom) frame, ``height`` m tall. It hides
    whatever lies behind it; it is never detected."""

    x1: float = Field(..., description="one end on the ground, world x, m")
    y1: float = Field(..., description="one end on the ground, world y, m")
    x2: float = Field(..., description="other end, world x, m")
    y2: float = Field(..., description="other end, world y, m")
    height: float = Field(..., gt=0, le=5, description="m")


@dataclass
class PersonView:
    """What the camera saw of one person in one frame (the simulator's truth)."""

    person_id: int
    base_xy: tuple[float, float]  # ground position in base_link, m
    full_box: np.ndarray | None  # whole silhouette (occluders ignored), clipped to the image; None if out of view
    visible_box: np.ndarray | None  # the part not hidden by nearer people
    visible_fraction: float  # of the in-image silhouette, not hidden
    in_image_fraction: float  # of the whole silhouette, inside the image
    joints_px: np.ndarray  # (17, 2) exact projections (NaN behind the camera)
    joints_visible: np.ndarray  # (17,) in the image and not occluded
    detection_index: int | None = None
    # Ground point under the silhouette's lowest pixel (the nearest sole), this much nearer the
    # robot than the person location, m; None when the image border cuts the feet.
    sole_offset: float | None = None


@dataclass
class RenderResult:
    frame: FrameObservations
    person_ids: list[int]  # per detection: person id, -1 for a false positive
    views: dict[int, PersonView] = field(default_factory=dict)


def world_to_base(points: np.ndarray, pose: Pose2D) -> np.ndarray:
    """Odom/world points (..., 3) -> base_link at robot pose ``pose``."""
    p = np.array(points, dtype=float, copy=True)
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx, dy = p[..., 0] - pose.x, p[..., 1] - pose.y
    p[..., 0] = c * dx + s * dy
    p[..., 1] = -s * dx + c * dy
    return p


def _clip_near(poly_cam: np.ndarray, z_near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a closed polygon (n, 3), optical frame, to z >= z_near."""
    out = []
    n = len(poly_cam)
    for i in range(n):
        a, b = poly_cam[i], poly_cam[(i + 1) % n]
        ina, inb = a[2] >= z_near, b[2] >= z_near
        if ina:
            out.append(a)
        if ina != inb:
            s = (z_near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


def _clip_rect(poly: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a closed 2D polygon (n, 2) to the rectangle [x0, x1] x [y0, y1]."""
    pts = np.asarray(poly, dtype=float)
    for axis, bound, keep_ge in ((0, x0, True), (0, x1, False), (1, y0, True), (1, y1, False)):
        if len(pts) == 0:
            break
        out = []
        for i in range(len(pts)):
            a, b = pts[i], pts[(i + 1) % len(pts)]
            ina = a[axis] >= bound if keep_ge else a[axis] <= bound
            inb = b[axis] >= bound if keep_ge else b[axis] <= bound
            if ina:
                out.append(a)
            if ina != inb:
                s = (bound - a[axis]) / (b[axis] - a[axis])
                out.append(a + s * (b - a))
        pts = np.array(out) if out else np.zeros((0, 2))
    return pts


def _exact_extent(polys: list[np.ndarray], w: int, h: int) -> np.ndarray | None:
    """Bounding box of the union of polygons (px) within the image [0, w-1] x [0, h-1]."""
    pts = [c for c in (_clip_rect(p, 0.0, 0.0, w - 1.0, h - 1.0) for p in polys if len(p) >= 3) if len(c)]
    if not pts:
        return None
    a = np.concatenate(pts)
    return np.array([a[:, 0].min(), a[:, 1].min(), a[:, 0].max(), a[:, 1].max()])


def _edge_noise(box: np.ndarray, w: int, h: int, rng: np.random.Generator, noise: RenderNoise) -> np.ndarray:
    """Jitter each box edge unless the image border cuts it (a detector box then sits on the border)."""
    b = box.astype(float).copy()
    bw, bh = b[2] - b[0], b[3] - b[1]
    sx = noise.box_sigma_px + noise.box_sigma_rel * bw
    sy = noise.box_sigma_px + noise.box_sigma_rel * bh
    on_border = [b[0] <= 0.5, b[1] <= 0.5, b[2] >= w - 1.5, b[3] >= h - 1.5]
    for i, sig in enumerate((sx, sy, sx, sy)):
        if not on_border[i] and sig > 0:
            b[i] += rng.normal(0.0, sig)
    b[[0, 2]] = np.clip(b[[0, 2]], 0, w - 1)
    b[[1, 3]] = np.clip(b[[1, 3]], 0, h - 1)
    if b[2] - b[0] < 2:
        b[2] = min(w - 1, b[0] + 2)
    if b[3] - b[1] < 2:
        b[3] = min(h - 1, b[1] + 2)
    return b


def _convention_box(vis_box: np.ndarray, full_box: np.ndarray, jpx: np.ndarray, w: int, h: int,
                    noise: RenderNoise) -> np.ndarray:
    """The detector's box before noise: the visible silhouette box, or (``joints``) the keypoints'
    extent plus margins with the same edges cut as the silhouette's by occluders, then the bias."""
    b = vis_box.copy()
    if noise.box_convention == "joints":
        pts = jpx[np.isfinite(jpx).all(axis=1)]
        if len(pts):
            ext = np.array([pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max()])
            eh = ext[3] - ext[1]
            ml, mt, mr, mb = noise.box_joint_margin
            jb = ext + np.array([-ml, -mt, mr, mb]) * eh
            # An occluder (or the border) that cuts the silhouette's edge cuts this box's edge alike.
            jb += vis_box - full_box
            b = np.array([np.clip(jb[0], 0, w - 1), np.clip(jb[1], 0, h - 1),
                          np.clip(jb[2], 0, w - 1), np.clip(jb[3], 0, h - 1)])
            if b[2] - b[0] < 2 or b[3] - b[1] < 2:
                b = vis_box.copy()
    if any(noise.box_bias_rel):
        bh = b[3] - b[1]
        on_border = [b[0] <= 0.5, b[1] <= 0.5, b[2] >= w - 1.5, b[3] >= h - 1.5]
        for i, sign in enumerate((-1.0, -1.0, 1.0, 1.0)):
            if not on_border[i]:
                b[i] += sign * noise.box_bias_rel[i] * bh
        b[[0, 2]] = np.clip(b[[0, 2]], 0, w - 1)
        b[[1, 3]] = np.clip(b[[1, 3]], 0, h - 1)
    return b


def _sole_offset(camera: CameraModel, base_xy: tuple[float, float], bottom_v: float) -> float | None:
    """How much nearer the robot than the location the ground point at the box bottom lies, m."""
    if bottom_v >= camera.height - 1.5:
        return None  # the border cuts the feet
    g = camera.project_base(np.array([base_xy[0], base_xy[1], 0.0]))
    if not np.isfinite(g).all():
        return None
    X, ok = camera.locate_from_joint(np.array([g[0], bottom_v]), 0.0)
    if not bool(ok):
        return None
    return float(math.hypot(*base_xy) - math.hypot(X[0], X[1]))


def _false_positive(camera: CameraModel, rng: np.random.Generator, dim: int | None) -> Detection:
    """A spurious detection: a plausible box on clutter with a few low-confidence joints."""
    h = rng.uniform(40, 0.6 * camera.height)
    w = h * rng.uniform(0.25, 0.6)
    x1 = rng.uniform(0, camera.width - 1 - w)
    y1 = rng.uniform(0, camera.height - 1 - h)
    box = np.array([x1, y1, x1 + w, y1 + h])
    kp = np.zeros((17, 3))
    for j in rng.choice(17, size=int(rng.integers(3, 9)), replace=False):
        kp[j] = [rng.uniform(box[0], box[2]), rng.uniform(box[1], box[3]), rng.uniform(0.15, 0.5)]
    feat = None
    if dim:
        feat = rng.standard_normal(dim)
        feat /= np.linalg.norm(feat)
    return Detection(box=box, score=float(rng.uniform(0.2, 0.55)), keypoints=kp, feature=feat)


def _side(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    """Sign of p relative to the line a -> b (2D cross product)."""
    return float((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]))


def _obstacle_masks(camera: CameraModel, robot_pose: Pose2D, obstacles, rh: int, rw: int, sc: float):
    """Raster mask and base_link ground segment of every obstacle in view."""
    out = []
    for ob in obstacles or ():
        corners = np.array([[ob.x1, ob.y1, 0.0], [ob.x2, ob.y2, 0.0], [ob.x2, ob.y2, ob.height],
                            [ob.x1, ob.y1, ob.height]])
        base = world_to_base(corners, robot_pose)
        poly = _clip_near(camera.base_to_cam(base), 0.05)
        if len(poly) < 3:
            continue
        mask = np.zeros((rh, rw), dtype=np.uint8)
        px = np.clip(camera.project(poly) * 16.0 * sc, -1e6, 1e6).astype(np.int32)
        cv2.fillPoly(mask, [px], 1, lineType=cv2.LINE_8, shift=4)
        if mask.any():
            out.append((mask.astype(bool), base[0, :2], base[1, :2]))
    return out


def render_frame(camera: CameraModel, robot_pose: Pose2D, people: list[Person], t: float,
                 rng: np.random.Generator, noise: RenderNoise | None = None,
                 odom: Pose2D | None = None, obstacles: list[Obstacle] | None = None,
                 scanner: "LegScanSim | None" = None, scan_rng: np.random.Generator | None = None) -> RenderResult:
    """Render one frame; see the module docstring. ``robot_pose`` is the true pose in the world
    (odom) frame; ``odom`` (possibly noisy) is copied into the frame as the robot's own estimate;
    ``obstacles`` (world frame) hide the people behind them. With ``scanner`` the frame also gets the
    depth camera's leg-height scan of the same world (:mod:`rpfd.sim.depth`; noise from ``scan_rng``).
    """
    noise = noise or RenderNoise()
    W, H = camera.width, camera.height
    sc = noise.raster_scale
    rw, rh = max(1, int(round(W * sc))), max(1, int(round(H * sc)))
    cam_world = robot_pose.to_odom(camera.t_base[0], camera.t_base[1])

    # Geometry of every present person in the optical frame.
    items = []
    scan_people: list[tuple[np.ndarray, float]] = []  # (joints in base_link, width): the depth scan's bodies
    for p in people:
        st = p.state(t)
        if not st.present:
            continue
        outline, soles, joints = silhouette(st.x, st.y, st.heading, p.shape, st.phase, st.speed, cam_world)
        base_xy = tuple(world_to_base(np.array([st.x, st.y, 0.0]), robot_pose)[:2].tolist())
        o_cam = camera.base_to_cam(world_to_base(outline, robot_pose))
        s_cam = camera.base_to_cam(world_to_base(soles, robot_pose))
        j_base = world_to_base(joints, robot_pose)
        j_cam = camera.base_to_cam(j_base)
        depth = float(camera.base_to_cam(np.array([base_xy[0], base_xy[1], 0.53 * p.shape.stature]))[2])
        items.append((depth, p, base_xy, o_cam, s_cam, j_cam))
        scan_people.append((j_base, p.shape.width))
    items.sort(key=lambda it: it[0])

    label = np.full((rh, rw), -1, dtype=np.int16)
    obs_masks = _obstacle_masks(camera, robot_pose, obstacles, rh, rw, sc)
    cam_xy = camera.t_base[:2]
    views: dict[int, PersonView] = {}
    dets: list[Detection] = []
    ids: list[int] = []
    dim = None
    by_index = {}
    for order, (depth, p, base_xy, o_cam, s_cam, j_cam) in enumerate(items):
        by_index[order] = p
        jpx = camera.project(j_cam)
        poly = _clip_near(o_cam, 0.05)
        feet = s_cam[s_cam[:, 2] > 0.05]
        empty = PersonView(p.person_id, base_xy, None, None, 0.0, 0.0, jpx, np.zeros(17, bool))
        if len(poly) < 3:
            views[p.person_id] = empty
            continue
        ppx = camera.project(poly)
        if len(feet):
            # The feet region: hull of the outline's bottom and the soles (the box bottom is the nearest sole).
            bottom = ppx[np.argsort(-ppx[:, 1])[:2]]
            fpx = np.concatenate([bottom, camera.project(feet)], axis=0)
        else:
            fpx = np.zeros((0, 2))
        full_area = abs(float(cv2.contourArea(ppx.astype(np.float32))))
        # Rasterise with 4 fractional bits for sub-pixel accuracy.
        own = np.zeros((rh, rw), dtype=np.uint8)
        sh = 16.0 * sc
        lim = 1e6  # keep int32 coordinates finite for far off-screen vertices
        cv2.fillPoly(own, [np.clip(ppx * sh, -lim, lim).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
        if len(fpx) >= 3:
            hull = cv2.convexHull(np.clip(fpx * sh, -lim, lim).astype(np.int32))
            cv2.fillConvexPoly(own, hull, 1, lineType=cv2.LINE_8, shift=4)
        x0, y0, bw, bh = cv2.boundingRect(own)
        if bw == 0 or bh == 0:
            views[p.person_id] = empty
            continue
        roi = (slice(y0, y0 + bh), slice(x0, x0 + bw))
        own_r = own[roi].astype(bool)
        lab_r = label[roi]
        # Obstacles whose ground line separates this person from the camera stand in front of them.
        pxy = np.asarray(base_xy)
        behind = [m for m, a, b in obs_masks if _side(a, b, cam_xy) * _side(a, b, pxy) < 0]
        hidden = np.zeros((rh, rw), dtype=bool) if behind else None
        for m in behind:
            hidden |= m
        hid_r = (lab_r >= 0) if hidden is None else ((lab_r >= 0) | hidden[roi])
        occ_r = own_r & (lab_r >= 0)
        vis_r = own_r & ~hid_r
        area_in = int(own_r.sum())
        area_vis = int(vis_r.sum())
        occluders = lab_r[occ_r]  # people only (an obstacle has no appearance vector)
        # Joint visibility: inside the image (with border) and not behind a nearer person.
        in_img = camera.in_image(jpx, margin=noise.border_px) & (j_cam[:, 2] > 0.05)
        jvis = in_img.copy()
        for j in np.flatnonzero(in_img):
            rx = min(rw - 1, int(jpx[j, 0] * sc))
            ry = min(rh - 1, int(jpx[j, 1] * sc))
            if label[ry, rx] >= 0 or (hidden is not None and hidden[ry, rx]):
                jvis[j] = False
        lab_r[vis_r] = order  # this person now hides anything farther

        # The whole silhouette's extent in the image, exactly (polygon clipping, not the raster).
        hull_px = cv2.convexHull(fpx.astype(np.float32)).reshape(-1, 2) if len(fpx) >= 3 else np.zeros((0, 2))
        full_box = _exact_extent([ppx, hull_px], W, H)
        if full_box is None:  # only a raster sliver: fall back to the raster's extent
            full_box = (np.array([x0, y0, x0 + bw, y0 + bh], dtype=float) - 0.5) / sc
            full_box[[0, 2]] = np.clip(full_box[[0, 2]], 0, W - 1)
            full_box[[1, 3]] = np.clip(full_box[[1, 3]], 0, H - 1)
        vis_box = None
        if area_vis == area_in and area_vis > 0:
            vis_box = full_box.copy()  # nothing hidden: the exact extent
        elif area_vis > 0:
            # Raster pixel r is filled when the polygon covers its centre (OpenCV: centres at integer
            # coordinates), so filled pixels r0..r1 span r0 - 1/2 .. r1 + 1/2; +-1 px at half resolution.
            ys, xs = np.nonzero(vis_r)
            vis_box = (np.array([xs.min() + x0, ys.min() + y0, xs.max() + x0 + 1, ys.max() + y0 + 1], float)
                       - 0.5) / sc
            vis_box[[0, 2]] = np.clip(vis_box[[0, 2]], 0, W - 1)
            vis_box[[1, 3]] = np.clip(vis_box[[1, 3]], 0, H - 1)
        visible_fraction = area_vis / area_in if area_in else 0.0
        in_image_fraction = min(1.0, area_in / (sc * sc) / full_area) if full_area > 0 else 0.0
        view = PersonView(p.person_id, base_xy, full_box, vis_box, visible_fraction, in_image_fraction, jpx, jvis,
                          sole_offset=_sole_offset(camera, base_xy, float(full_box[3])))
        views[p.person_id] = view

        # -- the detector ---------------------------------------------------
        if vis_box is None:
            continue
        if area_vis / (sc * sc) < noise.min_area_px or (1.0 - visible_fraction) > noise.max_occluded:
            continue
        if int(jvis.sum()) < noise.min_keypoints or rng.random() < noise.p_det_miss:
            continue
        vbh = vis_box[3] - vis_box[1]
        sig = noise.kp_sigma_px + noise.kp_sigma_rel * vbh * JOINT_NOISE_FACTOR
        kp = np.zeros((17, 3))
        for j in np.flatnonzero(jvis):
            if rng.random() < noise.p_joint_miss:
                continue
            u, v = jpx[j] + (rng.normal(0.0, sig[j], 2) if sig[j] > 0 else 0.0)
            c = rng.uniform(0.55, 0.95)
            if rng.random() < noise.p_outlier:
                u, v = np.array([u, v]) + rng.normal(0.0, noise.outlier_rel * vbh, 2)
                c = rng.uniform(0.3, 0.7)
            if noise.border_px <= u <= W - 1 - noise.border_px and noise.border_px <= v <= H - 1 - noise.border_px:
                kp[j] = [u, v, c]
        if rng.random() < noise.p_swap:
            for a, b in _LR_PAIRS:
                kp[[a, b]] = kp[[b, a]]
        if noise.box_convention != "silhouette" or any(noise.box_bias_rel):
            box = _edge_noise(_convention_box(vis_box, full_box, jpx, W, H, noise), W, H, rng, noise)
        else:
            box = _edge_noise(vis_box, W, H, rng, noise)
        vis_share = visible_fraction * in_image_fraction
        score = float(np.clip(0.3 + 0.6 * math.sqrt(vis_share) + rng.normal(0.0, 0.04), 0.05, 0.99))
        feat = p.appearance.sample(t, rng)
        dim = feat.size
        if noise.occluder_mix > 0 and occluders.size:
            occ_p = by_index[int(np.bincount(occluders).argmax())]
            m = noise.occluder_mix * (1.0 - visible_fraction)
            f2 = (1 - m) * feat + m * occ_p.appearance.base
            feat = f2 / np.linalg.norm(f2)
        dets.append(Detection(box=box, score=score, keypoints=kp, feature=feat))
        ids.append(p.person_id)

    if dim is None and people:
        dim = people[0].appearance.base.size
    for _ in range(int(rng.poisson(noise.fp_rate)) if noise.fp_rate > 0 else 0):
        dets.append(_false_positive(camera, rng, dim))
        ids.append(-1)

    perm = rng.permutation(len(dets)) if dets else np.zeros(0, int)
    dets = [dets[i] for i in perm]
    ids = [ids[i] for i in perm]
    for k, pid in enumerate(ids):
        if pid >= 0:
            views[pid].detection_index = k
    frame = FrameObservations(t=float(t), detections=dets, odom=odom, image_size=(W, H))
    if scanner is not None:
        panels = []
        for ob in obstacles or ():
            ends = world_to_base(np.array([[ob.x1, ob.y1, 0.0], [ob.x2, ob.y2, 0.0]]), robot_pose)
            panels.append((ends[0, :2], ends[1, :2], ob.height))
        frame.scan = scanner.scan(scan_people, panels, scan_rng)
    return RenderResult(frame=frame, person_ids=ids, views=views)


def render(camera: CameraModel, robot_pose: Pose2D, people: list[Person], t: float,
           rng: np.random.Generator, noise: RenderNoise | None = None, odom: Pose2D | None = None,
           obstacles: list[Obstacle] | None = None) -> FrameObservations:
    """The detections of one frame (see :func:`render_frame` for the simulator's truth too)."""
    return render_frame(camera, robot_pose, people, t, rng, noise, odom, obstacles).frame


__all__ = ["Obstacle", "RenderNoise", "PersonView", "RenderResult", "render", "render_frame", "world_to_base", "COCO17"]
