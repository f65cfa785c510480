"""Closed loop: the controller following a simulated walking person (mock driver kinematics)."""

import numpy as np
import pytest

from rpfd.control.config import ControllerConfig
from rpfd.control.walker_sim import SCENARIOS, simulate

CFG = ControllerConfig(back_off=True, max_reverse_mps=0.8)


@pytest.mark.parametrize("model", ["dingo-d", "dingo-o"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_follows_without_coming_too_close(scenario, model):
    r = simulate(scenario, CFG, model=model, seed=1)
    m = r.metrics()
    assert m["min_distance_m"] >= CFG.min_distance_m  # never closer than the configured minimum
    assert m["rms_distance_error_m"] < 0.35
    assert m["overshoot_m"] < 0.45
    assert m["max_speed_mps"] <= CFG.max_linear_mps + 1e-9
    assert m["max_accel_mps2"] <= CFG.max_linear_accel_mps2 + 1e-6
    assert m["max_jerk_mps3"] <= CFG.max_linear_jerk_mps3 + 1e-6
    assert m["seen_fraction"] > 0.95
    # no oscillation: after the person's last stop, forward speed changes direction at most once
    # (an overshoot backed off) and the robot ends at rest
    last_stop = np.nonzero(np.linalg.norm(np.diff(r.person, axis=0), axis=1) > 1e-6)[0][-1] + 1
    v = r.sent[last_stop:, 0]
    signs = np.sign(v[np.abs(v) > 0.03])
    assert np.count_nonzero(np.diff(signs)) <= 1
    assert np.abs(r.sent[-1]).max() < 0.05


def test_without_back_off_robot_never_approaches_inside_min_distance():
    cfg = ControllerConfig()  # back_off false: the person walks up to 0.7 m; the robot must just stay
    r = simulate("walk_back", cfg, seed=2)
    inside = r.distance < cfg.min_distance_m
    assert inside.any()  # the person did come closer than the minimum...
    # ...but the robot never drove forward while that close, and never reversed (no rear sensing)
    assert np.all(r.sent[inside, 0] <= 1e-9)
    assert np.all(r.sent[:, 0] >= -1e-12)


def test_simulation_is_deterministic():
    a = simulate("turning", CFG, seed=5).metrics()
    b = simulate("turning", CFG, seed=5).metrics()
    assert a == b
