"""The close-range path: leg-height depth scan, leg cluster measurement, its file form, recorded depth, the gate."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from rpfd.camera import CameraConfig
from rpfd.errors import InputFormatError, RpfdError
from rpfd.io.observations import frame_from_json, frame_to_json
from rpfd.perception.config import LegsConfig
from rpfd.perception.depth_scan import CloseGate, DepthScanner
from rpfd.tracking.config import LegsTrackingConfig
from rpfd.tracking.frames import odom_to_base_xy
from rpfd.tracking.legs import cluster_measurement, leg_cluster, legs_update
from rpfd.types import DepthScan, FrameObservations, Pose2D, TargetEstimate

DINGO = CameraConfig(width=640, height=480, fx=615.0, fy=615.0, cx=320.0, cy=240.0, position=(0.0, 0.0, 0.19),
                     pitch_deg=-17.5).model()
LEG_R = 0.085  # a thigh (the measurement models a person: thighs, hips; tests with sim bodies below)


def depth_image(cam, legs=(), wall_x: float | None = None, leg_top: float = 0.9) -> np.ndarray:
    """Exact z-depth (uint16 mm) of a floor, vertical cylinders (legs: (x, y) centres, radius LEG_R) and a wall."""
    u, v = np.meshgrid(np.arange(cam.width, dtype=float), np.arange(cam.height, dtype=float))
    r_opt = cam.ray(np.stack([u, v], axis=-1))  # z = 1
    d = r_opt @ cam.R_base_opt.T  # base_link direction per unit optical z
    o = cam.t_base
    z = np.full(u.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -o[2] / d[..., 2]  # floor
        z = np.where(s > 0, s, z)
        if wall_x is not None:
            s = (wall_x - o[0]) / d[..., 0]
            z = np.where((s > 0) & (s < z), s, z)
        for cx, cy in legs:  # |o_xy + s d_xy - c|^2 = R^2
            a = d[..., 0] ** 2 + d[..., 1] ** 2
            b = 2 * (d[..., 0] * (o[0] - cx) + d[..., 1] * (o[1] - cy))
            c = (o[0] - cx) ** 2 + (o[1] - cy) ** 2 - LEG_R ** 2
            disc = b * b - 4 * a * c
            s = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
            h = o[2] + s * d[..., 2]
            hit = (disc >= 0) & (s > 0) & (h >= 0) & (h <= leg_top) & (s < z)
            z = np.where(hit, s, z)
    z[~np.isfinite(z)] = 0
    return np.clip(np.round(z * 1000), 0, 65535).astype(np.uint16)


def test_scan_of_two_legs_is_their_front_and_the_floor_is_not_in_it():
    cfg = LegsConfig(enabled=True)
    sc = DepthScanner(cfg, DINGO)
    scan = sc.scan(depth_image(DINGO, legs=[(0.7, 0.1), (0.7, -0.1)]), 0.001)
    pts = scan.points
    assert len(pts) > 10 and scan.max_range == cfg.max_range_m
    # every point is on a leg's surface (the floor between and beyond them is below the band)
    dist = np.min([np.hypot(pts[:, 0] - 0.7, pts[:, 1] - y) for y in (0.1, -0.1)], axis=0)
    assert np.all(np.abs(dist - LEG_R) < 0.01)
    assert np.all(pts[:, 0] < 0.7)  # the front of the legs
    floor_only = sc.scan(depth_image(DINGO), 0.001)
    assert len(floor_only.points) == 0


def test_cluster_measurement_is_the_legs_centre_within_a_few_cm():
    lt = LegsTrackingConfig()
    sc = DepthScanner(LegsConfig(enabled=True), DINGO)
    for x, y in ((0.55, 0.0), (0.8, 0.2), (1.2, -0.3)):
        pts = sc.scan(depth_image(DINGO, legs=[(x, y + 0.1), (x, y - 0.1)]), 0.001).points
        found = leg_cluster(pts, (x + 0.25, y - 0.1), lt)  # a prediction 0.27 m off
        assert found is not None
        z, R = cluster_measurement(found[0], DINGO.t_base[:2], lt, found[1])
        assert math.hypot(z[0] - x, z[1] - y) < 0.04, (x, y, z)
        # R: larger along the line of sight than across it (depth error), symmetric positive definite
        e = np.array([x, y]) / math.hypot(x, y)
        assert e @ R @ e >= np.array([-e[1], e[0]]) @ R @ np.array([-e[1], e[0]]) - 1e-12
        np.linalg.cholesky(R)


def test_a_wall_is_not_legs_and_nothing_near_the_prediction_is_nothing():
    lt = LegsTrackingConfig()
    sc = DepthScanner(LegsConfig(enabled=True), DINGO)
    wall = sc.scan(depth_image(DINGO, wall_x=1.0), 0.001).points
    assert len(wall) > 20
    assert leg_cluster(wall, (1.0, 0.0), lt) is None
    legs = sc.scan(depth_image(DINGO, legs=[(0.7, 0.1), (0.7, -0.1)]), 0.001).points
    assert leg_cluster(legs, (2.0, 1.0), lt) is None


def test_depth_camera_extrinsics_compose_with_the_colour_camera():
    """A depth camera 5 cm to the left of the colour one sees the same legs at the same place in base_link."""
    lt = LegsTrackingConfig()
    depth_cam = CameraConfig(width=640, height=480, fx=615.0, fy=615.0, cx=320.0, cy=240.0,
                             position=(0.0, 0.05, 0.19), pitch_deg=-17.5).model()
    img = depth_image(depth_cam, legs=[(0.8, 0.1), (0.8, -0.1)])
    # p_color = R p_depth + t: the depth optical centre is 5 cm left = -x in the colour optical frame
    t = DINGO.R_base_opt.T @ np.array([0.0, 0.05, 0.0])
    sc = DepthScanner(LegsConfig(enabled=True), DINGO, depth_intrinsics={"width": 640, "height": 480, "fx": 615.0,
                                                                           "fy": 615.0, "cx": 320.0, "cy": 240.0},
                      depth_to_color=(np.eye(3), t))
    c, _ = leg_cluster(sc.scan(img, 0.001).points, (0.8, 0.0), lt)
    assert abs(c[1]) < 0.01 and abs(c[0] - (0.8 - LEG_R)) < 0.03


def test_scanner_rejects_bad_input():
    sc = DepthScanner(LegsConfig(enabled=True), DINGO)
    with pytest.raises(RpfdError, match="2-D"):
        sc.scan(np.zeros((4, 4, 3), np.uint16), 0.001)
    with pytest.raises(RpfdError, match="depth scale"):
        sc.scan(np.zeros((4, 4), np.uint16), 0.0)
    with pytest.raises(RpfdError, match="max_height_m"):
        DepthScanner(LegsConfig(min_height_m=0.5, max_height_m=0.4), DINGO)


def _filter(x, y, std=0.3):
    from filterpy.kalman import MerweScaledSigmaPoints

    from rpfd.tracking.ukf import GatedUKF

    pts = MerweScaledSigmaPoints(4, alpha=0.5, beta=2.0, kappa=0.0)
    return GatedUKF(np.array([x, y, 0.0, 0.0]), np.diag([std ** 2, std ** 2, 0.25, 0.25]), pts)


def test_legs_update_pulls_the_track_to_its_legs_through_the_robot_pose():
    from scipy.stats import chi2

    lt = LegsTrackingConfig()
    sc = DepthScanner(LegsConfig(enabled=True), DINGO)
    scan = sc.scan(depth_image(DINGO, legs=[(0.7, 0.1), (0.7, -0.1)]), 0.001)
    pose = Pose2D(2.0, 1.0, math.radians(30))  # the robot somewhere in odom
    truth_odom = np.array(pose.to_odom(0.7, 0.0))
    near = _filter(*pose.to_odom(0.95, 0.1))
    other = _filter(*pose.to_odom(0.9, 1.5))  # another person, far from these legs
    far = _filter(*pose.to_odom(lt.max_range_m + 1.0, 0.0))  # beyond max_range_m: not looked for
    before = [f.x.copy() for f in (near, other, far)]
    seen = legs_update([near, other, far], scan, pose, DINGO.t_base[:2], lt, float(chi2.ppf(0.999, 2)))
    assert seen == [True, False, False]
    assert np.hypot(*(near.x[:2] - truth_odom)) < 0.08
    assert np.allclose(other.x, before[1]) and np.allclose(far.x, before[2])
    # the measurement function: odom -> base_link of the state's position
    assert np.allclose(odom_to_base_xy(truth_odom, pose), [0.7, 0.0])


@pytest.mark.parametrize("hidden", [False, True])
def test_legs_partly_hidden_by_a_nearer_person_give_no_fix(hidden):
    """A person standing 3 m away, a passer-by at 1.5 m hides their left leg: the right leg alone would
    place them 0.1 m to the right (and a coasting track would drift with it), so no fix is made."""
    from scipy.stats import chi2

    lt = LegsTrackingConfig()
    legs = [(3.0, 0.1), (3.0, -0.1)] + ([(1.5, 0.05)] if hidden else [])
    scan = DepthScanner(LegsConfig(enabled=True), DINGO).scan(depth_image(DINGO, legs=legs), 0.001)
    f = _filter(3.0, 0.0)
    seen = legs_update([f], scan, Pose2D(), DINGO.t_base[:2], lt, float(chi2.ppf(0.999, 2)))
    assert seen == [not hidden]
    if not hidden:
        assert abs(f.x[1]) < 0.03


def test_legs_belong_to_the_nearest_prediction_only():
    from scipy.stats import chi2

    lt = LegsTrackingConfig()
    scan = DepthScanner(LegsConfig(enabled=True), DINGO).scan(depth_image(DINGO, legs=[(0.7, 0.1), (0.7, -0.1)]), 0.001)
    a, b = _filter(0.75, 0.0), _filter(0.75, 0.3)
    seen = legs_update([a, b], scan, Pose2D(), DINGO.t_base[:2], lt, float(chi2.ppf(0.999, 2)))
    assert seen == [True, False]


def test_scan_in_the_observation_file_round_trips_and_bad_scans_name_the_field():
    f = FrameObservations(t=1.0, detections=[], scan=DepthScan(points=np.array([[0.51234, 0.1], [0.6, -0.2]]),
                                                                max_range=2.5))
    d = json.loads(json.dumps(frame_to_json(f)))
    g = frame_from_json(d, "obs.jsonl")
    assert g.scan is not None and g.scan.max_range == 2.5
    assert np.allclose(g.scan.points, [[0.5123, 0.1], [0.6, -0.2]])
    assert frame_from_json({"t": 0, "detections": [], "scan": {"max_range": 1, "points": []}}, "x").scan.points.shape == (0, 2)
    for bad, fld in (({"max_range": 1, "points": [[1, "a"]]}, "scan.points[0][1]"),
                     ({"max_range": 1, "points": [[1, 2, 3]]}, "scan.points[0]"),
                     ({"points": []}, "scan.max_range"), ({"max_range": 1, "points": 3}, "scan.points")):
        with pytest.raises(InputFormatError, match=fld.replace("[", r"\[").replace("]", r"\]")):
            frame_from_json({"t": 0, "detections": [], "scan": bad}, "obs.jsonl")


def test_recorded_depth_is_attached_to_video_and_image_frames(tmp_path):
    from rpfd.sources import make_source
    from rpfd.sources.base import SourceError
    from rpfd.sources.config import SourceConfig

    (tmp_path / "frames").mkdir()
    (tmp_path / "depth").mkdir()
    vw = cv2.VideoWriter(str(tmp_path / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for k in range(3):
        img = np.full((48, 64, 3), 40 * k, np.uint8)
        cv2.imwrite(str(tmp_path / "frames" / f"{k:06d}.jpg"), img)
        vw.write(img)
        cv2.imwrite(str(tmp_path / "depth" / f"{k:06d}.png"), np.full((48, 64), 1000 + k, np.uint16))
    vw.release()
    for kind, path in (("images", tmp_path / "frames"), ("video", tmp_path / "v.avi")):
        src = make_source(SourceConfig(kind=kind, path=str(path), depth_path=str(tmp_path / "depth"), realtime=False))
        src.open()
        got = [src.read() for _ in range(3)]
        src.close()
        assert [int(f.depth[0, 0]) for f in got] == [1000, 1001, 1002] and got[0].depth_scale == 0.001
        assert src.provides_depth  # the daemon expects depth from the first frame (the stale-depth stop)
        assert not make_source(SourceConfig(kind=kind, path=str(path))).provides_depth
    (tmp_path / "depth" / "000001.png").unlink()
    src = make_source(SourceConfig(kind="images", path=str(tmp_path / "frames"), depth_path=str(tmp_path / "depth")))
    src.open()
    src.read()
    with pytest.raises(SourceError, match="no depth image 000001.png"):
        src.read()
    with pytest.raises(SourceError, match="depth folder not found"):
        make_source(SourceConfig(kind="video", path=str(tmp_path / "v.avi"), depth_path=str(tmp_path / "nope")))


def test_close_gate_spends_the_scan_only_near_the_robot():
    g = CloseGate(LegsConfig(enabled=True, active_range_m=2.0, lost_hold_s=3.0))
    assert not g.active(0.0)  # before any estimate
    g.update(TargetEstimate(t=1.0, track_id=1, x=4.0, y=0.0))
    assert not g.active(1.1)
    g.update(TargetEstimate(t=2.0, track_id=1, x=1.5, y=0.5))
    assert g.active(2.1)
    g.update(TargetEstimate(t=2.5, track_id=None))  # lost close by: keep looking for a while
    assert g.active(4.9) and not g.active(5.1)  # 3 s after it was last seen near
    g.update(TargetEstimate(t=6.0, track_id=2, x=5.0, y=0.0))  # found far away again
    assert not g.active(6.1)


@pytest.mark.parametrize("method", ["visible-joint", "single-joint"])
def test_tracker_keeps_and_locates_a_person_seen_only_by_depth(method):
    """Seen whole at 2.5 m, then walking in to 0.6 m with no detection at all (legs only): the depth scan
    keeps the track alive and on the person; without the scans the track is deleted."""
    from rpfd.tracking import make_tracker
    from rpfd.tracking.config import TrackerConfig
    from rpfd.tracking.synthetic import render_person

    sc = DepthScanner(LegsConfig(enabled=True), DINGO)
    results = {}
    for with_scan in (True, False):
        trk = make_tracker(method, DINGO, TrackerConfig())
        t, tracks = 0.0, []
        for k in range(10):  # whole view, standing at 2.5 m
            det = render_person(DINGO, 2.5, 0.0)
            tracks = trk.update(FrameObservations(t=t, detections=[det], odom=Pose2D(), image_size=(640, 480)))
            t += 0.1
        assert len(tracks) == 1 and tracks[0].confirmed
        errs = []
        for k in range(40):  # walks in at 0.5 m/s to 0.6 m, no detection
            x = max(2.5 - 0.05 * (k + 1), 0.6)
            scan = sc.scan(depth_image(DINGO, legs=[(x, 0.1), (x, -0.1)]), 0.001) if with_scan else None
            tracks = trk.update(FrameObservations(t=t, detections=[], odom=Pose2D(), image_size=(640, 480), scan=scan))
            t += 0.1
            if tracks:
                errs.append(math.hypot(tracks[0].x - x, tracks[0].y))
        results[with_scan] = (tracks, errs)
    tracks, errs = results[True]
    assert len(tracks) == 1 and tracks[0].misses == 0 and tracks[0].detection_index is None
    assert max(errs[5:]) < 0.15, errs
    assert results[False][0] == []  # deleted after coast_s unseen


def test_movenet_input_fitted_to_the_frame_maps_back_exactly():
    from rpfd.perception.movenet import MoveNetDetector

    det = MoveNetDetector.__new__(MoveNetDetector)  # no model needed for the geometry
    det.input_size, det.square, det._square = 256, False, None
    assert det.input_shape(1280, 720) == (160, 256, 144, 256)
    assert det.input_shape(640, 480) == (192, 256, 192, 256)
    x, (kx, ky) = det.preprocess(np.full((720, 1280, 3), 100, np.uint8))
    assert x.shape == (1, 160, 256, 3) and x[0, 144:].max() == 0 and x[0, :144].min() > 0
    assert (0.5 * kx, 0.45 * ky) == (640.0, 360.0)  # the input's centre column / the frame's centre row
    det.square = True
    x, (kx, ky) = det.preprocess(np.full((720, 1280, 3), 100, np.uint8))
    assert x.shape == (1, 256, 256, 3) and kx == ky == 1280.0


@pytest.mark.realdata
def test_movenet_fitted_input_sees_the_same_person():
    """A 16:9 frame of person.jpg: the input fitted to the frame finds the person the square input finds,
    joints within 2 % of the box height."""
    from rpfd.perception.data import data_path
    from rpfd.perception.models import model_path
    from rpfd.perception.movenet import MoveNetDetector

    img = cv2.imread(str(data_path("person.jpg")))
    frame = np.zeros((360, 640, 3), np.uint8)
    h, w = min(img.shape[0], 360), min(img.shape[1], 640)
    frame[:h, :w] = img[:h, :w]
    dets = {}
    for square in (True, False):
        d = MoveNetDetector(model_path("movenet-multipose"), square=square, runtime="openvino", precision="f32")
        dets[square] = d.detect(frame)
    a, b = dets[True][0], dets[False][0]
    both = (a.keypoints[:, 2] > 0) & (b.keypoints[:, 2] > 0)
    assert both.sum() >= 10
    err = np.hypot(*(a.keypoints[both, :2] - b.keypoints[both, :2]).T)
    assert np.median(err) < 0.02 * (a.box[3] - a.box[1]), err


def test_frame_step_scans_only_while_the_target_is_close():
    from daemon_helpers import scan_frame_step

    at = {"x": 4.0}
    step = scan_frame_step(DINGO, lambda t: TargetEstimate(t=t, track_id=1, x=at["x"], y=0.0),
                           DepthScanner(LegsConfig(enabled=True), DINGO))
    depth = depth_image(DINGO, legs=[(0.7, 0.1), (0.7, -0.1)])
    fo = step.perceive(None, 0.0, depth, 0.001)
    assert fo.scan is None  # no estimate yet
    step.track_only(fo)  # the target at 4 m
    fo = step.perceive(None, 0.1, depth, 0.001)
    assert fo.scan is None
    at["x"] = 1.0
    step.track_only(fo)  # now at 1 m: the next frame gets its scan
    fo = step.perceive(None, 0.2, depth, 0.001)
    assert fo.scan is not None and len(fo.scan.points) > 10 and step.scans == 1
    assert step.perceive(None, 0.3, None, None).scan is None  # a frame without depth: nothing to scan


def test_bench_legs_joint_location_and_predicted_box():
    from rpfd.bench.legs import joint_location, predicted_box, square_crop
    from rpfd.tracking.synthetic import render_person

    det = render_person(DINGO, 1.2, 0.1, stature=1.75)
    loc = joint_location(DINGO, det.keypoints, 1.75, 0.2)
    assert loc is not None and math.hypot(loc[0] - 1.2, loc[1] - 0.1) < 0.02  # exact joints give the point
    box = predicted_box(DINGO, np.array([0.7, 0.0]))
    assert box is not None and box[1] == 0.0 and box[3] <= 480  # legs only: cut at the top
    x0, y0, side = square_crop(box)
    assert side >= max(box[2] - box[0], box[3] - box[1])
    assert predicted_box(DINGO, np.array([-1.0, 0.0])) is None  # behind the camera


@pytest.mark.slow
@pytest.mark.realdata
def test_approach_on_real_pixels_the_track_holds_the_legs(tmp_path):
    """The harness's approach scene up to the standing part (12 s: 6 m -> 0.5 m), through the shipped
    detect (--depth) and track with the close-range path on: the target's track (oracle identity) is within
    0.3 m on >= 90 % of the 0.5-1 m frames and all of the < 0.5 m ones (0 % / ~20 % without it)."""
    from pathlib import Path

    from rpfd.sim.pixels.scenes import PRESETS
    from rpfd.sim.pixels.scoring import run_scene

    scene = PRESETS["approach"].model_copy(deep=True)
    scene.duration = 12.0
    profile = str(Path(__file__).resolve().parents[1] / "configs" / "sim-pixels.yaml")
    r = run_scene("approach", 0, tmp_path, profile=profile, scene=scene)
    close = r["close_oracle"]
    assert close["0.5-1.0"] is not None and close["0.5-1.0"] >= 0.9, close
    assert close["0.0-0.5"] is not None and close["0.0-0.5"] >= 0.9, close


@pytest.mark.parametrize("method", ["visible-joint", "single-joint"])
def test_two_people_side_by_side_stay_two_tracks_each_on_its_own_legs(method):
    """Two people walking side by side 0.5 m apart at 1.7 m, both detected: their four legs would make one
    free-standing cluster between them; a matched track looks for its legs under its detection's box, so each
    track stays on its own person (without that, one track sat between them and the second person got none)."""
    from rpfd.tracking import make_tracker
    from rpfd.tracking.config import TrackerConfig
    from rpfd.tracking.synthetic import render_person

    sc = DepthScanner(LegsConfig(enabled=True), DINGO)
    trk = make_tracker(method, DINGO, TrackerConfig())
    people = (0.25, -0.25)
    t, tracks = 0.0, []
    for k in range(30):
        dets = [render_person(DINGO, 1.7, y) for y in people]
        legs = [(1.7, y + d) for y in people for d in (-0.1, 0.1)]
        scan = sc.scan(depth_image(DINGO, legs=legs), 0.001) if k >= 10 else None
        tracks = trk.update(FrameObservations(t=t, detections=dets, odom=Pose2D(), image_size=(640, 480), scan=scan))
        t += 0.1
    assert len(tracks) == 2, [(tr.track_id, tr.x, tr.y) for tr in tracks]
    ys = sorted(tr.y for tr in tracks)
    assert abs(ys[0] + 0.25) < 0.12 and abs(ys[1] - 0.25) < 0.12, ys
    assert all(abs(tr.x - 1.7) < 0.15 for tr in tracks), [tr.x for tr in tracks]


def test_a_low_scored_person_close_in_front_is_tracked_when_depth_shows_their_legs():
    """A person standing 1.2 m in front, seen from behind, scores 0.15-0.2 (below association.min_score):
    with their legs in the scan under the box the detection is kept and tracked; with no scan, or with a
    second person's box overlapping it, it is not (its cut view would be the identifier's evidence)."""
    from dataclasses import replace

    from rpfd.tracking import make_tracker
    from rpfd.tracking.config import TrackerConfig
    from rpfd.tracking.synthetic import render_person

    sc = DepthScanner(LegsConfig(enabled=True), DINGO)
    scan = sc.scan(depth_image(DINGO, legs=[(1.2, 0.1), (1.2, -0.1)]), 0.001)
    low = replace(render_person(DINGO, 1.2, 0.0), score=0.17)
    behind = replace(render_person(DINGO, 5.0, 0.1), score=0.5)  # a far person whose box lies inside the near one

    def run(dets, scan):
        trk = make_tracker("visible-joint", DINGO, TrackerConfig())
        tracks = []
        for k in range(6):
            tracks = trk.update(FrameObservations(t=0.1 * k, detections=dets, odom=Pose2D(), image_size=(640, 480),
                                                  scan=scan))
        return tracks

    tracks = run([low], scan)
    assert len(tracks) == 1 and tracks[0].confirmed and abs(tracks[0].x - 1.2) < 0.2, tracks
    assert run([low], None) == []
    both = run([low, behind], scan)
    assert both and all(tr.detection_index != 0 for tr in both), both
    # Scored below depth_min_score: dropped whatever the scan shows.
    assert run([replace(low, score=0.1)], scan) == []
