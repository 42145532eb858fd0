"""Configuration of the mock PX4 autopilot: the ``autopilot`` section of config/sim.yaml.

PX4's own tuning (gains, limits, failsafe settings) is *PX4 parameters* (mockpx4/px4_params.py),
changed over MAVLink like on the real firmware; ``px4_params`` below plays the airframe file that
sets some of them at boot. This section holds what a PX4 build fixes at compile or start-up time:
identity, endpoints, loop and stream rates, the simulated sensors' noise and the estimator tuning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from squeeze_onboard.protocol.px4_param import parse_assignment
from squeeze_onboard.settings.loader import field_spec

Firmware = Literal["px4", "squeeze"]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class SqueezeGains:
    """k_R and k_Omega of eq. (control_tau) per body axis (FRD), as angular accelerations per unit error."""

    k_r_1_s2: Vec3 = field_spec(  # noqa: RUF009 - field_spec returns a dataclasses.field
        (150.0, 150.0, 20.0),
        unit="1/s^2",
        min=0.0,
        min_exclusive=True,
        doc="k_R: roll/pitch natural frequency ~12 rad/s, inside the motor lag; yaw ~4.5 rad/s",
    )
    k_omega_1_s: Vec3 = field_spec(  # noqa: RUF009
        (20.0, 20.0, 8.0),
        unit="1/s",
        min=0.0,
        min_exclusive=True,
        doc="k_Omega: damping ratio ~0.8 on roll/pitch, ~0.9 on yaw",
    )
    k_omega_d: float = field_spec(
        0.0, unit="1", min=0.0, doc="k_Omega_d on d(e_Omega)/dt; the paper drops it in flight (noisy)"
    )


@dataclass(frozen=True, slots=True)
class StreamRates:
    """Default rate of each telemetry stream on every link [Hz]; 0 = off until SET_MESSAGE_INTERVAL."""

    heartbeat_hz: float = field_spec(1.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 sends 1 Hz")
    sys_status_hz: float = field_spec(5.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard link: 5 Hz")
    extended_sys_state_hz: float = field_spec(5.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard: 5 Hz")
    attitude_hz: float = field_spec(20.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard: 20 Hz")
    attitude_quaternion_hz: float = field_spec(
        50.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard link: 50 Hz (PX4_FACTS)"
    )
    local_position_ned_hz: float = field_spec(30.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard: 30 Hz")
    global_position_int_hz: float = field_spec(50.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard: 50 Hz")
    home_position_hz: float = field_spec(0.5, unit="Hz", min=0.0, max=1000.0, doc="PX4: 0.5 Hz")
    odometry_hz: float = field_spec(
        30.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard: 30 Hz (PX4_FACTS)"
    )
    altitude_hz: float = field_spec(10.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard: 10 Hz")
    battery_status_hz: float = field_spec(0.5, unit="Hz", min=0.0, max=1000.0, doc="PX4: 0.5 Hz")
    highres_imu_hz: float = field_spec(50.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard: 50 Hz")
    vfr_hud_hz: float = field_spec(10.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 onboard: 10 Hz")
    timesync_hz: float = field_spec(10.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 sends TIMESYNC at 10 Hz")
    estimator_status_hz: float = field_spec(1.0, unit="Hz", min=0.0, max=1000.0, doc="PX4 SITL onboard: 1 Hz")


@dataclass(frozen=True, slots=True)
class AutopilotParams:
    """The ``autopilot`` section of config/sim.yaml."""

    firmware: Firmware = field_spec(  # noqa: RUF009 - field_spec returns a dataclasses.field
        "px4",
        doc="px4: stock PX4 cascade; squeeze: the paper's modified "
        "Pixhawk with the adaptive attitude loop of eq. (control_tau)",
    )
    system_id: int = field_spec(1, min=1, max=255, doc="MAV_SYS_ID; MAVSDK looks for 1")
    component_id: int = field_spec(1, min=1, max=255, doc="MAVSDK treats only compid 1 as the autopilot")
    bind_host: str = field_spec("127.0.0.1", doc="PX4 SITL binds 0.0.0.0; loopback keeps the sim local")
    remote_host: str = field_spec("127.0.0.1", doc="where PX4 SITL sends its UDP streams")
    api_bind_port: int = field_spec(14580, min=0, max=65535, doc="PX4 SITL offboard/API link: binds 14580")
    api_remote_port: int = field_spec(14540, min=1, max=65535, doc="... and sends to 14540")
    gcs_enabled: bool = field_spec(True, doc="also serve the ground-station link (QGroundControl)")
    gcs_bind_port: int = field_spec(18570, min=0, max=65535, doc="PX4 SITL GCS link: binds 18570")
    gcs_remote_port: int = field_spec(14550, min=1, max=65535, doc="... and sends to 14550")
    serial_device: str = field_spec(
        "",
        doc="'' = no serial link; 'pty' = open a pseudo-terminal (its "
        "path goes to the info file); else a device path",
    )
    serial_baud: int = field_spec(921600, min=1200, doc="for a real device; a pty ignores it")
    signing_key_file: str = field_spec(
        "",
        doc="MAVLink 2 signing, one key for all links as PX4 keeps it: its mavlink-signing-key.bin (32-byte "
        "key, 8-byte timestamp), read at start (signing on if it holds a key) and written when SETUP_SIGNING "
        "sets one; '' = none (signing only after a SETUP_SIGNING, kept in memory)",
    )
    loop_rate_hz: float = field_spec(
        250.0, unit="Hz", min=50.0, max=1000.0, doc="PX4's rate loop on SIH runs at 250 Hz"
    )
    home_lat_rad: float = field_spec(
        math.radians(33.4213),
        unit="rad",
        degrees=True,
        min=-90.0,
        max=90.0,
        doc="fixed home: Arizona State University, Tempe (the paper's lab)",
    )
    home_lon_rad: float = field_spec(
        math.radians(-111.9313), unit="rad", degrees=True, min=-180.0, max=180.0, doc="see home_lat_deg"
    )
    home_alt_amsl_m: float = field_spec(360.0, unit="m", min=-500.0, max=9000.0, doc="Tempe elevation")
    airframe_file: str = field_spec(
        "",
        doc="PX4 airframe shell file whose 'param set-default' / 'param set' lines are applied at boot "
        "(as PX4's rcS); '' = the SQUEEZE airframe squeeze-sim generates from the vehicle, the one real PX4 "
        "boots (px4sitl/airframe.py); 'none' = PX4's defaults only",
    )
    motor_thrust_idle_n: float = field_spec(
        0.15, unit="N", min=0.0, doc="simulated motors: thrust of an armed motor at zero output"
    )
    motor_thrust_max_n: float = field_spec(
        6.0, unit="N", min=0.0, min_exclusive=True, doc="simulated motors: thrust of one motor at full output"
    )
    motor_curve_factor: float = field_spec(
        0.3,
        min=0.0,
        max=1.0,
        doc="the simulated motor's thrust curve (mockpx4/thrust_model.py); "
        "0.3 is typical of small props; THR_MDL_FAC defaults to it",
    )
    gyro_noise_std_rad_s: float = field_spec(
        0.002, unit="rad/s", min=0.0, max=1.0, doc="flight-controller gyro white noise per loop sample"
    )
    accel_noise_std_m_s2: float = field_spec(
        0.03, unit="m/s^2", min=0.0, max=10.0, doc="flight-controller accelerometer white noise per sample"
    )
    mag_heading_noise_std_rad: float = field_spec(
        0.02, unit="rad", min=0.0, max=1.0, doc="heading noise of the simulated compass"
    )
    ekf_tilt_gain_rad_s: float = field_spec(
        0.05,
        unit="1/s",
        min=0.0,
        max=100.0,
        doc="accelerometer tilt correction: slow (20 s) as manoeuvres bias the accelerometer; 0.5 gave "
        "6 deg tilt error in 20 deg manoeuvres, 0.05 gives 0.6 deg",
    )
    ekf_yaw_gain_rad_s: float = field_spec(
        1.0, unit="1/s", min=0.0, max=100.0, doc="heading correction from vision yaw or compass"
    )
    ekf_pos_omega_rad_s: float = field_spec(
        8.0,
        unit="rad/s",
        min=0.1,
        max=100.0,
        doc="position observer bandwidth: tracks 30-120 Hz vision tightly yet smooths its noise",
    )
    ekf_baro_omega_rad_s: float = field_spec(
        2.0, unit="rad/s", min=0.1, max=50.0, doc="baro height observer bandwidth (height fallback only)"
    )
    baro_noise_std_m: float = field_spec(
        0.05, unit="m", min=0.0, max=10.0, doc="baro height noise per sample"
    )
    ev_reset_gap_s: float = field_spec(
        0.2, unit="s", min=0.0, max=10.0, doc="EKF2 resets vision fusion after a 200 ms gap (PX4_FACTS)"
    )
    ev_startup_s: float = field_spec(
        1.0,
        unit="s",
        min=0.0,
        max=30.0,
        doc="after vision fusion starts, EKF2 reports 'horizontal position unstable' this long "
        "(PX4 SITL: about 1 s); arming is refused meanwhile",
    )
    land_detect_time_s: float = field_spec(
        1.0, unit="s", min=0.05, max=10.0, doc="PX4's land detector needs its criteria about 1 s"
    )
    takeoff_detect_height_m: float = field_spec(
        0.15, unit="m", min=0.01, max=5.0, doc="height over the arming point that counts as in air"
    )
    geometry_stale_s: float = field_spec(
        0.2, unit="s", min=0.01, max=10.0, doc="squeeze firmware: SQZGEOM older than this -> nominal J"
    )
    squeeze_attitude: SqueezeGains = field_spec(  # noqa: RUF009
        default_factory=SqueezeGains,
        doc="squeeze firmware: k_R, k_Omega of eq. (control_tau)",
    )
    squeeze_arm_length_m: float = field_spec(
        0.125,
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="squeeze firmware: l of Fig. 4, motor distance from the centre, to place the folded rotors",
    )
    squeeze_arm_height_m: float = field_spec(
        -0.03,
        unit="m",
        min=-0.2,
        max=0.2,
        doc="squeeze firmware: h of Fig. 4, height of the folding arms' rotors",
    )
    squeeze_nominal_inertia_kg_m2: Vec3 = field_spec(  # noqa: RUF009
        (0.00382, 0.00382, 0.006648),
        unit="kg m^2",
        min=0.0,
        min_exclusive=True,
        doc="squeeze firmware: J about the unfolded CG (diagonal), used while SQZGEOM is stale",
    )
    squeeze_integral_1_s: tuple[float, float, float] = field_spec(
        (5.0, 5.0, 1.0),
        unit="1/s",
        min=0.0,
        doc="squeeze firmware: integral of the PD term of eq. (control_tau) per axis (Goodarzi, Lee, "
        "Leok 2013); 5/s on roll/pitch holds the tilt through a 0.2 to 0.5 s arm strike on a wall "
        "(PX4's MC_PITCHRATE_I/P = 1.3/s is tuned for wind and CG drift); 0 = the paper's law",
    )
    squeeze_integral_limit_rad_s2: float = field_spec(
        30.0,
        unit="rad/s^2",
        min=0.0,
        max=1000.0,
        doc="squeeze firmware: the integral's angular acceleration is clipped here (PX4's "
        "MC_*_INT_LIM 0.3 of full torque: about 0.12 N m on J_xx ~ 0.004 kg m^2)",
    )
    battery_voltage_v: float = field_spec(12.0, unit="V", min=0.0, max=60.0, doc="3S pack, constant")
    battery_remaining_percent: int = field_spec(80, unit="%", min=0, max=100, doc="constant")
    px4_params: tuple[str, ...] = field_spec(
        (
            "EKF2_EV_CTRL=15",
            "EKF2_HGT_REF=3",
            "EKF2_GPS_CTRL=0",
            "SYS_HAS_GPS=0",
            "COM_RC_IN_MODE=4",
            "COM_OBL_RC_ACT=5",
        ),
        doc="NAME=value PX4 parameters set at boot after the airframe file (PX4_PARAM_* on SITL): the "
        "indoor mocap set-up (PX4_FACTS) and no-RC failsafes",
    )
    streams: StreamRates = field_spec(default_factory=StreamRates)  # noqa: RUF009
    link_outage_windows_s: tuple[tuple[float, float], ...] = field_spec(
        (),
        unit="s",
        doc="[start, end) sim-time windows where every MAVLink link is cut both ways (a "
        "pulled cable, a radio out of range): nothing received is handled, nothing is sent",
    )
    reboot_windows_s: tuple[tuple[float, float], ...] = field_spec(
        (),
        unit="s",
        doc="[start, end) sim-time windows where the autopilot reboots (a brown-out, a "
        "watchdog reset): silent, motors stopped, and at the window's end a fresh boot "
        "(disarmed, its default mode, the parameters it had: PX4 saves every change)",
    )

    def __post_init__(self) -> None:
        for key in ("link_outage_windows_s", "reboot_windows_s"):
            for i, (start, end) in enumerate(getattr(self, key)):
                if not end > start:
                    raise ValueError(f"{key}[{i}]: window end ({end} s) must be after its start ({start} s)")
        for item in self.px4_params:
            parse_assignment(item, "px4_params")
