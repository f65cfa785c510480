"""Safety: the last word on what reaches the wheels, decided every control tick.

:class:`SafetyMonitor` turns the controller's command into the command actually
sent. It sends **zero** (and calls ``driver.stop()``) when any stop condition holds:

- shutdown requested (latched: SIGTERM/SIGINT path);
- software e-stop engaged, or hardware e-stop (bridge fault 8 on every motor);
- driver error: no status, not connected, errors reported, or ``command()`` raised;
- motors not all configured (nothing moves before);
- command timeout: no fresh controller command within ``command_timeout_s``;
- stale perception: no fresh estimate (found or not) within ``perception_timeout_s``;
- stale depth: depth images had arrived (the close-range path on) and none within ``depth_timeout_s``,
  or the source promises depth (:meth:`SafetyMonitor.expect_depth`) and none came within it of the first
  frame: the depth stop cannot see what the camera's detector misses;
- a non-finite command.

Otherwise the command is clamped (a command above the limits is never sent)::

    |(vx, vy)| <= max_linear,   |wz| <= max_angular,   vy = 0 on a differential base
    |v_k - v_{k-1}| <= a_max dt,   dt = min(t_k - t_{k-1}, 0.1 s)

Stops are exempt from the acceleration clamp (zero goes out at once); after a stop the
next commands ramp up from zero.

Logging: a stop reason that appears is logged once (reasons are compared with their decimals
masked, so a growing age is not a new reason). The expected start-up conditions go at INFO:
no estimate yet, no command yet, motors not (yet) configured or driver not (yet) connected
before the driver was ever ready, and a requested shutdown. Real faults go at WARNING: driver
errors, e-stops, stale perception after estimates had arrived, stale depth, a command timeout, a
driver that stopped being ready, a non-finite command; each reason at most once per
``WARN_INTERVAL_S`` (repeats within it at DEBUG, counted in the next warning). Resuming is INFO.
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from enum import Enum

from rpfd.control.config import SafetyConfig
from rpfd.types import Twist

log = logging.getLogger(__name__)

_MAX_DT = 0.1
WARN_INTERVAL_S = 5.0  # the same fault is warned about at most this often (clock seconds)
_AGE = re.compile(r"\d+\.\d+")  # ages and times in a reason ("last estimate 0.312 s old")


class StopKind(str, Enum):
    """The stop conditions (module docstring); the value is the reason's text and its counter's key."""

    SHUTDOWN = "shutdown"
    SOFTWARE_ESTOP = "software e-stop"
    HARDWARE_ESTOP = "hardware e-stop (bridge fault on every motor)"
    DRIVER_ERROR = "driver error"
    MOTORS_NOT_CONFIGURED = "motors not configured"
    COMMAND_TIMEOUT = "command timeout"
    STALE_PERCEPTION = "stale perception"
    STALE_DEPTH = "stale depth"
    NON_FINITE_COMMAND = "non-finite command"


# How the detail follows the kind in the text (default ": "): "software e-stop (operator command)".
_DETAIL_FORMAT = {StopKind.SOFTWARE_ESTOP: "{} ({})", StopKind.NON_FINITE_COMMAND: "{} {}"}


class StopReason(str):
    """One stop condition that held: its ``kind`` and ``detail``; as a string, the text logged and reported.

    Code decides on ``kind``; the text (``driver error: not connected``) is for people.
    """

    def __new__(cls, kind: StopKind, detail: str = "") -> "StopReason":
        text = _DETAIL_FORMAT.get(kind, "{}: {}").format(kind.value, detail) if detail else kind.value
        self = super().__new__(cls, text)
        self.kind, self.detail = kind, detail
        return self

    def __getnewargs__(self) -> tuple[StopKind, str]:  # copy / pickle
        return self.kind, self.detail

    def __repr__(self) -> str:
        return f"StopReason({self.kind.name}, {self.detail!r})"


# The expected start-up conditions (logged at INFO, see the module docstring).
NO_ESTIMATE_YET = StopReason(StopKind.STALE_PERCEPTION, "no estimate yet")
NO_COMMAND = StopReason(StopKind.COMMAND_TIMEOUT, "no command")
NOT_CONNECTED = StopReason(StopKind.DRIVER_ERROR, "not connected")


def _reason_key(reason: StopReason) -> str:
    """A stop reason with its decimals masked: ``last estimate 0.312 s old`` stays one reason as it ages."""
    return _AGE.sub("#", reason)


@dataclass
class SafetyDecision:
    """What was sent this tick and why."""

    twist: Twist
    stop: bool  # a stop condition held (twist is zero, driver.stop() called)
    reasons: list[StopReason] = field(default_factory=list)
    clamped: bool = False  # the command was reduced to fit the limits


class SafetyMonitor:
    def __init__(self, cfg: SafetyConfig, base: str = "diff"):
        if base not in ("diff", "holonomic"):
            raise ValueError(f"base must be 'diff' or 'holonomic', got {base!r}")
        self.cfg, self.base = cfg, base
        self._perception_t: float | None = None
        self._depth_t: float | None = None  # the last frame that brought a depth image (None: no depth yet)
        self._depth_expected_t: float | None = None  # depth promised from then on (expect_depth), None: not
        self._soft_estop: StopReason | None = None
        self._shutdown = False
        self._last = Twist()
        self._last_t: float | None = None
        self.last_decision: SafetyDecision | None = None
        self.counters: dict[str, int] = {}
        self._active: set[str] = set()  # masked reasons of the last decision
        self._driver_ready_once = False  # the driver has been connected and configured at least once
        self._command_once = False  # a controller command has arrived at least once
        self._warned: dict[str, float] = {}  # masked reason -> clock time of its last WARNING
        self._suppressed: dict[str, int] = {}  # masked reason -> repeats not warned about since

    # ---- inputs ------------------------------------------------------------------------------
    def perception_update(self, t: float) -> None:
        """A fresh target estimate arrived (found or not), at clock time t."""
        self._perception_t = t

    def depth_update(self, t: float) -> None:
        """A frame with its depth image was handled, at clock time t (arms the stale-depth stop)."""
        self._depth_t = t

    def expect_depth(self, t: float) -> None:
        """The source promises depth images and the close-range path uses them: arm the stale-depth stop at
        clock time t (the first frame) before any depth image came, so that a depth stream that never starts
        stops the wheels too. Later calls keep the first t."""
        if self._depth_expected_t is None:
            self._depth_expected_t = t

    def set_estop(self, engaged: bool, detail: str = "") -> None:
        """Engage (``detail``: who, e.g. "operator command") or release the software e-stop."""
        self._soft_estop = StopReason(StopKind.SOFTWARE_ESTOP, detail) if engaged else None

    @property
    def estop_engaged(self) -> bool:
        return self._soft_estop is not None

    def shutdown(self) -> None:
        """Latched: every later decision is a stop."""
        self._shutdown = True

    # ---- decision ----------------------------------------------------------------------------
    def _stop_reasons(self, now: float, command: Twist | None, command_t: float | None, status) -> list[StopReason]:
        c = self.cfg
        r: list[StopReason] = []
        if self._shutdown:
            r.append(StopReason(StopKind.SHUTDOWN))
        if self._soft_estop:
            r.append(self._soft_estop)
        if status is None:
            r.append(StopReason(StopKind.DRIVER_ERROR, "no status"))
        else:
            if not status.connected:
                r.append(NOT_CONNECTED)
            if status.estop:
                r.append(StopReason(StopKind.HARDWARE_ESTOP))
            if not status.configured:
                r.append(StopReason(StopKind.MOTORS_NOT_CONFIGURED))
            r.extend(StopReason(StopKind.DRIVER_ERROR, str(e)) for e in status.errors)
        if command is None or command_t is None:
            r.append(NO_COMMAND)
        elif now - command_t > c.command_timeout_s:
            r.append(StopReason(StopKind.COMMAND_TIMEOUT, f"last command {now - command_t:.3f} s old"))
        if self._perception_t is None:
            r.append(NO_ESTIMATE_YET)
        elif now - self._perception_t > c.perception_timeout_s:
            r.append(StopReason(StopKind.STALE_PERCEPTION, f"last estimate {now - self._perception_t:.3f} s old"))
        if c.depth_timeout_s is not None:
            if self._depth_t is not None:
                if now - self._depth_t > c.depth_timeout_s:
                    r.append(StopReason(StopKind.STALE_DEPTH, f"last depth image {now - self._depth_t:.3f} s old"))
            elif self._depth_expected_t is not None and now - self._depth_expected_t > c.depth_timeout_s:
                r.append(StopReason(StopKind.STALE_DEPTH,
                                    f"no depth image since start, {now - self._depth_expected_t:.3f} s"))
        if command is not None and not all(math.isfinite(v) for v in (command.vx, command.vy, command.wz)):
            r.append(StopReason(StopKind.NON_FINITE_COMMAND, str(command)))
        return r

    def _clamp(self, cmd: Twist, now: float) -> tuple[Twist, bool]:
        c = self.cfg
        vx, vy, wz = cmd.vx, (cmd.vy if (self.base == "holonomic" and c.holonomic_lateral) else 0.0), cmd.wz
        clamped = vy != cmd.vy
        # velocity limits
        n = math.hypot(vx, vy)
        if n > c.max_linear_mps:
            s = c.max_linear_mps / n
            vx, vy, clamped = vx * s, vy * s, True
        if abs(wz) > c.max_angular_rads:
            wz, clamped = math.copysign(c.max_angular_rads, wz), True
        # acceleration limits relative to what was sent last
        dt = _MAX_DT if self._last_t is None else min(max(now - self._last_t, 0.0), _MAX_DT)
        dvx, dvy = vx - self._last.vx, vy - self._last.vy
        dn = math.hypot(dvx, dvy)
        lim = c.max_linear_accel_mps2 * dt
        if dn > lim:
            s = lim / dn
            vx, vy, clamped = self._last.vx + dvx * s, self._last.vy + dvy * s, True
        dw = wz - self._last.wz
        lim_w = c.max_angular_accel_rads2 * dt
        if abs(dw) > lim_w:
            wz, clamped = self._last.wz + math.copysign(lim_w, dw), True
        # rounding must never push a component over its limit
        n = math.hypot(vx, vy)
        if n > c.max_linear_mps:
            vx, vy = vx * (c.max_linear_mps / n) * (1 - 1e-12), vy * (c.max_linear_mps / n) * (1 - 1e-12)
        wz = max(-c.max_angular_rads, min(c.max_angular_rads, wz))
        return Twist(vx, vy, wz), clamped

    def _startup(self, reason: StopReason) -> bool:
        """An expected condition while the daemon comes up (INFO), not a fault (WARNING)."""
        if reason.kind is StopKind.SHUTDOWN or reason == NO_ESTIMATE_YET:
            return True
        if reason == NO_COMMAND:
            return not self._command_once
        if reason.kind is StopKind.MOTORS_NOT_CONFIGURED or reason == NOT_CONNECTED:
            return not self._driver_ready_once
        return False

    def _count(self, reasons: list[StopReason]) -> None:
        for r in reasons:
            self.counters[r.kind.value] = self.counters.get(r.kind.value, 0) + 1

    def _log_changes(self, now: float, d: SafetyDecision) -> None:
        keys = {_reason_key(r): r for r in d.reasons}
        for k, r in keys.items():
            if k in self._active:
                continue
            if self._startup(r):
                log.info("safety: stopped: %s", r)
                continue
            last = self._warned.get(k)
            if last is not None and 0.0 <= now - last < WARN_INTERVAL_S:
                self._suppressed[k] = self._suppressed.get(k, 0) + 1
                log.debug("safety: stop: %s (repeat, not warned)", r)
                continue
            n = self._suppressed.pop(k, 0)
            log.warning("safety: stop: %s%s", r, f" (and {n} more time(s) in the last {now - last:.0f} s)"
                        if n and last is not None else "")
            self._warned[k] = now
        if self._active and not keys:
            log.info("safety: resuming")
        self._active = set(keys)

    def decide(self, now: float, command: Twist | None, command_t: float | None, status) -> SafetyDecision:
        """The command to send at ``now`` given the controller's command (made at ``command_t``)."""
        reasons = self._stop_reasons(now, command, command_t, status)
        if status is not None and status.connected and status.configured:
            self._driver_ready_once = True
        if command is not None and command_t is not None:
            self._command_once = True
        if reasons:
            d = SafetyDecision(Twist(), True, reasons)
            self._count(reasons)
        else:
            t, clamped = self._clamp(command, now)
            d = SafetyDecision(t, False, [], clamped)
        self._last, self._last_t = d.twist, now
        self._log_changes(now, d)
        self.last_decision = d
        return d

    def tick(self, driver, now: float, command: Twist | None, command_t: float | None) -> SafetyDecision:
        """decide() with the driver's status, then send: ``driver.stop()`` on a stop, else ``command()``.

        A driver that raises turns the tick into a stop (``driver.stop()`` is called); the
        exception does not propagate: the next tick tries again.
        """
        try:
            status = driver.status()
        except Exception as e:
            status = None
            log.error("safety: driver.status() failed: %s", e)
        d = self.decide(now, command, command_t, status)
        if d.stop:
            driver.stop()
            return d
        try:
            driver.command(d.twist)
        except Exception as e:
            driver.stop()
            d = SafetyDecision(Twist(), True, [StopReason(StopKind.DRIVER_ERROR, f"command failed: {e}")])
            self._last = Twist()
            self.last_decision = d
            self._active = {_reason_key(r) for r in d.reasons}
            self._count(d.reasons)
            log.error("safety: driver.command() failed, wheels stopped: %s", e)
        return d


def stop_and_close(driver) -> None:
    """The shutdown path (SIGTERM/SIGINT, fatal error): wheels to zero, then release the driver.

    Works from any driver state and never raises.
    """
    for step in (driver.stop, driver.close):
        try:
            step()
        except Exception as e:  # a failing stop must not prevent the close, nor the close the exit
            log.error("shutdown: %s failed: %s", getattr(step, "__name__", step), e)
