"""Configuration of the estimators: the ``estimation`` section of config/squeeze.yaml.

The paper names the estimators (section V-A: a quaternion complementary filter, a Kalman filter on the
120 Hz motion capture, arm IMUs for the fold angles) but gives none of their tuning; every default carries a
one-line rationale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from squeeze_onboard.settings.loader import field_spec


@dataclass(frozen=True, slots=True)
class AttitudeFilterParams:
    """Quaternion complementary filter (gyro integration corrected by gravity and the mocap heading)."""

    accel_gain_1_s: float = field_spec(1.0, unit="1/s", min=0.0,
                                       doc="tilt correction bandwidth: trusts the gyro above ~0.16 Hz")
    yaw_gain_1_s: float = field_spec(2.0, unit="1/s", min=0.0,
                                     doc="heading correction from mocap; mocap yaw is precise, so faster")
    bias_gain_1_s2: float = field_spec(0.05, unit="1/s^2", min=0.0,
                                       doc="gyro bias integral gain; learns a bias in ~20 s without "
                                           "chasing manoeuvres")
    max_bias_rad_s: float = field_spec(0.1, unit="rad/s", min=0.0,
                                       doc="MEMS gyro bias stays below ~5 deg/s; bounds the estimate")
    accel_gate_fraction: float = field_spec(0.15, unit="1", min=0.0, max=1.0,
                                            doc="ignore the accelerometer when | |a| - g | > this g: it "
                                                "is then not a gravity reference")


@dataclass(frozen=True, slots=True)
class MocapFilterParams:
    """Constant-velocity Kalman filter on mocap positions (per axis, shared covariance)."""

    accel_noise_m_s2: float = field_spec(1.0, unit="m/s^2/sqrt(Hz)", min=0.0, min_exclusive=True,
                                         doc="white-acceleration density: velocity noise ~0.05 m/s "
                                             "per axis at 0.5 mm, lag ~0.01 m/s at 2.5 m/s^2")
    position_noise_m: float = field_spec(0.0005, unit="m", min=0.0, min_exclusive=True,
                                         doc="OptiTrack rigid-body jitter is ~0.1-1 mm")
    gate_sigma: float = field_spec(6.0, unit="1", min=0.0, min_exclusive=True,
                                   doc="reject a frame whose innovation exceeds this many sigmas")
    max_rejections: int = field_spec(12, unit="frames", min=1,
                                     doc="after this many consecutive rejections (0.1 s at 120 Hz) trust "
                                         "the mocap and reset: the vehicle really is elsewhere")
    max_gap_s: float = field_spec(0.5, unit="s", min=0.0, min_exclusive=True,
                                  doc="a longer gap re-initialises instead of coasting a stale velocity")
    initial_velocity_std_m_s: float = field_spec(1.0, unit="m/s", min=0.0, min_exclusive=True,
                                                 doc="prior on velocity at (re)initialisation")


@dataclass(frozen=True, slots=True)
class ArmAngleParams:
    """Fold-angle estimator from the two arm IMUs and the body rate."""

    calibration_s: float = field_spec(1.0, unit="s", min=0.0,
                                      doc="the springs hold both arms on their stops at power-up: the first "
                                          "samples this long give each relative-rate bias (arm at 90 deg)")
    rest_rate_rad_s: float = field_spec(math.radians(0.3), unit="rad/s", degrees=True, min=0.0, max=90.0,
                                        doc="rest-filtered relative rate below which an arm may rest on its "
                                            "stop: below the slowest fold to see (0.5 deg/s), above the "
                                            "calibrated bias' drift")
    rest_filter_time_constant_s: float = field_spec(0.2, unit="s", min=0.0,
                                                    doc="low-pass of the rate in rest detection: gyro noise "
                                                        "to ~0.04 deg/s, well under rest_rate")
    rate_filter_time_constant_s: float = field_spec(0.02, unit="s", min=0.0,
                                                    doc="low-pass of the reported beta rate: removes gyro "
                                                        "noise, keeps 8 Hz")
    rest_window_rad: float = field_spec(math.radians(2.0), unit="rad", degrees=True, min=0.0, max=60.0,
                                        doc="estimated beta within this of 90 deg may be at the stop: a "
                                            "rest there pulls it at most this far")
    rest_time_s: float = field_spec(0.3, unit="s", min=0.0,
                                    doc="quiet this long before treating the arm as resting on its stop")
    rest_pull_time_constant_s: float = field_spec(0.5, unit="s", min=0.0, min_exclusive=True,
                                                  doc="how fast a resting arm is pulled to 90 deg")
    bias_time_constant_s: float = field_spec(2.0, unit="s", min=0.0, min_exclusive=True,
                                             doc="low-pass of the relative-rate bias while pinned on "
                                                 "the stop (the rate pushes past it)")
    rest_bias_time_constant_s: float = field_spec(30.0, unit="s", min=0.0, min_exclusive=True,
                                                  doc="low-pass of the bias while quiet near the stop: a "
                                                      "slow fold's first 0.3 s teach it ~1 % of its rate")
    max_bias_rad_s: float = field_spec(0.1, unit="rad/s", min=0.0,
                                       doc="bound on the learnt relative-rate bias (two MEMS gyros)")
    imu_timeout_s: float = field_spec(0.05, unit="s", min=0.0, min_exclusive=True,
                                      doc="an arm IMU (~200 Hz) older than this marks its beta invalid")
    body_rate_timeout_s: float = field_spec(0.1, unit="s", min=0.0, min_exclusive=True,
                                            doc="body rates (50-250 Hz) older than this: the relative rate "
                                                "is unknown, integration pauses")
    max_step_s: float = field_spec(0.05, unit="s", min=0.0, min_exclusive=True,
                                   doc="a longer gap between IMU samples is not integrated across")


@dataclass(frozen=True, slots=True)
class EstimationParams:
    """The ``estimation`` section."""

    attitude: AttitudeFilterParams = field(default_factory=AttitudeFilterParams)
    mocap: MocapFilterParams = field(default_factory=MocapFilterParams)
    arm_angles: ArmAngleParams = field(default_factory=ArmAngleParams)
