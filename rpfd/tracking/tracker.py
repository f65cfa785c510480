"""The multi-person tracking template: the frame loop and the track lifecycle, shared by every method.

A method is a subclass that fills in the hooks (the roles of a Stone Soup tracker);
the frame loop :meth:`TrackerBase.update` is the same for all:

1. ``observe(frame)``: what the method uses of each detection (None: ignored);
2. predict every track with its constant-velocity UKF (eq. 4:
   :func:`rpfd.tracking.ukf.predict_batch`, F and Q from ``walk_std``), then
   ``project(tracks, sigmas, pose)``: the measurement model applied to the sigma
   points, through the robot pose of this frame (ego-motion compensation);
3. ``associate(obs)``: (track, detection) pairs; by default one optimal
   assignment on ``association_costs(obs)``, confirmed tracks first
   (:meth:`TrackerBase.assign_cascade`);
4. ``correct_legs(frame, pose)``: the second measurement kind, the leg cluster of the frame's
   depth scan near each track (close range, :mod:`rpfd.tracking.legs`); then
   ``correct(pairs, pose)``: the UKF update of each other matched track with its detection (a
   track its legs place keeps its detection's box and appearance, not its cues); a track located
   by its legs but by no detection is not counted as missed, and a left-over detection showing its
   legs is attached to it (``attach_to_legs``);
5. lifecycle: hits and misses; a confirmed track unseen coasts on its prediction
   (covariance growing) for up to ``coast_s`` and is re-associated under its id
   when the person re-appears near it; tracks unseen longer (tentative ones after
   ``tentative_max_misses`` frames), whose position std exceeds ``max_pos_std_m``
   or whose state is not finite are deleted (``delete``); two tracks on one
   person are merged;
6. births: each unmatched detection starts a track at ``initiate(o, pose)``
   unless it lies within ``birth_min_dist_m`` of a track or overlaps the box of
   a track it gated with (no two tracks on one person); ``on_birth`` may then
   use the rest of the detection;
7. ``deferrable_work(pose)``: costly per-frame work whose result the next frame needs and this
   frame's tracks can do without (the visible-joint tracker's model refits: a least-squares fit of
   7-20 ms CPU a few times per person); then ``end_frame(pose)``: per-frame work after the lifecycle.
   ``update(frame, defer=True)`` leaves ``deferrable_work`` to :meth:`TrackerBase.finish_deferred`,
   which the daemon calls once the frame's estimate is out (off the frame-to-command path), or at
   the latest to the start of the next ``update``: either way the next frame starts from the same
   state as without ``defer``; only this frame's tracks are reported before that work.

The methods: :class:`rpfd.tracking.visible_joint.VisibleJointTracker` (the paper's)
and :class:`rpfd.tracking.single_joint.SingleJointTracker` (the baseline).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints

from rpfd.boxes import box_iou
from rpfd.errors import InputFormatError
from rpfd.geometry import CameraModel
from rpfd.tracking.association import assign
from rpfd.tracking.config import TrackerConfig
from rpfd.tracking.frames import pose_or_identity
from rpfd.tracking.joints import JointObservation, extract_all, validate
from rpfd.tracking.legs import leg_cluster, legs_update
from rpfd.tracking.measurement import CameraProjector
from rpfd.tracking.prior import PersonPrior, SampleWindow
from rpfd.tracking.ukf import GateTable, GatedUKF, constant_velocity, predict_batch
from rpfd.types import BodyModel, FeatureParts, FrameObservations, Pose2D, Track

Pair = tuple["TrackState", Any]  # a track and its detection's observation (``observe``)
Init = tuple[np.ndarray, np.ndarray, Any]  # initial state, its covariance, what the method used (for on_birth)


@dataclass
class TrackState:
    """Internal state of one track (the public :class:`rpfd.types.Track` is made from it)."""

    track_id: int
    ukf: GatedUKF
    born_t: float
    hits: int = 1
    misses: int = 0
    confirmed: bool = False
    box: np.ndarray | None = None
    detection_index: int | None = None
    feature: np.ndarray | None = None
    keypoints: np.ndarray | None = None
    parts: FeatureParts | None = None
    seen_t: float | None = None  # time of the last detection or leg cluster located it (coasting since then)
    # The person's own prior model (visible-joint: None until fitted) and the views it is fitted on.
    prior: PersonPrior | None = None
    samples: SampleWindow | None = None
    new_samples: int = 0
    n_fits: int = 0
    fits: list | None = None
    reject_streak: int = 0
    legs_seen: bool = False  # this frame: located by its legs in the depth scan (close range)
    body: BodyModel | None = None  # the person's body model as the method has fitted it (methods that fit one)
    # Per-frame scratch: sigma points and the method's projection of them.
    sigmas: np.ndarray | None = None
    pred: Any = None

    def __post_init__(self) -> None:
        if self.fits is None:
            self.fits = []

    def public(self) -> Track:
        x = self.ukf.x.tolist()
        return Track(
            track_id=self.track_id, x=x[0], y=x[1], vx=x[-2], vy=x[-1],
            cov=self.ukf.P[:2, :2].copy(), confirmed=self.confirmed, hits=self.hits, misses=self.misses,
            box=None if self.box is None else self.box.copy(), detection_index=self.detection_index,
            feature=self.feature, keypoints=self.keypoints, body=self.body, parts=self.parts,
        )


def _overlap_of_smaller(a, b) -> float:
    """Intersection of two boxes (x1, y1, x2, y2) over the smaller one's area."""
    w = min(float(a[2]), float(b[2])) - max(float(a[0]), float(b[0]))
    h = min(float(a[3]), float(b[3])) - max(float(a[1]), float(b[1]))
    if w <= 0 or h <= 0:
        return 0.0
    small = min((float(a[2]) - float(a[0])) * (float(a[3]) - float(a[1])),
                (float(b[2]) - float(b[0])) * (float(b[3]) - float(b[1])))
    return w * h / small if small > 0 else 0.0


class TrackerBase:
    """The template (module docstring). Subclasses set ``method`` and ``n_state`` and implement the hooks."""

    method: str = ""
    n_state: int = 4  # [x, y, *walk components, vx, vy]

    def __init__(self, camera: CameraModel, cfg: TrackerConfig):
        self.camera = camera
        self.cfg = cfg
        self.legs_fixes: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # this frame's depth fixes by track index
        c = cfg.ukf
        self.proj = CameraProjector(camera)
        self.points = MerweScaledSigmaPoints(self.n_state, alpha=c.alpha, beta=c.beta, kappa=c.kappa)
        self.gate = GateTable(c.gate_prob)
        self.assoc_gate = GateTable(cfg.association.gate_prob)
        self.tracks: list[TrackState] = []
        self.next_id = 1
        self.last_t: float | None = None
        self.last_obs: list[Any] = []
        self.frame_pred: Any = None  # this frame's ``project`` of all tracks (in order), None without tracks
        self._close: dict[tuple[int, int], int] = {}
        self._fq_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._deferred_pose: Pose2D | None = None  # the pose of a frame whose deferrable work is still to do

    # -- hooks --------------------------------------------------------------------
    @property
    def walk_std(self) -> tuple[float, ...]:
        """Random-walk std (per sqrt(s)) of the state components between position and velocity."""
        return ()

    def observe(self, frame: FrameObservations) -> list[Any]:
        """The method's observation of each detection, None where it is not used (default: :meth:`joint_observations`)."""
        return self.joint_observations(frame)

    def project(self, tracks: list[TrackState], sigmas: np.ndarray, pose: Pose2D) -> Any:
        """Measurement model of the sigma points (T, S, n) of these tracks; sets each track's ``sigmas`` and ``pred``.

        Returns what ``association_costs`` needs of all of them (kept as ``frame_pred``).
        """
        raise NotImplementedError

    def association_costs(self, obs: list[Any]) -> tuple[np.ndarray, np.ndarray]:
        """Cost and feasibility (T, D) of every track (``frame_pred``) with every observed detection."""
        raise NotImplementedError

    def associate(self, obs: list[Any]) -> tuple[list[tuple[int, int]], np.ndarray]:
        """(track index, index into ``obs``) pairs, and the feasibility (T, D) that births are checked with."""
        cost, feasible = self.association_costs(obs)
        return self.assign_cascade(cost, feasible), feasible

    def correct(self, pairs: list[Pair], pose: Pose2D) -> None:
        """The UKF update of each matched track with its detection's observation."""
        raise NotImplementedError

    def initiate(self, o: Any, pose: Pose2D) -> Init | None:
        """Initial state (odom) and covariance of a track from one observation; None: no track."""
        raise NotImplementedError

    def on_birth(self, tr: TrackState, o: Any, used: Any, pose: Pose2D) -> None:
        """A new track from ``o`` (``used``: what ``initiate`` took of it), before it is added."""

    def deferrable_work(self, pose: Pose2D) -> None:
        """Costly work at the end of the frame whose results only later frames need (model refits);
        ``update(frame, defer=True)`` leaves it to :meth:`finish_deferred`."""

    def end_frame(self, pose: Pose2D) -> None:
        """After the lifecycle of the frame (and again after deferred work: must be repeatable)."""

    def on_legs_view(self, tr: TrackState, o: Any, fix: tuple[np.ndarray, np.ndarray], pose: Pose2D) -> None:
        """A track its legs located this frame, matched to detection ``o``: ``fix`` is the legs' (z, R) in
        base_link (the depth measurement of the person's ground point)."""

    def attach_to_legs(self, frame: FrameObservations, pose: Pose2D, located: set[int],
                       dets: list[tuple[int, Any]]) -> list[tuple[int, int]]:
        """Second association stage, for tracks located by their legs but matched to no detection: a
        detection left over whose box holds the image of the track's legs (its ground point at 0.1-0.5 m
        up) shows that person - at this range they hide whatever is behind them there. The pair gives
        the track its box and appearance (the identifier's evidence) and no birth; its image cues are
        not fused (the depth cluster is the better measurement here, the cues of a cut view are not).
        Returns (track index, index into the observed detections) pairs."""
        pairs: list[tuple[int, int]] = []
        if not located or not dets:
            return pairs
        free = dict(dets)
        for ti in sorted(located):
            if not free:
                break
            x, y = pose.to_base(*self.tracks[ti].ukf.x[:2])
            uv = self.camera.project_base(np.array([[x, y, 0.1], [x, y, 0.3], [x, y, 0.5]]))
            uv = uv[np.isfinite(uv).all(axis=1)]
            best, best_d = None, math.inf
            for dj, det in free.items():
                b = np.asarray(det.box, dtype=float)
                inside = (uv[:, 0] >= b[0]) & (uv[:, 0] <= b[2]) & (uv[:, 1] >= b[1]) & (uv[:, 1] <= b[3])
                if inside.any():
                    d = abs(0.5 * (b[0] + b[2]) - float(uv[:, 0].mean()))
                    if d < best_d:
                        best, best_d = dj, d
            if best is not None:
                pairs.append((ti, best))
                del free[best]
        return pairs

    def correct_legs(self, frame: FrameObservations, pose: Pose2D,
                     boxes: dict[int, Any] | None = None) -> set[int]:
        """The second measurement kind: each track's legs in the frame's depth scan (close range,
        :mod:`rpfd.tracking.legs`); the indices of the tracks located. ``boxes``: track index -> the box
        (x1, y1, x2, y2) of the detection matched to it this frame: its legs are looked for under it.

        It runs before the image update, and the tracks it locates take no image cues this frame
        (``update``); the tracks it moved are projected again (``project``) from their new sigma points.
        """
        lc = self.cfg.legs
        self.legs_fixes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        if frame.scan is None or not lc.enabled or not self.tracks:
            return set()
        point_u, columns = None, None
        if boxes:
            _, point_u = self._scan_columns(frame)
        if point_u is not None:
            columns = [None] * len(self.tracks)
            for ti, box in boxes.items():
                b = np.asarray(box, dtype=float)
                columns[ti] = (float(b[0]), float(b[2]))
        fixes: list = []
        seen = legs_update([tr.ukf for tr in self.tracks], frame.scan, pose, self.camera.t_base[:2], lc,
                           self.gate(2), point_u, columns, fixes)
        self.legs_fixes = {i: f for i, f in enumerate(fixes) if f is not None}
        moved = [tr for tr, s in zip(self.tracks, seen) if s]
        if moved:
            for tr in moved:
                tr.legs_seen = True
            self.project(moved, np.array([tr.ukf.sigma_points() for tr in moved]), pose)
        return {i for i, s in enumerate(seen) if s}

    def _scan_columns(self, frame: FrameObservations) -> tuple[np.ndarray, np.ndarray | None]:
        """The frame's scan points (N, 2) in base_link and the image column of each (None: no points).
        The column is taken at knee height: the camera has no roll, so it hardly depends on the height."""
        pts = np.asarray(frame.scan.points, dtype=float).reshape(-1, 2)
        if not len(pts):
            return pts, None
        uv = self.camera.project_base(np.c_[pts, np.full(len(pts), 0.3)])
        return pts, np.where(np.isfinite(uv[:, 0]), uv[:, 0], -np.inf)

    def legs_under_boxes(self, frame: FrameObservations, boxes: list) -> list[bool]:
        """For each box (x1, y1, x2, y2): the depth scan shows free-standing legs under it (a cluster of the
        scan points in its columns, :func:`rpfd.tracking.legs.leg_cluster` from the nearest of them)."""
        lc = self.cfg.legs
        out = [False] * len(boxes)
        if frame.scan is None or not lc.enabled or not boxes:
            return out
        pts, point_u = self._scan_columns(frame)
        if point_u is None:
            return out
        rng = np.hypot(pts[:, 0], pts[:, 1])
        for i, box in enumerate(boxes):
            x1, x2 = float(box[0]), float(box[2])
            m = lc.box_margin * (x2 - x1)
            sel = (point_u >= x1 - m) & (point_u <= x2 + m) & (rng <= lc.max_range_m)
            if sel.sum() < lc.min_points:
                continue
            cand = pts[sel]
            start = cand[int(np.argmin(rng[sel]))]  # the legs are the nearest surface under a close person
            out[i] = leg_cluster(cand, (float(start[0]), float(start[1])), lc) is not None
        return out

    # -- the frame ------------------------------------------------------------------
    def finish_deferred(self) -> bool:
        """Do the last ``update(defer=True)``'s deferrable work now; False when there was none."""
        pose, self._deferred_pose = self._deferred_pose, None
        if pose is None:
            return False
        self.deferrable_work(pose)
        self.end_frame(pose)
        return True

    def update(self, frame: FrameObservations, *, defer: bool = False) -> list[Track]:
        """One frame (the template above). ``defer``: the frame's deferrable work waits for
        :meth:`finish_deferred` (or the next update); this frame's tracks are reported before it."""
        self.finish_deferred()
        dt = self._dt(frame)
        pose = pose_or_identity(frame.odom)
        obs = self.observe(frame)
        self.last_obs = obs
        self._predict(dt, pose)
        det_ids = [i for i, o in enumerate(obs) if o is not None]
        pairs, feasible = self.associate([obs[i] for i in det_ids])
        legs = self.correct_legs(frame, pose, {ti: frame.detections[det_ids[dj]].box for ti, dj in pairs})
        # A track its legs place this frame keeps its detection (box, appearance) but not the detection's
        # cues: at that range the view is cut (head, torso out of view) and the cut view's joints and width
        # misplace people by tens of cm, consistently, while depth measures the range itself.
        self.correct([(self.tracks[ti], obs[det_ids[dj]]) for ti, dj in pairs if ti not in legs], pose)
        for ti, dj in pairs:
            if ti in legs and ti in self.legs_fixes:
                self.on_legs_view(self.tracks[ti], obs[det_ids[dj]], self.legs_fixes[ti], pose)
        for ti, dj in pairs:
            self._mark_matched(self.tracks[ti], det_ids[dj], frame.detections[det_ids[dj]])
        matched_t = {ti for ti, _ in pairs}
        matched_d = {dj for _, dj in pairs}
        for ti, dj in self.attach_to_legs(frame, pose, legs - matched_t,
                                          [(dj, frame.detections[det_ids[dj]]) for dj in range(len(det_ids))
                                           if dj not in matched_d]):
            self._mark_matched(self.tracks[ti], det_ids[dj], frame.detections[det_ids[dj]])
            matched_t.add(ti)
            matched_d.add(dj)
        for ti, tr in enumerate(self.tracks):
            if ti not in matched_t:
                self._mark_missed(tr, seen=ti in legs)
        # Which tracks each unmatched detection gated with, taken before deletion reorders the list.
        unmatched = [(det_ids[dj], [self.tracks[ti].track_id for ti in np.flatnonzero(feasible[:, dj])]
                      if feasible.size else []) for dj in range(len(det_ids)) if dj not in matched_d]
        self.delete()
        self._merge_duplicates()
        for di, gated in unmatched:
            self._birth(obs[di], di, frame, pose, gated)
        if defer:
            self._deferred_pose = pose
        else:
            self.deferrable_work(pose)
        self.end_frame(pose)
        for tr in self.tracks:
            tr.sigmas = None
            tr.pred = None
            tr.legs_seen = False
        self.frame_pred = None
        return self.public_tracks()

    # -- time and prediction ---------------------------------------------------------
    def joint_observations(self, frame: FrameObservations) -> list[JointObservation | None]:
        """Joint observations of the frame's detections, None where the detection score is too low."""
        size = tuple(frame.image_size) if frame.image_size is not None else (self.camera.width, self.camera.height)
        ac = self.cfg.association
        keep = [i for i, d in enumerate(frame.detections) if float(d.score) >= ac.min_score]
        low = [i for i, d in enumerate(frame.detections) if ac.depth_min_score <= float(d.score) < ac.min_score]
        if low and frame.scan is not None:
            # A person close in front, seen from behind or cut by the border, scores low; depth showing their
            # legs under the box confirms them (a second stage for low scores, as ByteTrack's, with evidence).
            # Only an isolated box: overlapping another person's, its cut view would be the identifier's
            # (poor) appearance evidence exactly where two people must be told apart.
            low = [i for i in low if not any(j != i and _overlap_of_smaller(frame.detections[i].box,
                                                                            frame.detections[j].box) > 0.3
                                             for j in range(len(frame.detections)))]
            ok = self.legs_under_boxes(frame, [frame.detections[i].box for i in low])
            keep = sorted(keep + [i for i, k in zip(low, ok) if k])
        obs: list[JointObservation | None] = [None] * len(frame.detections)
        for i, o in zip(keep, extract_all([frame.detections[i] for i in keep], size, self.cfg.joints)):
            obs[i] = o
        return obs

    def _dt(self, frame: FrameObservations) -> float:
        for i, d in enumerate(frame.detections):
            validate(d, i)
        t = float(frame.t)
        if not math.isfinite(t):
            raise InputFormatError(f"frame time is not finite (got {frame.t!r})", field="t")
        if self.last_t is not None and t < self.last_t - 1e-9:
            raise InputFormatError(f"frame time goes backwards: {t} after {self.last_t}", field="t")
        dt = 0.0 if self.last_t is None else min(t - self.last_t, self.cfg.ukf.max_dt)
        self.last_t = t
        return dt

    def _FQ(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(dt, 6)
        fq = self._fq_cache.get(key)
        if fq is None:
            fq = constant_velocity(dt, self.cfg.ukf.accel_std, self.walk_std)
            if len(self._fq_cache) > 64:
                self._fq_cache.clear()
            self._fq_cache[key] = fq
        return fq

    def _predict(self, dt: float, pose: Pose2D) -> None:
        """Every track predicted (eq. 4) and its sigma points projected, all tracks at once."""
        self.frame_pred = None
        if not self.tracks:
            return
        F, Q = self._FQ(dt)
        X, P, sig = predict_batch(np.array([tr.ukf.x for tr in self.tracks]), np.array([tr.ukf.P for tr in self.tracks]),
                                  F, Q, self.points, self.cfg.ukf.max_speed)
        for t, tr in enumerate(self.tracks):
            tr.ukf.x, tr.ukf.P = X[t], P[t]
        self.frame_pred = self.project(self.tracks, sig, pose)

    # -- association ------------------------------------------------------------------
    def assign_cascade(self, cost: np.ndarray, feasible: np.ndarray) -> list[tuple[int, int]]:
        """Optimal assignment, confirmed tracks first, then tentative ones on the detections left.

        A tentative track (often a false positive's) may not win a confirmed track's
        person because it happens to be nearer this frame.
        """
        if cost.size == 0:
            return []
        conf = np.array([tr.confirmed for tr in self.tracks], dtype=bool)
        if conf.all() or not conf.any():  # one class of tracks: a single assignment
            return assign(cost, feasible)
        pairs: list[tuple[int, int]] = []
        used = np.zeros(cost.shape[1], dtype=bool)
        for rows in (np.flatnonzero(conf), np.flatnonzero(~conf)):
            if len(rows) == 0:
                continue
            cols = np.flatnonzero(~used)
            if len(cols) == 0:
                break
            sub = assign(cost[np.ix_(rows, cols)], feasible[np.ix_(rows, cols)])
            for r, c in sub:
                pairs.append((int(rows[r]), int(cols[c])))
                used[cols[c]] = True
        return pairs

    # -- lifecycle ----------------------------------------------------------------------
    def _mark_matched(self, tr: TrackState, det_index: int, det) -> None:
        tr.hits += 1
        tr.misses = 0
        tr.detection_index = det_index
        tr.box = np.asarray(det.box, dtype=float)[:4].copy()
        tr.feature = det.feature
        tr.keypoints = det.keypoints
        tr.parts = det.parts
        tr.seen_t = self.last_t
        if tr.hits >= self.cfg.lifecycle.confirm_hits:
            tr.confirmed = True

    def _mark_missed(self, tr: TrackState, seen: bool = False) -> None:
        """No detection this frame; ``seen``: located by another sensor (the depth scan), so not a miss."""
        tr.misses = 0 if seen else tr.misses + 1
        if seen:  # located (by depth): not coasting
            tr.seen_t = self.last_t
        tr.detection_index = None
        tr.feature = None
        tr.keypoints = None
        tr.parts = None

    def delete(self) -> None:
        """Drop the tracks unseen too long (confirmed: ``coast_s``; tentative: ``tentative_max_misses``
        frames), too uncertain (2x2 position std) or not finite. A confirmed track unseen for less coasts:
        its prediction (eq. 4, covariance growing) is output, and association may pick it up again."""
        lc = self.cfg.lifecycle
        t = self.last_t
        if self.tracks:
            P = np.array([tr.ukf.P[:2, :2] for tr in self.tracks])
            a, b, d = P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]
            pos_std = np.sqrt(np.maximum(0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b * b), 0.0))  # 2x2 max eig
            finite = np.isfinite(np.array([tr.ukf.x for tr in self.tracks])).all(axis=1)
            ok = (finite & (pos_std <= lc.max_pos_std_m)).tolist()
            self.tracks = [
                tr for tr, k in zip(self.tracks, ok)
                if k and (t - tr.seen_t < lc.coast_s - 1e-6 if tr.confirmed else tr.misses < lc.tentative_max_misses)
            ]

    def _merge_duplicates(self) -> None:
        """Two tracks closer than merge_dist_m for merge_frames frames in a row: drop the younger."""
        lc = self.cfg.lifecycle
        n = len(self.tracks)
        if n < 2:
            self._close.clear()
            return
        xy = np.array([tr.ukf.x[:2] for tr in self.tracks])
        d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
        ii, jj = np.nonzero(d < lc.merge_dist_m)
        upper = ii < jj  # each pair once, in row-major order
        ii, jj = ii[upper], jj[upper]
        close: dict[tuple[int, int], int] = {}
        drop: set[int] = set()
        for i, j in zip(ii, jj):
            a, b = self.tracks[i], self.tracks[j]
            # Both seen this frame on different detections: two people side by side, not a duplicate.
            if a.detection_index is not None and b.detection_index is not None:
                continue
            key = (min(a.track_id, b.track_id), max(a.track_id, b.track_id))
            close[key] = self._close.get(key, 0) + 1
            if close[key] >= lc.merge_frames:
                older, younger = (a, b) if (a.confirmed, a.hits, -a.track_id) >= (b.confirmed, b.hits, -b.track_id) else (b, a)
                drop.add(younger.track_id)
        self._close = close
        if drop:
            self.tracks = [tr for tr in self.tracks if tr.track_id not in drop]

    def _birth(self, o: Any, di: int, frame: FrameObservations, pose: Pose2D, gated_ids: list[int]) -> None:
        init = self.initiate(o, pose)
        if init is None:
            return
        x0, P0, used = init
        a = self.cfg.association
        for tr in self.tracks:
            if math.hypot(tr.ukf.x[0] - x0[0], tr.ukf.x[1] - x0[1]) < a.birth_min_dist_m:
                return
            # A second detection of someone already tracked: in that track's gate and overlapping its box.
            if tr.box is not None and tr.track_id in gated_ids and box_iou(tr.box, o.box) > a.birth_iou:
                return
        tr = TrackState(track_id=self._new_id(), ukf=GatedUKF(x0, P0, self.points), born_t=float(frame.t), hits=0)
        self.on_birth(tr, o, used, pose)
        self._mark_matched(tr, di, frame.detections[di])
        self.tracks.append(tr)

    def _new_id(self) -> int:
        i = self.next_id
        self.next_id += 1
        return i

    def public_tracks(self) -> list[Track]:
        return [tr.public() for tr in self.tracks]
