"""The simulated depth camera's leg-height scan (rpfd.sim.depth) and the legs' fix measured on its bodies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpfd.sim.body import BodyShape, skeleton
from rpfd.sim.depth import DepthScanSim, LegScanSim, capsule_hits, panel_hits
from rpfd.sim.family import D435_DINGO, member
from rpfd.sim.scenario import generate
from rpfd.tracking.config import LegsTrackingConfig
from rpfd.tracking.legs import cluster_measurement, leg_cluster

CAM = D435_DINGO.model()


def test_a_ray_meets_a_capsule_at_its_surface_and_misses_beside_it():
    o = np.zeros(3)
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.5, 0.0], [2.0, 0.0, 0.0], [1.0, 0.0, 1.0]])
    t = capsule_hits(o, d, np.array([2.0, 0.0, -1.0]), np.array([2.0, 0.0, 0.5]), 0.1)
    assert t[0] == pytest.approx(1.9)  # the front of a vertical cylinder 2 m ahead
    assert math.isinf(t[1])  # passes 1 m beside it
    assert t[2] == pytest.approx(0.95)  # d not unit: t is per d
    assert math.isinf(t[3])  # goes over its top
    # the end cap: a ray along the axis meets the sphere at the end
    t_cap = capsule_hits(np.array([2.0, 0.0, 2.0]), np.array([[0.0, 0.0, -1.0]]),
                         np.array([2.0, 0.0, -1.0]), np.array([2.0, 0.0, 0.5]), 0.1)
    assert t_cap[0] == pytest.approx(1.4)


def test_a_panel_is_hit_within_its_extent_and_height_only():
    o = np.array([0.0, 0.0, 0.2])
    d = np.array([[1.0, 0.0, 0.0], [1.0, 2.0, 0.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
    t = panel_hits(o, d, np.array([1.5, -0.5]), np.array([1.5, 0.5]), 0.8)
    assert t[0] == pytest.approx(1.5)
    assert np.isinf(t[1:]).all()  # beside it, above it, behind the camera


def test_the_scan_sees_the_legs_in_front_of_the_person_within_its_reach_only():
    sim = LegScanSim(CAM, DepthScanSim(subpixel=0.0))
    shape = BodyShape(stature=1.75, width=0.5)
    o = CAM.t_base[:2]
    for x in (0.7, 2.0, 3.5):
        pts = sim.scan([(skeleton(x, 0.0, math.pi, shape, 0.0, 0.0), 0.5)]).points
        assert len(pts) >= 10, x
        assert np.all(pts[:, 0] <= x + 0.01) and np.all(pts[:, 0] > x - 0.3), x  # the front half of the body (its edges at most)
        assert np.all(np.abs(pts[:, 1]) < 0.3)
    far = sim.scan([(skeleton(4.8, 0.0, math.pi, shape, 0.0, 0.0), 0.5)])
    assert len(far.points) == 0  # beyond the scan's 4 m
    # a nearer person hides the legs behind them (each bearing keeps its nearest surface)
    both = sim.scan([(skeleton(2.5, 0.0, math.pi, shape, 0.0, 0.0), 0.5),
                     (skeleton(1.2, 0.0, math.pi, shape, 0.0, 0.0), 0.5)]).points
    assert np.all(np.hypot(both[:, 0] - o[0], both[:, 1] - o[1]) < 1.2)


def test_stereo_noise_grows_as_range_squared():
    spec = DepthScanSim(subpixel=0.1)
    sim = LegScanSim(CAM, spec)
    rng = np.random.default_rng(3)
    joints = skeleton(3.0, 0.0, math.pi, BodyShape(), 0.0, 0.0)
    exact = sim.depth_image([(joints, 0.52)])
    noisy = sim.depth_image([(joints, 0.52)], rng=rng)
    m = exact > 0
    z = exact[m]
    dz = (noisy[m] - z) / (z * z)
    assert dz.std() == pytest.approx(0.1 / (400.0 * 0.05), rel=0.15)
    assert np.array_equal(noisy > 0, m)  # noise never makes or removes a surface


def test_the_legs_fix_is_the_person_on_every_pose_of_a_simulated_body():
    """The scan keeps each bearing's nearest surface at any height: a walking person's front knee, a side-on
    person's near leg. The fix must still be the person, not the front of them, in every pose."""
    cfg = LegsTrackingConfig()
    sim = LegScanSim(CAM, DepthScanSim(subpixel=0.0))
    o = CAM.t_base[:2]
    pose_means = []
    for stature, width in ((1.55, 0.45), (1.9, 0.6), (1.2, 0.31)):
        shape = BodyShape(stature=stature, width=width)
        for heading in (math.pi, 0.0, math.pi / 2):  # toward the robot, away, side-on
            for speed in (0.0, 1.2):
                errs = []
                for x in (0.7, 1.5, 2.5, 3.5):
                    for phase in np.linspace(0.0, 1.0, 6, endpoint=False):
                        pts = sim.scan([(skeleton(x, 0.0, heading, shape, phase, speed), width)]).points
                        found = leg_cluster(pts, (x, 0.0), cfg)
                        assert found is not None
                        z, _ = cluster_measurement(found[0], o, cfg, found[1])
                        errs.append(math.hypot(*(z - o)) - (x - o[0]))
                pose_means.append(float(np.mean(errs)))
                assert abs(pose_means[-1]) < 0.1, (stature, heading, speed, pose_means[-1])
    assert abs(float(np.mean(pose_means))) < 0.03, pose_means


def test_a_family_member_with_depth_keeps_its_detections_and_gets_a_scan():
    m = member(5, depth=True)
    plain = member(5)
    a, b = generate(m.config, m.seed), generate(plain.config, plain.seed)
    assert len(a.frames) == len(b.frames)
    for fa, fb in zip(a.frames[::40], b.frames[::40]):
        assert [d.box.tolist() for d in fa.detections] == [d.box.tolist() for d in fb.detections]
        assert fb.scan is None and fa.scan is not None
    o = a.camera.t_base[:2]
    near = [(f, g) for f, g in zip(a.frames, a.truth)
            if g.target is not None and math.hypot(g.target.x - o[0], g.target.y - o[1]) < 3.5]
    assert near
    assert all(len(f.scan.points) >= 4 for f, _ in near)
