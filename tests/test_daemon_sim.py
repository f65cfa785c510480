"""End-to-end: the daemon in the closed-loop simulated world."""

import math

import pytest

from rpfd.mcaplog import LogReader
from daemon_helpers import run_sim, sim_driver, sim_profile


def test_sim_reaches_target_and_holds_distance(tmp_path):
    prof = sim_profile(tmp_path, duration=20.0)
    drv = sim_driver(prof)
    res, d = run_sim(prof, driver=drv)
    assert res.exit_code == 0, res.reason
    s = res.summary["sim"]
    assert s["mean_distance_error_m"] < 0.3
    assert s["identity_switches"] == 0
    assert s["min_distance_m"] > prof.controller.min_distance_m * 0.9
    # it really drove: the target walked 4 m away along x, the robot followed
    assert drv.true_pose.x > 2.0
    assert res.summary["frames"] >= 0.9 * 20 * prof.sim.camera_fps
    assert res.summary["control_ticks"] >= 0.95 * 20 * prof.daemon.control_hz
    # everything is in the log, which closed cleanly
    info = LogReader(res.log_files[0]).check()
    assert info.complete
    for topic in ("/camera/calibration", "/perception/observations", "/perception/annotations", "/tracking/estimate",
                  "/tracking/scene", "/target/pose", "/control/cmd_vel", "/odom", "/tf", "/driver/status",
                  "/diagnostics", "/sim/truth"):
        assert info.per_topic.get(topic, 0) > 0, topic
    assert "sim" in info.profile_yaml


def test_sim_is_deterministic(tmp_path):
    a, _ = run_sim(sim_profile(tmp_path / "a", duration=6.0))
    b, _ = run_sim(sim_profile(tmp_path / "b", duration=6.0))
    ra, rb = LogReader(a.log_files[0]), LogReader(b.log_files[0])
    ca = [(m.log_time_ns, m.data) for m in ra.messages({"/control/cmd_vel", "/tracking/estimate"})]
    cb = [(m.log_time_ns, m.data) for m in rb.messages({"/control/cmd_vel", "/tracking/estimate"})]
    assert len(ca) > 300 and ca == cb


@pytest.mark.slow
def test_default_scenario_done_criteria(tmp_path):
    """The issue's bar: the default 60 s scenario, mean distance error < 0.3 m, no identity switch."""
    prof = sim_profile(tmp_path, duration=60.0)
    res, _ = run_sim(prof)
    s = res.summary["sim"]
    assert res.exit_code == 0
    assert s["mean_distance_error_m"] < 0.3
    assert s["identity_switches"] == 0
    assert s["target_lost_s"] < 3.0
    assert math.isfinite(s["worst_distance_error_m"])
