#!/usr/bin/env python3
"""The yaw torque the motors can give at hover thrust (roll/pitch torque 0), unfolded and folded.

Folding swings the motors of arms 2 and 4 (which spin the same way, eq. torque) back towards motor 3, so
holding pitch loads motor 1 and unloads motor 3; the yaw direction that needs motors 1 and 3 to slow runs
into motor 3's minimum thrust. This prints how lopsided that makes the yaw authority at each fold state
(docs/MODEL.md, "Yaw authority"; docs/EVALUATION.md as of 5cb5191, "The force push", its trial history
flown before the simulator's friction fix, for what it does at the entrance).

Usage: tools/yaw_authority.py [--config config/squeeze.yaml] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from squeeze_onboard.model import (
    GRAVITY_M_S2,
    MotorLimits,
    VehicleParams,
    allocation_matrix,
    yaw_torque_range,
)

REPO = Path(__file__).resolve().parent.parent


def fold_states(params: VehicleParams) -> list[tuple[str, float, float]]:
    """(label, beta1, beta2) [rad]: unfolded, halfway, both at the stop, and one arm at the stop."""
    up, stop = params.beta_unfolded_rad, params.beta_folded_rad
    half = 0.5 * (up + stop)
    return [
        ("unfolded", up, up),
        ("both halfway", half, half),
        ("both at the stop", stop, stop),
        ("arm 2 at the stop, arm 4 open", stop, up),
        ("arm 2 open, arm 4 at the stop", up, stop),
    ]


def table(params: VehicleParams) -> list[dict[str, Any]]:
    hover_n = params.total_mass_kg * GRAVITY_M_S2
    limits = MotorLimits.from_vehicle(params)
    rows = []
    for label, b1, b2 in fold_states(params):
        least, greatest = yaw_torque_range(allocation_matrix(params, b1, b2), hover_n, limits)
        rows.append({
            "state": label,
            "beta1_deg": math.degrees(b1),
            "beta2_deg": math.degrees(b2),
            "yaw_torque_min_nm": least,
            "yaw_torque_max_nm": greatest,
            "negative_over_positive": -least / greatest if greatest > 0.0 else math.inf,
        })
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", type=Path, default=REPO / "config" / "squeeze.yaml")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    params = VehicleParams.from_yaml(args.config)
    rows = table(params)
    if args.json:
        json.dump({"config": str(args.config), "rows": rows}, sys.stdout, indent=2)
        print()
        return 0
    print(f"yaw torque at hover thrust ({params.total_mass_kg * GRAVITY_M_S2:.2f} N), roll/pitch torque 0 "
          f"(tau3 > 0: nose right, FRD)")
    print(f"{'state':32} {'beta1':>6} {'beta2':>6} {'min [N m]':>10} {'max [N m]':>10} {'|min|/max':>9}")
    for r in rows:
        print(f"{r['state']:32} {r['beta1_deg']:6.1f} {r['beta2_deg']:6.1f} {r['yaw_torque_min_nm']:+10.4f} "
              f"{r['yaw_torque_max_nm']:+10.4f} {r['negative_over_positive']:9.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
