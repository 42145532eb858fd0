"""Ground-truth state of the simulated SQUEEZE, published by ``Simulation`` after every step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Contact:
    """One active contact between a part of the vehicle and an obstacle (or the ground)."""

    part: str  # "guard1".."guard4", "arm1".."arm4" (arm links), "center" or "gear1".."gear4" (feet)
    obstacle: str  # obstacle name from the world file, or "ground"
    point_ned_m: tuple[float, float, float]
    force_ned_n: tuple[float, float, float]  # force on the vehicle (normal + friction)
    penetration_m: float


@dataclass(frozen=True, slots=True)
class SimState:
    """Ground truth after a physics step. Arrays are read-only."""

    time_s: float  # simulated time since the start
    position_ned_m: FloatArray  # (3,) CG position
    velocity_ned_m_s: FloatArray  # (3,)
    quat_wxyz: FloatArray  # (4,) body FRD -> NED
    omega_frd_rad_s: FloatArray  # (3,)
    beta_rad: FloatArray  # (2,) beta1 (arm 2), beta2 (arm 4); pi/2 = unfolded
    beta_rate_rad_s: FloatArray  # (2,)
    motor_thrust_n: FloatArray  # (4,) actual (lagged) thrusts of motors 1..4
    specific_force_frd_m_s2: FloatArray  # (3,) what a body accelerometer at the CG reads
    arm_gyro_rad_s: FloatArray  # (2, 3) true angular rate in each arm frame (see topics.ArmImuSample)
    arm_specific_force_m_s2: FloatArray  # (2, 3) true specific force in each arm frame
    contacts: tuple[Contact, ...]
    on_ground: bool  # a foot or a guard rim touches the floor
    crashed: bool  # an unrecoverable event (hit the ground fast, tipped over, tunnelled into an obstacle)
