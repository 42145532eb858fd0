#!/usr/bin/env python3
"""Latency from a mocap frame's arrival to its setpoint leaving the socket, and CPU per control step.

The real app (control loop, vision stream, flight log, supervisor, MAVLink link over loopback UDP) runs
with mocap frames pushed from a thread, as the NatNet client does, at 120, 250 and 500 Hz, and the two
arm IMUs' samples (2 x 200 Hz) from another. A frame's
arrival time is its ``timestamp_s`` (the receive time a driver stamps); the setpoint's departure is the
moment ``sendto`` returned for its SET_POSITION_TARGET_LOCAL_NED. CPU is the process's CPU time over
the run (all threads) divided by wall time (% of one core) and by the number of steps.

    tools/bench_loop.py [--seconds 5] [--rates 120 250 500] [--mode px4] [--json]

Targets (issue 4): p99 under 2 ms and under 20 % of one core at 250 Hz.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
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


def bench(rate_hz: float, seconds: float, mode: str) -> dict[str, Any]:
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

    async def main() -> tuple[float, float, int]:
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
        cpu0, wall0 = time.process_time(), time.monotonic()
        await asyncio.sleep(seconds)
        cpu1, wall1 = time.process_time(), time.monotonic()
        n1 = len(transports[0].sent_s)
        stop.set()
        pusher.join(2.0)
        imu.join(2.0)
        app.stop()
        await run
        return cpu1 - cpu0, wall1 - wall0, n1 - n0

    cpu_s, wall_s, steps = asyncio.run(main())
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
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)  # the bench has no autopilot: its arm-IMU warnings are noise
    results = [bench(r, args.seconds, args.mode) for r in args.rates]
    if args.json:
        print(json.dumps({"results": results}, indent=2))
        return 0
    print(
        f"{'rate Hz':>8} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'CPU %':>7} {'us/step':>8} {'steps/s':>8}"
    )
    for r in results:
        lat = r["latency_ms"]
        print(
            f"{r['rate_hz']:8.0f} {lat['p50']:8.3f} {lat['p99']:8.3f} {lat['max']:8.3f} "
            f"{r['cpu_percent_of_one_core']:7.1f} {r['cpu_us_per_step']:8.0f} {r['achieved_rate_hz']:8.1f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
