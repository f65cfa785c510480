"""State machine and fusion on hand-made tracker output."""

import numpy as np
import pytest

from rpfd.ident import IdentificationConfig, IdentState, make_identifier
from rpfd.ident.config import ReidConfig
from rpfd.boxes import overlap_fraction
from rpfd.types import Pose2D

from test_ident_selection import CAM, frame_for, person

RNG_DIM = 32


class Looks:
    """Appearance vectors of a few people: target, look-alike (cos 0.9), two strangers."""

    def __init__(self, seed=0):
        self.rng = np.random.default_rng(seed)
        u = lambda v: v / np.linalg.norm(v)  # noqa: E731
        self.base = {name: u(self.rng.standard_normal(RNG_DIM)) for name in ("target", "b", "c")}
        r = self.rng.standard_normal(RNG_DIM)
        t = self.base["target"]
        r = u(r - (r @ t) * t)
        self.base["lookalike"] = 0.9 * t + np.sqrt(0.19) * r

    def __call__(self, name):
        v = self.base[name] + 0.15 / np.sqrt(RNG_DIM) * self.rng.standard_normal(RNG_DIM)
        return v / np.linalg.norm(v)


def run(ident, t, tracks):
    return ident.update(frame_for(t, tracks), tracks)


def start(ident, looks, frames=10):
    """Target track 1 at 3 m ahead, stranger track 2 to the side; returns the time after."""
    for k in range(frames):
        t = 0.1 * k
        tracks = [person(1, 3.0, 0.0, looks("target"), index=0), person(2, 3.0, 2.0, looks("b"), index=1)]
        est = ident.update(frame_for(t, tracks, target=0 if k == 0 else None), tracks)
    return est, 0.1 * frames


def test_training_then_tracking_with_confidence():
    looks = Looks()
    ident = make_identifier(None, CAM)
    states = []
    for k in range(8):
        tracks = [person(1, 3.0, 0.0, looks("target"), index=0), person(2, 3.0, 2.0, looks("b"), index=1)]
        est = ident.update(frame_for(0.1 * k, tracks, target=0 if k == 0 else None), tracks)
        states.append(est.state)
        assert est.found and est.track_id == 1 and 0.0 <= est.confidence <= 1.0
    # The 5th learnt sample (initial_samples) ends the training on that very frame.
    assert states[:4] == ["training"] * 4 and states[4:] == ["tracking"] * 4
    assert ident.model.n_pos == 8 and ident.model.n_neg == 8
    assert est.confidence > 0.75
    assert ident.scores[2] < 0.2 and ident.scores[1] > 0.75


def test_never_learns_when_the_target_box_overlaps_another():
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    n_pos, n_neg = ident.model.n_pos, ident.model.n_neg
    for k in range(5):
        tracks = [person(1, 3.0, 0.0, looks("target"), index=0), person(2, 3.3, 0.1, looks("b"), index=1)]
        assert overlap_fraction(tracks[0].box, tracks[1].box) > 0.2
        est = run(ident, t + 0.1 * k, tracks)
    assert (ident.model.n_pos, ident.model.n_neg) == (n_pos, n_neg)
    assert est.track_id == 1


def test_identity_swap_at_a_crossing_is_undone():
    """The tracker gives the target's track to a person crossing in front: the output moves back to the target."""
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    # After the crossing: track 1 now carries stranger b (at the target's old place), the target is on track 2.
    reports = []
    for k in range(6):
        tracks = [person(1, 3.05, 0.1, looks("b"), index=0), person(2, 3.1, -0.3, looks("target"), index=1)]
        est = run(ident, t + 0.1 * k, tracks)
        reports.append(est.track_id)
    assert reports[0] == 2  # swap evidence on one frame: switch at once
    assert all(r == 2 for r in reports) and est.state == "tracking"
    assert any(e.kind == "switch" for e in ident.events)


def test_crossing_person_does_not_steal_the_target():
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    # A stranger walks right past the target: boxes overlap, the tracker keeps ids; target kept throughout.
    for k in range(20):
        y = 1.5 - 0.15 * k
        tracks = [person(1, 3.0, 0.0, looks("target"), index=0), person(3, 2.0, y, looks("c"), index=1)]
        est = run(ident, t + 0.1 * k, tracks)
        assert est.track_id == 1


def test_reidentification_after_the_track_dies():
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    # Full occlusion: track 1 ends; stranger 2 remains.
    for k in range(10):
        est = run(ident, t, [person(2, 3.0, 2.0, looks("b"), index=0)])
        t += 0.1
        assert not est.found
    assert est.state == "lost" and est.track_id is None
    # The target reappears on a new track where it was predicted to be: accepted after accept_frames_gated.
    states = []
    for k in range(3):
        tracks = [person(2, 3.0, 2.0, looks("b"), index=0), person(5, 3.0, 0.1, looks("target"), index=1)]
        est = run(ident, t, tracks)
        t += 0.1
        states.append((est.state, est.track_id))
    assert states == [("re-identifying", None), ("tracking", 5), ("tracking", 5)]


@pytest.mark.parametrize("strong, need", [(1.0, 5), (0.8, 3)])
def test_far_candidate_needs_more_frames(strong, need):
    looks = Looks()
    ident = make_identifier(IdentificationConfig(reid=ReidConfig(strong_above=strong)), CAM)
    est, t = start(ident, looks)
    run(ident, t, [])
    t += 3.5  # long gone: the gate has grown to its cap (0.8 + 0.6 * 3 = 2.6 m)
    ids = []
    for k in range(6):
        est = run(ident, t + 0.1 * k, [person(6, 3.0, -3.5, looks("target"), index=0)])
        ids.append(est.track_id)
    # accept_frames = 5, or accept_frames_strong = 3 when above strong_above (the target scores ~0.9)
    assert ids == [None] * (need - 1) + [6] * (7 - need)


def test_strangers_and_lookalike_are_never_accepted():
    looks = Looks()
    ident = make_identifier(None, CAM)
    # Learn with the look-alike in view as a negative.
    for k in range(40):
        tracks = [person(1, 3.0, 0.0, looks("target"), index=0), person(2, 3.0, 2.0, looks("lookalike"), index=1),
                  person(3, 4.0, -2.0, looks("b"), index=2)]
        ident.update(frame_for(0.1 * k, tracks, target=0 if k == 0 else None), tracks)
    t = 4.0
    for k in range(100):  # target gone for 10 s; the others walk where it was
        tracks = [person(2, 3.0, 0.1, looks("lookalike"), index=0), person(3, 3.5, -0.2, looks("b"), index=1),
                  person(4, 2.5, 0.0, looks("c"), index=2)]
        est = run(ident, t + 0.1 * k, tracks)
        assert not est.found, (k, ident.scores)
    assert est.state in ("lost", "re-identifying")


def test_wrong_reidentification_is_undone_when_the_target_returns():
    looks = Looks()
    # A permissive setting that accepts the look-alike (never seen before) as the target.
    cfg = IdentificationConfig(reid=ReidConfig(accept_above=0.3))
    ident = make_identifier(cfg, CAM)
    est, t = start(ident, looks)
    run(ident, t, [])
    t += 0.1
    for k in range(10):
        est = run(ident, t, [person(7, 3.0, 0.0, looks("lookalike"), index=0)])
        t += 0.1
    assert est.track_id == 7  # the wrong person
    ids = []
    for k in range(10):
        tracks = [person(7, 3.0, 0.0, looks("lookalike"), index=0), person(8, 3.5, 1.5, looks("target"), index=1)]
        est = run(ident, t, tracks)
        t += 0.1
        ids.append(est.track_id)
    assert ids[-1] == 8 and ids.index(8) <= 5


def test_coasting_target_reports_prediction_and_base_link():
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    tr = person(1, 3.0, 0.0, None, observed=False)
    est = ident.update(frame_for(t, [], odom=Pose2D(1.0, 0.0, 0.0)), [tr])
    assert est.found and est.track_id == 1 and est.state == "occluded" and est.occluded
    assert ident.state == IdentState.OCCLUDED
    assert est.x == pytest.approx(2.0) and est.y == pytest.approx(0.0)
    assert est.confidence > 0.35


def test_lost_during_training_uses_motion_only():
    """No appearance model yet: the only person inside the gate is taken after 2 frames, two need 5."""
    looks = Looks()
    for others, need in (([], 2), ([(9, 3.3, 0.3)], 5)):
        ident = make_identifier(None, CAM)
        tracks = [person(1, 3.0, 0.0, looks("target"), index=0)]
        ident.update(frame_for(0.0, tracks, target=0), tracks)
        est = run(ident, 0.1, [])
        assert est.state == "lost"
        got = []
        for k in range(6):
            tracks = [person(4, 3.1, 0.0, looks("target"), index=0)] + [
                person(tid, x, y, looks("b"), index=1 + n) for n, (tid, x, y) in enumerate(others)]
            got.append(run(ident, 0.2 + 0.1 * k, tracks).track_id)
        assert got[:need - 1] == [None] * (need - 1) and got[need - 1] == 4, (others, got)
        assert ident.state in (IdentState.TRAINING, IdentState.TRACKING)


def test_image_gate_takes_a_restarted_track_next_to_the_last_box():
    """A far view whose ground positions jump: a new track beside the last box is inside the gate."""
    looks = Looks()
    ident = make_identifier(None, CAM)
    tracks = [person(1, 3.0, 0.0, looks("target"), index=0)]
    ident.update(frame_for(0.0, tracks, target=0), tracks)
    run(ident, 0.1, [])
    # The new track's ground position is 2 m off (noisy range), its box is where the old one was.
    tr = person(4, 5.0, 0.0, looks("target"), index=0)
    tr.box = person(1, 3.0, 0.0).box + 3.0
    got = [run(ident, 0.2 + 0.1 * k, [tr]).track_id for k in range(3)]
    assert got == [None, 4, 4]
    # With the image gate off, motion alone waits for the full count (and the track is outside the gate).
    from rpfd.ident.config import ReidConfig as RC
    ident = make_identifier(IdentificationConfig(reid=RC(image_gate_s=0.0)), CAM)
    ident.update(frame_for(0.0, [person(1, 3.0, 0.0, looks("target"), index=0)], target=0),
                 [person(1, 3.0, 0.0, looks("target"), index=0)])
    run(ident, 0.1, [])
    got = [run(ident, 0.2 + 0.1 * k, [tr]).track_id for k in range(3)]
    assert got == [None, None, None]


def test_evidence_survives_a_fragmented_track():
    """A tracker that restarts the re-entering target's track every frame or two does not restart the count."""
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    run(ident, t, [])
    t += 3.5  # far from the predicted position: accept_frames_strong (3) frames above strong_above
    ids = []
    for tid in (10, 11, 11):  # track 10 ends after one frame, 11 starts where it was
        ids.append(run(ident, t, [person(tid, 3.0, -3.5, looks("target"), index=0)]).track_id)
        t += 0.1
    assert ids == [None, None, 11]
    # A new track elsewhere does not inherit anything.
    ident2 = make_identifier(None, CAM)
    est, t = start(ident2, looks)
    run(ident2, t, [])
    t += 3.5
    ids = []
    for tid, y in ((10, -3.5), (12, 3.5), (12, 3.5), (12, 3.5)):
        ids.append(run(ident2, t, [person(tid, 3.0, y, looks("target"), index=0)]).track_id)
        t += 0.1
    assert ids == [None, None, None, 12]


def _scripted(ident, looks, script):
    """Make the model score the look-alike's vector by ``script`` (one value per call), everyone else as learnt."""
    real = ident.model.confidence
    la = ident.model.prepare(looks.base["lookalike"])["whole"]

    def conf(looks_):
        out = real(looks_)
        for i, lk in enumerate(looks_):
            if float(lk["whole"] @ la) > 0.97:
                out[i] = script.pop(0)
        return out

    ident.model.confidence = conf


@pytest.mark.parametrize("after, kept", [([0.61, 0.42, 0.48, 0.5, 0.5], False), ([0.7, 0.6, 0.55, 0.6, 0.6], True)])
def test_fast_reidentification_is_provisional(after, kept):
    """Two lucky looks inside the gate take a look-alike at once; its next looks must confirm it.

    Accepted on 2 frames (accept_frames_gated), the track is confirmed when the mean appearance of
    its first accept_frames (5) looks reaches accept_above: the look-alike of vtest (0.70, 0.65,
    then 0.61, 0.42, 0.48) is dropped after 0.4 s instead of being followed at 0.4-0.5, above
    lost_below, for as long as it stays. Nothing is learnt from it meanwhile, and the motion gate
    goes back to the target's own last sighting.
    """
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    n_pos, t_seen = ident.model.n_pos, ident._anchor.t
    run(ident, t, [])
    t += 0.1
    _scripted(ident, looks, [0.70, 0.65] + list(after))
    ids = []
    for k in range(2 + len(after)):
        est = run(ident, t, [person(7, 3.0, 0.3, looks("lookalike"), index=0)])
        t += 0.1
        ids.append(est.track_id)
        if k < 4:
            assert ident.model.n_pos == n_pos  # no learning from a track on probation
    if kept:
        assert ids == [None] + [7] * (1 + len(after))
        assert ident.state == IdentState.TRACKING and ident._probation is None
    else:
        # accepted on the 2nd look, dropped on its 5th (3 frames reported)
        assert ids == [None, 7, 7, 7, None, None, None], ids
        ev = [e for e in ident.events if e.kind == "lost"][-1]
        assert ev.track_id == 7 and "not confirmed" in ev.detail
        assert ident._anchor.t == pytest.approx(t_seen)


def test_target_located_by_its_legs_alone_is_tracking_not_occluded():
    """No detection, but the depth scan located the track (the tracker's misses 0): a measurement, not a
    prediction, so the target is not reported occluded."""
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    tr = person(1, 3.0, 0.0, None, observed=False)
    tr.misses = 0
    est = ident.update(frame_for(t, [], odom=Pose2D()), [tr])
    assert est.found and est.track_id == 1 and not est.occluded and est.state != "occluded"
    tr.misses = 1  # the next frame nothing locates it: coasting
    est = ident.update(frame_for(t + 0.1, [], odom=Pose2D()), [tr])
    assert est.occluded


def test_a_lookalike_beside_the_re_emerging_target_is_not_taken_first():
    """The target re-emerges beside its look-alike (the real-pixel lookalike scene with a tracker that places
    the cut view next to the other person): on the first frame only the look-alike passes (the target's cut
    view scores low), from the next both pass, the target better. The gated fast path took the look-alike on
    its 2nd look and kept it. Appearance does not single it out (within switch_margin of the target), so it
    waits for accept_frames, and the better-scoring target is taken when its own streak is complete."""
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    run(ident, t, [])  # the target's track ends: lost
    t += 0.1
    _scripted(ident, looks, [0.81, 0.72, 0.75, 0.74, 0.76, 0.75, 0.74, 0.75, 0.75, 0.75, 0.75, 0.75])
    ids = []
    for k in range(8):
        la = person(7, 3.0, 0.3, looks("lookalike"), index=0)
        tg = person(5, 3.0, 0.05, looks("b" if k == 0 else "target"), index=1)  # first: a cut view, low
        est = run(ident, t, [la, tg])
        t += 0.1
        ids.append(est.track_id)
    assert ids == [None] * 5 + [5] * 3, (ids, ident.events)


def test_a_distinct_candidate_in_the_gate_still_takes_the_fast_path():
    """With a stranger beside it, the target re-appearing in the gate is taken on accept_frames_gated looks."""
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    run(ident, t, [])
    t += 0.1
    ids = []
    for k in range(3):
        tracks = [person(2, 3.0, 2.0, looks("b"), index=0), person(5, 3.0, 0.05, looks("target"), index=1)]
        ids.append(run(ident, t, tracks).track_id)
        t += 0.1
    assert ids == [None, 5, 5]


@pytest.mark.parametrize("merged", [True, False])
def test_a_detection_merging_two_people_holds_the_confidence(merged):
    """The detector merges the target and the person right behind them into one box (real-pixel lookalike,
    seed 1): the box is the nearer target's track's, but its crop holds the other person in every gap, so its
    vector is a mix. Nearer or not, a box that (nearly) contains another's is no evidence: the confidence is
    held and the target kept. A box of its own with the same mixed look does lower it (the control)."""
    looks = Looks()
    ident = make_identifier(None, CAM)
    est, t = start(ident, looks)
    c0 = est.confidence
    u = lambda v: v / np.linalg.norm(v)  # noqa: E731
    for k in range(8):
        tgt = person(1, 2.6, 0.0, u(looks("target") + 1.5 * looks("b")), index=0)
        other = person(2, 3.2, 0.15 if merged else 0.4, looks("b"), index=1)  # behind, or a third across
        if merged:  # the target's detection spans both people
            tgt.box = np.array([min(tgt.box[0], other.box[0]), min(tgt.box[1], other.box[1]),
                                max(tgt.box[2], other.box[2]), max(tgt.box[3], other.box[3])])
            assert overlap_fraction(tgt.box, other.box) > 0.9
        else:
            assert 0.1 < overlap_fraction(tgt.box, other.box) < 0.5  # overlapping, the target in front
        est = run(ident, t + 0.1 * k, [tgt, other])
    if merged:
        assert est.track_id == 1 and est.confidence == pytest.approx(c0)
    else:
        assert est.track_id is None or est.confidence < c0 - 0.2
