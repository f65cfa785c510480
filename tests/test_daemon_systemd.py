"""The systemd unit: notify + watchdog + restart + hardening, and systemd's own verifier when present."""

import configparser
import shutil
import subprocess
import sys
from pathlib import Path

SYSTEMD = Path(__file__).resolve().parents[1] / "systemd"


def _unit():
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str
    # systemd allows repeated keys (DeviceAllow=); keep the last for the checks, count them separately
    cp.read_string((SYSTEMD / "rpfd.service").read_text())
    return cp


def test_unit_keys():
    u = _unit()
    s = u["Service"]
    assert s["Type"] == "notify" and s["NotifyAccess"] == "main"
    assert s["WatchdogSec"] and s["Restart"] == "on-failure"
    assert s["User"] == "rpfd" and s["NoNewPrivileges"] == "yes" and s["ProtectSystem"] == "strict"
    assert "rpfd run --profile /etc/rpfd/profile.yaml" in s["ExecStart"]
    assert "AF_CAN" in s["RestrictAddressFamilies"] and "AF_UNIX" in s["RestrictAddressFamilies"]
    text = (SYSTEMD / "rpfd.service").read_text()
    assert "DeviceAllow=char-usb_device rw" in text and "DeviceAllow=/dev/ttycan0 rw" in text
    assert u["Install"]["WantedBy"] == "multi-user.target"
    assert "u rpfd" in (SYSTEMD / "rpfd.sysusers.conf").read_text()
    # OpenVINO's CPU plug-in JIT-compiles kernels: W+X memory must stay allowed
    assert s.get("MemoryDenyWriteExecute", "no") == "no"


def test_systemd_analyze_verify(tmp_path):
    exe = shutil.which("systemd-analyze")
    if exe is None:  # not a systemd machine: the key checks above still hold
        return
    unit = tmp_path / "rpfd.service"
    unit.write_text((SYSTEMD / "rpfd.service").read_text().replace("/opt/rpfd/venv/bin/rpfd",
                                                                    f"{sys.executable} -m rpfd"))
    p = subprocess.run([exe, "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
