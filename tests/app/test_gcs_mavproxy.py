"""A real ground station: MAVProxy (the registry's, driven through its command line on stdin) on the mock
autopilot's GCS port and through the app's GCS forwarding (``link.gcs_forward_url``).

MAVProxy reads the parameters, shows the mode and the position, and sends the mode change a pilot taking
over sends; the app yields (no setpoint and no mode request after it, counted on the wire between the app
and the mock by ``WireTap``) and its exit status and verdict say the pilot took over. MAVProxy 1.8.75's
``mode NAME`` cannot set a PX4 mode (it hands PX4's (base, main, sub) tuple where a number belongs:
"required argument is not a float"; checked with pymavlink 2.4.50), so the mode change is sent as a pilot
with MAVProxy sends it by hand: ``long DO_SET_MODE 1 MAIN SUB``. The pilot lands (AUTO_LAND): Hold needs
a global position, which PX4 indoors on vision alone does not have (it answers ACCEPTED and stays in
OFFBOARD).

The flight is on the wall clock (``lockstep=False``): MAVProxy is a wall-clock peer.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import math
import os
import re
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from squeeze_onboard.demo.launcher import _stop, reserved_udp_port, start_sim
from squeeze_onboard.runtime.latch import ExitCode
from tests.app.test_e2e import launch

pytestmark = [pytest.mark.integration, pytest.mark.slow]

CONNECT_TIMEOUT_S = 30.0  # MAVProxy's start-up (module imports) and the first heartbeat
ANSWER_TIMEOUT_S = 15.0  # a parameter, a status line, a mode change showing in the heartbeat
LANDING_TIMEOUT_S = 40.0
# PX4 custom modes (px4_custom_mode.h): POSCTL = 3; AUTO = 4 with the sub modes LOITER (Hold) = 3 and
# LAND = 6; OFFBOARD = 6
SET_POSCTL = "long DO_SET_MODE 1 3 0"
SET_HOLD = "long DO_SET_MODE 1 4 3"
SET_LAND = "long DO_SET_MODE 1 4 6"
PX4_MAIN_MODE_OFFBOARD = 6
GCS_SYSTEM_ID = 255  # MAVProxy's --source-system
# The app reads the heartbeat the tap relayed and stops within one mission poll (20 ms); this bounds the
# relay, the app's loop and the host's scheduling with two busy cores between the two.
YIELD_WINDOW_S = 0.5
SETPOINT_MSG_IDS = frozenset(
    {mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET}
)
# What would fight a pilot: a mode change of any kind (SET_MODE, DO_SET_MODE, the NAV commands that
# switch mode), an arm or disarm
MODE_REQUEST_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_DO_SET_MODE,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_DO_REPOSITION,
        mavlink.MAV_CMD_MISSION_START,
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    }
)
NUMBER = r"(-?\d+(?:\.\d+)?(?:e[-+]?\d+)?)"


class MavProxy:
    """``mavproxy.py --master URL`` with a pipe for stdin; ``expect`` waits for a line of its output."""

    def __init__(self, master: str, log_path: Path, modules: str = "param,mode,cmdlong") -> None:
        cmd = [
            sys.executable,
            "-m",
            "MAVProxy.mavproxy",
            f"--master={master}",
            "--no-state",
            f"--default-modules={modules}",
            "--target-system=1",
            "--source-system=255",
        ]
        self.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=log_path.parent,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        self.lines: list[str] = []
        self._seen = 0
        self._changed = threading.Condition()
        self._log = log_path.open("w")
        threading.Thread(target=self._read, daemon=True, name="mavproxy-out").start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._log.write(line)
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(
        self, pattern: str, timeout_s: float = ANSWER_TIMEOUT_S, *, anywhere: bool = False
    ) -> re.Match[str]:
        """The first line matching ``pattern`` after the last one ``expect`` returned (``anywhere``: in
        all its output so far or to come, the mark unmoved: for lines whose order varies)."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                for i in range(0 if anywhere else self._seen, len(self.lines)):
                    match = regex.search(self.lines[i])
                    if match:
                        self._seen = self._seen if anywhere else i + 1
                        return match
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    tail = "\n".join(self.lines[-40:])
                    raise AssertionError(f"MAVProxy never printed /{pattern}/ (last lines):\n{tail}")
                self._changed.wait(min(left, 0.2))

    def command(self, command: str, pattern: str, timeout_s: float = ANSWER_TIMEOUT_S) -> re.Match[str]:
        self.send(command)
        return self.expect(pattern, timeout_s)

    def fetch_param(self, name: str, value: float, timeout_s: float = ANSWER_TIMEOUT_S) -> None:
        """Read ``name`` back from the vehicle until it is ``value`` (``param set`` goes out from MAVProxy's
        own queue a moment later, retried; MAVProxy prints nothing when it is taken)."""
        deadline = time.monotonic() + timeout_s
        got = math.nan
        while time.monotonic() < deadline:
            got = float(self.command(f"param fetch {name}", rf"{name} = {NUMBER}").group(1))
            if got == value:
                return
        raise AssertionError(f"{name} reads {got}, not {value}, {timeout_s} s after the set")

    def position_ned_m(self) -> tuple[float, float, float]:
        m = self.command(
            "status LOCAL_POSITION_NED", rf"LOCAL_POSITION_NED {{.*x : {NUMBER}, y : {NUMBER}, z : {NUMBER}"
        )
        return float(m.group(1)), float(m.group(2)), float(m.group(3))

    def close(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.send("exit")
        try:
            self.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._log.close()


def mavproxy_or_skip() -> None:
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.skip("MAVProxy is not installed (pip install 'squeeze-onboard[test]')")
    proc = subprocess.run(
        [sys.executable, "-m", "MAVProxy.mavproxy", "--version"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    if proc.returncode != 0:
        pytest.skip(f"MAVProxy cannot run here: {(proc.stderr or proc.stdout).strip()[-300:]}")


@contextlib.contextmanager
def mavproxy(
    master: str, log_path: Path, modules: str = "param,mode,cmdlong", *, params: bool = True
) -> Iterator[MavProxy]:
    """MAVProxy connected (and, with ``params``, holding the vehicle's parameter list)."""
    gcs = MavProxy(master, log_path, modules)
    try:
        gcs.expect(r"Detected vehicle 1:1", CONNECT_TIMEOUT_S, anywhere=True)
        if params:
            gcs.expect(r"Received \d+ parameters", CONNECT_TIMEOUT_S, anywhere=True)
        yield gcs
    finally:
        gcs.close()


class WireTap:
    """A UDP relay between the app and the mock's API link: every frame the app's socket sends (its own,
    MAVSDK's and the ground station's it forwards) with the monotonic time it passed, and the mode of every
    autopilot heartbeat. Sits on the port the mock sends to; the app talks to it as to the autopilot."""

    def __init__(self, port: int, autopilot: tuple[str, int], app: tuple[str, int]) -> None:
        self.autopilot, self.app = autopilot, app
        self.sent: list[tuple[float, int, int, Any]] = []  # (time, system id, message id, message)
        self.modes: list[tuple[float, int]] = []  # (time, PX4 main mode) of the autopilot's heartbeats
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", port))
        self._sock.settimeout(0.1)
        self._from_app = mavlink.MAVLink(None)
        self._from_autopilot = mavlink.MAVLink(None)
        for parser in (self._from_app, self._from_autopilot):
            parser.robust_parsing = True
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True, name="wire-tap")
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            now = time.monotonic()
            if addr == self.autopilot:
                self._sock.sendto(data, self.app)
                for m in self._from_autopilot.parse_buffer(data) or []:
                    if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                        with self._lock:
                            self.modes.append((now, (m.custom_mode >> 16) & 0xFF))
            else:
                self._sock.sendto(data, self.autopilot)
                with self._lock:
                    self.sent.extend(
                        (now, m.get_srcSystem(), m.get_msgId(), m)
                        for m in self._from_app.parse_buffer(data) or []
                        if m.get_type() != "BAD_DATA"
                    )

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self._sock.close()

    def takeover_s(self) -> float:
        """When the autopilot's heartbeat first showed another mode after OFFBOARD."""
        with self._lock:
            modes = list(self.modes)
        offboard = next(i for i, (_, main) in enumerate(modes) if main == PX4_MAIN_MODE_OFFBOARD)
        return next(t for t, main in modes[offboard:] if main != PX4_MAIN_MODE_OFFBOARD)

    def app_frames(self, after_s: float) -> list[tuple[float, int, Any]]:
        """What the app (not the ground station it forwards) sent after ``after_s``: (time, id, message)."""
        with self._lock:
            return [(t, i, m) for t, s, i, m in self.sent if t > after_s and s != GCS_SYSTEM_ID]


def mode_requests(frames: list[tuple[float, int, Any]]) -> list[str]:
    commands = (mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT)
    return [
        str(m)
        for _, msg_id, m in frames
        if msg_id == mavlink.MAVLINK_MSG_ID_SET_MODE
        or (msg_id in commands and m.command in MODE_REQUEST_COMMANDS)
    ]


def test_mavproxy_on_the_mocks_gcs_port_reads_parameters_mode_and_position(tmp_path: Path) -> None:
    mavproxy_or_skip()
    with reserved_udp_port() as app_port, reserved_udp_port() as gcs_remote:
        sim, info = start_sim(
            "open", "px4", tmp_path, app_port, ["--gcs-remote-port", str(gcs_remote)], gcs=True
        )
    try:
        port = info["mavlink"]["gcs"]["bind_port"]
        with mavproxy(f"udpout:127.0.0.1:{port}", tmp_path / "mavproxy.log") as gcs:
            gcs.expect(r"Mode LOITER", anywhere=True)  # the mock boots in Hold, as PX4 does
            value = float(gcs.command("param show MPC_XY_VEL_MAX", rf"MPC_XY_VEL_MAX\s+{NUMBER}").group(1))
            assert value == 12.0  # PX4's default, from the list MAVProxy fetched on connecting
            gcs.send("param set MPC_XY_VEL_MAX 3.5")
            gcs.fetch_param("MPC_XY_VEL_MAX", 3.5)  # read back from the mock
            north, east, down = gcs.position_ned_m()
            assert abs(north) < 0.5 and abs(east) < 0.5 and abs(down) < 0.3  # on the ground at the start
            gcs.command(SET_POSCTL, r"DO_SET_MODE.*ACCEPTED")  # disarmed, every mode can be selected
            gcs.expect(r"Mode POSCTL")
            gcs.command(SET_HOLD, r"DO_SET_MODE.*ACCEPTED")
            gcs.expect(r"Mode LOITER")
    finally:
        _stop(sim)


SIGNING_PASSPHRASE = "squeeze-fleet"
SIGNING_VERDICTS = re.compile(
    r"signing: (\d+) accepted, refused (\d+) unsigned, (\d+) badly signed, (\d+) replayed, "
    r"(\d+) SETUP_SIGNING"
)


def test_with_signing_on_the_mocks_gcs_port_answers_only_a_ground_station_with_the_key(
    tmp_path: Path,
) -> None:
    """The mock signs with the key in its key file (PX4's mavlink-signing-key.bin): MAVProxy without the
    key sees the vehicle (its frames are signed, not encrypted) but gets no parameter; once it signs with
    the key (``signing key``, MAVProxy's SHA-256 of a passphrase) it reads them. squeeze-sim's exit line
    counts the unsigned requests refused and no bad signature: MAVProxy's signing and the mock's agree."""
    mavproxy_or_skip()
    key = hashlib.sha256(SIGNING_PASSPHRASE.encode("ascii")).digest()  # mavproxy_signing.passphrase_to_key
    key_file = tmp_path / "px4" / "mavlink" / "mavlink-signing-key.bin"
    key_file.parent.mkdir(parents=True)
    # the signing timestamp now (10 us since 2015-01-01): PX4 keeps the last one with the key
    key_file.write_bytes(key + struct.pack("<Q", int((time.time() - 1420070400) * 100_000)))
    extra = ["--set", f"autopilot.signing_key_file={key_file}"]
    with reserved_udp_port() as app_port, reserved_udp_port() as gcs_remote:
        sim, info = start_sim(
            "open", "px4", tmp_path, app_port, [*extra, "--gcs-remote-port", str(gcs_remote)], gcs=True
        )
    try:
        assert info["signing"] == {"active": True, "key_file": str(key_file)}
        port = info["mavlink"]["gcs"]["bind_port"]
        with mavproxy(
            f"udpout:127.0.0.1:{port}", tmp_path / "mavproxy.log", "param,mode,cmdlong,signing", params=False
        ) as gcs:
            gcs.expect(r"Mode LOITER", anywhere=True)  # the vehicle's signed heartbeats read without a key
            gcs.send("param fetch MPC_XY_VEL_MAX")  # unsigned: refused
            gcs.send("signing key " + SIGNING_PASSPHRASE)
            unsigned_lines = len(gcs.lines)
            gcs.fetch_param("MPC_XY_VEL_MAX", 12.0)
            before_key = gcs.lines[:unsigned_lines]
    finally:
        _stop(sim)
    assert not [line for line in before_key if "MPC_XY_VEL_MAX =" in line or "Received" in line], before_key
    verdicts = SIGNING_VERDICTS.search((tmp_path / "sim.log").read_text())
    assert verdicts, (tmp_path / "sim.log").read_text()
    accepted, unsigned, forged, replayed, _setup = map(int, verdicts.groups())
    assert unsigned >= 1 and accepted >= 1  # the unsigned requests refused, the signed ones taken
    assert forged == 0 and replayed == 0  # MAVProxy's signatures and timestamps are right by the mock


def test_a_pilot_taking_over_through_the_apps_gcs_forward_is_not_fought(tmp_path: Path) -> None:
    """MAVProxy on the app's GCS forward sees the flight and lands the vehicle mid-leg; from the moment the
    autopilot shows the pilot's mode the app sends no setpoint and no mode request, and exits ABORTED
    with the pilot's takeover as its verdict."""
    mavproxy_or_skip()
    with reserved_udp_port() as gcs_port, reserved_udp_port() as app_port:
        pass  # MAVProxy binds one (udpin) a moment later, the app the other; the app sends to MAVProxy
    overrides = (
        f"link.url=udpin://127.0.0.1:{app_port}",
        f"link.gcs_forward_url=udpout://127.0.0.1:{gcs_port}",
    )
    with launch("open", tmp_path, app_overrides=overrides, lockstep=False) as run:
        api = run.info["mavlink"]["api"]
        tap = WireTap(api["remote_port"], (api["bind_host"], api["bind_port"]), ("127.0.0.1", app_port))
        try:
            with mavproxy(f"udpin:127.0.0.1:{gcs_port}", tmp_path / "mavproxy.log") as gcs:
                run.wait_log("offboard: flying")
                gcs.expect(r"Mode OFFBOARD", anywhere=True)
                # what the app set before arming reads back through its own forward
                ev_ctrl = float(gcs.command("param fetch EKF2_EV_CTRL", rf"EKF2_EV_CTRL = {NUMBER}").group(1))
                assert int(ev_ctrl) & 0b1, "EKF2_EV_CTRL without horizontal vision position"
                north, east, down = gcs.position_ned_m()
                assert down < -0.3, f"not in the air: {north, east, down}"
                gcs.command(SET_LAND, r"DO_SET_MODE.*ACCEPTED")
                gcs.expect(r"Mode LAND")
                run.wait_log("aborted: the pilot took over (mode AUTO_LAND)")
                status = run.app.wait(LANDING_TIMEOUT_S)
                lines = list(gcs.lines)
            takeover = tap.takeover_s()
            pilot = [
                m
                for _, s, i, m in tap.sent
                if s == GCS_SYSTEM_ID and i == mavlink.MAVLINK_MSG_ID_COMMAND_LONG
            ]
            before = tap.app_frames(-math.inf)
            after = tap.app_frames(takeover)
        finally:
            tap.close()
    assert status == ExitCode.ABORTED, run.app_log[-3000:]
    assert "aborted: the pilot took over (mode AUTO_LAND): yielding, no more setpoints" in run.app_log
    assert "mission open: aborted: the pilot took over (mode AUTO_LAND) (exit 3, ABORTED)" in run.app_log
    # the pilot's command went through the app's forward, and it is what took the vehicle out of OFFBOARD
    assert any(m.command == mavlink.MAV_CMD_DO_SET_MODE and m.param2 == 4 and m.param3 == 6 for m in pilot)
    assert sum(1 for _, i, _ in before if i in SETPOINT_MSG_IDS) > 100, "the app never streamed"
    late = [t - takeover for t, i, _ in after if i in SETPOINT_MSG_IDS and t > takeover + YIELD_WINDOW_S]
    assert not late, f"{len(late)} setpoints after the pilot took over, the last {max(late):.2f} s after"
    assert not mode_requests(after), mode_requests(after)
    # never taken back: OFFBOARD does not show again after the pilot's Land
    land = next(i for i, line in enumerate(lines) if "Mode LAND" in line)
    assert not any("Mode OFFBOARD" in line for line in lines[land:]), lines[land:]
