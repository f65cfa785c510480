"""``mock`` backend: the base's kinematics integrated in software, no hardware.

Each wheel follows its set point through a first-order lag (time constant tau,
discretised exactly: ``w += (w* - w)(1 - exp(-dt/tau))``); commands may be delayed
(latency) and the measured wheel speeds noisy (seeded). The true pose integrates the
true wheel speeds, the odometry the measured ones (:func:`drivers.kinematics.integrate_pose`).

Fault injection for tests: :meth:`inject_fault` (fault bits on a wheel),
:meth:`set_estop` (bridge fault on every wheel, as the Dingo's hardware e-stop),
:meth:`fail` (a driver error: commands raise :class:`DriverError`), :meth:`set_unconfigured`.
With ``mock.realtime`` false the simulation moves only by :meth:`advance` (closed-loop
simulations at their own clock); otherwise every call advances it to ``time.monotonic()``.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np

from drivers.base import Driver, DriverError, DriverStatus, WheelStatus
from drivers.config import DriverConfig
from drivers.hold import CommandHold
from drivers.kinematics import integrate_pose
from rpfd.types import Odometry, Pose2D, Twist

_FAULT_BITS = {1: "current", 2: "temperature", 4: "bus_voltage", 8: "bridge", 0x10: "comm"}


def fault_names(bits: int) -> tuple[str, ...]:
    return tuple(n for b, n in _FAULT_BITS.items() if bits & b)


class MockDriver(Driver):
    def __init__(self, cfg: DriverConfig | None = None):
        self.cfg = cfg or DriverConfig(name="mock")
        self.kin = self.cfg.kinematics()
        self.base = self.cfg.base
        m = self.cfg.mock
        self._rng = np.random.default_rng(m.seed)
        self._lock = threading.RLock()
        self._hold = CommandHold(self.cfg.command_timeout_s, self.cfg.timeout_decel_mps2,
                                 self.cfg.timeout_decel_radps2)
        n = len(self.kin.wheel_names)
        self._w = np.zeros(n)  # true wheel speeds
        self._w_meas = np.zeros(n)
        self._wheel_pos = np.zeros(n)
        self._faults = np.zeros(n, dtype=int)
        self._pending: deque[tuple[float, Twist]] = deque()
        self._t = 0.0 if not m.realtime else time.monotonic()
        self._connected = False
        self._configured = False
        self._closed = False
        self._error: str | None = None
        self.true_pose = Pose2D()
        self._odom_pose = Pose2D()
        self.commands = 0
        self.sent: list[tuple[float, np.ndarray]] = []  # (time, wheel set points) actually applied, for tests
        self.keep_sent = False

    # ---- clock ---------------------------------------------------------------------------
    def _now(self) -> float:
        return self._t

    def _sync(self) -> None:
        if self.cfg.mock.realtime:
            now = time.monotonic()
            if now > self._t:
                self.advance(now - self._t)

    # ---- Driver API ----------------------------------------------------------------------
    def connect(self) -> None:
        with self._lock:
            if self._closed:
                raise DriverError("mock driver: connect() after close()")
            self._sync()
            self._connected = True
            self._configured = True
            self._hold.zero(self._t)

    def command(self, twist: Twist) -> None:
        with self._lock:
            self._sync()
            if self._error:
                raise DriverError(f"mock driver: {self._error}")
            if not self._connected:
                raise DriverError("mock driver: command() before connect()")
            if not all(math.isfinite(v) for v in (twist.vx, twist.vy, twist.wz)):
                raise DriverError(f"mock driver: non-finite command {twist}")
            self.commands += 1
            self._pending.append((self._t + self.cfg.mock.latency_s, Twist(twist.vx, twist.vy, twist.wz)))
            self._apply_pending()

    def odometry(self) -> Odometry:
        with self._lock:
            self._sync()
            return Odometry(t=self._t, pose=Pose2D(self._odom_pose.x, self._odom_pose.y, self._odom_pose.yaw),
                            twist=self.kin.body_twist(self._w_meas))

    def status(self) -> DriverStatus:
        with self._lock:
            self._sync()
            wheels = [
                WheelStatus(name=n, can_id=None, speed_rads=float(self._w_meas[i]),
                            position_rad=float(self._wheel_pos[i]), current_a=abs(float(self._w[i])) * 0.05,
                            temperature_c=30.0, bus_voltage_v=29.0, duty=float(self._w[i]) / 60.0,
                            faults=int(self._faults[i]), fault_names=fault_names(int(self._faults[i])),
                            configured=self._configured, mode=2 if self._configured else None, age_s=0.0)
                for i, n in enumerate(self.kin.wheel_names)
            ]
            estop = bool(np.all(self._faults & 8))
            errors = []
            if self._error:
                errors.append(self._error)
            for w in wheels:
                if w.faults and not estop:
                    errors.append(f"wheel {w.name}: fault {', '.join(w.fault_names)}")
            return DriverStatus(t=self._t, connected=self._connected and not self._closed,
                                configured=self._configured, estop=estop, wheels=wheels, errors=errors,
                                counters={"commands": self.commands, "timeouts": self._hold.timeouts})

    def stop(self) -> None:
        try:
            with self._lock:
                self._pending.clear()
                self._hold.zero(self._t)
        except Exception:  # stop() never raises
            pass

    def close(self) -> None:
        try:
            self.stop()
        except Exception:  # close() releases the driver whatever stop() did
            pass
        with self._lock:
            self._connected = False
            self._closed = True

    # ---- simulation ----------------------------------------------------------------------
    def _apply_pending(self) -> None:
        while self._pending and self._pending[0][0] <= self._t + 1e-12:
            _, q = self._pending.popleft()
            self._hold.set(q, self._t)

    def advance(self, dt: float) -> None:
        """Move the simulated base forward by dt seconds (1 ms sub-steps at most)."""
        with self._lock:
            steps = max(1, int(math.ceil(dt / 0.001)))
            h = dt / steps
            tau = self.cfg.mock.wheel_tau_s
            alpha = 1.0 if tau <= 0 else 1.0 - math.exp(-h / tau)
            for _ in range(steps):
                self._t += h
                self._apply_pending()
                drive = self._connected and self._configured and not self._faults.any() and not self._error
                if drive:
                    target = self.kin.limit_wheels(self.kin.wheel_speeds(self._hold.current(self._t)),
                                                   self.cfg.max_wheel_speed_rads)
                else:
                    target = np.zeros_like(self._w)
                    self._hold.zero(self._t)  # a faulted base does not resume an old command by itself
                if self.keep_sent:
                    self.sent.append((self._t, target.copy()))
                self._w += (target - self._w) * alpha
                noise = self.cfg.mock.speed_noise_std
                self._w_meas = self._w + (self._rng.normal(0.0, noise, self._w.shape) if noise > 0 else 0.0)
                self._wheel_pos += self._w_meas * h
                self.true_pose = integrate_pose(self.true_pose, self.kin.body_twist(self._w), h)
                self._odom_pose = integrate_pose(self._odom_pose, self.kin.body_twist(self._w_meas), h)

    def wheel_speeds(self) -> np.ndarray:
        """True wheel speeds, rad/s (tests)."""
        with self._lock:
            self._sync()
            return self._w.copy()

    # ---- fault injection -----------------------------------------------------------------
    def inject_fault(self, bits: int, wheel: int | None = None) -> None:
        with self._lock:
            if wheel is None:
                self._faults[:] = bits
            else:
                self._faults[wheel] = bits

    def set_estop(self, engaged: bool) -> None:
        with self._lock:
            if engaged:
                self._faults |= 8
            else:
                self._faults &= ~8

    def fail(self, message: str | None) -> None:
        """Put the driver in error (message) or clear it (None)."""
        with self._lock:
            self._error = message

    def set_unconfigured(self, unconfigured: bool = True) -> None:
        with self._lock:
            self._configured = not unconfigured
