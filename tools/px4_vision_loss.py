#!/usr/bin/env python3
"""Real PX4 SITL: how long PX4 flies on after its vision stops, for given EKF2_NOAID_TOUT values.

    PX4_SITL_DIR=... tools/px4_vision_loss.py                 # EKF2_NOAID_TOUT 5 s (default) and 0.5 s
    PX4_SITL_DIR=... tools/px4_vision_loss.py --noaid-s 1.0 --json

Hovers at 0.8 m in OFFBOARD on position setpoints, with the simulator's mocap relay as PX4's vision
(as tests/px4sitl do), sets EKF2_NOAID_TOUT in flight, stops the relay and keeps streaming the hover
setpoint. Prints, from the moment vision stopped: when the vehicle began to descend (PX4's failsafe:
its position given up, a descent; from the ground truth, the first downward speed past 0.2 m/s) and
when the heartbeat first showed another mode (PX4 sends heartbeats at 1 Hz: up to 1 s late). The
numbers behind docs/SAFETY.md's blind stop and the mock's EKF2_NOAID_TOUT (docs/SIMULATOR.md).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from squeeze_onboard.px4sitl.launcher import find_px4_sitl
from tests.px4sitl.offboard_client import OFFBOARD_MAIN_MODE, hover_in_offboard, px4_on_our_physics

DESCENDING_M_S = 0.2  # a downward speed past this: PX4's failsafe descent has begun
WATCH_S = 12.0  # how long after the vision stops the flight is watched
PERIOD_S = 0.02


def fly(noaid_s: float) -> dict[str, float | None]:
    descent_s = mode_s = None
    with px4_on_our_physics(find_px4_sitl()) as (runner, client, _errors):
        hover = hover_in_offboard(runner, client)
        client.set_int_param("EKF2_NOAID_TOUT", round(noaid_s * 1e6), hover)
        runner.stop_vision_relay()
        t0 = time.monotonic()
        while time.monotonic() - t0 < WATCH_S and (descent_s is None or mode_s is None):
            client.run_for(PERIOD_S, hover)
            t = time.monotonic() - t0
            if descent_s is None and float(runner.state.velocity_ned_m_s[2]) > DESCENDING_M_S:
                descent_s = t
            if mode_s is None and client.main_mode() != OFFBOARD_MAIN_MODE:
                mode_s = t
    return {"noaid_s": noaid_s, "descent_after_s": descent_s, "mode_change_seen_after_s": mode_s}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--noaid-s", type=float, action="append", help="EKF2_NOAID_TOUT [s] (repeatable)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    results = [fly(s) for s in (args.noaid_s or [5.0, 0.5])]
    if args.json:
        print(json.dumps(results, indent=1))
    for r in results:
        d, m = r["descent_after_s"], r["mode_change_seen_after_s"]
        print(
            f"EKF2_NOAID_TOUT {r['noaid_s']:.1f} s: descent began {'-' if d is None else f'{d:.2f} s'}, "
            f"another mode seen {'-' if m is None else f'{m:.2f} s'} after the vision stopped",
            file=sys.stderr if args.json else sys.stdout,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
