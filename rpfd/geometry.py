"""Camera geometry of the paper, section III-B (eq. 3) and eq. 6.

Notation follows the paper: K the intrinsics, g() the projection of a point in
the camera optical frame to pixels, N the unit ground normal (pointing up) in
the optical frame and gamma the camera height, so that the ground is the plane
``N^T X + gamma = 0`` and a point at height h satisfies ``N^T X + gamma = h``.

The camera pose is given as the pose of the camera *body* (REP-103: x forward,
y left, z up) in base_link, xyz plus roll/pitch/yaw in degrees applied as
R = Rz(yaw) Ry(pitch) Rx(roll); pitch > 0 looks down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Columns are the optical axes (x right, y down, z forward) in body coordinates.
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll), angles in radians."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


@dataclass
class CameraModel:
    """Pinhole camera with its pose in base_link."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    position: tuple[float, float, float] = (0.0, 0.0, 1.0)
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    # Derived quantities, filled in __post_init__.
    K: np.ndarray = field(init=False, repr=False)
    K_inv: np.ndarray = field(init=False, repr=False)
    R_base_opt: np.ndarray = field(init=False, repr=False)  # optical -> base_link rotation
    t_base: np.ndarray = field(init=False, repr=False)  # optical centre in base_link
    N: np.ndarray = field(init=False, repr=False)  # ground normal (up) in the optical frame
    gamma: float = field(init=False, repr=False)  # camera height above the ground

    def __post_init__(self) -> None:
        self.K = np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
        self.K_inv = np.linalg.inv(self.K)
        r_base_body = rpy_matrix(*(math.radians(a) for a in (self.roll_deg, self.pitch_deg, self.yaw_deg)))
        self.R_base_opt = r_base_body @ R_BODY_OPTICAL
        self.t_base = np.asarray(self.position, dtype=float)
        self.N = self.R_base_opt.T @ np.array([0.0, 0.0, 1.0])
        self.gamma = float(self.t_base[2])

    # -- construction -------------------------------------------------------
    @classmethod
    def from_dict(cls, d: dict) -> "CameraModel":
        """Build from the observation-file header / profile ``camera`` mapping."""
        return cls(
            width=int(d["width"]), height=int(d["height"]),
            fx=float(d["fx"]), fy=float(d["fy"]), cx=float(d["cx"]), cy=float(d["cy"]),
            position=tuple(float(v) for v in d.get("position", (0.0, 0.0, 1.0))),
            roll_deg=float(d.get("roll_deg", 0.0)), pitch_deg=float(d.get("pitch_deg", 0.0)),
            yaw_deg=float(d.get("yaw_deg", 0.0)),
        )

    def to_dict(self) -> dict:
        return {
            "width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy,
            "cx": self.cx, "cy": self.cy, "position": list(self.position),
            "roll_deg": self.roll_deg, "pitch_deg": self.pitch_deg, "yaw_deg": self.yaw_deg,
        }

    # -- frames -------------------------------------------------------------
    def base_to_cam(self, p_base: np.ndarray) -> np.ndarray:
        """Points (..., 3) in base_link -> optical frame."""
        return (np.asarray(p_base, dtype=float) - self.t_base) @ self.R_base_opt

    def cam_to_base(self, p_cam: np.ndarray) -> np.ndarray:
        """Points (..., 3) in the optical frame -> base_link."""
        return np.asarray(p_cam, dtype=float) @ self.R_base_opt.T + self.t_base

    # -- projection g() and back-projection -----------------------------------
    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """g(X): optical-frame points (..., 3) -> pixels (..., 2). Points behind give NaN."""
        p = np.asarray(p_cam, dtype=float)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[..., 0] / z + self.cx
            v = self.fy * p[..., 1] / z + self.cy
        uv = np.stack([u, v], axis=-1)
        uv[z <= 1e-9] = np.nan
        return uv

    def project_base(self, p_base: np.ndarray) -> np.ndarray:
        """Pixels of base_link points (..., 3)."""
        return self.project(self.base_to_cam(p_base))

    def ray(self, uv: np.ndarray) -> np.ndarray:
        """r = K^-1 [u, v, 1]^T (eq. 3, first line), for pixels (..., 2)."""
        uv = np.asarray(uv, dtype=float)
        hom = np.concatenate([uv, np.ones(uv.shape[:-1] + (1,))], axis=-1)
        return hom @ self.K_inv.T

    def intersect_height(self, uv: np.ndarray, h: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """X_j: where the ray through pixel uv meets the plane at height h (eq. 3, second line).

        Solves N^T (s r) + gamma = h for s; the paper writes |gamma - h| / |N^T r|,
        we keep the signs so that a ray that never reaches the plane in front
        (s <= 0, or parallel) is reported as invalid instead of mirrored.
        Returns (points (..., 3) in the optical frame, valid mask).
        """
        r = self.ray(uv)
        nr = r @ self.N
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (np.asarray(h, dtype=float) - self.gamma) / nr
        valid = np.isfinite(s) & (s > 0) & (np.abs(nr) > 1e-9)
        s = np.where(valid, s, np.nan)
        return r * s[..., None], valid

    def locate_from_joint(self, uv: np.ndarray, h: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Person location X on the ground from one joint at height h (eq. 3, third line).

        X = X_j - h N, returned in base_link (..., 3) with z = 0, and the valid mask.
        """
        xj, valid = self.intersect_height(uv, h)
        x = xj - np.asarray(h, dtype=float)[..., None] * self.N if np.ndim(h) else xj - h * self.N
        return self.cam_to_base(x), valid

    def ground_point_cam(self, x: float, y: float, h: float = 0.0) -> np.ndarray:
        """The optical-frame point at base_link (x, y, h)."""
        return self.base_to_cam(np.array([x, y, h]))

    def expected_box_uw(self, x: float, y: float, person_width: float) -> tuple[float, float]:
        """Expected box centre u and width w of a person at base_link (x, y) (eq. 6).

        u_bar = g(X)|_x and w_bar = f_x * M_W / X_z.
        """
        p = self.ground_point_cam(x, y)
        u = self.fx * p[0] / p[2] + self.cx if p[2] > 1e-9 else float("nan")
        w = self.fx * person_width / p[2] if p[2] > 1e-9 else float("nan")
        return float(u), float(w)

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        uv = np.asarray(uv, dtype=float)
        return (
            np.isfinite(uv).all(axis=-1)
            & (uv[..., 0] >= margin) & (uv[..., 0] <= self.width - 1 - margin)
            & (uv[..., 1] >= margin) & (uv[..., 1] <= self.height - 1 - margin)
        )

    # -- OpenCV cross-check ---------------------------------------------------
    def rvec_tvec(self) -> tuple[np.ndarray, np.ndarray]:
        """Rodrigues rvec/tvec mapping base_link points to the optical frame (for cv2.projectPoints)."""
        import cv2

        r_opt_base = self.R_base_opt.T
        rvec, _ = cv2.Rodrigues(r_opt_base)
        tvec = -r_opt_base @ self.t_base
        return rvec.ravel(), tvec
