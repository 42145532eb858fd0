"""The simulated flight controller's sensors (PX4's sensors module on SITL's simulated IMU, mag, baro)."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.mockpx4.constants import ONE_G_M_S2
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.rotations import yaw_of_quat
from squeeze_onboard.mockpx4.topics import SensorCombined

FloatArray = NDArray[np.float64]


class VehicleTruth(Protocol):
    """What the simulated flight controller's sensors read from the physics (any object with these)."""

    @property
    def position_ned_m(self) -> FloatArray: ...  # (3,) for the barometer

    @property
    def quat_wxyz(self) -> FloatArray: ...  # body FRD -> NED, for the compass heading

    @property
    def omega_frd_rad_s(self) -> FloatArray: ...  # gyro

    @property
    def specific_force_frd_m_s2(self) -> FloatArray: ...  # accelerometer


class SimulatedSensors:
    """Truth plus white noise (the std devs of AutopilotParams); ``latest`` is the last sample."""

    def __init__(self, p: AutopilotParams, seed: int, start_time_s: float) -> None:
        self.p = p
        self._rng = np.random.default_rng(seed)
        self.latest = SensorCombined(start_time_s, np.zeros(3), np.array([0.0, 0.0, -ONE_G_M_S2]), 0.0, 0.0)

    def sample(self, now_s: float, truth: VehicleTruth) -> SensorCombined:
        p, rng = self.p, self._rng
        gyro = truth.omega_frd_rad_s + rng.normal(0.0, p.gyro_noise_std_rad_s, 3)
        accel = truth.specific_force_frd_m_s2 + rng.normal(0.0, p.accel_noise_std_m_s2, 3)
        mag_yaw = yaw_of_quat(truth.quat_wxyz) + float(rng.normal(0.0, p.mag_heading_noise_std_rad))
        baro_z = float(truth.position_ned_m[2]) + float(rng.normal(0.0, p.baro_noise_std_m))
        self.latest = SensorCombined(now_s, gyro, accel, mag_yaw, baro_z)
        return self.latest
