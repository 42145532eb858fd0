#!/usr/bin/env python3
"""The paper's simulation (section IV-A, Fig. sim_control): adaptive vs standard controller, folded arms.

beta1 = beta2 = 30 deg held, start hovering at the origin, x_d = [5, 5, -4] m (NED: 4 m up), b1d = [1, 0, 0].
The plant is the rigid body of eq. (dynamics) with the true J(beta) and the true CG (rotor arms measured
from the folded CG), first-order motors and the motor limits. The adaptive controller uses J(beta) and the
CAM at beta; the standard controller uses the unfolded J and the unfolded CAM, so both the CG shift and the
J mismatch show. Both share the P-PID position loop and the allocator.

Like the paper's figure, the result is the error over time: |x - x_d| per control step, until the run
ends or diverges. A run diverges when its state is not finite, |x - x_d| exceeds
``Divergence.position_error_m`` or the body z axis tilts past ``Divergence.tilt_deg`` from NED down;
integration stops there and ``diverged_at_s`` says when (None: it did not).

Usage: tools/paper_sim.py [--duration-s 20] [--out runs/paper_sim] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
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
REPORT_TIMES_S = (1.0, 2.0, 5.0, 10.0)  # |x - x_d| reported at these times (config: paper_sim.report_times_s)
TIMELINE_POINTS = 400  # decimated error series for plots and records
ERROR_FLOOR_M = 1e-4  # log plots clip |x - x_d| here
# The start is 8.1 m from x_d and a tracking loop from hover never gets farther than that: twice that
# distance is a fly-away. Past 90 deg of tilt the thrust points up: no recovery in this loop.
DIVERGENCE_POSITION_ERROR_M = 16.0  # config: paper_sim.divergence_position_error_m
DIVERGENCE_TILT_DEG = 90.0  # config: paper_sim.divergence_tilt_deg


@dataclass(frozen=True, slots=True)
class Divergence:
    """When a run has diverged (config/evaluation.yaml ``paper_sim.divergence_*``): a non-finite state,
    |x - x_d| above ``position_error_m`` [m], or a tilt from NED down above ``tilt_deg`` [deg]."""

    position_error_m: float = DIVERGENCE_POSITION_ERROR_M
    tilt_deg: float = DIVERGENCE_TILT_DEG

    def reason(self, position_error_ned_m: np.ndarray, R: np.ndarray) -> str | None:
        """Why the state has diverged, or None; the error is x - x_d (NED, m), R body FRD -> NED."""
        if not (np.all(np.isfinite(position_error_ned_m)) and np.all(np.isfinite(R))):
            return "non-finite state"
        error_m = float(np.linalg.norm(position_error_ned_m))
        if error_m > self.position_error_m:
            return f"position error {error_m:.1f} m past {self.position_error_m:g} m"
        tilt = tilt_deg(R)
        if tilt > self.tilt_deg:
            return f"tilt {tilt:.0f} deg past {self.tilt_deg:g} deg"
        return None


def tilt_deg(R: np.ndarray) -> float:
    """Angle between the body z axis (R e3) and NED down [deg]."""
    return math.degrees(math.acos(max(-1.0, min(1.0, float(R[2, 2])))))


def simulate(kind: str, duration_s: float, vehicle: VehicleParams, control: ControlParams,
             beta_deg: float = BETA_DEG, divergence: Divergence | None = None) -> dict[str, Any]:
    """Fly one controller ("adaptive" or "standard") with both arms held at beta_deg; return time series.

    Rows are sampled at each control step; a run stops at the first state that has diverged (its row is
    the last one, with NaN controller outputs) and ``diverged_at_s`` is its time (None: no divergence).
    """
    divergence = divergence or Divergence()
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
    rows: dict[str, list[Any]] = {
        k: [] for k in ("t", "pos", "att_err_deg", "thrust", "motors", "yaw_deg", "tilt_deg")
    }
    diverged_at_s: float | None = None
    reason: str | None = None
    command = hover.copy()
    for _ in range(n_control):
        R = plant.R
        rows["t"].append(plant.time_s)
        rows["pos"].append(plant.position_ned_m.copy())
        rows["yaw_deg"].append(math.degrees(math.atan2(R[1, 0], R[0, 0])))
        rows["tilt_deg"].append(tilt_deg(R) if np.all(np.isfinite(R)) else math.nan)
        reason = divergence.reason(plant.position_ned_m - target, R)
        if reason is not None:
            diverged_at_s = plant.time_s
            rows["att_err_deg"].append(math.nan)
            rows["thrust"].append(math.nan)
            rows["motors"].append(np.full(4, math.nan))
            break
        out = pos.update(plant.position_ned_m, plant.velocity_ned_m_s, R, target, b1d, CONTROL_DT_S)
        J = ctrl_props.inertia_kg_m2
        res = att.compute(R, plant.omega_frd_rad_s, out.R_d, zeros, zeros,
                          J if kind == "adaptive" else None, CONTROL_DT_S)
        command = allocate_detailed(ctrl_cam, out.thrust_n, res.torque_nm, limits, inverse).motor_thrust_n
        rows["att_err_deg"].append(math.degrees(res.error_angle_rad))
        rows["thrust"].append(out.thrust_n)
        rows["motors"].append(command.copy())
        for _ in range(steps_per_control):
            u = motors.step(command, PLANT_DT_S)
            wrench = true_cam @ u
            plant.step(float(wrench[0]), wrench[1:], true_props.inertia_kg_m2, PLANT_DT_S)
    series: dict[str, Any] = {k: np.array(v) for k, v in rows.items()}
    series["target"] = target
    series["diverged_at_s"] = diverged_at_s
    series["divergence_reason"] = reason
    return series


def position_error_m(series: dict[str, Any]) -> np.ndarray:
    """|x - x_d| [m] per row of ``simulate``'s series."""
    return np.asarray(np.linalg.norm(series["pos"] - series["target"], axis=1), dtype=np.float64)


def error_timeline(series: dict[str, Any], max_points: int = TIMELINE_POINTS) -> dict[str, list[float]]:
    """|x - x_d| over time, decimated to at most ``max_points`` (+1: the last row, e.g. the divergence)."""
    t = np.asarray(series["t"], dtype=np.float64)
    err = position_error_m(series)
    idx = list(range(0, t.size, max(1, math.ceil(t.size / max(1, max_points)))))
    if t.size and idx[-1] != t.size - 1:
        idx.append(t.size - 1)
    return {
        "time_s": [round(float(t[i]), 4) for i in idx],
        "position_error_m": [round(float(err[i]), 5) for i in idx],
    }


def error_at_name(time_s: float) -> str:
    """The ``metrics`` key of |x - x_d| at ``time_s``: position_error_at_2s_m, position_error_at_2.5s_m."""
    return f"position_error_at_{time_s:g}s_m"


def metrics(series: dict[str, Any], settle_s: float,
            report_times_s: Sequence[float] = REPORT_TIMES_S) -> dict[str, float]:
    """Scalars of one run. Errors at ``report_times_s`` only for the times the run reached (not past its
    divergence or its end); after-settle values only when the run reached ``settle_s``; ``diverged`` is
    1.0 or 0.0 and ``diverged_at_s`` is present only when it is 1.0."""
    t = np.asarray(series["t"], dtype=np.float64)
    err = position_error_m(series)
    out: dict[str, float] = {
        "position_error_end_m": float(err[-1]),
        "attitude_error_max_deg": float(np.nanmax(series["att_err_deg"])),
        "attitude_error_rms_deg": float(np.sqrt(np.nanmean(series["att_err_deg"] ** 2))),
        "simulated_s": float(t[-1]) if t.size else 0.0,
        "diverged": 0.0 if series["diverged_at_s"] is None else 1.0,
    }
    if series["diverged_at_s"] is not None:
        out["diverged_at_s"] = float(series["diverged_at_s"])
    for when in report_times_s:
        if t.size and when <= t[-1]:
            out[error_at_name(when)] = float(np.interp(when, t, err))
    late = t >= settle_s
    if late.any():
        out["position_error_max_after_settle_m"] = float(err[late].max())
        out["position_error_rms_after_settle_m"] = float(np.sqrt(np.mean(err[late] ** 2)))
    return out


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
        line, = axes[2][0].semilogy(s["t"], np.maximum(position_error_m(s), ERROR_FLOOR_M), style, label=kind)
        if s["diverged_at_s"] is not None:
            axes[2][0].axvline(s["diverged_at_s"], color=line.get_color(), lw=0.8, ls=":",
                               label=f"{kind} diverged, t = {s['diverged_at_s']:.2f} s")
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
    ap.add_argument("--divergence-position-error-m", type=float, default=DIVERGENCE_POSITION_ERROR_M,
                    help="a run whose |x - x_d| exceeds this has diverged [m]")
    ap.add_argument("--divergence-tilt-deg", type=float, default=DIVERGENCE_TILT_DEG,
                    help="a run whose body z axis tilts past this from down has diverged [deg]")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON")
    args = ap.parse_args(argv)
    vehicle, control = VehicleParams(), ControlParams()
    if args.config is not None:
        from squeeze_onboard.settings.loader import build_dataclass, load_yaml_mapping

        data = load_yaml_mapping(args.config)
        vehicle = build_dataclass(VehicleParams, data.get("vehicle"), "vehicle")
        control = build_dataclass(ControlParams, data.get("control"), "control")
    divergence = Divergence(args.divergence_position_error_m, args.divergence_tilt_deg)
    results = {kind: simulate(kind, args.duration_s, vehicle, control, args.beta_deg, divergence)
               for kind in ("adaptive", "standard")}
    report: dict[str, Any] = {k: metrics(v, args.settle_s) for k, v in results.items()}
    report["beta_deg"] = args.beta_deg
    report["divergence_reason"] = {k: v["divergence_reason"] for k, v in results.items()}
    if not args.no_plot:
        report["plot"] = str(plot(results, args.out, args.beta_deg))
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for kind in ("adaptive", "standard"):
            m = report[kind]
            print(f"{kind:9s} " + "  ".join(f"{k}={v:.4g}" for k, v in m.items()))
            reason = report["divergence_reason"][kind]
            if reason:
                print(f"{kind:9s} diverged at t = {m['diverged_at_s']:.2f} s: {reason}")
        if "plot" in report:
            print(f"plot: {report['plot']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
