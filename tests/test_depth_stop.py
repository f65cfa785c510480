"""The depth stop: the scan's clusters that no track owns (rpfd.tracking.obstacles) and the controller's
stop before them (controller.depth_stop), the scan made while the robot moves (perception.legs)."""

import math

import numpy as np
import pytest

from rpfd.control.config import ControllerConfig
from rpfd.control.controller import FollowController
from rpfd.errors import ProfileError
from rpfd.perception.config import LegsConfig
from rpfd.perception.depth_scan import CloseGate
from rpfd.tracking.config import ObstaclesConfig
from rpfd.tracking.obstacles import depth_obstacles, scan_clusters
from rpfd.types import DepthScan, Obstacle, Odometry, Pose2D, TargetEstimate, Track, Twist

DT = 1 / 30


def legs_points(x, y, spacing=0.25, n=6):
    """Two legs (n scan points each, 0.12 m wide) side by side across the line of sight at (x, y)."""
    pts = []
    for off in (-spacing / 2, spacing / 2):
        for k in range(n):
            pts.append((x, y + off + (k - (n - 1) / 2) * 0.12 / (n - 1)))
    return np.array(pts)


def track(tid, x, y, confirmed=True, std=0.05):
    return Track(track_id=tid, x=x, y=y, vx=0.0, vy=0.0, cov=np.eye(2) * std * std, confirmed=confirmed, hits=10,
                 misses=0)


def scan(*groups):
    return DepthScan(points=np.vstack(groups), max_range=2.5)


# ---- obstacles: what no track owns ---------------------------------------------------------------------

def test_clusters_split_at_gaps_in_bearing_order():
    pts = np.vstack([legs_points(1.0, 0.0, spacing=0.0), legs_points(1.0, 0.6, spacing=0.0)])
    cl = scan_clusters(pts, np.zeros(2), join_m=0.15)
    assert sorted(len(c) for c in cl) == [12, 12]  # spacing 0: both legs at one place
    assert scan_clusters(np.zeros((0, 2)), np.zeros(2), 0.15) == []


def test_the_targets_own_legs_are_not_an_obstacle_a_passers_by_are():
    cfg = ObstaclesConfig()
    s = scan(legs_points(1.5, 0.0), legs_points(0.8, 0.5))
    tracks = [track(1, 1.55, 0.0)]  # the target, its legs in front of its position
    obs = depth_obstacles(s, tracks, Pose2D(), 3.0, 1, cfg)
    assert len(obs) == 1
    o = obs[0]
    assert isinstance(o, Obstacle) and o.t == 3.0 and o.kind == "legs" and o.points == 12
    assert abs(o.x - 0.8) < 1e-9 and abs(o.y - (0.5 - 0.125 - 0.06)) < 1e-6  # its point nearest the robot
    # without the target's track owning them, its legs are an obstacle too
    assert len(depth_obstacles(s, [], Pose2D(), 3.0, None, cfg)) == 2


def test_ownership_in_odom_with_the_robot_pose():
    cfg = ObstaclesConfig()
    pose = Pose2D(5.0, 2.0, math.pi / 2)  # the robot at (5, 2) facing +y: base (1.5, 0) = odom (5, 3.5)
    s = scan(legs_points(1.5, 0.0))
    assert depth_obstacles(s, [track(1, 5.0, 3.55)], pose, 0.0, 1, cfg) == []
    assert len(depth_obstacles(s, [track(1, 6.5, 2.0)], pose, 0.0, 1, cfg)) == 1


def test_tentative_tracks_own_nothing_confirmed_bystanders_do():
    cfg = ObstaclesConfig()
    s = scan(legs_points(1.0, 0.4))
    assert depth_obstacles(s, [track(7, 1.05, 0.4, confirmed=False)], None, 0.0, None, cfg) != []
    assert depth_obstacles(s, [track(7, 1.05, 0.4, confirmed=True)], None, 0.0, None, cfg) == []
    # the target's track owns its legs even before it is confirmed
    assert depth_obstacles(s, [track(7, 1.05, 0.4, confirmed=False)], None, 0.0, 7, cfg) == []


def test_ownership_radius_grows_with_the_tracks_uncertainty_up_to_its_cap():
    cfg = ObstaclesConfig(own_radius_m=0.45, own_sigmas=2.0, own_max_m=1.0)
    s = scan(legs_points(1.0, 0.0, spacing=0.0))  # nearest point 0.7 m from the track at 1.7 m
    assert depth_obstacles(s, [track(1, 1.7, 0.0, std=0.05)], None, 0.0, 1, cfg) != []
    assert depth_obstacles(s, [track(1, 1.7, 0.0, std=0.2)], None, 0.0, 1, cfg) == []  # 0.45 + 0.4
    s2 = scan(legs_points(0.5, 0.0, spacing=0.0))  # 1.2 m from it: beyond the cap however uncertain
    assert depth_obstacles(s2, [track(1, 1.7, 0.0, std=2.0)], None, 0.0, 1, cfg) != []


def test_far_points_noise_and_no_scan():
    cfg = ObstaclesConfig(max_range_m=2.0, min_points=2)
    assert depth_obstacles(scan(legs_points(2.3, 0.0)), [], None, 0.0, None, cfg) == []
    assert depth_obstacles(DepthScan(points=np.array([[1.0, 0.0]]), max_range=2.5), [], None, 0.0, None, cfg) == []
    assert depth_obstacles(None, [], None, 0.0, None, cfg) == []
    assert depth_obstacles(scan(legs_points(1.0, 0.0)), [], None, 0.0, None, ObstaclesConfig(enabled=False)) == []
    wall = np.array([(1.2, y) for y in np.linspace(-0.6, 0.6, 25)])
    (o,) = depth_obstacles(DepthScan(points=wall, max_range=2.5), [], None, 0.0, None, cfg)
    assert o.kind == "surface" and abs(o.width - 1.2) < 1e-9 and abs(o.x - 1.2) < 1e-9 and abs(o.y) < 0.03


def test_obstacle_keys_are_validated_with_the_key_named():
    from rpfd.profile import Profile

    with pytest.raises(Exception, match="own_max_m"):
        ObstaclesConfig(own_radius_m=0.5, own_max_m=0.3)
    with pytest.raises(Exception, match="depth_stop_distance_m"):
        ControllerConfig(depth_stop_distance_m=-1.0)
    from rpfd.config import validate_mapping

    with pytest.raises(ProfileError, match="tracker.obstacles.own_max_m"):
        validate_mapping(Profile, {"tracker": {"obstacles": {"own_max_m": 0.1}}}, "p.yaml")


# ---- the controller's stop ------------------------------------------------------------------------------

def drive(obstacles_world, seconds=8.0, target=(4.0, 0.0), base="diff", **cfg):
    """A robot following a target standing far ahead (world = odom, perfect odometry), with standing obstacles
    (world points) handed as the frame's obstacles at 15 fps. Returns (path, modes)."""
    ctl = FollowController(ControllerConfig(**cfg), base)
    pose, path, modes = Pose2D(), [], []
    obs: list = []
    for k in range(int(seconds / DT)):
        t = k * DT
        xb, yb = pose.to_base(*target)
        tgt = TargetEstimate(t=t, track_id=1, x=xb, y=yb, vx=0.0, vy=0.0, state="tracking")
        if k % 2 == 0:
            obs = [Obstacle(t=t, x=p[0], y=p[1]) for p in (pose.to_base(*w) for w in obstacles_world)
                   if math.hypot(*p) <= 2.0 and p[0] > 0]
        cmd = ctl.update(tgt, t, Odometry(t, Pose2D(pose.x, pose.y, pose.yaw), Twist()), (), obs)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        pose = Pose2D(pose.x + (c * cmd.vx - s * cmd.vy) * DT, pose.y + (s * cmd.vx + c * cmd.vy) * DT,
                      pose.yaw + cmd.wz * DT)
        path.append((pose.x, pose.y, cmd.vx))
        modes.append((ctl.info.mode, ctl.info.obstacle_m))
    return path, modes


@pytest.mark.parametrize("base", ["diff", "holonomic"])
def test_stops_depth_stop_distance_before_an_obstacle_in_the_path(base):
    cfg = ControllerConfig()
    path, modes = drive([(1.5, 0.1)], base=base)
    assert abs(path[-1][2]) < 0.01  # stopped
    gap = 1.5 - max(p[0] for p in path)
    assert cfg.depth_stop_distance_m - 0.05 <= gap <= cfg.depth_stop_distance_m + 0.15, gap
    assert any(m == "depth_stop" and d is not None for m, d in modes)
    # without the depth stop it drives on to the follow distance, through the obstacle
    path_off, _ = drive([(1.5, 0.1)], base=base, depth_stop=False)
    assert path_off[-1][0] > 1.9


def test_an_obstacle_beside_the_path_does_not_slow_the_robot():
    path, modes = drive([(1.0, 0.9), (1.8, -0.7)])
    free, _ = drive([])
    assert abs(path[-1][0] - free[-1][0]) < 1e-9
    assert all(m != "depth_stop" for m, _ in modes)


def test_a_doorway_wider_than_the_corridor_does_not_stop_the_robot():
    """A 0.9 m doorway (its frame's posts 0.45 m either side of the line of travel) is driven through with the
    default half-width (0.4 m); with 0.5 m its posts are in the path and the robot stops 0.6 m before them."""
    posts = [(1.5, -0.45), (1.5, 0.45)]
    path, modes = drive(posts)
    free, _ = drive([])
    assert abs(path[-1][0] - free[-1][0]) < 1e-9 and all(m != "depth_stop" for m, _ in modes)
    wide, modes = drive(posts, depth_stop_corridor_m=0.5)
    assert max(p[0] for p in wide) < 1.5 - 0.55 and any(m == "depth_stop" for m, _ in modes)


def test_moving_toward_an_obstacle_already_inside_brakes_at_once():
    """Something appears 0.5 m ahead of a robot moving at ~1 m/s (inside depth_stop_distance_m): the jerk
    limit is lifted, the robot decelerates at the full rate."""
    ctl = FollowController(ControllerConfig(), "diff")
    pose = Pose2D()
    v_prev, t, decel = 0.0, 0.0, []
    for k in range(200):
        t = k * DT
        xb, _ = pose.to_base(3.0 + 1.0 * t, 0.0)  # a target walking away: the robot speeds up to ~1 m/s
        tgt = TargetEstimate(t=t, track_id=1, x=xb, y=0.0, vx=1.0, vy=0.0, state="tracking")
        obs = [] if k < 120 else [Obstacle(t=t, x=0.5, y=0.0)]  # moves with the robot: always 0.5 m ahead
        cmd = ctl.update(tgt, t, Odometry(t, pose, Twist()), (), obs)
        if k == 119:
            assert cmd.vx > 0.8
        if k >= 120:
            decel.append((v_prev - cmd.vx) / DT)
        v_prev = cmd.vx
        pose = Pose2D(pose.x + cmd.vx * DT, 0.0, 0.0)
        if k >= 120 and cmd.vx <= 1e-6:
            break
    # full deceleration from the first tick (jerk-limited it would take 0.25 s to build up)
    assert decel[0] >= ControllerConfig().max_linear_accel_mps2 * 0.95
    assert v_prev <= 1e-6 and k < 120 + 40  # stopped from ~1 m/s within 1.3 s


def test_obstacles_are_held_in_odom_between_frames():
    """The same obstacle list repeated while the robot moves: the robot stops before the point where it was
    seen, not a fixed distance ahead of wherever the robot has got to."""
    ctl = FollowController(ControllerConfig(), "diff")
    pose = Pose2D()
    obs = [Obstacle(t=0.0, x=1.5, y=0.0)]
    x_max = 0.0
    for k in range(300):
        t = k * DT
        tgt = TargetEstimate(t=t, track_id=1, x=4.0 - pose.x, y=0.0, vx=0.0, vy=0.0, state="tracking")
        cmd = ctl.update(tgt, t, Odometry(t, pose, Twist()), (), obs)
        pose = Pose2D(pose.x + cmd.vx * DT, 0.0, 0.0)
        x_max = max(x_max, pose.x)
    assert 1.5 - ControllerConfig().depth_stop_distance_m - 0.15 <= x_max <= 1.5 - 0.55


# ---- the scan while moving -------------------------------------------------------------------------------

def test_close_gate_scans_while_the_robot_moves_when_asked():
    far = TargetEstimate(t=0.0, track_id=1, x=3.5, y=0.0)
    for while_moving in (False, True):
        g = CloseGate(LegsConfig(enabled=True, active_range_m=2.0, scan_while_moving=while_moving))
        g.update(far, Pose2D(0.0, 0.0, 0.0), 0.0)
        assert not g.active(0.1)  # target far, robot not known to move
        g.update(far, Pose2D(0.05, 0.0, 0.0), 0.1)  # 0.5 m/s
        assert g.moving and g.active(0.2) == while_moving
        g.update(far, Pose2D(0.0505, 0.0, 0.0), 0.2)  # 0.005 m/s: standing
        assert not g.moving and not g.active(0.3)


def test_the_gate_keeps_scanning_while_the_last_scan_showed_an_obstacle():
    g = CloseGate(LegsConfig(enabled=True, active_range_m=2.0, scan_while_moving=True))
    far = TargetEstimate(t=0.0, track_id=1, x=3.5, y=0.0)
    g.update(far, Pose2D(0.0, 0.0, 0.0), 0.0)
    g.update(far, Pose2D(0.05, 0.0, 0.0), 0.1)
    g.obstacles_seen(True)
    g.update(far, Pose2D(0.05, 0.0, 0.0), 0.2)  # stopped for it
    assert not g.moving and g.active(0.3)
    g.obstacles_seen(False)  # a scan shows the way clear: standing, no more scans
    assert not g.active(0.3)
    g.obstacles_seen(True)
    assert not CloseGate(LegsConfig(enabled=True, scan_while_moving=False)).active(0.3)  # not without the option


def run_gated(post, target=(4.0, 0.0), seconds=25.0):
    """The controller and the scan's gate as the daemon couples them: a frame (15 fps) gets the scan if the gate
    is active, the scan shows the standing obstacle ``post`` (world) when it is within 2 m ahead, the gate is then
    updated with the frame's target (far: beyond active_range_m) and odometry, and told what the scan showed.
    Returns the robot's x over time."""
    ctl = FollowController(ControllerConfig(), "diff")
    gate = CloseGate(LegsConfig(enabled=True, scan_while_moving=True))
    pose, obs, xs = Pose2D(), [], []
    for k in range(int(seconds / DT)):
        t = k * DT
        xb, yb = pose.to_base(*target)
        tgt = TargetEstimate(t=t, track_id=1, x=xb, y=yb, vx=0.0, vy=0.0, state="tracking")
        if k % 2 == 0:
            scanned = gate.active(t)
            p = pose.to_base(*post)
            obs = [Obstacle(t=t, x=p[0], y=p[1])] if scanned and 0 < p[0] and math.hypot(*p) <= 2.0 else []
            gate.update(tgt, Pose2D(pose.x, pose.y, pose.yaw), t)
            if scanned:
                gate.obstacles_seen(bool(obs))
        cmd = ctl.update(tgt, t, Odometry(t, Pose2D(pose.x, pose.y, pose.yaw), Twist()), (), obs)
        pose = Pose2D(pose.x + cmd.vx * DT, 0.0, 0.0)
        xs.append(pose.x)
    return xs


def test_a_robot_stopped_for_an_obstacle_does_not_creep_into_it():
    """The target stands 4 m ahead, something the detector does not see stands at 1.8 m: the robot stops
    depth_stop_distance_m short and stays there. (Before: standing, the scan stopped, the obstacle vanished, the
    robot drove on, scanned, braked: it crept from 0.58 m to 0.12 m of it in 25 s.)"""
    xs = run_gated((1.8, 0.0))
    d_s = ControllerConfig().depth_stop_distance_m
    stop = next(i for i in range(1, len(xs)) if abs(xs[i] - xs[i - 1]) < 1e-6)
    assert 1.8 - d_s - 0.15 <= xs[stop] <= 1.8 - d_s + 0.05
    assert max(xs) - xs[stop] < 0.02, (xs[stop], max(xs))


def test_frame_step_tells_the_gate_what_the_scan_showed():
    from daemon_helpers import scan_frame_step

    class Scanner:
        cfg = LegsConfig(enabled=True, scan_while_moving=True)
        pts = legs_points(1.2, 0.0)

        def scan(self, depth, scale):
            return DepthScan(points=self.pts, max_range=2.5)

    from test_legs import DINGO

    # the target beyond perception.legs.active_range_m: only moving or an obstacle seen opens the gate
    far = Scanner.cfg.active_range_m + 0.5
    step = scan_frame_step(DINGO, lambda t: TargetEstimate(t=t, track_id=1, x=far, y=0.0), Scanner(),
                           ObstaclesConfig())
    depth = np.zeros((480, 640), np.uint16)
    seen = []
    for k, x in enumerate([0.0, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1]):  # moves, stands from the 4th frame (k = 3)
        fo = step.perceive(None, 0.1 * k, depth, 0.001)
        fo.odom = Pose2D(x, 0.0, 0.0)
        seen.append(fo.scan is not None)
        target, tracks = step.track_only(fo)
        step.obstacles(fo, target, tracks)
        if k == 4:
            Scanner.pts = np.zeros((0, 2))  # the obstacle has gone: this frame's scan shows the way clear
    # scanned from the frame after it moved; standing, frame 4 (and 5) only because the scans showed the obstacle
    assert seen == [False, False, True, True, True, True, False]


def _frame_step_on_a_post(post, hold_s):
    """A FrameStep whose scanner sees the standing ``post`` (world x, y) from the robot's pose, with the
    controller coupled as the daemon couples them (tick per frame); returns a function running frames."""
    from daemon_helpers import scan_frame_step

    from test_legs import DINGO

    state = {"pose": Pose2D()}

    class Scanner:
        cfg = LegsConfig(enabled=True, scan_while_moving=True)

        def scan(self, depth, scale):
            p = state["pose"].to_base(*post)
            return DepthScan(points=legs_points(*p, spacing=0.0, n=4), max_range=2.5)

    step = scan_frame_step(DINGO, lambda t: TargetEstimate(t=t, track_id=1, x=4.0 - state["pose"].x, y=0.0,
                                                            state="tracking"),
                           Scanner(), ObstaclesConfig(hold_s=hold_s))
    ctl = FollowController(ControllerConfig(), "diff")
    depth = np.zeros((480, 640), np.uint16)
    clock = {"k": 0}

    def frames(n, with_depth=True):
        xs, held = [], []
        for _ in range(n):
            t = clock["k"] * DT
            clock["k"] += 1
            pose = state["pose"]
            fo = step.perceive(None, t, depth if with_depth else None, 0.001)
            fo.odom = Pose2D(pose.x, pose.y, pose.yaw)
            target, tracks = step.track_only(fo)
            obs = step.obstacles(fo, target, tracks)
            held.append((fo.depth_missing, len(obs)))
            cmd = ctl.update(target, t, Odometry(t, fo.odom, Twist()), (), obs)
            state["pose"] = Pose2D(pose.x + cmd.vx * DT, 0.0, 0.0)
            xs.append(state["pose"].x)
        return xs, held

    return frames, step


@pytest.mark.parametrize("hold_s", [0.5, 0.0])
def test_a_frame_without_its_depth_image_keeps_the_last_scans_obstacles(hold_s):
    """Colour and depth reach the host separately: a colour frame can come while its depth has not. Such a
    frame, while the scan is wanted, must not tell the controller the path is clear. With hold_s the last
    scan's obstacles stay for that long; with 0 (the behaviour before) the robot drives on toward the post."""
    post = (1.6, 0.0)
    frames, step = _frame_step_on_a_post(post, hold_s)
    xs, _ = frames(30)  # 1 s of frames: moves off toward the target, sees the post, stops before it
    xs, _ = frames(150)
    stop_x = xs[-1]
    d_s = ControllerConfig().depth_stop_distance_m
    assert post[0] - d_s - 0.2 <= stop_x <= post[0] - d_s + 0.05
    xs, held = frames(9, with_depth=False)  # 0.3 s of colour frames without depth
    assert all(m for m, _ in held) and step.depth_missing == 9
    if hold_s > 0:
        assert all(n == 1 for _, n in held)  # the post is still there for the controller
        assert max(xs) - stop_x < 0.01, (stop_x, max(xs))
    else:
        assert all(n == 0 for _, n in held)
        assert max(xs) - stop_x > 0.02, (stop_x, max(xs))  # it drove toward the post it no longer saw
    if hold_s > 0:
        _, held = frames(12, with_depth=False)  # beyond hold_s (0.7 s in all) the held obstacles go
        assert held[-1] == (True, 0)
        assert [n for _, n in held].index(0) == 15 - 9  # held 15 frames (0.5 s at 30 fps), gone on the 16th


# ---- obstacle motion -------------------------------------------------------------------------------------

def test_legs_obstacles_get_their_velocity_in_odom_surfaces_none():
    from rpfd.tracking.obstacles import ObstacleMotion

    m = ObstacleMotion(ObstaclesConfig())
    vel = []
    for k in range(4):
        t = k / 15
        pose = Pose2D(0.8 * t, 0.0, 0.0)  # the robot drives on at 0.8 m/s: not the obstacle's motion
        y = 0.9 - 1.4 * t  # a passer-by crossing toward the path at 1.4 m/s
        legs = Obstacle(t=t, x=1.5 - pose.x, y=y, cx=1.6 - pose.x, cy=y, kind="legs")
        wall = Obstacle(t=t, x=1.9 - pose.x, y=0.0, cx=1.9 - pose.x, cy=0.3 * k, kind="surface")
        out = m.update([legs, wall], pose, t)
        vel.append((out[0].vx, out[0].vy))
        assert out[1].vx == 0.0 and out[1].vy == 0.0
    assert vel[0] == (0.0, 0.0)  # first seen: no velocity yet
    assert abs(vel[-1][1] + 1.4) < 0.2 and abs(vel[-1][0]) < 1e-6
    m.reset()
    (o,) = m.update([Obstacle(t=1.0, x=1.0, y=0.0, cx=1.0, cy=0.0, kind="legs")], None, 1.0)
    assert (o.vx, o.vy) == (0.0, 0.0)


def test_a_passer_by_walking_into_the_path_is_stopped_for_before_they_arrive():
    """A passer-by's legs 1.4 m ahead and 0.9 m to the side walk across the path at 1.4 m/s while the robot
    follows at speed: with their velocity the robot brakes while they are still beside the path."""
    cfg = ControllerConfig()

    def run(with_velocity):
        ctl = FollowController(cfg, "diff")
        pose, t_brake = Pose2D(), None
        for k in range(120):
            t = k * DT
            xb, _ = pose.to_base(3.0 + 1.0 * t, 0.0)
            tgt = TargetEstimate(t=t, track_id=1, x=xb, y=0.0, vx=1.0, vy=0.0, state="tracking")
            obs = []
            if k >= 90:  # seen from t = 3 s: world (x_r + 1.4, 0.9) at t = 3 s, walking -y at 1.4 m/s
                ty = 0.9 - 1.4 * (t - 3.0)
                xo = x_at_3 + 1.4
                xb_o, yb_o = pose.to_base(xo, ty)
                obs = [Obstacle(t=t, x=xb_o, y=yb_o, kind="legs", vx=0.0, vy=-1.4 if with_velocity else 0.0)]
            else:
                x_at_3 = pose.x
            cmd = ctl.update(tgt, t, Odometry(t, pose, Twist()), (), obs)
            if t_brake is None and ctl.info.mode == "depth_stop":
                t_brake = t
            pose = Pose2D(pose.x + cmd.vx * DT, 0.0, 0.0)
        return t_brake

    t_with, t_without = run(True), run(False)
    assert t_with is not None and t_with <= 3.0 + 2 * DT
    assert t_without is None or t_without > t_with + 0.1


# ---- closed loop on real pixels ---------------------------------------------------------------------------

@pytest.mark.realdata
@pytest.mark.slow
def test_closed_loop_stops_for_a_passer_by_the_camera_sees_only_as_legs(tmp_path):
    """`rpfd run --profile configs/sim-pixels.yaml --seed 1`, the first 23 s: at ~21 s a passer-by walks in
    from beside the robot across its path; the detector sees them only merged with the target, the depth scan
    sees their legs. The depth stop brakes for them (before it: 0.28 m while driving toward them, the
    robot at 0.72 m/s); the target's own legs never stop the follow (it keeps >= 1.9 m to the target)."""
    import json
    from pathlib import Path

    from rpfd.daemon import clock
    from rpfd.daemon.pipeline import Daemon
    from rpfd.mcaplog import LogReader
    from rpfd.profile import load_profile

    from rpfd.errors import RpfdError
    from rpfd.perception.data import data_path
    from rpfd.perception.models import model_path

    try:
        for n in ("person.jpg", "bus.jpg", "vtest.avi", "building.jpg"):
            data_path(n)
        model_path("movenet-multipose")
    except RpfdError as e:
        pytest.fail(f"{e} (run scripts/setup.sh)")
    path = Path(__file__).resolve().parents[1] / "configs" / "sim-pixels.yaml"
    prof = load_profile(path)
    prof.sim.duration_s = 23.0
    prof.sim.seed = 1
    prof.logging.directory = str(tmp_path)
    prof.logging.image_every = 10

    async def main():
        d = Daemon(prof, profile_text=path.read_text(), install_signals=False, virtual_clock=True)
        return await d.run(), d

    res, _ = clock.run(main(), virtual=True)
    assert res.exit_code == 0, res.reason
    s = res.summary["sim"]
    assert s["identity_switches"] == 0 and s["wrong_person_s"] == 0.0
    assert s["min_distance_others_driving_m"] >= 0.4, s
    assert s["min_distance_target_m"] >= prof.controller.min_distance_m, s
    reader = LogReader(res.log_files[0])
    cmds = [json.loads(m.data) for m in reader.messages({"/control/cmd_vel"})]
    stops = [c["t"] for c in cmds if c.get("mode") == "depth_stop"]
    assert stops and 20.5 <= min(stops) <= 21.5 and all(c["obstacle_m"] is not None for c in cmds
                                                         if c.get("mode") == "depth_stop")
    assert not [t for t in stops if t < 20.5]  # nothing else (the target's legs, the room) stopped it
    obs = [json.loads(m.data) for m in reader.messages({"/tracking/obstacles"})]
    assert obs and any(o["obstacles"] and o["obstacles"][0]["kind"] == "legs" for o in obs)


def test_rpfd_run_summary_counts_the_frames_without_depth():
    from rpfd.daemon.cli import format_summary

    base = {"reason": "source ended", "clock_s": 1.0, "wall_s": 1.0, "exit_code": 0, "frames": 30,
            "frames_dropped": 0, "control_ticks": 50, "stop_ticks": 0}
    assert "depth image" not in format_summary(base)
    line = "frames without their depth image while the scan was wanted: 9"
    assert line in format_summary({**base, "depth_missing": 9})


def test_the_control_tick_stops_the_wheels_when_the_depth_images_stop():
    """ControlStep as the daemon runs it: estimates of frames that brought depth (Estimate.depth, set while
    the close-range path is on) arm the stale-depth stop; colour-only frames after them stop the wheels once
    safety.depth_timeout_s has passed, though perception stays fresh."""
    from drivers.config import DriverConfig
    from drivers.mock import MockDriver
    from rpfd.control.config import SafetyConfig
    from rpfd.control.safety import SafetyMonitor, StopKind
    from rpfd.daemon.stages import ControlStep, Estimate, Stages

    from test_legs import DINGO

    class Rec:
        def command(self, *a, **k):
            pass

    drv = MockDriver(DriverConfig(name="mock", model="dingo-d", mock={"realtime": False, "wheel_tau_s": 0.0}))
    drv.connect()
    st = Stages(camera=DINGO, tracker=None, identifier=None, controller=FollowController(ControllerConfig(), "diff"),
                safety=SafetyMonitor(SafetyConfig(depth_timeout_s=1.0)), driver=drv)
    step = ControlStep(st, Rec())
    out = []
    for k in range(150):  # 3 s at 50 Hz; a frame every 2nd tick (25 fps), with depth for the first 1 s
        t = k * 0.02
        if k % 2 == 0:
            est = Estimate(TargetEstimate(t=t, track_id=1, x=3.0, y=0.0, state="tracking"), t, t, depth=t < 1.0)
        r = step.tick(t, est, Odometry(t, Pose2D(), Twist()))
        out.append((t, r.stop, r.reason))
        drv.advance(0.02)
    moving_until = max(t for t, stop, _ in out if not stop)
    assert 1.5 < moving_until < 2.05, moving_until  # drives while depth comes, stops 1 s after the last
    assert all(stop and StopKind.STALE_DEPTH.value in reason for t, stop, reason in out if t > 2.05)


@pytest.mark.parametrize("promised", [True, False])
def test_the_control_tick_stops_the_wheels_when_a_promised_depth_stream_never_starts(promised):
    """The frame step (close-range path on) and the control tick coupled as the daemon couples them, on colour
    frames whose depth image does not come. A source that promises depth (ControlStep.depth_expected: the
    daemon's FrameSource.provides_depth with perception.legs on) stops the wheels safety.depth_timeout_s after
    the first colour frame, saying no depth image came, and drives again with the first depth image; a source
    without depth (the simulator, a replay) drives on."""
    from daemon_helpers import scan_frame_step
    from drivers.config import DriverConfig
    from drivers.mock import MockDriver
    from rpfd.control.config import SafetyConfig
    from rpfd.control.safety import SafetyMonitor, StopKind
    from rpfd.daemon.stages import ControlStep, Estimate

    from test_legs import DINGO

    class Scanner:
        cfg = LegsConfig(enabled=True, scan_while_moving=True)

        def scan(self, depth, scale):
            return DepthScan(points=np.zeros((0, 2)), max_range=2.5)  # the way is clear

    class Rec:
        def command(self, *a, **k):
            pass

    step = scan_frame_step(DINGO, lambda t: TargetEstimate(t=t, track_id=1, x=3.0, y=0.0, state="tracking"),
                           Scanner(), ObstaclesConfig())
    drv = MockDriver(DriverConfig(name="mock", model="dingo-d", mock={"realtime": False, "wheel_tau_s": 0.0}))
    drv.connect()
    st = step.s  # one Stages for the frame step and the control tick, as in the daemon
    st.controller, st.safety, st.driver = FollowController(ControllerConfig(), "diff"), \
        SafetyMonitor(SafetyConfig(depth_timeout_s=1.0)), drv
    ctl = ControlStep(st, Rec(), depth_expected=promised)
    depth_from = 2.0 if promised else math.inf  # a depth stream that starts late, or a source without one
    image, depth = np.zeros((480, 640, 3), np.uint8), np.zeros((480, 640), np.uint16)
    est, out = None, []
    for k in range(150):  # 3 s at 50 Hz; a colour frame every 2nd tick (25 fps) from t = 0.2 s
        t = k * 0.02
        if k >= 10 and k % 2 == 0:
            d = depth if t >= depth_from - 1e-9 else None
            fo = step.perceive(image, t, d, 0.001)
            fo.odom = drv.odometry().pose
            target, tracks = step.track_only(fo)
            est = Estimate(target, t, t, obstacles=step.obstacles(fo, target, tracks),
                           depth=d is not None and step.close_gate is not None)
        r = ctl.tick(t, est, drv.odometry())
        drv.advance(0.02)
        out.append((t, r.stop, r.reason, bool(np.any(np.abs(drv.wheel_speeds()) > 1e-9))))
    started = [o for o in out if o[0] >= 0.25]
    if not promised:
        assert all(not stop for _, stop, _, _ in started) and started[-1][3]
        assert StopKind.STALE_DEPTH.value not in st.safety.counters
        return
    moving_until = max(t for t, stop, _, _ in out if not stop and t < depth_from)
    assert 1.15 < moving_until <= 1.2 + 1e-9, moving_until  # 1 s after the first colour frame (0.2 s)
    assert any(wheels for t, _, _, wheels in out if t <= moving_until)  # it drove until then
    blind = [o for o in out if moving_until < o[0] < depth_from - 1e-9]
    assert blind and all(stop and "stale depth: no depth image since start" in reason and not wheels
                         for _, stop, reason, wheels in blind)  # the wheels stopped, the reason says why
    after = [o for o in out if o[0] >= depth_from - 1e-9]
    assert all(not stop for _, stop, _, _ in after) and after[-1][3]  # depth came: it drives again
