"""The daemon driving the Dingo driver over a virtual CAN bus to emulated Pumas (no hardware)."""

import asyncio
import time

from daemon_helpers import StallingSource, sim_profile

from drivers.dingo.emulator import PumaEmulator
from rpfd.daemon import clock
from rpfd.daemon.pipeline import Daemon
from rpfd.mcaplog import LogReader


def _profile(tmp_path, channel):
    prof = sim_profile(tmp_path)
    prof.source.kind = "webcam"  # a real-time camera; frames come from StallingSource
    prof.daemon.duration_s = 3.0
    prof.driver.name = "dingo"
    prof.driver.can.interface = "virtual"
    prof.driver.can.channel = channel
    return prof


def test_follows_with_the_dingo_driver_and_stops_on_exit(tmp_path):
    ch = f"rpfd-daemon-{time.monotonic_ns()}"
    with PumaEmulator(ch, (2, 3)) as emu:
        seen = []

        async def watch():
            while True:
                seen.append(dict(emu.setpoints_rpm()))
                await asyncio.sleep(0.05)

        async def main():
            d = Daemon(_profile(tmp_path, ch), source=StallingSource(stall_after=60.0), install_signals=False)
            t = asyncio.get_running_loop().create_task(watch())
            try:
                return await d.run()
            finally:
                t.cancel()

        res = clock.run(main())
        assert res.exit_code == 0, res.reason
        assert any(abs(v) > 10.0 for sp in seen for v in sp.values())  # the wheels were driven
        time.sleep(0.1)
        assert all(abs(v) < 1e-6 for v in emu.setpoints_rpm().values())  # and stopped at the end
    info = LogReader(res.log_files[0]).check()
    assert info.per_topic["/driver/status"] > 5


def test_hardware_estop_stops_commands_daemon_keeps_running(tmp_path):
    ch = f"rpfd-daemon-{time.monotonic_ns()}"
    with PumaEmulator(ch, (2, 3)) as emu:
        marks = {}

        async def estop():
            await asyncio.sleep(1.5)
            emu.set_estop(True)
            marks["t"] = time.monotonic()

        async def main():
            d = Daemon(_profile(tmp_path, ch), source=StallingSource(stall_after=60.0), install_signals=False)
            asyncio.get_running_loop().create_task(estop())
            return await d.run(), d

        res, d = clock.run(main())
        assert res.exit_code == 0  # an e-stop is not a failure: the daemon waits with the wheels stopped
        assert d.stages.safety.counters.get("hardware e-stop (bridge fault on every motor)", 0) > 0
        assert all(abs(v) < 1e-6 for v in emu.setpoints_rpm().values())


def test_driver_that_cannot_start_exits_3(tmp_path, capsys):
    from rpfd.cli import main

    (tmp_path / "imgs").mkdir()
    import cv2
    import numpy as np

    cv2.imwrite(str(tmp_path / "imgs" / "a.png"), np.zeros((48, 64, 3), np.uint8))
    f = tmp_path / "p.yaml"
    f.write_text(f"source: {{kind: images, path: {tmp_path / 'imgs'}}}\n"
                 f"driver: {{name: dingo, startup_timeout_s: 0.5, can: {{interface: virtual, channel: nobody-{time.monotonic_ns()}}}}}\n"
                 "logging: {enabled: false}\n")
    assert main(["run", "--profile", str(f)]) == 3
    assert "start-up not verified" in capsys.readouterr().err
