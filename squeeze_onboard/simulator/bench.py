"""Speed of the squeeze-sim loop: ``python -m squeeze_onboard.simulator.bench [--json] [--seconds S]``.

Flies the mock (fed external vision from the truth, in-process) through takeoff into a hover in
lockstep, with the NatNet and arm-IMU emulators running, and reports per autopilot period (4 ms sim):
the autopilot step alone and the whole loop tick, for both firmware flavours. ``realtime_factor`` is
sim seconds per wall second; the share of one core at ``--speed 1`` is its inverse.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.model.rotations import quat_to_euler_zyx
from squeeze_onboard.sim.world import World
from squeeze_onboard.sim_config import load_sim_config
from squeeze_onboard.simulator.runner import SimRunner

_CLIENT = mav.MAVLink(None, srcSystem=255, srcComponent=190)
_PARSER = mav.MAVLink(None)
WARMUP_S = 6.0  # arm, take off and settle before timing


def _msg(m: Any) -> Any:
    return _PARSER.decode(bytearray(m.pack(_CLIENT)))


def measure(firmware: str, seconds: float) -> dict[str, float]:
    cfg = load_sim_config(
        None,
        [
            f"autopilot.firmware={firmware}",
            "autopilot.api_bind_port=0",
            "autopilot.gcs_enabled=false",
            "sensors.natnet.command_port=0",
            "sensors.natnet.data_port=0",
        ],
    )
    world = World("open", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 0.0, ())
    with SimRunner(cfg, VehicleParams(), world, lockstep=True) as runner:
        ap = runner.autopilot
        step_times: list[float] = []
        tick_times: list[float] = []
        original_step = ap.step

        def timed_step(now_s: float, truth: Any) -> Any:
            t0 = time.perf_counter()
            out = original_step(now_s, truth)
            step_times.append(time.perf_counter() - t0)
            return out

        ap.step = timed_step  # type: ignore[method-assign]
        ticks = round((WARMUP_S + seconds) / runner.tick_s)
        for k in range(ticks):
            st = runner.state
            now = runner.sim_time_s
            roll, pitch, yaw = quat_to_euler_zyx(st.quat_wxyz)
            p = st.position_ned_m
            ap.handle_message(
                0,
                _msg(
                    mav.MAVLink_vision_position_estimate_message(
                        int(now * 1e6), p[0], p[1], p[2], roll, pitch, yaw
                    )
                ),
                now,
            )
            if k == 50:
                ap.handle_message(
                    0, _msg(mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)), now
                )
            if k == 60:
                ap.handle_message(
                    0, _msg(mav.MAVLink_command_long_message(1, 1, 22, 0, *[math.nan] * 7)), now
                )
            t0 = time.perf_counter()
            runner.tick()
            tick_times.append(time.perf_counter() - t0)
        n = round(seconds / runner.tick_s)
        steps, tick = step_times[-n:], tick_times[-n:]
        return {
            "autopilot_step_us_mean": 1e6 * statistics.fmean(steps),
            "autopilot_step_us_p99": 1e6 * sorted(steps)[int(0.99 * len(steps))],
            "loop_tick_us_mean": 1e6 * statistics.fmean(tick),
            "loop_tick_us_max": 1e6 * max(tick),
            "realtime_factor": runner.tick_s / statistics.fmean(tick),
            "airborne": float(not ap.landed),
        }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m squeeze_onboard.simulator.bench", description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--seconds", type=float, default=5.0, help="timed hover per firmware (sim s)")
    args = parser.parse_args(argv)
    results = {fw: measure(fw, args.seconds) for fw in ("px4", "squeeze")}
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for fw, r in results.items():
            step, p99 = r["autopilot_step_us_mean"], r["autopilot_step_us_p99"]
            tick, worst, rtf = r["loop_tick_us_mean"], r["loop_tick_us_max"], r["realtime_factor"]
            print(
                f"{fw:8s} autopilot step {step:6.0f} us (p99 {p99:.0f}), loop tick {tick:6.0f} us "
                f"(max {worst:.0f}) per 4 ms: {rtf:.1f}x real time, {100.0 / rtf:.0f} % of a core at 1x"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
