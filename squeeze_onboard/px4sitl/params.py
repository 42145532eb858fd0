"""Configuration of squeeze-sim as PX4 SITL's simulator: the ``px4_sitl`` section of config/sim.yaml.

What the HIL bridge (px4sitl/hil.py) feeds PX4 and how it turns PX4's outputs into thrust, and what the
SQUEEZE airframe file (px4sitl/airframe.py) sets on PX4 beyond the vehicle's geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from squeeze_onboard.settings.loader import field_spec


@dataclass(frozen=True, slots=True)
class Px4SitlParams:
    """PX4 SITL in the loop: sensor rates and noise, the simulated motors, the boot set-up."""

    imu_rate_hz: float = field_spec(
        250.0,
        unit="Hz",
        min=50.0,
        max=1000.0,
        doc="HIL_SENSOR rate: PX4's lockstep step (px4-rc.simulator sets IMU_INTEG_RATE 250)",
    )
    mag_rate_hz: float = field_spec(
        50.0,
        unit="Hz",
        min=1.0,
        max=1000.0,
        doc="magnetometer fields in HIL_SENSOR (a few tens of Hz, as real parts)",
    )
    baro_rate_hz: float = field_spec(
        50.0, unit="Hz", min=1.0, max=1000.0, doc="barometer fields in HIL_SENSOR"
    )
    gyro_noise_std_rad_s: float = field_spec(
        0.002, unit="rad/s", min=0.0, max=1.0, doc="flight-controller gyro white noise per sample"
    )
    accel_noise_std_m_s2: float = field_spec(
        0.03, unit="m/s^2", min=0.0, max=10.0, doc="flight-controller accelerometer white noise per sample"
    )
    mag_noise_std_gauss: float = field_spec(
        0.002, unit="gauss", min=0.0, max=1.0, doc="magnetometer white noise per sample and axis"
    )
    baro_noise_std_m: float = field_spec(
        0.05, unit="m", min=0.0, max=10.0, doc="barometer height noise per sample"
    )
    mag_field_gauss: float = field_spec(
        0.47, unit="gauss", min=0.1, max=1.0, doc="Earth's field strength (Tempe, AZ: about 0.47 G)"
    )
    mag_inclination_rad: float = field_spec(
        math.radians(59.5),
        unit="rad",
        degrees=True,
        min=-90.0,
        max=90.0,
        doc="dip of the field below the horizon (Tempe: ~59.5 deg)",
    )
    home_alt_amsl_m: float = field_spec(
        360.0, unit="m", min=-500.0, max=9000.0, doc="arena floor altitude for the barometer (Tempe: 360 m)"
    )
    temperature_c: float = field_spec(20.0, unit="degC", min=-40.0, max=85.0, doc="indoor air")
    motor_curve_factor: float = field_spec(
        0.3,
        min=0.0,
        max=1.0,
        doc="the simulated motors' thrust curve c: thrust fraction "
        "(1 - c) s + c s^2 of the ESC command s; the airframe sets "
        "PX4's THR_MDL_FAC to it (a calibrated vehicle)",
    )
    actuator_timeout_s: float = field_spec(
        0.2,
        unit="s",
        min=0.001,
        max=10.0,
        doc="wall time to wait for PX4's HIL_ACTUATOR_CONTROLS after a "
        "sensor step before stepping on with the last outputs "
        "(PX4 sends none until its modules are up)",
    )
    connect_timeout_s: float = field_spec(
        60.0, unit="s", min=1.0, max=600.0, doc="wait this long for PX4 to connect to the simulator port"
    )
    boot_timeout_s: float = field_spec(
        60.0, unit="s", min=1.0, max=600.0, doc="wait this long for PX4's startup script to finish"
    )
    vision_relay_hz: float = field_spec(
        0.0,
        unit="Hz",
        min=0.0,
        max=250.0,
        doc="0: off (the app forwards mocap to PX4, as on the vehicle); > 0: the "
        "simulator itself sends the true pose as ODOMETRY (estimator "
        "VISION) to PX4's GCS link at this rate, like a lab's mocap "
        "relay, so any MAVLink client (MAVSDK, QGroundControl) can fly",
    )
    vision_position_std_m: float = field_spec(0.01, unit="m", min=1e-4, max=1.0,
                                              doc="the relay's reported position noise (EKF2 weighs the "
                                                  "vision by it; OptiTrack is about 1 mm, 1 cm is safe)")
    vision_attitude_std_rad: float = field_spec(math.radians(1.0), unit="rad", degrees=True, min=0.01,
                                                max=30.0, doc="the relay's reported attitude noise")
    battery_min_percent: float = field_spec(
        50.0,
        unit="%",
        min=0.0,
        max=100.0,
        doc="SIM_BAT_MIN_PCT: PX4's battery simulation drains to this "
        "and stays (at its default 0 it lands the vehicle after "
        "about 2 minutes armed)",
    )
