"""command path: controller -> safety -> Dingo driver -> CAN frame, latency p50/p99 and frames/s.

Runs the Dingo driver against the Puma emulator on python-can's ``virtual`` bus, with
a third bus on the same channel listening. Every tick (``--rate`` Hz) the benchmark
feeds a moving target to :class:`FollowController`, passes the command through
:class:`SafetyMonitor.tick` to the driver and measures, for the first motor's
``SPD_SET`` frame carrying that command:

- ``sent``: command issued -> frame handed to the bus (the virtual bus stamps it);
- ``seen``: command issued -> frame received by the listener thread (an upper bound,
  it includes the listener's wake-up).

Then commands stop for ``--quiet`` seconds and the frames the driver streams on its
own are counted (per motor per second).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import threading
import time
import uuid

import can
import numpy as np

from drivers.config import DriverConfig
from drivers.dingo import DingoDriver
from drivers.dingo import protocol as P
from drivers.dingo.emulator import PumaEmulator
from rpfd.bench.stats import summarize_ms
from rpfd.control.config import ControllerConfig, SafetyConfig
from rpfd.control.controller import FollowController
from rpfd.control.safety import SafetyMonitor, stop_and_close
from rpfd.types import TargetEstimate

_DEVICES = {"dingo-d": (2, 3), "dingo-o": (2, 3, 4, 5)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", choices=sorted(_DEVICES), default="dingo-d", help="base to emulate")
    p.add_argument("--seconds", type=float, default=10.0, help="commanding phase length, s")
    p.add_argument("--rate", type=float, default=50.0, help="control (command) rate, Hz")
    p.add_argument("--quiet", type=float, default=2.0, help="phase without commands (driver streams alone), s")
    p.add_argument("--stream-hz", type=float, default=50.0, help="driver.stream_hz")
    p.add_argument("--json", action="store_true", help="print one JSON line instead of a table")


class _Listener:
    def __init__(self, channel: str, spd_id: int):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.spd_id = spd_id
        self.frames: list[tuple[float, float, bytes]] = []  # (perf seen, bus timestamp, data)
        self.counts: dict[int, list[float]] = {}
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self.bus.recv(timeout=0.05)
            if m is None:
                continue
            seen = time.perf_counter()
            api, dev = P.split_id(m.arbitration_id)
            if api == P.SPD_SET and m.dlc:
                self.counts.setdefault(dev, []).append(seen)
                if m.arbitration_id == self.spd_id:
                    self.frames.append((seen, m.timestamp, bytes(m.data)))

    def close(self) -> None:
        self._stop.set()
        self._t.join(timeout=2)
        self.bus.shutdown()


def run(args: argparse.Namespace) -> int:
    ch = f"rpfd-bench-{uuid.uuid4().hex[:8]}"
    cfg = DriverConfig(name="dingo", model=args.model, can={"interface": "virtual", "channel": ch},
                       stream_hz=args.stream_hz)
    emu = PumaEmulator(ch, _DEVICES[args.model]).start()
    drv = DingoDriver(cfg)
    first = cfg.resolved_motors()[0]
    lis = _Listener(ch, P.make_id(P.SPD_SET, first.can_id))
    ctl = FollowController(ControllerConfig(), cfg.base)
    mon = SafetyMonitor(SafetyConfig(), cfg.base)
    issued: list[tuple[float, float, bytes]] = []  # (perf, wall, expected payload)
    compute: list[float] = []
    try:
        t_conn = time.perf_counter()
        drv.connect()
        startup_s = time.perf_counter() - t_conn
        period = 1.0 / args.rate
        n = int(args.seconds * args.rate)
        t_start = time.perf_counter()
        next_t = t_start
        prev_payload = None
        for k in range(n):
            now = time.monotonic()
            tt = k * period
            # a person weaving 2-3.5 m ahead: commands change every tick
            tgt = TargetEstimate(t=now, track_id=1, x=2.7 + 0.8 * math.sin(0.9 * tt), y=0.6 * math.sin(0.5 * tt),
                                 vx=0.72 * math.cos(0.9 * tt), vy=0.3 * math.cos(0.5 * tt))
            t0 = time.perf_counter()
            w0 = time.time()
            mon.perception_update(now)
            cmd = ctl.update(tgt, now, drv.odometry())
            dec = mon.tick(drv, now, cmd, now)
            compute.append(time.perf_counter() - t0)
            wheels = drv.kin.limit_wheels(drv.kin.wheel_speeds(dec.twist), cfg.max_wheel_speed_rads)
            payload = P.speed_payload(float(wheels[0]), cfg.gear_ratio, first.direction)
            if not dec.stop and payload != prev_payload:
                issued.append((t0, w0, payload))
            prev_payload = payload
            next_t += period
            time.sleep(max(0.0, next_t - time.perf_counter()))
        t_cmd_end = time.perf_counter()
        time.sleep(args.quiet)
        t_quiet_end = time.perf_counter()
        st = drv.status()
    finally:
        stop_and_close(drv)
        time.sleep(0.05)
        lis.close()
        emu.close()

    # match each command to the first frame carrying its payload after it was issued
    sent, seen = [], []
    frames = lis.frames
    j = 0
    for t0, w0, payload in issued:
        while j < len(frames) and frames[j][0] < t0:
            j += 1
        for f in frames[j:j + 8]:
            if f[2] == payload:
                seen.append(f[0] - t0)
                sent.append(f[1] - w0)
                break
    per_motor_cmd = [sum(1 for t in ts if t_start <= t < t_cmd_end) / (t_cmd_end - t_start)
                     for ts in lis.counts.values()]
    per_motor_quiet = [sum(1 for t in ts if t_cmd_end + 0.3 <= t < t_quiet_end) / max(t_quiet_end - t_cmd_end - 0.3, 1e-9)
                       for ts in lis.counts.values()]
    res = {
        "bench": "command", "model": args.model, "control_hz": args.rate, "stream_hz": args.stream_hz,
        "startup_s": round(startup_s, 4), "commands": len(issued), "matched": len(seen),
        "compute": summarize_ms(compute), "issued_to_sent": summarize_ms(sent), "issued_to_seen": summarize_ms(seen),
        "frames_per_s_per_motor_commanding": round(float(np.mean(per_motor_cmd)), 1) if per_motor_cmd else 0.0,
        "frames_per_s_per_motor_streaming_alone": round(float(np.mean(per_motor_quiet)), 1) if per_motor_quiet else 0.0,
        "tx_errors": st.counters.get("tx_errors", 0),
        "loadavg_1min": round(os.getloadavg()[0], 2),
    }
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"command path on {args.model} (virtual bus, Puma emulator), control {args.rate:g} Hz, "
          f"stream {args.stream_hz:g} Hz, {len(seen)}/{len(issued)} commands matched to frames")
    print(f"  start-up (configure + verify every motor): {startup_s * 1e3:.1f} ms")
    for name in ("compute", "issued_to_sent", "issued_to_seen"):
        s = res[name]
        if s.get("n"):
            print(f"  {name:<15} median {s['median_ms']:.3f} ms  p95 {s['p95_ms']:.3f} ms  p99 {s['p99_ms']:.3f} ms"
                  f"  mean {s['mean_ms']:.3f} ms  (n={s['n']})")
    print(f"  SPD_SET frames/s per motor: {res['frames_per_s_per_motor_commanding']} while commanding, "
          f"{res['frames_per_s_per_motor_streaming_alone']} streamed alone (no commands)")
    p99 = res["issued_to_sent"].get("p99_ms")
    if p99 is not None:
        print(f"  target: command issued -> frame sent p99 < 5 ms: {'met' if p99 < 5.0 else 'NOT met'} "
              f"({p99:.3f} ms; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    return 0
