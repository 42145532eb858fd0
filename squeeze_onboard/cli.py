"""``squeeze-onboard``: the onboard service and its tools.

    squeeze-onboard run --config config/squeeze.yaml      # the service (systemd runs this)
    squeeze-onboard demo [--world passageway] [--mode px4] [--json]
    squeeze-onboard check-config config/squeeze.yaml
    squeeze-onboard plot logs/flight-....csv [--world passageway] [--out DIR]
    squeeze-onboard evaluate [...]                         # the evaluation suite (docs/EVALUATION.md)
    squeeze-onboard clear-abort [--state-dir DIR]          # clear the abort latch (after a person checked)

Every command takes ``--set key.path=value`` overrides (repeatable), applied on top of the config file.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import os
import sys
from pathlib import Path

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.extras import MissingExtraError
from squeeze_onboard.settings.loader import add_override_argument

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG = REPO_ROOT / "config" / "squeeze.yaml"
# Lockstep (docs/LOCKSTEP.md), wall-clock seconds: how long the app waits for its sensor transports
# before attaching anyway; how long a tick may wait for inputs the simulator announced before the app
# goes on without them (a lost datagram: logged and counted); how often its watch thread looks.
LOCKSTEP_ATTACH_TIMEOUT_S = 10.0
LOCKSTEP_STALL_TIMEOUT_S = 2.0
LOCKSTEP_WATCH_PERIOD_S = 0.005
# ... and how long a tick waits for a MAVSDK call running on another thread to hand back its result.
LOCKSTEP_FOREIGN_JOB_GRACE_S = 0.02

log = logging.getLogger("squeeze_onboard.cli")


def setup_logging(level: str) -> None:
    # Under systemd journald stamps every line; on a terminal we add the time ourselves.
    fmt = (
        "%(levelname)s %(name)s: %(message)s"
        if os.environ.get("JOURNAL_STREAM")
        else "%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    logging.basicConfig(level=level, format=fmt, stream=sys.stderr, force=True)
    logging.getLogger("squeeze_onboard").setLevel(level)


def _add_set(p: argparse.ArgumentParser) -> None:
    add_override_argument(p, "override a config key (YAML value), e.g. --set control.mode=attitude")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="squeeze-onboard", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run the onboard app (the service)")
    run.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    run.add_argument(
        "--log-dir", type=Path, default=None, help="flight log folder (default: logging.directory)"
    )
    run.add_argument(
        "--lockstep",
        metavar="udp://HOST:PORT",
        default=None,
        help="take time from squeeze-sim's lockstep clock at this address (its --clock-port; "
        "docs/LOCKSTEP.md) instead of the wall clock: simulation only",
    )
    _add_set(run)
    demo = sub.add_parser("demo", help="fly the mission in the simulator (two processes, UDP and a pty)")
    demo.add_argument("--world", choices=("gap", "passageway", "open"), default="passageway")
    demo.add_argument("--mode", choices=("px4", "attitude", "squeeze-firmware"), default=None)
    demo.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    demo.add_argument(
        "--autopilot",
        choices=("mock", "px4-sitl"),
        default="mock",
        help="mock: squeeze-sim's mock PX4; px4-sitl: real PX4 SITL firmware (--px4-dir or $PX4_SITL_DIR)",
    )
    demo.add_argument("--px4-dir", type=Path, default=None, help="PX4 SITL build (default: $PX4_SITL_DIR)")
    demo.add_argument("--out", type=Path, default=Path("demo-output"), help="logs and plots go here")
    demo.add_argument("--timeout", type=float, default=120.0, help="give up after this many seconds")
    demo.add_argument("--no-plots", action="store_true")
    demo.add_argument(
        "--lockstep",
        action="store_true",
        help="the app on the simulator's clock (docs/LOCKSTEP.md): faster than real time, repeatable",
    )
    demo.add_argument("--json", action="store_true", help="print the summary as JSON")
    demo.add_argument("--seed", type=int, default=None, help="the simulator's seed (squeeze-sim --seed)")
    demo.add_argument(
        "--px4-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="with --autopilot px4-sitl: a PX4 parameter set at boot (squeeze-sim --px4-param), e.g. "
        "SDLOG_PROFILE=25 to log the allocator at full rate for tools/px4_allocation_replay.py",
    )
    _add_set(demo)
    check = sub.add_parser("check-config", help="validate a config file (and its mission)")
    check.add_argument("file", type=Path)
    _add_set(check)
    plot = sub.add_parser("plot", help="the paper's figures from a flight log (PNG)")
    plot.add_argument("log", type=Path)
    plot.add_argument("--world", default=None, help="world to draw (default: from the log's mission)")
    plot.add_argument("--truth", type=Path, default=None, help="the simulator's ground-truth CSV")
    plot.add_argument("--out", type=Path, default=None, help="folder for the PNGs (default: beside the log)")
    _add_set(plot)
    clear = sub.add_parser(
        "clear-abort",
        help="clear the abort latch (runtime/latch.py) so the next start may fly; says what it cleared",
    )
    clear.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    clear.add_argument(
        "--state-dir",
        type=Path,
        default=None,
        help="the service's state directory (default: failsafe.state_directory, $STATE_DIRECTORY, ./state; "
        "the installed service's is /var/lib/squeeze-onboard)",
    )
    _add_set(clear)
    keygen = sub.add_parser(
        "keygen", help="write a new MAVLink signing key (32 random bytes, mode 0600): link.signing.key_file"
    )
    keygen.add_argument("path", type=Path)
    keygen.add_argument("--force", action="store_true", help="replace an existing key file")
    evaluate = sub.add_parser(
        "evaluate", add_help=False, help="the evaluation suite (squeeze_onboard/evaluation; see its --help)"
    )
    evaluate.add_argument("args", nargs=argparse.REMAINDER)
    return parser


def cmd_evaluate(args: argparse.Namespace) -> int:
    from squeeze_onboard.evaluation.cli import cli_main
    from squeeze_onboard.extras import MissingExtraError, require

    try:
        require("tqdm", "eval", "squeeze-onboard evaluate")
    except MissingExtraError as exc:
        print(f"squeeze-onboard evaluate: {exc}", file=sys.stderr)
        return 1

    return cli_main(args.args)


def cmd_keygen(args: argparse.Namespace) -> int:
    from squeeze_onboard.runtime.signing import write_key

    try:
        write_key(args.path, overwrite=args.force)
    except FileExistsError:
        print(f"squeeze-onboard keygen: {args.path} exists (--force replaces it)", file=sys.stderr)
        return 1
    print(f"wrote a 32-byte MAVLink signing key to {args.path} (mode 0600); set link.signing.key_file to it")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from squeeze_onboard.drivers.factory import make_arm_imu_source, make_mocap_source
    from squeeze_onboard.runtime.app import OnboardApp
    from squeeze_onboard.runtime.config import load_app_config
    from squeeze_onboard.runtime.link import MavlinkLink
    from squeeze_onboard.runtime.lockstep import (
        LockstepGate,
        LockstepLoop,
        Pacer,
        WallClockPacer,
        parse_clock_url,
    )

    config = load_app_config(args.config, args.overrides)
    setup_logging(config.logging.level)
    simulator_clock = parse_clock_url(args.lockstep) if args.lockstep else None
    loop_factory = LockstepLoop if simulator_clock is not None else asyncio.new_event_loop
    with asyncio.Runner(loop_factory=loop_factory) as runner:
        loop = runner.get_loop()
        # One code path in both modes: the app's clock is the loop's, readers stamp with the pacer's.
        pacer: Pacer
        if simulator_clock is not None:
            assert isinstance(loop, LockstepLoop)
            pacer = LockstepGate(
                loop, simulator_clock, attach_timeout_s=LOCKSTEP_ATTACH_TIMEOUT_S,
                stall_timeout_s=LOCKSTEP_STALL_TIMEOUT_S, watch_period_s=LOCKSTEP_WATCH_PERIOD_S,
                foreign_job_grace_s=LOCKSTEP_FOREIGN_JOB_GRACE_S,
            )
        else:
            pacer = WallClockPacer(loop)
        app = OnboardApp(
            config,
            config_path=args.config,
            mocap=make_mocap_source(config.mocap, clock=pacer.thread_time),
            arm_imu=make_arm_imu_source(config.arm_imu, clock=pacer.thread_time),
            link_factory=lambda bridge: MavlinkLink(config.link, bridge, clock=loop.time),
            clock=loop.time,
            log_dir=args.log_dir,
            pacer=pacer,
        )
        app.set_overrides(tuple(args.overrides))
        return runner.run(app.run())


def cmd_clear_abort(args: argparse.Namespace) -> int:
    from squeeze_onboard.runtime.config import load_app_config
    from squeeze_onboard.runtime.latch import AbortLatch, state_directory

    if args.state_dir is not None:
        directory = args.state_dir
    else:
        directory = state_directory(load_app_config(args.config, args.overrides).failsafe.state_directory)
    latch = AbortLatch(directory)
    cleared = latch.clear()
    if not cleared:
        print(f"no abort latch set in {latch.directory}: nothing cleared")
        return 0
    for line in cleared:
        print(f"cleared {line}")
    print("the next start of the service may arm and fly (mission.autostart)")
    return 0


def cmd_check_config(args: argparse.Namespace) -> int:
    from squeeze_onboard.runtime.config import load_app_config
    from squeeze_onboard.runtime.mission import load_mission

    config = load_app_config(args.file, args.overrides)
    mission = load_mission(config.mission, args.file.parent)
    print(
        f"{args.file}: OK (control.mode {config.control.mode}, link {config.link.url}, "
        f"mission {mission.name} with {len(mission.segments)} legs)"
    )
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from squeeze_onboard.demo.launcher import run_demo

    setup_logging("INFO")
    if args.px4_param and args.autopilot != "px4-sitl":
        raise ConfigError(
            "--px4-param: only with --autopilot px4-sitl (the mock's PX4 parameters are "
            "autopilot.px4_params in config/sim.yaml)"
        )
    sim_extra = [] if args.seed is None else ["--seed", str(args.seed)]
    for text in args.px4_param:
        sim_extra += ["--px4-param", text]
    summary = run_demo(
        world=args.world,
        mode=args.mode,
        config_path=args.config,
        out_dir=args.out,
        overrides=list(args.overrides),
        timeout_s=args.timeout,
        plots=not args.no_plots,
        sim_extra=sim_extra,
        autopilot=args.autopilot,
        px4_dir=args.px4_dir,
        lockstep=args.lockstep,
    )
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True))
    else:
        from squeeze_onboard.demo.launcher import format_summary

        print(format_summary(summary))
    return 0 if summary.get("success") else 1


def cmd_plot(args: argparse.Namespace) -> int:
    from squeeze_onboard.demo.plots import plot_flight

    out = args.out if args.out is not None else args.log.parent
    for path in plot_flight(args.log, out, world=args.world, truth_csv=args.truth):
        print(path)
    return 0


COMMANDS = {
    "run": cmd_run,
    "clear-abort": cmd_clear_abort,
    "check-config": cmd_check_config,
    "demo": cmd_demo,
    "plot": cmd_plot,
    "evaluate": cmd_evaluate,
    "keygen": cmd_keygen,
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["evaluate"]:
        # Everything after "evaluate" belongs to the evaluation suite's own parser (argparse's REMAINDER
        # would not pass a leading option such as --help through).
        return cmd_evaluate(argparse.Namespace(args=argv[1:]))
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        print(f"squeeze-onboard {args.command}: invalid configuration: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file named on the command line is missing, unreadable or a folder
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"squeeze-onboard {args.command}: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except MissingExtraError as exc:  # plot without matplotlib: says which extra installs it
        print(f"squeeze-onboard {args.command}: {exc}", file=sys.stderr)
        return 1
    except UnicodeDecodeError as exc:  # a binary file given where a text file (log, config) belongs
        print(f"squeeze-onboard {args.command}: not a text file ({exc})", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
