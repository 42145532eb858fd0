"""The squeeze firmware's attitude loop (mockpx4/squeeze_fw.py): eq. (control_tau)'s residual, the
allocation's priorities, the integral. The oracle is the paper's equation, written out here."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.rotations import rotation_to_quat
from squeeze_onboard.mockpx4.squeeze_fw import SqueezeAttitudeLoop, allocation_matrix, rotor_positions_q_m

DT_S = 1.0 / 250.0
MOTOR_MIN_N, MOTOR_MAX_N = 0.15, 6.0
KM = np.array([-0.016, 0.016, -0.016, 0.016])
UNFOLDED_CG_Z_M = -0.005229


def _loop(params: AutopilotParams) -> SqueezeAttitudeLoop:
    positions = rotor_positions_q_m(0.125, -0.03, math.pi / 2, math.pi / 2) - np.array(
        [0.0, 0.0, UNFOLDED_CG_Z_M]
    )
    return SqueezeAttitudeLoop(params, positions, KM, MOTOR_MIN_N, MOTOR_MAX_N)


def _est(pitch_rad: float = 0.0, omega: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> EkfOutput:
    c, s = math.cos(pitch_rad), math.sin(pitch_rad)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    zero = np.zeros(3)
    return EkfOutput(0.0, rotation_to_quat(R), np.array(omega), zero, zero, zero, True, True, 0)


LEVEL_Q = np.array([1.0, 0.0, 0.0, 0.0])
NO_INTEGRAL = dataclasses.replace(AutopilotParams(firmware="squeeze"), squeeze_integral_1_s=(0.0, 0.0, 0.0))


def test_unsaturated_motor_thrusts_deliver_the_wrench_of_eq_control_tau() -> None:
    loop = _loop(NO_INTEGRAL)
    omega = np.array([0.3, -0.2, 0.4])
    est = _est(pitch_rad=math.radians(4.0), omega=tuple(omega))  # type: ignore[arg-type]
    thrust_n = 10.0
    f = loop.update(0.0, est, LEVEL_Q, None, 0.0, thrust_n, False, DT_S)
    J, cam = loop.current_model(0.0)
    # eq. (control_tau) with R_d = I, Omega_d = 0: tau = J(-k_R e_R - k_Omega Omega) + Omega x J Omega
    c, s = math.cos(math.radians(4.0)), math.sin(math.radians(4.0))
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    skew = 0.5 * (R - R.T)
    e_r = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    k_r = np.array(NO_INTEGRAL.squeeze_attitude.k_r_1_s2)
    k_w = np.array(NO_INTEGRAL.squeeze_attitude.k_omega_1_s)
    tau = J @ (-k_r * e_r - k_w * omega) + np.cross(omega, J @ omega)
    np.testing.assert_allclose(cam @ f, [thrust_n, *tau], atol=1e-9)
    assert loop.last_yaw_scale == 1.0 and loop.last_roll_pitch_scale == 1.0


def test_saturation_trims_yaw_first_and_keeps_roll_pitch() -> None:
    loop = _loop(NO_INTEGRAL)
    est = _est(omega=(0.0, 0.0, -6.0))  # a big yaw-rate error at high thrust
    thrust_n = 0.9 * 4.0 * MOTOR_MAX_N
    f = loop.update(0.0, est, LEVEL_Q, None, 0.0, thrust_n, False, DT_S)
    _, cam = loop.current_model(0.0)
    assert np.all(f <= MOTOR_MAX_N + 1e-9) and np.all(f >= MOTOR_MIN_N - 1e-9)
    assert 0.0 <= loop.last_yaw_scale < 1.0
    assert (cam @ f)[1:3] == pytest.approx([0.0, 0.0], abs=1e-9)  # roll/pitch (zero here) kept exactly


def test_the_cam_is_eq_cam_for_the_unfolded_plus_layout() -> None:
    positions = rotor_positions_q_m(0.125, 0.0, math.pi / 2, math.pi / 2)
    cam = allocation_matrix(positions, KM)
    # motor 1 in front pitches the nose up (+tau_y), motor 2 on the right (y = +... no: -l) rolls.
    np.testing.assert_allclose(cam[2], [0.125, 0.0, -0.125, 0.0], atol=1e-12)
    np.testing.assert_allclose(cam[1], [0.0, 0.125, 0.0, -0.125], atol=1e-12)
    np.testing.assert_allclose(cam[3], KM)


def test_the_integral_grows_against_a_steady_attitude_error_up_to_its_limit() -> None:
    params = AutopilotParams(firmware="squeeze")
    loop = _loop(params)
    hover_n = 1.09 * 9.80665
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
    idle = loop.update(9.0, est, LEVEL_Q, None, 0.0, 0.0, True, DT_S)
    assert float((cam @ idle)[2]) == pytest.approx(0.0, abs=1e-9)
    again = loop.update(9.0 + DT_S, est, LEVEL_Q, None, 0.0, hover_n, False, DT_S)
    assert float((cam @ again)[2]) == pytest.approx(pitch_torque_first, rel=0.05)
