"""The squeeze firmware's attitude loop (mockpx4/squeeze_fw.py): the core's allocation, the integral."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.squeeze_fw import SqueezeAttitudeLoop
from squeeze_onboard.model import VehicleParams
from squeeze_onboard.model.allocation import MotorLimits, allocate
from squeeze_onboard.model.rotations import rotation_to_quat

DT_S = 1.0 / 250.0


def _est(pitch_rad: float = 0.0, omega: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> EkfOutput:
    c, s = math.cos(pitch_rad), math.sin(pitch_rad)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    zero = np.zeros(3)
    return EkfOutput(0.0, rotation_to_quat(R), np.array(omega), zero, zero, zero, True, True, 0)


LEVEL_Q = np.array([1.0, 0.0, 0.0, 0.0])


def test_motor_thrusts_are_the_core_allocation_of_the_commanded_wrench() -> None:
    vehicle = VehicleParams()
    params = dataclasses.replace(AutopilotParams(firmware="squeeze"), squeeze_integral_1_s=(0.0, 0.0, 0.0))
    loop = SqueezeAttitudeLoop(vehicle, params)
    # A big yaw-rate demand at high thrust saturates the motors: the core trims yaw, keeps roll/pitch.
    est = _est(omega=(0.0, 0.0, -6.0))
    thrust_n = 0.9 * 4.0 * vehicle.motor_thrust_max_n
    f = loop.update(0.0, est, LEVEL_Q, None, 0.0, thrust_n, False, DT_S)
    J, cam = loop.current_model(0.0)
    torque = loop.controller.compute(
        np.eye(3), est.omega_frd_rad_s, np.eye(3), np.zeros(3), np.zeros(3), J, DT_S
    ).torque_nm
    np.testing.assert_allclose(f, allocate(cam, thrust_n, torque, MotorLimits.from_vehicle(vehicle)))
    assert np.all(f <= vehicle.motor_thrust_max_n + 1e-9) and np.all(f >= vehicle.motor_thrust_min_n - 1e-9)
    assert 0.0 <= loop.last_yaw_scale < 1.0  # yaw trimmed, not dropped wholesale unless it must be
    achieved = cam @ f
    assert achieved[1:3] == pytest.approx([0.0, 0.0], abs=1e-9)  # roll/pitch (zero here) kept exactly


def test_the_integral_grows_against_a_steady_attitude_error_up_to_its_limit() -> None:
    vehicle = VehicleParams()
    params = AutopilotParams(firmware="squeeze")
    loop = SqueezeAttitudeLoop(vehicle, params)
    hover_n = vehicle.total_mass_kg * 9.80665
    est = _est(pitch_rad=math.radians(3.0))  # held nose-up by a wall: the error never goes away
    first = loop.update(0.0, est, LEVEL_Q, None, 0.0, hover_n, False, DT_S)
    J, cam = loop.current_model(0.0)
    pitch_torque_first = float((cam @ first)[2])
    for k in range(1, 2000):
        last = loop.update(k * DT_S, est, LEVEL_Q, None, 0.0, hover_n, False, DT_S)
    pitch_torque_last = float((cam @ last)[2])
    assert pitch_torque_first < 0.0  # nose down against the error
    assert pitch_torque_last < pitch_torque_first  # and more so as the integral builds
    extra = pitch_torque_last - pitch_torque_first
    limit_nm = params.squeeze_integral_limit_rad_s2 * J[1, 1]
    assert abs(extra) == pytest.approx(limit_nm, rel=0.05)  # clipped at its limit (J_yy times it)
    # On the ground with idle thrust the integral is forgotten and no torque is commanded.
    idle = loop.update(9.0, est, LEVEL_Q, None, 0.0, 0.0, True, DT_S)
    assert float((cam @ idle)[2]) == pytest.approx(0.0, abs=1e-9)
    again = loop.update(9.0 + DT_S, est, LEVEL_Q, None, 0.0, hover_n, False, DT_S)
    assert float((cam @ again)[2]) == pytest.approx(pitch_torque_first, rel=0.05)
