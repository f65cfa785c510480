"""The drivers' own command watchdog: hold the last twist, ramp it to zero when commands stop.

With the last command ``q`` received at ``t_c`` and timeout ``T``, the twist applied
at time ``t`` is ``q`` while ``t - t_c <= T``; after that the linear speed
``|(vx, vy)|`` (direction kept) and ``|wz|`` each shrink at their deceleration::

    |v|(t) = max(0, |v| - a_lin (t - t_c - T)),   |w|(t) = max(0, |w| - a_ang (t - t_c - T))
"""

from __future__ import annotations

import math
import threading

from rpfd.types import Twist


class CommandHold:
    def __init__(self, timeout_s: float, decel_lin: float, decel_ang: float):
        self.timeout_s, self.decel_lin, self.decel_ang = timeout_s, decel_lin, decel_ang
        self._lock = threading.Lock()
        self._twist = Twist()
        self._t: float | None = None
        self.timeouts = 0  # how many times the watchdog fired
        self._timed_out = False

    def set(self, twist: Twist, now: float) -> None:
        with self._lock:
            self._twist, self._t, self._timed_out = Twist(twist.vx, twist.vy, twist.wz), now, False

    def zero(self, now: float) -> None:
        """Forget the held command (stop, e-stop, reconfiguration): zero until a new command comes."""
        self.set(Twist(), now)

    def timed_out(self, now: float) -> bool:
        with self._lock:
            return self._t is None or now - self._t > self.timeout_s

    def current(self, now: float) -> Twist:
        with self._lock:
            q, t = self._twist, self._t
            if t is None:
                return Twist()
            late = now - t - self.timeout_s
            if late <= 0.0:
                return Twist(q.vx, q.vy, q.wz)
            if not self._timed_out and (q.vx or q.vy or q.wz):
                self.timeouts += 1
            self._timed_out = True
        v = math.hypot(q.vx, q.vy)
        v_new = max(0.0, v - self.decel_lin * late)
        s = v_new / v if v > 0 else 0.0
        w_new = max(0.0, abs(q.wz) - self.decel_ang * late)
        return Twist(q.vx * s, q.vy * s, math.copysign(w_new, q.wz) if w_new else 0.0)
