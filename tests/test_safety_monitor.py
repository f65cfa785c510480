"""SafetyMonitor: every stop condition zeroes the wheels; commands never exceed the limits."""

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.config import DriverConfig
from drivers.dingo import DingoDriver
from drivers.dingo.emulator import PumaEmulator
from drivers.mock import MockDriver
from rpfd.control.config import SafetyConfig
from rpfd.control.safety import SafetyMonitor, StopKind, StopReason, stop_and_close
from rpfd.types import Twist

DT = 0.02


def test_stop_reason_is_kind_and_detail_and_reads_as_its_text():
    import copy
    import json

    r = StopReason(StopKind.DRIVER_ERROR, "no status")
    assert r == "driver error: no status" and r.kind is StopKind.DRIVER_ERROR and r.detail == "no status"
    assert copy.deepcopy(r).kind is StopKind.DRIVER_ERROR and json.dumps([r]) == '["driver error: no status"]'
    assert StopReason(StopKind.SHUTDOWN) == "shutdown"
    assert StopReason(StopKind.SOFTWARE_ESTOP, "operator command") == "software e-stop (operator command)"
    assert StopReason(StopKind.NON_FINITE_COMMAND, "Twist(vx=nan)") == "non-finite command Twist(vx=nan)"


def mock(model="dingo-d"):
    d = MockDriver(DriverConfig(name="mock", model=model, mock={"realtime": False, "wheel_tau_s": 0.0}))
    d.connect()
    return d


def drive(mon, drv, t0, seconds, cmd=Twist(0.5, 0, 0.5), fresh_perception=True):
    """Daemon-like loop: perception and controller fresh each tick; returns the last decision."""
    d = None
    for k in range(int(round(seconds / DT))):
        t = t0 + k * DT
        if fresh_perception:
            mon.perception_update(t)
        d = mon.tick(drv, t, cmd, t)
        drv.advance(DT)
    return d


def moving(drv):
    return bool(np.any(np.abs(drv.wheel_speeds()) > 1e-9))


def test_passes_and_ramps_within_limits():
    mon, drv = SafetyMonitor(SafetyConfig()), mock()
    d = drive(mon, drv, 0.0, 2.0)
    assert not d.stop and d.twist.vx == pytest.approx(0.5) and d.twist.wz == pytest.approx(0.5)
    assert moving(drv)


def test_stale_perception_stops():
    mon, drv = SafetyMonitor(SafetyConfig(perception_timeout_s=0.25)), mock()
    drive(mon, drv, 0.0, 1.0)
    mon.perception_update(1.0)
    d = None
    for k in range(20):
        t = 1.0 + k * DT
        d = mon.tick(drv, t, Twist(0.5, 0, 0), t)
        drv.advance(DT)
        if t - 1.0 <= 0.25:
            assert not d.stop
    assert d.stop and "stale perception" in d.reasons[0] and d.twist == Twist()
    drv.advance(0.01)
    assert not moving(drv)


@pytest.mark.parametrize("timeout", [1.0, None])
def test_stale_depth_stops_once_depth_had_arrived(timeout):
    """The close-range path's depth stream stops (a loose cable, a USB reset of the depth sensor alone) while
    colour frames go on: after depth_timeout_s the wheels stop (the depth stop cannot see what the detector
    misses); resumed when depth comes back. Never armed before the first depth image; null turns it off."""
    mon, drv = SafetyMonitor(SafetyConfig(depth_timeout_s=timeout)), mock()
    d = drive(mon, drv, 0.0, 2.0)  # no depth ever: not armed
    assert not d.stop and moving(drv)
    t = 2.0
    for k in range(80):  # 0.5 s with depth on every frame, then 1.1 s without
        mon.perception_update(t)
        if k < 25:
            mon.depth_update(t)
        d = mon.tick(drv, t, Twist(0.5, 0, 0), t)
        drv.advance(DT)
        if t - (2.0 + 24 * DT) <= 1.0 - 1e-9:
            assert not d.stop, (t, d.reasons)
        t += DT
    if timeout is None:
        assert not d.stop and moving(drv)
        return
    assert d.stop and d.reasons[0].kind is StopKind.STALE_DEPTH and "last depth image" in d.reasons[0]
    drv.advance(0.01)
    assert not moving(drv)
    mon.perception_update(t)
    mon.depth_update(t)
    assert not mon.tick(drv, t, Twist(0.5, 0, 0), t).stop  # depth back: resumes


@pytest.mark.parametrize("timeout", [1.0, None])
def test_stale_depth_stops_a_depth_stream_that_never_starts(timeout, caplog):
    """A source that promises depth (expect_depth at its first frame, as the daemon arms it) but whose depth
    stream never starts: colour keeps perception fresh, yet after depth_timeout_s the wheels stop with the
    reason saying no depth image ever came; the first depth image resumes, and a later lapse is the usual
    "last depth image" stop. null turns it off."""
    import logging

    mon, drv = SafetyMonitor(SafetyConfig(depth_timeout_s=timeout)), mock()
    mon.expect_depth(0.5)  # the first colour frame
    mon.expect_depth(1.2)  # later frames do not move the start
    d, first_stop = None, None
    with caplog.at_level(logging.INFO, logger="rpfd.control.safety"):
        for k in range(100):  # 2 s of colour frames, never a depth image
            t = 0.5 + k * DT
            mon.perception_update(t)
            d = mon.tick(drv, t, Twist(0.5, 0, 0), t)
            drv.advance(DT)
            if d.stop and first_stop is None:
                first_stop = t
    if timeout is None:
        assert first_stop is None and moving(drv)
        return
    assert 1.5 - 1e-6 <= first_stop <= 1.5 + DT + 1e-6, first_stop  # 1 s after the first colour frame
    assert d.stop and [r.kind for r in d.reasons] == [StopKind.STALE_DEPTH]
    assert d.reasons[0].startswith("stale depth: no depth image since start, 1.9")
    warned = [r for r in caplog.records if "no depth image since start" in r.getMessage()]
    assert len(warned) == 1 and warned[0].levelno == logging.WARNING  # a fault, once, not a start-up condition
    drv.advance(0.01)
    assert not moving(drv)
    mon.perception_update(t)
    mon.depth_update(t)  # depth starts
    assert not mon.tick(drv, t, Twist(0.5, 0, 0), t).stop
    t += 1.0 + 2 * DT
    mon.perception_update(t)
    d = mon.tick(drv, t, Twist(0.5, 0, 0), t)
    assert d.stop and "last depth image" in d.reasons[0]


def test_stale_depth_never_stops_a_source_without_depth():
    """No expect_depth (the simulator, a replay, a camera without depth) and no depth image: driving for a
    minute is never a stale-depth stop, whatever the timeout."""
    mon, drv = SafetyMonitor(SafetyConfig(depth_timeout_s=0.1)), mock()
    d = drive(mon, drv, 0.0, 60.0)
    assert not d.stop and moving(drv)
    assert StopKind.STALE_DEPTH.value not in mon.counters


def test_nothing_moves_without_perception_ever():
    mon, drv = SafetyMonitor(SafetyConfig()), mock()
    d = drive(mon, drv, 0.0, 0.5, fresh_perception=False)
    assert d.stop and any("no estimate yet" in r for r in d.reasons) and not moving(drv)


def test_command_timeout_stops():
    mon, drv = SafetyMonitor(SafetyConfig(command_timeout_s=0.5)), mock()
    drive(mon, drv, 0.0, 1.0)
    mon.perception_update(1.6)
    d = mon.tick(drv, 1.6, Twist(0.5, 0, 0), 1.0)  # the controller's command is 0.6 s old
    assert d.stop and "command timeout" in d.reasons[0]
    drv.advance(0.01)
    assert not moving(drv)
    d = mon.tick(drv, 1.62, None, None)
    assert d.stop and "no command" in d.reasons[0]


def test_software_estop_and_release_ramps_from_zero():
    cfg = SafetyConfig()
    mon, drv = SafetyMonitor(cfg), mock()
    drive(mon, drv, 0.0, 1.0)
    mon.set_estop(True)
    d = drive(mon, drv, 1.0, 0.2)
    assert d.stop and d.reasons == ["software e-stop"] and not moving(drv)
    mon.set_estop(False)
    mon.perception_update(1.2)
    d = mon.tick(drv, 1.2, Twist(1.0, 0, 0), 1.2)
    assert not d.stop and d.twist.vx <= cfg.max_linear_accel_mps2 * 0.1 + 1e-12  # ramps up from zero


def test_hardware_estop_mock_and_dingo():
    mon, drv = SafetyMonitor(SafetyConfig()), mock()
    drive(mon, drv, 0.0, 0.5)
    drv.set_estop(True)
    d = drive(mon, drv, 0.5, 0.1)
    assert d.stop and any("hardware e-stop" in r for r in d.reasons) and not moving(drv)


@pytest.mark.timeout(60)
def test_hardware_estop_on_the_bus_and_not_before_configured():
    ch = f"rpfd-safety-{uuid.uuid4().hex[:8]}"
    with PumaEmulator(ch, (2, 3)) as emu:
        drv = DingoDriver(DriverConfig(name="dingo", can={"interface": "virtual", "channel": ch}))
        mon = SafetyMonitor(SafetyConfig())
        try:
            # before connect: the status says not connected / not configured -> stop, nothing sent
            mon.perception_update(0.0)
            d = mon.tick(drv, 0.0, Twist(0.5, 0, 0), 0.0)
            assert d.stop and "motors not configured" in d.reasons and not emu.log
            drv.connect()
            t0 = time.monotonic()
            while time.monotonic() < t0 + 10:  # drive until the set point is through (ramping from zero)
                t = time.monotonic()
                mon.perception_update(t)
                d = mon.tick(drv, t, Twist(0.5, 0, 0), t)
                if not d.stop and emu.setpoints_rpm()[2] > 500:
                    break
                time.sleep(DT)
            assert not d.stop and emu.setpoints_rpm()[2] > 500
            emu.set_estop(True)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                t = time.monotonic()
                mon.perception_update(t)
                d = mon.tick(drv, t, Twist(0.5, 0, 0), t)
                if any("hardware e-stop" in r for r in d.reasons):
                    break
                time.sleep(DT)
            assert d.stop and any("hardware e-stop" in r for r in d.reasons)
            end = time.monotonic() + 2.0  # the zero frames are on their way to the emulator
            while time.monotonic() < end and any(v != 0.0 for v in emu.setpoints_rpm().values()):
                time.sleep(0.005)
            assert all(v == 0.0 for v in emu.setpoints_rpm().values())
        finally:
            stop_and_close(drv)


def test_driver_error_stops():
    mon, drv = SafetyMonitor(SafetyConfig()), mock()
    drive(mon, drv, 0.0, 0.5)
    drv.inject_fault(2, wheel=1)  # temperature fault on one wheel: a driver error
    d = drive(mon, drv, 0.5, 0.1)
    assert d.stop and any("temperature" in r for r in d.reasons) and not moving(drv)
    drv.inject_fault(0)
    drv.fail("CAN bus off")  # the driver reports an error, and command() raises
    d = drive(mon, drv, 0.6, 0.1)
    assert d.stop and any("CAN bus off" in r for r in d.reasons) and not moving(drv)


def test_command_raising_turns_into_stop():
    class Flaky(MockDriver):
        def command(self, twist):
            raise RuntimeError("write failed")

    drv = Flaky(DriverConfig(name="mock", mock={"realtime": False}))
    drv.connect()
    stops = []
    drv.stop = lambda: stops.append(1)
    mon = SafetyMonitor(SafetyConfig())
    mon.perception_update(0.0)
    d = mon.tick(drv, 0.0, Twist(0.1, 0, 0), 0.0)
    assert d.stop and "command failed: write failed" in d.reasons[0] and stops


def test_status_raising_is_a_driver_error():
    class Broken(MockDriver):
        def status(self):
            raise OSError("gone")

    drv = Broken(DriverConfig(name="mock", mock={"realtime": False}))
    drv.connect()
    mon = SafetyMonitor(SafetyConfig())
    mon.perception_update(0.0)
    d = mon.tick(drv, 0.0, Twist(0.1, 0, 0), 0.0)
    assert d.stop and "driver error: no status" in d.reasons
    assert [r.kind for r in d.reasons] == [StopKind.DRIVER_ERROR] and mon.counters == {"driver error": 1}


def test_shutdown_is_latched():
    mon, drv = SafetyMonitor(SafetyConfig()), mock()
    drive(mon, drv, 0.0, 0.5)
    mon.shutdown()
    d = drive(mon, drv, 0.5, 0.5)
    assert d.stop and "shutdown" in d.reasons and not moving(drv)


def test_non_finite_command_stops():
    mon, drv = SafetyMonitor(SafetyConfig()), mock()
    drive(mon, drv, 0.0, 0.5)
    mon.perception_update(0.5)
    d = mon.tick(drv, 0.5, Twist(math.nan, 0, 0), 0.5)
    assert d.stop and "non-finite" in d.reasons[0]


twists = st.builds(Twist, st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(twists, min_size=1, max_size=40), st.sampled_from(["diff", "holonomic"]))
def test_limits_never_exceeded(cmds, base):
    cfg = SafetyConfig()
    mon = SafetyMonitor(cfg, base)
    prev = Twist()
    for k, c in enumerate(cmds):
        t = k * DT
        mon.perception_update(t)
        d = mon.decide(t, c, t, _ok_status())
        q = d.twist
        assert math.hypot(q.vx, q.vy) <= cfg.max_linear_mps
        assert abs(q.wz) <= cfg.max_angular_rads
        dt = DT if k else 0.1
        assert math.hypot(q.vx - prev.vx, q.vy - prev.vy) <= cfg.max_linear_accel_mps2 * dt + 1e-9
        assert abs(q.wz - prev.wz) <= cfg.max_angular_accel_rads2 * dt + 1e-9
        if base == "diff":
            assert q.vy == 0.0
        prev = q


def test_commands_above_limits_never_reach_the_wheels():
    cfg = SafetyConfig()
    mon, drv = SafetyMonitor(cfg), mock("dingo-o")
    drv.keep_sent = True
    drive(mon, drv, 0.0, 3.0, cmd=Twist(5.0, 5.0, 10.0))
    kin = drv.kin
    for _, wheels in drv.sent:
        q = kin.body_twist(wheels)
        assert math.hypot(q.vx, q.vy) <= cfg.max_linear_mps + 1e-9 and abs(q.wz) <= cfg.max_angular_rads + 1e-9


def _ok_status():
    from drivers.base import DriverStatus

    return DriverStatus(t=0.0, connected=True, configured=True)


def test_stop_and_close_from_any_state():
    for prep in ("fresh", "connected", "closed", "failing"):
        drv = MockDriver(DriverConfig(name="mock", mock={"realtime": False}))
        if prep in ("connected", "failing"):
            drv.connect()
        if prep == "closed":
            drv.close()
        if prep == "failing":
            drv.stop = lambda: (_ for _ in ()).throw(RuntimeError("stop broke"))
        stop_and_close(drv)  # never raises
        assert not drv.status().connected


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_path_stops_the_wheels(tmp_path, sig):
    """A process driving the emulated Dingo gets SIGTERM/SIGINT: its handler stops then closes the driver."""
    script = tmp_path / "drive.py"
    script.write_text(textwrap.dedent(f"""
        import signal, sys, time
        from drivers.config import DriverConfig
        from drivers.dingo import DingoDriver
        from drivers.dingo.emulator import PumaEmulator
        from rpfd.control.safety import stop_and_close
        from rpfd.types import Twist
        emu = PumaEmulator("sig-{uuid.uuid4().hex[:6]}", (2, 3)).start()
        drv = DingoDriver(DriverConfig(name="dingo", can={{"interface": "virtual", "channel": emu.channel}}))
        drv.connect()
        def handler(signum, frame):
            stop_and_close(drv)
            time.sleep(0.1)
            sp = emu.setpoints_rpm()
            print("STOPPED", sp[2], sp[3], drv.status().connected, flush=True)
            emu.close()
            sys.exit(0)
        signal.signal(signal.SIGTERM, handler)
        signal.signal(signal.SIGINT, handler)
        print("DRIVING", flush=True)
        while True:
            drv.command(Twist(0.4, 0, 0.3))
            time.sleep(0.02)
    """))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert p.stdout.readline().strip() == "DRIVING"
        time.sleep(0.3)
        p.send_signal(sig)
        out, _ = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0
    assert out.strip() == "STOPPED 0.0 0.0 False"


def _records(caplog, level):
    return [r for r in caplog.records if r.name == "rpfd.control.safety" and r.levelno == level]


def test_start_up_conditions_log_at_info_not_warning(caplog):
    """Motors being configured, no estimate and no command yet: expected while coming up, not faults."""
    import logging

    from drivers.base import DriverStatus

    caplog.set_level(logging.DEBUG, logger="rpfd.control.safety")
    mon = SafetyMonitor(SafetyConfig())
    coming_up = DriverStatus(t=0.0, connected=False, configured=False)
    for k in range(10):
        mon.decide(k * DT, None, None, coming_up)
    connected = DriverStatus(t=0.0, connected=True, configured=False)
    for k in range(10, 20):
        mon.decide(k * DT, Twist(0.1, 0, 0), k * DT, connected)
    for k in range(20, 30):
        mon.perception_update(k * DT)
        d = mon.decide(k * DT, Twist(0.1, 0, 0), k * DT, _ok_status())
    assert not d.stop
    assert not _records(caplog, logging.WARNING)
    infos = [r.getMessage() for r in _records(caplog, logging.INFO)]
    assert any("motors not configured" in m for m in infos) and any("no estimate yet" in m for m in infos)
    assert infos[-1] == "safety: resuming"
    assert len(infos) <= 6  # each condition once, not every tick


def test_real_faults_warn_once_and_rate_limited(caplog):
    import logging

    from drivers.base import DriverStatus

    caplog.set_level(logging.DEBUG, logger="rpfd.control.safety")
    mon = SafetyMonitor(SafetyConfig(perception_timeout_s=0.25))
    t = 0.0
    for _ in range(10):
        mon.perception_update(t)
        mon.decide(t, Twist(0.1, 0, 0), t, _ok_status())
        t += DT
    # perception goes stale (after having been fresh): one WARNING, not one per tick as the age grows
    for _ in range(30):
        mon.decide(t, Twist(0.1, 0, 0), t, _ok_status())
        t += DT
    warns = [r.getMessage() for r in _records(caplog, logging.WARNING)]
    assert len(warns) == 1 and "stale perception" in warns[0]
    # flapping within WARN_INTERVAL_S: no more warnings (DEBUG only), then one that counts the repeats
    from rpfd.control.safety import WARN_INTERVAL_S

    t0 = t
    while t < t0 + WARN_INTERVAL_S + 1.0:
        mon.perception_update(t)
        mon.decide(t, Twist(0.1, 0, 0), t, _ok_status())
        t += DT
        for _ in range(15):
            mon.decide(t, Twist(0.1, 0, 0), t, _ok_status())
            t += DT
    warns = [r.getMessage() for r in _records(caplog, logging.WARNING)]
    assert len(warns) == 2 and "more time(s)" in warns[1]
    # a driver fault, an e-stop, a command timeout and the driver no longer configured are warnings at once
    caplog.clear()
    mon.perception_update(t)
    mon.decide(t, Twist(0.1, 0, 0), t, DriverStatus(t=t, connected=True, configured=True, errors=["motor 2: fault"]))
    mon.set_estop(True)
    mon.decide(t + DT, Twist(0.1, 0, 0), t + DT, _ok_status())
    mon.set_estop(False)
    mon.decide(t + 2 * DT, Twist(0.1, 0, 0), t + 2 * DT - 1.0, _ok_status())
    mon.decide(t + 3 * DT, Twist(0.1, 0, 0), t + 3 * DT, DriverStatus(t=t, connected=True, configured=False))
    warns = " | ".join(r.getMessage() for r in _records(caplog, logging.WARNING))
    for what in ("driver error: motor 2: fault", "software e-stop", "command timeout", "motors not configured"):
        assert what in warns
