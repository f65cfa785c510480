"""Simulated depth camera at leg height: the close-range scan a D435 on the robot would give.

The observation-level simulator (:mod:`rpfd.sim.render`) makes the pose detector's output; on the
robot the same camera also streams depth, and the perception turns it into a leg-height scan
(:class:`rpfd.types.DepthScan`, :mod:`rpfd.perception.depth_scan`). This module makes that scan from
the simulated world, through the perception's own scanner, so that the tracker's depth cues (the
legs' fix, the depth-fitted person model) are exercised on any simulated body:

1. the depth image is ray-cast only at the pixels the scanner reads
   (:meth:`rpfd.perception.depth_scan.DepthScanner.sample_pixels`, one bearing bin apart), each
   ray r(t) = c + t d with d = R_base_opt K^-1 [u, v, 1]^T, so that t is the optical depth z;
2. a person's surfaces are capsules (a segment and a radius) on their skeleton: thighs and shanks
   (radius from the person's width: ~0.085 and ~0.06 m at 0.5 m), the trunk (hips to shoulders, its
   front-to-back half-depth), upper arms and forearms; static obstacles are vertical panels. A pixel
   keeps the nearest hit; no hit = no depth (0);
3. stereo depth error, sigma_z = z^2 sigma_d / (f_d B) (the matcher's subpixel error sigma_d, the depth
   focal length f_d and baseline B), independent per sampled pixel: they lie a bearing bin apart
   (8 px at 1280 x 720), beyond stereo noise's correlation of ~1.5 px.

Not modelled: holes, flying pixels at depth edges, the floor (the scan's band starts above it).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from rpfd.config import Section
from rpfd.geometry import CameraModel
from rpfd.perception.config import LegsConfig
from rpfd.perception.depth_scan import DepthScanner
from rpfd.types import DepthScan


STEREO_FOCAL_PX = 400.0  # a D435's depth focal length at 640 x 480 (~385-430 px)
STEREO_BASELINE_M = 0.05  # a D435's stereo baseline


def stereo_gain(subpixel: float, focal_px: float = STEREO_FOCAL_PX, baseline_m: float = STEREO_BASELINE_M) -> float:
    """A stereo camera's depth error std per m^2 of depth: sigma_z = z^2 sigma_d / (f_d B), sigma_d = ``subpixel``."""
    return subpixel / (focal_px * baseline_m)


class DepthScanSim(Section):
    """The simulated depth stream's scan (scenario key ``depth``): its error model and the scan's settings."""

    subpixel: float = Field(0.1, ge=0, le=2, description="stereo matching error std, px (0 = exact depth)")
    focal_px: float = Field(STEREO_FOCAL_PX, gt=0, description="depth camera focal length, px (a D435 at 640 x 480: "
                            "~385-430)")
    baseline_m: float = Field(STEREO_BASELINE_M, gt=0, description="stereo baseline, m (D435: 0.05)")
    thigh_width_frac: float = Field(0.17, gt=0, le=0.5, description="thigh radius per m of the person's width")
    shank_width_frac: float = Field(0.12, gt=0, le=0.5, description="shank radius per m of the person's width")
    trunk_width_frac: float = Field(0.22, gt=0, le=0.6, description="trunk front-to-back half-depth per m of width")
    arm_radius_m: float = Field(0.04, gt=0, le=0.2, description="arm radius, m")
    legs: LegsConfig = Field(default_factory=lambda: LegsConfig(enabled=True),
                             description="the scan's band, reach and bins (as the robot's perception.legs)")


def capsule_hits(o: np.ndarray, d: np.ndarray, a: np.ndarray, b: np.ndarray, r: float) -> np.ndarray:
    """Ray parameter t >= 0 of the first hit of rays o + t d (d: (N, 3)) with the capsule of segment a-b and
    radius r; inf where a ray misses.

    Cylinder part: with u = b - a, w = o - a, a point of the ray lies on the infinite cylinder where
    |w + t d - ((w + t d).u / u.u) u|^2 = r^2, a quadratic A t^2 + 2 B t + C = 0 (times u.u); the hit
    counts when its foot on the axis lies between a and b. End caps: spheres of radius r at a and b.
    """
    u = b - a
    w = o - a
    uu = float(u @ u)
    du = d @ u
    dd = np.einsum("ij,ij->i", d, d)
    wu = float(w @ u)
    dw = d @ w
    ww = float(w @ w)
    A = uu * dd - du * du
    B = uu * dw - wu * du
    C = uu * ww - wu * wu - r * r * uu
    disc = B * B - A * C
    t = np.full(len(d), np.inf)
    ok = (disc >= 0) & (A > 1e-12)
    tc = np.where(ok, (-B - np.sqrt(np.where(ok, disc, 0.0))) / np.where(ok, A, 1.0), 0.0)
    foot = wu + tc * du  # (hit - a).u
    side = ok & (foot > 0) & (foot < uu) & (tc >= 0)
    t[side] = tc[side]
    for centre in (a, b):  # the caps, where the side was missed
        oc = o - centre
        bb = d @ oc
        cc = float(oc @ oc) - r * r
        h = bb * bb - dd * cc
        hit = h >= 0
        ts = np.where(hit, (-bb - np.sqrt(np.where(hit, h, 0.0))) / dd, np.inf)
        ts[ts < 0] = np.inf
        t = np.minimum(t, ts)
    return t


def panel_hits(o: np.ndarray, d: np.ndarray, p1: np.ndarray, p2: np.ndarray, height: float) -> np.ndarray:
    """Ray parameter of the hit with a vertical panel standing on the ground segment p1-p2 (base_link, (2,)),
    ``height`` tall; inf where a ray misses."""
    e = p2 - p1
    n = np.array([-e[1], e[0]])
    den = d[:, :2] @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((p1 - o[:2]) @ n) / den
    hit = o + t[:, None] * d
    s = ((hit[:, :2] - p1) @ e) / float(e @ e)
    ok = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1) & (hit[:, 2] >= 0) & (hit[:, 2] <= height)
    return np.where(ok, t, np.inf)


def person_capsules(joints: np.ndarray, width: float, spec: DepthScanSim) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The (a, b, radius) capsules of one person from their COCO-17 joints (17, 3), base_link, m."""
    j = np.asarray(joints, dtype=float)
    th, sh = spec.thigh_width_frac * width, spec.shank_width_frac * width
    caps = []
    for hip, knee, ankle in ((11, 13, 15), (12, 14, 16)):
        caps.append((j[hip], j[knee], th))
        caps.append((j[knee], j[ankle], sh))
    pelvis = 0.5 * (j[11] + j[12])
    chest = 0.5 * (j[5] + j[6])
    trunk = spec.trunk_width_frac * width
    caps.append((pelvis - np.array([0.0, 0.0, 0.5 * trunk]), chest - np.array([0.0, 0.0, trunk]), trunk))
    for s, e, w in ((5, 7, 9), (6, 8, 10)):
        caps.append((j[s], j[e], spec.arm_radius_m))
        caps.append((j[e], j[w], spec.arm_radius_m))
    return caps


class LegScanSim:
    """Simulated scans for one camera: ``scan(people, panels, rng)`` -> :class:`DepthScan` (base_link)."""

    def __init__(self, camera: CameraModel, spec: DepthScanSim | None = None) -> None:
        self.spec = spec or DepthScanSim()
        self.camera = camera
        self.scanner = DepthScanner(self.spec.legs, camera)
        vv, uu = self.scanner.sample_pixels(camera.height, camera.width)
        self._vv, self._uu = vv, uu
        ray_opt = np.stack([(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy, np.ones(uu.shape)], axis=-1)
        self._d = ray_opt @ camera.R_base_opt.T  # per pixel, base_link, per m of optical depth
        self._o = np.asarray(camera.t_base, dtype=float)
        # Only rays that can reach the band within the scan's reach are cast (the rest would be dropped).
        lc = self.spec.legs
        zmax = lc.max_range_m / np.maximum(np.hypot(self._d[:, 0], self._d[:, 1]), 1e-9) + 1.0
        h_lo = self._o[2] + zmax * np.minimum(self._d[:, 2], 0.0)
        h_hi = self._o[2] + zmax * np.maximum(self._d[:, 2], 0.0)
        self._cast = np.flatnonzero((h_hi >= lc.min_height_m) & (h_lo <= lc.max_height_m))

    def depth_image(self, people: list[tuple[np.ndarray, float]], panels=(), rng: np.random.Generator | None = None
                    ) -> np.ndarray:
        """Float depth image (m, 0 = none) with values at the scanner's sampled pixels.

        ``people``: per person (joints (17, 3) base_link, width m); ``panels``: (p1 (2,), p2 (2,), height).
        """
        d = self._d[self._cast]
        t = np.full(len(d), np.inf)
        for joints, width in people:
            for a, b, r in person_capsules(joints, width, self.spec):
                t = np.minimum(t, capsule_hits(self._o, d, a, b, r))
        for p1, p2, h in panels:
            t = np.minimum(t, panel_hits(self._o, d, np.asarray(p1, float), np.asarray(p2, float), h))
        z = np.where(np.isfinite(t), t, 0.0)
        s = self.spec
        if s.subpixel > 0 and rng is not None:
            z = z + rng.standard_normal(len(z)) * z * z * stereo_gain(s.subpixel, s.focal_px, s.baseline_m)
            z = np.where(t < np.inf, np.maximum(z, 0.0), 0.0)
        img = np.zeros((self.camera.height, self.camera.width), dtype=np.float32)
        img[self._vv[self._cast], self._uu[self._cast]] = z
        return img

    def scan(self, people: list[tuple[np.ndarray, float]], panels=(), rng: np.random.Generator | None = None
             ) -> DepthScan:
        return self.scanner.scan(self.depth_image(people, panels, rng), 1.0)


__all__ = ["DepthScanSim", "LegScanSim", "capsule_hits", "panel_hits", "person_capsules", "stereo_gain"]
