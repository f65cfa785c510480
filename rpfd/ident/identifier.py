"""Target identification: the state machine that decides, every frame, which track is the person to follow.

States (``TargetEstimate.state``)::

    initial --choice--> training --initial_samples learnt--> tracking
    tracking --track died / confidence < lost_below--> lost
    lost --a candidate passes one frame--> re-identifying --N consecutive frames--> tracking
    re-identifying --no candidate passes--> lost

and ``occluded``, reported instead of training/tracking on a frame where the followed
track is not seen and the tracker coasts it (its prediction, covariance growing).

Trust. While the followed track is associated, nobody is close enough to be confused
with it (no other track within ``gate_m``, no box overlapping its box) and its identity
was checked since the last ambiguity, the tracker's continuous track is the evidence:
c_frame = m (the look does not lower it; the chosen person's track cannot be switched
away), and the new look is learnt. Appearance decides on ambiguity: someone near (the
fusion below on every such frame), then, nobody near, the next ``accept_frames_gated``
views are checked (after a re-appearance from coasting, a re-identification or a
switch too) with the ridge score alone: more like the target than like the others seen
(:meth:`rpfd.ident.appearance_model.PartAppearanceModel.confidence`). Appearance is
part-aware: a view is scored on the body regions it shows.

Choice: the detection named by ``FrameObservations.target``, an explicit
``select(track_id)``, a gesture (wrist above the head), or by itself the nearest
confirmed person ahead in a cone (:mod:`rpfd.ident.selection`).

Fusion of appearance and motion. For the followed track, with a(x) the
appearance confidence of its feature (:mod:`rpfd.ident.appearance_model`) and
m the motion consistency of its position p with our constant-velocity
prediction p^ of the target,

    m = exp(-|p - p^|^2 / (2 g^2)),      c_frame = a ((1 - w_m) + w_m m),
    c_t = alpha c_{t-1} + (1 - alpha) c_frame                  (confidence reported)

with g the motion gate radius (``gate_m``, growing with ``gate_growth_mps``
times the time since the target was last seen) and w_m = ``motion_weight``.
A track without an appearance vector this frame uses a = ``no_feature_confidence``;
while the followed track's box overlaps another person's, its vector is a mix
of both people and c_t is held (neither raised nor lowered by it).

Hysteresis. A person who crosses in front of the target may be associated with
the target's track by the tracker (the track "steals" the target); the
appearance confidence then drops and, below ``lost_below``, the target is
dropped. A re-identification candidate must score a(x) >= ``accept_above`` on
``accept_frames`` consecutive frames, or ``accept_frames_gated`` frames when it
is also inside the motion gate of the lost target's predicted position, or
``accept_frames_strong`` frames when it scores above ``strong_above``; these two
fast paths only while no other candidate passing that frame comes within
``switch_margin`` of its appearance, and a candidate is taken only if none
passing scores higher (a look-alike beside the target). While
tracking, another person whose appearance beats the followed track's by
``switch_margin`` on as many consecutive frames takes the target: this undoes
a wrong re-identification once the right person is seen again. When, on one
frame, the followed track looks like someone else (a < ``lost_below``) while a
track inside the motion gate looks like the target by 2 ``switch_margin`` more,
the tracker has swapped identities: the switch is immediate.

Probation. The fast paths (gated, strong, swap) accept on fewer than
``accept_frames`` looks; such a track is reported at once but stays on
probation until it has shown ``accept_frames`` looks in all (those that took
it included): if their mean appearance is below ``accept_above`` it is dropped
(state ``lost``; it is no longer favoured by the gate) and the motion gate goes
back to the target's own last sighting. Nothing is learnt from a track on
probation. Without this, a look-alike that passes two frames near the lost
target's position is followed for as long as it scores between ``lost_below``
and ``accept_above`` - the hysteresis band meant for a confirmed target whose
look swings.

Learning happens only in ``training``/``tracking`` at confidence >=
``learn_min_confidence``, off probation, from frames where the target was
observed, has an appearance vector and its box overlaps no other person's box:
the target's vector is a positive sample, every other confirmed track's vector
a negative.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from rpfd.boxes import box_iou, overlap_fraction
from rpfd.errors import InputFormatError
from rpfd.geometry import CameraModel
from rpfd.ident.appearance_model import Look, PartAppearanceModel
from rpfd.ident.config import IdentificationConfig
from rpfd.ident.selection import AutoSelector, GestureDetector
from rpfd.tracking.frames import track_in_base
from rpfd.types import FrameObservations, Pose2D, TargetEstimate, Track


class IdentState(str, Enum):
    INITIAL = "initial"
    TRAINING = "training"
    TRACKING = "tracking"
    OCCLUDED = "occluded"  # reported only: training/tracking, the target's track coasting unseen this frame
    LOST = "lost"
    REID = "re-identifying"


@dataclass
class IdentEvent:
    """A state change or a decision, for logs and tests."""

    t: float
    kind: str  # "select", "trained", "lost", "reid", "switch", "reset"
    track_id: int | None
    detail: str = ""


@dataclass
class _Anchor:
    """Last confident sighting of the target in odom, for prediction while it is lost."""

    t: float
    x: float
    y: float
    vx: float
    vy: float
    box: np.ndarray | None = None  # the sighting's box, when it was a fresh detection
    yaw: float = 0.0  # robot yaw in odom at the sighting (the image gate needs a still camera)

    def predict(self, t: float, max_dt: float) -> tuple[float, float]:
        dt = min(max(t - self.t, 0.0), max_dt)
        return self.x + self.vx * dt, self.y + self.vy * dt


@dataclass
class _Candidate:
    """The evidence that one track is the target, over its current streak of frames."""

    streak: int = 0  # consecutive frames passing the acceptance test
    strong: int = 0  # consecutive frames above strong_above (re-identification only)
    looks: list[float] = field(default_factory=list)  # appearance of each frame of the streak
    pos: tuple[float, float] | None = None  # last odom position (re-identification only)


@dataclass
class _EndedCandidate:
    """A candidate whose track ended at time t: a new track starting next to it inherits its evidence."""

    t: float
    x: float
    y: float
    evidence: _Candidate


def _estimate_from_track(t: float, track: Track, pose: Pose2D) -> TargetEstimate:
    """The track as a TargetEstimate in base_link (``rpfd.tracking.frames.track_in_base``)."""
    x, y, vx, vy, cov = track_in_base(track, pose)
    return TargetEstimate(t=t, track_id=track.track_id, x=x, y=y, vx=vx, vy=vy, cov=cov,
                          box=None if track.box is None else np.asarray(track.box, dtype=float))


class Identifier:
    """Chooses, learns and re-identifies the target (see module docstring). One instance per camera stream."""

    #: an explicit choice by detection index expires if no track picks up that box within this time, s
    PENDING_BOX_S = 1.0
    #: IoU a track's box must reach with the box named by ``frame.target`` to inherit the choice
    PENDING_IOU = 0.3
    #: IoU from which two boxes are one detection (the usual same-object criterion)
    SAME_BOX_IOU = 0.5
    CONTAINED = 0.7  # overlap (of the smaller box) from which a box counts as inside another (_overlaps)

    def __init__(self, cfg: IdentificationConfig, camera: CameraModel):
        self.cfg = cfg
        self.camera = camera
        self.model = PartAppearanceModel(cfg.appearance)
        self.auto = AutoSelector(cfg.selection)
        self.gestures = GestureDetector(cfg.gesture)
        self.events: deque[IdentEvent] = deque(maxlen=1000)
        self._pending_id: int | None = None
        # select()/reset() may come from another thread (a daemon command) while update() runs.
        self._lock = threading.RLock()
        self.reset(_log=False)

    # -- public API -------------------------------------------------------------
    @property
    def state(self) -> IdentState:
        """The state of the last output (``OCCLUDED`` while the followed track coasts unseen)."""
        return IdentState.OCCLUDED if self._occluded else self._state

    @property
    def target_id(self) -> int | None:
        return self._target

    @property
    def confidence(self) -> float:
        return self._conf

    def _trained(self) -> bool:
        return self.model.ready and self.model.n_pos >= self.cfg.appearance.initial_samples

    def select(self, track_id: int) -> None:
        """Follow the track ``track_id`` from the next update on (waits until the track exists)."""
        with self._lock:
            self._pending_id = int(track_id)

    def reset(self, _log: bool = True) -> None:
        """Forget the target and its appearance model; back to ``initial``."""
        with self._lock:
            self._reset(_log)

    def _reset(self, _log: bool) -> None:
        t_reset = getattr(self, "_t_last", None) or 0.0
        self._state = IdentState.INITIAL
        self._target: int | None = None
        self._conf = 0.0
        self._anchor: _Anchor | None = None
        self._yaw = 0.0
        self._cands: dict[int, _Candidate] = {}  # re-identification candidates by track id
        self._ended: list[_EndedCandidate] = []  # candidates whose track ended, for inheritance
        self._switch: dict[int, _Candidate] = {}  # while tracking: other tracks that may take the target
        # Probation of a re-identified / switched-to track: its looks so far (None = confirmed), and the
        # gate anchor from before it was taken, restored if it is not confirmed.
        self._probation: list[float] | None = None
        self._probation_anchor: _Anchor | None = None
        self._suspect: int | None = None
        # The followed track's identity is re-checked by appearance (looks still to see) after an ambiguity:
        # someone near, a re-appearance after coasting, a re-identification or a switch.
        self._verify = 0
        self._unseen = False  # the followed track was not seen on the last frame (coasting)
        self._occluded = False  # the last output was the followed track's prediction
        self._adopted = False  # the followed track was taken by appearance (re-identification / switch)
        self._pending_id = None
        self._pending_box: tuple[float, np.ndarray] | None = None
        self._t_last: float | None = None
        self._first_frame = True
        self.scores: dict[int, float] = {}  # appearance confidence of each observed track, last frame
        self.model.reset()
        self.auto.reset()
        self.gestures.reset()
        if _log:
            self._event(t_reset, "reset", None)

    def update(self, frame: FrameObservations, tracks: list[Track]) -> TargetEstimate:
        """One frame: choose/keep/re-identify the target; its estimate in base_link at ``frame.t``.

        The estimate's box is the followed track's (its last associated detection's while the
        tracker coasts it); ``state`` and ``confidence`` are set on every output.
        """
        with self._lock:
            return self._update(frame, tracks)

    def _update(self, frame: FrameObservations, tracks: list[Track]) -> TargetEstimate:
        t = float(frame.t)
        pose = frame.odom if frame.odom is not None else Pose2D()
        self._yaw = pose.yaw
        self._occluded = False
        by_id = {tr.track_id: tr for tr in tracks}
        feats = {tr.track_id: (self.model.prepare(tr.feature, tr.parts) if tr.detection_index is not None else None)
                 for tr in tracks}
        first = self._first_frame
        self._first_frame = False
        # One batched classifier call a frame: the appearance confidence of every observed track (a look
        # sharing no learnt body region with the target's model has none).
        self.scores = {}
        if self._trained():
            ids = [tid for tid, f in feats.items() if f is not None]
            if ids:
                confs = self.model.confidence([feats[tid] for tid in ids])
                self.scores = {tid: c for tid, c in zip(ids, confs) if c is not None}

        self._explicit_choices(frame, tracks, by_id, pose, t, first)

        if self._state in (IdentState.TRAINING, IdentState.TRACKING):
            tr = by_id.get(self._target)
            if tr is None:
                self._lose(t, "track ended")
            else:
                est = self._follow(t, tr, tracks, by_id, feats, pose)
                if est is not None:
                    self._t_last = t
                    return est
        if self._state in (IdentState.LOST, IdentState.REID):
            est = self._reidentify(t, tracks, by_id, feats, pose)
            self._t_last = t
            if est is not None:
                return est
            return TargetEstimate(t=t, track_id=None, state=self._state.value, confidence=self._conf)
        self._t_last = t
        return TargetEstimate(t=t, track_id=None, state=self._state.value, confidence=0.0)

    # -- choosing -----------------------------------------------------------------
    def _choose(self, t: float, track: Track, pose: Pose2D, reason: str) -> None:
        """A new target by an explicit or automatic choice: its appearance model starts afresh."""
        self.model.reset()
        self._target = track.track_id
        self._state = IdentState.TRAINING
        self._conf = 1.0
        self._clear_candidates()
        self._suspect = None
        self._probation = None
        self._verify = 0
        self._unseen = False
        self._adopted = False
        self._pending_box = None
        self._anchor = self._anchor_of(t, track)
        self._event(t, "select", track.track_id, reason)

    def _explicit_choices(self, frame: FrameObservations, tracks: list[Track], by_id: dict[int, Track],
                          pose: Pose2D, t: float, first: bool) -> None:
        # Gesture: watched in every state so that a person can take over by raising a hand.
        for tid in self.gestures.update(t, tracks):
            if tid == self._target and self._state not in (IdentState.LOST, IdentState.REID):
                continue
            if self._state == IdentState.INITIAL or self.cfg.gesture.can_switch:
                self._pending_id = None
                self._choose(t, by_id[tid], pose, "gesture")
                return
        if self._pending_id is not None and self._pending_id in by_id:
            tid, self._pending_id = self._pending_id, None
            self._choose(t, by_id[tid], pose, "select")
            return
        if self._state != IdentState.INITIAL or self._pending_id is not None:
            return  # an explicit id not yet seen overrides the frame's target and the automatic choice
        if frame.target is not None and (first or self._pending_box is None):
            idx = frame.target
            if not isinstance(idx, (int, np.integer)) or not 0 <= idx < len(frame.detections):
                raise InputFormatError(
                    f"target index {idx!r} does not name one of the {len(frame.detections)} detections "
                    f"of the frame at t={t}", field="target")
            for tr in tracks:
                if tr.detection_index == idx:
                    self._choose(t, tr, pose, f"frame target index {idx}")
                    return
            # The tracker has not made a track of it yet: remember the box, match it on the next frames.
            self._pending_box = (t, np.asarray(frame.detections[idx].box, dtype=float))
            return
        if self._pending_box is not None:
            t0, box = self._pending_box
            if t - t0 > self.PENDING_BOX_S:
                self._pending_box = None
                self._event(t, "select", None, "frame target never got a track; choice dropped")
            else:
                best = max((tr for tr in tracks if tr.box is not None and tr.detection_index is not None),
                           key=lambda tr: box_iou(tr.box, box), default=None)
                if best is not None and box_iou(best.box, box) >= self.PENDING_IOU:
                    self._choose(t, best, pose, "frame target (matched by box)")
                return
            return
        if self.cfg.selection.auto and self._pending_id is None:
            positions = {tr.track_id: pose.to_base(tr.x, tr.y) for tr in tracks}
            tid = self.auto.update(tracks, positions)
            if tid is not None:
                self._choose(t, by_id[tid], pose, "nearest person ahead")

    # -- following -------------------------------------------------------------
    def _gate(self, t: float) -> float:
        since = 0.0 if self._anchor is None else max(t - self._anchor.t, 0.0)
        since = min(since, self.cfg.reid.max_predict_s)
        return self.cfg.reid.gate_m + self.cfg.reid.gate_growth_mps * since

    def _anchor_of(self, t: float, tr: Track) -> _Anchor:
        box = None if (tr.box is None or tr.detection_index is None) else np.asarray(tr.box, dtype=float)
        return _Anchor(t, tr.x, tr.y, tr.vx, tr.vy, box, self._yaw)

    def _motion(self, t: float, tr: Track) -> tuple[float, bool]:
        """Motion consistency m of a track with the target's predicted position, and whether it is in the gate.

        In the gate: within g of the predicted ground position, or (image gate) its box centre within
        ``image_gate_frac`` max(w, h/2) of the last sighting's box, less than ``image_gate_s`` later and
        with the robot's yaw unchanged by more than 5 deg. Ground positions of a far or badly
        calibrated view are noisy; a track restarted next to where the target's ended is not.
        """
        if self._anchor is None:
            return 1.0, True
        a = self._anchor
        px, py = a.predict(t, self.cfg.reid.max_predict_s)
        g = self._gate(t)
        d2 = (tr.x - px) ** 2 + (tr.y - py) ** 2
        m = math.exp(-0.5 * d2 / (g * g))
        if d2 <= g * g:
            return m, True
        rc = self.cfg.reid
        if (a.box is None or tr.box is None or tr.detection_index is None or t - a.t > rc.image_gate_s
                or abs((self._yaw - a.yaw + math.pi) % (2 * math.pi) - math.pi) > math.radians(5.0)):
            return m, False
        w, h = a.box[2] - a.box[0], a.box[3] - a.box[1]
        d = math.hypot(0.5 * (tr.box[0] + tr.box[2] - a.box[0] - a.box[2]),
                       0.5 * (tr.box[1] + tr.box[3] - a.box[1] - a.box[3]))
        return m, d <= rc.image_gate_frac * max(w, 0.5 * h)

    def _fuse(self, app: float | None, motion: float) -> float:
        """c_frame = a ((1 - w_m) + w_m m): motion can only lower the appearance evidence."""
        a = self.cfg.reid.no_feature_confidence if app is None else app
        w = self.cfg.reid.motion_weight
        return a * ((1.0 - w) + w * motion)

    def _overlaps(self, tr: Track, tracks: list[Track], pose: Pose2D) -> tuple[bool, bool]:
        """(overlaps anyone, crop possibly mixed with someone else's): box overlap above ``max_overlap``.

        Only the farther of two overlapping people has a crop mixed with the other's;
        the nearer one's vector is still its own (when it is nearer beyond the tracks'
        uncertainty; otherwise either may be in front), unless one box lies nearly inside the other
        (more than ``CONTAINED`` of the smaller box: a merged detection, or one person right behind
        the other), which mixes both. A person who vanished this frame right
        beside the followed one (unseen, within ``gate_m``, their last box overlapping but not
        the same box: a duplicate track of this detection is no one else) is behind it or
        merged into its detection: its crop may be mixed too.
        """
        if tr.box is None or tr.detection_index is None:
            return False, False
        lim = self.cfg.appearance.max_overlap
        g2 = self.cfg.reid.gate_m ** 2
        any_o = behind = False
        r_tr = None
        for o in tracks:
            if o.track_id == tr.track_id or o.box is None:
                continue
            if o.detection_index is None:
                # (a last box matching this one, IoU >= 0.5, is this same detection: a duplicate track)
                if ((o.x - tr.x) ** 2 + (o.y - tr.y) ** 2 <= g2 and overlap_fraction(tr.box, o.box) > lim
                        and box_iou(tr.box, o.box) < self.SAME_BOX_IOU):
                    any_o = behind = True
                    break
                continue
            frac = overlap_fraction(tr.box, o.box)
            if frac > lim:
                any_o = True
                if frac > self.CONTAINED:
                    # One box (nearly) inside the other: a detection that merged both people, or two people
                    # at one bearing; the nearer's box then holds the other's pixels in every gap (between
                    # the legs, beside the torso), so either crop is mixed.
                    behind = True
                    break
                if r_tr is None:
                    r_tr = math.hypot(*pose.to_base(tr.x, tr.y))
                # In front only if nearer beyond doubt: ranges within two std of each other (the two
                # tracks' position covariances) leave either in front.
                doubt = 2.0 * math.sqrt(0.5 * (float(np.trace(tr.cov)) + float(np.trace(o.cov))))
                if math.hypot(*pose.to_base(o.x, o.y)) < r_tr + doubt:
                    behind = True
                    break
        return any_o, behind

    def _near(self, tr: Track, tracks: list[Track]) -> bool:
        """Someone close enough to be confused with the followed track: another track (tentative or
        coasting ones too) within the motion gate's base radius ``gate_m`` on the ground."""
        g2 = self.cfg.reid.gate_m ** 2
        return any(o.track_id != tr.track_id and (o.x - tr.x) ** 2 + (o.y - tr.y) ** 2 <= g2 for o in tracks)

    def _follow(self, t: float, tr: Track, tracks: list[Track], by_id: dict[int, Track],
                feats: dict[int, Look | None], pose: Pose2D) -> TargetEstimate | None:
        rc = self.cfg.reid
        motion, _ = self._motion(t, tr)
        f = feats.get(tr.track_id)
        tracking = self._state == IdentState.TRACKING
        app = self.scores.get(tr.track_id) if tracking else None
        observed = tr.detection_index is not None
        overlapped, hidden = self._overlaps(tr, tracks, pose)
        near = observed and self._near(tr, tracks)
        if observed and (self._unseen or near or overlapped):
            # Re-associated after coasting (the tracker may have given the track to whoever re-appeared near
            # its prediction), or someone close enough to be swapped with: the next clean looks are checked.
            self._verify = max(self._verify, rc.accept_frames_gated)
        # Unseen: neither a detection nor another sensor (the depth scan's legs, ``misses`` 0) located it.
        located = observed or tr.misses == 0
        self._unseen = not located
        # Unambiguous: associated, nobody near, identity checked since the last ambiguity. The tracker's
        # continuous track is then the evidence, and a change of look (head cut by the border, legs only
        # at close range, a turn) neither lowers the confidence nor lets someone else take the target.
        trusted = observed and not near and not overlapped and self._verify == 0 and self._probation is None
        # Checking, nobody near now: does the track still carry the target rather than one of the others seen?
        # The ridge score alone answers that; the novelty term measures a change of look (a first gait
        # cycle after standing, a turn), which is no evidence of someone else.
        checking = observed and self._verify > 0 and not near and not overlapped
        a_check = self.model.confidence([f], novelty=False)[0] if checking and tracking and f is not None else None
        if observed and not hidden:
            # Unseen (coasting) or behind a nearer person (a crop mixed with theirs): no new evidence, c held.
            if trusted or not tracking:
                c_frame = motion
            else:
                c_frame = self._fuse(a_check if checking else app, motion)
            self._conf = rc.smoothing * self._conf + (1.0 - rc.smoothing) * c_frame
        if checking and f is not None:
            self._verify -= 1

        if tracking and self._conf < rc.lost_below:
            self._suspect = tr.track_id
            self._lose(t, f"confidence {self._conf:.2f} < {rc.lost_below}")
            return None
        if tracking and self._probation is not None and app is not None and not hidden:
            self._probation.append(float(app))
            if len(self._probation) >= rc.accept_frames:
                mean = float(np.mean(self._probation))
                if mean < rc.accept_above:
                    # Not confirmed: a look-alike passed the fast path by chance. Its sightings say nothing
                    # about where the target is, so the gate goes back to the target's own last sighting.
                    self._suspect = tr.track_id
                    anchor = self._probation_anchor
                    self._lose(t, f"not confirmed: mean appearance {mean:.2f} over {len(self._probation)} "
                                  f"looks < {rc.accept_above}")
                    self._anchor = anchor
                    return None
                self._probation = None

        if tracking and not (trusted and not self._adopted):
            # A track taken by appearance (re-identification, switch) stays open to a better-looking
            # person: appearance was its only evidence. The chosen person's own unambiguous track is not.
            others = [o for o in tracks if o.track_id != tr.track_id and o.confirmed]
            switched = self._check_switch(t, tr, app, others, feats, pose)
            if switched is not None:
                return switched
        else:
            self._switch.clear()

        if observed and not hidden and (trusted or app is None or app >= rc.accept_above):
            # The anchor of the motion gate follows the track only on clean, confident sightings: behind
            # a nearer person the tracker may swap identities, and a doubtful look may be such a swap;
            # then the gate stays on the target's own predicted path.
            self._anchor = self._anchor_of(t, tr)
        lm = self.cfg.appearance.learn_min_confidence
        # A track taken by appearance teaches the model only looks that match it: trust alone would let a
        # wrongly re-identified person rewrite the target's model.
        own_look = not (self._adopted and trusted and app is not None and app < lm)
        if observed and f is not None and not overlapped and self._probation is None and not checking \
                and own_look and self._conf >= lm:
            self._learn(tr, tracks, feats)
        if not tracking and self.model.n_pos >= self.cfg.appearance.initial_samples:
            self._state = IdentState.TRACKING
            self._event(t, "trained", tr.track_id, f"{self.model.n_pos} target / {self.model.n_neg} other samples")

        est = self._estimate(t, tr, pose)
        if not located:
            # Coasting: the tracker's prediction, its covariance growing until the person is seen again or
            # the tracker ends the track (lifecycle.coast_s), then lost / re-identification.
            est.state = IdentState.OCCLUDED.value
            self._occluded = True
        return est

    def _estimate(self, t: float, tr: Track, pose: Pose2D) -> TargetEstimate:
        """The followed track's estimate in base_link, with the current state and confidence."""
        est = _estimate_from_track(t, tr, pose)
        est.state, est.confidence = self._state.value, float(self._conf)
        return est

    def _learn(self, tr: Track, tracks: list[Track], feats: dict[int, Look | None]) -> None:
        """Target = positive, other confirmed people = negatives (the caller checked the overlap)."""
        negatives = [feats[o.track_id] for o in tracks
                     if o.track_id != tr.track_id and o.confirmed and feats.get(o.track_id) is not None]
        self.model.learn([feats[tr.track_id]], negatives)

    def _check_switch(self, t: float, tr: Track, app: float | None, others: list[Track],
                      feats: dict[int, Look | None], pose: Pose2D) -> TargetEstimate | None:
        """Another person who looks clearly more like the target than the followed track takes over."""
        rc = self.cfg.reid
        a_t = rc.no_feature_confidence if app is None else app
        cand = [(o, self.scores[o.track_id]) for o in others if o.track_id in self.scores]
        alive = {o.track_id for o in others}  # a frame without a look holds a streak, a dead track ends it
        for tid in list(self._switch):
            if tid not in alive:
                del self._switch[tid]
        best, best_a = None, -1.0
        for o, a in cand:
            c = self._switch.setdefault(o.track_id, _Candidate())
            if a >= rc.accept_above and a >= a_t + rc.switch_margin:
                c.streak += 1
                c.looks.append(float(a))
            else:
                c.streak, c.looks = 0, []
                continue
            # Inside the motion gate of the target, appearance and motion agree: an identity swap
            # between overlapping tracks, or the tracker restarted the target's track nearby.
            _, in_gate = self._motion(t, o)
            need = rc.accept_frames_gated if in_gate else rc.accept_frames
            if a >= rc.strong_above:
                need = min(need, rc.accept_frames_strong)
            # Swap evidence: in the same frame the followed track looks like someone else and a track
            # inside the gate looks like the target - two observations agree, switch at once.
            swap = in_gate and app is not None and app < rc.lost_below and a - app >= 2.0 * rc.switch_margin
            if (swap or c.streak >= need) and a > best_a:
                best, best_a = o, a
        if best is None:
            return None
        old = tr.track_id
        looks = self._switch[best.track_id].looks
        self._adopt(t, best, best_a, "switch", f"from track {old}: appearance {best_a:.2f} vs {a_t:.2f}", looks)
        return self._estimate(t, best, pose)

    # -- lost / re-identification ---------------------------------------------
    def _lose(self, t: float, why: str) -> None:
        self._event(t, "lost", self._target, why)
        self._state = IdentState.LOST
        self._target = None
        self._clear_candidates()
        self._probation = None
        self._verify = 0
        self._unseen = False

    def _clear_candidates(self) -> None:
        self._cands.clear()
        self._ended.clear()
        self._switch.clear()

    def _adopt(self, t: float, tr: Track, conf: float, kind: str, detail: str,
               looks: list[float] | None = None) -> None:
        """The same person found on another track: keep the appearance model.

        ``looks``: the appearance of each frame of the evidence that took it. Fewer than
        ``accept_frames`` (a fast acceptance: gated, strong or swap) put the track on probation
        until it has shown that many looks (see :meth:`_follow`).
        """
        self._target = tr.track_id
        self._state = IdentState.TRACKING if self.model.n_pos >= self.cfg.appearance.initial_samples \
            else IdentState.TRAINING
        self._conf = float(max(conf, self.cfg.reid.accept_above))
        self._clear_candidates()
        self._suspect = None
        self._verify = 0
        self._unseen = False
        self._adopted = True
        confirmed = looks is None or self._state != IdentState.TRACKING or len(looks) >= self.cfg.reid.accept_frames
        self._probation = None if confirmed else list(looks)
        self._probation_anchor = self._anchor
        self._anchor = self._anchor_of(t, tr)
        self._event(t, kind, tr.track_id, detail)

    def _reidentify(self, t: float, tracks: list[Track], by_id: dict[int, Track],
                    feats: dict[int, Look | None], pose: Pose2D) -> TargetEstimate | None:
        rc = self.cfg.reid
        have_model = self._trained()
        cands = [tr for tr in tracks if (tr.confirmed or rc.tentative_candidates) and tr.detection_index is not None
                 and (tr.track_id in self.scores or not have_model)]
        alive = {tr.track_id for tr in tracks}  # a frame without a look holds a streak, a dead track ends it
        for tid in list(self._cands):
            if tid not in alive:
                # A tracker that fragments a person's track: remember the evidence where it ended.
                c = self._cands.pop(tid)
                if c.streak > 0 and c.pos is not None:
                    self._ended.append(_EndedCandidate(t, c.pos[0], c.pos[1], c))
        self._ended = [e for e in self._ended if t - e.t <= rc.inherit_s]
        for tr in cands:
            if tr.track_id not in self._cands and self._ended:
                # A new track where a candidate's track just ended continues its streak.
                j = min(range(len(self._ended)), key=lambda i: math.hypot(tr.x - self._ended[i].x,
                                                                           tr.y - self._ended[i].y))
                if math.hypot(tr.x - self._ended[j].x, tr.y - self._ended[j].y) <= rc.gate_m:
                    self._cands[tr.track_id] = self._ended.pop(j).evidence
        apps = [self.scores.get(tr.track_id) for tr in cands]
        n_in_gate = sum(self._motion(t, tr)[1] for tr in cands)
        # Appearance singles a candidate out only if it beats every other passing candidate of the frame by
        # switch_margin; otherwise (a look-alike beside the target) the fast paths would accept whichever
        # passed first, and the full accept_frames with the motion term must decide.
        passing = [(tr.track_id, float(a)) for tr, a in zip(cands, apps) if a is not None and a >= rc.accept_above]
        best, best_score, best_app = None, -1.0, 0.0
        top = 0.0
        for tr, a in zip(cands, apps):
            motion, in_gate = self._motion(t, tr)
            if a is None:  # lost before any appearance was learnt: motion alone
                # The only person inside the gate is unambiguous (the tracker restarted the target's
                # track); with several, wait the full accept_frames.
                passes = in_gate
                need = rc.accept_frames_gated if n_in_gate == 1 else rc.accept_frames
                a_val = motion
                distinct = True
            else:
                a_val = float(a)
                passes = a_val >= rc.accept_above
                distinct = all(o <= a_val - rc.switch_margin for tid, o in passing if tid != tr.track_id)
                gated = in_gate and tr.track_id != self._suspect and distinct
                need = rc.accept_frames_gated if gated else rc.accept_frames
            c = self._cands.setdefault(tr.track_id, _Candidate())
            c.pos = (tr.x, tr.y)
            c.streak = c.streak + 1 if passes else 0
            if a is not None and passes:
                c.looks.append(a_val)
            else:
                c.looks = []
            if a is not None:
                c.strong = c.strong + 1 if a_val >= rc.strong_above else 0
                if c.strong >= rc.accept_frames_strong and distinct:
                    need = min(need, c.strong)
            score = self._fuse(a_val, motion)
            if passes:
                top = max(top, score)
            if passes and c.streak >= need and score > best_score:
                best, best_score, best_app = tr, score, a_val
        # Only the best-scoring passing candidate is taken: one whose streak is complete waits while another,
        # still short of its streak, scores higher (the target re-emerging beside its look-alike).
        if best is not None and best_score >= top:
            self._adopt(t, best, best_score, "reid", f"appearance {best_app:.2f}",
                        self._cands[best.track_id].looks if have_model else None)
            return self._estimate(t, best, pose)
        self._state = IdentState.REID if any(c.streak > 0 for c in self._cands.values()) else IdentState.LOST
        self._conf = float(top)
        return None

    def _event(self, t: float, kind: str, track_id: int | None, detail: str = "") -> None:
        self.events.append(IdentEvent(t, kind, track_id, detail))


def make_identifier(cfg: IdentificationConfig | None, camera: CameraModel) -> Identifier:
    """The identification stage for one camera; ``cfg`` None gives the defaults."""
    return Identifier(cfg if cfg is not None else IdentificationConfig(), camera)
