"""The SQUEEZE airframe for PX4, generated from the vehicle's geometry (config/squeeze.yaml ``vehicle``).

A PX4 airframe file is a shell script of ``param set-default`` lines that rcS sources at boot
(ROMFS ``etc/init.d-posix/airframes/<id>_<model>`` for SITL, ``etc/init.d/airframes`` on a Pixhawk).
This one sets what stock PX4 needs to fly SQUEEZE unfolded and indoors on motion capture:

* the rotor layout: ``CA_ROTOR{i}`` is the paper's motor i+1 (the "+" frame of Fig. 4: motor 1 ahead,
  arm 2 left, motor 3 behind, arm 4 right, arms 2 and 4 at height h), positions from the unfolded CG in
  FRD, ``KM`` = +-c_tau with the paper's signs (PX4: moment = CT (p x a) - CT KM a with a = (0, 0, -1),
  so KM is the yaw torque per newton about FRD z); ``CT`` stays PX4's default (PX4 renormalises a
  multicopter's columns, so a common CT changes nothing);
* outputs 1..4 are motors 1..4 (``PWM_MAIN_FUNC{i}`` = 100 + i), ``THR_MDL_FAC`` the motors' curve and
  ``MPC_THR_HOVER`` the hover thrust from the mass and the thrust range;
* indoor estimation: EKF2 on external vision (position, velocity, yaw; vision height), no GPS and no
  compass; no RC (``COM_RC_IN_MODE`` 4); offboard loss lands (``COM_OBL_RC_ACT`` 4).

The app (runtime/) moves the rotor positions while the arms fold; this file is the unfolded start.
"""

from __future__ import annotations

import math

from squeeze_onboard.model.geometry import ROTOR_YAW_SIGNS_T, mass_properties
from squeeze_onboard.model.params import GRAVITY_M_S2, VehicleParams
from squeeze_onboard.px4sitl.params import Px4SitlParams

AIRFRAME_AUTOSTART_ID = 22100  # a free SITL autostart id (PX4 uses 1xxx-17xxx and 22000-22003 here)
AIRFRAME_MODEL = "none_squeeze"  # "none_": PX4 starts simulator_mavlink and waits on TCP 4560 + instance
AIRFRAME_FILE_NAME = f"{AIRFRAME_AUTOSTART_ID}_{AIRFRAME_MODEL}"
MOTOR_OUTPUT_FUNCTION_BASE = 100  # PX4's output function "Motor 1" is 101

# Indoor mocap set-up (PX4 parameter reference; values named where they are set)
INDOOR_PARAMS: tuple[tuple[str, int | float], ...] = (
    ("EKF2_EV_CTRL", 15),  # fuse vision horizontal position, vertical position, velocity and yaw
    ("EKF2_HGT_REF", 3),  # height reference: vision
    ("EKF2_GPS_CTRL", 0),  # no GPS indoors
    ("EKF2_MAG_TYPE", 5),  # no compass fusion: vision gives the heading
    ("SYS_HAS_GPS", 0),
    ("SYS_HAS_MAG", 0),
    ("COM_ARM_WO_GPS", 1),  # allow arming without a global position
    ("COM_RC_IN_MODE", 4),  # no RC transmitter indoors
    ("COM_OBL_RC_ACT", 4),  # offboard setpoints lost: land
    ("NAV_DLL_ACT", 0),  # no ground station link required
)
GEOMETRY_PREFIXES = ("CA_", "THR_MDL_FAC", "MPC_THR_HOVER")


def rotor_params(vehicle: VehicleParams) -> list[tuple[str, int | float]]:
    """CA_* for the unfolded SQUEEZE: rotor i (0..3) = the paper's motor i + 1."""
    props = mass_properties(vehicle, vehicle.beta_unfolded_rad, vehicle.beta_unfolded_rad)
    out: list[tuple[str, int | float]] = [("CA_AIRFRAME", 0), ("CA_ROTOR_COUNT", 4)]
    for i, (px, py, pz) in enumerate(props.rotor_positions_cg_m):
        out += [
            (f"CA_ROTOR{i}_PX", round(float(px), 5)),
            (f"CA_ROTOR{i}_PY", round(float(py), 5)),
            (f"CA_ROTOR{i}_PZ", round(float(pz), 5)),
            (f"CA_ROTOR{i}_KM", round(ROTOR_YAW_SIGNS_T[i] * vehicle.yaw_moment_coeff_m, 5)),
        ]
    return out


def hover_thrust(vehicle: VehicleParams) -> float:
    """PX4's normalised hover thrust: (m g / 4 - f_idle) / (f_max - f_idle), thrust linear in the output."""
    per_motor = vehicle.total_mass_kg * GRAVITY_M_S2 / 4.0
    u = (per_motor - vehicle.motor_thrust_min_n) / (vehicle.motor_thrust_max_n - vehicle.motor_thrust_min_n)
    if not 0.0 < u < 1.0:
        raise ValueError(
            f"the vehicle cannot hover: hover thrust {u:.2f} of the range (mass or thrust wrong)"
        )
    return round(u, 3)


def airframe_params(vehicle: VehicleParams, p: Px4SitlParams) -> list[tuple[str, int | float]]:
    """Every parameter the airframe file sets, in file order."""
    out = rotor_params(vehicle)
    out += [(f"PWM_MAIN_FUNC{i + 1}", MOTOR_OUTPUT_FUNCTION_BASE + i + 1) for i in range(4)]
    out += [("THR_MDL_FAC", p.motor_curve_factor), ("MPC_THR_HOVER", hover_thrust(vehicle))]
    out += list(INDOOR_PARAMS)
    out += [("SIM_BAT_MIN_PCT", p.battery_min_percent)]
    return out


def geometry_only(text: str) -> str:
    """An airframe file's lines that describe the vehicle (CA_*, THR_MDL_FAC, MPC_THR_HOVER), without the
    indoor set-up: to compare a mock with an airframe that sets no estimator or commander parameter."""
    keep = []
    for line in text.splitlines():
        words = line.split()
        if line.startswith("param ") and len(words) >= 3 and not words[2].startswith(GEOMETRY_PREFIXES):
            continue
        keep.append(line)
    return "\n".join(keep) + "\n"


def _fmt(value: int | float) -> str:
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        raise ValueError(f"non-finite airframe parameter value {value!r}")
    return f"{value + 0.0:g}"  # + 0.0: no "-0"


def airframe_text(vehicle: VehicleParams, p: Px4SitlParams) -> str:
    """The airframe file: PX4's multicopter defaults, then the parameters of ``airframe_params``."""
    lines = [
        "#!/bin/sh",
        "#",
        "# @name SQUEEZE (passively folding arms), external simulator (squeeze-sim --autopilot px4-sitl)",
        "#",
        "# @type Quadrotor +",
        "#",
        "# Generated by squeeze_onboard.px4sitl.airframe from the vehicle section of config/squeeze.yaml:",
        "# edit the geometry there, not here.",
        "",
        ". ${R}etc/init.d/rc.mc_defaults",
        "",
    ]
    lines += [f"param set-default {name} {_fmt(value)}" for name, value in airframe_params(vehicle, p)]
    return "\n".join(lines) + "\n"
