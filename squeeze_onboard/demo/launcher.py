"""``squeeze-onboard demo``: the simulator and the app as two processes, over real UDP and a pty.

Starts ``squeeze-sim`` (free ports, ground truth to the output folder), waits for its ``--info-file``,
starts ``squeeze-onboard run`` pointed at those endpoints, waits for the mission to end, stops the
simulator and summarises the flight from the simulator's ground truth (success criteria of issue 4:
goal within tolerance, no crash, arms folded in the obstacle and back to 90 deg after it).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import math
import os
import random
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.runtime.latch import AbortLatch
from squeeze_onboard.runtime.mission import load_mission_file

log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[2]
# squeeze-sim writes its info file once it is ready; before that, on the first start after a source
# change, numba compiles the physics (tools/bench_sim.py --startup: 20-23 s cold on a loaded 2-core
# machine, ~1 s with the cache), so the wait is generous: it only bounds a simulator that never starts.
INFO_TIMEOUT_S = 120.0
STOP_TIMEOUT_S = 10.0
POLL_S = 0.05
FOLD_DETECT_RAD = math.radians(5.0)  # a fold this far below 90 deg counts as "folded in the obstacle"
UNFOLDED_TOL_RAD = math.radians(3.0)  # "back to 90 deg": within this at the end
GOAL_TOLERANCE_M = 0.15
AIRBORNE_MIN_ALT_M = 0.2
OPEN_WINDOW_START_M = 0.2  # without obstacles the height loss is judged once the leg is under way
SIM_FIRMWARE = {"px4": "px4", "attitude": "px4", "squeeze-firmware": "squeeze"}
# Below the ephemeral ranges the OSes hand out to port 0 (Linux 32768-60999, macOS and Windows from 49152)
# and above the well-known and most registered services: the app's port for a simulated flight.
APP_PORT_RANGE = (20000, 32000)
# The app's start lost a port to another process between the reservation's release and its own bind:
# the flight never began (the app exits 1 naming EADDRINUSE), so it is started once more on new ports.
PORT_TAKEN_TEXT = "Address already in use"
FLIGHT_START_ATTEMPTS = 2
APP_PORT_ATTEMPTS = 50
DEMO_STATE_DIR = "state"  # the app's abort latch, in the demo's output folder
# Lockstep: the simulation runs this long [s] after the app's run ended (the vehicle settles), then stops:
# the ground truth of two runs with the same seed is then the same file.
LOCKSTEP_TAIL_S = 2.0


@contextlib.contextmanager
def reserved_udp_port() -> Iterator[int]:
    """A free UDP port for the app, held bound until the block ends: start the simulator inside it.

    The simulator binds its own sockets to ports the OS picks; a port merely looked up as free and
    released could be one of them (it once was: the app's MAVLink port was the simulator's NatNet command
    port, and NatNet's requests went to the app's MAVLink socket). Held, it cannot be handed out. It is
    drawn below the OS's ephemeral range (APP_PORT_RANGE), so also in the moment between its release and
    the app's own bind no socket bound to port 0, by any process (the evaluation flies several flights at
    once), can be given it; one evaluation flight in ~1000 lost its link so before.
    """
    low, high = APP_PORT_RANGE
    for _ in range(APP_PORT_ATTEMPTS):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", random.randrange(low, high)))
        except OSError:
            s.close()  # taken: another flight's app, or a service of this machine
            continue
        with s:
            yield int(s.getsockname()[1])
        return
    raise RuntimeError(f"demo: no free UDP port in [{low}, {high}) after {APP_PORT_ATTEMPTS} tries")


def _wait_file(path: Path, proc: subprocess.Popen[bytes], timeout_s: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"squeeze-sim exited with status {proc.returncode} before it was ready")
        if path.is_file():
            try:
                return dict(json.loads(path.read_text()))
            except json.JSONDecodeError:
                pass  # half written
        time.sleep(POLL_S)
    raise RuntimeError(f"squeeze-sim wrote no {path} within {timeout_s:.0f} s")


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(STOP_TIMEOUT_S)


def _autopilot_options(
    autopilot: str, mode: str, app_port: int, px4_dir: Path | None, gcs: bool = False
) -> list[str]:
    """squeeze-sim's options for the autopilot: the mock's endpoints, or real PX4 SITL (its own ports);
    the mock's ground-station link only with ``gcs`` (on a free port: the info file names it)."""
    if autopilot == "px4-sitl":
        if SIM_FIRMWARE[mode] != "px4":
            raise ConfigError(f"control.mode {mode}: needs the paper's modified firmware, not stock PX4 SITL")
        return ["--autopilot", "px4-sitl", *(["--px4-dir", str(px4_dir)] if px4_dir is not None else [])]
    return [
        "--api-port",
        "0",
        "--api-remote-port",
        str(app_port),
        *(["--gcs-port", "0"] if gcs else ["--no-gcs"]),
        "--firmware",
        SIM_FIRMWARE[mode],
    ]


def start_sim(
    world: str,
    mode: str,
    out_dir: Path,
    app_port: int,
    extra: list[str] | None = None,
    *,
    autopilot: str = "mock",
    px4_dir: Path | None = None,
    lockstep: bool = False,
    lockstep_tail_s: float = LOCKSTEP_TAIL_S,
    gcs: bool = False,
    cpus: frozenset[int] | None = None,
) -> tuple[subprocess.Popen[bytes], dict[str, Any]]:
    """Start squeeze-sim; with ``lockstep`` it serves its clock (docs/LOCKSTEP.md) on a free port and
    stops ``lockstep_tail_s`` after the app has gone."""
    info_file = out_dir / "sim-info.json"
    info_file.unlink(missing_ok=True)
    cmd = [
        sys.executable,
        "-m",
        "squeeze_onboard.sim_cli",
        "--world",
        world,
        "--info-file",
        str(info_file),
        "--log-dir",
        str(out_dir),
        *_autopilot_options(autopilot, mode, app_port, px4_dir, gcs),
        "--natnet-command-port",
        "0",
        "--natnet-data-port",
        "0",
        "--vehicle",
        str(REPO_ROOT / "config" / "squeeze.yaml"),
        *(["--clock-port", "0", "--after-detach-s", str(lockstep_tail_s)] if lockstep else []),
        *(extra or []),
    ]
    sim_log = (out_dir / "sim.log").open("wb")
    proc = subprocess.Popen(
        cmd, cwd=REPO_ROOT, stdout=sim_log, stderr=subprocess.STDOUT, preexec_fn=_pinned(cpus)
    )
    try:
        info = _wait_file(info_file, proc, INFO_TIMEOUT_S)
    except Exception:
        _stop(proc)
        raise
    return proc, info


def _pinned(cpus: frozenset[int] | None) -> Callable[[], None] | None:
    """For ``Popen(preexec_fn=...)``: the child (and every thread it starts) runs on ``cpus`` only."""
    if cpus is None:
        return None
    chosen = set(cpus)

    def pin() -> None:
        os.sched_setaffinity(0, chosen)

    return pin


def app_command(
    config_path: Path,
    info: dict[str, Any],
    world: str,
    mode: str,
    out_dir: Path,
    overrides: list[str],
) -> list[str]:
    natnet = info["natnet"]
    sets = [
        # the port the autopilot sends to: the mock's --api-remote-port, or PX4's 14540 + instance
        f"link.url=udpin://127.0.0.1:{info['mavlink']['api']['remote_port']}",
        f"link.target_system_id={info['system_id']}",
        "mocap.backend=natnet",
        f"mocap.server_address={natnet['server_address']}",
        f"mocap.command_port={natnet['command_port']}",
        f"mocap.data_port={natnet['data_port']}",
        f"mocap.rigid_body_name={natnet['rigid_body_name']}",
        "mocap.rigid_body_id=-1",
        "arm_imu.backend=serial",
        f"arm_imu.port={info['arm_imu_pty']}",
        f"mission.file={REPO_ROOT / 'config' / 'missions' / (world + '.yaml')}",
        f"control.mode={mode}",
        f"logging.directory={out_dir}",
        f"failsafe.state_directory={out_dir / DEMO_STATE_DIR}",
        *overrides,
    ]
    cmd = [
        sys.executable,
        "-m",
        "squeeze_onboard.cli",
        "run",
        "--config",
        str(config_path),
        "--log-dir",
        str(out_dir),
    ]
    if info.get("clock_port") is not None:  # the simulator serves its clock: the app follows it
        cmd += ["--lockstep", f"udp://127.0.0.1:{info['clock_port']}"]
    for s in sets:
        cmd += ["--set", s]
    return cmd


def run_demo(
    world: str,
    mode: str | None,
    config_path: Path,
    out_dir: Path,
    overrides: list[str],
    timeout_s: float,
    plots: bool,
    sim_extra: list[str] | None = None,
    *,
    autopilot: str = "mock",
    px4_dir: Path | None = None,
    lockstep: bool = False,
    cpus: frozenset[int] | None = None,
) -> dict[str, Any]:
    """Fly the world's mission; return the summary (also written to out_dir/summary.json).

    ``lockstep``: the app runs on the simulator's clock (docs/LOCKSTEP.md), as fast as both allow.
    ``cpus``: run the simulator and the app on these cores only (``sched_setaffinity``). In lockstep the
    two take turns, so one core is enough, and on this VM a flight on one core costs about a third less
    CPU than one spread over two (each hand-over wakes a thread on the other core; docs/LOCKSTEP.md);
    the evaluation gives each parallel lockstep flight a core of its own."""
    if cpus is not None and not cpus:
        raise ValueError("run_demo: cpus is empty; give None to run anywhere")
    from squeeze_onboard.runtime.config import load_app_config

    out_dir = out_dir.resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    for old in out_dir.glob("flight-*.csv"):
        old.unlink()
    # Each demo is a fresh simulated vehicle: the last demo's abort latch does not carry over to it.
    AbortLatch(out_dir / DEMO_STATE_DIR).clear()
    config = load_app_config(config_path, overrides)
    mode = mode or config.control.mode
    t0 = time.monotonic()
    launch = _Launch(
        world, mode, config_path, out_dir, tuple(overrides), timeout_s, tuple(sim_extra or ()), autopilot,
        px4_dir, lockstep, cpus,
    )
    for attempt in range(1, FLIGHT_START_ATTEMPTS + 1):
        app_status = _fly_once(launch)
        if app_status != 1 or attempt == FLIGHT_START_ATTEMPTS or not _lost_a_port(out_dir):
            break
        log.warning("demo: the app lost its port to another process before the flight began (%s): "
                    "starting the flight again on new ports", PORT_TAKEN_TEXT)
        # the app that stopped at its start latched its unclean end; nothing flew, the vehicle is the same
        # fresh simulated one
        AbortLatch(out_dir / DEMO_STATE_DIR).clear()
    wall_s = time.monotonic() - t0
    flight_logs = sorted(out_dir.glob("flight-*.csv"))
    summary = summarize(
        out_dir / "ground_truth.csv", flight_logs[-1] if flight_logs else None, world, _world_edits(sim_extra)
    )
    summary.update(
        {
            "world": world,
            "mode": mode,
            "autopilot": autopilot,
            "app_exit_status": app_status,
            "wall_time_s": wall_s,
            "lockstep": lockstep,
            "output_dir": str(out_dir),
        }
    )
    summary["success"] = bool(summary["success"] and app_status == 0)
    if plots and flight_logs:
        from squeeze_onboard.demo.plots import plot_flight
        from squeeze_onboard.extras import MissingExtraError

        try:
            summary["plots"] = [
                str(p)
                for p in plot_flight(
                    flight_logs[-1], out_dir, world=world, truth_csv=out_dir / "ground_truth.csv"
                )
            ]
        except MissingExtraError as exc:  # the flight is the demo's result; its figures are optional
            log.warning("no plots: %s", exc)
            summary["plots"] = []
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
    return summary


@dataclass(frozen=True)
class _Launch:
    """One demo flight's settings, as run_demo was given them."""

    world: str
    mode: str
    config_path: Path
    out_dir: Path
    overrides: tuple[str, ...]
    timeout_s: float
    sim_extra: tuple[str, ...]
    autopilot: str
    px4_dir: Path | None
    lockstep: bool
    cpus: frozenset[int] | None


def _fly_once(f: _Launch) -> int | None:
    """Start the simulator (the app's port reserved meanwhile), then the app; wait for the app, stop
    both; the app's exit status (None: it did not finish within ``timeout_s``)."""
    with reserved_udp_port() as app_port:
        sim, info = start_sim(
            f.world,
            f.mode,
            f.out_dir,
            app_port,
            list(f.sim_extra),
            autopilot=f.autopilot,
            px4_dir=f.px4_dir,
            lockstep=f.lockstep,
            cpus=f.cpus,
        )
    app_status: int | None = None
    try:
        cmd = app_command(f.config_path, info, f.world, f.mode, f.out_dir, list(f.overrides))
        with (f.out_dir / "app.log").open("wb") as app_log:
            app = subprocess.Popen(
                cmd,
                cwd=REPO_ROOT,
                stdout=app_log,
                stderr=subprocess.STDOUT,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
                preexec_fn=_pinned(f.cpus),
            )
            try:
                app_status = app.wait(f.timeout_s)
            except subprocess.TimeoutExpired:
                log.error("demo: the app did not finish within %.0f s", f.timeout_s)
            finally:
                _stop(app)
    finally:
        if f.lockstep and app_status is not None:  # the simulator ends its own record after the app's
            with contextlib.suppress(subprocess.TimeoutExpired):
                sim.wait(STOP_TIMEOUT_S)
        _stop(sim)
    return app_status


def _lost_a_port(out_dir: Path) -> bool:
    """The app stopped at its start on a port another process held (its log names EADDRINUSE) before
    any flight log: nothing flew, so the flight may start again."""
    log_path = out_dir / "app.log"
    if any(out_dir.glob("flight-*.csv")) or not log_path.is_file():
        return False
    return PORT_TAKEN_TEXT in log_path.read_text(encoding="utf-8", errors="replace")


def _read_csv(path: Path) -> dict[str, list[float]]:
    import csv

    with path.open(newline="") as fh:
        reader = csv.DictReader(line for line in fh if not line.startswith("#"))
        cols: dict[str, list[float]] = {k: [] for k in reader.fieldnames or ()}
        for row in reader:
            for k, v in row.items():
                try:
                    cols[k].append(float(v))
                except (TypeError, ValueError):
                    cols[k].append(math.nan)
    return cols


def _yaw(qw: float, qx: float, qy: float, qz: float) -> float:
    return math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))


def overshoot_m(
    north_m: list[float],
    east_m: list[float],
    start_ned_m: tuple[float, float, float] | Any,
    goal_ned_m: tuple[float, float, float] | Any,
) -> float:
    """How far the vehicle went past the goal along the horizontal start-to-goal direction (m, >= 0)."""
    dn, de = goal_ned_m[0] - start_ned_m[0], goal_ned_m[1] - start_ned_m[1]
    length = math.hypot(dn, de)
    if length < 1e-9 or not north_m:
        return 0.0
    un, ue = dn / length, de / length
    past = ((n - goal_ned_m[0]) * un + (e - goal_ned_m[1]) * ue for n, e in zip(north_m, east_m, strict=True))
    return max(0.0, max(past))


def _world_edits(sim_extra: list[str] | None) -> list[str]:
    """The ``--set world.KEY=VALUE`` edits among squeeze-sim's extra arguments, as world overrides."""
    args = list(sim_extra or ())
    return [
        value.removeprefix("world.")
        for flag, value in itertools.pairwise(args)
        if flag == "--set" and value.startswith("world.")
    ]


def summarize(
    truth_csv: Path, flight_log: Path | None, world: str, world_overrides: list[str] | None = None
) -> dict[str, Any]:
    """Success, height loss, time in the obstacle, peak fold, yaw change: from the simulator's truth, in
    the world as flown (its file with squeeze-sim's ``world.*`` overrides)."""
    from squeeze_onboard.sim.world import load_world

    w = load_world(world, world_overrides or [])
    spec = load_mission_file(REPO_ROOT / "config" / "missions" / f"{world}.yaml")
    if not truth_csv.is_file():
        return {"success": False, "reason": f"no ground truth at {truth_csv}"}
    t = _read_csv(truth_csv)
    n = len(t["time_s"])
    if n == 0:
        return {"success": False, "reason": "empty ground truth"}
    goal = w.goal_ned_m
    start_alt = -w.start_ned_m[2]
    north, east, down = t["north_m"], t["east_m"], t["down_m"]
    b1, b2 = t["beta1_rad"], t["beta2_rad"]
    # The obstacle region along the flight (north) axis, from the world's obstacles.
    if w.obstacles:
        lo = min(o.min_ned_m[0] for o in w.obstacles)
        hi = max(o.max_ned_m[0] for o in w.obstacles)
    else:
        lo = hi = math.nan
    inside = [i for i in range(n) if lo <= north[i] <= hi and down[i] < -0.2]
    dt = (t["time_s"][-1] - t["time_s"][0]) / max(n - 1, 1)
    closest = min(math.dist((north[i], east[i], down[i]), goal) for i in range(n))
    # Hover at the goal: the position when the mission's legs end is the closest approach while airborne.
    crashed = any(c > 0.5 for c in t["crashed"])
    fold = [max(math.pi / 2 - b1[i], math.pi / 2 - b2[i]) for i in range(n)]
    peak_fold = max(fold)
    folded_inside = bool(inside) and max(fold[i] for i in inside) > FOLD_DETECT_RAD
    after = [i for i in range(n) if not math.isnan(hi) and north[i] > hi + 0.3]
    back_unfolded = (
        (max(fold[i] for i in after[-50:]) < UNFOLDED_TOL_RAD) if after else fold[-1] < UNFOLDED_TOL_RAD
    )
    # Airborne above the floor effects: yaw while sitting or touching down is not the flight's.
    flying = [i for i in range(n) if t["on_ground"][i] < 0.5 and -down[i] > AIRBORNE_MIN_ALT_M]
    cruise = [
        i
        for i in flying
        if north[i] < (lo if not math.isnan(lo) else goal[0]) - 0.1 and -down[i] > 0.5 * start_alt
    ]
    cruise_alt = (sum(-down[i] for i in cruise[-60:]) / len(cruise[-60:])) if cruise else start_alt
    # The flight to the goal: up to the first arrival within tolerance (then hover and landing follow,
    # and a landing short of the goal is not a height loss).
    arrived = next(
        (i for i in range(n) if math.dist((north[i], east[i], down[i]), goal) <= GOAL_TOLERANCE_M), n
    )
    window = [
        i
        for i in flying
        if i <= arrived
        and (lo - 0.2 if not math.isnan(lo) else OPEN_WINDOW_START_M)
        <= north[i]
        <= (hi + 0.5 if not math.isnan(hi) else goal[0])
    ]
    height_loss = max((cruise_alt - -down[i] for i in window), default=0.0)
    overshoot = overshoot_m(north, east, w.start_ned_m, goal)
    yaws = [_yaw(t["qw"][i], t["qx"][i], t["qy"][i], t["qz"][i]) for i in flying] or [0.0]
    yaw_change = max(abs(math.remainder(y - yaws[0], 2 * math.pi)) for y in yaws)
    obstacle_ok = (folded_inside and back_unfolded) if w.obstacles else True
    success = closest <= GOAL_TOLERANCE_M and not crashed and obstacle_ok
    reason = (
        []
        if success
        else [
            r
            for r, bad in (
                (
                    f"closest approach to the goal {closest:.3f} m > {GOAL_TOLERANCE_M} m",
                    closest > GOAL_TOLERANCE_M,
                ),
                ("crashed", crashed),
                ("arms did not fold in the obstacle", bool(w.obstacles) and not folded_inside),
                ("arms not back to 90 deg after the obstacle", bool(w.obstacles) and not back_unfolded),
            )
            if bad
        ]
    )
    return {
        "success": success,
        "reason": "; ".join(reason),
        "mission": spec.name,
        "goal_error_m": closest,
        "overshoot_m": overshoot,
        "crashed": crashed,
        "height_loss_m": height_loss,
        "time_in_obstacle_s": len(inside) * dt,
        "contact_time_s": sum(1 for i in flying if t["contact_count"][i] > 0) * dt,
        "peak_fold_deg": math.degrees(peak_fold),
        "arms_folded_in_obstacle": folded_inside,
        "arms_back_to_90_deg": back_unfolded,
        "yaw_change_deg": math.degrees(yaw_change),
        "final_yaw_deg": math.degrees(yaws[-1]),  # NED heading at the last airborne sample
        "flight_log": str(flight_log) if flight_log else None,
        "ground_truth_csv": str(truth_csv),
    }


def format_summary(s: dict[str, Any]) -> str:
    lines = [
        f"SQUEEZE demo: world {s.get('world')}, mode {s.get('mode')}: "
        f"{'SUCCESS' if s.get('success') else 'FAILED'}"
    ]
    if s.get("reason"):
        lines.append(f"  why: {s['reason']}")
    for key, label, fmt in (
        ("goal_error_m", "goal error", "{:.3f} m"),
        ("overshoot_m", "overshoot past the goal", "{:.3f} m"),
        ("height_loss_m", "height loss", "{:.3f} m"),
        ("time_in_obstacle_s", "time in the obstacle", "{:.2f} s"),
        ("contact_time_s", "time in contact", "{:.2f} s"),
        ("peak_fold_deg", "peak arm fold", "{:.1f} deg"),
        ("yaw_change_deg", "yaw change", "{:.1f} deg"),
        ("wall_time_s", "wall time", "{:.1f} s"),
    ):
        if key in s and isinstance(s[key], int | float):
            lines.append(f"  {label}: {fmt.format(s[key])}")
    for key in ("crashed", "arms_folded_in_obstacle", "arms_back_to_90_deg", "app_exit_status"):
        if key in s:
            lines.append(f"  {key.replace('_', ' ')}: {s[key]}")
    for key in ("flight_log", "ground_truth_csv"):
        if s.get(key):
            lines.append(f"  {key.replace('_', ' ')}: {s[key]}")
    for p in s.get("plots", []):
        lines.append(f"  plot: {p}")
    return "\n".join(lines)
