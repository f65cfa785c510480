"""The simulated-time event loop the sim world runs on."""

import asyncio
import time

from rpfd.daemon import clock


def test_sleeps_jump_instead_of_waiting():
    async def main():
        loop = asyncio.get_running_loop()
        ticks = []

        async def ticker(period, n):
            for _ in range(n):
                await asyncio.sleep(period)
                ticks.append((round(loop.time(), 9), period))

        await asyncio.gather(ticker(0.01, 500), ticker(1 / 30, 150))
        return loop.time(), ticks

    w0 = time.monotonic()
    t_end, ticks = clock.run(main(), virtual=True)
    assert abs(t_end - 5.0) < 1e-6
    assert time.monotonic() - w0 < 2.0  # 5 simulated seconds, no waiting
    assert [t for t, _ in ticks] == sorted(t for t, _ in ticks)  # timers fire in time order
    assert len(ticks) == 650


def test_executor_work_takes_no_simulated_time():
    async def main():
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        r = await loop.run_in_executor(None, lambda: (time.sleep(0.05), 42)[1])
        return r, loop.time() - t0

    r, dt = clock.run(main(), virtual=True)
    assert r == 42 and dt == 0.0


def test_virtual_runs_are_identical():
    async def main():
        loop = asyncio.get_running_loop()
        order = []

        async def w(name, period):
            for _ in range(20):
                await asyncio.sleep(period)
                order.append((name, loop.time()))

        await asyncio.gather(w("a", 0.03), w("b", 0.02), w("c", 0.05))
        return order

    assert clock.run(main(), virtual=True) == clock.run(main(), virtual=True)
