"""The closed-loop world: people, the mock robot, the simulated camera, and the referee."""

import math

import numpy as np
import pytest

from daemon_helpers import sim_driver, sim_profile
from rpfd.daemon.stages import camera_model
from rpfd.sim.world import SimMetrics, SimWorld
from rpfd.types import Pose2D, TargetEstimate, Twist


def _world(tmp_path, seed=0):
    prof = sim_profile(tmp_path)
    prof.sim.seed = seed
    drv = sim_driver(prof)
    drv.connect()
    return SimWorld(prof, drv, camera_model(prof)), drv


def test_world_renders_target_named_on_first_frame(tmp_path):
    w, _ = _world(tmp_path)
    w.step(0.01)
    fo, res = w.render(0.01)
    assert fo.target is not None and res.person_ids[fo.target] == 0
    assert fo.odom is not None and fo.image_size == (640, 480)
    assert not w.provides_depth  # detections only: the stale-depth stop is not armed from the start
    fo2, _ = w.render(0.02)
    assert fo2.target is None  # named once, as in the observation format


def test_robot_moves_only_by_its_commands(tmp_path):
    w, drv = _world(tmp_path)
    for _ in range(100):
        w.step(0.01)
    assert abs(w.robot_pose().x) < 1e-9
    drv.command(Twist(0.5, 0.0, 0.0))
    for _ in range(100):
        drv.command(Twist(0.5, 0.0, 0.0))
        w.step(0.01)
    assert w.robot_pose().x == pytest.approx(0.5, abs=0.05)  # 1 s at 0.5 m/s, minus the wheel lag


def test_same_seed_same_world(tmp_path):
    outs = []
    for _ in range(2):
        w, _ = _world(tmp_path, seed=5)
        seq = []
        for k in range(60):
            w.step(1 / 30)
            fo, _ = w.render(w.t)
            seq.append([d.box.tolist() for d in fo.detections])
        outs.append(seq)
    assert outs[0] == outs[1]


def test_metrics_identity_switches_and_losses():
    m = SimMetrics(follow_distance=2.0, settle_s=0.0, match_radius=0.5)
    people = [(0, 2.0, 0.0), (1, 2.0, 2.0)]
    robot = Pose2D()

    def est(x, y):
        return TargetEstimate(t=0.0, track_id=1, x=x, y=y)

    assert m.estimate(est(2.0, 0.1), robot, people) == 0
    assert m.estimate(TargetEstimate(t=0.0, track_id=None), robot, people) is None
    assert m.estimate(est(2.0, 0.05), robot, people) == 0  # lost and found again: not a switch
    assert m.id_switches == 0 and m.frames_lost == 1
    assert m.estimate(est(2.0, 1.9), robot, people) == 1  # now on the other person: a switch
    assert m.estimate(est(2.0, 0.0), robot, people) == 0  # and back: another
    assert m.id_switches == 2 and m.frames_wrong == 1
    m.physics(1.0, Pose2D(0.5, 0.0, 0.0), people)
    assert m.dist_n == 1 and m.dist_max == pytest.approx(0.5) and m.min_distance == pytest.approx(1.5)
    s = m.summary()
    assert s["identity_switches"] == 2 and math.isclose(s["mean_distance_error_m"], 0.5)
    assert np.isfinite(s["mean_location_error_m"])
