"""The systemd unit and tools/install-service --dry-run."""

from __future__ import annotations

import configparser
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "squeeze-onboard.service"
INSTALL_TIMEOUT_S = 30.0


def unit() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read_string(UNIT.read_text())
    return parser


def test_unit_is_a_watchdogged_notify_service_with_hardening() -> None:
    svc = unit()["Service"]
    assert svc["Type"] == "notify" and svc["WatchdogSec"] and svc["Restart"] == "on-failure"
    assert "kill -HUP $MAINPID" in svc["ExecReload"]
    assert svc["User"] == "squeeze" and "dialout" in svc["SupplementaryGroups"]
    for key in ("NoNewPrivileges", "PrivateTmp", "ProtectHome"):
        assert svc[key] == "yes", key
    assert svc["ProtectSystem"] == "strict"
    assert " run --config /etc/squeeze-onboard/squeeze.yaml" in svc["ExecStart"]


def test_install_service_dry_run_prints_every_step_and_changes_nothing(tmp_path: Path) -> None:
    env = {
        **os.environ,
        "SQUEEZE_PREFIX": str(tmp_path / "opt"),
        "SQUEEZE_CONF_DIR": str(tmp_path / "etc"),
        "SQUEEZE_UNIT_DIR": str(tmp_path / "units"),
    }
    out = subprocess.run(
        [str(ROOT / "tools" / "install-service"), "--dry-run"],
        env=env,
        capture_output=True,
        text=True,
        timeout=INSTALL_TIMEOUT_S,
        check=True,
    ).stdout
    assert "useradd --system" in out or "user squeeze exists" in out
    assert f"venv {tmp_path / 'opt'}/venv" in out
    assert f"{tmp_path / 'etc'}/squeeze.yaml" in out
    assert f"squeeze-onboard.service {tmp_path / 'units'}/squeeze-onboard.service" in out
    assert "systemctl enable squeeze-onboard.service" in out
    assert not (tmp_path / "opt").exists() and not (tmp_path / "etc").exists()


def test_install_service_rejects_unknown_options() -> None:
    result = subprocess.run(
        [str(ROOT / "tools" / "install-service"), "--force"],
        capture_output=True,
        text=True,
        timeout=INSTALL_TIMEOUT_S,
    )
    assert result.returncode == 2 and "unknown option '--force'" in result.stderr


def test_the_config_reference_in_docs_app_md_matches_the_dataclasses() -> None:
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "config_reference.py"),
            "--check",
            str(ROOT / "docs" / "APP.md"),
        ],
        capture_output=True,
        text=True,
        timeout=INSTALL_TIMEOUT_S,
    )
    assert result.returncode == 0, result.stderr
