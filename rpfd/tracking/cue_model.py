"""The visible-joint tracker's measurement model for a batch of tracks (paper eq. 5-7).

For the sigma points of many tracks' states at once, :meth:`CueModel.project`
gives every cue's pixels g(X + h_j N) (:mod:`rpfd.tracking.measurement`, with the
track's own prior heights h_j), the box width f_x M_W / z_ref (eq. 6) and the
box-space components that association compares (eq. 6-7,
:mod:`rpfd.tracking.association`), with their unscented means and covariances;
:meth:`CueModel.measurement` stacks a detection's visible cues into the z, h(sigma)
and R of the update (eq. 5, :func:`rpfd.tracking.ukf.gated_update_batch`).
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints

from rpfd.tracking.config import TrackerConfig
from rpfd.tracking.frames import odom_to_base_xy
from rpfd.tracking.joints import BOTTOM, N_CUES, TOP, CueNoise, JointObservation
from rpfd.tracking.measurement import CameraProjector
from rpfd.tracking.prior import PersonPrior
from rpfd.types import Pose2D

# Association components: left edge, right edge, box bottom v, box top v, the joints' u (only when the
# box gives no edge), then the joints' v (rows).
A_LEFT, A_RIGHT, A_BOTTOM, A_TOP = 0, 1, 2, 3
A_JOINTS = 4
A_ROWS = A_JOINTS + 4
N_ASSOC = A_ROWS + 4
# Row/column indices filling k 2x2 blocks on the diagonal of a (2k, 2k) matrix.
_BLOCK_IDX = {
    k: (np.repeat(np.arange(2 * k), 2), np.concatenate([[2 * i, 2 * i + 1, 2 * i, 2 * i + 1] for i in range(k)]).astype(int)
        if k else np.zeros(0, int))
    for k in range(N_CUES + 1)
}


class CueProjection:
    """One frame's sigma points of some tracks and their projections, as arrays over those tracks.

    sig (T, S, n); u, v (T, S, 6) cue pixels; w, ug (T, S) box width and ground-point u;
    amean (T, C), acov (T, C, C) box-space mean / covariance; bxy (T, 2) predicted base_link
    location; G, L (T, 6, 2, 2) pixel-noise geometry; in_view (T,).
    """

    __slots__ = ("sig", "u", "v", "w", "ug", "amean", "acov", "bxy", "G", "L", "in_view")

    def __init__(self, **arrays: np.ndarray):
        for k, a in arrays.items():
            setattr(self, k, a)


class TrackProjection:
    """One track's row of a :class:`CueProjection`: ``pred["u"]`` is that track's (S, 6) array, etc."""

    __slots__ = ("batch", "row")

    def __init__(self, batch: CueProjection, row: int):
        self.batch, self.row = batch, row

    def __getitem__(self, name: str):
        return getattr(self.batch, name)[self.row]


def gather(preds: list[TrackProjection]):
    """``take(name)``: the arrays ``name`` of these tracks' projections, stacked over the tracks."""
    b0 = preds[0].batch
    if all(p.batch is b0 for p in preds):
        idx = np.array([p.row for p in preds])
        return lambda name: getattr(b0, name)[idx]
    return lambda name: np.array([p[name] for p in preds])


class CueModel:
    """h(s) and R of the visible-joint tracker for a batch of tracks (module docstring)."""

    def __init__(self, proj: CameraProjector, cfg: TrackerConfig, points: MerweScaledSigmaPoints):
        self.camera = proj.camera
        self.cfg = cfg
        self.proj = proj
        self.points = points
        self.noise = CueNoise.from_config(cfg.joints)
        toward8 = np.concatenate([self.noise.toward, [0.0, 0.0]])
        self._toward8 = toward8 if np.any(toward8) else None  # None: no cue is moved (cam_points' fast path)

    def project(self, priors: list[PersonPrior], sig: np.ndarray, pose: Pose2D) -> CueProjection:
        """Every cue's pixels, the width and the box edges of the sigma points sig (T, 2n+1, n)."""
        hts = np.array([self._heights8(pr) for pr in priors])  # (T, 8)
        widths = np.array([pr.width for pr in priors])
        bxy = odom_to_base_xy(sig[..., :2], pose)  # (T, S, 2)
        cam = self.proj.cam_points(bxy, hts, self._toward8)  # (T, S, 8, 3)
        u, v = self.proj.pixels(cam)
        zref = np.maximum(cam[..., N_CUES, 2], 1e-3)
        w = self.camera.fx * widths[:, None] / zref  # (T, S)
        ug = u[..., N_CUES + 1]
        A = np.empty(sig.shape[:2] + (N_ASSOC,))
        A[..., A_LEFT] = ug - 0.5 * w
        A[..., A_RIGHT] = ug + 0.5 * w
        A[..., A_BOTTOM] = v[..., BOTTOM]
        A[..., A_TOP] = v[..., TOP]
        A[..., A_JOINTS:A_ROWS] = u[..., :4]
        A[..., A_ROWS:] = v[..., :4]
        Wm, Wc = self.points.Wm, self.points.Wc
        am = np.einsum("s,tsc->tc", Wm, A)
        dA = A - am[:, None, :]
        acov = np.einsum("s,tsc,tsd->tcd", Wc, dA, dA)
        # Pixel noise geometry at the predicted mean (sigma point 0), all cues of all tracks:
        # R_j = sigma_px^2 I + J_j diag(s_hor^2, s_hor^2, s_h^2) J_j^T + e^2 (J_j l)(J_j l)^T
        # (pixel_noise); the detection-specific sigma_px and e are added in measurement().
        T = len(priors)
        J = self.proj.jacobian(cam[:, 0, :N_CUES].reshape(-1, 3)).reshape(T, N_CUES, 2, 3)
        hstd2 = np.array([self._hstd2(pr) for pr in priors])  # (T, 6)
        s_hor2 = self.noise.sigma_hor ** 2
        G = (np.einsum("tjab,tjcb->tjac", J[..., :2], J[..., :2]) * s_hor2[None, :, None, None]
             + np.einsum("tja,tjc->tjac", J[..., 2], J[..., 2]) * hstd2[:, :, None, None])
        b0 = bxy[:, 0]
        rr = np.maximum(np.hypot(b0[:, 0], b0[:, 1]), 1e-6)
        lat = np.stack([-b0[:, 1] / rr, b0[:, 0] / rr], axis=-1)  # (T, 2) across the line of sight
        Jl = np.einsum("tjab,tb->tja", J[..., :2], lat)
        Lm = np.einsum("tja,tjc->tjac", Jl, Jl)
        # A joint's row also varies with the person's own posture and the prior's height uncertainty, not only
        # with the state: add that (the v-v term of G, as in the update's R) to the rows' predicted variance.
        idx = np.arange(A_ROWS, N_ASSOC)
        acov[:, idx, idx] += G[:, :4, 1, 1]
        # The unscented transform of the projection is only meaningful when every sigma point
        # lies well in front of the camera and the person is near the image: a track
        # beside or behind the robot cannot be associated (it is out of view).
        zmin = cam[..., :N_CUES + 2, 2].min(axis=(1, 2))
        um = u[:, 0, N_CUES + 1]
        W = self.camera.width
        in_view = (zmin > 0.15) & (um > -W) & (um < 2 * W) & np.isfinite(am).all(axis=1)
        return CueProjection(sig=sig, u=u[..., :N_CUES], v=v[..., :N_CUES], w=w, ug=ug, amean=am, acov=acov,
                             bxy=bxy[:, 0], G=G, L=Lm, in_view=in_view)

    def _heights8(self, pr: PersonPrior) -> np.ndarray:
        """Projected heights: the 6 cues, the width reference point, the ground point (cached on the prior)."""
        wr = self.cfg.joints.width_ref_height_frac
        cached = getattr(pr, "_heights8", None)
        if cached is None or cached[0] != wr:
            cached = (wr, np.array([*pr.heights, 0.0, pr.stature, wr * pr.stature, 0.0]))
            pr._heights8 = cached
        return cached[1]

    def _hstd2(self, pr: PersonPrior) -> np.ndarray:
        """Cue height variance: within-person variability plus the prior's own uncertainty."""
        h = getattr(pr, "_hstd2", None)
        if h is None:
            h = self.noise.sigma_h ** 2 + pr.cue_height_std() ** 2
            pr._hstd2 = h
        return h

    def box_components(self, obs: list[JointObservation]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The detections' box-space components z (D, C), their variances r and mask (eq. 6-7).

        The side edges, the box bottom (sole) and top (head top) v; when the box gives none
        of them (cut on both sides, no sole, no head top), the joints' u; and the visible joints'
        rows v (``association.use_joint_rows``). A joint's row at a known height says how far the
        person is even when the box is cut at the top and the bottom (a person crossing close in
        front, feet below and head above the image): the side edges alone cannot tell them from a
        far person standing at the same bearing.
        """
        a = self.cfg.association
        D = len(obs)
        z = np.zeros((D, N_ASSOC))
        r = np.ones((D, N_ASSOC))
        mask = np.zeros((D, N_ASSOC), dtype=bool)
        if D:
            box = np.array([o.box for o in obs])
            cut = np.array([o.cut for o in obs])
            valid = np.array([o.valid for o in obs])
            uv = np.array([o.uv for o in obs])
            bh = np.array([o.box_height for o in obs])
            bw = np.maximum(box[:, 2] - box[:, 0], 1.0)
            se2 = (a.edge_sigma_px + a.edge_rel_sigma * bw) ** 2
            z[:, A_LEFT:A_RIGHT + 1] = box[:, 0:3:2]
            r[:, A_LEFT:A_RIGHT + 1] = se2[:, None]
            mask[:, A_LEFT:A_RIGHT + 1] = ~cut[:, 0:3:2]
            sv2 = (a.bottom_sigma_px + self.cfg.joints.box_sigma_rel * bh) ** 2
            z[:, A_BOTTOM:A_TOP + 1] = uv[:, BOTTOM:TOP + 1, 1]
            r[:, A_BOTTOM:A_TOP + 1] = sv2[:, None]
            mask[:, A_BOTTOM:A_TOP + 1] = valid[:, BOTTOM:TOP + 1] & np.array([a.use_bottom, a.use_top])
            none = ~mask[:, :A_JOINTS].any(axis=1)
            if none.any():
                sp = np.array([o.sigma_px[:4] for o in obs])
                z[:, A_JOINTS:A_ROWS] = uv[:, :4, 0]
                r[:, A_JOINTS:A_ROWS] = (sp + a.edge_rel_sigma * bw[:, None]) ** 2
                mask[:, A_JOINTS:A_ROWS] = valid[:, :4] & none[:, None]
            if a.use_joint_rows:
                sp = np.array([o.sigma_px[:4] for o in obs])
                z[:, A_ROWS:] = uv[:, :4, 1]
                r[:, A_ROWS:] = sp ** 2
                mask[:, A_ROWS:] = valid[:, :4]
        return z, r, mask

    def measurement(self, obs: list[JointObservation], take, priors: list[PersonPrior]):
        """Each detection's measurement for :func:`rpfd.tracking.ukf.gated_update_batch` (eq. 5).

        Rows: the 6 pixel cues (u0, v0, u1, v1, ...), then the box width w = f_x M_W / z_ref,
        or the one whole edge u_g -+ w / 2 of a box cut on one side. R: per-cue 2x2 pixel
        blocks (:func:`pixel_noise`, its geometry from :meth:`project`) and the width's
        variance (relative noise of the detector and of the prior's width, plus the edge
        noise for a lone edge). ``take``: :func:`gather` of the tracks' projections.
        Returns zsig (T, S, 13), z (T, 13), R (T, 13, 13), present (T, 7).
        """
        T = len(obs)
        nc = N_CUES
        m = 2 * nc + 1
        valid = np.array([o.valid for o in obs])  # (T, 6)
        side = np.array([0 if o.width_valid else o.edge_side for o in obs])
        w_ok = np.array([o.width_valid or o.edge_side != 0 for o in obs])
        present = np.concatenate([valid, w_ok[:, None]], axis=1)
        sig = take("sig")
        zsig = np.empty((T, sig.shape[1], m))
        zsig[:, :, 0:2 * nc:2] = take("u")
        zsig[:, :, 1:2 * nc:2] = take("v")
        wsig = take("w")  # (T, S)
        ugs = take("ug")
        zsig[:, :, -1] = np.where(side[:, None] == 0, wsig, ugs + 0.5 * side[:, None] * wsig)
        uv = np.array([o.uv for o in obs])
        z = np.empty((T, m))
        z[:, :2 * nc] = uv.reshape(T, 2 * nc)
        z[:, -1] = [o.width if o.width_valid else (o.edge_u if o.edge_side else 0.0) for o in obs]
        sp2 = np.array([o.sigma_px for o in obs]) ** 2
        lat2 = np.array([o.lateral_extra_m for o in obs]) ** 2
        Rb = take("G") + lat2[..., None, None] * take("L")
        Rb[..., 0, 0] += sp2
        Rb[..., 1, 1] += sp2
        R = np.zeros((T, m, m))
        rr, cc = _BLOCK_IDX[nc]
        R[:, rr, cc] = Rb.reshape(T, -1)
        rel = np.array([math.hypot(self.noise.width_rel, pr.width_std / pr.width) for pr in priors])
        w0 = wsig[:, 0]
        se = self.cfg.association.edge_sigma_px
        R[:, -1, -1] = np.where(side == 0, (rel * w0) ** 2, (0.5 * rel * w0) ** 2 + se * se)
        return zsig, z, R, present
