"""Estimators against synthetic truth with noise, bias, dropouts and late frames."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from squeeze_onboard.estimation import (
    ArmAngleEstimator,
    ComplementaryAttitudeFilter,
    EstimationParams,
    FrameVerdict,
    MocapKalmanFilter,
    arm_angle_estimator,
)
from squeeze_onboard.model import VehicleParams
from squeeze_onboard.model.rotations import (
    exp_so3,
    quat_to_rotation,
    rotation_to_quat,
    yaw_of_quat,
    yaw_of_rotation,
)
from squeeze_onboard.topics import ArmImuSample, BodyAttitude

EST = EstimationParams()
P = VehicleParams()
G = 9.81


# --- mocap Kalman filter ----------------------------------------------------------------------------------

def _truth(t: float) -> tuple[np.ndarray, np.ndarray]:
    p = np.array([1.5 * math.sin(1.3 * t), math.cos(0.7 * t), -1.0 - 0.3 * math.sin(2.0 * t)])
    v = np.array([1.95 * math.cos(1.3 * t), -0.7 * math.sin(0.7 * t), -0.6 * math.cos(2.0 * t)])
    return p, v


def test_kalman_tracks_with_jitter_dropouts_and_late_frames() -> None:
    rng = np.random.default_rng(11)
    kf = MocapKalmanFilter(EST.mocap)
    noise_m = EST.mocap.position_noise_m
    frames = []
    t = 0.0
    for k in range(int(20.0 * 120)):
        t = k / 120.0 + rng.uniform(-0.001, 0.001)  # receive jitter
        if rng.random() < 0.15 or 600 <= k < 612:  # 15 % random drops plus a 0.1 s burst
            continue
        frames.append((t, _truth(t)[0] + rng.normal(0.0, noise_m, 3)))
    # Every 40th frame also arrives again later, out of order (older than the state by then).
    delivery = []
    late = 0
    for i, frame in enumerate(frames):
        delivery.append(frame)
        if i % 40 == 5 and i + 3 < len(frames):
            delivery.insert(len(delivery), frames[i - 3])
            late += 1
    pos_err, vel_err, diff_err = [], [], []
    prev: tuple[float, np.ndarray] | None = None
    for t, z in delivery:
        verdict = kf.update(t, z)
        if t > 1.0 and verdict is FrameVerdict.ACCEPTED:
            est = kf.predict(t)
            p, v = _truth(t)
            pos_err.append(np.linalg.norm(est.position_ned_m - p))
            vel_err.append(np.linalg.norm(est.velocity_ned_m_s - v))
            if prev is not None:  # what differencing the frames would give
                v_diff = (z - prev[1]) / (t - prev[0])
                diff_err.append(np.linalg.norm(v_diff - _truth(0.5 * (t + prev[0]))[1]))
        if verdict is FrameVerdict.ACCEPTED:
            prev = (t, z)
    assert kf.counts[FrameVerdict.REJECTED_LATE] == late
    assert kf.counts[FrameVerdict.REJECTED_OUTLIER] == 0
    assert kf.counts[FrameVerdict.INITIALIZED] == 1
    # Better than the raw frames, whose 3-D error RMS is sqrt(3) noise.
    assert math.sqrt(np.mean(np.square(pos_err))) < math.sqrt(3.0) * noise_m
    vel_rms = math.sqrt(np.mean(np.square(vel_err)))
    assert vel_rms < 0.1
    assert vel_rms < 0.6 * math.sqrt(np.mean(np.square(diff_err)))
    assert max(vel_err) < 0.3


def test_kalman_prediction_extrapolates_and_does_not_change_state() -> None:
    kf = MocapKalmanFilter(EST.mocap)
    for k in range(240):
        kf.update(k / 120.0, np.array([0.5 * k / 120.0, 0.0, -1.0]))  # 0.5 m/s north
    t_last = 239 / 120.0
    ahead = kf.predict(t_last + 0.1)
    assert ahead.position_ned_m[0] == pytest.approx(0.5 * t_last + 0.05, abs=1e-3)
    assert ahead.velocity_ned_m_s[0] == pytest.approx(0.5, abs=1e-3)
    assert kf.predict(t_last).position_ned_m[0] == pytest.approx(0.5 * t_last, abs=1e-3)
    assert kf.predict(t_last - 1.0).timestamp_s == t_last  # older than the state: the state itself
    assert ahead.position_std_m > kf.predict(t_last).position_std_m


def test_kalman_rejects_outliers_then_accepts_a_real_jump() -> None:
    kf = MocapKalmanFilter(EST.mocap)
    z = np.array([1.0, 2.0, -1.0])
    for k in range(120):
        kf.update(k / 120.0, z)
    assert kf.update(120 / 120.0, z + np.array([0.5, 0.0, 0.0])) is FrameVerdict.REJECTED_OUTLIER
    assert kf.predict(1.0).position_ned_m == pytest.approx(z, abs=1e-4)
    assert kf.update(121 / 120.0, z) is FrameVerdict.ACCEPTED
    jumped = z + np.array([0.0, 1.0, 0.0])  # the mocap re-centred: every frame from now on is "far"
    verdicts = [kf.update((122 + k) / 120.0, jumped) for k in range(EST.mocap.max_rejections)]
    assert verdicts[:-1] == [FrameVerdict.REJECTED_OUTLIER] * (EST.mocap.max_rejections - 1)
    assert verdicts[-1] is FrameVerdict.INITIALIZED
    assert kf.predict(kf.time_s or 0.0).position_ned_m == pytest.approx(jumped)


def test_kalman_long_gap_reinitialises_and_bad_frames_are_rejected() -> None:
    kf = MocapKalmanFilter(EST.mocap)
    with pytest.raises(RuntimeError):
        kf.predict(0.0)
    assert kf.update(0.0, np.zeros(3)) is FrameVerdict.INITIALIZED
    assert kf.update(0.01, np.array([math.nan, 0.0, 0.0])) is FrameVerdict.REJECTED_INVALID
    assert kf.update(0.0, np.zeros(3)) is FrameVerdict.REJECTED_LATE  # duplicate time
    assert kf.update(EST.mocap.max_gap_s + 0.1, np.ones(3)) is FrameVerdict.INITIALIZED
    assert kf.predict(10.0).velocity_ned_m_s == pytest.approx(np.zeros(3))


def _matrix_kalman_step(
    x: np.ndarray, P: np.ndarray, dt: float, z: np.ndarray, q: float, r: float
) -> tuple[np.ndarray, np.ndarray]:
    """The textbook constant-velocity Kalman step in matrix form: x (2, 3) = (p, v) per axis, one P."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q**2 * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    H = np.array([[1.0, 0.0]])
    x, P = F @ x, F @ P @ F.T + Q
    S = float((H @ P @ H.T)[0, 0]) + r**2
    K = P @ H.T / S  # (2, 1)
    x = x + K @ (z[None, :] - H @ x)
    IKH = np.eye(2) - K @ H
    return x, IKH @ P @ IKH.T + r**2 * (K @ K.T)


def test_kalman_scalar_arithmetic_is_the_matrix_filter() -> None:
    """The filter's written-out floats give the matrix form's state and covariance (to round-off)."""
    rng = np.random.default_rng(23)
    p = EST.mocap
    kf = MocapKalmanFilter(p)
    t = 0.0
    z = rng.normal(0.0, 1.0, 3)
    assert kf.update(t, z) is FrameVerdict.INITIALIZED
    x = np.vstack((z, np.zeros(3)))
    P = np.diag([p.position_noise_m**2, p.initial_velocity_std_m_s**2])
    for _ in range(500):
        dt = float(rng.uniform(0.002, 0.012))
        t += dt
        z = x[0] + dt * x[1] + rng.normal(0.0, p.position_noise_m, 3)
        assert kf.update(t, z) is FrameVerdict.ACCEPTED
        x, P = _matrix_kalman_step(x, P, dt, z, p.accel_noise_m_s2, p.position_noise_m)
        est = kf.predict(t)
        np.testing.assert_allclose(est.position_ned_m, x[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(est.velocity_ned_m_s, x[1], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(kf.velocity_at(t + 0.01), x[1], rtol=1e-9, atol=1e-12)
        assert est.position_std_m == pytest.approx(math.sqrt(P[0, 0]), rel=1e-9)
        assert est.velocity_std_m_s == pytest.approx(math.sqrt(P[1, 1]), rel=1e-9)
    ahead = kf.predict(t + 0.05)  # the prediction's covariance too
    F = np.array([[1.0, 0.05], [0.0, 1.0]])
    Q = p.accel_noise_m_s2**2 * np.array([[0.05**3 / 3.0, 0.05**2 / 2.0], [0.05**2 / 2.0, 0.05]])
    P_ahead = F @ P @ F.T + Q
    assert ahead.position_std_m == pytest.approx(math.sqrt(P_ahead[0, 0]), rel=1e-9)
    assert ahead.velocity_std_m_s == pytest.approx(math.sqrt(P_ahead[1, 1]), rel=1e-9)
    np.testing.assert_allclose(ahead.position_ned_m, x[0] + 0.05 * x[1], rtol=1e-12, atol=1e-15)


def test_kalman_accepts_tuples_and_rejects_a_wrong_shape() -> None:
    kf = MocapKalmanFilter(EST.mocap)
    assert kf.update(0.0, (1.0, 2.0, -1.0)) is FrameVerdict.INITIALIZED
    assert kf.update(0.01, (1.0, 2.0)) is FrameVerdict.REJECTED_INVALID  # type: ignore[arg-type]
    assert kf.update(0.01, np.zeros((3, 1))) is FrameVerdict.REJECTED_INVALID
    assert kf.update(0.01, (1.0, math.inf, -1.0)) is FrameVerdict.REJECTED_INVALID
    assert kf.update(0.01, [1.0, 2.0, -1.0]) is FrameVerdict.ACCEPTED
    assert kf.predict(0.01).position_ned_m == pytest.approx([1.0, 2.0, -1.0])


# --- complementary attitude filter ------------------------------------------------------------------------

def _body_rate(t: float) -> np.ndarray:
    return np.array([0.5 * math.sin(1.1 * t), 0.4 * math.cos(0.9 * t), 0.3 * math.sin(0.5 * t)])


def test_complementary_filter_converges_and_learns_the_gyro_bias() -> None:
    rng = np.random.default_rng(5)
    dt = 0.004
    bias = np.array([0.02, -0.015, 0.01])
    R = exp_so3(np.array([0.1, -0.2, 2.5]))
    filt = ComplementaryAttitudeFilter(EST.attitude)
    filt.reset(rotation_to_quat(R @ exp_so3(np.array([0.12, -0.1, 0.15]))))  # ~12 deg off
    errors = []
    n = int(60.0 / dt)
    for k in range(n):
        t = k * dt
        w = _body_rate(t)
        R = R @ exp_so3(w * dt)
        gyro = w + bias + rng.normal(0.0, 0.005, 3)
        accel = -G * R[2, :] + rng.normal(0.0, 0.05, 3)  # R^T e3 is row 2 of R
        yaw = yaw_of_rotation(R) + rng.normal(0.0, 0.002) if k % 3 == 0 else None  # ~83 Hz mocap
        est = filt.update(t, gyro, accel, dt, yaw)
        R_est = quat_to_rotation(est.quat_ned_frd_wxyz)
        errors.append(math.acos(min(1.0, (np.trace(R_est.T @ R) - 1.0) / 2.0)))
    late = errors[-int(10.0 / dt):]
    assert max(late) < math.radians(1.0)
    np.testing.assert_allclose(filt.gyro_bias_rad_s, bias, atol=0.004)


def test_complementary_filter_initialises_from_gravity_and_gates_bad_accel() -> None:
    filt = ComplementaryAttitudeFilter(EST.attitude)
    R_true = exp_so3(np.array([0.3, -0.2, 0.0]))
    accel = -G * R_true[2, :]
    assert not filt.update(0.0, np.zeros(3), 3.0 * accel, 0.004).accel_used  # 3 g: not gravity
    assert not filt.initialized
    est = filt.update(0.004, np.zeros(3), accel, 0.004, yaw_mocap_rad=yaw_of_rotation(R_true))
    assert filt.initialized and est.accel_used
    R_est = quat_to_rotation(est.quat_ned_frd_wxyz)
    np.testing.assert_allclose(R_est[2, :], R_true[2, :], atol=1e-9)  # gravity direction exact
    before = filt.quat_ned_frd_wxyz
    skipped = filt.update(0.008, np.array([math.nan, 0, 0]), accel, 0.004)
    np.testing.assert_array_equal(skipped.quat_ned_frd_wxyz, before)
    with pytest.raises(ValueError):
        filt.update(0.012, np.zeros(3), accel, -0.004)
    filt.set_heading(1.0)
    R_new = quat_to_rotation(filt.quat_ned_frd_wxyz)
    assert yaw_of_rotation(R_new) == pytest.approx(1.0)
    np.testing.assert_allclose(R_new[2, :], R_true[2, :], atol=1e-9)  # heading change keeps the tilt


# --- arm angles -------------------------------------------------------------------------------------------

def _fold_profile(t: float, start: float, depth_rad: float) -> tuple[float, float]:
    """beta and beta' of one fold: 0.3 s in, 1.0 s held, 0.3 s out (cosine ramps), repeating every 4 s."""
    tc = (t - start) % 4.0
    if t < start or tc >= 1.6:
        return math.pi / 2, 0.0
    if tc < 0.3:
        x = tc / 0.3
        return math.pi / 2 - depth_rad * 0.5 * (1 - math.cos(math.pi * x)), \
            -depth_rad * 0.5 * math.pi * math.sin(math.pi * x) / 0.3
    if tc < 1.3:
        return math.pi / 2 - depth_rad, 0.0
    x = (tc - 1.3) / 0.3
    return math.pi / 2 - depth_rad * 0.5 * (1 + math.cos(math.pi * x)), \
        depth_rad * 0.5 * math.pi * math.sin(math.pi * x) / 0.3


def _omega_z(t: float) -> float:
    return 0.5 * math.sin(2.0 * t)


def _arm_run(duration_s: float, dropout: tuple[float, float] | None = None,
             seed: int = 3) -> tuple[ArmAngleEstimator, list[tuple[float, float, float, bool, bool]]]:
    rng = np.random.default_rng(seed)
    est = arm_angle_estimator(EST, P)
    biases = (0.03, -0.02)
    depth = (math.radians(50.0), math.radians(35.0))
    starts = (2.0, 2.7)
    events = []
    for i in range(2):
        for k in range(int(duration_s * 200)):
            ts = k / 200.0 + i * 0.0021
            if dropout is not None and i == 0 and dropout[0] <= ts < dropout[1]:
                continue
            events.append((ts + 0.002 + rng.uniform(0, 0.001), "imu", i, k, ts))
    for k in range(int(duration_s * 100)):
        ts = k / 100.0 + 0.0013
        events.append((ts + 0.003, "body", 0, k, ts))
    events.sort()
    log = []
    for recv, kind, i, k, ts in events:
        if kind == "body":
            w = (0.0, 0.0, _omega_z(ts) + float(rng.normal(0, 0.003)))
            est.update_body(BodyAttitude(recv, (1.0, 0.0, 0.0, 0.0), w))
            continue
        _, rate = _fold_profile(ts, starts[i], depth[i])
        sign = 1.0 if i == 0 else -1.0
        gz = _omega_z(ts) + sign * rate + biases[i] + float(rng.normal(0, 0.005))
        assert est.update_imu(ArmImuSample(recv, i, k & 0xFFFF, ts, (0.0, 0.0, gz), (0.0, 0.0, -G)))
        out = est.estimate(recv)
        b1, _ = _fold_profile(recv, starts[0], depth[0])
        b2, _ = _fold_profile(recv, starts[1], depth[1])
        log.append((recv, out.beta1_rad - b1, out.beta2_rad - b2, out.valid[0], out.valid[1]))
        assert P.beta_folded_rad <= out.beta1_rad <= math.pi / 2
        assert P.beta_folded_rad <= out.beta2_rad <= math.pi / 2
    return est, log


def test_arm_angles_follow_folds_and_learn_the_bias() -> None:
    est, log = _arm_run(26.0)
    settled = [(e1, e2) for t, e1, e2, v1, v2 in log if t > 1.0]
    # Sampling: the truth is evaluated at receive time, 2-3 ms after the sample; at up to 4.6 rad/s of
    # fold rate that is up to ~0.8 deg of apparent error on the ramps.
    assert max(abs(e) for pair in settled for e in pair) < math.radians(3.0)
    late = [(e1, e2) for t, e1, e2, v1, v2 in log if t > 14.0]
    assert max(abs(e) for pair in late for e in pair) < math.radians(1.5)
    assert est.bias_rad_s(0) == pytest.approx(0.03, abs=0.004)
    assert est.bias_rad_s(1) == pytest.approx(0.02, abs=0.004)  # relative-rate bias: sign of arm 4 flips


def test_arm_dropout_marks_invalid_and_does_not_integrate_across() -> None:
    _, log = _arm_run(6.0, dropout=(3.0, 3.3))
    during = [v1 for t, e1, e2, v1, v2 in log if 3.0 + EST.arm_angles.imu_timeout_s + 0.01 < t < 3.3]
    assert during and not any(during)
    after = [(v1, e1) for t, e1, e2, v1, v2 in log if t > 3.32]
    assert all(v for v, _ in after)
    # Arm 2 folded across the dropout (2.3..3.3 s is the hold at -50 deg, then the return ramp): the
    # estimate misses the motion during the gap but picks up at the right rate; the rest corrects it.
    assert max(abs(e) for t, e1, e2, v1, v2 in log if t > 5.0 for e in (e1,)) < math.radians(3.0)


def test_arm_estimator_rejects_bad_samples_and_stale_body_rates() -> None:
    est = ArmAngleEstimator(EST.arm_angles, P.beta_folded_rad)
    est.update_body(BodyAttitude(0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    ok = ArmImuSample(0.01, 0, 1, 0.01, (0.0, 0.0, 0.0), (0.0, 0.0, -G))
    assert est.update_imu(ok)
    assert not est.update_imu(ArmImuSample(0.005, 0, 2, 0.005, (0.0, 0.0, 0.0), (0.0, 0.0, -G)))  # older
    assert not est.update_imu(ArmImuSample(0.02, 2, 3, 0.02, (0.0, 0.0, 0.0), (0.0, 0.0, -G)))  # bad index
    assert not est.update_imu(ArmImuSample(0.02, 1, 3, 0.02, (0.0, 0.0, math.nan), (0.0, 0.0, -G)))
    assert est.rejected == 3
    # Body rate 1 s old: the relative rate is unknown, nothing is integrated, the arm is invalid.
    for k in range(2, 100):
        t = 0.01 + k * 0.005
        est.update_imu(ArmImuSample(t + 1.0, 0, k, t + 1.0, (0.0, 0.0, -2.0), (0.0, 0.0, -G)))
    out = est.estimate(1.5)
    assert out.beta1_rad == math.pi / 2 and not out.valid[0]
    assert not out.valid[1]  # arm 4 never reported
    with pytest.raises(ValueError):
        ArmAngleEstimator(EST.arm_angles, 2.0)


# --- every fold seen (issue 22): slow, fast, and drift corrected ------------------------------------------

IMU_HZ = 200.0
BODY_YAW_RATE_RAD_S = 0.2  # the body turns slowly throughout: the relative rate subtracts it


def _fold_run(
    profile: Callable[[float], float],
    duration_s: float,
    bias_rad_s: float,
    bias_step: tuple[float, float] = (math.inf, 0.0),
    seed: int = 5,
) -> list[tuple[float, float, float]]:
    """Arm 2 (IMU 0) follows ``profile(t)`` [rad of beta1]; its gyro has ``bias_rad_s`` (plus
    ``bias_step[1]`` from ``bias_step[0]``) and white noise. Returns (t, estimate, truth) per sample."""
    rng = np.random.default_rng(seed)
    est = arm_angle_estimator(EST, P)
    dt = 1.0 / IMU_HZ
    out = []
    for k in range(int(duration_s * IMU_HZ)):
        t = k * dt
        est.update_body(BodyAttitude(t, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, BODY_YAW_RATE_RAD_S)))
        rate = (profile(t) - profile(t - dt)) / dt  # the fold's rate over the step this sample ends
        bias = bias_rad_s + (bias_step[1] if t >= bias_step[0] else 0.0)
        gz = BODY_YAW_RATE_RAD_S + rate + bias + float(rng.normal(0.0, 0.003))
        assert est.update_imu(ArmImuSample(t, 0, k & 0xFFFF, t, (0.0, 0.0, gz), (0.0, 0.0, -G)))
        out.append((t, est.estimate(t).beta1_rad, profile(t)))
    return out


def _ramp(start_s: float, rate_rad_s: float, depth_rad: float) -> Callable[[float], float]:
    def beta(t: float) -> float:
        return math.pi / 2 - min(depth_rad, max(0.0, (t - start_s) * rate_rad_s))

    return beta


@pytest.mark.parametrize("rate_deg_s", [0.5, 1.0, 3.3])
def test_a_slow_fold_is_tracked_and_held(rate_deg_s: float) -> None:
    depth = math.radians(20.0)
    rate = math.radians(rate_deg_s)
    start = 3.0
    run = _fold_run(_ramp(start, rate, depth), start + depth / rate + 20.0, bias_rad_s=math.radians(0.5))
    errors = [abs(e - b) for t, e, b in run if t > start]
    assert max(errors) < math.radians(0.75), math.degrees(max(errors))
    _, e_end, b_end = run[-1]
    assert b_end == pytest.approx(math.radians(70.0)) and abs(e_end - b_end) < math.radians(1.0)


def test_a_200_deg_s_strike_is_tracked_and_held() -> None:
    depth = math.radians(30.0)
    start = 3.0
    run = _fold_run(_ramp(start, math.radians(200.0), depth), start + 10.0, bias_rad_s=math.radians(0.5))
    held = [abs(e - b) for t, e, b in run if t > start + depth / math.radians(200.0)]
    assert max(held) < math.radians(1.0)
    assert max(abs(e - b) for t, e, b in run) < math.radians(1.0)


@pytest.mark.parametrize("step_deg_s", [0.2, -0.2])
def test_the_drift_of_a_bias_that_moves_after_power_up_is_corrected_at_the_stop(step_deg_s: float) -> None:
    """The bias moves by 0.2 deg/s (either sign) after the calibration, while the arm rests on its stop:
    the estimate stays within the rest window and the learnt bias follows."""
    bias = math.radians(0.5)
    step = math.radians(step_deg_s)
    run = _fold_run(lambda t: math.pi / 2, 60.0, bias_rad_s=bias, bias_step=(5.0, step))
    assert max(abs(e - b) for t, e, b in run) <= EST.arm_angles.rest_window_rad + 1e-9
    assert abs(run[-1][1] - math.pi / 2) < math.radians(0.3)
    # Without the drift correction the same bias step would have walked 0.2 deg/s x 55 s = 11 deg.
    assert 55.0 * abs(step) > math.radians(10.0)


def test_after_a_fold_and_back_a_drifted_estimate_returns_to_the_stop() -> None:
    """Folded 30 deg and released after 20 s with a bias that moved meanwhile: the estimate is back on
    90 deg after the release (the stop clamps an overshoot, the rest rule pulls an undershoot)."""
    def beta(t: float) -> float:
        if t < 3.0 or t > 23.3:
            return math.pi / 2
        if t < 3.3:
            return math.pi / 2 - math.radians(100.0) * (t - 3.0)
        if t < 23.0:
            return math.pi / 2 - math.radians(30.0)
        return math.pi / 2 - math.radians(30.0) + math.radians(100.0) * (t - 23.0)

    for step in (math.radians(0.1), math.radians(-0.1)):
        run = _fold_run(beta, 35.0, bias_rad_s=math.radians(0.5), bias_step=(4.0, step))
        late = [abs(e - b) for t, e, b in run if t > 30.0]
        assert max(late) < math.radians(0.5), math.degrees(max(late))


@given(st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: sum(c * c for c in q) > 0.1))
def test_yaw_of_quat_is_the_rotations_yaw_bit_for_bit(q: tuple[float, float, float, float]) -> None:
    n = math.sqrt(sum(c * c for c in q))
    unit = (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
    assert yaw_of_quat(unit) == yaw_of_rotation(quat_to_rotation(np.asarray(unit)))
