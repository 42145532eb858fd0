#!/usr/bin/env python3
"""What real PX4 flew while the arms folded: a flight's geometry takes beside its fold and attitude.

    tools/px4_geometry_timeline.py RUN_DIR [--between T0 T1] [--every S] [--json]
    tools/px4_geometry_timeline.py --coupling DEG

RUN_DIR is a real-PX4 flight's folder (``squeeze-onboard demo --autopilot px4-sitl`` or a
``tools/px4_missions.py`` job: ``ground_truth.csv`` and PX4's ULog under ``px4/log``). It prints the
instants PX4's log shows a ``CA_ROTOR*`` change (the geometry PX4 took, with rotor 1's y), each stretch
in which both arms were open (beyond ``OPEN_DEG``) while PX4 still held a fold, and, every ``--every``
seconds between ``--between``, the simulator's position (north, east) and fold angles beside PX4's
attitude, attitude set-point and torque set-point. ``--coupling DEG`` prints what PX4's mix for arms
at DEG does on an open frame and the other way round: the model's effectiveness of one times the
pseudo-inverse of the other's (rows: thrust, roll, pitch, yaw; columns: the demanded thrust, roll,
pitch, yaw). Needs the ``px4`` extra (pyulog) for RUN_DIR.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from squeeze_onboard.model import VehicleParams, allocation_matrix
from squeeze_onboard.model.rotations import quat_to_euler_zyx

OPEN_DEG = 85.0  # both arms beyond this: open
HELD_FOLD_M = 0.002  # PX4's rotor 1 y this far inside the open one: PX4 holds a fold (the push's deadband)
S_PER_US = 1e-6


def _euler_deg(q: np.ndarray) -> tuple[float, float, float]:
    roll, pitch, yaw = quat_to_euler_zyx(q.astype(float))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def coupling(deg: float) -> dict[str, list[list[float]]]:
    v = VehicleParams()
    b_open = np.asarray(allocation_matrix(v, math.pi / 2, math.pi / 2))
    b_fold = np.asarray(allocation_matrix(v, math.radians(deg), math.radians(deg)))
    return {
        "px4_folded_on_open_frame": (b_open @ np.linalg.pinv(b_fold)).round(3).tolist(),
        "px4_open_on_folded_frame": (b_fold @ np.linalg.pinv(b_open)).round(3).tolist(),
    }


def timeline(run: Path, between: tuple[float, float], every_s: float) -> dict[str, Any]:
    from pyulog import ULog  # the px4 extra

    logs = sorted(run.glob("px4/log/*/*.ulg"))
    if not logs:
        raise FileNotFoundError(f"{run}: no PX4 ULog under px4/log")
    ulog = ULog(str(logs[-1]))
    gt = np.genfromtxt(run / "ground_truth.csv", delimiter=",", names=True)
    data = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    att, att_sp = data["vehicle_attitude"], data["vehicle_attitude_setpoint"]
    torque = data["vehicle_torque_setpoint"]
    py_open = abs(float(ulog.initial_parameters.get("CA_ROTOR1_PY", VehicleParams().arm_length_m)))
    changed = ulog.changed_parameters
    py_changes = sorted((t * S_PER_US, abs(float(v))) for t, n, v in changed if n == "CA_ROTOR1_PY")
    take_times = sorted({t for t, n, _ in changed if n.startswith("CA_ROTOR")})
    takes = []  # (time [s], rotor 1's |y| [m] PX4 holds after it)
    for t in take_times:
        held = [abs(float(v)) for tt, n, v in changed if n == "CA_ROTOR1_PY" and tt <= t]
        takes.append([round(t * S_PER_US, 3), round(held[-1] if held else py_open, 4)])
    t_gt = gt["time_s"]
    folds = np.degrees(np.stack([gt["beta1_rad"], gt["beta2_rad"]], axis=1))
    stretches: list[dict[str, float]] = []
    held_py, k, since = py_open, 0, None
    for i, t in enumerate(t_gt):
        while k < len(py_changes) and py_changes[k][0] <= t:
            held_py = py_changes[k][1]
            k += 1
        open_on_fold = held_py < py_open - HELD_FOLD_M and float(folds[i].min()) > OPEN_DEG
        if open_on_fold and since is None:
            since = float(t)
        elif not open_on_fold and since is not None:
            stretches.append({"from_s": since, "for_s": float(t) - since})
            since = None

    def at(topic: dict[str, np.ndarray], t: float) -> int:
        return min(int(np.searchsorted(topic["timestamp"], t / S_PER_US)), topic["timestamp"].size - 1)

    rows = []
    for t in np.arange(between[0], between[1] + 1e-9, every_s):
        g = min(int(np.searchsorted(t_gt, t)), t_gt.size - 1)
        a, s, q = at(att, t), at(att_sp, t), at(torque, t)
        rows.append(
            {
                "t_s": round(float(t), 3),
                "fold_deg": [round(float(f), 1) for f in folds[g]],
                "north_east_m": [round(float(gt["north_m"][g]), 2), round(float(gt["east_m"][g]), 2)],
                "attitude_deg": [
                    round(x, 1) for x in _euler_deg(np.array([att[f"q[{c}]"][a] for c in range(4)]))
                ],
                "setpoint_deg": [
                    round(x, 1) for x in _euler_deg(np.array([att_sp[f"q_d[{c}]"][s] for c in range(4)]))
                ],
                "torque_setpoint": [round(float(torque[f"xyz[{c}]"][q]), 2) for c in range(3)],
            }
        )
    return {
        "run": str(run),
        "geometry_takes_s_rotor1_y_m": takes,
        "open_arms_on_px4_fold": stretches,
        "rows": rows,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", nargs="?", type=Path, help="a real-PX4 flight's folder")
    p.add_argument("--between", nargs=2, type=float, metavar=("T0_S", "T1_S"), default=(0.0, 0.0))
    p.add_argument("--every", type=float, default=0.1, help="seconds between rows")
    p.add_argument("--coupling", type=float, metavar="DEG", help="the mix mismatch for arms at DEG")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.coupling is not None:
        out: dict[str, Any] = coupling(args.coupling)
    elif args.run is not None:
        try:
            out = timeline(args.run, tuple(args.between), args.every)
        except (FileNotFoundError, KeyError, ValueError) as exc:
            print(f"px4_geometry_timeline: {exc}", file=sys.stderr)
            return 2
    else:
        p.error("give a RUN_DIR or --coupling DEG")
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    for key, value in out.items():
        if key == "rows":
            for r in value:
                print(
                    f"{r['t_s']:7.2f}  at {r['north_east_m']}  fold {r['fold_deg']}  "
                    f"attitude {r['attitude_deg']}  set-point {r['setpoint_deg']}  "
                    f"torque {r['torque_setpoint']}"
                )
        elif isinstance(value, list) and value and isinstance(value[0], list):
            print(f"{key}:")
            for row in value:
                print("  " + "  ".join(f"{x:7.3f}" for x in row))
        else:
            print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
