"""Failure paths: the wheels stop on every one of them."""

import asyncio
import math
import os
import signal
import time

import pytest
from fake_disk import FullDisk
from daemon_helpers import RecordingMock, StallingSource, run_sim, sim_driver, sim_profile

from rpfd.daemon import clock
from rpfd.daemon.pipeline import EXIT_DRIVER, Daemon
from rpfd.mcaplog import LogReader, McapLogger


def _camera_run(tmp_path, src, legs: bool = False):
    """3 s of the daemon in real time on frames from ``src`` (as a camera source), a recording mock driver:
    (profile, daemon, driver, the commands that moved the wheels)."""
    prof = sim_profile(tmp_path)
    prof.source.kind = "webcam"  # any real-time camera source; the frames come from src
    if legs:  # the close-range path (the profile's own setting otherwise)
        prof.perception.legs.enabled = True
    prof.daemon.duration_s = 3.0
    prof.logging.enabled = False
    cfg = prof.driver.model_copy(deep=True)
    cfg.mock.realtime = True
    drv = RecordingMock(cfg)
    d = Daemon(prof, driver=drv, source=src, install_signals=False)
    res = clock.run(d.run())
    assert res.exit_code == 0 and res.reason == "duration reached"
    moving = [c for c in drv.calls if c[1] == "command" and (abs(c[2][0]) > 1e-3 or abs(c[2][2]) > 1e-3)]
    assert moving, "the robot should have driven while it saw the person"
    return prof, d, drv, moving


def test_camera_stall_stops_the_wheels(tmp_path):
    src = StallingSource(stall_after=1.2)
    prof, d, drv, _ = _camera_run(tmp_path, src)
    timeout = prof.safety.perception_timeout_s
    # margin: the last frame's tracking may finish a little after the stall began (a loaded CPU)
    late = [c for c in drv.calls if c[0] > src.stalled_at + timeout + 0.5]
    assert late and all(c[1] == "stop" for c in late)  # stale perception: only stops after the stall
    assert d.stages.safety.counters.get("stale perception", 0) > 0


@pytest.mark.parametrize("promised", [True, False])
def test_a_depth_stream_that_never_starts_stops_the_wheels(tmp_path, promised):
    """The close-range path on (perception.legs) and a source that promises depth (FrameSource.provides_depth,
    a RealSense with source.realsense.depth) whose depth never comes: colour frames keep perception fresh, but
    safety.depth_timeout_s after the first frame the daemon stops the wheels (stale depth) and keeps them
    stopped. The same frames from a source without depth drive on: the stop is not armed."""

    class ColourOnly(StallingSource):
        provides_depth = promised  # as configured; never a depth image in its frames

        def read(self):
            if self.k == 0:
                self.first_read = time.monotonic()
            return super().read()

    src = ColourOnly(stall_after=60.0)
    prof, d, drv, moving = _camera_run(tmp_path, src, legs=True)
    assert d.control.depth_expected is promised
    counted = d.stages.safety.counters.get("stale depth", 0)
    if not promised:
        assert counted == 0 and moving[-1][0] > src.first_read + 2.0  # drove on to the end
        return
    timeout = prof.safety.depth_timeout_s
    # margin: the first frames may be dropped or tracked late on a loaded CPU, and arm the stop a little later
    late = [c for c in drv.calls if c[0] > src.first_read + timeout + 0.5]
    assert late and all(c[1] == "stop" for c in late)  # only stops once the timeout has passed
    assert counted > 0 and any("no depth image since start" in r for r in d.stages.safety.last_decision.reasons)

    prof = sim_profile(tmp_path, duration=10.0)
    drv = sim_driver(prof)
    fault = {}

    async def inject(loop, d):
        await asyncio.sleep(5.0)
        fault["t"] = time.monotonic()
        drv.fail("CAN bus off")

    res, d = run_sim(prof, driver=drv, extra=inject)
    assert res.exit_code == EXIT_DRIVER and "driver error" in res.reason
    after = [c for c in drv.calls if c[0] >= fault["t"]]
    assert after and after[-1][1] == "stop"
    assert not [c for c in after if c[1] == "command"]  # nothing but stops once the driver failed
    assert res.summary["clock_s"] < 6.0  # it did not wait for the end of the run
    assert LogReader(res.log_files[0]).check().complete


def test_driver_exception_recovers_when_configured(tmp_path):
    prof = sim_profile(tmp_path, duration=10.0, daemon={"on_driver_error": "recover", "driver_retry_s": 0.5})
    drv = sim_driver(prof)

    async def inject(loop, d):
        await asyncio.sleep(4.0)
        drv.fail("CAN bus off")
        await asyncio.sleep(1.0)
        drv.fail(None)

    res, d = run_sim(prof, driver=drv, extra=inject)
    assert res.exit_code == 0, res.reason
    assert any("driver recovered" in e for _, e in d.health.events)
    assert res.summary["clock_s"] >= 9.9
    late_moving = [c for c in drv.calls[-60:] if c[1] == "command" and abs(c[2][0]) + abs(c[2][2]) > 1e-3]
    assert late_moving  # following again after the recovery


def test_disk_full_logging_degrades_driving_continues(tmp_path):
    prof = sim_profile(tmp_path, duration=12.0)
    # free space falls below the guard: images go first, then everything; the robot keeps following
    free = {"mb": 10_000.0}
    # The guard checks every 2 s of wall time on the robot; the virtual-clock sim may finish sooner.
    logger = McapLogger(prof.logging, free_bytes=lambda p: free["mb"] * 1e6, guard_interval_s=0.05)

    async def shrink(loop, d):
        await asyncio.sleep(2.0)
        free["mb"] = prof.logging.min_free_mb * 0.1

    res, d = run_sim(prof, logger=logger, extra=shrink)
    assert res.exit_code == 0
    assert logger.stats.level == "off" and logger.stats.dropped_disk > 0
    assert res.summary["sim"]["mean_distance_error_m"] < 0.3
    assert LogReader(res.log_files[0]).check().complete  # closed cleanly when the guard tripped


def test_enospc_logging_fails_driving_continues(tmp_path):
    prof = sim_profile(tmp_path, duration=10.0)

    prof.logging.chunk_kib = 32
    logger = McapLogger(prof.logging, open_file=lambda p: FullDisk(p, 150_000), free_bytes=lambda p: 10**12)
    res, _ = run_sim(prof, logger=logger)
    assert res.exit_code == 0
    assert logger.stats.dropped_disk > 0 and "No space" in logger.stats.last_error
    assert res.summary["sim"]["mean_distance_error_m"] < 0.3
    info = LogReader(res.log_files[0], allow_truncated=True).check()
    assert info.messages > 0


def test_sigterm_stops_wheels_within_100ms_then_closes_log(tmp_path):
    prof = sim_profile(tmp_path, duration=30.0, sim={"realtime": True})
    cfg = prof.driver.model_copy(deep=True)
    cfg.mock.realtime = False
    drv = RecordingMock(cfg)
    sent = {}

    async def kill(loop, d):
        await asyncio.sleep(2.0)
        sent["t"] = time.monotonic()
        os.kill(os.getpid(), signal.SIGTERM)

    res, d = run_sim(prof, driver=drv, extra=kill, virtual=False)
    assert res.exit_code == 0 and "SIGTERM" in res.reason
    moving_before = [c for c in drv.calls if c[0] < sent["t"] and c[1] == "command" and abs(c[2][0]) > 1e-3]
    assert moving_before
    first_stop = min(c[0] for c in drv.calls if c[1] == "stop" and c[0] >= sent["t"])
    assert first_stop - sent["t"] < 0.1
    assert not [c for c in drv.calls if c[1] == "command" and c[0] > first_stop]  # nothing moves after
    assert LogReader(res.log_files[0]).check().complete
    assert math.isfinite(res.summary["signal_to_stop_ms"])
