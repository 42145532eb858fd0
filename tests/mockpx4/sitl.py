"""Test scaffolding for the subprocess tests: start ``squeeze-sim`` on free loopback ports, and forward
its emulated Motive (NatNet) poses as external vision, standing in for the app's mocap forwarding."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from squeeze_onboard.drivers.natnet_source import NatNetMocapSource
from squeeze_onboard.drivers.params import MocapParams
from squeeze_onboard.model.rotations import quat_to_euler_zyx
from squeeze_onboard.topics import MocapPose
from tests.mockpx4.helpers import wait_until

STARTUP_TIMEOUT_S = 15.0  # interpreter start + imports on a loaded 2-core CI machine
SHUTDOWN_TIMEOUT_S = 10.0
REPO_ROOT = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class SimProcess:
    proc: subprocess.Popen[str]
    info: dict[str, Any]
    log_dir: Path
    client_port: int  # where the API link sends: the client listens here

    @property
    def ground_truth_csv(self) -> Path:
        return self.log_dir / "ground_truth.csv"

    def stop(self) -> int:
        """SIGINT (as Ctrl-C) and wait; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(SHUTDOWN_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(SHUTDOWN_TIMEOUT_S)
        return int(self.proc.returncode)


@contextmanager
def squeeze_sim(tmp_path: Path, *extra: str) -> Iterator[SimProcess]:
    client_port = free_udp_port()
    info_file = tmp_path / "sim-info.json"
    log_dir = tmp_path / "log"
    cmd = [
        sys.executable,
        "-m",
        "squeeze_onboard.sim_cli",
        "--world",
        "open",
        "--no-gcs",
        "--api-port",
        "0",
        "--api-remote-port",
        str(client_port),
        "--natnet-command-port",
        "0",
        "--natnet-data-port",
        "0",
        "--info-file",
        str(info_file),
        "--log-dir",
        str(log_dir),
        "--quiet",
        *extra,
    ]
    proc = subprocess.Popen(
        cmd,
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    sim: SimProcess | None = None
    try:
        wait_until(
            lambda: info_file.exists() or proc.poll() is not None, STARTUP_TIMEOUT_S, "the sim info file"
        )
        if proc.poll() is not None:
            raise AssertionError(
                f"squeeze-sim exited with {proc.returncode}: {proc.stderr.read() if proc.stderr else ''}"
            )
        sim = SimProcess(proc, json.loads(info_file.read_text()), log_dir, client_port)
        yield sim
    finally:
        if sim is not None:
            sim.stop()
        elif proc.poll() is None:
            proc.kill()
            proc.wait(SHUTDOWN_TIMEOUT_S)


class VisionBridge:
    """Latest Motive pose (from the sim's NatNet server, parsed by the app's NatNet driver), NED."""

    def __init__(self, natnet_info: dict[str, Any]) -> None:
        params = MocapParams(
            server_address=natnet_info["server_address"],
            command_port=natnet_info["command_port"],
            data_port=natnet_info["data_port"],
            rigid_body_name="",
            rigid_body_id=natnet_info["rigid_body_id"],
            poll_interval_s=0.02,
        )
        self._source = NatNetMocapSource(params)
        self._lock = threading.Lock()
        self._latest: MocapPose | None = None
        self.frames = 0

    def _on_pose(self, pose: MocapPose) -> None:
        with self._lock:
            self._latest = pose
            self.frames += 1

    def __enter__(self) -> VisionBridge:
        self._source.start(self._on_pose)
        return self

    def __exit__(self, *exc: object) -> None:
        self._source.stop()

    def latest(self) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
        """(position NED [m], (roll, pitch, yaw) [rad]) of the newest tracked frame, or None."""
        with self._lock:
            pose = self._latest
        if pose is None or not pose.tracking_valid:
            return None
        rpy = quat_to_euler_zyx(pose.quat_ned_frd_wxyz)  # type: ignore[arg-type]
        return pose.position_ned_m, rpy


def read_truth(csv_path: Path) -> list[dict[str, float]]:
    import csv

    with csv_path.open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def min_distance_to(rows: list[dict[str, float]], north: float, east: float, down: float) -> float:
    return min(math.dist((r["north_m"], r["east_m"], r["down_m"]), (north, east, down)) for r in rows)
