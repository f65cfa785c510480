"""Real photographs of people rendered as upright planar billboards into a camera, over a real backdrop.

Geometry (world = odom frame, z up; the camera is :class:`rpfd.geometry.CameraModel`,
its pose in base_link, the robot's true pose in the world):

* **Billboard.** A person standing at ground point G is the vertical plane through G that
  faces the camera (its normal is the horizontal line of sight from the camera centre C
  to G). Sprite pixel (a, b) of a cut-out (:mod:`rpfd.sim.pixels.photos`) sits at

      P(a, b) = G + (a - a_foot) s e_right + (b_sole - b) s e_up,   s = H f / (b_sole - b_head)

  with H the chosen stature, f the cut-out's ``height_fraction``, e_up = z and e_right the
  camera's right in the horizontal plane. So the sole row stands on the ground at G and
  the head top is at H f. The image of the plane is the homography
  ``Hm = K R_cw [s e_right, -s e_up, G - a_foot s e_right + b_sole s e_up - C]`` (sprite px ->
  image px), applied with ``cv2.warpPerspective`` to the premultiplied sprite (pre-shrunk with
  INTER_AREA when it is minified, against aliasing). Depth on the plane is exact:
  z = (n . G_c) / (n . r) for the pixel ray r = K^-1 [u, v, 1] (z-component 1), n the plane
  normal in the optical frame.
* **Feet.** A real person's nearest sole is not under their body: standing facing the camera the
  toes reach ~0.2 m nearer than the ankles, facing away the heels ~0.07 m, side-on half the feet's
  spacing. A billboard with ``sole_offset`` d > 0 draws the sprite's rows below its ankle row b_a on
  a second plane, the ramp from the ankle line (in the body's plane, at the ankle's height) down to
  the sole row on the ground d nearer the camera along the line of sight l:

      P(a, b) = G + (a - a_foot) s e_right + (b_sole - b) s e_up - (b - b_a) k l,   k = d / (b_sole - b_a)

  (the same map as the body's at b = b_a, so the two parts join). G stays the person's location,
  under the body; the box bottom, the sole, is then where a camera would see it, nearer than G.
* **Depth noise.** A stereo camera measures disparity d = f_d B / z to a fraction of a pixel, so its
  depth error grows as the range squared: sigma_z = z^2 sigma_d / (f_d B) (:func:`stereo_noise`;
  the D435: baseline B 0.05 m, depth focal f_d ~400 px, sigma_d ~0.1 px on a textured surface: 5 mm at
  1 m, 2 cm at 2 m, 8 cm at 4 m). The error of neighbouring pixels is correlated (the matcher
  compares windows): a white field blurred over ~1.5 px, renormalised. New each frame.
* **Backdrop.** The floor (z = 0, a real texture tiled) and the walls of a room (vertical
  rectangles, real photos of empty scenes) are planes too, each drawn as the homography of its
  texture; above the walls is sky (depth 0 = no return, as a RealSense reports). The texture
  level (a mip pyramid) follows each pixel's footprint, so the far ground does not alias.
* **Truth** (by construction): the person's location is G (in base_link at the frame), the
  truth box the extent of the warped sprite's alpha >= 0.5 within the image (both parts) (nearer people
  ignored), ``visible`` the share of the sprite's whole projected area (in or out of the image)
  that is in the image and not behind a nearer billboard.

Painter's order: billboards are composited from the farthest to the nearest (they do not
intersect: people are apart), the depth image takes the nearest surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from rpfd.geometry import CameraModel
from rpfd.sim.depth import STEREO_BASELINE_M, STEREO_FOCAL_PX, stereo_gain
from rpfd.sim.pixels.photos import CutoutFrame
from rpfd.types import Pose2D

ALPHA_ON = 128  # alpha >= this (of 255) counts as the person's pixel (truth box, visibility, depth)
Z_NEAR = 0.05  # m: a billboard with a corner closer than this to the camera plane is not drawn


def rot_world_optical(camera: CameraModel, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    """(R_world_opt, camera centre in the world) for the robot at ``pose``."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    r_wb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    centre = np.array([pose.x, pose.y, 0.0]) + r_wb @ camera.t_base
    return r_wb @ camera.R_base_opt, centre


def pixel_rays(camera: CameraModel) -> np.ndarray:
    """(H, W, 3) rays K^-1 [u, v, 1] through the pixel centres (optical frame, z = 1)."""
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
    return camera.ray(np.stack([u, v], axis=-1))


# -- backdrop ----------------------------------------------------------------------

@dataclass
class Plane:
    """A textured planar quad of the backdrop (world frame): texel (a, b) sits at origin + a u + b v."""

    corners: np.ndarray  # (4, 3) the quad, in order
    origin: np.ndarray  # world point of texel (0, 0)
    u: np.ndarray  # world step per texel along the texture's columns
    v: np.ndarray  # world step per texel along its rows
    texture: list[np.ndarray]  # mip pyramid (BGR uint8), level 0 full size

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.u, self.v)
        return n / np.linalg.norm(n)


@dataclass
class Backdrop:
    """The empty scene: textured planes (a room's floor and walls, convex around the camera) and sky.

    Each plane's image is a homography of its texture (``cv2.warpPerspective`` with wrapped
    borders tiles it); which plane a pixel shows is the plane whose projected quad covers it
    (inside a convex room every ray meets exactly one), its depth the exact ray-plane distance,
    and its texture level (mip) the one whose texel matches the pixel's footprint there."""

    planes: list[Plane]
    sky: tuple[int, int, int] = (235, 215, 200)  # BGR
    _cache: dict = field(default_factory=dict, repr=False)

    def render(self, camera: CameraModel, pose: Pose2D, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(BGR uint8 image, depth float32 m, 0 = no surface) of the empty scene seen from ``pose``."""
        from rpfd.sim.render import _clip_near

        key = (round(pose.x, 6), round(pose.y, 6), round(pose.yaw, 7), id(camera))
        hit = self._cache.get(key)
        if hit is not None:
            return hit[0].copy(), hit[1].copy()
        W, H = camera.width, camera.height
        r_wo, c = rot_world_optical(camera, pose)
        r_cw = r_wo.T
        label = np.full((H, W), -1, np.int16)
        rois = {}
        for k, pl in enumerate(self.planes):
            poly = _clip_near((pl.corners - c) @ r_cw.T, 0.01)
            if len(poly) < 3:
                continue
            px = camera.project(poly)
            cv2.fillPoly(label, [np.clip(np.round(px * 16), -2**20, 2**20).astype(np.int32)], k,
                         lineType=cv2.LINE_8, shift=4)
            x0, y0 = max(0, int(np.floor(px[:, 0].min())) - 1), max(0, int(np.floor(px[:, 1].min())) - 1)
            x1, y1 = min(W, int(np.ceil(px[:, 0].max())) + 2), min(H, int(np.ceil(px[:, 1].max())) + 2)
            if x1 > x0 and y1 > y0:
                rois[k] = (x0, y0, x1, y1)  # the plane's pixels lie in this box: work there only
        img = np.empty((H, W, 3), np.uint8)
        img[:] = self.sky
        depth = np.zeros((H, W), np.float32)
        pix = 1.0 / max(camera.fx, camera.fy)  # angular size of a pixel, rad
        for k, (x0, y0, x1, y1) in rois.items():
            pl = self.planes[k]
            sel = label[y0:y1, x0:x1] == k
            if not sel.any():
                continue
            r = rays[y0:y1, x0:x1][sel]
            n_c = r_cw @ pl.normal
            num = float(pl.normal @ (pl.origin - c))
            den = r @ n_c
            with np.errstate(divide="ignore", invalid="ignore"):
                z = num / den  # rays have z = 1: the ray parameter is the optical z-depth
            depth[y0:y1, x0:x1][sel] = np.where(np.isfinite(z) & (z > 0), z, 0.0)
            texel = float(np.linalg.norm(pl.u))
            rn = np.sqrt(np.einsum("ij,ij->i", r, r))
            cos_i = np.abs(den) / rn
            lev = np.log2(np.maximum(np.abs(z) * rn * pix / np.maximum(cos_i, 0.02) / texel, 1e-6))
            level = np.full(sel.shape, -1, np.int8)
            level[sel] = np.clip(np.round(lev), 0, len(pl.texture) - 1)
            hm = camera.K @ r_cw @ np.column_stack([pl.u, pl.v, pl.origin - c])
            levels = np.unique(level[sel])
            for lv in levels:
                m = level == lv if len(levels) > 1 else sel
                rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
                a0, b0, a1, b1 = cols[0], rows[0], cols[-1] + 1, rows[-1] + 1
                f = float(2 ** lv)
                t = np.array([[1.0, 0.0, -(x0 + a0)], [0.0, 1.0, -(y0 + b0)], [0.0, 0.0, 1.0]])  # warp the box only
                warped = cv2.warpPerspective(pl.texture[lv], t @ hm @ np.diag([f, f, 1.0]), (a1 - a0, b1 - b0),
                                             flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
                mm = m[b0:b1, a0:a1]
                img[y0 + b0:y0 + b1, x0 + a0:x0 + a1][mm] = warped[mm]
        out = img
        if len(self._cache) > 4:
            self._cache.clear()
        self._cache[key] = (out, depth)
        return out.copy(), depth.copy()


def mip_pyramid(img: np.ndarray, levels: int = 7) -> list[np.ndarray]:
    pyr = [np.ascontiguousarray(img, dtype=np.uint8)]
    for _ in range(levels - 1):
        if min(pyr[-1].shape[:2]) < 8:
            break
        pyr.append(cv2.pyrDown(pyr[-1]))
    return pyr


# -- billboards ---------------------------------------------------------------------

@dataclass
class Billboard:
    """One upright sprite to draw: where it stands (world), how tall, which way it faces."""

    key: int  # person id (>= 0) or occluder id (< 0)
    ground: tuple[float, float]  # G, world, m
    sprite: CutoutFrame
    stature: float  # m, head top = stature * height_fraction
    height_fraction: float = 1.0
    mirror: bool = False
    sole_offset: float = 0.0  # m: the nearest sole lies this much nearer the camera than G (0: no feet ramp)


@dataclass
class BillboardView:
    """What one billboard looks like in the frame (truth by construction)."""

    key: int
    base_xy: tuple[float, float]  # G in base_link
    box: np.ndarray | None  # extent of alpha >= 0.5 within the image (x1, y1, x2, y2), px; None if not in view
    visible: float  # share of the whole projected sprite in the image and not behind a nearer billboard
    in_image: float  # share of the whole projected sprite inside the image
    width_m: float  # sprite width in metres
    depth: float  # optical-frame z of G


def _billboard_axes(camera: CameraModel, pose: Pose2D, bb: Billboard, sprite_w: int):
    """The frame both of a billboard's planes are built in: (metres per sprite px, R_cam_world, camera
    centre C, ground point G, horizontal line of sight C -> G, e_right, e_up, the ground column foot_x)."""
    sp = bb.sprite
    s = bb.stature * bb.height_fraction / max(sp.sole_row - sp.head_row, 1.0)
    r_wo, c = rot_world_optical(camera, pose)
    g = np.array([bb.ground[0], bb.ground[1], 0.0])
    los = g - c
    los[2] = 0.0
    los /= max(float(np.linalg.norm(los)), 1e-9)
    e_right = np.array([los[1], -los[0], 0.0])
    e_up = np.array([0.0, 0.0, 1.0])
    foot_x = (sprite_w - sp.foot_x) if bb.mirror else sp.foot_x
    return s, r_wo.T, c, g, los, e_right, e_up, foot_x


def billboard_homography(camera: CameraModel, pose: Pose2D, bb: Billboard, sprite_w: int):
    """(Hm sprite px -> image px, plane normal n in the optical frame, n . G_c, metres per sprite px, foot_x)."""
    s, r_cw, c, g, los, e_right, e_up, foot_x = _billboard_axes(camera, pose, bb, sprite_w)
    m = np.column_stack([s * e_right, -s * e_up, g - foot_x * s * e_right + bb.sprite.sole_row * s * e_up - c])
    hm = camera.K @ r_cw @ m
    n_c = r_cw @ los
    g_c = r_cw @ (g - c)
    return hm, n_c, float(n_c @ g_c), s, foot_x


def ankle_row(sp: CutoutFrame) -> float:
    """The sprite's ankle row (crop px): the mean of the ankle joints the detector saw on the photo, else
    4.5 % of the sprite's sole-to-head extent above the sole; kept 2-8 % of that extent above the sole."""
    ext = max(sp.sole_row - sp.head_row, 1.0)
    kp = np.asarray(sp.keypoints, float)
    seen = [j for j in (15, 16) if kp.shape[0] > j and kp[j, 2] >= 0.3]
    row = float(kp[seen, 1].mean()) if seen else sp.sole_row - 0.045 * ext
    return float(np.clip(row, sp.sole_row - 0.08 * ext, sp.sole_row - 0.02 * ext))


def foot_homography(camera: CameraModel, pose: Pose2D, bb: Billboard, sprite_w: int, b_a: float):
    """(Hm sprite px -> image px, plane normal n in the optical frame, n . P_c) of the feet ramp (module
    docstring): rows below ``b_a`` lie on the plane from the ankle line down to the sole ``bb.sole_offset``
    nearer the camera."""
    sp = bb.sprite
    s, r_cw, c, g, los, e_right, e_up, foot_x = _billboard_axes(camera, pose, bb, sprite_w)
    k = bb.sole_offset / max(sp.sole_row - b_a, 1e-6)
    col_b = -s * e_up - k * los
    m = np.column_stack([s * e_right, col_b, g - foot_x * s * e_right + sp.sole_row * s * e_up + b_a * k * los - c])
    hm = camera.K @ r_cw @ m
    n_w = np.cross(e_right, col_b)
    n_w /= float(np.linalg.norm(n_w))
    n_c = r_cw @ n_w
    ankle = g + (sp.sole_row - b_a) * s * e_up
    return hm, n_c, float(n_c @ (r_cw @ (ankle - c)))


@dataclass
class FrameRender:
    image: np.ndarray  # BGR uint8
    depth: np.ndarray  # float32 m (z of the optical frame), 0 = no surface
    views: dict[int, BillboardView]


def stereo_noise(depth: np.ndarray, rng: np.random.Generator, subpixel: float, focal_px: float = STEREO_FOCAL_PX,
                 baseline_m: float = STEREO_BASELINE_M, blur_px: float = 1.5) -> np.ndarray:
    """``depth`` (float m, 0 = no surface) with a stereo camera's error (module docstring): each pixel moved
    by sigma_z = z^2 subpixel / (focal_px baseline_m) times a unit-variance field correlated over ``blur_px``.
    ``subpixel`` 0: the depth unchanged."""
    if subpixel <= 0.0:
        return depth
    field = rng.standard_normal(depth.shape).astype(np.float32)
    if blur_px > 0:
        field = cv2.GaussianBlur(field, (0, 0), blur_px)
        field *= float(2.0 * math.sqrt(math.pi) * blur_px)  # a blurred unit white field has variance 1/(4 pi b^2)
    z = depth.astype(np.float32)
    out = z + field * (z * z) * np.float32(stereo_gain(subpixel, focal_px, baseline_m))
    return np.where(z > 0, np.maximum(out, 0.0), 0.0).astype(np.float32)


def _corners(rgba: np.ndarray, hm: np.ndarray) -> np.ndarray:
    """The sprite's four corners through ``hm``, homogeneous image coordinates (4, 3)."""
    sh, sw = rgba.shape[:2]
    return np.array([[0, 0, 1], [sw, 0, 1], [sw, sh, 1], [0, sh, 1]], float) @ hm.T


def _draw_part(camera: CameraModel, rgba: np.ndarray, hm: np.ndarray, corners: np.ndarray, n_c: np.ndarray,
               nd: float, rays: np.ndarray, acc: np.ndarray, depth: np.ndarray):
    """Composite one planar sprite (homography ``hm``, its :func:`_corners`) into ``acc`` and its exact depth
    into ``depth``.

    Returns (its whole projected area in image px, in the image or not; the (x0, y0) of its box in the
    image or None; its own mask there). The caller has checked that no corner is behind the camera.
    """
    W, H = camera.width, camera.height
    sh, sw = rgba.shape[:2]
    cpx = corners[:, :2] / corners[:, 2:3]
    x0, y0 = max(0, int(math.floor(cpx[:, 0].min()))), max(0, int(math.floor(cpx[:, 1].min())))
    x1, y1 = min(W, int(math.ceil(cpx[:, 0].max())) + 1), min(H, int(math.ceil(cpx[:, 1].max())) + 1)
    # Whole projected area of the person (in the image or not): sum of |det J| = |det Hm| / w^3.
    a = rgba[::2, ::2, 3] >= ALPHA_ON
    ys, xs = np.nonzero(a)
    wv = hm[2, 0] * (2 * xs + 0.5) + hm[2, 1] * (2 * ys + 0.5) + hm[2, 2]
    area = float(np.sum(4.0 * abs(np.linalg.det(hm)) / np.abs(wv) ** 3))
    if x1 <= x0 or y1 <= y0:
        return area, None, None
    scale = math.sqrt(abs(np.linalg.det(hm[:2, :2] / np.mean(corners[:, 2]))))  # ~ image px per sprite px
    src, hm_src = rgba, hm
    if scale < 0.7:  # minified: shrink with area averaging first (no aliasing), then warp
        k = max(scale * 1.3, 1.0 / max(sw, sh))
        src = cv2.resize(rgba, (max(1, int(round(sw * k))), max(1, int(round(sh * k)))), interpolation=cv2.INTER_AREA)
        hm_src = hm @ np.diag([sw / src.shape[1], sh / src.shape[0], 1.0])
    pre = src.astype(np.float32)
    pre[:, :, :3] *= pre[:, :, 3:4] / 255.0  # premultiplied: no dark fringe from the zeroed background
    t = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
    warped = cv2.warpPerspective(pre, t @ hm_src, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
    al = warped[:, :, 3:4] / 255.0
    roi = acc[y0:y1, x0:x1]
    acc[y0:y1, x0:x1] = roi * (1.0 - al) + warped[:, :, :3]
    own = warped[:, :, 3] >= ALPHA_ON
    if own.any():
        r = rays[y0:y1, x0:x1]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = nd / (r @ n_c)
        dr = depth[y0:y1, x0:x1]
        dr[own] = z[own].astype(np.float32)
    return area, (x0, y0), own


def render_billboards(camera: CameraModel, pose: Pose2D, backdrop: Backdrop, billboards: list[Billboard],
                      rays: np.ndarray | None = None) -> FrameRender:
    """The frame seen from the robot at ``pose``: backdrop, then billboards far to near (module docstring)."""
    rays = pixel_rays(camera) if rays is None else rays
    img, depth = backdrop.render(camera, pose, rays)
    acc = img.astype(np.float32)
    W, H = camera.width, camera.height
    r_wo, c = rot_world_optical(camera, pose)
    items = []
    for bb in billboards:
        g_c = r_wo.T @ (np.array([bb.ground[0], bb.ground[1], 0.0]) - c)
        items.append((float(np.hypot(bb.ground[0] - c[0], bb.ground[1] - c[1])), float(g_c[2]), bb))
    items.sort(key=lambda it: -it[0])  # farthest first
    cos_y, sin_y = math.cos(pose.yaw), math.sin(pose.yaw)
    views: dict[int, BillboardView] = {}
    masks: list[tuple[int, tuple[int, int], np.ndarray]] = []  # (key, roi origin, own mask) far to near
    areas: dict[int, float] = {}
    for _, zc, bb in items:
        dx, dy = bb.ground[0] - pose.x, bb.ground[1] - pose.y
        base_xy = (cos_y * dx + sin_y * dy, -sin_y * dx + cos_y * dy)
        rgba = bb.sprite.rgba[:, ::-1] if bb.mirror else bb.sprite.rgba
        sh, sw = rgba.shape[:2]
        hm, n_c, nd, s, _ = billboard_homography(camera, pose, bb, sw)
        alpha_cols = np.flatnonzero((rgba[:, :, 3] >= ALPHA_ON).any(axis=0))
        width_m = float((alpha_cols.max() - alpha_cols.min() + 1) * s) if alpha_cols.size else 0.0
        empty = BillboardView(bb.key, base_xy, None, 0.0, 0.0, width_m, zc)
        parts = [(rgba, hm, n_c, nd)]
        if bb.sole_offset > 0.0:  # the feet on their ramp (module docstring), the body above the ankle row
            b_a = ankle_row(bb.sprite)
            split = int(round(b_a))
            body, feet = rgba.copy(), rgba.copy()
            body[split + 1:, :, 3] = 0  # one row of overlap each way: the two warps agree on the seam
            feet[:max(split - 1, 0), :, 3] = 0
            fh, fn, fd = foot_homography(camera, pose, bb, sw, b_a)
            parts = [(body, hm, n_c, nd), (feet, fh, fn, fd)]
        corners = [_corners(part, hp) for part, hp, _, _ in parts]
        if any((cn[:, 2] <= Z_NEAR).any() for cn in corners):  # beside or behind the camera: not drawn
            views[bb.key] = empty
            continue
        own_all = []  # (roi origin, mask) of each drawn part
        area = 0.0
        for (part, hp, pn, pd), cn in zip(parts, corners):
            a_part, origin, m = _draw_part(camera, part, hp, cn, pn, pd, rays, acc, depth)
            area += a_part
            if origin is not None:
                own_all.append((origin, m))
        areas[bb.key] = area
        if not own_all:
            views[bb.key] = empty
            continue
        x0 = min(o[0][0] for o in own_all)
        y0 = min(o[0][1] for o in own_all)
        x1 = max(o[0][0] + o[1].shape[1] for o in own_all)
        y1 = max(o[0][1] + o[1].shape[0] for o in own_all)
        own = np.zeros((y1 - y0, x1 - x0), bool)
        for (ox, oy), m in own_all:
            own[oy - y0:oy - y0 + m.shape[0], ox - x0:ox - x0 + m.shape[1]] |= m
        if own.any():
            yy, xx = np.nonzero(own)
            box = np.array([xx.min() + x0, yy.min() + y0, xx.max() + x0, yy.max() + y0], float)
        else:
            box = None
        masks.append((bb.key, (x0, y0), own))
        views[bb.key] = BillboardView(bb.key, base_xy, box, 0.0, 0.0, width_m, zc)
    # Visibility: a billboard's own pixels not covered by any nearer one (nearer = later in ``masks``).
    cover = np.zeros((H, W), bool)
    for key, (x0, y0), own in reversed(masks):
        hh, ww = own.shape
        seen = own & ~cover[y0:y0 + hh, x0:x0 + ww]
        total = max(areas.get(key, 0.0), 1e-9)
        v = views[key]
        v.in_image = float(min(1.0, own.sum() / total))
        v.visible = float(min(1.0, seen.sum() / total))
        cover[y0:y0 + hh, x0:x0 + ww] |= own
    return FrameRender(np.clip(acc, 0, 255).astype(np.uint8), depth, views)


__all__ = ["Backdrop", "Plane", "Billboard", "BillboardView", "FrameRender", "render_billboards",
           "billboard_homography", "foot_homography", "stereo_noise", "ankle_row", "pixel_rays", "mip_pyramid", "rot_world_optical"]
