"""The systemd unit's hardening (systemd-analyze security) and its IP allow-list from the config."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.runtime.config import load_app_config
from squeeze_onboard.runtime.netpolicy import allowed_networks, dropin, main

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "squeeze-onboard.service"
CONFIG = ROOT / "config" / "squeeze.yaml"
MAX_EXPOSURE = 2.0  # issue 24: from 3.6


def _directives() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in UNIT.read_text().splitlines():
        if "=" in line and not line.startswith("#"):
            key, value = line.split("=", 1)
            out.setdefault(key, []).append(value)
    return out


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")
def test_systemd_analyze_security_exposure_is_at_most_2() -> None:
    proc = subprocess.run(["systemd-analyze", "security", "--offline=true", "--no-pager", str(UNIT)],
                          capture_output=True, text=True, timeout=60, check=False)
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", proc.stdout)
    assert match is not None, proc.stdout + proc.stderr
    assert float(match.group(1)) <= MAX_EXPOSURE, proc.stdout


def test_the_hardening_keeps_serial_udp_and_sd_notify() -> None:
    d = _directives()
    assert {"char-ttyS rw", "char-ttyACM rw", "char-ttyUSB rw"} <= set(d["DeviceAllow"])
    assert d.get("PrivateDevices", ["no"]) == ["no"]  # yes would hide the serial ports
    families = d["RestrictAddressFamilies"][0].split()
    assert {"AF_INET", "AF_UNIX"} <= set(families)  # UDP links, sd_notify
    assert d["IPAddressDeny"] == ["any"] and d["IPAddressAllow"] == ["localhost"]
    assert d["SystemCallErrorNumber"] == ["EPERM"]  # a filtered call fails, it does not kill the app
    assert "dialout" in d["SupplementaryGroups"][0]


def test_the_allow_list_names_the_mocap_server_and_the_ground_station() -> None:
    config = load_app_config(CONFIG, ["mocap.server_address=192.168.1.10", "mocap.multicast=true",
                                      "link.gcs_forward_url=udpout://10.0.0.5:14550"])
    assert allowed_networks(config, ["192.168.10.0/24", "192.168.1.10"]) == [
        "192.168.1.10/32", "239.255.42.99/32", "10.0.0.5/32", "192.168.10.0/24"]
    text = dropin(config, "squeeze.yaml")
    assert "[Service]\n" in text and "IPAddressAllow=10.0.0.5/32\n" in text


def test_the_default_config_needs_loopback_only() -> None:
    config = load_app_config(CONFIG)
    assert config.link.url.startswith("udpin://127.0.0.1:")  # no 0.0.0.0 unless the config says so
    assert allowed_networks(config) == []


def test_a_bad_network_is_refused_with_its_source(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ConfigError, match="SQUEEZE_ALLOW_NETWORKS: 'lab' is not an IP"):
        allowed_networks(load_app_config(CONFIG), ["lab"])
    assert main([str(CONFIG), "10.1.0.0/16 lab"]) == 2
    assert "lab" in capsys.readouterr().err
