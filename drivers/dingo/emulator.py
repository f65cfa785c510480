"""A Puma (TI Jaguar) device emulator on a python-can bus, for tests and benchmarks.

One :class:`PumaEmulator` plays every motor of a Dingo on one bus (``virtual`` by
default: buses on the same channel name in one process see each other's frames).
Each emulated device

- answers zero-length reads with the same id and its present value;
- holds its configuration (speed reference, position reference, encoder lines,
  P/I/D gains, control mode), lost on a power cycle (power flag set to 1 until a
  write of 1 clears it, as on the Jaguar);
- enters speed mode on a zero-length ``SPD_EN``; in speed mode follows ``SPD_SET``
  through a first-order loop ``rpm += (rpm* - rpm)(1 - exp(-dt/tau))`` and
  integrates position (16.16 motor revolutions);
- pushes its status frames (speed, position, current, temperature, bus voltage,
  output duty, faults, power flag, control mode) every ``status_period_s``;
- stops driving (set point 0) when its watchdog sees no set point or heartbeat for
  ``watchdog_s``, on SYSHALT (until SYSRESUME), and while any fault bit is set.

:class:`SlcanPtyBridge` exposes a virtual channel as an SLCAN serial device (a pty), so
the serial path (python-can ``slcan`` on ``/dev/ttycan0`` on the robot) runs against the
emulator too. ``python -m drivers.dingo.emulator --pty /tmp/ttycan0`` runs both standalone.

Test controls: :meth:`power_cycle`, :meth:`set_fault`, :meth:`set_estop` (bridge
fault 8 on every device), :meth:`set_silent`. The emulator records every set point
received (:attr:`log`) with the device's configuration at that instant.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass

import can

from drivers.dingo import protocol as P


@dataclass
class DeviceState:
    number: int
    spd_p: float = 0.0
    spd_i: float = 0.0
    spd_d: float = 0.0
    spd_ref: int = 0
    pos_ref: int = 0xFF  # "no reference" until the host sets one
    enc_lines: int = 0
    cmode: int = 0  # 0 = voltage mode after boot
    power: int = 1  # set at power-up
    fault: int = 0
    setpoint_rpm: float = 0.0
    speed_rpm: float = 0.0
    position_rev: float = 0.0
    current_a: float = 0.0
    temperature_c: float = 31.5
    last_feed: float = 0.0
    speed_sets: int = 0


@dataclass
class SetpointRecord:
    t: float
    device: int
    rpm: float
    cmode: int
    power: int
    config: tuple  # (spd_ref, pos_ref, enc_lines, spd_p, spd_i, spd_d)


class PumaEmulator:
    """Emulated Pumas ``devices`` on ``channel``; start with :meth:`start` or as a context manager."""

    def __init__(self, channel: str, devices: tuple[int, ...] = (2, 3), *, interface: str = "virtual",
                 tau_s: float = 0.04, status_period_s: float = 0.02, watchdog_s: float = 0.5,
                 bus_voltage_v: float = 29.2, tick_s: float = 0.002, max_log: int = 200_000):
        self.channel, self.interface = channel, interface
        self.tau_s, self.status_period_s, self.watchdog_s = tau_s, status_period_s, watchdog_s
        self.bus_voltage_v, self.tick_s = bus_voltage_v, tick_s
        self.devices = {n: DeviceState(n) for n in devices}
        self.log: deque[SetpointRecord] = deque(maxlen=max_log)
        self.counters = {"rx": 0, "tx": 0, "reads": 0, "writes": 0, "malformed": 0, "ignored": 0,
                         "heartbeats": 0}
        self._lock = threading.RLock()
        self._silent = False
        self._halted = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._bus: can.BusABC | None = None

    # ---- lifecycle -------------------------------------------------------------------------
    def start(self) -> "PumaEmulator":
        self._bus = can.Bus(interface=self.interface, channel=self.channel, receive_own_messages=False)
        now = time.monotonic()
        for d in self.devices.values():
            d.last_feed = now
        self._thread = threading.Thread(target=self._run, name=f"puma-emulator-{self.channel}", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def __enter__(self) -> "PumaEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- test controls ---------------------------------------------------------------------
    def power_cycle(self, device: int | None = None) -> None:
        """Brown-out: configuration lost, mode back to voltage, power flag set, motion stops."""
        with self._lock:
            for n in ([device] if device is not None else list(self.devices)):
                self.devices[n] = DeviceState(n, last_feed=time.monotonic())

    def set_fault(self, bits: int, device: int | None = None) -> None:
        with self._lock:
            for n in ([device] if device is not None else list(self.devices)):
                self.devices[n].fault = bits

    def set_estop(self, engaged: bool) -> None:
        """The Dingo's hardware e-stop opens every bridge: fault 8 on every motor."""
        with self._lock:
            for d in self.devices.values():
                d.fault = (d.fault | P.FAULT_BRIDGE) if engaged else (d.fault & ~P.FAULT_BRIDGE)

    def set_silent(self, silent: bool) -> None:
        """Silent: frames are consumed but nothing is answered or pushed (a dead MCU link)."""
        with self._lock:
            self._silent = silent

    def speeds_rpm(self) -> dict[int, float]:
        with self._lock:
            return {n: d.speed_rpm for n, d in self.devices.items()}

    def setpoints_rpm(self) -> dict[int, float]:
        with self._lock:
            return {n: d.setpoint_rpm for n, d in self.devices.items()}

    def device(self, n: int) -> DeviceState:
        return self.devices[n]

    # ---- bus -------------------------------------------------------------------------------
    def _send(self, arb_id: int, data: bytes) -> None:
        if self._silent or self._bus is None:
            return
        try:
            self._bus.send(can.Message(arbitration_id=arb_id, data=data, is_extended_id=True))
            self.counters["tx"] += 1
        except can.CanError:
            pass

    def _value(self, d: DeviceState, f: P.Field) -> float | int | None:
        n = f.name
        if n == "spd_set":
            return d.setpoint_rpm
        if n in ("spd_p", "spd_i", "spd_d", "spd_ref", "pos_ref", "enc_lines", "cmode", "power", "fault"):
            return getattr(d, n)
        return {
            "volt_out": (d.speed_rpm / 6000.0) * 128.0,
            "volt_bus": self.bus_voltage_v,
            "current": d.current_a,
            "temperature": d.temperature_c,
            "position": d.position_rev,
            "speed": d.speed_rpm,
        }.get(n)

    def _reply(self, d: DeviceState, f: P.Field) -> None:
        v = self._value(d, f)
        if v is None:
            return
        self._send(P.make_id(f.api, d.number), P.encode_value(f.kind, v))

    def _handle(self, msg: can.Message, now: float) -> None:
        self.counters["rx"] += 1
        if msg.is_error_frame or msg.is_remote_frame:
            self.counters["ignored"] += 1
            return
        aid = msg.arbitration_id
        if aid in P.SYSTEM_IDS:
            if aid == P.SYS_HALT:
                self._halted = True
            elif aid == P.SYS_RESUME:
                self._halted = False
            else:
                self.counters["heartbeats"] += 1
                for d in self.devices.values():
                    d.last_feed = now
            return
        try:
            dec = P.decode_frame(aid, msg.data, msg.is_extended_id)
        except P.FrameError:
            self.counters["malformed"] += 1
            return
        d = self.devices.get(dec.device)
        if d is None:
            self.counters["ignored"] += 1
            return
        f = dec.field
        if dec.is_request:
            if f.api == P.SPD_EN:
                d.cmode = P.MODE_SPEED
                d.setpoint_rpm = 0.0
                return
            self.counters["reads"] += 1
            self._reply(d, f)
            return
        self.counters["writes"] += 1
        if f.name == "spd_set":
            d.last_feed = now
            d.speed_sets += 1
            if d.cmode == P.MODE_SPEED:
                d.setpoint_rpm = float(dec.value)
            self.log.append(SetpointRecord(now, d.number, float(dec.value), d.cmode, d.power,
                                           (d.spd_ref, d.pos_ref, d.enc_lines, d.spd_p, d.spd_i, d.spd_d)))
        elif f.name == "power":
            if dec.value == 1:  # writing 1 clears the power-up flag
                d.power = 0
        elif f.name in ("spd_p", "spd_i", "spd_d", "spd_ref", "pos_ref", "enc_lines"):
            setattr(d, f.name, dec.value)
        else:
            self.counters["ignored"] += 1  # status fields are read-only

    def _step(self, dt: float, now: float) -> None:
        alpha = 1.0 - math.exp(-dt / self.tau_s) if self.tau_s > 0 else 1.0
        for d in self.devices.values():
            fed = now - d.last_feed <= self.watchdog_s
            drive = d.cmode == P.MODE_SPEED and not d.fault and not self._halted and fed
            target = d.setpoint_rpm if drive else 0.0
            prev = d.speed_rpm
            d.speed_rpm += (target - d.speed_rpm) * alpha
            d.position_rev += 0.5 * (prev + d.speed_rpm) / 60.0 * dt
            accel = (d.speed_rpm - prev) / dt if dt > 0 else 0.0
            # plausible current: friction + torque to accelerate
            d.current_a = (0.3 * math.copysign(1.0, d.speed_rpm) if abs(d.speed_rpm) > 1 else 0.0) + 2e-4 * accel
            d.temperature_c += (31.5 + 0.5 * abs(d.current_a) - d.temperature_c) * min(1.0, dt / 30.0)

    def _push_status(self) -> None:
        for d in self.devices.values():
            for api in (P.STATUS_SPD, P.STATUS_POS, P.STATUS_CURRENT, P.STATUS_VOLTBUS, P.STATUS_TEMP,
                        P.STATUS_VOLTOUT, P.STATUS_FAULT, P.STATUS_POWER, P.STATUS_CMODE):
                self._reply(d, P.FIELDS[api])

    def _run(self) -> None:
        last = time.monotonic()
        next_status = last + self.status_period_s
        while not self._stop.is_set():
            bus = self._bus
            if bus is None:
                break
            try:
                msg = bus.recv(timeout=self.tick_s)
            except Exception:
                msg = None
            now = time.monotonic()
            with self._lock:
                if msg is not None:
                    self._handle(msg, now)
                    # drain what is already queued before stepping the loop
                    while True:
                        try:
                            m2 = bus.recv(timeout=0.0)
                        except Exception:
                            m2 = None
                        if m2 is None:
                            break
                        self._handle(m2, now)
                if now - last >= self.tick_s:
                    self._step(now - last, now)
                    last = now
                if now >= next_status:
                    self._push_status()
                    next_status = max(next_status + self.status_period_s, now)


class SlcanPtyBridge:
    """An SLCAN (Lawicel ASCII) serial device on a pty, bridged to a python-can channel.

    Host -> device: ``Tiiiiiiiildd..\r`` extended frames, ``tiiildd..\r`` standard frames go
    onto the bus; ``O``, ``C``, ``L``, ``Sn``, ``V``... are acknowledged with ``\r``.
    Device -> host: every bus frame is written as a ``T``/``t`` line.
    """

    def __init__(self, channel: str, interface: str = "virtual", link: str | None = None):
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation: SLCAN lines end in a bare CR
        self.path = os.ttyname(self._slave)
        self.link = link
        if link:
            if os.path.islink(link):
                os.unlink(link)
            os.symlink(self.path, link)
        self._bus = can.Bus(interface=interface, channel=channel)
        self._stop = threading.Event()
        self.counters = {"to_bus": 0, "to_host": 0, "bad_lines": 0}
        self._threads = [threading.Thread(target=self._host_to_bus, daemon=True),
                         threading.Thread(target=self._bus_to_host, daemon=True)]
        for t in self._threads:
            t.start()

    def _host_to_bus(self) -> None:
        buf = b""
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.05)
            if not r:
                continue
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                break
            buf += chunk
            while b"\r" in buf:
                line, buf = buf.split(b"\r", 1)
                self._line(line.decode("ascii", "replace"))

    def _line(self, line: str) -> None:
        try:
            if line[:1] == "T":
                arb, dlc = int(line[1:9], 16), int(line[9])
                msg = can.Message(arbitration_id=arb, data=bytes.fromhex(line[10:10 + 2 * dlc]), is_extended_id=True)
            elif line[:1] == "t":
                arb, dlc = int(line[1:4], 16), int(line[4])
                msg = can.Message(arbitration_id=arb, data=bytes.fromhex(line[5:5 + 2 * dlc]), is_extended_id=False)
            else:  # adapter commands: open, close, bitrate, version... all acknowledged
                os.write(self.master, b"\r")
                return
        except (ValueError, IndexError):
            self.counters["bad_lines"] += 1
            os.write(self.master, b"\a")
            return
        self._bus.send(msg)
        self.counters["to_bus"] += 1

    def _bus_to_host(self) -> None:
        while not self._stop.is_set():
            try:
                m = self._bus.recv(timeout=0.05)
            except Exception:
                break
            if m is None:
                continue
            if m.is_extended_id:
                line = f"T{m.arbitration_id:08X}{m.dlc:d}{bytes(m.data).hex().upper()}\r"
            else:
                line = f"t{m.arbitration_id:03X}{m.dlc:d}{bytes(m.data).hex().upper()}\r"
            try:
                os.write(self.master, line.encode())
                self.counters["to_host"] += 1
            except OSError:
                break

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self._bus.shutdown()
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.link and os.path.islink(self.link):
            os.unlink(self.link)

    def __enter__(self) -> "SlcanPtyBridge":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    """Run emulated Pumas until interrupted: on a virtual/socketcan channel, optionally behind a pty."""
    p = argparse.ArgumentParser(prog="python -m drivers.dingo.emulator", description=__doc__.splitlines()[0])
    p.add_argument("--model", choices=["dingo-d", "dingo-o"], default="dingo-d")
    p.add_argument("--interface", default="virtual", help="python-can interface of the emulated bus")
    p.add_argument("--channel", default="rpfd-emulator", help="channel of the emulated bus (e.g. vcan0)")
    p.add_argument("--pty", metavar="LINK", help="also expose the bus as an SLCAN pty, symlinked at LINK")
    a = p.parse_args(argv)
    devices = (2, 3) if a.model == "dingo-d" else (2, 3, 4, 5)
    emu = PumaEmulator(a.channel, devices, interface=a.interface).start()
    bridge = SlcanPtyBridge(a.channel, a.interface, a.pty) if a.pty else None
    print(f"emulating {a.model} Pumas {devices} on {a.interface}:{a.channel}"
          + (f", SLCAN pty {bridge.path} -> {a.pty}" if bridge else ""), flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        if bridge:
            bridge.close()
        emu.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
