"""Per-person prior model M_J (paper III-B, eq. 1-2), fitted robustly over many frames.

M_J = {h_neck, h_hip, h_knee} (eq. 1), here extended with the ankle height h_ankle
(the COCO ankle bone sits ~4 % of stature above the sole and rises in swing),
the stature S (the head top, seen as the box top) and the person width M_W of
eq. 6. Heights are above the ground: the paper puts the ankle at 0; we put the
*sole* at 0 and let the box bottom (the sole on the ground, Hoiem 2008) anchor
the scale, so that the ankle's own height is estimated instead of assumed.

The fit is eq. 2 over a window of n frames where the sole and at least two joints
are seen (full views, and partial ones: with a 0.19 m camera the sole's ray is
steep only at close range, where the head is out of view, and it is that ray
which fixes the scale: scaling every (h_j - gamma) and the range together leaves
all other rays unchanged), jointly with the per-frame
ground locations X_i (base_link of each frame; the camera is rigid on the base,
so no odometry enters). A view whose ground point depth measured (the legs in the
scan, d_i with covariance D_i: the set D) needs no sole: its measured range fixes
the scale, which at following distance, feet below the image, nothing else does:

    min over {X_i}, M_J  of  sum_i sum_j rho( ||(p_ij - g(X_i + h_j N)) / sigma_ij||^2 )
                            + sum_i rho( ((f_x M_W / z_i - w_i) / (s_w w_i))^2 )
                            + sum_{i in D} rho( (X_i - d_i)^T D_i^-1 (X_i - d_i) )
                            + sum_j ((h_j - r_j S) / (s_r S))^2 + ((S - S_0)/s_S)^2 + ((M_W - W_0)/s_W)^2

with rho the robust loss (``soft_l1`` by default: one bad frame or an outlier
joint cannot drag the model), the last line the weak anthropometric prior
(r = 0.82 / 0.53 / 0.285 / 0.04 of stature) that also keeps a scale when the
data alone cannot fix it, and bounds keeping every height plausible. Solved by
``scipy.optimize.least_squares`` (method 'trf', which takes bounds) with an
analytic Jacobian (each frame's residuals depend on its own X_i and M_J only;
d g / d X from the pinhole model), a few milliseconds for a 30-frame window.

Unlike the public code, only the unknowns move, never the observations p_ij;
each person has their own model; and a single frame is never trusted alone.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from rpfd.tracking.config import PriorConfig
from rpfd.tracking.joints import BOTTOM, N_CUES, CueNoise, JointObservation
from rpfd.tracking.measurement import CameraProjector, pixel_noise
from rpfd.types import BodyModel

N_MODEL = 6  # S, h_neck, h_hip, h_knee, h_ankle, M_W


@dataclass
class PersonPrior:
    """One person's model: stature S, joint heights (neck, hip, knee, ankle), width M_W, and their std."""

    stature: float
    heights: np.ndarray
    width: float
    stature_std: float
    height_std: np.ndarray
    width_std: float
    fitted: bool = False
    n_frames: int = 0

    @staticmethod
    def default(cfg: PriorConfig) -> "PersonPrior":
        """The anthropometric default: heights r_j S_0, their std from the stature and ratio spreads."""
        r = np.asarray(cfg.ratios, dtype=float)
        s0, ss = cfg.stature_default_m, cfg.stature_sigma_m
        hstd = np.sqrt((r * ss) ** 2 + (cfg.ratio_sigma * s0) ** 2)
        return PersonPrior(s0, r * s0, cfg.width_default_m, ss, hstd, cfg.width_sigma_m)

    def cue_heights(self) -> np.ndarray:
        """Heights of the 6 cues: neck, hip, knee, ankle, sole (0), head top (S)."""
        return np.array([*self.heights, 0.0, self.stature])

    def cue_height_std(self) -> np.ndarray:
        return np.array([*self.height_std, 0.0, self.stature_std])

    def body(self) -> BodyModel:
        """This model as the tracker's output (:class:`rpfd.types.BodyModel`): stature, the joints' heights
        above the ground, the width; each with its std. Made once per model (a model is never changed:
        a refit makes a new one)."""
        b = self.__dict__.get("_body")
        if b is None:
            keys = ("neck", "hip", "knee", "ankle")
            b = BodyModel({"stature": float(self.stature), **{k: float(h) for k, h in zip(keys, self.heights)},
                           "width": float(self.width)},
                          {"stature": float(self.stature_std), **{k: float(s) for k, s in zip(keys, self.height_std)},
                           "width": float(self.width_std)})
            self.__dict__["_body"] = b
        return b


def combine_fits(fits: list[PersonPrior]) -> PersonPrior:
    """The person's model from all their fits so far: inverse-variance weighted mean.

    Each refit sees a different subset of frames, and with a low camera the scale
    of one fit wobbles by a few percent (the sole's ray is shallow); the far-range
    location error follows the *latest* model, so averaging the successive fits
    steadies it. The fits share frames, so the std reported is the smallest single
    fit's, not the (overconfident) std of an average of independent estimates.
    """
    if len(fits) == 1:
        return fits[0]
    def avg(vals, stds):
        w = 1.0 / np.maximum(np.asarray(stds, dtype=float), 1e-3) ** 2
        return float(np.sum(w * np.asarray(vals)) / np.sum(w))

    heights = np.array([avg([f.heights[j] for f in fits], [f.height_std[j] for f in fits]) for j in range(4)])
    return PersonPrior(
        stature=avg([f.stature for f in fits], [f.stature_std for f in fits]),
        heights=heights,
        width=avg([f.width for f in fits], [f.width_std for f in fits]),
        stature_std=float(min(f.stature_std for f in fits)),
        height_std=np.min([f.height_std for f in fits], axis=0),
        width_std=float(min(f.width_std for f in fits)),
        fitted=True, n_frames=max(f.n_frames for f in fits),
    )


@dataclass
class PriorFit:
    prior: PersonPrior
    locations: np.ndarray  # (n, 2) fitted ground points, base_link of each frame
    cost: float
    nfev: int
    success: bool


class SampleWindow:
    """The frames kept for a person's fit, stratified by range.

    With a low camera the sole's ray, which fixes the model's scale, is steep only
    at close range, so the close views are the precious ones; a plain FIFO would
    forget them as soon as the person walks away. Each range band (edges
    ``window_bands_m``) keeps its own most recent ``window / n_bands`` frames; a fit
    draws evenly from all bands and always includes the newest frame.
    """

    def __init__(self, cfg: PriorConfig):
        self.edges = sorted(float(e) for e in cfg.window_bands_m)
        nb = len(self.edges) + 1
        per = max(1, int(np.ceil(cfg.window / nb)))
        self.bands = [deque(maxlen=per) for _ in range(nb)]
        self.newest: JointObservation | None = None

    def add(self, o: JointObservation, range_m: float) -> None:
        self.bands[bisect.bisect_left(self.edges, range_m)].append(o)
        self.newest = o

    def __len__(self) -> int:
        return sum(len(b) for b in self.bands)

    def select(self, k: int) -> list[JointObservation]:
        """Up to k frames spread over the bands (round robin), the newest frame last."""
        pools = [list(b) for b in self.bands if b]
        if sum(len(p) for p in pools) <= k:
            out = [o for p in pools for o in p if o is not self.newest]
        else:
            quota = [0] * len(pools)
            left = k - 1
            while left > 0:
                progressed = False
                for i, p in enumerate(pools):
                    if left and quota[i] < len(p) - (1 if any(o is self.newest for o in p) else 0):
                        quota[i] += 1
                        left -= 1
                        progressed = True
                if not progressed:
                    break
            out = []
            for p, q in zip(pools, quota):
                cand = [o for o in p if o is not self.newest]
                if q and cand:
                    idx = np.unique(np.round(np.linspace(0, len(cand) - 1, q)).astype(int))
                    out.extend(cand[i] for i in idx)
        if self.newest is not None:
            out.append(self.newest)
        return out


def _bounds(cfg: PriorConfig, n: int) -> tuple[np.ndarray, np.ndarray]:
    r = np.asarray(cfg.ratios)
    s_lo, s_hi = cfg.stature_bounds_m
    lo = np.concatenate([[s_lo], r * s_lo * 0.8, [cfg.width_bounds_m[0]], np.tile([0.05, -60.0], n)])
    hi = np.concatenate([[s_hi], r * s_hi * 1.2, [cfg.width_bounds_m[1]], np.tile([60.0, 60.0], n)])
    lo[4], hi[4] = 0.0, max(0.2, r[3] * s_hi * 2.0)  # ankle bone: 0 .. 20 cm (swing lifts it)
    return lo, hi


def fit_prior(
    obs: Sequence[JointObservation], proj: CameraProjector, cfg: PriorConfig, noise: CueNoise,
    start: PersonPrior, width_ref_frac: float,
) -> PriorFit | None:
    """Fit M_J and the per-frame locations to full-body frames (eq. 2, robust, bounded, weak prior).

    Returns ``None`` when no frame gives a usable starting location.
    """
    cam = proj.camera
    # Starting locations: the sole ray on the ground plane (eq. 3 with h = 0), else the ankle.
    frames, xy0 = [], []
    for o in obs:
        if o.anchor is not None:
            frames.append(o)
            xy0.append(np.asarray(o.anchor[0], dtype=float))
            continue
        for j, h in ((BOTTOM, 0.0), (3, float(start.heights[3]))):
            if not o.valid[j]:
                continue
            X, ok = cam.locate_from_joint(o.uv[j], h)
            if bool(ok) and 0.1 < X[0] < 50.0:
                frames.append(o)
                xy0.append(X[:2])
                break
    n = len(frames)
    if n == 0:
        return None
    xy0 = np.asarray(xy0)
    uv = np.stack([o.uv for o in frames])  # (n, 6, 2)
    valid = np.stack([o.valid for o in frames])  # (n, 6)
    heights0 = start.cue_heights()
    # Per-residual std at the starting geometry (within-person variability only: the
    # model's own uncertainty is what the fit estimates).
    su = np.ones((n, N_CUES))
    sv = np.ones((n, N_CUES))
    for i, o in enumerate(frames):
        R = pixel_noise(proj, xy0[i], heights0, o.sigma_px, noise.sigma_h, noise.sigma_hor, o.lateral_extra_m,
                        noise.toward)
        su[i], sv[i] = np.sqrt(R[:, 0, 0]), np.sqrt(R[:, 1, 1])
    vi, vj = np.nonzero(valid)
    uo, vo = uv[vi, vj, 0], uv[vi, vj, 1]
    su_v, sv_v = su[vi, vj], sv[vi, vj]
    wmask = np.array([o.width_valid for o in frames])
    wi = np.flatnonzero(wmask)
    wo = np.array([frames[i].width for i in wi])
    sw = noise.width_rel * wo
    r = np.asarray(cfg.ratios)
    s0 = cfg.stature_default_m
    fx = cam.fx
    toward = noise.toward
    n_pix = len(vi)
    # Depth-measured views: residual L_i^-1 (X_i - d_i), D_i = L_i L_i^T.
    di = np.array([i for i, o in enumerate(frames) if o.anchor is not None], dtype=int)
    if len(di):
        d_xy = np.array([frames[i].anchor[0] for i in di], dtype=float)
        d_Li = np.linalg.inv(np.linalg.cholesky(np.array([frames[i].anchor[1] for i in di], dtype=float)))

    def fun(p: np.ndarray) -> np.ndarray:
        S, hs, W = p[0], p[1:5], p[5]
        xy = p[N_MODEL:].reshape(n, 2)
        hts = np.array([hs[0], hs[1], hs[2], hs[3], 0.0, S])
        c = proj.cam_points(xy, hts, toward)
        u, v = proj.pixels(c)
        out = [(u[vi, vj] - uo) / su_v, (v[vi, vj] - vo) / sv_v]
        if len(wi):
            zref = proj.cam_points(xy[wi], np.array([width_ref_frac * S]))[:, 0, 2]
            out.append((fx * W / np.maximum(zref, 1e-3) - wo) / sw)
        out.append((hs - r * S) / (cfg.ratio_sigma * S))
        out.append(np.array([(S - s0) / cfg.stature_sigma_m, (W - cfg.width_default_m) / cfg.width_sigma_m]))
        if len(di):
            out.append(np.einsum("kab,kb->ka", d_Li, xy[di] - d_xy).ravel())
        return np.concatenate(out)

    # Column of each cue's height in the parameter vector (sole: fixed at 0).
    hcol = np.array([1, 2, 3, 4, -1, 0])[vj]
    m = 2 * n_pix + len(wi) + 4 + 2 + 2 * len(di)
    A = proj.A
    rowsp = np.arange(n_pix)

    def jac(p: np.ndarray) -> np.ndarray:
        """Analytic Jacobian of ``fun`` (the toward-camera shift of the sole is treated as rigid)."""
        S, hs, W = p[0], p[1:5], p[5]
        xy = p[N_MODEL:].reshape(n, 2)
        hts = np.array([hs[0], hs[1], hs[2], hs[3], 0.0, S])
        c = proj.cam_points(xy, hts, toward)[vi, vj]
        Jp = proj.jacobian(c)  # (n_pix, 2, 3): d(u, v) / d(point in base_link)
        Jm = np.zeros((m, N_MODEL + 2 * n))
        for off, comp, sd in ((0, 0, su_v), (n_pix, 1, sv_v)):
            r_ = off + rowsp
            Jm[r_, N_MODEL + 2 * vi] = Jp[:, comp, 0] / sd
            Jm[r_, N_MODEL + 2 * vi + 1] = Jp[:, comp, 1] / sd
            has_h = hcol >= 0
            Jm[r_[has_h], hcol[has_h]] = Jp[has_h, comp, 2] / sd[has_h]
        if len(wi):
            cz = proj.cam_points(xy[wi], np.array([width_ref_frac * S]))[:, 0, 2]
            cz = np.maximum(cz, 1e-3)
            dw_dz = -fx * W / cz**2 / sw
            r_ = 2 * n_pix + np.arange(len(wi))
            Jm[r_, N_MODEL + 2 * wi] = dw_dz * A[2, 0]
            Jm[r_, N_MODEL + 2 * wi + 1] = dw_dz * A[2, 1]
            Jm[r_, 0] = dw_dz * A[2, 2] * width_ref_frac
            Jm[r_, 5] = fx / cz / sw
        r0 = 2 * n_pix + len(wi)
        for j in range(4):
            Jm[r0 + j, 1 + j] = 1.0 / (cfg.ratio_sigma * S)
            Jm[r0 + j, 0] = -hs[j] / (cfg.ratio_sigma * S * S)
        Jm[r0 + 4, 0] = 1.0 / cfg.stature_sigma_m
        Jm[r0 + 5, 5] = 1.0 / cfg.width_sigma_m
        for k, i in enumerate(di):
            Jm[r0 + 6 + 2 * k:r0 + 8 + 2 * k, N_MODEL + 2 * i:N_MODEL + 2 * i + 2] = d_Li[k]
        return Jm

    lo, hi = _bounds(cfg, n)
    p0 = np.concatenate([[start.stature], start.heights, [start.width], xy0.ravel()])
    p0 = np.clip(p0, lo + 1e-6, hi - 1e-6)
    res = least_squares(fun, p0, jac=jac, bounds=(lo, hi), method="trf", tr_solver="exact", loss=cfg.loss,
                        f_scale=cfg.loss_scale, x_scale="jac", max_nfev=cfg.max_nfev)
    p = res.x
    # Parameter std from the Gauss-Newton information (residuals are in std units).
    J = res.jac
    JtJ = J.T @ J
    try:
        cov = np.linalg.pinv(JtJ)
        std = np.sqrt(np.maximum(np.diag(cov)[:N_MODEL], 0.0))
    except np.linalg.LinAlgError:
        std = np.full(N_MODEL, 0.05)
    std = np.maximum(std, 0.005)
    prior = PersonPrior(
        stature=float(p[0]), heights=p[1:5].copy(), width=float(p[5]),
        stature_std=float(std[0]), height_std=std[1:5].copy(), width_std=float(std[5]),
        fitted=True, n_frames=n,
    )
    return PriorFit(prior, p[N_MODEL:].reshape(n, 2).copy(), float(res.cost), int(res.nfev), bool(res.success))
