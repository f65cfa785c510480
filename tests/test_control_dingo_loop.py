"""Controller -> safety -> Dingo driver -> emulated Pumas, closed through the wheel odometry (real time)."""

import math
import time
import uuid

import pytest

from drivers.config import DriverConfig
from drivers.dingo import DingoDriver
from drivers.dingo.emulator import PumaEmulator
from rpfd.control.config import ControllerConfig, SafetyConfig
from rpfd.control.controller import FollowController
from rpfd.control.safety import SafetyMonitor, stop_and_close
from rpfd.types import TargetEstimate


@pytest.mark.timeout(60)
@pytest.mark.parametrize("model, devices", [("dingo-d", (2, 3)), ("dingo-o", (2, 3, 4, 5))])
def test_approaches_standing_person_and_stops_at_follow_distance(model, devices):
    ch = f"rpfd-loop-{uuid.uuid4().hex[:8]}"
    person = (3.2, 0.4)  # standing still, in odom (= base_link at start)
    ccfg = ControllerConfig()
    with PumaEmulator(ch, devices) as emu:
        drv = DingoDriver(DriverConfig(name="dingo", model=model, can={"interface": "virtual", "channel": ch}))
        ctl = FollowController(ccfg, drv.base)
        mon = SafetyMonitor(SafetyConfig(), drv.base)
        try:
            drv.connect()
            d_min = math.inf
            t_end = time.monotonic() + 4.0
            while time.monotonic() < t_end:
                now = time.monotonic()
                odom = drv.odometry()
                xb, yb = odom.pose.to_base(*person)  # what perception would report
                d_min = min(d_min, math.hypot(xb, yb))
                mon.perception_update(now)
                cmd = ctl.update(TargetEstimate(t=now, track_id=1, x=xb, y=yb, vx=0.0, vy=0.0), now, odom)
                dec = mon.tick(drv, now, cmd, now)
                assert not dec.stop, dec.reasons
                time.sleep(0.02)
            odom = drv.odometry()
            d = math.hypot(person[0] - odom.pose.x, person[1] - odom.pose.y)
            # it drove up to the follow distance (within the dead band and the braking) and no closer
            assert abs(d - ccfg.follow_distance_m) < 0.25
            assert d_min >= ccfg.min_distance_m
            xb, yb = odom.pose.to_base(*person)
            assert abs(math.atan2(yb, xb)) < math.radians(10)  # facing the person
            assert abs(odom.twist.vx) < 0.05  # and at rest
        finally:
            stop_and_close(drv)
