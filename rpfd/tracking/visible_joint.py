"""The visible-joint multi-person tracker (paper section III): the hooks of :class:`TrackerBase`.

- measurement model (``project``): every cue of the track's person model, the box
  width and the box edges (:class:`rpfd.tracking.cue_model.CueModel`);
- association (``association_costs``): in box space (eq. 6-7,
  :mod:`rpfd.tracking.association`), gated, only tracks in view;
- update (``correct``): each matched track with the pixels of all its visible cues
  (eq. 5, :func:`rpfd.tracking.ukf.gated_update_batch`), each cue gated on its own;
  a track whose detection keeps associating while no cue agrees is re-located;
- initiation (``initiate``, ``on_birth``): from the detection's most *informative*
  cue (eq. 3: among the visible cues, the one whose ray-cast location has the
  smallest range std given its pixel and height noise; the paper's neck > hip >
  knee > ankle order is what this gives when those noises are equal and the rays
  steep, but not for a joint at the camera's height), then the other cues fused;
- ``deferrable_work``: per-person prior models refitted on windows of views where the sole
  and at least two joints are seen (a legs-only view at close range pins the lower
  heights precisely, a far full view the upper ones) (:mod:`rpfd.tracking.prior`),
  at most ``max_fits_per_frame`` per frame; the daemon runs it after the frame's estimate
  is out (``update(defer=True)``); ``end_frame``: each track's body model from its prior.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rpfd.geometry import CameraModel
from rpfd.tracking.association import mahalanobis_costs
from rpfd.tracking.config import TrackerConfig
from rpfd.tracking.cue_model import N_ASSOC, CueModel, TrackProjection, gather
from rpfd.tracking.frames import base_to_odom_xy, odom_to_base_xy
from rpfd.tracking.joints import BOTTOM, N_CUES, JointObservation
from rpfd.tracking.prior import PersonPrior, SampleWindow, combine_fits, fit_prior
from rpfd.tracking.tracker import Pair, TrackerBase, TrackState
from rpfd.tracking.ukf import clamp_speed, gated_update_batch
from rpfd.types import Pose2D

WIDTH_CUE = N_CUES  # index of the box-width cue (after the 6 pixel cues)


class VisibleJointTracker(TrackerBase):
    """The paper's tracker: any visible joint (and box cue) updates a per-person UKF."""

    method = "visible-joint"
    n_state = 4

    def __init__(self, camera: CameraModel, cfg: TrackerConfig | None = None):
        super().__init__(camera, cfg or TrackerConfig())
        self.model = CueModel(self.proj, self.cfg, self.points)
        self.noise = self.model.noise
        self.default_prior = PersonPrior.default(self.cfg.prior)
        self._frames_since_fit = 0

    def _prior(self, tr: TrackState) -> PersonPrior:
        return tr.prior if tr.prior is not None else self.default_prior

    # -- hooks ------------------------------------------------------------------------
    def project(self, tracks: list[TrackState], sigmas: np.ndarray, pose: Pose2D):
        batch = self.model.project([self._prior(tr) for tr in tracks], sigmas, pose)
        for t, tr in enumerate(tracks):
            tr.sigmas = sigmas[t]
            tr.pred = TrackProjection(batch, t)
        return batch

    def association_costs(self, obs: list[JointObservation]) -> tuple[np.ndarray, np.ndarray]:
        T, D = len(self.tracks), len(obs)
        fp = self.frame_pred
        mean = fp.amean if T else np.zeros((0, N_ASSOC))
        cov = fp.acov if T else np.zeros((0, N_ASSOC, N_ASSOC))
        z, r, mask = self.model.box_components(obs)
        cost, _, feasible = mahalanobis_costs(mean, cov, z, r, mask, self.assoc_gate)
        if T and D:
            feasible[~fp.in_view] = False
        return cost, feasible

    def correct(self, pairs: list[Pair], pose: Pose2D) -> None:
        self._fuse([(tr, o, None) for tr, o in pairs], pose)

    def initiate(self, o: JointObservation, pose: Pose2D):
        return self._initial_state(o, self.default_prior, pose)

    def on_birth(self, tr: TrackState, o: JointObservation, used: int, pose: Pose2D) -> None:
        self._fuse([(tr, o, used)], pose)  # the cues but the one the track was started from

    def on_legs_view(self, tr: TrackState, o: JointObservation, fix, pose: Pose2D) -> None:
        """A view located by depth joins the fit window (``prior.depth_views``): its range, measured, fixes
        the scale as the sole's ray does, so the image rows give the heights. The view's cues are not fused
        (``update``): this feeds the model only."""
        pc = self.cfg.prior
        if not pc.depth_views or o.n_scale_cues < pc.depth_view_min_cues:
            return
        if tr.samples is None:
            tr.samples = SampleWindow(pc)
        xy, cov = fix
        tr.samples.add(dataclasses.replace(o, anchor=(np.asarray(xy, dtype=float), np.asarray(cov, dtype=float))),
                       float(np.hypot(xy[0], xy[1])))
        tr.new_samples += 1

    def deferrable_work(self, pose: Pose2D) -> None:
        self._refit_priors(pose)

    def end_frame(self, pose: Pose2D) -> None:
        for tr in self.tracks:  # the model each track is located with: its fit, else the default
            tr.body = self._prior(tr).body()

    # -- the UKF update with the visible cues (eq. 5) ---------------------------------
    def _fuse(self, items: list[tuple[TrackState, JointObservation, int | None]], pose: Pose2D) -> list[int]:
        """UKF updates (eq. 5) of many tracks, each with its own detection's visible cues but ``exclude``.

        Returns the number of accepted cues of each. Every detection showing the sole and
        two joints adds a view to its track's prior-fit window.
        """
        if not items:
            return []
        for tr, _, _ in items:
            if tr.pred is None:  # a newborn track
                self.project([tr], tr.ukf.sigma_points()[None], pose)
        trs = [it[0] for it in items]
        obs = [it[1] for it in items]
        take = gather([tr.pred for tr in trs])
        zsig, z, R, present = self.model.measurement(obs, take, [self._prior(tr) for tr in trs])
        valid = present[:, :N_CUES]
        anchored = (valid[:, BOTTOM] & (valid[:, :4].sum(axis=1) >= 2)).tolist()  # JointObservation.anchored
        for n, (_, _, exclude) in enumerate(items):
            if exclude is not None:
                present[n, exclude] = False
        X = np.array([tr.ukf.x for tr in trs])
        P = np.array([tr.ukf.P for tr in trs])
        Xn, Pn, acc = gated_update_batch(X, P, take("sig"), zsig, z, R, self.points, present, N_CUES,
                                         self.gate(2), self.gate(1))
        clamp_speed(Xn, self.cfg.ukf.max_speed)
        n_acc = acc.sum(axis=1).tolist()
        any_cue = present.any(axis=1).tolist()
        ranges = np.hypot(*take("bxy").T).tolist()
        for n, tr in enumerate(trs):
            o = obs[n]
            if n_acc[n]:
                tr.ukf.x = Xn[n]
                tr.ukf.P = Pn[n]
            if n_acc[n] == 0 and any_cue[n]:
                tr.reject_streak += 1
                if tr.reject_streak >= 3 and not tr.legs_seen:  # (its legs in depth say where it is)
                    # The detection keeps associating but no cue agrees with the state: re-locate.
                    self._relocate(tr, o, pose)
            else:
                tr.reject_streak = 0
            if anchored[n]:
                if tr.samples is None:
                    tr.samples = SampleWindow(self.cfg.prior)
                tr.samples.add(o, ranges[n])
                tr.new_samples += 1
            tr.pred = None
        return n_acc

    # -- initiation (eq. 3 from the most informative cue) -------------------------------
    def locate(self, o: JointObservation, prior: PersonPrior) -> tuple[np.ndarray, np.ndarray, int] | None:
        """Ground location (base_link xy), its 2x2 covariance and the cue used, from one detection.

        Every visible cue is ray-cast (eq. 3) at its prior height; its range std
        comes from perturbing the pixel by its noise and the height by its
        uncertainty; the width cue gives range z = f_x M_W / w. The cue with the
        smallest range std wins.
        """
        cam = self.camera
        hts = prior.cue_heights()
        hsd = np.sqrt(self.noise.sigma_h ** 2 + prior.cue_height_std() ** 2)
        best = None
        for j in np.flatnonzero(o.valid):
            uv = o.uv[j]
            pts = np.array([uv, uv + [0.0, o.sigma_px[j]], uv])
            h = np.array([hts[j], hts[j], hts[j] + hsd[j]])
            X, ok = cam.locate_from_joint(pts, h)
            if not ok[0]:
                continue
            xy = X[0, :2].copy()
            rng = float(np.hypot(xy[0], xy[1]))
            if not 0.2 < rng < self.cfg.lifecycle.max_range_m:
                continue
            if self.noise.toward[j] > 0:
                xy *= (rng + self.noise.toward[j]) / rng
                rng += self.noise.toward[j]
            dr = [float(np.hypot(*X[i, :2])) - (rng - self.noise.toward[j]) if ok[i] else np.inf for i in (1, 2)]
            sr = math.sqrt(dr[0] ** 2 + dr[1] ** 2 + self.noise.sigma_hor[j] ** 2)
            if best is None or sr < best[1] - 1e-9:
                best = (xy, sr, int(j))
        if o.width_valid and o.width > 1.0:
            u_c = 0.5 * (o.box[0] + o.box[2])
            ray = cam.R_base_opt @ (cam.K_inv @ np.array([u_c, cam.cy, 1.0]))
            th = math.atan2(ray[1], ray[0])
            a2 = self.proj.A[2]
            zc = cam.fx * prior.width / o.width
            h_ref = self.cfg.joints.width_ref_height_frac * prior.stature
            den = a2[0] * math.cos(th) + a2[1] * math.sin(th)
            if den > 1e-6:
                rng = (zc - a2[2] * h_ref + self.proj.At[2]) / den
                rel = math.hypot(self.noise.width_rel, prior.width_std / prior.width)
                sr = rng * rel
                if 0.2 < rng < self.cfg.lifecycle.max_range_m and (best is None or sr < best[1]):
                    best = (np.array([rng * math.cos(th), rng * math.sin(th)]), sr, WIDTH_CUE)
        if best is None:
            return None
        xy, sr, j = best
        rng = float(np.hypot(*xy))
        sl = rng * (float(o.sigma_px[min(j, N_CUES - 1)]) / cam.fx) + float(self.noise.sigma_hor[min(j, N_CUES - 1)])
        sl = math.hypot(sl, float(o.lateral_extra_m[min(j, N_CUES - 1)]))
        c, s = xy[0] / rng, xy[1] / rng
        Rm = np.array([[c, -s], [s, c]])
        m = self.cfg.ukf.init_pos_min_std
        cov = Rm @ np.diag([max(sr, m) ** 2, max(sl, m) ** 2]) @ Rm.T
        return xy, cov, j

    def _initial_state(self, o: JointObservation, prior: PersonPrior, pose: Pose2D):
        loc = self.locate(o, prior)
        if loc is None:
            return None
        xy_b, cov_b, j = loc
        xy_o = base_to_odom_xy(xy_b, pose)
        Rr = pose.rotation()
        P = np.zeros((4, 4))
        P[:2, :2] = Rr @ cov_b @ Rr.T
        P[2:, 2:] = np.eye(2) * self.cfg.ukf.init_vel_std ** 2
        return np.array([xy_o[0], xy_o[1], 0.0, 0.0]), P, j

    def _relocate(self, tr: TrackState, o: JointObservation, pose: Pose2D) -> None:
        init = self._initial_state(o, self._prior(tr), pose)
        if init is None:
            return
        x0, P0, _ = init
        tr.ukf.x = x0
        tr.ukf.P = P0
        tr.reject_streak = 0

    # -- prior refits -----------------------------------------------------------------
    def _refit_priors(self, pose: Pose2D) -> None:
        pc = self.cfg.prior
        self._frames_since_fit += 1
        if self._frames_since_fit < pc.fit_interval_frames:
            return
        due = []
        for tr in self.tracks:
            # Tentative tracks (often false positives) wait: fits cost milliseconds.
            if not tr.confirmed or tr.samples is None or len(tr.samples) < pc.min_frames:
                continue
            gap = pc.min_frames if tr.n_fits == 0 else min(pc.refit_every * 2 ** (tr.n_fits - 1), 16 * pc.refit_every)
            if tr.new_samples >= gap:
                due.append((tr.n_fits, -tr.new_samples, tr.track_id, tr))
        due.sort(key=lambda d: d[:3])
        for *_, tr in due[: pc.max_fits_per_frame]:
            self._refit(tr, pose)
            self._frames_since_fit = 0

    def _refit(self, tr: TrackState, pose: Pose2D) -> None:
        pc = self.cfg.prior
        samples = tr.samples.select(pc.fit_frames)
        fit = fit_prior(samples, self.proj, pc, self.noise, self._prior(tr), self.cfg.joints.width_ref_height_frac)
        tr.new_samples = 0
        tr.n_fits += 1
        if fit is None or not np.all(np.isfinite(fit.prior.heights)):
            return
        old = self._prior(tr)
        tr.fits.append(fit.prior)
        tr.prior = combine_fits(tr.fits) if pc.average_fits else fit.prior
        if pc.recenter:
            # A new model scales the person's heights about the camera, and ranges with them
            # (h_j - gamma and the range scale together): move the track radially by the same
            # factor and widen its radial std by the move, so that its next cues, projected
            # with the new model, are neither inconsistent nor gated out.
            k = tr.prior.stature / old.stature
            bxy = odom_to_base_xy(tr.ukf.x[None, :2], pose)[0]
            rng = float(np.hypot(*bxy))
            if rng > 1e-3 and abs(k - 1.0) < 0.3:
                tr.ukf.x[:2] = base_to_odom_xy(bxy * k, pose)
                d = base_to_odom_xy(bxy / rng, pose) - base_to_odom_xy(np.zeros(2), pose)
                tr.ukf.P[:2, :2] += ((k - 1.0) * rng) ** 2 * np.outer(d, d)
