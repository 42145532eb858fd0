"""The encoder writes the per-step messages without pymavlink's message objects: the same bytes."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from squeeze_onboard.runtime import encoder as encoder_module
from squeeze_onboard.runtime.encoder import (
    ATTITUDE_IGNORE_RATES_MASK,
    ESTIMATOR_TYPE_VISION,
    ODOMETRY_CHILD_FRAME_BODY_FRD,
    ODOMETRY_FRAME_LOCAL_NED,
    POS_VEL_ACC_YAW_TYPE_MASK,
    POS_VEL_YAW_TYPE_MASK,
    Encoder,
    normalised_quat,
)

# Zeros included on purpose: MAVLink 2 drops a payload's trailing zero bytes.
value = st.one_of(st.just(0.0), st.just(-0.0), st.floats(-1e4, 1e4, allow_nan=False, width=32))
vec3 = st.tuples(value, value, value)
quat = st.tuples(st.floats(0.1, 1.0), value, value, value)
ms = st.integers(0, 2**33)


def _encoder(seq: int) -> Encoder:
    encoder = Encoder(1, 191, 1, 1)
    encoder.mav.seq = seq
    return encoder


@given(ms, vec3, vec3, value, st.one_of(st.none(), vec3), st.integers(0, 255))
def test_position_target_bytes_are_pymavlinks(
    time_ms: int, pos: tuple, vel: tuple, yaw: float, acc: tuple | None, seq: int
) -> None:
    encoder = _encoder(seq)
    msg = encoder.mav.set_position_target_local_ned_encode(
        time_ms & 0xFFFFFFFF, 1, 1, mavlink.MAV_FRAME_LOCAL_NED,
        POS_VEL_YAW_TYPE_MASK if acc is None else POS_VEL_ACC_YAW_TYPE_MASK,
        *pos, *vel, *(acc or (0.0, 0.0, 0.0)), yaw, 0.0,
    )
    assert encoder.position_target(time_ms, pos, vel, yaw, acc) == bytes(msg.pack(encoder.mav))


@given(st.integers(0, 2**63), vec3, quat, st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.integers(0, 255))
def test_odometry_bytes_are_pymavlinks(
    usec: int, pos: tuple, q: tuple, pos_std: float, att_std: float, seq: int
) -> None:
    encoder = _encoder(seq)
    pv, av = pos_std**2, att_std**2
    pose_cov = [pv, 0, 0, 0, 0, 0, pv, 0, 0, 0, 0, pv, 0, 0, 0, av, 0, 0, av, 0, av]
    nan = math.nan
    msg = encoder.mav.odometry_encode(
        usec, ODOMETRY_FRAME_LOCAL_NED, ODOMETRY_CHILD_FRAME_BODY_FRD, *pos, normalised_quat("q", q),
        nan, nan, nan, nan, nan, nan, pose_cov, [nan] + [0.0] * 20, 0, ESTIMATOR_TYPE_VISION, 100,
    )
    assert encoder.odometry(usec, pos, q, pos_std, att_std) == bytes(msg.pack(encoder.mav))


@given(ms, quat, st.floats(0.0, 1.0), st.integers(0, 255))
def test_attitude_target_bytes_are_pymavlinks(time_ms: int, q: tuple, thrust: float, seq: int) -> None:
    encoder = _encoder(seq)
    msg = encoder.mav.set_attitude_target_encode(
        time_ms & 0xFFFFFFFF, 1, 1, ATTITUDE_IGNORE_RATES_MASK, normalised_quat("q", q), 0.0, 0.0, 0.0, thrust
    )
    assert encoder.attitude_target(time_ms, q, thrust) == bytes(msg.pack(encoder.mav))


def test_the_pure_python_crc_gives_the_same_frame(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without fastcrc (pymavlink then computes the CRC in Python) the frame is the same."""
    fast = _encoder(7).position_target(1234, (1.0, -2.0, 0.5), (0.1, 0.0, -0.2), 0.3, (0.0, 0.0, 0.05))
    monkeypatch.setattr(encoder_module, "_MCRF4XX", None)
    monkeypatch.setattr(mavlink, "x25crc", mavlink._x25crc_slow)
    slow = _encoder(7).position_target(1234, (1.0, -2.0, 0.5), (0.1, 0.0, -0.2), 0.3, (0.0, 0.0, 0.05))
    assert slow == fast


def test_odometry_repacks_its_fixed_part_when_the_stds_or_the_reset_counter_change() -> None:
    """The fields after the pose are packed once per (stds, reset counter): each change still gives
    pymavlink's bytes, and so does going back."""
    encoder = _encoder(3)
    nan = math.nan
    for pos_std, att_std, reset in ((0.01, 0.02, 0), (0.01, 0.02, 0), (0.05, 0.02, 0), (0.05, 0.1, 2),
                                    (0.01, 0.02, 0)):
        pv, av = pos_std**2, att_std**2
        pose_cov = [pv, 0, 0, 0, 0, 0, pv, 0, 0, 0, 0, pv, 0, 0, 0, av, 0, 0, av, 0, av]
        msg = encoder.mav.odometry_encode(
            123456, ODOMETRY_FRAME_LOCAL_NED, ODOMETRY_CHILD_FRAME_BODY_FRD, 1.0, -2.0, 0.5,
            [1.0, 0.0, 0.0, 0.0], nan, nan, nan, nan, nan, nan, pose_cov, [nan] + [0.0] * 20, reset,
            ESTIMATOR_TYPE_VISION, 100,
        )
        got = encoder.odometry(123456, (1.0, -2.0, 0.5), (1.0, 0.0, 0.0, 0.0), pos_std, att_std, reset)
        assert got == bytes(msg.pack(encoder.mav))
