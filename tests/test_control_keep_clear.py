"""Keeping clear of the other tracked people (controller.keep_clear), and the hard brake."""

import math

import numpy as np
import pytest

from rpfd.control.config import ControllerConfig
from rpfd.control.controller import FollowController
from rpfd.tracking.frames import bystanders_in_base
from rpfd.types import Bystander, Odometry, Pose2D, TargetEstimate, Track, Twist

DT = 1 / 30


def closed_loop(base, people, seconds=12.0, **cfg):
    """Integrate the robot's own commands (perfect odometry). ``people[0]`` is the target; each is a function
    t -> (x, y, vx, vy) in the world (= odom). Returns (robot path, min distance to each other person)."""
    ctl = FollowController(ControllerConfig(**cfg), base)
    pose, path = Pose2D(), []
    d_min = [math.inf] * (len(people) - 1)
    for k in range(int(seconds / DT)):
        t = k * DT
        states = [p(t) for p in people]
        xs = []
        for x, y, vx, vy in states:
            xb, yb = pose.to_base(x, y)
            c, s = math.cos(pose.yaw), math.sin(pose.yaw)
            xs.append((xb, yb, c * vx + s * vy, -s * vx + c * vy))
        tgt = TargetEstimate(t=t, track_id=1, x=xs[0][0], y=xs[0][1], vx=xs[0][2], vy=xs[0][3])
        others = [Bystander(t=t, track_id=10 + i, x=b[0], y=b[1], vx=b[2], vy=b[3]) for i, b in enumerate(xs[1:])]
        cmd = ctl.update(tgt, t, Odometry(t, Pose2D(pose.x, pose.y, pose.yaw), Twist()), others)
        for i, (x, y, _, _) in enumerate(states[1:]):
            d_min[i] = min(d_min[i], math.hypot(x - pose.x, y - pose.y))
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        pose = Pose2D(pose.x + (c * cmd.vx - s * cmd.vy) * DT, pose.y + (s * cmd.vx + c * cmd.vy) * DT,
                      pose.yaw + cmd.wz * DT)
        path.append((t, pose.x, pose.y, cmd.vx, ctl.info.mode, ctl.info.yield_to))
    return path, d_min


def walker(x0, y0, vx, vy, t_start=0.0, t_stop=math.inf):
    def f(t):
        s = min(max(t - t_start, 0.0), t_stop - t_start)
        moving = t_start <= t < t_stop
        return x0 + vx * s, y0 + vy * s, vx if moving else 0.0, vy if moving else 0.0
    return f


TARGET = walker(3.0, 0.0, 0.8, 0.0)  # walks away along x at 0.8 m/s


@pytest.mark.parametrize("base", ["diff", "holonomic"])
def test_stops_short_of_someone_standing_in_the_path(base):
    """Someone steps into the robot's path between it and the target and stays: the robot stops
    clear_distance_m short of them; without keep_clear it drives into them."""
    bystander = walker(4.5, -2.0, 0.0, 1.0, t_start=1.0, t_stop=3.0)  # ends at (4.5, 0.0) at t = 3 s
    path, (d,) = closed_loop(base, [TARGET, bystander])
    cfg = ControllerConfig()
    assert d >= cfg.clear_distance_m - 0.05
    assert any(p[4] == "yielding" and p[5] == 10 for p in path)
    if base == "diff":  # stopped short of them, facing the target behind them
        assert path[-1][1] < 4.5 - cfg.clear_distance_m + 0.05 and abs(path[-1][3]) < 0.02
    else:  # a holonomic base slides round them (only its approach is limited) and follows on
        assert path[-1][1] > 6.0
    _, (d_off,) = closed_loop(base, [TARGET, bystander], keep_clear=False)
    assert d_off < 0.3  # the same run without it goes through them


@pytest.mark.parametrize("base", ["diff", "holonomic"])
def test_resumes_once_they_step_aside(base):
    bystander = walker(4.5, -2.0, 0.0, 1.0, t_start=1.0, t_stop=3.0)
    away = lambda t: bystander(t) if t < 6.0 else walker(4.5, 0.0, 0.0, 1.0, t_start=6.0, t_stop=8.0)(t)
    target = walker(3.0, 0.0, 0.8, 0.0, t_stop=5.6)  # stops at x = 7.5, within range of the waiting robot
    path, (d,) = closed_loop(base, [target, away], seconds=16.0)
    assert d >= ControllerConfig().clear_distance_m - 0.05
    assert path[-1][1] > 5.0  # followed on past where the person had stood
    assert path[-1][4] == "following"


def test_someone_beside_the_path_barely_slows_it():
    beside = walker(5.0, 1.6, 0.0, 0.0)
    free, _ = closed_loop("diff", [TARGET])
    passing, (d,) = closed_loop("diff", [TARGET, beside])
    assert d > 1.5
    assert passing[-1][1] > 0.97 * free[-1][1]


def crossing(t_meet=5.0):
    """Someone crossing the path at 1 m/s, timed to be where the robot (following TARGET alone) is at t_meet."""
    free, _ = closed_loop("diff", [TARGET], seconds=8.0)
    x_meet = next(p[1] for p in free if p[0] >= t_meet)
    return walker(x_meet, -t_meet * 1.0, 0.0, 1.0)  # at (x_meet, 0) at t_meet


def test_yields_to_someone_crossing_ahead():
    """A person crossing the path at walking speed, timed to meet the robot: it lets them pass."""
    crosser = crossing()
    _, (d_off,) = closed_loop("diff", [TARGET, crosser], seconds=8.0, keep_clear=False)
    _, (d_on,) = closed_loop("diff", [TARGET, crosser], seconds=8.0)
    assert d_off < 0.2  # they would have collided
    assert d_on > 0.55  # the robot slowed in time (the person walks on at 1 m/s; the robot cannot back away)


def test_lookahead_zero_only_keeps_clear_of_where_they_are():
    crosser = crossing()
    _, (d_look,) = closed_loop("diff", [TARGET, crosser], seconds=8.0)
    _, (d_now,) = closed_loop("diff", [TARGET, crosser], seconds=8.0, clear_lookahead_s=0.0)
    assert d_look > d_now


def test_hard_brake_inside_min_distance_uses_the_full_deceleration():
    """Someone suddenly inside min_distance_m while the robot runs at top speed: it brakes at the
    acceleration limit (the jerk limit lifted), not at the smoother's landing rate."""
    cfg = ControllerConfig()
    ctl = FollowController(cfg, "diff")
    t = 0.0
    for k in range(150):  # running after a person walking away at 1 m/s
        t = k * DT
        cmd = ctl.update(TargetEstimate(t=t, track_id=1, x=3.5, y=0.0, vx=1.0, vy=0.0), t)
    v0 = cmd.vx
    assert v0 > 1.0
    t_stop = None
    for k in range(150, 300):
        t = k * DT
        cmd = ctl.update(TargetEstimate(t=t, track_id=1, x=0.9, y=0.0), t)
        assert ctl.info.mode == "too_close"
        if cmd.vx <= 1e-9 and t_stop is None:
            t_stop = t - 150 * DT
    assert t_stop is not None and t_stop <= v0 / cfg.max_linear_accel_mps2 + 0.15


def test_bystanders_are_the_confirmed_tracks_but_the_target():
    def tr(i, x, y, confirmed=True):
        return Track(track_id=i, x=x, y=y, vx=1.0, vy=0.0, cov=np.eye(2), confirmed=confirmed, hits=5, misses=0)

    pose = Pose2D(1.0, 0.0, math.pi / 2)  # at (1, 0) facing +y
    out = bystanders_in_base([tr(1, 1.0, 2.0), tr(2, 2.0, 1.0), tr(3, 0.0, 0.0, confirmed=False)], pose, 4.0, 1)
    assert [b.track_id for b in out] == [2]
    b = out[0]
    assert (b.t, round(b.x, 9), round(b.y, 9)) == (4.0, 1.0, -1.0)  # 1 m ahead, 1 m to the right
    assert (round(b.vx, 9), round(b.vy, 9)) == (0.0, -1.0)  # walking to the robot's right
    assert [b.track_id for b in bystanders_in_base([tr(1, 1.0, 2.0)], pose, 4.0, None)] == [1]  # no target
