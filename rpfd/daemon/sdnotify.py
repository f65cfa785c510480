"""systemd's sd_notify protocol over ``$NOTIFY_SOCKET``, written out (no libsystemd needed).

The protocol is one datagram per notification on a unix datagram socket whose path
is in ``$NOTIFY_SOCKET`` (a leading ``@`` means the Linux abstract namespace), the
payload being newline-separated ``KEY=VALUE`` assignments: ``READY=1``,
``WATCHDOG=1``, ``STOPPING=1``, ``STATUS=...``. With ``Type=notify`` and
``WatchdogSec=`` systemd exports ``$WATCHDOG_USEC``; keep-alives should come at
about half that period. Outside systemd every call is a no-op.
"""

from __future__ import annotations

import os
import socket


class SdNotifier:
    """Sends notifications to systemd if ``$NOTIFY_SOCKET`` is set; silent otherwise."""

    def __init__(self, env: dict[str, str] | None = None) -> None:
        env = dict(os.environ if env is None else env)
        self.address: str | None = env.get("NOTIFY_SOCKET") or None
        usec = env.get("WATCHDOG_USEC")
        pid = env.get("WATCHDOG_PID")
        # WATCHDOG_PID names the process meant to send keep-alives; another process must not.
        wd_ok = usec is not None and (pid is None or pid == str(os.getpid()))
        try:
            self.watchdog_s: float | None = int(usec) / 1e6 if wd_ok else None  # type: ignore[arg-type]
        except ValueError:
            self.watchdog_s = None
        self._sock: socket.socket | None = None
        self.errors = 0

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def _target(self) -> str | bytes:
        assert self.address is not None
        if self.address.startswith("@"):
            return b"\0" + self.address[1:].encode()
        return self.address

    def notify(self, **fields: str | int) -> bool:
        """Send ``KEY=VALUE`` lines, e.g. ``notify(READY=1, STATUS="following")``. Returns True if sent."""
        if self.address is None:
            return False
        payload = "\n".join(f"{k}={v}" for k, v in fields.items()).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(payload, self._target())
            return True
        except OSError:
            # Never let the supervisor channel take the robot down: count and carry on.
            self.errors += 1
            return False

    def ready(self, status: str = "running") -> bool:
        return self.notify(READY=1, STATUS=status)

    def watchdog(self) -> bool:
        return self.notify(WATCHDOG=1)

    def stopping(self, status: str = "stopping") -> bool:
        return self.notify(STOPPING=1, STATUS=status)

    def status(self, text: str) -> bool:
        return self.notify(STATUS=text)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
