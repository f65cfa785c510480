"""Safety: the last word on what reaches the wheels, decided every control tick.

:class:`SafetyMonitor` turns the controller's command into the command actually
sent. It sends **zero** (and calls ``driver.stop()``) when any stop condition holds:

- shutdown requested (latched: SIGTERM/SIGINT path);
- software e-stop engaged, or hardware e-stop (bridge fault 8 on every motor);
- driver error: no status, not connected, errors reported, or ``command()`` raised;
- motors not all configured (nothing moves before);
- command timeout: no fresh controller command within ``command_timeout_s``;
- stale perception: no fresh estimate (found or not) within ``perception_timeout_s``;
- a non-finite command.

Otherwise the command is clamped (a command above the limits is never sent)::

    |(vx, vy)| <= max_linear,   |wz| <= max_angular,   vy = 0 on a differential base
    |v_k - v_{k-1}| <= a_max dt,   dt = min(t_k - t_{k-1}, 0.1 s)

Stops are exempt from the acceleration clamp (zero goes out at once); after a stop the
next commands ramp up from zero.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

from rpfd.control.config import SafetyConfig
from rpfd.types import Twist

log = logging.getLogger(__name__)

_MAX_DT = 0.1


@dataclass
class SafetyDecision:
    """What was sent this tick and why."""

    twist: Twist
    stop: bool  # a stop condition held (twist is zero, driver.stop() called)
    reasons: list[str] = field(default_factory=list)
    clamped: bool = False  # the command was reduced to fit the limits


class SafetyMonitor:
    def __init__(self, cfg: SafetyConfig, base: str = "diff"):
        if base not in ("diff", "holonomic"):
            raise ValueError(f"base must be 'diff' or 'holonomic', got {base!r}")
        self.cfg, self.base = cfg, base
        self._perception_t: float | None = None
        self._soft_estop: str | None = None
        self._shutdown = False
        self._last = Twist()
        self._last_t: float | None = None
        self.last_decision: SafetyDecision | None = None
        self.counters: dict[str, int] = {}

    # ---- inputs ------------------------------------------------------------------------------
    def perception_update(self, t: float) -> None:
        """A fresh target estimate arrived (found or not), at clock time t."""
        self._perception_t = t

    def set_estop(self, engaged: bool, reason: str = "software e-stop") -> None:
        self._soft_estop = reason if engaged else None

    @property
    def estop_engaged(self) -> bool:
        return self._soft_estop is not None

    def shutdown(self) -> None:
        """Latched: every later decision is a stop."""
        self._shutdown = True

    # ---- decision ----------------------------------------------------------------------------
    def _stop_reasons(self, now: float, command: Twist | None, command_t: float | None, status) -> list[str]:
        c = self.cfg
        r: list[str] = []
        if self._shutdown:
            r.append("shutdown")
        if self._soft_estop:
            r.append(self._soft_estop)
        if status is None:
            r.append("driver error: no status")
        else:
            if not status.connected:
                r.append("driver error: not connected")
            if status.estop:
                r.append("hardware e-stop (bridge fault on every motor)")
            if not status.configured:
                r.append("motors not configured")
            r.extend(f"driver error: {e}" for e in status.errors)
        if command is None or command_t is None:
            r.append("command timeout: no command")
        elif now - command_t > c.command_timeout_s:
            r.append(f"command timeout: last command {now - command_t:.3f} s old")
        if self._perception_t is None:
            r.append("stale perception: no estimate yet")
        elif now - self._perception_t > c.perception_timeout_s:
            r.append(f"stale perception: last estimate {now - self._perception_t:.3f} s old")
        if command is not None and not all(math.isfinite(v) for v in (command.vx, command.vy, command.wz)):
            r.append(f"non-finite command {command}")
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

    def decide(self, now: float, command: Twist | None, command_t: float | None, status) -> SafetyDecision:
        """The command to send at ``now`` given the controller's command (made at ``command_t``)."""
        reasons = self._stop_reasons(now, command, command_t, status)
        if reasons:
            d = SafetyDecision(Twist(), True, reasons)
            for r in reasons:
                k = r.split(":")[0]
                self.counters[k] = self.counters.get(k, 0) + 1
        else:
            t, clamped = self._clamp(command, now)
            d = SafetyDecision(t, False, [], clamped)
        self._last, self._last_t = d.twist, now
        if self.last_decision is None or self.last_decision.reasons != d.reasons:
            if d.stop:
                log.warning("safety: stop: %s", "; ".join(d.reasons))
            elif self.last_decision is not None and self.last_decision.stop:
                log.info("safety: resuming")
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
            d = SafetyDecision(Twist(), True, [f"driver error: command failed: {e}"])
            self._last = Twist()
            self.last_decision = d
            self.counters["driver error"] = self.counters.get("driver error", 0) + 1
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
