"""The tracking template: a method is its hooks (TrackerBase.update does the frame loop and the lifecycle)."""

import numpy as np

from rpfd.tracking.association import mahalanobis_costs
from rpfd.tracking.config import TrackerConfig
from rpfd.tracking.frames import base_to_odom_xy, odom_to_base_xy
from rpfd.tracking.joints import BOTTOM
from rpfd.tracking.tracker import TrackerBase
from rpfd.types import FrameObservations, Pose2D
from test_tracking_ukf import DINGO, frames_static

R_PX2 = 25.0


class SolePointTracker(TrackerBase):
    """A third method in one class of hooks: the sole (box bottom) pixel on the ground, nothing else."""

    method = "sole-point"

    def observe(self, frame):
        return [o if o is not None and o.valid[BOTTOM] else None for o in self.joint_observations(frame)]

    def project(self, tracks, sigmas, pose):
        T, S = sigmas.shape[:2]
        cam = self.proj.cam_points(odom_to_base_xy(sigmas[..., :2].reshape(-1, 2), pose), np.zeros(1))[:, 0]
        u, v = self.proj.pixels(cam)
        px = np.stack([u, v], axis=-1).reshape(T, S, 2)
        for t, tr in enumerate(tracks):
            tr.sigmas, tr.pred = sigmas[t], px[t]
        mean = np.einsum("s,tsk->tk", self.points.Wm, px)
        dZ = px - mean[:, None]
        return mean, np.einsum("s,tsk,tsl->tkl", self.points.Wc, dZ, dZ)

    def association_costs(self, obs):
        mean, cov = self.frame_pred if self.tracks else (np.zeros((0, 2)), np.zeros((0, 2, 2)))
        z = np.array([o.uv[BOTTOM] for o in obs]).reshape(-1, 2)
        cost, _, feasible = mahalanobis_costs(mean, cov, z, np.full(z.shape, R_PX2), np.ones(z.shape, bool),
                                              self.assoc_gate)
        return cost, feasible

    def correct(self, pairs, pose):
        for tr, o in pairs:
            tr.ukf.update(o.uv[BOTTOM], tr.sigmas, tr.pred, R_PX2 * np.eye(2), 1, self.gate(2), self.gate(1))

    def initiate(self, o, pose):
        X, ok = self.camera.locate_from_joint(o.uv[BOTTOM], 0.0)
        if not ok:
            return None
        xy = base_to_odom_xy(X[:2], pose)
        return np.array([xy[0], xy[1], 0.0, 0.0]), np.diag([0.1, 0.1, 1.0, 1.0]), None


def test_a_method_of_hooks_tracks_confirms_and_deletes():
    cfg = TrackerConfig()
    trk = SolePointTracker(DINGO, cfg)
    frames = frames_static(DINGO, (3.0, 0.3), 30, seed=3)
    for f in frames:
        tracks = trk.update(f)
    assert len(tracks) == 1 and tracks[0].confirmed and tracks[0].hits == 30
    assert np.hypot(tracks[0].x - 3.0, tracks[0].y - 0.3) < 0.15
    t = frames[-1].t
    n = round(cfg.lifecycle.coast_s / 0.1)
    for k in range(n):  # nobody in view: the track coasts (growing covariance) for coast_s, then ends
        tracks = trk.update(FrameObservations(t=t + 0.1 * (k + 1), detections=[], odom=Pose2D(),
                                              image_size=(640, 480)))
        if k < n - 1:
            assert len(tracks) == 1 and tracks[0].misses == k + 1 and tracks[0].detection_index is None
            assert k == 0 or np.trace(tracks[0].cov) > trace
            trace = np.trace(tracks[0].cov)
    assert tracks == []


def test_deferred_refits_leave_the_next_frame_as_without_them():
    """``update(defer=True)`` + ``finish_deferred()`` (the daemon: model refits after the estimate is out):
    every frame's tracks equal the undeferred run's except the frames a refit happened in (reported
    before it), and the frame after each of those is equal again: the state carried on is the same."""
    from rpfd.sim.scenario import PRESETS, generate
    from rpfd.tracking import make_tracker

    seq = generate(PRESETS["dingo-pl"], seed=0)
    a, b = make_tracker("visible-joint", seq.camera), make_tracker("visible-joint", seq.camera)
    refit_frames, differ, n = [], [], 0
    for k, fr in enumerate(seq.frames[:400]):
        fits_before = sum(tr.n_fits for tr in b.tracks)
        ta = a.update(fr)
        tb = b.update(fr, defer=True)
        assert sum(tr.n_fits for tr in b.tracks) == fits_before or not b.tracks  # nothing fitted yet
        if b.finish_deferred() and sum(tr.n_fits for tr in b.tracks) > fits_before:
            refit_frames.append(k)
        pa = [(t.track_id, t.x, t.y, t.vx, t.vy) for t in ta]
        pb = [(t.track_id, t.x, t.y, t.vx, t.vy) for t in tb]
        if pa != pb:
            differ.append(k)
        n += 1
        assert [(t.track_id, *t.ukf.x) for t in a.tracks] == [(t.track_id, *t.ukf.x) for t in b.tracks]
    assert len(refit_frames) >= 2, refit_frames  # the sequence exercises refits
    assert set(differ) <= set(refit_frames) and differ, (differ, refit_frames)
    assert not b.finish_deferred()  # nothing left
