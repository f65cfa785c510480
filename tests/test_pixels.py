"""The real-pixel harness (rpfd.sim.pixels): geometry and depth exact, truth by construction, cut-outs,
determinism, the detect options it needs, the following scores, and detect -> track -> eval end to end."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from rpfd.evaluation import (following_scores, longest_true_run, on_wrong_person, range_bias,
                             unreported_after_hidden, within_share, paired)
from rpfd.io.observations import EstimateFrame, GroundTruth, PersonTruth, TargetTruth
from rpfd.camera import CameraConfig
from rpfd.sim.pixels.photos import CutoutFrame
from rpfd.sim.pixels.render import (Backdrop, Billboard, Plane, ankle_row, billboard_homography, foot_homography,
                                    mip_pyramid, pixel_rays, render_billboards, rot_world_optical)
from rpfd.sim.pixels.scenes import DINGO_615
from rpfd.types import Pose2D, TargetEstimate

CAMERAS = {
    "dingo-615": DINGO_615.model(),
    "dingo-720": CameraConfig(width=1280, height=720, fx=910.0, fy=910.0, cx=640.0, cy=360.0,
                              position=(0.2, 0.0, 0.19), pitch_deg=-17.5).model(),
    "chest": CameraConfig(position=(0.1, 0.05, 1.0), pitch_deg=5.0, roll_deg=2.0, yaw_deg=3.0).model(),
}


def _sprite(h: int = 400, w: int = 160) -> CutoutFrame:
    """A synthetic person-shaped sprite: an opaque ellipse-ish body with a head, sole at the bottom."""
    rgba = np.zeros((h, w, 4), np.uint8)
    import cv2

    cv2.ellipse(rgba, (w // 2, int(0.55 * h)), (w // 3, int(0.42 * h)), 0, 0, 360, (40, 80, 200, 255), -1)
    cv2.circle(rgba, (w // 2, int(0.1 * h)), int(0.08 * h), (60, 120, 220, 255), -1)
    ys = np.flatnonzero(rgba[:, :, 3].any(axis=1))
    return CutoutFrame(rgba, float(ys.max() + 1), float(ys.min()), w / 2.0, np.zeros((17, 3)))


def _backdrop() -> Backdrop:
    """A room 20 x 16 m, 10 m high, with a checker floor and plain textured walls (no fetched data)."""
    rng = np.random.default_rng(0)
    tex = rng.integers(0, 255, (64, 64, 3), dtype=np.uint8)
    up = np.array([0.0, 0.0, 1.0])
    x0, x1, y0, y1, hgt = -4.0, 14.0, -8.0, 8.0, 10.0

    def wall(a, b):
        a3, b3 = np.array([*a, 0.0]), np.array([*b, 0.0])
        along = (b3 - a3) / np.linalg.norm(b3 - a3)
        return Plane(np.array([a3, b3, b3 + hgt * up, a3 + hgt * up]), a3 + hgt * up, along * hgt / 64, -up * hgt / 64,
                     mip_pyramid(tex))

    floor = Plane(np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float), np.zeros(3),
                  np.array([0.05, 0, 0]), np.array([0, 0.05, 0]), mip_pyramid(tex))
    return Backdrop([floor, wall((x1, y1), (x1, y0)), wall((x0, y1), (x1, y1)), wall((x1, y0), (x0, y0)),
                     wall((x0, y0), (x0, y1))])


POSES = [Pose2D(0.0, 0.0, 0.0), Pose2D(1.3, -0.7, 0.4), Pose2D(-0.5, 2.0, -1.1)]


@pytest.mark.parametrize("cam", list(CAMERAS))
@pytest.mark.parametrize("pose", POSES)
def test_billboard_sole_and_head_project_where_the_camera_model_says(cam, pose):
    camera = CAMERAS[cam]
    sp = _sprite()
    # A person 3 m ahead of the robot, 0.4 m to the left, in world coordinates.
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    g = (pose.x + 3.0 * c - 0.4 * s, pose.y + 3.0 * s + 0.4 * c)
    bb = Billboard(0, g, sp, stature=1.75)
    hm, n_c, nd, m_per_px, foot_x = billboard_homography(camera, pose, bb, sp.rgba.shape[1])
    g_base = np.array([3.0, 0.4, 0.0])
    sole = hm @ np.array([foot_x, sp.sole_row, 1.0])
    np.testing.assert_allclose(sole[:2] / sole[2], camera.project_base(g_base), atol=1e-6)
    head = hm @ np.array([foot_x, sp.head_row, 1.0])
    np.testing.assert_allclose(head[:2] / head[2], camera.project_base(g_base + [0, 0, 1.75]), atol=1e-6)
    assert m_per_px == pytest.approx(1.75 / (sp.sole_row - sp.head_row))
    # The plane is upright and faces the camera: every sprite pixel, back-projected onto it, lies at the
    # person's distance along the horizontal line of sight.
    cam_base = camera.t_base
    los = np.array([3.0, 0.4]) - cam_base[:2]
    along = []
    for a, b in ((0, 0), (sp.rgba.shape[1], 0), (0, sp.rgba.shape[0]), (40, 100)):
        p = hm @ np.array([a, b, 1.0])
        r = camera.ray(p[:2] / p[2])
        pb = camera.cam_to_base(r * (nd / (r @ n_c)))
        along.append(float((pb[:2] - cam_base[:2]) @ los / np.linalg.norm(los)))
    np.testing.assert_allclose(along, float(np.linalg.norm(los)), atol=1e-9)


@pytest.mark.parametrize("cam", ["dingo-615", "chest"])
def test_depth_is_exact_on_billboard_ground_and_wall(cam):
    camera = CAMERAS[cam]
    pose = Pose2D(0.4, 0.2, 0.15)
    bd = _backdrop()
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    g = (pose.x + 2.5 * c, pose.y + 2.5 * s)
    fr = render_billboards(camera, pose, bd, [Billboard(0, g, _sprite(), 1.8)])
    rays = pixel_rays(camera)
    r_wo, centre = rot_world_optical(camera, pose)
    # Billboard: the pixel at the person's hip height on its centre line.
    hip = camera.project_base(np.array([2.5, 0.0, 0.9]))
    u, v = int(round(hip[0])), int(round(hip[1]))
    hm, n_c, nd, _, _ = billboard_homography(camera, pose, Billboard(0, g, _sprite(), 1.8), 160)
    assert fr.depth[v, u] == pytest.approx(nd / (rays[v, u] @ n_c), rel=1e-5)
    p = camera.cam_to_base(rays[v, u] * fr.depth[v, u])
    los = np.array([2.5, 0.0]) - camera.t_base[:2]
    # On the plane through G facing the camera (horizontal distance to the camera = |los|).
    assert math.hypot(*(p[:2] - camera.t_base[:2])) == pytest.approx(float(np.linalg.norm(los)), abs=0.02)
    # Ground: a bottom-row pixel, its depth = optical z of the ray's ground intersection.
    gv = camera.height - 3
    for gu in (5, camera.width // 2 - 100, camera.width - 6):
        if fr.views[0].box is not None and fr.views[0].box[0] - 2 <= gu <= fr.views[0].box[2] + 2:
            continue
        xg, ok = camera.intersect_height(np.array([gu, gv], float), 0.0)
        if ok:
            assert fr.depth[gv, gu] == pytest.approx(xg[2], rel=1e-4)
    # Wall: a pixel above the horizon in the middle of the top rows hits the front wall x = 14 (world).
    tu, tv = camera.width // 2, camera.height // 3
    if fr.views[0].box is None or tv < fr.views[0].box[1]:
        d = r_wo @ rays[tv, tu]
        t = (14.0 - centre[0]) / d[0]
        if 0 <= centre[2] + t * d[2] <= 10.0:
            assert fr.depth[tv, tu] == pytest.approx(t, rel=1e-4)


def test_truth_box_visibility_and_occlusion():
    camera = CAMERAS["dingo-615"]
    pose = Pose2D(0.0, 0.0, 0.0)
    bd = _backdrop()
    sp = _sprite()
    alone = render_billboards(camera, pose, bd, [Billboard(0, (3.0, 0.0), sp, 1.7)])
    v = alone.views[0]
    sole_v = camera.project_base(np.array([3.0, 0.0, 0.0]))[1]
    assert v.box is not None and abs(v.box[3] - sole_v) <= 1.0
    assert v.visible == pytest.approx(1.0, abs=0.03) and v.in_image == pytest.approx(1.0, abs=0.03)
    assert v.base_xy == pytest.approx((3.0, 0.0))
    # A wide opaque panel right in front hides the person completely; the truth box stays the person's.
    panel = np.full((200, 300, 4), 255, np.uint8)
    pf = CutoutFrame(panel, 200.0, 0.0, 150.0, np.zeros((17, 3)))
    hidden = render_billboards(camera, pose, bd, [Billboard(0, (3.0, 0.0), sp, 1.7), Billboard(-1, (1.5, 0.0), pf, 2.0)])
    assert hidden.views[0].visible < 0.02
    np.testing.assert_allclose(hidden.views[0].box, v.box)
    # Close up (0.7 m) the head is cut by the top border: in the image only in part.
    close = render_billboards(camera, pose, bd, [Billboard(0, (0.7, 0.0), sp, 1.7)]).views[0]
    assert close.box[1] == 0 and close.in_image < 0.8
    # Behind the camera: not drawn, no box.
    behind = render_billboards(camera, pose, bd, [Billboard(0, (-2.0, 0.0), sp, 1.7)]).views[0]
    assert behind.box is None and behind.visible == 0.0


def test_mirror_keeps_the_ground_point():
    camera = CAMERAS["dingo-615"]
    sp = _sprite()
    sp.foot_x = 50.0  # off-centre on purpose
    for mirror in (False, True):
        bb = Billboard(0, (2.0, 0.3), sp, 1.7, mirror=mirror)
        hm, *_, foot_x = billboard_homography(camera, Pose2D(0, 0, 0), bb, sp.rgba.shape[1])
        p = hm @ np.array([foot_x, sp.sole_row, 1.0])
        np.testing.assert_allclose(p[:2] / p[2], camera.project_base(np.array([2.0, 0.3, 0.0])), atol=1e-6)


@pytest.mark.parametrize("pose", POSES[:2])
def test_feet_ramp_puts_the_sole_nearer_the_camera_and_joins_the_body(pose):
    """With a sole offset d the sprite's rows below the ankle lie on a ramp: the sole row on the ground d
    nearer the camera than G along the line of sight, the ankle row where the body's plane has it; the
    location (G) and everything above the ankles are unchanged, the truth box's bottom moves down."""
    camera = CAMERAS["dingo-615"]
    sp = _sprite()
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    g = (pose.x + 4.0 * c - 0.4 * s, pose.y + 4.0 * s + 0.4 * c)  # the sole in view
    d = 0.2
    bb = Billboard(0, g, sp, 1.75, sole_offset=d)
    hm, *_, foot_x = billboard_homography(camera, pose, bb, sp.rgba.shape[1])
    b_a = ankle_row(sp)
    assert sp.sole_row - b_a == pytest.approx(0.045 * (sp.sole_row - sp.head_row))  # no ankle joints: 4.5 %
    fh, fn, fd = foot_homography(camera, pose, bb, sp.rgba.shape[1], b_a)
    g_base = np.array([4.0, 0.4, 0.0])
    los = g_base[:2] - camera.t_base[:2]
    los /= np.linalg.norm(los)
    toe = fh @ np.array([foot_x, sp.sole_row, 1.0])
    np.testing.assert_allclose(toe[:2] / toe[2], camera.project_base(g_base - d * np.array([*los, 0.0])), atol=1e-6)
    for a in (0.0, foot_x, 150.0):  # the seam: both planes map the ankle row alike
        hm_pt = hm @ np.array([a, b_a, 1.0])
        ft = fh @ np.array([a, b_a, 1.0])
        np.testing.assert_allclose(ft[:2] / ft[2], hm_pt[:2] / hm_pt[2], atol=1e-6)
    # The ramp's depth: the sole pixel's ray meets the ramp plane at the toe's ground point.
    uv = toe[:2] / toe[2]
    r = camera.ray(uv)
    p = camera.cam_to_base(r * (fd / (r @ fn)))
    np.testing.assert_allclose(p, g_base - d * np.array([*los, 0.0]), atol=1e-6)
    bd = _backdrop()
    flat = render_billboards(camera, pose, bd, [Billboard(0, g, sp, 1.75)]).views[0]
    feet = render_billboards(camera, pose, bd, [bb]).views[0]
    assert feet.base_xy == pytest.approx(flat.base_xy)
    assert feet.box[1] == flat.box[1]
    assert feet.box[3] >= flat.box[3] + 1  # ~1.5 px lower at 4 m
    assert feet.box[3] == pytest.approx(uv[1], abs=1.5)
    assert feet.visible == pytest.approx(flat.visible, abs=0.03)


def test_sole_offsets_by_facing_from_anthropometry_without_changing_the_scene():
    from rpfd.sim.pixels.scenes import PRESETS, build_actors, sole_offset

    rng = np.random.default_rng(3)
    toe = [sole_offset("camera", 1.75, rng) for _ in range(200)]
    heel = [sole_offset("away", 1.75, rng) for _ in range(200)]
    side = [sole_offset("side", 1.75, rng) for _ in range(200)]
    assert 0.175 <= min(toe) and max(toe) <= 0.24
    assert 0.05 <= min(heel) and max(heel) <= 0.095
    assert 0.05 <= min(side) and max(side) <= 0.11
    # Drawn from each person's own generator: with or without feet the scene's walks and statures are the same.
    sc = PRESETS["crossing"]
    on = build_actors(sc, np.random.default_rng(0))
    off = build_actors(sc.model_copy(update={"feet": False}), np.random.default_rng(0))
    assert [a.stature for a in on] == [a.stature for a in off]
    for a, b in zip(on, off):
        np.testing.assert_array_equal(a.walker.waypoints, b.walker.waypoints)
        assert b.sole_offset == 0.0
        assert (a.sole_offset > 0.0) == (a.key >= 0)
    assert on[0].sole_offset == build_actors(sc, np.random.default_rng(0))[0].sole_offset


def test_stereo_depth_noise_grows_as_range_squared_correlated_and_seeded():
    from rpfd.sim.pixels.render import stereo_noise

    d = np.zeros((240, 320), np.float32)
    d[:, :100], d[:, 100:200], d[:, 200:300] = 1.0, 2.0, 4.0  # the last 20 columns: no surface
    n = stereo_noise(d, np.random.default_rng(5), 0.1)
    for z, cols in ((1.0, slice(10, 90)), (2.0, slice(110, 190)), (4.0, slice(210, 290))):
        e = n[:, cols] - z
        assert e.std() == pytest.approx(z * z * 0.1 / (400 * 0.05), rel=0.1)  # sigma_z = z^2 sigma_d / (f B)
        assert abs(e.mean()) < 0.2 * e.std()
    assert (n[:, 300:] == 0).all()  # no surface stays no surface
    e = n[:, 210:290] - 4.0
    assert np.corrcoef(e[:, :-1].ravel(), e[:, 1:].ravel())[0, 1] > 0.7  # neighbours share the matcher's window
    np.testing.assert_array_equal(n, stereo_noise(d, np.random.default_rng(5), 0.1))
    assert stereo_noise(d, np.random.default_rng(5), 0.0) is d


# -- scores --------------------------------------------------------------------------

def _truth(t, x, y=0.0, vis=1.0, others=()):
    people = [PersonTruth(0, x, y, np.array([0, 0, 10, 10.0]), vis)] + [
        PersonTruth(i + 1, ox, oy, np.array([0, 0, 10, 10.0]), 1.0) for i, (ox, oy) in enumerate(others)]
    return GroundTruth(t=t, target=TargetTruth(x, y, np.array([0, 0, 10, 10.0]), vis), people=people)


def _est(t, x=None, y=0.0, tid=1):
    tgt = None if x is None else TargetEstimate(t=t, track_id=tid, x=x, y=y)
    return EstimateFrame(t=t, target=tgt, tracks=[])


def test_score_functions():
    assert within_share([0.1, None, 0.6, 0.5], 0.5) == 0.5
    assert within_share([], 0.5) is None
    assert range_bias([2.0, 4.0, 3.0], [2.2, 4.4, 3.3]) == pytest.approx(0.1)
    assert range_bias([], []) is None
    assert longest_true_run([False, True, True, False, True], [0.0, 0.1, 0.2, 0.3, 0.4]) == pytest.approx(0.2)
    g = _truth(0.0, 3.0, others=[(3.0, 0.6)])
    assert on_wrong_person(g, TargetEstimate(t=0, track_id=1, x=3.0, y=0.55))
    assert not on_wrong_person(g, TargetEstimate(t=0, track_id=1, x=3.0, y=0.1))
    assert not on_wrong_person(g, None)
    # Hidden for two frames, then unreported for 3 frames, then reported; hidden again to the end.
    vis = [1, 0.1, 0.0, 1, 1, 1, 1, 1, 0.1]
    rep = [3.0, None, None, None, None, None, 3.1, 3.0, None]
    pairs = [(_truth(k * 0.1, 3.0, vis=v), _est(k * 0.1, x)) for k, (v, x) in enumerate(zip(vis, rep))]
    assert unreported_after_hidden(pairs) == [3]
    pairs[7] = (_truth(0.7, 3.0), _est(0.7, None))
    pairs[6] = (_truth(0.6, 3.0), _est(0.6, 4.0))  # reported, but 1 m off: not back on the target
    assert unreported_after_hidden(pairs) == [5]


def test_following_scores_bands_and_wrong_person():
    truth, est = [], []
    for k in range(40):
        t = k * 0.1
        x = 0.6 + 0.1 * k  # 0.6 .. 4.5 m
        others = [(x, 0.5)] if 20 <= k < 25 else []
        truth.append(_truth(t, x, others=others))
        ex = None if k < 3 else (x * 1.1 if k < 20 else (x if k >= 25 else x))
        ey = 0.45 if 20 <= k < 25 else 0.0  # on the other person for 0.5 s
        est.append(_est(t, ex, ey, tid=1 if k < 30 else 2))
    fs = following_scores(est, truth)
    assert fs.frames_close == 4 and fs.within_close == pytest.approx(1 / 4)  # 3 unreported, 1 within 0.3 m
    assert fs.longest_wrong_s == pytest.approx(0.5)
    assert fs.target_id_changes == 1
    assert fs.band_bias["1-1.5m"] == pytest.approx(0.1, abs=1e-9)
    assert fs.band_frames["3-6m"] == sum(3.0 <= 0.6 + 0.1 * k <= 6.0 for k in range(40))
    assert len(paired(est, truth)) == 40


# -- the detect options -----------------------------------------------------------------

def test_target_namer_and_pose_track(tmp_path):
    from rpfd.errors import InputFormatError
    from rpfd.cli.detect import PoseTrack, TargetNamer
    from rpfd.types import Detection, FrameObservations

    def det(box):
        return Detection(box=np.array(box, float), score=0.5, keypoints=np.zeros((17, 3)))

    truth = [GroundTruth(t=0.0, target=None), GroundTruth(t=0.1, target=TargetTruth(2, 0, np.array([100, 100, 200, 400.0]))),
             GroundTruth(t=0.2, target=TargetTruth(2, 0, np.array([100, 100, 200, 400.0])))]
    namer = TargetNamer(truth)
    f0 = FrameObservations(t=0.0, detections=[det([100, 100, 200, 400])])
    assert namer.name(f0) is None and f0.target is None  # no target in the truth there
    f1 = FrameObservations(t=0.1, detections=[det([400, 100, 500, 400]), det([105, 110, 205, 390])])
    assert namer.name(f1) == 1 and f1.target == 1
    f2 = FrameObservations(t=0.2, detections=[det([100, 100, 200, 400])])
    assert namer.name(f2) is None and f2.target is None  # named once only
    p = tmp_path / "odom.jsonl"
    p.write_text("".join(json.dumps({"t": k * 0.1, "x": k, "y": 0, "yaw": 0}) + "\n" for k in range(5)))
    pt = PoseTrack.read(str(p))
    assert pt.at(0.2).x == 2 and pt.at(0.24).x == 2
    with pytest.raises(InputFormatError, match="half a frame"):
        pt.at(1.0)
    p.write_text('{"t": 0, "x": 1}\n')
    with pytest.raises(InputFormatError, match="line 1"):
        PoseTrack.read(str(p))


# -- with the fetched photos (cut-outs), the real detector -------------------------------------

def _need_data():
    from rpfd.errors import RpfdError
    from rpfd.perception.data import data_path
    from rpfd.perception.models import model_path

    try:
        for n in ("person.jpg", "bus.jpg", "vtest.avi", "building.jpg"):
            data_path(n)
        model_path("movenet-multipose")
    except RpfdError as e:
        pytest.fail(f"{e} (run scripts/setup.sh)")


@pytest.mark.realdata
def test_cutouts_cover_the_person_not_the_scenery():
    """Every cut-out: the detector's joints lie on the alpha, the alpha fills the person's box only in part
    (a rectangle would fill it all), and the crop's border is transparent."""
    _need_data()
    from rpfd.sim.pixels.photos import PHOTOS, load_cutout

    for name in PHOTOS:
        cut = load_cutout(name)
        for f in cut.frames:
            a = f.rgba[:, :, 3]
            kp = f.keypoints[f.keypoints[:, 2] >= 0.3]
            assert len(kp) >= 5, name
            inside = [a[min(a.shape[0] - 1, int(y)), min(a.shape[1] - 1, int(x))] >= 128 for x, y, _ in kp]
            assert np.mean(inside) >= 0.8, (name, np.mean(inside))
            on = a >= 128
            ys, xs = np.nonzero(on)
            box_area = (xs.max() - xs.min() + 1) * (ys.max() - ys.min() + 1)
            assert 0.2 < on.sum() / box_area < 0.8, (name, on.sum() / box_area)
            ring = np.concatenate([a[0], a[:, 0], a[:, -1]])  # (basketball's toes touch the photo's bottom edge)
            assert (ring < 128).all(), name
            assert f.head_row < f.sole_row <= a.shape[0]
            assert 0 <= f.foot_x <= a.shape[1]


@pytest.mark.realdata
def test_cutout_cache_follows_its_inputs(tmp_path, monkeypatch):
    """A cached cut-out is used while its inputs' hash matches; a changed spec misses the cache."""
    _need_data()
    import dataclasses

    from rpfd.sim.pixels import photos

    spec = photos.PHOTOS["person"]
    cut = photos.load_cutout("person")
    d = photos.cutouts_dir() / "person"
    assert photos._load(spec, d, photos.inputs_hash(spec)) is not None
    moved = dataclasses.replace(spec, box=(186, 95, 280, 378))
    assert photos.inputs_hash(moved) != photos.inputs_hash(spec)
    assert photos._load(moved, d, photos.inputs_hash(moved)) is None  # stale: would be recomputed
    photos._save(cut, "x" * 64, tmp_path / "c")
    back = photos._load(spec, tmp_path / "c", "x" * 64)
    assert back is not None and np.array_equal(back.frames[0].rgba, cut.frames[0].rgba)
    assert back.frames[0].sole_row == cut.frames[0].sole_row


@pytest.mark.realdata
def test_scene_is_deterministic_by_seed():
    _need_data()
    from rpfd.sim.pixels.scenes import PRESETS, SceneRenderer

    def digest(seed, n=12):
        h = hashlib.sha256()
        for k, f in enumerate(SceneRenderer(PRESETS["crossing"], seed).frames()):
            if k >= n:
                break
            h.update(f.image.tobytes())
            h.update(f.depth.tobytes())
            h.update(json.dumps([f.truth.target.x, f.truth.target.y, list(f.truth.target.box)]).encode())
        return h.hexdigest()

    assert digest(3) == digest(3)
    assert digest(3) != digest(4)


@pytest.mark.realdata
def test_write_scene_files(tmp_path):
    _need_data()
    import cv2

    from rpfd.io.observations import read_ground_truth
    from rpfd.sim.pixels.scenes import PRESETS, write_scene

    sc = PRESETS["moving-robot"].model_copy(deep=True)
    sc.duration = 1.0
    out = write_scene(sc, 0, tmp_path / "s", depth=True)
    frames = sorted((out / "frames").glob("*.jpg"))
    assert len(frames) == 11
    gt = read_ground_truth(out / "truth.jsonl")
    assert len(gt) == 11 and gt[0].target is not None and gt[0].people
    d = cv2.imread(str(out / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert d.dtype == np.uint16 and d.shape == (480, 640)
    box = gt[0].target.box.astype(int)
    # The depth at the target's middle is its billboard's: about its range (mm).
    zc = d[(box[1] + box[3]) // 2, (box[0] + box[2]) // 2] / 1000.0
    assert abs(zc - gt[0].target.x) < 0.35
    od = [json.loads(line) for line in (out / "odom.jsonl").read_text().splitlines()]
    assert len(od) == 11 and {"t", "x", "y", "yaw"} <= set(od[0])
    meta = json.loads((out / "scene.json").read_text())
    assert meta["seed"] == 0 and meta["camera"]["fx"] == 615.0


@pytest.mark.realdata
@pytest.mark.slow
def test_end_to_end_detect_track_eval_on_real_pixels(tmp_path):
    """A short walk at 2-4 m through the shipped commands with the real MoveNet: the target is found,
    named from the truth on the first frame, tracked and located."""
    _need_data()
    from rpfd.sim.pixels.scenes import PixelPerson, PixelScene
    from rpfd.sim.pixels.scoring import run_scene

    scene = PixelScene(name="e2e", duration=5.0, people=[
        PixelPerson(role="target", photo="bus-black", waypoints=[(2.0, 0.0), (4.0, 0.3)], speed=0.6, jitter=0.0)])
    r = run_scene("e2e", 0, tmp_path, scene=scene)
    obs = [json.loads(line) for line in (tmp_path / "e2e-s0" / "obs.jsonl").read_text().splitlines()[1:]]
    assert obs[0].get("target") is not None  # named on the first frame by --target-truth
    ev, fs = r["eval"], r["scores"]
    assert ev.overall.frames == 51
    assert ev.overall.recall >= 0.8, ev.overall
    assert ev.overall.ale < 0.35, ev.overall
    assert fs.within_far >= 0.8 and fs.longest_wrong_s == 0.0


# -- the closed loop ----------------------------------------------------------------------------

def test_pixels_profile_validates_and_names_bad_scene(tmp_path):
    from rpfd.errors import RpfdError
    from rpfd.profile import load_profile
    from pathlib import Path

    prof = load_profile(Path(__file__).resolve().parents[1] / "configs" / "sim-pixels.yaml")
    assert prof.source.kind == "pixels" and prof.source.simulated and prof.sim.pixels.scene == "follow-away"
    assert (prof.camera.fx, prof.camera.width, prof.camera.pitch_deg) == (615.0, 640, -17.5)
    bad = tmp_path / "bad.yaml"
    bad.write_text("source:\n  kind: pixels\nsim:\n  pixels:\n    scene: nowhere\n")
    with pytest.raises(RpfdError, match="sim.pixels.scene"):
        load_profile(bad)


@pytest.mark.realdata
@pytest.mark.slow
def test_closed_loop_on_real_pixels(tmp_path):
    """`rpfd run` on configs/sim-pixels.yaml for a few simulated seconds: rendered frames go through the
    real detector, the target is named and followed (the robot drives toward it), the sim summary is
    reported, the log holds the frames and the depth."""
    _need_data()
    from pathlib import Path

    from rpfd.daemon import clock
    from rpfd.daemon.pipeline import Daemon
    from rpfd.mcaplog import LogReader
    from rpfd.profile import load_profile

    path = Path(__file__).resolve().parents[1] / "configs" / "sim-pixels.yaml"
    prof = load_profile(path)
    prof.sim.duration_s = 7.0
    prof.sim.camera_fps = 10.0
    prof.logging.directory = str(tmp_path)

    async def main():
        d = Daemon(prof, profile_text=path.read_text(), install_signals=False, virtual_clock=True)
        return await d.run(), d

    res, d = clock.run(main(), virtual=True)
    assert res.exit_code == 0, res.reason
    assert d.world.provides_depth and d.control.depth_expected  # depth rendered, the close-range path on
    s = res.summary["sim"]
    assert res.summary["frames"] >= 65
    assert s["frames"] >= 65 and s["target_lost_s"] < 7.0  # the real detector saw and the tracker reported the target
    assert s["mean_location_error_m"] < 0.5
    assert s["wrong_person_s"] == 0.0
    # The wheels were commanded (the controller acted on the real-pixel estimates); how well it follows is
    # the pipeline's business, measured by `rpfd run --profile configs/sim-pixels.yaml` (docs/pixels.md).
    reader = LogReader(res.log_files[0])
    cmds = [json.loads(m.data) for m in reader.messages({"/control/cmd_vel"})]
    assert max(abs(c["vx"]) + abs(c["wz"]) for c in cmds) > 0.05
    info = reader.check()
    assert info.complete
    for topic in ("/camera/image", "/camera/depth", "/perception/observations", "/tracking/estimate",
                  "/control/cmd_vel", "/sim/truth"):
        assert info.per_topic.get(topic, 0) > 0, topic


def test_scene_file_errors_name_the_file_and_key(tmp_path):
    from rpfd.errors import RpfdError
    from rpfd.sim.pixels.cli import load_scene

    f = tmp_path / "s.yaml"
    f.write_text("name: mine\npeople:\n  - {role: target, photo: nobody, waypoints: [[2, 0]]}\n")
    with pytest.raises(RpfdError, match=r"s\.yaml: people\.0.*unknown photo 'nobody'"):
        load_scene(None, str(f))
    f.write_text("name: mine\nfps: 10\npeople:\n  - {role: target, photo: person, waypoints: [[2, 0]], speeed: 1}\n")
    with pytest.raises(RpfdError, match=r"s\.yaml: people\.0\.speeed"):
        load_scene(None, str(f))
    with pytest.raises(RpfdError, match="unknown scene 'nowhere'"):
        load_scene("nowhere", None)
    f.write_text("name: mine\npeople:\n  - {role: target, photo: person, waypoints: [[2, 0]]}\n")
    assert load_scene(None, str(f)).people[0].photo == "person"


def test_label_detections_attributes_by_box_overlap():
    from rpfd.sim.pixels.scoring import label_detections
    from rpfd.types import Detection, FrameObservations

    def det(box):
        return Detection(box=np.array(box, float), score=0.5, keypoints=np.zeros((17, 3)))

    people = [PersonTruth(0, 3.0, 0.0, np.array([100, 100, 200, 400.0]), 1.0),
              PersonTruth(1, 2.0, 1.0, np.array([300, 80, 420, 470.0]), 1.0)]
    truth = [GroundTruth(t=0.0, target=TargetTruth(3.0, 0.0, people[0].box, 1.0), people=people),
             GroundTruth(t=0.1, target=TargetTruth(3.0, 0.0, people[0].box, 0.0), people=people)]
    frames = [FrameObservations(t=0.0, detections=[det([305, 90, 415, 460]), det([600, 0, 630, 50]),
                                                   det([102, 110, 198, 395])]),
              FrameObservations(t=0.1, detections=[det([300, 80, 420, 470])])]
    out = label_detections(frames, truth)
    assert out[0].detection_ids == [1, -1, 0] and out[0].target.detection_index == 2
    assert out[1].detection_ids == [1] and out[1].target.detection_index is None
    assert truth[0].detection_ids is None and truth[0].target.detection_index is None  # the input is untouched


@pytest.mark.realdata
@pytest.mark.slow
@pytest.mark.parametrize("name", ["head-cut", "crossing"])
def test_target_kept_through_head_cut_views_and_crossings(name, tmp_path):
    """Issue 14 on real pixels (the shipped detect -> track): the head cut by the top border at following
    distance, and people crossing in front (short full occlusions), do not drop the target. Before the
    unambiguous-track rule, part-aware appearance and coasting, seed 0 gave 0.37 (head-cut) and 0.98 with
    4 frames unreported after a crossing (crossing s1); now 1.00 and 0."""
    _need_data()
    from rpfd.sim.pixels.scoring import run_scene

    fs = run_scene(name, 0 if name == "head-cut" else 1, tmp_path)["scores"]
    assert fs.within_far >= 0.97, fs
    assert fs.longest_wrong_s <= 0.3 and fs.target_id_changes == 0, fs
    assert all(n <= 1 for n in fs.unreported_after_hidden), fs


@pytest.mark.realdata
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_never_close_target_stays_beyond_two_metres(seed):
    """The never-close scene exists to measure a person whose scale no close view fixes: the target
    must start far (>= 5.5 m) and never come within 2 m of the camera, on any seed's jitter."""
    _need_data()
    from rpfd.sim.pixels.scenes import PRESETS, build_actors

    sc = PRESETS["never-close"]
    target = build_actors(sc, np.random.default_rng(seed))[0]  # photos are not needed for the walk
    ranges = [math.hypot(st.x - sc.camera.position[0], st.y - sc.camera.position[1])
              for st in (target.walker.state(t) for t in np.arange(0.0, sc.duration, 0.1)) if st.present]
    assert ranges and ranges[0] >= 5.5
    assert min(ranges) >= 2.0
    assert max(ranges) <= 6.5
