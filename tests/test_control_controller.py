"""FollowController: distance and bearing keeping, limits, minimum distance, range, lost target, search."""

import math

import numpy as np
import pytest

from rpfd.control.config import ControllerConfig
from rpfd.control.controller import FollowController
from rpfd.errors import ProfileError
from rpfd.profile import parse_profile
from rpfd.types import Odometry, Pose2D, TargetEstimate, Twist

DT = 0.02


def target(t, x, y, vx=0.0, vy=0.0):
    return TargetEstimate(t=t, track_id=1, x=x, y=y, vx=vx, vy=vy, state="tracking", confidence=0.9)


def run_static(ctl, x, y, seconds, t0=0.0):
    """A static person at (x, y) in base_link; the robot does not move (open loop)."""
    out = []
    for k in range(int(seconds / DT)):
        t = t0 + k * DT
        out.append(ctl.update(target(t, x, y), t))
    return out


def test_drives_toward_far_person_and_turns_to_bearing():
    ctl = FollowController(ControllerConfig(), "diff")
    cmds = run_static(ctl, 3.0, 0.3, 3.0)
    assert cmds[-1].vx > 0.5 and cmds[-1].wz > 0.0 and cmds[-1].vy == 0.0
    assert ctl.info.mode == "following"


def test_holds_still_at_follow_distance():
    ctl = FollowController(ControllerConfig(), "diff")
    cmds = run_static(ctl, 2.0, 0.0, 2.0)
    assert max(abs(c.vx) for c in cmds) < 1e-9 and max(abs(c.wz) for c in cmds) < 1e-9


def test_bearing_gate_turns_in_place_first():
    ctl = FollowController(ControllerConfig(), "diff")
    cmds = run_static(ctl, 0.1, 3.0, 1.0)  # far, but almost 90 deg to the left
    assert max(abs(c.vx) for c in cmds) < 1e-9
    assert cmds[-1].wz > 1.0


def test_limits_and_jerk_respected():
    cfg = ControllerConfig()
    ctl = FollowController(cfg, "diff")
    cmds = run_static(ctl, 4.4, -1.5, 4.0)
    v = np.array([c.vx for c in cmds])
    w = np.array([c.wz for c in cmds])
    assert np.all(np.abs(v) <= cfg.max_linear_mps + 1e-12) and np.all(np.abs(w) <= cfg.max_angular_rads + 1e-12)
    a = np.diff(v) / DT
    aw = np.diff(w) / DT
    assert np.all(np.abs(a) <= cfg.max_linear_accel_mps2 + 1e-9)
    assert np.all(np.abs(aw) <= cfg.max_angular_accel_rads2 + 1e-9)
    assert np.all(np.abs(np.diff(a) / DT) <= cfg.max_linear_jerk_mps3 + 1e-6)
    assert np.all(np.abs(np.diff(aw) / DT) <= cfg.max_angular_jerk_rads3 + 1e-6)


def test_too_close_stops_or_backs_off():
    ctl = FollowController(ControllerConfig(), "diff")
    cmds = run_static(ctl, 0.8, 0.0, 1.0)
    assert all(c.vx == 0.0 for c in cmds) and ctl.info.mode == "too_close"
    ctl = FollowController(ControllerConfig(back_off=True, max_reverse_mps=0.4), "diff")
    cmds = run_static(ctl, 0.8, 0.0, 2.0)
    assert cmds[-1].vx == pytest.approx(-0.4)  # backs off toward the follow distance, at the reverse limit
    assert min(c.vx for c in cmds) >= -0.4


def test_between_min_and_follow_no_reverse_without_back_off():
    ctl = FollowController(ControllerConfig(), "diff")
    cmds = run_static(ctl, 1.5, 0.0, 1.0)
    assert all(c.vx == 0.0 for c in cmds)


def test_braking_limit_near_min_distance():
    ctl = FollowController(ControllerConfig(), "diff")
    # the person walks away fast but is only just beyond the minimum: the approach speed stays brakeable
    for k in range(100):
        ctl.update(target(k * DT, 1.1, 0.0, vx=1.3), k * DT)
    assert ctl.info.desired.vx <= ctl._approach_limit(1.1) + 1e-9
    assert ctl._approach_limit(1.0) == 0.0


def test_beyond_max_range_stops_with_hysteresis():
    cfg = ControllerConfig()
    ctl = FollowController(cfg, "diff")
    run_static(ctl, 3.5, 0.0, 3.0)
    assert ctl._lin.v[0] > 0.5
    cmds = run_static(ctl, 4.6, 0.0, 3.0, t0=3.0)
    assert ctl.info.mode == "out_of_range" and cmds[-1].vx == 0.0
    # the stop is a ramp at lost_decel, not a jump
    assert np.all(np.diff([c.vx for c in cmds]) >= -cfg.lost_decel_mps2 * DT - 1e-9)
    run_static(ctl, 4.4, 0.0, 0.5, t0=6.0)
    assert ctl.info.mode == "out_of_range"  # inside max range, not yet below the hysteresis
    run_static(ctl, 4.1, 0.0, 0.5, t0=6.5)
    assert ctl.info.mode == "following"


def test_lost_ramps_down_then_searches_for_bounded_time():
    cfg = ControllerConfig(search_delay_s=0.5, search_timeout_s=2.0)
    ctl = FollowController(cfg, "diff")
    run_static(ctl, 3.5, -0.5, 3.0)  # moving, person to the right
    v0 = ctl._lin.v[0]
    assert v0 > 0.5
    cmds, modes = [], []
    for k in range(int(6.0 / DT)):
        t = 3.0 + k * DT
        cmds.append(ctl.update(TargetEstimate(t=t, track_id=None, state="lost") if k % 2 else None, t))
        modes.append(ctl.info.mode)
    v = np.array([c.vx for c in cmds])
    assert np.all(np.diff(v) >= -cfg.lost_decel_mps2 * DT - 1e-9)  # ramp, not a jump
    assert v[-1] == 0.0
    i_search = modes.index("searching")
    stop_t = np.argmax(v < 0.01) * DT  # "stopped" = below 1 cm/s
    assert i_search * DT >= stop_t + cfg.search_delay_s - 2 * DT
    w_search = [c.wz for c, m in zip(cmds, modes) if m == "searching"]
    assert min(w_search) < -0.5 and max(w_search) <= 0.0  # turns toward the last (right) bearing
    assert len(w_search) * DT <= cfg.search_timeout_s + DT
    assert modes[-1] == "lost" and cmds[-1].wz == pytest.approx(0.0, abs=1e-6)


def test_no_search_when_disabled():
    ctl = FollowController(ControllerConfig(search=False), "diff")
    run_static(ctl, 3.0, 0.5, 1.0)
    for k in range(200):
        c = ctl.update(None, 1.0 + k * DT)
    assert c == Twist(0.0, 0.0, 0.0) and ctl.info.mode == "lost"


def test_holonomic_strafes_to_keep_bearing():
    ctl = FollowController(ControllerConfig(), "holonomic")
    cmds = run_static(ctl, 2.0, 1.0, 1.0)
    assert cmds[-1].vy > 0.1  # the person is to the left: strafe left as well as turn
    assert cmds[-1].wz > 0.1
    ctl = FollowController(ControllerConfig(), "holonomic")
    cmds = run_static(ctl, 0.8, 0.0, 1.0)
    assert all(c.vx <= 1e-12 for c in cmds)  # too close: no approach


def test_prediction_uses_odometry_and_velocity():
    ctl = FollowController(ControllerConfig(), "diff")
    est = target(0.0, 3.0, 0.0)
    # odometry says the robot has since driven 1 m forward: the person is 2 m ahead now
    ctl.update(est, 0.0, Odometry(0.0, Pose2D(0, 0, 0)))
    ctl.update(est, 0.1, Odometry(0.1, Pose2D(1.0, 0, 0)))
    assert ctl.info.distance == pytest.approx(2.0)
    ctl = FollowController(ControllerConfig(prediction_horizon_s=0.5), "diff")
    ctl.update(target(0.0, 3.0, 0.0, vx=1.0), 0.0)
    ctl.update(target(0.0, 3.0, 0.0, vx=1.0), 0.9)  # extrapolation capped at the horizon
    assert ctl.info.distance == pytest.approx(3.5)


def test_repeated_stale_estimate_becomes_lost():
    ctl = FollowController(ControllerConfig(prediction_horizon_s=0.5), "diff")
    est = target(0.0, 3.0, 0.0)
    for k in range(100):
        ctl.update(est, k * DT)
    assert ctl.info.mode == "lost"


def test_bad_base():
    with pytest.raises(ValueError):
        FollowController(ControllerConfig(), "tank")


@pytest.mark.parametrize("section, key", [
    ({"max_linear_mps": -1.0}, "controller.max_linear_mps"),
    ({"min_distance_m": 2.5}, "controller.min_distance_m: Value error, must be below follow_distance_m"),
    ({"follow_distance_m": 0.5}, "controller.min_distance_m"),
    ({"max_range_m": 2.1}, "controller.range_hysteresis_m"),
    ({"lost_decel_mps2": 5.0}, "controller.lost_decel_mps2"),
    ({"search_angular_rads": 9.0}, "controller.search_angular_rads"),
    ({"max_linear_accel_mps2": 0}, "controller.max_linear_accel_mps2"),
    ({"kp": 1}, "controller.kp: unknown key"),
    ({"approach_decel_mps2": 1.5}, "controller.approach_decel_mps2: Value error, must not exceed max_linear_accel"),
    ({"distance_settle_m": 0.2}, "controller.distance_settle_m: Value error, must not exceed distance_deadband_m"),
])
def test_impossible_limits_name_the_key(section, key):
    with pytest.raises(ProfileError) as ei:
        parse_profile({"controller": section}, "robot.yaml")
    assert f"robot.yaml: {key}" in str(ei.value)


def test_safety_profile_errors():
    with pytest.raises(ProfileError, match="safety.perception_timeout_s"):
        parse_profile({"safety": {"perception_timeout_s": -0.1}}, "robot.yaml")
    with pytest.raises(ProfileError, match="safety.max_angular_rads"):
        parse_profile({"safety": {"max_angular_rads": 0}}, "robot.yaml")


def test_nan_target_is_lost():
    ctl = FollowController(ControllerConfig(), "diff")
    c = ctl.update(target(0.0, math.nan, 0.0), 0.0)
    assert c == Twist() and ctl.info.mode == "lost"


def test_braking_envelope_stops_within_the_gap():
    cfg = ControllerConfig()
    ctl = FollowController(cfg, "diff")
    for gap in (0.05, 0.3, 1.0, 3.0):
        v, a_ff = ctl._brake_limit(gap, 0.0, 0.0)
        tau = ctl._brake_reaction_s(0.0)
        assert v * tau + v * v / (2 * cfg.approach_decel_mps2) == pytest.approx(gap)
        assert -cfg.approach_decel_mps2 <= a_ff < 0.0  # riding it toward a still stop point decelerates
        assert ctl._brake_limit(gap, 0.0, v)[1] == 0.0  # ...not when the stop point recedes as fast
        assert ctl._brake_limit(gap, 0.5, 0.0)[0] < v  # still accelerating: that has to be undone first
    assert ctl._brake_limit(0.0, 0.0, 0.0) == (0.0, 0.0) and ctl._brake_limit(-0.2, 0.0, 0.0)[0] == 0.0


def test_braking_envelope_counts_the_persons_own_stopping_distance():
    """A person walking away is not braked for as if they were standing: they stop farther on."""
    walking = FollowController(ControllerConfig(), "diff")
    standing = FollowController(ControllerConfig(), "diff")
    for k in range(20):
        walking.update(target(k * DT, 2.4, 0.0, vx=1.0), k * DT)
        standing.update(target(k * DT, 2.4, 0.0), k * DT)
    # the walking person's stop point is 1^2 / (2 a_p) = 0.5 m farther: the robot may keep going faster
    assert walking.info.desired.vx > standing.info.desired.vx + 0.3
    assert standing.info.desired.vx <= walking._brake_limit(0.4, 0.0, 0.0)[0] + 1e-9


def test_dead_band_hysteresis_closes_real_errors_fully():
    """An error between the band and twice it: ignored on a noisy frame, closed once it persists."""
    cfg = ControllerConfig()
    ctl = FollowController(cfg, "diff")
    run_static(ctl, 2.15, 0.0, 0.1)
    assert ctl.info.desired.vx == pytest.approx(cfg.k_distance * 0.15 * 0.5)  # soft band: half
    run_static(ctl, 2.15, 0.0, 0.5, t0=0.1)
    assert ctl.info.desired.vx == pytest.approx(cfg.k_distance * 0.15)  # engaged: the whole error
    run_static(ctl, 2.01, 0.0, 0.1, t0=0.6)
    assert ctl.info.desired.vx == 0.0  # within distance_settle_m: done, the wide band again
    run_static(ctl, 2.09, 0.0, 0.1, t0=0.7)
    assert ctl.info.desired.vx == 0.0


def test_settle_reverse_only_when_enabled_and_the_person_stands():
    ctl = FollowController(ControllerConfig(), "diff")
    cmds = run_static(ctl, 1.8, 0.0, 2.0)
    assert all(c.vx == 0.0 for c in cmds)  # default: never reverses without back_off
    ctl = FollowController(ControllerConfig(settle_reverse_mps=0.1), "diff")
    cmds = run_static(ctl, 1.8, 0.0, 2.0)
    assert cmds[-1].vx == pytest.approx(-0.1) and min(c.vx for c in cmds) >= -0.1 - 1e-12
    ctl = FollowController(ControllerConfig(settle_reverse_mps=0.1), "diff")
    for k in range(100):  # the person walks toward the robot: not a settling overshoot, no reversing
        c = ctl.update(target(k * DT, 1.8, 0.0, vx=-0.5), k * DT)
        assert c.vx >= 0.0
    ctl = FollowController(ControllerConfig(settle_reverse_mps=0.1), "holonomic")
    cmds = run_static(ctl, 1.8, 0.0, 2.0)
    assert cmds[-1].vx == pytest.approx(-0.1, abs=1e-6)
