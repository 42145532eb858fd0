#!/usr/bin/env python3
"""Micro-benchmark of one adaptive control step: mass properties J(beta) (eq. moi), CAM (eq. cam),
allocation and the attitude law (eq. control_tau), with the fold angles changing every step (worst case:
nothing cached). Prints microseconds per step (mean, p50, p99); the target is < 50 us.

Usage: tools/bench_step.py [--steps 20000] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from squeeze_onboard.control import ControlParams, GeometricAttitudeController
from squeeze_onboard.model import (
    MotorLimits,
    VehicleParams,
    allocate,
    allocation_matrix_from_positions,
    mass_properties,
)
from squeeze_onboard.model.rotations import euler_zyx_to_quat, quat_to_rotation

TARGET_US = 50.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    vehicle = VehicleParams()
    control = ControlParams()
    limits = MotorLimits.from_vehicle(vehicle)
    ctrl = GeometricAttitudeController(control.attitude)
    rng = np.random.default_rng(0)
    n = args.steps + args.warmup
    lo, hi = vehicle.beta_folded_rad, vehicle.beta_unfolded_rad
    betas = rng.uniform(lo, hi, size=(n, 2))
    Rs = [quat_to_rotation(euler_zyx_to_quat(*rng.uniform(-0.3, 0.3, 3))) for _ in range(64)]
    omegas = rng.normal(0.0, 0.5, size=(64, 3))
    R_d = np.eye(3)
    zeros = np.zeros(3)
    thrust = vehicle.total_mass_kg * 9.81
    samples = np.empty(n)
    clock = time.perf_counter_ns
    for i in range(n):
        b1, b2 = float(betas[i, 0]), float(betas[i, 1])
        R = Rs[i & 63]
        w = omegas[i & 63]
        t0 = clock()
        props = mass_properties(vehicle, b1, b2)
        cam = allocation_matrix_from_positions(props.rotor_positions_cg_m, vehicle.yaw_moment_coeff_m)
        res = ctrl.compute(R, w, R_d, zeros, zeros, props.inertia_kg_m2, 0.004)
        u = allocate(cam, thrust, res.torque_nm, limits)
        samples[i] = (clock() - t0) / 1000.0
        if not math.isfinite(float(u[0])):
            raise AssertionError("non-finite motor thrust")
    us = samples[args.warmup:]
    report = {
        "steps": int(us.size),
        "mean_us": float(us.mean()),
        "p50_us": float(np.percentile(us, 50)),
        "p99_us": float(np.percentile(us, 99)),
        "target_us": TARGET_US,
        "meets_target": bool(float(np.percentile(us, 50)) < TARGET_US),
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"control step: mean {report['mean_us']:.1f} us, p50 {report['p50_us']:.1f} us, "
              f"p99 {report['p99_us']:.1f} us over {report['steps']} steps (target < {TARGET_US:.0f} us)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
