"""sd_notify over $NOTIFY_SOCKET, unit and through a real `rpfd run` subprocess (READY, WATCHDOG, STOPPING)."""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from rpfd.daemon.sdnotify import SdNotifier
from rpfd.mcaplog import LogReader


@pytest.fixture
def notify_socket(tmp_path):
    path = str(tmp_path / "notify.sock")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.settimeout(0.5)
    yield path, s
    s.close()


def _recv_all(s, until=None, timeout=20.0):
    msgs = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            msgs.append(s.recv(4096).decode())
        except socket.timeout:
            continue
        if until is not None and until in msgs[-1]:
            break
    return msgs


def test_protocol_datagrams(notify_socket):
    path, s = notify_socket
    n = SdNotifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert n.enabled and n.watchdog_s == 2.0
    assert n.ready("following")
    assert n.watchdog()
    assert n.stopping()
    got = [s.recv(4096).decode() for _ in range(3)]
    assert got[0].split("\n") == ["READY=1", "STATUS=following"]
    assert got[1] == "WATCHDOG=1"
    assert got[2].startswith("STOPPING=1")
    n.close()


def test_abstract_namespace_socket():
    name = f"rpfd-test-{os.getpid()}"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind("\0" + name)
    s.settimeout(1.0)
    try:
        n = SdNotifier({"NOTIFY_SOCKET": "@" + name})
        assert n.ready()
        assert s.recv(4096).startswith(b"READY=1")
    finally:
        s.close()


def test_outside_systemd_is_a_no_op():
    n = SdNotifier({})
    assert not n.enabled and n.watchdog_s is None
    assert n.ready() is False and n.watchdog() is False


def test_watchdog_pid_of_another_process_disables_keepalives():
    n = SdNotifier({"NOTIFY_SOCKET": "/nonexistent", "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"})
    assert n.watchdog_s is None


def test_unreachable_socket_does_not_raise(tmp_path):
    n = SdNotifier({"NOTIFY_SOCKET": str(tmp_path / "nobody-listens")})
    assert n.ready() is False and n.errors == 1


def test_daemon_subprocess_ready_watchdog_stopping_and_sigterm(notify_socket, tmp_path):
    path, s = notify_socket
    env = dict(os.environ, NOTIFY_SOCKET=path, WATCHDOG_USEC="400000")
    env.pop("WATCHDOG_PID", None)
    cmd = [sys.executable, "-m", "rpfd", "run", "--realtime", "--duration", "60", "--log-dir", str(tmp_path / "logs")]
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        msgs = _recv_all(s, until="READY=1", timeout=60.0)
        assert any(m.startswith("READY=1") for m in msgs), msgs
        msgs += _recv_all(s, timeout=1.5)
        assert any(m == "WATCHDOG=1" for m in msgs)  # at least every 0.2 s while the control loop runs
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    msgs += _recv_all(s, timeout=0.5)
    assert p.returncode == 0, err
    assert any(m.startswith("STOPPING=1") for m in msgs)
    assert "SIGTERM" in out
    logs = sorted((tmp_path / "logs").glob("*.mcap"))
    assert logs and LogReader(logs[0]).check().complete
