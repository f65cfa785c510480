import cv2
import numpy as np
import pytest

from rpfd.geometry import CameraModel


@pytest.fixture(params=[(0.1, 0.0, 0.19, -17.5), (0.0, 0.05, 1.3, 5.0)], ids=["dingo", "chest"])
def cam(request):
    x, y, z, pitch = request.param
    return CameraModel(640, 480, 380.0, 382.0, 318.0, 241.0, (x, y, z), 1.5, pitch, -3.0)


def test_projection_matches_opencv(cam):
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0.5, 6, 50), rng.uniform(-2, 2, 50), rng.uniform(0, 1.8, 50)])
    ours = cam.project_base(pts)
    rvec, tvec = cam.rvec_tvec()
    ref, _ = cv2.projectPoints(pts, rvec, tvec, cam.K, None)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6)


def test_ground_normal_and_distance(cam):
    # Every point at height h satisfies N^T X + gamma = h in the optical frame.
    for h in (0.0, 0.5, 1.4):
        X = cam.ground_point_cam(2.0, -0.3, h)
        assert cam.N @ X + cam.gamma == pytest.approx(h, abs=1e-9)
    assert np.linalg.norm(cam.N) == pytest.approx(1.0)


def test_locate_from_joint_inverts_projection(cam):
    rng = np.random.default_rng(1)
    for _ in range(40):
        x, y, h = rng.uniform(0.8, 6), rng.uniform(-1.5, 1.5), rng.choice([0.05, 0.29, 0.53, 1.45])
        if abs(h - cam.gamma) < 0.05:
            continue
        uv = cam.project_base(np.array([x, y, h]))
        X, valid = cam.locate_from_joint(uv, h)
        assert valid
        np.testing.assert_allclose(X, [x, y, 0.0], atol=1e-6)


def test_ray_that_misses_plane_is_invalid():
    cam = CameraModel(640, 480, 380, 380, 320, 240, (0, 0, 1.0), 0, 0, 0)
    # A pixel above the horizon never meets the ground in front.
    _, valid = cam.intersect_height(np.array([320.0, 100.0]), 0.0)
    assert not valid
    # The same pixel meets a plane above the camera.
    _, valid = cam.intersect_height(np.array([320.0, 100.0]), 1.5)
    assert valid


def test_expected_box_width(cam):
    u, w = cam.expected_box_uw(3.0, 0.0, 0.56)
    z = cam.ground_point_cam(3.0, 0.0)[2]
    assert w == pytest.approx(cam.fx * 0.56 / z)
