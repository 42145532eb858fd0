"""``squeeze-sim``: the simulated SQUEEZE, its mock PX4 and its sensors in one process (issue 3).

It serves, on loopback, exactly what the real vehicle offers the companion computer: MAVLink 2 on the
PX4 SITL endpoints (API link binds 14580 and sends to 14540; GCS link binds 18570 and sends to
14550; optionally a pty/serial link), an OptiTrack Motive NatNet server and the arm-IMU hub on a pty.
See docs/SIMULATOR.md for everything below and ``squeeze-sim --help`` for the options.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from types import FrameType

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.protocol.px4_param import parse_assignment
from squeeze_onboard.px4sitl.launcher import PX4_SITL_DIR_ENV, Px4SitlError, find_px4_sitl
from squeeze_onboard.px4sitl.runner import Px4RunStats, Px4SimRunner
from squeeze_onboard.settings.loader import add_override_argument
from squeeze_onboard.sim.world import load_world
from squeeze_onboard.sim_config import load_sim_config, load_vehicle
from squeeze_onboard.simulator.runner import RunStats, SimRunner
from squeeze_onboard.simulator.stage_times import instrument

DEFAULT_SIM_CONFIG = Path("config/sim.yaml")
DEFAULT_VEHICLE_CONFIG = Path("config/squeeze.yaml")
DEFAULT_LOG_ROOT = Path("logs")  # the app's logging.directory default: both records side by side

_EPILOG = """\
lockstep: the simulation does not follow the wall clock; each loop iteration drains all pending
input, then advances one autopilot period (4 ms) at once, as fast as the CPU allows. Runs are then
repeatable for a given --seed and input sequence (scripted runs with --duration, in-process tests
through squeeze_onboard.simulator.runner.SimRunner.advance). Clients on the wall clock (MAVSDK, the
app) see time run fast: use real time (--speed 1) for them, or --clock-port.

--clock-port: the app runs on the simulator's clock (docs/LOCKSTEP.md): `squeeze-onboard run
--lockstep udp://127.0.0.1:PORT` attaches, and the simulation advances one period whenever the app
has answered the last, as fast as both allow and with the same result for the same --seed.

overrides: --set physics.KEY=V, autopilot.KEY=V, sensors.natnet.KEY=V, sensors.arm_imu.KEY=V,
vehicle.KEY=V, world.KEY=V (values in YAML syntax, degrees for *_deg keys); e.g.
--set autopilot.px4_params='[EKF2_EV_CTRL=0]' --set vehicle.arm_mass_kg=0.1
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="squeeze-sim",
        description="Simulated SQUEEZE with a mock PX4 autopilot (MAVLink 2 on the PX4 SITL UDP "
        "endpoints), an OptiTrack NatNet server and the arm-IMU hub on a pty.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--world",
        default="open",
        help="world name in config/worlds (open, gap, passageway) or a world YAML file (default: open)",
    )
    p.add_argument(
        "--vehicle",
        type=Path,
        default=None,
        help="app config whose 'vehicle' section is the "
        f"airframe (default: {DEFAULT_VEHICLE_CONFIG} if present, else built-in defaults)",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help=f"simulator config (default: {DEFAULT_SIM_CONFIG} if present, else built-in defaults)",
    )
    add_override_argument(p, "override a config value (repeatable; see below)")
    p.add_argument(
        "--firmware",
        choices=("px4", "squeeze"),
        default=None,
        help="px4: stock PX4 cascade; squeeze: the paper's adaptive attitude loop fed by SQZGEOM "
        "(default: autopilot.firmware)",
    )
    p.add_argument(
        "--autopilot",
        choices=("mock", "px4-sitl"),
        default="mock",
        help="mock: the built-in mock PX4; px4-sitl: real PX4 SITL firmware with this simulator as its "
        f"simulator (HIL over TCP 4560+N; the build from --px4-dir or ${PX4_SITL_DIR_ENV})",
    )
    p.add_argument(
        "--px4-dir", type=Path, default=None, help=f"PX4 SITL build (default: ${PX4_SITL_DIR_ENV})"
    )
    p.add_argument(
        "--px4-instance", type=int, default=None, help="PX4 instance number N (default: the first free one)"
    )
    p.add_argument(
        "--px4-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a PX4 parameter set at boot after the SQUEEZE airframe (repeatable)",
    )
    p.add_argument("--rigid", action="store_true", help="lock both arms unfolded (a conventional quadrotor)")
    p.add_argument("--seed", type=int, default=0, help="seed of the autopilot sensor noise and physics (0)")
    p.add_argument(
        "--stage-times",
        action="store_true",
        help="time each stage of a tick and print the means per tick on exit (simulator/stage_times.py)",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="sim seconds per wall second: 1 = real time (what the app needs), >1 faster",
    )
    p.add_argument("--lockstep", action="store_true", help="no wall-clock pacing (see below)")
    p.add_argument(
        "--clock-port",
        type=int,
        default=None,
        metavar="PORT",
        help="serve the lockstep clock on this UDP port (0 = any; the info file says which): hold at "
        "t = 0 until `squeeze-onboard run --lockstep udp://127.0.0.1:PORT` attaches, then advance only "
        "when it has answered each tick (docs/LOCKSTEP.md); mock autopilot only",
    )
    p.add_argument(
        "--after-detach-s",
        type=float,
        default=None,
        metavar="S",
        help="with --clock-port: once the app detaches, run S more sim seconds without pacing and "
        "stop (a repeatable end of the record); default: follow the wall clock until stopped, so a "
        "restarted app can attach again",
    )
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S sim seconds")
    p.add_argument(
        "--log-dir",
        type=Path,
        default=None,
        help="write the ground truth of the flight to DIR/ground_truth.csv "
        f"(default: {DEFAULT_LOG_ROOT}/sim-<UTC time>-<pid>)",
    )
    p.add_argument("--no-log", action="store_true", help="do not record the ground truth")
    p.add_argument(
        "--info-file",
        type=Path,
        default=None,
        help="write the served endpoints (MAVLink, NatNet, arm-IMU pty, pid) as JSON here",
    )
    p.add_argument("--mocap-rate-hz", type=float, default=None, help="NatNet frame rate (default 120)")
    p.add_argument("--api-port", type=int, default=None, help="UDP port the API link binds (14580; 0 = any)")
    p.add_argument("--api-remote-port", type=int, default=None, help="UDP port the API link sends to (14540)")
    p.add_argument("--gcs-port", type=int, default=None, help="UDP port the GCS link binds (18570; 0 = any)")
    p.add_argument("--gcs-remote-port", type=int, default=None, help="UDP port the GCS link sends to (14550)")
    p.add_argument("--no-gcs", action="store_true", help="do not serve the GCS link")
    p.add_argument(
        "--serial",
        default=None,
        metavar="DEVICE|pty",
        help="also speak MAVLink on a serial device, or on a new pty ('pty')",
    )
    p.add_argument(
        "--natnet-command-port", type=int, default=None, help="NatNet command port (1510; 0 = any)"
    )
    p.add_argument("--natnet-data-port", type=int, default=None, help="NatNet data port (1511; 0 = any)")
    p.add_argument("--no-sensors", action="store_true", help="no NatNet server and no arm-IMU pty")
    p.add_argument("--quiet", action="store_true", help="print only errors")
    return p


def _cli_overrides(args: argparse.Namespace) -> list[str]:
    out = []
    pairs = (
        ("autopilot.firmware", args.firmware),
        ("autopilot.api_bind_port", args.api_port),
        ("autopilot.api_remote_port", args.api_remote_port),
        ("autopilot.gcs_bind_port", args.gcs_port),
        ("autopilot.gcs_remote_port", args.gcs_remote_port),
        ("autopilot.serial_device", args.serial),
        ("sensors.natnet.rate_hz", args.mocap_rate_hz),
        ("sensors.natnet.command_port", args.natnet_command_port),
        ("sensors.natnet.data_port", args.natnet_data_port),
    )
    for key, value in pairs:
        if value is not None:
            out.append(f"{key}={value}")
    if args.no_gcs:
        out.append("autopilot.gcs_enabled=false")
    return out


def _default_path(explicit: Path | None, default: Path) -> Path | None:
    if explicit is not None:
        return explicit
    return default if default.is_file() else None


# Options that name the mock's own MAVLink endpoints or firmware: PX4 SITL owns those itself.
_MOCK_ONLY_OPTIONS = ("firmware", "api_port", "api_remote_port", "gcs_port", "gcs_remote_port", "serial",
                      "clock_port", "after_detach_s")


def make_runner(args: argparse.Namespace) -> SimRunner | Px4SimRunner:
    """Build the runner the parsed arguments describe (ConfigError / ValueError / OSError on bad input)."""
    overrides = list(args.overrides) + _cli_overrides(args)
    vehicle_o = [o for o in overrides if o.startswith("vehicle.")]
    world_o = [o.removeprefix("world.") for o in overrides if o.startswith("world.")]
    sim_o = [o for o in overrides if not o.startswith(("vehicle.", "world."))]
    config = load_sim_config(_default_path(args.config, DEFAULT_SIM_CONFIG), sim_o)
    vehicle = load_vehicle(_default_path(args.vehicle, DEFAULT_VEHICLE_CONFIG), vehicle_o)
    world = load_world(args.world, world_o)
    log_dir = args.log_dir
    if log_dir is None and not args.no_log:
        stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
        log_dir = DEFAULT_LOG_ROOT / f"sim-{stamp}-{os.getpid()}"
    if args.autopilot == "px4-sitl":
        given = [f"--{o.replace('_', '-')}" for o in _MOCK_ONLY_OPTIONS if getattr(args, o) is not None]
        if given or args.no_gcs:
            raise ConfigError(
                f"{', '.join(given or ['--no-gcs'])}: not with --autopilot px4-sitl (PX4 owns its MAVLink "
                "ports: the onboard link binds 14580+N and sends to 14540+N)"
            )
        px4_params = {}
        for text in args.px4_param:
            name, value = parse_assignment(text, "--px4-param")
            px4_params[name] = value
        return Px4SimRunner(
            config,
            config.px4_sitl,
            vehicle,
            world,
            find_px4_sitl(args.px4_dir),
            rigid=args.rigid,
            seed=args.seed,
            speed=args.speed,
            lockstep=args.lockstep,
            log_dir=log_dir,
            enable_sensors=not args.no_sensors,
            instance=args.px4_instance,
            px4_params=px4_params,
        )
    return SimRunner(
        config,
        vehicle,
        world,
        rigid=args.rigid,
        seed=args.seed,
        speed=args.speed,
        lockstep=args.lockstep,
        log_dir=log_dir,
        enable_sensors=not args.no_sensors,
        clock_port=args.clock_port,
        after_detach_s=args.after_detach_s,
    )


def _describe(runner: SimRunner | Px4SimRunner) -> str:
    info = runner.info()
    lines = [
        f"squeeze-sim pid {info['pid']}: world {info['world']}, firmware {info['firmware']}, "
        f"{'lockstep' if runner.lockstep else f'speed {runner.speed:g}x'}"
    ]
    for name, ep in info["mavlink"].items():
        if ep["type"] == "udp":
            lines.append(
                f"  MAVLink {name}: udp bind {ep['bind_host']}:{ep['bind_port']} -> "
                f"{ep['remote_host']}:{ep['remote_port']}  (client: udpin://127.0.0.1:{ep['remote_port']})"
            )
        else:
            lines.append(f"  MAVLink {name}: serial {ep['path']}")
    if info["natnet"] is not None:
        n = info["natnet"]
        lines.append(
            f"  NatNet: server {n['server_address']} command {n['command_port']} data {n['data_port']} "
            f"({'multicast ' + n['multicast_address'] if n['multicast'] else 'unicast'}), "
            f"rigid body {n['rigid_body_id']} '{n['rigid_body_name']}' at {n['rate_hz']:g} Hz"
        )
    if info["arm_imu_pty"] is not None:
        lines.append(f"  arm IMUs: {info['arm_imu_pty']}")
    if info["ground_truth_csv"] is not None:
        lines.append(f"  ground truth: {info['ground_truth_csv']}")
    return "\n".join(lines)


def _stats_line(stats: RunStats | Px4RunStats) -> str:
    line = f"sim time {stats.sim_time_s:.2f} s after {stats.wall_time_s:.2f} s wall"
    line += f", {stats.overruns} overruns"
    if isinstance(stats, Px4RunStats):
        return line + f", {stats.actuator_timeouts} steps PX4 did not answer in time"
    line += f", loop busy {100 * stats.busy_fraction:.0f} %"
    if stats.ticks:
        line += f", CPU {1e6 * stats.cpu_s / stats.ticks:.0f} us per tick"
    if stats.signing is not None:
        c = stats.signing
        line += (
            f"; signing: {c.accepted} accepted, refused {c.unsigned} unsigned, "
            f"{c.bad_signature} badly signed, {c.replayed} replayed, {c.setup_refused} SETUP_SIGNING"
        )
    return line


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        runner = make_runner(args)
    except (ConfigError, ValueError) as exc:
        print(f"squeeze-sim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"squeeze-sim: error: {exc.strerror or exc}", file=sys.stderr)
        return 1
    stop = False

    def on_signal(signum: int, frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if isinstance(runner, Px4SimRunner):
            runner.start(lambda: stop)
        if args.info_file is not None:
            runner.write_info_file(args.info_file)
        if not args.quiet:
            print(_describe(runner), flush=True)
        stages = instrument(runner) if args.stage_times and isinstance(runner, SimRunner) else None
        stats = runner.run(args.duration, lambda: stop)
        if not args.quiet:
            print(f"squeeze-sim: stopped: {_stats_line(stats)}", flush=True)
        if stages is not None:
            print(f"squeeze-sim: stage times: {stages.report(stats.ticks)}", flush=True)
    except Px4SitlError as exc:
        print(f"squeeze-sim: error: {exc}", file=sys.stderr)
        return 1
    finally:
        runner.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
        if args.info_file is not None:
            args.info_file.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
