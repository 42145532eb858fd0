#!/usr/bin/env python3
"""Full-stack lockstep flights (docs/LOCKSTEP.md): speed against real time, and bit-reproducibility.

Flies ``--runs`` demo flights (squeeze-sim and ``squeeze-onboard run`` as two processes, the mock
autopilot, ``demo.launcher.run_demo(lockstep=True)``) of one world and one simulator seed, and reports
for each the simulated time (the ground truth's last row), the wall time, their ratio (the real-time
factor) and the SHA-256 of its ground-truth CSV. ``--load`` runs that many busy loops beside the
flights (``--load 2`` loads both cores of this machine): a lockstep flight must then be slower but the
same file. Each run also reports the CPU time per tick of each process, as each logs it at its end:
the simulator's over its whole run (``squeeze-sim: stopped: ... CPU N us per tick``), the app's from its
HELLO to its BYE (``lockstep: detached ... process CPU N us per tick``), all threads.

``--cpu N`` runs both processes of every flight on core N only (``run_demo(cpus=...)``; repeatable).
``--stages`` has the simulator time each stage of its tick (``squeeze-sim --stage-times``) and reports
the means per tick (wall time, in the simulator's process).

``--profile`` samples both processes of the first run with py-spy (``pip install py-spy``; ``record
--nonblocking --gil``: the thread holding the GIL, so Python's own work, not the system calls that
release it) and prints, per process, the time per tick in named stages (a function and everything it
calls) and the functions with the most time of their own. The samples are written to the output folder
(``profile-sim.txt``, ``profile-app.txt``, py-spy's raw format).

    tools/bench_lockstep.py [--world passageway] [--seed 0] [--runs 2] [--load 0] [--cpu N] [--json]
                            [--stages] [--profile]

Goal (issue 23): a passageway flight at 10x real time or more on this 2-core machine; the ground truth
of every run identical, loaded or not. Exit status 1 when the runs' ground truths differ or a flight
failed.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from squeeze_onboard.demo.launcher import run_demo

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "squeeze.yaml"
FLIGHT_TIMEOUT_S = 600.0  # wall s: a lockstep flight on a loaded host may run slower than real time
TICK_S = 0.004  # the simulator's autopilot period (config/sim.yaml autopilot.loop_rate_hz 250 Hz)
SIM_CPU_RE = re.compile(r"squeeze-sim: stopped: .* CPU (\d+) us per tick")
STAGES_RE = re.compile(r"squeeze-sim: stage times: (.*) \(us per tick\)")
APP_CPU_RE = re.compile(r"lockstep: detached .* after (\d+) ticks; process CPU (\d+) us per tick")
PROFILE_RATE_HZ = 500  # py-spy samples per second
WATCH_PERIOD_S = 0.02  # how often --profile looks for the flight's processes
ROLES = {"squeeze_onboard.sim_cli": "sim", "squeeze_onboard.cli": "app"}
# --profile's stages: a label and the frames (py-spy's "function (file)") that start it; a sample
# counts in a stage when the stage's frame is on its stack. Nested stages each count (inclusive).
STAGES = {
    "sim": [
        ("sim tick (all of it)", "SimRunner.tick (squeeze_onboard/simulator/runner.py)"),
        ("  MAVLink read and decode", "UdpEndpoint.receive (squeeze_onboard/mockpx4/link.py)"),
        (
            "  autopilot: handle messages",
            "MockAutopilot.handle_message (squeeze_onboard/mockpx4/autopilot.py)",
        ),
        ("  autopilot: step", "MockAutopilot.step (squeeze_onboard/mockpx4/autopilot.py)"),
        ("    sensors", "SimulatedSensors.sample (squeeze_onboard/mockpx4/sensors.py)"),
        ("    estimator", "Estimator.update (squeeze_onboard/mockpx4/estimator.py)"),
        ("    commander", "Commander.update (squeeze_onboard/mockpx4/commander.py)"),
        ("    position control", "McPositionControl.update (squeeze_onboard/mockpx4/mc_position_control.py)"),
        (
            "    rate control and allocation",
            "McRateControl.update (squeeze_onboard/mockpx4/mc_rate_control.py)",
        ),
        ("    land detector", "LandDetector.update (squeeze_onboard/mockpx4/land_detector.py)"),
        ("    streams (emit)", "MavlinkHandler.emit (squeeze_onboard/mockpx4/mavlink_handler.py)"),
        ("  physics", "Simulation.step (squeeze_onboard/sim/simulation.py)"),
        ("  NatNet frames", "NatNetServer.tick (squeeze_onboard/emulators/natnet_server.py)"),
        ("  arm-IMU bytes", "ArmImuPty.tick (squeeze_onboard/emulators/arm_imu_pty.py)"),
        ("  ground truth", "GroundTruthRecorder.record (squeeze_onboard/sim/recorder.py)"),
        ("  MAVLink encode and send", "UdpEndpoint.send (squeeze_onboard/mockpx4/link.py)"),
        ("lockstep exchange", "LockstepServer.exchange (squeeze_onboard/simulator/lockstep.py)"),
    ],
    "app": [
        ("asyncio loop (all callbacks)", "BaseEventLoop._run_once (asyncio/base_events.py)"),
        ("  mocap hand-over", "OnboardApp._on_mocap (squeeze_onboard/runtime/app.py)"),
        ("    control step", "OnboardApp.step (squeeze_onboard/runtime/app.py)"),
        ("    vision to PX4", "OnboardApp._send_vision (squeeze_onboard/runtime/app.py)"),
        ("  arm-IMU samples", "OnboardApp._on_arm_sample (squeeze_onboard/runtime/app.py)"),
        ("  MAVLink decode", "MavlinkLink._on_bytes (squeeze_onboard/runtime/link.py)"),
        ("    MAVSDK's parser", "Mavsdk.pass_received_raw_bytes (mavsdk/mavsdk.py)"),
        ("  lockstep gate: datagram", "LockstepGate._on_datagram (squeeze_onboard/runtime/lockstep.py)"),
        ("  lockstep gate: release", "LockstepGate._release (squeeze_onboard/runtime/lockstep.py)"),
        ("  lockstep gate: ack", "LockstepGate._ack_when_idle (squeeze_onboard/runtime/lockstep.py)"),
        ("NatNet reader thread", "NatNetMocapSource._run (squeeze_onboard/drivers/natnet_source.py)"),
        ("arm-IMU reader thread", "SerialArmImuSource._run (squeeze_onboard/drivers/arm_imu_serial.py)"),
        ("MAVLink reader thread", "MavlinkLink._reader (squeeze_onboard/runtime/link.py)"),
        ("flight-log writer", "FlightLog._writer (squeeze_onboard/runtime/flightlog.py)"),
        ("lockstep watch thread", "LockstepGate._watch_body (squeeze_onboard/runtime/lockstep.py)"),
    ],
}


@contextlib.contextmanager
def busy_loops(count: int) -> Iterator[None]:
    """``count`` processes spinning in Python for as long as the block runs."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


class Profiler:
    """``py-spy record`` on each of this process's children that is a simulator or an app, once seen."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.files: dict[str, Path] = {}
        self._procs: list[subprocess.Popen[bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="profiler", daemon=True)

    def __enter__(self) -> Profiler:
        if shutil.which("py-spy") is None:
            raise SystemExit("--profile needs py-spy on PATH: pip install py-spy")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        for proc in self._procs:
            try:
                proc.wait(30.0)  # py-spy ends with its target and writes its file then
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def _watch(self) -> None:
        me = os.getpid()
        while not self._stop.wait(WATCH_PERIOD_S) and len(self.files) < len(ROLES):
            for pid, cmdline in _children(me):
                role = next((r for key, r in ROLES.items() if key in cmdline), None)
                if role is None or role in self.files:
                    continue
                path = self.out_dir / f"profile-{role}.txt"
                self.files[role] = path
                cmd = [
                    "py-spy",
                    "record",
                    "--nonblocking",
                    "--gil",
                    "-r",
                    str(PROFILE_RATE_HZ),
                    "-f",
                    "raw",
                    "-o",
                    str(path),
                    "--pid",
                    str(pid),
                ]
                self._procs.append(
                    subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                )


def _children(parent: int) -> list[tuple[int, str]]:
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent:
            out.append((int(entry), cmdline))
    return out


def profile_summary(path: Path, role: str, ticks: int, top: int) -> dict[str, Any]:
    """Stage times and the top functions of one py-spy raw file, in microseconds per tick."""
    own: Counter[str] = Counter()
    stages: Counter[str] = Counter()
    total = 0
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not count.isdigit():
            continue
        n = int(count)
        frames = [re.sub(r":\d+\)$", ")", f) for f in stack.split(";") if not f.startswith("process ")]
        total += n
        if frames:
            own[frames[-1]] += n
        present = set(frames)
        for label, frame in STAGES[role]:
            if frame in present:
                stages[label] += n
    us = 1e6 / PROFILE_RATE_HZ / max(1, ticks)
    return {
        "samples": total,
        "gil_held_us_per_tick": total * us,
        "stages_us_per_tick": {label: stages[label] * us for label, _ in STAGES[role]},
        "top_own_us_per_tick": {f: n * us for f, n in own.most_common(top)},
    }


def last_sim_time_s(csv_path: Path) -> float:
    """The ``time_s`` of the ground truth's last row (the first column)."""
    last = ""
    with csv_path.open() as fh:
        for line in fh:
            if line.strip() and not line.startswith("#"):
                last = line
    return float(last.split(",", 1)[0])


def fly_once(
    world: str, seed: int, out_dir: Path, stages: bool = False, cpus: frozenset[int] | None = None
) -> dict[str, Any]:
    summary = run_demo(
        world=world,
        mode=None,
        config_path=CONFIG,
        out_dir=out_dir,
        overrides=[],
        timeout_s=FLIGHT_TIMEOUT_S,
        plots=False,
        sim_extra=["--seed", str(seed), *(["--stage-times"] if stages else [])],
        lockstep=True,
        cpus=cpus,
    )
    truth = Path(summary["ground_truth_csv"]) if summary.get("ground_truth_csv") else None
    if truth is None or not truth.is_file():
        return {"success": False, "reason": summary.get("reason", "no ground truth")}
    sim_s = last_sim_time_s(truth)
    wall_s = float(summary["wall_time_s"])
    sim_cpu = SIM_CPU_RE.search((out_dir / "sim.log").read_text(errors="replace"))
    app_cpu = APP_CPU_RE.search((out_dir / "app.log").read_text(errors="replace"))
    stage_line = STAGES_RE.search((out_dir / "sim.log").read_text(errors="replace"))
    sim_stages = {}
    if stage_line:
        for item in stage_line.group(1).split(", "):
            name, _, us = item.rpartition(" ")
            sim_stages[name] = int(us)
    return {
        "success": bool(summary["success"]),
        "app_exit_status": summary.get("app_exit_status"),
        "sim_time_s": sim_s,
        "wall_time_s": wall_s,
        "realtime_factor": sim_s / wall_s,
        "ground_truth_sha256": hashlib.sha256(truth.read_bytes()).hexdigest(),
        "ground_truth_rows": truth.read_text().count("\n"),
        "ticks": round(sim_s / TICK_S),
        "sim_cpu_us_per_tick": int(sim_cpu.group(1)) if sim_cpu else None,
        "app_ticks": int(app_cpu.group(1)) if app_cpu else None,
        "app_cpu_us_per_tick": int(app_cpu.group(2)) if app_cpu else None,
        **({"sim_stages_us_per_tick": sim_stages} if stages else {}),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--world", default="passageway")
    p.add_argument("--seed", type=int, default=0, help="the simulator's seed (0)")
    p.add_argument("--runs", type=int, default=2, help="flights of the same seed (2)")
    p.add_argument("--load", type=int, default=0, help="busy loops running beside the flights (0)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument(
        "--cpu", type=int, action="append", default=None, help="run both processes on this core (repeatable)"
    )
    p.add_argument("--stages", action="store_true", help="the simulator times the stages of its tick")
    p.add_argument("--profile", action="store_true", help="py-spy both processes of the first run")
    p.add_argument("--top", type=int, default=25, help="--profile: functions listed per process (25)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: a temporary one)")
    args = p.parse_args(argv)
    if args.runs < 1 or args.load < 0:
        p.error("--runs must be at least 1 and --load at least 0")
    out = args.out or Path(tempfile.mkdtemp(prefix="bench-lockstep-"))
    cpus = frozenset(args.cpu) if args.cpu else None
    runs = []
    profile: dict[str, Any] = {}
    with busy_loops(args.load):
        for i in range(args.runs):
            if args.profile and i == 0:
                with Profiler(out / "run0") as prof:
                    runs.append(fly_once(args.world, args.seed, out / "run0", args.stages, cpus))
                ticks = runs[0].get("ticks") or 1
                profile = {
                    role: profile_summary(path, role, ticks, args.top)
                    for role, path in sorted(prof.files.items())
                    if path.is_file()
                }
            else:
                runs.append(fly_once(args.world, args.seed, out / f"run{i}", args.stages, cpus))
    digests = {r.get("ground_truth_sha256") for r in runs}
    result = {
        "world": args.world,
        "seed": args.seed,
        "load_processes": args.load,
        "cpus": sorted(cpus) if cpus else None,
        "runs": runs,
        "identical_ground_truth": len(digests) == 1 and None not in digests,
        "all_succeeded": all(r["success"] for r in runs),
        "output_dir": str(out),
    }
    if args.profile:
        result["profile"] = profile
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"lockstep {args.world}, seed {args.seed}, {args.load} busy loops beside it")
        print(" run  success  sim s   wall s  x real time  sim us/tick  app us/tick  ground truth")
        for i, r in enumerate(runs):
            if "sim_time_s" not in r:
                print(f"{i:4d}  FAILED   {r.get('reason')}")
                continue
            print(
                f"{i:4d}  {r['success']!s:7s} {r['sim_time_s']:6.1f}  {r['wall_time_s']:7.1f}  "
                f"{r['realtime_factor']:11.2f}  {r['sim_cpu_us_per_tick'] or '?':>11}  "
                f"{r['app_cpu_us_per_tick'] or '?':>11}  {r['ground_truth_sha256'][:16]}"
            )
        print(f"identical ground truth: {result['identical_ground_truth']}")
        for i, r in enumerate(runs):
            if r.get("sim_stages_us_per_tick"):
                items = ", ".join(f"{k} {v}" for k, v in r["sim_stages_us_per_tick"].items())
                print(f"run {i}, simulator stages (us per tick): {items}")
        for role, prof in profile.items():
            print(f"\n{role}: py-spy --gil, {prof['gil_held_us_per_tick']:.0f} us per tick holding the GIL")
            for label, us in prof["stages_us_per_tick"].items():
                print(f"  {us:7.1f} us  {label}")
            print("  own time:")
            for fn, us in prof["top_own_us_per_tick"].items():
                print(f"  {us:7.1f} us  {fn}")
    return 0 if result["identical_ground_truth"] and result["all_succeeded"] else 1


if __name__ == "__main__":
    sys.exit(main())
