#!/usr/bin/env python3
"""The paper's simulation (section IV-A, Fig. sim_control): adaptive vs standard controller, folded arms.

beta1 = beta2 = 30 deg held, start hovering at the origin, x_d = [5, 5, -4] m (NED: 4 m up), b1d = [1, 0, 0].
The plant is the rigid body of eq. (dynamics) with the true J(beta) and the true CG (rotor arms measured
from the folded CG), first-order motors and the motor limits. The adaptive controller uses J(beta) and the
CAM at beta; the standard controller uses the unfolded J and the unfolded CAM, so both the CG shift and the
J mismatch show. Both share the P-PID position loop and the allocator.

Usage: tools/paper_sim.py [--duration-s 20] [--out runs/paper_sim] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from squeeze_onboard.control import (
    ControlParams,
    GeometricAttitudeController,
    PositionController,
)
from squeeze_onboard.model import (
    GRAVITY_M_S2,
    MotorLimits,
    VehicleParams,
    allocate_detailed,
    allocation_matrix,
    generalized_inverse,
    mass_properties,
)
from squeeze_onboard.model.rigid_body_reference import FirstOrderMotors, RigidBodyReference

PLANT_DT_S = 0.001  # 1 kHz plant: 30x faster than the motor lag
CONTROL_DT_S = 0.004  # 250 Hz controller, PX4's rate-loop-to-offboard ratio
BETA_DEG = 30.0  # the paper's simulation
TARGET_NED_M = (5.0, 5.0, -4.0)
B1D = (1.0, 0.0, 0.0)


def simulate(kind: str, duration_s: float, vehicle: VehicleParams, control: ControlParams,
             beta_deg: float = BETA_DEG) -> dict[str, Any]:
    """Fly one controller ("adaptive" or "standard") with both arms held at beta_deg; return time series."""
    beta = math.radians(beta_deg)
    true_props = mass_properties(vehicle, beta, beta)
    true_cam = allocation_matrix(vehicle, beta, beta)
    if kind == "adaptive":
        ctrl_props, ctrl_cam = true_props, true_cam
    elif kind == "standard":
        unfolded = vehicle.beta_unfolded_rad
        ctrl_props = mass_properties(vehicle, unfolded, unfolded)
        ctrl_cam = allocation_matrix(vehicle, unfolded, unfolded)
    else:
        raise ValueError(f"kind must be 'adaptive' or 'standard', got {kind!r}")
    inverse = generalized_inverse(ctrl_cam)
    limits = MotorLimits.from_vehicle(vehicle)
    fixed_inertia = None if kind == "adaptive" else ctrl_props.inertia_kg_m2
    att = GeometricAttitudeController(control.attitude, fixed_inertia)
    pos = PositionController(control.position, vehicle.total_mass_kg, 4.0 * vehicle.motor_thrust_max_n)
    plant = RigidBodyReference(vehicle.total_mass_kg)
    plant.reset(np.zeros(3), np.eye(3))
    hover = np.full(4, vehicle.total_mass_kg * GRAVITY_M_S2 / 4.0)
    motors = FirstOrderMotors(vehicle.motor_time_constant_s, hover)
    target = np.array(TARGET_NED_M)
    b1d = np.array(B1D)
    steps_per_control = round(CONTROL_DT_S / PLANT_DT_S)
    n_control = int(duration_s / CONTROL_DT_S)
    zeros = np.zeros(3)
    rows: dict[str, list[Any]] = {k: [] for k in ("t", "pos", "att_err_deg", "thrust", "motors", "yaw_deg")}
    command = hover.copy()
    for _ in range(n_control):
        R = plant.R
        out = pos.update(plant.position_ned_m, plant.velocity_ned_m_s, R, target, b1d, CONTROL_DT_S)
        J = ctrl_props.inertia_kg_m2
        res = att.compute(R, plant.omega_frd_rad_s, out.R_d, zeros, zeros,
                          J if kind == "adaptive" else None, CONTROL_DT_S)
        command = allocate_detailed(ctrl_cam, out.thrust_n, res.torque_nm, limits, inverse).motor_thrust_n
        rows["t"].append(plant.time_s)
        rows["pos"].append(plant.position_ned_m.copy())
        rows["att_err_deg"].append(math.degrees(res.error_angle_rad))
        rows["thrust"].append(out.thrust_n)
        rows["motors"].append(command.copy())
        rows["yaw_deg"].append(math.degrees(math.atan2(R[1, 0], R[0, 0])))
        for _ in range(steps_per_control):
            u = motors.step(command, PLANT_DT_S)
            wrench = true_cam @ u
            plant.step(float(wrench[0]), wrench[1:], true_props.inertia_kg_m2, PLANT_DT_S)
        if not np.all(np.isfinite(plant.position_ned_m)) or float(np.abs(plant.position_ned_m).max()) > 1e3:
            break  # diverged: report what we have
    series = {k: np.array(v) for k, v in rows.items()}
    series["target"] = target
    return series


def metrics(series: dict[str, Any], settle_s: float) -> dict[str, float]:
    t = series["t"]
    err = np.linalg.norm(series["pos"] - series["target"], axis=1)
    late = t >= settle_s
    rms_late = float(np.sqrt(np.mean(err[late] ** 2))) if late.any() else math.nan
    return {
        "position_error_rms_m": float(np.sqrt(np.mean(err**2))),
        "position_error_max_m": float(err.max()),
        "position_error_final_m": float(err[-1]),
        "position_error_rms_after_settle_m": rms_late,
        "attitude_error_rms_deg": float(np.sqrt(np.mean(series["att_err_deg"] ** 2))),
        "attitude_error_max_deg": float(series["att_err_deg"].max()),
        "final_yaw_deg": float(series["yaw_deg"][-1]),
        "simulated_s": float(t[-1]) if len(t) else 0.0,
    }


def plot(results: dict[str, dict[str, Any]], out_dir: Path, beta_deg: float) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    labels = ("north [m]", "east [m]", "down [m]")
    for kind, style in (("adaptive", "-"), ("standard", "--")):
        s = results[kind]
        for i in range(3):
            ax = axes[i // 2][i % 2]
            ax.plot(s["t"], s["pos"][:, i], style, label=kind)
            ax.axhline(s["target"][i], color="k", lw=0.6)
            ax.set_ylabel(labels[i])
        axes[1][1].plot(s["t"], s["att_err_deg"], style, label=kind)
        axes[2][0].plot(s["t"], np.linalg.norm(s["pos"] - s["target"], axis=1), style, label=kind)
        axes[2][1].plot(s["t"], s["yaw_deg"], style, label=kind)
    axes[1][1].set_ylabel("attitude error vs R_d [deg]")
    axes[2][0].set_ylabel("|x - x_d| [m]")
    axes[2][1].set_ylabel("yaw [deg]")
    for ax in axes[2]:
        ax.set_xlabel("time [s]")
    for row in axes:
        for ax in row:
            ax.grid(True, lw=0.3)
            ax.legend(fontsize=8)
    fig.suptitle(f"SQUEEZE, beta1 = beta2 = {beta_deg:.0f} deg: adaptive vs standard controller")
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "paper_sim.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--beta-deg", type=float, default=BETA_DEG, help="fold angle of both arms (paper: 30)")
    ap.add_argument("--settle-s", type=float, default=10.0, help="start of the 'after settle' RMS window")
    ap.add_argument("--out", type=Path, default=Path("runs/paper_sim"))
    ap.add_argument("--config", type=Path, default=None, help="squeeze.yaml for vehicle and control sections")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON")
    args = ap.parse_args(argv)
    vehicle, control = VehicleParams(), ControlParams()
    if args.config is not None:
        from squeeze_onboard.settings.loader import build_dataclass, load_yaml_mapping

        data = load_yaml_mapping(args.config)
        vehicle = build_dataclass(VehicleParams, data.get("vehicle"), "vehicle")
        control = build_dataclass(ControlParams, data.get("control"), "control")
    results = {kind: simulate(kind, args.duration_s, vehicle, control, args.beta_deg)
               for kind in ("adaptive", "standard")}
    report: dict[str, Any] = {k: metrics(v, args.settle_s) for k, v in results.items()}
    report["beta_deg"] = args.beta_deg
    if not args.no_plot:
        report["plot"] = str(plot(results, args.out, args.beta_deg))
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for kind in ("adaptive", "standard"):
            m = report[kind]
            print(f"{kind:9s} " + "  ".join(f"{k}={v:.4g}" for k, v in m.items()))
        if "plot" in report:
            print(f"plot: {report['plot']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
