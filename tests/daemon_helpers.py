"""Shared helpers of the daemon tests (not a test module)."""

from __future__ import annotations

import asyncio
import copy
import threading
import time
from pathlib import Path

from drivers.mock import MockDriver
from rpfd.daemon import clock
from rpfd.daemon.pipeline import Daemon
from rpfd.profile import load_profile
from rpfd.sim.scenario import PersonSpec, ScenarioConfig, generate
from rpfd.sources.base import Frame, FrameSource

REPO = Path(__file__).resolve().parents[1]
SIM_PROFILE = REPO / "configs" / "sim.yaml"


class RecordingMock(MockDriver):
    """The mock driver, recording (monotonic time, what) for every command() and stop()."""

    def __init__(self, cfg):
        super().__init__(cfg)
        self.calls: list[tuple[float, str, tuple[float, float, float]]] = []

    def command(self, twist):
        self.calls.append((time.monotonic(), "command", (twist.vx, twist.vy, twist.wz)))
        super().command(twist)

    def stop(self):
        self.calls.append((time.monotonic(), "stop", (0.0, 0.0, 0.0)))
        super().stop()


def wait_for(cond, timeout=3.0, step=0.01):
    """Poll ``cond`` until true or ``timeout`` s (generous deadlines: no timing assertion)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step)
    return cond()


def sim_profile(tmp_path, duration: float = 8.0, **sections):
    prof = load_profile(SIM_PROFILE)
    prof.sim.duration_s = duration
    prof.logging.directory = str(tmp_path)
    for sec, values in sections.items():
        for k, v in values.items():
            setattr(getattr(prof, sec), k, v)
    return prof


def sim_driver(prof) -> RecordingMock:
    cfg = prof.driver.model_copy(deep=True)
    cfg.mock.realtime = False
    return RecordingMock(cfg)


def run_sim(prof, *, driver=None, logger=None, extra=None, virtual=True):
    """Run the daemon on the sim profile; ``extra(loop, daemon)`` may schedule fault injections."""

    async def main():
        d = Daemon(prof, profile_text=SIM_PROFILE.read_text(), driver=driver, logger=logger,
                   install_signals=not virtual, virtual_clock=virtual)
        if extra is not None:
            asyncio.get_running_loop().create_task(extra(asyncio.get_running_loop(), d))
        return await d.run(), d

    return clock.run(main(), virtual=virtual)


class StallingSource(FrameSource):
    """Perception-level frames of a person walking away at 2..4 m, at 30 Hz; stalls (blocks) after `stall_after` s."""

    finite = False

    def __init__(self, stall_after: float):
        super().__init__()
        cfg = ScenarioConfig(duration=6.0, fps=30.0, people=[PersonSpec(role="target", waypoints=[(2.5, 0.0), (6.0, 0.0)],
                                                                             speed=0.6, jitter=0.0)])
        self.seq = generate(cfg, seed=3)
        self.stall_after = stall_after
        self.closed = threading.Event()
        self.stalled_at: float | None = None
        self.k = 0
        self.t0 = None

    def open(self):
        self.t0 = None

    def read(self):
        # Paced from the first read, not from open(): a slow start-up (a driver's handshake on a
        # loaded machine) must not make the source race through its frames to catch up.
        if self.t0 is None:
            self.t0 = time.monotonic()
        # Out of frames = a camera that stopped delivering, like the planned stall.
        if self.k / 30.0 >= self.stall_after or self.k >= len(self.seq.frames):
            if self.stalled_at is None:
                self.stalled_at = time.monotonic()
            self.closed.wait(10.0)  # a camera that stopped delivering
            return None
        time.sleep(max(0.0, self.t0 + self.k / 30.0 - time.monotonic()))
        # past the generated 6 s (a set-up slowed by a loaded machine), the person stands at the last spot
        fo = copy.copy(self.seq.frames[min(self.k, len(self.seq.frames) - 1)])  # the daemon stamps its own copy
        f = Frame(index=self.k, media_t=self.k / 30.0, observations=fo)
        self.k += 1
        return f

    def close(self):
        self.closed.set()


def scan_frame_step(camera, target, legs, obstacles=None):
    """A FrameStep for the close-range path alone: stub perception (no detections), tracker (no tracks) and
    identifier (``target(t)`` is the frame's TargetEstimate), the given depth scanner and obstacle config."""
    from rpfd.daemon.stages import FrameStep, Stages
    from rpfd.types import FrameObservations

    class Perception:
        def process(self, image, t):
            return FrameObservations(t=t, detections=[], image_size=(camera.width, camera.height))

    class Tracker:
        def update(self, fo):
            return []

    class Identifier:
        def update(self, fo, tracks):
            return target(fo.t)

    st = Stages(camera=camera, tracker=Tracker(), identifier=Identifier(), controller=None, safety=None, driver=None,
                perception=Perception(), legs=legs, obstacles=obstacles)
    return FrameStep(st, recorder=None)
