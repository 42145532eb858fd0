#!/usr/bin/env python3
"""Latency from a mocap frame's arrival to its setpoint leaving the socket, and CPU per control step.

The real app (control loop, vision stream, flight log, supervisor, MAVLink link over loopback UDP) runs
with mocap frames pushed from a thread, as the NatNet client does, at 120, 250 and 500 Hz, and the two
arm IMUs' samples (2 x 200 Hz) from another. A frame's
arrival time is its ``timestamp_s`` (the receive time a driver stamps); the setpoint's departure is the
moment ``sendto`` returned for its SET_POSITION_TARGET_LOCAL_NED. CPU is the process's CPU time over
the run (all threads) divided by wall time (% of one core) and by the number of steps.

The app's own share, ``app_cpu_us_per_step``, is the process's CPU time less that of the benchmark's two
feeder threads (read from their thread CPU clocks): the loop thread, the MAVLink reader and the
flight-log writer, per step. ``loop_thread_cpu_us_per_step`` is the loop thread's alone (the control
step, vision, the arm-IMU stage, asyncio). A feeder's hand-over (``call_soon_threadsafe``) counts as the
feeder's, as the NatNet and serial threads' hand-overs are theirs in the app.

``--profile N`` also profiles the loop thread with cProfile and prints the N functions with the most
time of their own, per step, the loop's idle wait (epoll) left out. It is the loop thread's wall time,
cProfile's own overhead included (about doubling a small function's), and a wait to take the GIL back
lands in the call that released it (``sendto``); ``py-spy record --nonblocking`` samples without
either.

    tools/bench_loop.py [--seconds 5] [--rates 120 250 500] [--mode px4] [--json] [--profile 25]

Targets (issue 4): p99 under 2 ms and under 20 % of one core at 250 Hz. Issue 23: at 250 Hz,
``app_cpu_us_per_step`` at most 150 us and the p99 latency at most 0.5 ms.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import io
import json
import logging
import pstats
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from squeeze_onboard.runtime.app import OnboardApp
from squeeze_onboard.runtime.bridge import ThreadBridge
from squeeze_onboard.runtime.config import load_app_config
from squeeze_onboard.runtime.link import MavlinkLink, UdpTransport
from squeeze_onboard.runtime.mission import MissionReference
from squeeze_onboard.runtime.params import MissionSegment, MissionSpec
from squeeze_onboard.runtime.sources import CallbackSource
from squeeze_onboard.topics import ArmImuSample, MocapPose

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config" / "squeeze.yaml"
SET_POSITION_TARGET_LOCAL_NED_ID = 84
SET_ATTITUDE_TARGET_ID = 82
WARMUP_S = 0.5
ARM_IMU_RATE_HZ = 200.0
MISSION = MissionSpec(
    name="bench", admittance="always", segments=(MissionSegment(to_enu_m=(0.0, 100.0, 0.8), speed_m_s=0.5),)
)


class TimedTransport:
    """Wraps the UDP transport; records when each setpoint's sendto returned."""

    def __init__(self, inner: UdpTransport) -> None:
        self.inner = inner
        self.description = inner.description
        self.sent_s: list[float] = []

    def read(self, timeout_s: float) -> bytes:
        return self.inner.read(timeout_s)

    def write(self, data: bytes) -> None:
        self.inner.write(data)
        if len(data) > 9 and data[0] == 0xFD:
            msgid = data[7] | data[8] << 8 | data[9] << 16
            if msgid in (SET_POSITION_TARGET_LOCAL_NED_ID, SET_ATTITUDE_TARGET_ID):
                self.sent_s.append(time.monotonic())

    def close(self) -> None:
        self.inner.close()


def thread_cpu_s(thread: threading.Thread) -> float:
    """CPU time [s] a running thread has used so far (its POSIX thread CPU clock)."""
    assert thread.ident is not None
    return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))


def bench(
    rate_hz: float, seconds: float, mode: str, profile: cProfile.Profile | None = None
) -> dict[str, Any]:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    port = sink.getsockname()[1]
    log_dir = Path(tempfile.mkdtemp(prefix="bench-loop-"))
    config = load_app_config(
        CONFIG,
        [
            f"link.url=udpout://127.0.0.1:{port}",
            f"offboard.rate_hz={rate_hz}",
            "offboard.trigger=mocap",
            f"control.mode={mode}",
            "mission.autostart=false",
            f"failsafe.state_directory={tempfile.mkdtemp(prefix='squeeze-bench-state-')}",
            "geometry_updates.enabled=false",
            "logging.level=WARNING",
            "mocap.backend=mock",
            "arm_imu.backend=mock",
        ],
    )
    mocap = CallbackSource()
    arms = CallbackSource()
    transports: list[TimedTransport] = []

    def make_link(bridge: ThreadBridge) -> MavlinkLink:
        transports.append(TimedTransport(UdpTransport("udpout", "127.0.0.1", port)))
        return MavlinkLink(config.link, bridge, transport=transports[0], use_mavsdk=False)

    app = OnboardApp(
        config,
        config_path=None,
        mocap=mocap,
        arm_imu=arms,
        link_factory=make_link,
        log_dir=log_dir,
        mission=MISSION,
    )
    arrivals: list[float] = []
    stop = threading.Event()

    def natnet_like_thread() -> None:
        period = 1.0 / rate_hz
        next_t = time.monotonic()
        frame = 0
        while not stop.is_set():
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            frame += 1
            t = time.monotonic()
            arrivals.append(t)
            mocap.push(MocapPose(t, frame, 0.0, (0.0, 0.0, -0.8), (1.0, 0.0, 0.0, 0.0), True, 1))

    def arm_imu_like_thread() -> None:
        # The hub's two IMUs at 200 Hz each: their estimator stage shares the loop with the control step.
        period = 1.0 / ARM_IMU_RATE_HZ
        next_t = time.monotonic()
        seq = 0
        while not stop.is_set():
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            seq += 1
            t = time.monotonic()
            for arm in (0, 1):
                arms.push(ArmImuSample(t, arm, seq & 0xFFFF, t, (0.0, 0.0, 0.0), (0.0, 0.0, -9.81)))

    async def main() -> tuple[float, float, float, float, int]:
        run = asyncio.create_task(app.run())
        while app.link is None:
            await asyncio.sleep(0.01)
        app.reference = MissionReference(MISSION)
        app.reference.begin_legs(time.monotonic(), __import__("numpy").array([0.0, 0.0, -0.8]))
        app.streaming = True
        pusher = threading.Thread(target=natnet_like_thread, name="bench-mocap", daemon=True)
        pusher.start()
        imu = threading.Thread(target=arm_imu_like_thread, name="bench-arm-imu", daemon=True)
        imu.start()
        await asyncio.sleep(WARMUP_S)
        n0 = len(transports[0].sent_s)
        feeders0 = thread_cpu_s(pusher) + thread_cpu_s(imu)
        loop0, cpu0, wall0 = time.thread_time(), time.process_time(), time.monotonic()
        if profile is not None:
            profile.enable()
        await asyncio.sleep(seconds)
        if profile is not None:
            profile.disable()
        loop1, cpu1, wall1 = time.thread_time(), time.process_time(), time.monotonic()
        feeders1 = thread_cpu_s(pusher) + thread_cpu_s(imu)
        n1 = len(transports[0].sent_s)
        stop.set()
        pusher.join(2.0)
        imu.join(2.0)
        app.stop()
        await run
        return cpu1 - cpu0, feeders1 - feeders0, loop1 - loop0, wall1 - wall0, n1 - n0

    cpu_s, feeders_s, loop_s, wall_s, steps = asyncio.run(main())
    sink.close()
    # Pair each setpoint with the latest frame that arrived before it (one setpoint per frame).
    latencies: list[float] = []
    j = 0
    sent = transports[0].sent_s
    for t_sent in sent:
        while j + 1 < len(arrivals) and arrivals[j + 1] <= t_sent:
            j += 1
        if arrivals and arrivals[j] <= t_sent:
            latencies.append(t_sent - arrivals[j])
    latencies = latencies[int(len(latencies) * WARMUP_S / (seconds + WARMUP_S)) :]
    latencies.sort()

    def pct(p: float) -> float:
        return 1e3 * latencies[min(len(latencies) - 1, int(p / 100.0 * len(latencies)))]

    return {
        "rate_hz": rate_hz,
        "mode": mode,
        "steps": steps,
        "frames": len(arrivals),
        "setpoints": len(sent),
        "latency_ms": {
            "p50": pct(50),
            "p99": pct(99),
            "max": 1e3 * latencies[-1],
            "mean": 1e3 * statistics.fmean(latencies),
        },
        "cpu_percent_of_one_core": 100.0 * cpu_s / wall_s,
        "cpu_us_per_step": 1e6 * cpu_s / max(steps, 1),
        "app_cpu_us_per_step": 1e6 * (cpu_s - feeders_s) / max(steps, 1),
        "loop_thread_cpu_us_per_step": 1e6 * loop_s / max(steps, 1),
        "feeders_cpu_us_per_step": 1e6 * feeders_s / max(steps, 1),
        "achieved_rate_hz": steps / wall_s,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=5.0, help="measured duration per rate")
    parser.add_argument("--rates", type=float, nargs="+", default=[120.0, 250.0, 500.0])
    parser.add_argument("--mode", choices=("px4", "attitude", "squeeze-firmware"), default="px4")
    parser.add_argument("--json", action="store_true")
    parser.add_argument(
        "--profile", type=int, metavar="N", default=0,
        help="profile the loop thread (its CPU clock) and print the N functions with the most own time",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)  # the bench has no autopilot: its arm-IMU warnings are noise
    results = []
    for rate in args.rates:
        profile = cProfile.Profile() if args.profile > 0 else None
        results.append(bench(rate, args.seconds, args.mode, profile))
        if profile is not None:
            report = profile_report(profile, results[-1]["steps"], args.profile, f"{rate:.0f} Hz")
            print(report, file=sys.stderr if args.json else sys.stdout, flush=True)
    if args.json:
        print(json.dumps({"results": results}, indent=2))
        return 0
    print(
        f"{'rate Hz':>8} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'CPU %':>7} {'us/step':>8} "
        f"{'app us':>7} {'loop us':>7} {'steps/s':>8}"
    )
    for r in results:
        lat = r["latency_ms"]
        print(
            f"{r['rate_hz']:8.0f} {lat['p50']:8.3f} {lat['p99']:8.3f} {lat['max']:8.3f} "
            f"{r['cpu_percent_of_one_core']:7.1f} {r['cpu_us_per_step']:8.0f} "
            f"{r['app_cpu_us_per_step']:7.0f} {r['loop_thread_cpu_us_per_step']:7.0f} "
            f"{r['achieved_rate_hz']:8.1f}"
        )
    return 0


IDLE_FUNCTIONS = ("<method 'poll' of 'select.epoll' objects>",)  # the loop waiting for work


def profile_report(profile: cProfile.Profile, steps: int, top: int, title: str) -> str:
    """The ``top`` functions by own time on the loop thread (idle wait left out), in us per step."""
    stats = pstats.Stats(profile, stream=io.StringIO())
    items = stats.stats.items()  # type: ignore[attr-defined]
    rows = sorted(
        (kv for kv in items if kv[0][2] not in IDLE_FUNCTIONS), key=lambda kv: kv[1][2], reverse=True
    )
    total = sum(v[2] for _, v in rows)
    lines = [
        f"loop thread profile at {title} (cProfile, wall time but epoll, its own overhead included): "
        f"{1e6 * total / max(steps, 1):.0f} us/step in all",
        f"{'own us/step':>12} {'calls/step':>11}  function",
    ]
    for (path, line, name), (_, ncalls, tottime, _, _) in rows[:top]:
        where = f"{Path(path).name}:{line}({name})" if path != "~" else name
        lines.append(f"{1e6 * tottime / max(steps, 1):12.1f} {ncalls / max(steps, 1):11.2f}  {where}")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
