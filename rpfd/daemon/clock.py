"""The pipeline's clock: ``loop.time()`` of the event loop the daemon runs on.

On the robot that is the ordinary asyncio loop (``time.monotonic()``). For the
simulated world faster than real time, :class:`VirtualClockLoop` is an asyncio loop
whose ``time()`` is a simulated clock: whenever every task is waiting for a timer
and no I/O is ready, the clock jumps straight to the next timer instead of sleeping.
So the same pipeline code (tasks, ``asyncio.sleep``, fixed-rate control) runs on
simulated time, deterministically (one thread, FIFO ready queue, timers ordered by
time), as fast as the CPU allows.

While work runs in an executor thread the simulated clock stands still (the loop
waits for it in real time), so inference costs no simulated time: in the simulated
world the perception stage is bypassed anyway.
"""

from __future__ import annotations

import asyncio
import selectors
from typing import Any


class _VirtualSelector(selectors.BaseSelector):
    """Delegates I/O to a real selector; turns "sleep for timeout" into a clock jump."""

    def __init__(self) -> None:
        self._sel = selectors.DefaultSelector()
        self.loop: VirtualClockLoop | None = None

    def register(self, fileobj, events, data=None):
        return self._sel.register(fileobj, events, data)

    def unregister(self, fileobj):
        return self._sel.unregister(fileobj)

    def modify(self, fileobj, events, data=None):
        return self._sel.modify(fileobj, events, data)

    def get_key(self, fileobj):
        return self._sel.get_key(fileobj)

    def get_map(self):
        return self._sel.get_map()

    def close(self) -> None:
        self._sel.close()

    def select(self, timeout: float | None = None):
        events = self._sel.select(0)
        loop = self.loop
        if events or loop is None or timeout == 0:
            return events
        if loop.busy > 0:
            # A thread is computing: wait for it in real time with the clock frozen.
            return self._sel.select(0.01 if timeout is None else min(timeout, 0.01))
        if timeout is None:
            return self._sel.select(None)  # nothing scheduled: only I/O or a signal can wake us
        loop.advance(timeout)
        return []


class VirtualClockLoop(asyncio.SelectorEventLoop):
    """An event loop on simulated time starting at ``start`` seconds."""

    def __init__(self, start: float = 0.0) -> None:
        sel = _VirtualSelector()
        super().__init__(selector=sel)
        sel.loop = self
        self._now = float(start)
        self.busy = 0

    def time(self) -> float:
        return self._now

    def advance(self, dt: float) -> None:
        if dt > 0:
            self._now += dt

    def run_in_executor(self, executor: Any, func: Any, *args: Any) -> asyncio.Future:
        fut = super().run_in_executor(executor, func, *args)
        self.busy += 1

        def done(_f: asyncio.Future) -> None:
            self.busy -= 1

        fut.add_done_callback(done)
        return fut


def run(coro, virtual: bool = False, start: float = 0.0):
    """Run ``coro`` to completion on a real or a simulated-time loop, then close the loop."""
    loop: asyncio.AbstractEventLoop = VirtualClockLoop(start) if virtual else asyncio.new_event_loop()
    try:
        asyncio.set_event_loop(loop)
        return loop.run_until_complete(coro)
    finally:
        try:
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.run_until_complete(loop.shutdown_default_executor())
        finally:
            asyncio.set_event_loop(None)
            loop.close()
