"""End to end: ``squeeze-onboard run`` against ``squeeze-sim``, two processes over loopback UDP and a pty.

Success criteria (issue 4): goal within 0.15 m, no crash, arms folded in the obstacle and back to 90 deg
after it, judged on the simulator's ground truth. Failsafes are injected mid-flight: sensor outages
through the simulator's emulators, a stalled app with SIGSTOP, garbage on the serial line and in every
UDP socket of the app.

Flights run in lockstep (docs/LOCKSTEP.md: the app on the simulator's clock, the same result whatever
the host's load) unless what they test is the wall clock itself: the stalled app and the garbage.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
import tty
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from squeeze_onboard.demo.launcher import (
    APP_PORT_RANGE,
    _stop,
    app_command,
    reserved_udp_port,
    run_demo,
    start_sim,
    summarize,
)
from squeeze_onboard.runtime.flightlog import read_flight_log
from squeeze_onboard.runtime.latch import ExitCode

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "squeeze.yaml"
FLIGHT_TIMEOUT_S = 60.0
LOG_TIMEOUT_S = 20.0
GARBAGE_PERIOD_S = 0.02
STALL_S = 1.0

pytestmark = [pytest.mark.integration, pytest.mark.slow]


# Overshoot past the goal along the leg, from the simulator's truth. Without obstacles the trapezoidal
# reference holds the 10 cm an indoor lab accepts (measured 0.05 to 0.08 m; 0.25 to 0.33 m before it).
# Through an obstacle the arms springing open at the exit and the velocity integrators (wound up pushing
# through the contact) throw the vehicle forward; the gated reference brakes it to 0.06 to 0.33 m
# (0.09 to 0.76 m before), still short of the 10 cm target, so obstacle flights are held to regression
# bounds. The squeeze firmware at the gap stalls at the beams for seconds and then bursts through
# (0.43 to 0.66 m): its own, looser bound until that is fixed (docs/SIMULATOR.md, squeeze firmware).
OVERSHOOT_MAX_M = 0.10
OBSTACLE_OVERSHOOT_MAX_M = 0.50
SQUEEZE_FW_GAP_OVERSHOOT_MAX_M = 0.80
GOAL_ERROR_MAX_M = 0.15


def assert_flight_quality(s: dict[str, Any], what: str, overshoot_max_m: float = OVERSHOOT_MAX_M) -> None:
    """The mission's quality bars on the simulator's ground truth (demo.summarize)."""
    assert not s["crashed"], f"{what}: crashed"
    assert s["goal_error_m"] <= GOAL_ERROR_MAX_M, f"{what}: goal error {s['goal_error_m']:.3f} m"
    assert s["overshoot_m"] < overshoot_max_m, f"{what}: overshoot {s['overshoot_m']:.3f} m past the goal"


# ("px4", "gap") is flown by test_garbage_on_the_serial_line_and_in_every_udp_socket_is_survived, which
# asserts the same criteria on it: one flight fewer in CI. ("attitude", "passageway") is not a flight that
# reliably succeeds: the evaluation flew it 0/3 with the paper's admittance and 1/3 with the recommended
# contact set-up (wedged at the wall ends; docs/RESULTS.md, "Control modes"), so it is reported there, not
# asserted here. The attitude mode's end-to-end flight is the gap.
@pytest.mark.parametrize(
    ("mode", "world"),
    [
        ("px4", "passageway"),
        ("attitude", "gap"),
        ("squeeze-firmware", "gap"),
        ("squeeze-firmware", "passageway"),
    ],
)
def test_the_demo_flies_through_the_obstacle(world: str, mode: str, tmp_path: Path) -> None:
    s = run_demo(
        world=world,
        mode=mode,
        config_path=CONFIG,
        out_dir=tmp_path,
        overrides=[],
        timeout_s=FLIGHT_TIMEOUT_S,
        plots=False,
        lockstep=True,
    )
    assert s["app_exit_status"] == 0, (tmp_path / "app.log").read_text()[-3000:]
    assert s["arms_folded_in_obstacle"] and s["arms_back_to_90_deg"]
    assert s["success"], s
    bound = SQUEEZE_FW_GAP_OVERSHOOT_MAX_M if (mode, world) == ("squeeze-firmware", "gap") else None
    assert_flight_quality(s, f"{mode} {world}", bound or OBSTACLE_OVERSHOOT_MAX_M)


def test_two_lockstep_flights_with_one_seed_leave_the_same_ground_truth(tmp_path: Path) -> None:
    """The app on the simulator's clock: the whole closed loop (app, mock PX4, physics, sensors) is one
    deterministic machine, so the record is the same file, byte for byte (tools/bench_lockstep.py also
    checks it with both cores loaded)."""
    truths = []
    for run in ("a", "b"):
        out = tmp_path / run
        s = run_demo(world="open", mode="px4", config_path=CONFIG, out_dir=out, overrides=[],
                     timeout_s=FLIGHT_TIMEOUT_S, plots=False, lockstep=True)
        assert s["app_exit_status"] == 0 and s["success"], (out / "app.log").read_text()[-3000:]
        truths.append((out / "ground_truth.csv").read_bytes())
    assert len(truths[0]) > 100_000  # a whole flight, not an empty record
    assert truths[0] == truths[1]


def test_a_flight_whose_app_lost_its_port_before_it_began_is_started_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Between the port's reservation and the app's bind another process can take the port (one flight
    in ~200 of the wide envelope: "squeeze-onboard run: Address already in use", no flight): the launcher
    starts that flight again on new ports instead of reporting a flight that never began."""
    from squeeze_onboard.demo import launcher

    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # no SO_REUSEADDR: the app cannot share it
    taken.bind(("127.0.0.1", 0))
    reservations: list[int] = []

    @contextlib.contextmanager
    def first_one_taken() -> Iterator[int]:
        if not reservations:
            reservations.append(taken.getsockname()[1])
            yield reservations[-1]
            return
        with reserved_udp_port() as port:
            reservations.append(port)
            yield port

    monkeypatch.setattr(launcher, "reserved_udp_port", first_one_taken)
    with taken:
        s = run_demo(world="open", mode="px4", config_path=CONFIG, out_dir=tmp_path, overrides=[],
                     timeout_s=FLIGHT_TIMEOUT_S, plots=False, lockstep=True)
    assert len(reservations) == 2 and reservations[0] != reservations[1]
    assert s["app_exit_status"] == 0 and s["success"], (tmp_path / "app.log").read_text()[-3000:]


@dataclass
class Run:
    sim: subprocess.Popen[bytes]
    app: subprocess.Popen[bytes]
    info: dict[str, Any]
    out: Path

    @property
    def app_log(self) -> str:
        return (self.out / "app.log").read_text(errors="replace")

    def wait_log(self, text: str, timeout_s: float = LOG_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.app_log:
                return
            if self.app.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"app log never showed {text!r}:\n{self.app_log[-3000:]}")

    def finish(self) -> int:
        try:
            return self.app.wait(FLIGHT_TIMEOUT_S)
        finally:
            _stop(self.app)
            _stop(self.sim)

    def flight_log(self) -> dict[str, list[Any]]:
        logs = sorted(self.out.glob("flight-*.csv"))
        assert logs, "no flight log"
        return read_flight_log(logs[-1])


@contextlib.contextmanager
def launch(
    world: str,
    out: Path,
    *,
    mode: str = "px4",
    sim_extra: tuple[str, ...] = (),
    app_overrides: tuple[str, ...] = (),
    lockstep: bool = True,
) -> Iterator[Run]:
    with reserved_udp_port() as port:
        sim, info = start_sim(world, mode, out, port, list(sim_extra), lockstep=lockstep)
    try:
        cmd = app_command(CONFIG, info, world, mode, out, list(app_overrides))
        log = (out / "app.log").open("wb")
        app = subprocess.Popen(
            cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"}
        )
        run = Run(sim, app, info, out)
        yield run
    finally:
        with contextlib.suppress(NameError):
            _stop(app)
        _stop(sim)


def test_mocap_outage_mid_flight_stops_the_stream_and_px4_lands(tmp_path: Path) -> None:
    # Sim time ~6 s is on the open mission's leg (preflight ~1 s, climb ~2 s, leg ~3 s).
    with launch("open", tmp_path, sim_extra=("--set", "sensors.natnet.outage_windows_s=[[6.0, 9.0]]")) as run:
        run.wait_log("offboard: flying")
        status = run.finish()
    assert status == ExitCode.ABORTED, run.app_log[-3000:]
    assert "mocap stale" in run.app_log and "aborted: mocap lost" in run.app_log
    log = run.flight_log()
    lost = [i for i, ok in enumerate(log["mocap_ok"]) if ok == 0 and log["phase"][i] not in ("idle",)]
    assert lost, "the outage never showed in the flight log"
    assert not any(log["sent"][i] == 1 for i in range(lost[0], len(log["sent"])))
    truth = summarize(tmp_path / "ground_truth.csv", None, "open")
    assert not truth["crashed"]


def test_arm_imu_outage_flies_on_with_the_last_good_geometry(tmp_path: Path) -> None:
    with launch(
        "open", tmp_path, sim_extra=("--set", "sensors.arm_imu.outage_windows_s=[[5.5, 7.0]]")
    ) as run:
        status = run.finish()
    assert status == 0, run.app_log[-3000:]
    assert "arm IMU 0 stale: holding its last good angle, its contact state unknown" in run.app_log
    truth = summarize(tmp_path / "ground_truth.csv", None, "open")
    assert truth["success"], truth
    assert_flight_quality(truth, "px4 open, arm IMU outage")


def test_a_stalled_app_sends_no_stale_setpoint_and_never_takes_back_control(tmp_path: Path) -> None:
    with launch("open", tmp_path, lockstep=False) as run:  # a stall is a wall-clock event
        run.wait_log("offboard: flying")
        time.sleep(2.0)  # a real flight phase to interrupt, not a condition to wait for
        run.app.send_signal(signal.SIGSTOP)
        time.sleep(STALL_S)
        run.app.send_signal(signal.SIGCONT)
        status = run.finish()
    assert status == ExitCode.ABORTED, run.app_log[-3000:]
    assert "control loop stalled" in run.app_log
    log = run.flight_log()
    t = log["time_s"]
    gaps = [i for i in range(1, len(t)) if t[i] - t[i - 1] > 0.5 * STALL_S]
    assert gaps, "the stall is not in the flight log"
    assert not any(log["sent"][i] == 1 for i in range(gaps[0], len(t)))
    assert not summarize(tmp_path / "ground_truth.csv", None, "open")["crashed"]


def _relay_with_garbage(src_path: str, stop: threading.Event) -> str:
    """A pty whose reader gets the simulator's arm-IMU bytes with random garbage between chunks."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    src = os.open(src_path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(src)
    rng = random.Random(7)

    def pump() -> None:
        os.set_blocking(src, False)
        last = time.monotonic()
        while not stop.is_set():
            try:
                data = os.read(src, 4096)
            except BlockingIOError:
                time.sleep(0.001)
                continue
            except OSError:
                break
            if time.monotonic() - last > GARBAGE_PERIOD_S:
                last = time.monotonic()
                cut = rng.randrange(len(data) + 1)  # garbage may land inside a frame
                data = (
                    data[:cut] + bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40))) + data[cut:]
                )
            with contextlib.suppress(OSError):
                os.write(master, data)
        os.close(src)

    threading.Thread(target=pump, daemon=True, name="garbage-relay").start()
    return os.ttyname(slave)


def _udp_ports(pid: int) -> list[int]:
    """The UDP ports process ``pid`` has open; none once it has exited (it may, between two reads)."""
    inodes = set()
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
        udp_table = Path(f"/proc/{pid}/net/udp").read_text()
    except FileNotFoundError:
        return []
    for fd in fds:
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    ports = []
    for line in udp_table.splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            ports.append(int(fields[1].split(":")[1], 16))
    return ports


def test_garbage_on_the_serial_line_and_in_every_udp_socket_is_survived(tmp_path: Path) -> None:
    stop = threading.Event()
    with reserved_udp_port() as port:
        sim, info = start_sim("gap", "px4", tmp_path, port)
    relay = _relay_with_garbage(info["arm_imu_pty"], stop)
    cmd = app_command(CONFIG, {**info, "arm_imu_pty": relay}, "gap", "px4", tmp_path, [])
    with (tmp_path / "app.log").open("wb") as log:
        app = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    run = Run(sim, app, info, tmp_path)
    sprayed = 0
    try:
        run.wait_log("offboard: flying")
        rng = random.Random(3)
        spray = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        while app.poll() is None:
            for p in _udp_ports(app.pid):
                spray.sendto(
                    bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))), ("127.0.0.1", p)
                )
                sprayed += 1
            time.sleep(GARBAGE_PERIOD_S)
        spray.close()
        status = run.finish()
    finally:
        stop.set()
        _stop(app)
        _stop(sim)
    assert sprayed > 100
    assert status == 0, run.app_log[-3000:]
    s = summarize(tmp_path / "ground_truth.csv", None, "gap")
    assert s["success"], s
    assert_flight_quality(s, "px4 gap under garbage", OBSTACLE_OVERSHOOT_MAX_M)
    assert s["arms_folded_in_obstacle"] and s["arms_back_to_90_deg"]


def test_the_apps_port_is_held_while_the_simulator_picks_its_own() -> None:
    """A port the simulator is started inside reserved_udp_port cannot be bound by anyone else until the
    app's turn (the simulator once got the app's MAVLink port as its NatNet command port)."""
    with reserved_udp_port() as port, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        assert APP_PORT_RANGE[0] <= port < APP_PORT_RANGE[1]
        ephemeral = Path("/proc/sys/net/ipv4/ip_local_port_range")
        if ephemeral.exists():  # Linux: below the range port 0 is given from, also once released
            assert port < int(ephemeral.read_text().split()[0])
        with pytest.raises(OSError):
            other.bind(("127.0.0.1", port))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as picked:
            picked.bind(("127.0.0.1", 0))  # what the simulator does for its NatNet and MAVLink sockets
            assert picked.getsockname()[1] != port
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as app:
        app.bind(("127.0.0.1", port))  # released for the app


def test_the_apps_port_skips_taken_ports_and_says_when_none_is_free(monkeypatch: pytest.MonkeyPatch) -> None:
    import squeeze_onboard.demo.launcher as demo

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = int(taken.getsockname()[1])
        monkeypatch.setattr(demo, "APP_PORT_RANGE", (port, port + 1))
        refused = pytest.raises(RuntimeError, match=f"no free UDP port in \\[{port}, {port + 1}\\)")
        with refused, demo.reserved_udp_port():
            pass
        taken.close()
        with demo.reserved_udp_port() as got:  # free again: the only port of the range
            assert got == port


def test_a_bad_config_is_refused_with_the_key_and_the_reason() -> None:
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "squeeze_onboard.cli",
            "run",
            "--config",
            str(CONFIG),
            "--set",
            "failsafe.mocap_timeout_s=-1",
        ],
        capture_output=True,
        text=True,
        timeout=LOG_TIMEOUT_S,
        cwd=ROOT,
    )
    assert result.returncode == 2
    assert "failsafe.mocap_timeout_s: must be >= 0.005 s, got -1" in result.stderr


IMPROVED_YAW_MAX_DEG = 5.0  # the yaw set-point returns to the heading after the contact


def test_the_recommended_contact_set_up_flies_an_off_heading_approach_through_the_passageway(
    tmp_path: Path,
) -> None:
    """config/evaluation.yaml's improvement, end to end: start 8 deg off the heading (the paper's always-on
    admittance would keep that yaw into the passage and after it), arrive on the heading (measured 0.5 deg),
    stop near the goal (overshoot 0.28 m in that flight; the same obstacle bound as the paper's set-up)."""
    mission = yaml.safe_load((ROOT / "config" / "missions" / "passageway.yaml").read_text())
    mission.update(
        admittance="contact",
        max_yaw_deviation_deg=25.0,
        yaw_return_rate_deg_s=20.0,
        exit_lead_m=0.2,
        hover_settled=True,
    )
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(mission))
    s = run_demo(
        world="passageway",
        mode="px4",
        config_path=CONFIG,
        out_dir=tmp_path,
        overrides=[f"mission.file={path}"],
        timeout_s=FLIGHT_TIMEOUT_S,
        plots=False,
        sim_extra=["--set", "world.start_yaw_deg=-8"],
        lockstep=True,
    )
    assert s["app_exit_status"] == 0, (tmp_path / "app.log").read_text()[-3000:]
    assert s["success"] and s["arms_folded_in_obstacle"], s
    assert abs(s["final_yaw_deg"]) <= IMPROVED_YAW_MAX_DEG, s
    assert_flight_quality(s, "px4 passageway, contact set-up", OBSTACLE_OVERSHOOT_MAX_M)
