"""Association (eq. 6-7): optimal assignment, identities through crossings, no duplicates, border cuts."""

import math

import numpy as np

from rpfd.geometry import CameraModel
from rpfd.tracking import make_tracker
from rpfd.boxes import box_iou as iou
from rpfd.tracking.association import assign, mahalanobis_costs
from rpfd.tracking.synthetic import render_person
from rpfd.types import FrameObservations

DINGO = CameraModel(640, 480, 380, 380, 320, 240, (0, 0, 0.19), 0, -17.5, 0)
CHEST = CameraModel(640, 480, 380, 380, 320, 240, (0, 0, 1.0), 0, 0.0, 0)


def test_assignment_is_optimal_not_greedy():
    cost = np.array([[1.0, 2.0], [2.0, 100.0]])
    pairs = assign(cost, np.ones((2, 2), bool))
    assert sorted(pairs) == [(0, 1), (1, 0)]  # total 4, greedy would take 1 + 100
    feas = np.array([[True, False], [False, False]])
    assert assign(cost, feas) == [(0, 0)]


def test_costs_use_only_the_components_a_detection_has():
    mean = np.array([[100.0, 200.0, 400.0, 0, 0, 0, 0]])
    cov = np.eye(7)[None] * 4.0
    z = np.array([[0.0, 201.0, 0.0, 0, 0, 0, 0], [90.0, 210.0, 0.0, 0, 0, 0, 0]])
    r = np.ones((2, 7)) * 4.0
    mask = np.zeros((2, 7), bool)
    mask[0, 1] = True  # left edge cut by the border: right edge only
    mask[1, :2] = True
    gate = lambda k: {1: 10.8, 2: 13.8}[k]
    cost, d2, feas = mahalanobis_costs(mean, cov, z, r, mask, gate)
    assert d2[0, 0] == np.float64(1.0 / 8.0)
    assert feas[0, 0] and not feas[0, 1]  # (10^2 + 10^2) / 8 = 25 > 13.8


def run(cam, people_fn, n, seed=0, dt=0.1, dup=False):
    rng = np.random.default_rng(seed)
    trk = make_tracker("visible-joint", cam)
    hist = []
    for k in range(n):
        dets, truth = [], []
        for pid, (x, y) in enumerate(people_fn(k * dt)):
            d = render_person(cam, x, y, rng=rng, kp_sigma=2.0, box_sigma=2.0)
            if d is not None:
                dets.append(d)
                truth.append((pid, x, y))
                if dup:
                    d2 = render_person(cam, x, y, rng=rng, kp_sigma=2.0, box_sigma=4.0)
                    if d2 is not None:
                        dets.append(d2)
                        truth.append((pid, x, y))
        order = rng.permutation(len(dets))
        dets = [dets[i] for i in order]
        truth = [truth[i] for i in order]
        tracks = trk.update(FrameObservations(t=k * dt, detections=dets, image_size=(640, 480)))
        hist.append((tracks, truth))
    return trk, hist


def identity_map(hist):
    """person id -> set of track ids ever associated with them (after birth)."""
    seen: dict[int, set] = {}
    for tracks, truth in hist:
        for t in tracks:
            if t.detection_index is not None and t.confirmed:
                seen.setdefault(truth[t.detection_index][0], set()).add(t.track_id)
    return seen


def test_crossing_people_keep_their_identities():
    # Two people at different ranges cross in front of the robot in opposite directions.
    def people(t):
        return [(2.5, 1.6 - 0.8 * t), (4.0, -1.8 + 0.8 * t)]

    _, hist = run(DINGO, people, 45)
    ids = identity_map(hist)
    assert len(ids[0]) == 1 and len(ids[1]) == 1
    assert ids[0] != ids[1]


def test_people_crossing_at_the_same_range_keep_identities():
    def people(t):
        return [(3.0, 1.2 - 0.6 * t), (3.4, -1.2 + 0.6 * t)]

    _, hist = run(DINGO, people, 40)
    ids = identity_map(hist)
    assert len(ids[0]) == 1 and len(ids[1]) == 1 and ids[0] != ids[1]


def test_no_duplicate_tracks_from_duplicate_detections():
    trk, hist = run(DINGO, lambda t: [(3.0, 0.2 + 0.3 * t)], 30, dup=True)
    assert max(len(tr) for tr, _ in hist[5:]) == 1
    assert len({t.track_id for tr, _ in hist for t in tr}) <= 2  # a short-lived tentative one at most


def test_person_cut_by_the_image_border_still_associates():
    # Walks sideways out of the left edge of the image (bearing > 40 deg) and back.
    def people(t):
        y = 0.5 + 1.4 * math.sin(0.5 * t)
        return [(2.0, y)]

    _, hist = run(DINGO, people, 60)
    cut = 0
    ids = set()
    for tracks, truth in hist:
        for t in tracks:
            if t.detection_index is not None:
                ids.add(t.track_id)
                if t.box[0] <= 3.0:
                    cut += 1
    assert cut >= 5  # the test really has border-cut views
    assert len(ids) == 1


def test_chest_camera_close_person_keeps_one_track():
    # Close to a chest-height camera: hips at the camera's height, feet out of view.
    _, hist = run(CHEST, lambda t: [(1.2 - 0.02 * t * 10, 0.1)], 35)
    ids = {t.track_id for tr, _ in hist for t in tr}
    assert len(ids) == 1
    tracks, truth = hist[-1]
    assert math.hypot(tracks[0].x - truth[0][1], tracks[0].y - truth[0][2]) < 0.15


def test_iou():
    assert iou(np.array([0, 0, 10, 10.0]), np.array([5, 0, 15, 10.0])) == 50 / 150
    assert iou(np.array([0, 0, 1, 1.0]), np.array([2, 2, 3, 3.0])) == 0.0


def test_chest_camera_hips_only_and_cut_box_use_the_whole_edge_for_range():
    """Close to a chest-height camera only the hips (at the camera's height: no range from them)
    and the right edge of a box cut on the left are seen; the edge carries the range
    (given the person's width: here the default M_W, as for a person never seen whole)."""
    from rpfd.tracking.config import JointsConfig, TrackerConfig

    ids: set = set()

    def run_edge(cfg):
        rng = np.random.default_rng(3)
        ids.clear()
        trk = make_tracker("visible-joint", CHEST, cfg)
        errs = []
        for k in range(40):
            x, y = 0.62 - 0.003 * k, 0.3
            d = render_person(CHEST, x, y, width=0.56, rng=rng, kp_sigma=2.0)
            d.box[2] += rng.normal(0.0, 3.0)  # the whole edge is noisy, the cut one sits on the border
            tracks = trk.update(FrameObservations(t=0.1 * k, detections=[d], image_size=(640, 480)))
            o = trk.last_obs[0]
            assert o.cut[0] and not o.cut[2] and not o.width_valid
            mine = [t for t in tracks if t.detection_index == 0]
            errs.append(math.hypot(mine[0].x - x, mine[0].y - y) if mine else 1.0)
            ids.update(t.track_id for t in mine)
        return float(np.mean(errs[-15:]))

    with_edge = run_edge(TrackerConfig())
    assert len(ids) == 1
    without = run_edge(TrackerConfig(joints=JointsConfig(use_box_width=False)))
    assert with_edge < 0.08
    assert 2 * with_edge < without, (with_edge, without)


D615 = CameraModel(640, 480, 615, 615, 320, 240, (0, 0, 0.19), 0, -17.5, 0)  # the real-pixel harness's camera


def _far_target_then_close_crosser(use_joint_rows: bool):
    """A target stands at 3.5 m; from frame 20 it is hidden while a person steps out at 1.6 m right in front
    of it (from behind someone else, say) and walks on across, its box cut at the top (head) and the bottom (feet) by the image borders. Returns the target's track id,
    the crosser's frames (tracks, crosser's box) and the crosser's boxes' cut flags."""
    from rpfd.tracking.config import TrackerConfig

    cfg = TrackerConfig()
    cfg.association.use_joint_rows = use_joint_rows
    trk = make_tracker("visible-joint", D615, cfg)
    rng = np.random.default_rng(3)
    target_id, crossing = None, []
    for k in range(36):
        t = 0.1 * k
        if k < 20:
            dets = [render_person(D615, 3.5, 0.0, stature=1.75, rng=rng, kp_sigma=1.5, box_sigma=1.5)]
        else:  # appears at bearing ~0 and walks to the right at 1.1 m/s
            dets = [render_person(D615, 1.6, 0.1 - 1.1 * (t - 2.0), stature=1.75, width=0.5, rng=rng,
                                  kp_sigma=1.5, box_sigma=1.5)]
        dets = [d for d in dets if d is not None]
        if k >= 20 and not dets:
            break  # the crosser has left the image
        tracks = trk.update(FrameObservations(t=t, detections=dets, image_size=(640, 480)))
        if k == 19:
            target_id = next(tr.track_id for tr in tracks if tr.confirmed)
        elif k >= 20:
            crossing.append((tracks, dets[0].box))
    return target_id, crossing


def test_far_track_does_not_take_a_close_crosser_whose_box_is_cut_at_top_and_bottom():
    # The side edges alone cannot tell the crosser from the far person at the same bearing (their edges
    # overlap); the joints' rows can: at 1.6 m the hips and knees are ~100 px lower in the image.
    target_id, crossing = _far_target_then_close_crosser(True)
    assert len(crossing) >= 5 and all(b[1] <= 3.0 and b[3] >= 476.0 for _, b in crossing)  # cut at top and bottom
    for tracks, _ in crossing:
        for tr in tracks:
            if tr.track_id == target_id:
                assert tr.detection_index is None  # coasting, never on the crosser
                assert math.hypot(tr.x - 3.5, tr.y) < 0.5
    # Without the rows the far track does take the crosser (the failure this guards against).
    target_id, crossing = _far_target_then_close_crosser(False)
    taken = [tr for tracks, _ in crossing for tr in tracks if tr.track_id == target_id and tr.detection_index is not None]
    assert taken
